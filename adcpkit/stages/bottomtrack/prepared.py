"""The cruise's arrays as every bottom-track step uses them, computed once per call.

Times are seconds from the start of the first ensemble; ensemble k covers
``(ts[k], te[k]]``. The BT velocity ``X = bt_u + i·bt_v`` (m/s) is the ship velocity over the
ground. Fixes: the high-rate fixes when the cruise has them, else the ensemble start/end
positions (:func:`adcpkit.core.navigation.fixes_from_cruise`).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.core.navigation import displacement_m, fixes_from_cruise, positions_at
from adcpkit.core.timeutil import dday_from_time, ns_from_time
from adcpkit.exceptions import InsufficientDataError, MissingVariableError
from adcpkit.stages.bottomtrack.noise import bt_walk_rate
from adcpkit.stages.offset import heading_at

__all__ = ["PreparedCruise"]


class PreparedCruise:
    """Per-cruise arrays shared by every segment (computed once, vectorised).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset with ``time``, ``time_start``, ``bt_u``, ``bt_v`` (m/s), ``lon``,
        ``lat`` (docs/data-model.md).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate positions across, s.
    fix_time_offset_s : float, keyword-only
        Evaluate the fix positions at the ensemble times plus this, s (default 0).

    Attributes
    ----------
    ts, te, T : numpy.ndarray
        Ensemble start, end (s from the first start) and length (s).
    X : numpy.ndarray
        BT velocity, complex m/s (east + i·north).
    depth : numpy.ndarray or None
        ``bt_depth``, m.
    tf, flon, flat : numpy.ndarray
        Fix times (s from the first start), longitudes and latitudes (degrees).
    nav_disp : numpy.ndarray
        Fix displacement over each ensemble, complex m.
    speed_nav : numpy.ndarray
        Nav speed over each ensemble, m/s.
    dday_start, dday_end : numpy.ndarray
        Ensemble start and end, decimal days.
    has_hc : bool
        The cruise records a ``heading_correction``.
    dh_bt : numpy.ndarray
        The heading correction applied to the BT, degrees (zeros when none).
    flags : numpy.ndarray or None
        ``heading_correction_source`` (0 attitude, 1 interpolated, 2 model).
    hdg_se : numpy.ndarray or None
        ``heading_correction_se`` of the BT, degrees.
    """

    def __init__(self, cruise: xr.Dataset, *, max_fix_gap_s: float, fix_time_offset_s: float = 0.0):
        for name in ("time", "time_start", "bt_u", "bt_v", "lon", "lat"):
            if name not in cruise.variables:
                raise MissingVariableError(
                    f"bottom-track calibration needs {name!r}; the cruise has none "
                    "(docs/data-model.md)", variable=name)
        if cruise.sizes.get("time", 0) < 2:
            raise InsufficientDataError(
                f"the cruise has {cruise.sizes.get('time', 0)} ensemble(s); bottom-track "
                "calibration needs a contiguous run of them")
        self.yearbase = int(cruise.attrs.get("yearbase", 1970))
        self.time = cruise["time"].values.astype("datetime64[ns]")
        self.time_start = cruise["time_start"].values.astype("datetime64[ns]")
        self.t0 = int(ns_from_time(self.time_start[:1])[0])
        self.ts = (ns_from_time(self.time_start) - self.t0) / 1e9
        self.te = (ns_from_time(self.time) - self.t0) / 1e9
        self.T = self.te - self.ts
        self.X = cruise["bt_u"].values.astype(float) + 1j * cruise["bt_v"].values.astype(float)
        self.depth = cruise["bt_depth"].values.astype(float) if "bt_depth" in cruise else None
        self.fixes = fixes_from_cruise(cruise)
        if fix_time_offset_s:
            shift = np.timedelta64(int(round(float(fix_time_offset_s) * 1e9)), "ns")
            self.fixes = self.fixes.assign_coords(fix_time=self.fixes["fix_time"].values - shift)
        if np.any(np.diff(self.fixes["fix_time"].values) < np.timedelta64(0, "ns")):
            self.fixes = self.fixes.sortby("fix_time")  # every step below needs increasing times
        self.tf = (ns_from_time(self.fixes["fix_time"].values) - self.t0) / 1e9
        self.flon = self.fixes["lon"].values
        self.flat = self.fixes["lat"].values
        lon_e, lat_e = positions_at(self.fixes, self.time, max_gap_s=max_fix_gap_s)
        lon_s, lat_s = positions_at(self.fixes, self.time_start, max_gap_s=max_fix_gap_s)
        dx, dy = displacement_m(lon_s, lat_s, lon_e, lat_e)
        self.nav_disp = dx + 1j * dy  # fix displacement over each ensemble, m
        with np.errstate(invalid="ignore", divide="ignore"):
            self.speed_nav = np.abs(self.nav_disp) / self.T
        self.dday_start = dday_from_time(self.time_start, self.yearbase)
        self.dday_end = dday_from_time(self.time, self.yearbase)
        self.max_fix_gap_s = float(max_fix_gap_s)
        # heading correction recorded on the cruise
        targets = cruise.attrs.get("rotation_targets", "water and bottom")
        self.has_hc = "heading_correction" in cruise
        if self.has_hc and "bottom" in targets:
            self.dh_bt = cruise["heading_correction"].values.astype(float)
        else:
            self.dh_bt = np.zeros(self.time.size)
        self.flags = (cruise["heading_correction_source"].values
                      if "heading_correction_source" in cruise else None)
        self.hdg_se = (cruise["heading_correction_se"].values.astype(float)
                       if "heading_correction_se" in cruise and "bottom" in targets else None)
        self._bt_walk: list[tuple[np.ndarray, tuple[float, float]]] = []
        self._cruise = cruise  # read only: the headings of the lever-arm term (headings_at)
        self._attitude_ns = (ns_from_time(cruise["attitude_time"].values)
                             if "attitude_time" in cruise.dims else None)

    def headings_at(self, first: int, last: int, t: np.ndarray) -> np.ndarray | None:
        """The heading-corrected heading (degrees clockwise from north) at times `t` (s from
        the first start) inside ensembles `first`..`last`, from the gyro samples of the
        attitude stream or the ensemble headings (:func:`adcpkit.stages.offset.heading_at` on
        the period and its neighbours); None when the cruise has no ``heading``."""
        if "heading" not in self._cruise:
            return None
        sub = self._cruise.isel(time=slice(max(first - 1, 0), last + 2))
        if self._attitude_ns is not None:
            lo, hi = self.t0 + 1e9 * (np.min(t) - 120.0), self.t0 + 1e9 * (np.max(t) + 120.0)
            i0, i1 = np.searchsorted(self._attitude_ns, [lo, hi])
            sub = sub.isel(attitude_time=slice(int(i0), int(i1)))
        times = (np.int64(self.t0) + np.round(np.asarray(t) * 1e9).astype("int64")).astype("datetime64[ns]")
        return heading_at(sub, times)

    def bt_walk(self, X: np.ndarray) -> tuple[float, float]:
        """(β, Var(ln β)) of the BT velocities `X` (the cruise's or the unrotated ones) over
        the whole cruise (:func:`~adcpkit.stages.bottomtrack.noise.bt_walk_rate`); ensembles
        closer than 6 s are contiguous."""
        for arr, val in self._bt_walk:
            if arr is X:
                return val
        contiguous = (self.ts[1:] - self.te[:-1]) <= 6.0
        val = bt_walk_rate(X, self.T, contiguous)
        self._bt_walk.append((X, val))
        return val
