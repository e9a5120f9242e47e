"""Batch execution of the notebook chain with papermill: one cruise or many.

``adcpkit run CONFIG.yaml`` runs the chain of notebooks for one cruise; ``adcpkit batch
CONFIG...`` runs many cruises in parallel (a process pool, one kernel per worker, BLAS threads
pinned to 1) or on a dask.distributed cluster given a scheduler address.

Configuration (YAML)::

    cruise: sample:p10          # a cruise netCDF path, or sample:<name>
    cruise_id: p10sim           # optional; default: the cruise's cruise_id attribute
    runs_dir: runs              # parent of the run folder runs/<cruise_id>/
    cell_timeout_s: 900         # per-cell timeout
    notebooks: [01_load_and_heading, 02_bottom_track, 03_water_track, 04_final_rotation]
    parameters: {}              # passed to every notebook that has them
    notebook_parameters:        # per-notebook parameters
      03_water_track: {clip_var: 0.07}

Raw-file configurations (the whole chain from raw pings; see :func:`prepare_raw_config`)::

    raw_files: sample:raw       # instead of 'cruise': ENR + N1R/N2R files (a folder, a glob,
                                # a list of paths, or sample:raw)
    raw_parameters:             # optional: parameters of notebooks/00_pings_to_ensembles
      ensemble_seconds: 300.0
      heading: attitude

Each notebook receives ``cruise`` and ``run_dir`` plus its parameters; unknown parameter names
are rejected before anything runs (papermill itself only warns). Executed notebooks are saved
in ``<run_dir>/notebooks/``; a failing notebook is kept there with its error, and the run stops
with :class:`RunError` (the CLI prints a one-line reason and exits non-zero).
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import yaml

__all__ = ["RunConfig", "RunError", "load_config", "run_chain", "run_batch", "NOTEBOOKS",
           "notebook_dir", "SUMMARY_KEYS"]

NOTEBOOKS = ("01_load_and_heading", "02_bottom_track", "03_water_track", "04_final_rotation")
SUMMARY_KEYS = ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg", "n_wt_used", "n_wt_total",
                "check_amplitude", "check_phase_deg")
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


class RunError(RuntimeError):
    """A run could not complete; ``str(err)`` is a one-line reason."""


def notebook_dir() -> Path:
    """Folder of the notebooks: ``$ADCPKIT_NOTEBOOK_DIR``, the checkout's ``notebooks/``, or the
    copy installed with the package."""
    env = os.environ.get("ADCPKIT_NOTEBOOK_DIR")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parent.parent / "notebooks"
    if checkout.is_dir():
        return checkout
    from .sample import installed_data_dir

    return installed_data_dir("adcpkit._notebooks")


@dataclass(frozen=True)
class RunConfig:
    """A validated run configuration (see the module docstring for the YAML keys)."""

    cruise: str
    cruise_id: str
    runs_dir: Path
    cell_timeout_s: float = 900.0
    notebooks: tuple[str, ...] = NOTEBOOKS
    parameters: dict = field(default_factory=dict)
    notebook_parameters: dict = field(default_factory=dict)
    notebook_dir: Path = field(default_factory=notebook_dir)
    source: Path | None = None

    @property
    def run_dir(self) -> Path:
        return self.runs_dir / self.cruise_id


_KEYS = {"cruise", "cruise_id", "runs_dir", "cell_timeout_s", "notebooks", "parameters",
         "notebook_parameters", "notebook_dir"}


def load_config(path_or_dict) -> RunConfig:
    """Read and validate a run configuration.

    Parameters
    ----------
    path_or_dict : str, path-like or dict
        YAML file, or the same content as a dict. Relative paths in a file are relative to it.
    """
    base = Path.cwd()
    source = None
    if isinstance(path_or_dict, dict):
        raw = dict(path_or_dict)
    else:
        source = Path(path_or_dict)
        if not source.exists():
            raise RunError(f"configuration file {source} not found")
        try:
            raw = yaml.safe_load(source.read_text()) or {}
        except yaml.YAMLError as err:
            raise RunError(f"{source}: not valid YAML ({str(err).splitlines()[0]})") from None
        base = source.resolve().parent
        if not isinstance(raw, dict):
            raise RunError(f"{source}: expected a mapping of settings, found {type(raw).__name__}")
    unknown = set(raw) - _KEYS
    if unknown:
        raise RunError(f"unknown configuration key(s) {sorted(unknown)}; allowed: {sorted(_KEYS)}")
    if "cruise" not in raw:
        raise RunError("configuration needs 'cruise' (a cruise netCDF path or sample:<name>)")
    cruise = str(raw["cruise"])
    if not cruise.startswith("sample:"):
        p = Path(cruise)
        cruise = str(p if p.is_absolute() else (base / p).resolve())
        if not Path(cruise).exists():
            raise RunError(f"cruise file {cruise} not found")
    if raw.get("cruise_id"):
        cruise_id = str(raw["cruise_id"])
    else:
        from .workbench import cruise_id_of

        try:
            cruise_id = cruise_id_of(cruise)
        except (OSError, ValueError) as err:
            raise RunError(f"cannot read the cruise {cruise}: {err}") from None
    runs_dir = Path(raw.get("runs_dir", "runs"))
    runs_dir = runs_dir if runs_dir.is_absolute() else (base / runs_dir)
    nb_dir = Path(raw["notebook_dir"]) if "notebook_dir" in raw else notebook_dir()
    nb_dir = nb_dir if nb_dir.is_absolute() else (base / nb_dir)
    notebooks = tuple(raw.get("notebooks", NOTEBOOKS))
    for name in notebooks:
        if not (nb_dir / f"{name}.ipynb").exists():
            raise RunError(f"notebook {name!r} not found in {nb_dir}")
    per_nb = dict(raw.get("notebook_parameters") or {})
    for name in per_nb:
        if name not in notebooks:
            raise RunError(f"notebook_parameters names {name!r}, which is not in the chain {list(notebooks)}")
    timeout = float(raw.get("cell_timeout_s", 900.0))
    if timeout <= 0:
        raise RunError(f"cell_timeout_s must be positive; found {timeout}")
    cfg = RunConfig(cruise=cruise, cruise_id=cruise_id, runs_dir=runs_dir, cell_timeout_s=timeout,
                    notebooks=notebooks, parameters=dict(raw.get("parameters") or {}),
                    notebook_parameters=per_nb, notebook_dir=nb_dir, source=source)
    _check_parameter_names(cfg)
    return cfg


def _declared_parameters(nb_path: Path) -> dict:
    import papermill as pm

    return pm.inspect_notebook(str(nb_path))


def _check_parameter_names(cfg: RunConfig) -> None:
    """Reject parameter names that no notebook declares, and notebook-specific unknown names."""
    declared_any = set()
    for name in cfg.notebooks:
        declared = set(_declared_parameters(cfg.notebook_dir / f"{name}.ipynb"))
        declared_any |= declared
        extra = set(cfg.notebook_parameters.get(name, {})) - declared
        if extra:
            raise RunError(f"notebook {name!r} has no parameter(s) {sorted(extra)}; "
                           f"it declares {sorted(declared)}")
    extra = set(cfg.parameters) - declared_any
    if extra:
        raise RunError(f"no notebook in the chain declares parameter(s) {sorted(extra)}")


def _parameters_for(cfg: RunConfig, name: str) -> dict:
    declared = _declared_parameters(cfg.notebook_dir / f"{name}.ipynb")
    params = {k: v for k, v in cfg.parameters.items() if k in declared}
    params.update(cfg.notebook_parameters.get(name, {}))
    if "cruise" in declared:
        params["cruise"] = cfg.cruise
    if "run_dir" in declared:
        params["run_dir"] = str(cfg.run_dir)
    return params


def run_chain(config, *, progress: bool = False) -> dict:
    """Execute the notebook chain for one cruise; return the run summary.

    Parameters
    ----------
    config : RunConfig, dict or path
        The run configuration.
    progress : bool, keyword-only
        Show papermill's progress bar (off in batch runs).

    Returns
    -------
    dict
        The run summary (``summary.json`` in the run folder, written by the last notebook),
        with the wall time and the executed notebooks added.
    """
    import papermill as pm

    config = prepare_raw_config(config, progress=progress)  # raw-file configurations (issue 9)
    cfg = config if isinstance(config, RunConfig) else load_config(config)
    run_dir = cfg.run_dir
    out_nb = run_dir / "notebooks"
    out_nb.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    timings = {}
    for name in cfg.notebooks:
        src = cfg.notebook_dir / f"{name}.ipynb"
        dst = out_nb / f"{name}.ipynb"
        t1 = time.perf_counter()
        try:
            pm.execute_notebook(str(src), str(dst), parameters=_parameters_for(cfg, name),
                                execution_timeout=cfg.cell_timeout_s, progress_bar=progress,
                                cwd=str(run_dir), kernel_name="python3")
        except pm.PapermillExecutionError as err:
            reason = f"{err.ename}: {str(err.evalue).splitlines()[0] if err.evalue else ''}".strip()
            raise RunError(f"{cfg.cruise_id}: notebook {name} failed in cell {err.exec_count} "
                           f"({reason}); executed notebook kept at {dst}") from None
        except Exception as err:  # timeouts, dead kernels
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise RunError(f"{cfg.cruise_id}: notebook {name} did not complete ({type(err).__name__}: "
                           f"{first}); executed notebook kept at {dst}") from None
        timings[name] = round(time.perf_counter() - t1, 2)
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    missing = [k for k in SUMMARY_KEYS if k not in summary] if cfg.notebooks == NOTEBOOKS else []
    if missing:
        raise RunError(f"{cfg.cruise_id}: the chain finished but summary.json lacks {missing}")
    summary.update(cruise_id=cfg.cruise_id, run_dir=str(run_dir),
                   wall_time_s=round(time.perf_counter() - t0, 2), notebook_time_s=timings)
    summary_path.write_text(json.dumps(summary, indent=2, sort_keys=True))
    return summary


def _pin_threads() -> None:
    for var in _THREAD_VARS:
        os.environ[var] = "1"


def _run_one(config) -> dict:
    _pin_threads()
    try:
        return {"ok": True, **run_chain(config, progress=False)}
    except RunError as err:
        cfg_id = config.cruise_id if isinstance(config, RunConfig) else str(config)
        return {"ok": False, "cruise_id": cfg_id, "error": str(err)}


def run_batch(configs, *, workers: int | None = None, scheduler: str | None = None,
              summary_csv: str | os.PathLike | None = None):
    """Run many cruises; return the cross-cruise summary as a pandas DataFrame.

    Parameters
    ----------
    configs : sequence of RunConfig, dict or path
        One configuration per cruise (validated before anything runs).
    workers : int, keyword-only
        Worker processes (default: the number of CPUs). Each worker runs one kernel at a time
        with BLAS threads pinned to 1.
    scheduler : str, keyword-only
        Address of a dask.distributed scheduler (``tcp://host:8786``): run there instead of a
        local process pool (needs the ``dask`` extra).
    summary_csv : path, keyword-only
        Where to write the table (default: beside the first run folder, ``batch_summary.csv``).
    """
    import pandas as pd

    cfgs = [c if isinstance(c, RunConfig) else load_config(c) for c in configs]
    ids = [c.cruise_id for c in cfgs]
    if len(set(ids)) != len(ids):
        raise RunError(f"duplicate cruise_id(s) in the batch: {sorted({i for i in ids if ids.count(i) > 1})}")
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise RunError("a scheduler address needs dask.distributed: pip install 'adcpkit[dask]'") from None
        with Client(scheduler) as client:
            futures = client.map(_run_one, cfgs, pure=False)
            rows = client.gather(futures)
    else:
        n = workers or os.cpu_count() or 1
        with ProcessPoolExecutor(max_workers=n, initializer=_pin_threads) as pool:
            rows = list(pool.map(_run_one, cfgs))
    cols = ["cruise_id", "ok", *SUMMARY_KEYS, "wall_time_s", "error", "run_dir"]
    table = pd.DataFrame(rows)
    for c in cols:
        if c not in table:
            table[c] = None
    table = table[cols]
    path = Path(summary_csv) if summary_csv else cfgs[0].runs_dir / "batch_summary.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    return table


# ---------------------------------------------------------------------------------------------
# Raw-file configurations (issue 9): kept apart from the validation above on purpose. A
# configuration with ``raw_files`` (instead of ``cruise``) first runs the notebook
# 00_pings_to_ensembles into <runs_dir>/<cruise_id>/, which averages the raw pings to
# <run_dir>/data/cruise_pings.nc; that file then becomes ``cruise`` and the ordinary
# configuration (all other keys) is validated and run as usual.

#: Configuration keys of the raw-file stage.
RAW_KEYS = ("raw_files", "raw_parameters")
#: The notebook of the raw-file stage.
RAW_NOTEBOOK = "00_pings_to_ensembles"


def prepare_raw_config(config, *, progress: bool = False):
    """Run the raw-file stage of a configuration that has ``raw_files``; return the ordinary
    configuration (a dict with ``cruise`` set to the averaged cruise file). Other
    configurations are returned unchanged.

    Parameters
    ----------
    config : RunConfig, dict or path
        The run configuration (YAML file or dict).
    progress : bool, keyword-only
        Show papermill's progress bar.

    Returns
    -------
    RunConfig, dict or path
        `config` itself, or the dict without the raw keys and with ``cruise``.

    Raises
    ------
    RunError
        Both ``cruise`` and ``raw_files``; raw files not found; the notebook failed.
    """
    import papermill as pm

    if isinstance(config, RunConfig):
        return config
    base = Path.cwd()
    if isinstance(config, dict):
        raw = dict(config)
    else:
        source = Path(config)
        if not source.exists():
            return config  # load_config reports it
        try:
            raw = yaml.safe_load(source.read_text()) or {}
        except yaml.YAMLError:
            return config
        if not isinstance(raw, dict):
            return config
        base = source.resolve().parent
    if "raw_files" not in raw:
        return config
    if "cruise" in raw:
        raise RunError("give either 'cruise' (a cruise netCDF) or 'raw_files' (ENR + N1R/N2R), not both")
    from .pings import raw_files

    spec = raw.pop("raw_files")
    params = dict(raw.pop("raw_parameters", None) or {})

    def absolute(s):
        s = str(s)
        return s if s.startswith("sample:") or Path(s).is_absolute() else str(base / s)

    spec = [absolute(s) for s in spec] if isinstance(spec, (list, tuple)) else absolute(spec)
    try:
        files = raw_files(spec)
    except FileNotFoundError as err:
        raise RunError(str(err)) from None
    cruise_id = str(raw.get("cruise_id") or files[0].stem.split("_")[0])
    runs_dir = Path(raw.get("runs_dir", "runs"))
    runs_dir = runs_dir if runs_dir.is_absolute() else (base / runs_dir)
    nb_dir = Path(raw["notebook_dir"]) if "notebook_dir" in raw else notebook_dir()
    nb_dir = nb_dir if nb_dir.is_absolute() else (base / nb_dir)
    run_dir = runs_dir / cruise_id
    (run_dir / "notebooks").mkdir(parents=True, exist_ok=True)
    (run_dir / "data").mkdir(parents=True, exist_ok=True)
    out = run_dir / "data" / "cruise_pings.nc"
    declared = set(_declared_parameters(nb_dir / f"{RAW_NOTEBOOK}.ipynb"))
    extra = set(params) - declared
    if extra:
        raise RunError(f"raw_parameters has unknown name(s) {sorted(extra)}; notebook {RAW_NOTEBOOK} "
                       f"declares {sorted(declared)}")
    params.update(raw=[str(p) for p in files], out=str(out), overwrite=True, progress=False)
    params.setdefault("quick_calibration", False)
    dst = run_dir / "notebooks" / f"{RAW_NOTEBOOK}.ipynb"
    try:
        pm.execute_notebook(str(nb_dir / f"{RAW_NOTEBOOK}.ipynb"), str(dst), parameters=params,
                            execution_timeout=float(raw.get("cell_timeout_s", 900.0)),
                            progress_bar=progress, cwd=str(run_dir), kernel_name="python3")
    except pm.PapermillExecutionError as err:
        reason = f"{err.ename}: {str(err.evalue).splitlines()[0] if err.evalue else ''}".strip()
        raise RunError(f"{cruise_id}: notebook {RAW_NOTEBOOK} failed in cell {err.exec_count} "
                       f"({reason}); executed notebook kept at {dst}") from None
    raw.update(cruise=str(out), cruise_id=cruise_id, runs_dir=str(runs_dir), notebook_dir=str(nb_dir))
    return raw
