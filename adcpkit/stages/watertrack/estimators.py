"""Estimators over a set of water-track points: median/mean/std, the linear trend, the effective
number of points, the pooled least-squares ratio and the heading part of the SE (method notes
§5.8, §5.9).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.stages.heading import wrap_deg

__all__ = ["describe", "trend", "n_eff", "pooled_ls", "heading_se_of_mean", "huber_location", "EVENT_CLUSTER_GAP_S",
           "event_clusters", "clustered_se"]


def describe(x: np.ndarray) -> tuple[float, float, float]:
    """(median, mean, std (N − 1)) of `x`; NaN for what is not defined (std of one value)."""
    n = x.size
    if n == 0:
        return np.nan, np.nan, np.nan
    return float(np.median(x)), float(np.mean(x)), float(np.std(x, ddof=1)) if n > 1 else np.nan


def trend(t: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    """(intercept at t̄, slope per day, SE of the slope per day, t̄) as Wtplot ``get_stats``.

    `t` in decimal days; the slope is in units of `y` per day, its SE residual-based (NaN with
    fewer than 3 points).
    """
    n = t.size
    if n == 0:
        return np.nan, np.nan, np.nan, np.nan
    tm = float(np.mean(t))
    if n == 1:
        return float(y[0]), 0.0, np.nan, tm
    x = t - tm
    a1, a0 = np.polyfit(x, y, 1)
    sxx = float(np.sum(x * x))
    if n < 3 or sxx == 0:
        return float(a0), float(a1), np.nan, tm
    res = y - (a0 + a1 * x)
    s = np.sqrt(np.sum(res ** 2) / (n - 2))
    return float(a0), float(a1), float(s / np.sqrt(sxx)), tm


def n_eff(t: np.ndarray, y: np.ndarray) -> float:
    """N(1−ρ)/(1+ρ) with ρ the lag-1 autocorrelation of the time-ordered deviations (ρ ≤ 0 → N)."""
    n = y.size
    if n < 3:
        return float(n)
    r = y[np.argsort(t)] - np.mean(y)
    den = np.sum(r * r)
    rho = float(np.sum(r[1:] * r[:-1]) / den) if den > 0 else 0.0
    return float(n * (1 - rho) / (1 + rho)) if rho > 0 else float(n)


def pooled_ls(ev: xr.Dataset, prior: float, rot_deg=None) -> tuple[float, float, float, float]:
    """Pooled least squares ``ẑ = Σ conj(ΔU_R)·ΔU_GPS / Σ|ΔU_R|²`` over the points of `ev`.

    Parameters
    ----------
    ev : xarray.Dataset
        Points with ``du``, ``dv``, ``du_gps``, ``dv_gps`` (m/s); all NaN without the GPS jumps.
    prior : float
        Prior phase, degrees counter-clockwise: the phase is kept within ±180° of it.
    rot_deg : array-like, optional
        Per point, degrees counter-clockwise, removed from the GPS jumps first (the Schuler
        correction).

    Returns
    -------
    (amplitude, amplitude SE, phase (degrees counter-clockwise), phase SE (degrees))
        SE ``σ_v/√Σ|ΔU_R|²`` with σ_v the per-component residual rms (2N − 2 degrees of freedom).
    """
    n = ev.sizes["event"]
    if n == 0 or "du_gps" not in ev:
        return (np.nan,) * 4
    dR = ev["du"].values + 1j * ev["dv"].values
    dG = ev["du_gps"].values + 1j * ev["dv_gps"].values
    if rot_deg is not None:
        dG = dG * np.exp(-1j * np.deg2rad(rot_deg))
    sxx = np.sum(np.abs(dR) ** 2)
    z = np.sum(np.conj(dR) * dG) / sxx
    ph = prior + float(wrap_deg(np.rad2deg(np.angle(z)) - prior))
    if n < 2:
        return float(abs(z)), np.nan, ph, np.nan
    sv = np.sqrt(np.sum(np.abs(dG - z * dR) ** 2) / (2 * n - 2))
    se = float(sv / np.sqrt(sxx))
    return float(abs(z)), se, ph, float(np.rad2deg(se / abs(z)))


def heading_se_of_mean(kept: xr.Dataset) -> float:
    """Heading-correction part of the SE of the mean phase, degrees.

    [DERIVED] Events whose windows touch the same filled run of the heading correction share
    its error (fully correlated); other events' heading errors are independent:
    ``var = (Σ_gaps (Σ_{i∈gap} h_i)² + Σ_{i∉gap} h_i²)/N²`` with ``h_i`` = ``ph_hdg_se``. The
    scatter term ``s/√N`` already holds the independent part once; adding it again is
    conservative by at most the attitude sampling error (≈ 0.01°). NaN when a point has no
    heading uncertainty (``ph_hdg_se`` NaN: too few ensembles of its window carry one).
    """
    if "ph_hdg_se" not in kept or kept.sizes["event"] == 0:
        return 0.0
    h = kept["ph_hdg_se"].values.astype(float)
    if not np.all(np.isfinite(h)):
        return float("nan")
    g = kept["hdg_gap"].values if "hdg_gap" in kept else np.full(h.size, -1)
    var = float(np.sum(h[g < 0] ** 2))
    for gid in np.unique(g[g >= 0]):
        var += float(np.sum(h[g == gid])) ** 2
    return float(np.sqrt(var) / h.size)


def huber_location(x: np.ndarray, k: float = 1.5, *, max_iter: int = 50) -> tuple[float, float]:
    """Huber M-estimate of the location of `x` (MAD scale) and its sandwich standard error.

    ``SE² = s²·mean(ψ²)/mean(ψ')²/N`` with ``ψ`` the Huber function of the standardised
    residuals, s the MAD scale (1.4826·MAD). Events with a large error (for example a change of
    the ocean shear between the before and after sets) get a weight ``k·s/|r|`` instead of 1.

    Parameters
    ----------
    x : array
        Values (NaN ignored).
    k : float
        Huber threshold in units of the scale (default 1.5).
    """
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = x.size
    if n < 3:
        return float("nan"), float("nan")
    mu = float(np.median(x))
    s = 1.4826 * float(np.median(np.abs(x - mu)))
    if s <= 0:
        s = float(np.std(x, ddof=1)) or 1e-12
    for _ in range(max_iter):
        r = (x - mu) / s
        w = k / np.maximum(np.abs(r), k)
        mu_new = float(np.sum(w * x) / np.sum(w))
        if abs(mu_new - mu) < 1e-10 * (1 + abs(mu)):
            mu = mu_new
            break
        mu = mu_new
    r = (x - mu) / s
    psi = np.clip(r, -k, k)
    dpsi = (np.abs(r) <= k).astype(float)
    se = s * np.sqrt(np.mean(psi ** 2)) / max(np.mean(dpsi), 1.0 / n) / np.sqrt(n)
    return mu, float(se * np.sqrt(n / (n - 1)))


#: Events within this time (s) of the first event of a cluster share it in the SE of the means
#: (:func:`clustered_se`): the two turns of a lawnmower pair (20 min apart) or the stop and start
#: of a short station see the same water and the same GPS and lever-arm errors, so their errors
#: are not independent ([DERIVED], issue 18; ``docs/validation.md``). Measured from the cluster's
#: first event, so that a dense run of events is cut into short clusters, not chained into one.
EVENT_CLUSTER_GAP_S = 2700.0


def event_clusters(t_days: np.ndarray, gap_s: float = EVENT_CLUSTER_GAP_S) -> np.ndarray:
    """Cluster label of each event (0, 1, … in time order): in time order, an event more than
    `gap_s` seconds after the first event of the current cluster starts a new one.

    Parameters
    ----------
    t_days : numpy.ndarray
        Event times, decimal days.
    gap_s : float
        Longest span of a cluster, s.
    """
    order = np.argsort(t_days, kind="stable")
    labels = np.empty(t_days.size, np.int64)
    label, first = -1, -np.inf
    for k in order:
        if (t_days[k] - first) * 86400.0 > gap_s:
            label, first = label + 1, t_days[k]
        labels[k] = label
    return labels


def clustered_se(x: np.ndarray, clusters: np.ndarray, *, small_sample: bool) -> float:
    """SE of the mean of `x` from its scatter with the events of one cluster correlated.

    ``SE² = G/(G − 1) · Σ_c (Σ_{i∈c} (x_i − x̄))² / N²`` (the cluster-robust variance of a mean;
    with every event its own cluster it is ``s²/N``), times ``(G − 1)/(G − 3)`` when
    `small_sample` (the sd of a z-score whose SE is estimated from G cluster totals: the t
    distribution's). NaN with 3 clusters or fewer (with `small_sample`) or fewer than 2.

    Parameters
    ----------
    x : numpy.ndarray
        Values of the edited events.
    clusters : numpy.ndarray of int
        :func:`event_clusters` of the same events.
    small_sample : bool, keyword-only
        Apply the t-distribution factor.
    """
    n = x.size
    if n == 0:
        return float("nan")
    _, c = np.unique(clusters, return_inverse=True)
    g = int(c.max()) + 1
    if g < 2 or (small_sample and g <= 3):
        return float("nan")
    tot = np.bincount(c, x - x.mean(), minlength=g)
    var = g / (g - 1) * float(np.sum(tot ** 2)) / n ** 2
    if small_sample:
        var *= (g - 1) / (g - 3)
    return float(np.sqrt(var))
