"""The window variance and the time-shift search of the fixes (CODAS ``timslip``, method notes
§5.6), with the adcpkit variance scale ``z_v`` (package docstring, "adcpkit deviation").

``Q_k(δ) = V_k(δ) − z_v·U_R,k`` (k = 1..n−1) with ``V_k(δ)`` the ship velocity over ground from
positions interpolated at ``t + δ``; ``var(δ) = mean_k |Q_k − Q̄|²`` ((m/s)², u and v summed).
"""

from __future__ import annotations

import numpy as np

from adcpkit.stages.watertrack.gps import FixPositions, ground_velocity_of_set, velocity_between

__all__ = ["variance_scale", "window_variance", "best_time_shift"]


def variance_scale(var_scale, positions: FixPositions, tw: np.ndarray, sets: tuple[int, int, int, int],
                   dU_R: np.ndarray, phase_prior_deg: float) -> complex:
    """The factor ``z_v`` applied to ``U_R`` in the window variance.

    Parameters
    ----------
    var_scale : {"median", "none"} or complex
        "median": the median amplitude and phase (about `phase_prior_deg`) of the unshifted
        ratios ``ΔU_GPS / ΔU_R`` of all events (1 when none is finite); "none": 1 (timslip);
        a number: that factor.
    positions : FixPositions
        Fix positions.
    tw : numpy.ndarray
        Ensemble-end times of each event's window (event, window index), s.
    sets : (l0, l1, r0, r1)
        Before and after sets, 0-based window indices.
    dU_R : numpy.ndarray of complex
        ``ΔU_R`` of each event, m/s.
    phase_prior_deg : float
        Prior phase, degrees counter-clockwise.
    """
    l0, l1, r0, r1 = sets
    if isinstance(var_scale, str):
        if var_scale == "none":
            return 1.0 + 0j
        if var_scale == "median":
            with np.errstate(invalid="ignore", divide="ignore"):
                dU_G0 = (ground_velocity_of_set(positions, tw, r0, r1, 0.0)
                         - ground_velocity_of_set(positions, tw, l0, l1, 0.0))
                z0 = dU_G0 / dU_R
            z0 = z0[np.isfinite(z0)]
            if z0.size:
                arg0 = np.deg2rad(phase_prior_deg) + np.angle(z0 * np.exp(-1j * np.deg2rad(phase_prior_deg)))
                return np.median(np.abs(z0)) * np.exp(1j * np.median(arg0))
            return 1.0 + 0j
        raise ValueError(f"var_scale must be 'none', 'median' or a complex factor; found {var_scale!r}")
    return complex(var_scale)


def window_variance(positions: FixPositions, tw: np.ndarray, URs_w: np.ndarray, delta) -> np.ndarray:
    """``var(δ)`` of every event, (m/s)²; NaN with fewer than 2 finite ``Q_k``.

    Parameters
    ----------
    positions : FixPositions
        Fix positions.
    tw : numpy.ndarray
        Ensemble-end times of each event's window (event, window index), s.
    URs_w : numpy.ndarray of complex
        ``z_v·U_R`` on the same (event, window index), m/s.
    delta : array-like
        Time shifts δ of the fixes, s, broadcast against (event, m): the result is (event, m).
    """
    d = np.asarray(delta, dtype=float)
    d = d.reshape(d.shape[0], -1) if d.ndim else d.reshape(1, 1)
    lon, lat = positions(tw[:, :, None] + d[:, None, :])          # (n_ev, n, m)
    dtk = (tw[:, 1:] - tw[:, :-1])[:, :, None]
    V = velocity_between(lon[:, :-1], lat[:, :-1], lon[:, 1:], lat[:, 1:], dtk)
    Q = V - URs_w[:, 1:, None]
    ok = np.isfinite(Q)
    cnt = ok.sum(axis=1)
    Qz = np.where(ok, Q, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        Qm = Qz.sum(axis=1) / cnt
        v = np.where(ok, np.abs(Q - Qm[:, None, :]) ** 2, 0.0).sum(axis=1) / cnt
    return np.where(cnt >= 2, v, np.nan)


def best_time_shift(positions: FixPositions, tw: np.ndarray, URs_w: np.ndarray, shift_range_s: float,
                    shift_step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(mvar, dt)`` of every event: the minimum of ``var(δ)`` ((m/s)²) and its argument (s).

    All events and shifts of the grid ``−shift_range_s..+shift_range_s`` in ``shift_step_s``
    steps are evaluated at once; the minimum is refined by a parabola through the three grid
    values around it (kept only if it lowers the variance). NaN where no shift gives a variance.
    Arguments as :func:`window_variance`; `shift_range_s`, `shift_step_s` in s.
    """
    n_ev = tw.shape[0]
    grid = np.arange(-shift_range_s, shift_range_s + 0.5 * shift_step_s, shift_step_s)
    vg = window_variance(positions, tw, URs_w, np.broadcast_to(grid, (n_ev, grid.size)))
    vg_search = np.where(np.isfinite(vg), vg, np.inf)
    ig = vg_search.argmin(axis=1)
    found = np.isfinite(vg_search[np.arange(n_ev), ig])
    vmin = np.where(found, vg[np.arange(n_ev), ig], np.nan)
    dt_best = np.where(found, grid[ig], np.nan)
    inner = found & (ig > 0) & (ig < grid.size - 1)
    il, ir = np.clip(ig - 1, 0, grid.size - 1), np.clip(ig + 1, 0, grid.size - 1)
    vl, vr, vc = vg[np.arange(n_ev), il], vg[np.arange(n_ev), ir], vmin
    denom = vl - 2 * vc + vr
    with np.errstate(invalid="ignore", divide="ignore"):
        off = np.where(inner & (denom > 0), 0.5 * (vl - vr) / denom, 0.0)
    off = np.clip(np.nan_to_num(off), -1.0, 1.0) * shift_step_s
    if np.any(off != 0):
        v_ref = window_variance(positions, tw, URs_w, np.where(found, dt_best + off, 0.0)[:, None])[:, 0]
        better = (off != 0) & np.isfinite(v_ref) & (v_ref < vmin)
        dt_best = np.where(better, dt_best + off, dt_best)
        vmin = np.where(better, v_ref, vmin)
    return vmin, dt_best
