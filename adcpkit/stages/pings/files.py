"""The raw files of a cruise: a folder, a glob, a list, or the shipped raw sample."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["raw_files", "RAW_SAMPLE"]

#: Stem of the raw-ping sample set in ``data/sample/raw`` (``raw_files("sample:raw")``).
RAW_SAMPLE = "modern_pings"
_RAW_EXT = (".enr", ".ens", ".enx", ".n1r", ".n2r", ".n1r.gz", ".n2r.gz", ".nmea", ".nmea.gz")


def raw_files(source) -> list[Path]:
    """The raw files of a cruise: ``"sample:raw"`` (the sample set shipped in ``data/sample/raw``),
    a folder (its ENR/ENS/ENX and N1R/N2R/NMEA files, ``.gz`` allowed), a glob pattern, or a list
    of any of these.

    Parameters
    ----------
    source : str, path-like or list of them
        ``"sample:raw"``, a folder, a glob pattern or a file.

    Returns
    -------
    list of pathlib.Path
        Sorted by name (:func:`average_pings` sorts the pings by time anyway).
    """
    from adcpkit.io.sample import sample_dir

    if isinstance(source, (list, tuple)):
        return sorted({p for s in source for p in raw_files(s)})
    text = os.fspath(source)
    if Path(text).is_file():
        return [Path(text)]
    if text == "sample:raw":
        folder, pattern = sample_dir() / "raw", f"{RAW_SAMPLE}_*"
    elif Path(text).is_dir():
        folder, pattern = Path(text), "*"
    else:
        folder, pattern = Path(text).parent, Path(text).name
    found = sorted(p for p in folder.glob(pattern)
                   if p.is_file() and any(p.name.lower().endswith(e) for e in _RAW_EXT))
    if not found:
        raise FileNotFoundError(f"no raw ENR/N1R/N2R files for {text!r} (looked for {pattern!r} in {folder})")
    return found
