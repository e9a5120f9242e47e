"""Reading and writing cruise Datasets as compressed netCDF4 files."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit.core.schema import append_history, check_cruise, with_cf_attrs, with_dday
from adcpkit.io.files import check_writable, write_atomically

__all__ = ["open_cruise", "save_cruise"]


def open_cruise(path: str | os.PathLike, *, check: bool = True) -> xr.Dataset:
    """Open a cruise Dataset written by :func:`save_cruise` (or any netCDF that follows the model).

    The file is read fully into memory and closed, so the input file is never held open or
    modified. The ``dday`` coordinate is derived from ``time`` and ``yearbase``.

    Parameters
    ----------
    path : str or path-like
        netCDF file.
    check : bool, keyword-only
        Run :func:`~adcpkit.core.schema.check_cruise` on the result (default True).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no cruise file at {path}")
    with xr.open_dataset(path, engine="netcdf4") as f:
        ds = f.load()
    if "dday" in ds.coords or "dday" in ds:
        ds = ds.drop_vars("dday")
    for name, value in list(ds.attrs.items()):
        if isinstance(value, np.generic):
            ds.attrs[name] = value.item()
    if "yearbase" in ds.attrs:
        ds = with_dday(ds)
    if check:
        check_cruise(ds)
    return ds


def save_cruise(ds: xr.Dataset, path: str | os.PathLike, *, overwrite: bool = False,
                complevel: int = 1) -> Path:
    """Write a cruise (or truth, or result) Dataset to a compressed netCDF4 file.

    The file is written to a temporary name beside `path` and renamed only when complete, so an
    existing file is never left half-written. Times are stored as int64 microseconds since
    ``yearbase``-01-01 (exact); ``dday`` is not stored (it is derived on read).

    Parameters
    ----------
    ds : xarray.Dataset
        Dataset to write; not modified.
    path : str or path-like
        Output file (``.nc``).
    overwrite : bool, keyword-only
        Replace an existing file (default False: raise ``FileExistsError``).
    complevel : int, keyword-only
        zlib compression level, 1-9 (default 1: with the byte shuffle the files of a p10 run
        are 0.1 % larger than at level 4, and written in 0.9 CPU s instead of 1.2).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = check_writable(path, overwrite)
    out = ds.drop_vars("dday", errors="ignore")
    out = with_cf_attrs(out)
    out = append_history(out, f"saved by adcpkit.save_cruise to {path.name}")
    yb = int(out.attrs.get("yearbase", 1970))
    encoding = {}
    for name, var in out.variables.items():
        if np.issubdtype(var.dtype, np.datetime64):
            encoding[name] = {"units": f"nanoseconds since {yb:04d}-01-01 00:00:00",
                              "calendar": "proleptic_gregorian", "dtype": "int64",
                              "zlib": True, "complevel": complevel, "shuffle": True}
        elif var.dtype.kind in "fiub" and var.ndim > 0:
            enc = {"zlib": True, "complevel": complevel, "shuffle": True}
            enc.update({k: v for k, v in var.encoding.items()
                        if k in ("scale_factor", "add_offset", "dtype", "_FillValue")})
            encoding[name] = enc
    for name in list(out.attrs):
        if isinstance(out.attrs[name], bool):
            out.attrs[name] = int(out.attrs[name])
    return write_atomically(path, lambda tmp: out.to_netcdf(tmp, engine="netcdf4", format="NETCDF4",
                                                              encoding=encoding), overwrite=True)
