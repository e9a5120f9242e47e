"""The reference layer of each event: the bins it keeps in both sets, and the depth of A (issue 18).

Common bins
-----------
The reference-layer mean ``S_k`` averages the bins of layer that are good in ensemble k
(:func:`adcpkit.core.reflayer.reference_layer`). Where bins drop out (the side-lobe cut over a
slope, range lost underway) the layer's depth changes from ensemble to ensemble, and an event
whose before and after sets average different bins sees the ocean shear and the depth dependence
of A across that depth change as a velocity jump the GPS does not see: ``ΔS`` gains
``shear·Δz̄`` (1e-3 s⁻¹ × 16 m = 0.016 m/s, 0.2 % of an 8.5 m/s turn), the same for every event
of a survey that runs up or down a slope. [DERIVED] Each event therefore uses the **bins good in
every ensemble of both its sets**: the before and after means then average the same water
column, and the shear cancels. With the whole layer present (the CODAS case), nothing changes.

Depth of A
----------
With a depth-dependent scale factor ``A(z) = A·(1 + s·(z − z_ref)/100 m)`` an event over the
common bins of mean depth ``z̄_i`` measures ``A(z̄_i)`` to first order. adcpkit reports A at the
nominal reference-layer centre ``z_ref`` (the mean depth of ``reference_bins``; what CODAS
reports when the layer is whole), so each event's amplitude is referred there:
``amp_i·(1 + ŝ·(z_ref − z̄_i)/100)``. The relative slope ``ŝ`` comes from the bins of the
events themselves, where the GPS noise is common to every bin and cancels: per event the
least-squares slope of ``Re(ΔS_b/ΔS) − 1`` against ``z_b`` is ``−s_i/100``; ``ŝ`` is their Huber
mean (robust to the events across which the ocean shear changes) and ``SE(ŝ)`` its sandwich
SE, which enters the amplitude SE as ``SE(ŝ)·|mean(z_ref − z̄_i)|/100`` (the correction is the
same for every event). The phase is left alone (φ does not depend on depth, [S3]).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.core.missing import complex_from_uv, complex_missing, complex_valid
from adcpkit.core.reflayer import nominal_depth
from adcpkit.stages.watertrack.estimators import huber_location

__all__ = ["layer_bins", "common_layer_jumps", "amplitude_depth_slope"]


def layer_bins(cruise: xr.Dataset, bins: tuple[int, int], pg_min: float) -> tuple[np.ndarray, np.ndarray]:
    """The measured velocity of the reference bins, complex m/s (time, bin), NaN where a bin is
    not good (not finite in both parts, or percent good below `pg_min`), and the bins' depths
    (m; with per-ensemble cells, each bin's median depth, :func:`adcpkit.core.reflayer.nominal_depth`).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset.
    bins : (int, int)
        First and last bin of the layer, 1-based, inclusive.
    pg_min : float
        Percent-good threshold, percent.
    """
    sel = slice(bins[0] - 1, bins[1])
    U = complex_from_uv(cruise["u"].values[:, sel].astype(float), cruise["v"].values[:, sel].astype(float))
    good = complex_valid(U)
    if "pg" in cruise:
        good &= cruise["pg"].values[:, sel] >= pg_min
    # per-ensemble cells (depth on time × cell): each bin at its median depth over the ensembles
    return complex_missing(U, good), nominal_depth(cruise)[sel]


def common_layer_jumps(Ub: np.ndarray, length: np.ndarray, before: np.ndarray, after: np.ndarray,
                       *, min_bins: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Jump of the ship velocity relative to the water over each event's common bins.

    Parameters
    ----------
    Ub : numpy.ndarray of complex
        Bin velocities from :func:`layer_bins` (time, bin), m/s.
    length : numpy.ndarray
        Ensemble lengths, s (the set-mean weights).
    before, after : numpy.ndarray of int
        Ensemble indices of each event's before and after sets (event, set member).
    min_bins : int, keyword-only
        Fewest common bins; fewer give NaN (default 3, as the reference layer).

    Returns
    -------
    dU : numpy.ndarray of complex
        ``ΔU_R`` over the common bins (after − before), m/s.
    dU_bins : numpy.ndarray of complex
        ``ΔU_R`` of every bin (event, bin), NaN outside the common bins, m/s.
    common : numpy.ndarray of bool
        The common bins (event, bin).
    """
    def set_mean(idx):
        w = length[idx][:, :, None]
        return (Ub[idx] * w).sum(axis=1) / w.sum(axis=1)

    with np.errstate(invalid="ignore"):
        dU_bins = -(set_mean(after) - set_mean(before))          # U_R = −S, per bin
    common = np.isfinite(dU_bins)
    n = common.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        dU = np.where(common, dU_bins, 0).sum(axis=1) / n
    return complex_missing(dU, n >= min_bins), dU_bins, common


def amplitude_depth_slope(dU_bins: np.ndarray, dU: np.ndarray, depth: np.ndarray,
                          ok: np.ndarray) -> tuple[float, float]:
    """Relative slope of A with depth from the bins of the events, per 100 m, and its SE.

    Parameters
    ----------
    dU_bins, dU : numpy.ndarray of complex
        Per-bin and common-layer jumps from :func:`common_layer_jumps`, m/s.
    depth : numpy.ndarray
        Bin depths, m.
    ok : numpy.ndarray of bool
        Events to use.

    Returns
    -------
    (slope, se) : (float, float)
        ``ŝ`` and ``SE(ŝ)``, relative per 100 m (module docstring); NaN with fewer than 3 events
        that have 3 or more common bins spanning some depth.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (dU_bins / dU[:, None]).real - 1.0
    m = np.isfinite(r) & ok[:, None]
    cnt = m.sum(axis=1)
    zb = np.where(m, depth[None, :], 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        zbar = zb.sum(axis=1) / cnt
        dz = np.where(m, depth[None, :] - zbar[:, None], 0.0)
        szz = (dz ** 2).sum(axis=1)
        per_event = -100.0 * (dz * np.where(m, r, 0.0)).sum(axis=1) / szz
    use = (cnt >= 3) & (szz > 0) & np.isfinite(per_event)
    if use.sum() < 3:
        return float("nan"), float("nan")
    return huber_location(per_event[use])
