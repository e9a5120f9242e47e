"""UHDAS binfiles: the ``.rbin`` message files and the ``.raw.log.bin`` ping index.

A binfile is a 2-D array of float64 behind a short text header (pycurrents
``pycurrents/file/binfile.py``, the UHDAS logger ``serial_c/ser_subs.c`` ``write_binlog_header``)::

    <ncolumns> <nlines of the header> <name>
    <column 1>
    ...
    <column ncolumns>
    <dtype>

The second number is ``ncolumns + 2`` (the first line, the column lines and the dtype line). The dtype line is
``little`` or ``big`` (float64 in that byte order: what the logger writes for ``.raw.log.bin``)
or a numpy type string such as ``<f8`` (what ``asc2bin`` writes for ``.rbin``). The records
follow, row by row. A file cut in the middle of a record (a logger stopped mid-write) holds only
its complete records; the partial one is counted, never read. A gzip-compressed binfile
(``.gz``, as an archive may keep them) is read the same way.
"""

from __future__ import annotations

import gzip
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adcpkit.exceptions import AdcpkitError

__all__ = ["BinfileError", "Binfile", "read_binfile", "read_binfile_ends", "write_binfile"]

_ORDER = {"little": "<", "big": ">"}
_MAX_HEADER = 1 << 16


class BinfileError(AdcpkitError):
    """A file that is not a UHDAS binfile (no readable header)."""


@dataclass(frozen=True)
class Binfile:
    """A binfile read: its name, columns and records.

    Attributes
    ----------
    path : pathlib.Path
        The file.
    name : str
        The name on the first header line (``gps``, ``ser_bin_log``, ...).
    columns : tuple of str
        Column names, in order.
    data : numpy.ndarray
        (n records, n columns), float64, native byte order.
    n_partial : int
        Incomplete records at the end (0 or 1) that were not read.
    """

    path: Path
    name: str
    columns: tuple[str, ...]
    data: np.ndarray
    n_partial: int = 0

    def column(self, name: str) -> np.ndarray:
        """The column `name` (``KeyError`` naming the columns there are)."""
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"{self.path} has no column {name!r}; it has {', '.join(self.columns)}") from None


def _parse_header(head: bytes, path: Path) -> tuple[str, tuple[str, ...], np.dtype, int]:
    """(name, columns, dtype, header length in bytes) from the first bytes of a binfile."""
    lines = head.split(b"\n")
    try:
        first = lines[0].decode("ascii").split()
        ncol, nlh, name = int(first[0]), int(first[1]), first[2]
    except (UnicodeDecodeError, ValueError, IndexError):
        raise BinfileError(f"{path}: not a UHDAS binfile (first line {lines[0][:60]!r}; expected "
                           "'<ncolumns> <nlines> <name>')") from None
    if ncol < 1 or nlh < ncol + 1 or len(lines) < nlh + 1:
        raise BinfileError(f"{path}: binfile header of {ncol} columns and {nlh} lines is incomplete")
    try:
        cols = tuple(ln.decode("ascii").split()[0] for ln in lines[1:1 + ncol])
        spec = lines[1 + ncol].decode("ascii").strip() if nlh > ncol + 1 else "little"
    except (UnicodeDecodeError, IndexError):
        raise BinfileError(f"{path}: unreadable column names in the binfile header") from None
    if spec in _ORDER:
        dtype = np.dtype(_ORDER[spec] + "f8")
    else:
        try:
            dtype = np.dtype(spec)
        except TypeError:
            raise BinfileError(f"{path}: unknown binfile type {spec!r} (expected little, big or <f8)") from None
    if dtype.kind != "f" or dtype.itemsize != 8:
        raise BinfileError(f"{path}: binfile type {spec!r}; only float64 records are read")
    nbytes = sum(len(ln) + 1 for ln in lines[:nlh])
    return name, cols, dtype, nbytes


def _open_header(path: Path) -> tuple[str, tuple[str, ...], np.dtype, int, int]:
    if not path.is_file():
        raise FileNotFoundError(f"no binfile at {path}")
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(min(size, _MAX_HEADER))
    name, cols, dtype, hdr = _parse_header(head, path)
    return name, cols, dtype, hdr, size


def _from_bytes(path: Path, raw: bytes) -> Binfile:
    name, cols, dtype, hdr = _parse_header(raw[:_MAX_HEADER], path)
    rec = 8 * len(cols)
    n = (len(raw) - hdr) // rec
    data = np.frombuffer(raw[hdr:hdr + n * rec], dtype).reshape(n, len(cols)).astype(np.float64)
    return Binfile(path, name, cols, data, int((len(raw) - hdr) % rec > 0))


def _is_gz(path: Path) -> bool:
    return path.suffix.lower() == ".gz"


def read_binfile(path: str | os.PathLike) -> Binfile:
    """Read a whole UHDAS binfile (``.rbin``, ``.raw.log.bin``, ``.gbin``).

    Parameters
    ----------
    path : str or path-like
        The file (never modified).

    Returns
    -------
    Binfile

    Raises
    ------
    FileNotFoundError
        `path` is not a file.
    BinfileError
        No readable binfile header.
    """
    path = Path(os.fspath(path))
    if _is_gz(path):
        if not path.is_file():
            raise FileNotFoundError(f"no binfile at {path}")
        with gzip.open(path, "rb") as fh:
            return _from_bytes(path, fh.read())
    name, cols, dtype, hdr, size = _open_header(path)
    rec = 8 * len(cols)
    n = (size - hdr) // rec
    with open(path, "rb") as fh:
        fh.seek(hdr)
        data = np.frombuffer(fh.read(n * rec), dtype).reshape(n, len(cols)).astype(np.float64)
    return Binfile(path, name, cols, data, int((size - hdr) % rec > 0))


def read_binfile_ends(path: str | os.PathLike, n: int = 1) -> Binfile:
    """The first and last `n` complete records of a binfile (all of them when it has fewer than
    ``2 n``), without reading the rest (a gzip file is read whole): rows ``[first n, last n]``."""
    path = Path(os.fspath(path))
    if _is_gz(path):
        bf = read_binfile(path)
        rows = np.r_[0:min(n, bf.data.shape[0]), max(bf.data.shape[0] - n, n):bf.data.shape[0]]
        return Binfile(path, bf.name, bf.columns, bf.data[rows], bf.n_partial)
    name, cols, dtype, hdr, size = _open_header(path)
    rec = 8 * len(cols)
    total = (size - hdr) // rec
    with open(path, "rb") as fh:
        if total <= 2 * n:
            fh.seek(hdr)
            raw = fh.read(total * rec)
        else:
            fh.seek(hdr)
            raw = fh.read(n * rec)
            fh.seek(hdr + (total - n) * rec)
            raw += fh.read(n * rec)
    data = np.frombuffer(raw, dtype).reshape(-1, len(cols)).astype(np.float64)
    return Binfile(path, name, cols, data, int((size - hdr) % rec > 0))


def write_binfile(path: str | os.PathLike, columns, data, *, name: str, dtype_line: str = "<f8") -> Path:
    """Write a UHDAS binfile.

    Parameters
    ----------
    path : str or path-like
        Output file (replaced if it exists: callers check first); ``.gz``: gzip-compressed.
    columns : sequence of str
        Column names.
    data : array-like
        (n records, n columns), written as float64.
    name : str, keyword-only
        The name on the first header line (``gps``, ``ser_bin_log``, ...).
    dtype_line : str, keyword-only
        The dtype line: ``"<f8"`` as ``asc2bin`` writes ``.rbin`` files, ``"little"`` as the
        logger writes ``.raw.log.bin``.

    Returns
    -------
    pathlib.Path
    """
    cols = [str(c) for c in columns]
    arr = np.asarray(data, np.float64).reshape(-1, len(cols))
    order = _ORDER.get(dtype_line, dtype_line[0])
    header = f"{len(cols)} {len(cols) + 2} {name}\n" + "".join(c + "\n" for c in cols) + dtype_line + "\n"
    path = Path(os.fspath(path))
    blob = header.encode("ascii") + arr.astype(np.dtype(order + "f8")).tobytes()
    if _is_gz(path):  # reproducible: no name or time in the gzip header
        with open(path, "wb") as raw_fh, gzip.GzipFile(filename="", mode="wb", fileobj=raw_fh, mtime=0) as gz:
            gz.write(blob)
    else:
        path.write_bytes(blob)
    return path
