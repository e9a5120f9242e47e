"""The whole calibration chain in one call: ``adcpkit.calibrate(cruise, **params)``
(:func:`adcpkit.chain.calibration.calibrate`).

Stages (one module each): heading correction (:mod:`adcpkit.stages.heading`), water track
(:mod:`adcpkit.stages.watertrack`, which averages shorter ensembles to 5 minutes first), bottom track
(:mod:`adcpkit.stages.bottomtrack`, its fixes evaluated at the times corrected by the water-track
clock offset ``dt`` when that is significant: ``bt_clock_offset``, pitfall 5), combination
(:mod:`adcpkit.stages.combine`), non-destructive rotation (:mod:`adcpkit.core.rotation`) and the check:
water track on the rotated cruise. :func:`calibrate` is a short driver over the steps of
:mod:`adcpkit.chain.steps`, the same steps the notebook stages of :mod:`adcpkit.chain.workbench` run.

Which estimates are combined (method notes §6.1-6.2; :mod:`adcpkit.chain.final`): the water-track
mean of the events with no attitude gap in their window (all events when there is no heading
correction) and the bottom-track fits made wholly on attitude heading (attitude-only segments and
the attitude sub-periods of mixed segments; every segment when there are none), each BT phase
with a systematic floor by heading source (:data:`SYSTEMATIC_FLOOR_DEG`). The amplitude is the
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
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from adcpkit.chain._helpers import add_note
from adcpkit.chain.final import (
    SYSTEMATIC_FLOOR_DEG,
    FinalValues,
    bt_estimate_records,
    final_values,
    wt_estimate_record,
)
from adcpkit.chain.steps import (
    CLOCK_OFFSET_MIN_S,
    CLOCK_OFFSET_SIGNIFICANCE,
    bottomtrack_step,
    check_step,
    clock_offset_step,
    corrected_cruise,
    heading_step,
    rotation_step,
    transducer_offset_step,
    watertrack_step,
)
from adcpkit.core.schema import check_cruise
from adcpkit.exceptions import InsufficientDataError
from adcpkit.stages import bottomtrack, heading, watertrack
from adcpkit.stages.combine import PhaseCombination

__all__ = ["calibrate", "CalibrationResult", "SYSTEMATIC_FLOOR_DEG", "CLOCK_OFFSET_SIGNIFICANCE",
           "CLOCK_OFFSET_MIN_S",
           "FinalValues", "final_values", "bt_estimate_records", "wt_estimate_record"]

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
        from adcpkit.report.tables import table3

        return table3(self.bottomtrack)

    def table4(self):
        """Table 4 (water track: all points, no attitude gaps, no rotation)."""
        if self.watertrack is None:
            raise InsufficientDataError("no water-track calibration in this result: " + "; ".join(self.notes))
        from adcpkit.report.tables import table4

        return table4(self.watertrack, self.watertrack_unrotated)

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
            verb = ("applied" if o.get("applied", True) else "NOT applied (not significant)"
                    if o.get("strength") == "not significant" else "NOT applied (weak signal)")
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
        function's options and means "estimate"). An estimate that is "not significant" (the
        joint test of no offset) or "weak" (NaN, too few turns) is not applied (a note says so;
        ``applied`` in the record). Default None: fixes used as they are.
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
    hc, err = heading_step(cruise, routed["heading"])
    if err is not None:
        add_note(notes, f"no accurate heading ({err}); calibrating with the gyro heading only")
    offset_record = None
    if transducer_offset is not None:
        cruise, offset_record = _apply_offset(cruise, transducer_offset, hc, notes)
    corrected = corrected_cruise(cruise, hc)
    # water track first: its median dt (the GPS clock offset, pitfall 5) goes to the bottom track
    wt, wt_raw, err = watertrack_step(corrected, cruise, routed["watertrack"], heading_corrected=hc is not None)
    if err is not None:
        add_note(notes, f"water track not usable ({err})")
    bt_params = dict(routed["bottomtrack"])
    clock = clock_offset_step(bt_clock_offset, bt_params, notes, wt=wt)
    bt_params["fix_time_offset_s"] = clock["fix_time_offset_s"]
    bt, err = bottomtrack_step(corrected, cruise, bt_params)
    if err is not None:
        add_note(notes, f"bottom track not usable ({err})")
    if bt is None and wt is None:
        raise InsufficientDataError("neither bottom track nor water track gives a usable estimate: "
                                    + "; ".join(notes))
    wt_rec = wt_estimate_record(wt, hc is not None) if wt is not None else None
    fv = final_values(wt_rec, bt_estimate_records(bt) if bt is not None else [], **routed["combine"])
    notes.extend(fv.notes)
    rotated = rotation_step(cruise, fv, hc, by="adcpkit.calibrate", clock=clock)
    check = None
    if wt is not None:
        check, err = check_step(rotated, routed["watertrack"], heading_corrected=hc is not None)
        if err is not None:
            add_note(notes, f"check on the rotated cruise failed ({err})")
    comb = fv.combination
    return CalibrationResult(
        amplitude=fv.amplitude, amplitude_se=fv.amplitude_se, phase_deg=fv.phase_deg,
        phase_se_deg=fv.phase_se_deg, heading=hc, bottomtrack=bt, watertrack=wt,
        watertrack_unrotated=wt_raw, combination=comb if len(comb.estimates) > 1 else None,
        rotated=rotated, check=check["result"] if check is not None else None,
        amplitude_source=fv.amplitude_source, phase_sources=fv.phase_sources, notes=tuple(notes),
        params=routed, transducer_offset=offset_record, bt_clock_offset=clock)


def _apply_offset(cruise: xr.Dataset, spec, hc, notes: list):
    """The cruise with its fixes moved to the transducer, and the record of what was applied
    (an estimate on the cruise with the heading correction `hc`; one that is not significant, or
    weak, is not applied)."""
    from adcpkit.stages import offset

    def estimate(options):
        return offset.transducer_offset(cruise, heading_correction=hc, **options)

    move, record = transducer_offset_step(spec, estimate)
    if move is None:
        if record.get("strength") == "not significant":
            add_note(notes, f"transducer offset not applied: not significant (joint test of no offset, p = "
                            f"{record['p_value']:.2g}); an offset that is known can be given as (starboard_m, "
                            "forward_m)")
            return cruise, record
        se = max(record["starboard_se_m"], record["forward_se_m"])
        add_note(notes, f"transducer offset not applied: weak signal ({record['n_turns']} turns"
                        + (f", SE {se:.1f} m" if np.isfinite(se) else "") + "); give it as (starboard_m, forward_m)")
        return cruise, record
    return offset.apply_transducer_offset(cruise, *move, heading_correction=hc), record
