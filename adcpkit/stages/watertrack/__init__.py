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
- :func:`watertrack_calibration`: re-averaging to 5-min ensembles (pitfall 15), events,
  editing and statistics (§5.8, §5.9) in one call; returns a :class:`WaterTrackResult` with
  ``.table4()``, ``.cal_text()``, ``.adcpcal_text()``, ``.edited_text()``, ``.to_xarray()``,
  ``.summary()`` and ``.subset()``.
- :func:`table4`, :func:`markdown_table`: the [P10] Table 4 as a pandas DataFrame, and a
  dependency-free markdown renderer.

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
360 s).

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
(``_schuler_phase``), relative to its time mean over the ensembles underway; the gain K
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

SEs that cannot be honest
-------------------------
With fewer than :data:`MIN_POINTS_FOR_SE` (5) edited points the mean's SE ``s/√N`` is itself
too uncertain (z-std ``√((N−1)/(N−3))``: 1.41 at N = 5, infinite at N = 3), so every SE of the
result is NaN and ``notes`` says why; the estimates are still given. A point whose window has
fewer than :data:`MIN_HDG_SE_ENSEMBLES` ensembles with a ``heading_correction_se`` gets a NaN
``ph_hdg_se`` and the phase SE of any mean containing it is NaN; a trend over fewer than
:data:`MIN_POINTS_FOR_TREND` points or a span under :data:`MIN_DAYS_FOR_TREND` day (residuals
correlate over about a day, §5.9) has NaN SEs. Table 4 carries these notes in
``attrs["notes"]`` and :func:`markdown_table` prints them under the table.

Degenerate inputs
-----------------
No event at all raises :class:`~adcpkit.exceptions.InsufficientDataError`; a reference layer
without data raises it too (from :func:`~adcpkit.core.reflayer.reference_layer`). When fewer than
2 valid rows remain, or editing removes every point, the result is returned with
``n_used = 0``, NaN estimates and a :class:`~adcpkit.exceptions.CalibrationQualityWarning`
(never ``None``).
"""

from __future__ import annotations

import time as _time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd
import xarray as xr

from adcpkit.core.averaging import average_ensembles
from adcpkit.core.navigation import displacement_m, fixes_from_cruise
from adcpkit.core.reflayer import reference_layer
from adcpkit.core.schema import CONVENTIONS
from adcpkit.core.timeutil import dday_from_time
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.report.tables import markdown_table as _markdown_table

__all__ = [
    "CAL_COLUMNS",
    "WTPLOT_DTYPE",
    "TABLE4_COLUMNS",
    "watertrack_events",
    "edit_points",
    "watertrack_calibration",
    "watertrack_statistics",
    "events_from_cal",
    "WaterTrackResult",
    "table4",
    "markdown_table",
    "window_indices",
    "SCHULER_GAIN_PRIOR",
    "SCHULER_DAMPING_HOURS",
    "MIN_POINTS_FOR_SE",
    "MIN_POINTS_FOR_TREND",
    "MIN_DAYS_FOR_TREND",
]

#: The 11 columns of the CODAS ``.cal`` file, in order (method notes §8.1).
CAL_COLUMNS = ("updn", "t", "nabs", "nfix", "du", "dv", "var", "mvar", "dt", "amp", "ph")
#: The numpy dtype with which pycurrents ``Wtplot.get_data`` reads a ``.cal`` file.
WTPLOT_DTYPE = np.dtype({"names": list(CAL_COLUMNS),
                         "formats": [np.int8, np.float64, np.int64, np.int64] + [np.float64] * 7})
_CAL_FORMAT = "%3d %12.6f %3d %3d %8.3f %8.3f %10.6f %10.6f %7.1f %9.5f %9.4f"

_EVENT_ATTRS = {
    "updn": {"units": "1", "long_name": "event type: +1 acceleration, -1 deceleration, +2 right turn, -2 left turn",
             "flag_values": np.array([-2, -1, 1, 2], np.int8),
             "flag_meanings": "turn_left deceleration acceleration turn_right"},
    "t": {"units": "days", "long_name": "decimal day of the middle fix of the window"},
    "nabs": {"units": "1", "long_name": "ensembles of the window with a reference-layer velocity"},
    "nfix": {"units": "1", "long_name": "ensemble-end positions (fixes) in the window"},
    "du": {"units": "m s-1", "long_name": "jump of eastward ship velocity relative to the reference layer (after - before)"},
    "dv": {"units": "m s-1", "long_name": "jump of northward ship velocity relative to the reference layer (after - before)"},
    "var": {"units": "m2 s-2", "long_name": "variance of the absolute reference-layer velocity over the window, unshifted fixes"},
    "mvar": {"units": "m2 s-2", "long_name": "minimised variance of the absolute reference-layer velocity over fix time shifts"},
    "dt": {"units": "s", "long_name": "time shift minimising the variance, fix minus PC (fixes read at t + dt)"},
    "amp": {"units": "1", "long_name": "amplitude (scale factor multiplying the measured velocity)"},
    "ph": {"units": "degree", "long_name": "phase, counter-clockwise from the gyro forward axis to the transducer forward axis"},
    "du_gps": {"units": "m s-1", "long_name": "jump of eastward ship velocity over ground from fixes (after - before)"},
    "dv_gps": {"units": "m s-1", "long_name": "jump of northward ship velocity over ground from fixes (after - before)"},
    "speed_before": {"units": "m s-1", "long_name": "ship speed relative to the reference layer, before set"},
    "speed_after": {"units": "m s-1", "long_name": "ship speed relative to the reference layer, after set"},
    "course_change": {"units": "degree", "long_name": "course change relative to the water, clockwise positive"},
    "ph_hdg_se": {"units": "degree", "long_name": "heading-correction uncertainty of the event phase (mean of heading_correction_se over the window)"},
    "hdg_gap": {"units": "1", "long_name": "id of the filled heading-correction run the window touches (-1: none); events sharing one have correlated heading errors"},
    "source_max": {"units": "1", "long_name": "worst heading-correction source in the window (0 attitude, 1 interpolated, 2 model, -1 unknown)"},
    "ph_schuler": {"units": "degree", "long_name": "predicted Schuler deflection of the event phase for unit gain K = 1, relative to its mean underway (gyro-only cruises)"},
    "n_hdg_se": {"units": "1", "long_name": "ensembles of the window with a finite heading_correction_se"},
    "i_start": {"units": "1", "long_name": "index of the window's first ensemble in the (averaged) cruise"},
    "time_start_window": {"long_name": "end time of the window's ensemble 0 (UTC)"},
    "time_end_window": {"long_name": "end time of the window's last ensemble (UTC)"},
    "edited": {"units": "1", "long_name": "point kept by the adcpcal editing (CODAS 'edited points')"},
}

#: Columns of :func:`table4`.
TABLE4_COLUMNS = ("n", "N", "n of N", "mean A", "SE A", "mean φ", "SE φ", "std A", "std φ",
                  "slope A (30 d)", "SE slope A (30 d)", "slope φ (30 d)", "SE slope φ (30 d)")
_TABLE4_FORMATS = {"mean A": "{:.4f}", "SE A": "{:.5f}", "mean φ": "{:.3f}", "SE φ": "{:.3f}",
                   "std A": "{:.4f}", "std φ": "{:.3f}", "slope A (30 d)": "{:.4f}",
                   "SE slope A (30 d)": "{:.4f}", "slope φ (30 d)": "{:.3f}",
                   "SE slope φ (30 d)": "{:.3f}"}


#: Prior of the gyro's Schuler gain K for the gyro-only correction (method notes §9.3: K = 1 is a
#: compass whose transient peak equals the steady-state change of steaming error; badly tuned
#: gyros reach K ≈ 2.5-3), [ASSUMPTION] mean and sd: weak, so that the data decide (module
#: docstring "Gyro-only cruises").
SCHULER_GAIN_PRIOR = (1.0, 2.0)
#: Schuler period (s) and damping e-folding time (h) of the predicted deflection (method notes
#: §9.3: 84.4 min; "two or three hours" to settle, e-folding 1.5 h), [ASSUMPTION] for the damping.
SCHULER_PERIOD_S = 5063.0
SCHULER_DAMPING_HOURS = 1.5
#: Fewest edited points for which an SE of a water-track mean is given: with N points the SE
#: ``s/√N`` is itself uncertain, z-std ``√((N−1)/(N−3))`` (1.41 at N = 5, 1.15 at N = 8); below
#: this the SE is NaN and the result says why.
MIN_POINTS_FOR_SE = 5
#: Fewest edited points, and shortest span of their times (days), for a trend SE (Table 4).
MIN_POINTS_FOR_TREND = 5
MIN_DAYS_FOR_TREND = 1.0
#: Fewest ensembles of a window with a finite ``heading_correction_se`` for the event's
#: heading uncertainty ``ph_hdg_se`` (fewer: NaN, and the mean's SE is withheld).
MIN_HDG_SE_ENSEMBLES = 3


def _wrap(deg):
    """Wrap degrees to (−180, 180]."""
    return 180.0 - np.mod(180.0 - np.asarray(deg, dtype=float), 360.0)


# --------------------------------------------------------------------------------------------
# Positions
# --------------------------------------------------------------------------------------------

class _Positions:
    """Fix positions as a function of time (float seconds), vectorised over any shape.

    Linear interpolation in longitude and latitude; NaN inside a fix interval longer than
    `max_gap_s` or more than one second outside the fixes (the rule of
    :func:`adcpkit.core.navigation.positions_at`).
    """

    def __init__(self, fixes: xr.Dataset, t0_ns: int, max_gap_s: float):
        tf = (fixes["fix_time"].values.astype("datetime64[ns]").astype("int64") - t0_ns) / 1e9
        self.tf = tf
        self.lon = fixes["lon"].values.astype(float)
        self.lat = fixes["lat"].values.astype(float)
        self.max_gap_s = float(max_gap_s)

    def __call__(self, tq):
        tq = np.asarray(tq, dtype=float)
        tf = self.tf
        i = np.clip(np.searchsorted(tf, tq, side="right"), 1, tf.size - 1)
        t_lo, t_hi = tf[i - 1], tf[i]
        f = (tq - t_lo) / (t_hi - t_lo)
        lon = self.lon[i - 1] + f * (self.lon[i] - self.lon[i - 1])
        lat = self.lat[i - 1] + f * (self.lat[i] - self.lat[i - 1])
        exact = (tq == t_lo) | (tq == t_hi)
        bad = (((t_hi - t_lo) > self.max_gap_s) & ~exact) | (tq < tf[0] - 1.0) | (tq > tf[-1] + 1.0)
        lon = np.where(bad, np.nan, lon)
        lat = np.where(bad, np.nan, lat)
        return lon, lat


def _velocity(lon1, lat1, lon2, lat2, dt_s):
    """Complex mean velocity (m/s) between two positions, exact WGS84 metres
    (:func:`adcpkit.core.navigation.displacement_m`)."""
    dx, dy = displacement_m(lon1, lat1, lon2, lat2)
    return (dx + 1j * dy) / dt_s


# --------------------------------------------------------------------------------------------
# Events
# --------------------------------------------------------------------------------------------

def window_indices(n_refs: int) -> tuple[int, int, int, int]:
    """Default before/after set indices for a window of `n_refs` ensembles (quick_adcp rule).

    ``l0 = 1``, ``l1 = (n − 3)//2``, ``r0 = l1 + 3``, ``r1 = n − 1``: 9 → (1, 3, 6, 8) as [P10]
    ("9 ensembles, 1:3, 6:8"), 7 → (1, 2, 5, 6), 5 → (1, 1, 4, 4) (method notes §5.2).

    Parameters
    ----------
    n_refs : int
        Ensembles in the window, odd, >= 5.
    """
    if int(n_refs) != n_refs or n_refs < 5 or n_refs % 2 == 0:
        raise ValueError(f"n_refs must be an odd integer >= 5; found {n_refs!r}")
    n = int(n_refs)
    l1 = (n - 3) // 2
    return (1, l1, l1 + 3, n - 1)


def _check_window(n_refs: int, i_ref: Sequence[int]) -> tuple[int, int, int, int]:
    if int(n_refs) != n_refs or n_refs < 5 or n_refs % 2 == 0:
        raise ValueError(f"n_refs must be an odd integer >= 5 (the jump lies between (n-1)/2 and "
                         f"(n-1)/2 + 1); found {n_refs!r}")
    if len(i_ref) != 4:
        raise ValueError(f"i_ref must be (l0, l1, r0, r1); found {i_ref!r}")
    l0, l1, r0, r1 = (int(i) for i in i_ref)
    jc = (n_refs - 1) // 2
    if not (1 <= l0 <= l1 <= jc < jc + 1 <= r0 <= r1 <= n_refs - 1):
        raise ValueError(f"i_ref {tuple(i_ref)} must satisfy 1 <= l0 <= l1 <= {jc} < r0 <= r1 <= "
                         f"{n_refs - 1} for n_refs = {n_refs} (0-based; ensemble 0 supplies only a fix)")
    return l0, l1, r0, r1


def _empty_events(attrs: dict) -> xr.Dataset:
    ds = xr.Dataset(coords={"event": np.arange(0)})
    for name in CAL_COLUMNS + ("du_gps", "dv_gps", "speed_before", "speed_after", "course_change"):
        dtype = np.int8 if name == "updn" else (np.int64 if name in ("nabs", "nfix") else float)
        ds[name] = ("event", np.zeros(0, dtype), dict(_EVENT_ATTRS[name]))
    ds["source_max"] = ("event", np.zeros(0, np.int8), dict(_EVENT_ATTRS["source_max"]))
    ds["i_start"] = ("event", np.zeros(0, np.int64), dict(_EVENT_ATTRS["i_start"]))
    ds = ds.assign_coords(time=("event", np.zeros(0, "datetime64[ns]")))
    ds.attrs = attrs
    return ds


def watertrack_events(
    cruise: xr.Dataset,
    *,
    n_refs: int = 9,
    i_ref: tuple[int, int, int, int] = (1, 3, 6, 8),
    up_thresh: float = 3.0,
    down_thresh: float = 3.0,
    turn_speed: float = 2.0,
    turn_thresh: float = 60.0,
    dtmax: float = 360.0,
    min_n_fixes: int | None = None,
    steady_thresh: float | None = None,
    reference_bins: tuple[int, int] = (5, 20),
    pg_min: float = 30.0,
    shift_range_s: float = 120.0,
    shift_step_s: float = 2.5,
    use_shifted_times: Literal["no", "yes"] | float = "no",
    phase_prior_deg: float = 0.0,
    var_scale: Literal["none", "median"] | complex = "median",
    max_fix_gap_s: float | None = None,
    schuler_correction: Literal["auto"] | bool = "auto",
    schuler_damping_hours: float = SCHULER_DAMPING_HOURS,
) -> xr.Dataset:
    """Find water-track calibration events and estimate A and φ for each (CODAS ``timslip``).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md), heading-corrected with
        :func:`adcpkit.core.rotation.rotate` if wanted, with ~5-min ensembles (average shorter ones
        with :func:`adcpkit.core.averaging.average_ensembles` first, pitfall 15). Not modified.
    n_refs : int, keyword-only
        Ensembles in the window, odd (default 9 as [P10]; quick_adcp uses 7).
    i_ref : (l0, l1, r0, r1), keyword-only
        0-based first/last ensemble of the before and after sets (default (1, 3, 6, 8), [P10]).
    up_thresh, down_thresh : float, keyword-only
        Speed increase (acceleration) and decrease (deceleration) across the jump that make an
        event, m/s (default 3, "about 1/2 underway speed").
    turn_speed : float, keyword-only
        Minimum before and after speed for a turn, m/s (default 2).
    turn_thresh : float, keyword-only
        Course change (relative to the water) that makes a turn, degrees (default 60).
    dtmax : float, keyword-only
        Largest spacing of ensemble ends inside a window, s (default 360).
    min_n_fixes : int, keyword-only
        Fewest ensemble-end positions in a window (default `n_refs`).
    steady_thresh : float or None, keyword-only
        Optional (not in CODAS): reject an event if the rms deviation of ``U_R`` about its set
        mean exceeds this in either set, m/s (pitfall 16: ramps spilling into the sets).
        Default None (off).
    reference_bins : (int, int), keyword-only
        Reference layer, 1-based inclusive bins (default 5–20 as [P10]).
    pg_min : float, keyword-only
        Percent-good threshold of the reference layer, percent (default 30).
    shift_range_s, shift_step_s : float, keyword-only
        Time-shift search grid ``−range..+range`` in ``step`` steps, s (default ±120 in 2.5).
    use_shifted_times : {"no", "yes"} or float, keyword-only
        Positions used in (5.1): "no" (default, as quick_adcp) at the ensemble ends; "yes" at
        the ends shifted by each event's ``dt`` (NaN estimates where no ``dt`` was found); a
        number: shifted by that many seconds.
    phase_prior_deg : float, keyword-only
        Prior phase, degrees counter-clockwise (e.g. the previous cruise's value): phases are
        kept within ±180° of it, then of their median (pitfall 9). Default 0.
    var_scale : {"median", "none"} or complex, keyword-only
        Factor z_v applied to ``U_R`` in the window variance (module docstring): "median"
        (default, adcpkit) the median ratio of the events; "none" the timslip definition
        ``Q = V + S``; or a given complex factor ``A·e^{iφ}``.
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate positions across, s (default `dtmax`).
    schuler_correction : "auto" or bool, keyword-only
        Predict each event's Schuler deflection of the gyro-only phase (``ph_schuler``, unit
        gain, module docstring "Gyro-only cruises"): "auto" (default) when the cruise carries
        no ``heading_correction`` (gyro only), True always, False never (CODAS).
    schuler_damping_hours : float, keyword-only
        e-folding time of the predicted Schuler oscillation, hours (default 1.5, method notes
        §9.3).

    Returns
    -------
    xarray.Dataset
        On ``event`` (time order): the 11 ``.cal`` columns (:data:`CAL_COLUMNS`: ``updn``,
        ``t`` (dday), ``nabs``, ``nfix``, ``du``, ``dv`` (m/s), ``var``, ``mvar`` ((m/s)²),
        ``dt`` (s), ``amp``, ``ph`` (degrees counter-clockwise)), ``du_gps``, ``dv_gps``,
        ``speed_before``, ``speed_after``, ``course_change``, ``source_max``, ``i_start``,
        window times, ``ph_hdg_se`` and ``n_hdg_se`` (heading uncertainty), ``ph_schuler``
        (degrees; 0 when the correction is off) and a ``time`` coordinate (the middle fix).
        The parameters are in attrs (``schuler_correction`` 1/0: whether :func:`edit_points`'
        statistics remove ``K·ph_schuler``). Empty (length 0) when no event is found.
    """
    l0, l1, r0, r1 = _check_window(n_refs, i_ref)
    n = int(n_refs)
    jc = (n - 1) // 2
    min_n_fixes = n if min_n_fixes is None else int(min_n_fixes)
    max_fix_gap_s = float(dtmax if max_fix_gap_s is None else max_fix_gap_s)
    if isinstance(use_shifted_times, str):
        if use_shifted_times not in ("no", "yes"):
            raise ValueError(f"use_shifted_times must be 'no', 'yes' or seconds; found {use_shifted_times!r}")
    elif not np.isfinite(float(use_shifted_times)):
        raise ValueError(f"use_shifted_times must be finite seconds; found {use_shifted_times!r}")
    if shift_step_s <= 0 or shift_range_s < 0:
        raise ValueError(f"shift grid needs step > 0 and range >= 0 s; found step {shift_step_s!r}, "
                         f"range {shift_range_s!r}")

    attrs = {
        "title": "water-track calibration points (CODAS timslip .cal columns)",
        "Conventions": CONVENTIONS,
        "cruise_id": str(cruise.attrs.get("cruise_id", "")),
        "yearbase": int(cruise.attrs["yearbase"]),
        "n_refs": n, "i_ref": np.array([l0, l1, r0, r1], np.int64),
        "up_thresh": float(up_thresh), "down_thresh": float(down_thresh),
        "turn_speed": float(turn_speed), "turn_thresh": float(turn_thresh),
        "dtmax": float(dtmax), "min_n_fixes": int(min_n_fixes),
        "steady_thresh": float("nan") if steady_thresh is None else float(steady_thresh),
        "reference_bins": f"{reference_bins[0]}-{reference_bins[1]}", "pg_min": float(pg_min),
        "shift_range_s": float(shift_range_s), "shift_step_s": float(shift_step_s),
        "use_shifted_times": str(use_shifted_times), "phase_prior_deg": float(phase_prior_deg),
        "max_fix_gap_s": max_fix_gap_s,
        "dt_sign": "fix minus PC: fix positions evaluated at t_ADCP + dt",
    }
    if schuler_correction not in ("auto", True, False):
        raise ValueError(f"schuler_correction must be 'auto', True or False; found {schuler_correction!r}")
    if not (np.isfinite(schuler_damping_hours) and schuler_damping_hours > 0):
        raise ValueError(f"schuler_damping_hours must be a positive number of hours; found "
                         f"{schuler_damping_hours!r}")
    do_schuler = ("heading_correction" not in cruise) if schuler_correction == "auto" else bool(schuler_correction)
    attrs.update(schuler_correction=int(do_schuler), schuler_damping_hours=float(schuler_damping_hours),
                 schuler_period_s=SCHULER_PERIOD_S, schuler_gain_prior=np.array(SCHULER_GAIN_PRIOR))

    ref = reference_layer(cruise, bins=tuple(reference_bins), pg_min=pg_min)
    UR = ref["u_ship_water"].values + 1j * ref["v_ship_water"].values
    t_ns = cruise["time"].values.astype("datetime64[ns]").astype("int64")
    t0_ns = int(t_ns[0]) if t_ns.size else 0
    t = (t_ns - t0_ns) / 1e9
    length = (t_ns - cruise["time_start"].values.astype("datetime64[ns]").astype("int64")) / 1e9
    N = t.size
    W = N - n + 1
    if W <= 0:
        return _empty_events(attrs)
    if np.nanmedian(length) < 0.8 * (dtmax - 60.0):
        warnings.warn(f"median ensemble length {np.nanmedian(length):.0f} s is short for the water-track "
                      f"window (dtmax {dtmax:g} s assumes 5-min ensembles); average first with "
                      "adcpkit.core.averaging.average_ensembles(cruise, 300) (pitfall 15)",
                      CalibrationQualityWarning, stacklevel=2)

    pos = _Positions(fixes_from_cruise(cruise), t0_ns, max_fix_gap_s)
    lon_e, lat_e = pos(t)
    fix_ok = np.isfinite(lon_e) & np.isfinite(lat_e)
    ur_ok = np.isfinite(UR)

    # ---- window statistics, all windows at once (cumulative sums and sliding windows)
    sw = np.lib.stride_tricks.sliding_window_view
    spacing = np.diff(t)
    gap_ok = sw(spacing, n - 1).max(axis=1) <= dtmax
    nfix = sw(fix_ok, n).sum(axis=1)
    nabs = sw(ur_ok, n).sum(axis=1)
    k0 = np.arange(W)
    need_fix = fix_ok[k0 + l0 - 1] & fix_ok[k0 + l1] & fix_ok[k0 + r0 - 1] & fix_ok[k0 + r1]
    w = np.where(ur_ok, length, 0.0)
    cw = np.r_[0.0, np.cumsum(w)]
    cu = np.r_[0.0, np.cumsum(np.where(ur_ok, UR * length, 0.0))]
    cn = np.r_[0, np.cumsum(ur_ok)]

    def set_mean(a, b):
        s = cu[k0 + b + 1] - cu[k0 + a]
        ws = cw[k0 + b + 1] - cw[k0 + a]
        full = (cn[k0 + b + 1] - cn[k0 + a]) == (b - a + 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(full & (ws > 0), s / ws, np.nan)

    Ub, Ua = set_mean(l0, l1), set_mean(r0, r1)
    sb, sa = np.abs(Ub), np.abs(Ua)
    cb = 90.0 - np.rad2deg(np.angle(Ub))
    ca = 90.0 - np.rad2deg(np.angle(Ua))
    dcourse = _wrap(ca - cb)
    with np.errstate(invalid="ignore"):
        updn = np.where(sa - sb > up_thresh, 1,
                        np.where(sb - sa > down_thresh, -1,
                                 np.where((sb >= turn_speed) & (sa >= turn_speed)
                                          & (np.abs(dcourse) > turn_thresh),
                                          np.where(dcourse > 0, 2, -2), 0))).astype(np.int8)
    step = np.abs(np.diff(UR))
    step = np.where(np.isfinite(step), step, -np.inf)
    jmax = sw(step, n - 2)[1:W + 1].argmax(axis=1) + 1  # steps j = 1..n-2 of each window
    centred = jmax == jc
    candidate = gap_ok & (nfix >= min_n_fixes) & need_fix & np.isfinite(Ub) & np.isfinite(Ua) \
        & (updn != 0) & centred
    if steady_thresh is not None:
        dev2 = np.where(ur_ok, np.abs(UR) ** 2, 0.0) * length
        c2 = np.r_[0.0, np.cumsum(dev2)]

        def set_rms(a, b, mean):
            ws = cw[k0 + b + 1] - cw[k0 + a]
            with np.errstate(invalid="ignore", divide="ignore"):
                m2 = (c2[k0 + b + 1] - c2[k0 + a]) / ws
            return np.sqrt(np.maximum(m2 - np.abs(mean) ** 2, 0.0))

        candidate &= (set_rms(l0, l1, Ub) <= steady_thresh) & (set_rms(r0, r1, Ua) <= steady_thresh)

    # ---- no overlapping events: greedy, the only loop
    accepted = []
    next_free = -1
    for k in np.flatnonzero(candidate):
        if k >= next_free:
            accepted.append(k)
            next_free = k + n
    K = np.asarray(accepted, dtype=np.int64)
    if K.size == 0:
        return _empty_events(attrs)

    # ---- per-event estimates
    idx = K[:, None] + np.arange(n)                     # (n_ev, n)
    tw = t[idx]
    dU_R = Ua[K] - Ub[K]
    UR_w = UR[idx]
    grid = np.arange(-shift_range_s, shift_range_s + 0.5 * shift_step_s, shift_step_s)
    n_ev = K.size

    def gps_set(a, b, d):
        lon1, lat1 = pos(tw[:, a - 1] + d)
        lon2, lat2 = pos(tw[:, b] + d)
        return _velocity(lon1, lat1, lon2, lat2, tw[:, b] - tw[:, a - 1])

    if isinstance(var_scale, str):
        if var_scale == "none":
            z_var = 1.0 + 0j
        elif var_scale == "median":
            with np.errstate(invalid="ignore", divide="ignore"):
                z0 = (gps_set(r0, r1, 0.0) - gps_set(l0, l1, 0.0)) / dU_R
            z0 = z0[np.isfinite(z0)]
            if z0.size:
                arg0 = np.deg2rad(phase_prior_deg) + np.angle(z0 * np.exp(-1j * np.deg2rad(phase_prior_deg)))
                z_var = np.median(np.abs(z0)) * np.exp(1j * np.median(arg0))
            else:
                z_var = 1.0 + 0j
        else:
            raise ValueError(f"var_scale must be 'none', 'median' or a complex factor; found {var_scale!r}")
    else:
        z_var = complex(var_scale)
    attrs["var_scale_amplitude"] = float(abs(z_var))
    attrs["var_scale_phase_deg"] = float(np.rad2deg(np.angle(z_var)))
    URs_w = z_var * UR_w

    def window_var(delta):
        """var(δ) of every event; `delta` broadcasts against (n_ev, m)."""
        d = np.asarray(delta, dtype=float)
        d = d.reshape(d.shape[0], -1) if d.ndim else d.reshape(1, 1)
        lon, lat = pos(tw[:, :, None] + d[:, None, :])          # (n_ev, n, m)
        dtk = (tw[:, 1:] - tw[:, :-1])[:, :, None]
        V = _velocity(lon[:, :-1], lat[:, :-1], lon[:, 1:], lat[:, 1:], dtk)
        Q = V - URs_w[:, 1:, None]
        ok = np.isfinite(Q)
        cnt = ok.sum(axis=1)
        Qz = np.where(ok, Q, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            Qm = Qz.sum(axis=1) / cnt
            v = np.where(ok, np.abs(Q - Qm[:, None, :]) ** 2, 0.0).sum(axis=1) / cnt
        return np.where(cnt >= 2, v, np.nan)

    var0 = window_var(np.zeros((n_ev, 1)))[:, 0]
    vg = window_var(np.broadcast_to(grid, (n_ev, grid.size)))
    vg_search = np.where(np.isfinite(vg), vg, np.inf)
    ig = vg_search.argmin(axis=1)
    found = np.isfinite(vg_search[np.arange(n_ev), ig])
    vmin = np.where(found, vg[np.arange(n_ev), ig], np.nan)
    dt_best = np.where(found, grid[ig], np.nan)
    inner = found & (ig > 0) & (ig < grid.size - 1)
    il, ir = np.clip(ig - 1, 0, grid.size - 1), np.clip(ig + 1, 0, grid.size - 1)
    vl, vr, vc = vg[np.arange(n_ev), il], vg[np.arange(n_ev), ir], vmin
    denom = vl - 2 * vc + vr
    with np.errstate(invalid="ignore", divide="ignore"):
        off = np.where(inner & (denom > 0), 0.5 * (vl - vr) / denom, 0.0)
    off = np.clip(np.nan_to_num(off), -1.0, 1.0) * shift_step_s
    if np.any(off != 0):
        v_ref = window_var(np.where(found, dt_best + off, 0.0)[:, None])[:, 0]
        better = (off != 0) & np.isfinite(v_ref) & (v_ref < vmin)
        dt_best = np.where(better, dt_best + off, dt_best)
        vmin = np.where(better, v_ref, vmin)

    if use_shifted_times == "no":
        d_est = np.zeros(n_ev)
    elif use_shifted_times == "yes":
        d_est = dt_best
    else:
        d_est = np.full(n_ev, float(use_shifted_times))

    dU_G = gps_set(r0, r1, d_est) - gps_set(l0, l1, d_est)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = dU_G / dU_R
    amp = np.abs(z)
    ph = phase_prior_deg + _wrap(np.rad2deg(np.angle(z)) - phase_prior_deg)
    if np.isfinite(ph).any():
        med = np.nanmedian(ph)
        ph = med + _wrap(ph - med)

    if "heading_correction_source" in cruise:
        src = cruise["heading_correction_source"].values.astype(np.int64)
        source_max = src[idx].max(axis=1).astype(np.int8)
    else:
        source_max = np.full(n_ev, -1, np.int8)
    ph_hdg_se = np.zeros(n_ev)
    n_hdg_se = np.zeros(n_ev, np.int64)
    hdg_gap = np.full(n_ev, -1, np.int64)
    if "heading_correction_se" in cruise:
        hse = cruise["heading_correction_se"].values.astype(float)[idx]
        n_hdg_se = np.isfinite(hse).sum(axis=1).astype(np.int64)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_hse = np.where(n_hdg_se > 0, np.nansum(hse, axis=1) / np.maximum(n_hdg_se, 1), np.nan)
        # too few ensembles with a heading uncertainty: none is given for the point
        ph_hdg_se = np.where(n_hdg_se >= min(MIN_HDG_SE_ENSEMBLES, n), mean_hse, np.nan)
    ph_schuler = np.zeros(n_ev)
    if do_schuler:
        ph_schuler = _schuler_phase(cruise, UR, length, ur_ok, K, (l0, l1, r0, r1), dU_R,
                                    turn_speed, schuler_damping_hours)
    if "heading_correction_source" in cruise:
        filled = src > 0
        run_id = np.where(filled, np.cumsum(filled & ~np.r_[False, filled[:-1]]) - 1, -1)
        hdg_gap = run_id[idx].max(axis=1) if n_ev else hdg_gap

    mid = idx[:, jc]
    times = cruise["time"].values
    yearbase = int(cruise.attrs["yearbase"])
    ev = xr.Dataset(
        {
            "updn": ("event", updn[K]),
            "t": ("event", dday_from_time(times[mid], yearbase)),
            "nabs": ("event", nabs[K].astype(np.int64)),
            "nfix": ("event", nfix[K].astype(np.int64)),
            "du": ("event", dU_R.real),
            "dv": ("event", dU_R.imag),
            "var": ("event", var0),
            "mvar": ("event", vmin),
            "dt": ("event", dt_best),
            "amp": ("event", amp),
            "ph": ("event", ph),
            "du_gps": ("event", dU_G.real),
            "dv_gps": ("event", dU_G.imag),
            "speed_before": ("event", sb[K]),
            "speed_after": ("event", sa[K]),
            "course_change": ("event", dcourse[K]),
            "source_max": ("event", source_max),
            "ph_hdg_se": ("event", ph_hdg_se),
            "n_hdg_se": ("event", n_hdg_se),
            "ph_schuler": ("event", ph_schuler),
            "hdg_gap": ("event", hdg_gap.astype(np.int64)),
            "i_start": ("event", K),
            "time_start_window": ("event", times[idx[:, 0]]),
            "time_end_window": ("event", times[idx[:, -1]]),
        },
        coords={"event": np.arange(n_ev), "time": ("event", times[mid])},
    )
    for name in ev.data_vars:
        ev[name].attrs = dict(_EVENT_ATTRS[name])
    ev["time"].attrs = {"long_name": "end time of the middle ensemble of the window (UTC)"}
    ev.attrs = attrs
    return ev


def _schuler_phase(cruise, UR, length, ur_ok, K, sets, dU_R, underway_speed, damping_hours):
    """Predicted Schuler deflection of each event phase for unit gain, degrees.

    [DERIVED] With a gyro error ε_k (radians, small) the measured ``U_R,k`` is the true one
    rotated by ``e^{−iε_k}``, so the set difference is ``ΔU_R − i·D`` with ``D = ⟨ε U_R⟩_after −
    ⟨ε U_R⟩_before`` (length-weighted set means) and the event phase moves by
    ``Re(D·conj(ΔU_R))/|ΔU_R|²``: the after-set error for an acceleration from rest, the
    before-set error for a stop, a mixture for turns. ε is the unit-gain Schuler response to
    the GPS north velocity (:func:`adcpkit.stages.heading.schuler_regressor_deg`, started in steady
    state at the first north velocity); the value returned
    is relative to its length-weighted mean over the ensembles underway (GPS speed ≥
    `underway_speed`), the part of the gyro error a constant calibration keeps.
    """
    # the heading stage's unit-gain Schuler filter (heading.schuler_regressor_deg), but started
    # in steady state at the first north velocity: a record that begins underway has no step at
    # its start (from rest, the filter would see one; on 2-day cruises starting at 6 m/s north
    # that put the mean underway 9 % high)
    from adcpkit.stages.heading import schuler_filtered, schuler_forcing, ship_velocity_from_positions

    l0, l1, r0, r1 = sets
    forcing = schuler_forcing(cruise, 60.0)
    if forcing is None:
        return np.zeros(K.size)
    grid_s, u1, gm, tm = forcing
    eps = schuler_filtered((grid_s, u1 - u1[0], gm, tm), SCHULER_PERIOD_S, damping_hours)
    eps = np.where(np.isfinite(eps), eps, 0.0)
    ve, vn = ship_velocity_from_positions(cruise)
    under = np.hypot(ve, vn) >= underway_speed
    wu = np.where(under & np.isfinite(length), length, 0.0)
    m = float(np.sum(wu * eps) / np.sum(wu)) if np.sum(wu) > 0 else 0.0
    w = np.where(ur_ok, length, 0.0)
    cw = np.r_[0.0, np.cumsum(w)]
    ce = np.r_[0.0, np.cumsum(np.where(ur_ok, eps * UR * length, 0.0))]

    def set_mean(a, b):
        with np.errstate(invalid="ignore", divide="ignore"):
            return (ce[K + b + 1] - ce[K + a]) / (cw[K + b + 1] - cw[K + a])

    D = set_mean(r0, r1) - set_mean(l0, l1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ph = (D * np.conj(dU_R)).real / np.abs(dU_R) ** 2
    return np.where(np.isfinite(ph), ph - m, 0.0)


# --------------------------------------------------------------------------------------------
# Editing and statistics
# --------------------------------------------------------------------------------------------

def edit_points(events: xr.Dataset, *, clip_amp: float = 0.04, clip_ph: float = 3.0,
                clip_var: float = 0.05, clip_dt: float = 60.0,
                clip_u: tuple[float, float] = (-100.0, 100.0),
                clip_v: tuple[float, float] = (-100.0, 100.0)) -> np.ndarray:
    """The ``adcpcal``/``Wtplot`` editing mask: True for the points kept (method notes §5.7).

    Single pass, medians over the NaN-free rows, strict inequalities combined with AND, event
    types pooled. Fewer than 2 NaN-free rows keep nothing.

    Parameters
    ----------
    events : xarray.Dataset
        From :func:`watertrack_events`.
    clip_amp : float, keyword-only
        Half-width about the median amplitude (default 0.04).
    clip_ph : float, keyword-only
        Half-width about the median phase, degrees (default 3).
    clip_var : float, keyword-only
        Upper bound of ``mvar``, (m/s)² (default 0.05 as pycurrents; [P10] used 0.07).
    clip_dt : float, keyword-only
        Half-width about the median ``dt``, s (default 60).
    clip_u, clip_v : (float, float), keyword-only
        Open bounds of ``du`` and ``dv``, m/s (default ±100: a no-op).

    Returns
    -------
    numpy.ndarray of bool, one per event
    """
    du, dv = events["du"].values, events["dv"].values
    amp, ph = events["amp"].values, events["ph"].values
    dt, mvar = events["dt"].values, events["mvar"].values
    valid = np.isfinite(du) & np.isfinite(dv) & np.isfinite(amp) & np.isfinite(ph)
    keep = np.zeros(valid.size, bool)
    if valid.sum() < 2:
        return keep
    med_amp, med_ph, med_dt = (np.median(x[valid]) for x in (amp, ph, dt))
    with np.errstate(invalid="ignore"):
        keep = (valid & (np.abs(amp - med_amp) < clip_amp) & (np.abs(ph - med_ph) < clip_ph)
                & (mvar < clip_var) & (np.abs(dt - med_dt) < clip_dt)
                & (du > clip_u[0]) & (du < clip_u[1]) & (dv > clip_v[0]) & (dv < clip_v[1]))
    return keep


def _trend(t, y):
    """(intercept at t̄, slope per day, SE of the slope per day, t̄) as Wtplot ``get_stats``."""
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


def _n_eff(t, y):
    """N(1−ρ)/(1+ρ) with ρ the lag-1 autocorrelation of the time-ordered deviations (ρ ≤ 0 → N)."""
    n = y.size
    if n < 3:
        return float(n)
    r = y[np.argsort(t)] - np.mean(y)
    den = np.sum(r * r)
    rho = float(np.sum(r[1:] * r[:-1]) / den) if den > 0 else 0.0
    return float(n * (1 - rho) / (1 + rho)) if rho > 0 else float(n)


def _describe(x):
    n = x.size
    if n == 0:
        return np.nan, np.nan, np.nan
    return float(np.median(x)), float(np.mean(x)), float(np.std(x, ddof=1)) if n > 1 else np.nan


@dataclass(frozen=True)
class WaterTrackResult:
    """Result of :func:`watertrack_calibration` (method notes §5.7–5.9).

    Angles are degrees counter-clockwise (gyro forward axis to transducer forward axis); the
    amplitude multiplies the measured velocity. "Edited points" are the points kept by the
    editing (CODAS wording).

    Attributes
    ----------
    events : xarray.Dataset
        Every calibration point of the selection (:func:`watertrack_events` columns) with the
        boolean ``edited`` mask (True = kept).
    parameters : Mapping
        Event-search and estimate parameters (the events' attrs).
    clip_amp, clip_ph, clip_var, clip_dt : float
        Editing thresholds: amplitude (1), phase (degrees), ``mvar`` ((m/s)²), dt (s).
    clip_u, clip_v : (float, float)
        Open bounds of ``du``, ``dv`` (m/s).
    selection : str
        Which points entered the editing ("all points", or the subset description).
    n_used, n_total : int
        Points kept by the editing, of points in the selection.
    amplitude, amplitude_se : float
        Mean of the edited amplitudes and its SE ``s/√N`` (default estimate).
    phase_deg, phase_se_deg : float
        Mean of the edited phases and its SE, degrees: ``hypot(s/√N, phase_se_heading_deg)``.
    amplitude_std, phase_std_deg : float
        Standard deviations (N − 1) of the edited points.
    amplitude_median, amplitude_median_se, phase_median_deg, phase_median_se_deg : float
        Medians and their SE ``1.2533·s/√N`` (Gaussian).
    amplitude_ls, amplitude_ls_se, phase_ls_deg, phase_ls_se_deg : float
        Pooled least squares ``ẑ = Σ conj(ΔU_R)·ΔU_GPS / Σ|ΔU_R|²`` over the edited points and
        SE ``σ_v/√Σ|ΔU_R|²`` (σ_v the per-component residual rms, 2N − 2 degrees of freedom).
    t_mean : float
        Mean decimal day of the edited points (the trend origin t̄).
    amplitude_intercept, phase_intercept_deg : float
        Trend values at t̄.
    amplitude_slope_per_day, amplitude_slope_per_day_se : float
        Linear trend of the amplitude, 1/day, and its SE (residual-based).
    phase_slope_per_day, phase_slope_per_day_se : float
        Linear trend of the phase, degrees/day, and its SE.
    amplitude_n_eff, phase_n_eff : float
        Effective numbers of independent points from the lag-1 autocorrelation.
    dt_median_s : float
        Median time shift of the edited points, s ("fix − PC").
    stats : pandas.DataFrame
        median, mean, std of amp, ph, dt, var, mvar, du, dv over the edited points (the
        ``adcpcal.out`` table).
    by_type : pandas.DataFrame
        Per event type (updn): n of N, mean and std of amp and ph (diagnostic).
    phase_se_heading_deg : float
        Heading-correction part of `phase_se_deg`, degrees: from the events' ``ph_hdg_se``
        (the cruise's ``heading_correction_se``), fully correlated within one filled run of the
        heading correction (``hdg_gap``), independent otherwise; 0 when the cruise records no
        heading uncertainty; NaN when an edited point has none (``ph_hdg_se`` NaN).
    schuler_gain, schuler_gain_se : float
        Gyro-only cruises (``parameters["schuler_correction"]`` 1): the posterior gain K of the
        predicted Schuler deflection and its sd (dimensionless); the phases entering every
        phase statistic are ``ph − K·ph_schuler``. NaN when the correction is off.
    phase_se_schuler_deg : float
        Part of `phase_se_deg` from the uncertainty of K, ``|mean ph_schuler|·sd(K)``, degrees
        (0 when the correction is off).
    notes : tuple of str
        Why an SE is withheld (NaN): fewer than :data:`MIN_POINTS_FOR_SE` edited points, a
        point without a heading uncertainty, a trend over fewer than
        :data:`MIN_POINTS_FOR_TREND` points or :data:`MIN_DAYS_FOR_TREND` day. Also in
        ``summary()`` and Table 4's ``attrs["notes"]``.
    """

    events: xr.Dataset
    parameters: Mapping
    clip_amp: float
    clip_ph: float
    clip_var: float
    clip_dt: float
    clip_u: tuple[float, float]
    clip_v: tuple[float, float]
    selection: str
    n_used: int
    n_total: int
    amplitude: float
    amplitude_se: float
    phase_deg: float
    phase_se_deg: float
    amplitude_std: float
    phase_std_deg: float
    amplitude_median: float
    amplitude_median_se: float
    phase_median_deg: float
    phase_median_se_deg: float
    amplitude_ls: float
    amplitude_ls_se: float
    phase_ls_deg: float
    phase_ls_se_deg: float
    t_mean: float
    amplitude_intercept: float
    phase_intercept_deg: float
    amplitude_slope_per_day: float
    amplitude_slope_per_day_se: float
    phase_slope_per_day: float
    phase_slope_per_day_se: float
    amplitude_n_eff: float
    phase_n_eff: float
    dt_median_s: float
    stats: pd.DataFrame = field(repr=False)
    by_type: pd.DataFrame = field(repr=False)
    phase_se_heading_deg: float = 0.0
    schuler_gain: float = float("nan")
    schuler_gain_se: float = float("nan")
    phase_se_schuler_deg: float = 0.0
    notes: tuple[str, ...] = ()

    # ---- derived quantities
    @property
    def amplitude_slope_30d(self) -> float:
        """Amplitude trend over 30 days, ``30·a₁`` ([P10] Table 4 "slope")."""
        return 30.0 * self.amplitude_slope_per_day

    @property
    def amplitude_slope_30d_se(self) -> float:
        """SE of the 30-day amplitude trend (10.1)."""
        return 30.0 * self.amplitude_slope_per_day_se

    @property
    def phase_slope_30d_deg(self) -> float:
        """Phase trend over 30 days, degrees."""
        return 30.0 * self.phase_slope_per_day

    @property
    def phase_slope_30d_se_deg(self) -> float:
        """SE of the 30-day phase trend, degrees."""
        return 30.0 * self.phase_slope_per_day_se

    @property
    def amplitude_se_eff(self) -> float:
        """SE of the mean amplitude with N_eff (correlated points, §5.9)."""
        return self.amplitude_std / np.sqrt(self.amplitude_n_eff) if self.amplitude_n_eff > 0 else np.nan

    @property
    def phase_se_eff_deg(self) -> float:
        """SE of the mean phase with N_eff, degrees."""
        return self.phase_std_deg / np.sqrt(self.phase_n_eff) if self.phase_n_eff > 0 else np.nan

    @property
    def schuler_corrected(self) -> bool:
        """Whether the phase statistics remove ``K·ph_schuler`` (gyro-only cruise)."""
        return bool(self.parameters.get("schuler_correction", 0)) and np.isfinite(self.schuler_gain)

    def phases_used(self, events: xr.Dataset | None = None) -> np.ndarray:
        """The per-point phases every phase statistic uses, degrees counter-clockwise: ``ph``,
        minus ``schuler_gain·ph_schuler`` on a Schuler-corrected (gyro-only) result.

        Parameters
        ----------
        events : xarray.Dataset, optional
            Points of this result (default: all of ``events``).
        """
        ev = self.events if events is None else events
        ph = ev["ph"].values.astype(float)
        if self.schuler_corrected and "ph_schuler" in ev:
            ph = ph - self.schuler_gain * ev["ph_schuler"].values
        return ph

    @property
    def keep_rate(self) -> float:
        """n_used / n_total."""
        return self.n_used / self.n_total if self.n_total else np.nan

    @property
    def edited(self) -> xr.Dataset:
        """The edited (kept) points."""
        return self.events.isel(event=np.flatnonzero(self.events["edited"].values))

    # ---- subsets
    def subset(self, *, source_max: int | None = None, updn: int | Sequence[int] | None = None,
               time_range: tuple[float, float] | None = None, label: str | None = None,
               warn: bool = True) -> WaterTrackResult:
        """Re-edit and re-summarise a subset of the points (as [P10] did: select, then edit).

        Parameters
        ----------
        source_max : int, keyword-only
            Keep events whose worst heading-correction source is at most this (1: "no
            attitude gaps", i.e. no ensemble of the window filled by the model).
        updn : int or sequence of int, keyword-only
            Keep these event types (+1, −1, +2, −2).
        time_range : (float, float), keyword-only
            Keep ``t0 <= t <= t1`` (decimal days).
        label : str, keyword-only
            Description of the selection (default: built from the criteria).
        warn : bool, keyword-only
            Warn when no point survives (default True).
        """
        ev = self.events
        keep = np.ones(ev.sizes["event"], bool)
        desc = []
        if source_max is not None:
            keep &= ev["source_max"].values <= source_max
            desc.append(f"source <= {source_max}")
        if updn is not None:
            keep &= np.isin(ev["updn"].values, np.atleast_1d(updn))
            desc.append(f"updn in {list(np.atleast_1d(updn))}")
        if time_range is not None:
            keep &= (ev["t"].values >= time_range[0]) & (ev["t"].values <= time_range[1])
            desc.append(f"t in [{time_range[0]}, {time_range[1]}]")
        label = label or (", ".join(desc) if desc else self.selection)
        sub = ev.isel(event=np.flatnonzero(keep)).drop_vars("edited", errors="ignore")
        return _summarise(sub, self.thresholds, label, warn=warn)

    @property
    def thresholds(self) -> dict:
        """The editing thresholds as keyword arguments of :func:`edit_points`."""
        return dict(clip_amp=self.clip_amp, clip_ph=self.clip_ph, clip_var=self.clip_var,
                    clip_dt=self.clip_dt, clip_u=self.clip_u, clip_v=self.clip_v)

    # ---- views
    def table4(self, rotated: WaterTrackResult | None = None,
               unrotated: WaterTrackResult | None = None) -> pd.DataFrame:
        """[P10] Table 4: rows "all points", "no attitude gaps", "all, no rotation".

        Parameters
        ----------
        rotated : WaterTrackResult, optional
            Result on the heading-corrected cruise (default: this result).
        unrotated : WaterTrackResult, optional
            Result on the cruise without heading correction (row omitted when None).
        """
        return table4(self if rotated is None else rotated, unrotated)

    def cal_text(self) -> str:
        """The CODAS ``.cal`` file: a ``#`` header and one line of the 11 columns per point,
        readable with ``np.loadtxt(..., dtype=WTPLOT_DTYPE, comments="#")`` (pycurrents
        ``Wtplot.get_data``)."""
        ev = self.events
        lines = ["# adcpkit water-track calibration points (timslip .cal columns)",
                 "# updn t nabs nfix du dv var mvar dt amp ph"]
        cols = [ev[c].values for c in CAL_COLUMNS]
        for row in zip(*cols):
            lines.append(_CAL_FORMAT % row)
        return "\n".join(lines) + "\n"

    def adcpcal_text(self, title: str = " ADCP watertrack calibration", *, comment: str = "#",
                     when: str | None = None) -> str:
        """The 20-line ``adcpcal.out`` block of pycurrents ``Wtplot`` (method notes §8.4).

        Parameters
        ----------
        title : str
            First line, written verbatim (default " ADCP watertrack calibration", with the
            leading space that parsers expect).
        comment : str, keyword-only
            Comment character of the second line (``'#' + comment``; default "#").
        when : str, keyword-only
            Text after "Calculation done at" (default ``time.asctime()``).

        Returns
        -------
        str
            Exactly 20 lines (the last empty), amplitude at line index 12, phase at 13.
        """
        ev = self.events
        kept = self.edited
        t_all = ev["t"].values
        trange = (t_all[0], t_all[-1]) if t_all.size else (np.nan, np.nan)
        when = _time.asctime() if when is None else when
        out = [title,
               "#" + comment,
               " Time range %6.2f to %6.2f" % trange,
               "   Calculation done at %s" % when,
               "   delta-u min = %6.2f, max = %6.2f" % tuple(self.clip_u),
               "   delta-v min = %6.2f, max = %6.2f" % tuple(self.clip_v),
               "   clip_amp = %4.2f,  clip_ph = %4.1f" % (self.clip_amp, self.clip_ph),
               "   clip_dt = %4.0f,  clip_var = %5.3f" % (self.clip_dt, self.clip_var),
               "Number of edited points: %3.0f out of %3.0f" % (self.n_used, self.n_total),
               "   amp   = %6.4f  + %6.4f (t - %5.1f)" % (self.amplitude_intercept,
                                                          self.amplitude_slope_per_day, self.t_mean),
               "   phase = %6.2f  + %6.4f (t - %5.1f)" % (self.phase_intercept_deg,
                                                          self.phase_slope_per_day, self.t_mean),
               "            median     mean      std"]
        labels = {"amp": "amplitude", "ph": "phase", "dt": "nav - pc", "var": "var",
                  "mvar": "min var", "du": "delta-u", "dv": "delta-v"}
        for name, lab in labels.items():
            med, mean, std = _describe(self.phases_used(kept) if name == "ph" else kept[name].values)
            out.append("%-10s %7.4f  %7.4f  %7.4f" % (lab, med, mean, std))
        out.append("")
        return "\n".join(out) + "\n"

    def edited_text(self) -> str:
        """The edited (kept) points, ``'%10.4f  %10.3f   %10.3f'`` (t, amp, ph), with a header.

        Unlike pycurrents' ``wtcal_edited.txt`` (which holds all unedited points), this holds
        only the points kept by the editing; write it as e.g. ``wtcal_kept_points.txt``.
        """
        kept = self.edited
        lines = ["#decimal_day   amplitude     phase   (points kept by the editing"
                 + ("; phase Schuler-corrected)" if self.schuler_corrected else ")")]
        for row in zip(kept["t"].values, kept["amp"].values, self.phases_used(kept)):
            lines.append("%10.4f  %10.3f   %10.3f" % row)
        return "\n".join(lines) + "\n"

    def scalars(self) -> dict:
        """The scalar results as a dict (names as the fields and properties)."""
        names = ["n_used", "n_total", "amplitude", "amplitude_se", "phase_deg", "phase_se_deg",
                 "amplitude_std", "phase_std_deg", "amplitude_median", "amplitude_median_se",
                 "phase_median_deg", "phase_median_se_deg", "amplitude_ls", "amplitude_ls_se",
                 "phase_ls_deg", "phase_ls_se_deg", "t_mean", "amplitude_intercept",
                 "phase_intercept_deg", "amplitude_slope_per_day", "amplitude_slope_per_day_se",
                 "phase_slope_per_day", "phase_slope_per_day_se", "amplitude_slope_30d",
                 "amplitude_slope_30d_se", "phase_slope_30d_deg", "phase_slope_30d_se_deg",
                 "amplitude_n_eff", "phase_n_eff", "amplitude_se_eff", "phase_se_eff_deg",
                 "dt_median_s", "clip_amp", "clip_ph", "clip_var", "clip_dt", "phase_se_heading_deg",
                 "schuler_gain", "schuler_gain_se", "phase_se_schuler_deg"]
        return {k: getattr(self, k) for k in names}

    def to_xarray(self) -> xr.Dataset:
        """The points as a netCDF-ready Dataset (``edited`` as int8 0/1), scalar results and
        thresholds in attrs: ``result.to_xarray().to_netcdf(path)``."""
        ds = self.events.copy()
        ds["edited"] = ("event", ds["edited"].values.astype(np.int8),
                        dict(_EVENT_ATTRS["edited"], flag_values=np.array([0, 1], np.int8),
                             flag_meanings="rejected kept"))
        attrs = dict(ds.attrs)
        for k, v in self.scalars().items():
            attrs[k] = int(v) if isinstance(v, (int, np.integer)) else float(v)
        attrs["clip_u"] = np.asarray(self.clip_u, float)
        attrs["clip_v"] = np.asarray(self.clip_v, float)
        attrs["selection"] = self.selection
        attrs["notes"] = "; ".join(self.notes)
        ds.attrs = attrs
        return ds

    def summary(self) -> str:
        """A short text report: counts, the three estimators, scatter, trends, dt, per type."""
        s = self
        lines = [
            f"water-track calibration ({s.selection}): {s.n_used} of {s.n_total} points kept "
            f"(clip_amp {s.clip_amp:g}, clip_ph {s.clip_ph:g} deg, clip_var {s.clip_var:g} (m/s)^2, "
            f"clip_dt {s.clip_dt:g} s)",
            f"  amplitude  mean {s.amplitude:.4f} +- {s.amplitude_se:.4f}   median "
            f"{s.amplitude_median:.4f} +- {s.amplitude_median_se:.4f}   pooled LS "
            f"{s.amplitude_ls:.4f} +- {s.amplitude_ls_se:.4f}   std {s.amplitude_std:.4f}",
            f"  phase      mean {s.phase_deg:.3f} +- {s.phase_se_deg:.3f}   median "
            f"{s.phase_median_deg:.3f} +- {s.phase_median_se_deg:.3f}   pooled LS "
            f"{s.phase_ls_deg:.3f} +- {s.phase_ls_se_deg:.3f}   std {s.phase_std_deg:.3f}  "
            "(degrees counter-clockwise)",
            f"  trend over 30 days: amplitude {s.amplitude_slope_30d:+.4f} +- "
            f"{s.amplitude_slope_30d_se:.4f}, phase {s.phase_slope_30d_deg:+.3f} +- "
            f"{s.phase_slope_30d_se_deg:.3f} deg (t - {s.t_mean:.1f})",
            f"  N_eff: amplitude {s.amplitude_n_eff:.1f}, phase {s.phase_n_eff:.1f}; "
            f"median dt (fix - PC) {s.dt_median_s:.1f} s",
            "  by event type:",
        ]
        lines += ["    " + ln for ln in s.by_type.to_string().splitlines()]
        if s.parameters.get("schuler_correction", 0) and np.isfinite(s.schuler_gain):
            lines.append(f"  gyro only: phases corrected for the predicted Schuler deflection, gain K = "
                         f"{s.schuler_gain:.2f} +- {s.schuler_gain_se:.2f} (prior "
                         f"{SCHULER_GAIN_PRIOR[0]:g} +- {SCHULER_GAIN_PRIOR[1]:g}); its uncertainty "
                         f"adds {s.phase_se_schuler_deg:.3f} deg to the phase SE")
        lines += [f"  note: {n}" for n in s.notes]
        return "\n".join(lines)


def _pooled_ls(ev: xr.Dataset, prior: float, rot_deg=None):
    """Pooled LS over the points of `ev`; `rot_deg` (per point, degrees) is removed from the
    GPS jumps first (the Schuler correction)."""
    n = ev.sizes["event"]
    if n == 0 or "du_gps" not in ev:
        return (np.nan,) * 4
    dR = ev["du"].values + 1j * ev["dv"].values
    dG = ev["du_gps"].values + 1j * ev["dv_gps"].values
    if rot_deg is not None:
        dG = dG * np.exp(-1j * np.deg2rad(rot_deg))
    sxx = np.sum(np.abs(dR) ** 2)
    z = np.sum(np.conj(dR) * dG) / sxx
    ph = prior + float(_wrap(np.rad2deg(np.angle(z)) - prior))
    if n < 2:
        return float(abs(z)), np.nan, ph, np.nan
    sv = np.sqrt(np.sum(np.abs(dG - z * dR) ** 2) / (2 * n - 2))
    se = float(sv / np.sqrt(sxx))
    return float(abs(z)), se, ph, float(np.rad2deg(se / abs(z)))


def _heading_se_of_mean(kept: xr.Dataset) -> float:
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


def _schuler_gain(g: np.ndarray, y: np.ndarray):
    """Posterior mean and sd of the Schuler gain K in ``y_i = a + K·g_i + e_i`` (flat prior on
    a, :data:`SCHULER_GAIN_PRIOR` on K, e_i white with the residual variance).

    [DERIVED] Conjugate normal regression: ``var(K) = 1/(S_gg/s² + 1/σ_K²)``, ``K =
    var(K)·(S_gy/s² + K₀/σ_K²)`` with centred sums; ``s²`` is re-estimated from the
    residuals of the posterior mean twice. Zero residuals (noise-free points): the exact least
    squares gain when the g_i differ, else the prior.
    """
    k0, sk = SCHULER_GAIN_PRIOR
    gc, yc = g - g.mean(), y - y.mean()
    sgg, sgy = float(np.sum(gc * gc)), float(np.sum(gc * yc))
    n = y.size
    if n < 2:
        return k0, sk
    # exact points (zero scatter to round-off): the least-squares gain, or the prior without
    # any spread of g
    k_ls = sgy / sgg if sgg > 0 else 0.0
    tiny = (1e-12 * max(1.0, float(np.max(np.abs(y))))) ** 2 * n
    if float(np.sum((yc - k_ls * gc) ** 2)) <= tiny:
        return (float(k_ls), 0.0) if sgg > 0 else (k0, sk)
    k = k0
    var_k = sk ** 2
    for _ in range(3):
        s2 = max(float(np.sum((yc - k * gc) ** 2)) / max(n - 1, 1), tiny / n)
        var_k = 1.0 / (sgg / s2 + 1.0 / sk ** 2)
        k = var_k * (sgy / s2 + k0 / sk ** 2)
    return float(k), float(np.sqrt(var_k))


def _summarise(events: xr.Dataset, thresholds: dict, selection: str, *,
               warn: bool = True) -> WaterTrackResult:
    keep = edit_points(events, **thresholds)
    ev = events.assign(edited=("event", keep, dict(_EVENT_ATTRS["edited"])))
    kept = ev.isel(event=np.flatnonzero(keep))
    n_used, n_total = int(keep.sum()), int(ev.sizes["event"])
    notes: list[str] = []
    if n_used == 0 and warn:
        valid = int(np.sum(np.isfinite(ev["amp"].values) & np.isfinite(ev["ph"].values)))
        why = (f"only {valid} valid point(s); editing needs at least 2" if valid < 2 else
               "every point was edited out; check the thresholds (clip_var applies to mvar, "
               "(m/s)^2) and the heading correction")
        warnings.warn(f"water-track calibration ({selection}): {why}; the result has n_used = 0 "
                      f"and NaN estimates ({n_total} points in the selection)",
                      CalibrationQualityWarning, stacklevel=3)
    t = kept["t"].values
    amp, ph_raw = kept["amp"].values, kept["ph"].values
    # gyro-only cruises: remove K·ph_schuler, K fitted against its prior (module docstring)
    k_sch, k_sch_se, p_sch = np.nan, np.nan, 0.0
    schuler_on = bool(ev.attrs.get("schuler_correction", 0)) and "ph_schuler" in kept
    g = kept["ph_schuler"].values.astype(float) if schuler_on else np.zeros(n_used)
    if schuler_on and n_used >= 2:
        k_sch, k_sch_se = _schuler_gain(g, ph_raw)
        p_sch = abs(float(np.mean(g))) * k_sch_se
    elif schuler_on:
        k_sch, k_sch_se = SCHULER_GAIN_PRIOR
    ph = ph_raw - (k_sch * g if schuler_on and n_used else 0.0)
    a_med, a_mean, a_std = _describe(amp)
    p_med, p_mean, p_std = _describe(ph)
    root_n = np.sqrt(n_used) if n_used else np.nan
    p_hdg = _heading_se_of_mean(kept)
    a0, a1, a1_se, tm = _trend(t, amp)
    p0, p1, p1_se, _ = _trend(t, ph)
    prior = float(ev.attrs.get("phase_prior_deg", 0.0))
    als, als_se, pls, pls_se = _pooled_ls(kept, prior, k_sch * g if schuler_on and n_used else None)
    # SEs that cannot be honest are withheld (NaN) and the notes say why
    honest = n_used >= MIN_POINTS_FOR_SE
    if 2 <= n_used < MIN_POINTS_FOR_SE:
        notes.append(f"only {n_used} edited point(s): no standard errors (an SE from fewer than "
                     f"{MIN_POINTS_FOR_SE} points is itself too uncertain: s/sqrt(N) of N points has "
                     "z-std sqrt((N-1)/(N-3)), infinite at N = 3)")
        als_se = pls_se = np.nan
    if n_used >= 2 and not np.isfinite(p_hdg):
        bad = int(np.sum(~np.isfinite(kept["ph_hdg_se"].values)))
        notes.append(f"{bad} edited point(s) without a heading-correction uncertainty (fewer than "
                     f"{MIN_HDG_SE_ENSEMBLES} ensembles of the window carry heading_correction_se): "
                     "no phase standard error")
    span = float(np.ptp(t)) if n_used else 0.0
    if n_used >= 2 and (n_used < MIN_POINTS_FOR_TREND or span < MIN_DAYS_FOR_TREND):
        notes.append(f"trend over {n_used} point(s) spanning {span:.2f} days: no trend standard errors "
                     f"(needs >= {MIN_POINTS_FOR_TREND} points over >= {MIN_DAYS_FOR_TREND:g} day: the "
                     "residuals are correlated over about a day, method notes §5.9)")
        a1_se = p1_se = np.nan
    stats = pd.DataFrame({name: _describe(x) for name, x in
                          [("amp", amp), ("ph", ph)] + [(nm, kept[nm].values)
                                                        for nm in ("dt", "var", "mvar", "du", "dv")]},
                         index=["median", "mean", "std"]).T
    ph_all = ev["ph"].values - (k_sch * ev["ph_schuler"].values if schuler_on and n_used else 0.0)
    rows = []
    for kind in (1, -1, 2, -2):
        sel = ev["updn"].values == kind
        k = sel & keep
        rows.append({"updn": kind, "n": int(k.sum()), "N": int(sel.sum()),
                     "mean A": float(np.mean(ev["amp"].values[k])) if k.any() else np.nan,
                     "std A": float(np.std(ev["amp"].values[k], ddof=1)) if k.sum() > 1 else np.nan,
                     "mean φ": float(np.mean(ph_all[k])) if k.any() else np.nan,
                     "std φ": float(np.std(ph_all[k], ddof=1)) if k.sum() > 1 else np.nan})
    by_type = pd.DataFrame(rows).set_index("updn")
    p_stat = np.sqrt(p_std ** 2 / n_used + p_sch ** 2) if n_used > 1 else np.nan
    return WaterTrackResult(
        events=ev, parameters=dict(events.attrs), selection=selection,
        clip_amp=float(thresholds["clip_amp"]), clip_ph=float(thresholds["clip_ph"]),
        clip_var=float(thresholds["clip_var"]), clip_dt=float(thresholds["clip_dt"]),
        clip_u=tuple(float(x) for x in thresholds["clip_u"]),
        clip_v=tuple(float(x) for x in thresholds["clip_v"]),
        n_used=n_used, n_total=n_total,
        amplitude=a_mean, amplitude_se=a_std / root_n if honest else np.nan,
        phase_deg=p_mean, phase_se_deg=np.hypot(p_stat, p_hdg) if honest else np.nan,
        amplitude_std=a_std, phase_std_deg=p_std,
        amplitude_median=a_med, amplitude_median_se=1.2533 * a_std / root_n if honest else np.nan,
        phase_median_deg=p_med,
        phase_median_se_deg=np.hypot(1.2533 * p_std / root_n, p_sch) if honest else np.nan,
        amplitude_ls=als, amplitude_ls_se=als_se, phase_ls_deg=pls, phase_ls_se_deg=pls_se,
        t_mean=tm, amplitude_intercept=a0, phase_intercept_deg=p0,
        amplitude_slope_per_day=a1, amplitude_slope_per_day_se=a1_se,
        phase_slope_per_day=p1, phase_slope_per_day_se=p1_se,
        amplitude_n_eff=_n_eff(t, amp), phase_n_eff=_n_eff(t, ph),
        dt_median_s=float(np.median(kept["dt"].values)) if n_used else np.nan,
        stats=stats, by_type=by_type, phase_se_heading_deg=p_hdg,
        schuler_gain=float(k_sch), schuler_gain_se=float(k_sch_se), phase_se_schuler_deg=float(p_sch),
        notes=tuple(notes),
    )


def watertrack_calibration(
    cruise: xr.Dataset,
    *,
    average_seconds: float | None = 300.0,
    n_refs: int = 9,
    i_ref: tuple[int, int, int, int] = (1, 3, 6, 8),
    up_thresh: float = 3.0,
    down_thresh: float = 3.0,
    turn_speed: float = 2.0,
    turn_thresh: float = 60.0,
    dtmax: float = 360.0,
    min_n_fixes: int | None = None,
    steady_thresh: float | None = None,
    reference_bins: tuple[int, int] = (5, 20),
    pg_min: float = 30.0,
    shift_range_s: float = 120.0,
    shift_step_s: float = 2.5,
    use_shifted_times: Literal["no", "yes"] | float = "no",
    phase_prior_deg: float = 0.0,
    var_scale: Literal["none", "median"] | complex = "median",
    clip_amp: float = 0.04,
    clip_ph: float = 3.0,
    clip_var: float = 0.05,
    clip_dt: float = 60.0,
    clip_u: tuple[float, float] = (-100.0, 100.0),
    clip_v: tuple[float, float] = (-100.0, 100.0),
    source_max: int | None = None,
    time_range: tuple[float, float] | None = None,
    schuler_correction: Literal["auto"] | bool = "auto",
    schuler_damping_hours: float = SCHULER_DAMPING_HOURS,
) -> WaterTrackResult:
    """Water-track calibration of a cruise: events, editing and statistics (method notes §5).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset, normally heading-corrected (:func:`adcpkit.core.rotation.rotate` with a
        heading correction; its ``heading_correction_source`` gives the "no attitude gaps"
        subset). Not modified.
    average_seconds : float or None, keyword-only
        Average shorter ensembles to this length first (default 300 s, pitfall 15; ensembles
        already that long are kept as they are). None: use the ensembles as given.
    n_refs, i_ref, up_thresh, down_thresh, turn_speed, turn_thresh, dtmax, min_n_fixes, \
steady_thresh, reference_bins, pg_min, shift_range_s, shift_step_s, use_shifted_times, \
phase_prior_deg, var_scale, schuler_correction, schuler_damping_hours
        Event search and estimate, keyword-only: see :func:`watertrack_events` (defaults:
        [P10] window 9, (1, 3, 6, 8); thresholds 3 m/s, 3 m/s, 2 m/s, 60°; dtmax 360 s; the
        Schuler correction on gyro-only cruises, damping 1.5 h).
    clip_amp, clip_ph, clip_var, clip_dt, clip_u, clip_v
        Editing, keyword-only: see :func:`edit_points` (defaults 0.04, 3°, 0.05 (m/s)² —
        pycurrents; [P10] used 0.07 —, 60 s, ±100 m/s).
    source_max : int, keyword-only
        Keep only events whose worst heading-correction source is at most this before editing
        (1 = "no attitude gaps"). Default: all events.
    time_range : (float, float), keyword-only
        Keep only events with ``t0 <= t <= t1`` (decimal days) before editing.

    Returns
    -------
    WaterTrackResult
        Estimates (edited mean by default; median and pooled LS as fields), SEs, scatter,
        trends, the points with their ``edited`` mask and the CODAS text views.

    Raises
    ------
    InsufficientDataError
        When no water-track event is found, or the reference layer has no data.
    """
    if average_seconds is not None:
        cruise = average_ensembles(cruise, average_seconds)
    events = watertrack_events(
        cruise, n_refs=n_refs, i_ref=i_ref, up_thresh=up_thresh, down_thresh=down_thresh,
        turn_speed=turn_speed, turn_thresh=turn_thresh, dtmax=dtmax, min_n_fixes=min_n_fixes,
        steady_thresh=steady_thresh, reference_bins=reference_bins, pg_min=pg_min,
        shift_range_s=shift_range_s, shift_step_s=shift_step_s,
        use_shifted_times=use_shifted_times, phase_prior_deg=phase_prior_deg,
        var_scale=var_scale, schuler_correction=schuler_correction,
        schuler_damping_hours=schuler_damping_hours)
    if events.sizes["event"] == 0:
        raise InsufficientDataError(
            f"no water-track events in the cruise ({cruise.sizes['time']} ensembles): no window of "
            f"{n_refs} contiguous ensembles (spacing <= {dtmax:g} s) with a centred speed change > "
            f"{up_thresh:g}/{down_thresh:g} m/s or a turn > {turn_thresh:g} deg at >= {turn_speed:g} m/s; "
            "lower the thresholds or check the reference layer and fixes")
    events.attrs["average_seconds"] = float("nan") if average_seconds is None else float(average_seconds)
    thresholds = dict(clip_amp=clip_amp, clip_ph=clip_ph, clip_var=clip_var, clip_dt=clip_dt,
                      clip_u=tuple(clip_u), clip_v=tuple(clip_v))
    result = _summarise(events, thresholds, "all points", warn=source_max is None and time_range is None)
    if source_max is not None or time_range is not None:
        result = result.subset(source_max=source_max, time_range=time_range)
    return result


def watertrack_statistics(events: xr.Dataset, *, clip_amp: float = 0.04, clip_ph: float = 3.0,
                          clip_var: float = 0.05, clip_dt: float = 60.0,
                          clip_u: tuple[float, float] = (-100.0, 100.0),
                          clip_v: tuple[float, float] = (-100.0, 100.0),
                          selection: str = "all points") -> WaterTrackResult:
    """Edit and summarise calibration points that already exist (e.g. read from a CODAS
    ``.cal`` file with :func:`events_from_cal`); the second half of :func:`watertrack_calibration`.

    Parameters
    ----------
    events : xarray.Dataset
        Points on ``event`` with at least the 11 ``.cal`` columns; the pooled least-squares
        estimate also needs ``du_gps``, ``dv_gps`` (NaN otherwise).
    clip_amp, clip_ph, clip_var, clip_dt, clip_u, clip_v : keyword-only
        Editing thresholds, see :func:`edit_points`.
    selection : str, keyword-only
        Description of the points (default "all points").
    """
    missing = [c for c in CAL_COLUMNS if c not in events]
    if missing:
        raise InsufficientDataError(f"events lack the .cal column(s) {missing}; expected {list(CAL_COLUMNS)}")
    if "source_max" not in events:
        events = events.assign(source_max=("event", np.full(events.sizes["event"], -1, np.int8),
                                           dict(_EVENT_ATTRS["source_max"])))
    thresholds = dict(clip_amp=clip_amp, clip_ph=clip_ph, clip_var=clip_var, clip_dt=clip_dt,
                      clip_u=tuple(clip_u), clip_v=tuple(clip_v))
    return _summarise(events.drop_vars("edited", errors="ignore"), thresholds, selection)


def events_from_cal(text: str) -> xr.Dataset:
    """Read the text of a CODAS ``.cal`` file (11 columns; ``%`` or ``#`` comments) into an
    events Dataset (the pycurrents ``Wtplot`` dtype :data:`WTPLOT_DTYPE`).

    Parameters
    ----------
    text : str
        File contents (not a path: ``events_from_cal(Path(p).read_text())``).
    """
    import io

    comment = "%" if any(ln.lstrip().startswith("%") for ln in text.splitlines()) else "#"
    rec = np.loadtxt(io.StringIO(text), dtype=WTPLOT_DTYPE, comments=comment, ndmin=1)
    ds = xr.Dataset({name: ("event", rec[name], dict(_EVENT_ATTRS[name])) for name in CAL_COLUMNS},
                    coords={"event": np.arange(rec.size)})
    ds.attrs = {"title": "water-track calibration points read from a .cal file",
                "Conventions": CONVENTIONS, "phase_prior_deg": 0.0}
    return ds


# --------------------------------------------------------------------------------------------
# Table 4
# --------------------------------------------------------------------------------------------

def _table4_row(r: WaterTrackResult) -> dict:
    return {"n": r.n_used, "N": r.n_total, "n of N": f"{r.n_used} of {r.n_total}",
            "mean A": r.amplitude, "SE A": r.amplitude_se, "mean φ": r.phase_deg,
            "SE φ": r.phase_se_deg, "std A": r.amplitude_std, "std φ": r.phase_std_deg,
            "slope A (30 d)": r.amplitude_slope_30d, "SE slope A (30 d)": r.amplitude_slope_30d_se,
            "slope φ (30 d)": r.phase_slope_30d_deg, "SE slope φ (30 d)": r.phase_slope_30d_se_deg}


def table4(rotated: WaterTrackResult, unrotated: WaterTrackResult | None = None, *,
           source_max: int = 1) -> pd.DataFrame:
    """[P10] Table 4 as a DataFrame (method notes §5.8).

    Rows: "all points" (`rotated`), "no attitude gaps" (`rotated` restricted to events whose
    window has no ensemble with a heading-correction source above `source_max`, then edited
    afresh, as [P10]: 155 of 172), "all, no rotation" (`unrotated`, when given). Columns
    :data:`TABLE4_COLUMNS`: counts, means and their SE, std (N − 1), 30-day slopes (30 × the
    per-day ``np.polyfit`` slope) and their SE; A dimensionless, φ degrees counter-clockwise.
    Render with ``to_csv``, ``to_latex`` or :func:`markdown_table`. An SE that cannot be
    honest is NaN; ``attrs["notes"]`` (row → text) says why, and :func:`markdown_table`
    prints those notes under the table.

    Parameters
    ----------
    rotated : WaterTrackResult
        Result on the heading-corrected cruise (all points).
    unrotated : WaterTrackResult, optional
        Result on the cruise without heading correction.
    source_max : int, keyword-only
        Worst source flag allowed in the "no attitude gaps" row (default 1: attitude or
        interpolated).
    """
    nog = rotated.subset(source_max=source_max, label="no attitude gaps")
    rows = {"all points": _table4_row(rotated), "no attitude gaps": _table4_row(nog)}
    rows_notes = {"no attitude gaps": nog.notes}
    if unrotated is not None:
        rows["all, no rotation"] = _table4_row(unrotated)
    notes = {"all points": rotated.notes, "no attitude gaps": rows_notes.pop("no attitude gaps")}
    if unrotated is not None:
        notes["all, no rotation"] = unrotated.notes
    df = pd.DataFrame.from_dict(rows, orient="index")[list(TABLE4_COLUMNS)]
    df.index.name = "description"
    df.attrs["notes"] = {k: "; ".join(v) for k, v in notes.items() if v}
    df.attrs["units"] = {"A": "1 (multiplies the measured velocity)",
                         "φ": "degrees counter-clockwise, gyro to transducer",
                         "slope": "change over 30 days (30 x per-day linear trend)"}
    return df


def markdown_table(df: pd.DataFrame, formats: Mapping[str, str] | None = None, *,
                   index: bool = True) -> str:
    """Render a DataFrame (Table 4 by default formats) as a Markdown pipe table.

    :func:`adcpkit.report.tables.markdown_table` with the Table 4 number formats.

    Parameters
    ----------
    df : pandas.DataFrame
        Table to render.
    formats : mapping of column name to format string, optional
        Overrides of the Table 4 formats.
    index : bool, keyword-only
        Include the index as the first column (default True).
    """
    text = _markdown_table(df, {**_TABLE4_FORMATS, **(formats or {})}, index=index)
    notes = df.attrs.get("notes") or {}
    if notes:
        text += "\n" + "".join(f"- {row}: {note}\n" for row, note in notes.items())
    return text

