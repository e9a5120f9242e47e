"""Re-averaging of ensembles to a longer ensemble length (method notes §5.9, pitfall 15).

Entry point: :func:`average_ensembles`. The water-track recipe of [P10] (9 ensembles, sets
1:3 and 6:8, ``dtmax`` 360 s) assumes 5-min ensembles; with the 1-min ensembles recorded inside
bottom-track runs the before/after sets last 3 min and the GPS noise of the set velocities grows
five-fold. Average such ensembles to 300 s before the water-track calibration.

Rules (written once)
--------------------
- Ensembles at least ``seconds − tolerance_s`` long are kept exactly as they are.
- Shorter ensembles that follow each other without a gap (``time_start[k] == time[k−1]``
  within ``tolerance_s``) form a run; inside a run, ensemble k joins block
  ``floor((c_k + tolerance_s) / seconds)`` where ``c_k`` is the summed length of the run's
  ensembles before k. A block therefore starts at the first ensemble that begins at or after a
  multiple of ``seconds`` from the run start; the last block of a run may be shorter
  ([ASSUMPTION]: kept as a short ensemble rather than merged into its neighbour, so that no
  ensemble grows beyond ``seconds``).
- Velocities (``u``, ``v`` per bin, ``bt_u``, ``bt_v``) and other float variables on ``time``:
  NaN-aware means weighted by ensemble length; a velocity with one component missing is missing
  in both (:func:`adcpkit.core.missing.uv_missing`), so u and v average the same ensembles. Percent good: length-weighted mean.
  ``heading``: length-weighted circular mean. ``heading_attitude``: NaN-aware circular mean,
  NaN unless at least ``min_valid_fraction`` of the block's length has a value.
  Integer flags (e.g. ``heading_correction_source``): the maximum (worst source).
- ``time``/``lon``/``lat`` of the new ensemble are those of its last member (the end),
  ``time_start``/``lon_start``/``lat_start`` those of its first member (the start).
- Variables without a ``time`` dimension (fixes, attitude stream, depth) are kept unchanged.
- Per-ensemble cells (``depth`` on (time, depth_cell), adaptive river files): a run also ends
  where the cells change, so that bin k of a block is one cell at one depth; ``depth`` is the
  block's (its last member's).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.core.missing import uv_missing
from adcpkit.core.schema import append_history, with_dday
from adcpkit.core.timeutil import ns_from_time

__all__ = ["average_ensembles", "ensemble_groups"]

_CIRCULAR = ("heading", "heading_attitude")
_START_VARS = ("time_start", "lon_start", "lat_start")
_END_VARS = ("lon", "lat", "depth")  # depth on time: the cells, the same throughout a block
_VELOCITY_PAIRS = (("u", "v"), ("bt_u", "bt_v"))


def ensemble_groups(cruise: xr.Dataset, seconds: float = 300.0, *,
                    tolerance_s: float = 1.0) -> np.ndarray:
    """Group number of every ensemble for :func:`average_ensembles` (module docstring rules).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md).
    seconds : float
        Target ensemble length, s.
    tolerance_s : float, keyword-only
        Slack on lengths and on contiguity, s (default 1).

    Returns
    -------
    numpy.ndarray of int64
        Non-decreasing group index per ensemble, 0, 1, 2, ...
    """
    if not np.isfinite(seconds) or seconds <= 0:
        raise ValueError(f"seconds must be a positive number of seconds; found {seconds!r}")
    t_end = ns_from_time(cruise["time"].values)
    t_start = ns_from_time(cruise["time_start"].values)
    n = t_end.size
    if n == 0:
        return np.zeros(0, np.int64)
    length = (t_end - t_start) / 1e9
    short = length < seconds - tolerance_s
    contiguous = np.zeros(n, bool)
    contiguous[1:] = np.abs(t_start[1:] - t_end[:-1]) <= tolerance_s * 1e9
    prev_short = np.r_[False, short[:-1]]
    new_run = ~(short & prev_short & contiguous & _same_cells_as_previous(cruise))
    run = np.cumsum(new_run) - 1
    before = np.cumsum(length) - length            # summed length of all ensembles before k
    offset = before - before[np.flatnonzero(new_run)][run]
    block = np.floor((offset + tolerance_s) / seconds)
    new_group = new_run.copy()
    new_group[1:] |= block[1:] != block[:-1]
    return np.cumsum(new_group) - 1


def _same_cells_as_previous(cruise: xr.Dataset) -> np.ndarray:
    """True where an ensemble has the cells of the one before (always, on a fixed grid)."""
    depth = cruise["depth"].values
    n = cruise.sizes["time"]
    if depth.ndim == 1:
        return np.ones(n, bool)
    d = depth.astype(float)
    same = np.all((d[1:] == d[:-1]) | (np.isnan(d[1:]) & np.isnan(d[:-1])), axis=1)
    return np.r_[False, same]


def average_ensembles(cruise: xr.Dataset, seconds: float = 300.0, *, tolerance_s: float = 1.0,
                      min_valid_fraction: float = 0.5) -> xr.Dataset:
    """Average short ensembles to `seconds`-long ensembles; return a new cruise Dataset.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md); not modified. Rotated cruises are fine: the
        accumulated ``heading_correction`` is averaged (length-weighted) and
        ``heading_correction_source`` takes the maximum (worst) flag of the block.
    seconds : float
        Target ensemble length, s (default 300: the 5-min ensembles of the [P10] water-track
        recipe).
    tolerance_s : float, keyword-only
        Slack on lengths and on contiguity, s (default 1).
    min_valid_fraction : float, keyword-only
        ``heading_attitude`` of a block is NaN unless this share of its length has a value
        (default 0.5, as the simulator's ensemble rule).

    Returns
    -------
    xarray.Dataset
        The averaged cruise: same variables, attrs kept (``ensemble_seconds`` raised to
        `seconds` if it was shorter), a ``history`` line added, ``dday`` recomputed.
        Ensembles already at least `seconds` long are copied bit for bit.
    """
    group = ensemble_groups(cruise, seconds, tolerance_s=tolerance_s)
    n = group.size
    if n == 0:
        return cruise.copy()
    first = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    last = np.r_[first[1:] - 1, n - 1]
    size = last - first + 1
    single = size == 1
    length = (ns_from_time(cruise["time"].values) - ns_from_time(cruise["time_start"].values)) / 1e9

    out = cruise.isel(time=last)
    values = _velocities_missing_in_both(cruise)
    averaged = {}  # one update of `out` at the end: each Dataset.__setitem__ is a merge
    for name, var in cruise.data_vars.items():
        if "time" not in var.dims or name in _END_VARS:
            continue  # positions at the ensemble end: the last member, already selected
        axis = var.dims.index("time")
        x = np.moveaxis(values.get(name, var.values), axis, 0)
        if name in _START_VARS:
            data = x[first]
        elif not np.issubdtype(var.dtype, np.number) and var.dtype != bool:
            continue  # end-of-ensemble times and the like: the last member, already selected
        elif name in _CIRCULAR:
            frac = min_valid_fraction if name == "heading_attitude" else 0.0
            data = _circular_mean(x, length, first, frac)
        elif var.dtype == bool:
            data = np.logical_or.reduceat(x, first, axis=0)
        elif np.issubdtype(var.dtype, np.integer) and name != "pg":
            data = np.maximum.reduceat(x, first, axis=0)
        else:
            data = _weighted_mean(x, length, first)
            if np.issubdtype(var.dtype, np.integer):
                data = np.round(data)
        data = np.asarray(data).astype(var.dtype)
        data[single] = x[last[single]]  # ensembles kept as they are, bit for bit
        averaged[name] = xr.Variable(var.dims, np.moveaxis(data, 0, axis), dict(var.attrs),
                                     encoding=dict(var.encoding))
    out.update(averaged)
    out.attrs = dict(cruise.attrs)
    nominal = float(cruise.attrs.get("ensemble_seconds", seconds))
    if nominal < seconds:
        out.attrs["ensemble_seconds"] = float(seconds)
    if "dday" in cruise.coords and "yearbase" in cruise.attrs:
        out = with_dday(out)
    n_merged = int((~single).sum())
    return append_history(out, f"adcpkit.core.averaging.average_ensembles(seconds={seconds!r}): "
                               f"{n} -> {first.size} ensembles ({n_merged} averaged blocks)")


def _velocities_missing_in_both(cruise: xr.Dataset) -> dict[str, np.ndarray]:
    """The values of the velocity pairs (``u``/``v``, ``bt_u``/``bt_v``) with NaN in both parts
    where either is missing, so that the east and north means average the same ensembles."""
    out = {}
    for un, vn in _VELOCITY_PAIRS:
        if un in cruise and vn in cruise and cruise[un].dims == cruise[vn].dims:
            out[un], out[vn] = uv_missing(cruise[un].values, cruise[vn].values)
    return out


def _weighted_mean(x: np.ndarray, length: np.ndarray, first: np.ndarray) -> np.ndarray:
    x = x.astype(float)
    w = length.reshape((-1,) + (1,) * (x.ndim - 1))
    ok = np.isfinite(x)
    num = np.add.reduceat(np.where(ok, x * w, 0.0), first, axis=0)
    den = np.add.reduceat(np.where(ok, w, 0.0) * np.ones_like(x), first, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = num / den
    mean[den == 0] = np.nan
    return mean


def _circular_mean(x: np.ndarray, length: np.ndarray, first: np.ndarray,
                   min_fraction: float) -> np.ndarray:
    h = np.deg2rad(x.astype(float))
    ok = np.isfinite(h)
    w = np.where(ok, length, 0.0)
    s = np.add.reduceat(np.where(ok, w * np.sin(h), 0.0), first)
    c = np.add.reduceat(np.where(ok, w * np.cos(h), 0.0), first)
    valid = np.add.reduceat(w, first)
    total = np.add.reduceat(length, first)
    mean = np.rad2deg(np.arctan2(s, c)) % 360.0
    mean[(valid <= 0) | (valid < min_fraction * total)] = np.nan
    return mean
