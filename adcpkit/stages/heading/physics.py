"""The "physics" gap models: gyro errors fitted on first differences of dh.

"physics" (issue 13): the heading harmonics, the steaming error and the Schuler response are
fitted on first differences of consecutive covered ensembles (:func:`fit_physics`), the
Schuler damping over a grid (:func:`fit_physics_grid`), with evidence-chosen Gaussian priors on
the harmonic pairs (:func:`_evidence_prior`); the constant and the slow wander are the
residual, anchored at the gap edges.

"dynamics" (issue 18): the general second-order gyrocompass response to the steaming error
(the "settling" regressor ``S − L_ζ S`` beside S and the band-pass, so that the ballistic gain
and the damping ratio are free), heading harmonics passed through a first-order lag fitted on
a grid, and a hysteresis after turns (the sign of the last turn, :func:`turn_memory`). See the
design choices of :mod:`adcpkit.stages.heading`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from adcpkit.stages.heading._fitting import _cv_residuals, _fold_runs, _lag1_autocorrelation, _solve, _weighted_rms
from adcpkit.stages.heading.motion_errors import biquad_from_rest, sample_means, schuler_filtered

__all__ = [
    "PHYSICS_SET",
    "DYNAMICS_SET",
    "HEADING_LAG_GRID_MINUTES",
    "SETTLING_PRIOR",
    "TURN_PRIOR_DEG",
    "HARMONIC_PRIOR_DEG",
    "HARMONIC_PRIOR_GRID_DEG",
    "HARMONIC_PRIOR_DECAY",
    "PHYSICS_COV_INFLATION",
    "SCHULER_DAMPING_GRID_HOURS",
    "PhysicsFit",
    "DifferencedSystem",
    "differenced_system",
    "prior_sd",
    "fit_physics",
    "fit_physics_grid",
    "heading_track",
    "lagged_harmonics",
    "turn_memory",
]

#: Regressors of the "physics" model (:func:`heading_correction`, ``model="physics"``): the
#: heading harmonics, the steaming error from the GPS velocity and latitude, and the Schuler
#: response to the GPS north acceleration with its damping fitted; the constant and the slow
#: wander are the residual, anchored at the gap edges. Fitted on first differences of dh.
PHYSICS_SET: tuple[str, ...] = ("1", "sin_h", "cos_h", "sin_2h", "cos_2h", "steaming", "schuler")

#: Regressors of the "dynamics" model (``model="dynamics"``): those of :data:`PHYSICS_SET`
#: with the harmonics passed through a first-order lag (e-folding time from
#: :data:`HEADING_LAG_GRID_MINUTES`, 0: none), plus ``settling`` = ``S − L_ζ S`` (degrees for a
#: unit coefficient, :func:`~adcpkit.stages.heading.schuler_filtered` ``kind="settling"``; with
#: S and the band-pass it spans every second-order gyrocompass response to the steaming
#: error, whatever its ballistic gain) and ``turn`` = the direction of the last turn (+1 right,
#: −1 left, dimensionless; a hysteresis after turns, :func:`turn_memory`).
DYNAMICS_SET: tuple[str, ...] = PHYSICS_SET + ("settling", "turn")

#: e-folding times of the heading-harmonic lag tried by the "dynamics" model, minutes.
HEADING_LAG_GRID_MINUTES: tuple[float, ...] = (0.0, 10.0, 20.0, 40.0)

#: [ASSUMPTION] Prior sd of the ``settling`` coefficient (a ballistic gain off the matched one
#: by b − 1; gyrocompass designs match it within about ±1), dimensionless.
SETTLING_PRIOR = 1.0

#: [ASSUMPTION] Prior sd of the ``turn`` (hysteresis) coefficient, degrees.
TURN_PRIOR_DEG = 0.3

#: [ASSUMPTION] Prior sd of each heading-harmonic coefficient of the physics model, degrees:
#: heading-dependent gyro errors of 1.4-3.4° peak have been reported on poor gyros (method
#: notes §9.3); 1° per coefficient bounds the extrapolation to headings never steamed with
#: attitude and does not bias well-covered fits.
HARMONIC_PRIOR_DEG = 1.0

#: [ASSUMPTION, Monte Carlo] Variance factor on the physics model's coefficient covariance.
#: The robust covariance still treats the differenced rows as independent, but the regressor
#: errors of the few rows that identify the coefficients share a sign (every stop, every
#: start), so the fill error that the coefficients cause is about 1.4× the formal one
#: (``benchmarks/mc_heading_gaps.py``, 16 seeds, 10-h gaps with turns); 2 (1.41× in sd).
PHYSICS_COV_INFLATION = 2.0

#: Damping e-folding times tried for the Schuler regressor of the "physics" and "dynamics"
#: models, hours: ζ = 1/(ω τ) from 1 (0.224 h, critically damped) through 0.3 (0.75 h, a gyro
#: whose swing falls to a third per half period) to 0.037 (6 h).
SCHULER_DAMPING_GRID_HOURS: tuple[float, ...] = (0.224, 0.3, 0.4, 0.55, 0.75, 1.0, 1.25, 1.5, 1.8,
                                                  2.1, 2.5, 3.0, 4.0, 6.0)

#: Prior sd values tried for each heading-harmonic pair of the physics model (type-II
#: maximum likelihood, :func:`_evidence_prior`), degrees; capped at :data:`HARMONIC_PRIOR_DEG`.
HARMONIC_PRIOR_GRID_DEG = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0)

#: [ASSUMPTION] The prior sd of the second heading harmonic is at most this fraction of the
#: first's: a heading-dependent gyro error is a smooth function of heading (a Sobolev-type
#: prior, coefficient sd falling as 1/m). Over the half circle of headings a ±90° station slew
#: pattern sees, cos h and cos 2h differ only in curvature and the evidence alone cannot tell
#: them apart: without this order the 10-h/four-turn Monte Carlo gap is 0.151° rms instead of
#: 0.136° (0.34° instead of 0.21° on its worst-covered seed). A gyro whose second harmonic is
#: larger than its first is fitted with a prior that is too tight for it (docs/validation.md, "Heading through long gaps").
HARMONIC_PRIOR_DECAY = 0.5


@dataclass(frozen=True)
class PhysicsFit:
    """The "physics" model fitted on the covered rows (:func:`fit_physics`).

    Attributes
    ----------
    cv : float
        Blocked CV rms of the anchored prediction, degrees (NaN: too few rows to fit).
    coef : numpy.ndarray or None
        Coefficients of the :data:`PHYSICS_SET` columns (the constant first), degrees per unit.
    cov : numpy.ndarray or None
        Their covariance (NaN except the constant's with ``with_cov=False``), degrees² per unit².
    se : numpy.ndarray or None
        Their standard errors, degrees per unit.
    rho : float
        Lag-1 autocorrelation of the fit residuals of the covered rows.
    fit_rms : float
        Weighted rms of those residuals about their mean, degrees.
    rss : float
        Residual sum of squares of the differenced rows, degrees² (compares damping times and
        lags).
    damping_hours : float
        Damping time of the ``schuler`` column, hours (:func:`fit_physics_grid`; NaN before).
    design : numpy.ndarray or None
        The regressors at every ensemble (:func:`fit_physics_grid`).
    lag_minutes : float
        e-folding time of the harmonics' lag, minutes (0: none; NaN before the grid search).
    """

    cv: float
    coef: np.ndarray | None = None
    cov: np.ndarray | None = None
    se: np.ndarray | None = None
    rho: float = float("nan")
    fit_rms: float = float("nan")
    rss: float = float("nan")
    damping_hours: float = float("nan")
    design: np.ndarray | None = None
    lag_minutes: float = float("nan")


def fit_physics(X, y, w, t, fold, max_step_s, prior_deg=None, with_cov=True, steaming_col=4) -> PhysicsFit:
    """The "physics" model on the covered rows: coefficients from first differences, blocked CV.

    X (covered rows, time-ordered) holds the :data:`PHYSICS_SET` columns, the constant first.
    The constant and the slow wander cancel in the differences of consecutive covered rows (at
    most `max_step_s` apart), so the heading, steaming and Schuler coefficients are fitted on
    what changes fast (turns, accelerations, slews) and are not biased by the wander; the
    constant is the weighted mean residual. The CV prediction of a blanked fold is the model
    plus the training residuals at the two bracketing rows interpolated linearly in time (the
    anchoring), as for the anchored variant of the other sets.

    `prior_deg` (one value per non-constant column, NaN: none) caps the sd of a zero-mean
    Gaussian prior on the coefficient; for the four harmonics the sds are chosen below it by
    the evidence (:func:`_evidence_prior`). The rows are weighted by their inverse variance
    (:func:`_difference_weights`), so the prior enters as ``1/prior²``: the heading harmonics
    are identified only at the headings steamed with attitude, and the prior keeps their
    extrapolation to unseen headings within what the data support. `with_cov=False` skips the
    coefficient covariance (NaN), for the damping grid search. `steaming_col` (index among the
    non-constant columns, None: off) is the regressor corrected for its measurement noise.
    `fold` None skips the blocked CV (cv NaN).
    """
    m, p = X.shape
    ns = differenced_system(X, y, t, max_step_s, prior_deg=prior_deg, steaming_col=steaming_col)
    if ns is None:
        return PhysicsFit(cv=float("nan"), rss=float("inf"))
    Xd, ib, D, dy, wd, Dw, A, b, prior_prec = ns.Xd, ns.ib, ns.D, ns.dy, ns.wd, ns.Dw, ns.A, ns.b, ns.prior_prec
    cv = float("nan") if fold is None else _differenced_cv(Xd, y, w, t, fold, D, Dw, dy, A, b, ib)
    beta = _solve(A, b)
    rd = dy - D @ beta
    rho_c = min(max(_lag1_autocorrelation(rd), 0.0), 0.999)
    if with_cov:
        cov_d = _sandwich_covariance(D, wd, rd, A, beta, prior_prec, rho_c)
    else:
        cov_d = np.full((p - 1, p - 1), np.nan)
    resid = y - Xd @ beta
    c0 = float(np.sum(w * resid) / np.sum(w))
    r_all = resid - c0
    fit_rms = _weighted_rms(r_all, w)
    rho_r = _lag1_autocorrelation(r_all)
    rc = min(max(rho_r, 0.0), 0.999)
    n_eff = max(m * (1 - rc) / (1 + rc), 1.0)
    cov = np.zeros((p, p))
    cov[0, 0] = float(np.sum(w * r_all**2) / np.sum(w)) / n_eff
    cov[1:, 1:] = cov_d
    return PhysicsFit(cv=cv, coef=np.r_[c0, beta], cov=cov, se=np.sqrt(np.clip(np.diag(cov), 0, None)),
                      rho=rho_r, fit_rms=fit_rms,
                      # sum of squares of the differenced rows: the same rows and data for every
                      # damping and lag (the robust row variance behind `wd` is set by the quiet
                      # rows and would not see the turns and stops that tell the forms apart)
                      rss=float(np.sum(rd**2)))


@dataclass(frozen=True)
class DifferencedSystem:
    """The weighted normal equations of the physics model on first differences (:func:`fit_physics`).

    Attributes
    ----------
    Xd : numpy.ndarray (m, p − 1)
        The non-constant columns at the covered rows, units of the regressors.
    ib : numpy.ndarray of int
        Second row of each differenced pair (the first is ``ib − 1``).
    D : numpy.ndarray (k, p − 1)
        Differenced regressors, units of the regressors.
    dy : numpy.ndarray (k,)
        Differenced dh, degrees.
    wd : numpy.ndarray (k,)
        Inverse-variance weights of the differenced rows, degrees⁻².
    Dw : numpy.ndarray (k, p − 1)
        ``D · wd``.
    A : numpy.ndarray (p − 1, p − 1)
        Normal matrix: errors-in-variables corrected and with the prior precision added.
    b : numpy.ndarray (p − 1,)
        Right-hand side ``Dwᵀ dy``, degrees · units · degrees⁻².
    prior_prec : numpy.ndarray (p − 1,)
        Prior precision of each coefficient on the diagonal of `A` (0: none), per unit².
    """

    Xd: np.ndarray
    ib: np.ndarray
    D: np.ndarray
    dy: np.ndarray
    wd: np.ndarray
    Dw: np.ndarray
    A: np.ndarray
    b: np.ndarray
    prior_prec: np.ndarray

    def coef_without(self, train) -> np.ndarray:
        """Coefficients (non-constant columns) refitted without the rows where `train` is False.

        A differenced pair is left out when either of its rows is; the weights, the
        errors-in-variables correction and the prior stay those of the whole fit (a held-out
        block is a small part of the rows that set them).
        """
        out = ~(train[self.ib] & train[self.ib - 1])
        A = self.A - self.Dw[out].T @ self.D[out]
        b = self.b - self.Dw[out].T @ self.dy[out]
        return _solve(A, b)


def differenced_system(X, y, t, max_step_s, *, prior_deg=None, steaming_col=4) -> DifferencedSystem | None:
    """The normal equations of :func:`fit_physics` (same arguments; None with too few pairs)."""
    p = X.shape[1]
    Xd = X[:, 1:]
    ia = np.flatnonzero(np.diff(t) <= max_step_s)  # consecutive rows (ia, ia + 1)
    ib = ia + 1
    D = Xd[ib] - Xd[ia]
    dy = y[ib] - y[ia]
    if ib.size < p + 2:
        return None
    wd = _difference_weights(D, dy)
    Dw = D * wd[:, None]
    A = Dw.T @ D
    b = Dw.T @ dy
    if steaming_col is not None:
        # [DERIVED] errors in variables: the steaming regressor comes from GPS velocities whose
        # noise (SA: ~0.13 m/s per 5-min ensemble, 0.016° of S) is in every difference row,
        # while its signal is in the few rows where the north speed changes; least squares is
        # then diluted by var(signal)/(var(signal) + var(noise)) (0.85–0.9, the factor fitted
        # 0.22–0.28 for 0.3). Corrected least squares (Fuller 1987, §1.2) removes the noise
        # variance, estimated robustly from all rows (most are quiet), from the normal matrix.
        g = D[:, steaming_col] ** 2
        noise_var = float(np.median(g)) / 0.4549
        A[steaming_col, steaming_col] -= min(float(np.sum(wd)) * noise_var,
                                             0.5 * A[steaming_col, steaming_col])
    prior_prec = np.zeros(p - 1)
    if prior_deg is not None:
        # weights are 1/variance (deg^-2), so the prior enters as 1/prior²
        pr = np.asarray(prior_deg, float)
        pr = _evidence_prior(A, b, wd, D, dy, pr)
        prior_prec = np.where(np.isfinite(pr), 1.0 / np.where(np.isfinite(pr), pr, 1.0) ** 2, 0.0)
        A = A + np.diag(prior_prec)
    return DifferencedSystem(Xd=Xd, ib=ib, D=D, dy=dy, wd=wd, Dw=Dw, A=A, b=b, prior_prec=prior_prec)


def _differenced_cv(Xd, y, w, t, fold, D, Dw, dy, A, b, ib):
    """Blocked CV rms of the anchored physics prediction, degrees (NaN with fewer than 2 folds).

    Each fold's coefficients come from the normal equations `A`, `b` of the differenced rows
    less the rows of that fold: a difference row is left out with the fold of either of its two
    ends (`ib` − 1 and `ib`).
    """
    p1 = Xd.shape[1]
    f_hi, f_lo = fold[ib], fold[ib - 1]
    n_folds = int(fold.max()) + 1
    A_f = np.zeros((n_folds, p1, p1))
    b_f = np.zeros((n_folds, p1))
    bounds = np.searchsorted(f_hi, np.arange(n_folds + 1))  # f_hi is non-decreasing
    for f in np.flatnonzero(np.diff(bounds) > 0):
        sl = slice(bounds[f], bounds[f + 1])
        A_f[f] = Dw[sl].T @ D[sl]
        b_f[f] = Dw[sl].T @ dy[sl]
    for r in np.flatnonzero(f_lo != f_hi):
        A_f[f_lo[r]] += np.outer(Dw[r], D[r])
        b_f[f_lo[r]] += Dw[r] * dy[r]
    starts, ends, run_of_row = _fold_runs(fold)
    if starts.size < 2:
        return float("nan")
    present = fold[starts]
    coef_f = _solve(A[None] - A_f[present], b[None] - b_f[present])  # (folds, p-1)
    _, ra = _cv_residuals(Xd, y, t, coef_f, starts, ends, run_of_row)
    return _weighted_rms(ra, w)


def _sandwich_covariance(D, wd, rd, A, beta, prior_prec, rho_c):
    """Robust covariance of the non-constant physics coefficients, degrees² per unit².

    [DERIVED] Robust to the unequal errors of the rows: the few rows that identify the
    coefficients (slews, turns, speed changes) are also where the dynamic regressors err most,
    so the textbook (DᵀWD)⁻¹σ² is too small (Monte Carlo: 2× on the fill). Sandwich
    ``A⁻¹(Σ w²ẽ²DᵢDᵢᵀ + P)A⁻¹`` with leverage-corrected residuals ``ẽ = e/(1 − hᵢᵢ)`` (HC3)
    and the shrinkage bias ``A⁻¹Pβ`` of the prior precision P, its second moment taken as
    ``P(P⁻¹ + β̂β̂ᵀ)P`` (with correct weights, Gaussian errors and β drawn from the prior the
    first part alone gives the posterior covariance A⁻¹; the evidence-chosen prior can be
    tighter than the harmonic the data hold, hence β̂β̂ᵀ), inflated for lag-1 autocorrelation
    `rho_c` of the differenced residuals `rd` and by :data:`PHYSICS_COV_INFLATION`.
    """
    A_inv = np.linalg.pinv(A)
    lev = np.clip(wd * np.sum((D @ A_inv) * D, axis=1), 0.0, 0.99)
    et = wd * rd / (1.0 - lev)
    P = np.diag(prior_prec)
    Pb = P @ beta
    meat = (D * et[:, None] ** 2).T @ D + P + np.outer(Pb, Pb)
    return A_inv @ meat @ A_inv * (1 + rho_c) / (1 - rho_c) * PHYSICS_COV_INFLATION


def heading_track(tmid_s, heading_deg, samples=None):
    """The gyro heading as one unwrapped time series: (times s, degrees clockwise from north).

    The ensemble means at the ensemble mid times, and the gyro headings of the accepted
    attitude samples where there are any (`samples` = ``(t_s, k, gyro_heading_deg, n_ens)``,
    as for the harmonics), so that a turn is placed to within a sample interval where the
    stream exists and to within an ensemble elsewhere.
    """
    t = np.asarray(tmid_s, float)
    h = np.nan_to_num(np.asarray(heading_deg, float), nan=0.0)
    if samples is not None and samples[0].size:
        ts, ks, hs, _ = samples
        has = np.zeros(t.size, bool)
        has[ks] = True
        t = np.r_[t[~has], ts]
        h = np.r_[h[~has], hs]
        order = np.argsort(t, kind="stable")
        t, h = t[order], h[order]
    return t, np.rad2deg(np.unwrap(np.deg2rad(h)))


def lagged_harmonics(track, forcing, samples, lag_minutes):
    """Heading harmonics passed through a first-order lag, per ensemble (n_ens, 4).

    (sin h, cos h, sin 2h, cos 2h) of the gyro heading `track` (:func:`heading_track`)
    interpolated to the forcing grid (:func:`~adcpkit.stages.heading.schuler_forcing`), each
    through ``τ y' + y = x`` (starting in equilibrium), averaged per ensemble as the Schuler
    regressor (over the accepted samples, :func:`~adcpkit.stages.heading.motion_errors.sample_means`).
    """
    grid_s, _, gm, tm = forcing
    h = np.deg2rad(np.interp(gm, *track))
    cols = (np.sin(h), np.cos(h), np.sin(2 * h), np.cos(2 * h))
    tau = float(lag_minutes) * 60.0
    r = np.exp(-grid_s / tau) if tau > 0 else 0.0
    out = np.empty((tm.size, 4))
    for j, c in enumerate(cols):
        # τ y' + y = x from equilibrium, as lfilter([1 - r], [1, -r], c, zi=[r c[0]]) (no scipy.signal)
        y = biquad_from_rest(np.array([1.0 - r, 0.0, 0.0]), np.array([1.0, -r, 0.0]), c) if tau > 0 else c
        out[:, j] = np.interp(tm, gm, y) if samples is None else sample_means(gm, y, samples)
    return out


def turn_memory(track, forcing, samples, *, min_rate_deg_s=0.05):
    """Direction of the last turn per ensemble: +1 after a right turn, −1 after a left, 0 before.

    From the gyro heading `track` (:func:`heading_track`) on the forcing grid: the sign of the
    heading rate where it exceeds `min_rate_deg_s` (degrees per second), held in between;
    averaged per ensemble as the Schuler regressor (an ensemble holding a turn gets a value in
    between).
    """
    _, _, gm, tm = forcing
    h = np.interp(gm, *track)
    rate = np.gradient(h, gm) if gm.size > 1 else np.zeros(gm.size)
    turning = np.abs(rate) > min_rate_deg_s
    idx = np.maximum.accumulate(np.where(turning, np.arange(gm.size), -1))
    y = np.where(idx >= 0, np.sign(rate[np.maximum(idx, 0)]), 0.0)
    return np.interp(tm, gm, y) if samples is None else sample_means(gm, y, samples)


class DesignCache:
    """The regressors of the physics and dynamics models for each damping and lag, computed once.

    Parameters
    ----------
    X6 : numpy.ndarray (n_ens, 6)
        Constant, the four harmonics (of the accepted samples' gyro headings) and the steaming
        error at every ensemble.
    forcing : tuple or None
        :func:`~adcpkit.stages.heading.schuler_forcing` of the cruise (None: zero responses).
    samples : tuple or None
        Accepted samples to average over (:func:`~adcpkit.stages.heading.schuler_filtered`).
    track : tuple of numpy.ndarray
        The gyro heading as a time series (:func:`heading_track`; lag and turn regressors).
    period_s : float
        Schuler period, s.
    """

    def __init__(self, X6, forcing, samples, track, period_s):
        self.X6 = X6
        self.forcing = forcing
        self.samples = samples
        self.track = track
        self.period_s = period_s
        self._cols: dict = {}

    def _col(self, key):
        if key not in self._cols:
            kind, value = key
            if kind == "lag":
                out = (self.X6[:, 1:5] if value == 0 or self.forcing is None
                       else lagged_harmonics(self.track, self.forcing, self.samples, value))
            elif self.forcing is None:
                out = np.zeros(self.X6.shape[0])
            elif kind == "turn":
                out = turn_memory(self.track, self.forcing, self.samples)
            else:
                out = schuler_filtered(self.forcing, self.period_s, float(value), self.samples, kind=kind)
            self._cols[key] = np.nan_to_num(out, nan=0.0)
        return self._cols[key]

    def design(self, damping_hours, *, dynamics=False, lag_minutes=0.0):
        """The :data:`PHYSICS_SET` (or :data:`DYNAMICS_SET`) regressors at every ensemble."""
        cols = [self.X6[:, :1], self._col(("lag", float(lag_minutes))), self.X6[:, 5:6],
                self._col(("bandpass", float(damping_hours)))[:, None]]
        if dynamics:
            cols += [self._col(("settling", float(damping_hours)))[:, None], self._col(("turn", 0.0))[:, None]]
        return np.column_stack(cols)


def prior_sd(dynamics: bool) -> tuple:
    """Prior sd of each non-constant coefficient of the physics (or dynamics) model, degrees per unit (NaN: flat)."""
    harm = (HARMONIC_PRIOR_DEG,) * 4 + (np.nan, np.nan)
    return harm + (SETTLING_PRIOR, TURN_PRIOR_DEG) if dynamics else harm


def fit_physics_grid(cache: DesignCache, ok, y, w, t, fold, max_step_s, *, damping_grid_hours,
                     dynamics=False, lag_grid_minutes=(0.0,), with_cov=True) -> PhysicsFit | None:
    """The physics (or dynamics) model with its damping (and lag) chosen by the differenced likelihood.

    Parameters
    ----------
    cache : DesignCache
        The regressors for every damping and lag.
    ok : numpy.ndarray of bool
        The rows (ensembles) fitted.
    y, w, t : numpy.ndarray
        On the `ok` rows: dh relative to the cruise mean (degrees), weights, mid times (s).
    fold : numpy.ndarray or None
        Blocked-CV fold of each `ok` row (None: no blocked CV).
    max_step_s : float
        Largest time between consecutive rows that are differenced, s.
    damping_grid_hours : tuple of float, keyword-only
        Damping e-folding times tried, hours.
    dynamics : bool, keyword-only
        Fit :data:`DYNAMICS_SET` (True) or :data:`PHYSICS_SET`.
    lag_grid_minutes : tuple of float, keyword-only
        Harmonic lags tried (dynamics), minutes; searched after the damping, at the best one.
    with_cov : bool, keyword-only
        Compute the coefficient covariance of the chosen damping and lag.

    Returns
    -------
    PhysicsFit or None
        The fit (`damping_hours`, `lag_minutes`, `design` set) of the grid point with the best
        differenced Gaussian likelihood (None if none could be fitted).
    """
    prior = prior_sd(dynamics)
    best = None

    def trial(d, lag):
        Xp = cache.design(d, dynamics=dynamics, lag_minutes=lag)
        fp = fit_physics(Xp[ok], y, w, t, None, max_step_s, prior_deg=prior, with_cov=False)
        return dataclasses.replace(fp, damping_hours=float(d), lag_minutes=float(lag), design=Xp)

    grid = list(damping_grid_hours)
    # the dynamics model: every other damping, then the neighbours of the best (its rss is
    # smooth in the damping; 9 of 14 fits)
    first = grid[::2] if dynamics and len(grid) > 4 else grid
    for d in first:
        fp = trial(d, 0.0)
        if np.isfinite(fp.rss) and (best is None or fp.rss < best.rss):
            best = fp
    if best is None:
        return None
    if len(first) < len(grid):
        k = grid.index(best.damping_hours)
        for d in grid[max(k - 1, 0) : k + 2]:
            if d in first:
                continue
            fp = trial(d, 0.0)
            if np.isfinite(fp.rss) and fp.rss < best.rss:
                best = fp
    if dynamics:
        for lag in lag_grid_minutes:
            if lag == best.lag_minutes:
                continue
            fp = trial(best.damping_hours, lag)
            if np.isfinite(fp.rss) and fp.rss < best.rss:
                best = fp
    if not (with_cov or fold is not None):
        return best
    fit = fit_physics(best.design[ok], y, w, t, fold, max_step_s, prior_deg=prior, with_cov=with_cov)
    return dataclasses.replace(fit, damping_hours=best.damping_hours, lag_minutes=best.lag_minutes,
                               design=best.design)


def _evidence_prior(A, b, wd, D, dy, prior_max):
    """Prior sd of the first and of the second heading harmonics by type-II maximum likelihood.

    [DERIVED] ``log p(dy | τ₁, τ₂)`` of the weighted differenced regression with zero-mean
    Gaussian priors of sd τ₁ on (a₁, b₁) and τ₂ on (a₂, b₂) (the first four columns) and the
    other columns' priors as given (NaN: flat):
    ``−½(rᵀWr + βᵀPβ) − ½ log|A + P| + ½ log|P|``, maximised over
    :data:`HARMONIC_PRIOR_GRID_DEG` (capped at the harmonics' `prior_max`) with ``τ₂ ≤``
    :data:`HARMONIC_PRIOR_DECAY` ``·τ₁``. Over a half circle of headings
    cos h and cos 2h differ only in curvature, so the data leave one combination of (b₁, b₂)
    nearly free; a fixed loose prior lets noise set it, and with it the reciprocal heading
    (``f(h + 180°) − f(h) = −2(a₁ sin h + b₁ cos h)``). The evidence lets the data say how
    large each harmonic pair is.
    """
    pr = np.asarray(prior_max, float)
    has = np.isfinite(pr)
    if pr.size < 4 or not has[:4].all():
        return pr
    cap = float(np.max(pr[:4]))
    grid = [g for g in HARMONIC_PRIOR_GRID_DEG if g <= cap + 1e-12] or [cap]
    pairs = [(t1, t2) for t1 in grid for t2 in grid if t2 <= HARMONIC_PRIOR_DECAY * t1 + 1e-12] or [(cap, cap)]
    sd = np.repeat(pr[None, :], len(pairs), axis=0)
    sd[:, :2] = np.array([p[0] for p in pairs])[:, None]
    sd[:, 2:4] = np.array([p[1] for p in pairs])[:, None]
    P = np.where(has, 1.0 / np.where(has, sd, 1.0) ** 2, 0.0)  # (pairs, p)
    Ap = A[None] + P[:, :, None] * np.eye(pr.size)[None]
    sign, logdet = np.linalg.slogdet(Ap)
    pos = sign > 0  # a singular or indefinite system (e.g. a zero steaming column without fixes) has no evidence
    if not pos.any():
        return pr
    beta = np.linalg.solve(Ap[pos], np.broadcast_to(b, P[pos].shape)[..., None])[..., 0]
    # rᵀWr from the normal equations (A is DᵀWD, with the errors-in-variables correction;
    # b is DᵀW dy)
    yy = float(np.sum(wd * dy**2))
    Pp = P[pos]
    quad = yy - 2.0 * beta @ b + np.einsum("ki,ij,kj->k", beta, A, beta) + np.sum(Pp * beta**2, axis=1)
    ev = -0.5 * quad - 0.5 * logdet[pos] + 0.5 * np.sum(np.log(np.where(has, Pp, 1.0)), axis=1)
    if not np.isfinite(ev).any():
        return pr
    return sd[pos][int(np.argmax(ev))]


def _difference_weights(D, dy):
    """Inverse-variance weights of the differenced rows of the physics fit, deg⁻².

    One variance for every row: the robust (median-based) variance of the residuals of an
    unweighted least-squares fit, so that a Gaussian prior in degrees enters the normal
    equations on the same scale (``1/prior²``) and large transients do not inflate it.
    [ASSUMPTION] Rows are not weighted by how much the ship accelerated: the rows where the
    speed changes are the ones that identify the steaming and Schuler coefficients
    (down-weighting them biased the steaming factor low by ~30 % in the Monte Carlo).
    """
    m = dy.size
    beta = _solve(D.T @ D, D.T @ dy)
    e2 = (dy - D @ beta) ** 2
    s0 = max(float(np.median(e2)) / 0.4549 if m else 1.0, 1e-8)
    return np.full(m, 1.0 / s0)

