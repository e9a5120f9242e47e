"""The noise of the attitude dh samples: white plus AR(1) (multipath), fitted within ensembles.

The accurate heading of a GPS attitude array errs by white noise and by multipath, which
changes with the satellite geometry and the ship's motion over minutes: samples of one ensemble
are then correlated and ``std/√n`` understates the error of their mean. The noise is modelled
as ``C(k) = σ_w²·[k = 0] + σ_c²·φ^|k|`` at lag k sample intervals and fitted to the pooled
autocovariance of windows of consecutive samples after removing each window's own cubic
(which holds the slow gyro signal): the expectation of that detrended autocovariance under the
model is computed exactly, ``mean_i (P C P)_{i,i+k}`` with P the projection off the cubic,
so the fit is not biased by the detrending (:func:`fit_attitude_noise`). The variance of an
ensemble mean of n samples follows (:meth:`AttitudeNoise.mean_variance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AttitudeNoise", "fit_attitude_noise", "RHO_GRID"]

#: Lag-1 correlations tried for the AR(1) part, per sample interval.
RHO_GRID = tuple(float(x) for x in 1.0 - np.geomspace(1e-3, 0.95, 40))


@dataclass(frozen=True)
class AttitudeNoise:
    """White plus AR(1) noise of the per-sample dh.

    Attributes
    ----------
    white_var : float
        σ_w², degrees².
    corr_var : float
        σ_c², degrees² (0: white noise only).
    rho : float
        Lag-1 correlation of the AR(1) part per sample interval, dimensionless.
    interval_s : float
        Sample interval, s.
    n_ensembles : int
        Windows the fit used (0: not fitted).
    """

    white_var: float
    corr_var: float
    rho: float
    interval_s: float
    n_ensembles: int

    def mean_variance(self, n) -> np.ndarray:
        """Variance of the mean of n consecutive samples, degrees² (array-like n ≥ 1)."""
        n = np.maximum(np.asarray(n, float), 1.0)
        r = self.rho
        if self.corr_var <= 0 or r <= 0:
            s = n
        else:
            # Σ_{i,j} r^|i−j| = n + 2 Σ_{k=1}^{n−1} (n − k) r^k = n(1+r)/(1−r) − 2r(1 − r^n)/(1−r)²
            s = n * (1 + r) / (1 - r) - 2 * r * (1 - r**n) / (1 - r) ** 2
        return (self.white_var * n + self.corr_var * s) / n**2


def _projection(n, degree=3):
    """I − H for the polynomial of `degree` in the sample index over n points."""
    i = (np.arange(n) - (n - 1) / 2.0) / max(n - 1, 1)
    X = np.column_stack([i**d for d in range(degree + 1)])
    return np.eye(n) - X @ np.linalg.solve(X.T @ X, X.T)


def _lag_means(M, K):
    """Mean of the k-th superdiagonal of M, k = 0..K."""
    return np.array([np.mean(np.diagonal(M, k)) for k in range(K + 1)])


def fit_attitude_noise(time_s, dh, *, window_s, max_window=64, trim=4.0,
                       min_windows=10) -> AttitudeNoise | None:
    """Fit white + AR(1) noise to the accepted attitude samples.

    Parameters
    ----------
    time_s, dh : numpy.ndarray
        Times (s) and dh (degrees) of the accepted samples, in time order.
    window_s : float, keyword-only
        Length of the windows the autocovariance is pooled over, s (the AR(1) is identifiable
        up to e-folding times of about half of it).
    max_window : int, keyword-only
        Most samples per window; denser streams are thinned by an integer stride (an AR(1)
        thinned is an AR(1), white noise stays white).
    trim : float, keyword-only
        Windows whose detrended variance exceeds this multiple of the median (a turn, a slew:
        the gyro signal is not a cubic there) are not used.
    min_windows : int, keyword-only
        Fewest usable windows for a fit.

    Returns
    -------
    AttitudeNoise or None
        None when fewer than `min_windows` windows of consecutive regular samples exist. Its
        `rho` and `interval_s` are for the stream's own sample interval.

    Notes
    -----
    The stream is cut into non-overlapping windows of W consecutive samples at the median
    interval (thinned), each detrended by its own cubic (the slow gyro signal). σ_w², σ_c² and
    the increment variance q of a random walk are non-negative least squares of the pooled
    detrended autocovariance at lags 0..W/2 against its exact expectation, for each ρ of
    :data:`RHO_GRID` whose e-folding time is at most W/2 samples; the ρ with the least squared
    misfit is kept. The random walk is the gyro's own error (an Ornstein-Uhlenbeck wander is
    one at short lags): it is in the samples and in the truth alike, so it is fitted to keep
    it out of σ_c² and then left out of the error. An AR(1) much slower
    than the window looks like part of the cubic (or of the random walk) and is not seen: its share of the
    ensemble-mean error is then missing.
    """
    if dh is None or dh.size < 4 * min_windows:
        return None
    dt = np.diff(time_s)
    interval = float(np.median(dt))
    if not np.isfinite(interval) or interval <= 0:
        return None
    per_window = max(int(round(window_s / interval)), 8)
    stride = max(1, int(np.ceil(per_window / max_window)))
    W = per_window // stride
    if W < 8:
        return None
    # runs of consecutive regular samples
    brk = np.flatnonzero(np.abs(dt - interval) > 0.5 * interval)
    starts = np.r_[0, brk + 1]
    ends = np.r_[brk + 1, dh.size]
    rows = []
    for a, b in zip(starts, ends):
        idx = np.arange(a, b, stride)
        for j in range(idx.size // W):
            rows.append(idx[j * W : (j + 1) * W])
    if len(rows) < min_windows:
        return None
    P = _projection(W)
    R = dh[np.array(rows)] @ P
    v = np.mean(R**2, axis=1)
    R = R[v <= trim * np.median(v)]
    if R.shape[0] < min_windows:
        return None
    K = W // 2
    emp = np.array([np.mean(R[:, : W - k] * R[:, k:]) for k in range(K + 1)])
    alpha = _lag_means(P, K)
    i = np.arange(W)
    lags = np.abs(np.subtract.outer(i, i))
    walk = _lag_means(P @ np.minimum.outer(i, i).astype(float) @ P, K)  # the gyro's own roughness
    best = None
    rho_max = np.exp(-1.0 / K)
    for rho in RHO_GRID:
        if rho > rho_max:
            continue
        beta = _lag_means(P @ (rho**lags) @ P, K)
        A = np.column_stack([alpha, beta, walk])
        from scipy.optimize import nnls  # here: scipy.optimize costs ~0.5 s of import

        coef, _ = nnls(A, emp)
        err = float(np.sum((A @ coef - emp) ** 2))
        if best is None or err < best[0]:
            best = (err, coef, rho)
    _, coef, rho = best
    a, b = coef[0], coef[1]
    return AttitudeNoise(white_var=float(a), corr_var=float(b), rho=float(rho ** (1.0 / stride)),
                         interval_s=interval, n_ensembles=int(R.shape[0]))
