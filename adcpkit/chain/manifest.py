"""Provenance of a run folder: ``manifest.json``, the incomplete marker, checksums.

A run (:func:`adcpkit.chain.runner.run_chain`) writes ``manifest.json`` into its run folder when it
starts (``status: "incomplete"``, with an ``INCOMPLETE`` marker file beside it) and completes it
when the chain has finished (``status: "complete"``, the marker removed). The manifest holds:

- ``run_id`` (``<cruise_id>-<UTC start, yyyymmddThhmmssZ>``), ``status``, ``started_utc``,
  ``ended_utc``;
- ``versions``: Python, adcpkit and its dependencies;
- ``inputs``: the cruise file, the configuration file and the notebooks, each with its path
  relative to the run folder, size and sha256 (and a ``source`` such as ``sample:modern`` for
  files of the package, found again wherever the folder is moved);
- ``config`` and ``parameters``: the full resolved configuration and every notebook's
  parameters (defaults included);
- ``outputs``: every file the run wrote (relative path, size, sha256).

**One writer.** A run holds a lock on its run folder from before it touches the folder until it
has finished (:func:`lock_run_dir`): the file ``LOCK`` in the folder, locked with ``flock`` and
holding the holder's PID, host, start time and run id. A second run on the same folder is
refused with one line naming the holder (:class:`RunFolderBusyError`); so is a notebook stage
writing into the folder from another process (:func:`check_run_folder_free`), while the run's
own kernels (children of the run's process) write freely. A lock left by a run whose process
died (killed, a crash of the machine) holds no ``flock``: the next run breaks it and says so
(a :class:`~adcpkit.exceptions.RunFolderWarning` and the manifest's ``notes``). ``manifest.json``
and ``summary.json`` are written to a temporary file beside them and renamed
(:func:`write_text_atomically`): a reader sees the old file or the new one, never half of one.

A folder written from JupyterLab, a stage at a time (:func:`record_stage`, called by every
stage of :mod:`adcpkit.chain.workbench`), gets a manifest too: ``mode: "interactive"``, ``status:
"interactive"``, and a ``stages`` list (stage, UTC time, parameters, the notebook when
JupyterLab names it) beside the same ``inputs``, ``versions`` and ``outputs``. A stage rerun by
hand in a folder of a finished :func:`~adcpkit.chain.runner.run_chain` run is recorded the same way
and turns its status to ``"modified"``: its numbers are no longer those of the recorded
configuration.

:func:`check_manifest` rechecks the checksums (``adcpkit verify RUN_DIR`` also reruns the
chain and compares the numbers). Standard library only.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import platform
import shutil
import socket
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

try:  # POSIX; elsewhere the lock is the file alone, its holder checked by PID
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None

__all__ = ["MANIFEST", "INCOMPLETE", "LOCK", "RunFolderError", "RunFolderBusyError", "RunLock", "lock_run_dir",
           "check_run_folder_free", "write_text_atomically", "sha256", "file_record", "versions", "utc_now", "run_id_for",
           "prepare_run_dir", "start_manifest", "finish_manifest", "read_manifest", "check_manifest",
           "output_records", "run_id_of", "record_stage", "can_rerun", "relative_path", "input_file"]

MANIFEST = "manifest.json"
INCOMPLETE = "INCOMPLETE"
LOCK = "LOCK"
_PACKAGES = ("numpy", "scipy", "pandas", "xarray", "netCDF4", "matplotlib", "PyYAML", "nbclient",
             "nbformat", "ipykernel", "jupyter_client", "papermill")


class RunFolderError(ValueError):
    """A run folder cannot be used as asked (exists, is not a run folder, ...)."""


class RunFolderBusyError(RunFolderError):
    """Another run (or another process) is writing the run folder."""


def write_text_atomically(path: str | Path, text: str) -> Path:
    """Write `text` to a temporary file beside `path` and rename it to `path`: a reader sees the
    old content or the new, never part of it, and two writers never mix their bytes. The
    temporary file is removed if the write fails (a full disk: the OSError names `path`)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as err:
        raise OSError(err.errno, err.strerror or str(err), str(path)) from err
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


# ---------------------------------------------------------------------------------------------
# the lock of a run folder


def _holder_text(info: dict) -> str:
    """``PID 1234 on host x, started 2025-01-01T10:00:00Z (run c1-20250101T100000Z)``."""
    run = f" (run {info['run_id']})" if info.get("run_id") else ""
    return (f"PID {info.get('pid', '?')} on {info.get('host', '?')}, started {info.get('started_utc', '?')}"
            f"{run}")


def _read_holder(path: Path, *, wait_s: float = 0.0) -> dict:
    """The holder recorded in a lock file ({} when empty or unreadable); waits up to `wait_s`
    for a holder that has locked the file but not yet written it."""
    deadline = time.monotonic() + wait_s
    while True:
        try:
            info = json.loads(path.read_text() or "{}")
            if not isinstance(info, dict):
                info = {}
        except (OSError, ValueError):
            info = {}
        if info or time.monotonic() >= deadline:
            return info
        time.sleep(0.05)


def _pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except (OSError, ValueError, TypeError):
        return False
    return True


@dataclass
class RunLock:
    """A held lock on a run folder (:func:`lock_run_dir`); `note`: the stale lock it broke, if
    any. Release it with :meth:`release` (or use it as a context manager)."""

    path: Path
    fd: int | None
    info: dict
    note: str | None = None

    def release(self) -> None:
        """Remove the lock file and let go of it (idempotent)."""
        if self.fd is None:
            return
        try:
            if _read_holder(self.path).get("token") == self.info["token"]:
                self.path.unlink(missing_ok=True)
        finally:
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def lock_run_dir(run_dir: str | Path, *, run_id: str | None = None, started: str | None = None) -> RunLock:
    """Take the lock of `run_dir` (created if missing) for a run; return it.

    Raises
    ------
    RunFolderBusyError
        Another live process holds it: one line naming the holder (PID, host, start time, run
        id) and what to do.

    Warns
    -----
    RunFolderWarning
        A lock left by a run whose process is gone was broken (the note is also in
        ``RunLock.note``).
    """
    from adcpkit.exceptions import RunFolderWarning

    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / LOCK
    info = {"pid": os.getpid(), "host": socket.gethostname(), "started_utc": started or _iso(utc_now()),
            "run_id": run_id, "token": f"{os.getpid()}-{time.time_ns()}"}
    for _ in range(100):
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            else:  # pragma: no cover - Windows: the holder's PID says whether it lives
                old = _read_holder(path)
                if old and _pid_alive(old.get("pid")) and old.get("pid") != os.getpid():
                    raise BlockingIOError
        except BlockingIOError:
            os.close(fd)
            holder = _read_holder(path, wait_s=2.0)
            raise RunFolderBusyError(
                f"run folder {run_dir} is in use by another run: {_holder_text(holder) if holder else 'a process'} "
                f"holds {path}; wait for it to finish, or give this run another cruise_id or runs_dir") from None
        try:  # the lock is on this inode: is it still the folder's lock file?
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # released and removed by its holder meanwhile: take the new one
            os.close(fd)
            continue
        old = _read_holder(path)
        note = None
        if old:
            note = (f"broke the stale lock of {run_dir}: {_holder_text(old)} did not finish and its "
                    "process is gone (killed?); its outputs are incomplete")
            warnings.warn(note, RunFolderWarning, stacklevel=2)
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        os.fsync(fd)
        return RunLock(path, fd, info, note)
    raise RunFolderBusyError(f"could not take the lock of run folder {run_dir} (it keeps changing hands)")


def check_run_folder_free(run_dir: str | Path) -> None:
    """Refuse (:class:`RunFolderBusyError`) to write into a run folder that a live run of
    another process holds; the run's own process and its kernels (its children) may."""
    path = Path(run_dir) / LOCK
    if not path.is_file():
        return
    holder = _read_holder(path)
    pid = holder.get("pid")
    if not holder or pid in (os.getpid(), os.getppid()):
        return
    if holder.get("host") == socket.gethostname() and not _pid_alive(pid):
        return  # stale: the next run breaks it
    raise RunFolderBusyError(f"run folder {Path(run_dir)} is being written by another run: {_holder_text(holder)}; "
                             "wait for it to finish, or write this stage into another run folder")


def sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def relative_path(path: str | Path, run_dir: str | Path) -> str:
    """`path` relative to the run folder `run_dir` (``../../cruises/km1001.nc``), so that a run
    folder moved with what it read still finds it; a path on another drive stays absolute."""
    try:
        return os.path.relpath(os.path.abspath(path), os.path.abspath(run_dir))
    except ValueError:  # Windows: another drive
        return os.path.abspath(path)


def file_record(path: str | Path, *, relative_to: Path | None = None, role: str | None = None,
                source: str | None = None) -> dict:
    """``{"path", "size", "sha256"}`` of a file (`role`: what it is, e.g. ``"cruise"``).

    Parameters
    ----------
    path : str or path-like
        The file.
    relative_to : path-like, keyword-only
        The run folder: ``path`` is recorded relative to it (with ``..`` for a file outside
        it); default: the absolute path.
    role : str, keyword-only
        What the file is ("cruise", "configuration", "notebook").
    source : str, keyword-only
        How to find the file again wherever the run folder is (``sample:modern``,
        ``notebook:01_load_and_heading`` for the package's notebooks); :func:`check_manifest`
        uses it when the path does not lead to the file.
    """
    p = Path(path)
    rec = {"path": relative_path(p, relative_to) if relative_to else str(p.resolve()),
           "size": p.stat().st_size, "sha256": sha256(p)}
    if role:
        rec = {"role": role, **rec}
    if source:
        rec["source"] = source
    return rec


def versions() -> dict:
    """Python, platform, adcpkit and dependency versions (None: not installed)."""
    from adcpkit._version import __version__

    out = {"python": sys.version.split()[0], "platform": platform.platform(), "adcpkit": __version__}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def utc_now() -> _dt.datetime:
    return _dt.datetime.now(_dt.UTC)


def _iso(t: _dt.datetime) -> str:
    return t.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def run_id_for(cruise_id: str, started: _dt.datetime) -> str:
    """``<cruise_id>-<yyyymmddThhmmssZ>``."""
    return f"{cruise_id}-{started.strftime('%Y%m%dT%H%M%SZ')}"


def _unfinished_status(run_dir: Path) -> str | None:
    """The status of an unfinished run in `run_dir` (it has the ``INCOMPLETE`` marker):
    "failed" or "interrupted" (the run ended), "incomplete" (still running, or killed without
    a word), or None for a folder without the marker."""
    if not (run_dir / INCOMPLETE).exists():
        return None
    try:
        status = json.loads((run_dir / MANIFEST).read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        status = None
    return status if status in ("failed", "interrupted") else "incomplete"


def prepare_run_dir(run_dir: Path, *, overwrite: bool) -> Path | None:
    """Make `run_dir` ready for a new run; return where previous outputs went (or None).

    An empty or missing folder is used as it is. A folder holding a run that failed or was
    interrupted (the ``INCOMPLETE`` marker, manifest status "failed" or "interrupted") is the
    user's to rerun: its contents move to ``previous/<UTC time>/`` without `overwrite`. Any
    other folder with outputs (a finished run, a run still going or killed, other files) is
    refused unless `overwrite`; with it, everything except ``previous/`` (and the run's own
    ``LOCK``) moves to
    ``previous/<UTC time>/``, so new outputs never sit beside an older run's.
    """
    run_dir = Path(run_dir)
    for p in (run_dir, *run_dir.parents):
        if p.exists() and not p.is_dir():
            raise RunFolderError(f"run folder {run_dir}: {p} exists and is not a folder")
    entries = [p for p in run_dir.iterdir() if p.name not in ("previous", LOCK)] if run_dir.exists() else []
    if not entries:
        run_dir.mkdir(parents=True, exist_ok=True)
        return None
    unfinished = _unfinished_status(run_dir)
    if not overwrite and unfinished not in ("failed", "interrupted"):
        if unfinished == "incomplete":
            state = (" (a run that has not finished: if it is still going, wait for it; if it was "
                     "killed, give --overwrite)")
        elif (run_dir / "summary.json").exists():
            state = " (a finished run)"
        else:
            state = ""
        raise RunFolderError(f"run folder {run_dir} already holds outputs{state}; give --overwrite "
                             f"(overwrite: true in the configuration) to move them to "
                             f"{run_dir / 'previous'}/<UTC time>/, or choose another runs_dir or cruise_id")
    dest = run_dir / "previous" / utc_now().strftime("%Y%m%dT%H%M%S.%fZ")
    dest.mkdir(parents=True)
    for p in entries:
        shutil.move(str(p), str(dest / p.name))
    return dest


def can_rerun(run_dir: str | Path) -> bool:
    """True when a new run may use `run_dir` without ``overwrite``: missing, empty (but for
    ``previous/`` and a ``LOCK``), or holding a failed or interrupted run (:func:`prepare_run_dir`)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir() or not any(p.name not in ("previous", LOCK) for p in run_dir.iterdir()):
        return True
    return _unfinished_status(run_dir) in ("failed", "interrupted")


def start_manifest(run_dir: Path, *, run_id: str, started: _dt.datetime, inputs: list[dict],
                   config: dict, parameters: dict, previous: Path | None = None,
                   notes: list[str] | None = None) -> dict:
    """Write the ``INCOMPLETE`` marker and ``manifest.json`` with ``status: "incomplete"``
    (`notes`: what the run found on the way, e.g. a stale lock it broke)."""
    run_dir = Path(run_dir)
    write_text_atomically(run_dir / INCOMPLETE,
                          f"run {run_id} started {_iso(started)} and has not completed: the outputs here are "
                          "partial and claim no result (see manifest.json)\n")
    man = {"run_id": run_id, "status": "incomplete", "started_utc": _iso(started), "ended_utc": None,
           "versions": versions(), "inputs": inputs, "config": config, "parameters": parameters,
           "previous_outputs": relative_path(previous, run_dir) if previous else None,
           "notes": list(notes or []), "outputs": []}
    _write(run_dir, man)
    return man


def output_records(run_dir: Path) -> list[dict]:
    """Records of every file in the run folder except the manifest, the marker and previous/."""
    run_dir = Path(run_dir)
    files = sorted(p for p in run_dir.rglob("*") if p.is_file()
                   and p.relative_to(run_dir).parts[0] not in ("previous", MANIFEST, INCOMPLETE, LOCK)
                   and not p.name.endswith(".part"))
    return [file_record(p, relative_to=run_dir) for p in files]


def finish_manifest(run_dir: Path, man: dict, *, status: str, error: str | None = None,
                    timings: dict | None = None) -> dict:
    """Complete the manifest: end time, status, outputs with their sha256; remove the marker on
    success. A failed run keeps the marker and loses ``summary.json`` (it would claim a result)."""
    run_dir = Path(run_dir)
    if status != "complete":
        summary = run_dir / "summary.json"
        if summary.exists():
            summary.unlink()
    man = dict(man, status=status, ended_utc=_iso(utc_now()), error=error, notebook_time_s=timings or {},
               outputs=output_records(run_dir))
    _write(run_dir, man)
    if status == "complete":
        (run_dir / INCOMPLETE).unlink(missing_ok=True)
    else:
        write_text_atomically(run_dir / INCOMPLETE, f"run {man['run_id']} {status}: {error}\n")
    return man


def _write(run_dir: Path, man: dict) -> None:
    write_text_atomically(run_dir / MANIFEST, json.dumps(man, indent=1, default=str))


def read_manifest(run_dir: str | Path) -> dict:
    """The manifest of a run folder; :class:`RunFolderError` when there is none."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunFolderError(f"{run_dir} is not a folder (give a run folder such as runs/p10sim)")
    path = run_dir / MANIFEST
    if not path.is_file():
        raise RunFolderError(f"{run_dir} has no {MANIFEST}: not a run folder written by adcpkit run")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise RunFolderError(f"{path} is not valid JSON ({err})") from None


def run_id_of(run_dir: str | Path) -> str | None:
    """The run id recorded in a run folder's manifest, or None."""
    try:
        return json.loads((Path(run_dir) / MANIFEST).read_text()).get("run_id")
    except (OSError, ValueError):
        return None


def _sample_source(source: str) -> Path | None:
    """The file of a ``sample:<name>`` source in this installation (None: not a sample)."""
    if not str(source).startswith("sample:"):
        return None
    from adcpkit.io.inputs import resolve_input

    try:
        return resolve_input(source).path
    except (OSError, ValueError):
        return None


def input_file(run_dir: str | Path, rec: dict, *, locate=None) -> Path:
    """Where an input of the manifest is now: its ``path`` (relative to the run folder, or an
    absolute one of an older manifest); when that is not a file, where its ``source`` leads
    (`locate(source)`, then a ``sample:`` of this installation)."""
    p = Path(run_dir) / rec["path"]
    if p.is_file() or not rec.get("source"):
        return p
    for find in (locate, _sample_source):
        found = find(rec["source"]) if find is not None else None
        if found is not None and Path(found).is_file():
            return Path(found)
    return p


def check_manifest(run_dir: str | Path, man: dict | None = None, *, locate=None) -> list[str]:
    """Recheck the sha256 of every output and input; return the problems (empty: all match).

    Parameters
    ----------
    run_dir : str or path-like
        The run folder.
    man : dict, optional
        Its manifest (default: read from the folder).
    locate : callable, keyword-only
        ``locate(source) -> path or None`` for the ``source`` of an input whose path does not
        lead to it (:func:`input_file`; the runner finds the package's notebooks with it).
    """
    run_dir = Path(run_dir)
    man = man or read_manifest(run_dir)
    problems = []
    if man.get("status") == "modified":
        done = ", ".join(sorted({r["stage"] for r in man.get("stages", [])}))
        problems.append(f"the run was modified by hand after it finished (stages rerun: {done}); "
                        "its outputs are not those of its configuration")
    elif man.get("status") not in ("complete", "interactive"):
        problems.append(f"the run is marked {man.get('status')!r}, not complete")
    for rec in man.get("outputs", []):
        p = run_dir / rec["path"]
        if not p.is_file():
            problems.append(f"output {rec['path']} is missing")
        elif sha256(p) != rec["sha256"]:
            problems.append(f"output {rec['path']} changed since the run (sha256 differs)")
    for rec in man.get("inputs", []):
        p = input_file(run_dir, rec, locate=locate)
        where = "" if Path(rec["path"]).is_absolute() else " (relative to the run folder)"
        if not p.is_file():
            problems.append(f"input {rec['path']}{where} is missing")
        elif sha256(p) != rec["sha256"]:
            problems.append(f"input {rec['path']}{where} changed since the run (sha256 differs)")
    return problems


def _relative_record(rec: dict, run_dir: Path) -> dict:
    """An input record with its path relative to the run folder, and the ``sample:`` source of
    a sample cruise (found again wherever the folder is)."""
    if not Path(rec["path"]).is_absolute():
        return rec
    out = dict(rec, path=relative_path(rec["path"], run_dir))
    if "source" not in out:
        from adcpkit.io.sample import SAMPLES, sample_path

        for name in SAMPLES:
            try:
                if Path(sample_path(name)).resolve() == Path(rec["path"]).resolve():
                    out["source"] = f"sample:{name}"
            except OSError:
                continue
    return out


def record_stage(run_dir: str | Path, stage: str, *, parameters: dict | None = None,
                 inputs: list[dict] | None = None, cruise_id: str | None = None) -> dict | None:
    """Record a stage run outside :func:`adcpkit.chain.runner.run_chain` in ``manifest.json``.

    Without a manifest, one is started (``mode: "interactive"``, run id
    ``<cruise_id>-<UTC>-interactive``); an interactive one gains the stage; a finished run's
    becomes ``status: "modified"``. The outputs are rechecksummed every time, so
    ``adcpkit verify --no-rerun`` checks the folder as it now is. While a run of
    :func:`~adcpkit.chain.runner.run_chain` is in progress (``status: "incomplete"``) the runner owns
    the manifest and nothing is written. Returns the manifest written, or None.

    Parameters
    ----------
    run_dir : str or path-like
        The run folder.
    stage : str
        Stage (notebook) name, e.g. ``"03_water_track"``.
    parameters : dict, keyword-only
        The stage's parameters as given.
    inputs : list of dict, keyword-only
        :func:`file_record` of the stage's input files (e.g. the cruise of stage 1).
    cruise_id : str, keyword-only
        For the run id of a new manifest (default: the folder name).
    """
    import os

    run_dir = Path(run_dir)
    path = run_dir / MANIFEST
    now = utc_now()
    if path.is_file():
        try:
            man = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            man = None  # a damaged manifest is replaced, not trusted
        if man is not None and man.get("status") == "incomplete":
            return None
    else:
        man = None
    if man is None:
        man = {"run_id": f"{cruise_id or run_dir.name}-{now.strftime('%Y%m%dT%H%M%SZ')}-interactive",
               "mode": "interactive", "status": "interactive", "started_utc": _iso(now),
               "ended_utc": None, "versions": versions(), "inputs": [], "stages": [], "outputs": []}
    elif man.get("mode") != "interactive":
        man["status"] = "modified"
    rec = {"stage": stage, "utc": _iso(now), "parameters": parameters or {}}
    notebook = os.environ.get("JPY_SESSION_NAME")  # set by jupyter-server for a notebook's kernel
    if notebook:
        rec["notebook"] = notebook
    man.setdefault("stages", []).append(rec)
    known = {r["path"] for r in man.get("inputs", [])}
    new = [_relative_record(r, run_dir) for r in inputs or []]
    man["inputs"] = man.get("inputs", []) + [r for r in new if r["path"] not in known]
    man["ended_utc"] = _iso(now)
    man["outputs"] = output_records(run_dir)
    _write(run_dir, man)
    return man
