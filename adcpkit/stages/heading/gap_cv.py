"""Model choice by held-out blocks shaped like the gaps being filled (issue 18 §2).

The gaps a model fills are described (:func:`gap_shapes`: length, which edges are covered, the
turning and the change of north speed inside); blocks of attitude-covered ensembles of the same
shape are held out (:func:`heldout_windows`: same length between their covered edges, the
most similar turn content first, disjoint); every candidate model is refitted without the
block and the block is filled exactly as a gap is — the model plus, for anchored candidates,
the training residuals at the block's covered edges interpolated linearly in time
(:func:`gap_cv`). The mean square error over the blocks, weighted by the share of the filled
ensembles each gap holds, predicts the fill error; the simplest candidate whose held-out mean
square is within one standard error (of the paired difference over the blocks) of the best is
kept (:func:`one_se_choice`). The candidates' fills can instead be combined with weights from
the same blocks (:func:`average_weights`, :data:`AVERAGE_RULES`; "hedge" keeps half the weight
on the one-SE choice), the combination's held-out errors added as one more
candidate (:func:`append_mixture`) for the calibration of its dh_se.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from adcpkit.stages.heading._fitting import _anchored
from adcpkit.stages.heading.angles import wrap_deg

__all__ = ["GapShape", "Window", "Candidate", "CVResult", "gap_shapes", "heldout_windows", "gap_cv",
           "one_se_choice", "average_weights", "append_mixture", "AVERAGE_RULES", "MAX_WINDOWS",
           "MIN_TRAIN_FRACTION", "MIN_MS_DEG2", "HEDGE_FRACTION", "BOOTSTRAP_DRAWS"]

#: Most held-out blocks per cruise (the most similar to the gaps first), to bound the cost.
MAX_WINDOWS = 24

#: [ASSUMPTION] Least fraction of the covered rows a held-out block leaves to its refit. The
#: real fill's model sees every covered row; a block that holds out most of them (a gap longer
#: than the coverage, as an attitude that comes online late) measures a fit on a few rows
#: extrapolated much farther, not the real fill (on the mc_se_honesty "model" cruises the one
#: block left a single row and its error set the model choice and inflated dh_se 1.1-4.4 times
#: in variance).
MIN_TRAIN_FRACTION = 0.5


@dataclass(frozen=True)
class GapShape:
    """What a gap looks like to a model that fills it.

    Attributes
    ----------
    span_s : float
        Time between the covered ensembles on either side (one side: from the covered edge to
        one ensemble beyond the farthest filled one), s.
    n_fill : int
        Ensembles filled.
    left, right : bool
        Whether a covered ensemble precedes / follows the gap (the fill is anchored there).
    turn_deg : float
        Total change of gyro heading across the gap, degrees (turns and slews).
    dvn : float
        Total change of north ship speed across the gap, m/s.
    """

    span_s: float
    n_fill: int
    left: bool
    right: bool
    turn_deg: float
    dvn: float


@dataclass(frozen=True)
class Window:
    """A held-out block of covered rows ``lo:hi`` (row order = time order), its anchors
    ``lo − 1`` (if `left`) and ``hi`` (if `right`), and its weight in the CV mean."""

    lo: int
    hi: int
    left: bool
    right: bool
    weight: float


@dataclass(frozen=True)
class Candidate:
    """A gap model offered to the choice.

    Attributes
    ----------
    name : str
        Model name (a key of ``MODEL_SETS``, "physics", "dynamics").
    anchored : bool
        Filled with the edge residuals added (True) or the model alone.
    predict : callable
        ``predict(train)`` with `train` a boolean mask over the covered rows: the model fitted
        on those rows, its prediction at every covered row (degrees, relative to the cruise
        mean dh), or None if it cannot be fitted.
    """

    name: str
    anchored: bool
    predict: Callable[[np.ndarray], np.ndarray | None]


@dataclass(frozen=True)
class CVResult:
    """Held-out mean squares of the candidates over the blocks.

    Attributes
    ----------
    ms : numpy.ndarray (n_candidates, n_windows)
        Weighted mean square fill error of each candidate in each block, less the attitude
        noise variance of the held-out rows, degrees².
    windows : list of Window
        The blocks.
    errors : list of list of numpy.ndarray
        ``errors[c][j]``: the fill errors of candidate c at the rows of block j, degrees.
    gap_shaped : bool
        Whether the blocks are shaped like the gaps being filled (False: plain two-sided
        blocks, used when no gap's shape could be held out; their errors then choose the model
        but do not calibrate the fill variance of the gaps).
    """

    ms: np.ndarray
    windows: list
    errors: list
    gap_shaped: bool = True

    def mean_ms(self) -> np.ndarray:
        """CV mean square of each candidate (window-weighted), degrees²."""
        v = np.array([w.weight for w in self.windows])
        with np.errstate(invalid="ignore"):
            return self.ms @ v if v.size else np.full(self.ms.shape[0], np.nan)

    def rms(self) -> np.ndarray:
        """CV-predicted fill rms of each candidate, degrees."""
        return np.sqrt(np.clip(self.mean_ms(), 0.0, None))


def _turn_and_dvn(heading, vn):
    """Per-ensemble |heading change| (degrees) and |north speed change| (m/s) from the previous."""
    dh = np.abs(wrap_deg(np.diff(np.nan_to_num(heading, nan=0.0))))
    dv = np.abs(np.diff(np.nan_to_num(vn, nan=0.0)))
    return np.r_[0.0, dh], np.r_[0.0, dv]


def gap_shapes(tmid_s, ok, fill, heading_deg, v_north, step_s) -> list[GapShape]:
    """Shapes of the gaps in which `fill` ensembles are filled by the model.

    Parameters
    ----------
    tmid_s : numpy.ndarray
        Ensemble mid times, s.
    ok : numpy.ndarray of bool
        Covered ensembles.
    fill : numpy.ndarray of bool
        Ensembles that the model fills (a gap is a run of uncovered ensembles holding any).
    heading_deg : numpy.ndarray
        Ensemble gyro heading, degrees clockwise from north.
    v_north : numpy.ndarray
        North ship speed, m/s.
    step_s : float
        Typical ensemble length, s.
    """
    n = ok.size
    turn, dvn = _turn_and_dvn(heading_deg, v_north)
    out = []
    k = 0
    while k < n:
        if ok[k]:
            k += 1
            continue
        a = k
        while k < n and not ok[k]:
            k += 1
        b = k - 1  # uncovered run a..b
        if not fill[a : b + 1].any():
            continue
        left, right = a > 0, b < n - 1
        if left and right:
            span = tmid_s[b + 1] - tmid_s[a - 1]
        elif right:
            span = tmid_s[b + 1] - tmid_s[a] + step_s
        elif left:
            span = tmid_s[b] - tmid_s[a - 1] + step_s
        else:
            continue
        lo, hi = max(a, 1), min(b + 2, n)
        out.append(GapShape(span_s=float(span), n_fill=int(fill[a : b + 1].sum()), left=left, right=right,
                            turn_deg=float(turn[lo:hi].sum()), dvn=float(dvn[lo:hi].sum())))
    return out


def heldout_windows(tmid_s, ok, heading_deg, v_north, shapes, step_s, *, max_windows=MAX_WINDOWS,
                    min_train_fraction=MIN_TRAIN_FRACTION) -> list[Window]:
    """Disjoint blocks of covered rows shaped like `shapes`, the most similar turn content first.

    For each gap shape, every covered row is tried as the block's first edge; the block ends
    at the first covered row at least `span_s` later (two-sided gaps: that row is the other
    edge; one-sided: the block is anchored on the gap's covered side only). Blocks whose edges
    are farther apart than the span by more than two ensembles or a tenth (a hole in the
    coverage), that hold fewer than 60 % of the rows a full block would, or that leave fewer
    than `min_train_fraction` of the covered rows to the refit (:data:`MIN_TRAIN_FRACTION`),
    are dropped. The
    rest are ranked by the distance of their turn content (total heading change, total change
    of north speed, compared on log scales) from the gap's, and taken greedily while disjoint.
    A shape gets at most its share of `max_windows` (by its filled ensembles, at least 3); each
    block's weight is that share divided by its number of blocks.

    Returns
    -------
    list of Window
        Rows are indices into the covered rows (``np.flatnonzero(ok)``), in time order.
    """
    idx = np.flatnonzero(ok)
    m = idx.size
    t = tmid_s[idx]
    turn, dvn = _turn_and_dvn(heading_deg, v_north)
    c_turn, c_dvn = np.cumsum(turn), np.cumsum(dvn)
    total = sum(s.n_fill for s in shapes)
    taken = np.zeros(m, bool)
    out: list[Window] = []
    for shape in sorted(shapes, key=lambda s: -s.n_fill):
        share = shape.n_fill / total
        cap = max(3, int(round(share * max_windows)))
        span = shape.span_s
        tol = max(2.0 * step_s, 0.1 * span)
        if shape.left and shape.right:  # edges i and j, rows i+1 .. j-1 held out
            i = np.arange(m)
            j = np.searchsorted(t, t + span - 1e-6)
            good = j < m
            i, j = i[good], j[good]
            good = t[j] - t[i] <= span + tol
            lo, hi = i[good] + 1, j[good]
        elif shape.right:  # filled backwards from the covered row hi: rows with t in [t_hi − span + step, t_hi)
            hi = np.arange(m)
            lo = np.searchsorted(t, t - span + step_s - 1e-6)
        else:  # filled forwards from the covered row lo − 1: rows with t in (t, t + span − step]
            i = np.arange(m)
            hi = np.searchsorted(t, t + span - step_s + 1e-6, side="right")
            lo = i + 1
            good = hi <= m
            lo, hi = lo[good], hi[good]
        full = max(span / step_s - 1.0, 1.0)
        keep = (hi - lo) >= max(0.6 * full, 1.0)
        if shape.right:
            keep &= hi < m
        if shape.left:
            keep &= lo >= 1
        keep &= (m - (hi - lo)) >= min_train_fraction * m
        lo, hi = lo[keep], hi[keep]
        if lo.size == 0:
            continue
        # the block's extent, edges included: the ensembles whose turn content it holds
        a0 = lo - 1 if shape.left else lo
        b0 = hi if shape.right else hi - 1
        e0, e1 = idx[a0], idx[b0]
        ft = c_turn[e1] - c_turn[e0]
        fv = c_dvn[e1] - c_dvn[e0]
        dist = (np.abs(np.log1p(ft / 90.0) - np.log1p(shape.turn_deg / 90.0))
                + np.abs(np.log1p(fv / 3.0) - np.log1p(shape.dvn / 3.0)))
        chosen = []
        order = np.argsort(dist, kind="stable")
        a0, b0, lo, hi = a0[order], b0[order], lo[order], hi[order]
        cs = np.r_[0, np.cumsum(taken)]
        free = cs[b0 + 1] - cs[a0] == 0  # disjoint from the blocks of the shapes before, edges included
        while len(chosen) < cap:
            left_ = np.flatnonzero(free)
            if left_.size == 0:
                break
            r = left_[0]
            taken[a0[r] : b0[r] + 1] = True
            chosen.append((int(lo[r]), int(hi[r])))
            free &= (b0 < a0[r]) | (a0 > b0[r])
        for a, b in sorted(chosen):
            out.append(Window(lo=a, hi=b, left=shape.left, right=shape.right, weight=share / len(chosen)))
    return out


def gap_cv(candidates, y, w, t, windows, noise_var, *, gap_shaped=True) -> CVResult:
    """Fill every held-out block with every candidate refitted without it.

    Parameters
    ----------
    candidates : list of Candidate
        The models.
    y, w, t : numpy.ndarray
        Covered rows: dh relative to the cruise mean (degrees), weights, mid times (s).
    windows : list of Window
        Held-out blocks (:func:`heldout_windows`).
    noise_var : numpy.ndarray
        Variance of each covered row's own attitude error, degrees² (subtracted: the held-out
        value is not the truth).
    gap_shaped : bool, keyword-only
        Whether `windows` are shaped like the gaps (:attr:`CVResult.gap_shaped`).

    Returns
    -------
    CVResult
    """
    m = y.size
    ms = np.full((len(candidates), len(windows)), np.nan)
    errors = [[np.zeros(0)] * len(windows) for _ in candidates]
    for j, win in enumerate(windows):
        train = np.ones(m, bool)
        train[win.lo : win.hi] = False
        rows = slice(win.lo, win.hi)
        for c, cand in enumerate(candidates):
            pred = cand.predict(train)
            if pred is None:
                continue
            r = y - pred
            fill = pred[rows]
            if cand.anchored:
                nan = np.nan
                tl, rl = (t[win.lo - 1], r[win.lo - 1]) if win.left and win.lo >= 1 else (nan, nan)
                tr, rr = (t[win.hi], r[win.hi]) if win.right and win.hi < m else (nan, nan)
                fill = fill + _anchored(t[rows], tl, rl, tr, rr)
            e = y[rows] - fill
            errors[c][j] = e
            ww = w[rows]
            ms[c, j] = float(np.sum(ww * e**2) / np.sum(ww)) - float(np.mean(noise_var[rows]))
    return CVResult(ms=ms, windows=windows, errors=errors, gap_shaped=bool(gap_shaped))


def _within_one_se(cv: CVResult, use) -> np.ndarray:
    """Whether each candidate of `use` is within one SE of the paired difference of the best
    (as :func:`one_se_choice` tests them; the best is)."""
    mean = cv.mean_ms()[use]
    best = use[int(np.argmin(mean))]
    v = np.array([w.weight for w in cv.windows])
    v = v / v.sum()
    J = v.size
    out = np.zeros(len(use), bool)
    for i, c in enumerate(use):
        d = cv.ms[c] - cv.ms[best]
        dbar = float(v @ d)
        se = float(np.sqrt(J / (J - 1) * np.sum(v**2 * (d - dbar) ** 2))) if J > 1 else np.inf
        out[i] = dbar <= se
    return out


def one_se_choice(cv: CVResult, allowed=None) -> int:
    """Index of the simplest candidate within one standard error of the best.

    Candidates are in order of complexity. The best is the lowest window-weighted mean square;
    a simpler candidate is kept unless the best beats it by more than the standard error of
    their paired difference over the blocks, ``SE² = J/(J−1)·Σ v_j²(d_j − d̄)²`` (v the block
    weights, J blocks); with one block every difference counts as noise. `allowed` (boolean
    per candidate, None: all) restricts the choice.
    """
    mean = cv.mean_ms()
    ok = np.isfinite(mean) & np.all(np.isfinite(cv.ms), axis=1)
    if allowed is not None:
        ok &= np.asarray(allowed, bool)
    if not ok.any():
        return -1
    best = int(np.flatnonzero(ok)[np.argmin(mean[ok])])
    v = np.array([w.weight for w in cv.windows])
    v = v / v.sum()
    J = v.size
    for c in np.flatnonzero(ok):
        d = cv.ms[c] - cv.ms[best]
        dbar = float(v @ d)
        se = float(np.sqrt(J / (J - 1) * np.sum(v**2 * (d - dbar) ** 2))) if J > 1 else np.inf
        if dbar <= se:
            return int(c)
    return best


#: Ways of combining the candidates' fills (``GapModelOptions.average``): "stack" (weights on the
#: simplex minimising the held-out mean square of the combined fill), "inverse_ms" (weights
#: ∝ 1/held-out mean square), "one_se_set" (the same over the candidates within one standard
#: error of the best), "bootstrap" (how often each candidate is the best over a Bayesian
#: bootstrap of the blocks), "hedge" (the one-SE choice with weight 1 − :data:`HEDGE_FRACTION`
#: plus :data:`HEDGE_FRACTION` of the "inverse_ms" weights) and "none" (the one-SE choice alone).
AVERAGE_RULES: tuple[str, ...] = ("stack", "inverse_ms", "one_se_set", "bootstrap", "hedge", "none")

#: [ASSUMPTION] λ of the "hedge" weights: the share of the gap left to the inverse-MS
#: combination of all candidates (the rest is the one-SE choice's).
HEDGE_FRACTION = 0.5

#: Bayesian-bootstrap draws of the blocks for ``"bootstrap"`` weights (fixed seed: the weights
#: are a deterministic function of the held-out errors).
BOOTSTRAP_DRAWS = 2000

#: Least held-out mean square :func:`average_weights` divides by ("inverse_ms"), degrees².
MIN_MS_DEG2 = 1e-6


def _usable(cv: CVResult) -> np.ndarray:
    """Candidates with a finite held-out error in every block."""
    return np.all(np.isfinite(cv.ms), axis=1) if cv.ms.size else np.zeros(cv.ms.shape[0], bool)


def _stacking_system(cv: CVResult, use, row_w):
    """A (n_rows, n_use) with ``‖A·w‖²`` the block-weighted held-out mean square of the fill
    ``Σ w_c fill_c`` (attitude noise included, a constant on the simplex), degrees²."""
    v = np.array([win.weight for win in cv.windows], float)
    v = v / v.sum()
    blocks = []
    for j, win in enumerate(cv.windows):
        ww = row_w[win.lo : win.hi]
        E = np.column_stack([cv.errors[c][j] for c in use])
        blocks.append(E * np.sqrt(v[j] * ww / ww.sum())[:, None])
    return np.vstack(blocks)


def _simplex_least_squares(A) -> np.ndarray:
    """w ≥ 0, Σ w = 1 minimising ‖A w‖² (non-negative least squares with the sum as a heavily
    weighted extra row)."""
    from scipy.optimize import nnls

    Q = A.T @ A
    lam, V = np.linalg.eigh(0.5 * (Q + Q.T))
    R = (V * np.sqrt(np.clip(lam, 0.0, None))).T  # RᵀR = Q, square
    big = 1e3 * float(np.sqrt(max(np.trace(Q), 1e-300)))
    k = Q.shape[0]
    w, _ = nnls(np.vstack([R, np.full((1, k), big)]), np.r_[np.zeros(k), big], maxiter=50 * k)
    s = w.sum()
    return w / s if s > 0 else np.full(k, 1.0 / k)


def average_weights(cv: CVResult, row_w, rule: str = "stack") -> np.ndarray:
    """Weights of the candidates' fills, from the held-out blocks only (no truth).

    Parameters
    ----------
    cv : CVResult
        The held-out errors of every candidate (all filled the same way, anchored or not).
    row_w : numpy.ndarray
        Weights of the covered rows (as in :func:`gap_cv`), dimensionless.
    rule : {"stack", "inverse_ms", "one_se_set", "bootstrap", "hedge"}
        "stack": the weights on the simplex that minimise the block-weighted held-out mean
        square of the combined fill ``Σ w_c fill_c`` (stacked generalisation, Breiman 1996; a
        quadratic programme over the candidates); "inverse_ms": ``w_c ∝ 1/max(MS_c,``
        :data:`MIN_MS_DEG2` ``)`` with MS_c the candidate's held-out mean square;
        "one_se_set": the same over the candidates whose paired held-out difference from the
        best is within its standard error (the set :func:`one_se_choice` takes the simplest of);
        "bootstrap": the fraction of :data:`BOOTSTRAP_DRAWS` Bayesian-bootstrap reweightings of
        the blocks (Dirichlet(1) times the block weights) in which the candidate has the least
        mean square (bagged model choice; candidates tied on every draw share by order);
        "hedge": ``(1 − λ)·[c = one-SE choice] + λ·w_inverse_ms``, λ = :data:`HEDGE_FRACTION`
        (the one-SE choice depends on the order of the candidates, simplest first).

    Returns
    -------
    numpy.ndarray (n_candidates,)
        Non-negative, summing to 1, zero for a candidate without a held-out error in every
        block; all zero if no candidate has one.
    """
    use = np.flatnonzero(_usable(cv))
    out = np.zeros(cv.ms.shape[0])
    if use.size == 0:
        return out
    if use.size == 1:
        out[use] = 1.0
        return out
    if rule in ("inverse_ms", "one_se_set", "hedge"):
        ms = cv.mean_ms()[use]
        w = 1.0 / np.maximum(ms, MIN_MS_DEG2)
        if rule == "one_se_set":
            w = np.where(_within_one_se(cv, use), w, 0.0)
        out[use] = w / w.sum()
        if rule == "hedge":
            out *= HEDGE_FRACTION
            out[one_se_choice(cv)] += 1.0 - HEDGE_FRACTION
    elif rule == "stack":
        out[use] = _simplex_least_squares(_stacking_system(cv, use, np.asarray(row_w, float)))
    elif rule == "bootstrap":
        v = np.array([win.weight for win in cv.windows], float)
        g = np.random.default_rng(20250).dirichlet(np.ones(v.size), BOOTSTRAP_DRAWS) * v
        best = np.argmin(g @ cv.ms[use].T, axis=1)
        out[use] = np.bincount(best, minlength=use.size) / BOOTSTRAP_DRAWS
    else:
        raise ValueError(f"rule must be one of {AVERAGE_RULES[:5]}; found {rule!r}")
    return out


def append_mixture(cv: CVResult, weights, row_w, noise_var) -> CVResult:
    """`cv` with one more candidate row: the fill ``Σ w_c fill_c`` of the weighted candidates.

    Its errors are ``Σ w_c errors[c][j]`` (the fills are linear in the candidates' fills: every
    candidate is anchored, or none is) and its mean squares are weighted by `row_w` less the
    mean `noise_var` of the block's rows (degrees²), as :func:`gap_cv` does. The weights were
    chosen on these same blocks, so its mean square is an in-sample (optimistic) figure.
    """
    weights = np.asarray(weights, float)
    use = np.flatnonzero(weights > 0)
    errs, ms = [], np.full(len(cv.windows), np.nan)
    for j, win in enumerate(cv.windows):
        e = sum(weights[c] * cv.errors[c][j] for c in use)
        errs.append(e)
        ww = row_w[win.lo : win.hi]
        ms[j] = float(np.sum(ww * e**2) / np.sum(ww)) - float(np.mean(noise_var[win.lo : win.hi]))
    return CVResult(ms=np.vstack([cv.ms, ms[None, :]]), windows=cv.windows, errors=[*cv.errors, errs],
                    gap_shaped=cv.gap_shaped)
