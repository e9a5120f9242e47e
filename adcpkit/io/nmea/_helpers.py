"""Small helpers of the NMEA reader's modules: variable attributes and time arithmetic."""

from __future__ import annotations

import numpy as np


def _attrs(units: str, long_name: str, standard_name: str | None = None) -> dict:
    """Variable attributes: ``units``, ``long_name`` and ``standard_name`` (when given)."""
    a = {"units": units, "long_name": long_name}
    if standard_name:
        a["standard_name"] = standard_name
    return a


def _seconds(s: np.ndarray) -> np.ndarray:
    """Seconds (float) to timedelta64[ns], exact for large values such as unix times."""
    s = np.asarray(s, float)
    ok = np.isfinite(s) & (np.abs(s) < 9.0e9)  # beyond ~2255 (or NaN, inf: damaged text): NaT
    z = np.where(ok, s, 0.0)
    whole = np.floor(z)
    frac = np.rint((z - whole) * 1e9).astype(np.int64)
    out = (whole.astype(np.int64) * 1_000_000_000 + frac).astype("timedelta64[ns]")
    out[~ok] = np.timedelta64("NaT")
    return out


def _dates(y, mo, d, ok) -> np.ndarray:
    """datetime64[ns] midnight of y-mo-d (NaT where not ok or invalid)."""
    y, mo, d = (np.asarray(x, np.int64) for x in (y, mo, d))
    ok = ok & (mo >= 1) & (mo <= 12) & (d >= 1) & (d <= 31) & (y >= 1970) & (y <= 2200)
    m = np.where(ok, (y - 1970) * 12 + mo - 1, 0).astype("datetime64[M]")
    day = m.astype("datetime64[D]") + np.where(ok, d - 1, 0).astype("timedelta64[D]")
    ok &= day.astype("datetime64[M]") == m
    out = day.astype("datetime64[ns]")
    out[~ok] = np.datetime64("NaT")
    return out
