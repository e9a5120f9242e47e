"""NMEA field text to columns: the byte gathering and the CSV tokenising of the chunked reader.

The field text of one family's lines is gathered from the chunk with numpy index arithmetic
(:func:`gather_lines`; 32-bit indices on the fast path) and handed to pandas' C CSV parser in one
call (:func:`split_fields`); a few lines are split in Python instead. The fast path converts only
the columns the family decoders use (:func:`split_used_fields`): at fixed byte positions where the
lines share their layouts (:mod:`adcpkit.io.nmea.layouts`), else through pandas' ``TextReader``.
"""

from __future__ import annotations

import csv
import io

import numpy as np
import pandas as pd

from adcpkit.io.nmea.layouts import columns_from_layouts

__all__ = ["FieldColumns", "floats_from_column", "gather_lines", "split_fields", "split_used_fields",
           "strings_from_column"]


def gather_lines(b: np.ndarray, start: np.ndarray, end: np.ndarray) -> bytes:
    """Concatenate b[start:end+1] for each line, with the byte at `end` replaced by a newline."""
    length = end - start + 1
    total = int(length.sum())
    if total == 0:
        return b""
    outpos = np.cumsum(length) - length
    idx = np.arange(total, dtype=np.int64) + np.repeat(start - outpos, length)
    out = b[idx]
    out[outpos + length - 1] = 10
    return out.tobytes()


def _gather32(b: np.ndarray, start: np.ndarray, end: np.ndarray) -> bytes:
    """:func:`gather_lines` with 32-bit byte indices (half the memory traffic; chunks are < 2 GiB)."""
    length = end - start + 1
    total = int(length.sum())
    if total == 0:
        return b""
    outpos = np.cumsum(length) - length
    idx = np.repeat((start - outpos).astype(np.int32), length)
    idx += np.arange(total, dtype=np.int32)
    out = b[idx]
    out[outpos + length - 1] = 10
    return out.tobytes()


class FieldColumns:
    """The fields of one family's lines: column number -> numpy array (float for numeric
    columns, else object strings with NaN for empty fields), as pandas' CSV parser gives them."""

    __slots__ = ("cols", "n")

    def __init__(self, cols: dict, n: int):
        self.cols, self.n = cols, n

    @property
    def columns(self):
        return self.cols.keys()

    def __getitem__(self, k):
        return self.cols[k]

    def __len__(self) -> int:
        return self.n


_LAYOUTS = True  # the fast path reads lines of shared layouts at fixed positions (tests switch it off)
_SMALL = 200  # lines below which a family's fields are split in Python (pandas' fixed cost is higher)


def _column(values: list[str]) -> np.ndarray:
    """One field column: float when every non-empty value is a number, else object strings."""
    try:
        if any("_" in v for v in values):  # Python's float() accepts "1_0"; the C parser does not
            raise ValueError
        return np.array([float(v) if v.strip() else np.nan for v in values], dtype=float)
    except ValueError:
        return np.array([v if v != "" else np.nan for v in values], dtype=object)


try:  # pandas' C tokenizer without read_csv's per-call Python overhead (the fast path)
    from pandas._libs.parsers import TextReader as _TextReader
except ImportError:  # pragma: no cover - another pandas layout: read_csv is used
    _TextReader = None


def _text_reader(text: bytes, nfields: int, use: list) -> dict | None:
    """The columns `use` of `text` from pandas' TextReader, configured as :func:`split_fields`'s
    read_csv call configures it (the same tokenizer and converters, so the same values: float
    or int columns, object str with NaN where empty); None when this pandas' TextReader does
    not take that configuration (read_csv is used then)."""
    try:
        reader = _TextReader(
            io.BytesIO(text), delimiter=",", escapechar=None, quotechar='"', quoting=csv.QUOTE_NONE,
            doublequote=True, skipinitialspace=False, lineterminator="\n", header=None,
            index_col=None, names=list(range(nfields)), skiprows=set(), na_values={""},
            keep_default_na=False, true_values=None, false_values=None, converters={}, dtype=None,
            thousands=None, comment=None, decimal=".", usecols=set(use), skip_blank_lines=False,
            encoding_errors="strict", on_bad_lines=0, dtype_backend="numpy", na_filter=True,
            float_precision=None, na_fvalues=set(), allow_leading_cols=True)
        got = reader.read()
    except TypeError:  # pragma: no cover - a TextReader with another signature
        return None
    if sorted(got) != sorted(use):  # pragma: no cover - another column keying
        return None
    return {k: np.asarray(got[k]) for k in use}


def split_fields(text: bytes, nfields: int, usecols: tuple | None = None, nrows: int | None = None) -> FieldColumns:
    """Split newline-terminated field text into `nfields` columns.

    Many lines go through pandas' C CSV parser in one call; a few lines are split in Python,
    with Python's correctly rounded float() (the same values as the C parser's precise
    converter for NMEA numbers: at most 17 significant digits). `usecols` (fast path): only
    these columns are converted by pandas (the others are tokenised and skipped); `nrows`:
    the number of lines of `text` when known.
    """
    if (text.count(b"\n") if nrows is None else nrows) < _SMALL:
        rows = text.decode("latin-1").split("\n")[:-1]
        fields = [r.split(",") for r in rows]
        cols = {k: _column([f[k] if k < len(f) else "" for f in fields]) for k in range(nfields)}
        return FieldColumns(cols, len(rows))
    use = None if usecols is None else [c for c in usecols if c < nfields] or None
    if use is not None and _TextReader is not None:
        cols = _text_reader(text, nfields, use)
        if cols is not None:
            return FieldColumns(cols, nrows if nrows is not None else text.count(b"\n"))
    df = pd.read_csv(io.BytesIO(text), header=None, names=list(range(nfields)), usecols=use, sep=",",
                     engine="c", lineterminator="\n", quoting=csv.QUOTE_NONE,
                     encoding="latin-1", skip_blank_lines=False, low_memory=False,
                     na_filter=True, keep_default_na=False, na_values=[""])
    return FieldColumns({k: df[k].to_numpy() for k in df.columns}, len(df))


def floats_from_column(df: FieldColumns, k: int) -> np.ndarray:
    """Column `k` as float (NaN where empty, not a number, or the line has no such field)."""
    if k not in df.columns:
        return np.full(len(df), np.nan)
    col = df[k]
    if col.dtype.kind in "fiu":
        return col.astype(float)
    return np.asarray(pd.to_numeric(col, errors="coerce"), dtype=float)


def strings_from_column(df: FieldColumns, k: int) -> np.ndarray:
    """Column `k` as object strings ("" where the column is numeric or absent)."""
    if k not in df.columns:
        return np.full(len(df), "", dtype=object)
    col = df[k]
    if col.dtype.kind in "fiu":
        return np.full(len(df), "", dtype=object)
    return col.astype(object)


def split_used_fields(b: np.ndarray, dpos: np.ndarray, seg_end: np.ndarray, commas: np.ndarray,
                      ci: np.ndarray, nf: np.ndarray, used: tuple) -> FieldColumns:
    """The columns `used` of lines (fast path): only the text from the first used field to the
    last is gathered and tokenised (e.g. "14.83" of "$HEHDT,14.83,T*21"), when every line has
    the first used field; column numbers are those of the whole sentence. Lines that share their
    layouts are read at fixed byte positions instead
    (:func:`~adcpkit.io.nmea.layouts.columns_from_layouts`; the same columns)."""
    cols = columns_from_layouts(b, dpos, seg_end, nf, used) if _LAYOUTS else None
    if cols is not None:
        return FieldColumns(cols, dpos.size)
    lo, hi = used[0], used[-1]
    if lo == 0 or not (nf > lo).all():
        return split_fields(_gather32(b, dpos + 1, seg_end), int(nf.max()), used, dpos.size)
    start = commas[ci + lo - 1] + 1
    last = np.minimum(nf - 1, hi)  # the last field kept, per line
    end = np.where(last < nf - 1, commas[ci + np.minimum(last, nf - 2)], seg_end)
    width = min(int(nf.max()), hi + 1) - lo
    sub = split_fields(_gather32(b, start, end), width, tuple(c - lo for c in used if c - lo < width), dpos.size)
    return FieldColumns({k + lo: v for k, v in sub.cols.items()}, sub.n)
