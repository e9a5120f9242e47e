"""What kind of file is this? The first bytes of a file, read without importing a reader.

Used where a command must answer fast and say what it found: a PD0 file given where a netCDF
belongs is named as PD0, with the reader that takes it (:func:`not_netcdf_reason`).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["NETCDF_MAGIC", "PD0_MAGIC", "is_netcdf", "file_kind", "not_netcdf_reason"]

#: First bytes of netCDF classic (CDF-1, -2, -5) and netCDF-4/HDF5 files.
NETCDF_MAGIC = (b"CDF\x01", b"CDF\x02", b"CDF\x05", b"\x89HDF\r\n\x1a\n")
#: First bytes of an RDI PD0 ensemble: header ID 0x7F, data source ID 0x7F.
PD0_MAGIC = b"\x7f\x7f"
_GZIP_MAGIC = b"\x1f\x8b"

# VmDas raw single pings, VmDas averages, WinRiver: the reader that takes each (by extension)
_PD0_READERS = {
    ".enr": "raw single pings (VmDas ENR): average them with their logs, `adcpkit average {name} "
            "<its .N1R/.N2R logs> --out cruise.nc` (or raw_files: in a run configuration)",
    ".ens": "VmDas single pings (ENS): average them with `adcpkit average {name} <its logs> --out cruise.nc`",
    ".enx": "VmDas single pings (ENX): average them with `adcpkit average {name} <its logs> --out cruise.nc`",
    ".sta": "VmDas short-term averages (STA): read them with adcpkit.read_vmdas('{name}', <its .N2R "
            "log>) and save_cruise the result",
    ".lta": "VmDas long-term averages (LTA): read them with adcpkit.read_vmdas('{name}', <its .N2R "
            "log>) and save_cruise the result",
    ".pd0": "a WinRiver/RDI PD0 file: read it with adcpkit.read_winriver('{name}') (or read_pd0) and "
            "save_cruise the result",
}


def _head(path: str | os.PathLike, n: int = 512) -> bytes | None:
    try:
        with open(Path(path), "rb") as f:
            return f.read(n)
    except OSError:
        return None


def is_netcdf(path: str | os.PathLike) -> bool:
    """True if `path` is a readable file that starts like netCDF (classic or netCDF-4).

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    bool
        False for unreadable files too.
    """
    head = _head(path, 8)
    return head is not None and any(head.startswith(m) for m in NETCDF_MAGIC)


def file_kind(path: str | os.PathLike) -> str:
    """The kind of a file from its first bytes.

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    str
        ``"netcdf"``, ``"pd0"`` (RDI binary ensembles), ``"gzip"``, ``"nmea"`` (text whose
        first line starts with ``$`` or ``!``), ``"text"``, ``"empty"``, ``"binary"``, or
        ``"unreadable"``.
    """
    head = _head(path)
    if head is None:
        return "unreadable"
    if not head:
        return "empty"
    if any(head.startswith(m) for m in NETCDF_MAGIC):
        return "netcdf"
    if head.startswith(PD0_MAGIC):
        return "pd0"
    if head.startswith(_GZIP_MAGIC):
        return "gzip"
    if b"\0" in head:
        return "binary"
    text = head.decode("latin-1").lstrip()
    if text[:1] in ("$", "!"):
        return "nmea"
    return "text"


def not_netcdf_reason(path: str | os.PathLike) -> str:
    """Why `path` is not a netCDF cruise file, in words, with what to do (for a message that
    starts with the path).

    Parameters
    ----------
    path : str or path-like
        A file that is not netCDF (see :func:`is_netcdf`).

    Returns
    -------
    str
        e.g. ``"is a PD0 (RDI binary) file, not a netCDF cruise file: raw single pings (VmDas
        ENR): average them with ..."``.
    """
    p = Path(path)
    kind = file_kind(p)
    if kind == "pd0":
        what = _PD0_READERS.get(p.suffix.lower(), "read it with adcpkit.read_pd0('{name}') (with "
                                "adcpkit.read_nmea for its navigation) and save_cruise the result")
        return f"is a PD0 (RDI binary) file, not a netCDF cruise file: {what.format(name=p.name)}"
    if kind in ("nmea", "gzip") and p.suffix.lower() in (".n1r", ".n2r", ".n3r", ".nmea", ".gz", ".txt"):
        return ("is an NMEA log, not a netCDF cruise file: give it with its ENR pings to `adcpkit "
                "average` (or with its STA/LTA file to adcpkit.read_vmdas)")
    if kind == "empty":
        return "is empty (expected a netCDF cruise file)"
    return ("is not a netCDF cruise file (give a file written by adcpkit.save_cruise or adcpkit "
            "simulate; convert instrument files with adcpkit average, adcpkit.read_vmdas, "
            "read_winriver or read_pd0)")
