"""The water-track calibration of a cruise in one call: the ensemble length (as recorded, or
re-averaged to 5 min, pitfall 15), events, editing and statistics (method notes §5).

Ensemble length (``average_seconds="auto"``, default; issue 18)
--------------------------------------------------------------
The [P10] window (9 ensembles, sets 1:3 and 6:8) was made for 5-min ensembles: its sets are
15 min long, so that SA-era GPS noise (σ_GPS ∝ 1/set length) stays small. On shorter ensembles
CODAS averages to 5 min first. That costs events where jumps come close together: on a
lawnmower survey (90° turns in pairs 20 min apart, 2-min ensembles) a 45-min window holds both
turns of a pair and loses them, while the native 18-min window keeps each turn. Which is better
depends on the GPS and ocean noise, so adcpkit asks the data: ensembles of 4 min or longer
(:data:`AUTO_NATIVE_MAX_S`) are averaged to 300 s as before; shorter ones are calibrated both as
recorded and averaged to 300 s, and the result whose standard errors are smaller (the sum of
``(SE_A/A)²`` and ``SE_φ²`` in radians²) is returned. ``events.attrs["average_seconds"]`` says
which (NaN: as recorded) and ``window_choice`` both SEs. The SEs compared are the honest ones of
:mod:`~adcpkit.stages.watertrack.statistics`; choosing the smaller of two correlated estimates of
nearly equal SEs understates the chosen one by a few per cent at most (the Monte Carlo of
``benchmarks/mc_wt_variants.py`` includes the choice).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.core.averaging import average_ensembles
from adcpkit.exceptions import InsufficientDataError
from adcpkit.stages.watertrack.events import find_events
from adcpkit.stages.watertrack.options import EditOptions, EventOptions, options_from
from adcpkit.stages.watertrack.result import WaterTrackResult
from adcpkit.stages.watertrack.statistics import summarise

__all__ = ["watertrack_calibration", "AUTO_NATIVE_MAX_S", "AUTO_AVERAGE_S"]


def watertrack_calibration(
    cruise: xr.Dataset,
    *,
    average_seconds: float | None | Literal["auto"] = "auto",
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
    clip_amp: float = EditOptions.clip_amp,
    clip_ph: float = EditOptions.clip_ph,
    clip_var: float = EditOptions.clip_var,
    clip_dt: float = EditOptions.clip_dt,
    clip_u: tuple[float, float] = EditOptions.clip_u,
    clip_v: tuple[float, float] = EditOptions.clip_v,
    source_max: int | None = None,
    time_range: tuple[float, float] | None = None,
    schuler_correction: Literal["auto"] | bool = EventOptions.schuler_correction,
    schuler_damping_hours: float = EventOptions.schuler_damping_hours,
    common_bins: bool = EventOptions.common_bins,
    depth_correction: bool = EventOptions.depth_correction,
    lever_arm: Literal["estimate"] | tuple[float, float] | None = EventOptions.lever_arm,
) -> WaterTrackResult:
    """Water-track calibration of a cruise: events, editing and statistics (method notes §5).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset, normally heading-corrected (:func:`adcpkit.core.rotation.rotate` with a
        heading correction; its ``heading_correction_source`` gives the "no attitude gaps"
        subset). Not modified.
    average_seconds : "auto", float or None, keyword-only
        "auto" (default): choose between the ensembles as recorded and 300-s averages (module
        docstring). A number: average shorter ensembles to this length first (pitfall 15;
        ensembles already that long are kept as they are). None: use the ensembles as given.
    n_refs, i_ref, up_thresh, down_thresh, turn_speed, turn_thresh, dtmax, min_n_fixes, \
steady_thresh, reference_bins, pg_min, shift_range_s, shift_step_s, use_shifted_times, \
phase_prior_deg, var_scale, schuler_correction, schuler_damping_hours, common_bins, \
depth_correction, lever_arm
        Event search and estimate, keyword-only: see :func:`watertrack_events` (defaults:
        [P10] window 9, (1, 3, 6, 8); thresholds 3 m/s, 3 m/s, 2 m/s, 60°; dtmax 360 s; the
        Schuler correction on gyro-only cruises, damping 1.5 h).
    clip_amp, clip_ph, clip_var, clip_dt, clip_u, clip_v
        Editing, keyword-only: see :func:`edit_points` (defaults 0.04, 3°, 0.05 (m/s)² —
        pycurrents; [P10] used 0.07 —, 60 s, ±100 m/s).
    source_max : int, keyword-only
        Keep only events whose worst heading-correction source is at most this before editing
        (1 = "no attitude gaps"). Default: all events.
    time_range : (float, float), keyword-only
        Keep only events with ``t0 <= t <= t1`` (decimal days) before editing.

    Returns
    -------
    WaterTrackResult
        Estimates (edited mean by default; median and pooled LS as fields), SEs, scatter,
        trends, the points with their ``edited`` mask and the CODAS text views.

    Raises
    ------
    InsufficientDataError
        When no water-track event is found, or the reference layer has no data.
    """
    arguments = dict(locals())
    options = options_from(EventOptions, arguments)
    edit = options_from(EditOptions, arguments)
    if isinstance(average_seconds, str):
        if average_seconds != "auto":
            raise ValueError(f"average_seconds must be 'auto', a number of seconds or None; found {average_seconds!r}")
        length = (cruise["time"].values - cruise["time_start"].values) / np.timedelta64(1, "s")
        short = cruise.sizes["time"] > 0 and float(np.nanmedian(length)) < AUTO_NATIVE_MAX_S
        candidates = [None, AUTO_AVERAGE_S] if short else [AUTO_AVERAGE_S]
    else:
        candidates = [average_seconds]
    tried, errors = [], []
    for seconds in candidates:
        try:
            events = _events(cruise, seconds, options, warn_short=len(candidates) == 1)
        except InsufficientDataError as err:
            errors.append(err)
            continue
        tried.append((seconds, summarise(events, edit, "all points", warn=False)))
    if not tried:
        raise errors[-1]
    seconds, result = min(tried, key=lambda item: _se_criterion(item[1]))
    if len(tried) > 1:
        result.events.attrs["window_choice"] = "; ".join(
            f"{'as recorded' if s is None else f'{s:g}-s averages'}: SE A {r.amplitude_se:.5f}, "
            f"SE phi {r.phase_se_deg:.4f} deg, {r.n_used} of {r.n_total} points" for s, r in tried)
    if result.n_used == 0 and source_max is None and time_range is None:
        result = summarise(result.events.drop_vars("edited"), edit, "all points")  # its warning
    if source_max is not None or time_range is not None:
        result = result.subset(source_max=source_max, time_range=time_range)
    return result


#: ``average_seconds="auto"``: ensembles with a median length below this (s) are also tried as
#: recorded; the averaging length of the other candidate (s).
AUTO_NATIVE_MAX_S = 240.0
AUTO_AVERAGE_S = 300.0


def _events(cruise: xr.Dataset, seconds: float | None, options: EventOptions, *, warn_short: bool) -> xr.Dataset:
    """Events of the cruise averaged to `seconds` (None: as recorded); InsufficientDataError
    when there is none."""
    if seconds is not None:
        cruise = average_ensembles(cruise, seconds)
    events = find_events(cruise, options, warn_short=warn_short)
    if events.sizes["event"] == 0:
        o = options
        raise InsufficientDataError(
            f"no water-track events in the cruise ({cruise.sizes['time']} ensembles): no window of "
            f"{o.n_refs} contiguous ensembles (spacing <= {o.dtmax:g} s) with a centred speed change > "
            f"{o.up_thresh:g}/{o.down_thresh:g} m/s or a turn > {o.turn_thresh:g} deg at >= {o.turn_speed:g} m/s; "
            "lower the thresholds or check the reference layer and fixes")
    events.attrs["average_seconds"] = float("nan") if seconds is None else float(seconds)
    return events


def _se_criterion(result: WaterTrackResult) -> float:
    """``(SE_A/A)² + SE_φ²`` (radians²) of a result; infinite without SEs."""
    q = (result.amplitude_se / result.amplitude) ** 2 + np.deg2rad(result.phase_se_deg) ** 2
    return float(q) if np.isfinite(q) else np.inf
