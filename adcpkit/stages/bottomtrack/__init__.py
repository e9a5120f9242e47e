"""Bottom-track calibration: segments, the [P10] displacement fit, the CODAS Btplot estimator.

Stage 4 of the calibration chain (method notes §4, §8.2–8.3, §10.2). Entry points:

- :func:`bt_segments`: contiguous bottom-track segments after depth and speed editing (§4.1).
- :func:`fit_displacement`: the [P10] displacement (integrated) complex least-squares fit with
  intercept, eq. (4.3)–(4.5), with noise-model (GPS + BT random walk, the default), white,
  AR(1)-inflated or block-bootstrap standard errors; the velocity form (4.1)–(4.2) as an option.
- :func:`fit_btplot`: the CODAS ``Btplot`` compatibility estimator (§4.4): per-interval speed
  ratio and angle difference, two fixed passes of 2.5-σ editing, median/mean/std.
- :func:`bottomtrack_calibration`: all segments (and the attitude-only sub-periods of "mix"
  segments), rotated and unrotated, in a :class:`BottomTrackResult` whose ``table3()`` is the
  [P10] Table 3 and whose ``btcaluv_text()`` / ``edited_text()`` are the CODAS files.

Conventions, written once
-------------------------
``bt_u + i·bt_v`` is the **ship velocity over the ground** (earth coordinates, gyro heading, plus
whatever heading correction the cruise records). The fit returns ``z = A·e^{iφ}`` with
**navigation = z · bottom track** (truth over measured, the multiplier; pitfall 2); φ is in
degrees **counter-clockwise** from the gyro (keel) forward axis to the transducer forward axis
(pitfall 1). After an attitude heading correction φ is φ_transducer + β, relative to the antenna
array (pitfall 13). A BT sign error (RDI "bottom relative to ship") gives φ ≈ ±180° and is
reported with a :class:`~adcpkit.exceptions.CalibrationQualityWarning` (pitfall 4).

Design choices
--------------
- [DERIVED] BT integration: ensemble k covers ``(time_start[k], time[k]]``; short gaps between
  consecutive ensembles (≤ ``max_gap_s``) are split between the neighbours, so the integrated
  displacement D(t) is continuous and piecewise linear (constant velocity within an ensemble),
  and D at a fix time is interpolated inside the ensemble that contains it (§4.3).
- Fixes: the high-rate fixes when the cruise has them, else the ensemble start/end positions
  (:func:`adcpkit.core.navigation.fixes_from_cruise`). Local metres are path metres on WGS84: the
  running sum of the fix-to-fix displacements with the radii of curvature at each interval
  (:func:`adcpkit.core.geodesy.path_metres_from_lonlat`), what the integrated BT velocity measures.
  One metric factor at the mean latitude would err by tan(lat)·Δlat (issue 13).
- [ASSUMPTION] The AR(1) factor ``√((1+ρ)/(1−ρ))`` uses ρ, the lag-1 autocorrelation of the
  complex residual series. Displacement form: ρ̂ is biased low by about (2 + 4ρ)/M after the
  intercept-and-slope fit (a 16-seed check gave 0.03 for a true 0.19 at M = 22, 0.68 for 0.72
  at M = 164), so ``ρ = (M·ρ̂ + 2)/(M − 4)`` is used, floored at 0 (never deflate below the
  white-noise SE) and capped at 0.99. The velocity form keeps negative ρ, clipped to
  [−0.95, 0.99] (adjacent fix velocities share a fix, ρ ≈ −½ for white position noise, §4.2
  caveat). Pitfall 19.
- Velocity-form SEs (4.2) are conservative when position noise dominates: adjacent fix
  velocities share a fix, so the errors telescope (a 32-seed Monte Carlo,
  ``benchmarks/mc_bottomtrack.py``, gave a reported SE 2.6–6.7 times the true scatter). Use the
  displacement form for SEs.
- The fixes are used as given (GPS antenna). With a known lever arm, move them to the
  transducer first (:func:`adcpkit.core.navigation.translate_fixes`, pitfall 17): ``ω × r`` in turns
  otherwise enters the residuals. A is the BT scale factor; it is not forced to the water-track
  one (pitfall 14).
- SEs contain GPS and BT noise, plus the recorded ``heading_correction_se`` of the period when
  there is one (averaged with the fit's heading weights). [DERIVED] A heading error ε_k in
  ensemble k moves the fitted phase by ``Σ g_k ε_k`` (``DisplacementFit.heading_weights``,
  first order; g ∝ t(T − t) on a straight run for the displacement fit): gyro-only BT recovers
  φ + that weighted mean gyro error, not the plain segment mean (pitfall 13).
- [DERIVED] Noise level: a heading error that drifts through a segment bends the track against
  the integrated BT, a smooth misfit that s and ρ would take for GPS noise. Two drift terms
  (the position change of a heading error linear and quadratic in time) are projected out of
  the residuals before s and ρ when an F test scaled for AR(1) noise finds them
  (``HEADING_DRIFT_TERMS``, ``HEADING_DRIFT_ALPHA``); the estimate itself is unchanged.
- Fewer than ``MIN_SE_DOF`` residual degrees of freedom: the estimate with NaN SEs and a note
  (``DisplacementFit.se_note``, ``BottomTrackResult.notes``), never a tiny SE.
- Positions compared with the integrated BT: ``positions="auto"`` (default) uses the fixes
  interpolated to the ensemble edges, where the integrated ensemble-mean BT is exact, when
  there are several fixes per ensemble, and the fixes themselves otherwise
  (:func:`fit_displacement`).
- [DERIVED] Noise model (``se="model"``, default): the fit's position misfit is GPS noise
  (its AR(1) variance: the ``se="ar1"`` SE) plus the random walk that white BT velocity noise
  integrates to (§4.3 eq. 4.7), which dominates with modern GPS (the GPS-residual SE alone
  was ~3× too small there). Walk variance of the estimate ``ẑ = Σ λ_j P_j``:
  ``β·Σ_k T_k·|Σ_j λ_j a_jk|²`` per component (``a_jk`` the part of ensemble k integrated up to
  position j), β from the BT velocity scatter (second differences of the ensemble BT
  velocities, per-ensemble variance β/T_k ∝ 1/ping count; :func:`_bt_walk_rate`). The two
  are added (the residual SE holds a little of the walk too: conservative by ≤ 4 % with
  modern GPS). Small samples: Satterthwaite ``1/ν = f_p²/ν_p + f_β²/ν_β`` (shares f,
  ``ν_p = 2M(1−ρ)/(1+ρ) − 4 − d``, ``ν_β`` of β̂), and the SE times ``√(ν/(ν − 2))`` when
  ν < :data:`INFLATE_BELOW_DOF` (ν floored at :data:`MIN_EFFECTIVE_DOF`), so that short,
  strongly correlated segments get an SE that a t-distributed z needs. A GLS by REML of
  (σ_p, τ, β) from the positions was tried: β is poorly determined from one segment's
  positions (a handful of low-frequency modes carry it; 0 in 5 of 24 modern runs), and with β
  from the BT scatter it gave the same z-stds as this simpler sum.
- [DERIVED] GPS correlation pooled over the cruise (``gps_correlation="cruise"``, default): the
  GPS error process is the receiver's and the era's, not a segment's, so its correlation time
  τ is estimated once, by restricted maximum likelihood of ``σ²e^{−|Δt|/τ}`` noise over every
  segment's residuals (each through its own fit's projection; :func:`_reml_gps_tau`). A fit
  too short for its own ρ (dof ``2M(1−ρ)/(1+ρ) − 4 − d`` < :data:`INFLATE_BELOW_DOF` at the
  pooled ρ) gets its GPS variance ``σ̂²·Re(λᴴΣ_τλ)`` from τ with its exact position weights and
  its own σ̂² = Σ|r|²/tr(RΣ_τ) (dof ``tr(RΣ)²/tr((RΣ)²)``); longer fits and one-segment cruises
  keep their own ρ. σ is not pooled: a heading drift one segment's F test misses would be
  spread over the others (docs/calibration.md, "Bottom-track SEs").
- [ASSUMPTION] Bootstrap SE: moving-block bootstrap of the residuals (rescaled by
  ``√(2M/(2M−4))`` for the 4 fitted parameters), block length ``3/(−ln ρ)`` fixes, 500 draws.
- Segments end at a BT gap, a time gap between ensembles longer than ``max_gap_s`` (default 6 s
  = Btplot's ``max_gap`` of 0.1 min), a depth outside the per-sonar range (§4.1 table,
  ``cruise.attrs["instrument"]``) or a nav speed below ``min_speed``. Segments shorter than
  ``min_ensembles`` are dropped with one :class:`CalibrationQualityWarning` naming them.
- Heading-correction label of a segment from ``heading_correction_source`` (0 attitude,
  1 interpolated, 2 model): all 0 → "attitude", all 2 → "model", else "mix"; "none" when the
  cruise records no heading correction, "unknown" when it records one without source flags.
  The attitude-only sub-period of a "mix" segment is its longest run of flag 0.
- "Unrotated" = the recorded heading correction undone (``X·e^{−i·dh}``); a constant
  calibration rotation recorded in attrs is kept. Pass ``unrotated=`` to override (for example
  ``adcpkit.core.rotation.unrotate(cruise)`` to undo everything).
- Btplot (compatibility) reproduces pycurrents ``quick_mpl.Btplot`` (§4.4), fed by
  ``.btm``/``.ref``-equivalent rows built from the cruise: one row per ensemble, the fix
  displacement over the ensemble, the BT displacement ``X·T``, and the gap (minutes) of missing
  BT. Its quirks are kept: ddof 0 in the editing, N−1 in the reported std, and the ``tol_dt``
  mask relative to the median interval (over a run mixing 5-min and 1-min ensembles the 5-min
  intervals are all masked, as in CODAS; :class:`BottomTrackResult` therefore also runs it per
  segment).
"""

from __future__ import annotations

import dataclasses
import re
import time as _time
import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd
import xarray as xr
from scipy import linalg as _linalg
from scipy import stats as _stats

from adcpkit.core.geodesy import path_metres_from_lonlat
from adcpkit.core.navigation import displacement_m, fixes_from_cruise, positions_at
from adcpkit.core.timeutil import dday_from_time, ns_from_time
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError, MissingVariableError
from adcpkit.report.tables import markdown_table

__all__ = [
    "BT_DEPTH_RANGE",
    "DEFAULT_BT_DEPTH_RANGE",
    "bt_depth_range",
    "bt_segments",
    "DisplacementFit",
    "fit_displacement",
    "BtplotResult",
    "fit_btplot",
    "SegmentFit",
    "BottomTrackResult",
    "bottomtrack_calibration",
    "HEADING_DRIFT_TERMS",
    "TURN_WARNING_DEG",
    "MIN_SE_DOF",
    "DENSE_FIX_FRACTION",
    "HEADING_DRIFT_ALPHA",
    "MIN_EFFECTIVE_DOF",
    "INFLATE_BELOW_DOF",
]

#: UHDAS per-sonar BT depth limits (min, max), m (pycurrents ``uhdas_defaults``; method notes §4.1).
BT_DEPTH_RANGE: dict[str, tuple[float, float]] = {
    "wh1200": (2.0, 50.0),
    "wh600": (5.0, 80.0), "bb600": (5.0, 80.0),
    "wh300": (10.0, 300.0), "bb300": (10.0, 300.0), "nb300": (10.0, 300.0),
    "wh150": (20.0, 800.0), "nb150": (20.0, 800.0), "os150": (20.0, 800.0), "ec150": (20.0, 800.0),
    "bb150": (10.0, 800.0),
    "os75": (40.0, 1000.0), "wh75": (40.0, 1000.0), "bb75": (40.0, 1000.0), "ec75": (40.0, 1000.0),
    "os38": (80.0, 1800.0), "pn45": (80.0, 1800.0), "ec38": (80.0, 1800.0),
    "sv300": (10.0, 120.0), "sv500": (5.0, 60.0), "sv1000": (2.0, 25.0),
}
#: [P10] "about 40 to 450 meters" for a 150 kHz transducer: the fallback for unknown sonars, m.
DEFAULT_BT_DEPTH_RANGE: tuple[float, float] = (40.0, 450.0)

_NS = 1_000_000_000


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def bt_depth_range(instrument: str | None) -> tuple[float, float, str]:
    """BT depth limits for a sonar name as CODAS spells it.

    Mixed-ping names (``os75nb``, ``os38bb``) use their base entry (pycurrents ``quick_run``).
    An unknown or missing name gives a :class:`CalibrationQualityWarning` and the [P10] band.

    Parameters
    ----------
    instrument : str or None
        Sonar name, e.g. ``"nb150"``, ``"os75nb"`` (``cruise.attrs["instrument"]``).

    Returns
    -------
    (min_depth, max_depth, source) : float, float, str
        Limits in m and where they came from (the table key or "[P10] default").
    """
    name = str(instrument or "").strip().lower()
    if name in BT_DEPTH_RANGE:
        return (*BT_DEPTH_RANGE[name], name)
    m = re.match(r"^([a-z]+\d+)", name)
    if m and m.group(1) in BT_DEPTH_RANGE:
        return (*BT_DEPTH_RANGE[m.group(1)], m.group(1))
    warnings.warn(
        f"unknown sonar {instrument!r} (cruise.attrs['instrument']): no UHDAS BT depth range; "
        f"using the [P10] 150-kHz band {DEFAULT_BT_DEPTH_RANGE[0]:g}-{DEFAULT_BT_DEPTH_RANGE[1]:g} m "
        "(pass min_depth=, max_depth= to choose)", CalibrationQualityWarning, stacklevel=3)
    return (*DEFAULT_BT_DEPTH_RANGE, "[P10] default")


def _source_label(flags) -> str:
    f = np.asarray(flags)
    if f.size and np.all(f == 0):
        return "attitude"
    if f.size and np.all(f == 2):
        return "model"
    return "mix"


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(start, stop) of the longest run of True in `mask` (stop exclusive); (0, 0) if none."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    if starts.size == 0:
        return 0, 0
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


def _ensemble_length_label(seconds: float) -> str:
    if np.isfinite(seconds) and abs(seconds / 60 - round(seconds / 60)) < 0.02 and seconds >= 60:
        return f"{round(seconds / 60):d} min"
    return f"{seconds:.0f} s"


class _Prepared:
    """Per-cruise arrays shared by every segment (computed once, vectorised)."""

    def __init__(self, cruise: xr.Dataset, *, max_fix_gap_s: float, fix_time_offset_s: float = 0.0):
        for name in ("time", "time_start", "bt_u", "bt_v", "lon", "lat"):
            if name not in cruise.variables:
                raise MissingVariableError(
                    f"bottom-track calibration needs {name!r}; the cruise has none "
                    "(docs/data-model.md)", variable=name)
        if cruise.sizes.get("time", 0) < 2:
            raise InsufficientDataError(
                f"the cruise has {cruise.sizes.get('time', 0)} ensemble(s); bottom-track "
                "calibration needs a contiguous run of them")
        self.yearbase = int(cruise.attrs.get("yearbase", 1970))
        self.time = cruise["time"].values.astype("datetime64[ns]")
        self.time_start = cruise["time_start"].values.astype("datetime64[ns]")
        self.t0 = int(ns_from_time(self.time_start[:1])[0])
        self.ts = (ns_from_time(self.time_start) - self.t0) / 1e9
        self.te = (ns_from_time(self.time) - self.t0) / 1e9
        self.T = self.te - self.ts
        self.X = cruise["bt_u"].values.astype(float) + 1j * cruise["bt_v"].values.astype(float)
        self.depth = cruise["bt_depth"].values.astype(float) if "bt_depth" in cruise else None
        self.fixes = fixes_from_cruise(cruise)
        if fix_time_offset_s:
            shift = np.timedelta64(int(round(float(fix_time_offset_s) * 1e9)), "ns")
            self.fixes = self.fixes.assign_coords(fix_time=self.fixes["fix_time"].values - shift)
        self.tf = (ns_from_time(self.fixes["fix_time"].values) - self.t0) / 1e9
        self.flon = self.fixes["lon"].values
        self.flat = self.fixes["lat"].values
        lon_e, lat_e = positions_at(self.fixes, self.time, max_gap_s=max_fix_gap_s)
        lon_s, lat_s = positions_at(self.fixes, self.time_start, max_gap_s=max_fix_gap_s)
        dx, dy = displacement_m(lon_s, lat_s, lon_e, lat_e)
        self.nav_disp = dx + 1j * dy  # fix displacement over each ensemble, m
        with np.errstate(invalid="ignore", divide="ignore"):
            self.speed_nav = np.abs(self.nav_disp) / self.T
        self.dday_start = dday_from_time(self.time_start, self.yearbase)
        self.dday_end = dday_from_time(self.time, self.yearbase)
        self.max_fix_gap_s = float(max_fix_gap_s)
        # heading correction recorded on the cruise
        targets = cruise.attrs.get("rotation_targets", "water and bottom")
        self.has_hc = "heading_correction" in cruise
        if self.has_hc and "bottom" in targets:
            self.dh_bt = cruise["heading_correction"].values.astype(float)
        else:
            self.dh_bt = np.zeros(self.time.size)
        self.flags = (cruise["heading_correction_source"].values
                      if "heading_correction_source" in cruise else None)
        self.hdg_se = (cruise["heading_correction_se"].values.astype(float)
                       if "heading_correction_se" in cruise and "bottom" in targets else None)
        self._bt_walk: list[tuple[np.ndarray, tuple[float, float]]] = []

    def bt_walk(self, X: np.ndarray) -> tuple[float, float]:
        """(β, Var(ln β)) of the BT velocities `X` (the cruise's or the unrotated ones) over
        the whole cruise (:func:`_bt_walk_rate`); ensembles closer than 6 s are contiguous."""
        for arr, val in self._bt_walk:
            if arr is X:
                return val
        contiguous = (self.ts[1:] - self.te[:-1]) <= 6.0
        val = _bt_walk_rate(X, self.T, contiguous)
        self._bt_walk.append((X, val))
        return val


def _with_heading_se(fit, prep, b0, b1):
    """The fit with the heading-correction uncertainty of the period added to its phase SE.

    [DERIVED] The dh error is strongly correlated over a segment (a fill error varies over
    hours, a segment lasts 1-3 h), so the segment phase carries the per-ensemble
    ``heading_correction_se`` averaged with the fit's heading weights (the phase moves by
    ``Σ g_k·δ_k`` for dh errors δ_k, :attr:`DisplacementFit.heading_weights`) as one common
    error, added in quadrature to the GPS/BT term (method notes §10.2: ``⊕ σ_hdg,segment``).
    The amplitude is not affected. Unchanged when the cruise records no
    ``heading_correction_se``.
    """
    if prep.hdg_se is None:
        return fit
    h = prep.hdg_se[b0:b1 + 1]
    ok = np.isfinite(h)
    if not ok.any():
        return fit
    g = fit.heading_weights
    g_sum = float(np.sum(g[ok]))
    s_h = abs(float(np.sum(g[ok] * h[ok])) / g_sum) if g_sum > 0 else float(np.mean(h[ok]))
    return dataclasses.replace(fit, phase_se_deg=float(np.hypot(fit.phase_se_deg, s_h)),
                               se_method=f"{fit.se_method} + heading ({s_h:.3f} deg)")


# --------------------------------------------------------------------------------------------
# segments
# --------------------------------------------------------------------------------------------

def _depth_limits(cruise, min_depth, max_depth):
    if min_depth is not None and max_depth is not None:
        return float(min_depth), float(max_depth), "user"
    lo, hi, src = bt_depth_range(cruise.attrs.get("instrument"))
    return (lo if min_depth is None else float(min_depth),
            hi if max_depth is None else float(max_depth), src)


def _segments(prep: _Prepared, *, min_depth, max_depth, min_speed, max_gap_s, min_ensembles,
              depth_source) -> pd.DataFrame:
    finite = np.isfinite(prep.X)
    if not finite.any():
        raise InsufficientDataError(
            "no bottom track: bt_u/bt_v are NaN in every ensemble (the water was too deep for "
            "the sonar, or BT was off); use the water-track calibration")
    if prep.depth is None:
        depth_ok = np.ones(finite.size, bool)
    else:
        with np.errstate(invalid="ignore"):
            depth_ok = (prep.depth >= min_depth) & (prep.depth <= max_depth)
    with np.errstate(invalid="ignore"):
        speed_ok = prep.speed_nav >= min_speed
    valid = finite & depth_ok & speed_ok
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        raise InsufficientDataError(
            f"no usable bottom track: {int(finite.sum())} ensemble(s) with BT, "
            f"{int((finite & depth_ok).sum())} of them with bt_depth in [{min_depth:g}, "
            f"{max_depth:g}] m, {int(valid.sum())} also with nav speed >= {min_speed:g} m/s; "
            "relax min_depth/max_depth/min_speed if that is wrong")
    gap = np.abs(prep.ts[idx[1:]] - prep.te[idx[:-1]])
    brk = (np.diff(idx) > 1) | (gap > max_gap_s)
    first = idx[np.concatenate([[True], brk])]
    last = idx[np.concatenate([brk, [True]])]
    n = last - first + 1
    short = n < min_ensembles
    if short.any():
        desc = ", ".join(f"dday {prep.dday_start[f]:.4f} ({k} ensemble{'s' if k > 1 else ''})"
                         for f, k in list(zip(first[short], n[short]))[:8])
        more = f" and {int(short.sum()) - 8} more" if short.sum() > 8 else ""
        warnings.warn(
            f"{int(short.sum())} bottom-track segment(s) shorter than min_ensembles="
            f"{min_ensembles} skipped: {desc}{more}", CalibrationQualityWarning, stacklevel=3)
    first, last, n = first[~short], last[~short], n[~short]
    T = prep.T
    rows = {
        "start_time": prep.time_start[first],
        "end_time": prep.time[last],
        "start_dday": prep.dday_start[first],
        "end_dday": prep.dday_end[last],
        "n_ensembles": n.astype(int),
        "ensemble_seconds": np.array([float(np.median(T[a:b + 1])) for a, b in zip(first, last)]),
        "duration_s": prep.te[last] - prep.ts[first],
        "first": first.astype(int),
        "last": last.astype(int),
    }
    df = pd.DataFrame(rows, index=pd.RangeIndex(1, first.size + 1, name="segment"))
    df.attrs["thresholds"] = {
        "min_depth_m": float(min_depth), "max_depth_m": float(max_depth),
        "depth_range_source": depth_source, "min_speed_m_s": float(min_speed),
        "max_gap_s": float(max_gap_s), "min_ensembles": int(min_ensembles)}
    return df


def bt_segments(cruise: xr.Dataset, *, min_depth: float | None = None,
                max_depth: float | None = None, min_speed: float = 2.0, max_gap_s: float = 6.0,
                min_ensembles: int = 10, max_fix_gap_s: float = 360.0) -> pd.DataFrame:
    """Contiguous bottom-track segments after depth and speed editing (method notes §4.1).

    An ensemble is usable when ``bt_u``, ``bt_v`` are finite, ``bt_depth`` is within
    [`min_depth`, `max_depth`] and the nav (fix) speed over the ensemble is at least
    `min_speed`. A segment is a run of usable ensembles with no time gap longer than
    `max_gap_s` between one's end and the next one's start ([P10]: "the time during which bottom
    tracking was contiguous").

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md) with ``bt_u``, ``bt_v`` (m/s, ship over ground).
    min_depth, max_depth : float, keyword-only
        BT depth range, m (default: the UHDAS per-sonar table keyed by
        ``cruise.attrs["instrument"]``, e.g. nb150 20–800 m; an unknown sonar warns and uses the
        [P10] 40–450 m band).
    min_speed : float, keyword-only
        Minimum ship speed over ground from the fixes, m/s (default 2, CODAS).
    max_gap_s : float, keyword-only
        Longest time gap between consecutive ensembles inside a segment, s (default 6 = the
        Btplot ``max_gap`` of 0.1 min).
    min_ensembles : int, keyword-only
        Shorter segments are skipped with a :class:`CalibrationQualityWarning` (default 10).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate positions across, s (default 360).

    Returns
    -------
    pandas.DataFrame
        One row per segment, index ``segment`` (1, 2, …): ``start_time``, ``end_time``
        (datetime64, UTC; start of the first and end of the last ensemble), ``start_dday``,
        ``end_dday`` (days), ``n_ensembles``, ``ensemble_seconds`` (median ensemble length, s),
        ``duration_s`` (s), ``first``, ``last`` (0-based ensemble positions, inclusive).
        ``attrs["thresholds"]`` holds the editing thresholds. Possibly empty (with the warning)
        when every segment is too short.

    Raises
    ------
    InsufficientDataError
        No bottom track at all, or none that passes the depth and speed editing.
    """
    prep = _Prepared(cruise, max_fix_gap_s=max_fix_gap_s)
    lo, hi, src = _depth_limits(cruise, min_depth, max_depth)
    return _segments(prep, min_depth=lo, max_depth=hi, min_speed=min_speed, max_gap_s=max_gap_s,
                     min_ensembles=min_ensembles, depth_source=src)


# --------------------------------------------------------------------------------------------
# displacement / velocity least squares
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class DisplacementFit:
    """A complex least-squares bottom-track fit ``navigation = A·e^{iφ}·BT`` over one period.

    Attributes
    ----------
    method : {"displacement", "velocity"}
        Displacement (integrated, [P10]) form (4.3)–(4.5) or velocity form (4.1)–(4.2).
    amplitude : float
        Scale factor A that multiplies the BT velocity (dimensionless).
    phase_deg : float
        φ, degrees counter-clockwise (gyro forward axis to transducer forward axis, plus the
        heading correction's reference: φ + β after an attitude correction).
    amplitude_se, phase_se_deg : float
        Standard errors of A (dimensionless) and φ (degrees) by `se_method`.
    se_method : {"model", "white", "ar1", "bootstrap"}
        How `amplitude_se` and `phase_se_deg` were computed ("model": the fitted GPS + BT
        random-walk noise model with its small-sample inflation, the default; "ar1" also when
        that fit failed).
    amplitude_se_white, phase_se_deg_white : float
        White-noise SEs, eq. (4.5) (or (4.2)).
    amplitude_se_ar1, phase_se_deg_ar1 : float
        The white SEs times `ar1_inflation`.
    rho : float
        Lag-1 autocorrelation of the complex residual series (as estimated, dimensionless).
    rho_used : float
        ρ used in the inflation: bias-corrected and clipped (module docstring).
    ar1_inflation : float
        ``√((1+ρ)/(1−ρ))`` with ρ = `rho_used`, dimensionless.
    s : float
        Per-component residual standard deviation, m (displacement form, ``√(Σ|r|²/(2M−4))``)
        or m/s (velocity form, ``√(Σ|r|²/(2N−2))``).
    rms_2d_m : float
        2-D rms fit residual ``√(mean |r|²)``, m (velocity form: of the per-interval
        displacement misfit ``r·Δt``).
    intercept_m : complex
        Fitted start position c (east + i·north, m, in the local frame of `residuals`); 0 for
        the velocity form.
    n_used, n_total : int
        Fixes (displacement form) or fix intervals (velocity form) used / available.
    n_ensembles : int
        Ensembles in the period.
    reject_sigma : float or None
        Threshold of the iterative rejection, in units of the 2-D rms (None: off).
    start_time, end_time : numpy.datetime64
        Start of the first and end of the last ensemble (UTC).
    radius_of_gyration_m : float
        R_g of the BT-integrated track about its centroid, m (SE(φ) = s/(A·√M·R_g)).
    lat_ref : float
        Mean latitude of the fixes, degrees north (for reference: the positions are path
        metres on WGS84 with the radii at each fix interval, not one metric factor).
    se_note : str
        Empty, or why every SE is NaN: too few effective degrees of freedom
        (:data:`MIN_SE_DOF`) for an honest SE; the estimate is kept.
    positions : {"edges", "fixes"}
        The positions compared with the integrated BT (``positions="auto"`` resolved).
    heading_weights : numpy.ndarray
        One per ensemble of the period (dimensionless, summing to 1): to first order the fitted
        phase is ``φ + Σ_k g_k·ε_k`` for a heading error ε_k in ensemble k (a gyro error, or
        a heading-correction error). The recovered φ carries this weighted mean, not the plain
        mean over the segment (pitfall 13): the displacement fit with intercept weights a
        straight run's middle most (``g ∝ t(T − t)``), the velocity form by ``|X|²``.
    amplitude_heading_weights : numpy.ndarray
        One per ensemble (summing to 0): ``ln A`` moves by ``Σ_k h_k·ε_k`` (ε in radians); a
        heading error that varies along a curved track changes A, a constant one does not.
    residuals : xarray.Dataset
        ``east_m``, ``north_m`` (fit residual, m) and ``used`` on ``fix_time`` (interval
        mid-times for the velocity form), for plotting.
    amplitude_se_model, phase_se_deg_model : float
        SEs of A (dimensionless) and φ (degrees, before the heading term) from the noise model
        (``se="model"``; NaN otherwise): ``√(v_p + β·W)·dof_inflation``, v_p the AR(1)
        variance of the GPS-residual SE (`amplitude_se_ar1`²) and ``β·W`` the variance the
        integrated-BT random walk gives the estimate (module docstring, "Noise model").
    bt_walk_m2_s : float
        β, the growth rate of the integrated-BT random walk per component, m² s⁻¹, from the
        BT velocity scatter (a BT velocity noise of √(β/T) m/s per component in an ensemble
        of T s).
    effective_dof : float
        Satterthwaite degrees of freedom of the model variance (dimensionless).
    dof_inflation : float
        ``√(ν/(ν − 2))`` with ν = max(`effective_dof`, :data:`MIN_EFFECTIVE_DOF`) when ν <
        :data:`INFLATE_BELOW_DOF`, else 1: the factor that gives a t-distributed z a unit
        standard deviation (dimensionless).
    gps_tau_s : float
        The cruise's pooled GPS correlation time, s, when this fit's GPS variance used it (a
        short fit of :func:`bottomtrack_calibration`, module docstring); NaN when the fit kept
        its own ρ (the AR(1) factor).
    """

    method: str
    amplitude: float
    phase_deg: float
    amplitude_se: float
    phase_se_deg: float
    se_method: str
    amplitude_se_white: float
    phase_se_deg_white: float
    amplitude_se_ar1: float
    phase_se_deg_ar1: float
    rho: float
    rho_used: float
    ar1_inflation: float
    s: float
    rms_2d_m: float
    intercept_m: complex
    n_used: int
    n_total: int
    n_ensembles: int
    reject_sigma: float | None
    start_time: np.datetime64
    end_time: np.datetime64
    radius_of_gyration_m: float
    lat_ref: float
    se_note: str
    positions: str
    heading_weights: np.ndarray = field(repr=False)
    amplitude_heading_weights: np.ndarray = field(repr=False)
    residuals: xr.Dataset = field(repr=False)
    amplitude_se_model: float = np.nan
    phase_se_deg_model: float = np.nan
    bt_walk_m2_s: float = np.nan
    effective_dof: float = np.nan
    dof_inflation: float = np.nan
    gps_tau_s: float = np.nan
    _gps_noise: object = field(default=None, repr=False, compare=False)

    @property
    def z(self) -> complex:
        """The complex factor ``A·e^{iφ}`` (dimensionless)."""
        return self.amplitude * np.exp(1j * np.deg2rad(self.phase_deg))


def _ls_intercept(D, P):
    Dm, Pm = D.mean(), P.mean()
    dD = D - Dm
    Sdd = float(np.sum(np.abs(dD) ** 2))
    z = np.sum(np.conj(dD) * (P - Pm)) / Sdd
    c = Pm - z * Dm
    return z, c, Sdd


def _rho(r: np.ndarray) -> float:
    den = float(np.sum(np.abs(r) ** 2))
    if r.size < 3 or den == 0:
        return 0.0
    return float(np.real(np.sum(np.conj(r[:-1]) * r[1:])) / den)


#: Fewest residual degrees of freedom for an SE: ``ν = 2M − 4 − d`` (M fixes, d the
#: heading-drift terms projected out; velocity form 2M − 2 for M intervals). Below it the SEs
#: are NaN with a note: the SE is itself estimated from ν dof, so z = error/SE is t-like with
#: std √(ν/(ν − 2)), above 1.15 for ν < 8 (the displacement fit needs at least 7 fixes).
#: Correlated GPS noise leaves fewer effective dof, ``2M(1 − ρ)/(1 + ρ) − 4 − d``; that count
#: is not used (docs/calibration.md, BT limits: short 1-min segments).
MIN_SE_DOF = 8.0

#: Smooth heading-drift terms (Legendre degrees 1..n in time over the period) projected out of
#: the displacement residuals before the noise level and ρ are estimated (module docstring).
HEADING_DRIFT_TERMS = 2


#: Significance level of the test that keeps the heading-drift projection (F test, AR(1)-scaled).
HEADING_DRIFT_ALPHA = 0.01


def _drift_significant(r, r_d, M, p, rho_c) -> bool:
    """Is the smooth heading drift real? F test of the drop in the residual sum of squares
    when the p drift terms are projected out, against the noise left, with the AR(1) noise's
    low-frequency power ``(1+ρ)/(1−ρ)`` (smooth regressors take that much per term from
    correlated noise) and ``2M(1−ρ)/(1+ρ) − 4 − p`` effective degrees of freedom."""
    rss0, rss1 = float(np.sum(np.abs(r) ** 2)), float(np.sum(np.abs(r_d) ** 2))
    k = (1.0 + rho_c) / (1.0 - rho_c)
    nu = 2.0 * M / k - 4.0 - p
    if nu < 1.0 or rss1 <= 0.0:
        return False
    F = ((rss0 - rss1) / p) / (rss1 / (2 * M - 4 - p)) / k
    return bool(F > _stats.f.ppf(1.0 - HEADING_DRIFT_ALPHA, p, nu))


def _without_heading_drift(r, tf, edges, X, z, D, n_terms):
    """Displacement residuals `r` (at fix times `tf`) less their least-squares fit by a smooth
    heading drift: for each Legendre degree m = 1..n_terms in time over the period, the
    position change ``i·z·∫ L_m(τ)·X dt`` a heading error shaped L_m would make (real
    coefficients), fitted jointly with the start position and z (which already absorb a
    constant heading error)."""
    if n_terms <= 0 or 2 * r.size <= 4 + n_terms:
        return r
    cols = [np.ones(r.size), 1j * np.ones(r.size), D, 1j * D]
    cols += _drift_columns(tf, edges, X, z, n_terms)
    B = np.array(cols).T
    Br = np.vstack([B.real, B.imag])
    y = np.concatenate([r.real, r.imag])
    coef, *_ = np.linalg.lstsq(Br, y, rcond=None)
    e = y - Br @ coef
    return e[:r.size] + 1j * e[r.size:]


def _drift_columns(tf, edges, X, z, n_terms) -> list:
    """Position change ``i·z·∫ L_m(τ)·X dt`` at `tf` of a heading error shaped like the Legendre
    polynomial L_m in time over the period, m = 1..n_terms (complex, m per radian)."""
    mid = 0.5 * (edges[1:] + edges[:-1])
    tau = 2.0 * (mid - edges[0]) / (edges[-1] - edges[0]) - 1.0
    cols = []
    for m in range(1, n_terms + 1):
        v = np.polynomial.legendre.legval(tau, [0.0] * m + [1.0]) * X
        Vc = np.concatenate([[0j], np.cumsum(v * np.diff(edges))])
        cols.append(1j * z * (np.interp(tf, edges, Vc.real) + 1j * np.interp(tf, edges, Vc.imag)))
    return cols


# --------------------------------------------------------------------------------------------
# noise model: GPS position noise (AR(1)) + the random walk of the integrated BT noise
# --------------------------------------------------------------------------------------------

#: Fewest effective degrees of freedom credited to a model SE (its small-sample inflation
#: ``√(ν/(ν − 2))`` is at most √3 = 1.73).
MIN_EFFECTIVE_DOF = 3.0

#: The small-sample inflation is applied below this effective dof (above it, < 7 %, and the
#: p10 Monte Carlo showed the uninflated SE of long runs already slightly conservative:
#: z-std 0.84-0.88 with it, 0.90-0.97 without; docs/calibration.md, "Bottom-track SEs").
INFLATE_BELOW_DOF = 16.0


#: Correlation times (s) searched for the GPS noise, τ = 0 (white) first.
GPS_TAU_GRID_S = np.concatenate([[0.0], np.logspace(0.0, 5.0, 41)])

#: Largest number of positions for the exact small-sample GPS noise moments (an M×M
#: covariance); longer fits keep the asymptotic AR(1) factor, exact enough there.
GPS_EXACT_MAX_POINTS = 1000


class _GpsNoise:
    """One displacement fit seen by exponentially correlated GPS noise,
    ``Cov(e_j, e_k) = σ²·e^{−|t_j − t_k|/τ}`` per component: its fix times `t` (s), the fitted
    columns `B` (complex, M × p/2: start position, z, the projected drift terms) and the
    residuals `r` (complex m). Gives the fit's restricted likelihood on the τ grid (for the
    cruise's pooled τ and σ, :func:`_reml_gps_tau`) and the estimate's GPS variance
    ``σ²·Re(λᴴΣλ)`` for its exact position weights λ (no asymptotic AR(1) factor: a short fit
    absorbs most of strongly correlated noise, which the restricted likelihood accounts for)."""

    def __init__(self, t, B, r):
        self.t = np.asarray(t, float)
        self.M = self.t.size
        Q, _ = np.linalg.qr(np.vstack([B.real, B.imag]))
        self.Qx, self.Qy = Q[:self.M], Q[self.M:]
        self.p = Q.shape[1]
        self.r = np.asarray(r)
        self._reml = None

    def sigma(self, tau):
        """The noise correlation matrix at τ (s; 0: white)."""
        if tau <= 0:
            return np.eye(self.M)
        return np.exp(-np.abs(self.t[:, None] - self.t[None, :]) / tau)

    def reml_grid(self) -> np.ndarray:
        """Per τ of :data:`GPS_TAU_GRID_S`: (c(τ), q(τ)) of the restricted likelihood
        ``−2 ln L = (2M − p) ln σ² + c(τ) + q(τ)/σ²`` (c = ln det V + ln det(QᵀV⁻¹Q) up to a
        constant, q = rᵀPr; V = Σ_τ per component, Q an orthonormal basis of the fitted columns,
        r the residuals)."""
        if self._reml is None:
            out = np.empty((GPS_TAU_GRID_S.size, 2))
            for i, tau in enumerate(GPS_TAU_GRID_S):
                try:
                    L = np.linalg.cholesky(self.sigma(tau) + 1e-9 * np.eye(self.M))
                except np.linalg.LinAlgError:
                    out[i] = np.inf
                    continue
                Bw = np.vstack([_solve_tri(L, self.Qx), _solve_tri(L, self.Qy)])
                yw = np.concatenate([_solve_tri(L, self.r.real), _solve_tri(L, self.r.imag)])
                G = Bw.T @ Bw
                _, logdet_g = np.linalg.slogdet(G)
                coef = np.linalg.solve(G, Bw.T @ yw)
                q = float(yw @ yw - (Bw.T @ yw) @ coef)
                out[i] = (4.0 * float(np.sum(np.log(np.diag(L)))) + logdet_g, max(q, 0.0))
            self._reml = out
        return self._reml

    def variance(self, tau, lam) -> tuple[float, float]:
        """(per-component variance of ``Σ λ_j e_j``, dof) for noise of correlation time τ (s)
        and this fit's own level ``σ̂² = Σ|r|²/tr(RΣ)`` (unbiased at that τ; R = I − QQᵀ
        the residual projection), with its Satterthwaite dof ``tr(RΣ)²/tr((RΣ)²)``."""
        S = self.sigma(tau)
        SQx, SQy = S @ self.Qx, S @ self.Qy
        G = self.Qx.T @ SQx + self.Qy.T @ SQy  # QᵀΣ₂Q, Σ₂ = Σ per component
        tr = 2.0 * self.M - float(np.trace(G))
        # tr((RΣ₂)²) = tr(Σ₂²) − 2 tr(QᵀΣ₂²Q) + tr(G²)
        tr2 = (2.0 * float(np.sum(S * S)) - 2.0 * float(np.sum(SQx * SQx) + np.sum(SQy * SQy))
               + float(np.sum(G * G)))
        if tr <= 0 or tr2 <= 0:
            return np.nan, 0.0
        s2 = float(np.sum(np.abs(self.r) ** 2)) / tr
        return s2 * float(np.real(np.conj(lam) @ (S @ lam))), tr * tr / tr2


def _gps_dof(M, n_drift, t, tau) -> float:
    """Residual dof ``2M(1 − ρ)/(1 + ρ) − 4 − d`` of a displacement fit of M positions at
    times `t` (s) for GPS noise of correlation time `tau` (s), ρ at the median interval."""
    rho = float(np.exp(-np.median(np.diff(t)) / tau)) if tau > 0 and len(t) > 1 else 0.0
    return 2.0 * M * (1.0 - rho) / (1.0 + rho) - 4.0 - n_drift


def _solve_tri(L, b):
    return _linalg.solve_triangular(L, b, lower=True, check_finite=False)


def _reml_gps_tau(noises) -> tuple[float, float, float]:
    """The GPS noise correlation time, s, by restricted maximum likelihood over fits that
    share one exponentially correlated GPS noise process (one σ and τ: the receiver's, not the
    segment's; module docstring): the grid τ maximising the summed restricted likelihood with
    σ² profiled out, ``σ̂² = Σ_i q_i/Σ_i (2M_i − p_i)``. Returns (τ s, σ̂² m², its dof
    ``Σ (2M_i − p_i)``); NaN without a usable fit."""
    noises = [n for n in noises if n is not None and 2 * n.M > n.p]
    if not noises:
        return np.nan, np.nan, 0.0
    dof = sum(2 * n.M - n.p for n in noises)
    c = sum(n.reml_grid()[:, 0] for n in noises)
    q = sum(n.reml_grid()[:, 1] for n in noises)
    with np.errstate(divide="ignore", invalid="ignore"):
        m2l = dof * np.log(q / dof) + c
    m2l[~np.isfinite(m2l)] = np.inf
    if not np.isfinite(m2l).any():
        return np.nan, np.nan, 0.0
    i = int(np.argmin(m2l))
    tau, q_i = float(GPS_TAU_GRID_S[i]), float(q[i])
    if 2 <= i < GPS_TAU_GRID_S.size - 1 and np.isfinite(m2l[i - 1:i + 2]).all():
        # a parabola in ln τ through the grid minimum and its neighbours (equal spacing h)
        y0, y1, y2 = m2l[i - 1:i + 2]
        den = y0 - 2.0 * y1 + y2
        if den > 0:
            x = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5))
            h = np.log(GPS_TAU_GRID_S[i + 1] / GPS_TAU_GRID_S[i])
            tau *= float(np.exp(x * h))
            q_i = float(np.interp(x, [-1.0, 0.0, 1.0], q[i - 1:i + 2]))
    return tau, q_i / dof, float(dof)


def _walk_weights(lam, tf, edges) -> np.ndarray:
    """``w_k = Σ_j λ_j a_jk`` without the M×K matrix (as in :func:`_heading_influence`)."""
    K = edges.size - 1
    de = np.diff(edges)
    k = np.clip(np.searchsorted(edges, tf, side="right") - 1, 0, K - 1)
    f = np.clip((tf - edges[k]) / de[k], 0.0, 1.0)
    inside = np.zeros(K, complex)
    whole = np.zeros(K, complex)
    for part, unit in ((np.real, 1.0), (np.imag, 1j)):
        inside += unit * np.bincount(k, weights=part(lam) * f, minlength=K)
        whole += unit * np.bincount(k, weights=part(lam), minlength=K)
    later = np.concatenate([np.cumsum(whole[::-1])[::-1][1:], [0.0]])
    return later + inside


def _bt_walk_rate(X, T, contiguous) -> tuple[float, float]:
    """Growth rate β (m² s⁻¹) of the integrated-BT random walk from the BT velocity scatter.

    [DERIVED] White BT velocity noise of variance β/T_k per component in an ensemble of T_k s
    (inversely proportional to its ping count) makes the second difference
    ``X_{k+1} − 2X_k + X_{k−1}`` a complex normal of per-component variance
    ``β·(1/T_{k+1} + 4/T_k + 1/T_{k−1})``; the ship's smooth velocity changes cancel, so the
    normalised ``|Δ²X|²`` are exponential with mean 2β. Pooled over every contiguous triple of
    BT ensembles of the cruise (β is a property of the instrument and its setup; a 6-ensemble
    segment alone gave β̂ several times too large from its speed ramp). Turns, speed changes
    and ramps make some of them large: they are dropped (above the exponential's 99.5 % point,
    10.6β, with β from the median, twice), and β̂ is half the mean of the rest (truncation
    bias −2.7 %, ignored). Ship velocity changes within a few ensembles (seas, helm) stay in
    it, so β̂ errs high (a conservative SE). Returns (β̂, Var(ln β̂)), the latter ``1.94/n``
    (the 1/n of an exponential mean times 1.94 for the overlap of adjacent second
    differences); (NaN, NaN) without 3 contiguous triples.

    Parameters
    ----------
    X : numpy.ndarray
        BT velocities, complex m/s, one per ensemble (NaN where none).
    T : numpy.ndarray
        Ensemble lengths, s.
    contiguous : numpy.ndarray
        Bool, one per pair of consecutive ensembles: no time gap between them.
    """
    ok = (np.isfinite(X[2:]) & np.isfinite(X[1:-1]) & np.isfinite(X[:-2])
          & contiguous[1:] & contiguous[:-1] & (T[2:] > 0) & (T[1:-1] > 0) & (T[:-2] > 0))
    if ok.sum() < 3:
        return np.nan, np.nan
    i = np.flatnonzero(ok) + 1
    d2 = X[i + 1] - 2.0 * X[i] + X[i - 1]
    u2 = np.abs(d2) ** 2 / (1.0 / T[i + 1] + 4.0 / T[i] + 1.0 / T[i - 1])
    keep = np.ones(u2.size, bool)
    for _ in range(2):
        beta0 = float(np.median(u2[keep])) / (2.0 * np.log(2.0))
        keep = u2 <= 2.0 * beta0 * np.log(200.0)
        if not keep.any():  # a zero scatter (noise-free BT)
            return beta0, 1.94 / u2.size
    return float(np.mean(u2[keep])) / 2.0, 1.94 / int(keep.sum())


def _heading_influence(lam, tf, edges, X):
    """Influence of a per-ensemble heading error on the fitted factor (first order).

    The estimators are linear in the positions, ``ẑ = Σ_j λ_j P_j``. A heading error ε_k
    (radians, counter-clockwise) in ensemble k rotates its true ground velocity, so the
    positions move by ``z·Σ_k a_jk·iε_k·X_k·Δe_k`` (``a_jk`` the part of ensemble k integrated
    up to fix j) and ``ẑ/z = 1 + i·Σ_k q_k ε_k`` with ``q_k = X_k·Δe_k·Σ_j λ_j a_jk``. The
    phase moves by ``Σ_k Re(q_k)·ε_k`` and ln A by ``−Σ_k Im(q_k)·ε_k``; ``Σ_k q_k = 1``.
    Returns (phase weights, amplitude weights), one per ensemble.
    """
    K = X.size
    de = np.diff(edges)
    k = np.clip(np.searchsorted(edges, tf, side="right") - 1, 0, K - 1)
    f = np.clip((tf - edges[k]) / de[k], 0.0, 1.0)
    inside = np.zeros(K, complex)
    whole = np.zeros(K, complex)
    for part in (np.real, np.imag):
        unit = 1.0 if part is np.real else 1j
        inside += unit * np.bincount(k, weights=part(lam) * f, minlength=K)
        whole += unit * np.bincount(k, weights=part(lam), minlength=K)
    # Σ over fixes in later ensembles (a_jk = 1) plus the part inside ensemble k
    later = np.concatenate([np.cumsum(whole[::-1])[::-1][1:], [0.0]])
    q = X * de * (later + inside)
    return np.real(q), -np.imag(q)


def _fit_core(tf, P, edges, X, *, method, se, reject_sigma, n_boot, rng, min_fixes, t0,
              n_ensembles, lat_ref, bt_walk=(np.nan, np.nan), gps_pool=(np.nan, np.nan, 0.0)):
    """The fit on arrays: fix times `tf` (s), positions `P` (complex m), ensemble edges (s),
    BT velocities `X` (complex m/s, one per ensemble between consecutive edges), `bt_walk`
    = (β m² s⁻¹, Var(ln β)) of :func:`_bt_walk_rate` for ``se="model"``, `gps_pool` the
    cruise's GPS noise (τ s, σ² m², dof) of :func:`_reml_gps_tau` (NaN: the segment's own),
    displacement form only."""
    Dcum = np.concatenate([[0.0 + 0.0j], np.cumsum(X * np.diff(edges))])
    D = np.interp(tf, edges, Dcum.real) + 1j * np.interp(tf, edges, Dcum.imag)
    if method == "velocity":
        dt = np.diff(tf)
        ok = dt > 0
        W_all = np.diff(P)[ok] / dt[ok]
        Xv_all = np.diff(D)[ok] / dt[ok]
        t_res = 0.5 * (tf[1:] + tf[:-1])[ok]
        dt = dt[ok]
        n_total = W_all.size
        min_n = max(min_fixes - 1, 2)
    else:
        n_total = P.size
        min_n = max(min_fixes, 3)
    if n_total < min_n:
        raise InsufficientDataError(
            f"{n_total} {'fix interval' if method == 'velocity' else 'fix'}(es) in the period; "
            f"the {method} fit needs at least {min_n}")
    used = np.ones(n_total, bool)
    for _ in range(20):
        if method == "velocity":
            W, Xv = W_all[used], Xv_all[used]
            Sxx = float(np.sum(np.abs(Xv) ** 2))
            z = np.sum(np.conj(Xv) * W) / Sxx
            c = 0.0 + 0.0j
            r_all = (W_all - z * Xv_all) * dt  # metres per interval
            r_vel = (W - z * Xv)
        else:
            z, c, Sdd = _ls_intercept(D[used], P[used])
            r_all = P - c - z * D
        if reject_sigma is None:
            break
        rms = np.sqrt(np.mean(np.abs(r_all[used]) ** 2))
        new = np.abs(r_all) <= reject_sigma * rms
        if np.array_equal(new, used):
            break
        if new.sum() < min_n:
            raise InsufficientDataError(
                f"the {reject_sigma:g}-sigma rejection left {int(new.sum())} point(s); "
                f"at least {min_n} are needed")
        used = new
    A = float(np.abs(z))
    if not np.isfinite(A) or A == 0:
        raise InsufficientDataError("the bottom-track displacement is zero or not finite over "
                                    "the period; the ship did not move over the ground")
    phi = float(np.angle(z))
    M = int(used.sum())
    r = r_all[used]
    n_drift = 0
    if method == "velocity":
        s = float(np.sqrt(np.sum(np.abs(r_vel) ** 2) / (2 * M - 2)))
        se_A = s / np.sqrt(Sxx)
        rho = _rho(r_vel)
        rho_c = float(np.clip(rho, -0.95, 0.99))
        Rg = float(np.sqrt(np.mean(np.abs(D - D.mean()) ** 2)))
    else:
        # the noise level from the residuals with a smooth heading drift projected out
        # small-sample bias of the residual autocorrelation after an intercept-and-trend-like
        # fit, E[rho_hat] ~ rho - (2 + 4 rho)/M, undone before the inflation [ASSUMPTION]
        def _rho_corrected(res):
            return float(np.clip((M * _rho(res) + 2.0) / (M - 4.0), 0.0, 0.99))

        r_noise, n_drift = r, 0
        if 2 * M - 4 - HEADING_DRIFT_TERMS > 0:  # residual dof remain (3 fixes: none)
            r_d = _without_heading_drift(r, tf[used], edges, X, z, D[used], HEADING_DRIFT_TERMS)
            if _drift_significant(r, r_d, M, HEADING_DRIFT_TERMS, _rho_corrected(r_d)):
                r_noise, n_drift = r_d, HEADING_DRIFT_TERMS
        s = float(np.sqrt(np.sum(np.abs(r_noise) ** 2) / (2 * M - 4 - n_drift)))
        rho = _rho(r_noise)
        se_A = s / np.sqrt(Sdd)
        rho_c = _rho_corrected(r_noise)
        Rg = float(np.sqrt(Sdd / M))
    infl = float(np.sqrt((1 + rho_c) / (1 - rho_c)))  # pitfall 19
    se_A_white = float(se_A)
    se_phi_white = float(np.rad2deg(se_A / A))
    if se == "white":
        se_A_out, se_phi_out = se_A_white, se_phi_white
    elif se in ("ar1", "model"):  # "model": replaced below once the position weights λ exist
        se_A_out, se_phi_out = se_A_white * infl, se_phi_white * infl
    else:  # moving-block bootstrap of the residuals
        ell = -1.0 / np.log(rho_c) if rho_c > 0 else 0.3
        b = int(np.clip(np.ceil(3 * ell), 1, max(1, M // 3)))
        nblk = int(np.ceil(M / b))
        starts = rng.integers(0, M - b + 1, size=(n_boot, nblk))
        ii = (starts[:, :, None] + np.arange(b)).reshape(n_boot, -1)[:, :M]
        if method == "velocity":
            rb = r_vel[ii] * np.sqrt(2 * M / (2 * M - 2))
            Wb = z * Xv[None, :] + rb
            zb = (Wb @ np.conj(Xv)) / Sxx
        else:
            rb = r_noise[ii] * np.sqrt(2 * M / (2 * M - 4 - n_drift))
            Du = D[used]
            dD = Du - Du.mean()
            Pb = c + z * Du[None, :] + rb
            zb = ((Pb - Pb.mean(axis=1, keepdims=True)) @ np.conj(dD)) / Sdd
        se_A_out = float(np.std(np.abs(zb), ddof=1))
        se_phi_out = float(np.rad2deg(np.std(np.angle(zb / z), ddof=1)))
    # the estimator as weights on the positions, ẑ = Σ λ_j P_j, for the heading influence
    lam = np.zeros(P.size, complex)
    if method == "velocity":
        okidx = np.flatnonzero(np.diff(tf) > 0)[used]
        c_i = np.conj(Xv) / dt[used] / Sxx
        np.add.at(lam, okidx + 1, c_i)
        np.add.at(lam, okidx, -c_i)
    else:
        Du = D[used]
        lam[used] = np.conj(Du - Du.mean()) / Sdd
    g_phase, g_amp = _heading_influence(lam, tf, edges, X)
    t_res_s = t_res if method == "velocity" else tf
    nu = 2.0 * M - 2.0 if method == "velocity" else 2.0 * M - 4.0 - n_drift
    model = dict(amplitude_se_model=np.nan, phase_se_deg_model=np.nan, bt_walk_m2_s=np.nan,
                 effective_dof=np.nan, dof_inflation=np.nan)
    noise, tau_used = None, np.nan
    if method == "displacement" and 2 <= M <= GPS_EXACT_MAX_POINTS and se == "model":
        Du = D[used]
        cols = [np.ones(M), 1j * np.ones(M), Du, 1j * Du]
        if n_drift:
            cols += _drift_columns(tf[used], edges, X, z, n_drift)
        noise = _GpsNoise(tf[used], np.array(cols).T, r_noise)
    if se == "model" and nu >= MIN_SE_DOF:
        u = used if method == "displacement" else np.zeros(P.size, bool)
        if method == "velocity":  # the λ of the velocity form live on the interval ends
            u[okidx] = u[okidx + 1] = True
        beta, var_ln_beta = bt_walk
        walk = float(np.sum(np.diff(edges) * np.abs(_walk_weights(lam[u], tf[u], edges)) ** 2))
        v_gps = (se_A_white * infl) ** 2
        r_c = max(rho_c, 0.0)
        nu_gps = 2.0 * M * (1.0 - r_c) / (1.0 + r_c) - (2.0 if method == "velocity" else 4.0 + n_drift)
        if noise is not None and np.isfinite(gps_pool[0]) and \
                _gps_dof(M, n_drift, tf[used], gps_pool[0]) < INFLATE_BELOW_DOF:
            # a short fit: the cruise's GPS correlation time, exact moments (module docstring)
            tau_used = gps_pool[0]
            v_exact, nu_exact = noise.variance(tau_used, lam[used])
            if np.isfinite(v_exact) and nu_exact > 0:
                v_gps, nu_gps = v_exact, nu_exact
        v = v_gps + beta * walk if np.isfinite(beta) else np.nan
        f_walk = beta * walk / v if v > 0 else 0.0
        den = ((1.0 - f_walk) ** 2 / nu_gps if nu_gps > 0 else np.inf) + f_walk ** 2 * var_ln_beta / 2.0
        nu_eff = 1.0 / den if den > 0 else np.inf
        if np.isfinite(v) and v > 0:
            nu_used = max(float(nu_eff), MIN_EFFECTIVE_DOF)
            k_t = float(np.sqrt(nu_used / (nu_used - 2.0))) if nu_used < INFLATE_BELOW_DOF else 1.0
            se_A_out = float(np.sqrt(v) * k_t)
            se_phi_out = float(np.rad2deg(se_A_out / A))
            model = dict(amplitude_se_model=se_A_out, phase_se_deg_model=se_phi_out,
                         bt_walk_m2_s=beta, effective_dof=float(nu_eff), dof_inflation=k_t)
        else:
            se = "ar1"  # no BT scatter (fewer than 3 contiguous triples): the AR(1) SE
    se_note = ""
    if not nu >= MIN_SE_DOF:
        se_note = (f"no SE: {M} {'fix interval' if method == 'velocity' else 'fix'}(es) leave "
                   f"{max(nu, 0.0):.0f} residual degrees of freedom, fewer than {MIN_SE_DOF:g}; an "
                   "SE estimated from so few would be too small too often")
        se_A_white = se_phi_white = se_A_out = se_phi_out = np.nan
        infl_se = np.nan
    else:
        infl_se = infl
    res_time = (np.int64(t0) + np.round(t_res_s * 1e9).astype("int64")).astype("datetime64[ns]")
    residuals = xr.Dataset(
        {
            "east_m": ("fix_time", r_all.real, {"units": "m", "long_name": "eastward fit residual"}),
            "north_m": ("fix_time", r_all.imag, {"units": "m", "long_name": "northward fit residual"}),
            "used": ("fix_time", used, {"long_name": "point used in the fit"}),
        },
        coords={"fix_time": res_time},
        attrs={"method": method,
               "comment": "navigation minus fitted (c + z * integrated BT); velocity form: "
                          "per-interval displacement misfit (W - z X) dt"},
    )
    return dict(method=method, amplitude=A, phase_deg=float(np.rad2deg(phi)),
                amplitude_se=float(se_A_out), phase_se_deg=float(se_phi_out), se_method=se,
                **model,
                amplitude_se_white=se_A_white, phase_se_deg_white=se_phi_white,
                amplitude_se_ar1=se_A_white * infl_se, phase_se_deg_ar1=se_phi_white * infl_se,
                se_note=se_note,
                rho=float(rho), rho_used=rho_c, ar1_inflation=infl, s=s,
                gps_tau_s=float(tau_used), _gps_noise=noise,
                rms_2d_m=float(np.sqrt(np.mean(np.abs(r) ** 2))), intercept_m=complex(c),
                n_used=M, n_total=int(n_total), n_ensembles=int(n_ensembles),
                reject_sigma=None if reject_sigma is None else float(reject_sigma),
                radius_of_gyration_m=Rg, lat_ref=float(lat_ref),
                heading_weights=g_phase, amplitude_heading_weights=g_amp, residuals=residuals)


def _fit_range(prep: _Prepared, first: int, last: int, X: np.ndarray, *, method, se, reject_sigma,
               n_boot, random_state, min_fixes, positions="auto",
               gps_pool=(np.nan, np.nan, 0.0)) -> DisplacementFit:
    sl = slice(first, last + 1)
    Xs = X[sl]
    if not np.isfinite(Xs).all():
        bad = int((~np.isfinite(Xs)).sum())
        raise InsufficientDataError(
            f"{bad} ensemble(s) without bottom track inside the period "
            f"dday {prep.dday_start[first]:.4f}-{prep.dday_end[last]:.4f}; the integrated "
            "displacement needs contiguous BT (split the period with bt_segments)")
    ts, te = prep.ts[sl], prep.te[sl]
    edges = np.concatenate([[ts[0]], 0.5 * (te[:-1] + ts[1:]), [te[-1]]])
    if np.any(np.diff(edges) <= 0):
        raise InsufficientDataError("ensemble times are not increasing inside the period")
    sel = (prep.tf >= edges[0] - 0.5) & (prep.tf <= edges[-1] + 0.5)
    tf = np.clip(prep.tf[sel], edges[0], edges[-1])
    if tf.size < 2:
        raise InsufficientDataError(
            f"{tf.size} fix(es) during dday {prep.dday_start[first]:.4f}-"
            f"{prep.dday_end[last]:.4f}; the fit needs at least {min_fixes}")
    lat_ref = float(np.mean(prep.flat[sel]))
    x, y = path_metres_from_lonlat(prep.flon[sel], prep.flat[sel])
    if positions == "auto":
        positions = "edges" if _dense_fixes(tf, edges) else "fixes"
    if positions == "edges":
        tf, x, y = _positions_at_edges(tf, x, y, edges, prep.max_fix_gap_s)
    else:
        _warn_fixes_in_turns(tf, edges, Xs, prep.dday_start[first])
    rng = np.random.default_rng(random_state)
    out = _fit_core(tf, x + 1j * y, edges, Xs, method=method, se=se, reject_sigma=reject_sigma,
                    n_boot=n_boot, rng=rng, min_fixes=min_fixes, t0=prep.t0,
                    n_ensembles=last - first + 1, lat_ref=lat_ref,
                    bt_walk=prep.bt_walk(X) if se == "model" else (np.nan, np.nan),
                    gps_pool=gps_pool)
    return DisplacementFit(start_time=prep.time_start[first], end_time=prep.time[last],
                           positions=positions, **out)


#: ``positions="auto"`` compares at the ensemble edges when the median fix interval is at most
#: this fraction of the median ensemble length (several fixes per ensemble), else at the fixes.
DENSE_FIX_FRACTION = 0.25


def _dense_fixes(tf, edges) -> bool:
    """Several fixes per ensemble (``positions="auto"``): interpolating them to the edges is then
    accurate (the error of a linear interpolation over a fix interval is the sagitta over that
    interval, ≤ 1/16 of the ensemble's) and keeps the fixes' noise nearly as it is; with about
    one fix per ensemble, interpolating to the edges would only move the sagitta error from the
    BT to the GPS side and average adjacent fixes' noise, which makes the SE conservative (a
    30-s clock offset: BT φ z-std 0.82 against 0.99 at the fixes, 32 seeds)."""
    if tf.size < 2:
        return False
    return float(np.median(np.diff(tf))) <= DENSE_FIX_FRACTION * float(np.median(np.diff(edges)))


def _positions_at_edges(tf, x, y, edges, max_fix_gap_s):
    """Path metres interpolated (in time) to the ensemble edges, where the integrated BT
    displacement is exact; edges inside a fix interval longer than `max_fix_gap_s` are dropped
    (``positions="edges"``, docs/calibration.md "Remaining accuracy limits")."""
    i = np.clip(np.searchsorted(tf, edges), 1, tf.size - 1)
    exact = np.isin(edges, tf)
    ok = exact | ((tf[i] - tf[i - 1]) <= max_fix_gap_s)
    ok &= (edges >= tf[0]) & (edges <= tf[-1])
    e = edges[ok]
    return e, np.interp(e, tf, x), np.interp(e, tf, y)


#: Course change between consecutive BT ensembles, degrees, above which ``positions="fixes"``
#: with fixes inside the ensembles warns of the turn bias.
TURN_WARNING_DEG = 10.0


def _warn_fixes_in_turns(tf, edges, X, dday0) -> None:
    """Warn when dense fixes (``positions="fixes"`` chosen although "edges" would be exact)
    sit inside turning ensembles; with about one fix per ensemble there is no better choice."""
    inner = ~np.isin(tf, edges)
    if not inner.any() or X.size < 2 or not _dense_fixes(tf, edges):
        return
    turn = np.abs(np.rad2deg(np.angle(X[1:] / X[:-1])))
    if np.nanmax(turn, initial=0.0) > TURN_WARNING_DEG:
        warnings.warn(
            f"bottom-track period at dday {dday0:.4f}: positions='fixes' with {int(inner.sum())} fix(es) "
            f"inside the ensembles and course changes of up to {np.nanmax(turn):.0f} deg between "
            "ensembles; mid-ensemble fixes lie off the linearly interpolated BT displacement in "
            "turns (A - 1 = +9e-3, phi = -0.15 deg on a noise-free grid with 5-min ensembles and "
            "10-s fixes); use positions='edges' or 'auto' (the default)", CalibrationQualityWarning,
            stacklevel=4)


def _check_positions_option(positions) -> None:
    if positions not in ("auto", "fixes", "edges"):
        raise ValueError(f"positions must be 'auto', 'edges' or 'fixes'; found {positions!r}")


def _check_fit(fit: DisplacementFit, where: str) -> None:
    if abs(fit.phase_deg) > 90.0:
        warnings.warn(
            f"bottom-track phase {fit.phase_deg:.2f} deg for {where} is more than 90 deg from "
            "zero: bt_u/bt_v are probably the bottom's velocity relative to the ship (RDI "
            "sign) rather than the ship's velocity over ground; flip their sign (pitfall 4)",
            CalibrationQualityWarning, stacklevel=3)
    elif not 0.8 <= fit.amplitude <= 1.25:
        warnings.warn(
            f"bottom-track amplitude {fit.amplitude:.4f} for {where} is far from 1: check the "
            "units of bt_u/bt_v (m/s) and of the positions", CalibrationQualityWarning,
            stacklevel=3)


def _resolve_period(prep: _Prepared, cruise, segment) -> tuple[int, int]:
    finite = np.isfinite(prep.X)
    if segment is None:
        idx = np.flatnonzero(finite)
        if idx.size == 0:
            raise InsufficientDataError("no bottom track: bt_u/bt_v are NaN in every ensemble")
        return int(idx[0]), int(idx[-1])
    if isinstance(segment, (int, np.integer)):
        segs = bt_segments(cruise)
        if int(segment) not in segs.index:
            raise ValueError(f"segment {segment} not found; the cruise has segments "
                             f"{list(segs.index)}")
        segment = segs.loc[int(segment)]
    if isinstance(segment, (pd.Series, dict)) and "first" in segment:
        first, last = int(segment["first"]), int(segment["last"])
        if "start_time" in segment and ns_from_time(segment["start_time"]) != ns_from_time(prep.time_start[first]):
            raise ValueError("the segment row does not belong to this cruise (start_time differs "
                             "from time_start of its first ensemble)")
        return first, last
    start, end = segment
    if isinstance(start, (float, int, np.floating, np.integer)):
        inside = (prep.dday_start >= start - 1e-5) & (prep.dday_end <= end + 1e-5)
    else:
        s_ns, e_ns = ns_from_time(start), ns_from_time(end)
        inside = (ns_from_time(prep.time_start) >= s_ns - _NS // 2) & (ns_from_time(prep.time) <= e_ns + _NS // 2)
    idx = np.flatnonzero(inside & finite)
    if idx.size == 0:
        raise InsufficientDataError(f"no bottom track between {start} and {end}")
    return int(idx[0]), int(idx[-1])


def fit_displacement(cruise: xr.Dataset, segment=None, *,
                     method: Literal["displacement", "velocity"] = "displacement",
                     se: Literal["model", "white", "ar1", "bootstrap"] = "model",
                     reject_sigma: float | None = None, min_fixes: int = 5,
                     max_fix_gap_s: float = 360.0, n_boot: int = 500,
                     random_state: int | None = 0,
                     positions: Literal["auto", "edges", "fixes"] = "auto",
                     gps_tau_s: float | None = None) -> DisplacementFit:
    """Complex least-squares fit ``navigation = A·e^{iφ}·BT`` over one bottom-track period.

    Displacement form ([P10], adcpkit default; method notes §4.3): ``P_j = c + z·D_j + e_j``
    with ``D_j`` the BT displacement integrated from the period start to fix time ``t_j``
    (cumulative sum of ``X_k·T_k``, interpolated inside the ensemble containing ``t_j``),
    ``P_j`` the fix positions in local metres, ``c`` a free start position, ẑ from (4.4), SEs
    from (4.5). Velocity form (§4.2): ``W_j = z·X_j`` per fix interval, (4.1)–(4.2).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset with ``bt_u``, ``bt_v`` (m/s, ship over ground) and positions.
    segment : int, row of :func:`bt_segments`, (start, end) or None
        The period: a segment number of ``bt_segments(cruise)``, a row of that table, a pair of
        datetime64 (UTC) or decimal days (days), or None for the span of all BT (which must be
        contiguous).
    method : {"displacement", "velocity"}, keyword-only
        Estimator (default "displacement").
    se : {"model", "white", "ar1", "bootstrap"}, keyword-only
        SE reported in ``amplitude_se``/``phase_se_deg`` (default "model": the AR(1) GPS
        variance plus the integrated-BT random walk, with the small-sample inflation; module
        docstring "Noise model"; white and AR(1) are always also stored).
    reject_sigma : float or None, keyword-only
        Iterative rejection of points with ``|r| > reject_sigma·rms₂D``, refitting each time
        (dimensionless; default None = off; 2.5 is the CODAS-style choice).
    min_fixes : int, keyword-only
        Fewest fixes for a fit (default 5).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate across for the nav speed, s (default 360).
    n_boot : int, keyword-only
        Bootstrap draws for ``se="bootstrap"`` (default 500).
    random_state : int or None, keyword-only
        Seed of the bootstrap (default 0).
    positions : {"auto", "edges", "fixes"}, keyword-only
        Positions the fit compares with the integrated BT. "edges": the fix positions
        interpolated to the ensemble edges, where the integrated ensemble-mean BT is exact.
        "fixes": every fix. "auto" (default): "edges" when the fixes are dense (median fix
        interval ≤ :data:`DENSE_FIX_FRACTION` of the median ensemble length), else "fixes";
        with fixes only at the ensemble ends (SA-era logging) all three are the same. With
        high-rate fixes and turns inside BT ensembles "fixes" is biased: mid-ensemble fixes lie
        off the linearly interpolated BT displacement by up to the sagitta of the turn
        (A − 1 = +9·10⁻³, φ = −0.15° on a noise-free survey grid with 5-min ensembles and 10-s
        fixes; "edges" is exact to 2·10⁻⁵), and a :class:`CalibrationQualityWarning` says so
        when a period with dense fixes inside its ensembles turns by more than
        :data:`TURN_WARNING_DEG` between consecutive ensembles. With about one fix per ensemble
        (not at the edges, e.g. after a clock-offset shift) "edges" would average adjacent
        fixes' noise and make the SE conservative, so "auto" keeps the fixes
        (docs/calibration.md, "Remaining accuracy limits").
    gps_tau_s : float or None, keyword-only
        The cruise's pooled GPS correlation time, s (``thresholds["gps_tau_s"]`` of
        :func:`bottomtrack_calibration`), used when the period is short (see Returns); None
        (default) or NaN: the period's own correlation.

    Returns
    -------
    DisplacementFit
        Its ``phase_se_deg`` includes the period's ``heading_correction_se`` (averaged with the
        fit's heading weights) in quadrature when the cruise records one, as the segment rows of
        :func:`bottomtrack_calibration` do. Its GPS correlation is the period's own unless
        `gps_tau_s` gives the cruise-pooled correlation time of
        :func:`bottomtrack_calibration` (``thresholds["gps_tau_s"]``): then a short period
        (dof < :data:`INFLATE_BELOW_DOF` at that τ) uses it as the short rows of Table 3 do, so
        that the refit of a Table 3 row reproduces its SE (the editor passes it).

    Raises
    ------
    InsufficientDataError
        No BT in the period, a BT gap inside it, or fewer than `min_fixes` fixes.
    """
    if method not in ("displacement", "velocity"):
        raise ValueError(f"method must be 'displacement' or 'velocity'; found {method!r}")
    if se not in ("model", "white", "ar1", "bootstrap"):
        raise ValueError(f"se must be 'model', 'white', 'ar1' or 'bootstrap'; found {se!r}")
    _check_positions_option(positions)
    prep = _Prepared(cruise, max_fix_gap_s=max_fix_gap_s)
    first, last = _resolve_period(prep, cruise, segment)
    pool = (float(gps_tau_s), np.nan, 0.0) if gps_tau_s is not None and np.isfinite(gps_tau_s) \
        and method == "displacement" and se == "model" else (np.nan, np.nan, 0.0)
    fit = _fit_range(prep, first, last, prep.X, method=method, se=se, reject_sigma=reject_sigma,
                     n_boot=n_boot, random_state=random_state, min_fixes=min_fixes,
                     positions=positions, gps_pool=pool)
    _check_fit(fit, f"dday {prep.dday_start[first]:.4f}")
    # the same phase SE as the segment rows of bottomtrack_calibration (heading term included)
    return _with_heading_se(fit, prep, first, last)


# --------------------------------------------------------------------------------------------
# CODAS Btplot
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class BtplotResult:
    """The CODAS ``Btplot`` estimate (pycurrents ``quick_mpl.Btplot``; method notes §4.4).

    Attributes
    ----------
    amplitude_median, amplitude_mean, amplitude_std : float
        Statistics of the edited per-interval speed ratios ``|V_nav|/|V_bt|`` (dimensionless;
        std with N−1).
    phase_median_deg, phase_mean_deg, phase_std_deg : float
        Statistics of the edited per-interval angle differences, degrees counter-clockwise.
    n_unedited, n_edited : int
        Intervals after ``edit_points`` / surviving the speed, dt and sigma masks.
    ddrange : (float, float)
        First and last BT decimal day of the run, days.
    step, min_depth, max_depth, min_speed, max_sig, max_gap, tol_dt : float
        Parameters: fix intervals, m, m, m/s, std devs, minutes, fraction.
    dayuv : numpy.ndarray
        Interval mid-times, decimal days.
    amplitude, phase_deg : numpy.ndarray
        Per-interval ratio (dimensionless) and angle (degrees CCW, [−180, 180)).
    edited : numpy.ndarray of bool
        True for the intervals kept.
    speed_nav : numpy.ndarray
        Nav speed per interval, m/s.
    dt : numpy.ndarray
        Interval lengths, s.
    """

    amplitude_median: float
    amplitude_mean: float
    amplitude_std: float
    phase_median_deg: float
    phase_mean_deg: float
    phase_std_deg: float
    n_unedited: int
    n_edited: int
    ddrange: tuple[float, float]
    step: int
    min_depth: float
    max_depth: float
    min_speed: float
    max_sig: float
    max_gap: float
    tol_dt: float
    dayuv: np.ndarray = field(repr=False)
    amplitude: np.ndarray = field(repr=False)
    phase_deg: np.ndarray = field(repr=False)
    edited: np.ndarray = field(repr=False)
    speed_nav: np.ndarray = field(repr=False)
    dt: np.ndarray = field(repr=False)

    def btcaluv_text(self, title: str = "ADCP bottomtrack calibration", *,
                     asctime: str | None = None) -> str:
        """The block Btplot appends to ``btcaluv.out`` (method notes §8.2), exact strings.

        Parameters
        ----------
        title : str
            Title line (CODAS: "<cruiseid> bottomtrack calibration"; the default keeps the
            literal ``scripts/catbt.py`` splits on).
        asctime : str, keyword-only
            The "Calculation done at" stamp (default ``time.asctime()`` now).
        """
        stamp = _time.asctime() if asctime is None else asctime
        return "".join([
            "%s\n" % (title,),
            "\nTime range %6.2f to %6.2f" % tuple(self.ddrange),
            "\n   Calculation done at %s" % (stamp,),
            "\n    step: %d" % (self.step,),
            "\n    min_depth: %3.0f   max_depth: %3.0f" % (self.min_depth, self.max_depth),
            "\n    min_speed: %4.1f m/s   max_sig: %4.1f std devs" % (self.min_speed, self.max_sig),
            "\n    max_gap: %5.2f minutes   tol_dt: %4.2f (fraction)" % (self.max_gap, self.tol_dt),
            "\nunedited: %d points" % (self.n_unedited,),
            "\nedited:   %d points, %3.1f min speed, %3.1f max dev" % (
                self.n_edited, self.min_speed, self.max_sig),
            "\n            median     mean      std",
            "\namplitude  %7.4f  %7.4f  %7.4f" % (
                self.amplitude_median, self.amplitude_mean, self.amplitude_std),
            "\nphase      %7.4f  %7.4f  %7.4f" % (
                self.phase_median_deg, self.phase_mean_deg, self.phase_std_deg),
            "\n\n",
        ])

    def edited_text(self) -> str:
        """``btcal_edited.txt``: header and ``'%10.4f  %10.3f   %10.3f'`` (dayuv, amplitude,
        phase) per interval, edited-out intervals as NaN (method notes §8.3)."""
        a = np.where(self.edited, self.amplitude, np.nan)
        p = np.where(self.edited, self.phase_deg, np.nan)
        lines = ["#decimal_day   amplitude     phase\n"]
        lines += ["%10.4f  %10.3f   %10.3f\n" % tup for tup in zip(self.dayuv, a, p)]
        return "".join(lines)


def _btplot_core(day_ref, nav_disp, bt_disp, gap_min, day_bt, depth_bt, *, step, min_speed,
                 max_sig, max_gap, tol_dt, min_depth, max_depth) -> BtplotResult:
    """Btplot on ``.ref``-like rows (day, fix displacement, BT displacement, gap minutes) and
    ``.btm``-like rows (day, depth); all arrays in days, m, minutes."""
    if day_bt.size < 2 or day_ref.size < 2:
        raise InsufficientDataError(f"Btplot needs at least 2 BT rows; found {day_bt.size}")
    ddrange = (float(day_bt[0]), float(day_bt[-1]))
    keep = (gap_min <= max_gap) & (day_ref >= ddrange[0]) & (day_ref <= ddrange[1])
    cal_depth = np.interp(day_ref, day_bt, depth_bt)
    with np.errstate(invalid="ignore"):
        good_depth = (cal_depth >= min_depth) & (cal_depth <= max_depth)
        xx = np.abs(nav_disp.real) + np.abs(nav_disp.imag) + np.abs(bt_disp.real) + np.abs(bt_disp.imag)
        bad_speed = np.isnan(xx) | (xx >= 10000)
    ok = keep & good_depth & ~bad_speed
    if ok.sum() <= 1:
        raise InsufficientDataError(
            f"Btplot: {int(ok.sum())} row(s) survive the gap, depth and bad-value editing; "
            "more than 1 is needed")
    day = day_ref[ok]
    nav_c = np.cumsum(nav_disp[ok])
    bt_c = np.cumsum(bt_disp[ok])
    i0 = np.arange(day.size - step)
    i1 = i0 + step
    dayuv = 0.5 * (day[i0] + day[i1])
    dt = (day[i1] - day[i0]) * 86400.0
    Vn = (nav_c[i1] - nav_c[i0]) / dt
    Vb = (bt_c[i1] - bt_c[i0]) / dt
    speed_nav = np.abs(Vn)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = speed_nav / np.abs(Vb)
    ph = np.rad2deg(np.arctan2(Vn.imag, Vn.real) - np.arctan2(Vb.imag, Vb.real))
    ph = (ph + 180.0) % 360.0 - 180.0
    med_dt = np.median(dt)
    with np.errstate(invalid="ignore"):
        bad = (speed_nav < min_speed) | (np.abs(dt - med_dt) / med_dt >= tol_dt)
    am, pm = ~bad, ~bad
    with np.errstate(invalid="ignore", divide="ignore"):
        for _ in range(2):  # two fixed passes, std with ddof = 0 (pycurrents)
            a_dev = np.abs(a - np.mean(a[am])) / np.std(a[am]) if am.any() else np.zeros_like(a)
            am = am & ~(a_dev > max_sig)
            ph_dev = np.abs(ph - np.mean(ph[pm])) / np.std(ph[pm]) if pm.any() else np.zeros_like(ph)
            badmask = (a_dev > max_sig) | (ph_dev > max_sig)
            am = am & ~badmask
            pm = pm & ~badmask
    kept = am & pm
    n = int(kept.sum())

    def stats(x):
        if n == 0:
            return np.nan, np.nan, np.nan
        v = x[kept]
        return (float(np.median(v)), float(np.mean(v)),
                float(np.std(v, ddof=1)) if n > 1 else np.nan)

    (amed, amean, astd), (pmed, pmean, pstd) = stats(a), stats(ph)
    if n == 0:
        warnings.warn(f"Btplot: no interval survives the editing in dday {ddrange[0]:.4f}-"
                      f"{ddrange[1]:.4f}; its statistics are NaN", CalibrationQualityWarning,
                      stacklevel=3)
    return BtplotResult(
        amplitude_median=amed, amplitude_mean=amean, amplitude_std=astd,
        phase_median_deg=pmed, phase_mean_deg=pmean, phase_std_deg=pstd,
        n_unedited=int(a.size), n_edited=n, ddrange=ddrange, step=int(step),
        min_depth=float(min_depth), max_depth=float(max_depth), min_speed=float(min_speed),
        max_sig=float(max_sig), max_gap=float(max_gap), tol_dt=float(tol_dt),
        dayuv=dayuv, amplitude=a, phase_deg=ph, edited=kept, speed_nav=speed_nav, dt=dt)


def _btplot_prepared(prep: _Prepared, X: np.ndarray, dday_range, **kw) -> BtplotResult:
    finite = np.isfinite(X)
    depth = prep.depth if prep.depth is not None else np.zeros(X.size)
    lo, hi = dday_range if dday_range is not None else (-np.inf, np.inf)
    sel = (prep.dday_end >= lo - 1e-6) & (prep.dday_end <= hi + 1e-6)
    btm = sel & finite & np.isfinite(depth)
    # .ref rows: one per ensemble; the gap is the time without BT, minutes
    gap_before = np.concatenate([[0.0], np.maximum(prep.ts[1:] - prep.te[:-1], 0.0)])
    gap_min = (gap_before + np.where(finite, 0.0, prep.T)) / 60.0
    return _btplot_core(prep.dday_end[sel], prep.nav_disp[sel], (X * prep.T)[sel], gap_min[sel],
                        prep.dday_end[btm], depth[btm], **kw)


def fit_btplot(cruise: xr.Dataset, ddrange: tuple[float, float] | None = None, *, step: int = 1,
               min_speed: float = 2.0, max_sig: float = 2.5, max_gap: float = 0.1,
               tol_dt: float = 0.02, min_depth: float | None = None,
               max_depth: float | None = None, max_fix_gap_s: float = 360.0) -> BtplotResult:
    """The CODAS ``Btplot`` bottom-track estimator (compatibility mode, method notes §4.4).

    Per fix interval (one ensemble in UHDAS): ``a = |V_nav|/|V_bt|`` and ``φ = arg V_nav −
    arg V_bt`` (degrees CCW, wrapped to [−180, 180)); initial masks on nav speed and on interval
    length; two fixed passes of ``max_sig`` editing (ddof 0); median, mean, std (N−1). Not a
    least-squares fit: no SEs, no weighting.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset with ``bt_u``, ``bt_v`` (m/s, ship over ground), ``bt_depth`` and positions.
    ddrange : (float, float) or None
        Decimal-day range, days (default None = all, the CODAS ``'all'``).
    step : int, keyword-only
        Fix intervals per estimate (default 1).
    min_speed : float, keyword-only
        Minimum nav speed, m/s (default 2).
    max_sig : float, keyword-only
        Editing threshold, standard deviations (default 2.5).
    max_gap : float, keyword-only
        Longest BT gap in a row, minutes (default 0.1).
    tol_dt : float, keyword-only
        Allowed relative deviation of an interval from the median interval (default 0.02).
    min_depth, max_depth : float, keyword-only
        BT depth range, m (default: per sonar, as :func:`bt_segments`).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate across, s (default 360).

    Returns
    -------
    BtplotResult

    Raises
    ------
    InsufficientDataError
        Fewer than two rows survive the editing (Btplot writes nothing then).
    """
    prep = _Prepared(cruise, max_fix_gap_s=max_fix_gap_s)
    lo, hi, _ = _depth_limits(cruise, min_depth, max_depth)
    if not np.isfinite(prep.X).any():
        raise InsufficientDataError("no bottom track: bt_u/bt_v are NaN in every ensemble")
    return _btplot_prepared(prep, prep.X, ddrange, step=step, min_speed=min_speed,
                            max_sig=max_sig, max_gap=max_gap, tol_dt=tol_dt, min_depth=lo,
                            max_depth=hi)


# --------------------------------------------------------------------------------------------
# the calibration over all segments
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SegmentFit:
    """One row of the bottom-track table: a segment or the attitude-only part of one.

    Attributes
    ----------
    segment : int
        Segment number (1, 2, … as in :func:`bt_segments`).
    kind : {"segment", "attitude"}
        The whole segment, or its longest attitude-only sub-period.
    first, last : int
        0-based positions of the first and last ensemble (inclusive).
    start_time, end_time : numpy.datetime64
        Start of the first and end of the last ensemble (UTC).
    start_dday, end_dday : float
        The same in decimal days, days.
    n_ensembles : int
        Ensembles in the period.
    ensemble_seconds : float
        Median ensemble length, s.
    heading_source : {"model", "mix", "attitude", "none", "unknown"}
        Source of the heading correction applied over the period (module docstring).
    fit : DisplacementFit
        The fit on the (heading-corrected) cruise.
    fit_unrotated : DisplacementFit
        The same fit with the heading correction undone ([P10] Table 3 brackets).
    btplot : BtplotResult or None
        The CODAS Btplot estimate over the period (None if it could not be computed).
    """

    segment: int
    kind: str
    first: int
    last: int
    start_time: np.datetime64
    end_time: np.datetime64
    start_dday: float
    end_dday: float
    n_ensembles: int
    ensemble_seconds: float
    heading_source: str
    fit: DisplacementFit
    fit_unrotated: DisplacementFit
    btplot: BtplotResult | None


_T3_FORMATS = {
    "start dday": "{:.6f}", "amplitude": "{:.4f}", "phase (deg)": "{:.3f}",
    "SE amplitude": "{:.4f}", "SE phase (deg)": "{:.3f}", "SE amplitude (white)": "{:.4f}",
    "SE phase (white, deg)": "{:.3f}", "residual (m)": "{:.1f}", "amplitude (unrotated)": "{:.4f}",
    "phase (unrotated, deg)": "{:.3f}", "residual (unrotated, m)": "{:.1f}",
}


@dataclass(frozen=True, eq=False)
class BottomTrackResult:
    """Bottom-track calibration of a cruise: one row per segment and attitude-only sub-period.

    Attributes
    ----------
    segments : pandas.DataFrame
        The segments (:func:`bt_segments` table).
    fits : tuple of SegmentFit
        The rows, in time order (each segment followed by its sub-period).
    btplot : BtplotResult or None
        CODAS Btplot over the whole span of the segments (``ddrange`` of the first to the last
        segment), as CODAS runs it with ``ddrange='all'``.
    thresholds : dict
        Every threshold and option used (depth range m, min speed m/s, max gap s, min ensembles,
        max fix gap s, method, se, reject_sigma, Btplot parameters).
    cruise_id : str
        ``cruise.attrs["cruise_id"]`` (or "ADCP").
    notes : tuple of str
        Rows whose SEs are NaN because too few effective degrees of freedom remain for an
        honest one (:data:`MIN_SE_DOF`; the row's ``fit.se_note`` says why). Shown by
        ``summary()``.
    """

    segments: pd.DataFrame
    fits: tuple[SegmentFit, ...]
    btplot: BtplotResult | None
    thresholds: dict
    cruise_id: str = "ADCP"
    notes: tuple[str, ...] = ()

    def table3(self, *, attitude_label: str = "attitude") -> pd.DataFrame:
        """The [P10] Table 3: one row per segment and sub-period.

        Parameters
        ----------
        attitude_label : str, keyword-only
            Label printed for attitude-only rows ([P10] prints "Ashtech").

        Returns
        -------
        pandas.DataFrame
            Columns ``segment``, ``start dday`` (days), ``n ensembles``, ``ensemble length``
            ("5 min"), ``amplitude``, ``phase (deg)`` (CCW), ``SE amplitude``, ``SE phase (deg)``
            (by ``thresholds["se"]``, default AR(1)-inflated), ``SE amplitude (white)``,
            ``SE phase (white, deg)``, ``residual (m)`` (2-D rms), ``heading correction``,
            ``amplitude (unrotated)``, ``phase (unrotated, deg)``, ``residual (unrotated, m)``.
        """
        rows = []
        for f in self.fits:
            src = attitude_label if f.heading_source == "attitude" else f.heading_source
            rows.append({
                "segment": f.segment, "start dday": f.start_dday, "n ensembles": f.n_ensembles,
                "ensemble length": _ensemble_length_label(f.ensemble_seconds),
                "amplitude": f.fit.amplitude, "phase (deg)": f.fit.phase_deg,
                "SE amplitude": f.fit.amplitude_se, "SE phase (deg)": f.fit.phase_se_deg,
                "SE amplitude (white)": f.fit.amplitude_se_white,
                "SE phase (white, deg)": f.fit.phase_se_deg_white,
                "residual (m)": f.fit.rms_2d_m, "heading correction": src,
                "amplitude (unrotated)": f.fit_unrotated.amplitude,
                "phase (unrotated, deg)": f.fit_unrotated.phase_deg,
                "residual (unrotated, m)": f.fit_unrotated.rms_2d_m,
            })
        df = pd.DataFrame(rows)
        df.attrs["se"] = self.thresholds.get("se")
        df.attrs["method"] = self.thresholds.get("method")
        return df

    def table3_markdown(self, *, attitude_label: str = "attitude") -> str:
        """Table 3 as a GitHub-flavoured markdown pipe table (no ``tabulate`` needed).

        Parameters
        ----------
        attitude_label : str, keyword-only
            Label printed for attitude-only rows.
        """
        df = self.table3(attitude_label=attitude_label)
        align = {c: "left" if c in ("ensemble length", "heading correction") else "right" for c in df.columns}
        return markdown_table(df, _T3_FORMATS, index=False, default_format="{}", align=align)

    def to_latex(self, *, attitude_label: str = "attitude") -> str:
        """Table 3 as a LaTeX ``tabular`` (pandas ``DataFrame.to_latex``, needs jinja2).

        Parameters
        ----------
        attitude_label : str, keyword-only
            Label printed for attitude-only rows.
        """
        df = self.table3(attitude_label=attitude_label)
        fmt = {c: (lambda f: (lambda v: f.format(v)))(f) for c, f in _T3_FORMATS.items()}
        return df.to_latex(index=False, formatters=fmt)

    def to_csv(self, path_or_buf=None, *, attitude_label: str = "attitude"):
        """Table 3 as CSV (full precision); returns the text when `path_or_buf` is None.

        Parameters
        ----------
        path_or_buf : str, path or file-like, optional
            Destination (default: return a string).
        attitude_label : str, keyword-only
            Label printed for attitude-only rows.
        """
        return self.table3(attitude_label=attitude_label).to_csv(path_or_buf, index=False)

    def to_xarray(self) -> xr.Dataset:
        """The table and the residuals as a Dataset (dimension ``row``; residuals on
        ``residual_point`` with ``residual_row``), thresholds in attrs, CF units."""
        se = self.thresholds.get("se")
        # name: (getter, units, long_name)
        spec = {
            "segment": (lambda f: f.segment, "1", "segment number"),
            "kind": (lambda f: f.kind, None, "segment or attitude-only sub-period"),
            "start_time": (lambda f: f.start_time, None, "start of the first ensemble (UTC)"),
            "end_time": (lambda f: f.end_time, None, "end of the last ensemble (UTC)"),
            "start_dday": (lambda f: f.start_dday, "days", "decimal day of the start"),
            "n_ensembles": (lambda f: f.n_ensembles, "1", "ensembles"),
            "ensemble_seconds": (lambda f: f.ensemble_seconds, "s", "median ensemble length"),
            "heading_source": (lambda f: f.heading_source, None, "heading-correction source"),
            "amplitude": (lambda f: f.fit.amplitude, "1", "BT scale factor A (multiplies BT)"),
            "phase": (lambda f: f.fit.phase_deg, "degree", "BT phase, counter-clockwise"),
            "amplitude_se": (lambda f: f.fit.amplitude_se, "1", f"SE of A ({se})"),
            "phase_se": (lambda f: f.fit.phase_se_deg, "degree", f"SE of phase ({se})"),
            "amplitude_se_white": (lambda f: f.fit.amplitude_se_white, "1", "SE of A, white noise"),
            "phase_se_white": (lambda f: f.fit.phase_se_deg_white, "degree", "SE of phase, white noise"),
            "amplitude_se_ar1": (lambda f: f.fit.amplitude_se_ar1, "1", "SE of A, AR(1)-inflated"),
            "phase_se_ar1": (lambda f: f.fit.phase_se_deg_ar1, "degree", "SE of phase, AR(1)-inflated"),
            "rho": (lambda f: f.fit.rho, "1", "lag-1 autocorrelation of the residuals"),
            "rms_2d": (lambda f: f.fit.rms_2d_m, "m", "2-D rms fit residual"),
            "n_used": (lambda f: f.fit.n_used, "1", "points used"),
            "n_total": (lambda f: f.fit.n_total, "1", "points available"),
            "amplitude_unrotated": (lambda f: f.fit_unrotated.amplitude, "1",
                                    "A without heading correction"),
            "phase_unrotated": (lambda f: f.fit_unrotated.phase_deg, "degree",
                                "phase without heading correction, counter-clockwise"),
            "rms_2d_unrotated": (lambda f: f.fit_unrotated.rms_2d_m, "m",
                                 "2-D rms residual without heading correction"),
        }
        data = {}
        for name, (get, units, long_name) in spec.items():
            values = np.array([get(f) for f in self.fits])
            if values.dtype.kind == "M":
                values = values.astype("datetime64[ns]")
            elif values.dtype.kind in "OU":
                values = values.astype(str)
            attrs = {"long_name": long_name, **({"units": units} if units else {})}
            data[name] = ("row", values, attrs)
        ds = xr.Dataset(data, coords={"row": np.arange(len(self.fits))})
        res = [f.fit.residuals.assign(
                   residual_row=("fix_time", np.full(f.fit.residuals.sizes["fix_time"], i)))
               for i, f in enumerate(self.fits)]
        if res:
            r = xr.concat(res, dim="fix_time")
            ds["residual_time"] = ("residual_point", r["fix_time"].values,
                                   {"long_name": "fix time of the residual (UTC)"})
            for name, new in (("east_m", "residual_east"), ("north_m", "residual_north"),
                              ("used", "residual_used"), ("residual_row", "residual_row")):
                ds[new] = ("residual_point", r[name].values, dict(r[name].attrs))
        ds.attrs = {k: (str(v) if v is None or isinstance(v, (tuple, list, dict)) else v)
                    for k, v in self.thresholds.items()}
        ds.attrs["cruise_id"] = self.cruise_id
        ds.attrs["title"] = "bottom-track calibration (adcpkit.stages.bottomtrack)"
        return ds

    def summary(self) -> str:
        """CODAS-like text summary: thresholds, then one line per row (view of the result)."""
        th = self.thresholds
        lines = [
            f"{self.cruise_id} bottomtrack calibration (adcpkit, {th['method']} least squares, "
            f"SE: {th['se']})",
            f"    depth: {th['min_depth_m']:g} to {th['max_depth_m']:g} m ({th['depth_range_source']})"
            f"   min_speed: {th['min_speed_m_s']:.1f} m/s   max_gap: {th['max_gap_s']:g} s"
            f"   min_ensembles: {th['min_ensembles']}",
            f"    reject_sigma: {th['reject_sigma']}   unrotated: {th['unrotated']}",
            "seg  start dday    n   ens     amplitude (unrot)           phase deg (unrot)"
            "          resid m (unrot)  heading",
        ]
        for f in self.fits:
            a, u = f.fit, f.fit_unrotated
            lines.append(
                f"{f.segment:3d}  {f.start_dday:10.6f} {f.n_ensembles:4d} "
                f"{_ensemble_length_label(f.ensemble_seconds):>6s}  "
                f"{a.amplitude:.4f}±{a.amplitude_se:.4f} ({u.amplitude:.4f})  "
                f"{a.phase_deg:7.3f}±{a.phase_se_deg:.3f} ({u.phase_deg:7.3f})  "
                f"{a.rms_2d_m:5.1f} ({u.rms_2d_m:5.1f})  {f.heading_source}")
        for n in self.notes:
            lines.append(f"note: {n}")
        if self.btplot is not None:
            b = self.btplot
            lines.append(f"Btplot (all): edited {b.n_edited} of {b.n_unedited}; amplitude median "
                         f"{b.amplitude_median:.4f} mean {b.amplitude_mean:.4f}; phase median "
                         f"{b.phase_median_deg:.4f} mean {b.phase_mean_deg:.4f}")
        return "\n".join(lines) + "\n"

    def _btplot_for(self, segment):
        if segment is None:
            b = self.btplot
        else:
            rows = [f for f in self.fits if f.segment == segment and f.kind == "segment"]
            if not rows:
                raise ValueError(f"segment {segment} is not in the result "
                                 f"({sorted({f.segment for f in self.fits})})")
            b = rows[0].btplot
        if b is None:
            raise InsufficientDataError("the Btplot estimate could not be computed for "
                                        f"{'the cruise' if segment is None else f'segment {segment}'}")
        return b

    def btcaluv_text(self, title: str | None = None, *, segment: int | None = None,
                     asctime: str | None = None) -> str:
        """The ``btcaluv.out`` block of the CODAS Btplot estimator (method notes §8.2).

        Parameters
        ----------
        title : str, optional
            Title line (default "ADCP bottomtrack calibration", the literal ``catbt`` splits on).
        segment : int, keyword-only
            A segment number for a block over that segment only (default: the whole span).
        asctime : str, keyword-only
            The "Calculation done at" stamp (default now).
        """
        title = "ADCP bottomtrack calibration" if title is None else title
        return self._btplot_for(segment).btcaluv_text(title, asctime=asctime)

    def edited_text(self, *, segment: int | None = None) -> str:
        """``btcal_edited.txt`` lines (``'%10.4f  %10.3f   %10.3f'``; method notes §8.3).

        Parameters
        ----------
        segment : int, keyword-only
            A segment number (default: the whole span).
        """
        return self._btplot_for(segment).edited_text()


def bottomtrack_calibration(
    cruise: xr.Dataset,
    *,
    segments: pd.DataFrame | list | None = None,
    subperiods: Literal["attitude"] | None = "attitude",
    unrotated: xr.Dataset | None = None,
    method: Literal["displacement", "velocity"] = "displacement",
    se: Literal["model", "white", "ar1", "bootstrap"] = "model",
    reject_sigma: float | None = None,
    min_depth: float | None = None,
    max_depth: float | None = None,
    min_speed: float = 2.0,
    max_gap_s: float = 6.0,
    min_ensembles: int = 10,
    min_fixes: int = 5,
    max_fix_gap_s: float = 360.0,
    btplot: bool = True,
    btplot_step: int = 1,
    btplot_max_sig: float = 2.5,
    btplot_max_gap_min: float = 0.1,
    btplot_tol_dt: float = 0.02,
    n_boot: int = 500,
    random_state: int | None = 0,
    positions: Literal["auto", "edges", "fixes"] = "auto",
    fix_time_offset_s: float = 0.0,
    gps_correlation: Literal["cruise", "segment"] = "cruise",
) -> BottomTrackResult:
    """Bottom-track calibration of every segment of a cruise ([P10] §4.4.1, Table 3).

    For each segment (and, when it is "mix", its attitude-only sub-period): the displacement
    fit on the cruise as given (heading-corrected if it was rotated) and on the unrotated BT,
    the heading-correction source label, and the CODAS Btplot estimate.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset, normally heading-corrected with :func:`adcpkit.core.rotation.rotate`
        (``heading_correction``, degrees, and ``heading_correction_source`` flags on ``time``).
    segments : DataFrame or list of (start, end), keyword-only
        Segments to fit (default: :func:`bt_segments` with the thresholds below). A list holds
        datetime64 pairs (UTC) or decimal-day pairs (days); a pair that is empty or holds fewer
        than `min_ensembles` ensembles is dropped alone (a :class:`CalibrationQualityWarning`
        names it) and the others keep their numbers, 1, 2, ... in the order given.
    subperiods : {"attitude"} or None, keyword-only
        Add a row for the longest attitude-only run (flag 0) of each "mix" segment (default).
    unrotated : xarray.Dataset, keyword-only
        The cruise without heading correction (same ensembles). Default: undo the recorded
        ``heading_correction`` on the BT velocities.
    method : {"displacement", "velocity"}, keyword-only
        Least-squares form (default "displacement", [P10]).
    se : {"model", "white", "ar1", "bootstrap"}, keyword-only
        SE reported in the table (default "model", as :func:`fit_displacement`).
    reject_sigma : float or None, keyword-only
        Iterative rejection threshold in units of the 2-D rms (default None = off).
    min_depth, max_depth : float, keyword-only
        BT depth range, m (default per sonar, §4.1).
    min_speed : float, keyword-only
        Minimum nav speed, m/s (default 2).
    max_gap_s : float, keyword-only
        Longest time gap inside a segment, s (default 6).
    min_ensembles : int, keyword-only
        Shortest usable segment or sub-period, ensembles (default 10).
    min_fixes : int, keyword-only
        Fewest fixes for a fit (default 5).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate across, s (default 360).
    btplot : bool, keyword-only
        Also run the CODAS Btplot estimator (default True).
    btplot_step, btplot_max_sig, btplot_max_gap_min, btplot_tol_dt : keyword-only
        Btplot ``step`` (fix intervals, 1), ``max_sig`` (std devs, 2.5), ``max_gap``
        (minutes, 0.1), ``tol_dt`` (fraction, 0.02).
    n_boot : int, keyword-only
        Bootstrap draws for ``se="bootstrap"`` (default 500).
    random_state : int or None, keyword-only
        Bootstrap seed (default 0).
    positions : {"auto", "edges", "fixes"}, keyword-only
        The positions at the ensemble edges, every fix, or "auto" (default: the edges when
        there are several fixes per ensemble, else the fixes) in the fits
        (:func:`fit_displacement`; "fixes" with high-rate fixes is biased in turns and warns).
    fix_time_offset_s : float, keyword-only
        Evaluate the fix positions at the ensemble times plus this, s (default 0): the
        water-track ``dt`` ("fix − PC", :attr:`~adcpkit.stages.watertrack.WaterTrackResult.dt_median_s`)
        when the GPS clock is off (pitfall 5; fixes stamped 30 s early give dt ≈ −30 s).
    gps_correlation : {"cruise", "segment"}, keyword-only
        The lag-1 GPS noise correlation of the AR(1) factor (displacement form): from the
        correlation time pooled over the cruise's segments (default "cruise", module
        docstring) or from each segment's own residuals ("segment", the earlier behaviour).

    Returns
    -------
    BottomTrackResult

    Raises
    ------
    InsufficientDataError
        No bottom track, or no segment long enough to fit (segments that are too short are
        skipped with a :class:`CalibrationQualityWarning` naming them).
    """
    if subperiods not in ("attitude", None):
        raise ValueError(f"subperiods must be 'attitude' or None; found {subperiods!r}")
    if method not in ("displacement", "velocity"):
        raise ValueError(f"method must be 'displacement' or 'velocity'; found {method!r}")
    if se not in ("model", "white", "ar1", "bootstrap"):
        raise ValueError(f"se must be 'model', 'white', 'ar1' or 'bootstrap'; found {se!r}")
    prep = _Prepared(cruise, max_fix_gap_s=max_fix_gap_s, fix_time_offset_s=fix_time_offset_s)
    lo, hi, src = _depth_limits(cruise, min_depth, max_depth)
    if segments is None:
        segs = _segments(prep, min_depth=lo, max_depth=hi, min_speed=min_speed,
                         max_gap_s=max_gap_s, min_ensembles=min_ensembles, depth_source=src)
    elif isinstance(segments, pd.DataFrame):
        missing = {"first", "last", "start_dday", "end_dday"} - set(segments.columns)
        if missing:
            raise ValueError(f"segments= needs the columns of bt_segments(); missing {sorted(missing)}")
        segs = segments
    else:
        # a period that is empty or shorter than min_ensembles drops only itself (a warning
        # names it); the others keep their numbers (1, 2, ... in the order given)
        rows, numbers, bad = [], [], []
        for k, p in enumerate(segments, start=1):
            try:
                a, b = _resolve_period(prep, cruise, tuple(p))
            except InsufficientDataError as err:
                bad.append(f"period {k} {list(p)}: {err}")
                continue
            if b - a + 1 < min_ensembles:
                bad.append(f"period {k} {list(p)}: {b - a + 1} ensembles, fewer than "
                           f"min_ensembles={min_ensembles}")
                continue
            rows.append((a, b))
            numbers.append(k)
        if bad:
            warnings.warn(f"{len(bad)} bottom-track period(s) of segments= dropped: " + "; ".join(bad),
                          CalibrationQualityWarning, stacklevel=2)
        segs = pd.DataFrame({
            "start_time": [prep.time_start[a] for a, _ in rows],
            "end_time": [prep.time[b] for _, b in rows],
            "start_dday": [prep.dday_start[a] for a, _ in rows],
            "end_dday": [prep.dday_end[b] for _, b in rows],
            "n_ensembles": [b - a + 1 for a, b in rows],
            "ensemble_seconds": [float(np.median(prep.T[a:b + 1])) for a, b in rows],
            "duration_s": [prep.te[b] - prep.ts[a] for a, b in rows],
            "first": [a for a, _ in rows], "last": [b for _, b in rows],
        }, index=pd.Index(numbers, dtype=int, name="segment"))
    if len(segs) == 0:
        raise InsufficientDataError(
            f"no bottom-track segment with at least {min_ensembles} ensembles; nothing to fit "
            "(lower min_ensembles if short segments are acceptable)")

    # the BT without heading correction
    if unrotated is not None:
        if not np.array_equal(unrotated["time"].values, cruise["time"].values):
            raise ValueError("unrotated= must have the same ensembles (time) as the cruise")
        X_unrot = unrotated["bt_u"].values.astype(float) + 1j * unrotated["bt_v"].values.astype(float)
        unrot_desc = "given (unrotated=)"
    elif prep.has_hc:
        X_unrot = prep.X * np.exp(-1j * np.deg2rad(prep.dh_bt))
        unrot_desc = "recorded heading_correction undone"
    else:
        X_unrot = None
        unrot_desc = "none (the cruise records no heading correction)"

    _check_positions_option(positions)
    if gps_correlation not in ("cruise", "segment"):
        raise ValueError("gps_correlation must be 'cruise' or 'segment'; "
                         f"found {gps_correlation!r}")
    fit_kw = dict(method=method, se=se, reject_sigma=reject_sigma, n_boot=n_boot,
                  random_state=random_state, min_fixes=min_fixes, positions=positions)
    gps_pool = (np.nan, np.nan, 0.0)
    if gps_correlation == "cruise" and method == "displacement" and se == "model" and len(segs) > 1:
        first_pass = []
        for _, row in segs.iterrows():
            try:
                first_pass.append(_fit_range(prep, int(row["first"]), int(row["last"]), prep.X,
                                             **{**fit_kw, "se": "model"})._gps_noise)
            except InsufficientDataError:
                continue
        gps_pool = _reml_gps_tau(first_pass)
    fit_kw["gps_pool"] = gps_pool
    bp_kw = dict(step=btplot_step, min_speed=min_speed, max_sig=btplot_max_sig,
                 max_gap=btplot_max_gap_min, tol_dt=btplot_tol_dt, min_depth=lo, max_depth=hi)
    out: list[SegmentFit] = []
    skipped: list[str] = []
    no_se: list[str] = []
    for seg_no, row in segs.iterrows():
        a0, a1 = int(row["first"]), int(row["last"])
        if prep.flags is not None:
            label = _source_label(prep.flags[a0:a1 + 1])
        else:
            label = "unknown" if prep.has_hc else "none"
        periods = [("segment", a0, a1, label)]
        if subperiods == "attitude" and label == "mix":
            s0, s1 = _longest_run(prep.flags[a0:a1 + 1] == 0)
            if s1 - s0 >= min_ensembles:
                periods.append(("attitude", a0 + s0, a0 + s1 - 1, "attitude"))
            else:
                skipped.append(f"attitude-only part of segment {seg_no} ({s1 - s0} ensembles, "
                               f"fewer than min_ensembles={min_ensembles})")
        for kind, b0, b1, lab in periods:
            where = f"segment {seg_no}" + (" (attitude-only)" if kind == "attitude" else "") + \
                f" at dday {prep.dday_start[b0]:.4f}"
            try:
                fit = _fit_range(prep, b0, b1, prep.X, **fit_kw)
                fit_u = fit if X_unrot is None else _fit_range(prep, b0, b1, X_unrot, **fit_kw)
            except InsufficientDataError as err:
                skipped.append(f"{where}: {err}")
                continue
            _check_fit(fit, where)
            if fit.se_note:
                no_se.append(f"{where}: {fit.se_note}")
            fit = _with_heading_se(fit, prep, b0, b1)
            bp = None
            if btplot:
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", CalibrationQualityWarning)
                        bp = _btplot_prepared(prep, prep.X, (prep.dday_end[b0], prep.dday_end[b1]),
                                              **bp_kw)
                except InsufficientDataError:
                    bp = None
            out.append(SegmentFit(
                segment=int(seg_no), kind=kind, first=b0, last=b1,
                start_time=prep.time_start[b0], end_time=prep.time[b1],
                start_dday=float(prep.dday_start[b0]), end_dday=float(prep.dday_end[b1]),
                n_ensembles=b1 - b0 + 1, ensemble_seconds=float(np.median(prep.T[b0:b1 + 1])),
                heading_source=lab, fit=fit, fit_unrotated=fit_u, btplot=bp))
    if skipped:
        warnings.warn("bottom-track rows skipped: " + "; ".join(skipped), CalibrationQualityWarning,
                      stacklevel=2)
    notes = tuple(f"no standard error (estimate kept, SE NaN) for {n}" for n in no_se)
    if not out:
        raise InsufficientDataError("no bottom-track segment could be fitted: " + "; ".join(skipped))
    bp_all = None
    if btplot:
        try:
            bp_all = _btplot_prepared(prep, prep.X, (float(segs["start_dday"].min()),
                                                     float(segs["end_dday"].max())), **bp_kw)
        except InsufficientDataError as err:
            warnings.warn(f"Btplot over all segments failed: {err}", CalibrationQualityWarning,
                          stacklevel=2)
    thresholds = {
        "min_depth_m": lo, "max_depth_m": hi, "depth_range_source": src,
        "min_speed_m_s": float(min_speed), "max_gap_s": float(max_gap_s),
        "min_ensembles": int(min_ensembles), "min_fixes": int(min_fixes),
        "max_fix_gap_s": float(max_fix_gap_s), "method": method, "se": se,
        "reject_sigma": reject_sigma, "subperiods": subperiods, "unrotated": unrot_desc,
        "positions": positions, "fix_time_offset_s": float(fix_time_offset_s),
        "gps_correlation": gps_correlation, "gps_tau_s": float(gps_pool[0]),
        "btplot_step": int(btplot_step), "btplot_max_sig": float(btplot_max_sig),
        "btplot_max_gap_min": float(btplot_max_gap_min), "btplot_tol_dt": float(btplot_tol_dt),
    }
    return BottomTrackResult(segments=segs, fits=tuple(out), btplot=bp_all, thresholds=thresholds,
                             cruise_id=str(cruise.attrs.get("cruise_id", "ADCP")), notes=notes)
