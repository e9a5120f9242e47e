"""Where the input of a run comes from: one reading of every form a user may give.

A cruise is the path of a cruise netCDF file or ``sample:<name>`` (a sample cruise shipped
with adcpkit, :data:`adcpkit.io.sample.SAMPLES`). Raw single pings with their logs are
``sample:raw`` (the raw sample set in ``data/sample/raw``), ``sample:uhdas`` (the UHDAS sample
cruise directory there), a UHDAS cruise directory (a folder with ``raw/<instrument>/*.raw``: the
directory itself), a folder (its ENR/ENS/ENX and N1R/N2R/NMEA files, ``.gz`` allowed), a glob
pattern, a file, or a list of any of these.
:func:`resolve_input` turns either into the files it names; the run configuration, the notebook
stages, the command line and the run folder's provenance all read their input with it.

Standard library only (the command line answers fast).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from adcpkit.io.sample import SAMPLES, sample_dir, sample_path

__all__ = ["resolve_input", "InputFiles", "raw_files", "sample_name", "sample_source", "cruise_id_of",
           "SAMPLE_PREFIX", "RAW_SAMPLE", "UHDAS_SAMPLE", "RAW_EXTENSIONS", "looks_like_uhdas_dir"]

#: Prefix of a sample input: ``sample:p10``, ``sample:modern``, ``sample:raw``.
SAMPLE_PREFIX = "sample:"
#: Stem of the raw-ping sample set in ``data/sample/raw`` (``raw_files("sample:raw")``).
RAW_SAMPLE = "modern_pings"
#: Folder of the UHDAS sample cruise directory in ``data/sample/raw`` (``sample:uhdas``).
UHDAS_SAMPLE = "uhdas_modern"
#: File endings of raw pings and their logs (compared lower-case).
RAW_EXTENSIONS = (".enr", ".ens", ".enx", ".n1r", ".n2r", ".n1r.gz", ".n2r.gz", ".nmea", ".nmea.gz")


def sample_name(source) -> str | None:
    """The sample name of ``sample:<name>`` (``"p10"``, ``"raw"``, ...); None for anything else."""
    if isinstance(source, (str, os.PathLike)):
        text = os.fspath(source)
        if isinstance(text, str) and text.startswith(SAMPLE_PREFIX):
            return text[len(SAMPLE_PREFIX):]
    return None


def sample_source(name: str) -> str:
    """The input text of a sample: ``sample_source("p10") == "sample:p10"``."""
    return f"{SAMPLE_PREFIX}{name}"


@dataclass(frozen=True)
class InputFiles:
    """The files an input names (see :func:`resolve_input`).

    Attributes
    ----------
    kind : {"cruise", "raw"}
        A cruise netCDF file, or raw pings with their logs.
    files : tuple of pathlib.Path
        The cruise file (one), or the raw files sorted by name.
    sample : str or None
        The sample name for a ``sample:<name>`` input, else None.
    """

    kind: str
    files: tuple[Path, ...]
    sample: str | None = None

    @property
    def path(self) -> Path:
        """The cruise file (a ``kind="cruise"`` input)."""
        if self.kind != "cruise":
            raise ValueError(f"a raw-file input names {len(self.files)} file(s), not one cruise file")
        return self.files[0]

    @property
    def source(self) -> str:
        """The cruise as a run records it: ``sample:<name>``, or the file's path (relative paths
        resolved)."""
        return sample_source(self.sample) if self.sample is not None else str(self.path)


def resolve_input(source, *, kind: str = "cruise", base: str | os.PathLike | None = None) -> InputFiles:
    """The files a cruise or raw-ping input names (module docstring).

    Parameters
    ----------
    source : str, path-like or list of them
        ``kind="cruise"``: ``sample:<name>`` or a cruise netCDF path. ``kind="raw"``:
        ``sample:raw``, a folder, a glob pattern, a file, or a list of any of these.
    kind : {"cruise", "raw"}, keyword-only
        What `source` is.
    base : path-like, keyword-only
        Folder that relative paths are relative to (a configuration file's folder); default:
        the working folder (paths left as given).

    Returns
    -------
    InputFiles

    Raises
    ------
    ValueError
        An unknown sample name, or a list given as a cruise.
    FileNotFoundError
        A sample file that is missing, or no raw file for a raw input. A cruise path is not
        checked here (its reader says what is wrong with it).
    """
    if kind not in ("cruise", "raw"):
        raise ValueError(f"kind must be 'cruise' or 'raw'; found {kind!r}")
    if kind == "raw":
        files = raw_files(_absolute(source, base))
        name = sample_name(source)
        return InputFiles("raw", tuple(files), name if name in ("raw", "uhdas") else None)
    if isinstance(source, (list, tuple)):
        raise ValueError(f"a cruise is one netCDF path or sample:<name>; found a list {source!r}")
    name = sample_name(source)
    if name is not None:
        if name not in SAMPLES:
            raise ValueError(f"unknown sample {os.fspath(source)!r}; samples: "
                             + ", ".join(sample_source(s) for s in SAMPLES))
        return InputFiles("cruise", (sample_path(name),), name)
    return InputFiles("cruise", (Path(_absolute(source, base)),))


def _absolute(source, base):
    """`source` with ``~`` expanded and relative paths resolved against `base` (samples as given;
    without `base`, relative paths stay relative)."""
    if isinstance(source, (list, tuple)):
        return [_absolute(s, base) for s in source]
    text = os.fspath(source)
    if sample_name(text) is not None:
        return text
    path = Path(text).expanduser()
    if base is None or path.is_absolute():
        return str(path)
    return str((Path(base) / path).resolve())


def looks_like_uhdas_dir(path) -> bool:
    """True for a folder with ``raw/<instrument>/*.raw`` (or ``.raw.gz``): a UHDAS cruise
    directory (standard library only)."""
    raw = Path(os.fspath(path)) / "raw"
    if not raw.is_dir():
        return False
    return any(d.is_dir() and any(f.name.lower().endswith((".raw", ".raw.gz")) for f in d.iterdir())
               for d in raw.iterdir())


def raw_files(source) -> list[Path]:
    """The raw files of a cruise: ``"sample:raw"`` (the sample set shipped in ``data/sample/raw``),
    ``"sample:uhdas"`` or a UHDAS cruise directory (the directory itself, one entry), a folder
    (its ENR/ENS/ENX and N1R/N2R/NMEA files, ``.gz`` allowed), a glob pattern, or a list of any
    of these.

    Parameters
    ----------
    source : str, path-like or list of them
        ``"sample:raw"``, ``"sample:uhdas"``, a UHDAS cruise directory, a folder, a glob pattern
        or a file.

    Returns
    -------
    list of pathlib.Path
        Sorted by name (:func:`adcpkit.stages.pings.average_pings` sorts the pings by time anyway).
    """
    if isinstance(source, (list, tuple)):
        return sorted({p for s in source for p in raw_files(s)})
    text = os.fspath(source)
    if Path(text).is_file():
        return [Path(text)]
    if text == sample_source("uhdas"):
        text = str(sample_dir() / "raw" / UHDAS_SAMPLE)
        if not looks_like_uhdas_dir(text):
            raise FileNotFoundError(f"the UHDAS sample {text} is missing (a partial checkout?)")
    if Path(text).is_dir() and looks_like_uhdas_dir(text):
        return [Path(text)]
    if text == sample_source("raw"):
        folder, pattern = sample_dir() / "raw", f"{RAW_SAMPLE}_*"
    elif Path(text).is_dir():
        folder, pattern = Path(text), "*"
    else:
        folder, pattern = Path(text).parent, Path(text).name
    found = sorted(p for p in folder.glob(pattern)
                   if p.is_file() and any(p.name.lower().endswith(e) for e in RAW_EXTENSIONS))
    if not found:
        raise FileNotFoundError(f"no raw ENR/N1R/N2R files for {text!r} (looked for {pattern!r} in {folder})")
    return found


def cruise_id_of(source, *, base: str | os.PathLike | None = None) -> str:
    """The ``cruise_id`` attribute of a cruise (path or ``sample:<name>``), read with netCDF4
    alone, without loading the data (and without importing xarray); the file stem when the
    attribute is absent.

    Raises
    ------
    OSError, ValueError
        The file cannot be read as netCDF (or the sample is unknown).
    """
    import netCDF4

    path = resolve_input(source, base=base).path
    with netCDF4.Dataset(str(path)) as f:
        return str(f.getncattr("cruise_id")) if "cruise_id" in f.ncattrs() else path.stem
