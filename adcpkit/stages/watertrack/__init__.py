"""Water-track calibration: CODAS ``timslip`` + ``adcpcal`` / pycurrents ``Wtplot`` (method notes §5).

Across a ship acceleration or turn the reference-layer ocean velocity is assumed unchanged, so
the jump of the ship velocity over ground from GPS equals the calibrated jump of the ship
velocity relative to the water: ``ΔU_GPS = A·e^{iφ}·ΔU_R`` (complex east + i·north, φ in
degrees **counter-clockwise** from the gyro (keel) forward axis to the transducer forward axis,
A **multiplies** the measured velocity; [P10] eq. (2)). With a heading-corrected cruise the
phase recovered is φ + β (transducer relative to the attitude antenna array, pitfall 13).

Entry points
------------
- :func:`watertrack_events`: event search (§5.4) and per-event estimates (§5.5, §5.6): the
  11-column CODAS ``.cal`` table (``updn t nabs nfix du dv var mvar dt amp ph``) as an
  :class:`xarray.Dataset` on an ``event`` dimension, plus the event's heading-correction
  source and diagnostics.
- :func:`edit_points`: the single-pass, median-based ``adcpcal``/``Wtplot`` editing (§5.7).
- :func:`watertrack_calibration`: the ensemble length (as recorded or re-averaged to 5 min,
  chosen from the data; pitfall 15), events, editing and statistics (§5.8, §5.9) in one call;
  returns a :class:`WaterTrackResult` with
  ``.to_xarray()``, ``.summary()`` and ``.subset()``. Its renderings live in :mod:`adcpkit.report`:
  Table 4 (:func:`adcpkit.report.tables.table4`) and the CODAS ``.cal``/``adcpcal.out`` text
  (:mod:`adcpkit.report.codas`).

Conventions, written once
-------------------------
- ``U_R = −S``: ship velocity relative to the reference layer (:func:`adcpkit.core.reflayer.
  reference_layer`), where ``S`` is the layer mean of the measured water velocity relative to
  the ship. Using the absolute velocity ``V + S`` instead would be circular (pitfall 4).
- ``z = ΔU_GPS / ΔU_R`` (truth over measured) is the factor to **multiply** by (pitfall 2):
  ``amp = |z|``, ``ph = arg z`` in degrees counter-clockwise, kept within ±180° of a prior
  (``phase_prior_deg``, default 0) and then of the median (pitfall 9).
- ``dt`` (s) is "fix − PC": fix positions are evaluated at ``t_ADCP + dt``; GPS stamps that
  read ``off`` seconds early give ``dt = −off`` (§5.6; the simulator's ``clock_offset_s = +30``
  gives dt ≈ −30 s).
- Window indices are 0-based inside a window of ``n_refs`` contiguous ensembles; ensemble 0
  supplies only its end time and fix (the start of ensemble 1) (§5.3).

Window choice
-------------
Default ``n_refs = 9``, ``i_ref = (1, 3, 6, 8)``: [P10] "9 ensembles, 1:3, 6:8": the before set
is ensembles 1–3, the after set 6–8, each separated by one ensemble from the jump between
ensembles 4 and 5. The quick_adcp default is ``wtrk_step = 7`` with ``(1, 2, 5, 6)``; the UH
"more points" variant ``n_refs = 5``, ``(1, 1, 4, 4)``. All assume 5-min ensembles (``dtmax``
360 s). :func:`watertrack_calibration` (``average_seconds="auto"``) runs the window on shorter
ensembles as recorded too, and keeps whichever gives the smaller SEs
(:mod:`~adcpkit.stages.watertrack.calibration`): on a lawnmower survey with 2-min ensembles the
native 18-min window keeps both turns of a pair 20 min apart, the 45-min window of 5-min
averages loses them.

adcpkit additions to each event (issue 18; each can be switched off)
--------------------------------------------------------------------
- **Common bins** (``common_bins=True``): the before and after sets average the reference bins
  good in every ensemble of both sets, so a layer that loses deep bins (side lobes over a slope)
  does not turn the ocean shear into a jump (:mod:`~adcpkit.stages.watertrack.layer`).
- **Depth of A** (``depth_correction=True``): each event's amplitude is referred to the nominal
  reference-layer centre with the slope of A with depth measured on the events' own bins;
  ``layer_depth`` and ``depth_factor`` per event, the slope and its SE in attrs.
- **Lever arm** (``lever_arm="estimate"``): the GPS antenna's offset from the transducer makes a
  velocity error in every set whose heading turns (station slews, turns spilling into the
  sets), the same for all events of one kind; it is estimated from the events jointly with A
  and φ (and with the Schuler gain on gyro-only cruises), applied when significant, and its
  uncertainty enters the SEs (:mod:`~adcpkit.stages.watertrack.lever`). The heading at the set
  ends comes from the gyro stream when the cruise has one (a turn starting inside an ensemble
  beside a set made the ensemble-mean heading there wrong by 10–25°, and A biased by +0.1 SE on
  the lawnmower). ``du_gps``, ``dv_gps``,
  ``amp``, ``ph`` are then those of the transducer.

[INFERRED] choices (the C source of ``timslip`` was not available; method notes §5.4–5.6)
------------------------------------------------------------------------------------------
- Classification uses the **window-set means** of ``U_R`` (before = ``i_ref[0]..i_ref[1]``,
  after = ``i_ref[2]..i_ref[3]``, means weighted by ensemble length): +1 if the speed rises by
  more than ``up_thresh``; −1 if it falls by more than ``down_thresh``; otherwise ±2 if both
  speeds are at least ``turn_speed`` and the course changes by more than ``turn_thresh``
  (+2 right = clockwise, −2 left). Speed changes take precedence over turns.
- Jump centring: the largest single-step change ``|U_R[j+1] − U_R[j]|`` over j = 1..n−2 (the
  steps among the ensembles that carry data, 1..n−1) must be the step j = (n−1)/2.
- The window is rejected if any ensemble spacing exceeds ``dtmax``, if fewer than
  ``min_n_fixes`` of its n ensemble-end positions exist, if a position needed by (5.1) is
  missing, or if an ensemble of either set has no reference-layer velocity. After an accepted
  event the search jumps ahead ``n_refs`` ensembles (no overlapping events); this greedy step
  is the only loop.
- ``t`` is the decimal day of the middle fix, window index (n−1)/2; ``nabs`` the number of
  ensembles of the window with a reference-layer velocity; ``nfix`` the number of ensemble-end
  positions in the window.
- ``du``, ``dv`` are the components of ``ΔU_R`` (ADCP, ship relative to the water); the GPS
  jump is stored as ``du_gps``, ``dv_gps``.
- ``ΔU_GPS`` is the telescoped form ``(P(t_r1) − P(t_{r0−1}))/(t_r1 − t_{r0−1}) −
  (P(t_l1) − P(t_{l0−1}))/(t_l1 − t_{l0−1})`` from positions interpolated to the ensemble ends
  (high-rate fixes when the cruise has them), i.e. the length-weighted set mean of the
  grid-ensemble ship velocity ``V_k``.
- Time-shift search (§5.6): ``Q_k(δ) = V_k(δ) − z_v·U_R,k`` (k = 1..n−1) with ``V_k(δ)`` from
  positions interpolated at ``t + δ``; ``var(δ) = mean_k |Q_k − Q̄|²`` ((m/s)², u and v summed).
  ``z_v = 1`` is the timslip definition (``var_scale="none"``; ``Q = V + S``).
  ``var = var(0)``; ``mvar`` and ``dt`` are the minimum and its argument from a grid of
  ``±shift_range_s`` in ``shift_step_s`` steps (all events and shifts evaluated at once),
  refined by a parabola through the three grid values around the minimum (kept only if it
  lowers the variance). ``grid: fix`` of timslip is not implemented.
- The heading-correction source of an event is the maximum flag over its n ensembles (0
  attitude, 1 interpolated, 2 model); −1 when the cruise carries no
  ``heading_correction_source``.

adcpkit deviation: ``var_scale="median"`` (default)
---------------------------------------------------
With ``z_v = 1`` the window variance contains the step ``(z_i − 1)·ΔU_R`` of the uncalibrated
absolute velocity across the jump (0.26 m/s for A = 0.992, φ = 2.5°, ``|ΔU|`` = 6 m/s), so the
``mvar < clip_var`` edit preferentially keeps the points whose noisy ratio z_i lies closer to
1: a selection bias of φ (and A) towards (1, 0°). A 16-seed Monte Carlo of the p10 preset
(``benchmarks/mc_watertrack.py``) gave a phase bias of −0.05° with ``clip_var`` 0.07 and −0.19°
(≈ 4 SE) with 0.05, and keep-rates of 92% and 65%. adcpkit therefore computes ``var`` and
``mvar`` with ``U_R`` scaled by ``z_v`` = the median amplitude and phase of the unshifted ratios
of all events found (the first pass of a two-pass estimate), so that they measure noise and
misalignment only — what the §5.7 derivation of ``clip_var`` ≈ 2σ_V² assumes. Bias −0.01°,
keep-rate 95–99%. ``var_scale="none"`` reproduces the timslip columns; a complex number fixes
``z_v``. ``z_v`` is recorded in the attrs (``var_scale_amplitude``, ``var_scale_phase_deg``).

Editing (§5.7) and statistics (§5.8, §5.9)
-------------------------------------------
Single pass, median-based, strict inequalities, combined with AND, event types pooled: rows
with NaN in du, dv, amp or ph dropped first; at least 2 rows required; then
``|amp − med| < clip_amp``, ``|ph − med| < clip_ph``, ``mvar < clip_var``,
``|dt − med| < clip_dt``, ``clip_u[0] < du < clip_u[1]``, ``clip_v[0] < dv < clip_v[1]``.
``clip_var`` defaults to the pycurrents value 0.05 (m/s)²; [P10] used 0.07. Statistics of the
kept ("edited") points: mean, median, std (N−1), SE of the mean ``s/√N`` and of the median
``1.2533·s/√N``; the linear trend ``np.polyfit`` on ``t − t̄`` reported per day (as
``adcpcal.out``) and per 30 days (``30·a₁``, [P10] Table 4); the pooled least-squares
``ẑ = Σ conj(ΔU_R)·ΔU_GPS / Σ|ΔU_R|²`` with ``SE = σ_v/√Σ|ΔU_R|²``; the lag-1 autocorrelation
``N_eff = N(1−ρ)/(1+ρ)``; per-event-type statistics as a diagnostic.

Gyro-only cruises: the Schuler deflection (``schuler_correction="auto"``)
-------------------------------------------------------------------------
Without a heading correction an event measures φ plus the gyro error ε of its sets (the after
set for an acceleration from rest, the before set for a stop, a mixture for turns). A constant
calibration should remove the time-mean ε underway (a heading error matters in proportion to
the ship's speed), but every event samples the gyro's Schuler transient at the same phase: a
north-velocity change excites a damped 84-min oscillation (method notes §9.3), and the after
set, 25-40 min after the jump, sits near its first extremum. So the edited mean is biased,
by +1.13 SE (about +0.15°) over 32 simulated 2-day p10 cruises with the default gyro (K = 1,
damping 1.5 h), +1.6 SE at K = 2 (``benchmarks/mc_se_honesty.py``). No SE can absorb a bias
common to all events. [DERIVED] adcpkit predicts it instead: the unit-gain Schuler response
to the GPS north velocity and latitude (:func:`adcpkit.stages.heading.schuler_regressor_deg`,
damping ``schuler_damping_hours``) gives each event's phase deflection ``ph_schuler``
(:func:`~adcpkit.stages.watertrack.schuler.schuler_phase`), relative to its time mean over the ensembles underway; the gain K
is fitted on the edited points (``ph_i = a + K·ph_schuler,i + e_i``) against a weak prior
:data:`SCHULER_GAIN_PRIOR` (1 ± 2: the design value, wide enough for the data to decide; with
30 points the data alone give K to ±0.4), and every phase statistic uses ``ph − K·ph_schuler``.
The SE adds ``|mean ph_schuler|·sd(K)`` in quadrature (``phase_se_schuler_deg``, typically
0.01-0.03°). Measured (32 seeds, z of the phase against φ + the time-mean ε underway):

============================  ==============  ==============
gyro (simulator)              uncorrected     corrected
============================  ==============  ==============
K = 1, damping 1.5 h          +1.13 / 0.98    +0.24 / 1.01
K = 2                         +1.61 / 1.02    +0.28 / 1.08
K = 3                         +1.83 / 1.07    +0.33 / 1.13
damping 0.75 h                +0.90 / 0.93    +0.17 / 0.95
damping 2.5 h                 +1.25 / 1.01    +0.25 / 1.04
damping 4 h                                   +0.24 / 1.13
K = 2, damping 2.5 h                          +0.32 / 1.14
K = 0 (no Schuler response)   +0.18 / 0.94    +0.13 / 0.98
============================  ==============  ==============

(z mean / z std; +0.1 to +0.3 is the floor of these cruises: +0.14 with the attitude
correction. ``python benchmarks/mc_se_honesty.py --scenarios gyro --sim schuler_gain=2.0
[--wt schuler_correction=False]``.) The residual grows with K by ~0.05 SE per unit (the prior
pulls K towards 1); the predicted deflection matches the simulator's own to r = 0.9999, slope
0.99 (``tests/test_watertrack.py``). On the 30-day p10 sample (251 events) the corrected
gyro-only mean is 2.949 ± 0.050° against the truth 2.952° (K = 1.20 ± 0.12); the CODAS mean
3.069 ± 0.057°. Heading-corrected cruises
(a ``heading_correction`` variable) are left alone: the correction already removes the gyro
error, including its Schuler part. ``schuler_correction=False`` gives the CODAS phases.

Standard errors of the means (issue 18)
--------------------------------------
``SE(A)² = SE_scatter(A)² + SE_depth² + SE_lever²`` and
``SE(φ)² = SE_scatter(φ)² + SE_heading² + SE_Schuler² + SE_lever²``. The scatter parts are
cluster-robust: events within :data:`~adcpkit.stages.watertrack.estimators.EVENT_CLUSTER_GAP_S`
(45 min) of the first event of a cluster share it (the two turns of a lawnmower pair, 20 min
apart, see the same water, GPS and lever-arm errors; the stop and start of a short station), and
``SE_scatter² = G/(G − 1)·Σ_c (Σ_{i∈c} (x_i − x̄))²/N²`` over the G clusters (``s²/N`` when every
event is its own cluster). Both scatter parts are multiplied by ``(G − 1)/(G − 3)``, the t
distribution's variance factor (each SE is itself estimated from G cluster totals, so z-scores
with it have sd ``√((G − 1)/(G − 3))``, 1.06 at G = 20), and are NaN with 3 clusters or fewer.
The phase's heading part counts the per-event heading errors a second time, but it is small
(mean 0.0007° against a scatter part of 0.049° on the lawnmower, 0.0008° against 0.11° on
modern; ``docs/validation.md``), so it does not stand in for the t factor. ``SE_depth`` and
``SE_lever`` are the parts of the corrections common to every event (the depth slope, the lever
arm), which no scatter shows. Not covered, because no statistic of the events can see it: an ocean current
that changes over the few kilometres between the sets of a turn, with one sign for every turn
the same way through the same eddy. Over-counted (a conservative phase SE): the stop and the
start of a station longer than the cluster span are two clusters, although a smooth ocean
current (its gradient along the track, its tidal change over the station) enters them with
opposite signs (ΔU_R changes sign) and cancels in their mean; on the ``modern`` simulation their
phase errors correlate at −0.27 to −0.34 and the mean's squared error is 0.4–0.5 of what
the scatter says (``docs/validation.md``). Monte Carlo over error structures of other forms:
``benchmarks/mc_wt_variants.py``, ``docs/validation.md`` ("Water-track standard errors and
efficiency").

SEs that cannot be honest
-------------------------
With fewer than :data:`MIN_POINTS_FOR_SE` (5) edited points the mean's SE ``s/√N`` is itself
too uncertain (z-std ``√((N−1)/(N−3))``: 1.41 at N = 5, infinite at N = 3), so every SE of the
result is NaN and ``notes`` says why; the estimates are still given. A point whose window has
fewer than :data:`MIN_HDG_SE_ENSEMBLES` ensembles with a ``heading_correction_se`` gets a NaN
``ph_hdg_se`` and the phase SE of any mean containing it is NaN; a trend over fewer than
:data:`MIN_POINTS_FOR_TREND` points or a span under :data:`MIN_DAYS_FOR_TREND` day (residuals
correlate over about a day, §5.9) has NaN SEs. Table 4 carries these notes in
``attrs["notes"]`` and :func:`adcpkit.report.tables.table4_markdown` prints them under the table.

Degenerate inputs
-----------------
No event at all raises :class:`~adcpkit.exceptions.InsufficientDataError`; a reference layer
without data raises it too (from :func:`~adcpkit.core.reflayer.reference_layer`). When fewer than
2 valid rows remain, or editing removes every point, the result is returned with
``n_used = 0``, NaN estimates and a :class:`~adcpkit.exceptions.CalibrationQualityWarning`
(never ``None``).

Modules
-------
- :mod:`~adcpkit.stages.watertrack.events`: :func:`watertrack_events` (and ``find_events``, the
  same with an :class:`~adcpkit.stages.watertrack.options.EventOptions`), the heading columns;
- :mod:`~adcpkit.stages.watertrack.windows`: the window sets, set means and the search over all
  windows; :mod:`~adcpkit.stages.watertrack.gps`: fix positions and GPS set velocities;
  :mod:`~adcpkit.stages.watertrack.timeshift`: the window variance, ``z_v`` and the time shift;
- :mod:`~adcpkit.stages.watertrack.schuler`: the Schuler deflection and its gain K;
- :mod:`~adcpkit.stages.watertrack.layer`: the common bins and the depth of A;
  :mod:`~adcpkit.stages.watertrack.lever`: the lever arm in the events;
- :mod:`~adcpkit.stages.watertrack.editing`: :func:`edit_points`;
  :mod:`~adcpkit.stages.watertrack.estimators`: mean/median/std, trend, N_eff, pooled LS, the
  heading SE; :mod:`~adcpkit.stages.watertrack.statistics`: :func:`watertrack_statistics`;
- :mod:`~adcpkit.stages.watertrack.calibration`: :func:`watertrack_calibration`;
- :mod:`~adcpkit.stages.watertrack.result`: :class:`WaterTrackResult`;
  :mod:`~adcpkit.stages.watertrack.cal_table`: the ``.cal`` columns and
  :func:`events_from_cal`; :mod:`~adcpkit.stages.watertrack.options`: the option objects.
"""

from adcpkit.stages.watertrack.cal_table import CAL_COLUMNS, WTPLOT_DTYPE, events_from_cal
from adcpkit.stages.watertrack.calibration import watertrack_calibration
from adcpkit.stages.watertrack.editing import edit_points
from adcpkit.stages.watertrack.events import MIN_HDG_SE_ENSEMBLES as MIN_HDG_SE_ENSEMBLES
from adcpkit.stages.watertrack.events import watertrack_events
from adcpkit.stages.watertrack.result import WaterTrackResult
from adcpkit.stages.watertrack.schuler import SCHULER_DAMPING_HOURS, SCHULER_GAIN_PRIOR
from adcpkit.stages.watertrack.schuler import SCHULER_PERIOD_S as SCHULER_PERIOD_S
from adcpkit.stages.watertrack.statistics import (
    MIN_DAYS_FOR_TREND,
    MIN_POINTS_FOR_SE,
    MIN_POINTS_FOR_TREND,
    watertrack_statistics,
)
from adcpkit.stages.watertrack.windows import window_indices

__all__ = [
    "CAL_COLUMNS",
    "WTPLOT_DTYPE",
    "watertrack_events",
    "edit_points",
    "watertrack_calibration",
    "watertrack_statistics",
    "events_from_cal",
    "WaterTrackResult",
    "window_indices",
    "SCHULER_GAIN_PRIOR",
    "SCHULER_DAMPING_HOURS",
    "MIN_POINTS_FOR_SE",
    "MIN_POINTS_FOR_TREND",
    "MIN_DAYS_FOR_TREND",
]
