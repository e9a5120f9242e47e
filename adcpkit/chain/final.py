"""The final values of a calibration: which estimates are combined, and how (method notes
§6.1-6.2).

The water-track estimate is the mean of the events with no attitude gap in their window (all
events when there is no heading correction, or when too few are left for a phase SE); the
bottom-track estimates are the fits made wholly on attitude heading (attitude-only segments and
the attitude sub-periods of mixed segments; every segment when there are none), each BT phase
with a systematic floor by heading source (:data:`SYSTEMATIC_FLOOR_DEG`). The phases are combined
by inverse variance (:func:`adcpkit.stages.combine.combine_phases`); the amplitude is the
water-track one by default.

The estimates travel as plain records (:func:`wt_estimate_record`, :func:`bt_estimate_records`),
so the same :func:`final_values` combines them in memory (:func:`adcpkit.chain.calibration.calibrate`)
and from the JSON files of a run folder (:func:`adcpkit.chain.workbench.stage_final_rotation`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from adcpkit.chain._helpers import add_note
from adcpkit.exceptions import InsufficientDataError
from adcpkit.stages.combine import (
    PhaseCombination,
    PhaseEstimate,
    combine_amplitudes,
    combine_phases,
    inconsistency_note,
)

__all__ = ["SYSTEMATIC_FLOOR_DEG", "FinalValues", "final_values", "bt_estimate_records", "wt_estimate_record"]

# Systematic floors of BT phases by heading-correction source (method notes §6.2 [ASSUMPTION]):
# model-based dh leaves ~0.2-0.3 deg of unmodelled heading error in a segment; a clean attitude
# record ~0.05-0.1 deg.
SYSTEMATIC_FLOOR_DEG = {"attitude": 0.1, "mix": 0.2, "model": 0.3, "none": 0.3}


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
    wt_record = _usable_wt(wt_record, notes)
    rows = _usable_bt(_select_bt(bt_records, bt_rows) if bt_records else [], notes)
    estimates, sources = _phase_estimates(wt_record, rows, floors)
    if not estimates:
        raise InsufficientDataError("neither bottom track nor water track gives a usable phase"
                                    + (": " + "; ".join(notes) if notes else ""))
    comb = combine_phases(estimates, alpha=alpha, warn=False)
    # the sources are the estimates combined: one left out (no SE) is named in the notes instead
    sources = [src for e, src in zip(estimates, sources)
               if np.isfinite(e.phase_deg) and np.isfinite(e.se_deg)]
    for n in comb.left_out:
        add_note(notes, f"left out of the phase combination: {n}")
    if comb.exact_labels:
        add_note(notes, f"zero standard error (zero scatter, e.g. noise-free data) in "
                        f"{', '.join(comb.exact_labels)}: taken as exact; the phase SE of 0 is a lower "
                        "limit, not a measured uncertainty")
    if not comb.consistent:
        add_note(notes, inconsistency_note(comb))
    amplitude, amplitude_se, amp_src = _final_amplitude(wt_record, rows, amplitude_from, notes)
    return FinalValues(amplitude=float(amplitude), amplitude_se=float(amplitude_se),
                       amplitude_source=amp_src, phase_deg=comb.phase_deg,
                       phase_se_deg=comb.phase_se_deg, phase_sources=tuple(sources),
                       combination=comb, notes=tuple(notes))


def _usable_wt(wt_record: dict | None, notes: list) -> dict | None:
    """The water-track record, or None when it kept fewer than 2 points (a note); its own notes
    become notes of the combination."""
    if wt_record is not None and wt_record["n_used"] < 2:
        add_note(notes, f"water track kept {wt_record['n_used']} of {wt_record['n_total']} point(s) "
                        "(the editing needs at least 2); not used")
        return None
    if wt_record is not None:
        for n in wt_record.get("notes", ()):
            add_note(notes, f"water track {wt_record['selection']}: {n}")
    return wt_record


def _usable_bt(rows: list[dict], notes: list) -> list[dict]:
    """The bottom-track rows with a finite phase SE (the others named in a note)."""
    no_se = [r for r in rows if not np.isfinite(r["phase_se_deg"])]
    if no_se:  # a note, not a warning: the row is in Table 3 with its estimate and a NaN SE
        notes.append("bottom-track fit(s) without an honest standard error (too few effective "
                     "degrees of freedom) left out of the combination: "
                     + ", ".join(r["label"] for r in no_se))
        rows = [r for r in rows if np.isfinite(r["phase_se_deg"])]
    return rows


def _phase_estimates(wt_record: dict | None, rows: list[dict], floors: dict):
    """The phase estimates to combine (WT first, then the BT rows with their floors) and the
    sources they name."""
    estimates, sources = [], []
    if wt_record is not None:
        estimates.append(PhaseEstimate(f"WT {wt_record['selection']}", wt_record["phase_deg"],
                                       wt_record["phase_se_deg"]))
        sources.append(f"water track {wt_record['selection']} ({wt_record['n_used']} of "
                       f"{wt_record['n_total']} points)")
    for r in rows:
        estimates.append(PhaseEstimate(f"BT {r['label']}", r["phase_deg"], r["phase_se_deg"],
                                       floors.get(r["heading_source"], floors["none"])))
        # an attitude-only row's label already names its heading source
        src = "" if r.get("kind") == "attitude" else f" ({r['heading_source']})"
        sources.append(f"bottom track {r['label']}{src}")
    return estimates, sources


def _final_amplitude(wt_record: dict | None, rows: list[dict], amplitude_from: str, notes: list):
    """(A, its SE, its source): the water-track amplitude, or the inverse-variance mean of the
    bottom-track ones (asked for, or the water track has none with an SE and a BT fit has)."""
    wt_amp_ok = wt_record is not None and bool(np.isfinite(wt_record["amplitude_se"]))
    bt_amp_ok = any(np.isfinite(r["amplitude_se"]) for r in rows)
    if amplitude_from == "watertrack" and wt_record is not None and (wt_amp_ok or not bt_amp_ok):
        if not wt_amp_ok:
            add_note(notes, f"amplitude from water track {wt_record['selection']} without a standard error "
                            "(the water track withheld it) and no bottom-track amplitude with one")
        return wt_record["amplitude"], wt_record["amplitude_se"], f"water track {wt_record['selection']}"
    if amplitude_from == "watertrack" and wt_record is not None:
        add_note(notes, f"amplitude from bottom track: the water-track amplitude "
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
        add_note(notes, f"left out of the amplitude combination: {n}")
    if ac.exact_labels:  # zero scatter: the exact fits carry all the weight (combine.py)
        add_note(notes, "bottom-track amplitude with zero standard error (zero scatter): taken as "
                        "exact; its SE of 0 is a lower limit")
    if amplitude_from == "watertrack" and wt_record is None:
        add_note(notes, "amplitude from bottom track (no water track); BT and WT scale factors can "
                        "differ by ~0.5 %")
    return ac.amplitude, ac.amplitude_se, "bottom track (inverse-variance mean of the fits used for the phase)"
