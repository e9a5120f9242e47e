"""The gyro-error gap models: regressors, candidates, choice by gap-shaped CV, final fit.

Weighted least squares of the regressor sets :data:`MODEL_SETS` on the covered ensembles
(plain, or anchored at the gap edges), the "physics" and "dynamics" models
(:mod:`~adcpkit.stages.heading.physics`, fitted on first differences), all offered to one
choice: blocks of covered ensembles shaped like the gaps being filled are held out, filled as a
gap is, and the simplest candidate within one standard error of the best is kept
(:mod:`~adcpkit.stages.heading.gap_cv`, :func:`fit_gyro_error_model`) — or, with
``model_average``, the candidates' fills weighted by their held-out errors (:func:`_mixture_fit`). Standard errors of the
sets are inflated for residual autocorrelation. The assumptions are in the design choices of
:mod:`adcpkit.stages.heading`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import xarray as xr

from adcpkit.stages.heading._fitting import _lag1_autocorrelation, _solve, _weighted_rms
from adcpkit.stages.heading.angles import wrap_deg
from adcpkit.stages.heading.attitude_noise import (
    EnsembleNoise,
    SampleNoise,
    attitude_noise_from_residuals,
    quiet_ensembles,
)
from adcpkit.stages.heading.ensembles import EnsembleDh
from adcpkit.stages.heading.gap_cv import (
    Candidate,
    CVResult,
    GapShape,
    append_mixture,
    average_weights,
    gap_cv,
    gap_shapes,
    heldout_windows,
    one_se_choice,
)
from adcpkit.stages.heading.motion_errors import (
    schuler_filtered,
    schuler_forcing,
    ship_velocity_from_positions,
    steaming_error_deg,
)
from adcpkit.stages.heading.physics import (
    DYNAMICS_SET,
    HEADING_LAG_GRID_MINUTES,
    PHYSICS_SET,
    SCHULER_DAMPING_GRID_HOURS,
    DesignCache,
    differenced_system,
    fit_physics,
    fit_physics_grid,
    heading_track,
    prior_sd,
)
from adcpkit.stages.heading.result import GyroErrorModel
from adcpkit.stages.heading.uncertainty import within_variance
from adcpkit.stages.heading.wander import (
    PERIODIC_SEARCH_BIN_S,
    PeriodicWander,
    fit_periodic,
    fit_periodic_coef,
    periodic_basis,
)

__all__ = ["MODEL_SETS", "MODEL_NAMES", "AUTO_MODELS", "GapModelOptions", "ModelFit", "fit_gyro_error_model",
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

#: The gap models that ``model="auto"`` chooses among, in order of complexity (every one
#: anchored at the gap edges): "constant" (the straight line between the gap edges), "physics"
#: (:data:`~adcpkit.stages.heading.PHYSICS_SET` fitted on first differences, damping fitted),
#: "constant+periodic" (the straight line after
#: :data:`~adcpkit.stages.heading.wander.PERIODIC_COMPONENTS` slow sinusoids of the wander),
#: "dynamics" (:data:`~adcpkit.stages.heading.DYNAMICS_SET`, damping and heading lag fitted),
#: then "physics+periodic" and "dynamics+periodic". The regressor sets fitted on levels
#: (:data:`MODEL_SETS` other than "constant") are not among them: they absorb the wander into
#: the heading and steaming coefficients, and their held-out error does not predict their fill
#: error when a gap holds headings the covered ensembles do not (Monte Carlo,
#: docs/validation.md). They can be forced by name, and ``anchor=False`` chooses among them.
AUTO_MODELS: tuple[str, ...] = ("constant", "physics", "constant+periodic", "dynamics", "physics+periodic",
                                "dynamics+periodic")

#: Every gap model that ``model=`` accepts by name.
MODEL_NAMES: tuple[str, ...] = tuple(MODEL_SETS) + tuple(m for m in AUTO_MODELS if m not in MODEL_SETS)


@dataclass(frozen=True)
class GapModelOptions:
    """The gyro-error model that fills long gaps (keywords of :func:`heading_correction`).

    Attributes
    ----------
    model : {"auto", "none", or one of MODEL_NAMES}
        "auto" picks by gap-shaped CV among :data:`MODEL_NAMES`; a name forces it; "none" fits
        no model.
    anchor : bool or "auto"
        Fill long gaps with the model plus the edge residuals interpolated in time (True), the
        model alone (False), or as the CV chooses ("auto"; anchored unless plain wins by more
        than the CV noise).
    cv_block_hours : float
        Length of the held-out blocks when the cruise has no gap to shape them after, hours
        (24).
    schuler_period_s : float
        Schuler period of the ``schuler`` regressor, s (5063 s = 84.4 min).
    schuler_damping_hours : float
        e-folding damping time of the ``schuler`` regressor of the :data:`MODEL_SETS`, hours (1.5).
    schuler_damping_grid_hours : tuple of float
        Damping times tried for the "physics" and "dynamics" models, hours
        (:data:`SCHULER_DAMPING_GRID_HOURS`).
    model_average : {"hedge", "none", "stack", "inverse_ms", "one_se_set", "bootstrap"}
        ``model="auto"`` only: fill with the candidates' fills weighted by their held-out
        errors (:func:`~adcpkit.stages.heading.gap_cv.average_weights`; "hedge": half the
        one-SE choice, half ∝ 1/held-out mean square), or with the one-SE choice alone
        ("none", the default).
    """

    model: str = "auto"
    anchor: bool | str = "auto"
    cv_block_hours: float = 24.0
    schuler_period_s: float = 5063.0
    schuler_damping_hours: float = 1.5
    schuler_damping_grid_hours: tuple[float, ...] = SCHULER_DAMPING_GRID_HOURS
    model_average: str = "none"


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
    cv : CVResult or None
        The held-out blocks and every candidate's errors there (None if none could be held
        out).
    chosen : int
        Index of the chosen candidate in `cv` (−1 without CV).
    attitude_noise : SampleNoise or EnsembleNoise or None
        The error of the attitude ensemble means, fitted on the model residuals
        (:func:`~adcpkit.stages.heading.attitude_noise.attitude_noise_from_residuals`; None:
        too few samples and consecutive covered ensembles).
    """

    model: GyroErrorModel
    prediction: np.ndarray
    design: np.ndarray
    cov: np.ndarray
    cv: CVResult | None = None
    chosen: int = -1
    attitude_noise: SampleNoise | EnsembleNoise | None = None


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


def _set_predictor(Xc, y, w, cols):
    """``predict(train)`` of a regressor set: weighted LS on the training rows, at every row."""
    Xs = Xc[:, cols]
    Xw = Xs * w[:, None]
    A = Xw.T @ Xs
    b = Xw.T @ y
    p = len(cols)

    def predict(train):
        out = _held_rows(train)
        if train.size - out.size < p + 2:
            return None
        return Xs @ _solve(A - Xw[out].T @ Xs[out], b - Xw[out].T @ y[out])

    return predict


_HELD: list = [None, None]


def _held_rows(train):
    """Indices of the held-out rows (``~train``), remembered for the last mask (every candidate
    of a block asks)."""
    if _HELD[0] is not train:
        _HELD[0], _HELD[1] = train, np.flatnonzero(~train)
    return _HELD[1]


def _memo_last(predict):
    """`predict` remembering its last call (the "+periodic" candidates refit on their base's
    held-out prediction: one base fit per block, not two)."""
    last: list = [None, None]

    def wrapped(train):
        if last[0] is not train:
            last[0], last[1] = train, predict(train)
        return last[1]

    return wrapped


def _physics_predictor(grid_fit, ok, y, w, t, max_step_s, dynamics):
    """``predict(train)`` of the physics (or dynamics) model, refitted without the held-out rows.

    [ASSUMPTION] The damping and heading lag, the row weights, the errors-in-variables
    correction and the evidence prior are those of the fit on every covered row (`grid_fit`,
    :func:`fit_physics_grid`); only the linear coefficients are refitted, by removing the
    held-out differenced rows from the normal equations (a held-out block is a small part of
    the rows that set the others, and refitting the grids per block cost 36 × 31 fits).
    """
    if grid_fit is None or grid_fit.coef is None:
        return lambda train: None
    idx = np.flatnonzero(ok)
    Xp = grid_fit.design[idx]
    system = differenced_system(Xp, y, t, max_step_s, prior_deg=prior_sd(dynamics))
    if system is None:
        return lambda train: None

    def predict(train):
        beta = system.coef_without(train)
        pred = system.Xd @ beta
        out = _held_rows(train)
        wr = w * (y - pred)
        c0 = float((np.sum(wr) - np.sum(wr[out])) / (np.sum(w) - np.sum(w[out])))
        return pred + c0

    return _memo_last(predict)


def _periodic_predictor(base, fits, name, t, w, y, groups):
    """``predict(train)`` of a base model plus sinusoids of its training residuals.

    The periods are searched once per group of held-out blocks (`groups`: two masks over the
    covered rows, the blocks alternating in time), with that group's rows left out, and used
    for the blocks of that group: no block's periods saw the block
    (:func:`~adcpkit.stages.heading.wander.fit_periodic` of the physics model's full-fit
    residual, on hourly means, shared by the bases). Only the amplitudes and phases are
    refitted for each block.
    """
    bases = {}

    def basis(g):
        if g not in bases:
            per = fits.wander(name, exclude=groups[g] if groups is not None else None)
            B = periodic_basis(t, per.periods_s)
            Bw = B * w[:, None]
            bases[g] = (B, Bw, Bw.T @ B)
        return bases[g]

    def predict(train):
        p = base(train)
        if p is None:
            return None
        out = _held_rows(train)
        g = 0 if groups is None or groups[0][out].any() else 1
        B, Bw, G = basis(g)
        r = y - p
        coef = _solve(G - Bw[out].T @ B[out], Bw.T @ r - Bw[out].T @ r[out])
        return p + B @ coef

    return predict


def _candidates(X, ok, y, w, t, cache, options, max_step_s, fits, groups=None) -> list[Candidate]:
    """The candidates the options allow, in order of complexity.

    ``model="auto"``: :data:`AUTO_MODELS` (anchored), or with ``anchor=False`` the plain
    :data:`MODEL_SETS`; a forced name: that model (a regressor set anchored and plain with
    ``anchor="auto"``; the others are always anchored). `fits` (:class:`_FullFits`) holds the
    fits on every covered row that the held-out refits start from; `groups` the two groups of
    held-out rows whose "+periodic" periods are searched apart (:func:`_periodic_predictor`).
    """
    idx = {r: i for i, r in enumerate(_ALL_REGRESSORS)}
    Xc = X[ok]

    def base(name):
        if name in MODEL_SETS:
            return _memo_last(_set_predictor(Xc, y, w, [idx[r] for r in MODEL_SETS[name]]))
        return _physics_predictor(fits.grid(name == "dynamics"), ok, y, w, t, max_step_s, name == "dynamics")

    bases: dict = {}

    def predictor(name):
        b = name[: -len("+periodic")] if name.endswith("+periodic") else name
        if b not in bases:
            bases[b] = base(b)
        if name.endswith("+periodic"):
            return _periodic_predictor(bases[b], fits, b, t, w, y, groups)
        return bases[b]

    model, anchor = options.model, options.anchor
    if model == "auto":
        if anchor is False:
            return [Candidate(n, False, predictor(n)) for n in MODEL_SETS]
        return [Candidate(n, True, predictor(n)) for n in AUTO_MODELS]
    if model in MODEL_SETS and anchor == "auto":
        pred = predictor(model)
        return [Candidate(model, True, pred), Candidate(model, False, pred)]
    return [Candidate(model, model not in MODEL_SETS or bool(anchor), predictor(model))]


class _FullFits:
    """The fits on every covered row, made once and shared by the held-out refits and the final fit."""

    def __init__(self, X, ok, y, w, t, cache, options, max_step_s):
        self.X, self.ok, self.y, self.w, self.t = X, ok, y, w, t
        self.cache, self.options, self.max_step_s = cache, options, max_step_s
        self._grid: dict = {}
        self._wander: dict = {}

    def grid(self, dynamics: bool):
        """:func:`fit_physics_grid` of the physics (False) or dynamics (True) model, no covariance."""
        if dynamics not in self._grid:
            self._grid[dynamics] = fit_physics_grid(
                self.cache, self.ok, self.y, self.w, self.t, None, self.max_step_s,
                damping_grid_hours=tuple(self.options.schuler_damping_grid_hours), dynamics=dynamics,
                lag_grid_minutes=HEADING_LAG_GRID_MINUTES, with_cov=False)
        return self._grid[dynamics]

    def base_prediction(self, name):
        """The base model `name` fitted on every covered row, at the covered rows (None: no fit)."""
        if name in MODEL_SETS:
            cols = [i for i, r in enumerate(_ALL_REGRESSORS) if r in MODEL_SETS[name]]
            Xs = self.X[self.ok][:, cols]
            Xw = Xs * self.w[:, None]
            return Xs @ _solve(Xw.T @ Xs, Xw.T @ self.y)
        fit = self.grid(name == "dynamics")
        if fit is None or fit.coef is None:
            return None
        return fit.design[self.ok] @ fit.coef

    def wander(self, name, exclude=None) -> PeriodicWander:
        """The periodic wander of the physics model's full-fit residual (periods searched on
        hourly means; `name`, the base asking, shares them), without the covered rows
        `exclude` marks (None: every row)."""
        # the periods of the slow wander are searched once, on the physics residual (the fast
        # terms the bases differ by are faster than the shortest period), and shared by every
        # base; each refits their amplitudes
        name = "physics" if self.base_prediction("physics") is not None else "constant"
        key = (name, None if exclude is None else exclude.tobytes())
        if key not in self._wander:
            p = self.base_prediction(name)
            r = self.y - (0.0 if p is None else p)
            keep = np.ones(self.y.size, bool) if exclude is None else ~exclude
            self._wander[key] = fit_periodic(self.t[keep], r[keep], self.w[keep],
                                             search_bin_s=PERIODIC_SEARCH_BIN_S)
        return self._wander[key]


def _windows(ens, ok, fill, heading, vn, cv_block_hours):
    """Held-out blocks shaped like the gaps `fill` marks: (windows, mean span h, gap-shaped).

    Plain two-sided blocks (not gap-shaped) if `fill` marks no gap or no gap's shape can be held
    out (a gap longer than the coverage leaves too few rows to refit on,
    :data:`~adcpkit.stages.heading.gap_cv.MIN_TRAIN_FRACTION`).
    """
    tmid = ens.mid_time_s
    step = float(np.median(ens.length_s[ok]))
    shapes = gap_shapes(tmid, ok, fill, heading, vn, step) if fill is not None else []
    windows = heldout_windows(tmid, ok, heading, vn, shapes, step) if shapes else []
    shaped = bool(windows)
    if not shaped:
        span_h = (tmid[ok][-1] - tmid[ok][0]) / 3600.0
        block = min(float(cv_block_hours), max(span_h / 5.0, 2 * step / 3600.0))
        shapes = [GapShape(span_s=block * 3600.0, n_fill=1, left=True, right=True, turn_deg=0.0, dvn=0.0)]
        windows = heldout_windows(tmid, ok, heading, vn, shapes, step)
    span_h = float(np.average([sh.span_s for sh in shapes], weights=[sh.n_fill for sh in shapes])) / 3600.0
    return windows, span_h, shaped


def _fit_set(X, y, w, cols):
    """Final weighted LS of a set: (coef, cov inflated for lag-1 autocorrelation, se, rms, ρ)."""
    Xs = X[:, cols]
    Ac = (Xs * w[:, None]).T @ Xs
    coef = _solve(Ac, (Xs * w[:, None]).T @ y)
    r = y - Xs @ coef
    wn = w / w.mean()
    sigma2 = float(np.sum(wn * r**2) / max(y.size - len(cols), 1))
    rho = _lag1_autocorrelation(r)
    rho_c = min(max(rho, 0.0), 0.999)
    cov = np.linalg.pinv(Ac / w.mean()) * sigma2 * (1 + rho_c) / (1 - rho_c)
    return coef, cov, np.sqrt(np.clip(np.diag(cov), 0, None)), _weighted_rms(r, w), rho


def fit_gyro_error_model(cruise: xr.Dataset, ens: EnsembleDh, options: GapModelOptions, *,
                         fill=None, noise_var=None) -> ModelFit:
    """Fit the gyro-error model on the accepted ensembles of `ens` (``options.model`` not "none").

    Regressors are averaged over the same accepted samples as each covered ensembles's dh (the
    ensemble interval elsewhere). Every candidate of :data:`MODEL_NAMES` is refitted without
    each held-out block shaped like the gaps that `fill` marks and fills it as a gap is
    (:mod:`~adcpkit.stages.heading.gap_cv`); with ``model="auto"`` the simplest candidate within
    one standard error of the best is chosen and, unless ``options.model_average`` is "none",
    the fill is the weighted mean of the candidates' fills (:func:`_mixture_fit`, weights from
    :func:`~adcpkit.stages.heading.gap_cv.average_weights`); a forced name is fitted as given (its anchoring
    still chosen so with ``anchor="auto"``). `noise_var` (degrees², per ensemble) is the
    attitude noise variance of each covered ensemble, subtracted from the held-out errors.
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
    w_all = np.maximum(ens.length_s, 1e-3)
    w = w_all[ok] / np.mean(w_all[ok])
    t = tmid[ok]
    max_step = max(900.0, 3.0 * float(np.median(ens.length_s[ok])))
    cache = DesignCache(X[:, :6], forcing, s_sch, heading_track(tmid, ens.heading, s_harm),
                        options.schuler_period_s)
    fits = _FullFits(X, ok, y, w, t, cache, options, max_step)
    _, vn = ship_velocity_from_positions(cruise)
    windows, span_h, shaped = _windows(ens, ok, fill, ens.heading, vn, options.cv_block_hours)
    cands = _candidates(X, ok, y, w, t, cache, options, max_step, fits, _window_groups(windows, y.size))
    noise = _attitude_noise(ens, y, fits, options, quiet_ensembles(ens.heading, vn))
    if noise_var is not None:
        nv = np.nan_to_num(np.asarray(noise_var)[ok])
    elif noise is not None:
        nv = np.nan_to_num(noise.ensemble_variance(_within(ens), ens.n_samples)[ok])
    else:
        nv = np.zeros(y.size)
    cv = gap_cv(cands, y, w, t, windows, nv, gap_shaped=shaped) if windows else None
    chosen = one_se_choice(cv) if cv is not None else -1
    if (options.model == "auto" and options.model_average != "none" and cv is not None
            and len({c.anchored for c in cands}) == 1):
        weights = average_weights(cv, w, options.model_average)
        weights = np.where(weights >= MIN_WEIGHT, weights, 0.0)
        if weights.sum() > 0:
            fit = _mixture_fit(ens, options, X, ok, y, w, t, cache, max_step, cands, cv, chosen, span_h, fits,
                               weights / weights.sum(), nv)
            return dataclasses.replace(fit, attitude_noise=noise)
    cand = cands[max(chosen, 0)]  # nothing could be held out: the simplest candidate
    fit = _final_fit(ens, options, X, ok, y, w, t, cache, max_step, cands, cand, cv, chosen, span_h, fits)
    return dataclasses.replace(fit, attitude_noise=noise)


#: Weights below this are set to 0 (and the rest renormalised) before the candidates are
#: fitted, dimensionless.
MIN_WEIGHT = 1e-3


def _mixture_fit(ens, options, X, ok, y, w, t, cache, max_step, cands, cv, chosen, span_h, fits, weights,
                 nv) -> ModelFit:
    """The weighted mean of the candidates' fits (`weights` summing to 1, one per candidate).

    Every candidate of positive weight is fitted on every covered row (:func:`_final_fit`);
    the prediction is ``p̄ = Σ w_m p_m``, and since every candidate is filled the same way
    (anchored or not) the fill is the weighted mean of the candidates' fills. [DERIVED] Its
    error variance is that of a mixture, ``Σ w_m σ_m² + Σ w_m (f_m − f̄)²``, taken as the
    kriging variance of the combined residual ``y − p̄`` plus the coefficient part of each
    σ_m² (design ``√w_m X_m``, covariance ``C_m``) plus the spread of the candidates about the
    mean (the between-model variance, design columns ``√w_m (p_m − p̄)`` with unit variance:
    anchored, the spread left after the edges are matched). The returned `cv` holds the
    mixture's held-out errors as its last candidate (`chosen`), which
    :func:`~adcpkit.stages.heading.uncertainty.heldout_scale` calibrates that variance on.
    """
    use = [int(c) for c in np.flatnonzero(weights > 0)]
    parts = [_final_fit(ens, options, X, ok, y, w, t, cache, max_step, cands, cands[c], cv, c, span_h, fits)
             for c in use]
    names = {cands[c].name: float(weights[c]) for c in use}
    top = parts[int(np.argmax([weights[c] for c in use]))]
    base = dict(weights=names, average=options.model_average, cv_choice=cands[chosen].name if chosen >= 0 else top.model.name)
    if len(parts) == 1:
        return dataclasses.replace(top, model=dataclasses.replace(top.model, **base))
    wu = np.array([weights[c] for c in use])
    pred = sum(wi * p.prediction for wi, p in zip(wu, parts))
    spread = np.column_stack([np.sqrt(wi) * (p.prediction - pred) for wi, p in zip(wu, parts)])
    design = np.hstack([np.sqrt(wi) * p.design for wi, p in zip(wu, parts)] + [spread])
    blocks = [p.cov for p in parts] + [np.eye(len(parts))]
    cov = np.zeros((design.shape[1], design.shape[1]))
    i = 0
    for b in blocks:
        k = b.shape[0]
        cov[i : i + k, i : i + k] = b
        i += k
    cv_mix = append_mixture(cv, weights, w, nv)
    r = y - pred[ok]
    model = dataclasses.replace(
        top.model, **base, fit_rms=float(_weighted_rms(r, w)), autocorrelation=float(_lag1_autocorrelation(r)),
        cv_rms_average=float(np.sqrt(max(float(cv_mix.mean_ms()[-1]), 0.0))))
    return ModelFit(model=model, prediction=pred, design=design, cov=cov, cv=cv_mix, chosen=len(cands))


def _window_groups(windows, m):
    """Two masks over the m covered rows: the held-out blocks alternating in time (None: fewer
    than two blocks)."""
    if len(windows) < 2:
        return None
    groups = (np.zeros(m, bool), np.zeros(m, bool))
    for j, win in enumerate(sorted(windows, key=lambda v: v.lo)):
        groups[j % 2][win.lo : win.hi] = True
    return groups


def _within(ens):
    """``std²/n`` of each ensemble (stream input), NaN for ensemble-level input, degrees²."""
    if ens.input != "stream":
        return np.full(ens.ok.size, np.nan)
    return within_variance(ens.std, ens.n_samples)


def _attitude_noise(ens, y, fits, options, quiet):
    """The attitude ensemble-mean error fitted on the residuals of the forced regressor set, else
    of the physics model (the constant where that cannot be fitted)."""
    base = options.model if options.model in MODEL_SETS else "physics"
    p = fits.base_prediction(base)
    return attitude_noise_from_residuals(ens, y - (np.mean(y) if p is None else p), quiet)


def _final_fit(ens, options, X, ok, y, w, t, cache, max_step, cands, cand, cv, chosen, span_h, fits) -> ModelFit:
    """Fit the chosen candidate on every covered row (with its covariance) and describe it."""
    name = cand.name
    base = name[: -len("+periodic")] if name.endswith("+periodic") else name
    damping = lag = float("nan")
    if base in MODEL_SETS:
        cols = [i for i, r in enumerate(_ALL_REGRESSORS) if r in MODEL_SETS[base]]
        coef, cov, se, fit_rms, rho = _fit_set(X[ok], y, w, cols)
        design = X[:, cols]
        names = MODEL_SETS[base]
        if "schuler" in names:
            damping = float(options.schuler_damping_hours)
    else:
        grid = fits.grid(base == "dynamics")
        fit = None
        if grid is not None and grid.coef is not None:  # the grid's choice, with its covariance
            fit = fit_physics(grid.design[ok], y, w, t, None, max_step, prior_deg=prior_sd(base == "dynamics"))
            fit = dataclasses.replace(fit, damping_hours=grid.damping_hours, lag_minutes=grid.lag_minutes,
                                      design=grid.design)
        if fit is None or fit.coef is None:  # too few rows for the physics model: the constant
            const = Candidate("constant", True, cands[0].predict)
            return _final_fit(ens, options, X, ok, y, w, t, cache, max_step, cands, const, cv, -1, span_h, fits)
        coef, cov, se, fit_rms, rho = fit.coef, fit.cov, fit.se, fit.fit_rms, fit.rho
        design = fit.design
        names = DYNAMICS_SET if base == "dynamics" else PHYSICS_SET
        damping, lag = fit.damping_hours, (fit.lag_minutes if base == "dynamics" else float("nan"))
    pred_rel = design @ coef
    periods = ()
    if name.endswith("+periodic"):
        per = fits.wander(base)
        per = PeriodicWander(periods_s=per.periods_s, coef=fit_periodic_coef(t, y - pred_rel[ok], w, per.periods_s))
        pred_rel = pred_rel + per(ens.mid_time_s)
        fit_rms = _weighted_rms(y - pred_rel[ok], w)
        periods = tuple(float(p) / 3600.0 for p in per.periods_s)
    coef_abs = np.asarray(coef, float).copy()
    coef_abs[0] = wrap_deg(coef_abs[0] + ens.ref)  # the constant is fitted relative to ref
    rms = cv.rms() if cv is not None else np.full(len(cands), np.nan)
    cv_plain = {c.name: float(r) for c, r in zip(cands, rms) if not c.anchored}
    cv_anch = {c.name: float(r) for c, r in zip(cands, rms) if c.anchored}
    model = GyroErrorModel(
        name=name, regressors=names, coef=coef_abs, coef_se=np.asarray(se, float), cv_rms=cv_plain,
        cv_rms_anchored=cv_anch, anchored=cand.anchored, fit_rms=float(fit_rms), n_fit=int(ok.sum()),
        cv_blocks=len(cv.windows) if cv is not None else 0, cv_block_hours=span_h,
        autocorrelation=float(rho), chosen_by="cross-validation" if options.model == "auto" else "user",
        schuler_damping_hours=damping, heading_lag_minutes=lag, wander_periods_hours=periods,
        weights={name: 1.0}, average="none", cv_choice=name)
    return ModelFit(model=model, prediction=pred_rel, design=design, cov=cov, cv=cv, chosen=chosen)
