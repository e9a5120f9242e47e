"""Small helpers of the PD0 reader's modules: the file's bytes, little-endian words, calendar
fields to times, variable attributes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def _read_bytes(path) -> tuple[str, bytes]:
    """The path as a string and the whole file; ``FileNotFoundError`` when it is not a file."""
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileNotFoundError(f"no PD0 file at {p}")
    return str(p), p.read_bytes()


def _u16(b: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """The little-endian uint16 at each byte position `pos` of `b`, as int64."""
    return b[pos].astype(np.int64) | (b[pos + 1].astype(np.int64) << 8)


def _datetime64(year, month, day, hour, minute, second, hundredth) -> np.ndarray:
    """Vectorised calendar fields to ``datetime64[ns]``; invalid fields give NaT."""
    year = np.asarray(year, np.int64)
    month = np.asarray(month, np.int64)
    day = np.asarray(day, np.int64)
    hour = np.asarray(hour, np.int64)
    minute = np.asarray(minute, np.int64)
    second = np.asarray(second, np.int64)
    hundredth = np.asarray(hundredth, np.int64)
    ok = ((year >= 1970) & (year <= 2200) & (month >= 1) & (month <= 12) & (day >= 1)
          & (day <= 31) & (hour <= 23) & (minute <= 59) & (second <= 60) & (hundredth <= 99)
          & (hour >= 0) & (minute >= 0) & (second >= 0) & (hundredth >= 0))
    months = np.where(ok, (year - 1970) * 12 + month - 1, 0)
    first = months.astype("datetime64[M]").astype("datetime64[D]")
    days = first + np.where(ok, day - 1, 0).astype("timedelta64[D]")
    ok &= days.astype("datetime64[M]") == first.astype("datetime64[M]")  # e.g. 31 June
    ns = (((hour * 60 + minute) * 60 + second) * 100 + hundredth) * 10_000_000
    t = days.astype("datetime64[ns]") + np.where(ok, ns, 0).astype("timedelta64[ns]")
    t[~ok] = np.datetime64("NaT")
    return t


def _attrs(units: str, long_name: str, standard_name: str | None = None, **extra) -> dict:
    """Variable attributes: ``units``, ``long_name``, ``standard_name`` (when given), `extra`."""
    a = {"units": units, "long_name": long_name}
    if standard_name:
        a["standard_name"] = standard_name
    a.update(extra)
    return a
