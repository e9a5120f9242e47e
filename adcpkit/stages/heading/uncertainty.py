"""Uncertainty of the heading correction per ensemble: attitude sampling error, fill error.

:func:`attitude_se` for the attitude ensembles' own dh; :func:`dh_uncertainty` for every
ensemble — for fills the kriging variance of the residual interpolation across the gap from its
robust semivariogram, plus the coefficient covariance of what the anchoring does not cancel
(the design choices of :mod:`adcpkit.stages.heading`).
"""

from __future__ import annotations

import numpy as np

from adcpkit.stages.heading.result import SOURCE_INTERPOLATED, SOURCE_MODEL

__all__ = ["dh_uncertainty", "attitude_se"]


def attitude_se(dh, ok, std, n_samples, *, from_stream: bool) -> np.ndarray:
    """Uncertainty of the attitude ensembles' own dh, degrees (for :func:`dh_uncertainty`).

    Parameters
    ----------
    dh : numpy.ndarray
        Per-ensemble dh (any constant offset), degrees.
    ok : numpy.ndarray of bool
        The accepted ensembles.
    std, n_samples : numpy.ndarray
        Std of the accepted per-sample dh (degrees) and their count, per ensemble.
    from_stream : bool, keyword-only
        True: ``std/√n`` from the samples; False (ensemble-level input): one value for all, the
        robust sd of the differences of consecutive accepted dh over √2.

    Returns
    -------
    numpy.ndarray
        Per-ensemble uncertainty, degrees; where it is unknown, the median over the accepted
        ensembles.
    """
    if from_stream:
        with np.errstate(invalid="ignore", divide="ignore"):
            att_se = np.where(n_samples > 1, std / np.sqrt(np.maximum(n_samples, 1)), np.nan)
    else:
        dd = np.diff(dh[ok]) if ok.sum() > 2 else np.zeros(1)
        att_se = np.full(ok.size, 1.4826 * float(np.median(np.abs(dd))) / np.sqrt(2.0))
    fin = np.isfinite(att_se) & ok
    return np.where(np.isfinite(att_se), att_se, float(np.median(att_se[fin])) if fin.any() else np.nan)


def _semivariogram(t, r, step_s):
    """Empirical semivariogram of residuals `r` at times `t` (s): (lags s, γ deg²)."""
    if r.size < 3 or not np.isfinite(step_s) or step_s <= 0:
        return np.array([0.0, 1.0]), np.zeros(2) + (np.var(r) if r.size else 0.0)
    k = np.floor((t - t[0]) / step_s).astype(np.int64)
    nb = int(k[-1]) + 1
    cnt = np.bincount(k, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.bincount(k, weights=r, minlength=nb) / cnt
    lags = np.unique(np.round(np.geomspace(1, max(nb // 2, 2), 40)).astype(np.int64))
    lag_s, gam = [], []
    for L in lags:
        d = v[L:] - v[:-L]
        d = d[np.isfinite(d)]
        if d.size >= 10:
            lag_s.append(L * step_s)
            # robust: median of d² over its Gaussian value 0.455 σ² (turn/slew outliers)
            gam.append(0.5 * float(np.median(d**2)) / 0.4549)
    sill = float(np.mean((r - r.mean()) ** 2))
    if not lag_s:
        return np.array([0.0, step_s]), np.array([sill, sill])
    gam = np.maximum.accumulate(np.asarray(gam))  # non-decreasing: never less error further away
    return np.asarray(lag_s), gam


def _fill_variance(t, tl, tr, x, xl, xr, g, cov, anch, plain_var):
    """Error variance of fills at times `t` between covered edges `tl`, `tr` (NaN: none), deg²."""
    has_l, has_r = np.isfinite(tl), np.isfinite(tr)
    dl = np.where(has_l, t - tl, 0.0)
    dr = np.where(has_r, tr - t, 0.0)
    both = has_l & has_r
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(both, dl / np.where(both, dl + dr, 1.0), np.where(has_l, 0.0, 1.0))
    var = np.where(both, 2 * (1 - f) * g(dl) + 2 * f * g(dr) - 2 * f * (1 - f) * g(dl + dr),
                   2 * g(np.where(has_l, dl, dr)))
    var = np.where(anch, var, plain_var)
    if x is not None and cov is not None:
        dx = x - ((1 - f)[:, None] * np.nan_to_num(xl) + f[:, None] * np.nan_to_num(xr))
        dx = np.where(np.asarray(anch)[..., None], dx, x)
        var = var + np.einsum("ij,jk,ik->i", dx, cov, dx)
    return np.clip(var, 0, None)


def dh_uncertainty(tmid_s, source, ok, resid, X_rows, cov, anchored, attitude_se, *,
                   step_s):
    """Standard uncertainty of a heading correction per ensemble, degrees.

    Parameters
    ----------
    tmid_s : array
        Ensemble mid times, s.
    source : array of int
        Source flags (0 attitude, 1 interpolated, 2 model, −1 none), dimensionless.
    ok : array of bool
        Ensembles whose own attitude value is used (the covered rows).
    resid : array
        ``dh − model`` on the covered rows (in time order), degrees.
    X_rows : array (n_ens, p) or None
        The model's regressors at every ensemble (None: no model), units of the regressors.
    cov : array (p, p) or None
        Covariance of the model coefficients, degrees² per unit².
    anchored : bool
        Whether model-filled ensembles add the edge residuals interpolated in time (source 2);
        interpolated ensembles (source 1) always do.
    attitude_se : array
        Uncertainty of the attitude ensembles' own value, degrees (NaN where unknown).
    step_s : float, keyword-only
        Grid step for the semivariogram (the typical ensemble length), s.

    Returns
    -------
    numpy.ndarray
        Per-ensemble uncertainty, degrees. [DERIVED] For a fill ``model + (1−f)·r_L + f·r_R``
        between covered edges at distances d_L, d_R (f = d_L/(d_L + d_R)) the error variance is
        the kriging variance of linear interpolation ``2(1−f)γ(d_L) + 2fγ(d_R) −
        2f(1−f)γ(d_L + d_R)`` with γ the empirical semivariogram of the residual, plus
        ``Δxᵀ C Δx`` with ``Δx = x − (1−f)x_L − f·x_R`` (the part of the model not cancelled by
        the anchoring); held at one edge (cruise ends) it is ``2γ(d) + Δxᵀ C Δx`` with
        ``Δx = x − x_edge``; without anchoring ``mean(r²) + xᵀ C x``.
    """
    out = np.where(ok, attitude_se, np.nan)
    fill = (source == SOURCE_INTERPOLATED) | (source == SOURCE_MODEL)
    if not fill.any() or not ok.any():
        return out
    tc = tmid_s[ok]
    lag_s, gam = _semivariogram(tc, resid, step_s)

    def g(d):
        return np.interp(d, np.r_[0.0, lag_s], np.r_[gam[0], gam])

    cov_idx = np.flatnonzero(ok)
    pos = np.searchsorted(tc, tmid_s)  # first covered row at or after each ensemble
    li = np.clip(pos - 1, 0, cov_idx.size - 1)
    ri = np.clip(pos, 0, cov_idx.size - 1)
    tl = np.where(pos - 1 >= 0, tc[li], np.nan)
    tr = np.where(pos < cov_idx.size, tc[ri], np.nan)
    anch = (source == SOURCE_INTERPOLATED) | ((source == SOURCE_MODEL) & bool(anchored))
    xl = X_rows[cov_idx[li]] if X_rows is not None else None
    xr_ = X_rows[cov_idx[ri]] if X_rows is not None else None
    var = _fill_variance(tmid_s, tl, tr, X_rows, xl, xr_, g, cov, anch, float(np.mean(resid**2)))
    out = np.where(fill, np.sqrt(np.clip(var, 0, None)), out)
    return out

