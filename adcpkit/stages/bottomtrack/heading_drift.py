"""A smooth heading drift, projected out of the displacement residuals before the noise level.

[DERIVED] A heading error that drifts through a segment bends the track against the integrated
BT, a smooth misfit that s and ρ would take for GPS noise. Two drift terms (the position change
of a heading error linear and quadratic in time, :data:`HEADING_DRIFT_TERMS`) are projected out
of the residuals before s and ρ when an F test scaled for AR(1) noise finds them
(:data:`HEADING_DRIFT_ALPHA`); the estimate itself is unchanged.
"""

from __future__ import annotations

import numpy as np

from adcpkit.stages.bottomtrack.integration import integrated_displacement

__all__ = [
    "HEADING_DRIFT_TERMS",
    "HEADING_DRIFT_ALPHA",
    "drift_is_significant",
    "without_heading_drift",
    "heading_drift_columns",
]

#: Smooth heading-drift terms (Legendre degrees 1..n in time over the period) projected out of
#: the displacement residuals before the noise level and ρ are estimated (module docstring).
HEADING_DRIFT_TERMS = 2


#: Significance level of the test that keeps the heading-drift projection (F test, AR(1)-scaled).
HEADING_DRIFT_ALPHA = 0.01


def drift_is_significant(r, r_d, M, p, rho_c, *, n_base: int = 4, alpha: float = HEADING_DRIFT_ALPHA) -> bool:
    """Is the smooth heading drift real? F test of the drop in the residual sum of squares
    when the p drift terms are projected out, against the noise left, with the AR(1) noise's
    low-frequency power ``(1+ρ)/(1−ρ)`` (smooth regressors take that much per term from
    correlated noise) and ``2M(1−ρ)/(1+ρ) − n_base − p`` effective degrees of freedom
    (`n_base` real parameters already fitted: 4 for the start position and z; `alpha` the
    level, default :data:`HEADING_DRIFT_ALPHA`)."""
    rss0, rss1 = float(np.sum(np.abs(r) ** 2)), float(np.sum(np.abs(r_d) ** 2))
    k = (1.0 + rho_c) / (1.0 - rho_c)
    nu = 2.0 * M / k - n_base - p
    if nu < 1.0 or rss1 <= 0.0:
        return False
    F = ((rss0 - rss1) / p) / (rss1 / (2 * M - n_base - p)) / k
    from scipy.special import fdtri  # scipy.stats.f.ppf's own function: no scipy.stats import

    return bool(F > fdtri(p, nu, 1.0 - alpha))


def without_heading_drift(r, tf, edges, X, z, D, n_terms, extra=()):
    """Displacement residuals `r` (at fix times `tf`) less their least-squares fit by a smooth
    heading drift: for each Legendre degree m = 1..n_terms in time over the period, the
    position change ``i·z·∫ L_m(τ)·X dt`` a heading error shaped L_m would make (real
    coefficients), fitted jointly with the start position, z and the `extra` columns of the
    fit (complex, real coefficients each: the lever arm's g and i·g), which already absorb a
    constant heading error."""
    n_base = 4 + len(extra)
    if n_terms <= 0 or 2 * r.size <= n_base + n_terms:
        return r
    cols = [np.ones(r.size), 1j * np.ones(r.size), D, 1j * D, *extra]
    cols += heading_drift_columns(tf, edges, X, z, n_terms)
    B = np.array(cols).T
    Br = np.vstack([B.real, B.imag])
    y = np.concatenate([r.real, r.imag])
    coef, *_ = np.linalg.lstsq(Br, y, rcond=None)
    e = y - Br @ coef
    return e[:r.size] + 1j * e[r.size:]


def heading_drift_columns(tf, edges, X, z, n_terms) -> list:
    """Position change ``i·z·∫ L_m(τ)·X dt`` at `tf` of a heading error shaped like the Legendre
    polynomial L_m in time over the period, m = 1..n_terms (complex, m per radian)."""
    mid = 0.5 * (edges[1:] + edges[:-1])
    tau = 2.0 * (mid - edges[0]) / (edges[-1] - edges[0]) - 1.0
    cols = []
    for m in range(1, n_terms + 1):
        v = np.polynomial.legendre.legval(tau, [0.0] * m + [1.0]) * X
        cols.append(1j * z * integrated_displacement(tf, edges, v))
    return cols
