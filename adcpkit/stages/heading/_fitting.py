"""Least-squares and blocked cross-validation helpers shared by the gap models.

Used by :mod:`~adcpkit.stages.heading.gyro_model` (the regressor sets) and
:mod:`~adcpkit.stages.heading.physics` (the "physics" model): a ridge-stabilised batched solve,
the runs of consecutive rows of a CV fold, the plain and anchored CV residuals, the weighted rms
and the lag-1 autocorrelation of residuals.
"""

from __future__ import annotations

import numpy as np


def _solve(A, b):
    """Batched ridge-stabilised solve of A x = b (A: (..., p, p))."""
    p = A.shape[-1]
    scale = np.trace(A, axis1=-2, axis2=-1)[..., None, None] / p
    Ar = A + 1e-10 * scale * np.eye(p)
    return np.linalg.solve(Ar, b[..., None])[..., 0]


def _anchored(t_rows, t_left, r_left, t_right, r_right):
    """Linear interpolation in time between bracketing residuals; hold where one side is NaN."""
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.clip((t_rows - t_left) / (t_right - t_left), 0.0, 1.0)
    out = r_left + f * (r_right - r_left)
    out = np.where(np.isfinite(r_left) & ~np.isfinite(r_right), r_left, out)
    out = np.where(~np.isfinite(r_left) & np.isfinite(r_right), r_right, out)
    return np.where(np.isfinite(out), out, 0.0)


def _fold_runs(fold):
    """Runs of consecutive rows with one fold: (first rows, end rows (exclusive), run of each row)."""
    new = np.r_[True, fold[1:] != fold[:-1]]
    starts = np.flatnonzero(new)
    ends = np.r_[starts[1:], fold.size]
    return starts, ends, np.cumsum(new) - 1


def _cv_residuals(X, y, t, coef, starts, ends, run_of_row, cols=None):
    """Plain and anchored blocked-CV residuals of the rows, degrees.

    `coef` holds one coefficient vector per run (fitted without that run's fold), for the
    columns `cols` of `X` (None: all). The plain prediction of a row is its run's model; the
    anchored one adds that model's residuals at the two training rows bracketing the run,
    interpolated linearly in time (held at the ends).
    """
    m = y.size
    pred = np.einsum("ij,ij->i", X if cols is None else X[:, cols], coef[run_of_row])
    r = y - pred
    left, right = starts - 1, ends  # training rows before and after the run (−1, m: none)
    has_l, has_r = left >= 0, right < m
    li, ri = np.maximum(left, 0), np.minimum(right, m - 1)

    def rows(i):
        # rows first, then columns: the memory order of the copy decides the last bit of einsum
        return X[i] if cols is None else X[i][:, cols]

    rl = np.where(has_l, y[li] - np.einsum("ij,ij->i", rows(li), coef), np.nan)
    rr = np.where(has_r, y[ri] - np.einsum("ij,ij->i", rows(ri), coef), np.nan)
    fr = run_of_row
    ra = r - _anchored(t, t[li][fr], rl[fr], t[ri][fr], rr[fr])
    return r, ra


def _weighted_rms(r, w):
    """Weighted rms ``sqrt(Σ w r² / Σ w)``, units of `r`."""
    return float(np.sqrt(np.sum(w * r**2) / np.sum(w)))


def _lag1_autocorrelation(r):
    """Lag-1 autocorrelation of a residual series (0 for fewer than three values or none varying)."""
    if r.size <= 2:
        return 0.0
    r0 = r - r.mean()
    den = np.sum(r0**2)
    return float(np.sum(r0[1:] * r0[:-1]) / den) if den > 0 else 0.0
