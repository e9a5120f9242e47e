"""The [P10] displacement fit of integrated bottom track against the fixes (method notes §4.2–4.3).

Displacement form ([P10], the default): ``P_j = c + z·D_j + e_j``, the fix positions P against
the integrated BT displacement D (:mod:`adcpkit.stages.bottomtrack.integration`) with a free
start position c, eq. (4.3)–(4.5). Velocity form (4.1)–(4.2) as an option. Standard errors
from the noise model (GPS + BT random walk, the default; :mod:`adcpkit.stages.bottomtrack.noise`),
white, AR(1)-inflated or block-bootstrap.

Design choices
--------------
- Fixes and local metres: the fixes are used as given (GPS antenna). With a known lever arm,
  move them to the transducer first (:func:`adcpkit.core.navigation.translate_fixes`, pitfall
  17): ``ω × r`` in turns otherwise enters the residuals. Local metres are path metres on
  WGS84: the running sum of the fix-to-fix displacements with the radii of curvature at each
  interval (:func:`adcpkit.core.geodesy.path_metres_from_lonlat`), what the integrated BT
  velocity measures. One metric factor at the mean latitude would err by tan(lat)·Δlat
  (issue 13). A is the BT scale factor; it is not forced to the water-track one (pitfall 14).
- Positions compared with the integrated BT: ``positions="auto"`` (default) uses the fixes
  interpolated to the ensemble edges, where the integrated ensemble-mean BT is exact, when
  there are several fixes per ensemble, and the fixes themselves otherwise
  (:func:`fit_displacement`).
- Velocity-form SEs (4.2) are conservative when position noise dominates: adjacent fix
  velocities share a fix, so the errors telescope (a 32-seed Monte Carlo,
  ``benchmarks/mc_bottomtrack.py``, gave a reported SE 2.6–6.7 times the true scatter). Use the
  displacement form for SEs.
- SEs contain GPS and BT noise, plus the recorded ``heading_correction_se`` of the period when
  there is one (averaged with the fit's heading weights, :func:`add_heading_se`). [DERIVED] A
  heading error ε_k in ensemble k moves the fitted phase by ``Σ g_k ε_k``
  (``DisplacementFit.heading_weights``, first order; g ∝ t(T − t) on a straight run for the
  displacement fit): gyro-only BT recovers φ + that weighted mean gyro error, not the plain
  segment mean (pitfall 13).
- Fewer than :data:`MIN_SE_DOF` residual degrees of freedom: the estimate with NaN SEs and a
  note (``DisplacementFit.se_note``, ``BottomTrackResult.notes``), never a tiny SE.
- [ASSUMPTION] Bootstrap SE: moving-block bootstrap of the residuals (rescaled by
  ``√(2M/(2M−4))`` for the 4 fitted parameters), block length ``3/(−ln ρ)`` fixes, 500 draws.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import xarray as xr

from adcpkit.core.geodesy import path_metres_from_lonlat
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages.bottomtrack.heading_drift import heading_drift_columns
from adcpkit.stages.bottomtrack.integration import ensemble_edges, heading_influence, integrated_displacement
from adcpkit.stages.bottomtrack.lever_arm import (
    LEVER_ARM_MAX_M,
    LEVER_ARM_TERMS,
    MIN_HEADING_RANGE_DEG,
    check_lever_arm_option,
    heading_range_deg,
    least_squares_with_lever_arm,
    lever_arm_column,
    lever_arm_is_significant,
)
from adcpkit.stages.bottomtrack.noise import (
    GPS_EXACT_MAX_POINTS,
    GpsNoise,
    ResidualNoise,
    ar1_dof,
    displacement_noise,
    dof_inflation,
    gps_variance,
    model_variance,
    velocity_noise,
    walk_residual_trace,
    walk_variance,
)
from adcpkit.stages.bottomtrack.prepared import PreparedCruise
from adcpkit.stages.bottomtrack.result import DisplacementFit
from adcpkit.stages.bottomtrack.segments import resolve_period
from adcpkit.stages.heading.attitude_noise import TAU_GRID_S

__all__ = [
    "MIN_SE_DOF",
    "DENSE_FIX_FRACTION",
    "TURN_WARNING_DEG",
    "FitOptions",
    "check_fit_options",
    "check_positions_option",
    "least_squares_with_intercept",
    "fit_period",
    "check_fit",
    "add_heading_se",
    "ATTITUDE_ERROR_TAU_S",
    "fit_displacement",
]

#: Fewest residual degrees of freedom for an SE: ``ν = 2M − 4 − d`` (M fixes, d the
#: heading-drift terms projected out; velocity form 2M − 2 for M intervals). Below it the SEs
#: are NaN with a note: the SE is itself estimated from ν dof, so z = error/SE is t-like with
#: std √(ν/(ν − 2)), above 1.15 for ν < 8 (the displacement fit needs at least 7 fixes).
#: Correlated GPS noise leaves fewer effective dof, ``2M(1 − ρ)/(1 + ρ) − 4 − d``; that count
#: is not used (docs/validation.md, "Bottom-track SEs": short 1-min segments).
MIN_SE_DOF = 8.0

#: ``positions="auto"`` compares at the ensemble edges when the median fix interval is at most
#: this fraction of the median ensemble length (several fixes per ensemble), else at the fixes.
DENSE_FIX_FRACTION = 0.25

#: Course change between consecutive BT ensembles, degrees, above which ``positions="fixes"``
#: with fixes inside the ensembles warns of the turn bias.
TURN_WARNING_DEG = 10.0


@dataclass(frozen=True)
class FitOptions:
    """How one bottom-track period is fitted (the options of :func:`fit_displacement`).

    Attributes
    ----------
    method : {"displacement", "velocity"}
        Least-squares form (default "displacement", [P10]).
    se : {"model", "white", "ar1", "bootstrap"}
        SE reported in ``amplitude_se``/``phase_se_deg`` (default "model", :mod:`~adcpkit.stages.bottomtrack.noise`).
    reject_sigma : float or None
        Iterative rejection threshold, in units of the 2-D rms (dimensionless; default None = off).
    min_fixes : int
        Fewest fixes for a fit (default 5).
    n_boot : int
        Bootstrap draws for ``se="bootstrap"`` (default 500).
    random_state : int or None
        Bootstrap seed (default 0).
    positions : {"auto", "edges", "fixes"}
        Positions compared with the integrated BT (default "auto", :func:`fit_displacement`).
    lever_arm : {"auto", "fit"} or None
        The GPS antenna's lever arm fitted with the displacement (default "auto",
        :mod:`~adcpkit.stages.bottomtrack.lever_arm`).
    """

    method: Literal["displacement", "velocity"] = "displacement"
    se: Literal["model", "white", "ar1", "bootstrap"] = "model"
    reject_sigma: float | None = None
    min_fixes: int = 5
    n_boot: int = 500
    random_state: int | None = 0
    positions: Literal["auto", "edges", "fixes"] = "auto"
    lever_arm: Literal["auto", "fit"] | None = "auto"


def check_fit_options(method, se) -> None:
    """ValueError unless `method` and `se` are among the choices of :class:`FitOptions`."""
    if method not in ("displacement", "velocity"):
        raise ValueError(f"method must be 'displacement' or 'velocity'; found {method!r}")
    if se not in ("model", "white", "ar1", "bootstrap"):
        raise ValueError(f"se must be 'model', 'white', 'ar1' or 'bootstrap'; found {se!r}")


def check_positions_option(positions) -> None:
    """ValueError unless `positions` is "auto", "edges" or "fixes"."""
    if positions not in ("auto", "fixes", "edges"):
        raise ValueError(f"positions must be 'auto', 'edges' or 'fixes'; found {positions!r}")


# --------------------------------------------------------------------------------------------
# the least squares
# --------------------------------------------------------------------------------------------

def least_squares_with_intercept(D, P):
    """``P = c + z·D`` by complex least squares: (z, c, Σ|D − D̄|²)."""
    Dm, Pm = D.mean(), P.mean()
    dD = D - Dm
    Sdd = float(np.sum(np.abs(dD) ** 2))
    z = np.sum(np.conj(dD) * (P - Pm)) / Sdd
    c = Pm - z * Dm
    return z, c, Sdd


class _Solve(NamedTuple):
    """One least-squares solve on the points `used`: z, c, the regressor's sum of squares and
    the residuals of every point, m (velocity form: also Xv and W − z·Xv at the used points;
    displacement form: the position weights λ of ẑ at the used points and the lever arm r, m,
    when fitted)."""

    z: complex
    c: complex
    s_xx: float
    r_all: np.ndarray
    x: np.ndarray | None = None
    r_fit: np.ndarray | None = None
    lam: np.ndarray | None = None
    arm_r: complex | None = None


@dataclass(frozen=True, eq=False)
class _LeastSquares:
    """The fit after the rejection: z, c, ``s_xx`` (Σ|D − D̄|², or Σ|Xv|² for the velocity form;
    with the lever arm ``1/Σ|λ|²``), the residual of every point ``r_all`` (m) at times
    ``t_res`` (s), the points ``used``, the regressor ``x`` and residual ``r_fit`` at the used
    points (m, velocity form m/s), the interval lengths ``dt`` (s, velocity form); displacement
    form: the position weights ``lam`` of ẑ at the used points (m⁻¹), and the lever-arm column
    ``arm`` at the used points with its fitted ``arm_r`` (m) when the fit carries one."""

    z: complex
    c: complex
    s_xx: float
    r_all: np.ndarray
    used: np.ndarray
    n_total: int
    x: np.ndarray
    r_fit: np.ndarray
    t_res: np.ndarray
    dt: np.ndarray | None = None
    lam: np.ndarray | None = None
    arm: np.ndarray | None = None
    arm_r: complex | None = None


def _check_count(n_total, min_n, method) -> None:
    if n_total < min_n:
        raise InsufficientDataError(
            f"{n_total} {'fix interval' if method == 'velocity' else 'fix'}(es) in the period; "
            f"the {method} fit needs at least {min_n}")


#: Most solves of the outlier rejection of one displacement or velocity fit.
MAX_REJECTION_SOLVES = 20


def _iterate_rejection(solve, n_total, min_n, reject_sigma) -> tuple[_Solve, np.ndarray]:
    """Solve on every point, then (with `reject_sigma`) refit without the points whose residual
    exceeds `reject_sigma` times the 2-D rms until nothing changes (at most
    :data:`MAX_REJECTION_SOLVES` solves; a rejection still changing then, e.g. cycling between
    two point sets, is warned of and its last fit kept)."""
    used = np.ones(n_total, bool)
    for _ in range(MAX_REJECTION_SOLVES):
        sol = solve(used)
        if reject_sigma is None:
            break
        rms = np.sqrt(np.mean(np.abs(sol.r_all[used]) ** 2))
        new = np.abs(sol.r_all) <= reject_sigma * rms
        if np.array_equal(new, used):
            break
        if new.sum() < min_n:
            raise InsufficientDataError(
                f"the {reject_sigma:g}-sigma rejection left {int(new.sum())} point(s); "
                f"at least {min_n} are needed")
        used = new
    else:
        warnings.warn(f"bottom track: the {reject_sigma:g}-sigma rejection still changed its points after "
                      f"{MAX_REJECTION_SOLVES} solves ({int(used.sum())} of {n_total} kept by the last); "
                      "that fit is used. Points near the threshold flip in and out: look at the segment's "
                      "residuals, or set reject_sigma=None", CalibrationQualityWarning, stacklevel=5)
    return sol, used


def _keep_lever_arm(D, P, g, mode) -> bool:
    """Whether the displacement fit carries the lever-arm term `g` (lever-arm column at every
    position, or None): never without headings, with ``mode=None`` or a heading range below
    ``MIN_HEADING_RANGE_DEG``, or when the residual dof would fall below :data:`MIN_SE_DOF`;
    always with "fit"; with "auto" when its F test finds it and the arm is no longer than
    :data:`~adcpkit.stages.bottomtrack.lever_arm.LEVER_ARM_MAX_M` (a warning otherwise;
    :mod:`~adcpkit.stages.bottomtrack.lever_arm`)."""
    M = P.size
    if mode is None or g is None or not np.isfinite(g).all() or 2 * M - 4 - LEVER_ARM_TERMS < MIN_SE_DOF:
        return False
    if heading_range_deg(-np.rad2deg(np.angle(-g))) < MIN_HEADING_RANGE_DEG:
        return False
    if mode == "fit":
        return True
    z0, c0, _ = least_squares_with_intercept(D, P)
    z1, c1, r1, _, _ = least_squares_with_lever_arm(D, g, P)
    if not lever_arm_is_significant(P - c0 - z0 * D, P - c1 - z1 * D - r1 * g, M):
        return False
    if abs(r1) > LEVER_ARM_MAX_M:
        warnings.warn(f"bottom track: the fixes move against the integrated BT in turns as a lever arm of "
                      f"{abs(r1):.0f} m would ({r1.real:.0f} m starboard, {r1.imag:.0f} m forward), longer "
                      f"than any ship's ({LEVER_ARM_MAX_M:.0f} m); not fitted. A GPS clock offset (fixes "
                      "lagging) or a heading error in the turns does this: check the water track's dt "
                      "(bt_clock_offset) and the heading correction", CalibrationQualityWarning, stacklevel=5)
        return False
    return True


def _solve_displacement(tf, P, D, options: FitOptions, g=None) -> _LeastSquares:
    n_total = P.size
    min_n = max(options.min_fixes, 3)
    _check_count(n_total, min_n, "displacement")
    arm = g if _keep_lever_arm(D, P, g, options.lever_arm) else None

    def solve(used):
        if arm is None:
            z, c, Sdd = least_squares_with_intercept(D[used], P[used])
            return _Solve(z, c, Sdd, P - c - z * D, lam=np.conj(D[used] - D[used].mean()) / Sdd)
        z, c, r, lam, S = least_squares_with_lever_arm(D[used], arm[used], P[used])
        return _Solve(z, c, S, P - c - z * D - r * arm, lam=lam, arm_r=r)

    sol, used = _iterate_rejection(solve, n_total, min_n, options.reject_sigma)
    return _LeastSquares(z=sol.z, c=sol.c, s_xx=sol.s_xx, r_all=sol.r_all, used=used, n_total=n_total,
                         x=D[used], r_fit=sol.r_all[used], t_res=tf, lam=sol.lam,
                         arm=None if arm is None else arm[used], arm_r=sol.arm_r)


def _solve_velocity(tf, P, D, options: FitOptions) -> _LeastSquares:
    dt = np.diff(tf)
    ok = dt > 0
    W_all = np.diff(P)[ok] / dt[ok]
    Xv_all = np.diff(D)[ok] / dt[ok]
    t_res = 0.5 * (tf[1:] + tf[:-1])[ok]
    dt = dt[ok]
    n_total = W_all.size
    min_n = max(options.min_fixes - 1, 2)
    _check_count(n_total, min_n, "velocity")

    def solve(used):
        W, Xv = W_all[used], Xv_all[used]
        Sxx = float(np.sum(np.abs(Xv) ** 2))
        z = np.sum(np.conj(Xv) * W) / Sxx
        r_all = (W_all - z * Xv_all) * dt  # metres per interval
        return _Solve(z, 0.0 + 0.0j, Sxx, r_all, Xv, (W - z * Xv))

    sol, used = _iterate_rejection(solve, n_total, min_n, options.reject_sigma)
    return _LeastSquares(z=sol.z, c=sol.c, s_xx=sol.s_xx, r_all=sol.r_all, used=used, n_total=n_total,
                         x=sol.x, r_fit=sol.r_fit, t_res=t_res, dt=dt)


def _position_weights(ls: _LeastSquares, tf, n_positions, method) -> tuple[np.ndarray, np.ndarray]:
    """The estimator as weights on the positions, ``ẑ = Σ λ_j P_j`` (complex, m⁻¹), and the
    positions that carry them (velocity form: the ends of the used intervals)."""
    lam = np.zeros(n_positions, complex)
    if method == "velocity":
        okidx = np.flatnonzero(np.diff(tf) > 0)[ls.used]
        c_i = np.conj(ls.x) / ls.dt[ls.used] / ls.s_xx
        np.add.at(lam, okidx + 1, c_i)
        np.add.at(lam, okidx, -c_i)
        support = np.zeros(n_positions, bool)
        support[okidx] = support[okidx + 1] = True
    else:
        lam[ls.used] = ls.lam
        support = ls.used
    return lam, support


# --------------------------------------------------------------------------------------------
# standard errors
# --------------------------------------------------------------------------------------------

def _bootstrap_se(ls: _LeastSquares, noise: ResidualNoise, options: FitOptions,
                  rng: np.random.Generator) -> tuple[float, float]:
    """Moving-block bootstrap SEs of A (dimensionless) and φ (degrees; module docstring)."""
    M = int(ls.used.sum())
    rho_c, n_boot, z = noise.rho_used, options.n_boot, ls.z
    ell = -1.0 / np.log(rho_c) if rho_c > 0 else 0.3
    b = int(np.clip(np.ceil(3 * ell), 1, max(1, M // 3)))
    nblk = int(np.ceil(M / b))
    starts = rng.integers(0, M - b + 1, size=(n_boot, nblk))
    ii = (starts[:, :, None] + np.arange(b)).reshape(n_boot, -1)[:, :M]
    if options.method == "velocity":
        Xv = ls.x
        rb = noise.r[ii] * np.sqrt(2 * M / (2 * M - 2))
        Wb = z * Xv[None, :] + rb
        zb = (Wb @ np.conj(Xv)) / ls.s_xx
    else:  # the estimator is linear in the positions: ẑ_b = z + Σ λ_j r_b,j
        rb = noise.r[ii] * np.sqrt(2 * M / (2 * M - 4 - noise.n_extra))
        zb = z + rb @ ls.lam
    return float(np.std(np.abs(zb), ddof=1)), float(np.rad2deg(np.std(np.angle(zb / z), ddof=1)))


class _ModelSE(NamedTuple):
    amplitude_se_model: float
    phase_se_deg_model: float
    bt_walk_m2_s: float
    effective_dof: float
    dof_inflation: float


_NO_MODEL_SE = _ModelSE(np.nan, np.nan, np.nan, np.nan, np.nan)


def _model_se(ls: _LeastSquares, noise: ResidualNoise, gps: GpsNoise | None, lam, support, tf, edges, *,
              amplitude, se_white, method, bt_walk, gps_tau_s) -> tuple[_ModelSE | None, float]:
    """The noise-model SEs (:mod:`~adcpkit.stages.bottomtrack.noise`; None when there is no BT scatter to give β) and
    the pooled GPS correlation time used, s (NaN: the fit's own ρ)."""
    M = int(ls.used.sum())
    walk = walk_variance(lam[support], tf[support], edges)
    nu_ar1 = ar1_dof(M, max(noise.rho_used, 0.0), 2.0 if method == "velocity" else 4.0 + noise.n_extra)
    walk_ss = 0.0
    if gps is not None and np.isfinite(gps_tau_s) and np.isfinite(bt_walk[0]):
        walk_ss = bt_walk[0] * walk_residual_trace(gps, edges)
    v_gps, nu_gps, tau_used = gps_variance(
        gps, lam[ls.used] if gps is not None else None, v_ar1=(se_white * noise.ar1_inflation) ** 2,
        nu_ar1=nu_ar1, gps_tau_s=gps_tau_s, walk_ss=walk_ss)
    v, nu_eff = model_variance(v_gps, nu_gps, walk, bt_walk)
    if not (np.isfinite(v) and v > 0):
        return None, tau_used
    k_t = dof_inflation(nu_eff)
    se_A = float(np.sqrt(v) * k_t)
    return _ModelSE(se_A, float(np.rad2deg(se_A / amplitude)), bt_walk[0], float(nu_eff), k_t), tau_used


def _residuals_dataset(ls: _LeastSquares, t0, method) -> xr.Dataset:
    res_time = (np.int64(t0) + np.round(ls.t_res * 1e9).astype("int64")).astype("datetime64[ns]")
    return xr.Dataset(
        {
            "east_m": ("fix_time", ls.r_all.real, {"units": "m", "long_name": "eastward fit residual"}),
            "north_m": ("fix_time", ls.r_all.imag, {"units": "m", "long_name": "northward fit residual"}),
            "used": ("fix_time", ls.used, {"long_name": "point used in the fit"}),
        },
        coords={"fix_time": res_time},
        attrs={"method": method,
               "comment": "navigation minus fitted (c + z * integrated BT, + the lever arm's "
                          "r * g when fitted); velocity form: per-interval displacement misfit "
                          "(W - z X) dt"},
    )


# --------------------------------------------------------------------------------------------
# one period
# --------------------------------------------------------------------------------------------

def fit_period(prep: PreparedCruise, first: int, last: int, X: np.ndarray, options: FitOptions, *,
               gps_tau_s: float = np.nan, bt_walk: tuple[float, float] | None = None,
               stacklevel: int = 3) -> DisplacementFit:
    """The fit over ensembles `first`..`last` (inclusive) of BT velocities `X` (complex m/s, one
    per ensemble of the cruise: its own or the unrotated ones), without the heading term
    (:func:`add_heading_se`); `gps_tau_s` the cruise's pooled GPS correlation time, s (NaN: the
    period's own, displacement form with ``se="model"`` only), `bt_walk` the cruise's (β m² s⁻¹,
    Var(ln β)) (None: the BT velocity scatter of `X`;
    :mod:`~adcpkit.stages.bottomtrack.pooled_noise`). `stacklevel` of the turn warning,
    counted as from this function (3: the caller of its caller)."""
    method, se = options.method, options.se
    tf, P, edges, lat_ref, positions = _period_positions(prep, first, last, X, options, stacklevel + 2)
    Xs = X[first:last + 1]
    rng = np.random.default_rng(options.random_state)
    if se != "model":
        bt_walk = (np.nan, np.nan)
    elif bt_walk is None:
        bt_walk = prep.bt_walk(X)
    D = integrated_displacement(tf, edges, Xs)
    if method == "velocity":
        ls = _solve_velocity(tf, P, D, options)
    else:
        g = None
        if options.lever_arm is not None:
            headings = prep.headings_at(first, last, tf)
            g = None if headings is None else lever_arm_column(headings)
        ls = _solve_displacement(tf, P, D, options, g)
    A = float(np.abs(ls.z))
    if not np.isfinite(A) or A == 0:
        raise InsufficientDataError("the bottom-track displacement is zero or not finite over "
                                    "the period; the ship did not move over the ground")
    M = int(ls.used.sum())
    if method == "velocity":
        noise = velocity_noise(ls.r_fit, M)
        Rg = float(np.sqrt(np.mean(np.abs(D - D.mean()) ** 2)))
    else:  # the noise level from the residuals with a smooth heading drift projected out
        noise = displacement_noise(ls.r_fit, M, tf[ls.used], edges, Xs, ls.z, ls.x, ls.arm)
        Rg = float(np.sqrt(np.mean(np.abs(ls.x - ls.x.mean()) ** 2)))
    infl = noise.ar1_inflation
    se_A = noise.s / np.sqrt(ls.s_xx)
    se_A_white, se_phi_white = float(se_A), float(np.rad2deg(se_A / A))
    if se == "white":
        se_A_out, se_phi_out = se_A_white, se_phi_white
    elif se in ("ar1", "model"):  # "model": replaced below once the position weights λ exist
        se_A_out, se_phi_out = se_A_white * infl, se_phi_white * infl
    else:
        se_A_out, se_phi_out = _bootstrap_se(ls, noise, options, rng)
    lam, support = _position_weights(ls, tf, P.size, method)
    g_phase, g_amp = heading_influence(lam, tf, edges, Xs)
    gps = None
    if method == "displacement" and 2 <= M <= GPS_EXACT_MAX_POINTS and se == "model":
        cols = [np.ones(M), 1j * np.ones(M), ls.x, 1j * ls.x]
        if ls.arm is not None:
            cols += [ls.arm, 1j * ls.arm]
        if noise.n_drift:
            cols += heading_drift_columns(tf[ls.used], edges, Xs, ls.z, noise.n_drift)
        t_used = tf[ls.used]
        at_edges = bool(np.all(edges[np.minimum(np.searchsorted(edges, t_used), edges.size - 1)] == t_used))
        gps = GpsNoise(t_used, np.array(cols).T, noise.r, walk_s=t_used - edges[0] if at_edges else None)
    model, tau_used = _NO_MODEL_SE, np.nan
    if se == "model" and noise.dof >= MIN_SE_DOF:
        found, tau_used = _model_se(ls, noise, gps, lam, support, tf, edges, amplitude=A,
                                    se_white=se_A_white, method=method, bt_walk=bt_walk,
                                    gps_tau_s=gps_tau_s)
        if found is None:
            se = "ar1"  # no BT scatter (fewer than 3 contiguous triples): the AR(1) SE
        else:
            model = found
            se_A_out, se_phi_out = found.amplitude_se_model, found.phase_se_deg_model
    se_note, infl_se = "", infl
    if not noise.dof >= MIN_SE_DOF:
        se_note = (f"no SE: {M} {'fix interval' if method == 'velocity' else 'fix'}(es) leave "
                   f"{max(noise.dof, 0.0):.0f} residual degrees of freedom, fewer than {MIN_SE_DOF:g}; an "
                   "SE estimated from so few would be too small too often")
        se_A_white = se_phi_white = se_A_out = se_phi_out = np.nan
        infl_se = np.nan
    return DisplacementFit(
        method=method, amplitude=A, phase_deg=float(np.rad2deg(float(np.angle(ls.z)))),
        amplitude_se=float(se_A_out), phase_se_deg=float(se_phi_out), se_method=se,
        **model._asdict(),
        amplitude_se_white=se_A_white, phase_se_deg_white=se_phi_white,
        amplitude_se_ar1=se_A_white * infl_se, phase_se_deg_ar1=se_phi_white * infl_se,
        se_note=se_note,
        rho=float(noise.rho), rho_used=noise.rho_used, ar1_inflation=infl, s=noise.s,
        gps_tau_s=float(tau_used), _gps_noise=gps,
        rms_2d_m=float(np.sqrt(np.mean(np.abs(ls.r_all[ls.used]) ** 2))), intercept_m=complex(ls.c),
        n_used=M, n_total=int(ls.n_total), n_ensembles=int(last - first + 1),
        reject_sigma=None if options.reject_sigma is None else float(options.reject_sigma),
        radius_of_gyration_m=Rg, lat_ref=float(lat_ref),
        lever_arm_starboard_m=np.nan if ls.arm_r is None else float(ls.arm_r.real),
        lever_arm_forward_m=np.nan if ls.arm_r is None else float(ls.arm_r.imag),
        heading_weights=g_phase, amplitude_heading_weights=g_amp,
        residuals=_residuals_dataset(ls, prep.t0, method),
        start_time=prep.time_start[first], end_time=prep.time[last], positions=positions)


def _period_positions(prep: PreparedCruise, first, last, X, options: FitOptions, stacklevel: int):
    """(fix times s, positions complex path metres, ensemble edges s, mean latitude degrees,
    the positions resolved) of the period; raises when its BT or fixes cannot be fitted."""
    sl = slice(first, last + 1)
    Xs = X[sl]
    if not np.isfinite(Xs).all():
        bad = int((~np.isfinite(Xs)).sum())
        raise InsufficientDataError(
            f"{bad} ensemble(s) without bottom track inside the period "
            f"dday {prep.dday_start[first]:.4f}-{prep.dday_end[last]:.4f}; the integrated "
            "displacement needs contiguous BT (split the period with bt_segments)")
    edges = ensemble_edges(prep.ts[sl], prep.te[sl])
    if np.any(np.diff(edges) <= 0):
        raise InsufficientDataError("ensemble times are not increasing inside the period")
    # the fixes within 0.5 s of the period (prep.tf increases: a slice, not a scan of the cruise)
    sel = slice(int(np.searchsorted(prep.tf, edges[0] - 0.5, side="left")),
                int(np.searchsorted(prep.tf, edges[-1] + 0.5, side="right")))
    tf = np.clip(prep.tf[sel], edges[0], edges[-1])
    if tf.size < 2:
        raise InsufficientDataError(
            f"{tf.size} fix(es) during dday {prep.dday_start[first]:.4f}-"
            f"{prep.dday_end[last]:.4f}; the fit needs at least {options.min_fixes}")
    lat_ref = float(np.mean(prep.flat[sel]))
    x, y = path_metres_from_lonlat(prep.flon[sel], prep.flat[sel])
    positions = options.positions
    if positions == "auto":
        positions = "edges" if _dense_fixes(tf, edges) else "fixes"
    if positions == "edges":
        tf, x, y = _positions_at_edges(tf, x, y, edges, prep.max_fix_gap_s)
    else:
        _warn_fixes_in_turns(tf, edges, Xs, prep.dday_start[first], stacklevel)
    return tf, x + 1j * y, edges, lat_ref, positions


def _dense_fixes(tf, edges) -> bool:
    """Several fixes per ensemble (``positions="auto"``): interpolating them to the edges is then
    accurate (the error of a linear interpolation over a fix interval is the sagitta over that
    interval, ≤ 1/16 of the ensemble's) and keeps the fixes' noise nearly as it is; with about
    one fix per ensemble, interpolating to the edges would only move the sagitta error from the
    BT to the GPS side and average adjacent fixes' noise, which makes the SE conservative (a
    30-s clock offset: BT φ z-std 0.82 against 0.99 at the fixes, 32 seeds)."""
    if tf.size < 2:
        return False
    return float(np.median(np.diff(tf))) <= DENSE_FIX_FRACTION * float(np.median(np.diff(edges)))


def _positions_at_edges(tf, x, y, edges, max_fix_gap_s):
    """Path metres interpolated (in time) to the ensemble edges, where the integrated BT
    displacement is exact; edges inside a fix interval longer than `max_fix_gap_s` are dropped
    (``positions="edges"``, docs/validation.md "Remaining accuracy limits")."""
    i = np.clip(np.searchsorted(tf, edges), 1, tf.size - 1)
    exact = tf[np.minimum(np.searchsorted(tf, edges), tf.size - 1)] == edges  # np.isin, sorted
    ok = exact | ((tf[i] - tf[i - 1]) <= max_fix_gap_s)
    ok &= (edges >= tf[0]) & (edges <= tf[-1])
    e = edges[ok]
    return e, np.interp(e, tf, x), np.interp(e, tf, y)


def _warn_fixes_in_turns(tf, edges, X, dday0, stacklevel: int) -> None:
    """Warn when dense fixes (``positions="fixes"`` chosen although "edges" would be exact)
    sit inside turning ensembles; with about one fix per ensemble there is no better choice."""
    inner = edges[np.minimum(np.searchsorted(edges, tf), edges.size - 1)] != tf  # ~np.isin, sorted
    if not inner.any() or X.size < 2 or not _dense_fixes(tf, edges):
        return
    turn = np.abs(np.rad2deg(np.angle(X[1:] / X[:-1])))
    if np.nanmax(turn, initial=0.0) > TURN_WARNING_DEG:
        warnings.warn(
            f"bottom-track period at dday {dday0:.4f}: positions='fixes' with {int(inner.sum())} fix(es) "
            f"inside the ensembles and course changes of up to {np.nanmax(turn):.0f} deg between "
            "ensembles; mid-ensemble fixes lie off the linearly interpolated BT displacement in "
            "turns (A - 1 = +9e-3, phi = -0.15 deg on a noise-free grid with 5-min ensembles and "
            "10-s fixes); use positions='edges' or 'auto' (the default)", CalibrationQualityWarning,
            stacklevel=stacklevel)


def check_fit(fit: DisplacementFit, where: str, *, stacklevel: int = 3) -> None:
    """A :class:`CalibrationQualityWarning` for a phase more than 90° from zero (the RDI BT
    sign, pitfall 4) or an amplitude outside [0.8, 1.25] (units); `where` names the period."""
    if abs(fit.phase_deg) > 90.0:
        warnings.warn(
            f"bottom-track phase {fit.phase_deg:.2f} deg for {where} is more than 90 deg from "
            "zero: bt_u/bt_v are probably the bottom's velocity relative to the ship (RDI "
            "sign) rather than the ship's velocity over ground; flip their sign (pitfall 4)",
            CalibrationQualityWarning, stacklevel=stacklevel)
    elif not 0.8 <= fit.amplitude <= 1.25:
        warnings.warn(
            f"bottom-track amplitude {fit.amplitude:.4f} for {where} is far from 1: check the "
            "units of bt_u/bt_v (m/s) and of the positions", CalibrationQualityWarning,
            stacklevel=stacklevel)


#: [ASSUMPTION] Longest correlation time of the attitude ensembles' dh error, s: the slowest
#: AR(1) multipath of the heading correction's noise model (the longest of
#: :data:`~adcpkit.stages.heading.attitude_noise.TAU_GRID_S`); an upper bound on the correlation of
#: its white + AR(1) members (:func:`add_heading_se`).
ATTITUDE_ERROR_TAU_S = float(max(TAU_GRID_S))


def add_heading_se(fit: DisplacementFit, prep: PreparedCruise, b0: int, b1: int) -> DisplacementFit:
    """The fit with the heading-correction uncertainty of the period added to its phase SE.

    [DERIVED] A dh error δ_k in ensemble k moves the fitted phase by ``Σ g_k·δ_k``
    (:attr:`DisplacementFit.heading_weights`, normalised to sum 1), so the heading term is
    the sd of that sum, added in quadrature to the GPS/BT term (method notes §10.2:
    ``⊕ σ_hdg,segment``). Filled ensembles (source 1, 2): a fill error varies over hours and a
    segment lasts 1-3 h, so their errors are one common error, ``|Σ g_k σ_k|``. Attitude
    ensembles (source 0): their error is white plus an AR(1) multipath of at most
    :data:`ATTITUDE_ERROR_TAU_S` (the heading correction's noise model,
    :mod:`adcpkit.stages.heading.attitude_noise`), so errors of ensembles Δt apart are
    correlated by at most ``e^{−Δt/τ}``: ``Σ_jk g_j σ_j g_k σ_k e^{−|t_j − t_k|/τ}`` (taken as
    common to the whole segment, as the fills are, the attitude noise of a 100-min segment of
    1-min ensembles counted ~4× over and gave a BT φ z-std of 0.81 on the mc_se_honesty
    "corrected" cruises). The two parts are independent. Without source flags every ensemble
    counts as filled. The amplitude is not affected. Unchanged when the cruise records no
    ``heading_correction_se``.
    """
    if prep.hdg_se is None:
        return fit
    h = prep.hdg_se[b0:b1 + 1]
    ok = np.isfinite(h)
    if not ok.any():
        return fit
    g = fit.heading_weights
    g_sum = float(np.sum(g[ok]))
    if g_sum <= 0:
        return dataclasses.replace(fit, phase_se_deg=float(np.hypot(fit.phase_se_deg, float(np.mean(h[ok])))),
                                   se_method=f"{fit.se_method} + heading ({float(np.mean(h[ok])):.3f} deg)")
    a = np.where(ok, g * np.nan_to_num(h), 0.0) / g_sum
    src = prep.flags[b0:b1 + 1] if prep.flags is not None else None
    att = (src == 0) if src is not None else np.zeros(h.size, bool)
    s_fill = abs(float(np.sum(a[~att])))
    tm = 0.5 * (prep.ts[b0:b1 + 1] + prep.te[b0:b1 + 1])[att]
    corr = np.exp(-np.abs(tm[:, None] - tm[None, :]) / ATTITUDE_ERROR_TAU_S)
    s_att = float(np.sqrt(max(float(a[att] @ corr @ a[att]), 0.0)))
    s_h = float(np.hypot(s_fill, s_att))
    return dataclasses.replace(fit, phase_se_deg=float(np.hypot(fit.phase_se_deg, s_h)),
                               se_method=f"{fit.se_method} + heading ({s_h:.3f} deg)")


def fit_displacement(cruise: xr.Dataset, segment=None, *,
                     method: Literal["displacement", "velocity"] = "displacement",
                     se: Literal["model", "white", "ar1", "bootstrap"] = "model",
                     reject_sigma: float | None = None, min_fixes: int = 5,
                     max_fix_gap_s: float = 360.0, n_boot: int = 500,
                     random_state: int | None = 0,
                     positions: Literal["auto", "edges", "fixes"] = "auto",
                     gps_tau_s: float | None = None,
                     lever_arm: Literal["auto", "fit"] | None = "auto",
                     bt_walk_m2_s: float | None = None,
                     bt_walk_var_ln: float | None = None) -> DisplacementFit:
    """Complex least-squares fit ``navigation = A·e^{iφ}·BT`` over one bottom-track period.

    Displacement form ([P10], adcpkit default; method notes §4.3): ``P_j = c + z·D_j + e_j``
    with ``D_j`` the BT displacement integrated from the period start to fix time ``t_j``
    (cumulative sum of ``X_k·T_k``, interpolated inside the ensemble containing ``t_j``),
    ``P_j`` the fix positions in local metres, ``c`` a free start position, ẑ from (4.4), SEs
    from (4.5). Velocity form (§4.2): ``W_j = z·X_j`` per fix interval, (4.1)–(4.2).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset with ``bt_u``, ``bt_v`` (m/s, ship over ground) and positions.
    segment : int, row of :func:`bt_segments`, (start, end) or None
        The period: a segment number of ``bt_segments(cruise)``, a row of that table, a pair of
        datetime64 (UTC) or decimal days (days), or None for the span of all BT (which must be
        contiguous).
    method : {"displacement", "velocity"}, keyword-only
        Estimator (default "displacement").
    se : {"model", "white", "ar1", "bootstrap"}, keyword-only
        SE reported in ``amplitude_se``/``phase_se_deg`` (default "model": the AR(1) GPS
        variance plus the integrated-BT random walk, with the small-sample inflation;
        :mod:`~adcpkit.stages.bottomtrack.noise`, "Noise model"; white and AR(1) are always also
        stored).
    reject_sigma : float or None, keyword-only
        Iterative rejection of points with ``|r| > reject_sigma·rms₂D``, refitting each time
        (dimensionless; default None = off; 2.5 is the CODAS-style choice).
    min_fixes : int, keyword-only
        Fewest fixes for a fit (default 5).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate across for the nav speed, s (default 360).
    n_boot : int, keyword-only
        Bootstrap draws for ``se="bootstrap"`` (default 500).
    random_state : int or None, keyword-only
        Seed of the bootstrap (default 0).
    positions : {"auto", "edges", "fixes"}, keyword-only
        Positions the fit compares with the integrated BT. "edges": the fix positions
        interpolated to the ensemble edges, where the integrated ensemble-mean BT is exact.
        "fixes": every fix. "auto" (default): "edges" when the fixes are dense (median fix
        interval ≤ :data:`DENSE_FIX_FRACTION` of the median ensemble length), else "fixes";
        with fixes only at the ensemble ends (SA-era logging) all three are the same. With
        high-rate fixes and turns inside BT ensembles "fixes" is biased: mid-ensemble fixes lie
        off the linearly interpolated BT displacement by up to the sagitta of the turn
        (A − 1 = +9·10⁻³, φ = −0.15° on a noise-free survey grid with 5-min ensembles and 10-s
        fixes; "edges" is exact to 2·10⁻⁵), and a :class:`CalibrationQualityWarning` says so
        when a period with dense fixes inside its ensembles turns by more than
        :data:`TURN_WARNING_DEG` between consecutive ensembles. With about one fix per ensemble
        (not at the edges, e.g. after a clock-offset shift) "edges" would average adjacent
        fixes' noise and make the SE conservative, so "auto" keeps the fixes
        (docs/validation.md, "Remaining accuracy limits").
    gps_tau_s : float or None, keyword-only
        The cruise's pooled GPS correlation time, s (``thresholds["gps_tau_s"]`` of
        :func:`bottomtrack_calibration`) for the GPS part of the SE (see Returns); None
        (default) or NaN: the AR(1) factor of the period's own residuals.
    lever_arm : {"auto", "fit"} or None, keyword-only
        Fit the GPS antenna's lever arm with the displacement (displacement form): "auto"
        (default) when the heading turns through at least ``MIN_HEADING_RANGE_DEG`` and an F
        test finds the term (``LEVER_ARM_ALPHA``), "fit" whenever the heading turns that much,
        None never (fixes already at the transducer);
        :mod:`~adcpkit.stages.bottomtrack.lever_arm`. The fitted offset is in
        ``lever_arm_starboard_m``, ``lever_arm_forward_m``.
    bt_walk_m2_s, bt_walk_var_ln : float or None, keyword-only
        The cruise's BT walk rate β (m² s⁻¹) and its ``Var(ln β)`` (``thresholds`` of
        :func:`bottomtrack_calibration`, which takes β from the positions when they reject the
        BT scatter's, :mod:`~adcpkit.stages.bottomtrack.pooled_noise`); None (default): the
        BT velocity scatter of this cruise (``se="model"`` only).

    Returns
    -------
    DisplacementFit
        Its ``phase_se_deg`` includes the period's ``heading_correction_se`` (averaged with the
        fit's heading weights) in quadrature when the cruise records one, as the segment rows of
        :func:`bottomtrack_calibration` do. Its GPS correlation is the period's own unless
        `gps_tau_s` gives the cruise-pooled correlation time of
        :func:`bottomtrack_calibration` (``thresholds["gps_tau_s"]``), and its BT walk rate the
        period's BT scatter unless `bt_walk_m2_s` gives the cruise's: with both, as the rows of
        Table 3 are fitted, so that the refit of a Table 3 row reproduces its SE (the editor
        passes them).

    Raises
    ------
    InsufficientDataError
        No BT in the period, a BT gap inside it, or fewer than `min_fixes` fixes.
    """
    check_fit_options(method, se)
    check_positions_option(positions)
    check_lever_arm_option(lever_arm)
    prep = PreparedCruise(cruise, max_fix_gap_s=max_fix_gap_s)
    first, last = resolve_period(prep, cruise, segment)
    pooled = gps_tau_s is not None and np.isfinite(gps_tau_s) and method == "displacement" and se == "model"
    options = FitOptions(method=method, se=se, reject_sigma=reject_sigma, min_fixes=min_fixes, n_boot=n_boot,
                         random_state=random_state, positions=positions, lever_arm=lever_arm)
    walk = None
    if bt_walk_m2_s is not None and np.isfinite(bt_walk_m2_s):
        walk = (float(bt_walk_m2_s), float(bt_walk_var_ln) if bt_walk_var_ln is not None else 0.0)
    fit = fit_period(prep, first, last, prep.X, options, gps_tau_s=float(gps_tau_s) if pooled else np.nan,
                     bt_walk=walk)
    check_fit(fit, f"dday {prep.dday_start[first]:.4f}")
    # the same phase SE as the segment rows of bottomtrack_calibration (heading term included)
    return add_heading_se(fit, prep, first, last)
