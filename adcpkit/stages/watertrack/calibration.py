"""The water-track calibration of a cruise in one call: re-averaging to 5-min ensembles
(pitfall 15), events, editing and statistics (method notes §5).
"""

from __future__ import annotations

from typing import Literal

import xarray as xr

from adcpkit.core.averaging import average_ensembles
from adcpkit.exceptions import InsufficientDataError
from adcpkit.stages.watertrack.events import find_events
from adcpkit.stages.watertrack.options import EditOptions, EventOptions, options_from
from adcpkit.stages.watertrack.result import WaterTrackResult
from adcpkit.stages.watertrack.statistics import summarise

__all__ = ["watertrack_calibration"]


def watertrack_calibration(
    cruise: xr.Dataset,
    *,
    average_seconds: float | None = 300.0,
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
) -> WaterTrackResult:
    """Water-track calibration of a cruise: events, editing and statistics (method notes §5).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset, normally heading-corrected (:func:`adcpkit.core.rotation.rotate` with a
        heading correction; its ``heading_correction_source`` gives the "no attitude gaps"
        subset). Not modified.
    average_seconds : float or None, keyword-only
        Average shorter ensembles to this length first (default 300 s, pitfall 15; ensembles
        already that long are kept as they are). None: use the ensembles as given.
    n_refs, i_ref, up_thresh, down_thresh, turn_speed, turn_thresh, dtmax, min_n_fixes, \
steady_thresh, reference_bins, pg_min, shift_range_s, shift_step_s, use_shifted_times, \
phase_prior_deg, var_scale, schuler_correction, schuler_damping_hours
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
    if average_seconds is not None:
        cruise = average_ensembles(cruise, average_seconds)
    options = options_from(EventOptions, arguments)
    events = find_events(cruise, options)
    if events.sizes["event"] == 0:
        raise InsufficientDataError(
            f"no water-track events in the cruise ({cruise.sizes['time']} ensembles): no window of "
            f"{n_refs} contiguous ensembles (spacing <= {dtmax:g} s) with a centred speed change > "
            f"{up_thresh:g}/{down_thresh:g} m/s or a turn > {turn_thresh:g} deg at >= {turn_speed:g} m/s; "
            "lower the thresholds or check the reference layer and fixes")
    events.attrs["average_seconds"] = float("nan") if average_seconds is None else float(average_seconds)
    result = summarise(events, options_from(EditOptions, arguments), "all points",
                       warn=source_max is None and time_range is None)
    if source_max is not None or time_range is not None:
        result = result.subset(source_max=source_max, time_range=time_range)
    return result
