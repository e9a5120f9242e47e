"""Gyro errors that the ship's motion drives: the steaming error and the Schuler response.

Both are regressors of the gyro-error models (method notes §3.4, §9.3), computed from the GPS
positions of the ensembles: :func:`ship_velocity_from_positions` (local metres, §1) for the
steaming error :func:`steaming_error_deg`, and the northward distance travelled
(:func:`north_path`) for the damped Schuler oscillation driven by the north acceleration
(:func:`schuler_forcing`, :func:`schuler_filtered`, :func:`schuler_regressor_deg`).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.core.navigation import metres_per_degree

__all__ = [
    "OMEGA_R",
    "steaming_error_deg",
    "ship_velocity_from_positions",
    "schuler_regressor_deg",
    "schuler_forcing",
    "schuler_filtered",
    "north_path",
    "biquad_from_rest",
    "sample_means",
]

OMEGA_R = 464.6  # m/s, Earth's rotation speed at the equator (steaming-error formula, §3.4)


def steaming_error_deg(v_east, v_north, lat):
    """Theoretical gyro steaming error ``S = (180/π)·v_N/(ΩR·cos(lat) + v_E)``, degrees.

    Northward ship speed makes the gyro read high (method notes §9.3); ΩR = 464.6 m/s.

    Parameters
    ----------
    v_east, v_north : array-like
        Ship velocity over ground, east and north components, m/s.
    lat : array-like
        Latitude, degrees north.

    Returns
    -------
    numpy.ndarray
        Steaming error, degrees (positive: gyro reads clockwise of true).
    """
    ve = np.asarray(v_east, float)
    vn = np.asarray(v_north, float)
    return np.rad2deg(vn / (OMEGA_R * np.cos(np.deg2rad(np.asarray(lat, float))) + ve))


def ship_velocity_from_positions(cruise: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    """Ensemble-mean ship velocity over ground from the ensemble positions, m/s.

    Uses ``(P_end − P_start)/(time − time_start)`` when ``lon_start``/``lat_start`` exist, else
    first differences of consecutive ensemble-end positions; positions are converted to local
    metres with the metric factors at the mid latitude of each difference (method notes §1).
    Missing values are interpolated in time from the neighbouring finite ones.

    Parameters
    ----------
    cruise : xarray.Dataset
        Cruise Dataset with ``lon``, ``lat`` (degrees east, continuous; degrees north), ``time``
        and ``time_start``.

    Returns
    -------
    (v_east, v_north) : tuple of numpy.ndarray
        Ship velocity over ground per ensemble, m/s; zeros if no position is usable.
    """
    t1 = cruise["time"].values.astype("datetime64[ns]").astype(np.int64) / 1e9
    lon1 = cruise["lon"].values.astype(float)
    lat1 = cruise["lat"].values.astype(float)
    if "lon_start" in cruise and "lat_start" in cruise:
        t0 = cruise["time_start"].values.astype("datetime64[ns]").astype(np.int64) / 1e9
        lon0 = cruise["lon_start"].values.astype(float)
        lat0 = cruise["lat_start"].values.astype(float)
    else:
        t0 = np.r_[np.nan, t1[:-1]]
        lon0 = np.r_[np.nan, lon1[:-1]]
        lat0 = np.r_[np.nan, lat1[:-1]]
    h_x, h_y = metres_per_degree(0.5 * (lat0 + lat1))
    with np.errstate(invalid="ignore", divide="ignore"):
        dt = t1 - t0
        ve = (lon1 - lon0) * h_x / dt
        vn = (lat1 - lat0) * h_y / dt
    ok = np.isfinite(ve) & np.isfinite(vn) & (dt > 0)
    if not ok.any():
        return np.zeros(t1.size), np.zeros(t1.size)
    ve = np.interp(t1, t1[ok], ve[ok])
    vn = np.interp(t1, t1[ok], vn[ok])
    return ve, vn


def schuler_regressor_deg(cruise: xr.Dataset, *, period_s: float = 5063.0,
                          damping_hours: float = 1.5, grid_s: float = 60.0) -> np.ndarray:
    """Schuler response of a gyro to the ship's north acceleration, unit gain, degrees.

    Solves ``ε̈ + 2ζω ε̇ + ω² ε = γ a_N`` (method notes §3.4 option 3, §9.3) with
    ``ω = 2π/period_s``, ``ζ = 1/(ω τ_d)``, ``γ = ω/(ΩR cos lat)`` (K = 1), driven by the north
    velocity from the ensemble-end positions resampled to a regular grid (changes inside an
    ensemble as steps at their centroid, :func:`north_path`); implemented as the band-pass
    ``ε = s/(s² + 2ζωs + ω²)·γ v_N`` (bilinear discretisation), starting in equilibrium with the
    first north speed, and sampled at the ensemble mid times. The gyro's actual gain K is then
    a regression coefficient. [DERIVED] This deterministic regressor carries the oscillation phase through
    gaps as the Kalman/RTS smoother of §3.4 would, without its state noise.

    Parameters
    ----------
    cruise : xarray.Dataset
        Cruise Dataset with ``time``, ``time_start`` and ``lat`` (degrees north).
    period_s : float, keyword-only
        Schuler period, s (84.4 min).
    damping_hours : float, keyword-only
        e-folding time of the oscillation envelope, hours (1.5).
    grid_s : float, keyword-only
        Step of the regular grid the filter runs on, s.

    Returns
    -------
    numpy.ndarray
        Schuler error for K = 1 at each ensemble, degrees (positive: gyro reads clockwise of
        true); zeros if positions are unusable.
    """
    forcing = schuler_forcing(cruise, grid_s)
    if forcing is None:
        return np.zeros(cruise.sizes["time"])
    return schuler_filtered(forcing, period_s, damping_hours)


def schuler_forcing(cruise: xr.Dataset, grid_s: float):
    """Forcing of the Schuler filter: the north velocity over ``ΩR cos(lat)`` on a regular grid.

    Parameters
    ----------
    cruise : xarray.Dataset
        Cruise Dataset with ``time``, ``time_start`` and ``lat`` (degrees north).
    grid_s : float
        Step of the regular grid, s.

    Returns
    -------
    tuple or None
        ``(grid_s, u, grid_mid_s, ensemble_mid_s)``: the grid step (s), the forcing ω-free
        ``γ·v_N/ω = v_N/(ΩR cos lat)`` on the grid intervals (rad), their mid times and the
        ensemble mid times (s since 1970), for :func:`schuler_filtered`; None with fewer than
        three finite latitudes or a cruise shorter than two grid steps.
    """
    te = cruise["time"].values.astype("datetime64[ns]").astype(np.int64) / 1e9
    ts = cruise["time_start"].values.astype("datetime64[ns]").astype(np.int64) / 1e9
    tm = 0.5 * (te + ts)
    lat = cruise["lat"].values.astype(float)
    ok = np.isfinite(lat)
    if ok.sum() < 3 or te[-1] - te[0] < 2 * grid_s:
        return None
    g = np.arange(te[ok][0], te[ok][-1], grid_s)
    tk, yk = north_path(te[ok], lat[ok])
    latg = np.interp(g, te[ok], lat[ok])
    lat_m = 0.5 * (latg[1:] + latg[:-1])
    vn = np.diff(np.interp(g, tk, yk)) / grid_s
    u1 = vn / (OMEGA_R * np.cos(np.deg2rad(lat_m)))
    return grid_s, u1, 0.5 * (g[1:] + g[:-1]), tm


def north_path(te, lat, *, steps=True, min_change=1.0):
    """Northward distance travelled (m) as a piecewise-linear function of time: (knots s, m).

    Between consecutive position times the mean north velocity is known, not its course in
    time. [DERIVED] A ship changes speed or course in a few minutes (a speed ramp, a turn), so
    where an interval's mean velocity lies between the means of its two neighbours and differs
    from each by more than `min_change` (m/s), the change is taken as a **step** inside the
    interval from the one neighbour's velocity to the other's, placed so that the interval's
    mean is kept. With a constant velocity per interval (`steps=False`) the Schuler response of
    the interval that holds a 6 m/s stop is wrong by up to ``ω·T/8`` of the response (0.07° for
    K = 2 and 5-min ensembles), as large as the heading signal of the station slew that follows
    the stop.

    Parameters
    ----------
    te : numpy.ndarray
        Position times, s (increasing).
    lat : numpy.ndarray
        Latitudes at `te`, degrees north (finite).
    steps : bool, keyword-only
        Put speed changes back as steps inside their interval (True) or keep one velocity per
        interval (False).
    min_change : float, keyword-only
        Smallest velocity change from both neighbours that is taken as a step, m/s.

    Returns
    -------
    (knots, distance) : tuple of numpy.ndarray
        Knot times, s (`te` plus the step times, sorted), and the northward distance travelled
        since ``te[0]`` at the knots, m.
    """
    lat_mid = 0.5 * (lat[1:] + lat[:-1])
    dy = np.diff(lat) * metres_per_degree(lat_mid)[1]
    y = np.r_[0.0, np.cumsum(dy)]
    if not steps or te.size < 3:
        return te, y
    dt = np.diff(te)
    v = np.where(dt > 0, dy / np.where(dt > 0, dt, 1.0), 0.0)
    left, right = np.r_[v[0], v[:-1]], np.r_[v[1:], v[-1]]
    step = ((np.abs(v - left) > min_change) & (np.abs(right - v) > min_change)
            & ((v - left) * (right - v) > 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(step, (v - right) / np.where(step, left - right, 1.0), 0.0)
    k = np.flatnonzero(step)
    kt = np.r_[te, te[k] + frac[k] * dt[k]]
    ky = np.r_[y, y[k] + left[k] * frac[k] * dt[k]]
    order = np.argsort(kt, kind="stable")
    return kt[order], ky[order]


def schuler_filtered(forcing, period_s, damping_hours, samples=None, *, kind="bandpass"):
    """Band-pass ``ω·s/(s² + 2ζωs + ω²)`` of the forcing (bilinear), per ensemble.

    The filter starts in equilibrium with the first forcing value (a ship steaming steadily at
    the start has no Schuler error; starting "at rest" would inject a spurious step of the
    whole initial north speed). Without `samples` the response is sampled at the ensemble mid
    times; with `samples` (see :func:`sample_means`) it is averaged over the same accepted
    attitude samples as the ensemble's dh, and over the ensemble interval where it has none.

    ``kind="settling"`` gives instead the high-pass ``(s² + 2ζωs)/(s² + 2ζωs + ω²)`` of the
    steaming error, ``S − L_ζ S``: what separates the steaming error from a gyro that follows
    it through its damped dynamics (with ``S``, the band-pass and this, any second-order
    gyrocompass response to the steaming error — ballistic gain and damping ratio free — is a
    linear combination). Degrees either way, for unit coefficients.
    """
    grid_s, u1, gm, tm = forcing
    omega = 2 * np.pi / period_s
    zeta = 1.0 / (omega * damping_hours * 3600.0)
    k = 2.0 / grid_s
    a0 = k**2 + 2 * zeta * omega * k + omega**2
    if kind == "bandpass":
        num = np.array([k, 0.0, -k]) / a0
        x = omega * u1
    elif kind == "settling":
        num = np.array([k**2 + 2 * zeta * omega * k, -2 * k**2, k**2 - 2 * zeta * omega * k]) / a0
        x = u1
    else:
        raise ValueError(f"kind must be 'bandpass' or 'settling'; found {kind!r}")
    den = np.array([1.0, (2 * omega**2 - 2 * k**2) / a0, (k**2 - 2 * zeta * omega * k + omega**2) / a0])
    y = np.rad2deg(biquad_from_rest(num, den, x))
    if samples is None:
        return np.interp(tm, gm, y)
    return sample_means(gm, y, samples)


def biquad_from_rest(num: np.ndarray, den: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The second-order filter ``num/den`` (``den[0]`` = 1) of `x`, started in equilibrium with
    ``x[0]``: ``scipy.signal.lfilter(num, den, x, zi=lfilter_zi(num, den) * x[0])``, computed as
    the banded lower-triangular system ``y[n] + a1 y[n-1] + a2 y[n-2] = b0 x[n] + b1 x[n-1] +
    b2 x[n-2]`` with ``x[-1] = x[-2] = x[0]`` and ``y[-1] = y[-2]`` = the steady state
    ``x[0]·H(1)`` (LAPACK ``dtbtrs``, O(n)). The same numbers as lfilter to rounding (1e-13
    relative; tests/test_heading.py), without importing ``scipy.signal`` (which imports
    ``scipy.stats``: seconds at the first calibrate)."""
    from scipy.linalg import lapack

    x = np.asarray(x, float)
    n = x.size
    if n == 0:
        return np.zeros(0)
    b0, b1, b2 = (float(c) for c in num)
    a1, a2 = float(den[1]), float(den[2])
    y_ss = x[0] * (b0 + b1 + b2) / (1.0 + a1 + a2)
    xe = np.r_[x[0], x[0], x]
    rhs = b0 * xe[2:] + b1 * xe[1:-1] + b2 * xe[:-2]
    rhs[0] -= a1 * y_ss + a2 * y_ss
    if n > 1:
        rhs[1] -= a2 * y_ss
    ab = np.empty((3, n))
    ab[0], ab[1], ab[2] = 1.0, a1, a2
    y, info = lapack.dtbtrs(ab, rhs[:, None], uplo="L")
    if info != 0:  # pragma: no cover - a unit diagonal is never singular
        raise np.linalg.LinAlgError(f"dtbtrs failed (info {info})")
    return y[:, 0]


def sample_means(t_grid, y, samples):
    """Per-ensemble mean of a gridded series ``y(t_grid)`` over each ensemble's dh samples.

    `samples` is ``(t_samples, k_samples, t_start, t_end)`` (s): the accepted attitude samples
    and their ensemble, and the ensemble bounds; ensembles without samples get the mean over
    their interval ``(t_start, t_end]`` (trapezoidal integral of the linear interpolant).
    """
    ts, ks, t0, t1 = samples
    n = t0.size
    if t_grid.size < 2:
        cnt = np.bincount(ks, minlength=n)
        tot = np.bincount(ks, weights=np.interp(ts, t_grid, y), minlength=n)
    else:
        k_u, j_u, w0, w1, cnt = _interp_weights(t_grid, ts, ks, n)
        tot = np.bincount(k_u, weights=w0 * y[j_u] + w1 * y[j_u + 1], minlength=n)
    # interval means from the running integral of the interpolant
    ci = np.r_[0.0, np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t_grid))]

    def integral(t):
        tc = np.clip(t, t_grid[0], t_grid[-1])
        j = np.clip(np.searchsorted(t_grid, tc, side="right") - 1, 0, t_grid.size - 2)
        frac = tc - t_grid[j]
        slope = (y[j + 1] - y[j]) / (t_grid[j + 1] - t_grid[j])
        inner = ci[j] + frac * (y[j] + 0.5 * slope * frac)
        # held at the ends: constant extrapolation of the end values
        return inner + np.where(t < t_grid[0], (t - t_grid[0]) * y[0], 0.0) + \
            np.where(t > t_grid[-1], (t - t_grid[-1]) * y[-1], 0.0)

    out = tot / np.maximum(cnt, 1)
    e = cnt == 0
    if e.any():
        span = t1[e] - t0[e]
        with np.errstate(invalid="ignore", divide="ignore"):
            out[e] = np.where(span > 0, (integral(t1[e]) - integral(t0[e])) / np.where(span > 0, span, 1.0),
                              np.interp(t1[e], t_grid, y))
    return out

_INTERP_CACHE: list = []


def _interp_weights(t_grid, ts, ks, n):
    """The linear interpolation of a series on `t_grid` to the samples `ts`, summed per
    (ensemble `ks`, grid interval): ``Σ_samples interp(ts, t_grid, y)`` of ensemble k is
    ``Σ w0·y[j] + w1·y[j+1]`` over its pairs. Computed once per (grid, samples) and reused for
    every regressor averaged over the same samples (tens of regressors per cruise); with the
    sample count of each of the `n` ensembles."""
    for key_grid, key_ts, key_ks, out in _INTERP_CACHE:
        if key_grid is t_grid and key_ts is ts and key_ks is ks and out[4].size == n:
            return out
    j = np.clip(np.searchsorted(t_grid, ts, side="right") - 1, 0, t_grid.size - 2)
    f = np.clip((ts - t_grid[j]) / (t_grid[j + 1] - t_grid[j]), 0.0, 1.0)
    pair = ks.astype(np.int64) * t_grid.size + j
    u, inv = np.unique(pair, return_inverse=True)
    w1 = np.bincount(inv, weights=f, minlength=u.size)
    w0 = np.bincount(inv, minlength=u.size) - w1
    out = (u // t_grid.size, u % t_grid.size, w0, w1, np.bincount(ks, minlength=n))
    _INTERP_CACHE[:] = [(t_grid, ts, ks, out)]  # one entry: the cruise being fitted
    return out
