"""The run folder that the notebooks share: ``runs/<cruise_id>/``.

Each notebook stage writes its results here and the next stage reads them back, so any stage
can be rerun alone. Layout::

    runs/<cruise_id>/
        data/       netCDF: the cruise as loaded, the heading-corrected and rotated cruises,
                    stage results (heading.nc, bottomtrack.nc, watertrack.nc, ...)
        tables/     table3.csv/.md/.tex, table4.csv/.md/.tex
        figures/    *.png (and *.pdf when asked for)
        codas/      CODAS-compatible text files (ens_hcorr.asc, .cal, adcpcal.out, btcaluv.out)
        notebooks/  executed notebooks (batch runs)
        summary.json

Also :func:`resolve_cruise` (a path or ``sample:<name>``) and :func:`check_notebook_parameters`,
which a notebook calls after its parameters cell so that a bad value fails with a clear message
(the rules are :data:`adcpkit.chain.config.NOTEBOOK_PARAMETERS`, the same the runner checks).
"""

from __future__ import annotations

import functools
import inspect
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import xarray as xr

from adcpkit.chain.calibration import CalibrationResult, bt_estimate_records, final_values, wt_estimate_record
from adcpkit.core.rotation import rotate
from adcpkit.core.schema import append_history
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.io import open_cruise, save_cruise
from adcpkit.io.sample import open_sample, sample_path
from adcpkit.report.tables import latex_table, markdown_table, table3_report, table4_report
from adcpkit.stages.bottomtrack import bottomtrack_calibration
from adcpkit.stages.combine import acquisition_settings
from adcpkit.stages.heading import heading_correction
from adcpkit.stages.watertrack import watertrack_calibration, window_indices

__all__ = ["RunFolder", "StageOutput", "resolve_cruise", "check_parameters", "check_notebook_parameters",
           "figure_formats", "run_folder",
           "default_runs_dir", "run_folder_for", "cruise_id_of", "stage_load_and_heading", "stage_bottom_track", "stage_water_track",
           "stage_final_rotation", "stage_offset_and_depth", "stage_apply_transducer_offset"]


def resolve_cruise(cruise: str | Path) -> xr.Dataset:
    """Open a cruise given as a netCDF path or as ``sample:<name>``.

    Parameters
    ----------
    cruise : str or path-like
        ``sample:p10``, ``sample:modern`` or the path of a cruise netCDF file.
    """
    text = str(cruise)
    if text.startswith("sample:"):
        return open_sample(text.split(":", 1)[1])
    return open_cruise(text)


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


def figure_formats() -> tuple[str, ...]:
    """Figure files :meth:`RunFolder.save_figure` writes: ``$ADCPKIT_FIGURE_FORMATS`` (set by the
    runner from the configuration's ``figure_formats``, e.g. ``png,pdf``), default PNG only."""
    env = os.environ.get("ADCPKIT_FIGURE_FORMATS", "")
    fmts = tuple(f.strip().lower() for f in env.split(",") if f.strip())
    return fmts or ("png",)


class RunFolder:
    """Files of one cruise's run (see the module docstring).

    Parameters
    ----------
    run_dir : str or path-like
        The folder, created with its subfolders if missing.
    """

    def __init__(self, run_dir: str | Path):
        self.path = Path(run_dir)
        for sub in ("data", "tables", "figures", "codas"):
            (self.path / sub).mkdir(parents=True, exist_ok=True)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    def dataset_path(self, name: str) -> Path:
        return self.path / "data" / f"{name}.nc"

    def save_dataset(self, name: str, ds: xr.Dataset) -> Path:
        """Write ``data/<name>.nc`` (replacing an earlier run's file)."""
        return save_cruise(ds, self.dataset_path(name), overwrite=True)

    def open_dataset(self, name: str, *, cruise: bool = False) -> xr.Dataset:
        """Read ``data/<name>.nc``; `cruise=True` checks it against the data model."""
        path = self.dataset_path(name)
        if not path.exists():
            raise FileNotFoundError(f"{path} is missing: run the stage that writes {name!r} first")
        if cruise:
            return open_cruise(path)
        with xr.open_dataset(path) as f:
            return f.load()

    def save_table(self, name: str, df, *, markdown: str | None = None,
                   latex: str | None = None) -> list[Path]:
        """Write ``tables/<name>.csv`` (full precision, no pandas index column: a named index
        becomes the first column), ``.md`` and ``.tex`` (`markdown`, `latex`: ready renderings;
        the default LaTeX is a booktabs tabular, see :func:`adcpkit.report.tables.latex_table`)."""
        base = self.path / "tables" / name
        (df.reset_index() if df.index.name is not None else df).to_csv(base.with_suffix(".csv"), index=False)
        base.with_suffix(".md").write_text(markdown if markdown is not None else markdown_table(df, default_format="{:.4f}"))
        if latex is None:
            flat = df.reset_index() if df.index.name is not None else df
            latex = latex_table(flat.map(lambda v: f"{v:.4f}" if isinstance(v, float) else v))
        base.with_suffix(".tex").write_text(latex)
        return [base.with_suffix(s) for s in (".csv", ".md", ".tex")]

    def save_figure(self, name: str, fig, *, formats: tuple[str, ...] | None = None) -> list[Path]:
        """Write ``figures/<name>.png`` (200 dpi) and the other `formats` (default:
        :func:`figure_formats`, PNG only unless the run asks for PDF)."""
        base = self.path / "figures" / name
        # the tight bounding box once for every format (bbox_inches="tight" draws the figure
        # an extra time per file), with savefig's default padding of 0.1 inch
        bbox = fig.get_tightbbox(fig.canvas.get_renderer()).padded(0.1)
        out = []
        for fmt in formats or figure_formats():
            path = base.with_suffix(f".{fmt}")
            fig.savefig(path, bbox_inches=bbox, **({"dpi": 200} if fmt == "png" else {}))
            out.append(path)
        return out

    @property
    def run_id(self) -> str | None:
        """The run id of ``manifest.json`` (written by :func:`adcpkit.chain.runner.run_chain`), or None
        for a folder written interactively."""
        from adcpkit.chain.manifest import run_id_of

        return run_id_of(self.path)

    def save_text(self, name: str, text: str) -> Path:
        """Write ``codas/<name>`` (a CODAS-compatible text file)."""
        p = self.path / "codas" / name
        p.write_text(text)
        return p

    def save_json(self, name: str, obj: dict) -> Path:
        """Write ``<name>.json`` at the top of the run folder."""
        p = self.path / f"{name}.json"
        p.write_text(json.dumps(obj, indent=2, sort_keys=True, default=float))
        return p

    def load_json(self, name: str) -> dict:
        p = self.path / f"{name}.json"
        if not p.exists():
            raise FileNotFoundError(f"{p} is missing: run the stage that writes it first")
        return json.loads(p.read_text())


# ---------------------------------------------------------------------------------------------
# The four notebook stages. Each reads what the previous stage wrote into the run folder and
# writes its own results, so any stage can be rerun alone.
# ---------------------------------------------------------------------------------------------

def default_runs_dir() -> Path:
    """``$ADCPKIT_RUNS_DIR``, else ``runs/`` of the checkout (when adcpkit runs from one), else
    ``./runs``."""
    env = os.environ.get("ADCPKIT_RUNS_DIR")
    if env:
        return Path(env)
    root = Path(__file__).resolve().parents[2]
    if (root / "pyproject.toml").exists():
        return root / "runs"
    return Path.cwd() / "runs"


def run_folder(run_dir: str | Path | None, cruise_id: str) -> RunFolder:
    """The run folder: `run_dir` if given (non-empty), else ``default_runs_dir()/<cruise_id>``."""
    return RunFolder(Path(run_dir) if run_dir else default_runs_dir() / cruise_id)


def cruise_id_of(cruise: str | Path) -> str:
    """The ``cruise_id`` attribute of a cruise (path or ``sample:<name>``), read without loading
    the data; the file stem when the attribute is absent."""
    text = str(cruise)
    path = sample_path(text.split(":", 1)[1]) if text.startswith("sample:") else Path(text)
    with xr.open_dataset(path) as f:
        return str(f.attrs.get("cruise_id", path.stem))


def run_folder_for(cruise: str | Path, run_dir: str | Path | None = None) -> RunFolder:
    """The run folder of a cruise: `run_dir`, or ``default_runs_dir()/<cruise_id>``."""
    return RunFolder(Path(run_dir)) if run_dir else run_folder(None, cruise_id_of(cruise))


@dataclass
class StageOutput:
    """What a stage computed (for plotting in the notebook) and where it wrote it."""

    run: RunFolder
    results: dict
    notes: list
    written: list

    def __getitem__(self, key):
        return self.results[key]

    def report(self) -> str:
        """Notes and the files written, as text."""
        lines = [f"note: {n}" for n in self.notes]
        lines += [f"wrote {p.relative_to(self.run.path)}" for p in self.written]
        return "\n".join(lines)


def _jsonable(v):
    if isinstance(v, RunFolder):
        return str(v.path)
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return repr(v)


def _recorded(stage: str):
    """Record each call of a stage in the run folder's ``manifest.json``
    (:func:`adcpkit.chain.manifest.record_stage`: a folder written interactively gets one too)."""
    def wrap(func):
        sig = inspect.signature(func)

        @functools.wraps(func)
        def inner(*args, **kwargs):
            out = func(*args, **kwargs)
            from adcpkit.chain.manifest import file_record, record_stage

            bound = sig.bind(*args, **kwargs)
            params = {k: v for k, v in bound.arguments.items() if k not in ("run_dir", "cruise")}
            for k, p in sig.parameters.items():  # **params flattened
                if p.kind is inspect.Parameter.VAR_KEYWORD and k in params:
                    params.update(params.pop(k))
            inputs = []
            if "cruise" in bound.arguments:
                text = str(bound.arguments["cruise"])
                path = sample_path(text.split(":", 1)[1]) if text.startswith("sample:") else Path(text)
                if path.is_file():
                    inputs.append(file_record(path, role="cruise"))
            record_stage(out.run.path, stage, parameters=_jsonable(params), inputs=inputs,
                         cruise_id=out.run.path.name)
            return out
        return inner
    return wrap


def _catch_notes(func, notes: list):
    """Run func(); return (value or None, error text or None) on InsufficientDataError."""
    try:
        return func(), None
    except InsufficientDataError as err:
        notes.append(str(err))
        return None, str(err)


@_recorded("01_load_and_heading")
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
    hc, err = _catch_notes(lambda: heading_correction(ds, **heading_params), notes)
    if hc is None:
        notes[-1] = f"no accurate heading ({err}); later stages use the gyro heading only"
    written = [run.save_dataset("cruise", ds)]
    if (run.path / "transducer_offset.json").exists():  # the new cruise.nc has its fixes at the antenna
        (run.path / "transducer_offset.json").unlink()
    corrected = rotate(ds, dh=hc) if hc is not None else ds
    written.append(run.save_dataset("cruise_corrected", corrected))
    if hc is not None:
        written += [run.save_dataset("heading", hc.to_xarray()),
                    run.save_text("ens_hcorr.asc", hc.ens_hcorr_text()),
                    run.save_text("ens_hcorr.ang", hc.ang_text())]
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


@_recorded("02_bottom_track")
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
    from adcpkit.chain.calibration import _bt_clock_offset

    run = run_dir if isinstance(run_dir, RunFolder) else RunFolder(run_dir)
    info, corrected, raw = _stage_inputs(run)
    notes: list = []
    bt = None
    clock = None
    if "bt_u" not in corrected:
        notes.append("the cruise has no bottom-track variables")
    else:
        wt_dt = None
        if clock_offset == "watertrack" and "fix_time_offset_s" not in bt_params:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", CalibrationQualityWarning)
                wt_dt, _ = _catch_notes(lambda: watertrack_calibration(corrected), [])
        with warnings.catch_warnings():  # its note is a stage note (notes), not a warning too
            warnings.simplefilter("ignore", CalibrationQualityWarning)
            clock = _bt_clock_offset(clock_offset, bt_params, wt_dt, notes)
        bt_params = {**bt_params, "fix_time_offset_s": clock["fix_time_offset_s"]}
        # quality warnings (e.g. a given period dropped) become notes of the stage
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", CalibrationQualityWarning)
            bt, _ = _catch_notes(lambda: bottomtrack_calibration(corrected, unrotated=raw, **bt_params), notes)
        for w in caught:
            if issubclass(w.category, CalibrationQualityWarning):
                notes.append(str(w.message))
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    written = []
    if bt is not None:
        written += [run.save_dataset("bottomtrack", bt.to_xarray()),
                    *run.save_table("table3", bt.table3(), markdown=markdown_table(t3 := table3_report(bt), index=False),
                                    latex=latex_table(t3)),
                    run.save_text("btcaluv.out", bt.btcaluv_text()),
                    run.save_text("btcal_edited.txt", bt.edited_text())]
    written.append(run.save_json("bottomtrack", {
        "parameters": bt_params, "notes": notes, "clock_offset": clock,
        "estimates": bt_estimate_records(bt) if bt is not None else []}))
    return StageOutput(run, {"bottomtrack": bt, "cruise": corrected,
                             "table3": table3_report(bt) if bt is not None else None}, notes, written)


def _days(cruise) -> float:
    """Length of a cruise, days (first to last ensemble time)."""
    t = cruise["time"].values
    return float((t[-1] - t[0]) / np.timedelta64(1, "D")) if t.size else 0.0


@_recorded("03_water_track")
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
    run = run_dir if isinstance(run_dir, RunFolder) else RunFolder(run_dir)
    if "n_refs" in wt_params and "i_ref" not in wt_params:
        wt_params = {**wt_params, "i_ref": window_indices(wt_params["n_refs"])}
    wt_params = {k: (tuple(v) if isinstance(v, list) and k in ("i_ref", "time_range") else v)
                 for k, v in wt_params.items()}
    updn = wt_params.pop("updn", None)
    info, corrected, raw = _stage_inputs(run)
    notes: list = []

    def one(cruise):
        res = watertrack_calibration(cruise, **wt_params)
        return res.subset(updn=updn, warn=False) if updn is not None else res

    wt, _ = _catch_notes(lambda: one(corrected), notes)
    wt_raw = None
    if wt is not None and info["heading_corrected"]:
        wt_raw, _ = _catch_notes(lambda: one(raw), notes)
    written = []
    record = None
    if wt is not None:
        cid = str(corrected.attrs.get("cruise_id", "cruise"))
        written += [run.save_dataset("watertrack", wt.to_xarray()),
                    *run.save_table("table4", t4 := wt.table4(unrotated=wt_raw),
                                    markdown=markdown_table(r4 := table4_report(t4, duration_days=_days(corrected)),
                                                            index=False),
                                    latex=latex_table(r4)),
                    run.save_text(f"{cid}.cal", wt.cal_text()),
                    run.save_text("adcpcal.out", wt.adcpcal_text()),
                    run.save_text("wtcal_edited.txt", wt.edited_text())]
        if wt_raw is not None:
            written.append(run.save_dataset("watertrack_unrotated", wt_raw.to_xarray()))
        record = {k: v for k, v in wt_estimate_record(wt, info["heading_corrected"]).items() if k != "result"}
    written.append(run.save_json("watertrack", {"parameters": wt_params, "updn": updn, "notes": notes,
                                                "estimate": record}))
    table4 = table4_report(wt.table4(unrotated=wt_raw), duration_days=_days(corrected)) if wt is not None else None
    return StageOutput(run, {"watertrack": wt, "watertrack_unrotated": wt_raw, "table4": table4}, notes, written)


def _amplitude_estimates(wt_info: dict, bt_info: dict) -> list[dict]:
    """The WT and BT amplitude estimates of stages 2-3 (label, amplitude, amplitude_se), for
    :func:`adcpkit.report.plot.calibration_check`."""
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


@_recorded("04_final_rotation")
def stage_final_rotation(run_dir: str | Path, *, transducer_angle_deg: float | None = None,
                         scale: float = 1.0, **combine_params) -> StageOutput:
    """Stage 4: combine BT and WT, rotate the whole cruise non-destructively, check it.

    Reads the estimates of stages 2 and 3, combines them (:func:`adcpkit.chain.calibration.final_values`),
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
        Parameters of :func:`adcpkit.chain.calibration.final_values` (``bt_rows``,
        ``systematic_floor_deg``, ``alpha``, ``amplitude_from``).
    """
    run = run_dir if isinstance(run_dir, RunFolder) else RunFolder(run_dir)
    info = run.load_json("heading")
    bt_info = run.load_json("bottomtrack")
    wt_info = run.load_json("watertrack")
    notes = list(info["notes"]) + list(bt_info["notes"]) + list(wt_info["notes"])
    offset_used = run.load_json("transducer_offset") if (run.path / "transducer_offset.json").exists() else None
    if offset_used is not None:
        notes += [n for n in offset_used.get("notes", []) if n not in notes]
    fv = final_values(wt_info["estimate"], bt_info["estimates"], **combine_params)
    notes += list(fv.notes)
    cruise = run.open_dataset("cruise", cruise=True)
    dh = None
    if info["heading_corrected"]:
        h = run.open_dataset("heading")
        dh = SimpleNamespace(dh=h["dh"], source=h["dh_source"])
    rotated = rotate(cruise, amplitude=fv.amplitude, phase_deg=fv.phase_deg, dh=dh)
    run_name = f"run {run.run_id}" if run.run_id else "interactive run"
    rotated = append_history(rotated, f"adcpkit stage_final_rotation ({run_name}, run folder "
                                      f"{run.path.resolve()}): A = {fv.amplitude:.5f}, "
                                      f"phi = {fv.phase_deg:.4f} deg")
    written = [run.save_dataset("cruise_rotated", rotated), run.save_dataset("combination", fv.combination.to_xarray())]
    wt_params = {k: (tuple(v) if isinstance(v, list) and k in ("i_ref", "time_range") else v)
                 for k, v in wt_info["parameters"].items()}

    def run_check():
        res = watertrack_calibration(rotated, **wt_params)
        return res.subset(updn=wt_info["updn"], warn=False) if wt_info.get("updn") is not None else res

    check, _ = _catch_notes(run_check, notes)
    check_sel = wt_estimate_record(check, info["heading_corrected"]) if check is not None else None
    if check is not None:
        written += [run.save_dataset("check", check_sel["result"].to_xarray()),
                    run.save_text("adcpcal_check.out", check_sel["result"].adcpcal_text(
                        title=" ADCP watertrack calibration (rotated cruise check)"))]
    settings = acquisition_settings(fv.phase_deg, fv.amplitude, transducer_angle_deg=transducer_angle_deg,
                                    scale=scale)
    if offset_used is not None and offset_used.get("applied", True):
        settings.update(xducer_dx=offset_used["starboard_m"], xducer_dy=offset_used["forward_m"])
        settings["text"] += (f"; transducer offset from the GPS antenna ({offset_used['source']}, applied): "
                             f"starboard {settings['xducer_dx']:.1f} m, forward {settings['xducer_dy']:.1f} m")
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

@_recorded("05_offset_and_depth")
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
    unless the estimate is "weak" (the values to give the acquisition/processing, metres).
    When an offset was applied after stage 1 (``transducer_offset.json``), the fixes are at the
    transducer already: the estimate is the residual offset (``relative_to: "applied"``, with
    ``total_starboard_m``/``total_forward_m`` = applied + residual), and the acquisition numbers
    stay the applied offset (stage 4), a non-weak residual added to their text.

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
    from adcpkit.report import figures
    from adcpkit.stages.bydepth import calibrate_by_depth
    from adcpkit.stages.offset import transducer_offset

    run = run_dir if isinstance(run_dir, RunFolder) else RunFolder(run_dir)
    corrected = run.open_dataset("cruise_corrected", cruise=True)
    applied = run.load_json("transducer_offset") if (run.path / "transducer_offset.json").exists() else None
    applied = applied if applied is not None and applied.get("applied", True) else None
    notes: list = []
    written: list = []
    results: dict = {}
    extra: dict = {}
    if offset:
        off, _ = _catch_notes(lambda: transducer_offset(corrected, **(offset_params or {})), notes)
        if off is not None:
            results["transducer_offset"] = off
            written += [run.save_dataset("transducer_offset", off.to_xarray()),
                        run.save_text("guess_xducerxy.out", off.summary() + "\n"),
                        *run.save_figure("transducer_offset", figures.transducer_offset_figure(off))]
            extra["transducer_offset"] = {"source": "estimated", **off.scalars()}
            if applied is not None:
                extra["transducer_offset"].update(
                    relative_to="applied", total_starboard_m=applied["starboard_m"] + off.starboard_m,
                    total_forward_m=applied["forward_m"] + off.forward_m)
    if by_depth:
        params = {}
        if (run.path / "watertrack.json").exists():  # the same events and editing as stage 3
            params = {k: (tuple(v) if isinstance(v, list) else v)
                      for k, v in run.load_json("watertrack")["parameters"].items()}
        params.update(by_depth_params or {})
        bd, _ = _catch_notes(lambda: calibrate_by_depth(corrected, **params), notes)
        if bd is not None:
            results["by_depth"] = bd
            df = bd[["amplitude", "amplitude_se", "phase_deg", "phase_se_deg", "n_points"]].to_dataframe()
            written += [run.save_dataset("calibration_by_depth", bd),
                        *run.save_table("calibration_by_depth", df),
                        *run.save_figure("calibration_by_depth", figures.calibration_by_depth_figure(bd))]
            extra["by_depth"] = {k: bd.attrs[k] for k in (
                "amplitude_slope_per_100m", "amplitude_slope_per_100m_se", "phase_slope_deg_per_100m",
                "phase_slope_deg_per_100m_se", "chi2_amplitude", "chi2_phase", "chi2_dof", "p_amplitude",
                "p_phase", "n_events_test")}
    summary_path = run.path / "summary.json"
    if summary_path.exists():
        summary = run.load_json("summary")
        summary.update(extra)
        if "transducer_offset" in extra and extra["transducer_offset"]["strength"] != "weak":
            est = extra["transducer_offset"]
            acq = dict(summary.get("acquisition") or {})
            parts = [p for p in acq.get("text", "").split("; ") if p and not (
                p.startswith("transducer offset from the GPS antenna: ") or p.startswith("residual transducer offset"))]
            if applied is None:
                acq.update(xducer_dx=est["starboard_m"], xducer_dy=est["forward_m"])
                parts.append(f"transducer offset from the GPS antenna: starboard {acq['xducer_dx']:.1f} m, "
                             f"forward {acq['xducer_dy']:.1f} m")
            else:
                parts.append(f"residual transducer offset after the applied one: starboard "
                             f"{est['starboard_m']:.1f} +/- {est['starboard_se_m']:.1f} m, forward "
                             f"{est['forward_m']:.1f} +/- {est['forward_se_m']:.1f} m")
            acq["text"] = "; ".join(parts)
            summary["acquisition"] = acq
        if (run.path / "transducer_offset.json").exists():
            summary["transducer_offset_applied"] = run.load_json("transducer_offset")
        summary["notes"] = list(summary.get("notes", [])) + notes
        written.append(run.save_json("summary", summary))
        results["summary"] = summary
    return StageOutput(run, results, notes, written)


@_recorded("01_load_and_heading:transducer_offset")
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

    run = run_dir if isinstance(run_dir, RunFolder) else RunFolder(run_dir)
    cruise = run.open_dataset("cruise", cruise=True)
    corrected = run.open_dataset("cruise_corrected", cruise=True)
    notes: list = []
    if isinstance(transducer_offset, str):
        if transducer_offset != "estimate":
            raise ValueError(f"transducer_offset must be (starboard_m, forward_m) or 'estimate'; found {transducer_offset!r}")
        est = estimate_offset(corrected, **(offset_params or {}))
        record = {"source": "estimated", **est.scalars()}
        dx, dy = est.starboard_m, est.forward_m
        if not est.usable or est.strength == "weak":
            notes.append(f"transducer offset not applied: weak signal ({est.n_turns} turns)")
            dx = dy = float("nan")
    else:
        dx, dy = (float(v) for v in transducer_offset)
        record = {"source": "given", "starboard_m": dx, "forward_m": dy}
    written = []
    record["applied"] = bool(np.isfinite(dx) and np.isfinite(dy))
    if record["applied"]:
        dh = corrected["heading_correction"] if "heading_correction" in corrected else None
        written += [run.save_dataset("cruise", apply_transducer_offset(cruise, dx, dy, heading_correction=dh)),
                    run.save_dataset("cruise_corrected", apply_transducer_offset(corrected, dx, dy))]
    record["notes"] = notes
    written.append(run.save_json("transducer_offset", record))
    return StageOutput(run, {"transducer_offset": record}, notes, written)
