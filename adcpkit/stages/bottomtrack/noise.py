"""The noise of a bottom-track fit: GPS position noise and the random walk of the integrated BT.

- [ASSUMPTION] The AR(1) factor ``√((1+ρ)/(1−ρ))`` uses ρ, the lag-1 autocorrelation of the
  complex residual series. Displacement form: ρ̂ is biased low by about (2 + 4ρ)/M after the
  intercept-and-slope fit (a 16-seed check gave 0.03 for a true 0.19 at M = 22, 0.68 for 0.72
  at M = 164), so ``ρ = (M·ρ̂ + 2)/(M − 4)`` is used, floored at 0 (never deflate below the
  white-noise SE) and capped at 0.99 (:func:`rho_bias_corrected`). The velocity form keeps
  negative ρ, clipped to [−0.95, 0.99] (adjacent fix velocities share a fix, ρ ≈ −½ for white
  position noise, method notes §4.2 caveat). Pitfall 19. The displacement residuals have a
  smooth heading drift projected out first when it is significant
  (:mod:`adcpkit.stages.bottomtrack.heading_drift`).
- [DERIVED] Noise model (``se="model"``, default): the fit's position misfit is GPS noise
  plus the random walk that white BT velocity noise integrates to (§4.3 eq. 4.7), which
  dominates with modern GPS (the GPS-residual SE alone was ~3× too small there). Walk variance
  of the estimate ``ẑ = Σ λ_j P_j``: ``β·Σ_k T_k·|Σ_j λ_j a_jk|²`` per component (``a_jk`` the
  part of ensemble k integrated up to position j; :func:`walk_variance`), β from the BT
  velocity scatter (third differences of the ensemble BT velocities, per-ensemble variance
  β/T_k ∝ 1/ping count; :func:`bt_walk_rate`) unless the positions reject it
  (:mod:`~adcpkit.stages.bottomtrack.pooled_noise`: a yawing ship's own velocity changes made
  it 4-16 times too large). Small samples: Satterthwaite ``1/ν = f_p²/ν_p + f_β²/ν_β``
  (shares f, ν_p of the GPS part, ``ν_β = 2/Var(ln β̂)``; :func:`model_variance`), and the SE
  times ``√(ν/(ν − 2))`` when ν < :data:`INFLATE_BELOW_DOF` (ν floored at
  :data:`MIN_EFFECTIVE_DOF`; :func:`dof_inflation`), so that short, strongly correlated
  segments get an SE that a t-distributed z needs.
- [DERIVED] GPS part, with the correlation pooled over the cruise (``gps_correlation="cruise"``,
  default): the GPS error process is the receiver's and the era's, not a segment's, so its
  correlation time τ is estimated once, by restricted maximum likelihood over every segment's
  residuals (each through its own fit's projection), with the BT walk in the likelihood
  (:func:`~adcpkit.stages.bottomtrack.pooled_noise.pooled_noise`; the walk-free
  :func:`reml_gps_tau` took the walk for slow GPS noise: 77-96 s for a true 60 s). Every fit
  then gets its GPS variance ``σ̂²·Re(λᴴΣ_τλ)`` from τ with its exact position weights and its
  own level ``σ̂² = (Σ|r|² − β·tr(RK))/tr(RΣ_τ)``: the residuals' sum of squares less what
  the walk is expected to leave in them (:func:`walk_residual_trace`), so the walk is counted
  once, not in the residual SE and again as β·W (dof ``tr(RΣ)²/tr((RΣ)²)`` times the GPS share
  squared; :meth:`GpsNoise.variance`, :func:`gps_variance`). With ``"segment"``, and for fits
  of more than :data:`GPS_EXACT_MAX_POINTS` positions, the GPS part is the AR(1) SE of the
  fit's own residuals (which hold the walk too). σ is not pooled: a heading drift one
  segment's F test misses would be spread over the others (docs/validation.md,
  "Bottom-track SEs").
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import linalg as _linalg

from adcpkit.stages.bottomtrack.heading_drift import (
    HEADING_DRIFT_TERMS,
    drift_is_significant,
    without_heading_drift,
)
from adcpkit.stages.bottomtrack.integration import ensemble_weights

__all__ = [
    "MIN_EFFECTIVE_DOF",
    "INFLATE_BELOW_DOF",
    "GPS_TAU_GRID_S",
    "GPS_EXACT_MAX_POINTS",
    "GPS_WHITE_FLOOR",
    "ou_gram",
    "lag1_autocorrelation",
    "rho_bias_corrected",
    "ResidualNoise",
    "displacement_noise",
    "velocity_noise",
    "ar1_dof",
    "GpsNoise",
    "gps_dof",
    "reml_gps_tau",
    "gps_variance",
    "bt_walk_rate",
    "walk_variance",
    "walk_residual_trace",
    "model_variance",
    "dof_inflation",
]

#: Fewest effective degrees of freedom credited to a model SE (its small-sample inflation
#: ``√(ν/(ν − 2))`` is at most √3 = 1.73).
MIN_EFFECTIVE_DOF = 3.0

#: The small-sample inflation is applied below this effective dof (above it, < 7 %, and the
#: p10 Monte Carlo showed the uninflated SE of long runs already slightly conservative:
#: z-std 0.84-0.88 with it, 0.90-0.97 without; docs/validation.md, "Bottom-track SEs").
INFLATE_BELOW_DOF = 16.0


#: Correlation times (s) searched for the GPS noise, τ = 0 (white) first.
GPS_TAU_GRID_S = np.concatenate([[0.0], np.logspace(0.0, 5.0, 41)])

#: Largest number of positions for the exact small-sample GPS noise moments (an M×M
#: covariance); longer fits keep the asymptotic AR(1) factor, exact enough there.
GPS_EXACT_MAX_POINTS = 1000

#: White floor ε added to the GPS noise correlation matrix (a fraction of σ², dimensionless):
#: keeps it positive definite when τ is long or two positions share a time stamp.
GPS_WHITE_FLOOR = 1e-9


# --------------------------------------------------------------------------------------------
# the residuals' noise level and lag-1 correlation (the AR(1) factor)
# --------------------------------------------------------------------------------------------

def lag1_autocorrelation(r: np.ndarray) -> float:
    """Lag-1 autocorrelation ``Re Σ r̄_j r_{j+1} / Σ |r_j|²`` of a complex series (0 for fewer
    than 3 values or an all-zero series; dimensionless)."""
    den = float(np.sum(np.abs(r) ** 2))
    if r.size < 3 or den == 0:
        return 0.0
    return float(np.real(np.sum(np.conj(r[:-1]) * r[1:])) / den)


def rho_bias_corrected(r: np.ndarray, M: int) -> float:
    """ρ of displacement residuals `r` of an M-position fit with the small-sample bias of the
    residual autocorrelation after an intercept-and-trend-like fit, ``E[ρ̂] ≈ ρ − (2 + 4ρ)/M``,
    undone and clipped to [0, 0.99] (module docstring, [ASSUMPTION])."""
    return float(np.clip((M * lag1_autocorrelation(r) + 2.0) / (M - 4.0), 0.0, 0.99))


@dataclass(frozen=True, eq=False)
class ResidualNoise:
    """The noise level of a fit's residuals.

    Attributes
    ----------
    r : numpy.ndarray
        The residuals it is estimated from (complex; m for the displacement form, with the
        heading drift projected out when significant; m/s for the velocity form).
    s : float
        Per-component residual standard deviation, m (displacement form,
        ``√(Σ|r|²/(2M−4−a−d))``) or m/s (velocity form, ``√(Σ|r|²/(2M−2))``).
    rho : float
        Lag-1 autocorrelation of `r` as estimated (dimensionless).
    rho_used : float
        ρ used in the AR(1) factor: bias-corrected and clipped (module docstring).
    n_drift : int
        Heading-drift terms projected out of `r` (0 or :data:`HEADING_DRIFT_TERMS`).
    dof : float
        Residual degrees of freedom ``2M − 4 − a − d`` (velocity form ``2M − 2``).
    n_arm : int
        Real lever-arm parameters of the fit, a (0 or 2, :mod:`~adcpkit.stages.bottomtrack.lever_arm`).
    """

    r: np.ndarray = field(repr=False)
    s: float
    rho: float
    rho_used: float
    n_drift: int
    dof: float
    n_arm: int = 0

    @property
    def ar1_inflation(self) -> float:
        """``√((1+ρ)/(1−ρ))`` with ρ = `rho_used` (dimensionless; pitfall 19)."""
        return float(np.sqrt((1 + self.rho_used) / (1 - self.rho_used)))

    @property
    def n_extra(self) -> int:
        """Real parameters beyond the start position and z: the lever arm's and the drift's."""
        return self.n_arm + self.n_drift


def displacement_noise(r, M, tf, edges, X, z, D, arm=None) -> ResidualNoise:
    """Noise level of the residuals `r` (complex m, the M used positions at times `tf`, s) of a
    displacement fit ``P = c + z·D (+ r·g)`` (`D` the integrated BT there, `X` the BT
    velocities between `edges`, `arm` the lever-arm column g when the fit has one), with a
    significant smooth heading drift projected out first."""
    extra = () if arm is None else (arm, 1j * arm)
    n_base = 4 + len(extra)
    r_noise, n_drift = r, 0
    if 2 * M - n_base - HEADING_DRIFT_TERMS > 0:  # residual dof remain (3 fixes: none)
        r_d = without_heading_drift(r, tf, edges, X, z, D, HEADING_DRIFT_TERMS, extra)
        if drift_is_significant(r, r_d, M, HEADING_DRIFT_TERMS, rho_bias_corrected(r_d, M), n_base=n_base):
            r_noise, n_drift = r_d, HEADING_DRIFT_TERMS
    dof = 2.0 * M - n_base - n_drift
    s = float(np.sqrt(np.sum(np.abs(r_noise) ** 2) / dof)) if dof > 0 else np.nan
    return ResidualNoise(r=r_noise, s=s, rho=lag1_autocorrelation(r_noise),
                         rho_used=rho_bias_corrected(r_noise, M), n_drift=n_drift,
                         dof=dof, n_arm=len(extra))


def velocity_noise(r_vel, M) -> ResidualNoise:
    """Noise level of the velocity residuals `r_vel` (complex m/s) of M fix intervals; ρ keeps
    its sign, clipped to [−0.95, 0.99] (module docstring)."""
    s = float(np.sqrt(np.sum(np.abs(r_vel) ** 2) / (2 * M - 2)))
    rho = lag1_autocorrelation(r_vel)
    return ResidualNoise(r=r_vel, s=s, rho=rho, rho_used=float(np.clip(rho, -0.95, 0.99)),
                         n_drift=0, dof=2.0 * M - 2.0)


def ar1_dof(M, rho, n_fitted) -> float:
    """Effective residual dof ``2M(1 − ρ)/(1 + ρ) − n_fitted`` of M complex positions with
    AR(1) noise of lag-1 correlation `rho` and `n_fitted` real parameters fitted."""
    return 2.0 * M * (1.0 - rho) / (1.0 + rho) - n_fitted


# --------------------------------------------------------------------------------------------
# exponentially correlated GPS noise: REML of its correlation time, exact moments of a fit
# --------------------------------------------------------------------------------------------

def ou_gram(t, Z, tau) -> tuple[float, np.ndarray]:
    """(ln det C, ZᵀC⁻¹Z) for the exponential correlation ``C = Σ_τ + εI``,
    ``(Σ_τ)_jk = e^{−|t_j − t_k|/τ}`` (ε = :data:`GPS_WHITE_FLOOR`), in O(M).

    [DERIVED] At increasing times the noise is first-order Gauss–Markov (:class:`GpsNoise`),
    so ``Σ⁻¹ = WᵀW`` with W lower bidiagonal, ``(Wz)_0 = z_0``,
    ``(Wz)_j = (z_j − ρ_j z_{j−1})/√d_j``, ``d_j = 1 − ρ_j²``, and ``ln det Σ = Σ ln d_j``.
    ``C = Σ(I + εΣ⁻¹)`` with factors that commute, so ``C⁻¹ = (I + εΣ⁻¹)⁻¹Σ⁻¹`` and
    ``ln det C = ln det Σ + ln det(I + εΣ⁻¹)``: one banded Cholesky factorisation of the
    tridiagonal, well-conditioned ``I + εΣ⁻¹`` and one solve with the columns. Coincident
    times (``d_j = 0``: Σ singular, C not) take ``d_j = ε``, close to C's own ``≈ 2ε``.

    Parameters
    ----------
    t : numpy.ndarray
        Times, s, non-decreasing (M).
    Z : numpy.ndarray
        Columns, M × k (any units).
    tau : float
        Correlation time, s (≤ 0: white noise, ``C = (1 + ε)I``).

    Raises
    ------
    numpy.linalg.LinAlgError
        ``I + εΣ⁻¹`` is not positive definite (not for finite times and columns).
    """
    eps = GPS_WHITE_FLOOR
    M = t.size
    if tau <= 0:
        return M * float(np.log1p(eps)), (Z.T @ Z) / (1.0 + eps)
    rho = np.exp(-np.diff(t) / tau)
    d = np.maximum(1.0 - rho * rho, eps)
    s = 1.0 / np.sqrt(d)
    Y = np.empty_like(Z)  # W Z
    Y[0] = Z[0]
    Y[1:] = (Z[1:] - rho[:, None] * Z[:-1]) * s[:, None]
    TZ = Y.copy()  # Wᵀ(W Z)
    TZ[1:] *= s[:, None]
    TZ[:-1] -= (rho * s)[:, None] * Y[1:]
    band = np.zeros((2, M))  # I + εΣ⁻¹, lower banded storage
    band[0] = 1.0
    band[0, 0] += eps  # T_00 = 1 + ρ_1²/d_1, T_jj = 1/d_j + ρ_{j+1}²/d_{j+1}
    band[0, 1:] += eps / d
    band[0, :-1] += eps * rho * rho / d
    band[1, :-1] = -eps * rho / d
    cb = _linalg.cholesky_banded(band, lower=True, check_finite=False)
    X = _linalg.cho_solve_banded((cb, True), TZ, check_finite=False)
    H = Z.T @ X
    return float(np.sum(np.log(d)) + 2.0 * np.sum(np.log(cb[0]))), 0.5 * (H + H.T)


class GpsNoise:
    """One displacement fit seen by exponentially correlated GPS noise,
    ``Cov(e_j, e_k) = σ²·e^{−|t_j − t_k|/τ}`` per component: its fix times `t` (s), the fitted
    columns `B` (complex, M × p/2: start position, z, the projected drift terms) and the
    residuals `r` (complex m). Gives the fit's restricted likelihood on the τ grid (for the
    cruise's pooled τ and σ, :func:`reml_gps_tau`) and the estimate's GPS variance
    ``σ²·Re(λᴴΣλ)`` for its exact position weights λ (no asymptotic AR(1) factor: a short fit
    absorbs most of strongly correlated noise, which the restricted likelihood accounts for).

    [DERIVED] The restricted likelihood costs O(M) per τ (:meth:`reml_grid`, by
    :func:`ou_gram`): exponentially correlated noise sampled at increasing times is a
    first-order Gauss–Markov process, ``e_j = ρ_j e_{j−1} + √(1 − ρ_j²)·w_j`` with
    ``ρ_j = e^{−(t_j − t_{j−1})/τ}``, so Σ⁻¹ is tridiagonal. :meth:`reml_grid_dense` is the
    same likelihood by dense Cholesky factors, O(M³), kept as the reference it is tested
    against. `walk_s` (s, optional): the BT time integrated from the period's start at each
    position, when the positions are the ensemble edges (where the integrated-BT walk is a
    Brownian motion in it: the pooled likelihood of GPS noise and walk,
    :mod:`~adcpkit.stages.bottomtrack.pooled_noise`)."""

    def __init__(self, t, B, r, walk_s=None):
        self.walk_s = None if walk_s is None else np.asarray(walk_s, float)
        self.t = np.asarray(t, float)
        self.M = self.t.size
        Q, _ = np.linalg.qr(np.vstack([B.real, B.imag]))
        self.Qx, self.Qy = Q[:self.M], Q[self.M:]
        self.p = Q.shape[1]
        self.r = np.asarray(r)
        self._reml = None

    def sigma(self, tau):
        """The noise correlation matrix at τ (s; 0: white)."""
        if tau <= 0:
            return np.eye(self.M)
        return np.exp(-np.abs(self.t[:, None] - self.t[None, :]) / tau)

    def _columns(self) -> np.ndarray:
        """The fitted basis and the residuals of both components side by side, M × (2p + 2)."""
        return np.column_stack([self.Qx, self.r.real, self.Qy, self.r.imag])

    def _reml_terms(self, logdet_c, H) -> tuple[float, float]:
        """(c, q) of :meth:`reml_grid` from ln det C and ``H = ZᵀC⁻¹Z`` of :meth:`_columns`
        (C the per-component noise covariance, V = C ⊕ C)."""
        k = self.p + 1
        Hs = H[:k, :k] + H[k:, k:]  # both components: V is block-diagonal
        G, b, yy = Hs[:self.p, :self.p], Hs[:self.p, self.p], Hs[self.p, self.p]
        _, logdet_g = np.linalg.slogdet(G)
        q = float(yy - b @ np.linalg.solve(G, b))
        return 2.0 * logdet_c + logdet_g, max(q, 0.0)

    def reml_grid(self) -> np.ndarray:
        """Per τ of :data:`GPS_TAU_GRID_S`: (c(τ), q(τ)) of the restricted likelihood
        ``−2 ln L = (2M − p) ln σ² + c(τ) + q(τ)/σ²`` (c = ln det V + ln det(QᵀV⁻¹Q) up to a
        constant, q = rᵀPr; V = (Σ_τ + εI) per component, ε = :data:`GPS_WHITE_FLOOR`, Q an
        orthonormal basis of the fitted columns, r the residuals), O(M) per τ
        (:func:`ou_gram`); inf where the covariance is not positive definite."""
        if self._reml is None:
            order = np.argsort(self.t, kind="stable")  # the likelihood is order-free; the
            t, Z = self.t[order], self._columns()[order]  # recursion needs increasing times
            out = np.empty((GPS_TAU_GRID_S.size, 2))
            for i, tau in enumerate(GPS_TAU_GRID_S):
                try:
                    out[i] = self._reml_terms(*ou_gram(t, Z, tau))
                except np.linalg.LinAlgError:
                    out[i] = np.inf
            self._reml = out
        return self._reml

    def reml_grid_dense(self) -> np.ndarray:
        """:meth:`reml_grid` by dense Cholesky factors of the M × M covariance, O(M³) per τ:
        the reference the O(M) likelihood is tested against (and timed against by
        ``benchmarks/bench_chain.py``)."""
        Z = self._columns()
        out = np.empty((GPS_TAU_GRID_S.size, 2))
        for i, tau in enumerate(GPS_TAU_GRID_S):
            try:
                L = np.linalg.cholesky(self.sigma(tau) + GPS_WHITE_FLOOR * np.eye(self.M))
            except np.linalg.LinAlgError:
                out[i] = np.inf
                continue
            Zw = _linalg.solve_triangular(L, Z, lower=True, check_finite=False)
            out[i] = self._reml_terms(float(np.sum(np.log(np.diag(L)))) * 2.0, Zw.T @ Zw)
        return out

    def variance(self, tau, lam, walk_ss: float = 0.0) -> tuple[float, float]:
        """(per-component variance of ``Σ λ_j e_j``, dof) for noise of correlation time τ (s)
        and this fit's own level ``σ̂² = (Σ|r|² − walk_ss)/tr(RΣ)`` (unbiased at that τ; R =
        I − QQᵀ the residual projection; `walk_ss` the residual sum of squares the BT walk is
        expected to hold, m², :func:`walk_residual_trace`, floored at none of it left for GPS),
        with its Satterthwaite dof ``tr(RΣ)²/tr((RΣ)²)`` times the GPS share of Σ|r|² squared."""
        S = self.sigma(tau)
        SQx, SQy = S @ self.Qx, S @ self.Qy
        G = self.Qx.T @ SQx + self.Qy.T @ SQy  # QᵀΣ₂Q, Σ₂ = Σ per component
        tr = 2.0 * self.M - float(np.trace(G))
        # tr((RΣ₂)²) = tr(Σ₂²) − 2 tr(QᵀΣ₂²Q) + tr(G²)
        tr2 = (2.0 * float(np.sum(S * S)) - 2.0 * float(np.sum(SQx * SQx) + np.sum(SQy * SQy))
               + float(np.sum(G * G)))
        rss = float(np.sum(np.abs(self.r) ** 2))
        if tr <= 0 or tr2 <= 0 or rss <= 0:
            return np.nan, 0.0
        share = max(rss - walk_ss, 0.0) / rss
        return share * rss / tr * float(np.real(np.conj(lam) @ (S @ lam))), tr * tr / tr2 * max(share, 1e-3) ** 2


def gps_dof(M, n_extra, t, tau) -> float:
    """Residual dof ``2M(1 − ρ)/(1 + ρ) − 4 − e`` of a displacement fit of M positions at
    times `t` (s) with `n_extra` real parameters beyond the start position and z (lever arm,
    drift terms) for GPS noise of correlation time `tau` (s), ρ at the median interval."""
    rho = float(np.exp(-np.median(np.diff(t)) / tau)) if tau > 0 and len(t) > 1 else 0.0
    return ar1_dof(M, rho, 4.0 + n_extra)


def reml_gps_tau(noises) -> tuple[float, float, float]:
    """The GPS noise correlation time, s, by restricted maximum likelihood over fits that
    share one exponentially correlated GPS noise process (one σ and τ: the receiver's, not the
    segment's; module docstring): the grid τ maximising the summed restricted likelihood with
    σ² profiled out, ``σ̂² = Σ_i q_i/Σ_i (2M_i − p_i)``. Returns (τ s, σ̂² m², its dof
    ``Σ (2M_i − p_i)``); NaN without a usable fit.

    Parameters
    ----------
    noises : iterable of GpsNoise or None
        One per fit (None for a fit without one: skipped).
    """
    noises = [n for n in noises if n is not None and 2 * n.M > n.p]
    if not noises:
        return np.nan, np.nan, 0.0
    dof = sum(2 * n.M - n.p for n in noises)
    c = sum(n.reml_grid()[:, 0] for n in noises)
    q = sum(n.reml_grid()[:, 1] for n in noises)
    with np.errstate(divide="ignore", invalid="ignore"):
        m2l = dof * np.log(q / dof) + c
    m2l[~np.isfinite(m2l)] = np.inf
    if not np.isfinite(m2l).any():
        return np.nan, np.nan, 0.0
    i = int(np.argmin(m2l))
    tau, q_i = float(GPS_TAU_GRID_S[i]), float(q[i])
    if 2 <= i < GPS_TAU_GRID_S.size - 1 and np.isfinite(m2l[i - 1:i + 2]).all():
        # a parabola in ln τ through the grid minimum and its neighbours (equal spacing h)
        y0, y1, y2 = m2l[i - 1:i + 2]
        den = y0 - 2.0 * y1 + y2
        if den > 0:
            x = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))
            h = np.log(GPS_TAU_GRID_S[i + 1] / GPS_TAU_GRID_S[i])
            tau *= float(np.exp(x * h))
            q_i = float(np.interp(x, [-1.0, 0.0, 1.0], q[i - 1:i + 2]))
    return tau, q_i / dof, float(dof)


def gps_variance(noise: GpsNoise | None, lam, *, v_ar1: float, nu_ar1: float, gps_tau_s: float,
                 walk_ss: float = 0.0) -> tuple[float, float, float]:
    """GPS part of the model variance of an estimate: (variance, dof, τ used s).

    With the cruise's pooled correlation time `gps_tau_s` (s) and a `noise`
    (:class:`GpsNoise`): the exact moments at that τ for the position weights `lam` of its used
    positions, with the fit's own GPS level from its residuals less the `walk_ss` (m²) the BT
    walk is expected to hold in them (:meth:`GpsNoise.variance`; module docstring, "GPS part";
    kept as the AR(1) values when they cannot be computed; τ used is `gps_tau_s` either way).
    Otherwise the AR(1) values `v_ar1` (per component) and `nu_ar1` of the fit's own residual
    ρ, and τ used NaN.
    """
    if noise is not None and np.isfinite(gps_tau_s):
        v_exact, nu_exact = noise.variance(gps_tau_s, lam, walk_ss)
        if np.isfinite(v_exact) and nu_exact > 0:
            return v_exact, nu_exact, gps_tau_s
        return v_ar1, nu_ar1, gps_tau_s
    return v_ar1, nu_ar1, np.nan


# --------------------------------------------------------------------------------------------
# the random walk of the integrated BT velocity noise
# --------------------------------------------------------------------------------------------

#: Variance of the mean of n normalised squared third differences of white noise, times n/mean²
#: (1 + 2Σ_l ρ_l², ρ = −3/4, 3/10, −1/20 for the overlap of adjacent ones).
THIRD_DIFFERENCE_OVERLAP = 1.0 + 2.0 * (0.75 ** 2 + 0.3 ** 2 + 0.05 ** 2)


def bt_walk_rate(X, T, contiguous) -> tuple[float, float]:
    """Growth rate β (m² s⁻¹) of the integrated-BT random walk from the BT velocity scatter.

    [DERIVED] White BT velocity noise of variance β/T_k per component in an ensemble of T_k s
    (inversely proportional to its ping count) makes the third difference
    ``X_{k+2} − 3X_{k+1} + 3X_k − X_{k−1}`` a complex normal of per-component variance
    ``β·(1/T_{k+2} + 9/T_{k+1} + 9/T_k + 1/T_{k−1})``, so the normalised ``|Δ³X|²`` are
    exponential with mean 2β. The ship's own velocity changes cancel as far as they are
    smooth: a speed ramp in second differences already, a turn at a constant rate ω only in
    third ones (the second difference of a turn is ``V(ωT)²``: a 40° course change at
    0.05°/s, 6° per 2-min ensemble, made second differences 3.5 noise sd large and β 1.5
    times too large, ``benchmarks/mc_bottomtrack.py --variants``, "modern, 6 runs"; its third
    difference ``V(ωT)³`` is 0.2 sd). Pooled over every contiguous run of four BT ensembles of
    the cruise (β is a property of the instrument and its setup). Sharp turns and the ends of
    ramps make some of them large: they are dropped (above the exponential's 99.5 % point,
    10.6β, with β from the median, twice), and β̂ is half the mean of the rest (truncation
    bias −2.7 %, ignored). Ship velocity changes within a few ensembles (yaw, seas, helm) stay
    in it, so β̂ errs high; the positions, which see only the BT noise, correct it when they
    reject it (:mod:`~adcpkit.stages.bottomtrack.pooled_noise`). Returns (β̂, Var(ln β̂)), the
    latter ``2.31/n`` (the 1/n of an exponential mean times
    :data:`THIRD_DIFFERENCE_OVERLAP` for the overlap of adjacent third differences); (NaN,
    NaN) without 3 contiguous quadruples.

    Parameters
    ----------
    X : numpy.ndarray
        BT velocities, complex m/s, one per ensemble (NaN where none).
    T : numpy.ndarray
        Ensemble lengths, s.
    contiguous : numpy.ndarray
        Bool, one per pair of consecutive ensembles: no time gap between them.
    """
    good = np.isfinite(X) & (T > 0)
    ok = good[3:] & good[2:-1] & good[1:-2] & good[:-3] & contiguous[2:] & contiguous[1:-1] & contiguous[:-2]
    if ok.sum() < 3:
        return np.nan, np.nan
    i = np.flatnonzero(ok) + 1  # the quadruple i − 1 .. i + 2
    d3 = X[i + 2] - 3.0 * X[i + 1] + 3.0 * X[i] - X[i - 1]
    u2 = np.abs(d3) ** 2 / (1.0 / T[i + 2] + 9.0 / T[i + 1] + 9.0 / T[i] + 1.0 / T[i - 1])
    keep = np.ones(u2.size, bool)
    for _ in range(2):
        beta0 = float(np.median(u2[keep])) / (2.0 * np.log(2.0))
        keep = u2 <= 2.0 * beta0 * np.log(200.0)
        if not keep.any():  # a zero scatter (noise-free BT)
            return beta0, THIRD_DIFFERENCE_OVERLAP / u2.size
    return float(np.mean(u2[keep])) / 2.0, THIRD_DIFFERENCE_OVERLAP / int(keep.sum())


def walk_residual_trace(noise: GpsNoise, edges) -> float:
    """``E[Σ|r|²]/β`` of the integrated-BT walk in a displacement fit's residuals, s:
    ``tr(R K₂) = 2 tr K − tr(QᵀK₂Q)`` (K the walk's covariance per unit β at the fit's
    positions ``noise.t``, s, in ensembles between `edges`, s; Q its fitted basis):
    ``K_jj`` is the BT time integrated up to position j (a fraction f of its own ensemble
    counts f²), ``qᵀKq = Σ_k T_k·|Σ_j q_j a_jk|²`` (:func:`walk_variance`)."""
    t, de = noise.t, np.diff(edges)
    k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, de.size - 1)
    f = np.clip((t - edges[k]) / de[k], 0.0, 1.0)
    tr_k = float(np.sum(edges[k] - edges[0] + de[k] * f * f))
    qkq = sum(walk_variance(q, t, edges) for Q in (noise.Qx, noise.Qy) for q in Q.T)
    return 2.0 * tr_k - float(qkq)


def walk_variance(lam, tf, edges) -> float:
    """``W = Σ_k T_k·|Σ_j λ_j a_jk|²`` (s): the integrated-BT random walk of rate β gives the
    estimate ``ẑ = Σ λ_j P_j`` (positions at `tf`, s; ensembles between `edges`, s) the
    per-component variance β·W (module docstring, "Noise model")."""
    return float(np.sum(np.diff(edges) * np.abs(ensemble_weights(lam, tf, edges)) ** 2))


# --------------------------------------------------------------------------------------------
# the two together: the model variance and its small-sample inflation
# --------------------------------------------------------------------------------------------

def model_variance(v_gps, nu_gps, walk, bt_walk) -> tuple[float, float]:
    """(variance, Satterthwaite dof) of the GPS variance `v_gps` (dof `nu_gps`) plus the
    random walk β·`walk` of ``bt_walk = (β m² s⁻¹, Var(ln β̂))``: ``1/ν = (1 − f)²/ν_p +
    f²·Var(ln β̂)/2``, f the walk's share. The variance is NaN without a finite β."""
    beta, var_ln_beta = bt_walk
    v = v_gps + beta * walk if np.isfinite(beta) else np.nan
    f_walk = beta * walk / v if v > 0 else 0.0
    den = ((1.0 - f_walk) ** 2 / nu_gps if nu_gps > 0 else np.inf) + f_walk ** 2 * var_ln_beta / 2.0
    nu_eff = 1.0 / den if den > 0 else np.inf
    return v, nu_eff


def dof_inflation(nu_eff) -> float:
    """``√(ν/(ν − 2))`` with ν = max(`nu_eff`, :data:`MIN_EFFECTIVE_DOF`) when ν <
    :data:`INFLATE_BELOW_DOF`, else 1 (dimensionless): the factor that gives a t-distributed
    z a unit standard deviation."""
    nu_used = max(float(nu_eff), MIN_EFFECTIVE_DOF)
    return float(np.sqrt(nu_used / (nu_used - 2.0))) if nu_used < INFLATE_BELOW_DOF else 1.0
