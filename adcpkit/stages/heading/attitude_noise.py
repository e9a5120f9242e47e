"""The error of the attitude ensembles' dh: white plus AR(1) (multipath) across ensembles.

The accurate heading of a GPS attitude array errs by white noise and by multipath, which
changes with the satellite geometry and the ship's motion over minutes (e-folding times of
tens of seconds to ten minutes): the samples of one ensemble are then correlated, and
``std/√n`` understates the error of their mean by a factor of up to ten. Within one ensemble
a multipath slower than the ensemble looks like a constant and cannot be seen at all (its
share is missing from ``std``); across neighbouring ensembles it can: the ensemble means of an
AR(1) process are correlated with a lag-1 coefficient ``e^{−T/τ}`` between consecutive
ensembles, while the gyro errors the model leaves (wander, misfit) change smoothly over hours.

So the error of the ensemble means is fitted from the semivariogram of the gyro-error model's
residuals over neighbouring ensembles (:func:`fit_ensemble_noise`): for lags of k = 1 … K
ensembles, ``γ(k) = ½ E[(r_{i+k} − r_i)²]`` (robustly, from the median) is modelled as

    γ(k) = a + b (1 − ρᵏ) + s k + c k²,      a, b, s, c ≥ 0,

the first two terms the ensemble-mean error (white and AR(1), variance ``a + b``), the last two
the wander the fill anchors away (locally a random walk) and a smooth misfit. The effective
number of independent samples of an ensemble is then ``n_eff = std²/var`` (per ensemble, as
:meth:`EnsembleNoise.ensemble_variance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EnsembleNoise", "SampleNoise", "fit_ensemble_noise", "fit_sample_noise", "attitude_noise_from_residuals",
           "quiet_ensembles", "tau_weights", "RHO_GRID", "MAX_LAG",
           "TAU_GRID_S", "SAMPLE_LAGS_S", "MIN_TAU_INTERVALS"]

#: Lag-1 correlations between consecutive ensembles tried for the AR(1) part (up to an
#: e-folding time of 4.5 ensembles, 22 min for 5-min ensembles).
RHO_GRID = tuple(float(x) for x in np.r_[0.0, np.linspace(0.05, 0.8, 16)])

#: Longest lag of the semivariogram fit, ensembles.
MAX_LAG = 12

#: e-folding times tried for the AR(1) part of the per-sample fit, s.
TAU_GRID_S = tuple(float(x) for x in np.geomspace(3.0, 600.0, 24))

#: [ASSUMPTION] Shortest e-folding time of the AR(1) part, in sample intervals: an AR(1) faster
#: than two intervals is white noise at the sampled lags (the no-AR(1) fit, which is one member
#: of the average of :func:`fit_sample_noise` already), and the grid's many such τ would count
#: that one hypothesis many times over.
MIN_TAU_INTERVALS = 2.0

#: Schuler period of the misfit term of the per-sample semivariogram, s.
SCHULER_PERIOD_S = 5063.0

#: Lags of the per-sample semivariogram, s (log-spaced up to 30 min: past the knee of a 600-s
#: multipath, short of the Schuler period where the model misfit stops being a parabola).
SAMPLE_LAGS_S = (1.0, 2.0, 4.0, 7.0, 12.0, 20.0, 30.0, 45.0, 70.0, 100.0, 150.0, 220.0, 330.0, 500.0,
                 750.0, 1100.0, 1500.0, 1800.0, 2400.0, 3000.0, 3600.0)


@dataclass(frozen=True)
class EnsembleNoise:
    """White plus AR(1) error of the attitude ensemble means (:func:`fit_ensemble_noise`).

    Attributes
    ----------
    white_var : float
        Variance of the part uncorrelated between ensembles, degrees².
    corr_var : float
        Variance of the AR(1) part, degrees².
    rho : float
        Lag-1 correlation of the AR(1) part between consecutive ensembles, dimensionless.
    within_var : float
        Median ``std²/n`` of the covered ensembles (what independent samples would give),
        degrees² (NaN for ensemble-level input).
    n_pairs : int
        Pairs of consecutive covered ensembles the fit used.
    """

    white_var: float
    corr_var: float
    rho: float
    within_var: float
    n_pairs: int

    @property
    def total_var(self) -> float:
        """Variance of an ensemble mean's error, degrees²."""
        return self.white_var + self.corr_var

    def ensemble_variance(self, within_var, n_samples=None) -> np.ndarray:
        """Error variance of each ensemble mean, degrees².

        `within_var` is ``std²/n`` of each ensemble (degrees², NaN where unknown): the
        ensemble's own white part, plus the part the samples of one ensemble do not show (the
        fitted total less the typical ``std²/n``, at least 0), common to all. Where
        `within_var` is NaN the fitted total. `n_samples` is not used (the signature of
        :meth:`SampleNoise.ensemble_variance`).
        """
        wv = np.asarray(within_var, float)
        extra = max(self.total_var - (self.within_var if np.isfinite(self.within_var) else 0.0), 0.0)
        return np.where(np.isfinite(wv), wv + extra, self.total_var)


def _nnls_small(A, y):
    """Non-negative least squares: (coefficients, squared misfit)."""
    from scipy.optimize import nnls  # here: scipy.optimize costs ~0.5 s of import

    coef, norm = nnls(A, y)
    return coef, float(norm**2)


def fit_ensemble_noise(t_s, resid, step_s, *, within_var=None, max_lag=MAX_LAG,
                       min_pairs=50) -> EnsembleNoise | None:
    """Fit white + AR(1) error of the ensemble means from the residuals over neighbouring ensembles.

    Parameters
    ----------
    t_s : numpy.ndarray
        Mid times of the covered ensembles, s, increasing.
    resid : numpy.ndarray
        Their gyro-error model residuals ``dh − model``, degrees.
    step_s : float
        Ensemble length, s (lags are counted in it; pairs whose time difference is not within a
        quarter step of k steps are not used).
    within_var : numpy.ndarray or None, keyword-only
        ``std²/n`` of the covered ensembles, degrees² (stored as its median; None: unknown).
    max_lag : int, keyword-only
        K, the longest lag fitted, ensembles.
    min_pairs : int, keyword-only
        Fewest pairs at lag 1 for a fit.

    Returns
    -------
    EnsembleNoise or None
        None with fewer than `min_pairs` pairs of consecutive covered ensembles.

    Notes
    -----
    [DERIVED] For an AR(1) (exponential covariance, e-folding τ) averaged over ensembles of
    length T, the covariance of the means at lags k ≥ 1 is ``A ρᵏ`` with ρ = e^{−T/τ} and a
    variance V ≥ A at lag 0: exactly ``a + b(1 − ρᵏ)`` in γ, with a + b = V. Each γ(k) is
    ``median(d²)/0.4549/2`` of the lag-k differences d (robust to the turns where the model
    misfits); the fit weights γ(k) by ``1/γ(k)`` (its relative error is about constant), for
    each ρ of :data:`RHO_GRID`, by exact non-negative least squares; the least misfit wins.
    [ASSUMPTION] Everything in the residuals that is uncorrelated from one ensemble to the
    next is attitude error (a gyro's own white noise is in the truth too, and is counted).
    """
    t = np.asarray(t_s, float)
    r = np.asarray(resid, float)
    wv = float(np.nanmedian(within_var)) if within_var is not None and np.isfinite(within_var).any() else np.nan
    if t.size < 3 or not np.isfinite(step_s) or step_s <= 0:
        return None
    g = np.rint((t - t[0]) / step_s).astype(np.int64)
    on_grid = np.abs(t - t[0] - g * step_s) <= 0.25 * step_s
    dense = np.full(int(g[-1]) + 1, np.nan)
    dense[g[on_grid]] = r[on_grid]
    gam, lags, counts = [], [], []
    for k in range(1, max_lag + 1):
        d = dense[k:] - dense[:-k]
        d = d[np.isfinite(d)]
        if d.size < min_pairs:
            break
        gam.append(0.5 * float(np.median(d**2)) / 0.4549)
        lags.append(k)
        counts.append(d.size)
    if len(gam) < 4:
        return None
    gam, lags = np.array(gam), np.array(lags, float)
    wt = 1.0 / np.maximum(gam, 1e-12)
    best = None
    for rho in RHO_GRID:
        A = np.column_stack([np.ones_like(lags), 1.0 - rho**lags, lags, lags**2]) * wt[:, None]
        coef, err = _nnls_small(A, gam * wt)
        if best is None or err < best[0] - 1e-15:
            best = (err, coef, rho)
    _, coef, rho = best
    return EnsembleNoise(white_var=float(coef[0]), corr_var=float(coef[1]), rho=float(rho), within_var=wv,
                         n_pairs=int(counts[0]))


@dataclass(frozen=True)
class SampleNoise:
    """White plus AR(1) error of the per-sample attitude dh (:func:`fit_sample_noise`).

    A weighted mean over the e-folding times τ the semivariogram cannot tell apart: member k
    (weight ``weights[k]``) is white noise of variance ``white_vars[k]`` plus an AR(1) of
    variance ``corr_vars[k]`` and e-folding time ``taus_s[k]`` (0: none).

    Attributes
    ----------
    white_var : float
        σ_w² of the best-fitting member, degrees².
    corr_var : float
        σ_c² of the best-fitting member, degrees².
    tau_s : float
        e-folding time of the best-fitting member's AR(1) part, s (0: none).
    interval_s : float
        Sample interval, s.
    n_pairs : int
        Sample pairs per lag of the fit.
    weights : tuple of float
        Weight of each member, dimensionless, summing to 1 (:func:`tau_weights`).
    white_vars, corr_vars : tuple of float
        σ_w² and σ_c² of each member, degrees².
    taus_s : tuple of float
        e-folding time of each member, s (0: no AR(1) part).
    """

    white_var: float
    corr_var: float
    tau_s: float
    interval_s: float
    n_pairs: int
    weights: tuple = ()
    white_vars: tuple = ()
    corr_vars: tuple = ()
    taus_s: tuple = ()

    def ensemble_variance(self, within_var, n_samples) -> np.ndarray:
        """Error variance of the mean of each ensemble's n consecutive samples, degrees².

        Per member ``(σ_w² n + σ_c² Σ_{i,j} ρ^|i−j|)/n²`` with ρ = e^{−Δt/τ} (the effective
        number of independent samples of an ensemble is ``n_eff = n·(σ_w² + σ_c²)/(n·var)``,
        far below n for a multipath slower than the ensemble), averaged with the members'
        weights (only the best member's without them). `within_var` is not used (the signature
        of :meth:`EnsembleNoise.ensemble_variance`); NaN where n < 1.
        """
        n = np.asarray(n_samples, float)
        members = (zip(self.weights, self.white_vars, self.corr_vars, self.taus_s) if self.weights
                   else [(1.0, self.white_var, self.corr_var, self.tau_s)])
        var = sum(w * _mean_variance(wv, cv, tau, self.interval_s, n) for w, wv, cv, tau in members)
        return np.where(n >= 1, var, np.nan)


def _mean_variance(white_var, corr_var, tau_s, interval_s, n) -> np.ndarray:
    """Variance of the mean of n consecutive samples of white (`white_var`, degrees²) plus AR(1)
    (`corr_var`, degrees², e-folding `tau_s`, s; 0: none) noise sampled every `interval_s` (s),
    degrees² (n < 1 counts as 1)."""
    nn = np.maximum(n, 1.0)
    r = float(np.exp(-interval_s / tau_s)) if tau_s > 0 else 0.0
    if r <= 0 or r >= 1:
        s = nn if r <= 0 else nn**2
    else:
        # Σ_{i,j} r^|i−j| = n(1+r)/(1−r) − 2r(1 − r^n)/(1−r)²
        s = nn * (1 + r) / (1 - r) - 2 * r * (1 - r**nn) / (1 - r) ** 2
    return (white_var * nn + corr_var * s) / nn**2


def tau_weights(misfit, n_lags, n_coef) -> np.ndarray:
    """Weights of fits that differ in one nonlinear parameter, from their weighted squared misfits.

    Parameters
    ----------
    misfit : numpy.ndarray
        χ² of each fit (weighted squared misfit), dimensionless.
    n_lags : int
        Data points (lags) of each fit.
    n_coef : int
        Parameters of the largest fit (its linear coefficients and the nonlinear one).

    Returns
    -------
    numpy.ndarray
        ``exp(−(χ² − χ²_min)/(2φ))`` normalised to sum 1, dimensionless, with φ =
        ``max(χ²_min/(n_lags − n_coef), 1)``.

    Notes
    -----
    [DERIVED] With Gaussian errors of the stated weights these are the posterior weights of
    the fits under equal priors (a profile likelihood over the grid); the dispersion φ
    (quasi-likelihood) widens them when the best fit misses by more than its weights say (the
    semivariogram's lags are correlated, which the weights ignore).
    """
    chi = np.asarray(misfit, float)
    dof = max(int(n_lags) - int(n_coef), 1)
    phi = max(float(chi.min()) / dof, 1.0)
    w = np.exp(-(chi - chi.min()) / (2.0 * phi))
    return w / w.sum()


def fit_sample_noise(t_s, resid, *, lags_s=SAMPLE_LAGS_S, max_starts=10000) -> SampleNoise | None:
    """Fit white + AR(1) noise to per-sample residuals from their semivariogram, 1 s to 1 h.

    Parameters
    ----------
    t_s : numpy.ndarray
        Times of the accepted samples, s, increasing.
    resid : numpy.ndarray or callable
        Their dh less the gyro-error model (interpolated between ensemble mid times), degrees;
        or ``resid(idx)`` giving it at the sample indices `idx` (NaN for a sample not to use):
        only the pairs' samples are then computed.
    lags_s : tuple of float, keyword-only
        Lags of the semivariogram, s (rounded to whole sample intervals).
    max_starts : int, keyword-only
        Most first samples of the pairs per lag (an even stride through the samples).

    Returns
    -------
    SampleNoise or None
        None with fewer than 200 pairs at six lags.

    Notes
    -----
    [DERIVED] ``γ(L) = ½ E[(r(t + L) − r(t))²]`` of white + AR(1) noise is
    ``σ_w² + σ_c²(1 − e^{−L/τ})`` for L > 0; the gyro error the model leaves adds ``s L``
    (the wander, locally a random walk), ``q L²`` (a smooth misfit) and
    ``u (1 − cos(2πL/T_S))`` (a Schuler oscillation the model left, T_S = 84.4 min). Each γ(L) is
    ``median(d²)/0.4549/2`` of the lag-L differences (pairs whose time difference is within half
    an interval of L; robust to the turns, where the ensemble-interpolated model misfits), the
    five non-negative coefficients are fitted by non-negative least squares weighted by
    ``√(n_eff/2)/γ`` (n_eff: the pairs independent at that lag, at most span/L) for each τ of
    :data:`TAU_GRID_S` not shorter than :data:`MIN_TAU_INTERVALS` sample intervals, and once
    without the AR(1). Unlike windows detrended within an ensemble or two, the lags reach past
    the e-folding time of a multipath of ten minutes, so its share of the ensemble-mean error
    can be seen.

    [DERIVED] A multipath much slower than the shortest lags is a knee in γ that the wander's
    growth over an hour can hide: on a 3-day cruise the misfit of an AR(1) of 300-600 s and of
    none then differ by a few units of χ² only, and a choice between them (before: keep the
    AR(1) only for a χ² drop of 9) gives either an ensemble-mean variance of white noise, 10×
    too small, or one that takes part of the wander. So no one fit is chosen: every member
    (each τ and the fit without an AR(1)) is kept with its weight from :func:`tau_weights`,
    and the ensemble-mean variance is their weighted mean (:meth:`SampleNoise.ensemble_variance`)
    — what the variogram cannot decide stays in the uncertainty.
    """
    t = np.asarray(t_s, float)
    if callable(resid):
        r_at = resid
    else:
        r_all = np.asarray(resid, float)

        def r_at(idx):
            return r_all[idx]
    if t.size < 1000:
        return None
    dt = float(np.median(np.diff(t[:200001])))  # the stream interval (a contiguous stretch)
    if not np.isfinite(dt) or dt <= 0:
        return None
    vario = _sample_semivariogram(t, r_at, dt, lags_s, max_starts)
    if vario is None:
        return None
    gam, lag, n_pairs = vario
    # relative SE of γ(L) ≈ √(2/n_eff), n_eff the pairs that are independent at that lag
    n_eff = np.minimum(n_pairs, (t[-1] - t[0]) / lag)
    wt = np.sqrt(0.5 * n_eff) / np.maximum(gam, 1e-12)
    x = lag / lag.max()
    schuler = 1.0 - np.cos(2.0 * np.pi * lag / SCHULER_PERIOD_S)
    base = np.column_stack([np.ones_like(lag), x, x**2, schuler])
    coef0, err0 = _nnls_small(base * wt[:, None], gam * wt)
    members = [(err0, float(coef0[0]), 0.0, 0.0)]
    for tau in (x for x in TAU_GRID_S if x >= MIN_TAU_INTERVALS * dt):
        A = np.column_stack([base, 1.0 - np.exp(-lag / tau)]) * wt[:, None]
        coef, err = _nnls_small(A, gam * wt)
        members.append((err, float(coef[0]), float(coef[4]), float(tau)))
    misfit = np.array([m[0] for m in members])
    weights = tau_weights(misfit, lag.size, base.shape[1] + 2)
    _, white, corr, tau = members[int(np.argmin(misfit))]
    return SampleNoise(white_var=white, corr_var=corr, tau_s=tau, interval_s=dt, n_pairs=int(np.median(n_pairs)),
                       weights=tuple(float(w) for w in weights), white_vars=tuple(m[1] for m in members),
                       corr_vars=tuple(m[2] for m in members), taus_s=tuple(m[3] for m in members))


def _sample_semivariogram(t, r_at, dt, lags_s, max_starts):
    """Robust semivariogram of per-sample residuals: (γ deg², lags s, pairs) at the lags with at
    least 200 pairs, or None with fewer than six such lags (:func:`fit_sample_noise`)."""
    starts = np.arange(0, t.size, max(1, t.size // max_starts))
    r0 = r_at(starts)
    gam, lag_used, n_pairs = [], [], []
    for L in sorted({max(1, int(round(x / dt))) for x in lags_s}):
        target = t[starts] + L * dt
        j = np.minimum(np.searchsorted(t, target - 0.5 * dt), t.size - 1)
        good = np.abs(t[j] - target) < 0.5 * dt
        d = r_at(j[good]) - r0[good]
        d = d[np.isfinite(d)]
        if d.size < 200:
            continue
        gam.append(0.5 * float(np.median(d**2)) / 0.4549)
        lag_used.append(L * dt)
        n_pairs.append(d.size)
    if len(gam) < 6:
        return None
    return np.array(gam), np.array(lag_used), np.array(n_pairs, float)


def quiet_ensembles(heading_deg, v_north, *, max_turn_deg=2.0, max_dv=0.5, reach=2) -> np.ndarray:
    """Ensembles far from a manoeuvre: heading and north speed change by less than
    `max_turn_deg` (degrees) and `max_dv` (m/s) between consecutive ensembles over `reach`
    ensembles either side (the gyro error changes within an ensemble in a turn or a speed
    change, which the ensemble-mean model does not follow sample by sample)."""
    h = np.nan_to_num(np.asarray(heading_deg, float))
    v = np.nan_to_num(np.asarray(v_north, float))
    step = (np.abs((np.diff(h) + 180.0) % 360.0 - 180.0) > max_turn_deg) | (np.abs(np.diff(v)) > max_dv)
    busy = np.r_[step, False] | np.r_[False, step]
    out = busy.copy()
    for k in range(1, reach + 1):
        out[k:] |= busy[:-k]
        out[:-k] |= busy[k:]
    return ~out


def attitude_noise_from_residuals(ens, resid, quiet=None) -> SampleNoise | EnsembleNoise | None:
    """The error of the attitude ensemble means of `ens` from the gyro-error model's residuals.

    Parameters
    ----------
    ens : EnsembleDh
        The ensembles (with their accepted samples for stream input).
    resid : numpy.ndarray
        ``dh − model`` at the covered ensembles (``ens.ok``), degrees.
    quiet : numpy.ndarray of bool or None
        Ensembles whose samples the per-sample fit may use (:func:`quiet_ensembles`; None:
        every covered one).

    Returns
    -------
    SampleNoise or EnsembleNoise or None
        Stream input: :func:`fit_sample_noise` of the samples of the covered ensembles less
        the model interpolated linearly between their mid times; otherwise (or when that fit
        is not possible) :func:`fit_ensemble_noise`; None when neither is.
    """
    ok = ens.ok
    tm = ens.mid_time_s[ok]
    if ens.input == "stream" and ens.samples is not None and ens.samples.dh is not None:
        s = ens.samples
        model = ens.dh[ok] - resid  # the model at the covered ensembles, relative to ref

        use = ok if quiet is None else ok & quiet

        def r_at(idx):
            r = (s.dh[idx] - np.interp(s.time_s[idx], tm, model) + 180.0) % 360.0 - 180.0
            return np.where(use[s.ensemble[idx]], r, np.nan)

        fit = fit_sample_noise(s.time_s, r_at)
        if fit is not None:
            return fit
    within = None
    if ens.input == "stream":
        with np.errstate(invalid="ignore", divide="ignore"):
            within = np.where(ens.n_samples > 1, ens.std**2 / np.maximum(ens.n_samples, 1), np.nan)[ok]
    step = float(np.median(ens.length_s[ok])) if ok.any() else float("nan")
    return fit_ensemble_noise(tm, resid, step, within_var=within)
