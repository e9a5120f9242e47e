"""The whole calibration chain in one call: ``adcpkit.calibrate(cruise, **params)``
(:func:`adcpkit.chain.calibration.calibrate`).

Stages (one module each): heading correction (:mod:`adcpkit.stages.heading`), water track
(:mod:`adcpkit.stages.watertrack`, which averages shorter ensembles to 5 minutes first), bottom track
(:mod:`adcpkit.stages.bottomtrack`, its fixes evaluated at the times corrected by the water-track
clock offset ``dt`` when that is significant: ``bt_clock_offset``, pitfall 5), combination
(:mod:`adcpkit.stages.combine`), non-destructive rotation (:mod:`adcpkit.core.rotation`) and the check:
water track on the rotated cruise.

Which estimates are combined (method notes §6.1-6.2): the water-track mean of the events with
no attitude gap in their window (all events when there is no heading correction) and the
bottom-track fits made wholly on attitude heading (attitude-only segments and the attitude
sub-periods of mixed segments; every segment when there are none), each BT phase with a
systematic floor by heading source (:data:`SYSTEMATIC_FLOOR_DEG`). The amplitude is the
water-track one by default.

Parameters reach the stages in two ways: a dict per stage (``heading={...}``,
``bottomtrack={...}``, ``watertrack={...}``, ``combine={...}``), or flat keywords that exactly
one stage accepts (``clip_var=0.07`` goes to the water track). An unknown or ambiguous name is an
error, never silently dropped.

When a method cannot be used (no attitude heading, no bottom track, no water-track events) the
chain goes on with what there is, says so in a :class:`~adcpkit.exceptions.CalibrationQualityWarning`
and in ``result.notes``, and raises :class:`~adcpkit.exceptions.InsufficientDataError` only
when neither method yields a usable estimate.

Degenerate inputs (issue 13 part 4) give a result with stated limits or an
``InsufficientDataError``, never an internal error: zero scatter (noise-free data) gives
estimates with a zero SE, taken as exact by the combination (:mod:`adcpkit.stages.combine`) with a
note that the SE of 0 is a lower limit; a single water-track event, a constant heading, a
cruise that is all bottom track or all gaps, or a single BT segment give whatever estimates
remain, with notes; nothing usable at all is an ``InsufficientDataError``. A hypothesis test
(``tests/test_calibration_degenerate.py``) checks this over random small cruises.
"""

from __future__ import annotations

import inspect
import warnings
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from adcpkit.core.rotation import rotate
from adcpkit.core.schema import append_history, check_cruise
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages import bottomtrack, heading, watertrack
from adcpkit.stages.combine import (
    PhaseCombination,
    PhaseEstimate,
    combine_amplitudes,
    combine_phases,
    inconsistency_note,
)

__all__ = ["calibrate", "CalibrationResult", "SYSTEMATIC_FLOOR_DEG", "CLOCK_OFFSET_SIGNIFICANCE",
           "CLOCK_OFFSET_MIN_S",
           "FinalValues", "final_values", "bt_estimate_records", "wt_estimate_record"]

# Systematic floors of BT phases by heading-correction source (method notes §6.2 [ASSUMPTION]):
# model-based dh leaves ~0.2-0.3 deg of unmodelled heading error in a segment; a clean attitude
# record ~0.05-0.1 deg.
SYSTEMATIC_FLOOR_DEG = {"attitude": 0.1, "mix": 0.2, "model": 0.3, "none": 0.3}

_STAGES = {
    "heading": heading.heading_correction,
    "bottomtrack": bottomtrack.bottomtrack_calibration,
    "watertrack": watertrack.watertrack_calibration,
}


@dataclass(frozen=True)
class CalibrationResult:
    """Everything :func:`calibrate` computed.

    Attributes
    ----------
    amplitude, amplitude_se : float
        Final scale factor A (multiplier; water track unless only bottom track was usable) and
        its standard error.
    phase_deg, phase_se_deg : float
        Final misalignment φ, degrees counter-clockwise (combination of BT and WT), and its SE.
    heading : HeadingCorrection or None
        The heading correction applied (None: gyro only).
    bottomtrack : BottomTrackResult or None
        Bottom-track calibration on the heading-corrected cruise (unrotated values inside).
    watertrack : WaterTrackResult or None
        Water-track calibration on the heading-corrected, 5-minute cruise.
    watertrack_unrotated : WaterTrackResult or None
        The same on the cruise without heading correction (Table 4 row 3).
    combination : PhaseCombination or None
        How the phase was combined (None when a single estimate was used as is).
    rotated : xarray.Dataset
        The whole cruise rotated by ``A·e^{iφ}·e^{i·dh}`` (non-destructively; the applied
        factors are recorded in its attrs and ``heading_correction`` variable).
    check : WaterTrackResult or None
        Water track on the rotated cruise: A ≈ 1, φ ≈ 0 within their SEs.
    amplitude_source, phase_sources : str, tuple of str
        Which estimates the final values came from.
    notes : tuple of str
        What could not be used and why (also given as warnings).
    params : dict
        The parameters passed to each stage.
    transducer_offset : dict or None
        The transducer offset applied to the fixes before the BT and WT fits (``starboard_m``,
        ``forward_m``, ``source`` "given" or "estimated", and for an estimate its SEs, signal,
        strength and turns; see :mod:`adcpkit.stages.offset`); None when none was applied.
    bt_clock_offset : dict
        The GPS clock offset given to the bottom track: ``fix_time_offset_s`` (s, "fix − PC";
        0 when none), ``applied``, ``source`` ("water track", "given", ...), and the water-track
        ``dt_median_s``, ``dt_se_s`` (s) and ``n_points`` it came from (NaN, 0 otherwise).
    """

    amplitude: float
    amplitude_se: float
    phase_deg: float
    phase_se_deg: float
    heading: object | None
    bottomtrack: object | None
    watertrack: object | None
    watertrack_unrotated: object | None
    combination: PhaseCombination | None
    rotated: xr.Dataset = field(repr=False)
    check: object | None = None
    amplitude_source: str = ""
    phase_sources: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    params: dict = field(default_factory=dict)
    transducer_offset: object | None = None
    bt_clock_offset: dict = field(default_factory=dict)

    def table3(self):
        """Table 3 (bottom track per segment), or raise if bottom track was not usable."""
        if self.bottomtrack is None:
            raise InsufficientDataError("no bottom-track calibration in this result: " + "; ".join(self.notes))
        return self.bottomtrack.table3()

    def table4(self):
        """Table 4 (water track: all points, no attitude gaps, no rotation)."""
        if self.watertrack is None:
            raise InsufficientDataError("no water-track calibration in this result: " + "; ".join(self.notes))
        return self.watertrack.table4(unrotated=self.watertrack_unrotated)

    def summary(self) -> str:
        """Text summary of the final values, their sources and the check."""
        lines = [
            "adcpkit calibration",
            f"  amplitude A = {self.amplitude:.4f} +/- {self.amplitude_se:.4f}  ({self.amplitude_source})",
            f"  phase phi   = {self.phase_deg:.3f} +/- {self.phase_se_deg:.3f} deg counter-clockwise "
            f"({', '.join(self.phase_sources)})",
        ]
        if self.combination is not None:
            lines += ["  " + s for s in self.combination.summary().splitlines()]
        if self.check is not None:
            lines.append(f"  check on the rotated cruise: A = {self.check.amplitude:.4f} +/- "
                         f"{self.check.amplitude_se:.4f}, phi = {self.check.phase_deg:.3f} +/- "
                         f"{self.check.phase_se_deg:.3f} deg")
        if self.transducer_offset is not None:
            o = self.transducer_offset
            se = (f" +/- {o['starboard_se_m']:.2f}" if "starboard_se_m" in o else "",
                  f" +/- {o['forward_se_m']:.2f}" if "forward_se_m" in o else "")
            verb = "applied" if o.get("applied", True) else "NOT applied (weak signal)"
            lines.append(f"  transducer offset {verb} ({o['source']}): starboard {o['starboard_m']:.2f}{se[0]} m, "
                         f"forward {o['forward_m']:.2f}{se[1]} m")
        c = self.bt_clock_offset
        if c.get("applied"):
            lines.append(f"  bottom-track fixes at time {c['fix_time_offset_s']:+.1f} s (GPS clock offset, "
                         f"{c['source']})")
        for n in self.notes:
            lines.append(f"  note: {n}")
        return "\n".join(lines)

    def to_xarray(self) -> xr.Dataset:
        """The final numbers and their provenance as a small Dataset (attrs)."""
        ds = xr.Dataset()
        ds.attrs = {
            "amplitude": self.amplitude, "amplitude_se": self.amplitude_se,
            "phase_deg": self.phase_deg, "phase_se_deg": self.phase_se_deg,
            "amplitude_source": self.amplitude_source, "phase_sources": "; ".join(self.phase_sources),
            "notes": "; ".join(self.notes),
        }
        if self.transducer_offset is not None:
            ds.attrs.update({f"transducer_offset_{k}": v for k, v in self.transducer_offset.items()
                             if isinstance(v, (int, float, str))})
        for k, v in self.bt_clock_offset.items():
            ds.attrs[f"bt_clock_{k}"] = int(v) if isinstance(v, bool) else v
        if self.check is not None:
            ds.attrs.update(check_amplitude=self.check.amplitude, check_amplitude_se=self.check.amplitude_se,
                            check_phase_deg=self.check.phase_deg, check_phase_se_deg=self.check.phase_se_deg)
        return ds


def _accepted_parameters() -> dict[str, set]:
    """Parameter names each stage accepts (``cruise`` and ``unrotated`` are set by the chain)."""
    accepted = {name: set(inspect.signature(f).parameters) - {"cruise", "unrotated"}
                for name, f in _STAGES.items()}
    accepted["combine"] = set(inspect.signature(final_values).parameters) - {"wt_record", "bt_records"}
    return accepted


def _route_params(params: dict, accepted: dict[str, set] | None = None) -> dict[str, dict]:
    """Split `params` into one dict per stage (module docstring); TypeError on a bad name."""
    accepted = accepted or _accepted_parameters()
    routed = {name: {} for name in accepted}
    for key, value in params.items():
        if key in routed:
            if not isinstance(value, dict):
                raise TypeError(f"stage parameters {key}= must be a dict; found {type(value).__name__}")
            bad = set(value) - accepted[key]
            if bad:
                raise TypeError(f"{key} has no parameter(s) {sorted(bad)}; it accepts {sorted(accepted[key])}")
            routed[key].update(value)
            continue
        owners = [name for name, names in accepted.items() if key in names]
        if not owners:
            raise TypeError(f"no calibration stage has a parameter {key!r}")
        if len(owners) > 1:
            raise TypeError(f"parameter {key!r} is ambiguous (stages {owners}); pass it as "
                            f"{owners[0]}={{{key!r}: ...}}")
        routed[owners[0]][key] = value
    return routed


def _note(notes: list, message: str) -> None:
    notes.append(message)
    warnings.warn(message, CalibrationQualityWarning, stacklevel=3)


def bt_estimate_records(bt) -> list[dict]:
    """Every usable bottom-track fit of `bt` as a plain record (for the combination, and for
    JSON between notebook stages): label, segment, kind ("segment" or "attitude" sub-period),
    heading_source, phase_deg, phase_se_deg, amplitude, amplitude_se, start_dday."""
    rows = []
    for r in bt.fits:
        if r.fit is None or not np.isfinite(r.fit.phase_deg):
            continue
        rows.append({
            "label": f"segment {r.segment}" + (" (attitude part)" if r.kind == "attitude" else ""),
            "segment": int(r.segment), "kind": r.kind, "heading_source": r.heading_source,
            "phase_deg": float(r.fit.phase_deg), "phase_se_deg": float(r.fit.phase_se_deg),
            "amplitude": float(r.fit.amplitude), "amplitude_se": float(r.fit.amplitude_se),
            "start_dday": float(r.start_dday)})
    return rows


def wt_estimate_record(wt, corrected: bool) -> dict:
    """The water-track selection used for the final values, as a plain record: the events with
    no attitude gap in their window when the cruise was heading-corrected with source flags and
    that leaves enough points for a phase SE (watertrack.MIN_POINTS_FOR_SE), else all points."""
    sel = wt
    if corrected and (wt.events["source_max"].values >= 0).any():
        sub = wt.subset(source_max=1, label="no attitude gaps", warn=False)
        if sub.n_used >= 2 and (np.isfinite(sub.phase_se_deg) or not np.isfinite(wt.phase_se_deg)):
            sel = sub
    return {"selection": sel.selection, "amplitude": float(sel.amplitude),
            "amplitude_se": float(sel.amplitude_se), "phase_deg": float(sel.phase_deg),
            "phase_se_deg": float(sel.phase_se_deg), "n_used": int(sel.n_used),
            "n_total": int(sel.n_total), "result": sel,
            "notes": [n for n in sel.notes if not n.startswith("trend")]}


def _select_bt(records: list[dict], which: str) -> list[dict]:
    if which not in ("attitude", "all"):
        raise ValueError(f"combine bt_rows must be 'attitude' or 'all'; found {which!r}")
    if which == "attitude":
        att = [r for r in records if r["heading_source"] == "attitude"]
        if att:
            return att
    return [r for r in records if r["kind"] == "segment"]


@dataclass(frozen=True)
class FinalValues:
    """The final amplitude and phase and where they came from (see :func:`final_values`)."""

    amplitude: float
    amplitude_se: float
    amplitude_source: str
    phase_deg: float
    phase_se_deg: float
    phase_sources: tuple[str, ...]
    combination: PhaseCombination
    notes: tuple[str, ...]


def final_values(wt_record: dict | None, bt_records: list[dict], *, bt_rows: str = "attitude",
                 systematic_floor_deg: dict | None = None, alpha: float = 0.01,
                 amplitude_from: str = "watertrack") -> FinalValues:
    """Combine the water-track and bottom-track estimates into the final A and φ (§6.2).

    Parameters
    ----------
    wt_record : dict or None
        From :func:`wt_estimate_record` (None: no water track).
    bt_records : list of dict
        From :func:`bt_estimate_records` (empty: no bottom track).
    bt_rows : {"attitude", "all"}, keyword-only
        BT fits that enter the phase: attitude-only ones (default; all segments when there are
        none) or all segments.
    systematic_floor_deg : dict, keyword-only
        Systematic floor by heading source, degrees (default :data:`SYSTEMATIC_FLOOR_DEG`).
    alpha : float, keyword-only
        Significance of the chi-square consistency test.
    amplitude_from : {"watertrack", "bottomtrack"}, keyword-only
        Source of the amplitude (default water track; bottom track when WT is missing or its
        amplitude has no SE, e.g. from too few points, and a BT fit has one; a note says so).
    """
    if amplitude_from not in ("watertrack", "bottomtrack"):
        raise ValueError(f"amplitude_from must be 'watertrack' or 'bottomtrack'; found {amplitude_from!r}")
    floors = {**SYSTEMATIC_FLOOR_DEG, **(systematic_floor_deg or {})}
    notes: list[str] = []
    estimates, sources = [], []
    if wt_record is not None and wt_record["n_used"] < 2:
        _note(notes, f"water track kept {wt_record['n_used']} of {wt_record['n_total']} point(s) "
                     "(the editing needs at least 2); not used")
        wt_record = None
    if wt_record is not None:
        for n in wt_record.get("notes", ()):
            _note(notes, f"water track {wt_record['selection']}: {n}")
        estimates.append(PhaseEstimate(f"WT {wt_record['selection']}", wt_record["phase_deg"],
                                       wt_record["phase_se_deg"]))
        sources.append(f"water track {wt_record['selection']} ({wt_record['n_used']} of "
                       f"{wt_record['n_total']} points)")
    rows = _select_bt(bt_records, bt_rows) if bt_records else []
    no_se = [r for r in rows if not np.isfinite(r["phase_se_deg"])]
    if no_se:  # a note, not a warning: the row is in Table 3 with its estimate and a NaN SE
        notes.append("bottom-track fit(s) without an honest standard error (too few effective "
                     "degrees of freedom) left out of the combination: "
                     + ", ".join(r["label"] for r in no_se))
        rows = [r for r in rows if np.isfinite(r["phase_se_deg"])]
    for r in rows:
        estimates.append(PhaseEstimate(f"BT {r['label']}", r["phase_deg"], r["phase_se_deg"],
                                       floors.get(r["heading_source"], floors["none"])))
        # an attitude-only row's label already names its heading source
        src = "" if r.get("kind") == "attitude" else f" ({r['heading_source']})"
        sources.append(f"bottom track {r['label']}{src}")
    if not estimates:
        raise InsufficientDataError("neither bottom track nor water track gives a usable phase"
                                    + (": " + "; ".join(notes) if notes else ""))
    comb = combine_phases(estimates, alpha=alpha, warn=False)
    # the sources are the estimates combined: one left out (no SE) is named in the notes instead
    sources = [src for e, src in zip(estimates, sources)
               if np.isfinite(e.phase_deg) and np.isfinite(e.se_deg)]
    for n in comb.left_out:
        _note(notes, f"left out of the phase combination: {n}")
    if comb.exact_labels:
        _note(notes, f"zero standard error (zero scatter, e.g. noise-free data) in "
                     f"{', '.join(comb.exact_labels)}: taken as exact; the phase SE of 0 is a lower "
                     "limit, not a measured uncertainty")
    if not comb.consistent:
        _note(notes, inconsistency_note(comb))
    wt_amp_ok = wt_record is not None and bool(np.isfinite(wt_record["amplitude_se"]))
    bt_amp_ok = any(np.isfinite(r["amplitude_se"]) for r in rows)
    if amplitude_from == "watertrack" and wt_record is not None and (wt_amp_ok or not bt_amp_ok):
        amplitude, amplitude_se = wt_record["amplitude"], wt_record["amplitude_se"]
        amp_src = f"water track {wt_record['selection']}"
        if not wt_amp_ok:
            _note(notes, f"amplitude from water track {wt_record['selection']} without a standard error "
                         "(the water track withheld it) and no bottom-track amplitude with one")
    else:
        if amplitude_from == "watertrack" and wt_record is not None:
            _note(notes, f"amplitude from bottom track: the water-track amplitude "
                         f"({wt_record['amplitude']:.4f}, {wt_record['n_used']} point(s)) has no "
                         "standard error; BT and WT scale factors can differ by ~0.5 %")
        if not rows:
            raise InsufficientDataError("no amplitude: water track is not usable and neither is bottom track")
        try:
            ac = combine_amplitudes([(f"BT {r['label']}", r["amplitude"], r["amplitude_se"]) for r in rows],
                                    warn=False)
        except InsufficientDataError as err:
            raise InsufficientDataError(f"no amplitude: water track is not usable and no bottom-track "
                                        f"fit has a finite amplitude and SE ({err})") from None
        for n in ac.left_out:
            _note(notes, f"left out of the amplitude combination: {n}")
        amplitude, amplitude_se = ac.amplitude, ac.amplitude_se
        if ac.exact_labels:  # zero scatter: the exact fits carry all the weight (combine.py)
            _note(notes, "bottom-track amplitude with zero standard error (zero scatter): taken as "
                         "exact; its SE of 0 is a lower limit")
        amp_src = "bottom track (inverse-variance mean of the fits used for the phase)"
        if amplitude_from == "watertrack" and wt_record is None:
            _note(notes, "amplitude from bottom track (no water track); BT and WT scale factors can "
                         "differ by ~0.5 %")
    return FinalValues(amplitude=float(amplitude), amplitude_se=float(amplitude_se),
                       amplitude_source=amp_src, phase_deg=comb.phase_deg,
                       phase_se_deg=comb.phase_se_deg, phase_sources=tuple(sources),
                       combination=comb, notes=tuple(notes))


def calibrate(cruise: xr.Dataset, *, transducer_offset=None, bt_clock_offset="watertrack",
              **params) -> CalibrationResult:
    """Run the calibration chain on a cruise with the CODAS defaults.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md); not modified.
    **params
        Stage parameters: ``heading={...}``, ``bottomtrack={...}``, ``watertrack={...}``,
        ``combine={...}`` (``alpha`` of the consistency test, ``bt_rows`` = "attitude" (default:
        the attitude-only BT fits, or all segments when there are none) or "all",
        ``systematic_floor_deg`` = dict by heading source, ``amplitude_from`` = "watertrack"
        (default) or "bottomtrack"), or flat names that exactly one stage accepts.
    transducer_offset : (float, float), "estimate", dict or None, keyword-only
        Move the fixes from the GPS antenna to the transducer before the bottom-track and
        water-track fits (:func:`adcpkit.stages.offset.apply_transducer_offset`): ``(starboard_m,
        forward_m)`` in metres, or ``"estimate"`` to estimate it first with
        :func:`adcpkit.stages.offset.transducer_offset` (heading-corrected; a dict gives that
        function's options and means "estimate"). A "weak" estimate (NaN without turns, or an
        SE above 3 m) is not applied (a note says so; ``applied`` in the record). Default None:
        fixes used as they are.
    bt_clock_offset : "watertrack", float or None, keyword-only
        GPS clock offset for the bottom track (``fix_time_offset_s`` of
        :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration`, s, "fix − PC"; pitfall 5).
        Default "watertrack": the water-track median ``dt`` when it differs from 0 by more than
        :data:`CLOCK_OFFSET_SIGNIFICANCE` (3) of its SEs and by at least
        :data:`CLOCK_OFFSET_MIN_S` (5 s), else 0; a number: that offset, s;
        None: no correction. ``bottomtrack={"fix_time_offset_s": ...}`` overrides it. What was
        used is in ``result.bt_clock_offset``, ``to_xarray()`` attrs and ``summary()``.

    Returns
    -------
    CalibrationResult

    Raises
    ------
    CruiseFormatError
        (or a subclass: MissingVariableError, TimeOrderError, UnitsError, PositionError) when
        the cruise does not follow the data model (:func:`adcpkit.core.schema.check_cruise`).
    InsufficientDataError
        When neither bottom track nor water track yields a usable estimate.
    TypeError
        For an unknown or ambiguous stage parameter.
    """
    check_cruise(cruise)
    routed = _route_params(params)
    notes: list[str] = []

    # 1. heading correction
    hc = None
    try:
        hc = heading.heading_correction(cruise, **routed["heading"])
    except InsufficientDataError as err:
        _note(notes, f"no accurate heading ({err}); calibrating with the gyro heading only")
    offset_record = None
    if transducer_offset is not None:
        cruise, offset_record = _apply_offset(cruise, transducer_offset, hc, notes)
    corrected = rotate(cruise, dh=hc) if hc is not None else cruise

    # 2. water track (5-minute ensembles), with and without heading correction; first, because
    # its median dt (the GPS clock offset, pitfall 5) goes to the bottom track
    wt = wt_raw = None
    try:
        wt = watertrack.watertrack_calibration(corrected, **routed["watertrack"])
        if hc is not None:
            wt_raw = watertrack.watertrack_calibration(cruise, **routed["watertrack"])
    except InsufficientDataError as err:
        _note(notes, f"water track not usable ({err})")

    # 3. bottom track, its fixes at the clock-corrected times
    bt = None
    bt_params = dict(routed["bottomtrack"])
    clock = _bt_clock_offset(bt_clock_offset, bt_params, wt, notes)
    bt_params["fix_time_offset_s"] = clock["fix_time_offset_s"]
    if "bt_u" not in cruise or "bt_v" not in cruise:
        _note(notes, "bottom track not usable (the cruise has no bottom-track variables)")
    else:
        try:
            bt = bottomtrack.bottomtrack_calibration(corrected, unrotated=cruise, **bt_params)
        except InsufficientDataError as err:
            _note(notes, f"bottom track not usable ({err})")
    if bt is None and wt is None:
        raise InsufficientDataError("neither bottom track nor water track gives a usable estimate: "
                                    + "; ".join(notes))

    # 4. combination
    wt_rec = wt_estimate_record(wt, hc is not None) if wt is not None else None
    fv = final_values(wt_rec, bt_estimate_records(bt) if bt is not None else [], **routed["combine"])
    notes.extend(fv.notes)
    amplitude, amplitude_se, phase = fv.amplitude, fv.amplitude_se, fv.phase_deg

    # 5. rotation of the whole cruise and the check
    rotated = rotate(cruise, amplitude=amplitude, phase_deg=phase, dh=hc)
    rotated = append_history(rotated, f"adcpkit.calibrate: A = {amplitude:.5f}, phi = {phase:.4f} deg"
                             + (f"; bottom-track fixes at time + {clock['fix_time_offset_s']:.1f} s "
                                f"({clock['source']})" if clock["applied"] else ""))
    check = None
    if wt is not None:
        try:
            check = wt_estimate_record(watertrack.watertrack_calibration(rotated, **routed["watertrack"]),
                                       hc is not None)["result"]
        except InsufficientDataError as err:
            _note(notes, f"check on the rotated cruise failed ({err})")
    comb = fv.combination
    return CalibrationResult(
        amplitude=amplitude, amplitude_se=amplitude_se, phase_deg=phase,
        phase_se_deg=fv.phase_se_deg, heading=hc, bottomtrack=bt, watertrack=wt,
        watertrack_unrotated=wt_raw, combination=comb if len(comb.estimates) > 1 else None,
        rotated=rotated, check=check, amplitude_source=fv.amplitude_source,
        phase_sources=fv.phase_sources, notes=tuple(notes), params=routed,
        transducer_offset=offset_record, bt_clock_offset=clock)


#: Significance (in SEs of the water-track median dt) above which ``calibrate`` gives the
#: water-track clock offset to the bottom track (``bt_clock_offset="watertrack"``).
CLOCK_OFFSET_SIGNIFICANCE = 3.0
#: Smallest water-track clock offset given to the bottom track, s (with the significance test).
CLOCK_OFFSET_MIN_S = 5.0


def _bt_clock_offset(spec, bt_params: dict, wt, notes: list) -> dict:
    """The fix-time offset for the bottom track (``bt_clock_offset=`` of :func:`calibrate`).

    [DERIVED] The water-track ``dt`` of an event is the shift that best aligns the GPS and
    ADCP velocity jumps ("fix − PC", method notes §5.6); its median over the edited points is
    the GPS clock offset (pitfall 5). Its SE is ``1.2533·std/√N`` (median of N Gaussian
    points). It is applied when ``|dt| > CLOCK_OFFSET_SIGNIFICANCE·SE`` and ``|dt| ≥
    CLOCK_OFFSET_MIN_S``: a true offset of tens of seconds is ten SEs (a 30-s offset on the
    ``p10`` preset: −26 ± 2.5 and −30 ± 2.5 s on two seeds), while without one the median is
    noise, or a small systematic of the dt estimate itself (−1.8 ± 0.5 s on a 1.5-day ``modern``
    cruise without an offset), whose shift would only add scatter to the BT fits; below 5 s
    the along-track shift (30 m at 6 m/s) is under the SA-era fix noise and an order below the
    30-s case that biases the BT phase by 2–3 SE.
    """
    rec = {"fix_time_offset_s": 0.0, "applied": False, "source": "none",
           "dt_median_s": np.nan, "dt_se_s": np.nan, "n_points": 0}
    if "fix_time_offset_s" in bt_params:  # given to the bottom track stage: that wins
        v = float(bt_params["fix_time_offset_s"])
        rec.update(fix_time_offset_s=v, applied=v != 0.0, source="given (bottomtrack)")
        return rec
    if spec is None:
        return rec
    if not isinstance(spec, str):
        try:
            v = float(spec)
        except (TypeError, ValueError):
            raise ValueError(f"bt_clock_offset must be 'watertrack', a number of seconds or None; "
                             f"found {spec!r}") from None
        if not np.isfinite(v):
            raise ValueError(f"bt_clock_offset must be finite; found {spec!r}")
        rec.update(fix_time_offset_s=v, applied=v != 0.0, source="given")
        return rec
    if spec != "watertrack":
        raise ValueError(f"bt_clock_offset must be 'watertrack', a number of seconds or None; found {spec!r}")
    rec["source"] = "water track (not significant)"
    if wt is None or wt.n_used < 3:
        rec["source"] = "none (no water track with at least 3 points for the clock offset)"
        return rec
    dt = np.asarray(wt.edited["dt"].values, float)
    dt = dt[np.isfinite(dt)]
    if dt.size < 3:
        rec["source"] = "none (no water-track dt for the clock offset)"
        return rec
    med = float(np.median(dt))
    se = float(1.2533 * np.std(dt, ddof=1) / np.sqrt(dt.size))
    rec.update(dt_median_s=med, dt_se_s=se, n_points=int(dt.size))
    if abs(med) > CLOCK_OFFSET_SIGNIFICANCE * se and abs(med) >= CLOCK_OFFSET_MIN_S:
        rec.update(fix_time_offset_s=med, applied=True, source="water track")
        _note(notes, f"GPS clock offset: the water-track median dt is {med:+.1f} +/- {se:.1f} s "
                     f"({dt.size} points); the bottom-track fixes are evaluated at the ensemble "
                     "times corrected by it (pitfall 5)")
    return rec


def _apply_offset(cruise: xr.Dataset, spec, hc, notes: list):
    """The cruise with its fixes moved to the transducer, and the record of what was applied."""
    from adcpkit.stages import offset as _offset

    if isinstance(spec, str) or isinstance(spec, dict):
        if isinstance(spec, str) and spec != "estimate":
            raise ValueError(f"transducer_offset must be (starboard_m, forward_m), 'estimate' or a dict of "
                             f"options; found {spec!r}")
        options = spec if isinstance(spec, dict) else {}
        est = _offset.transducer_offset(cruise, heading_correction=hc, **options)
        record = {"source": "estimated", **est.scalars()}
        if not est.usable or est.strength == "weak":
            se = max(est.starboard_se_m, est.forward_se_m)
            _note(notes, f"transducer offset not applied: weak signal ({est.n_turns} turns"
                         + (f", SE {se:.1f} m" if np.isfinite(se) else "") + "); give it as (starboard_m, forward_m)")
            record["applied"] = False
            return cruise, record
        record["applied"] = True
        dx, dy = est.starboard_m, est.forward_m
    else:
        try:
            dx, dy = (float(v) for v in spec)
        except (TypeError, ValueError):
            raise ValueError(f"transducer_offset must be (starboard_m, forward_m) in metres, 'estimate' or a "
                             f"dict of options; found {spec!r}") from None
        record = {"source": "given", "starboard_m": dx, "forward_m": dy}
    moved = _offset.apply_transducer_offset(cruise, dx, dy, heading_correction=hc)
    return moved, record
