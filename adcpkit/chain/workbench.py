"""The notebook stages of the calibration chain, each reading and writing the run folder.

Each stage is a step of :mod:`adcpkit.chain.steps` (the same steps
:func:`adcpkit.chain.calibration.calibrate` runs in memory) plus the reading of what the previous
stage wrote into the run folder (:mod:`adcpkit.chain.runfolder`, ``runs/<cruise_id>/``) and the
writing of its own results, so any stage can be rerun alone:

- :func:`stage_load_and_heading` (notebook 01) and :func:`stage_apply_transducer_offset`;
- :func:`stage_bottom_track` (02), :func:`stage_water_track` (03), :func:`stage_final_rotation`
  (04), :func:`stage_offset_and_depth` (05);
- beside the chain: :func:`stage_pings_to_ensembles` (notebook 00, raw pings to a cruise file)
  and :func:`stage_calibration_history` (notebook 06, the history across cruises).

Also :func:`resolve_cruise` (a path or ``sample:<name>``) and :func:`check_notebook_parameters`,
which a notebook calls after its parameters cell so that a bad value fails with a clear message
(the rules are :data:`adcpkit.chain.config.NOTEBOOK_PARAMETERS`, the same the runner checks).
The run folder's names (:class:`RunFolder`, :class:`StageOutput`, :func:`run_folder_for`, ...)
import from here too.
"""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import xarray as xr

from adcpkit.chain.calibration import CalibrationResult
from adcpkit.chain.final import bt_estimate_records, final_values, wt_estimate_record
from adcpkit.chain.runfolder import (
    RunFolder,
    StageOutput,
    as_run_folder,
    default_runs_dir,
    figure_formats,
    recorded_stage,
    run_folder,
    run_folder_for,
)
from adcpkit.chain.steps import (
    NO_BOTTOM_TRACK,
    attempt,
    bottomtrack_step,
    check_step,
    clock_offset_step,
    corrected_cruise,
    has_bottom_track,
    heading_step,
    rotation_step,
    transducer_offset_step,
    watertrack_step,
)
from adcpkit.exceptions import CalibrationQualityWarning
from adcpkit.io import open_cruise
from adcpkit.io.inputs import cruise_id_of, resolve_input
from adcpkit.report.codas import (
    adcpcal_text,
    ang_text,
    btcal_edited_text,
    btcaluv_text,
    cal_text,
    ens_hcorr_text,
    wtcal_edited_text,
)
from adcpkit.report.tables import (
    latex_table,
    markdown_table,
    table3,
    table3_latex,
    table3_markdown,
    table3_report,
    table4,
    table4_report,
)
from adcpkit.stages.combine import acquisition_settings, acquisition_with_offset
from adcpkit.stages.watertrack import window_indices

__all__ = ["RunFolder", "StageOutput", "resolve_cruise", "check_parameters", "check_notebook_parameters",
           "figure_formats", "run_folder",
           "default_runs_dir", "run_folder_for", "cruise_id_of", "stage_load_and_heading", "stage_bottom_track",
           "stage_water_track", "stage_final_rotation", "stage_offset_and_depth", "stage_apply_transducer_offset",
           "stage_pings_to_ensembles", "stage_calibration_history"]


def resolve_cruise(cruise: str | Path) -> xr.Dataset:
    """Open a cruise given as a netCDF path or as ``sample:<name>``
    (:func:`adcpkit.io.inputs.resolve_input`).

    Parameters
    ----------
    cruise : str or path-like
        ``sample:p10``, ``sample:modern`` or the path of a cruise netCDF file.
    """
    return open_cruise(resolve_input(cruise).path)


def check_parameters(values: dict, spec: dict) -> dict:
    """Validate notebook parameters; raise :class:`adcpkit.chain.config.ConfigError` (a ValueError)
    naming every bad one.

    Parameters
    ----------
    values : dict
        Parameter name to value (the notebook's parameters cell).
    spec : dict
        Parameter name to a rule: a type (or tuple of types), a tuple ``(type, low, high)`` with
        numbers (or None) as bounds for an inclusive numeric range, or a set/list of allowed
        values (the rules of :mod:`adcpkit.chain.config`).

    Returns
    -------
    dict
        `values`, unchanged.
    """
    from adcpkit.chain.config import Range
    from adcpkit.chain.config import check_parameters as _check

    def rule_of(rule):
        if (isinstance(rule, tuple) and len(rule) == 3 and isinstance(rule[0], type)
                and not isinstance(rule[1], type) and not isinstance(rule[2], type)):
            return Range(*rule)
        return rule

    return _check(values, {k: rule_of(r) for k, r in spec.items()})


def check_notebook_parameters(notebook: str, namespace: dict) -> dict:
    """Check a notebook's parameters against :data:`adcpkit.chain.config.NOTEBOOK_PARAMETERS` (the
    one spec the runner uses too); return them as a dict.

    Parameters
    ----------
    notebook : str
        Notebook name, e.g. ``"03_water_track"``.
    namespace : dict
        ``globals()`` of the notebook.
    """
    from adcpkit.chain.config import check_notebook_parameters as _check

    return _check(notebook, namespace)


# ---------------------------------------------------------------------------------------------
# The notebook stages 01-04. Each reads what the previous stage wrote into the run folder and
# writes its own results, so any stage can be rerun alone.
# ---------------------------------------------------------------------------------------------

@recorded_stage("01_load_and_heading")
def stage_load_and_heading(cruise: str | Path, run_dir: str | Path | None = None,
                           **heading_params) -> StageOutput:
    """Stage 1: load and check the cruise, heading correction, write the corrected cruise.

    Writes ``data/cruise.nc`` (as loaded), ``data/heading.nc``, ``data/cruise_corrected.nc``
    (rotated by dh; equal to the cruise when there is no accurate heading),
    ``codas/ens_hcorr.asc``, ``codas/ens_hcorr.ang`` and ``heading.json``; removes a
    ``transducer_offset.json`` of an earlier run (the fixes are at the antenna again).

    Parameters
    ----------
    cruise : str or path-like
        Cruise netCDF path or ``sample:<name>``.
    run_dir : str or path-like, optional
        Run folder (default: ``runs/<cruise_id>``).
    **heading_params
        Parameters of :func:`adcpkit.stages.heading.heading_correction`.
    """
    ds = resolve_cruise(cruise)
    run = run_folder_for(cruise, run_dir)
    notes: list = []
    hc, err = heading_step(ds, heading_params)
    if err is not None:
        notes.append(f"no accurate heading ({err}); later stages use the gyro heading only")
    written = [run.save_dataset("cruise", ds)]
    if (run.path / "transducer_offset.json").exists():  # the new cruise.nc has its fixes at the antenna
        (run.path / "transducer_offset.json").unlink()
    corrected = corrected_cruise(ds, hc)
    written.append(run.save_dataset("cruise_corrected", corrected))
    if hc is not None:
        written += [run.save_dataset("heading", hc.to_xarray()),
                    run.save_text("ens_hcorr.asc", ens_hcorr_text(hc)),
                    run.save_text("ens_hcorr.ang", ang_text(hc))]
    elif run.dataset_path("heading").exists():
        run.dataset_path("heading").unlink()
    written.append(run.save_json("heading", {
        "cruise": str(cruise), "cruise_id": ds.attrs.get("cruise_id"), "parameters": heading_params,
        "heading_corrected": hc is not None, "notes": notes,
        "counts": None if hc is None else {"attitude": hc.n_attitude, "interpolated": hc.n_interpolated,
                                           "model": hc.n_model, "none": hc.n_none}}))
    return StageOutput(run, {"cruise": ds, "heading": hc, "corrected": corrected}, notes, written)


def _stage_inputs(run: RunFolder):
    info = run.load_json("heading")
    return info, run.open_dataset("cruise_corrected", cruise=True), run.open_dataset("cruise", cruise=True)


@contextlib.contextmanager
def _quality_warnings_as_notes(notes: list):
    """Quality warnings issued inside the block become notes of the stage (after the notes the
    block adds itself); other warnings are issued as they were."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", CalibrationQualityWarning)
        yield
    for w in caught:
        if issubclass(w.category, CalibrationQualityWarning):
            notes.append(str(w.message))
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


@recorded_stage("02_bottom_track")
def stage_bottom_track(run_dir: str | Path, *, clock_offset="watertrack", **bt_params) -> StageOutput:
    """Stage 2: bottom-track calibration with and without heading correction (Table 3).

    Writes ``data/bottomtrack.nc``, ``tables/table3.*``, ``codas/btcaluv.out``,
    ``codas/btcal_edited.txt`` and ``bottomtrack.json`` (the fits as records, for stage 4, and
    the GPS clock offset used, ``clock_offset``).

    Parameters
    ----------
    run_dir : str or path-like
        Run folder written by stage 1.
    clock_offset : "watertrack", float or None, keyword-only
        GPS clock offset for the bottom-track fixes, s ("fix − PC", pitfall 5), as
        ``bt_clock_offset`` of :func:`adcpkit.calibrate`: "watertrack" (default) runs the water
        track with its defaults on the corrected cruise and applies its median dt when it is
        significant (stage 3 has not run yet); a number: that offset; None: none.
        ``fix_time_offset_s`` in `bt_params` wins.
    **bt_params
        Parameters of :func:`adcpkit.stages.bottomtrack.bottomtrack_calibration`.
    """
    run = as_run_folder(run_dir)
    info, corrected, raw = _stage_inputs(run)
    notes: list = []
    bt = None
    clock = None
    if not has_bottom_track(corrected):
        notes.append(NO_BOTTOM_TRACK)
    else:
        # stage 3 has not run yet: the step runs the water track (defaults) for the clock offset
        clock = clock_offset_step(clock_offset, bt_params, notes, cruise=corrected, warn=False)
        bt_params = {**bt_params, "fix_time_offset_s": clock["fix_time_offset_s"]}
        with _quality_warnings_as_notes(notes):  # e.g. a given period dropped
            bt, err = bottomtrack_step(corrected, raw, bt_params)
            if err is not None:
                notes.append(err)
    written = []
    if bt is not None:
        written += [run.save_dataset("bottomtrack", bt.to_xarray()),
                    *run.save_table("table3", table3(bt), markdown=table3_markdown(bt), latex=table3_latex(bt)),
                    run.save_text("btcaluv.out", btcaluv_text(bt)),
                    run.save_text("btcal_edited.txt", btcal_edited_text(bt))]
    written.append(run.save_json("bottomtrack", {
        "parameters": bt_params, "notes": notes, "clock_offset": clock,
        "estimates": bt_estimate_records(bt) if bt is not None else []}))
    return StageOutput(run, {"bottomtrack": bt, "cruise": corrected,
                             "table3": table3_report(bt) if bt is not None else None}, notes, written)


def _days(cruise) -> float:
    """Length of a cruise, days (first to last ensemble time)."""
    t = cruise["time"].values
    return float((t[-1] - t[0]) / np.timedelta64(1, "D")) if t.size else 0.0


def _watertrack_parameters(params: dict) -> dict:
    """Water-track parameters of a stage or of ``watertrack.json``: given `n_refs` without
    `i_ref`, the sets of :func:`adcpkit.stages.watertrack.window_indices`; lists (from JSON) of
    ``i_ref`` and ``time_range`` as tuples."""
    if "n_refs" in params and "i_ref" not in params:
        params = {**params, "i_ref": window_indices(params["n_refs"])}
    return {k: (tuple(v) if isinstance(v, list) and k in ("i_ref", "time_range") else v)
            for k, v in params.items()}


@recorded_stage("03_water_track")
def stage_water_track(run_dir: str | Path, **wt_params) -> StageOutput:
    """Stage 3: water-track calibration with and without heading correction (Table 4).

    Writes ``data/watertrack.nc``, ``data/watertrack_unrotated.nc``, ``tables/table4.*``,
    ``codas/<cruise_id>.cal``, ``codas/adcpcal.out``, ``codas/wtcal_edited.txt`` and
    ``watertrack.json`` (the estimate used, for stage 4).

    Parameters
    ----------
    run_dir : str or path-like
        Run folder written by stage 1.
    **wt_params
        Parameters of :func:`adcpkit.stages.watertrack.watertrack_calibration`; given `n_refs` without
        `i_ref`, the sets follow :func:`adcpkit.stages.watertrack.window_indices`; ``updn`` (event
        types) selects before editing (:meth:`WaterTrackResult.subset`).
    """
    run = as_run_folder(run_dir)
    wt_params = _watertrack_parameters(wt_params)
    updn = wt_params.pop("updn", None)
    info, corrected, raw = _stage_inputs(run)
    notes: list = []
    wt, wt_raw, err = watertrack_step(corrected, raw, wt_params, heading_corrected=info["heading_corrected"],
                                      updn=updn)
    if err is not None:
        notes.append(err)
    written = []
    record = None
    if wt is not None:
        cid = str(corrected.attrs.get("cruise_id", "cruise"))
        written += [run.save_dataset("watertrack", wt.to_xarray()),
                    *run.save_table("table4", t4 := table4(wt, wt_raw),
                                    markdown=markdown_table(r4 := table4_report(t4, duration_days=_days(corrected)),
                                                            index=False),
                                    latex=latex_table(r4)),
                    run.save_text(f"{cid}.cal", cal_text(wt)),
                    run.save_text("adcpcal.out", adcpcal_text(wt)),
                    run.save_text("wtcal_edited.txt", wtcal_edited_text(wt))]
        if wt_raw is not None:
            written.append(run.save_dataset("watertrack_unrotated", wt_raw.to_xarray()))
        record = {k: v for k, v in wt_estimate_record(wt, info["heading_corrected"]).items() if k != "result"}
    written.append(run.save_json("watertrack", {"parameters": wt_params, "updn": updn, "notes": notes,
                                                "estimate": record}))
    table4_df = table4_report(table4(wt, wt_raw), duration_days=_days(corrected)) if wt is not None else None
    return StageOutput(run, {"watertrack": wt, "watertrack_unrotated": wt_raw, "table4": table4_df}, notes, written)


def _amplitude_estimates(wt_info: dict, bt_info: dict) -> list[dict]:
    """The WT and BT amplitude estimates of stages 2-3 (label, amplitude, amplitude_se), for
    :func:`adcpkit.report.figures.calibration_check_figure`."""
    out = []
    wt = wt_info.get("estimate")
    if wt:
        out.append({"label": f"WT {wt['selection']}", "amplitude": wt["amplitude"],
                    "amplitude_se": wt["amplitude_se"]})
    for r in bt_info.get("estimates", []):
        src = "" if r.get("kind") == "attitude" else f" (dh {r['heading_source']})"
        out.append({"label": f"BT {r['label']}{src}", "amplitude": r["amplitude"],
                    "amplitude_se": r["amplitude_se"]})
    return out


def _offset_applied_record(run: RunFolder) -> dict | None:
    """``transducer_offset.json`` of the run (what :func:`stage_apply_transducer_offset` did), or None."""
    return run.load_json("transducer_offset") if (run.path / "transducer_offset.json").exists() else None


def _heading_dh(run: RunFolder, info: dict):
    """The heading correction of stage 1 (dh and its source from ``data/heading.nc``), or None."""
    if not info["heading_corrected"]:
        return None
    h = run.open_dataset("heading")
    return SimpleNamespace(dh=h["dh"], source=h["dh_source"])


def _acquisition(fv, transducer_angle_deg, scale, offset_used: dict | None) -> dict:
    """The new acquisition settings (:func:`adcpkit.stages.combine.acquisition_settings`), with
    the transducer offset applied after stage 1 (m; :func:`~adcpkit.stages.combine.acquisition_with_offset`)."""
    settings = acquisition_settings(fv.phase_deg, fv.amplitude, transducer_angle_deg=transducer_angle_deg,
                                    scale=scale)
    return acquisition_with_offset(settings, None, offset_used)


def _final_summary(info: dict, wt_info: dict, fv, check_sel: dict | None, settings: dict, notes: list,
                   offset_used: dict | None) -> dict:
    """``summary.json`` of stage 4 (:data:`adcpkit.chain.runner.SUMMARY_KEYS` and more)."""
    wt_est = wt_info["estimate"] or {}
    summary = {
        "cruise_id": info.get("cruise_id"), "cruise": info.get("cruise"),
        "amplitude": fv.amplitude, "amplitude_se": fv.amplitude_se, "amplitude_source": fv.amplitude_source,
        "phase_deg": fv.phase_deg, "phase_se_deg": fv.phase_se_deg, "phase_sources": list(fv.phase_sources),
        "n_wt_used": wt_est.get("n_used", 0), "n_wt_total": wt_est.get("n_total", 0),
        "check_amplitude": check_sel["amplitude"] if check_sel else float("nan"),
        "check_amplitude_se": check_sel["amplitude_se"] if check_sel else float("nan"),
        "check_phase_deg": check_sel["phase_deg"] if check_sel else float("nan"),
        "check_phase_se_deg": check_sel["phase_se_deg"] if check_sel else float("nan"),
        "combination_consistent": bool(fv.combination.consistent), "combination_p_value": fv.combination.p_value,
        "acquisition": settings, "notes": notes,
    }
    if offset_used is not None:
        summary["transducer_offset_applied"] = offset_used
    return summary


@recorded_stage("04_final_rotation")
def stage_final_rotation(run_dir: str | Path, *, transducer_angle_deg: float | None = None,
                         scale: float = 1.0, **combine_params) -> StageOutput:
    """Stage 4: combine BT and WT, rotate the whole cruise non-destructively, check it.

    Reads the estimates of stages 2 and 3, combines them (:func:`adcpkit.chain.final.final_values`),
    rotates ``data/cruise.nc`` by ``A·e^{iφ}·e^{i·dh}`` (dh from ``data/heading.nc``), reruns the
    water track on the result (with the stage-3 parameters) and writes ``data/cruise_rotated.nc``,
    ``data/combination.nc``, ``data/check.nc``, ``codas/adcpcal_check.out`` and
    ``summary.json``. When :func:`stage_apply_transducer_offset` moved the fixes (its
    ``transducer_offset.json``), ``summary.json`` has it as ``transducer_offset_applied`` and its
    acquisition numbers ``xducer_dx``/``xducer_dy`` (m) are the offset used; the result records
    it too (``CalibrationResult.transducer_offset``).

    Parameters
    ----------
    run_dir : str or path-like
        Run folder written by stages 1-3.
    transducer_angle_deg : float, keyword-only
        Current acquisition transducer alignment, degrees clockwise (for the new setting).
    scale : float, keyword-only
        Current acquisition velocity scale factor.
    **combine_params
        Parameters of :func:`adcpkit.chain.final.final_values` (``bt_rows``,
        ``systematic_floor_deg``, ``alpha``, ``amplitude_from``).
    """
    run = as_run_folder(run_dir)
    info, bt_info, wt_info = (run.load_json(name) for name in ("heading", "bottomtrack", "watertrack"))
    notes = list(info["notes"]) + list(bt_info["notes"]) + list(wt_info["notes"])
    offset_used = _offset_applied_record(run)
    if offset_used is not None:
        notes += [n for n in offset_used.get("notes", []) if n not in notes]
    fv = final_values(wt_info["estimate"], bt_info["estimates"], **combine_params)
    notes += list(fv.notes)
    run_name = f"run {run.run_id}" if run.run_id else "interactive run"
    rotated = rotation_step(run.open_dataset("cruise", cruise=True), fv, _heading_dh(run, info),
                            by=f"adcpkit stage_final_rotation ({run_name}, run folder {run.path.resolve()})")
    written = [run.save_dataset("cruise_rotated", rotated), run.save_dataset("combination", fv.combination.to_xarray())]
    check_sel, err = check_step(rotated, _watertrack_parameters(wt_info["parameters"]),
                                heading_corrected=info["heading_corrected"], updn=wt_info.get("updn"))
    if err is not None:
        notes.append(err)
    if check_sel is not None:
        written += [run.save_dataset("check", check_sel["result"].to_xarray()),
                    run.save_text("adcpcal_check.out", adcpcal_text(check_sel["result"],
                        title=" ADCP watertrack calibration (rotated cruise check)"))]
    settings = _acquisition(fv, transducer_angle_deg, scale, offset_used)
    summary = _final_summary(info, wt_info, fv, check_sel, settings, notes, offset_used)
    written.append(run.save_json("summary", summary))
    calibration = CalibrationResult(
        amplitude=fv.amplitude, amplitude_se=fv.amplitude_se, phase_deg=fv.phase_deg,
        phase_se_deg=fv.phase_se_deg, heading=None, bottomtrack=None, watertrack=None,
        watertrack_unrotated=None, combination=fv.combination, rotated=rotated,
        check=check_sel["result"] if check_sel else None, amplitude_source=fv.amplitude_source,
        phase_sources=fv.phase_sources, notes=tuple(notes),
        params={"combine": combine_params, "amplitude_estimates": _amplitude_estimates(wt_info, bt_info)},
        transducer_offset=({k: v for k, v in offset_used.items() if k != "notes"}
                           if offset_used is not None else None))
    return StageOutput(run, {"final": fv, "calibration": calibration, "rotated": rotated,
                             "check": calibration.check, "summary": summary,
                             "acquisition": settings}, notes, written)


# ---------------------------------------------------------------------------------------------
# Beyond CODAS (issue 10): an additive stage after stage 4 (notebook 05_offset_and_depth, in
# the default chain). It reads the heading-corrected cruise of stage 1 and adds the transducer
# offset and the calibration by depth to the run folder and to summary.json. The offset is
# applied, when asked for, by stage_apply_transducer_offset after stage 1 (notebook 01's
# transducer_offset parameter).
# ---------------------------------------------------------------------------------------------

@recorded_stage("05_offset_and_depth")
def stage_offset_and_depth(run_dir: str | Path, *, offset: bool = True, by_depth: bool = True,
                           offset_params: dict | None = None, by_depth_params: dict | None = None) -> StageOutput:
    """Transducer offset and calibration by depth of a run; figures, files and summary.json keys.

    Reads ``data/cruise_corrected.nc`` (stage 1) and the water-track parameters of stage 3
    (``watertrack.json``, when present: the by-depth calibration uses the same events and
    editing). Writes ``data/transducer_offset.nc``,
    ``codas/guess_xducerxy.out`` (the CODAS lines plus SEs), ``figures/transducer_offset.*``;
    ``data/calibration_by_depth.nc``, ``tables/calibration_by_depth.*``,
    ``figures/calibration_by_depth.*``; and adds ``transducer_offset`` (numbers, SEs, strength)
    and ``by_depth`` (slope test) to ``summary.json``, with ``acquisition.xducer_dx``/``xducer_dy``
    when the estimate is significant (the values to give the acquisition/processing, metres;
    :func:`adcpkit.stages.combine.acquisition_with_offset`).
    When an offset was applied after stage 1 (``transducer_offset.json``), the fixes are at the
    transducer already: the estimate is the residual offset (``relative_to: "applied"``, with
    ``total_starboard_m``/``total_forward_m`` = applied + residual), and the acquisition numbers
    stay the applied offset (stage 4), a significant residual named in their text.

    Parameters
    ----------
    run_dir : str or path-like
        Run folder written by stages 1-4.
    offset, by_depth : bool, keyword-only
        Which of the two to compute (default both).
    offset_params, by_depth_params : dict, keyword-only
        Options of :func:`adcpkit.stages.offset.transducer_offset` and
        :func:`adcpkit.stages.bydepth.calibrate_by_depth`.
    """
    run = as_run_folder(run_dir)
    corrected = run.open_dataset("cruise_corrected", cruise=True)
    applied = _offset_applied_record(run)
    applied = applied if applied is not None and applied.get("applied", True) else None
    notes: list = []
    written: list = []
    results: dict = {}
    extra: dict = {}
    if offset:
        off, files, extra_offset = _offset_estimate(run, corrected, applied, offset_params, notes)
        if off is not None:
            results["transducer_offset"], extra["transducer_offset"] = off, extra_offset
            written += files
    if by_depth:
        bd, files, extra_depth = _depth_calibration(run, corrected, by_depth_params, notes)
        if bd is not None:
            results["by_depth"], extra["by_depth"] = bd, extra_depth
            written += files
    if (run.path / "summary.json").exists():
        summary = run.load_json("summary")
        summary.update(extra)
        if "transducer_offset" in extra:  # only a significant estimate enters the numbers
            summary["acquisition"] = acquisition_with_offset(summary.get("acquisition") or {},
                                                             extra["transducer_offset"], applied)
        if (run.path / "transducer_offset.json").exists():
            summary["transducer_offset_applied"] = run.load_json("transducer_offset")
        summary["notes"] = list(summary.get("notes", [])) + notes
        written.append(run.save_json("summary", summary))
        results["summary"] = summary
    return StageOutput(run, results, notes, written)


def _save_closed(run: RunFolder, name: str, fig) -> list[Path]:
    """Save a figure a stage drew (:meth:`RunFolder.save_figure`), not shown, then close it: the
    notebook shows the file (:meth:`RunFolder.show_figure`) where it explains it, and the
    figure is not drawn again at the end of the stage's cell."""
    import matplotlib.pyplot as plt

    try:
        return run.save_figure(name, fig, show=False)
    finally:
        plt.close(fig)


def _offset_estimate(run: RunFolder, corrected: xr.Dataset, applied: dict | None, offset_params: dict | None,
                     notes: list):
    """(TransducerOffset or None, files written, its summary.json entry) of stage 5; relative to
    the offset `applied` after stage 1 when there is one."""
    from adcpkit.report import figures
    from adcpkit.stages.offset import transducer_offset

    off, err = attempt(lambda: transducer_offset(corrected, **(offset_params or {})))
    if off is None:
        notes.append(err)
        return None, [], None
    written = [run.save_dataset("transducer_offset", off.to_xarray()),
               run.save_text("guess_xducerxy.out", off.summary() + "\n"),
               *_save_closed(run, "transducer_offset", figures.transducer_offset_figure(off))]
    entry = {"source": "estimated", **off.scalars()}
    if applied is not None:
        entry.update(
            relative_to="applied", total_starboard_m=applied["starboard_m"] + off.starboard_m,
            total_forward_m=applied["forward_m"] + off.forward_m)
    return off, written, entry


def _depth_calibration(run: RunFolder, corrected: xr.Dataset, by_depth_params: dict | None, notes: list):
    """(calibration by depth or None, files written, its summary.json entry) of stage 5, with
    the events and editing of stage 3 (``watertrack.json``) when it ran."""
    from adcpkit.report import figures
    from adcpkit.stages.bydepth import calibrate_by_depth

    params = {}
    if (run.path / "watertrack.json").exists():  # the same events and editing as stage 3
        params = {k: (tuple(v) if isinstance(v, list) else v)
                  for k, v in run.load_json("watertrack")["parameters"].items()}
    params.update(by_depth_params or {})
    bd, err = attempt(lambda: calibrate_by_depth(corrected, **params))
    if bd is None:
        notes.append(err)
        return None, [], None
    df = bd[["amplitude", "amplitude_se", "phase_deg", "phase_se_deg", "n_points"]].to_dataframe()
    written = [run.save_dataset("calibration_by_depth", bd),
               *run.save_table("calibration_by_depth", df),
               *_save_closed(run, "calibration_by_depth", figures.calibration_by_depth_figure(bd))]
    entry = {k: bd.attrs[k] for k in (
        "amplitude_slope_per_100m", "amplitude_slope_per_100m_se", "phase_slope_deg_per_100m",
        "phase_slope_deg_per_100m_se", "chi2_amplitude", "chi2_phase", "chi2_dof", "p_amplitude",
        "p_phase", "n_events_test")}
    return bd, written, entry


@recorded_stage("01_load_and_heading:transducer_offset")
def stage_apply_transducer_offset(run_dir: str | Path, transducer_offset=(0.0, 0.0), *,
                                  offset_params: dict | None = None) -> StageOutput:
    """Move the fixes of a run's cruise from the GPS antenna to the transducer (after stage 1,
    before stages 2-4, so that the bottom and water track use the translated fixes).

    Rewrites ``data/cruise.nc`` and ``data/cruise_corrected.nc`` with the fixes translated
    (:func:`adcpkit.stages.offset.apply_transducer_offset`, heading-corrected heading) and writes
    ``transducer_offset.json`` (what was applied); :func:`stage_offset_and_depth` copies it into
    ``summary.json`` as ``transducer_offset_applied`` (``applied`` false for a weak estimate).
    Running it twice adds the offsets (the cruise attrs ``transducer_offset_*`` say what is
    applied in total; ``transducer_offset.json`` holds the last call). Notebook 01 calls it
    when its ``transducer_offset`` parameter is not None.

    Parameters
    ----------
    run_dir : str or path-like
        Run folder written by stage 1.
    transducer_offset : (float, float), [float, float] or "estimate", optional
        Starboard and forward offset of the transducer from the antenna, m, or "estimate"
        (:func:`adcpkit.stages.offset.transducer_offset` on the corrected cruise; a "weak" estimate
        is not applied).
    offset_params : dict, keyword-only
        Options of :func:`adcpkit.stages.offset.transducer_offset` for "estimate".
    """
    from adcpkit.stages.offset import apply_transducer_offset
    from adcpkit.stages.offset import transducer_offset as estimate_offset

    run = as_run_folder(run_dir)
    cruise = run.open_dataset("cruise", cruise=True)
    corrected = run.open_dataset("cruise_corrected", cruise=True)
    notes: list = []

    def estimate(options):
        return estimate_offset(corrected, **{**(offset_params or {}), **options})

    move, record = transducer_offset_step(transducer_offset, estimate)
    if move is None:
        notes.append("transducer offset not applied: " + (
            f"not significant (joint test p = {record['p_value']:.2g})" if record.get("strength") == "not significant"
            else f"weak signal ({record['n_turns']} turns)"))
    written = []
    record["applied"] = move is not None and bool(np.isfinite(move[0]) and np.isfinite(move[1]))
    if record["applied"]:
        dh = corrected["heading_correction"] if "heading_correction" in corrected else None
        written += [run.save_dataset("cruise", apply_transducer_offset(cruise, *move, heading_correction=dh)),
                    run.save_dataset("cruise_corrected", apply_transducer_offset(corrected, *move))]
    record["notes"] = notes
    written.append(run.save_json("transducer_offset", record))
    return StageOutput(run, {"transducer_offset": record}, notes, written)


# ---------------------------------------------------------------------------------------------
# Beside the chain: raw pings to a cruise file (notebook 00) and the calibration history across
# cruises (notebook 06). Neither writes into a run folder.
# ---------------------------------------------------------------------------------------------

def stage_pings_to_ensembles(raw="sample:raw", out: str | Path = "", *, overwrite: bool = True,
                             quick_calibration: bool = False, **average_params) -> StageOutput:
    """Stage 0: average raw single pings to ensembles and write the cruise file.

    Averages the raw files (:func:`adcpkit.io.inputs.resolve_input`, ``kind="raw"``) with
    :func:`adcpkit.stages.pings.average_pings` and writes the cruise netCDF, the input of
    stage 1; optionally a quick :func:`adcpkit.calibrate` of the result.

    Parameters
    ----------
    raw : str, path-like or list of them
        ``sample:raw`` (the raw sample ``data/sample/raw/modern_pings_*``), a folder, a glob
        pattern or a list of ENR/N1R/N2R files.
    out : str or path-like
        The cruise netCDF to write; empty: ``<runs>/<cruise_id>/data/cruise_pings.nc``
        (:func:`default_runs_dir`, the cruise_id of the averaged cruise).
    overwrite : bool, keyword-only
        Replace an existing `out`.
    quick_calibration : bool, keyword-only
        Also run :func:`adcpkit.calibrate` on the averaged cruise (result ``"calibration"``).
    **average_params
        Parameters of :func:`adcpkit.stages.pings.average_pings` (``ensemble_seconds``,
        ``heading``, ``progress``, ``workers``, the editing thresholds, ...).

    Returns
    -------
    StageOutput
        Results ``files`` (the raw files), ``cruise``, ``path`` (the file written) and
        ``calibration`` (None unless `quick_calibration`); no run folder (``run`` is None).
    """
    from adcpkit.chain.calibration import calibrate
    from adcpkit.io import save_cruise
    from adcpkit.stages.pings import average_pings

    files = list(resolve_input(raw, kind="raw").files)
    cruise = average_pings(*files, **average_params)
    path = Path(out or default_runs_dir() / cruise.attrs["cruise_id"] / "data" / "cruise_pings.nc")
    path.parent.mkdir(parents=True, exist_ok=True)
    path = save_cruise(cruise, path, overwrite=overwrite)
    result = calibrate(cruise) if quick_calibration else None
    return StageOutput(None, {"files": files, "cruise": cruise, "path": path, "calibration": result}, [],
                       [path])


def stage_calibration_history(folders=(), out_dir: str | Path = "", *, yearbase=None,
                              alpha: float = 0.01) -> StageOutput:
    """The calibration history across cruises (notebook 06): the table, the jump test and the
    trend figures (:func:`adcpkit.stages.history.calibration_history`), written into `out_dir`.

    Parameters
    ----------
    folders : sequence of str or path-like
        Run folders (their ``summary.json``), ``summary.json`` files, CODAS
        ``adcpcal.out``/``btcaluv.out`` files, or folders searched for them; empty: every run
        under :func:`default_runs_dir`.
    out_dir : str or path-like
        Output folder; empty: ``<runs>/history``.
    yearbase : int or sequence of int, keyword-only
        Year base of the CODAS files' decimal days (the year of the cruise's first day; one per
        CODAS file outside a run folder, or one for all); needed for those files
        (:class:`adcpkit.stages.history.YearbaseError` otherwise).
    alpha : float, keyword-only
        False-alarm rate of the jump test, per test.

    Returns
    -------
    StageOutput
        Results ``history`` (:class:`adcpkit.stages.history.CalibrationHistory`) and ``out_dir``;
        the files written (``calibration_history.csv``, ``.md``, ``.nc`` and the trend figures);
        no run folder (``run`` is None).
    """
    from adcpkit.stages.history import calibration_history

    paths = list(folders) or [default_runs_dir()]
    out = Path(out_dir) if out_dir else default_runs_dir() / "history"
    hist = calibration_history(paths, yearbase=yearbase, alpha=alpha)
    from adcpkit.report.history import write_history

    return StageOutput(None, {"history": hist, "out_dir": out}, [], write_history(hist, out))
