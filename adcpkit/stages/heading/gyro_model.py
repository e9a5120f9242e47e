"""The statistical gyro-error model: regressors, nested sets, blocked-CV choice, fit.

Weighted least squares of the regressor sets :data:`MODEL_SETS` on the covered ensembles, the
set (and whether to anchor it at the gap edges) chosen by blocked cross-validation, standard
errors inflated for residual autocorrelation; the "physics" model
(:mod:`~adcpkit.stages.heading.physics`) competes in the same CV
(:func:`fit_gyro_error_model`). The assumptions are in the design choices of
:mod:`adcpkit.stages.heading`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import xarray as xr

from adcpkit.stages.heading._fitting import _cv_residuals, _fold_runs, _lag1_autocorrelation, _solve, _weighted_rms
from adcpkit.stages.heading.angles import wrap_deg
from adcpkit.stages.heading.ensembles import EnsembleDh
from adcpkit.stages.heading.motion_errors import (
    schuler_filtered,
    schuler_forcing,
    ship_velocity_from_positions,
    steaming_error_deg,
)
from adcpkit.stages.heading.physics import PHYSICS_SET, SCHULER_DAMPING_GRID_HOURS, fit_physics_damping
from adcpkit.stages.heading.result import GyroErrorModel

__all__ = ["MODEL_SETS", "PHYSICS_PREFERENCE", "GapModelOptions", "ModelFit", "fit_gyro_error_model",
           "design_matrix"]

#: Regressor sets of the gyro-error model, nested, in order of complexity. Regressors:
#: ``1``; ``sin_h``, ``cos_h``, ``sin_2h``, ``cos_2h`` of the gyro heading (clockwise from north);
#: ``steaming`` = S (degrees, :func:`steaming_error_deg`); ``lat`` = latitude − cruise mean
#: latitude of the covered ensembles (degrees); ``tau``, ``tau2`` = time scaled to [−1, 1] over
#: the cruise and its square (dimensionless); ``schuler`` = the damped Schuler oscillation driven
#: by the GPS north acceleration with unit gain K = 1 (degrees, :func:`schuler_regressor_deg`).
MODEL_SETS: dict[str, tuple[str, ...]] = {
    "constant": ("1",),
    "harmonic": ("1", "sin_h", "cos_h", "sin_2h", "cos_2h"),
    "harmonic+steaming": ("1", "sin_h", "cos_h", "sin_2h", "cos_2h", "steaming"),
    "full": ("1", "sin_h", "cos_h", "sin_2h", "cos_2h", "steaming", "lat", "tau", "tau2"),
    "harmonic+steaming+schuler": ("1", "sin_h", "cos_h", "sin_2h", "cos_2h", "steaming",
                                  "schuler"),
    "full+schuler": ("1", "sin_h", "cos_h", "sin_2h", "cos_2h", "steaming", "lat", "tau",
                     "tau2", "schuler"),
}
_ALL_REGRESSORS = MODEL_SETS["full+schuler"]

#: [ASSUMPTION] "auto" takes the physics model unless another set's blocked CV rms is lower by
#: more than this factor: with ~5 CV blocks the CV rms is noisy (Monte Carlo: the physics model
#: filled 10-h survey gaps better on seeds where a statistical set won the CV by up to 20 %).
PHYSICS_PREFERENCE = 1.25


@dataclass(frozen=True)
class GapModelOptions:
    """The gyro-error model that fills long gaps (keywords of :func:`heading_correction`).

    Attributes
    ----------
    model : {"auto", "none", "physics", or a key of MODEL_SETS}
        "auto" picks by blocked CV among :data:`MODEL_SETS` and the "physics" model; a name
        forces it; "none" fits no model.
    anchor : bool or "auto"
        Fill long gaps with the model plus the edge residuals interpolated in time (True), the
        model alone (False), or whichever has the lower blocked CV rms ("auto").
    cv_block_hours : float
        Cross-validation block length, hours (24).
    schuler_period_s : float
        Schuler period of the ``schuler`` regressor, s (5063 s = 84.4 min).
    schuler_damping_hours : float
        e-folding damping time of the ``schuler`` regressor of the :data:`MODEL_SETS`, hours (1.5).
    schuler_damping_grid_hours : tuple of float
        Damping times tried for the "physics" model, hours (:data:`SCHULER_DAMPING_GRID_HOURS`).
    """

    model: str = "auto"
    anchor: bool | str = "auto"
    cv_block_hours: float = 24.0
    schuler_period_s: float = 5063.0
    schuler_damping_hours: float = 1.5
    schuler_damping_grid_hours: tuple[float, ...] = SCHULER_DAMPING_GRID_HOURS


@dataclass(frozen=True)
class ModelFit:
    """A fitted gyro-error model and what filling and its uncertainty need.

    Attributes
    ----------
    model : GyroErrorModel
        The model (coefficients with the constant in absolute dh, degrees).
    prediction : numpy.ndarray
        Its prediction at every ensemble, relative to the cruise mean dh
        (:attr:`EnsembleDh.ref`), degrees.
    design : numpy.ndarray (n_ens, p)
        Its regressors at every ensemble, units of the regressors.
    cov : numpy.ndarray (p, p)
        Covariance of its coefficients, degrees² per unit².
    """

    model: GyroErrorModel
    prediction: np.ndarray
    design: np.ndarray
    cov: np.ndarray


@dataclass(frozen=True)
class _SetsFit:
    """The chosen regressor set fitted on the covered rows, with the CV rms of every set."""

    name: str
    chosen_by: str
    coef: np.ndarray
    se: np.ndarray
    cov: np.ndarray
    cv: dict
    cv_anch: dict
    fit_rms: float
    rho: float
    cols: list
    anchored: bool


def _harmonic_means(heading_deg, samples):
    """Per-ensemble (sin h, cos h, sin 2h, cos 2h): averaged over each ensemble's accepted dh
    samples (their gyro headings) where `samples` = ``(t, k, gyro_heading_deg, n_ens)`` has
    any, else of the ensemble-mean heading.

    The dh of an ensemble is the mean over its accepted samples, so its heading-dependent part
    is the mean of the harmonics over those samples, not the harmonics of the mean heading: in
    an ensemble that holds a slew the two differ by up to ~10 % of the amplitude, and those
    ensembles are the ones that identify the harmonics.
    """
    h = np.deg2rad(heading_deg)
    out = np.column_stack([np.sin(h), np.cos(h), np.sin(2 * h), np.cos(2 * h)])
    if samples is None:
        return out
    _, k, hs, n = samples
    cnt = np.bincount(k, minlength=n)
    if not cnt.any():
        return out
    r = np.deg2rad(hs)
    for j, f in enumerate((np.sin(r), np.cos(r), np.sin(2 * r), np.cos(2 * r))):
        tot = np.bincount(k, weights=f, minlength=n)
        out[:, j] = np.where(cnt > 0, tot / np.maximum(cnt, 1), out[:, j])
    return out


def design_matrix(cruise: xr.Dataset, heading_deg, tmid_s, ok, schuler, harmonics=None) -> np.ndarray:
    """Every regressor of :data:`MODEL_SETS` (``"full+schuler"`` order) at every ensemble.

    Parameters
    ----------
    cruise : xarray.Dataset
        Cruise with ``lat`` (degrees north), ``lon`` and the ensemble times (for the ship
        velocity of the steaming error).
    heading_deg : numpy.ndarray
        Ensemble gyro heading, degrees clockwise from north.
    tmid_s : numpy.ndarray
        Ensemble mid times, s.
    ok : numpy.ndarray of bool
        The covered ensembles (``lat`` is relative to their mean latitude).
    schuler : numpy.ndarray
        The ``schuler`` regressor, degrees.
    harmonics : numpy.ndarray (n_ens, 4) or None
        (sin h, cos h, sin 2h, cos 2h) per ensemble (:func:`_harmonic_means`); None: of
        `heading_deg`.

    Returns
    -------
    numpy.ndarray (n_ens, 10)
        Regressors, units as in :data:`MODEL_SETS`; NaN (missing heading or position) as 0.
    """
    lat = cruise["lat"].values.astype(np.float64)
    okf = ok & np.isfinite(lat)
    lat0 = float(np.mean(lat[okf])) if okf.any() else 0.0
    t_mid0 = 0.5 * (tmid_s[0] + tmid_s[-1])
    t_half = max(0.5 * (tmid_s[-1] - tmid_s[0]), 1.0)
    hm = _harmonic_means(heading_deg, None) if harmonics is None else harmonics
    ve, vn = ship_velocity_from_positions(cruise)
    S = steaming_error_deg(ve, vn, lat)
    S = np.where(np.isfinite(S), S, 0.0)
    tau = (tmid_s - t_mid0) / t_half
    cols = {
        "1": np.ones(hm.shape[0]),
        "sin_h": hm[:, 0], "cos_h": hm[:, 1],
        "sin_2h": hm[:, 2], "cos_2h": hm[:, 3],
        "steaming": S,
        "lat": np.where(np.isfinite(lat), lat - lat0, 0.0),
        "tau": tau, "tau2": tau**2,
        "schuler": schuler,
    }
    # a missing heading or position must not poison the normal equations: such rows get 0
    return np.nan_to_num(np.column_stack([cols[r] for r in _ALL_REGRESSORS]), nan=0.0)


def _choose_set(cv, cv_anch, force, anchor):
    """(set name, anchored, chosen_by): the lowest CV rms, or the forced set."""
    if force is None:
        options = [(v, k, False) for k, v in cv.items() if np.isfinite(v) and anchor is not True]
        options += [(v, k, True) for k, v in cv_anch.items() if np.isfinite(v) and anchor is not False]
        if options:
            _, name, anchored = min(options)
        else:
            name, anchored = "constant", bool(anchor is True)
        return name, anchored, "cross-validation"
    if anchor == "auto":
        a_, p_ = cv_anch.get(force, np.nan), cv.get(force, np.nan)
        anchored = bool(np.isfinite(a_) and (not np.isfinite(p_) or a_ < p_))
    else:
        anchored = bool(anchor)
    return force, anchored, "user"


def _fit_sets(X, y, w, t, fold, candidates, force, anchor) -> _SetsFit:
    """Blocked CV of each candidate set (plain and anchored); fit of the chosen one.

    X, y, w, t (s), fold are on the covered (attitude) rows, time-ordered. A fold is a
    contiguous run of rows; its "anchored" prediction adds the training residuals at the two
    rows bracketing the fold, interpolated linearly in time (held at the cruise ends).
    """
    idx = {r: i for i, r in enumerate(_ALL_REGRESSORS)}
    starts, ends, run_of_row = _fold_runs(fold)
    Xw = X * w[:, None]
    outer = Xw[:, :, None] * X[:, None, :]
    A_f = np.add.reduceat(outer, starts, axis=0)
    b_f = np.add.reduceat(Xw * y[:, None], starts, axis=0)
    A = A_f.sum(0)
    b = b_f.sum(0)
    n_folds = starts.size
    cv, cv_anch = {}, {}
    for name in candidates:
        cols = [idx[r] for r in MODEL_SETS[name]]
        p = len(cols)
        if y.size < p + 2 or n_folds < 2:
            cv[name] = cv_anch[name] = float("nan")
            continue
        Ac = A[np.ix_(cols, cols)]
        bc = b[cols]
        Ak = Ac[None] - A_f[:, cols][:, :, cols]
        bk = bc[None] - b_f[:, cols]
        coef = _solve(Ak, bk)  # (n_folds, p)
        r, ra = _cv_residuals(X, y, t, coef, starts, ends, run_of_row, cols)
        cv[name] = _weighted_rms(r, w)
        cv_anch[name] = _weighted_rms(ra, w)
    name, anchored, chosen_by = _choose_set(cv, cv_anch, force, anchor)
    cols = [idx[r] for r in MODEL_SETS[name]]
    p = len(cols)
    Ac = A[np.ix_(cols, cols)]
    coef = _solve(Ac, b[cols])
    r = y - X[:, cols] @ coef
    wn = w / w.mean()
    dof = max(y.size - p, 1)
    sigma2 = float(np.sum(wn * r**2) / dof)
    rho = _lag1_autocorrelation(r)
    rho_c = min(max(rho, 0.0), 0.999)
    infl = (1 + rho_c) / (1 - rho_c)
    cov = np.linalg.pinv(Ac / w.mean()) * sigma2 * infl
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    return _SetsFit(name=name, chosen_by=chosen_by, coef=coef, se=se, cov=cov, cv=cv, cv_anch=cv_anch,
                    fit_rms=_weighted_rms(r, w), rho=rho, cols=cols, anchored=anchored)


def _cv_folds(length_s, tmid_s, ok, cv_block_hours):
    """Weights (mean 1), CV fold of each covered row and the block length (hours) used."""
    w_all = np.maximum(length_s, 1e-3)
    span_h = (tmid_s[ok][-1] - tmid_s[ok][0]) / 3600.0
    block_h = float(cv_block_hours)
    if span_h < 5 * block_h:
        block_h = max(span_h / 5.0, 1e-3)
    fold = np.floor((tmid_s[ok] - tmid_s[ok][0]) / (block_h * 3600.0)).astype(np.int64)
    return w_all[ok] / np.mean(w_all[ok]), fold, block_h


def fit_gyro_error_model(cruise: xr.Dataset, ens: EnsembleDh, options: GapModelOptions) -> ModelFit:
    """Fit the gyro-error model on the accepted ensembles of `ens` (``options.model`` not "none").

    Regressors are averaged over the same accepted samples as each covered ensemble's dh (the
    ensemble interval elsewhere). With ``model="auto"`` (unless ``anchor=False``) or
    ``model="physics"`` the physics model, its Schuler damping fitted over
    ``schuler_damping_grid_hours``, competes with the CV choice among :data:`MODEL_SETS` and
    wins unless that set's CV rms is lower by more than :data:`PHYSICS_PREFERENCE` (always for
    "physics", when it can be fitted).
    """
    ok, tmid = ens.ok, ens.mid_time_s
    n_ens = ok.size
    s_harm = s_sch = None
    if ens.samples is not None:
        s = ens.samples
        keep = ok[s.ensemble]
        s_harm = (s.time_s[keep], s.ensemble[keep], s.gyro_heading[keep], n_ens)
        s_sch = (s.time_s[keep], s.ensemble[keep], ens.t_start / 1e9, ens.t_end / 1e9)
    forcing = schuler_forcing(cruise, 60.0)
    sch = (np.zeros(n_ens) if forcing is None else
           schuler_filtered(forcing, options.schuler_period_s, options.schuler_damping_hours, s_sch))
    X = design_matrix(cruise, ens.heading, tmid, ok, sch, _harmonic_means(ens.heading, s_harm))
    y = ens.dh[ok]
    w, fold, block_h = _cv_folds(ens.length_s, tmid, ok, options.cv_block_hours)
    model, anchor = options.model, options.anchor
    force = None if model in ("auto", "physics") else model
    fit = _fit_sets(X[ok], y, w, tmid[ok], fold, list(MODEL_SETS), force, anchor)
    X_used = X[:, fit.cols]
    names = MODEL_SETS[fit.name]
    damping_used = float(options.schuler_damping_hours) if "schuler" in names else float("nan")
    cv_phys: dict[float, float] = {}
    if model == "physics" or (model == "auto" and anchor is not False):
        max_step = max(900.0, 3.0 * float(np.median(ens.length_s[ok])))
        phys, cv_phys = fit_physics_damping(X, ok, y, w, tmid[ok], fold, max_step, forcing, s_sch,
                                            period_s=options.schuler_period_s,
                                            damping_grid_hours=options.schuler_damping_grid_hours)
        chosen_cv = (fit.cv_anch if fit.anchored else fit.cv).get(fit.name, np.inf)
        if phys is not None and (model == "physics" or phys.cv < PHYSICS_PREFERENCE * chosen_cv):
            damping_used = phys.damping_hours
            fit = dataclasses.replace(fit, name="physics", coef=phys.coef, se=phys.se, cov=phys.cov,
                                      anchored=True, fit_rms=phys.fit_rms, rho=phys.rho,
                                      chosen_by="user" if model == "physics" else "cross-validation")
            X_used = phys.design
            names = PHYSICS_SET
    pred_rel = X_used @ fit.coef
    coef_abs = np.asarray(fit.coef, float).copy()
    coef_abs[0] = wrap_deg(coef_abs[0] + ens.ref)  # the constant is fitted relative to ref
    out = GyroErrorModel(
        name=fit.name, regressors=names, coef=coef_abs,
        coef_se=np.asarray(fit.se, float), cv_rms=fit.cv,
        cv_rms_anchored=fit.cv_anch, anchored=fit.anchored, fit_rms=fit.fit_rms,
        n_fit=int(ok.sum()), cv_blocks=int(np.unique(fold).size), cv_block_hours=block_h,
        autocorrelation=fit.rho, chosen_by=fit.chosen_by,
        schuler_damping_hours=damping_used, cv_rms_physics=cv_phys)
    return ModelFit(model=out, prediction=pred_rel, design=X_used, cov=fit.cov)
