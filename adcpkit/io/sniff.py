"""What kind of file is this? The first bytes of a file, read without importing a reader.

Used where a command must answer fast and say what it found (a PD0 file given where a netCDF
belongs is named as PD0).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["NETCDF_MAGIC", "is_netcdf"]

#: First bytes of netCDF classic (CDF-1, -2, -5) and netCDF-4/HDF5 files.
NETCDF_MAGIC = (b"CDF\x01", b"CDF\x02", b"CDF\x05", b"\x89HDF\r\n\x1a\n")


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
    try:
        with open(Path(path), "rb") as f:
            head = f.read(8)
    except OSError:
        return False
    return any(head.startswith(m) for m in NETCDF_MAGIC)
