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

Modules, in the order of the method
-----------------------------------
- ``attitude``: the attitude stream — QC per device, acquisition zeros, the sample despike.
- ``ensembles``: per-ensemble dh (stream or ensemble means), acceptance, ensemble despike.
- ``motion_errors``: the steaming error and the Schuler response from the GPS positions.
- ``gyro_model``: regressors, the nested :data:`MODEL_SETS`, blocked-CV choice and fit.
- ``physics``: the "physics" model fitted on first differences, its priors and damping grid.
- ``gaps``: short gaps interpolated, long gaps and the ends filled by the model.
- ``uncertainty``: ``dh_se`` of attitude ensembles and of fills.
- ``result``: :class:`HeadingCorrection`, :class:`GyroErrorModel`, the source flags.
- ``correction``: :func:`heading_correction`, the driver; ``angles``: the wrap, circular mean.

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
Attitude samples and ensembles (``attitude``, ``ensembles``):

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

Gap filling (``gaps``, ``gyro_model``, ``physics``, ``motion_errors``):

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
  the evidence (``physics._evidence_prior``, at most :data:`HARMONIC_PRIOR_DEG`, the second
  pair's at most :data:`HARMONIC_PRIOR_DECAY` of the first's), bound their extrapolation to
  headings never steamed with attitude. Offered to the blocked CV with the other sets.
- [DERIVED] ``model="auto"`` (issue 18 §2, :mod:`~adcpkit.stages.heading.gap_cv`): the
  candidates :data:`AUTO_MODELS` (constant, physics, dynamics, each also "+periodic") are
  refitted without blocks of covered ensembles **shaped like the gaps being filled** (same span
  between covered edges, one-sided where the gap is, the most similar turning first) and fill
  them as a gap is filled; the simplest within one standard error of the paired held-out
  difference of the best is kept. [ASSUMPTION] For speed the held-out refits keep the full
  fit's damping, heading lag, row weights and prior and only downdate the linear normal
  equations; the "+periodic" periods are searched on hourly means, once per group of
  alternating blocks with that group left out.
- [DERIVED] Regressors per ensemble are what its dh averages: means over the ensemble's
  accepted attitude samples (the harmonics of their gyro headings, the Schuler response at
  their times), over the ensemble interval where it has none. The Schuler response starts in
  equilibrium with the first north speed, and a speed or course change inside an ensemble is a
  step at its centroid (``motion_errors.north_path``).
- [ASSUMPTION] Short gaps interpolate the residual ``dh − model`` and add the model back
  (``interp_residual=True``): with a constant model this *is* linear interpolation of dh; with
  the Schuler term it avoids smearing an 84-min oscillation across a 1-h gap.

Uncertainty (``uncertainty``):

- [DERIVED] Per-ensemble uncertainty ``dh_se`` (:func:`dh_uncertainty`): kriging variance of
  the linear interpolation of the model residual across the gap, from its robust empirical
  semivariogram, scaled by the residual step seen across the gap (two covered edges:
  ``(ν₀ + Δ²/2γ(D))/(ν₀ + 1)``, ν₀ = :data:`~adcpkit.stages.heading.uncertainty.EDGE_SCALE_PRIOR_DOF`,
  :func:`~adcpkit.stages.heading.uncertainty.edge_scale`: 1 on average for a stationary
  residual, the step's own error for a gyro restart inside the gap), plus the coefficient
  covariance of the part of the model the anchoring does not cancel (for the physics model a
  robust sandwich covariance with the prior's shrinkage bias, times
  :data:`PHYSICS_COV_INFLATION`), times ``dh_se_scale`` fitted on the held-out blocks of the
  model choice (:func:`~adcpkit.stages.heading.uncertainty.heldout_scale`). The semivariogram
  grows at most linearly with the lag.
- [DERIVED] Attitude ensembles: white + AR(1) (multipath) noise fitted to the semivariogram of
  the per-sample model residuals at lags of 1 s to 1 h on quiet ensembles
  (:func:`~adcpkit.stages.heading.attitude_noise.fit_sample_noise`), each ensemble the variance
  of the mean of its n correlated samples (n_eff from the AR(1)), averaged over the AR(1)
  e-folding times with weights from the fits' misfits (a slow multipath and the gyro wander
  are not told apart on a few days; the ambiguity stays in dh_se); over neighbouring
  ensembles for ensemble-level input. Monte Carlo in docs/validation.md (issue 18 §2).
"""

from __future__ import annotations

from adcpkit.stages.heading.angles import wrap_deg
from adcpkit.stages.heading.correction import heading_correction
from adcpkit.stages.heading.gyro_model import AUTO_MODELS, MODEL_NAMES, MODEL_SETS
from adcpkit.stages.heading.motion_errors import (
    schuler_filtered,
    schuler_forcing,
    schuler_regressor_deg,
    ship_velocity_from_positions,
    steaming_error_deg,
)
from adcpkit.stages.heading.physics import (
    DYNAMICS_SET,
    HARMONIC_PRIOR_DECAY,
    HARMONIC_PRIOR_DEG,
    HARMONIC_PRIOR_GRID_DEG,
    PHYSICS_COV_INFLATION,
    PHYSICS_SET,
    SCHULER_DAMPING_GRID_HOURS,
)
from adcpkit.stages.heading.result import (
    SOURCE_ATTITUDE,
    SOURCE_INTERPOLATED,
    SOURCE_MODEL,
    SOURCE_NONE,
    GyroErrorModel,
    HeadingCorrection,
    segment_label,
)
from adcpkit.stages.heading.uncertainty import dh_uncertainty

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
    "MODEL_NAMES",
    "AUTO_MODELS",
    "PHYSICS_SET",
    "DYNAMICS_SET",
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

# the docstring examples of the re-exported functions run with ``doctest.testmod`` of this package
__test__ = {"wrap_deg": wrap_deg}
