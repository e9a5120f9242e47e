"""A periodic model of the slow gyro wander: a few sinusoids fitted to the model residual.

What the gap models leave is mostly the slow wander, which the fill bridges linearly between
the gap edges. A wander made of a few slow oscillations (a gyro's temperature cycle, a slowly
beating error) is not bridged well by a straight line across a gap as long as a fraction of
its period. The "+periodic" candidates fit :data:`PERIODIC_COMPONENTS` sinusoids to the
residual of the covered ensembles, their periods chosen greedily from a log-spaced grid by
least squares (:func:`fit_periodic`), and add them to the model before anchoring; the gap-
shaped CV decides whether that beats the straight line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adcpkit.stages.heading._fitting import _solve

__all__ = ["PERIODIC_COMPONENTS", "PERIODIC_MIN_PERIOD_HOURS", "PERIODIC_SEARCH_BIN_S", "PeriodicWander",
           "fit_periodic", "fit_periodic_coef", "periodic_basis"]

#: Sinusoids of the periodic wander model.
PERIODIC_COMPONENTS = 3

#: Starting periods of the greedy search of :func:`fit_periodic` (the strongest peaks).
N_STARTS = 2

#: Shortest period of the periodic wander model, hours (the Schuler and heading terms are
#: faster; a wander is slow).
PERIODIC_MIN_PERIOD_HOURS = 4.0

#: Bin length of the means the period search of the gap models runs on, s (a tenth of the
#: shortest period keeps 90 % of its amplitude in hourly means; the periods are then refined
#: and the coefficients fitted on every value).
PERIODIC_SEARCH_BIN_S = 3600.0


@dataclass(frozen=True)
class PeriodicWander:
    """Sinusoids ``Σ a_k sin(2πt/T_k) + b_k cos(2πt/T_k)`` plus a constant (t in s).

    Attributes
    ----------
    periods_s : numpy.ndarray
        Periods T_k, s.
    coef : numpy.ndarray
        Constant, then (a_k, b_k) for each period, degrees.
    """

    periods_s: np.ndarray
    coef: np.ndarray

    def __call__(self, t_s) -> np.ndarray:
        """The wander at times `t_s` (s), degrees."""
        return periodic_basis(np.asarray(t_s, float), self.periods_s) @ self.coef


def periodic_basis(t, periods) -> np.ndarray:
    """The columns of :class:`PeriodicWander`: 1, then sin and cos of each period (t and periods in s)."""
    cols = [np.ones(t.size)]
    for p in periods:
        cols += [np.sin(2 * np.pi * t / p), np.cos(2 * np.pi * t / p)]
    return np.column_stack(cols)


def fit_periodic_coef(t_s, r, w, periods_s) -> np.ndarray:
    """Weighted least-squares coefficients of :func:`periodic_basis` at fixed periods, degrees."""
    X = periodic_basis(np.asarray(t_s, float), np.asarray(periods_s, float))
    Xw = X * np.asarray(w, float)[:, None]
    return _solve(Xw.T @ X, Xw.T @ r)


def _bin_means(t, r, w, bin_s):
    """Weighted means of (t, r) in bins of `bin_s` seconds, and the bins' summed weights."""
    k = np.floor((t - t.min()) / bin_s).astype(int)
    wt = np.bincount(k, weights=w)
    has = wt > 0
    tb = np.bincount(k, weights=w * t)[has] / wt[has]
    rb = np.bincount(k, weights=w * r)[has] / wt[has]
    return tb, rb, wt[has]


def fit_periodic(t_s, r, w, *, n_components=PERIODIC_COMPONENTS,
                 min_period_s=PERIODIC_MIN_PERIOD_HOURS * 3600.0, n_grid=48,
                 search_bin_s=None) -> PeriodicWander:
    """Greedy weighted least-squares sinusoids of a residual series.

    Periods are tried on a log-spaced grid from `min_period_s` to 1.5 × the span of `t_s`;
    each step adds the period whose pair (sin, cos), fitted with the constant and the pairs
    already chosen, leaves the least weighted residual sum of squares.

    Parameters
    ----------
    t_s : numpy.ndarray
        Times, s.
    r : numpy.ndarray
        Residuals, degrees.
    w : numpy.ndarray
        Weights, dimensionless.
    n_components : int, keyword-only
        Number of sinusoids.
    min_period_s : float, keyword-only
        Shortest period tried, s.
    n_grid : int, keyword-only
        Periods in the grid.
    search_bin_s : float or None, keyword-only
        Search the periods on weighted means of bins this long, s (None: on every value); the
        coefficients are then fitted on every value at those periods.

    Returns
    -------
    PeriodicWander
    """
    t = np.asarray(t_s, float)
    span = float(t.max() - t.min()) if t.size else 0.0
    if t.size < 4 * n_components + 4 or span <= min_period_s:
        return PeriodicWander(periods_s=np.zeros(0), coef=np.array([float(np.average(r, weights=w))
                                                                    if r.size else 0.0]))
    if search_bin_s is not None:
        tb, rb, wb = _bin_means(t, np.asarray(r, float), np.asarray(w, float), float(search_bin_s))
        if tb.size >= 4 * n_components + 4:
            found = fit_periodic(tb, rb, wb, n_components=n_components, min_period_s=min_period_s,
                                 n_grid=n_grid)
            return PeriodicWander(periods_s=found.periods_s,
                                  coef=fit_periodic_coef(t, r, w, found.periods_s))
    grid = np.geomspace(min_period_s, 1.5 * span, n_grid)
    arg = 2 * np.pi * t[:, None] / grid[None, :]
    S, C = np.sin(arg), np.cos(arg)  # (m, P)
    step = float(grid[1] / grid[0])
    # greedy from each of the strongest first periods (local peaks of the first gain); the least
    # residual wins (a greedy start can lock two sinusoids onto one beat) and is refined
    first = _gains(t, r, w, S, C, np.ones((t.size, 1)), [])
    peaks = [k for k in range(first.size) if np.isfinite(first[k])
             and (k == 0 or first[k] >= first[k - 1]) and (k == first.size - 1 or first[k] >= first[k + 1])]
    starts = sorted(peaks, key=lambda k: -first[k])[:N_STARTS] or [int(np.argmax(first))]
    best, best_rss = None, np.inf
    for k0 in starts:
        chosen = [k0]
        B = np.column_stack([np.ones(t.size), S[:, k0], C[:, k0]])
        for _ in range(n_components - 1):
            gain = _gains(t, r, w, S, C, B, chosen)
            k = int(np.argmax(gain))
            if not np.isfinite(gain[k]):
                break
            chosen.append(k)
            B = np.column_stack([B, S[:, k], C[:, k]])
        v = _rss(t, r, w, grid[chosen])
        if v < best_rss:
            best, best_rss = grid[chosen], v
    best = _refine(t, r, w, best, step=step)  # the best greedy start only
    X = periodic_basis(t, best)
    Xw = X * w[:, None]
    coef = _solve(Xw.T @ X, Xw.T @ r)
    return PeriodicWander(periods_s=best, coef=coef)


def _gains(t, r, w, S, C, B, chosen):
    """Weighted RSS reduction of adding each period's (sin, cos) pair to the columns `B`."""
    Bw = B * w[:, None]
    Gi = np.linalg.pinv(Bw.T @ B)
    bB = Bw.T @ r
    Sw, Cw = S * w[:, None], C * w[:, None]
    BS, BC = Bw.T @ S, Bw.T @ C  # (q, P)
    ss = np.sum(Sw * S, 0) - np.einsum("ip,ij,jp->p", BS, Gi, BS)
    cc = np.sum(Cw * C, 0) - np.einsum("ip,ij,jp->p", BC, Gi, BC)
    sc = np.sum(Sw * C, 0) - np.einsum("ip,ij,jp->p", BS, Gi, BC)
    sr = Sw.T @ r - BS.T @ (Gi @ bB)
    cr = Cw.T @ r - BC.T @ (Gi @ bB)
    det = ss * cc - sc**2
    with np.errstate(invalid="ignore", divide="ignore"):
        gain = (cc * sr**2 - 2 * sc * sr * cr + ss * cr**2) / det
    gain = np.where(np.isfinite(gain) & (det > 1e-12 * np.maximum(ss * cc, 1e-300)), gain, -np.inf)
    gain[chosen] = -np.inf
    return gain


def _rss(t, r, w, periods):
    X = periodic_basis(t, periods)
    Xw = X * w[:, None]
    coef = _solve(Xw.T @ X, Xw.T @ r)
    e = r - X @ coef
    return float(np.sum(w * e**2))


def _refine(t, r, w, periods, *, step, rounds=1, n_try=9):
    """Each period refined in turn on a fine grid within one step of the coarse grid (ratio
    `step`), the others held, for `rounds` rounds: a period wrong by a few per cent drifts by
    a tenth of a cycle over a few periods."""
    periods = np.array(periods, float)
    for _ in range(rounds):
        for k in range(periods.size):
            trial = periods[k] * step ** np.linspace(-1.0, 1.0, n_try)
            best, best_rss = periods[k], _rss(t, r, w, periods)
            for p in trial:
                pk = periods.copy()
                pk[k] = p
                v = _rss(t, r, w, pk)
                if v < best_rss:
                    best, best_rss = p, v
            periods[k] = best
    return periods
