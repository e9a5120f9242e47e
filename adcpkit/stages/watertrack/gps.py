"""Ship velocity over ground from the fixes: positions at any times, mean velocities between
them, and the GPS velocity of a window's set (method notes §5.5, eq. 5.1).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.core.navigation import displacement_m

__all__ = ["FixPositions", "velocity_between", "ground_velocity_of_set"]


class FixPositions:
    """Fix positions as a function of time (float seconds), vectorised over any shape.

    Linear interpolation in longitude and latitude; NaN inside a fix interval longer than
    `max_gap_s` or more than one second outside the fixes (the rule of
    :func:`adcpkit.core.navigation.positions_at`).

    Parameters
    ----------
    fixes : xarray.Dataset
        ``fix_time``, ``lon``, ``lat`` (degrees east, north) on a fix dimension.
    t0_ns : int
        Time origin, ns since 1970 (query times are seconds after it).
    max_gap_s : float
        Longest fix interval to interpolate across, s.
    """

    def __init__(self, fixes: xr.Dataset, t0_ns: int, max_gap_s: float):
        tf = (fixes["fix_time"].values.astype("datetime64[ns]").astype("int64") - t0_ns) / 1e9
        self.tf = tf
        self.lon = fixes["lon"].values.astype(float)
        self.lat = fixes["lat"].values.astype(float)
        self.max_gap_s = float(max_gap_s)

    def __call__(self, tq):
        """(lon, lat) in degrees at the times `tq` (s after ``t0_ns``), NaN where not known."""
        tq = np.asarray(tq, dtype=float)
        tf = self.tf
        i = np.clip(np.searchsorted(tf, tq, side="right"), 1, tf.size - 1)
        t_lo, t_hi = tf[i - 1], tf[i]
        f = (tq - t_lo) / (t_hi - t_lo)
        lon = self.lon[i - 1] + f * (self.lon[i] - self.lon[i - 1])
        lat = self.lat[i - 1] + f * (self.lat[i] - self.lat[i - 1])
        exact = (tq == t_lo) | (tq == t_hi)
        bad = (((t_hi - t_lo) > self.max_gap_s) & ~exact) | (tq < tf[0] - 1.0) | (tq > tf[-1] + 1.0)
        lon = np.where(bad, np.nan, lon)
        lat = np.where(bad, np.nan, lat)
        return lon, lat


def velocity_between(lon1, lat1, lon2, lat2, dt_s):
    """Complex mean velocity (m/s, east + i·north) between two positions `dt_s` seconds apart,
    exact WGS84 metres (:func:`adcpkit.core.navigation.displacement_m`)."""
    dx, dy = displacement_m(lon1, lat1, lon2, lat2)
    return (dx + 1j * dy) / dt_s


def ground_velocity_of_set(positions: FixPositions, tw: np.ndarray, a: int, b: int, shift_s) -> np.ndarray:
    """Mean ship velocity over ground of the set ``a..b`` of each window, m/s (complex).

    From the end position of ensemble ``a − 1`` (the start of ensemble ``a``) to the end of
    ensemble ``b``, both read at the ensemble-end times `tw` (event, window index; s) plus
    `shift_s` (s, broadcast per event): the length-weighted set mean of the ensemble velocities.
    """
    lon1, lat1 = positions(tw[:, a - 1] + shift_s)
    lon2, lat2 = positions(tw[:, b] + shift_s)
    return velocity_between(lon1, lat1, lon2, lat2, tw[:, b] - tw[:, a - 1])
