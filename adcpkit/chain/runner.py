"""Batch execution of the notebook chain: one cruise or many.

``adcpkit run CONFIG.yaml`` runs the chain of notebooks for one cruise; ``adcpkit batch
CONFIG...`` runs many cruises in parallel (a process pool, BLAS threads pinned to 1) or on a
dask.distributed cluster given a scheduler address. The configuration keys are declared in
:data:`adcpkit.chain.config.RUN_KEYS` and documented in docs/configuration.md; the whole file is
checked before anything runs, and so are the parameters of every notebook in the chain
(:func:`adcpkit.chain.config.check_chain_parameters`).

Execution keeps papermill's semantics: each notebook's parameters cell is followed by an
injected cell with the run's values, the executed notebooks are saved in
``<run_dir>/notebooks/``, and a failing notebook is kept there with its error (the run stops
with :class:`RunError`; the CLI prints a one-line reason and exits non-zero). The engines are
in :mod:`adcpkit.chain.engines`: the default (``engine: kernel``) runs the whole chain in one
kernel with the namespace reset between notebooks, which saves a kernel start and the imports
per notebook (and a batch worker keeps its kernel for all its cruises); ``engine: papermill``
runs one papermill kernel per notebook.

The run folder never mixes runs: an existing one is refused unless ``overwrite`` is set, and
then its contents move to ``previous/<UTC time>/``. A run holds the folder's lock from before it
touches the folder to its end, so a second run on the same folder is refused with one line
naming the holder (:func:`adcpkit.chain.manifest.lock_run_dir`). While a run is going, the folder
holds an ``INCOMPLETE`` marker and ``manifest.json`` says ``"status": "incomplete"``; a failed run
keeps the marker and has no ``summary.json`` (see :mod:`adcpkit.chain.manifest`).

Nothing is written before the cruise file has been read whole (a truncated netCDF file is
refused with one line, :func:`check_cruise_readable`). A write that fails (a full disk, a
read-only folder) ends the run with one line naming the file and the notebook; a kernel that
died points to its log, ``<run_dir>/notebooks/kernel.log``, which exists.

A raw-file configuration (``raw_files`` instead of ``cruise``, optional ``raw_parameters``)
starts the chain from raw pings: :func:`prepare_raw_config` first runs the notebook
``00_pings_to_ensembles`` into ``<runs_dir>/<cruise_id>.pings/`` (the averaged cruise
``data/cruise_pings.nc`` and the executed notebook), and that file becomes the run's ``cruise``.
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from adcpkit.chain.checks import (
    DOCS,
    chain_problems,
    cruise_problems,
    declared_parameters,
    notebook_dir,
    path_in,
)
from adcpkit.chain.config import (
    NOTEBOOKS,
    RAW_CONFIG_KEYS,
    RAW_NOTEBOOK,
    RAW_RUNNER_SET,
    config_problems,
    join_problems,
    suggest,
)
from adcpkit.chain.engines import (
    ChainKernel,
    RunError,
    RunInterrupted,
    SigintSeen,
    base_kernel_env,
    execute_kernel,
    execute_papermill,
    worker_kernel,
)
from adcpkit.chain.guards import (
    Writing,
    check_cruise_readable,
    lock_for_run,
    os_reason,
)
from adcpkit.chain.manifest import can_rerun, relative_path, write_text_atomically
from adcpkit.io.inputs import resolve_input

__all__ = ["RunConfig", "RunError", "RunInterrupted", "load_config", "run_chain", "run_batch", "verify_run",
           "check_cruise_readable", "NOTEBOOKS",
           "notebook_dir", "SUMMARY_KEYS", "declared_parameters", "quick_notebook_imports"]

SUMMARY_KEYS = ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg", "n_wt_used", "n_wt_total",
                "check_amplitude", "check_phase_deg")
_DOCS = DOCS
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


@dataclass(frozen=True)
class RunConfig:
    """A validated run configuration (keys: :data:`adcpkit.chain.config.RUN_KEYS`)."""

    cruise: str
    cruise_id: str
    runs_dir: Path
    cell_timeout_s: float = 900.0
    notebooks: tuple[str, ...] = NOTEBOOKS
    parameters: dict = field(default_factory=dict)
    notebook_parameters: dict = field(default_factory=dict)
    notebook_dir: Path = field(default_factory=notebook_dir)
    source: Path | None = None
    overwrite: bool = False
    figure_formats: tuple[str, ...] = ("png",)
    engine: str = "kernel"
    resolved: dict = field(default_factory=dict)

    @property
    def run_dir(self) -> Path:
        return self.runs_dir / self.cruise_id

    def cruise_path(self) -> Path:
        """The cruise file (the sample's file for ``sample:<name>``)."""
        return resolve_input(self.cruise).path

    def to_dict(self, *, relative: bool = False) -> dict:
        """The resolved configuration, as plain JSON-able values.

        Parameters
        ----------
        relative : bool, keyword-only
            Paths relative to the run folder, as ``manifest.json`` records them (so that the
            folder can move): ``cruise`` (unless a sample), ``runs_dir``, ``notebook_dir``
            (None for the package's notebooks) and ``source``; default False: absolute.
        """
        from adcpkit.chain.manifest import relative_path

        def path(p):
            return relative_path(p, self.run_dir) if relative else str(p)

        cruise = self.cruise if self.cruise.startswith("sample:") else path(self.cruise)
        nb_dir = None if relative and _same_folder(self.notebook_dir, notebook_dir()) else path(self.notebook_dir)
        return {"cruise": cruise, "cruise_id": self.cruise_id, "runs_dir": path(self.runs_dir),
                "cell_timeout_s": self.cell_timeout_s, "notebooks": list(self.notebooks),
                "parameters": self.parameters, "notebook_parameters": self.notebook_parameters,
                "notebook_dir": nb_dir, "overwrite": self.overwrite,
                "figure_formats": list(self.figure_formats), "engine": self.engine,
                "source": path(self.source) if self.source else None}


def _read_yaml(source: Path):
    import yaml

    if not source.exists():
        raise RunError(f"configuration file {source} not found")
    if source.is_dir():
        raise RunError(f"{source} is a folder, not a YAML configuration file")
    try:
        text = source.read_bytes()
    except OSError as err:
        raise RunError(f"cannot read the configuration file {source}: {err.strerror}") from None
    if not text.strip():
        raise RunError(f"{source} is empty: a configuration needs at least 'cruise' "
                       "(see docs/configuration.md)")
    if b"\0" in text[:4096]:
        raise RunError(f"{source} is not a YAML configuration file (binary content)")
    try:
        return yaml.safe_load(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise RunError(f"{source} is not a YAML configuration file (not UTF-8 text)") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        what = getattr(err, "problem", None) or " ".join(str(err).split())
        raise RunError(f"{source}: not valid YAML ({what}{where}); a run configuration is "
                       f"'key: value' lines (see {_DOCS})") from None


def _read_config(path_or_dict):
    """(raw mapping, source path or None, base folder of its relative paths) of a configuration
    given as a dict (base: the working folder) or a YAML file (base: the file's folder)."""
    if isinstance(path_or_dict, dict):
        return dict(path_or_dict), None, Path.cwd()
    source = Path(path_or_dict)
    return _read_yaml(source), source, source.resolve().parent


def load_config(path_or_dict, **overrides) -> RunConfig:
    """Read and validate a run configuration as a whole, before anything runs.

    Every problem is collected before the one error is raised: the keys and their values, the
    cruise file (opened and checked against the data model, :func:`adcpkit.check_cruise`: a
    truncated file, a truth file or a PD0 file is refused here, not in a notebook), the
    notebooks (found, in an order where each one's inputs come first) and the parameters of
    every notebook.

    Parameters
    ----------
    path_or_dict : str, path-like or dict
        YAML file, or the same content as a dict. Relative paths in a file are relative to it.
    **overrides
        Keys that replace the file's (e.g. ``overwrite=True`` from the CLI's ``--overwrite``).

    Raises
    ------
    RunError
        One line naming every problem: unknown keys (with a "did you mean"), the key, expected
        type and value found of each bad value, the cruise file, unknown or missing notebooks,
        unknown parameters and bad parameter values.
    """
    raw, source, base = _read_config(path_or_dict)
    if isinstance(raw, dict):
        raw = {**raw, **{k: v for k, v in overrides.items() if v is not None}}
    where = str(source) if source else None
    conf, problems = config_problems(raw)
    if "raw_files" in conf:
        raise RunError(join_problems(problems + [
            "raw_files: a raw-file configuration runs with run_chain or adcpkit run (the pings are "
            "averaged first, prepare_raw_config)"], where))
    cruise = file_id = None
    if "cruise" in conf:
        cruise, file_id, more = cruise_problems(conf["cruise"], base)
        problems += more
    cruise_id = conf.get("cruise_id") or file_id
    if cruise_id is not None and ("/" in cruise_id or cruise_id in (".", "..")):
        problems.append(f"cruise_id: expected a folder name, found {cruise_id!r}")
    nb_dir, notebooks, resolved, more = chain_problems(conf, raw if isinstance(raw, dict) else {}, base)
    problems += more
    if problems:
        raise RunError(join_problems(problems, where))
    return RunConfig(cruise=cruise, cruise_id=cruise_id, runs_dir=path_in(base, conf["runs_dir"]),
                     cell_timeout_s=float(conf["cell_timeout_s"]), notebooks=notebooks,
                     parameters=dict(conf["parameters"]), notebook_parameters=dict(conf["notebook_parameters"]),
                     notebook_dir=nb_dir, source=source, overwrite=conf["overwrite"],
                     figure_formats=tuple(conf["figure_formats"]), engine=conf["engine"],
                     resolved=resolved)


def _inputs(cfg: RunConfig) -> list[dict]:
    """The run's inputs for the manifest, paths relative to the run folder; the samples and the
    package's notebooks with a ``source`` that finds them wherever the folder goes."""
    from adcpkit.chain.manifest import file_record

    here = cfg.run_dir
    sample = cfg.cruise if cfg.cruise.startswith("sample:") else None
    recs = [file_record(cfg.cruise_path(), relative_to=here, role="cruise", source=sample)]
    if cfg.source is not None:
        recs.append(file_record(cfg.source, relative_to=here, role="configuration"))
    packaged = _same_folder(cfg.notebook_dir, notebook_dir())
    recs += [file_record(cfg.notebook_dir / f"{n}.ipynb", relative_to=here, role="notebook",
                         source=f"notebook:{n}" if packaged else None) for n in cfg.notebooks]
    return recs


def _same_folder(a: Path, b: Path) -> bool:
    try:
        return Path(a).resolve() == Path(b).resolve()
    except OSError:
        return False


def _locate_input(source: str) -> Path | None:
    """The file of an input ``source`` in this installation: a package notebook
    (``notebook:<name>``) or a sample (``sample:<name>``)."""
    if source.startswith("notebook:"):
        return notebook_dir() / f"{source.split(':', 1)[1]}.ipynb"
    if source.startswith("sample:"):
        try:
            return resolve_input(source).path
        except (OSError, ValueError):
            return None
    return None


def run_chain(config, *, progress: bool = False, overwrite: bool | None = None,
              engine: str | None = None, report: bool = True, _kernel: ChainKernel | None = None) -> dict:
    """Execute the notebook chain for one cruise; return the run summary.

    Parameters
    ----------
    config : RunConfig, dict or path
        The run configuration.
    progress : bool, keyword-only
        Print each notebook's time (papermill engine: its progress bar).
    overwrite : bool, keyword-only
        Override the configuration's ``overwrite``: move an existing run folder's contents to
        ``previous/<UTC time>/`` instead of refusing.
    engine : {"kernel", "papermill"}, keyword-only
        Override the configuration's ``engine``.
    report : bool, keyword-only
        Write the calibration section (``report/``) of a finished run (default True;
        :func:`verify_run`'s rerun into a temporary folder has no use for it).
    _kernel : internal, keyword-only
        A running kernel to reuse (batch workers keep one for all their cruises).

    Returns
    -------
    dict
        The run summary (``summary.json`` in the run folder, written by the last notebook),
        with the run id, wall time and the notebook times added.
    """
    from dataclasses import replace

    lock = early = None
    try:
        plan = _plan_raw_stage(config, overwrite=overwrite)  # raw_files configurations
        if plan is not None:  # the run folder is locked before the raw stage writes beside it
            lock = lock_for_run(plan.run_dir)
            config = _run_raw_stage(plan, progress=progress)
        if _kernel is None and _engine_of(config, engine) == "kernel":
            # the kernel starts and imports the notebooks' modules (on another CPU) while the
            # configuration and the cruise are checked and the run folder is prepared
            early = ChainKernel(None, base_kernel_env(), warm_up=_warm_up_of(config))
            early.start()
        cfg = config if isinstance(config, RunConfig) else load_config(config)
        if overwrite is not None:
            cfg = replace(cfg, overwrite=overwrite)
        if engine is not None:
            cfg = replace(cfg, engine=engine)
        check_cruise_readable(cfg)
        if lock is not None and lock.path.parent != cfg.run_dir:  # pragma: no cover - the raw stage names it
            lock.release()
            lock = None
        if lock is None:
            lock = lock_for_run(cfg.run_dir)
        if early is not None and cfg.engine != "kernel":  # pragma: no cover - _engine_of read it
            early.close()
            early = None
        return _run_locked(cfg, lock, progress, _kernel or early, report=report, shared=_kernel is not None)
    finally:
        if early is not None:  # closed by the chain already, unless it failed before
            early.close()
        if lock is not None:
            lock.release()


def _warm_up_of(config) -> str | None:
    """The warm-up code of a chain kernel for `config` (:mod:`adcpkit.chain.warm_up`: its
    notebooks' imports); None (the package's chain) when the configuration cannot be read."""
    from adcpkit.chain.warm_up import warm_up_for_config, warm_up_for_run

    if isinstance(config, RunConfig):
        return warm_up_for_run(config)
    try:
        raw, _, base = _read_config(config)
    except (RunError, OSError, ValueError):
        return None
    return warm_up_for_config(raw, base)


def _engine_of(config, engine: str | None) -> str | None:
    """The engine a configuration asks for (``engine`` given, the configuration's, else the
    default "kernel"); None when the configuration cannot be read (:func:`load_config` says why)."""
    if engine is not None:
        return engine
    if isinstance(config, RunConfig):
        return config.engine
    try:
        raw = _read_config(config)[0]
    except RunError:
        return None
    return raw.get("engine", "kernel") if isinstance(raw, dict) else None


def _run_locked(cfg: RunConfig, lock, progress: bool, kernel, *, report: bool = True, shared: bool = False) -> dict:
    """The run proper, with the run folder's lock held."""
    from adcpkit.chain.manifest import finish_manifest, prepare_run_dir, run_id_for, start_manifest, utc_now

    run_dir = cfg.run_dir
    try:
        previous = prepare_run_dir(run_dir, overwrite=cfg.overwrite)
    except ValueError as err:
        raise RunError(str(err)) from None
    except OSError as err:
        raise RunError(f"{cfg.cruise_id}: cannot prepare the run folder {run_dir}: {os_reason(err)}") from None
    started = utc_now()
    run_id = run_id_for(cfg.cruise_id, started)
    with Writing(cfg, "the run folder"):
        (run_dir / "notebooks").mkdir(parents=True, exist_ok=True)
        man = start_manifest(run_dir, run_id=run_id, started=started, inputs=_inputs(cfg),
                             config=cfg.to_dict(relative=True), parameters=cfg.resolved, previous=previous,
                             notes=[lock.note] if lock.note else [])
    if previous is not None and progress:
        print(f"  the folder's earlier outputs moved to {os.path.relpath(previous)}", flush=True)
    t0 = time.perf_counter()
    try:
        with SigintSeen():
            if cfg.engine == "kernel":
                timings = execute_kernel(cfg, run_dir, progress, kernel, shared=shared)
            else:
                timings = execute_papermill(cfg, run_dir, progress)
        summary_path = run_dir / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
        missing = [k for k in SUMMARY_KEYS if k not in summary] if cfg.notebooks == NOTEBOOKS else []
        if missing:
            raise RunError(f"{cfg.cruise_id}: the chain finished but summary.json lacks {missing}")
        summary.update(cruise_id=cfg.cruise_id, run_id=run_id,
                       wall_time_s=round(time.perf_counter() - t0, 2), notebook_time_s=timings)
        summary.pop("run_dir", None)  # the file holds no absolute path: the folder can move
        if isinstance(summary.get("cruise"), str) and not summary["cruise"].startswith("sample:"):
            summary["cruise"] = relative_path(summary["cruise"], run_dir)
        with Writing(cfg, "the end of the chain"):
            write_text_atomically(summary_path, json.dumps(summary, indent=2, sort_keys=True))
            finish_manifest(run_dir, man, status="complete", timings=timings)
    except BaseException as err:
        msg = str(err) if isinstance(err, RunError) else f"{type(err).__name__}: {err}"
        try:
            finish_manifest(run_dir, man, status="interrupted" if isinstance(err, KeyboardInterrupt) else "failed",
                            error=msg)
        except OSError as err2:  # a full disk: the first error is the one to report
            if isinstance(err, RunError):
                raise RunError(f"{msg} (and the manifest could not be completed: {os_reason(err2)})") from None
        raise
    if report and not [k for k in SUMMARY_KEYS if k not in summary]:
        _write_report(run_dir)
    return {**summary, "run_dir": str(run_dir)}


def _write_report(run_dir: Path) -> None:
    """The calibration section (``report/``) of a finished run: a rendering of its outputs,
    written after the manifest (so not among its checksummed outputs; ``adcpkit report`` rewrites
    it). A failure is a warning: the run's results stand."""
    import warnings

    from adcpkit.report.section import ReportWarning, write_report

    try:
        write_report(run_dir)
    except (ValueError, RuntimeError, OSError) as err:
        warnings.warn(f"the run completed but its report was not written: {err}", ReportWarning, stacklevel=3)


def verify_run(run_dir, *, rerun: bool = True, rtol: float = 1e-9, progress: bool = False) -> dict:
    """Recheck a run folder: checksums of its outputs and inputs, then rerun the chain into a
    temporary folder with the recorded configuration and compare the numbers of ``summary.json``.

    Parameters
    ----------
    run_dir : path-like
        A run folder written by :func:`run_chain` (it has ``manifest.json``).
    rerun : bool, keyword-only
        Rerun the chain (False: checksums only).
    rtol : float, keyword-only
        Relative tolerance of the number comparison (dimensionless).
    progress : bool, keyword-only
        Print the rerun's notebook times.

    Returns
    -------
    dict
        ``ok``, ``problems`` (list of str), ``compared`` (key to (recorded, rerun) values),
        ``rerun`` (whether the chain was rerun) and ``interactive`` (a folder written stage by
        stage in JupyterLab: it has no configuration to rerun, so only its checksums are checked).
    """
    import math
    import tempfile

    from adcpkit.chain.manifest import check_manifest, read_manifest

    run_dir = Path(run_dir)
    try:
        man = read_manifest(run_dir)
    except ValueError as err:
        raise RunError(str(err)) from None
    problems = check_manifest(run_dir, man, locate=_locate_input)
    compared = {}
    interactive = man.get("mode") == "interactive"
    if rerun and not problems and not interactive:
        recorded = json.loads((run_dir / "summary.json").read_text())
        conf = _recorded_config(run_dir, man)
        with tempfile.TemporaryDirectory(prefix="adcpkit-verify-") as tmp:
            conf["runs_dir"] = tmp
            # the dict, not load_config(conf): run_chain starts the kernel before it checks it
            again = run_chain(conf, progress=progress, report=False)
            for k in (*SUMMARY_KEYS, "check_amplitude_se", "check_phase_se_deg", "combination_p_value"):
                a, b = recorded.get(k), again.get(k)
                compared[k] = (a, b)
                if isinstance(a, (int, float)) and isinstance(b, (int, float)):
                    same = (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=rtol, abs_tol=1e-12)
                else:
                    same = a == b
                if not same:
                    problems.append(f"{k}: recorded {a!r}, rerun {b!r}")
    return {"ok": not problems, "problems": problems, "compared": compared, "run_id": man.get("run_id"),
            "rerun": bool(rerun and not problems and not interactive), "interactive": interactive}


def _recorded_config(run_dir: Path, man: dict) -> dict:
    """The configuration of a manifest, its paths made absolute again: relative ones are
    relative to the run folder, the cruise is found by the cruise input's record
    (:func:`adcpkit.chain.manifest.input_file`: where the run folder now is), and a null
    ``notebook_dir`` is the package's notebooks."""
    from adcpkit.chain.manifest import input_file

    conf = dict(man["config"])
    for k in ("source", "overwrite", "runs_dir"):
        conf.pop(k, None)
    cruise_rec = next((r for r in man.get("inputs", []) if r.get("role") == "cruise"), None)
    if not str(conf["cruise"]).startswith("sample:"):
        conf["cruise"] = str(input_file(run_dir, cruise_rec, locate=_locate_input) if cruise_rec
                             else run_dir / conf["cruise"])
    if conf.get("notebook_dir") is None:
        conf.pop("notebook_dir", None)
    else:
        conf["notebook_dir"] = str(run_dir / conf["notebook_dir"])
    return conf


def quick_notebook_imports() -> None:
    """Import jsonschema (nbformat's dependency) without building the RFC 3987 grammars.

    jsonschema builds some forty lark parsers for its "iri" format checks when
    ``rfc3987_syntax`` is installed (it is, with jupyterlab), which costs about 2 s of CPU at
    every start of the command line; nbformat's schema has no such formats. The command line
    calls this before the first notebook import; the "iri" format checks of jsonschema are then
    off in that process only.
    """
    import sys

    if "jsonschema" in sys.modules or "rfc3987_syntax" in sys.modules:
        return
    sys.modules["rfc3987_syntax"] = None  # an ImportError for jsonschema's optional import
    try:
        import jsonschema  # noqa: F401
    except ImportError:
        pass
    finally:
        del sys.modules["rfc3987_syntax"]


def _pin_threads() -> None:
    for var in _THREAD_VARS:
        os.environ[var] = "1"


def _run_one(config, reuse_kernel: bool = False) -> dict:
    _pin_threads()
    try:
        kernel = worker_kernel(_warm_up_of(config)) if reuse_kernel else None
        return {"ok": True, **run_chain(config, progress=False, _kernel=kernel)}
    except RunError as err:
        cfg_id = config.cruise_id if isinstance(config, RunConfig) else str(config)
        return {"ok": False, "cruise_id": cfg_id, "error": str(err)}


def run_batch(configs, *, workers: int | None = None, scheduler: str | None = None,
              summary_csv: str | os.PathLike | None = None, overwrite: bool | None = None):
    """Run many cruises; return the cross-cruise summary as a pandas DataFrame.

    Parameters
    ----------
    configs : sequence of RunConfig, dict or path
        One configuration per cruise (all validated before anything runs).
    workers : int, keyword-only
        Worker processes (default: the number of CPUs), BLAS threads pinned to 1; each keeps
        one kernel for all its cruises (``engine: kernel``).
    scheduler : str, keyword-only
        Address of a dask.distributed scheduler (``tcp://host:8786``): run there instead of a
        local process pool (needs the ``dask`` extra).
    summary_csv : path, keyword-only
        Where to write the table (default: beside the first run folder, ``batch_summary.csv``).
    overwrite : bool, keyword-only
        Override every configuration's ``overwrite``.
    """
    from dataclasses import replace

    import pandas as pd

    cfgs, problems = [], []
    for c in configs:
        try:
            cfgs.append(c if isinstance(c, RunConfig) else load_config(c))
        except RunError as err:
            problems.append(str(err))
    if problems:
        raise RunError(" | ".join(problems))
    if overwrite is not None:
        cfgs = [replace(c, overwrite=overwrite) for c in cfgs]
    ids = [str(c.run_dir) for c in cfgs]
    if len(set(ids)) != len(ids):
        dup = sorted({Path(i).name for i in ids if ids.count(i) > 1})
        raise RunError(f"duplicate cruise_id(s) in the batch: {dup} (set cruise_id in the configurations)")
    # refuse before any cruise runs, rather than cruise by cruise
    used = [c.run_dir for c in cfgs if not c.overwrite and not can_rerun(c.run_dir)]
    if used:
        raise RunError(f"run folder(s) {', '.join(map(str, used))} already hold outputs; give "
                       "--overwrite to move them to previous/<UTC time>/")
    for c in cfgs:  # every cruise file read whole before any run folder is touched
        check_cruise_readable(c)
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
            # each worker keeps one kernel for all its cruises (the namespace reset between
            # notebooks), which saves a kernel start and the imports per cruise
            rows = list(pool.map(partial(_run_one, reuse_kernel=True), cfgs))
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
RAW_KEYS = tuple(RAW_CONFIG_KEYS)


def prepare_raw_config(config, *, progress: bool = False, overwrite: bool | None = None):
    """Run the raw-file stage of a configuration that has ``raw_files``; return the ordinary
    configuration (a dict with ``cruise`` set to the averaged cruise file). Other
    configurations are returned unchanged.

    The rest of the configuration is validated first (as :func:`load_config` does), and an
    existing run folder is refused before any raw file is read unless ``overwrite`` is set. The
    raw stage writes into ``<runs_dir>/<cruise_id>.pings/`` (``data/cruise_pings.nc`` and the
    executed ``notebooks/00_pings_to_ensembles.ipynb``), beside the run folder, never into it:
    the run folder's own rule (refuse or move aside, never mix) applies unchanged, and the
    averaged cruise enters the run's manifest as its input with its sha256. :func:`run_chain`
    takes the run folder's lock before this stage, so two runs of one raw configuration never
    write the stage folder together.

    Parameters
    ----------
    config : RunConfig, dict or path
        The run configuration (YAML file or dict).
    progress : bool, keyword-only
        Show papermill's progress bar.
    overwrite : bool, keyword-only
        Override the configuration's ``overwrite``.

    Returns
    -------
    RunConfig, dict or path
        `config` itself, or the dict without the raw keys and with ``cruise``.

    Raises
    ------
    RunError
        Both ``cruise`` and ``raw_files``; a bad configuration; an existing run folder without
        ``overwrite``; raw files not found; the notebook failed.
    """
    plan = _plan_raw_stage(config, overwrite=overwrite)
    if plan is None:
        return config
    return _run_raw_stage(plan, progress=progress)


@dataclass(frozen=True)
class _RawStage:
    """A validated raw-file stage: the ordinary configuration it becomes, its files and folders."""

    raw: dict
    conf: dict
    files: list
    runs_dir: Path
    nb_dir: Path
    cruise_id: str
    where: str

    @property
    def run_dir(self) -> Path:
        return self.runs_dir / self.cruise_id


def _plan_raw_stage(config, *, overwrite: bool | None = None) -> _RawStage | None:
    """The raw-file stage of a configuration with ``raw_files``, validated (None for other
    configurations): see :func:`prepare_raw_config`."""
    if isinstance(config, RunConfig):
        return None
    raw, source, base = _read_config(config)  # the same one-line errors as load_config
    if not isinstance(raw, dict):
        return None  # load_config reports it
    if "raw_files" not in raw and "raw_parameters" not in raw:
        return None
    where = f"{source}: " if source else ""
    if overwrite is not None:
        raw["overwrite"] = bool(overwrite)
    # the whole configuration (raw keys, the chain's notebooks and their parameters) before any
    # raw file is read
    conf, problems = config_problems(raw)
    problems += chain_problems(conf, raw, base)[3]
    if problems:
        raise RunError(join_problems(problems, str(source) if source else None))
    raw.pop("raw_files")
    raw.pop("raw_parameters", None)
    try:
        files = list(resolve_input(conf["raw_files"], kind="raw", base=base).files)
    except FileNotFoundError as err:
        raise RunError(f"{where}raw_files: {err}") from None
    cruise_id = str(raw.get("cruise_id") or files[0].stem.split("_")[0])
    runs_dir = path_in(base, conf["runs_dir"])
    nb_dir = path_in(base, raw["notebook_dir"] if "notebook_dir" in raw else notebook_dir())
    run_dir = runs_dir / cruise_id
    if not conf.get("overwrite") and not can_rerun(run_dir):
        raise RunError(f"run folder {run_dir} already holds outputs; give --overwrite (overwrite: true) "
                       "to move them to previous/<UTC time>/ and run again")
    return _RawStage(raw, conf, files, runs_dir, nb_dir, cruise_id, where)


def _run_raw_stage(plan: _RawStage, *, progress: bool = False) -> dict:
    """Run notebook 00 of a planned raw stage; return the ordinary configuration."""
    conf, raw = plan.conf, dict(plan.raw)
    out = _run_raw_notebook(plan.files, conf["raw_parameters"], plan.runs_dir / f"{plan.cruise_id}.pings",
                            plan.nb_dir, timeout=float(conf.get("cell_timeout_s", 900.0)), progress=progress,
                            where=plan.where, cruise_id=plan.cruise_id)
    raw.update(cruise=str(out), cruise_id=plan.cruise_id, runs_dir=str(plan.runs_dir), notebook_dir=str(plan.nb_dir))
    return raw


def _run_raw_notebook(files: list[Path], params: dict, stage_dir: Path, nb_dir: Path, *, timeout: float,
                      progress: bool, where: str, cruise_id: str) -> Path:
    """Execute notebook 00 (papermill) on the raw `files` into `stage_dir`; return the averaged
    cruise file ``<stage_dir>/data/cruise_pings.nc``."""
    import papermill as pm

    (stage_dir / "notebooks").mkdir(parents=True, exist_ok=True)
    (stage_dir / "data").mkdir(parents=True, exist_ok=True)
    out = stage_dir / "data" / "cruise_pings.nc"
    declared = set(declared_parameters(nb_dir / f"{RAW_NOTEBOOK}.ipynb"))
    extra = sorted(set(params) - declared)
    if extra:  # a notebook folder of the user's own, whose notebook 00 takes other parameters
        takes = [k for k in declared if k not in RAW_RUNNER_SET]
        raise RunError(f"{where}raw_parameters: {nb_dir / RAW_NOTEBOOK}.ipynb has no parameter(s) "
                       f"{', '.join(f'{k!r}{suggest(k, takes)}' for k in extra)}; it takes {', '.join(takes)}")
    params = dict(params)
    params.update(raw=[str(p) for p in files], out=str(out), overwrite=True, progress=False)
    params.setdefault("quick_calibration", False)
    dst = stage_dir / "notebooks" / f"{RAW_NOTEBOOK}.ipynb"
    try:
        pm.execute_notebook(str(nb_dir / f"{RAW_NOTEBOOK}.ipynb"), str(dst), parameters=params,
                            execution_timeout=timeout, progress_bar=progress, cwd=str(stage_dir),
                            kernel_name="python3")
    except pm.PapermillExecutionError as err:
        reason = f"{err.ename}: {str(err.evalue).splitlines()[0] if err.evalue else ''}".strip()
        raise RunError(f"{cruise_id}: notebook {RAW_NOTEBOOK} failed in cell {err.exec_count} "
                       f"({reason}); executed notebook kept at {dst}") from None
    return out
