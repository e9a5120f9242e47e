"""Water-track events: the window search and each event's A, φ, variance and time shift, as the
CODAS ``.cal`` table (``timslip``; method notes §5.4–5.6, the package docstring).
"""

from __future__ import annotations

import warnings
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.core.navigation import fixes_from_cruise
from adcpkit.core.reflayer import reference_layer
from adcpkit.core.schema import CONVENTIONS
from adcpkit.core.timeutil import dday_from_time
from adcpkit.exceptions import CalibrationQualityWarning
from adcpkit.stages.heading import wrap_deg
from adcpkit.stages.watertrack.cal_table import EVENT_ATTRS, empty_events
from adcpkit.stages.watertrack.gps import FixPositions, ground_velocity_of_set
from adcpkit.stages.watertrack.layer import amplitude_depth_slope, common_layer_jumps, layer_bins
from adcpkit.stages.watertrack.lever import LEVER_ARM_CHI2, fit_lever_arm, heading_at_ends, lever_regressor
from adcpkit.stages.watertrack.options import EventOptions, options_from
from adcpkit.stages.watertrack.schuler import SCHULER_GAIN_PRIOR, SCHULER_PERIOD_S, schuler_phase
from adcpkit.stages.watertrack.timeshift import best_time_shift, variance_scale, window_variance
from adcpkit.stages.watertrack.windows import SetMeans, search_windows, select_non_overlapping

__all__ = ["watertrack_events", "find_events", "MIN_HDG_SE_ENSEMBLES"]

#: Fewest ensembles of a window with a finite ``heading_correction_se`` for the event's
#: heading uncertainty ``ph_hdg_se`` (fewer: NaN, and the mean's SE is withheld).
MIN_HDG_SE_ENSEMBLES = 3

def watertrack_events(
    cruise: xr.Dataset,
    *,
    n_refs: int = EventOptions.n_refs,
    i_ref: tuple[int, int, int, int] = EventOptions.i_ref,
    up_thresh: float = EventOptions.up_thresh,
    down_thresh: float = EventOptions.down_thresh,
    turn_speed: float = EventOptions.turn_speed,
    turn_thresh: float = EventOptions.turn_thresh,
    dtmax: float = EventOptions.dtmax,
    min_n_fixes: int | None = EventOptions.min_n_fixes,
    steady_thresh: float | None = EventOptions.steady_thresh,
    reference_bins: tuple[int, int] = EventOptions.reference_bins,
    pg_min: float = EventOptions.pg_min,
    shift_range_s: float = EventOptions.shift_range_s,
    shift_step_s: float = EventOptions.shift_step_s,
    use_shifted_times: Literal["no", "yes"] | float = EventOptions.use_shifted_times,
    phase_prior_deg: float = EventOptions.phase_prior_deg,
    var_scale: Literal["none", "median"] | complex = EventOptions.var_scale,
    max_fix_gap_s: float | None = EventOptions.max_fix_gap_s,
    schuler_correction: Literal["auto"] | bool = EventOptions.schuler_correction,
    schuler_damping_hours: float = EventOptions.schuler_damping_hours,
    common_bins: bool = EventOptions.common_bins,
    depth_correction: bool = EventOptions.depth_correction,
    lever_arm: Literal["estimate"] | tuple[float, float] | None = EventOptions.lever_arm,
) -> xr.Dataset:
    """Find water-track calibration events and estimate A and φ for each (CODAS ``timslip``).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md), heading-corrected with
        :func:`adcpkit.core.rotation.rotate` if wanted, with ~5-min ensembles (average shorter ones
        with :func:`adcpkit.core.averaging.average_ensembles` first, pitfall 15). Not modified.
    n_refs : int, keyword-only
        Ensembles in the window, odd (default 9 as [P10]; quick_adcp uses 7).
    i_ref : (l0, l1, r0, r1), keyword-only
        0-based first/last ensemble of the before and after sets (default (1, 3, 6, 8), [P10]).
    up_thresh, down_thresh : float, keyword-only
        Speed increase (acceleration) and decrease (deceleration) across the jump that make an
        event, m/s (default 3, "about 1/2 underway speed").
    turn_speed : float, keyword-only
        Minimum before and after speed for a turn, m/s (default 2).
    turn_thresh : float, keyword-only
        Course change (relative to the water) that makes a turn, degrees (default 60).
    dtmax : float, keyword-only
        Largest spacing of ensemble ends inside a window, s (default 360).
    min_n_fixes : int, keyword-only
        Fewest ensemble-end positions in a window (default `n_refs`).
    steady_thresh : float or None, keyword-only
        Optional (not in CODAS): reject an event if the rms deviation of ``U_R`` about its set
        mean exceeds this in either set, m/s (pitfall 16: ramps spilling into the sets).
        Default None (off).
    reference_bins : (int, int), keyword-only
        Reference layer, 1-based inclusive bins (default 5–20 as [P10]).
    pg_min : float, keyword-only
        Percent-good threshold of the reference layer, percent (default 30).
    shift_range_s, shift_step_s : float, keyword-only
        Time-shift search grid ``−range..+range`` in ``step`` steps, s (default ±120 in 2.5).
    use_shifted_times : {"no", "yes"} or float, keyword-only
        Positions used in (5.1): "no" (default, as quick_adcp) at the ensemble ends; "yes" at
        the ends shifted by each event's ``dt`` (NaN estimates where no ``dt`` was found); a
        number: shifted by that many seconds.
    phase_prior_deg : float, keyword-only
        Prior phase, degrees counter-clockwise (e.g. the previous cruise's value): phases are
        kept within ±180° of it, then of their median (pitfall 9). Default 0.
    var_scale : {"median", "none"} or complex, keyword-only
        Factor z_v applied to ``U_R`` in the window variance (package docstring): "median"
        (default, adcpkit) the median ratio of the events; "none" the timslip definition
        ``Q = V + S``; or a given complex factor ``A·e^{iφ}``.
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate positions across, s (default `dtmax`).
    schuler_correction : "auto" or bool, keyword-only
        Predict each event's Schuler deflection of the gyro-only phase (``ph_schuler``, unit
        gain, package docstring "Gyro-only cruises"): "auto" (default) when the cruise carries
        no ``heading_correction`` (gyro only), True always, False never (CODAS).
    schuler_damping_hours : float, keyword-only
        e-folding time of the predicted Schuler oscillation, hours (default 1.5, method notes
        §9.3).
    common_bins : bool, keyword-only
        Average each event's before and after sets over the bins good in all their ensembles
        (default True; False: the layer of each ensemble, as CODAS;
        :mod:`~adcpkit.stages.watertrack.layer`).
    depth_correction : bool, keyword-only
        Refer each event's amplitude to the nominal reference-layer centre with the slope of A
        with depth estimated from the events' bins (default True; needs `common_bins`).
    lever_arm : "estimate", (float, float) or None, keyword-only
        Lever arm of the transducer from the GPS antenna (starboard, forward; m) in the events'
        GPS jumps (:mod:`~adcpkit.stages.watertrack.lever`): "estimate" (default) from the
        events, a pair when known (fixes not yet translated), None not at all (CODAS).

    Returns
    -------
    xarray.Dataset
        On ``event`` (time order): the 11 ``.cal`` columns (:data:`CAL_COLUMNS`: ``updn``,
        ``t`` (dday), ``nabs``, ``nfix``, ``du``, ``dv`` (m/s), ``var``, ``mvar`` ((m/s)²),
        ``dt`` (s), ``amp``, ``ph`` (degrees counter-clockwise)), ``du_gps``, ``dv_gps``,
        ``speed_before``, ``speed_after``, ``course_change``, ``source_max``, ``i_start``,
        window times, ``ph_hdg_se`` and ``n_hdg_se`` (heading uncertainty), ``ph_schuler``
        (degrees; 0 when the correction is off) and a ``time`` coordinate (the middle fix).
        The parameters are in attrs (``schuler_correction`` 1/0: whether :func:`edit_points`'
        statistics remove ``K·ph_schuler``). Empty (length 0) when no event is found.
    """
    return find_events(cruise, options_from(EventOptions, locals()))


def find_events(cruise: xr.Dataset, options: EventOptions, *, warn_short: bool = True) -> xr.Dataset:
    """:func:`watertrack_events` with its options as one object.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset with ~5-min ensembles. Not modified.
    options : EventOptions
        Event search and estimate options.
    warn_short : bool, keyword-only
        Warn when the ensembles are short for the window (pitfall 15; default True; the
        ``average_seconds="auto"`` choice of :func:`watertrack_calibration` makes the check itself).
    """
    sets = options.sets
    n = int(options.n_refs)
    do_schuler = (("heading_correction" not in cruise) if options.schuler_correction == "auto"
                  else bool(options.schuler_correction))
    attrs = attrs_from_options(cruise, options, do_schuler)

    ref = reference_layer(cruise, bins=tuple(options.reference_bins), pg_min=options.pg_min)
    UR = ref["u_ship_water"].values + 1j * ref["v_ship_water"].values
    t_ns = cruise["time"].values.astype("datetime64[ns]").astype("int64")
    t0_ns = int(t_ns[0]) if t_ns.size else 0
    t = (t_ns - t0_ns) / 1e9
    length = (t_ns - cruise["time_start"].values.astype("datetime64[ns]").astype("int64")) / 1e9
    if t.size - n + 1 <= 0:
        return empty_events(attrs)
    if warn_short and np.nanmedian(length) < 0.8 * (options.dtmax - 60.0):
        warnings.warn(f"median ensemble length {np.nanmedian(length):.0f} s is short for the water-track "
                      f"window (dtmax {options.dtmax:g} s assumes 5-min ensembles); average first with "
                      "adcpkit.core.averaging.average_ensembles(cruise, 300) (pitfall 15)",
                      CalibrationQualityWarning, stacklevel=3)  # the caller of the public function

    positions = FixPositions(fixes_from_cruise(cruise), t0_ns, options.fix_gap_s)
    lon_e, lat_e = positions(t)
    fix_ok = np.isfinite(lon_e) & np.isfinite(lat_e)
    windows = search_windows(t, UR, length, fix_ok, SetMeans(UR, length, np.isfinite(UR)), options)
    K = select_non_overlapping(windows.candidate, n)
    if K.size == 0:
        return empty_events(attrs)

    idx = K[:, None] + np.arange(n)                     # (n_ev, n)
    l0, l1, r0, r1 = sets
    layer = event_layers(cruise, length, idx[:, l0:l1 + 1], idx[:, r0:r1 + 1], options)
    dU_R = windows.after[K] - windows.before[K] if layer is None else layer["dU"]
    estimates, z_var = estimate_events(positions, t[idx], UR[idx], dU_R, options)
    if layer is not None:
        attrs.update(layer["attrs"])
    attrs["var_scale_amplitude"] = float(abs(z_var))
    attrs["var_scale_phase_deg"] = float(np.rad2deg(np.angle(z_var)))
    heading = heading_columns(cruise, idx)
    ph_schuler = np.zeros(K.size)
    if do_schuler:
        ph_schuler = schuler_phase(cruise, UR, length, K, sets, dU_R, underway_speed=options.turn_speed,
                                   damping_hours=options.schuler_damping_hours)
    g = lever_regressor(heading_at_ends(cruise), t, (K + l0 - 1, K + l1), (K + r0 - 1, K + r1))
    lever, lever_attrs = lever_correction(estimates, dU_R, g, options, ph_schuler if do_schuler else None)
    estimates.update(lever)
    attrs.update(lever_attrs)

    mid = idx[:, (n - 1) // 2]
    times = cruise["time"].values
    columns = {
        "updn": windows.updn[K],
        "t": dday_from_time(times[mid], int(cruise.attrs["yearbase"])),
        "nabs": windows.nabs[K].astype(np.int64),
        "nfix": windows.nfix[K].astype(np.int64),
        "du": dU_R.real,
        "dv": dU_R.imag,
        **estimates,
        "speed_before": windows.speed_before[K],
        "speed_after": windows.speed_after[K],
        "course_change": windows.course_change[K],
        "source_max": heading["source_max"],
        "ph_hdg_se": heading["ph_hdg_se"],
        "n_hdg_se": heading["n_hdg_se"],
        "ph_schuler": ph_schuler,
        "lever_gu": g.real,
        "lever_gv": g.imag,
        "layer_depth": np.full(K.size, np.nan) if layer is None else layer["depth"],
        "depth_factor": np.ones(K.size) if layer is None else layer["factor"],
        "hdg_gap": heading["hdg_gap"].astype(np.int64),
        "i_start": K,
        "time_start_window": times[idx[:, 0]],
        "time_end_window": times[idx[:, -1]],
    }
    ev = xr.Dataset({name: ("event", values) for name, values in columns.items()},
                    coords={"event": np.arange(K.size), "time": ("event", times[mid])})
    for name in ev.data_vars:
        ev[name].attrs = dict(EVENT_ATTRS[name])
    ev["time"].attrs = {"long_name": "end time of the middle ensemble of the window (UTC)"}
    ev.attrs = attrs
    return ev


def attrs_from_options(cruise: xr.Dataset, options: EventOptions, do_schuler: bool) -> dict:
    """The attrs of an events Dataset: the cruise's id and yearbase and the options."""
    o = options
    attrs = {
        "title": "water-track calibration points (CODAS timslip .cal columns)",
        "Conventions": CONVENTIONS,
        "cruise_id": str(cruise.attrs.get("cruise_id", "")),
        "yearbase": int(cruise.attrs["yearbase"]),
        "n_refs": int(o.n_refs), "i_ref": np.array(o.sets, np.int64),
        "up_thresh": float(o.up_thresh), "down_thresh": float(o.down_thresh),
        "turn_speed": float(o.turn_speed), "turn_thresh": float(o.turn_thresh),
        "dtmax": float(o.dtmax), "min_n_fixes": o.fixes_needed,
        "steady_thresh": float("nan") if o.steady_thresh is None else float(o.steady_thresh),
        "reference_bins": f"{o.reference_bins[0]}-{o.reference_bins[1]}", "pg_min": float(o.pg_min),
        "shift_range_s": float(o.shift_range_s), "shift_step_s": float(o.shift_step_s),
        "use_shifted_times": str(o.use_shifted_times), "phase_prior_deg": float(o.phase_prior_deg),
        "max_fix_gap_s": o.fix_gap_s,
        "dt_sign": "fix minus PC: fix positions evaluated at t_ADCP + dt",
    }
    attrs.update(schuler_correction=int(do_schuler), schuler_damping_hours=float(o.schuler_damping_hours),
                 schuler_period_s=SCHULER_PERIOD_S, schuler_gain_prior=np.array(SCHULER_GAIN_PRIOR))
    return attrs


def estimate_events(positions: FixPositions, tw: np.ndarray, UR_w: np.ndarray, dU_R: np.ndarray,
                    options: EventOptions) -> tuple[dict, complex]:
    """The time shift, variances, GPS jump, amplitude and phase of every event (§5.5, §5.6).

    Parameters
    ----------
    positions : FixPositions
        Fix positions.
    tw : numpy.ndarray
        Ensemble-end times of each event's window (event, window index), s.
    UR_w : numpy.ndarray of complex
        ``U_R`` on the same (event, window index), m/s.
    dU_R : numpy.ndarray of complex
        ``ΔU_R`` of each event, m/s.
    options : EventOptions
        Sets, shift grid, ``use_shifted_times``, ``phase_prior_deg``, ``var_scale``.

    Returns
    -------
    columns : dict
        ``var``, ``mvar`` ((m/s)²), ``dt`` (s), ``amp``, ``ph`` (degrees counter-clockwise),
        ``du_gps``, ``dv_gps`` (m/s), in that order.
    z_var : complex
        The variance scale z_v (:func:`~adcpkit.stages.watertrack.timeshift.variance_scale`).
    """
    l0, l1, r0, r1 = options.sets
    prior = options.phase_prior_deg
    z_var = variance_scale(options.var_scale, positions, tw, (l0, l1, r0, r1), dU_R, prior)
    URs_w = z_var * UR_w
    var0 = window_variance(positions, tw, URs_w, np.zeros((tw.shape[0], 1)))[:, 0]
    vmin, dt_best = best_time_shift(positions, tw, URs_w, options.shift_range_s, options.shift_step_s)

    use = options.use_shifted_times
    if use == "no":
        d_est = np.zeros(tw.shape[0])
    elif use == "yes":
        d_est = dt_best
    else:
        d_est = np.full(tw.shape[0], float(use))
    dU_G = ground_velocity_of_set(positions, tw, r0, r1, d_est) - ground_velocity_of_set(positions, tw, l0, l1, d_est)
    return {"var": var0, "mvar": vmin, "dt": dt_best, **ratio_columns(dU_G, dU_R, prior)}, z_var


def ratio_columns(dU_G: np.ndarray, dU_R: np.ndarray, prior: float) -> dict:
    """``amp``, ``ph`` (degrees counter-clockwise, within ±180° of `prior`, then of their median)
    of ``z = ΔU_GPS/ΔU_R`` (5.1), and ``du_gps``, ``dv_gps`` (m/s)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        z = dU_G / dU_R
    ph = prior + wrap_deg(np.rad2deg(np.angle(z)) - prior)
    if np.isfinite(ph).any():
        med = np.nanmedian(ph)
        ph = med + wrap_deg(ph - med)
    return {"amp": np.abs(z), "ph": ph, "du_gps": dU_G.real, "dv_gps": dU_G.imag}


def event_layers(cruise: xr.Dataset, length: np.ndarray, before: np.ndarray, after: np.ndarray,
                 options: EventOptions) -> dict | None:
    """The events' jumps over their common bins, referred to the nominal layer centre
    (:mod:`~adcpkit.stages.watertrack.layer`); None without ``common_bins`` (the CODAS layer,
    whose depth is not tracked, so no depth correction either).

    Parameters
    ----------
    cruise : xarray.Dataset
        The cruise.
    length : numpy.ndarray
        Ensemble lengths, s.
    before, after : numpy.ndarray of int
        Ensemble indices of each event's before and after sets (event, set member).
    options : EventOptions
        ``reference_bins``, ``pg_min``, ``common_bins``, ``depth_correction``.

    Returns
    -------
    dict
        ``dU`` (complex m/s, divided by the depth factor), ``depth`` (mean depth of the bins
        used, m), ``factor`` (``1 + ŝ·(z_ref − z̄_i)/100``) and the ``attrs`` to record.
    """
    if not options.common_bins:
        return None
    Ub, depth = layer_bins(cruise, tuple(options.reference_bins), options.pg_min)
    dU, dU_bins, common = common_layer_jumps(Ub, length, before, after)
    with np.errstate(invalid="ignore", divide="ignore"):
        z_bar = np.where(common, depth[None, :], 0.0).sum(axis=1) / common.sum(axis=1)
    z_ref = float(depth.mean())
    slope, slope_se = (amplitude_depth_slope(dU_bins, dU, depth, np.isfinite(dU))
                       if options.depth_correction else (np.nan, np.nan))
    factor = np.ones(dU.size)
    if np.isfinite(slope):
        factor = 1.0 + slope * (z_ref - z_bar) / 100.0
    attrs = {"reference_depth_m": z_ref, "common_bins": int(bool(options.common_bins)),
             "depth_correction": int(bool(options.depth_correction)),
             "amplitude_depth_slope_per_100m": float(slope), "amplitude_depth_slope_se_per_100m": float(slope_se)}
    return {"dU": dU / factor, "depth": z_bar, "factor": factor, "attrs": attrs}


def lever_correction(estimates: dict, dU_R: np.ndarray, g: np.ndarray, options: EventOptions,
                     schuler_deg: np.ndarray | None = None) -> tuple[dict, dict]:
    """The events' GPS jumps moved from the antenna to the transducer by the lever arm
    (:mod:`~adcpkit.stages.watertrack.lever`): the new ``amp``, ``ph``, ``du_gps``, ``dv_gps`` and
    the attrs recording r (m) and its covariance (m²; zero when given, NaN when not corrected).

    Parameters
    ----------
    estimates : dict
        The event columns of :func:`estimate_events` (antenna jumps).
    dU_R : numpy.ndarray of complex
        ADCP jumps, m/s.
    g : numpy.ndarray of complex
        The lever regressor of each event, s⁻¹.
    options : EventOptions
        ``lever_arm`` ("estimate", (starboard_m, forward_m) or None) and ``phase_prior_deg``.
    schuler_deg : numpy.ndarray, optional
        Gyro-only cruises: the events' unit-gain Schuler deflections (degrees), fitted jointly.
    """
    spec = options.lever_arm
    if spec is None:
        nan = float("nan")
        return {}, {"lever_arm": "none", "lever_arm_starboard_m": nan, "lever_arm_forward_m": nan,
                    "lever_arm_cov_m2": np.full(4, nan)}
    dG = estimates["du_gps"] + 1j * estimates["dv_gps"]
    if isinstance(spec, str):
        ok = np.isfinite(dG) & np.isfinite(dU_R) & np.isfinite(g)
        def fit(sel):
            return fit_lever_arm(dG[sel], dU_R[sel], g[sel], schuler_prior=SCHULER_GAIN_PRIOR,
                                 schuler_deg=None if schuler_deg is None else schuler_deg[sel])

        r, cov = fit(ok)
        # one pass against gross outliers: events off by more than 4 robust sd
        with np.errstate(invalid="ignore", divide="ignore"):
            zres = (dG + g * r) / dU_R
        dev = np.abs(zres - np.nanmedian(zres.real) - 1j * np.nanmedian(zres.imag))
        mad = 1.4826 * np.nanmedian(dev) if np.isfinite(dev).any() else np.nan
        if np.isfinite(mad) and mad > 0:
            ok &= dev < 4 * mad
            r, cov = fit(ok)
        chi2 = float(np.array([r.real, r.imag]) @ np.linalg.solve(cov, np.array([r.real, r.imag])))
        how = f"estimated from the events (chi2 {chi2:.1f})"
        if not chi2 > LEVER_ARM_CHI2:
            r, cov = 0j, np.zeros((2, 2))
            how = f"not significant (chi2 {chi2:.1f} <= {LEVER_ARM_CHI2:g}): not applied"
    else:
        r, cov = complex(spec[0], spec[1]), np.zeros((2, 2))
        how = "given"
    columns = ratio_columns(dG + np.where(np.isfinite(g), g, 0) * r, dU_R, options.phase_prior_deg)
    return columns, {"lever_arm": how, "lever_arm_starboard_m": float(r.real),
                     "lever_arm_forward_m": float(r.imag), "lever_arm_cov_m2": np.asarray(cov, float).ravel()}


def heading_columns(cruise: xr.Dataset, idx: np.ndarray) -> dict:
    """The heading-correction columns of the events whose windows are the ensembles `idx`
    (event, window index): ``source_max``, ``ph_hdg_se`` (degrees), ``n_hdg_se``, ``hdg_gap``.

    ``source_max`` is −1 and ``hdg_gap`` −1 without ``heading_correction_source``; ``ph_hdg_se``
    is 0 without ``heading_correction_se`` and NaN where fewer than
    :data:`MIN_HDG_SE_ENSEMBLES` ensembles of the window carry one.
    """
    n_ev, n = idx.shape
    if "heading_correction_source" in cruise:
        src = cruise["heading_correction_source"].values.astype(np.int64)
        source_max = src[idx].max(axis=1).astype(np.int8)
    else:
        source_max = np.full(n_ev, -1, np.int8)
    ph_hdg_se = np.zeros(n_ev)
    n_hdg_se = np.zeros(n_ev, np.int64)
    hdg_gap = np.full(n_ev, -1, np.int64)
    if "heading_correction_se" in cruise:
        hse = cruise["heading_correction_se"].values.astype(float)[idx]
        n_hdg_se = np.isfinite(hse).sum(axis=1).astype(np.int64)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_hse = np.where(n_hdg_se > 0, np.nansum(hse, axis=1) / np.maximum(n_hdg_se, 1), np.nan)
        # too few ensembles with a heading uncertainty: none is given for the point
        ph_hdg_se = np.where(n_hdg_se >= min(MIN_HDG_SE_ENSEMBLES, n), mean_hse, np.nan)
    if "heading_correction_source" in cruise:
        filled = src > 0
        run_id = np.where(filled, np.cumsum(filled & ~np.r_[False, filled[:-1]]) - 1, -1)
        hdg_gap = run_id[idx].max(axis=1) if n_ev else hdg_gap
    return {"source_max": source_max, "ph_hdg_se": ph_hdg_se, "n_hdg_se": n_hdg_se, "hdg_gap": hdg_gap}
