"""What keeps a run honest about its folder and its failures (issue 20).

- :func:`lock_for_run`: the run folder's lock (:func:`adcpkit.chain.manifest.lock_run_dir`),
  a second run refused with one line naming the holder;
- :func:`check_cruise_readable`: the cruise file read whole before anything is written (a
  truncated netCDF file whose first bytes look right is refused);
- :class:`Writing`: an OSError of the runner's own writes (a full disk, a read-only folder)
  turned into one line that names the file and the notebook the run was at;
- :func:`keep_notebook` and :func:`kernel_log_in`: a failed notebook kept (or said that it could
  not be), and the kernel's log as a file of the run folder that the error line points to.

Every error is a :class:`adcpkit.chain.runner.RunError` (a one-line reason).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["lock_for_run", "check_cruise_readable", "Writing", "os_reason", "keep_notebook", "kernel_log_in"]


def _run_error(message: str):
    from adcpkit.chain.engines import RunError  # the engines import this module

    return RunError(message)


def lock_for_run(run_dir: Path):
    """Take the lock of `run_dir` for a run (:func:`adcpkit.chain.manifest.lock_run_dir`).

    Parameters
    ----------
    run_dir : pathlib.Path
        The run folder (created if missing).

    Returns
    -------
    adcpkit.chain.manifest.RunLock
        The held lock (release it when the run ends).

    Raises
    ------
    RunError
        Another run holds the folder (the line names its PID, host, start time and run id), or
        the lock cannot be made.
    """
    from adcpkit.chain.manifest import RunFolderError, lock_run_dir

    try:
        return lock_run_dir(run_dir)
    except RunFolderError as err:
        raise _run_error(str(err)) from None
    except OSError as err:
        raise _run_error(f"cannot lock the run folder {run_dir}: {os_reason(err)}") from None


def os_reason(err: OSError) -> str:
    """``No space left on device (writing /path/file)`` from an OSError."""
    what = err.strerror or str(err)
    return f"{what} (writing {err.filename})" if err.filename else what


class Writing:
    """Context manager: an OSError inside (the runner writing the run folder) becomes a
    one-line RunError naming the file (`path` when the error has none) and `where` the run
    was ("notebook 03_water_track (saving the executed notebook)")."""

    def __init__(self, cfg, where: str, path: Path | None = None):
        self.cfg, self.where, self.path = cfg, where, path

    def __enter__(self):
        return self

    def __exit__(self, kind, err, tb):
        if kind is not None and issubclass(kind, OSError):
            if err.filename is None and self.path is not None:
                err.filename = str(self.path)
            raise _run_error(f"{self.cfg.cruise_id}: {os_reason(err)} at {self.where}; the run stopped "
                             "(free space or fix the folder's permissions, then run again with --overwrite)") from None
        return False


def check_cruise_readable(cfg) -> None:
    """Read the run's cruise file whole before anything is written: a truncated or damaged
    netCDF file (whose first bytes look right) is refused with one line.

    Parameters
    ----------
    cfg : adcpkit.chain.runner.RunConfig
        The run configuration (its ``cruise``: a file or ``sample:<name>``).

    Raises
    ------
    RunError
        The file cannot be read to its end.
    """
    import xarray as xr

    try:
        path = cfg.cruise_path()
    except (OSError, ValueError) as err:
        raise _run_error(f"{cfg.cruise_id}: cruise {cfg.cruise}: {' '.join(str(err).split())}") from None
    try:
        with xr.open_dataset(path) as ds:
            ds.load()
    except Exception as err:  # noqa: BLE001 - netCDF4/HDF5 raise OSError, RuntimeError, KeyError, ...
        reason = " ".join(str(err).split()) or type(err).__name__
        raise _run_error(f"{cfg.cruise_id}: cruise {path} cannot be read to its end ({type(err).__name__}: "
                         f"{reason}): a truncated or damaged netCDF file? Nothing was written; give an intact "
                         "copy") from None


def keep_notebook(nb, dst: Path) -> str:
    """Save a failed notebook at `dst`; the words for the error line (also when it cannot be
    saved: a full disk)."""
    import nbformat

    try:
        nbformat.write(nb, str(dst))
    except OSError as err:
        return f"the executed notebook could not be kept at {dst} ({err.strerror or err})"
    return f"executed notebook kept at {dst}"


def kernel_log_in(run_dir: Path, log_path: Path, *, name: str = "kernel.log") -> Path:
    """The kernel's log as a file of the run folder (``notebooks/<name>``, default
    ``kernel.log``; the second kernel of notebooks run side by side: ``kernel-2.log``): a batch
    worker's kernel logs to its own temporary folder, which is copied here so that the path in
    the error line exists beside the run's outputs (and outlives the worker)."""
    dst = Path(run_dir) / "notebooks" / name
    log_path = Path(log_path)
    if log_path == dst:
        return dst
    try:
        dst.write_bytes(log_path.read_bytes() if log_path.is_file() else b"(the kernel wrote no log)\n")
    except OSError:
        return log_path if log_path.is_file() else dst
    return dst
