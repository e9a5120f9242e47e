"""The cruise's noise, pooled over its bottom-track fits: GPS correlation and the BT random walk.

[DERIVED] Every displacement fit's residuals are GPS noise plus the random walk of the
integrated BT velocity noise, both seen through the fit's projection. Per component the
covariance of the positions is ``σ²(Σ_τ + θK)``: Σ_τ the exponential GPS correlation
(:func:`~adcpkit.stages.bottomtrack.noise.ou_gram`), K the walk's, ``K_ij = s_min(i,j)`` with s
the BT time integrated from the period's start (exact at the ensemble edges, where the
integrated ensemble-mean BT is exact), and ``θ = β/σ²`` (β the walk rate, m² s⁻¹). Both Σ⁻¹
and K⁻¹ are tridiagonal (a Gauss–Markov process and a Brownian one), so with
``V = Σ + θK = Σ(Σ⁻¹ + (θK)⁻¹)θK`` the restricted likelihood costs O(M) per evaluation: one
banded Cholesky factorisation of ``Σ⁻¹ + K⁻¹/θ`` for all the fits at once (they are
independent: the recursions restart at each fit's first position; K's start variance is
arbitrary, the start position absorbs it). σ² is profiled out; (τ, θ) are found by
Nelder–Mead in logarithms (:func:`pooled_noise`).

Why: β is estimated from the BT velocity scatter (second differences of consecutive ensembles,
:func:`~adcpkit.stages.bottomtrack.noise.bt_walk_rate`), which counts the ship's own velocity
changes within a few ensembles as BT noise. A ship that yaws (heading and course swinging
±1.5° over 40-150 s) made it 8 times too large on a 2-min-ensemble survey, and the BT SEs 2-3
times too large (A and φ z-std 0.47 and 0.31, ``benchmarks/mc_bottomtrack.py --variants``).
The positions see only the BT noise (the ship's motion is in both the BT and the fixes), but
mostly in their few slowest modes. So the scatter's β is kept unless the positions reject it:
a one-sided likelihood-ratio test of ``θ = β_scatter/σ̂²`` against the restricted maximum
(``2·Δln L >`` the χ²₁ point of :data:`WALK_REJECT_ALPHA` taken one-sided, and the maximum at
a smaller β); then β is the positions' REML estimate, with ``Var(ln β̂)`` from the curvature
of the restricted likelihood. With SA-era GPS the positions cannot tell β at all and the
scatter's β stays. The GPS correlation time comes from the same likelihood (at the β used),
so the walk no longer inflates it (it did: 77-96 s for a true 60 s on six modern runs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg as _linalg
from scipy import special as _special

from adcpkit.stages.bottomtrack.noise import GPS_WHITE_FLOOR, GpsNoise, reml_gps_tau

__all__ = ["WALK_REJECT_ALPHA", "CruiseNoise", "pooled_noise"]

#: One-sided level of the test that rejects the BT-scatter β in favour of the positions'.
WALK_REJECT_ALPHA = 0.01

#: Search box of Nelder–Mead: τ (s) and θ = β/σ² (s⁻¹).
_TAU_BOUNDS_S = (1.0, 1.0e5)
_THETA_BOUNDS = (1.0e-12, 1.0e-1)


@dataclass(frozen=True)
class CruiseNoise:
    """The noise parameters of a cruise's BT fits (module docstring).

    Attributes
    ----------
    gps_tau_s : float
        GPS correlation time, s (NaN when no fit gives one).
    bt_walk_m2_s : float
        β used by every fit, m² s⁻¹ (per component; NaN without BT scatter and positions).
    bt_walk_var_ln : float
        ``Var(ln β)`` of it (dimensionless; the Satterthwaite dof of the walk part is
        ``2/Var(ln β)``).
    bt_walk_source : {"bt scatter", "positions"}
        Where β came from.
    bt_walk_scatter_m2_s : float
        β of the BT velocity scatter, m² s⁻¹.
    bt_walk_positions_m2_s : float
        β of the positions (restricted maximum likelihood), m² s⁻¹; NaN when not estimated.
    walk_lr : float
        ``2·Δln L`` of the scatter's β against the restricted maximum (dimensionless; NaN when
        not tested).
    """

    gps_tau_s: float
    bt_walk_m2_s: float
    bt_walk_var_ln: float
    bt_walk_source: str
    bt_walk_scatter_m2_s: float
    bt_walk_positions_m2_s: float = np.nan
    walk_lr: float = np.nan

    def thresholds(self) -> dict:
        """The entries of ``BottomTrackResult.thresholds`` (units in the key names)."""
        return {"gps_tau_s": float(self.gps_tau_s), "bt_walk_m2_s": float(self.bt_walk_m2_s),
                "bt_walk_var_ln": float(self.bt_walk_var_ln), "bt_walk_source": self.bt_walk_source,
                "bt_walk_scatter_m2_s": float(self.bt_walk_scatter_m2_s),
                "bt_walk_positions_m2_s": float(self.bt_walk_positions_m2_s),
                "bt_walk_lr": float(self.walk_lr)}


class _PooledSystem:
    """The residuals of every fit in one block-tridiagonal system (module docstring)."""

    def __init__(self, noises: list[GpsNoise]):
        self.p = max(n.p for n in noises)
        k = self.p + 1
        blocks, t, s, start = [], [], [], []
        self.p_each = np.array([n.p for n in noises])
        for n in noises:
            order = np.argsort(n.t, kind="stable")
            Z = np.zeros((n.M, 2 * k))
            Z[:, :n.p], Z[:, self.p] = n.Qx, n.r.real
            Z[:, k:k + n.p], Z[:, k + self.p] = n.Qy, n.r.imag
            blocks.append(Z[order])
            t.append(n.t[order])
            s.append(n.walk_s[order])
            first = np.zeros(n.M, bool)
            first[0] = True
            start.append(first)
        self.Z = np.concatenate(blocks)
        self.t, self.s, self.start = np.concatenate(t), np.concatenate(s), np.concatenate(start)
        self.bounds = np.flatnonzero(self.start)
        self.stops = np.append(self.bounds[1:], self.t.size)
        self.dof = float(sum(2 * n.M - n.p for n in noises))
        link = ~self.start[1:]  # j − 1 → j within one fit
        dt = np.where(link, np.diff(self.t), np.inf)
        self._dt = dt
        ds = np.diff(self.s)
        kappa = np.median(ds[link]) if link.any() else 1.0
        v = np.full(self.t.size, kappa)  # walk increment variances (start: κ)
        v[1:] = np.where(link, np.maximum(ds, GPS_WHITE_FLOOR * kappa), kappa)
        self._v, self._link = v, link.astype(float)
        # K⁻¹ tridiagonal: diag 1/v_j + link_{j+1}/v_{j+1}, off −link_{j+1}/v_{j+1}
        self._kd = 1.0 / v
        self._kd[:-1] += self._link / v[1:]
        self._ko = -self._link / v[1:]
        self._logdet_k = np.add.reduceat(np.log(v), self.bounds)
        self._pad = np.zeros((len(noises), self.p, self.p))
        for i, p in enumerate(self.p_each):
            self._pad[i, p:, p:] = np.eye(self.p - p)

    def _sigma_inverse(self, tau):
        """(ρ, d, ln det Σ per fit, Σ⁻¹Z) for correlation time τ (s)."""
        rho = np.exp(-self._dt / tau) if tau > 0 else np.zeros(self._dt.size)
        d = np.maximum(1.0 - rho * rho, GPS_WHITE_FLOOR)
        sc = 1.0 / np.sqrt(d)
        Y = self.Z.copy()
        Y[1:] = (self.Z[1:] - rho[:, None] * self.Z[:-1]) * sc[:, None]
        SZ = Y.copy()
        SZ[1:] *= sc[:, None]
        SZ[:-1] -= (rho * sc)[:, None] * Y[1:]
        logd = np.concatenate([[0.0], np.log(d)])
        return rho, d, np.add.reduceat(logd, self.bounds), SZ

    def m2l(self, tau, theta) -> tuple[float, float]:
        """(−2 ln L with σ² profiled out up to a constant, σ̂²) at τ (s) and θ (s⁻¹)."""
        rho, d, logdet_s, SZ = self._sigma_inverse(tau)
        if theta > 0:
            band = np.empty((2, self.t.size))
            band[0] = 1.0 + self._kd / theta
            band[0, 1:] += 1.0 / d - 1.0
            band[0, :-1] += rho * rho / d
            band[1, :-1] = -rho / d + self._ko / theta
            band[1, -1] = 0.0
            cb = _linalg.cholesky_banded(band, lower=True, check_finite=False)
            X = _linalg.cho_solve_banded((cb, True), SZ, check_finite=False)
            KZ = self._kd[:, None] * self.Z
            KZ[:-1] += self._ko[:, None] * self.Z[1:]
            KZ[1:] += self._ko[:, None] * self.Z[:-1]
            Y = KZ / theta
            n_each = self.stops - self.bounds
            logdet = (logdet_s + n_each * np.log(theta) + self._logdet_k
                      + 2.0 * np.add.reduceat(np.log(cb[0]), self.bounds))
        else:
            X, Y, logdet = SZ, self.Z, logdet_s
        k = self.p + 1
        H = np.stack([Y[a:b].T @ X[a:b] for a, b in zip(self.bounds, self.stops)])
        Hs = H[:, :k, :k] + H[:, k:, k:]
        G = Hs[:, :self.p, :self.p] + self._pad
        b = Hs[:, :self.p, self.p]
        q = Hs[:, self.p, self.p] - np.einsum("ij,ij->i", b, np.linalg.solve(G, b[..., None])[..., 0])
        c = 2.0 * logdet + np.linalg.slogdet(G)[1]
        q_sum = max(float(np.sum(q)), 1e-300)
        return self.dof * np.log(q_sum / self.dof) + float(np.sum(c)), q_sum / self.dof


def _minimise(f, x0, bounds):
    from scipy import optimize as _optimize  # here: scipy.optimize costs ~0.5 s of import

    res = _optimize.minimize(f, x0, method="Nelder-Mead", bounds=bounds,
                             options={"xatol": 1e-3, "fatol": 1e-4, "maxfev": 400})
    return res.x, float(res.fun)


def pooled_noise(noises, bt_walk) -> CruiseNoise:
    """The cruise's GPS correlation time and BT walk rate from the fits' residuals (module
    docstring).

    Parameters
    ----------
    noises : iterable of GpsNoise or None
        One per fit (None: skipped). Fits whose positions are not the ensemble edges
        (``walk_s`` None) inform τ only, through the walk-free likelihood.
    bt_walk : (float, float)
        (β m² s⁻¹, Var(ln β)) of the BT velocity scatter.
    """
    noises = [n for n in noises if n is not None and 2 * n.M > n.p]
    beta_bt, var_bt = bt_walk
    walk = [n for n in noises if n.walk_s is not None]
    if not walk or not all(n.walk_s is not None for n in noises):
        return CruiseNoise(reml_gps_tau(noises)[0] if noises else np.nan, beta_bt, var_bt, "bt scatter",
                           beta_bt)
    system = _PooledSystem(walk)
    lo_t, hi_t = np.log(_TAU_BOUNDS_S)
    lo_q, hi_q = np.log(_THETA_BOUNDS)

    def f(x):
        return system.m2l(float(np.exp(x[0])), float(np.exp(x[1])))[0]

    tau0 = reml_gps_tau(walk)[0]
    x_tau0 = float(np.clip(np.log(tau0), lo_t, hi_t)) if np.isfinite(tau0) and tau0 > 0 else lo_t
    sigma2_0 = system.m2l(np.exp(x_tau0), 0.0)[1]
    x_bt = float(np.clip(np.log(beta_bt / sigma2_0), lo_q, hi_q)) if np.isfinite(beta_bt) and beta_bt > 0 \
        else 0.5 * (lo_q + hi_q)
    x_hat, f_hat = _minimise(f, [x_tau0, x_bt], [(lo_t, hi_t), (lo_q, hi_q)])
    beta_pos = float(np.exp(x_hat[1]) * system.m2l(np.exp(x_hat[0]), np.exp(x_hat[1]))[1])
    if not (np.isfinite(beta_bt) and beta_bt > 0):
        return _from_positions(system, f, x_hat, beta_pos, beta_bt, np.nan)
    # the scatter's β against the positions: profile τ at θ = β_bt/σ̂²
    x_bt = float(np.clip(np.log(beta_bt / (beta_pos / np.exp(x_hat[1]))), lo_q, hi_q))
    from scipy import optimize as _optimize

    prof = _optimize.minimize_scalar(lambda xt: f([xt, x_bt]), bounds=(lo_t, hi_t), method="bounded",
                                     options={"xatol": 1e-3})
    lr = max(float(prof.fun) - f_hat, 0.0)
    if x_hat[1] < x_bt and lr > _special.chdtri(1, 2.0 * WALK_REJECT_ALPHA):  # the χ²₁ point, one-sided
        return _from_positions(system, f, x_hat, beta_pos, beta_bt, lr)
    return CruiseNoise(float(np.exp(prof.x)), beta_bt, var_bt, "bt scatter", beta_bt, beta_pos, lr)


def _from_positions(system, f, x_hat, beta_pos, beta_bt, lr) -> CruiseNoise:
    """β from the positions, ``Var(ln β̂) = 2[H⁻¹]_θθ`` with H the curvature of −2 ln L in
    (ln τ, ln θ) by central differences (step 0.25); infinite when H is not positive definite
    (β not determined: the SE then carries the smallest dof)."""
    h = 0.25
    x0 = np.asarray(x_hat, float)
    f0 = f(x0)
    e = np.eye(2) * h
    H = np.empty((2, 2))
    for i in range(2):
        H[i, i] = (f(x0 + e[i]) - 2.0 * f0 + f(x0 - e[i])) / h ** 2
    H[0, 1] = H[1, 0] = (f(x0 + e[0] + e[1]) - f(x0 + e[0] - e[1]) - f(x0 - e[0] + e[1])
                         + f(x0 - e[0] - e[1])) / (4.0 * h ** 2)
    var_ln = np.inf
    if np.all(np.linalg.eigvalsh(H) > 0):
        var_ln = float(2.0 * np.linalg.inv(H)[1, 1])
    return CruiseNoise(float(np.exp(x0[0])), beta_pos, var_ln, "positions", beta_bt, beta_pos, lr)
