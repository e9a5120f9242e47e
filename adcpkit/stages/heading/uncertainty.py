"""Uncertainty of the heading correction per ensemble: attitude sampling error, fill error.

:func:`attitude_se` for the attitude ensembles' own dh; :func:`dh_uncertainty` for every
ensemble — for fills the kriging variance of the residual interpolation across the gap from its
robust semivariogram, plus the coefficient covariance of what the anchoring does not cancel
(the design choices of :mod:`adcpkit.stages.heading`).
"""

from __future__ import annotations

import numpy as np

from adcpkit.stages.heading.attitude_noise import EnsembleNoise, SampleNoise
from adcpkit.stages.heading.result import SOURCE_INTERPOLATED, SOURCE_MODEL

#: [ASSUMPTION] J₀ of :func:`heldout_scale`: the variogram-and-covariance variance counts as
#: this many held-out blocks of evidence.
HELDOUT_SCALE_PRIOR_BLOCKS = 2.0

#: [ASSUMPTION] ν₀ of :func:`edge_scale`: the variogram's variance across a gap counts as this
#: many degrees of freedom of evidence on the gap's own variance scale, against the one of the
#: residual step observed across it (as :data:`HELDOUT_SCALE_PRIOR_BLOCKS`).
EDGE_SCALE_PRIOR_DOF = 2.0

__all__ = ["dh_uncertainty", "attitude_se", "heldout_scale", "within_variance", "edge_scale",
           "EDGE_SCALE_PRIOR_DOF"]


def attitude_se(dh, ok, std, n_samples, *, from_stream: bool,
                noise: SampleNoise | EnsembleNoise | None = None) -> np.ndarray:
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
        True: from the samples; False (ensemble-level input): one value for all.
    noise : SampleNoise or EnsembleNoise or None, keyword-only
        [DERIVED] The white + AR(1) attitude error fitted on the model residuals
        (:func:`~adcpkit.stages.heading.attitude_noise.attitude_noise_from_residuals`, a
        multipath slower than an ensemble included): per sample, each ensemble gets the
        variance of the mean of its n correlated samples (:meth:`SampleNoise.ensemble_variance`);
        over neighbouring ensembles, its own ``std²/n`` plus the part its samples do not show
        (:meth:`EnsembleNoise.ensemble_variance`). None: ``std/√n``
        (independent samples), and for ensemble-level input the robust sd of the differences
        of consecutive accepted dh over √2.

    Returns
    -------
    numpy.ndarray
        Per-ensemble uncertainty, degrees; where it is unknown, the median over the accepted
        ensembles.
    """
    within = within_variance(std, n_samples) if from_stream else None
    if noise is not None:
        wv = within if within is not None else np.full(ok.size, np.nan)
        att_se = np.sqrt(noise.ensemble_variance(wv, n_samples))
    elif from_stream:
        att_se = np.sqrt(within)
    else:
        dd = np.diff(dh[ok]) if ok.sum() > 2 else np.zeros(1)
        att_se = np.full(ok.size, 1.4826 * float(np.median(np.abs(dd))) / np.sqrt(2.0))
    fin = np.isfinite(att_se) & ok
    return np.where(np.isfinite(att_se), att_se, float(np.median(att_se[fin])) if fin.any() else np.nan)


def within_variance(std, n_samples) -> np.ndarray:
    """``std²/n`` of each ensemble, degrees² (NaN with fewer than two samples)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n_samples > 1, std**2 / np.maximum(n_samples, 1), np.nan)


def _semivariogram(t, r, step_s):
    """Empirical semivariogram of residuals `r` at times `t` (s): (lags s, γ₂ deg², γ₁ deg²).

    γ₁ is non-decreasing in the lag (for fills held at one covered edge); γ₂ grows at most
    linearly as well (for fills between two covered edges, see below).
    """
    if r.size < 3 or not np.isfinite(step_s) or step_s <= 0:
        g0 = np.zeros(2) + (np.var(r) if r.size else 0.0)
        return np.array([0.0, 1.0]), g0, g0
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
        return np.array([0.0, step_s]), np.array([sill, sill]), np.array([sill, sill])
    gam = np.maximum.accumulate(np.asarray(gam))  # non-decreasing: never less error further away
    lag_s = np.asarray(lag_s)
    # [DERIVED] at most linear growth (γ(L)/L non-increasing): the anchored fill variance
    # 2(1−f)γ(f D) + 2fγ((1−f)D) − 2f(1−f)γ(D) is 0 for γ ∝ L² and negative beyond (a residual
    # that holds a trend or a periodic term over the gap's span), which gave fills dh_se = 0.
    # Held at one edge the variance 2γ(d) has no such cancellation: there the faster growth is
    # the extrapolation error it measures (capped, the "model" cruises of mc_se_honesty, filled
    # 29 h backwards from the attitude's start, had a bottom-track φ z-std of 1.24)
    return lag_s, np.minimum.accumulate(gam / lag_s) * lag_s, gam


def _variogram_functions(t, r, step_s):
    """γ₂(d) and γ₁(d) of :func:`_semivariogram` as functions of the lag d (s), deg²."""
    lag_s, gam2, gam1 = _semivariogram(t, r, step_s)
    x = np.r_[0.0, lag_s]

    def g(d):
        return np.interp(d, x, np.r_[gam2[0], gam2])

    def g1(d):
        return np.interp(d, x, np.r_[gam1[0], gam1])

    return g, g1


def edge_scale(step_deg, expected_var, *, prior_dof=EDGE_SCALE_PRIOR_DOF):
    """Factor on the bridge variance of a gap from the residual step observed across it.

    Parameters
    ----------
    step_deg : numpy.ndarray
        ``r_R − r_L``, the model residuals at the gap's two covered edges, degrees (NaN:
        one-sided, factor 1).
    expected_var : numpy.ndarray
        Its variance under the semivariogram, ``2γ(d_L + d_R)``, degrees².
    prior_dof : float, keyword-only
        ν₀, degrees of freedom (:data:`EDGE_SCALE_PRIOR_DOF`).

    Returns
    -------
    numpy.ndarray
        ``(ν₀ + Δ²/(2γ))/(ν₀ + 1)``, dimensionless.

    Notes
    -----
    [DERIVED] The residual across a gap is a process whose local variance scale c need not be
    the cruise's (a gyro restart, a burst of wander): with an inverse-gamma prior of ν₀
    degrees of freedom on c centred on 1, the one step Δ observed across the gap gives the
    posterior mean ``(ν₀ + Δ²/E[Δ²])/(ν₀ + 1)``; under the stationary Gaussian model its
    expectation is 1. A step s at a uniformly random time inside the gap leaves the linear
    bridge an expected squared error ``s² f(1 − f)`` — the bridge variance
    ``2γ(D) f(1 − f)`` of a linear variogram times ``s²/(2γ(D))``, the factor this tends to
    (divided by ν₀ + 1) when the step dominates.
    """
    x = np.asarray(step_deg, float) ** 2 / np.maximum(np.asarray(expected_var, float), 1e-12)
    return np.where(np.isfinite(x), (prior_dof + x) / (prior_dof + 1.0), 1.0)


def _fill_variance(t, tl, tr, x, xl, xr, g, g1, cov, anch, plain_var, rl=None, rr=None):
    """Error variance of fills at times `t` between covered edges `tl`, `tr` (NaN: none), deg²;
    `g`, `g1` the semivariograms (deg² at lags s) for two covered edges and for one; `rl`,
    `rr` the residuals at the edges (degrees; None: no :func:`edge_scale`)."""
    has_l, has_r = np.isfinite(tl), np.isfinite(tr)
    dl = np.where(has_l, t - tl, 0.0)
    dr = np.where(has_r, tr - t, 0.0)
    both = has_l & has_r
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(both, dl / np.where(both, dl + dr, 1.0), np.where(has_l, 0.0, 1.0))
    bridge = 2 * (1 - f) * g(dl) + 2 * f * g(dr) - 2 * f * (1 - f) * g(dl + dr)
    if rl is not None and rr is not None:
        bridge = bridge * np.where(both, edge_scale(np.asarray(rr) - np.asarray(rl), 2 * g(dl + dr)), 1.0)
    var = np.where(both, bridge, 2 * g1(np.where(has_l, dl, dr)))
    var = np.where(anch, var, plain_var)
    if x is not None and cov is not None:
        dx = x - ((1 - f)[:, None] * np.nan_to_num(xl) + f[:, None] * np.nan_to_num(xr))
        dx = np.where(np.asarray(anch)[..., None], dx, x)
        var = var + np.einsum("ij,jk,ik->i", dx, cov, dx)
    return np.clip(var, 0, None)


def dh_uncertainty(tmid_s, source, ok, resid, X_rows, cov, anchored, attitude_se, *,
                   step_s, fill_scale=1.0, scaled_source=SOURCE_MODEL):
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
    fill_scale : float, keyword-only
        Factor on the fill variance of the `scaled_source` ensembles (:func:`heldout_scale`),
        dimensionless.
    scaled_source : int, keyword-only
        The source flag `fill_scale` applies to (2 model, 1 interpolated).

    Returns
    -------
    numpy.ndarray
        Per-ensemble uncertainty, degrees. [DERIVED] For a fill ``model + (1−f)·r_L + f·r_R``
        between covered edges at distances d_L, d_R (f = d_L/(d_L + d_R)) the error variance is
        the kriging variance of linear interpolation ``2(1−f)γ(d_L) + 2fγ(d_R) −
        2f(1−f)γ(d_L + d_R)`` with γ the empirical semivariogram of the residual, times
        :func:`edge_scale` of the residual step ``r_R − r_L`` across the gap, plus
        ``Δxᵀ C Δx`` with ``Δx = x − (1−f)x_L − f·x_R`` (the part of the model not cancelled by
        the anchoring); held at one edge (cruise ends) it is ``2γ(d) + Δxᵀ C Δx`` with
        ``Δx = x − x_edge``; without anchoring ``mean(r²) + xᵀ C x``.
    """
    out = np.where(ok, attitude_se, np.nan)
    fill = (source == SOURCE_INTERPOLATED) | (source == SOURCE_MODEL)
    if not fill.any() or not ok.any():
        return out
    tc = tmid_s[ok]
    g, g1 = _variogram_functions(tc, resid, step_s)

    cov_idx = np.flatnonzero(ok)
    pos = np.searchsorted(tc, tmid_s)  # first covered row at or after each ensemble
    li = np.clip(pos - 1, 0, cov_idx.size - 1)
    ri = np.clip(pos, 0, cov_idx.size - 1)
    tl = np.where(pos - 1 >= 0, tc[li], np.nan)
    tr = np.where(pos < cov_idx.size, tc[ri], np.nan)
    anch = (source == SOURCE_INTERPOLATED) | ((source == SOURCE_MODEL) & bool(anchored))
    xl = X_rows[cov_idx[li]] if X_rows is not None else None
    xr_ = X_rows[cov_idx[ri]] if X_rows is not None else None
    rl = np.where(pos - 1 >= 0, resid[li], np.nan)
    rr = np.where(pos < cov_idx.size, resid[ri], np.nan)
    var = _fill_variance(tmid_s, tl, tr, X_rows, xl, xr_, g, g1, cov, anch, float(np.mean(resid**2)), rl, rr)
    var = np.where(source == scaled_source, var * float(fill_scale), var)
    out = np.where(fill, np.sqrt(np.clip(var, 0, None)), out)
    return out


def heldout_scale(cv, chosen, tmid_s, ok, resid, X_rows, cov, anchored, *, step_s,
                  prior_blocks=HELDOUT_SCALE_PRIOR_BLOCKS):
    """Factor on the fill variance that makes it match the held-out fill errors of the model choice.

    [DERIVED] Each held-out block of the gap-shaped CV (:mod:`~adcpkit.stages.heading.gap_cv`)
    is a gap whose error is known: its predicted error variance (the formula of
    :func:`dh_uncertainty`, with the block's covered edges) is compared with the chosen
    model's held-out mean square there (attitude noise removed). The ratio of the
    block-weighted sums, ``c² = Σ v_j MS_j / Σ v_j V_j``, carries into the real gaps whatever
    the variogram and the coefficient covariance miss (a wander that is not stationary,
    regressors whose errors share a sign, a model whose form is wrong). With J blocks it is
    shrunk towards 1 as ``(J c² + J₀)/(J + J₀)``, J₀ = `prior_blocks`.

    Parameters
    ----------
    cv : CVResult or None
        The held-out blocks and the candidates' errors.
    chosen : int
        Index of the chosen candidate in `cv`.
    tmid_s, ok, resid, X_rows, cov, anchored
        As :func:`dh_uncertainty` (the chosen model's final fit).
    step_s : float, keyword-only
        Grid step for the semivariogram, s.
    prior_blocks : float, keyword-only
        J₀, blocks.

    Returns
    -------
    float
        c², dimensionless (1 without held-out blocks, or when they are not shaped like the
        gaps, :attr:`~adcpkit.stages.heading.gap_cv.CVResult.gap_shaped`: the model's own
        variance then stands).
    """
    if cv is None or chosen < 0 or not cv.windows or not cv.gap_shaped or not ok.any():
        return 1.0
    tc = tmid_s[ok]
    g, g1 = _variogram_functions(tc, resid, step_s)

    xc = X_rows[ok] if X_rows is not None else None
    num = den = wsum = 0.0
    m = tc.size
    for j, win in enumerate(cv.windows):
        ms = cv.ms[chosen, j]
        if not np.isfinite(ms):
            continue
        rows = slice(win.lo, win.hi)
        has_l, has_r = win.left and win.lo >= 1, win.right and win.hi < m
        nrow = win.hi - win.lo
        tl = np.full(nrow, tc[win.lo - 1] if has_l else np.nan)
        tr = np.full(nrow, tc[win.hi] if has_r else np.nan)
        if xc is not None:
            xl = np.repeat(xc[win.lo - 1 : win.lo] if has_l else xc[win.lo : win.lo + 1], nrow, 0)
            xr = np.repeat(xc[win.hi : win.hi + 1] if has_r else xc[win.hi - 1 : win.hi], nrow, 0)
            x = xc[rows]
        else:
            x = xl = xr = None
        rl = np.full(nrow, resid[win.lo - 1] if has_l else np.nan)
        rr = np.full(nrow, resid[win.hi] if has_r else np.nan)
        var = _fill_variance(tc[rows], tl, tr, x, xl, xr, g, g1, cov, np.full(nrow, bool(anchored)),
                             float(np.mean(resid**2)), rl, rr)
        num += win.weight * ms
        den += win.weight * float(np.mean(var))
        wsum += win.weight
    if den <= 0 or wsum <= 0:
        return 1.0
    J = len(cv.windows)
    c2 = max(num, 0.0) / den
    return float((J * c2 + prior_blocks) / (J + prior_blocks))

