"""Heading correction: gyro minus accurate (GPS-attitude) heading per ensemble (method notes §3).

Entry points
------------
- :func:`heading_correction`: ``dh = h_gyro − h_accurate`` per ensemble from the raw attitude
  stream (or the ensemble-level ``heading_attitude``), quality-controlled, despiked, with short
  gaps interpolated and long gaps filled by a gyro-error regression model chosen by blocked
  cross-validation. Returns a :class:`HeadingCorrection`.
- :func:`segment_label`: "attitude" / "mix" / "model" label of a set of ensembles from their
  source flags (method notes §3.5; [P10] Table 3 prints "attitude" as "Ashtech").
- :func:`dh_uncertainty`: the per-ensemble uncertainty of a (filled) heading correction.
- :func:`wrap_deg`, :func:`steaming_error_deg`, :func:`ship_velocity_from_positions`: helpers.

Conventions, written once
-------------------------
``dh = wrap(h_gyro − h_accurate)`` in degrees, wrapped to (−180, 180] **per sample, before any
averaging** (pitfall 7). Headings are degrees clockwise from true north. The correction is
applied as the **counter-clockwise** rotation ``e^{+i·dh}`` of velocities that were rotated to
earth coordinates with the gyro heading (equivalently: heading used = gyro − dh). A gyro that
reads high by ε gives ``dh = ε − β`` with β = h_accurate − h_true the offset of the attitude
antenna array from the keel (pitfall 3); a calibration after this correction recovers φ + β
(pitfall 13).

Source flag per ensemble (method notes §3.5): 0 = attitude, 1 = interpolated in time, 2 = gyro-
error model; −1 = no value (only with ``model="none"``).

Design choices
--------------
- [ASSUMPTION] Samples are assigned to ensemble k when ``time_start[k] < t <= time[k]`` (the
  ensemble interval, time stamped at its end; pitfall 5).
- [ASSUMPTION] Per-ensemble statistics are of the per-sample dh relative to the cruise circular
  mean of dh, so that the arithmetic mean, std (ddof 0, as UHDAS ``stats``) and the medians are
  circular-safe even when dh is near ±180° (an attitude antenna array mounted backwards).
- Acceptance mimics UHDAS ``Pingavg.ens_hcorr_hbin`` (pycurrents ``pingavg.py``): enough valid
  samples, ``std < 2°``; the fraction is 0.5 (§9.8 simulation) instead of UHDAS's 0.2.
  **Relaxed for low-rate streams:** the absolute UHDAS rule ``n > 20`` is replaced by
  ``n >= min_samples`` (default 2): it would reject every ensemble of a stream stored every
  10 s (30 samples per 5-min ensemble, 6 per 1-min ensemble). The UHDAS ``|mean − persist| <
  10°`` and ``|mean − gap_fill| < 15°`` tests are replaced by the ensemble-level despike
  (running median of neighbouring accepted ensembles), which is symmetric in time and does not
  depend on a seed value. The UHDAS ``medclip = 5°`` is subsumed by the sample despike (1°).
- [ASSUMPTION] Acquisition-system zeros (pitfall 12): an accurate heading of exactly 0.0, and dh
  of exactly 0.0 in a run of two or more consecutive samples (or ensembles), are missing data.
  They are counted and reported with a :class:`~adcpkit.exceptions.CalibrationQualityWarning`.
- [ASSUMPTION] QC fields that are NaN do not reject a sample (no information either way).
- [INFERRED] Gap length is the time between the end of the last accepted ensemble before the
  gap and the start of the first accepted one after it; gaps up to ``interp_max_hours`` are
  interpolated linearly in time between ensemble mid-times (UHDAS ``patch_hcorr``).
- [DERIVED] Gyro-error model: weighted linear least squares on the accepted ensembles (weights
  = ensemble length, so the fit is a time average whatever the ensembling), regressors chosen
  among nested sets by **blocked** cross-validation (whole ``cv_block_hours`` blocks of covered
  ensembles blanked and predicted; the set with the lowest CV rms wins). The ship velocity for
  the steaming error is computed here from the ensemble positions (local metres, §1).
- [ASSUMPTION] Coefficient standard errors are the weighted-LS formal errors inflated by
  ``sqrt((1 + ρ)/(1 − ρ))``, ρ the lag-1 autocorrelation of the fit residuals (pitfall 19): the
  residual is dominated by slow gyro wander, so formal white-noise errors would be far too
  small.
- [DERIVED] Schuler-aware model: instead of the Kalman/RTS smoother of §3.4 option 3, the
  damped-oscillator response to the GPS north acceleration (unit gain, 84.4-min period, 1.5-h
  damping) is one more regressor (``schuler``, :func:`schuler_regressor_deg`); its gain K is
  fitted. The Schuler sets are offered as candidates and are used only where blocked CV
  prefers them to the static sets. Not implemented: the state-space smoother itself (it would
  add process noise on the oscillator state).
- [ASSUMPTION] Anchoring: in long gaps the model may be corrected by the fit residuals at the
  two accepted ensembles bracketing the gap, interpolated linearly in time (held at the cruise
  ends) — what is left after the model is mostly slow gyro wander, which the gap edges
  constrain. Whether to anchor is decided by the same blocked CV (``anchor="auto"``).
- [DERIVED] "physics" model (issue 13): the heading harmonics, the steaming error and the
  Schuler response (gain a coefficient, damping fitted on a grid by least squares) are fitted
  on **first differences** of consecutive covered ensembles, so the slow wander (an integrated
  process) does not leak into them; the constant and the wander are the residual, anchored
  linearly between the gap edges. Gaussian priors on the harmonic pairs, their sds chosen by
  the evidence (:func:`_evidence_prior`, at most :data:`HARMONIC_PRIOR_DEG`, the second pair's
  at most :data:`HARMONIC_PRIOR_DECAY` of the first's), bound their extrapolation to headings
  never steamed with attitude. Offered to the blocked CV with the other sets.
- [DERIVED] Regressors per ensemble are what its dh averages: means over the ensemble's
  accepted attitude samples (the harmonics of their gyro headings, the Schuler response at
  their times), over the ensemble interval where it has none. The Schuler response starts in
  equilibrium with the first north speed, and a speed or course change inside an ensemble is a
  step at its centroid (:func:`_north_path`).
- [DERIVED] Per-ensemble uncertainty ``dh_se`` (:func:`dh_uncertainty`): kriging variance of
  the linear interpolation of the model residual across the gap, from its robust empirical
  semivariogram, plus the coefficient covariance of the part of the model the anchoring does
  not cancel (for the physics model a robust sandwich covariance with the prior's shrinkage
  bias, times :data:`PHYSICS_COV_INFLATION`). Monte Carlo: rms error 0.72–1.08 × rms dh_se
  (docs/calibration.md).
- [ASSUMPTION] Short gaps interpolate the residual ``dh − model`` and add the model back
  (``interp_residual=True``): with a constant model this *is* linear interpolation of dh; with
  the Schuler term it avoids smearing an 84-min oscillation across a 1-h gap.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import xarray as xr
from scipy.ndimage import median_filter
from scipy.signal import lfilter, lfilter_zi

from adcpkit.core.navigation import metres_per_degree
from adcpkit.core.schema import CONVENTIONS
from adcpkit.core.timeutil import dday_from_time
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError

__all__ = [
    "heading_correction",
    "HeadingCorrection",
    "GyroErrorModel",
    "segment_label",
    "wrap_deg",
    "steaming_error_deg",
    "ship_velocity_from_positions",
    "schuler_regressor_deg", "schuler_forcing", "schuler_filtered",
    "MODEL_SETS",
    "PHYSICS_SET",
    "PHYSICS_PREFERENCE",
    "HARMONIC_PRIOR_DEG",
    "HARMONIC_PRIOR_GRID_DEG",
    "HARMONIC_PRIOR_DECAY",
    "PHYSICS_COV_INFLATION",
    "dh_uncertainty",
    "SCHULER_DAMPING_GRID_HOURS",
    "SOURCE_ATTITUDE",
    "SOURCE_INTERPOLATED",
    "SOURCE_MODEL",
    "SOURCE_NONE",
]

SOURCE_ATTITUDE = 0
SOURCE_INTERPOLATED = 1
SOURCE_MODEL = 2
SOURCE_NONE = -1
_FLAG_VALUES = np.array([SOURCE_NONE, SOURCE_ATTITUDE, SOURCE_INTERPOLATED, SOURCE_MODEL], np.int8)
_FLAG_MEANINGS = "none attitude interpolated model"

OMEGA_R = 464.6  # m/s, Earth's rotation speed at the equator (steaming-error formula, §3.4)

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

#: Regressors of the "physics" model (:func:`heading_correction`, ``model="physics"``): the
#: heading harmonics, the steaming error from the GPS velocity and latitude, and the Schuler
#: response to the GPS north acceleration with its damping fitted; the constant and the slow
#: wander are the residual, anchored at the gap edges. Fitted on first differences of dh.
PHYSICS_SET: tuple[str, ...] = ("1", "sin_h", "cos_h", "sin_2h", "cos_2h", "steaming", "schuler")

#: [ASSUMPTION] "auto" takes the physics model unless another set's blocked CV rms is lower by
#: more than this factor: with ~5 CV blocks the CV rms is noisy (Monte Carlo: the physics model
#: filled 10-h survey gaps better on seeds where a statistical set won the CV by up to 20 %).
PHYSICS_PREFERENCE = 1.25

#: [ASSUMPTION] Prior sd of each heading-harmonic coefficient of the physics model, degrees:
#: heading-dependent gyro errors of 1.4-3.4° peak have been reported on poor gyros (method
#: notes §9.3); 1° per coefficient bounds the extrapolation to headings never steamed with
#: attitude and does not bias well-covered fits.
HARMONIC_PRIOR_DEG = 1.0

#: [ASSUMPTION, Monte Carlo] Variance factor on the physics model's coefficient covariance.
#: The robust covariance still treats the differenced rows as independent, but the regressor
#: errors of the few rows that identify the coefficients share a sign (every stop, every
#: start), so the fill error that the coefficients cause is about 1.4× the formal one
#: (``benchmarks/mc_heading_gaps.py``, 16 seeds, 10-h gaps with turns); 2 (1.41× in sd).
PHYSICS_COV_INFLATION = 2.0

#: Damping e-folding times tried for the Schuler regressor of the "physics" model, hours.
SCHULER_DAMPING_GRID_HOURS: tuple[float, ...] = (0.75, 1.0, 1.25, 1.5, 1.8, 2.1, 2.5, 3.0, 4.0,
                                                  6.0)


# --------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------

def wrap_deg(angle):
    """Wrap angles to (−180, 180] degrees.

    Parameters
    ----------
    angle : array-like
        Angles, degrees (any sign convention; the wrap does not change it).

    Returns
    -------
    numpy.ndarray
        Angles in (−180, 180], degrees; NaN stays NaN.

    Examples
    --------
    >>> round(float(wrap_deg(359.9 - 0.1)), 6)
    -0.2
    >>> float(wrap_deg(-180.0))
    180.0
    """
    a = np.asarray(angle, dtype=float)
    return 180.0 - np.mod(180.0 - a, 360.0)


def segment_label(source_flags) -> Literal["attitude", "mix", "model"]:
    """Label a set of ensembles by the source of their heading correction (method notes §3.5).

    Parameters
    ----------
    source_flags : array-like of int
        Per-ensemble source flags (0 attitude, 1 interpolated, 2 model, −1 none), dimensionless.

    Returns
    -------
    {"attitude", "mix", "model"}
        "attitude" if every flag is 0, "model" if every flag is 2, "mix" otherwise. Reports in
        the [P10] style print "attitude" as "Ashtech".

    Raises
    ------
    ValueError
        If `source_flags` is empty.
    """
    f = np.asarray(source_flags).ravel()
    if f.size == 0:
        raise ValueError("segment_label needs at least one source flag; found an empty array")
    if np.all(f == SOURCE_ATTITUDE):
        return "attitude"
    if np.all(f == SOURCE_MODEL):
        return "model"
    return "mix"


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
    ensemble as steps at their centroid, :func:`_north_path`); implemented as the band-pass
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
    """(grid step s, forcing ω-free γ·v_N / ω on the grid, grid mid times, ensemble mid times)."""
    te = cruise["time"].values.astype("datetime64[ns]").astype(np.int64) / 1e9
    ts = cruise["time_start"].values.astype("datetime64[ns]").astype(np.int64) / 1e9
    tm = 0.5 * (te + ts)
    lat = cruise["lat"].values.astype(float)
    ok = np.isfinite(lat)
    if ok.sum() < 3 or te[-1] - te[0] < 2 * grid_s:
        return None
    g = np.arange(te[ok][0], te[ok][-1], grid_s)
    tk, yk = _north_path(te[ok], lat[ok])
    latg = np.interp(g, te[ok], lat[ok])
    lat_m = 0.5 * (latg[1:] + latg[:-1])
    vn = np.diff(np.interp(g, tk, yk)) / grid_s
    u1 = vn / (OMEGA_R * np.cos(np.deg2rad(lat_m)))
    return grid_s, u1, 0.5 * (g[1:] + g[:-1]), tm


def _north_path(te, lat, *, steps=True, min_change=1.0):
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


def schuler_filtered(forcing, period_s, damping_hours, samples=None):
    """Band-pass ``ω·s/(s² + 2ζωs + ω²)`` of the forcing (bilinear), per ensemble.

    The filter starts in equilibrium with the first forcing value (a ship steaming steadily at
    the start has no Schuler error; starting "at rest" would inject a spurious step of the
    whole initial north speed). Without `samples` the response is sampled at the ensemble mid
    times; with `samples` (see :func:`_sample_means`) it is averaged over the same accepted
    attitude samples as the ensemble's dh, and over the ensemble interval where it has none.
    """
    grid_s, u1, gm, tm = forcing
    omega = 2 * np.pi / period_s
    zeta = 1.0 / (omega * damping_hours * 3600.0)
    k = 2.0 / grid_s
    a0 = k**2 + 2 * zeta * omega * k + omega**2
    num = np.array([k, 0.0, -k]) / a0
    den = np.array([1.0, (2 * omega**2 - 2 * k**2) / a0, (k**2 - 2 * zeta * omega * k + omega**2) / a0])
    x = omega * u1
    y, _ = lfilter(num, den, x, zi=lfilter_zi(num, den) * x[0])
    y = np.rad2deg(y)
    if samples is None:
        return np.interp(tm, gm, y)
    return _sample_means(gm, y, samples)


def _sample_means(t_grid, y, samples):
    """Per-ensemble mean of a gridded series ``y(t_grid)`` over each ensemble's dh samples.

    `samples` is ``(t_samples, k_samples, t_start, t_end)`` (s): the accepted attitude samples
    and their ensemble, and the ensemble bounds; ensembles without samples get the mean over
    their interval ``(t_start, t_end]`` (trapezoidal integral of the linear interpolant).
    """
    ts, ks, t0, t1 = samples
    n = t0.size
    cnt = np.bincount(ks, minlength=n)
    tot = np.bincount(ks, weights=np.interp(ts, t_grid, y), minlength=n)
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


def _zero_runs(x: np.ndarray) -> np.ndarray:
    """Mask of exact zeros that belong to a run of two or more consecutive zeros."""
    z = x == 0.0
    prev = np.r_[False, z[:-1]]
    nxt = np.r_[z[1:], False]
    return z & (prev | nxt)


def _circular_mean_deg(a: np.ndarray) -> float:
    z = np.exp(1j * np.deg2rad(a))
    return float(np.rad2deg(np.angle(z.mean())))


# --------------------------------------------------------------------------------------------
# result objects
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class GyroErrorModel:
    """The gyro-error regression model used to fill long gaps (method notes §3.4, option 2).

    ``dh(t) ≈ Σ_j coef[j]·x_j(t)`` fitted by weighted least squares on the attitude-covered
    ensembles.

    Attributes
    ----------
    name : str
        Name of the chosen regressor set (a key of :data:`MODEL_SETS`).
    regressors : tuple of str
        Regressor names, in the order of `coef` (see :data:`MODEL_SETS` for their units).
    coef : numpy.ndarray
        Coefficients, degrees per unit of each regressor (``steaming``: dimensionless; ``lat``:
        degrees per degree of latitude; ``tau``, ``tau2``: degrees).
    coef_se : numpy.ndarray
        Standard errors of `coef`, same units, inflated for residual autocorrelation.
    cv_rms : dict of str to float
        Blocked cross-validation rms error of every candidate set, degrees (NaN: not fitted).
    cv_rms_anchored : dict of str to float
        The same for the anchored variant: the model plus the fit residuals at the two covered
        ensembles bracketing the blanked block, interpolated linearly in time (held at the
        cruise ends), degrees.
    anchored : bool
        Whether long gaps are filled with the anchored variant (model + linearly interpolated
        residual) rather than the model alone.
    fit_rms : float
        Weighted rms residual of the chosen fit on the covered ensembles, degrees.
    n_fit : int
        Number of covered ensembles used in the fit.
    cv_blocks : int
        Number of cross-validation blocks (folds) holding covered ensembles.
    cv_block_hours : float
        Length of a cross-validation block, hours.
    autocorrelation : float
        Lag-1 autocorrelation of the fit residuals between consecutive covered ensembles.
    chosen_by : str
        "cross-validation" (``model="auto"``) or "user".
    schuler_damping_hours : float
        Damping e-folding time of the ``schuler`` regressor, hours: fitted (the grid value
        with the lowest blocked CV rms) for the "physics" model, the ``schuler_damping_hours``
        keyword otherwise (NaN without a Schuler regressor).
    cv_rms_physics : dict of float to float
        Blocked CV rms of the "physics" model for each damping time tried, degrees (empty if
        it was not a candidate).
    """

    name: str
    regressors: tuple[str, ...]
    coef: np.ndarray
    coef_se: np.ndarray
    cv_rms: dict[str, float]
    cv_rms_anchored: dict[str, float]
    anchored: bool
    fit_rms: float
    n_fit: int
    cv_blocks: int
    cv_block_hours: float
    autocorrelation: float
    chosen_by: str
    schuler_damping_hours: float = float("nan")
    cv_rms_physics: dict = field(default_factory=dict)

    def coefficients(self) -> dict[str, tuple[float, float]]:
        """Return ``{regressor: (coefficient, standard error)}``, units as in `coef`."""
        return {r: (float(c), float(s)) for r, c, s in zip(self.regressors, self.coef, self.coef_se)}


@dataclass(frozen=True)
class HeadingCorrection:
    """Per-ensemble heading correction of a cruise (result of :func:`heading_correction`).

    Every per-ensemble field is an :class:`xarray.DataArray` on the cruise ``time`` dimension
    (with the ``dday`` coordinate) carrying CF attributes.

    Attributes
    ----------
    dh : xarray.DataArray
        Heading correction, degrees: gyro minus accurate heading, applied as the
        counter-clockwise rotation ``e^{+i·dh}`` (heading used = gyro − dh). Filled in gaps as
        `source` says; NaN only where `source` is −1.
    source : xarray.DataArray of int8
        Source of `dh`: 0 attitude, 1 interpolated in time, 2 gyro-error model, −1 none
        (``flag_values``/``flag_meanings`` attributes).
    dh_std : xarray.DataArray
        Standard deviation (ddof 0) of the accepted per-sample dh in the ensemble, degrees; NaN
        where the ensemble has no accepted samples or the input is ensemble-level.
    n_samples : xarray.DataArray of int32
        Accepted attitude samples in the ensemble (0 where none, or unknown for the
        ensemble-level input).
    dh_measured : xarray.DataArray
        The ensemble's own attitude dh before acceptance and gap filling, degrees (NaN where no
        valid sample); useful to see what was rejected.
    dh_model : xarray.DataArray
        Gyro-error model prediction at every ensemble, degrees (NaN if no model was fitted).
    heading_mean : xarray.DataArray
        Gyro heading, ensemble circular mean (the cruise ``heading``), degrees clockwise from
        north.
    heading_last : xarray.DataArray
        Last gyro heading sample of the ensemble from the attitude stream (the mean where there
        is none), degrees clockwise from north.
    model : GyroErrorModel or None
        The gap-filling model (None with ``model="none"``).
    input : {"stream", "ensemble"}
        Whether dh came from the raw attitude stream or from ensemble-level
        ``heading_attitude``.
    qc : {"ashtech", "posmv", "none"}
        The attitude QC applied.
    thresholds : dict
        Every threshold and option used (names as the keywords of :func:`heading_correction`,
        units as documented there).
    n_attitude, n_interpolated, n_model, n_none : int
        Ensembles by source.
    qc_counts : dict of str to int
        Sample and ensemble bookkeeping: samples in ensembles, rejected by QC fields,
        acquisition zeros, despiked; ensembles with samples, rejected by count, by std, by the
        ensemble despike.
    yearbase : int
        Year base of ``dday``.
    dh_se : xarray.DataArray or None
        Standard uncertainty of `dh` per ensemble, degrees (:func:`dh_uncertainty`): the
        sampling error of the ensemble mean for attitude ensembles; for interpolated and
        model-filled ones the expected error of the fill, from the empirical variogram of the
        model residual (the wander left after the model) across the gap and the coefficient
        covariance of the model. NaN where `dh` is NaN.
    """

    dh: xr.DataArray
    source: xr.DataArray
    dh_std: xr.DataArray
    n_samples: xr.DataArray
    dh_measured: xr.DataArray
    dh_model: xr.DataArray
    heading_mean: xr.DataArray
    heading_last: xr.DataArray
    model: GyroErrorModel | None
    input: str
    qc: str
    thresholds: dict = field(default_factory=dict)
    n_attitude: int = 0
    n_interpolated: int = 0
    n_model: int = 0
    n_none: int = 0
    qc_counts: dict = field(default_factory=dict)
    yearbase: int = 1970
    dh_se: xr.DataArray | None = None

    # ----------------------------------------------------------------------------------------
    def to_xarray(self) -> xr.Dataset:
        """Return a Dataset with every per-ensemble variable and the parameters in attrs.

        Variables: ``dh``, ``dh_source``, ``dh_std``, ``dh_n``, ``dh_measured``, ``dh_model``,
        ``heading``, ``heading_last``, ``dh_se`` (units and meanings in their attributes). Attributes:
        ``hcorr_<threshold>`` for every threshold, ``hcorr_input``, ``hcorr_qc``, counts, and the
        model (``hcorr_model``, ``hcorr_model_coef_<regressor>``,
        ``hcorr_model_coef_se_<regressor>``, ``hcorr_model_cv_rms_<set>``).
        """
        ds = xr.Dataset({
            "dh": self.dh,
            "dh_source": self.source,
            "dh_std": self.dh_std,
            "dh_n": self.n_samples,
            "dh_measured": self.dh_measured,
            "dh_model": self.dh_model,
            "heading": self.heading_mean,
            "heading_last": self.heading_last,
        })
        if self.dh_se is not None:
            ds["dh_se"] = self.dh_se
        attrs = {
            "title": "adcpkit heading correction (gyro minus accurate heading)",
            "Conventions": CONVENTIONS,
            "yearbase": int(self.yearbase),
            "hcorr_input": self.input,
            "hcorr_qc": self.qc,
            "hcorr_n_attitude": int(self.n_attitude),
            "hcorr_n_interpolated": int(self.n_interpolated),
            "hcorr_n_model": int(self.n_model),
            "hcorr_n_none": int(self.n_none),
        }
        for k, v in self.thresholds.items():
            attrs[f"hcorr_{k}"] = v if not isinstance(v, bool) else int(v)
        for k, v in self.qc_counts.items():
            attrs[f"hcorr_count_{k}"] = int(v)
        if self.model is not None:
            m = self.model
            attrs["hcorr_model"] = m.name
            attrs["hcorr_model_chosen_by"] = m.chosen_by
            attrs["hcorr_model_regressors"] = " ".join(m.regressors)
            for r, c, s in zip(m.regressors, m.coef, m.coef_se):
                attrs[f"hcorr_model_coef_{r}"] = float(c)
                attrs[f"hcorr_model_coef_se_{r}"] = float(s)
            for k, v in m.cv_rms.items():
                attrs[f"hcorr_model_cv_rms_{k}"] = float(v)
            for k, v in m.cv_rms_anchored.items():
                attrs[f"hcorr_model_cv_rms_anchored_{k}"] = float(v)
            attrs["hcorr_model_anchored"] = int(m.anchored)
            attrs["hcorr_model_fit_rms"] = float(m.fit_rms)
            attrs["hcorr_model_n_fit"] = int(m.n_fit)
            attrs["hcorr_model_cv_blocks"] = int(m.cv_blocks)
            attrs["hcorr_model_cv_block_hours"] = float(m.cv_block_hours)
            attrs["hcorr_model_schuler_damping_hours"] = float(m.schuler_damping_hours)
            if m.cv_rms_physics:
                attrs["hcorr_model_cv_rms_physics"] = float(np.nanmin(list(m.cv_rms_physics.values())))
            for k, v in m.cv_rms_physics.items():
                attrs[f"hcorr_model_cv_rms_physics_damping_{k:g}h"] = float(v)
        else:
            attrs["hcorr_model"] = "none"
        ds.attrs = attrs
        return ds

    def rms_by_source(self, reference) -> dict[str, float]:
        """Rms of ``dh − reference`` by source (e.g. against simulator truth), degrees.

        Parameters
        ----------
        reference : array-like or xarray.DataArray
            Reference dh per ensemble, degrees (gyro minus accurate).
        """
        ref = np.asarray(reference, float)
        d = wrap_deg(self.dh.values - ref)
        s = self.source.values
        out = {}
        for name, flag in (("attitude", 0), ("interpolated", 1), ("model", 2)):
            sel = (s == flag) & np.isfinite(d)
            out[name] = float(np.sqrt(np.mean(d[sel] ** 2))) if sel.any() else float("nan")
        return out

    def summary(self) -> str:
        """Text summary: input, QC, counts by source, and the gap-filling model."""
        n = self.dh.size
        th = self.thresholds
        lines = [
            "Heading correction dh = gyro - accurate heading (applied as CCW rotation e^{+i dh})",
            f"  input: {self.input} (QC {self.qc}); {n} ensembles",
            f"  attitude     {self.n_attitude:7d} ({100 * self.n_attitude / max(n, 1):5.1f} %)",
            f"  interpolated {self.n_interpolated:7d} ({100 * self.n_interpolated / max(n, 1):5.1f} %)"
            f"  gaps <= {th.get('interp_max_hours', float('nan')):g} h",
            f"  model        {self.n_model:7d} ({100 * self.n_model / max(n, 1):5.1f} %)",
        ]
        if self.n_none:
            lines.append(f"  none         {self.n_none:7d} ({100 * self.n_none / max(n, 1):5.1f} %)")
        if self.qc_counts:
            c = self.qc_counts
            lines.append("  samples: " + ", ".join(f"{k.replace('samples_', '')} {v}" for k, v in c.items()
                                                   if k.startswith("samples")))
            lines.append("  ensembles: " + ", ".join(f"{k.replace('ensembles_', '')} {v}" for k, v in c.items()
                                                     if k.startswith("ensembles")))
        sel = self.source.values == SOURCE_ATTITUDE
        if sel.any():
            d = self.dh.values[sel]
            line = f"  attitude dh: mean {d.mean():.3f} deg, std {d.std():.3f} deg"
            sd = self.dh_std.values[sel]
            if np.isfinite(sd).any():
                line += f", median ensemble std {np.nanmedian(sd):.3f} deg"
            lines.append(line)
        m = self.model
        if m is not None:
            lines.append(f"  model '{m.name}' ({m.chosen_by}; {m.n_fit} ensembles, fit rms "
                         f"{m.fit_rms:.3f} deg, lag-1 autocorrelation {m.autocorrelation:.2f})")
            for r, c, s in zip(m.regressors, m.coef, m.coef_se):
                lines.append(f"    {r:10s} {c:9.4f} +/- {s:.4f}")
            lines.append(f"  long gaps: model {'+ residual anchored at the gap edges' if m.anchored else 'alone'}")
            lines.append(f"  blocked CV rms, deg ({m.cv_blocks} blocks of {m.cv_block_hours:.3g} h):"
                         "   plain  anchored")
            for k, v in m.cv_rms.items():
                va = m.cv_rms_anchored.get(k, float("nan"))
                mark = ("  <- chosen (anchored)" if m.anchored else "  <- chosen") if k == m.name else ""
                lines.append(f"    {k:26s} {v:7.4f} {va:8.4f}{mark}")
        else:
            lines.append("  model: none (long gaps left without correction)")
        return "\n".join(lines)

    def ens_hcorr_text(self) -> str:
        """CODAS ``cal/rotate/ens_hcorr.asc`` text (method notes §8.5), plus the source flag.

        ``#`` header lines, then one line per ensemble: ``dday mean_hdg last_hdg mean_dh std_dh
        num badflag source`` (decimal day of the ensemble end, days; gyro headings, degrees
        clockwise from north; dh and its std, degrees; accepted samples; badflag 1 where the
        ensemble's own attitude value was not used; source flag 0/1/2), in the UHDAS format
        ``'%10.7f  %7.2f  %7.2f  %5.2f  %3.2f  %5d %5d'`` followed by ``' %2d'``.
        """
        dday = self.dh["dday"].values
        badflag = (self.source.values != SOURCE_ATTITUDE).astype(int)
        head = [
            "# adcpkit heading correction: dh = gyro - accurate heading (degrees)",
            f"# yearbase {self.yearbase}; input {self.input}; qc {self.qc}; "
            f"model {self.model.name if self.model else 'none'}",
            "# source flag: 0 attitude, 1 interpolated, 2 model, -1 none",
            "# dday mean_hdg last_hdg mean_dh std_dh num badflag source",
        ]
        rows = np.column_stack([dday, self.heading_mean.values, self.heading_last.values,
                                self.dh.values, self.dh_std.values])
        fmt = "%10.7f  %7.2f  %7.2f  %5.2f  %3.2f  %5d %5d %2d"
        body = [fmt % (r[0], r[1], r[2], r[3], r[4], n, b, s) for r, n, b, s in
                zip(rows, self.n_samples.values, badflag, self.source.values)]
        return "\n".join(head + body) + "\n"

    def ang_text(self) -> str:
        """CODAS ``cal/rotate/ens_hcorr.ang`` text: ``'%11.7f %7.2f'`` = dday (days), dh (degrees)."""
        dday = self.dh["dday"].values
        return "".join("%11.7f %7.2f\n" % (d, h) for d, h in zip(dday, self.dh.values))


# --------------------------------------------------------------------------------------------
# per-sample dh from the stream, per-ensemble statistics
# --------------------------------------------------------------------------------------------

def _has_stream(cruise: xr.Dataset) -> bool:
    return ("attitude_heading" in cruise and "attitude_gyro_heading" in cruise
            and cruise["attitude_heading"].size > 0)


def _choose_qc(cruise: xr.Dataset, qc: str) -> str:
    if qc != "auto":
        needed = {"ashtech": ("attitude_mrms", "attitude_brms"),
                  "posmv": ("attitude_acc_heading",), "none": ()}
        if qc not in needed:
            raise ValueError(f"qc must be 'auto', 'ashtech', 'posmv' or 'none'; found {qc!r}")
        missing = [v for v in needed[qc] if v not in cruise]
        if missing:
            raise InsufficientDataError(
                f"qc={qc!r} needs the attitude QC variable(s) {missing}, which the cruise lacks; "
                "use qc='auto' or qc='none'")
        return qc
    if "attitude_mrms" in cruise or "attitude_brms" in cruise:
        return "ashtech"
    if "attitude_acc_heading" in cruise or "attitude_gams" in cruise:
        return "posmv"
    return "none"


def _stream_dh(cruise, qc, mrms_max, brms_max, acc_heading_max):
    """Per-sample times (ns), wrapped dh, gyro heading, validity masks and counts."""
    ts = cruise["attitude_time"].values.astype("datetime64[ns]").astype(np.int64)
    acc = cruise["attitude_heading"].values.astype(np.float64)
    gyr = cruise["attitude_gyro_heading"].values.astype(np.float64)
    dh = wrap_deg(gyr - acc)
    finite = np.isfinite(dh)
    zeros = finite & ((acc == 0.0) | _zero_runs(np.where(finite, dh, np.nan)))
    bad_qc = np.zeros(ts.size, bool)
    if qc == "ashtech":
        for name, lim in (("attitude_mrms", mrms_max), ("attitude_brms", brms_max)):
            if name in cruise:
                bad_qc |= cruise[name].values.astype(float) > lim
        if "attitude_reacq" in cruise:
            r = cruise["attitude_reacq"].values.astype(float)
            bad_qc |= np.isfinite(r) & (r != 0)
    elif qc == "posmv":
        if "attitude_acc_heading" in cruise:
            bad_qc |= cruise["attitude_acc_heading"].values.astype(float) > acc_heading_max
        if "attitude_gams" in cruise:
            bad_qc |= cruise["attitude_gams"].values.astype(float) < 0.5
    valid = finite & ~zeros & ~bad_qc
    return ts, dh, gyr, valid, finite, zeros, bad_qc


def _assign(ts, t_start, t_end):
    """Ensemble index of each sample (−1 outside every ensemble)."""
    k = np.searchsorted(t_end, ts, side="left")
    kc = np.minimum(k, t_end.size - 1)
    inside = (k < t_end.size) & (ts > t_start[kc])
    return np.where(inside, kc, -1)


# --------------------------------------------------------------------------------------------
# the model
# --------------------------------------------------------------------------------------------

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


def _design(cruise, heading_deg, tmid_s, lat, lat0, t_mid0, t_half, schuler, harmonics=None):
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


def _solve(A, b):
    """Batched ridge-stabilised solve of A x = b (A: (..., p, p))."""
    p = A.shape[-1]
    scale = np.trace(A, axis1=-2, axis2=-1)[..., None, None] / p
    Ar = A + 1e-10 * scale * np.eye(p)
    return np.linalg.solve(Ar, b[..., None])[..., 0]


def _anchored(t_rows, t_left, r_left, t_right, r_right):
    """Linear interpolation in time between bracketing residuals; hold where one side is NaN."""
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.clip((t_rows - t_left) / (t_right - t_left), 0.0, 1.0)
    out = r_left + f * (r_right - r_left)
    out = np.where(np.isfinite(r_left) & ~np.isfinite(r_right), r_left, out)
    out = np.where(~np.isfinite(r_left) & np.isfinite(r_right), r_right, out)
    return np.where(np.isfinite(out), out, 0.0)


def _fit_models(X, y, w, t, fold, candidates, force, anchor):
    """Blocked CV of each candidate set (plain and anchored); fit of the chosen one.

    X, y, w, t (s), fold are on the covered (attitude) rows, time-ordered. A fold is a
    contiguous run of rows; its "anchored" prediction adds the training residuals at the two
    rows bracketing the fold, interpolated linearly in time (held at the cruise ends).
    """
    idx = {r: i for i, r in enumerate(_ALL_REGRESSORS)}
    new = np.r_[True, fold[1:] != fold[:-1]]
    starts = np.flatnonzero(new)
    ends = np.r_[starts[1:], y.size]  # exclusive
    Xw = X * w[:, None]
    outer = Xw[:, :, None] * X[:, None, :]
    A_f = np.add.reduceat(outer, starts, axis=0)
    b_f = np.add.reduceat(Xw * y[:, None], starts, axis=0)
    A = A_f.sum(0)
    b = b_f.sum(0)
    fold_of_row = np.cumsum(new) - 1
    n_folds = starts.size
    left = starts - 1  # training row before the fold (−1: none)
    right = ends  # training row after the fold (n: none)
    has_l, has_r = left >= 0, right < y.size
    li, ri = np.maximum(left, 0), np.minimum(right, y.size - 1)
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
        pred = np.einsum("ij,ij->i", X[:, cols], coef[fold_of_row])
        r = y - pred
        cv[name] = float(np.sqrt(np.sum(w * r**2) / np.sum(w)))
        # residuals of each fold's fit at its bracketing training rows
        rl = np.where(has_l, y[li] - np.einsum("ij,ij->i", X[li][:, cols], coef), np.nan)
        rr = np.where(has_r, y[ri] - np.einsum("ij,ij->i", X[ri][:, cols], coef), np.nan)
        fr = fold_of_row
        ra = r - _anchored(t, t[li][fr], rl[fr], t[ri][fr], rr[fr])
        cv_anch[name] = float(np.sqrt(np.sum(w * ra**2) / np.sum(w)))
    if force is None:
        options = [(v, k, False) for k, v in cv.items() if np.isfinite(v) and anchor is not True]
        options += [(v, k, True) for k, v in cv_anch.items() if np.isfinite(v) and anchor is not False]
        if options:
            _, name, anchored = min(options)
        else:
            name, anchored = "constant", bool(anchor is True)
        chosen_by = "cross-validation"
    else:
        name = force
        if anchor == "auto":
            a_, p_ = cv_anch.get(name, np.nan), cv.get(name, np.nan)
            anchored = bool(np.isfinite(a_) and (not np.isfinite(p_) or a_ < p_))
        else:
            anchored = bool(anchor)
        chosen_by = "user"
    cols = [idx[r] for r in MODEL_SETS[name]]
    p = len(cols)
    Ac = A[np.ix_(cols, cols)]
    coef = _solve(Ac, b[cols])
    r = y - X[:, cols] @ coef
    wn = w / w.mean()
    dof = max(y.size - p, 1)
    sigma2 = float(np.sum(wn * r**2) / dof)
    rho = 0.0
    if r.size > 2:
        r0 = r - r.mean()
        den = np.sum(r0**2)
        rho = float(np.sum(r0[1:] * r0[:-1]) / den) if den > 0 else 0.0
    rho_c = min(max(rho, 0.0), 0.999)
    infl = (1 + rho_c) / (1 - rho_c)
    cov = np.linalg.pinv(Ac / w.mean()) * sigma2 * infl
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    fit_rms = float(np.sqrt(np.sum(w * r**2) / np.sum(w)))
    return dict(name=name, chosen_by=chosen_by, coef=coef, se=se, cv=cv, cv_anch=cv_anch,
                fit_rms=fit_rms, rho=rho, cols=cols, anchored=anchored, cov=cov)


def _fit_physics(X, y, w, t, fold, max_step_s, prior_deg=None, with_cov=True, steaming_col=4):
    """The "physics" model on the covered rows: coefficients from first differences, blocked CV.

    X (covered rows, time-ordered) holds the :data:`PHYSICS_SET` columns, the constant first.
    The constant and the slow wander cancel in the differences of consecutive covered rows (at
    most `max_step_s` apart), so the heading, steaming and Schuler coefficients are fitted on
    what changes fast (turns, accelerations, slews) and are not biased by the wander; the
    constant is the weighted mean residual. The CV prediction of a blanked fold is the model
    plus the training residuals at the two bracketing rows interpolated linearly in time (the
    anchoring), as for the anchored variant of the other sets.

    `prior_deg` (one value per non-constant column, NaN: none) caps the sd of a zero-mean
    Gaussian prior on the coefficient; for the four harmonics the sds are chosen below it by
    the evidence (:func:`_evidence_prior`). The rows are weighted by their inverse variance
    (:func:`_difference_weights`), so the prior enters as ``1/prior²``: the heading harmonics
    are identified only at the headings steamed with attitude, and the prior keeps their
    extrapolation to unseen headings within what the data support. `with_cov=False` skips the
    coefficient covariance (NaN), for the damping grid search. `steaming_col` (index among the
    non-constant columns, None: off) is the regressor corrected for its measurement noise.
    """
    m, p = X.shape
    Xd = X[:, 1:]
    ia = np.flatnonzero(np.diff(t) <= max_step_s)  # consecutive rows (ia, ia + 1)
    ib = ia + 1
    D = Xd[ib] - Xd[ia]
    dy = y[ib] - y[ia]
    nan = dict(cv=float("nan"))
    if ib.size < p + 2:
        return nan
    f_hi, f_lo = fold[ib], fold[ia]
    n_folds = int(fold.max()) + 1
    wd = _difference_weights(D, dy)
    Dw = D * wd[:, None]
    A = Dw.T @ D
    b = Dw.T @ dy
    if steaming_col is not None:
        # [DERIVED] errors in variables: the steaming regressor comes from GPS velocities whose
        # noise (SA: ~0.13 m/s per 5-min ensemble, 0.016° of S) is in every difference row,
        # while its signal is in the few rows where the north speed changes; least squares is
        # then diluted by var(signal)/(var(signal) + var(noise)) (0.85–0.9, the factor fitted
        # 0.22–0.28 for 0.3). Corrected least squares (Fuller 1987, §1.2) removes the noise
        # variance, estimated robustly from all rows (most are quiet), from the normal matrix.
        g = D[:, steaming_col] ** 2
        noise_var = float(np.median(g)) / 0.4549
        A[steaming_col, steaming_col] -= min(float(np.sum(wd)) * noise_var,
                                             0.5 * A[steaming_col, steaming_col])
    prior_prec = np.zeros(p - 1)
    if prior_deg is not None:
        # weights are 1/variance (deg^-2), so the prior enters as 1/prior²
        pr = np.asarray(prior_deg, float)
        pr = _evidence_prior(A, b, wd, D, dy, pr)
        prior_prec = np.where(np.isfinite(pr), 1.0 / np.where(np.isfinite(pr), pr, 1.0) ** 2, 0.0)
        A = A + np.diag(prior_prec)
    A_f = np.zeros((n_folds, p - 1, p - 1))
    b_f = np.zeros((n_folds, p - 1))
    # a difference row is left out with the fold of either of its two ends
    bounds = np.searchsorted(f_hi, np.arange(n_folds + 1))  # f_hi is non-decreasing
    for f in np.flatnonzero(np.diff(bounds) > 0):
        sl = slice(bounds[f], bounds[f + 1])
        A_f[f] = Dw[sl].T @ D[sl]
        b_f[f] = Dw[sl].T @ dy[sl]
    for r in np.flatnonzero(f_lo != f_hi):
        A_f[f_lo[r]] += np.outer(Dw[r], D[r])
        b_f[f_lo[r]] += Dw[r] * dy[r]
    new = np.r_[True, fold[1:] != fold[:-1]]
    starts = np.flatnonzero(new)
    ends = np.r_[starts[1:], m]
    if starts.size >= 2:
        present = fold[starts]
        coef_f = _solve(A[None] - A_f[present], b[None] - b_f[present])  # (folds, p-1)
        fold_of_row = np.cumsum(new) - 1
        pred = np.einsum("ij,ij->i", Xd, coef_f[fold_of_row])
        r = y - pred
        left, right = starts - 1, ends
        has_l, has_r = left >= 0, right < m
        li, ri = np.maximum(left, 0), np.minimum(right, m - 1)
        rl = np.where(has_l, y[li] - np.einsum("ij,ij->i", Xd[li], coef_f), np.nan)
        rr = np.where(has_r, y[ri] - np.einsum("ij,ij->i", Xd[ri], coef_f), np.nan)
        fr = fold_of_row
        ra = r - _anchored(t, t[li][fr], rl[fr], t[ri][fr], rr[fr])
        cv = float(np.sqrt(np.sum(w * ra**2) / np.sum(w)))
    else:
        cv = float("nan")
    beta = _solve(A, b)
    rd = dy - D @ beta
    rho = 0.0
    if rd.size > 2:
        r0 = rd - rd.mean()
        den = np.sum(r0**2)
        rho = float(np.sum(r0[1:] * r0[:-1]) / den) if den > 0 else 0.0
    rho_c = min(max(rho, 0.0), 0.999)
    # [DERIVED] Coefficient covariance, robust to the unequal errors of the rows: the few rows
    # that identify the coefficients (slews, turns, speed changes) are also where the dynamic
    # regressors err most, so the textbook (DᵀWD)⁻¹σ² is too small (Monte Carlo: 2× on the
    # fill). Sandwich ``A⁻¹(Σ w²ẽ²DᵢDᵢᵀ + P)A⁻¹`` with leverage-corrected residuals
    # ``ẽ = e/(1 − hᵢᵢ)`` (HC3) and the shrinkage bias ``A⁻¹Pβ`` of the prior precision P,
    # its second moment taken as ``P(P⁻¹ + β̂β̂ᵀ)P`` (with correct weights, Gaussian errors and
    # β drawn from the prior the first part alone gives the posterior covariance A⁻¹; the
    # evidence-chosen prior can be tighter than the harmonic the data hold, hence β̂β̂ᵀ),
    # inflated for lag-1 autocorrelation of the differenced residuals.
    A_inv = np.linalg.pinv(A)
    if with_cov:
        lev = np.clip(wd * np.sum((D @ A_inv) * D, axis=1), 0.0, 0.99)
        et = wd * rd / (1.0 - lev)
        P = np.diag(prior_prec)
        Pb = P @ beta
        meat = (D * et[:, None] ** 2).T @ D + P + np.outer(Pb, Pb)
        cov_d = A_inv @ meat @ A_inv * (1 + rho_c) / (1 - rho_c) * PHYSICS_COV_INFLATION
    else:
        cov_d = np.full((p - 1, p - 1), np.nan)
    resid = y - Xd @ beta
    c0 = float(np.sum(w * resid) / np.sum(w))
    r_all = resid - c0
    fit_rms = float(np.sqrt(np.sum(w * r_all**2) / np.sum(w)))
    r0 = r_all - r_all.mean()
    den = np.sum(r0**2)
    rho_r = float(np.sum(r0[1:] * r0[:-1]) / den) if den > 0 and m > 2 else 0.0
    rc = min(max(rho_r, 0.0), 0.999)
    n_eff = max(m * (1 - rc) / (1 + rc), 1.0)
    cov = np.zeros((p, p))
    cov[0, 0] = float(np.sum(w * r_all**2) / np.sum(w)) / n_eff
    cov[1:, 1:] = cov_d
    return dict(cv=cv, coef=np.r_[c0, beta], cov=cov, se=np.sqrt(np.clip(np.diag(cov), 0, None)),
                rho=rho_r, fit_rms=fit_rms,
                # Gaussian −2 log-likelihood of the differenced rows (their variance is estimated
                # for each damping, so the plain sum of squares would not compare)
                rss=float(np.sum(wd * rd**2) - np.sum(np.log(wd))))


#: Prior sd values tried for each heading-harmonic pair of the physics model (type-II
#: maximum likelihood, :func:`_evidence_prior`), degrees; capped at :data:`HARMONIC_PRIOR_DEG`.
HARMONIC_PRIOR_GRID_DEG = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0)

#: [ASSUMPTION] The prior sd of the second heading harmonic is at most this fraction of the
#: first's: a heading-dependent gyro error is a smooth function of heading (a Sobolev-type
#: prior, coefficient sd falling as 1/m). Over the half circle of headings a ±90° station slew
#: pattern sees, cos h and cos 2h differ only in curvature and the evidence alone cannot tell
#: them apart: without this order the 10-h/four-turn Monte Carlo gap is 0.151° rms instead of
#: 0.136° (0.34° instead of 0.21° on its worst-covered seed). A gyro whose second harmonic is
#: larger than its first is fitted with a prior that is too tight for it (docs/calibration.md).
HARMONIC_PRIOR_DECAY = 0.5


def _evidence_prior(A, b, wd, D, dy, prior_max):
    """Prior sd of the first and of the second heading harmonics by type-II maximum likelihood.

    [DERIVED] ``log p(dy | τ₁, τ₂)`` of the weighted differenced regression with zero-mean
    Gaussian priors of sd τ₁ on (a₁, b₁) and τ₂ on (a₂, b₂) and flat priors on the rest:
    ``−½(rᵀWr + βᵀPβ) − ½ log|A + P| + ½ log|P|``, maximised over
    :data:`HARMONIC_PRIOR_GRID_DEG` (capped at `prior_max`) with ``τ₂ ≤``
    :data:`HARMONIC_PRIOR_DECAY` ``·τ₁``. Over a half circle of headings
    cos h and cos 2h differ only in curvature, so the data leave one combination of (b₁, b₂)
    nearly free; a fixed loose prior lets noise set it, and with it the reciprocal heading
    (``f(h + 180°) − f(h) = −2(a₁ sin h + b₁ cos h)``). The evidence lets the data say how
    large each harmonic pair is.
    """
    pr = np.asarray(prior_max, float)
    has = np.isfinite(pr)
    if has.sum() != 4:
        return pr
    idx = np.flatnonzero(has)
    best, out = -np.inf, pr
    cap = float(np.nanmax(pr))
    grid = [g for g in HARMONIC_PRIOR_GRID_DEG if g <= cap + 1e-12] or [cap]
    yy = float(np.sum(wd * dy**2))
    pairs = [(t1, t2) for t1 in grid for t2 in grid if t2 <= HARMONIC_PRIOR_DECAY * t1 + 1e-12]
    for t1, t2 in pairs or [(cap, cap)]:
        sd = pr.copy()
        sd[idx[:2]], sd[idx[2:]] = t1, t2
        P = np.where(has, 1.0 / np.where(has, sd, 1.0) ** 2, 0.0)
        Ap = A + np.diag(P)
        sign, logdet = np.linalg.slogdet(Ap)
        if sign <= 0:
            continue
        beta = np.linalg.solve(Ap, b)
        # rᵀWr from the normal equations (A is DᵀWD, with the errors-in-variables correction;
        # b is DᵀW dy)
        quad = yy - 2.0 * float(beta @ b) + float(beta @ A @ beta) + float(np.sum(P * beta**2))
        ev = -0.5 * quad - 0.5 * logdet + 0.5 * float(np.sum(np.log(P[has])))
        if ev > best:
            best, out = ev, sd
    return out


def _difference_weights(D, dy):
    """Inverse-variance weights of the differenced rows of the physics fit, deg⁻².

    One variance for every row: the robust (median-based) variance of the residuals of an
    unweighted least-squares fit, so that a Gaussian prior in degrees enters the normal
    equations on the same scale (``1/prior²``) and large transients do not inflate it.
    [ASSUMPTION] Rows are not weighted by how much the ship accelerated: the rows where the
    speed changes are the ones that identify the steaming and Schuler coefficients
    (down-weighting them biased the steaming factor low by ~30 % in the Monte Carlo).
    """
    m = dy.size
    beta = _solve(D.T @ D, D.T @ dy)
    e2 = (dy - D @ beta) ** 2
    s0 = max(float(np.median(e2)) / 0.4549 if m else 1.0, 1e-8)
    return np.full(m, 1.0 / s0)


def _semivariogram(t, r, step_s):
    """Empirical semivariogram of residuals `r` at times `t` (s): (lags s, γ deg²)."""
    if r.size < 3 or not np.isfinite(step_s) or step_s <= 0:
        return np.array([0.0, 1.0]), np.zeros(2) + (np.var(r) if r.size else 0.0)
    k = np.floor((t - t[0]) / step_s).astype(np.int64)
    nb = int(k[-1]) + 1
    cnt = np.bincount(k, minlength=nb)
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.bincount(k, weights=r, minlength=nb) / cnt
    lags = np.unique(np.round(np.geomspace(1, max(nb // 2, 2), 40)).astype(np.int64))
    lag_s, gam = [], []
    for L in lags:
        d = v[L:] - v[:-L]
        d = d[np.isfinite(d)]
        if d.size >= 10:
            lag_s.append(L * step_s)
            # robust: median of d² over its Gaussian value 0.455 σ² (turn/slew outliers)
            gam.append(0.5 * float(np.median(d**2)) / 0.4549)
    sill = float(np.mean((r - r.mean()) ** 2))
    if not lag_s:
        return np.array([0.0, step_s]), np.array([sill, sill])
    gam = np.maximum.accumulate(np.asarray(gam))  # non-decreasing: never less error further away
    return np.asarray(lag_s), gam


def _fill_variance(t, tl, tr, x, xl, xr, g, cov, anch, plain_var):
    """Error variance of fills at times `t` between covered edges `tl`, `tr` (NaN: none), deg²."""
    has_l, has_r = np.isfinite(tl), np.isfinite(tr)
    dl = np.where(has_l, t - tl, 0.0)
    dr = np.where(has_r, tr - t, 0.0)
    both = has_l & has_r
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(both, dl / np.where(both, dl + dr, 1.0), np.where(has_l, 0.0, 1.0))
    var = np.where(both, 2 * (1 - f) * g(dl) + 2 * f * g(dr) - 2 * f * (1 - f) * g(dl + dr),
                   2 * g(np.where(has_l, dl, dr)))
    var = np.where(anch, var, plain_var)
    if x is not None and cov is not None:
        dx = x - ((1 - f)[:, None] * np.nan_to_num(xl) + f[:, None] * np.nan_to_num(xr))
        dx = np.where(np.asarray(anch)[..., None], dx, x)
        var = var + np.einsum("ij,jk,ik->i", dx, cov, dx)
    return np.clip(var, 0, None)


def dh_uncertainty(tmid_s, source, ok, resid, X_rows, cov, anchored, attitude_se, *,
                   step_s):
    """Standard uncertainty of a heading correction per ensemble, degrees.

    Parameters
    ----------
    tmid_s : array
        Ensemble mid times, s.
    source : array of int
        Source flags (0 attitude, 1 interpolated, 2 model, −1 none), dimensionless.
    ok : array of bool
        Ensembles whose own attitude value is used (the covered rows).
    resid : array
        ``dh − model`` on the covered rows (in time order), degrees.
    X_rows : array (n_ens, p) or None
        The model's regressors at every ensemble (None: no model), units of the regressors.
    cov : array (p, p) or None
        Covariance of the model coefficients, degrees² per unit².
    anchored : bool
        Whether model-filled ensembles add the edge residuals interpolated in time (source 2);
        interpolated ensembles (source 1) always do.
    attitude_se : array
        Uncertainty of the attitude ensembles' own value, degrees (NaN where unknown).
    step_s : float, keyword-only
        Grid step for the semivariogram (the typical ensemble length), s.

    Returns
    -------
    numpy.ndarray
        Per-ensemble uncertainty, degrees. [DERIVED] For a fill ``model + (1−f)·r_L + f·r_R``
        between covered edges at distances d_L, d_R (f = d_L/(d_L + d_R)) the error variance is
        the kriging variance of linear interpolation ``2(1−f)γ(d_L) + 2fγ(d_R) −
        2f(1−f)γ(d_L + d_R)`` with γ the empirical semivariogram of the residual, plus
        ``Δxᵀ C Δx`` with ``Δx = x − (1−f)x_L − f·x_R`` (the part of the model not cancelled by
        the anchoring); held at one edge (cruise ends) it is ``2γ(d) + Δxᵀ C Δx`` with
        ``Δx = x − x_edge``; without anchoring ``mean(r²) + xᵀ C x``.
    """
    out = np.where(ok, attitude_se, np.nan)
    fill = (source == SOURCE_INTERPOLATED) | (source == SOURCE_MODEL)
    if not fill.any() or not ok.any():
        return out
    tc = tmid_s[ok]
    lag_s, gam = _semivariogram(tc, resid, step_s)

    def g(d):
        return np.interp(d, np.r_[0.0, lag_s], np.r_[gam[0], gam])

    cov_idx = np.flatnonzero(ok)
    pos = np.searchsorted(tc, tmid_s)  # first covered row at or after each ensemble
    li = np.clip(pos - 1, 0, cov_idx.size - 1)
    ri = np.clip(pos, 0, cov_idx.size - 1)
    tl = np.where(pos - 1 >= 0, tc[li], np.nan)
    tr = np.where(pos < cov_idx.size, tc[ri], np.nan)
    anch = (source == SOURCE_INTERPOLATED) | ((source == SOURCE_MODEL) & bool(anchored))
    xl = X_rows[cov_idx[li]] if X_rows is not None else None
    xr_ = X_rows[cov_idx[ri]] if X_rows is not None else None
    var = _fill_variance(tmid_s, tl, tr, X_rows, xl, xr_, g, cov, anch, float(np.mean(resid**2)))
    out = np.where(fill, np.sqrt(np.clip(var, 0, None)), out)
    return out


# --------------------------------------------------------------------------------------------
# main entry point
# --------------------------------------------------------------------------------------------

def heading_correction(
    cruise: xr.Dataset,
    *,
    source: Literal["auto", "stream", "ensemble"] = "auto",
    qc: Literal["auto", "ashtech", "posmv", "none"] = "auto",
    mrms_max: float = 0.015,
    brms_max: float = 0.2,
    acc_heading_max: float = 0.02,
    despike_window: int = 301,
    despike_tol_deg: float = 1.0,
    min_valid_fraction: float = 0.5,
    min_samples: int = 2,
    max_std_deg: float = 2.0,
    ens_despike_window: int = 5,
    ens_despike_tol_deg: float = 0.5,
    ens_max_turn_deg: float | None = 20.0,
    interp_max_hours: float = 1.0,
    interp_residual: bool = True,
    model: Literal["auto", "none", "constant", "harmonic", "harmonic+steaming", "full",
                   "harmonic+steaming+schuler", "full+schuler", "physics"] = "auto",
    anchor: bool | Literal["auto"] = "auto",
    cv_block_hours: float = 24.0,
    schuler_period_s: float = 5063.0,
    schuler_damping_hours: float = 1.5,
    schuler_damping_grid_hours: tuple[float, ...] = SCHULER_DAMPING_GRID_HOURS,
    min_attitude_fraction: float = 0.2,
) -> HeadingCorrection:
    """Heading correction ``dh = gyro − accurate heading`` per ensemble (method notes §3).

    The result is applied as the counter-clockwise rotation ``e^{+i·dh}`` of the velocities
    (heading used = gyro − dh). The input is not modified.

    Parameters
    ----------
    cruise : xarray.Dataset
        Cruise Dataset (docs/data-model.md). Uses the attitude stream on ``attitude_time``
        (``attitude_heading``, ``attitude_gyro_heading`` and QC fields, degrees clockwise from
        north) when present, else ensemble-level ``heading_attitude`` and ``heading`` (degrees
        clockwise from north); ``time``, ``time_start``, ``heading``, ``lon``, ``lat`` for the
        gap-filling model.
    source : {"auto", "stream", "ensemble"}, keyword-only
        Where dh comes from: the raw stream (per-sample dh, preferred by "auto") or the
        ensemble means (``heading − heading_attitude``).
    qc : {"auto", "ashtech", "posmv", "none"}, keyword-only
        Attitude QC; "auto" picks it from the QC fields present.
    mrms_max : float, keyword-only
        Ashtech phase-measurement rms above which a sample is masked, m (UHDAS 0.015).
    brms_max : float, keyword-only
        Ashtech baseline rms above which a sample is masked, m (UHDAS 0.2). Samples with
        ``attitude_reacq`` = 1 are masked too.
    acc_heading_max : float, keyword-only
        POSMV heading accuracy above which a sample is masked, degrees (UHDAS 0.02); samples with
        ``attitude_gams`` < 0.5 are masked too.
    despike_window : int, keyword-only
        Running-median window over the QC-passing samples, samples (pycurrents ``Hcorr`` 301).
    despike_tol_deg : float, keyword-only
        Samples with ``|dh − running median| >= despike_tol_deg`` are masked, degrees (1).
    min_valid_fraction : float, keyword-only
        An ensemble needs at least this fraction of its expected samples (ensemble length ×
        stream rate) accepted, dimensionless (0.5; UHDAS uses 0.2).
    min_samples : int, keyword-only
        Absolute minimum of accepted samples per ensemble (replaces the UHDAS ``n > 20``, which
        low-rate stored streams cannot meet), samples.
    max_std_deg : float, keyword-only
        Ensembles whose sample std of dh is not below this are rejected, degrees (UHDAS 2).
    ens_despike_window : int, keyword-only
        Running-median window over the accepted ensembles for the ensemble-level despike,
        ensembles (odd; 5).
    ens_despike_tol_deg : float, keyword-only
        Ensembles whose dh differs from that running median by more than this are rejected,
        degrees (0.5). Catches ensemble-mean mismatches when the heading slews while attitude
        samples are missing.
    ens_max_turn_deg : float or None, keyword-only
        Ensemble-level input only: reject ensembles whose gyro heading turns by more than this
        within the ensemble (estimated as half the change between the neighbouring ensemble
        means), degrees (20; None disables). There the gyro mean over all pings and the
        attitude mean over the valid samples may cover different parts of the turn; the stream
        input computes dh per sample and needs no such screen.
    interp_max_hours : float, keyword-only
        Gaps up to this length are filled by linear interpolation in time, hours (1.0).
    interp_residual : bool, keyword-only
        If True (default), short gaps interpolate the residual ``dh − model`` and add the model
        back, so that what the model explains (Schuler oscillation, heading harmonics) is not
        smeared by the interpolation; with a constant model this is plain linear interpolation.
        False interpolates dh itself (UHDAS ``patch_hcorr``).
    model : {"auto", "none", "physics", or a key of MODEL_SETS}, keyword-only
        Gyro-error model for longer gaps and for the ends: "auto" picks, by blocked
        cross-validation, between the sets of :data:`MODEL_SETS` and the "physics" model
        (:data:`PHYSICS_SET`: heading harmonics, steaming error, Schuler response with fitted
        damping, fitted on first differences, wander anchored at the gap edges; preferred
        unless another set's CV rms is lower by more than :data:`PHYSICS_PREFERENCE`); a name
        forces it; "none" leaves those ensembles without a correction (dh NaN, source −1).
    anchor : bool or "auto", keyword-only
        Fill long gaps with the model plus the fit residuals at the gap edges interpolated
        linearly in time (True), with the model alone (False), or whichever has the lower
        blocked CV rms ("auto"). Source flag 2 either way.
    cv_block_hours : float, keyword-only
        Cross-validation block length, hours (24: whole days); shortened to a fifth of the
        covered span when that holds fewer than five blocks.
    schuler_period_s : float, keyword-only
        Schuler period of the ``schuler`` regressor, s (5063 s = 84.4 min).
    schuler_damping_hours : float, keyword-only
        e-folding damping time of the ``schuler`` regressor of the :data:`MODEL_SETS`, hours
        (1.5).
    schuler_damping_grid_hours : tuple of float, keyword-only
        Damping times tried for the "physics" model, hours (:data:`SCHULER_DAMPING_GRID_HOURS`);
        the one with the least-squares best differenced fit is used.
    min_attitude_fraction : float, keyword-only
        Warn (:class:`~adcpkit.exceptions.CalibrationQualityWarning`) when fewer than this
        fraction of the ensembles have an attitude value, dimensionless.

    Returns
    -------
    HeadingCorrection
        Per-ensemble dh, source flag, std, sample count, uncertainty ``dh_se``
        (:func:`dh_uncertainty`), the model and the thresholds.

    Raises
    ------
    adcpkit.exceptions.InsufficientDataError
        If there is no accurate heading at all (no stream and ``heading_attitude`` absent or all
        NaN, or nothing passes QC): callers should fall back to a gyro-only calibration rather
        than invent a correction.
    ValueError
        For invalid options.

    Warns
    -----
    adcpkit.exceptions.CalibrationQualityWarning
        When acquisition-system zeros were found (treated as missing) or when the attitude
        covers less than `min_attitude_fraction` of the ensembles.
    """
    if source not in ("auto", "stream", "ensemble"):
        raise ValueError(f"source must be 'auto', 'stream' or 'ensemble'; found {source!r}")
    if model not in ("auto", "none", "physics", *MODEL_SETS):
        raise ValueError(f"model must be 'auto', 'none' or one of {list(MODEL_SETS)}; found {model!r}")
    if anchor not in ("auto", True, False):
        raise ValueError(f"anchor must be True, False or 'auto'; found {anchor!r}")
    if not 0.0 <= min_valid_fraction <= 1.0:
        raise ValueError(f"min_valid_fraction must be within [0, 1]; found {min_valid_fraction!r}")
    if int(despike_window) < 1 or int(ens_despike_window) < 1:
        raise ValueError("despike_window and ens_despike_window must be positive; found "
                         f"{despike_window!r} and {ens_despike_window!r}")
    thresholds = dict(
        source=source, mrms_max=float(mrms_max), brms_max=float(brms_max),
        acc_heading_max=float(acc_heading_max), despike_window=int(despike_window),
        despike_tol_deg=float(despike_tol_deg), min_valid_fraction=float(min_valid_fraction),
        min_samples=int(min_samples), max_std_deg=float(max_std_deg),
        ens_despike_window=int(ens_despike_window), ens_despike_tol_deg=float(ens_despike_tol_deg),
        ens_max_turn_deg=float("nan") if ens_max_turn_deg is None else float(ens_max_turn_deg),
        interp_max_hours=float(interp_max_hours), interp_residual=bool(interp_residual),
        anchor=str(anchor), model=model, cv_block_hours=float(cv_block_hours),
        min_attitude_fraction=float(min_attitude_fraction),
        schuler_period_s=float(schuler_period_s), schuler_damping_hours=float(schuler_damping_hours),
        schuler_damping_grid_hours=" ".join(f"{float(d):g}" for d in schuler_damping_grid_hours),
    )

    t_end = cruise["time"].values.astype("datetime64[ns]").astype(np.int64)
    t_start = cruise["time_start"].values.astype("datetime64[ns]").astype(np.int64)
    n_ens = t_end.size
    heading = cruise["heading"].values.astype(np.float64) % 360.0
    yearbase = int(cruise.attrs.get("yearbase", 1970))

    have_stream = _has_stream(cruise)
    have_ens = "heading_attitude" in cruise and bool(np.isfinite(cruise["heading_attitude"].values).any())
    if source == "stream" and not have_stream:
        raise InsufficientDataError("no accurate heading: source='stream' but the cruise has no "
                                    "attitude stream (attitude_heading, attitude_gyro_heading); "
                                    "use source='auto' or fall back to a gyro-only calibration")
    if source == "ensemble" and not have_ens:
        raise InsufficientDataError("no accurate heading: source='ensemble' but heading_attitude is "
                                    "absent or all NaN; fall back to a gyro-only calibration")
    if not have_stream and not have_ens:
        raise InsufficientDataError(
            "no accurate heading at all: the cruise has no attitude stream and heading_attitude "
            "is absent or all NaN; fall back to a gyro-only calibration (do not invent a "
            "heading correction)")

    counts: dict[str, int] = {}
    heading_last = heading.copy()
    kk = samp_t = samp_h = None  # accepted stream samples: ensemble, time (s), gyro heading
    use_stream = have_stream and source in ("auto", "stream")
    qc_used = "none"
    dh_meas = np.full(n_ens, np.nan)
    ok = np.zeros(n_ens, bool)
    std = np.full(n_ens, np.nan)
    nacc = np.zeros(n_ens, np.int64)
    ref = 0.0
    n_zero = 0
    if use_stream:
        qc_used = _choose_qc(cruise, qc)
        (ts, dh_s, gyr, valid, finite, zeros, bad_qc) = _stream_dh(
            cruise, qc_used, mrms_max, brms_max, acc_heading_max)
        k = _assign(ts, t_start, t_end)
        inside = k >= 0
        n_zero = int(np.sum(zeros & inside))
        # last gyro sample of each ensemble
        last = np.searchsorted(ts, t_end, side="right") - 1
        has_last = (last >= 0) & (ts[np.maximum(last, 0)] > t_start) & np.isfinite(gyr[np.maximum(last, 0)])
        heading_last = np.where(has_last, gyr[np.maximum(last, 0)] % 360.0, heading)
        sel = valid & inside
        counts.update(samples_in_ensembles=int(inside.sum()),
                      samples_qc_rejected=int((bad_qc & finite & inside).sum()),
                      samples_zero=n_zero)
        if sel.any():
            ref = _circular_mean_deg(dh_s[sel])
            d = wrap_deg(dh_s[sel] - ref)
            kk = k[sel]
            # running-median despike over the QC-passing samples
            med = median_filter(d, size=int(despike_window), mode="nearest")
            spike = np.abs(d - med) >= despike_tol_deg
            counts["samples_despiked"] = int(spike.sum())
            d, kk = d[~spike], kk[~spike]
            samp_t = ts[sel][~spike] / 1e9
            samp_h = gyr[sel][~spike] % 360.0
            n = np.bincount(kk, minlength=n_ens)
            s1 = np.bincount(kk, weights=d, minlength=n_ens)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = s1 / n
                s2 = np.bincount(kk, weights=(d - mean[kk]) ** 2, minlength=n_ens)
                std = np.sqrt(s2 / n)
            dh_meas = mean
            # acceptance
            interval = float(np.median(np.diff(ts))) if ts.size > 1 else np.inf
            expected = (t_end - t_start) / interval
            need = np.maximum(np.ceil(min_valid_fraction * expected - 1e-9), max(int(min_samples), 1))
            enough = n >= need
            steady = std < max_std_deg
            ok = (n > 0) & enough & steady
            nacc = n
            counts.update(ensembles_with_samples=int((n > 0).sum()),
                          ensembles_too_few=int(((n > 0) & ~enough).sum()),
                          ensembles_std=int(((n > 0) & enough & ~steady).sum()))
        if not ok.any() and source == "auto" and have_ens:
            use_stream = False  # nothing usable in the stream: fall back to the ensemble means
            std[:] = np.nan
            nacc[:] = 0
            heading_last = heading.copy()
            dh_meas = np.full(n_ens, np.nan)
    if not use_stream:
        qc_used = "none"
        ha = cruise["heading_attitude"].values.astype(np.float64)
        zero_ha = ha == 0.0
        dh_e = wrap_deg(heading - ha)
        zero_dh = _zero_runs(np.where(np.isfinite(dh_e), dh_e, np.nan))
        miss = zero_ha | zero_dh
        n_zero = int(miss.sum())
        counts.update(ensembles_zero=n_zero)
        dh_e[miss] = np.nan
        okk = np.isfinite(dh_e)
        if okk.any():
            ref = _circular_mean_deg(dh_e[okk])
        dh_meas = wrap_deg(dh_e - ref)
        ok = okk.copy()
        # heading change across the ensemble, from the neighbouring ensemble means: where the
        # ship turns, the gyro mean (all pings) and the attitude mean (valid samples only)
        # average over different parts of the turn
        if ens_max_turn_deg is not None and n_ens >= 2:
            hp = np.r_[heading[0], heading[:-1]]
            hn = np.r_[heading[1:], heading[-1]]
            span = np.r_[1.0, np.full(max(n_ens - 2, 0), 2.0), 1.0][:n_ens]
            turn = np.abs(wrap_deg(hn - hp)) / span
            turning = ok & (turn > ens_max_turn_deg)
            ok &= ~turning
            counts["ensembles_turning"] = int(turning.sum())
        std = np.full(n_ens, np.nan)
        nacc = np.zeros(n_ens, np.int64)
    if n_zero:
        warnings.warn(f"{n_zero} attitude value(s) were exact zeros (accurate heading 0.0 or dh 0.0 "
                      "in a run), as acquisition systems write in gaps; treated as missing",
                      CalibrationQualityWarning, stacklevel=2)

    # ensemble-level despike: running median of neighbouring accepted ensembles
    n_ens_spike = 0
    if ok.sum() >= 3 and ens_despike_window > 1:
        idx_ok = np.flatnonzero(ok)
        m = dh_meas[idx_ok]
        med = median_filter(m, size=int(ens_despike_window), mode="nearest")
        spike = np.abs(m - med) > ens_despike_tol_deg
        ok[idx_ok[spike]] = False
        n_ens_spike = int(spike.sum())
    counts["ensembles_despiked"] = n_ens_spike
    if not ok.any():
        raise InsufficientDataError(
            "no accurate heading: no ensemble has an acceptable attitude dh after QC "
            f"(input {'stream' if use_stream else 'ensemble'}, qc {qc_used}); fall back to a "
            "gyro-only calibration")
    frac = ok.mean()
    if frac < min_attitude_fraction:
        warnings.warn(f"attitude heading covers only {frac:.1%} of the ensembles (fewer than "
                      f"{min_attitude_fraction:.0%}); most of dh comes from gap filling",
                      CalibrationQualityWarning, stacklevel=2)

    # ---------------------------------------------------------------- gap filling
    rel = np.where(ok, dh_meas, np.nan)  # relative to ref
    src = np.where(ok, SOURCE_ATTITUDE, SOURCE_NONE).astype(np.int8)
    tmid = 0.5 * (t_start + t_end) / 1e9  # ensemble mid time, s since 1970
    idx = np.arange(n_ens)
    prev = np.maximum.accumulate(np.where(ok, idx, -1))
    nxt = np.minimum.accumulate(np.where(ok, idx, n_ens)[::-1])[::-1]
    both = ~ok & (prev >= 0) & (nxt < n_ens)
    gap_ns = np.where(both, t_start[np.minimum(nxt, n_ens - 1)] - t_end[np.maximum(prev, 0)], np.inf)
    interp = both & (gap_ns <= interp_max_hours * 3600e9)

    # the gyro-error model, fitted on the attitude ensembles
    out_model = None
    pred_rel = np.full(n_ens, np.nan)
    if model != "none":
        lat = cruise["lat"].values.astype(np.float64)
        okf = ok & np.isfinite(lat)
        lat0 = float(np.mean(lat[okf])) if okf.any() else 0.0
        t_mid0 = 0.5 * (tmid[0] + tmid[-1])
        t_half = max(0.5 * (tmid[-1] - tmid[0]), 1.0)
        # regressors averaged over the same accepted samples as each covered ensemble's dh
        # (the ensemble interval elsewhere)
        if use_stream and kk is not None and kk.size:
            keep = ok[kk]
            s_harm = (samp_t[keep], kk[keep], samp_h[keep], n_ens)
            s_sch = (samp_t[keep], kk[keep], t_start / 1e9, t_end / 1e9)
        else:
            s_harm = s_sch = None
        forcing = schuler_forcing(cruise, 60.0)
        sch = (np.zeros(n_ens) if forcing is None else
               schuler_filtered(forcing, schuler_period_s, schuler_damping_hours, s_sch))
        X = _design(cruise, heading, tmid, lat, lat0, t_mid0, t_half, sch,
                    _harmonic_means(heading, s_harm))
        w_all = np.maximum((t_end - t_start) / 1e9, 1e-3)
        span_h = (tmid[ok][-1] - tmid[ok][0]) / 3600.0
        block_h = float(cv_block_hours)
        if span_h < 5 * block_h:
            block_h = max(span_h / 5.0, 1e-3)
        fold = np.floor((tmid[ok] - tmid[ok][0]) / (block_h * 3600.0)).astype(np.int64)
        w = w_all[ok] / np.mean(w_all[ok])
        force = None if model == "auto" else model
        fit = _fit_models(X[ok], rel[ok], w, tmid[ok], fold, list(MODEL_SETS),
                          None if model == "physics" else force, anchor)
        X_used = X[:, fit["cols"]]
        names = MODEL_SETS[fit["name"]]
        damping_used = float(schuler_damping_hours) if "schuler" in names else float("nan")
        # the "physics" model: damping of the Schuler regressor fitted over a grid by blocked CV
        cv_phys: dict[float, float] = {}
        if model == "physics" or (model == "auto" and anchor is not False):
            lengths = (t_end - t_start)[ok] / 1e9
            max_step = max(900.0, 3.0 * float(np.median(lengths)))
            best = None
            prior = (HARMONIC_PRIOR_DEG,) * 4 + (np.nan, np.nan)
            for d in schuler_damping_grid_hours:
                sch_d = (np.zeros(n_ens) if forcing is None else
                         schuler_filtered(forcing, schuler_period_s, float(d), s_sch))
                Xp = np.column_stack([X[:, :6], np.nan_to_num(sch_d, nan=0.0)])
                fp = _fit_physics(Xp[ok], rel[ok], w, tmid[ok], fold, max_step,
                                  prior_deg=prior, with_cov=False)
                cv_phys[float(d)] = fp["cv"]
                # the damping is a fitted parameter: least squares of the differenced fit
                if np.isfinite(fp["cv"]) and (best is None or fp["rss"] < best[2]["rss"]):
                    best = (fp["cv"], float(d), fp, Xp)
            if best is not None:  # the covariance of the chosen damping only
                best = best[:2] + (_fit_physics(best[3][ok], rel[ok], w, tmid[ok], fold, max_step,
                                                prior_deg=prior),) + best[3:]
            chosen_cv = (fit["cv_anch"] if fit["anchored"] else fit["cv"]).get(fit["name"], np.inf)
            if best is not None and (model == "physics" or best[0] < PHYSICS_PREFERENCE * chosen_cv):
                _, damping_used, fp, Xp = best
                fit = dict(fit, name="physics", coef=fp["coef"], se=fp["se"], cov=fp["cov"],
                           anchored=True, fit_rms=fp["fit_rms"], rho=fp["rho"],
                           chosen_by="user" if model == "physics" else "cross-validation")
                X_used = Xp
                names = PHYSICS_SET
        pred_rel = X_used @ fit["coef"]
        coef_abs = np.asarray(fit["coef"], float).copy()
        coef_abs[0] = wrap_deg(coef_abs[0] + ref)  # the constant is fitted relative to ref
        out_model = GyroErrorModel(
            name=fit["name"], regressors=names, coef=coef_abs,
            coef_se=np.asarray(fit["se"], float), cv_rms=fit["cv"],
            cv_rms_anchored=fit["cv_anch"], anchored=fit["anchored"], fit_rms=fit["fit_rms"],
            n_fit=int(ok.sum()), cv_blocks=int(np.unique(fold).size), cv_block_hours=block_h,
            autocorrelation=fit["rho"], chosen_by=fit["chosen_by"],
            schuler_damping_hours=damping_used, cv_rms_physics=cv_phys)
        resid_interp = np.interp(tmid, tmid[ok], rel[ok] - pred_rel[ok])  # held at the ends
        if interp.any():
            base = pred_rel + resid_interp if interp_residual else np.interp(tmid, tmid[ok], rel[ok])
            rel[interp] = base[interp]
            src[interp] = SOURCE_INTERPOLATED
        rest = src == SOURCE_NONE
        fill = pred_rel + resid_interp if out_model.anchored else pred_rel
        rel[rest] = fill[rest]
        src[rest] = SOURCE_MODEL
    elif interp.any():
        rel[interp] = np.interp(tmid[interp], tmid[ok], rel[ok])
        src[interp] = SOURCE_INTERPOLATED

    # ---------------------------------------------------------------- uncertainty
    if use_stream:
        with np.errstate(invalid="ignore", divide="ignore"):
            att_se = np.where(nacc > 1, std / np.sqrt(np.maximum(nacc, 1)), np.nan)
    else:
        dd = np.diff(rel[ok]) if ok.sum() > 2 else np.zeros(1)
        att_se = np.full(n_ens, 1.4826 * float(np.median(np.abs(dd))) / np.sqrt(2.0))
    fin = np.isfinite(att_se) & ok
    att_se = np.where(np.isfinite(att_se), att_se, float(np.median(att_se[fin])) if fin.any() else np.nan)
    lengths_all = (t_end - t_start) / 1e9
    if out_model is not None:
        dh_se = dh_uncertainty(tmid, src, ok, rel[ok] - pred_rel[ok], X_used, fit["cov"],
                               out_model.anchored, att_se, step_s=float(np.median(lengths_all[ok])))
    else:
        dh_se = dh_uncertainty(tmid, src, ok, rel[ok] - np.mean(rel[ok]), None, None, True, att_se,
                               step_s=float(np.median(lengths_all[ok])))

    # ---------------------------------------------------------------- outputs
    dh = wrap_deg(rel + ref)
    dh_measured = np.where(np.isfinite(dh_meas), wrap_deg(dh_meas + ref), np.nan)
    dh_model = wrap_deg(pred_rel + ref)
    name = out_model.name if out_model is not None else "none"
    std = np.where(nacc > 0, std, np.nan)
    coords = {"time": cruise["time"].values}
    dday = (cruise["dday"].values if "dday" in cruise.coords
            else dday_from_time(cruise["time"].values, yearbase))
    coords["dday"] = ("time", dday, {"units": "days",
                                     "long_name": "decimal day of ensemble end since yearbase-01-01 00:00 UTC"})

    def da(values, name, attrs):
        return xr.DataArray(values, dims=("time",), coords=coords, name=name, attrs=attrs)

    conv = ("dh = gyro - accurate heading, applied as counter-clockwise rotation e^{+i dh} "
            "(heading used = gyro - dh)")
    out = HeadingCorrection(
        dh=da(dh, "dh", {"units": "degree", "long_name": "heading correction, gyro minus accurate heading",
                         "comment": conv}),
        source=da(src, "dh_source", {"units": "1", "long_name": "source of the heading correction",
                                     "flag_values": _FLAG_VALUES, "flag_meanings": _FLAG_MEANINGS}),
        dh_std=da(std, "dh_std", {"units": "degree",
                                  "long_name": "standard deviation of accepted per-sample dh in the ensemble"}),
        n_samples=da(nacc.astype(np.int32), "dh_n", {"units": "1",
                                                     "long_name": "accepted attitude samples in the ensemble"}),
        dh_measured=da(dh_measured, "dh_measured",
                       {"units": "degree", "long_name": "ensemble attitude dh before acceptance and gap filling"}),
        dh_model=da(dh_model, "dh_model", {"units": "degree",
                                           "long_name": f"gyro-error model prediction of dh ({name})"}),
        heading_mean=da(heading, "heading", {"units": "degree", "standard_name": "platform_orientation",
                                             "long_name": "gyro heading, ensemble circular mean, clockwise from true north"}),
        heading_last=da(heading_last, "heading_last",
                        {"units": "degree", "standard_name": "platform_orientation",
                         "long_name": "last gyro heading of the ensemble, clockwise from true north"}),
        model=out_model,
        input="stream" if use_stream else "ensemble",
        qc=qc_used,
        thresholds=thresholds,
        n_attitude=int(np.sum(src == SOURCE_ATTITUDE)),
        n_interpolated=int(np.sum(src == SOURCE_INTERPOLATED)),
        n_model=int(np.sum(src == SOURCE_MODEL)),
        n_none=int(np.sum(src == SOURCE_NONE)),
        qc_counts=counts,
        yearbase=yearbase,
        dh_se=da(dh_se, "dh_se", {"units": "degree",
                                  "long_name": "standard uncertainty of the heading correction",
                                  "comment": "attitude: sampling error of the ensemble mean; "
                                             "interpolated/model: expected fill error (residual "
                                             "variogram across the gap + model coefficient covariance)"}),
    )
    return out
