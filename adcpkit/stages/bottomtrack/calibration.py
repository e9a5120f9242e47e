"""The bottom-track calibration of a cruise: every segment fitted, [P10] Table 3 (§4.4.1).

For each segment of :func:`~adcpkit.stages.bottomtrack.segments.bt_segments` (and the
attitude-only sub-period of a "mix" segment): the displacement fit on the cruise as given and
on the unrotated BT (:func:`~adcpkit.stages.bottomtrack.displacement.fit_period`), the
heading-correction source label and the CODAS Btplot estimate, with the GPS correlation time
and the BT walk rate pooled over the segments (:func:`~adcpkit.stages.bottomtrack.pooled_noise.pooled_noise`).

- Heading-correction label of a segment from ``heading_correction_source`` (0 attitude,
  1 interpolated, 2 model): all 0 → "attitude", all 2 → "model", else "mix"; "none" when the
  cruise records no heading correction, "unknown" when it records one without source flags.
  The attitude-only sub-period of a "mix" segment is its longest run of flag 0.
- "Unrotated" = the recorded heading correction undone (``X·e^{−i·dh}``); a constant
  calibration rotation recorded in attrs is kept. Pass ``unrotated=`` to override (for example
  ``adcpkit.core.rotation.unrotate(cruise)`` to undo everything).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
import xarray as xr

from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages.bottomtrack.btplot import BtplotOptions, btplot_from_prepared
from adcpkit.stages.bottomtrack.displacement import (
    FitOptions,
    add_heading_se,
    check_fit,
    check_fit_options,
    check_positions_option,
    fit_period,
)
from adcpkit.stages.bottomtrack.lever_arm import check_lever_arm_option
from adcpkit.stages.bottomtrack.pooled_noise import CruiseNoise, pooled_noise
from adcpkit.stages.bottomtrack.prepared import PreparedCruise
from adcpkit.stages.bottomtrack.result import BottomTrackResult, SegmentFit
from adcpkit.stages.bottomtrack.segments import SegmentOptions, depth_limits, find_segments, segments_from_periods

__all__ = ["BottomTrackOptions", "bottomtrack_calibration"]


@dataclass(frozen=True)
class BottomTrackOptions:
    """Every option of :func:`bottomtrack_calibration`, grouped as they travel.

    Attributes
    ----------
    segments : SegmentOptions
        Depth range (m, resolved per sonar), min speed (m/s), max gap (s), min ensembles.
    fit : FitOptions
        Method, SE, rejection, min fixes, bootstrap, positions of each fit.
    btplot_options : BtplotOptions
        The Btplot parameters (its ``min_speed`` is the segments' one, m/s).
    btplot : bool
        Also run the CODAS Btplot estimator (default True).
    subperiods : {"attitude"} or None
        Add the attitude-only sub-period of each "mix" segment (default "attitude").
    max_fix_gap_s : float
        Longest fix interval to interpolate across, s (default 360).
    fix_time_offset_s : float
        The fix positions at the ensemble times plus this, s (default 0).
    gps_correlation : {"cruise", "segment"}
        GPS correlation time pooled over the cruise for every fit's GPS part (default) or
        each fit's own AR(1) residual correlation.
    """

    segments: SegmentOptions
    fit: FitOptions
    btplot_options: BtplotOptions
    btplot: bool = True
    subperiods: Literal["attitude"] | None = "attitude"
    max_fix_gap_s: float = 360.0
    fix_time_offset_s: float = 0.0
    gps_correlation: Literal["cruise", "segment"] = "cruise"

    def thresholds(self, *, unrotated: str, noise: CruiseNoise | None, gps_tau_s: float) -> dict:
        """``BottomTrackResult.thresholds``: every threshold and option (units in the key names),
        `unrotated` the description of the unrotated BT, `noise` the cruise's pooled noise
        (None: not estimated) and `gps_tau_s` the pooled τ the short fits used, s."""
        s, f, b = self.segments, self.fit, self.btplot_options
        return {
            **s.thresholds(), "min_fixes": int(f.min_fixes),
            "max_fix_gap_s": float(self.max_fix_gap_s), "method": f.method, "se": f.se,
            "reject_sigma": f.reject_sigma, "subperiods": self.subperiods, "unrotated": unrotated,
            "positions": f.positions, "lever_arm": f.lever_arm,
            "fix_time_offset_s": float(self.fix_time_offset_s),
            "gps_correlation": self.gps_correlation,
            **(noise.thresholds() if noise is not None else {}), "gps_tau_s": float(gps_tau_s),
            "btplot_step": int(b.step), "btplot_max_sig": float(b.max_sig),
            "btplot_max_gap_min": float(b.max_gap), "btplot_tol_dt": float(b.tol_dt),
        }


def _heading_source_label(flags) -> str:
    f = np.asarray(flags)
    if f.size and np.all(f == 0):
        return "attitude"
    if f.size and np.all(f == 2):
        return "model"
    return "mix"


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(start, stop) of the longest run of True in `mask` (stop exclusive); (0, 0) if none."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    if starts.size == 0:
        return 0, 0
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


def _unrotated_bt(prep: PreparedCruise, cruise: xr.Dataset,
                  unrotated: xr.Dataset | None) -> tuple[np.ndarray | None, str]:
    """The BT velocities without heading correction (complex m/s; None when the cruise records
    none) and how they were obtained (module docstring)."""
    if unrotated is not None:
        if not np.array_equal(unrotated["time"].values, cruise["time"].values):
            raise ValueError("unrotated= must have the same ensembles (time) as the cruise")
        X_unrot = unrotated["bt_u"].values.astype(float) + 1j * unrotated["bt_v"].values.astype(float)
        return X_unrot, "given (unrotated=)"
    if prep.has_hc:
        return prep.X * np.exp(-1j * np.deg2rad(prep.dh_bt)), "recorded heading_correction undone"
    return None, "none (the cruise records no heading correction)"


def _pooled_noise(prep: PreparedCruise, segs: pd.DataFrame, options: FitOptions) -> CruiseNoise:
    """The cruise's GPS correlation time and BT walk rate by REML over a first pass of the
    segments' fits (:func:`~adcpkit.stages.bottomtrack.pooled_noise.pooled_noise`). The first
    pass keeps its quality warnings to itself: the final fits solve the same points with the
    same options and say them once."""
    first_pass = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        for _, row in segs.iterrows():
            try:
                first_pass.append(fit_period(prep, int(row["first"]), int(row["last"]), prep.X, options,
                                             stacklevel=4)._gps_noise)
            except InsufficientDataError:
                continue
    return pooled_noise(first_pass, prep.bt_walk(prep.X))


def _periods_of_segment(prep: PreparedCruise, seg_no, a0: int, a1: int,
                        options: BottomTrackOptions) -> tuple[list[tuple[str, int, int, str]], str | None]:
    """The rows of one segment, (kind, first, last, heading label): the segment and, when it is
    "mix", its attitude-only sub-period; and why that sub-period was skipped, if it was."""
    if prep.flags is not None:
        label = _heading_source_label(prep.flags[a0:a1 + 1])
    else:
        label = "unknown" if prep.has_hc else "none"
    periods = [("segment", a0, a1, label)]
    min_ensembles = options.segments.min_ensembles
    if options.subperiods == "attitude" and label == "mix":
        s0, s1 = _longest_run(prep.flags[a0:a1 + 1] == 0)
        if s1 - s0 < min_ensembles:
            return periods, (f"attitude-only part of segment {seg_no} ({s1 - s0} ensembles, "
                             f"fewer than min_ensembles={min_ensembles})")
        periods.append(("attitude", a0 + s0, a0 + s1 - 1, "attitude"))
    return periods, None


def _segment_fit(prep: PreparedCruise, seg_no, kind: str, b0: int, b1: int, label: str, fit, fit_u,
                 options: BottomTrackOptions) -> SegmentFit:
    """One table row: the fits with the period's heading SE, and its Btplot (None if it fails)."""
    bp = None
    if options.btplot:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", CalibrationQualityWarning)
                bp = btplot_from_prepared(prep, prep.X, (prep.dday_end[b0], prep.dday_end[b1]),
                                          options.btplot_options, min_depth=options.segments.min_depth,
                                          max_depth=options.segments.max_depth)
        except InsufficientDataError:
            bp = None
    return SegmentFit(
        segment=int(seg_no), kind=kind, first=b0, last=b1,
        start_time=prep.time_start[b0], end_time=prep.time[b1],
        start_dday=float(prep.dday_start[b0]), end_dday=float(prep.dday_end[b1]),
        n_ensembles=b1 - b0 + 1, ensemble_seconds=float(np.median(prep.T[b0:b1 + 1])),
        heading_source=label, fit=add_heading_se(fit, prep, b0, b1), fit_unrotated=fit_u, btplot=bp)


def _fit_rows(prep: PreparedCruise, segs: pd.DataFrame, X_unrot, options: BottomTrackOptions,
              gps_tau_s: float, bt_walk) -> tuple[list[SegmentFit], list[str], list[str]]:
    """Every row of the table; the rows skipped and the rows without an SE (why, each)."""
    out: list[SegmentFit] = []
    skipped: list[str] = []
    no_se: list[str] = []
    for seg_no, row in segs.iterrows():
        periods, skip = _periods_of_segment(prep, seg_no, int(row["first"]), int(row["last"]), options)
        if skip:
            skipped.append(skip)
        for kind, b0, b1, lab in periods:
            where = f"segment {seg_no}" + (" (attitude-only)" if kind == "attitude" else "") + \
                f" at dday {prep.dday_start[b0]:.4f}"
            try:
                fit = fit_period(prep, b0, b1, prep.X, options.fit, gps_tau_s=gps_tau_s, bt_walk=bt_walk,
                                 stacklevel=4)
                fit_u = fit if X_unrot is None else fit_period(prep, b0, b1, X_unrot, options.fit,
                                                               gps_tau_s=gps_tau_s, bt_walk=bt_walk,
                                                               stacklevel=4)
            except InsufficientDataError as err:
                skipped.append(f"{where}: {err}")
                continue
            check_fit(fit, where, stacklevel=4)
            if fit.se_note:
                no_se.append(f"{where}: {fit.se_note}")
            out.append(_segment_fit(prep, seg_no, kind, b0, b1, lab, fit, fit_u, options))
    return out, skipped, no_se


def bottomtrack_calibration(
    cruise: xr.Dataset,
    *,
    segments: pd.DataFrame | list | None = None,
    subperiods: Literal["attitude"] | None = "attitude",
    unrotated: xr.Dataset | None = None,
    method: Literal["displacement", "velocity"] = "displacement",
    se: Literal["model", "white", "ar1", "bootstrap"] = "model",
    reject_sigma: float | None = None,
    min_depth: float | None = None,
    max_depth: float | None = None,
    min_speed: float = 2.0,
    max_gap_s: float = 6.0,
    min_ensembles: int = 10,
    min_fixes: int = 5,
    max_fix_gap_s: float = 360.0,
    btplot: bool = True,
    btplot_step: int = 1,
    btplot_max_sig: float = 2.5,
    btplot_max_gap_min: float = 0.1,
    btplot_tol_dt: float = 0.02,
    n_boot: int = 500,
    random_state: int | None = 0,
    positions: Literal["auto", "edges", "fixes"] = "auto",
    fix_time_offset_s: float = 0.0,
    gps_correlation: Literal["cruise", "segment"] = "cruise",
    lever_arm: Literal["auto", "fit"] | None = "auto",
) -> BottomTrackResult:
    """Bottom-track calibration of every segment of a cruise ([P10] §4.4.1, Table 3).

    For each segment (and, when it is "mix", its attitude-only sub-period): the displacement
    fit on the cruise as given (heading-corrected if it was rotated) and on the unrotated BT,
    the heading-correction source label, and the CODAS Btplot estimate.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset, normally heading-corrected with :func:`adcpkit.core.rotation.rotate`
        (``heading_correction``, degrees, and ``heading_correction_source`` flags on ``time``).
    segments : DataFrame or list of (start, end), keyword-only
        Segments to fit (default: :func:`bt_segments` with the thresholds below). A list holds
        datetime64 pairs (UTC) or decimal-day pairs (days); a pair that is empty or holds fewer
        than `min_ensembles` ensembles is dropped alone (a :class:`CalibrationQualityWarning`
        names it) and the others keep their numbers, 1, 2, ... in the order given.
    subperiods : {"attitude"} or None, keyword-only
        Add a row for the longest attitude-only run (flag 0) of each "mix" segment (default).
    unrotated : xarray.Dataset, keyword-only
        The cruise without heading correction (same ensembles). Default: undo the recorded
        ``heading_correction`` on the BT velocities.
    method : {"displacement", "velocity"}, keyword-only
        Least-squares form (default "displacement", [P10]).
    se : {"model", "white", "ar1", "bootstrap"}, keyword-only
        SE reported in the table (default "model", as :func:`fit_displacement`).
    reject_sigma : float or None, keyword-only
        Iterative rejection threshold in units of the 2-D rms (default None = off).
    min_depth, max_depth : float, keyword-only
        BT depth range, m (default per sonar, §4.1).
    min_speed : float, keyword-only
        Minimum nav speed, m/s (default 2).
    max_gap_s : float, keyword-only
        Longest time gap inside a segment, s (default 6).
    min_ensembles : int, keyword-only
        Shortest usable segment or sub-period, ensembles (default 10).
    min_fixes : int, keyword-only
        Fewest fixes for a fit (default 5).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate across, s (default 360).
    btplot : bool, keyword-only
        Also run the CODAS Btplot estimator (default True).
    btplot_step, btplot_max_sig, btplot_max_gap_min, btplot_tol_dt : keyword-only
        Btplot ``step`` (fix intervals, 1), ``max_sig`` (std devs, 2.5), ``max_gap``
        (minutes, 0.1), ``tol_dt`` (fraction, 0.02).
    n_boot : int, keyword-only
        Bootstrap draws for ``se="bootstrap"`` (default 500).
    random_state : int or None, keyword-only
        Bootstrap seed (default 0).
    positions : {"auto", "edges", "fixes"}, keyword-only
        The positions at the ensemble edges, every fix, or "auto" (default: the edges when
        there are several fixes per ensemble, else the fixes) in the fits
        (:func:`fit_displacement`; "fixes" with high-rate fixes is biased in turns and warns).
    fix_time_offset_s : float, keyword-only
        Evaluate the fix positions at the ensemble times plus this, s (default 0): the
        water-track ``dt`` ("fix − PC", :attr:`~adcpkit.stages.watertrack.WaterTrackResult.dt_median_s`)
        when the GPS clock is off (pitfall 5; fixes stamped 30 s early give dt ≈ −30 s).
    gps_correlation : {"cruise", "segment"}, keyword-only
        The GPS part of the SE (displacement form): from the correlation time pooled over the
        cruise's segments, with each fit's exact position weights and its own level less the
        BT walk's share (default "cruise", :mod:`~adcpkit.stages.bottomtrack.noise`), or the
        AR(1) factor of each fit's own residuals ("segment", the behaviour before issue 18).
        The BT walk rate is the cruise's either way (the BT scatter's, or the positions' when
        they reject it: ``thresholds["bt_walk_source"]``).
    lever_arm : {"auto", "fit"} or None, keyword-only
        Fit the GPS antenna's lever arm in each displacement fit whose heading turns (default
        "auto": when an F test finds it; "fit": whenever the heading turns through
        ``MIN_HEADING_RANGE_DEG``; None: never, for fixes already moved to the transducer;
        :func:`fit_displacement`, :mod:`~adcpkit.stages.bottomtrack.lever_arm`).

    Returns
    -------
    BottomTrackResult

    Raises
    ------
    InsufficientDataError
        No bottom track, or no segment long enough to fit (segments that are too short are
        skipped with a :class:`CalibrationQualityWarning` naming them).
    """
    if subperiods not in ("attitude", None):
        raise ValueError(f"subperiods must be 'attitude' or None; found {subperiods!r}")
    check_fit_options(method, se)
    check_lever_arm_option(lever_arm)
    prep = PreparedCruise(cruise, max_fix_gap_s=max_fix_gap_s, fix_time_offset_s=fix_time_offset_s)
    lo, hi, src = depth_limits(cruise, min_depth, max_depth)
    options = BottomTrackOptions(
        segments=SegmentOptions(min_depth=lo, max_depth=hi, depth_source=src, min_speed=min_speed,
                                max_gap_s=max_gap_s, min_ensembles=min_ensembles),
        fit=FitOptions(method=method, se=se, reject_sigma=reject_sigma, min_fixes=min_fixes, n_boot=n_boot,
                       random_state=random_state, positions=positions, lever_arm=lever_arm),
        btplot_options=BtplotOptions(step=btplot_step, min_speed=min_speed, max_sig=btplot_max_sig,
                                     max_gap=btplot_max_gap_min, tol_dt=btplot_tol_dt),
        btplot=btplot, subperiods=subperiods, max_fix_gap_s=max_fix_gap_s,
        fix_time_offset_s=fix_time_offset_s, gps_correlation=gps_correlation)
    if segments is None:
        segs = find_segments(prep, options.segments)
    else:
        segs = segments_from_periods(prep, cruise, segments, min_ensembles)
    if len(segs) == 0:
        raise InsufficientDataError(
            f"no bottom-track segment with at least {min_ensembles} ensembles; nothing to fit "
            "(lower min_ensembles if short segments are acceptable)")
    X_unrot, unrot_desc = _unrotated_bt(prep, cruise, unrotated)
    check_positions_option(positions)
    if gps_correlation not in ("cruise", "segment"):
        raise ValueError("gps_correlation must be 'cruise' or 'segment'; "
                         f"found {gps_correlation!r}")
    gps_tau, noise, bt_walk = np.nan, None, None
    if method == "displacement" and se == "model":
        noise = _pooled_noise(prep, segs, options.fit)
        if gps_correlation == "cruise":
            gps_tau = noise.gps_tau_s
        if noise.bt_walk_source == "positions":  # else each fit its own BT scatter's
            bt_walk = (noise.bt_walk_m2_s, noise.bt_walk_var_ln)
    out, skipped, no_se = _fit_rows(prep, segs, X_unrot, options, gps_tau, bt_walk)
    if skipped:
        warnings.warn("bottom-track rows skipped: " + "; ".join(skipped), CalibrationQualityWarning,
                      stacklevel=2)
    notes = tuple(f"no standard error (estimate kept, SE NaN) for {n}" for n in no_se)
    if not out:
        raise InsufficientDataError("no bottom-track segment could be fitted: " + "; ".join(skipped))
    bp_all = None
    if btplot:
        try:
            bp_all = btplot_from_prepared(prep, prep.X, (float(segs["start_dday"].min()),
                                                         float(segs["end_dday"].max())),
                                          options.btplot_options, min_depth=lo, max_depth=hi)
        except InsufficientDataError as err:
            warnings.warn(f"Btplot over all segments failed: {err}", CalibrationQualityWarning,
                          stacklevel=2)
    return BottomTrackResult(segments=segs, fits=tuple(out), btplot=bp_all,
                             thresholds=options.thresholds(unrotated=unrot_desc, noise=noise, gps_tau_s=gps_tau),
                             cruise_id=str(cruise.attrs.get("cruise_id", "ADCP")), notes=notes)
