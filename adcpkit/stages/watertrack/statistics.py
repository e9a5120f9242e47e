"""Editing and statistics of water-track points into a :class:`WaterTrackResult` (method notes
§5.7–5.9; the package docstring's "Editing and statistics" and "SEs that cannot be honest").
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import xarray as xr

from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages.watertrack.cal_table import CAL_COLUMNS, EVENT_ATTRS
from adcpkit.stages.watertrack.editing import edit_mask
from adcpkit.stages.watertrack.estimators import (
    EVENT_CLUSTER_GAP_S,
    clustered_se,
    describe,
    event_clusters,
    heading_se_of_mean,
    n_eff,
    pooled_ls,
    trend,
)
from adcpkit.stages.watertrack.events import MIN_HDG_SE_ENSEMBLES
from adcpkit.stages.watertrack.lever import lever_sensitivities
from adcpkit.stages.watertrack.options import EditOptions, options_from
from adcpkit.stages.watertrack.result import WaterTrackResult
from adcpkit.stages.watertrack.schuler import SCHULER_GAIN_PRIOR, schuler_gain

__all__ = ["watertrack_statistics", "summarise", "MIN_POINTS_FOR_SE", "MIN_POINTS_FOR_TREND",
           "MIN_DAYS_FOR_TREND"]

#: Fewest edited points for which an SE of a water-track mean is given: with N points the SE
#: ``s/√N`` is itself uncertain, z-std ``√((N−1)/(N−3))`` (1.41 at N = 5, 1.15 at N = 8); below
#: this the SE is NaN and the result says why.
MIN_POINTS_FOR_SE = 5
#: Fewest edited points, and shortest span of their times (days), for a trend SE (Table 4).
MIN_POINTS_FOR_TREND = 5
MIN_DAYS_FOR_TREND = 1.0


def watertrack_statistics(events: xr.Dataset, *, clip_amp: float = EditOptions.clip_amp,
                          clip_ph: float = EditOptions.clip_ph, clip_var: float = EditOptions.clip_var,
                          clip_dt: float = EditOptions.clip_dt,
                          clip_u: tuple[float, float] = EditOptions.clip_u,
                          clip_v: tuple[float, float] = EditOptions.clip_v,
                          selection: str = "all points") -> WaterTrackResult:
    """Edit and summarise calibration points that already exist (e.g. read from a CODAS
    ``.cal`` file with :func:`events_from_cal`); the second half of :func:`watertrack_calibration`.

    Parameters
    ----------
    events : xarray.Dataset
        Points on ``event`` with at least the 11 ``.cal`` columns; the pooled least-squares
        estimate also needs ``du_gps``, ``dv_gps`` (NaN otherwise).
    clip_amp, clip_ph, clip_var, clip_dt, clip_u, clip_v : keyword-only
        Editing thresholds, see :func:`edit_points`.
    selection : str, keyword-only
        Description of the points (default "all points").
    """
    missing = [c for c in CAL_COLUMNS if c not in events]
    if missing:
        raise InsufficientDataError(f"events lack the .cal column(s) {missing}; expected {list(CAL_COLUMNS)}")
    if "source_max" not in events:
        events = events.assign(source_max=("event", np.full(events.sizes["event"], -1, np.int8),
                                           dict(EVENT_ATTRS["source_max"])))
    options = options_from(EditOptions, locals())
    return summarise(events.drop_vars("edited", errors="ignore"), options, selection)


def summarise(events: xr.Dataset, options: EditOptions, selection: str, *,
              warn: bool = True) -> WaterTrackResult:
    """Edit the points of `events` and compute every statistic of the result.

    Parameters
    ----------
    events : xarray.Dataset
        Points (:func:`~adcpkit.stages.watertrack.watertrack_events` columns), without ``edited``.
    options : EditOptions
        Editing thresholds.
    selection : str
        Description of the points.
    warn : bool, keyword-only
        Warn (:class:`~adcpkit.exceptions.CalibrationQualityWarning`, at the caller of the public
        function that called this) when no point is kept (default True).
    """
    keep = edit_mask(events, options)
    ev = events.assign(edited=("event", keep, dict(EVENT_ATTRS["edited"])))
    kept = ev.isel(event=np.flatnonzero(keep))
    n_used, n_total = int(keep.sum()), int(ev.sizes["event"])
    if n_used == 0 and warn:
        valid = int(np.sum(np.isfinite(ev["amp"].values) & np.isfinite(ev["ph"].values)))
        why = (f"only {valid} valid point(s); editing needs at least 2" if valid < 2 else
               "every point was edited out; check the thresholds (clip_var applies to mvar, "
               "(m/s)^2) and the heading correction")
        warnings.warn(f"water-track calibration ({selection}): {why}; the result has n_used = 0 "
                      f"and NaN estimates ({n_total} points in the selection)",
                      CalibrationQualityWarning, stacklevel=3)
    t = kept["t"].values
    amp = kept["amp"].values
    # gyro-only cruises: remove K·ph_schuler, K fitted against its prior (package docstring)
    k_sch, k_sch_se, p_sch, removed = _schuler_fit(ev, kept)
    ph = kept["ph"].values - (removed if removed is not None else 0.0)
    a_med, a_mean, a_std = describe(amp)
    p_med, p_mean, p_std = describe(ph)
    p_hdg = heading_se_of_mean(kept)
    a_depth, a_lever, p_lever = shared_correction_se(kept, ev.attrs)
    a0, a1, a1_se, tm = trend(t, amp)
    p0, p1, p1_se, _ = trend(t, ph)
    prior = float(ev.attrs.get("phase_prior_deg", 0.0))
    als, als_se, pls, pls_se = pooled_ls(kept, prior, removed)
    # SEs that cannot be honest are withheld (NaN) and the notes say why
    notes, few_points, short_trend = _withheld_se_notes(kept, p_hdg)
    honest = n_used >= MIN_POINTS_FOR_SE
    if few_points:
        als_se = pls_se = np.nan
    if short_trend:
        a1_se = p1_se = np.nan
    ph_all = ev["ph"].values - (k_sch * ev["ph_schuler"].values if removed is not None else 0.0)
    # scatter parts with the events of one turn pair or station correlated (clusters), both
    # with the t-distribution's sd factor: each is estimated from G cluster totals (package docstring)
    clusters = event_clusters(t)
    n_clusters = int(np.unique(clusters).size)
    a_scatter = clustered_se(amp, clusters, small_sample=True)
    p_scatter = clustered_se(ph, clusters, small_sample=True)
    if honest and not np.isfinite(a_scatter):
        notes = (*notes, f"{n_clusters} cluster(s) of events ({EVENT_CLUSTER_GAP_S:g} s apart or less): "
                         "at least 4 are needed for the amplitude and phase SEs")
    p_stat = np.sqrt(p_scatter ** 2 + p_sch ** 2 + p_lever ** 2)
    a_shared = np.hypot(a_depth, a_lever)
    return WaterTrackResult(
        events=ev, parameters=dict(events.attrs), selection=selection,
        clip_amp=float(options.clip_amp), clip_ph=float(options.clip_ph),
        clip_var=float(options.clip_var), clip_dt=float(options.clip_dt),
        clip_u=tuple(float(x) for x in options.clip_u),
        clip_v=tuple(float(x) for x in options.clip_v),
        n_used=n_used, n_total=n_total,
        amplitude=a_mean, amplitude_se=np.hypot(a_scatter, a_shared) if honest else np.nan,
        phase_deg=p_mean, phase_se_deg=np.hypot(p_stat, p_hdg) if honest else np.nan,
        amplitude_std=a_std, phase_std_deg=p_std,
        amplitude_median=a_med,
        amplitude_median_se=np.hypot(1.2533 * a_scatter, a_shared) if honest else np.nan,
        phase_median_deg=p_med,
        phase_median_se_deg=np.sqrt((1.2533 * p_scatter) ** 2 + p_sch ** 2 + p_lever ** 2) if honest else np.nan,
        amplitude_ls=als, amplitude_ls_se=als_se, phase_ls_deg=pls, phase_ls_se_deg=pls_se,
        t_mean=tm, amplitude_intercept=a0, phase_intercept_deg=p0,
        amplitude_slope_per_day=a1, amplitude_slope_per_day_se=a1_se,
        phase_slope_per_day=p1, phase_slope_per_day_se=p1_se,
        amplitude_n_eff=n_eff(t, amp), phase_n_eff=n_eff(t, ph),
        dt_median_s=float(np.median(kept["dt"].values)) if n_used else np.nan,
        stats=_stats_table(kept, amp, ph), by_type=_by_type_table(ev, keep, ph_all),
        phase_se_heading_deg=p_hdg,
        schuler_gain=float(k_sch), schuler_gain_se=float(k_sch_se), phase_se_schuler_deg=float(p_sch),
        amplitude_se_depth=float(a_depth), amplitude_se_lever=float(a_lever), phase_se_lever_deg=float(p_lever),
        n_clusters=n_clusters,
        notes=tuple(notes),
    )


def shared_correction_se(kept: xr.Dataset, attrs) -> tuple[float, float, float]:
    """SE parts of the means from corrections common to every event: the depth slope of A
    (:mod:`~adcpkit.stages.watertrack.layer`) and the lever arm
    (:mod:`~adcpkit.stages.watertrack.lever`): ``(amplitude, depth)``, ``(amplitude, lever
    arm)``, ``(phase, lever arm)`` in degrees; 0 for a correction not made.

    [DERIVED] The mean of ``amp_i·(1 + ŝ·Δz_i/100)`` moves by ``mean(amp_i·Δz_i)/100`` per unit
    of ŝ; the means of amplitude and phase move by the mean sensitivities ``J`` of
    :func:`~adcpkit.stages.watertrack.lever.lever_sensitivities` per metre of lever arm, so
    ``SE² = J·Cov(r)·Jᵀ``.
    """
    if kept.sizes["event"] == 0:
        return 0.0, 0.0, 0.0
    amp = kept["amp"].values
    a_depth = 0.0
    slope_se = float(attrs.get("amplitude_depth_slope_se_per_100m", np.nan))
    if np.isfinite(slope_se) and "layer_depth" in kept:
        dz = float(attrs["reference_depth_m"]) - kept["layer_depth"].values
        a_depth = abs(float(np.nanmean(amp * dz))) / 100.0 * slope_se
    a_lever = p_lever = 0.0
    cov = np.asarray(attrs.get("lever_arm_cov_m2", np.full(4, np.nan)), float).reshape(2, 2)
    if np.all(np.isfinite(cov)) and "lever_gu" in kept:
        g = kept["lever_gu"].values + 1j * kept["lever_gv"].values
        dG = kept["du_gps"].values + 1j * kept["dv_gps"].values
        d_amp, d_ph = lever_sensitivities(dG, np.where(np.isfinite(g), g, 0), amp)
        ja, jp = np.nanmean(d_amp, axis=0), np.nanmean(d_ph, axis=0)
        a_lever, p_lever = float(np.sqrt(max(ja @ cov @ ja, 0.0))), float(np.sqrt(max(jp @ cov @ jp, 0.0)))
    return a_depth, a_lever, p_lever


def _schuler_fit(ev: xr.Dataset, kept: xr.Dataset):
    """(K, sd(K), ``|mean ph_schuler|·sd(K)`` (degrees), ``K·ph_schuler`` of the edited points
    `kept` (degrees) or None): the Schuler correction of gyro-only cruises, K fitted against its
    prior; (NaN, NaN, 0, None) when the correction is off."""
    n_used = kept.sizes["event"]
    if not (bool(ev.attrs.get("schuler_correction", 0)) and "ph_schuler" in kept):
        return np.nan, np.nan, 0.0, None
    g = kept["ph_schuler"].values.astype(float)
    p_sch = 0.0
    if n_used >= 2:
        k_sch, k_sch_se = schuler_gain(g, kept["ph"].values)
        p_sch = abs(float(np.mean(g))) * k_sch_se
    else:
        k_sch, k_sch_se = SCHULER_GAIN_PRIOR
    return k_sch, k_sch_se, p_sch, (k_sch * g if n_used else None)


def _withheld_se_notes(kept: xr.Dataset, p_hdg: float) -> tuple[list[str], bool, bool]:
    """Why SEs are withheld: (notes, too few points for the pooled-LS SEs, too few points or
    days for the trend SEs)."""
    n_used = kept.sizes["event"]
    notes: list[str] = []
    few_points = 2 <= n_used < MIN_POINTS_FOR_SE
    if few_points:
        notes.append(f"only {n_used} edited point(s): no standard errors (an SE from fewer than "
                     f"{MIN_POINTS_FOR_SE} points is itself too uncertain: s/sqrt(N) of N points has "
                     "z-std sqrt((N-1)/(N-3)), infinite at N = 3)")
    if n_used >= 2 and not np.isfinite(p_hdg):
        bad = int(np.sum(~np.isfinite(kept["ph_hdg_se"].values)))
        notes.append(f"{bad} edited point(s) without a heading-correction uncertainty (fewer than "
                     f"{MIN_HDG_SE_ENSEMBLES} ensembles of the window carry heading_correction_se): "
                     "no phase standard error")
    t = kept["t"].values
    span = float(np.ptp(t)) if n_used else 0.0
    short_trend = n_used >= 2 and (n_used < MIN_POINTS_FOR_TREND or span < MIN_DAYS_FOR_TREND)
    if short_trend:
        notes.append(f"trend over {n_used} point(s) spanning {span:.2f} days: no trend standard errors "
                     f"(needs >= {MIN_POINTS_FOR_TREND} points over >= {MIN_DAYS_FOR_TREND:g} day: the "
                     "residuals are correlated over about a day, method notes §5.9)")
    return notes, few_points, short_trend


def _stats_table(kept: xr.Dataset, amp: np.ndarray, ph: np.ndarray) -> pd.DataFrame:
    """median, mean, std of amp, ph (the phases used) and dt, var, mvar, du, dv (``adcpcal.out``)."""
    return pd.DataFrame({name: describe(x) for name, x in
                         [("amp", amp), ("ph", ph)] + [(nm, kept[nm].values)
                                                       for nm in ("dt", "var", "mvar", "du", "dv")]},
                        index=["median", "mean", "std"]).T


def _by_type_table(ev: xr.Dataset, keep: np.ndarray, ph_all: np.ndarray) -> pd.DataFrame:
    """Per event type (updn): n of N, mean and std of amp and of the phases used `ph_all`."""
    rows = []
    for kind in (1, -1, 2, -2):
        sel = ev["updn"].values == kind
        k = sel & keep
        rows.append({"updn": kind, "n": int(k.sum()), "N": int(sel.sum()),
                     "mean A": float(np.mean(ev["amp"].values[k])) if k.any() else np.nan,
                     "std A": float(np.std(ev["amp"].values[k], ddof=1)) if k.sum() > 1 else np.nan,
                     "mean φ": float(np.mean(ph_all[k])) if k.any() else np.nan,
                     "std φ": float(np.std(ph_all[k], ddof=1)) if k.sum() > 1 else np.nan})
    return pd.DataFrame(rows).set_index("updn")
