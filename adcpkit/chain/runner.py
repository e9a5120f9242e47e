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
with :class:`RunError`; the CLI prints a one-line reason and exits non-zero). The default
engine (``engine: kernel``) runs the whole chain in one kernel with the namespace reset between
notebooks, which saves a kernel start and the imports per notebook (and a batch worker keeps its
kernel for all its cruises); ``engine: papermill`` runs one papermill kernel per notebook.

The run folder never mixes runs: an existing one is refused unless ``overwrite`` is set, and
then its contents move to ``previous/<UTC time>/``. While a run is going, the folder holds an
``INCOMPLETE`` marker and ``manifest.json`` says ``"status": "incomplete"``; a failed run keeps
the marker and has no ``summary.json`` (see :mod:`adcpkit.chain.manifest`).

A raw-file configuration (``raw_files`` instead of ``cruise``, optional ``raw_parameters``)
starts the chain from raw pings: :func:`prepare_raw_config` first runs the notebook
``00_pings_to_ensembles`` into ``<runs_dir>/<cruise_id>.pings/`` (the averaged cruise
``data/cruise_pings.nc`` and the executed notebook), and that file becomes the run's ``cruise``.
"""

from __future__ import annotations

import ast
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from adcpkit.chain.config import (
    NOTEBOOKS,
    RAW_CONFIG_KEYS,
    RAW_NOTEBOOK,
    ConfigError,
    check_chain_parameters,
    validate_config,
)
from adcpkit.io.inputs import cruise_id_of, resolve_input
from adcpkit.io.sniff import is_netcdf

__all__ = ["RunConfig", "RunError", "load_config", "run_chain", "run_batch", "verify_run", "NOTEBOOKS",
           "notebook_dir", "SUMMARY_KEYS", "declared_parameters", "quick_notebook_imports"]

SUMMARY_KEYS = ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg", "n_wt_used", "n_wt_total",
                "check_amplitude", "check_phase_deg")
_DOCS = "docs/configuration.md"
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")


class RunError(RuntimeError):
    """A run could not complete; ``str(err)`` is a one-line reason."""


def notebook_dir() -> Path:
    """Folder of the notebooks: ``$ADCPKIT_NOTEBOOK_DIR``, the checkout's ``notebooks/``, or the
    copy installed with the package."""
    env = os.environ.get("ADCPKIT_NOTEBOOK_DIR")
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parents[2] / "notebooks"
    if checkout.is_dir():
        return checkout
    from adcpkit.io.sample import installed_data_dir

    return installed_data_dir("adcpkit._notebooks")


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

    def to_dict(self) -> dict:
        """The resolved configuration, as plain JSON-able values."""
        return {"cruise": self.cruise, "cruise_id": self.cruise_id, "runs_dir": str(self.runs_dir),
                "cell_timeout_s": self.cell_timeout_s, "notebooks": list(self.notebooks),
                "parameters": self.parameters, "notebook_parameters": self.notebook_parameters,
                "notebook_dir": str(self.notebook_dir), "overwrite": self.overwrite,
                "figure_formats": list(self.figure_formats), "engine": self.engine,
                "source": str(self.source) if self.source else None}


def declared_parameters(nb_path: Path) -> dict:
    """Parameter names and default values of a notebook's ``parameters`` cell (its literal
    assignments), read without a kernel."""
    nb = json.loads(Path(nb_path).read_text())
    for cell in nb.get("cells", []):
        if cell.get("cell_type") == "code" and "parameters" in cell.get("metadata", {}).get("tags", []):
            src = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
            out = {}
            for node in ast.parse(src).body:
                if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
                    try:
                        out[node.targets[0].id] = ast.literal_eval(node.value)
                    except ValueError:
                        out[node.targets[0].id] = None
            return out
    return {}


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

    Parameters
    ----------
    path_or_dict : str, path-like or dict
        YAML file, or the same content as a dict. Relative paths in a file are relative to it.
    **overrides
        Keys that replace the file's (e.g. ``overwrite=True`` from the CLI's ``--overwrite``).

    Raises
    ------
    RunError
        One line naming every problem: unknown keys, the key, expected type and value found of
        each bad value, missing files, unknown notebooks and parameters, bad parameter values.
    """
    raw, source, base = _read_config(path_or_dict)
    if isinstance(raw, dict):
        raw = {**raw, **{k: v for k, v in overrides.items() if v is not None}}
    try:
        conf = validate_config(raw, source=str(source) if source else None)
    except ConfigError as err:
        raise RunError(str(err)) from None
    where = f"{source}: " if source else ""
    cruise = _checked_cruise(conf["cruise"], base, where)
    if conf.get("cruise_id"):
        cruise_id = conf["cruise_id"]
    else:
        try:
            cruise_id = cruise_id_of(cruise)
        except (OSError, ValueError) as err:
            raise RunError(f"{where}cruise: cannot read {cruise} as a netCDF cruise file "
                           f"({' '.join(str(err).split())})") from None
    if "/" in cruise_id or cruise_id in (".", ".."):
        raise RunError(f"{where}cruise_id: expected a folder name, found {cruise_id!r}")
    runs_dir = _path_in(base, conf["runs_dir"])
    nb_dir = _path_in(base, conf["notebook_dir"] if "notebook_dir" in conf else notebook_dir())
    notebooks = tuple(conf["notebooks"])
    missing = [n for n in notebooks if not (nb_dir / f"{n}.ipynb").is_file()]
    if missing:
        raise RunError(f"{where}notebooks: {', '.join(map(repr, missing))} not found in {nb_dir} "
                       f"(it has {', '.join(sorted(p.stem for p in nb_dir.glob('*.ipynb')))})")
    declared = {n: declared_parameters(nb_dir / f"{n}.ipynb") for n in notebooks}
    try:
        resolved = check_chain_parameters(notebooks, conf["parameters"], conf["notebook_parameters"],
                                          declared)
    except ConfigError as err:
        raise RunError(f"{where}{err}") from None
    return RunConfig(cruise=cruise, cruise_id=cruise_id, runs_dir=runs_dir,
                     cell_timeout_s=float(conf["cell_timeout_s"]), notebooks=notebooks,
                     parameters=dict(conf["parameters"]), notebook_parameters=dict(conf["notebook_parameters"]),
                     notebook_dir=nb_dir, source=source, overwrite=conf["overwrite"],
                     figure_formats=tuple(conf["figure_formats"]), engine=conf["engine"],
                     resolved=resolved)


def _path_in(base: Path, value) -> Path:
    """A folder of the configuration: ``~`` expanded, relative to `base` unless absolute."""
    path = Path(value).expanduser()
    return path if path.is_absolute() else base / path


def _checked_cruise(cruise: str, base: Path, where: str) -> str:
    """The configuration's cruise as the run records it (:func:`adcpkit.io.inputs.resolve_input`):
    ``sample:<name>`` of a known sample, or the absolute path of an existing netCDF file."""
    try:
        found = resolve_input(cruise, base=base)
    except ValueError as err:  # an unknown sample
        raise RunError(f"{where}cruise: {err}") from None
    except OSError as err:  # a sample file missing from the installation
        raise RunError(f"{where}cruise: cannot read {cruise} as a netCDF cruise file "
                       f"({' '.join(str(err).split())})") from None
    if found.sample is None:
        path = found.path
        if not path.exists():
            raise RunError(f"{where}cruise: file {path} not found")
        if path.is_dir():
            raise RunError(f"{where}cruise: {path} is a folder, not a cruise netCDF file")
        if not is_netcdf(path):
            raise RunError(f"{where}cruise: {path} is not a netCDF cruise file (convert instrument "
                           f"files first, see {_DOCS})")
    return found.source


def _parameters_for(cfg: RunConfig, name: str) -> dict:
    """The values injected into a notebook: what the configuration sets, plus cruise and run_dir."""
    declared = declared_parameters(cfg.notebook_dir / f"{name}.ipynb")
    params = {k: v for k, v in cfg.parameters.items() if k in declared}
    params.update(cfg.notebook_parameters.get(name, {}))
    if "cruise" in declared:
        params["cruise"] = cfg.cruise
    if "run_dir" in declared:
        params["run_dir"] = str(cfg.run_dir)
    return params


# ---------------------------------------------------------------------------------------------
# Engines
# ---------------------------------------------------------------------------------------------

def _inject(nb, params: dict):
    """Papermill's parameter injection: a cell tagged ``injected-parameters`` after the
    ``parameters`` cell (replacing an earlier injected cell)."""
    import nbformat

    lines = ["# Parameters"] + [f"{k} = {v!r}" for k, v in params.items()]
    cell = nbformat.v4.new_code_cell("\n".join(lines) + "\n")
    cell.metadata["tags"] = ["injected-parameters"]
    cells = [c for c in nb.cells if "injected-parameters" not in c.metadata.get("tags", [])]
    idx = next((i + 1 for i, c in enumerate(cells) if "parameters" in c.metadata.get("tags", [])), 0)
    nb.cells = cells[:idx] + [cell] + cells[idx:]
    nb.metadata["papermill"] = {"parameters": params, "engine": "adcpkit-kernel"}
    return nb


def _mark_failure(nb, cell_index: int):
    """Papermill's markers: a note at the top and just before the cell that failed."""
    import nbformat

    top = nbformat.v4.new_markdown_cell(
        '<span style="color:red; font-family:Helvetica Neue, Helvetica, Arial, sans-serif; font-size:2em;">'
        "An Exception was encountered at '<a href=\"#papermill-error-cell\">In [%s]</a>'.</span>"
        % (nb.cells[cell_index].get("execution_count") or ""))
    here = nbformat.v4.new_markdown_cell(
        '<span id="papermill-error-cell" style="color:red; font-family:Helvetica Neue, Helvetica, '
        'Arial, sans-serif; font-size:2em;">Execution using papermill encountered an exception here '
        "and stopped:</span>")
    top.metadata["tags"] = here.metadata["tags"] = ["papermill-error-cell-tag"]
    nb.cells = [top] + nb.cells[:cell_index] + [here] + nb.cells[cell_index:]
    return nb


_RESET = ("get_ipython().run_line_magic('reset', '-f')\n"
          "import os as _os, matplotlib.pyplot as _plt\n"
          "_plt.close('all'); _os.chdir({cwd!r}); _os.environ['ADCPKIT_FIGURE_FORMATS'] = {formats!r}\n"
          "del _os, _plt\n")


class _Kernel:
    """One kernel (nbclient) for a whole chain, or for every chain of a batch worker; the user
    namespace is reset before each notebook but the first. The kernel's own stderr (e.g.
    jupyter_client's "running over TCP without encryption" warning) goes to a log file, not to
    the terminal."""

    def __init__(self, log_path: Path, env: dict):
        self.log_path, self.env = Path(log_path), env
        self.first = None
        self.cwd, self.timeout, self.formats = Path.cwd(), 900.0, "png"

    def start_run(self, cwd: Path, timeout: float, formats: str) -> None:
        """Set the run folder (the kernel's working folder), cell timeout and figure formats."""
        self.cwd, self.timeout, self.formats = Path(cwd), timeout, formats
        self.env = dict(self.env, ADCPKIT_FIGURE_FORMATS=formats)

    def run(self, nb, *, reset: bool):
        import nbformat

        if self.first is not None and reset:
            code = _RESET.format(cwd=str(self.cwd), formats=self.formats)
            self._run(nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)]))
        return self._run(nb)

    def _run(self, nb):
        from nbclient import NotebookClient

        if self.first is None:
            client = NotebookClient(nb, timeout=self.timeout, kernel_name="python3",
                                    resources={"metadata": {"path": str(self.cwd)}})
            self.first = client
            with open(self.log_path, "ab") as log:
                client.execute(cleanup_kc=False, env=self.env, stdout=log, stderr=log)
            return client.nb
        client = NotebookClient(nb, km=self.first.km, timeout=self.timeout, kernel_name="python3",
                                resources={"metadata": {"path": str(self.cwd)}})
        client.kc = self.first.kc
        client.execute(cleanup_kc=False)
        return client.nb

    def close(self):
        if self.first is not None and self.first.km is not None:
            try:
                self.first._cleanup_kernel()
            except Exception:  # noqa: BLE001 - best effort at shutdown
                pass
        self.first = None


_WORKER_KERNEL: _Kernel | None = None


def _worker_kernel() -> _Kernel:
    """The kernel a batch worker process keeps for all its cruises (shut down when the worker
    exits), with its log in the worker's temporary folder."""
    global _WORKER_KERNEL
    if _WORKER_KERNEL is None:
        import tempfile
        from multiprocessing import util

        log = Path(tempfile.mkdtemp(prefix="adcpkit-kernel-")) / "kernel.log"
        _WORKER_KERNEL = _Kernel(log, _base_kernel_env())
        util.Finalize(_WORKER_KERNEL, _WORKER_KERNEL.close, exitpriority=10)
    return _WORKER_KERNEL


def _base_kernel_env() -> dict:
    env = dict(os.environ)
    env.setdefault("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    return env


def _execute_kernel(cfg: RunConfig, run_dir: Path, progress: bool, kernel: _Kernel | None = None) -> dict:
    import nbformat
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError

    timings = {}
    shared = kernel is not None
    if not shared:
        kernel = _Kernel(run_dir / "notebooks" / "kernel.log", _base_kernel_env())
    kernel.start_run(run_dir, cfg.cell_timeout_s, ",".join(cfg.figure_formats))
    ok = False
    try:
        for name in cfg.notebooks:
            _note_current(run_dir, name)
            dst = run_dir / "notebooks" / f"{name}.ipynb"
            nb = _inject(nbformat.read(str(cfg.notebook_dir / f"{name}.ipynb"), as_version=4),
                         _parameters_for(cfg, name))
            t1 = time.perf_counter()
            try:
                kernel.run(nb, reset=True)
            except CellExecutionError as err:
                idx = next((j for j, c in enumerate(nb.cells) if c.cell_type == "code" and any(
                    o.get("output_type") == "error" for o in c.get("outputs", []))), None)
                count = nb.cells[idx].get("execution_count") if idx is not None else "?"
                if idx is not None:
                    _mark_failure(nb, idx)
                nbformat.write(nb, str(dst))
                first = str(err.evalue).strip().splitlines()[0] if err.evalue else ""
                raise RunError(f"{cfg.cruise_id}: notebook {name} failed in cell {count} "
                               f"({err.ename}: {first}); executed notebook kept at {dst}") from None
            except (CellTimeoutError, DeadKernelError, RuntimeError, TimeoutError) as err:
                nbformat.write(nb, str(dst))
                first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
                raise RunError(f"{cfg.cruise_id}: notebook {name} did not complete "
                               f"({type(err).__name__}: {first}); executed notebook kept at {dst}, "
                               f"kernel log {kernel.log_path}") from None
            nbformat.write(nb, str(dst))
            timings[name] = round(time.perf_counter() - t1, 2)
            if progress:
                print(f"  {name}: {timings[name]:.1f} s", flush=True)
        ok = True
    finally:
        if not shared or not ok:  # a failed run never hands its kernel to the next cruise
            kernel.close()
    return timings


def _execute_papermill(cfg: RunConfig, run_dir: Path, progress: bool) -> dict:

    timings = {}
    before = os.environ.get("ADCPKIT_FIGURE_FORMATS")
    os.environ["ADCPKIT_FIGURE_FORMATS"] = ",".join(cfg.figure_formats)
    try:
        _papermill_chain(cfg, run_dir, progress, timings)
    finally:
        if before is None:
            os.environ.pop("ADCPKIT_FIGURE_FORMATS", None)
        else:
            os.environ["ADCPKIT_FIGURE_FORMATS"] = before
    return timings


def _papermill_chain(cfg: RunConfig, run_dir: Path, progress: bool, timings: dict) -> None:
    import papermill as pm

    for name in cfg.notebooks:
        _note_current(run_dir, name)
        src = cfg.notebook_dir / f"{name}.ipynb"
        dst = run_dir / "notebooks" / f"{name}.ipynb"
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


def _note_current(run_dir: Path, name: str) -> None:
    """Record the notebook being run in the incomplete marker (what an interrupted run reached)."""
    marker = run_dir / "INCOMPLETE"
    if marker.exists():
        text = marker.read_text().split("\nrunning notebook ")[0].rstrip("\n")
        marker.write_text(f"{text}\nrunning notebook {name}\n")


def _inputs(cfg: RunConfig) -> list[dict]:
    from adcpkit.chain.manifest import file_record

    recs = [file_record(cfg.cruise_path(), role="cruise")]
    if cfg.source is not None:
        recs.append(file_record(cfg.source, role="configuration"))
    recs += [file_record(cfg.notebook_dir / f"{n}.ipynb", role="notebook") for n in cfg.notebooks]
    return recs


def run_chain(config, *, progress: bool = False, overwrite: bool | None = None,
              engine: str | None = None, _kernel: _Kernel | None = None) -> dict:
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
    _kernel : internal, keyword-only
        A running kernel to reuse (batch workers keep one for all their cruises).

    Returns
    -------
    dict
        The run summary (``summary.json`` in the run folder, written by the last notebook),
        with the run id, wall time and the notebook times added.
    """
    from dataclasses import replace

    from adcpkit.chain.manifest import finish_manifest, prepare_run_dir, run_id_for, start_manifest, utc_now

    config = prepare_raw_config(config, progress=progress, overwrite=overwrite)  # raw_files configs
    cfg = config if isinstance(config, RunConfig) else load_config(config)
    if overwrite is not None:
        cfg = replace(cfg, overwrite=overwrite)
    if engine is not None:
        cfg = replace(cfg, engine=engine)
    run_dir = cfg.run_dir
    try:
        previous = prepare_run_dir(run_dir, overwrite=cfg.overwrite)
    except ValueError as err:
        raise RunError(str(err)) from None
    started = utc_now()
    run_id = run_id_for(cfg.cruise_id, started)
    (run_dir / "notebooks").mkdir(parents=True, exist_ok=True)
    man = start_manifest(run_dir, run_id=run_id, started=started, inputs=_inputs(cfg),
                         config=cfg.to_dict(), parameters=cfg.resolved, previous=previous)
    t0 = time.perf_counter()
    try:
        if cfg.engine == "kernel":
            timings = _execute_kernel(cfg, run_dir, progress, _kernel)
        else:
            timings = _execute_papermill(cfg, run_dir, progress)
        summary_path = run_dir / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
        missing = [k for k in SUMMARY_KEYS if k not in summary] if cfg.notebooks == NOTEBOOKS else []
        if missing:
            raise RunError(f"{cfg.cruise_id}: the chain finished but summary.json lacks {missing}")
    except BaseException as err:
        msg = str(err) if isinstance(err, RunError) else f"{type(err).__name__}: {err}"
        finish_manifest(run_dir, man, status="interrupted" if isinstance(err, KeyboardInterrupt) else "failed",
                        error=msg)
        raise
    summary.update(cruise_id=cfg.cruise_id, run_dir=str(run_dir), run_id=run_id,
                   wall_time_s=round(time.perf_counter() - t0, 2), notebook_time_s=timings)
    summary_path.write_text(json.dumps(summary, indent=2, sort_keys=True))
    finish_manifest(run_dir, man, status="complete", timings=timings)
    if not [k for k in SUMMARY_KEYS if k not in summary]:
        _write_report(run_dir)
    return summary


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
    problems = check_manifest(run_dir, man)
    compared = {}
    interactive = man.get("mode") == "interactive"
    if rerun and not problems and not interactive:
        recorded = json.loads((run_dir / "summary.json").read_text())
        conf = dict(man["config"])
        for k in ("source", "overwrite"):
            conf.pop(k, None)
        with tempfile.TemporaryDirectory(prefix="adcpkit-verify-") as tmp:
            conf["runs_dir"] = tmp
            again = run_chain(load_config(conf), progress=progress)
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
        kernel = _worker_kernel() if reuse_kernel else None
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
    used = [c.run_dir for c in cfgs if not c.overwrite and c.run_dir.is_dir() and any(
        p.name != "previous" for p in c.run_dir.iterdir())]
    if used:
        raise RunError(f"run folder(s) {', '.join(map(str, used))} already hold outputs; give "
                       "--overwrite to move them to previous/<UTC time>/")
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
    averaged cruise enters the run's manifest as its input with its sha256.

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
    if isinstance(config, RunConfig):
        return config
    raw, source, base = _read_config(config)  # the same one-line errors as load_config
    if not isinstance(raw, dict):
        return config  # load_config reports it
    if "raw_files" not in raw and "raw_parameters" not in raw:
        return config
    where = f"{source}: " if source else ""
    if overwrite is not None:
        raw["overwrite"] = bool(overwrite)
    try:  # the whole configuration (raw keys included) before any raw file is read
        conf = validate_config(raw, source=str(source) if source else None)
    except ConfigError as err:
        raise RunError(str(err)) from None
    raw.pop("raw_files")
    raw.pop("raw_parameters", None)
    try:
        files = list(resolve_input(conf["raw_files"], kind="raw", base=base).files)
    except FileNotFoundError as err:
        raise RunError(f"{where}raw_files: {err}") from None
    cruise_id = str(raw.get("cruise_id") or files[0].stem.split("_")[0])
    runs_dir = _path_in(base, conf["runs_dir"])
    nb_dir = _path_in(base, raw["notebook_dir"] if "notebook_dir" in raw else notebook_dir())
    run_dir = runs_dir / cruise_id
    if run_dir.exists() and any(run_dir.iterdir()) and not conf.get("overwrite"):
        raise RunError(f"run folder {run_dir} exists; give --overwrite (overwrite: true) to move its "
                       "contents to previous/ and run again")
    out = _run_raw_notebook(files, conf["raw_parameters"], runs_dir / f"{cruise_id}.pings", nb_dir,
                            timeout=float(conf.get("cell_timeout_s", 900.0)), progress=progress, where=where,
                            cruise_id=cruise_id)
    raw.update(cruise=str(out), cruise_id=cruise_id, runs_dir=str(runs_dir), notebook_dir=str(nb_dir))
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
    extra = set(params) - declared
    if extra:
        raise RunError(f"{where}raw_parameters has unknown name(s) {sorted(extra)}; notebook "
                       f"{RAW_NOTEBOOK} declares {sorted(declared)}")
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
