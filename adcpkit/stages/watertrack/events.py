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


def find_events(cruise: xr.Dataset, options: EventOptions) -> xr.Dataset:
    """:func:`watertrack_events` with its options as one object.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset with ~5-min ensembles. Not modified.
    options : EventOptions
        Event search and estimate options.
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
    if np.nanmedian(length) < 0.8 * (options.dtmax - 60.0):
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
    dU_R = windows.after[K] - windows.before[K]
    estimates, z_var = estimate_events(positions, t[idx], UR[idx], dU_R, options)
    attrs["var_scale_amplitude"] = float(abs(z_var))
    attrs["var_scale_phase_deg"] = float(np.rad2deg(np.angle(z_var)))
    heading = heading_columns(cruise, idx)
    ph_schuler = np.zeros(K.size)
    if do_schuler:
        ph_schuler = schuler_phase(cruise, UR, length, K, sets, dU_R, underway_speed=options.turn_speed,
                                   damping_hours=options.schuler_damping_hours)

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
    with np.errstate(invalid="ignore", divide="ignore"):
        z = dU_G / dU_R
    ph = prior + wrap_deg(np.rad2deg(np.angle(z)) - prior)
    if np.isfinite(ph).any():
        med = np.nanmedian(ph)
        ph = med + wrap_deg(ph - med)
    return {"var": var0, "mvar": vmin, "dt": dt_best, "amp": np.abs(z), "ph": ph,
            "du_gps": dU_G.real, "dv_gps": dU_G.imag}, z_var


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
