"""The calibration section of a cruise report, as text: what a run folder holds, in words.

:func:`read_run_folder` gathers what the notebooks wrote (``summary.json``, the stage JSON
files, Tables 3 and 4 as Markdown and LaTeX, the figures) into a :class:`RunRecord`;
:func:`section_paragraphs` turns its numbers into the paragraphs of the section, in the order
of a cruise report's calibration section: heading correction, bottom track, water track, final
calibration (with the consistency test), the check after rotation, the values for the
acquisition system, and the warnings that bear on the result. The paragraphs are plain text
(Unicode φ, ±, −); :mod:`~adcpkit.report.section_html` and :mod:`~adcpkit.report.section_latex`
render them.

Every number in the text comes from the run folder; the words change with them (a missing
stage, an inconsistent combination, a check outside its SE, a low attitude coverage are said).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

from adcpkit.report.summary import format_estimate

__all__ = ["RunRecord", "Paragraph", "FigureEntry", "TableEntry", "FIGURES", "TABLES", "ReportInputError",
           "read_run_folder", "section_paragraphs", "estimate_text", "CHECK_SE_LIMIT"]

CHECK_SE_LIMIT = 2.0
"""A check on the rotated cruise further than this many SEs from (A = 1, φ = 0) is a warning."""

ATTITUDE_COVERAGE_WARN = 0.5
"""Below this fraction of ensembles with an attitude (or interpolated) heading, a warning."""

WT_KEPT_WARN = 0.5
"""Below this fraction of water-track points kept by the editing, a warning."""

BY_DEPTH_ALPHA = 0.01
"""Level of the constant-with-depth tests below which the text says "not constant" and warns
(the level of the phase-combination test)."""


class ReportInputError(ValueError):
    """The folder given is not a complete run folder (what is missing and how to get it)."""


@dataclass(frozen=True)
class FigureEntry:
    """One figure of the section: file stem in ``figures/``, its title and caption."""

    stem: str
    title: str
    caption: str


@dataclass(frozen=True)
class TableEntry:
    """One table of the section: file stem in ``tables/``, its number and caption."""

    stem: str
    number: int
    caption: str


#: The figures of the section, in order (those missing from a run folder are left out).
FIGURES: tuple[FigureEntry, ...] = (
    FigureEntry("heading_correction", "Heading correction",
                "Heading correction dh (gyro minus the accurate heading, degrees, clockwise) for each "
                "ensemble, coloured by its source: the GPS attitude heading, interpolated across short "
                "gaps, or the model of dh fitted where no attitude is available; grey points are measured "
                "values not used (quality control, despiking). The lower panel is the source flag. No "
                "error bars."),
    FigureEntry("bottomtrack_residuals", "Bottom-track fit residuals",
                "Residuals (m, east and north) of the bottom-track fit navigation = A·e^(iφ)·BT "
                "displacement, one column per segment: with the heading correction (top row) and with no "
                "heading correction, gyro only (lower row); dashed lines are the fit over the "
                "attitude-only part of a segment. The 2-D rms of each fit is in the legend. No error "
                "bars."),
    FigureEntry("watertrack_points", "Water-track calibration points",
                "Amplitude A (dimensionless) and phase φ (degrees, counter-clockwise) of each water-track "
                "event against time: heading-corrected with the selection used for the calibration (upper "
                "pair) and with no heading correction, gyro only (lower pair). Open circles: all points; "
                "filled: points kept by the editing; grey band: the edit window around the median; the "
                "solid line is the mean of the kept points, whose value ± its standard error is in the "
                "legend. Points carry no error bars."),
    FigureEntry("watertrack_histograms", "Water-track statistics",
                "Histograms of the kept water-track points: phase φ (degrees), scale factor 100·(A − 1) "
                "(percent) and the time shift dt between the GPS fixes and the ADCP clock (s), each with "
                "its mean marked; the last panel is dt against time for all (open) and kept (filled) "
                "points. No error bars."),
    FigureEntry("calibration_check", "Final calibration and check",
                "Top: the phase estimates combined into the final φ (water track and bottom-track "
                "segments), each ±1 statistical standard error (thick bar) and ±1 total standard error "
                "including the systematic floor (thin bar); the green band is the combined φ ± 1 SE and "
                "the title gives the consistency test. Lower left: amplitude estimates ±1 SE; the final A "
                "is the water-track value (green band, ±1 SE), the bottom-track values are shown for "
                "comparison only. Lower right: the water-track calibration repeated on the rotated cruise, "
                "±1 SE bars, against the target (φ = 0, A = 1)."),
    FigureEntry("transducer_offset", "Transducer offset",
                "Position of the transducer relative to the GPS antenna (m, starboard and forward), "
                "estimated from the turns: the geometry with the antenna at the origin (left) and a zoom "
                "on the estimate with its 1-SE and 2-SE ellipses (right)."),
    FigureEntry("calibration_by_depth", "Calibration by depth",
                "Amplitude A (dimensionless) and phase φ (degrees) of the water-track calibration computed "
                "for each depth layer, with ±1 SE bars; the shaded band is the reference layer used for the "
                "calibration, and the title gives the test for a constant calibration with depth."),
)

#: The tables of the section (numbered 3 and 4 as in the cruise report the method follows).
TABLES: tuple[TableEntry, ...] = (
    TableEntry("table3", 3,
               "Bottom-track calibration, one row per segment and attitude-only part: amplitude A "
               "(dimensionless) and phase φ (degrees, counter-clockwise) ± 1 standard error, the 2-D rms "
               "of the fit residuals, and φ with no heading correction (gyro only). Times are decimal "
               "days."),
    TableEntry("table4", 4,
               "Water-track calibration: points kept by the editing of all points, mean A and mean φ "
               "± 1 standard error, the standard deviations of the points, and (for cruises long enough) "
               "the linear trends over 30 days ± 1 SE; the last row has no heading correction (gyro "
               "only)."),
)


@dataclass(frozen=True)
class Paragraph:
    """One paragraph of the section: its heading (may repeat the previous one: same subsection)
    and plain text."""

    heading: str
    text: str


@dataclass(frozen=True)
class RunRecord:
    """What a complete run folder holds, read once.

    Attributes
    ----------
    run_dir : pathlib.Path
        The run folder.
    summary, heading, bottomtrack, watertrack : dict
        ``summary.json`` and the stage JSON files (empty dict when a stage file is absent).
    tables : dict of str to (str, str)
        Table stem -> (Markdown text, LaTeX text) of the tables in ``tables/``.
    figures : tuple of (FigureEntry, pathlib.Path)
        The figures of :data:`FIGURES` found in ``figures/`` (PNG), in order.
    """

    run_dir: Path
    summary: dict
    heading: dict
    bottomtrack: dict
    watertrack: dict
    tables: dict
    figures: tuple

    @property
    def cruise_id(self) -> str:
        return str(self.summary.get("cruise_id") or self.run_dir.name)

    def figure_number(self, stem: str) -> int | None:
        """Number of a figure in the section (1, 2, ...), None when the run has none of it."""
        for i, (entry, _) in enumerate(self.figures, start=1):
            if entry.stem == stem:
                return i
        return None


def _read_json(path: Path) -> dict:
    if not path.exists():
        return {}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ReportInputError(f"{path}: not valid JSON ({err}); rerun the chain (adcpkit run "
                               "--overwrite) to rewrite it") from None


def read_run_folder(run_dir) -> RunRecord:
    """Read the outputs of a complete run folder.

    Parameters
    ----------
    run_dir : path
        A run folder written by ``adcpkit run`` or ``adcpkit demo`` (``runs/<cruise_id>/``).

    Raises
    ------
    ReportInputError
        No such folder, an incomplete run (``INCOMPLETE`` marker, no ``summary.json``) or a
        summary without the final calibration.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ReportInputError(f"{run_dir}: no such run folder (give the folder adcpkit run wrote, "
                               "runs/<cruise_id>/)")
    summary_path = run_dir / "summary.json"
    if (run_dir / "INCOMPLETE").exists() or not summary_path.exists():
        raise ReportInputError(f"{run_dir}: the run is incomplete (no summary.json or an INCOMPLETE marker); "
                               "run the chain to its end first (adcpkit run CONFIG.yaml)")
    summary = _read_json(summary_path)
    missing = [k for k in ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg") if k not in summary]
    if missing:
        raise ReportInputError(f"{summary_path} lacks {', '.join(missing)}: the run did not reach the final "
                               "rotation (notebook 04); run the whole chain")
    tables = {}
    for entry in TABLES:
        md, tex = (run_dir / "tables" / f"{entry.stem}{s}" for s in (".md", ".tex"))
        if md.exists() and tex.exists():
            tables[entry.stem] = (md.read_text(), tex.read_text())
    figures = tuple((e, run_dir / "figures" / f"{e.stem}.png") for e in FIGURES
                    if (run_dir / "figures" / f"{e.stem}.png").exists())
    return RunRecord(run_dir=run_dir, summary=summary, heading=_read_json(run_dir / "heading.json"),
                     bottomtrack=_read_json(run_dir / "bottomtrack.json"),
                     watertrack=_read_json(run_dir / "watertrack.json"), tables=tables, figures=figures)


# ---------------------------------------------------------------------------------------------
# the words
# ---------------------------------------------------------------------------------------------

def _finite(*values) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def estimate_text(value, se, unit: str = "") -> str:
    """"1.0064 ± 0.0013" (rounded at the SE's second significant digit), with a proper minus."""
    if not _finite(value):
        return "not available"
    text = format_estimate(float(value), float(se) if _finite(se) else float("nan")).replace(" +/- ", " ± ")
    return text.replace("-", "−") + unit


def _pct(part: int, whole: int) -> str:
    return f"{100.0 * part / whole:.0f} %" if whole else "0 %"


def _fig(rec: RunRecord, stem: str) -> str:
    n = rec.figure_number(stem)
    return f" (Figure {n})" if n else ""


def _tab(rec: RunRecord, stem: str) -> str:
    number = {t.stem: t.number for t in TABLES}[stem]
    return f" (Table {number})" if stem in rec.tables else ""


def _intro(rec: RunRecord) -> str:
    s = rec.summary
    methods = [m for m, ok in (("bottom tracking", bool(rec.bottomtrack.get("estimates"))),
                               ("water tracking", bool(s.get("n_wt_total")))) if ok]
    return (f"The ADCP of cruise {rec.cruise_id} was calibrated by {' and '.join(methods) or 'no method'}. "
            "Both methods estimate a scale factor A and a misalignment angle φ such that the corrected "
            "velocity is Uc = A·e^(iφ)·U, with U = u + iv the measured velocity (east + i·north) and φ the "
            "angle, in degrees counter-clockwise, from the heading reference's forward axis to the "
            "transducer's. Bottom tracking compares the ship's displacement over the ground measured by the "
            "ADCP with that from the GPS fixes; water tracking compares the changes of the ship's velocity "
            "relative to a reference layer of water, across accelerations (stations, speed changes, turns), "
            "with the changes over the ground from the fixes.")


def _heading(rec: RunRecord) -> str:
    h = rec.heading
    counts = {k: int(v) for k, v in (h.get("counts") or {}).items()}
    n = sum(counts.values())
    if not h.get("heading_corrected", bool(n)) or not n:
        return ("No heading correction was applied: the velocities are rotated with the gyro heading "
                "only, so φ includes the gyro's error.")
    parts = [f"the GPS attitude heading for {counts.get('attitude', 0)} ({_pct(counts.get('attitude', 0), n)})"]
    if counts.get("interpolated"):
        parts.append(f"an interpolation across short attitude gaps for {counts['interpolated']} "
                     f"({_pct(counts['interpolated'], n)})")
    if counts.get("model"):
        parts.append(f"a model of the gyro error fitted to the attitude data for {counts['model']} "
                     f"({_pct(counts['model'], n)})")
    if counts.get("none"):
        parts.append(f"none for {counts['none']} ({_pct(counts['none'], n)})")
    return ("Before either calibration the gyro heading was corrected to the accurate heading, ensemble by "
            f"ensemble{_fig(rec, 'heading_correction')}. Of the {n} ensembles, the correction came from "
            + "; ".join(parts) + ". The calibration angle φ is therefore relative to the GPS attitude "
            "antenna array, not to the gyro.")


def _bottomtrack(rec: RunRecord) -> str:
    est = rec.bottomtrack.get("estimates") or []
    segs = [e for e in est if e.get("kind") == "segment"]
    parts = [e for e in est if e.get("kind") == "attitude"]
    if not segs:
        reason = "; ".join(rec.bottomtrack.get("notes") or []) or "no contiguous bottom tracking long enough"
        return f"No bottom-track segment was usable ({reason}), so the calibration rests on the water track."
    p = rec.bottomtrack.get("parameters") or {}
    sources = {}
    for e in segs:
        sources.setdefault(e.get("heading_source", "?"), []).append(str(e.get("segment")))
    src = "; ".join(f"segment{'s' if len(v) > 1 else ''} {', '.join(v)} with the {k} heading correction"
                    for k, v in sources.items())
    amps = [e["amplitude"] for e in segs if _finite(e.get("amplitude"))]
    phs = [e["phase_deg"] for e in segs if _finite(e.get("phase_deg"))]
    text = (f"Bottom tracking was contiguous over {len(segs)} segment{'s' if len(segs) != 1 else ''} "
            f"long enough for a fit (at least {p.get('min_ensembles', '?')} ensembles at a speed of at "
            f"least {p.get('min_speed', '?')} m/s): {src}{_tab(rec, 'table3')}.")
    if parts:
        which = ", ".join(str(e.get("segment")) for e in parts)
        text += (f" Segment{'s' if len(parts) != 1 else ''} {which} also had a part with a complete attitude "
                 "record, fitted again on that part alone.")
    if len(segs) > 1:
        text += (f" Over the segments, φ ranges from {min(phs):.2f}° to {max(phs):.2f}° and A from "
                 f"{min(amps):.4f} to {max(amps):.4f}.".replace("-", "−"))
    clock = rec.bottomtrack.get("clock_offset") or {}
    if clock:
        applied = clock.get("applied")
        text += (f" The time offset between the GPS fixes and the ADCP clock, from the {clock.get('source', '?')}, "
                 f"is {estimate_text(clock.get('dt_median_s'), clock.get('dt_se_s'), ' s')}"
                 + ("; it was applied to the fixes." if applied else "; it was not applied."))
    text += (" The table also gives φ with no heading correction (gyro only), whose difference from the "
             f"corrected φ shows what the heading correction does{_fig(rec, 'bottomtrack_residuals')}.")
    return text


def _watertrack(rec: RunRecord) -> str:
    s, w = rec.summary, rec.watertrack
    est = w.get("estimate") or {}
    p = w.get("parameters") or {}
    n_used, n_total = s.get("n_wt_used", est.get("n_used")), s.get("n_wt_total", est.get("n_total"))
    if not n_total:
        return "No water-track event was found, so the calibration rests on the bottom track."
    refs = p.get("i_ref")
    sets = (f" Each side of an event averages ensembles {refs[0]}–{refs[1]} and {refs[2]}–{refs[3]} of a "
            f"window of {p.get('n_refs')}." if isinstance(refs, list) and len(refs) == 4 else "")
    return (f"The water track found {n_total} calibration events in the selection "
            f"“{est.get('selection', 'all points')}”; {n_used} of them ({_pct(n_used or 0, n_total)}) were kept by "
            f"the editing, which drops points whose amplitude is more than {p.get('clip_amp', '?')} from the "
            f"median, whose phase is more than {p.get('clip_ph', '?')}° from the median, or whose reference-layer "
            f"velocity varies by more than {p.get('clip_var', '?')} within a set{_fig(rec, 'watertrack_points')}."
            + sets + f" The kept points give A = {estimate_text(est.get('amplitude'), est.get('amplitude_se'))} "
            f"and φ = {estimate_text(est.get('phase_deg'), est.get('phase_se_deg'), '°')}{_tab(rec, 'table4')}. "
            "The same calculation with no heading correction (gyro only) is in the last row of the table.")


def _source_words(source: str) -> str:
    """"water track no attitude gaps" -> "water track (no attitude gaps)"."""
    for method in ("water track", "bottom track"):
        rest = source[len(method):].strip()
        if source.startswith(method) and rest and not rest.startswith("("):
            return f"{method} ({rest})"
    return source


def _final(rec: RunRecord) -> str:
    s = rec.summary
    sources = list(s.get("phase_sources") or [])
    how = (f"the inverse-variance weighted mean of {len(sources)} estimates{_fig(rec, 'calibration_check')}: "
           + "; ".join(sources) if len(sources) > 1
           else f"from the {sources[0] if sources else 'one estimate available'}{_fig(rec, 'calibration_check')}")
    text = (f"The final calibration is A = {estimate_text(s['amplitude'], s['amplitude_se'])}, from the "
            f"{_source_words(s.get('amplitude_source', 'water track'))} alone (bottom tracking measures the scale "
            "against the sea floor and can differ from the water track by several tenths of a percent), and "
            f"φ = {estimate_text(s['phase_deg'], s['phase_se_deg'], '°')}, {how}.")
    p = s.get("combination_p_value")
    if len(sources) > 1 and _finite(p):
        text += (" The phase estimates agree within their standard errors (χ² test, p = "
                 f"{p:.2f})." if s.get("combination_consistent") else
                 f" The phase estimates do not agree within their standard errors (χ² test, p = {p:.2g}); "
                 "the combined φ and its SE should be read with that in mind.")
    return text


def _check(rec: RunRecord) -> str:
    s = rec.summary
    a, a_se = s.get("check_amplitude"), s.get("check_amplitude_se")
    ph, ph_se = s.get("check_phase_deg"), s.get("check_phase_se_deg")
    if not _finite(a, ph):
        return "The water track was not repeated on the rotated cruise (no check available)."
    text = ("The whole cruise was then rotated with the heading correction and the constant A and φ, and the "
            f"water-track calibration repeated on the rotated data: A = {estimate_text(a, a_se)} and "
            f"φ = {estimate_text(ph, ph_se, '°')}, for an expected 1 and 0.")
    off = _check_sigmas(s)
    if off is not None:
        text += (" Both are within their standard errors of the target." if off <= 1 else
                 f" The check is within {CHECK_SE_LIMIT:g} standard errors of the target." if off <= CHECK_SE_LIMIT
                 else f" The check is {off:.1f} standard errors from the target: the rotation did not remove "
                 "the misalignment as expected.")
    return text


def _check_sigmas(s: dict) -> float | None:
    a, a_se = s.get("check_amplitude"), s.get("check_amplitude_se")
    ph, ph_se = s.get("check_phase_deg"), s.get("check_phase_se_deg")
    if not (_finite(a, ph, a_se, ph_se) and a_se > 0 and ph_se > 0):
        return None
    return max(abs(a - 1.0) / a_se, abs(ph) / ph_se)


def _acquisition(rec: RunRecord) -> str:
    acq = rec.summary.get("acquisition")
    if not isinstance(acq, dict) or not acq.get("text"):
        return "The run gives no values for the acquisition system."
    text = re.sub(r"(?<![\w.])-(?=\d)", "−", acq["text"].rstrip("."))  # a minus, not a hyphen
    return ("For the next cruise, the acquisition system's settings can be changed so that the data are "
            f"recorded calibrated: {text}. The data of this cruise are corrected in processing; the original "
            "files are unchanged.")


def _further(rec: RunRecord) -> str | None:
    s = rec.summary
    out = []
    bd = s.get("by_depth")
    if isinstance(bd, dict) and _finite(bd.get("p_amplitude"), bd.get("p_phase")):
        verdict = ("consistent with a calibration constant with depth" if _depth_constant(bd)
                   else "not consistent with a calibration constant with depth")
        out.append(f"A and φ computed layer by layer over {bd.get('n_events_test', '?')} events are {verdict} "
                   f"at the {100 * BY_DEPTH_ALPHA:g} % level (p = {bd['p_amplitude']:.2g} for A, "
                   f"p = {bd['p_phase']:.2g} for φ)"
                   f"{_fig(rec, 'calibration_by_depth')}.")
    off = s.get("transducer_offset")
    if isinstance(off, dict) and _finite(off.get("starboard_m"), off.get("forward_m")):
        out.append(f"The transducer position relative to the GPS antenna, estimated from {off.get('n_turns', '?')} "
                   f"turns, is {estimate_text(off['starboard_m'], off.get('starboard_se_m'), ' m')} to starboard and "
                   f"{estimate_text(off['forward_m'], off.get('forward_se_m'), ' m')} forward"
                   f" ({off.get('strength', 'no strength given')}){_fig(rec, 'transducer_offset')}.")
    return " ".join(out) or None


def _depth_constant(bd: dict) -> bool:
    return min(bd["p_amplitude"], bd["p_phase"]) >= BY_DEPTH_ALPHA


def _warnings(rec: RunRecord) -> list[str]:
    s = rec.summary
    out = []
    for name, d in (("summary", s), ("heading", rec.heading), ("bottom track", rec.bottomtrack),
                    ("water track", rec.watertrack)):
        out += [f"{name}: {n}" for n in d.get("notes") or []]
    counts = {k: int(v) for k, v in (rec.heading.get("counts") or {}).items()}
    n = sum(counts.values())
    good = counts.get("attitude", 0) + counts.get("interpolated", 0)
    if n and good / n < ATTITUDE_COVERAGE_WARN:
        out.append(f"only {_pct(good, n)} of the ensembles have an attitude heading; the rest rely on the model "
                   "of the gyro error or on the gyro alone")
    if s.get("n_wt_total") and (s.get("n_wt_used") or 0) / s["n_wt_total"] < WT_KEPT_WARN:
        out.append(f"the editing kept only {s.get('n_wt_used')} of {s['n_wt_total']} water-track points")
    if len(s.get("phase_sources") or []) > 1 and s.get("combination_consistent") is False:
        out.append("the bottom-track and water-track phases are inconsistent "
                   f"(p = {s.get('combination_p_value', float('nan')):.2g})")
    off = _check_sigmas(s)
    if off is not None and off > CHECK_SE_LIMIT:
        out.append(f"the check on the rotated cruise is {off:.1f} SE from (A = 1, φ = 0)")
    if not rec.bottomtrack.get("estimates"):
        out.append("no bottom-track estimate: φ rests on the water track alone")
    bd = s.get("by_depth")
    if isinstance(bd, dict) and _finite(bd.get("p_amplitude"), bd.get("p_phase")) and not _depth_constant(bd):
        out.append(f"A or φ changes with depth (p = {min(bd['p_amplitude'], bd['p_phase']):.2g}); the calibration "
                   "holds for the reference layer")
    return out


def section_paragraphs(rec: RunRecord) -> list[Paragraph]:
    """The paragraphs of the calibration section, from the numbers of a run folder.

    Parameters
    ----------
    rec : RunRecord
        From :func:`read_run_folder`.

    Returns
    -------
    list of Paragraph
        Plain text (Unicode φ, ±, −, °), headings: "Method", "Heading correction", "Bottom
        tracking", "Water tracking", "Final calibration", "Check after rotation", "Values for
        the acquisition system", "Further checks" (when the run has them), "Warnings".
    """
    paras = [Paragraph("Method", _intro(rec)), Paragraph("Heading correction", _heading(rec)),
             Paragraph("Bottom tracking", _bottomtrack(rec)), Paragraph("Water tracking", _watertrack(rec)),
             Paragraph("Final calibration", _final(rec)), Paragraph("Check after rotation", _check(rec)),
             Paragraph("Values for the acquisition system", _acquisition(rec))]
    further = _further(rec)
    if further:
        paras.append(Paragraph("Further checks", further))
    warns = _warnings(rec)
    paras.append(Paragraph("Warnings", ("The following bear on the result: " + "; ".join(warns) + ".")
                           if warns else "No warning bears on the result: no stage left a note, the phase estimates "
                           "that were combined agree, and the check after rotation is within "
                           f"{CHECK_SE_LIMIT:g} standard errors of its target."))
    return paras
