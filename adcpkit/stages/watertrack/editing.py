"""The ``adcpcal``/``Wtplot`` editing of water-track points (method notes §5.7): single pass,
medians over the NaN-free rows, strict inequalities combined with AND, event types pooled.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.stages.watertrack.options import EditOptions, options_from

__all__ = ["edit_points", "edit_mask"]


def edit_points(events: xr.Dataset, *, clip_amp: float = EditOptions.clip_amp, clip_ph: float = EditOptions.clip_ph,
                clip_var: float = EditOptions.clip_var, clip_dt: float = EditOptions.clip_dt,
                clip_u: tuple[float, float] = EditOptions.clip_u,
                clip_v: tuple[float, float] = EditOptions.clip_v) -> np.ndarray:
    """The ``adcpcal``/``Wtplot`` editing mask: True for the points kept (method notes §5.7).

    Single pass, medians over the NaN-free rows, strict inequalities combined with AND, event
    types pooled. Fewer than 2 NaN-free rows keep nothing.

    Parameters
    ----------
    events : xarray.Dataset
        From :func:`watertrack_events`.
    clip_amp : float, keyword-only
        Half-width about the median amplitude (default 0.04).
    clip_ph : float, keyword-only
        Half-width about the median phase, degrees (default 3).
    clip_var : float, keyword-only
        Upper bound of ``mvar``, (m/s)² (default 0.05 as pycurrents; [P10] used 0.07).
    clip_dt : float, keyword-only
        Half-width about the median ``dt``, s (default 60).
    clip_u, clip_v : (float, float), keyword-only
        Open bounds of ``du`` and ``dv``, m/s (default ±100: a no-op).

    Returns
    -------
    numpy.ndarray of bool, one per event
    """
    return edit_mask(events, options_from(EditOptions, locals()))


def edit_mask(events: xr.Dataset, options: EditOptions) -> np.ndarray:
    """:func:`edit_points` with its thresholds as one object: True for the points kept.

    Parameters
    ----------
    events : xarray.Dataset
        Points with ``du``, ``dv``, ``amp``, ``ph``, ``dt``, ``mvar`` on ``event``.
    options : EditOptions
        Editing thresholds.
    """
    o = options
    du, dv = events["du"].values, events["dv"].values
    amp, ph = events["amp"].values, events["ph"].values
    dt, mvar = events["dt"].values, events["mvar"].values
    valid = np.isfinite(du) & np.isfinite(dv) & np.isfinite(amp) & np.isfinite(ph)
    keep = np.zeros(valid.size, bool)
    if valid.sum() < 2:
        return keep
    med_amp, med_ph, med_dt = (np.median(x[valid]) for x in (amp, ph, dt))
    with np.errstate(invalid="ignore"):
        keep = (valid & (np.abs(amp - med_amp) < o.clip_amp) & (np.abs(ph - med_ph) < o.clip_ph)
                & (mvar < o.clip_var) & (np.abs(dt - med_dt) < o.clip_dt)
                & (du > o.clip_u[0]) & (du < o.clip_u[1]) & (dv > o.clip_v[0]) & (dv < o.clip_v[1]))
    return keep
