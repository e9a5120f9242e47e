"""The integrated bottom-track displacement, and how a fit linear in the positions weights it.

[DERIVED] BT integration: ensemble k covers ``(time_start[k], time[k]]``; short gaps between
consecutive ensembles (≤ ``max_gap_s``) are split between the neighbours, so the integrated
displacement D(t) is continuous and piecewise linear (constant velocity within an ensemble),
and D at a fix time is interpolated inside the ensemble that contains it (method notes §4.3).

The estimators are linear in the positions, ``ẑ = Σ_j λ_j P_j``; the position P_j holds the
part ``a_jk`` of ensemble k integrated up to it, so ensemble k enters ẑ with the weight
``w_k = Σ_j λ_j a_jk`` (:func:`ensemble_weights`): the heading influence of
:func:`heading_influence` and the BT random-walk variance of
:func:`adcpkit.stages.bottomtrack.noise.walk_variance` are both made of it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ensemble_edges", "integrated_displacement", "ensemble_weights", "heading_influence"]


def ensemble_edges(ts: np.ndarray, te: np.ndarray) -> np.ndarray:
    """Edges of the ensembles of a period, s: the first start, the midpoints of the gaps
    between one ensemble's end `te` and the next one's start `ts`, and the last end."""
    return np.concatenate([[ts[0]], 0.5 * (te[:-1] + ts[1:]), [te[-1]]])


def integrated_displacement(tf: np.ndarray, edges: np.ndarray, X: np.ndarray) -> np.ndarray:
    """BT displacement D at times `tf` (s), complex m: the cumulative sum of ``X_k·Δe_k`` over
    the ensembles (`X` complex m/s, one per interval of `edges`, s), interpolated linearly
    inside the ensemble that contains each time."""
    Dcum = np.concatenate([[0.0 + 0.0j], np.cumsum(X * np.diff(edges))])
    return np.interp(tf, edges, Dcum.real) + 1j * np.interp(tf, edges, Dcum.imag)


def ensemble_weights(lam: np.ndarray, tf: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """``w_k = Σ_j λ_j a_jk`` for position weights `lam` (complex, one per time `tf`, s) and
    ensembles between `edges` (s), without the M×K matrix of the ``a_jk`` (the part of
    ensemble k integrated up to position j: 1 for positions in later ensembles, the fraction
    of the ensemble before it for a position inside it)."""
    K = edges.size - 1
    de = np.diff(edges)
    k = np.clip(np.searchsorted(edges, tf, side="right") - 1, 0, K - 1)
    f = np.clip((tf - edges[k]) / de[k], 0.0, 1.0)
    inside = np.zeros(K, complex)
    whole = np.zeros(K, complex)
    for part, unit in ((np.real, 1.0), (np.imag, 1j)):
        inside += unit * np.bincount(k, weights=part(lam) * f, minlength=K)
        whole += unit * np.bincount(k, weights=part(lam), minlength=K)
    # Σ over positions in later ensembles (a_jk = 1) plus the part inside ensemble k
    later = np.concatenate([np.cumsum(whole[::-1])[::-1][1:], [0.0]])
    return later + inside


def heading_influence(lam: np.ndarray, tf: np.ndarray, edges: np.ndarray,
                      X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Influence of a per-ensemble heading error on the fitted factor (first order).

    The estimators are linear in the positions, ``ẑ = Σ_j λ_j P_j``. A heading error ε_k
    (radians, counter-clockwise) in ensemble k rotates its true ground velocity, so the
    positions move by ``z·Σ_k a_jk·iε_k·X_k·Δe_k`` (``a_jk`` the part of ensemble k integrated
    up to fix j) and ``ẑ/z = 1 + i·Σ_k q_k ε_k`` with ``q_k = X_k·Δe_k·Σ_j λ_j a_jk``. The
    phase moves by ``Σ_k Re(q_k)·ε_k`` and ln A by ``−Σ_k Im(q_k)·ε_k``; ``Σ_k q_k = 1``.
    Returns (phase weights, amplitude weights), one per ensemble.
    """
    q = X * np.diff(edges) * ensemble_weights(lam, tf, edges)
    return np.real(q), -np.imag(q)
