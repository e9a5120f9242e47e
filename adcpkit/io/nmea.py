"""Read NMEA 0183 logs (plain, VmDas N1R/N2R, UHDAS time-tagged) into one Dataset per sentence family.

Entry points: :func:`read_nmea`, :data:`FAMILIES`, and the error :class:`NMEAChecksumError`.

Families (keys of the returned dict; any talker ID is accepted for the standard sentences):

========== ================================================================================
GGA        fix: time, lat, lon, quality, satellites, hdop, altitude, geoid separation, age
RMC        fix: time (with date), status, lat, lon, speed and course over ground
VTG        course (true, magnetic) and speed over ground
ZDA        time with date, local zone
HDT        true heading (gyro)
HDG        magnetic-sensor heading, deviation, variation
ATT        Ashtech ``$PASHR,ATT``: GPS seconds of week, heading, pitch, roll, mrms, brms, reset
PAT        Ashtech ``$PASHR,PAT`` / ``$GPPAT``: time, position, heading, pitch, roll, mrms,
           brms, reacquisition flag
POSMV      POS MV ``$PASHR,hhmmss.sss,...``: heading, roll, pitch, heave, their accuracies,
           aiding (GPS quality) flag, GAMS/IMU status flag
PSXN20     Seapath ``$PSXN,20``: quality flags of position, height, heading, roll/pitch
PSXN23     Seapath ``$PSXN,23``: roll, pitch, heading, heave
PADCP      VmDas N1R/N2R ensemble tags ``$PADCP,ens,yyyymmdd,hhmmss.ss,offset``: ensemble
           number, PC time, PC clock offset from UTC (s, PC - UTC) and the UTC time they imply
========== ================================================================================

Each Dataset has dim ``record`` (one per accepted sentence, in file order) with coordinate
``line`` (1-based line number in the file). Times are ``datetime64[ns]`` UTC. Sentences that
carry only a time of day (GGA, PAT, POSMV) get their date from the nearest preceding
date-bearing sentence (ZDA or RMC; else UHDAS unix-time tags; else VmDas ``$PADCP`` UTC; else
the `date` argument) and are moved across midnight to within 12 h of it, so a log that runs
through midnight is dated correctly. ATT gives GPS seconds of week only (no date is implied).

Time tags: UHDAS-style logs put ``$UNIXD,<t>,...`` on the line before each sentence, or a
leading number before the ``$`` on the same line; ``<t>`` larger than 1e8 is unix time (s),
smaller is a CODAS decimal day (needs `yearbase`). Every family then gets ``tag_time``
(or ``tag_dday`` when no `yearbase` is given). In N1R/N2R files every family gets
``adcp_ensemble``, the ensemble number of the preceding ``$PADCP`` line (-1 before the first).

Checksums (``*hh``: exactly two hex digits, either case) are verified; lines with a bad
checksum are dropped and counted (``checksum="drop"``), kept with ``checksum_ok`` False
(``"keep"``), or raise :class:`NMEAChecksumError` (``"raise"``). Lines without a checksum are
accepted. Lines that cannot be parsed (control, NUL or non-ASCII bytes, too few fields for their
family, a line cut after its sentence ID) are dropped and counted; empty fields are NaN. The
dropped lines' numbers are listed (the first 1000) in the ``dropped_lines`` attribute of their
family, lines of no known family in ``unrecognised_lines``. CR LF, LF and a lone CR all end a
line. No content makes the reader raise: only a missing file (``FileNotFoundError``), a bad
argument (``ValueError``) or ``checksum="raise"`` (:class:`NMEAChecksumError`) do.

The reader is vectorised: the file is read in chunks of bytes, lines and fields are located
with numpy, checksums are XOR-reduced with ``np.bitwise_xor.reduceat``, and each family's
field text is handed to pandas' C CSV parser in one call per chunk. Its fast path (the
default) keeps CR LF line ends in place when the chunk has no lone CR, reads the sentence ID
window through a strided view, gathers field text with 32-bit indices and has pandas'
``TextReader`` convert only the columns the family decoders use; the reference path
(``_FAST = False``, what the reader did before) rewrites line ends, gathers with 64-bit
indices and converts every column through ``pandas.read_csv``. The two give identical results
(values, dtypes, counts, line numbers; tests/test_io_nmea.py checks it on real and damaged
logs); benchmarks/bench_nmea.py times both.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
import xarray as xr

from adcpkit.exceptions import AdcpkitError

__all__ = ["FAMILIES", "NMEAChecksumError", "read_nmea"]


class NMEAChecksumError(AdcpkitError):
    """A sentence's checksum does not match (raised only with ``checksum="raise"``)."""


FAMILIES = ("GGA", "RMC", "VTG", "ZDA", "HDT", "HDG", "ATT", "PAT", "POSMV", "PSXN20",
            "PSXN23", "PADCP")
_TAG = len(FAMILIES)  # $UNIXD tag lines
_FAST = True  # the fast path of _split_chunk; False runs the reference path (tests compare them)
_NONE = -1
_CHUNK = 1 << 25
_MIN_FIELDS = {"GGA": 7, "RMC": 10, "VTG": 6, "ZDA": 5, "HDT": 2, "HDG": 2, "ATT": 9,
               "PAT": 13, "POSMV": 10, "PSXN20": 6, "PSXN23": 6, "PADCP": 5}
# the field columns each family's decoder reads (the fast path converts only these)
_USED = {"GGA": (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 13), "RMC": tuple(range(1, 10)), "VTG": (1, 3, 5),
         "ZDA": tuple(range(1, 7)), "HDT": (1,), "HDG": tuple(range(1, 6)), "ATT": tuple(range(2, 9)),
         "PAT": tuple(range(0, 15)), "POSMV": (1, 2) + tuple(range(4, 12)), "PSXN20": (2, 3, 4, 5),
         "PSXN23": (2, 3, 4, 5), "PADCP": (1, 2, 3, 4), "UNIXD": (1,)}
_HEX = np.full(256, -1, np.int16)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    _HEX[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEX[_c] = 10 + _i
_KNOT = 1852.0 / 3600.0


def _attrs(units: str, long_name: str, standard_name: str | None = None) -> dict:
    a = {"units": units, "long_name": long_name}
    if standard_name:
        a["standard_name"] = standard_name
    return a


def _key(text: bytes, start: int = 0) -> tuple[np.uint64, np.uint64]:
    """(value, mask) to match `text` at byte `start` of the packed 8-byte window."""
    val = mask = 0
    for i, c in enumerate(text):
        val |= c << (8 * (start + i))
        mask |= 0xFF << (8 * (start + i))
    return np.uint64(val), np.uint64(mask)


def _classify(win: np.ndarray) -> np.ndarray:
    """Family code for each line from the 8 bytes after its '$' (packed into one uint64)."""
    key = np.ascontiguousarray(win[:, :8]).view("<u8")[:, 0]

    def eq(text, start=0):
        val, mask = _key(text, start)
        return (key & mask) == val

    code = np.full(key.size, _NONE, np.int16)
    standard = ~eq(b"P")
    for k, name in enumerate(("GGA", "RMC", "VTG", "ZDA", "HDT", "HDG")):
        code[standard & eq(name.encode() + b",", 2)] = k
    code[standard & eq(b"PAT,", 2)] = FAMILIES.index("PAT")
    pashr = eq(b"PASHR,")
    code[pashr & (win[:, 6] >= ord("0")) & (win[:, 6] <= ord("9"))] = FAMILIES.index("POSMV")
    rest = np.ascontiguousarray(win[:, 6:10]).view("<u4")[:, 0]
    code[pashr & (rest == np.frombuffer(b"ATT,", "<u4")[0])] = FAMILIES.index("ATT")
    code[pashr & (rest == np.frombuffer(b"PAT,", "<u4")[0])] = FAMILIES.index("PAT")
    code[eq(b"PSXN,20,")] = FAMILIES.index("PSXN20")
    code[eq(b"PSXN,23,")] = FAMILIES.index("PSXN23")
    code[eq(b"PADCP,")] = FAMILIES.index("PADCP")
    code[eq(b"UNIXD,")] = _TAG
    return code


def _gather(b: np.ndarray, start: np.ndarray, end: np.ndarray) -> bytes:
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
    """:func:`_gather` with 32-bit byte indices (half the memory traffic; chunks are < 2 GiB)."""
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


class _Frame:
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
    """The columns `use` of `text` from pandas' TextReader, configured as :func:`_csv`'s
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


def _csv(text: bytes, nfields: int, usecols: tuple | None = None, nrows: int | None = None) -> _Frame:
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
        return _Frame(cols, len(rows))
    use = None if usecols is None else [c for c in usecols if c < nfields] or None
    if use is not None and _TextReader is not None:
        cols = _text_reader(text, nfields, use)
        if cols is not None:
            return _Frame(cols, nrows if nrows is not None else text.count(b"\n"))
    df = pd.read_csv(io.BytesIO(text), header=None, names=list(range(nfields)), usecols=use, sep=",",
                     engine="c", lineterminator="\n", quoting=csv.QUOTE_NONE,
                     encoding="latin-1", skip_blank_lines=False, low_memory=False,
                     na_filter=True, keep_default_na=False, na_values=[""])
    return _Frame({k: df[k].to_numpy() for k in df.columns}, len(df))


@dataclass
class _Chunk:
    lines: np.ndarray  # global line number (0-based)
    code: np.ndarray
    ok: np.ndarray  # checksum valid or absent
    frames: dict  # family -> DataFrame
    frame_lines: dict  # family -> global lines of the frame rows
    frame_ok: dict
    tag_lines: np.ndarray
    tag_values: np.ndarray
    n_unrecognised: int
    unrecognised_lines: np.ndarray


def _num(df: _Frame, k: int) -> np.ndarray:
    if k not in df.columns:
        return np.full(len(df), np.nan)
    col = df[k]
    if col.dtype.kind in "fiu":
        return col.astype(float)
    return np.asarray(pd.to_numeric(col, errors="coerce"), dtype=float)


def _char(df: _Frame, k: int) -> np.ndarray:
    if k not in df.columns:
        return np.full(len(df), "", dtype=object)
    col = df[k]
    if col.dtype.kind in "fiu":
        return np.full(len(df), "", dtype=object)
    return col.astype(object)


def _tod(x: np.ndarray) -> np.ndarray:
    """hhmmss.sss as a float to seconds of day (NaN when invalid)."""
    h = np.floor(x / 10000.0)
    m = np.floor(x / 100.0) % 100
    s = x - h * 10000 - m * 100
    ok = (h >= 0) & (h < 24) & (m < 60) & (s >= 0) & (s < 61)
    return np.where(ok, h * 3600 + m * 60 + s, np.nan)


def _deg(x: np.ndarray, hemi: np.ndarray, neg: str) -> np.ndarray:
    """dddmm.mmmm and hemisphere letter to signed decimal degrees."""
    d = np.floor(x / 100.0)
    v = d + (x - 100.0 * d) / 60.0
    return np.where(hemi == neg, -v, v)


def _fields_used(b: np.ndarray, dpos: np.ndarray, seg_end: np.ndarray, commas: np.ndarray,
                 ci: np.ndarray, nf: np.ndarray, used: tuple) -> _Frame:
    """The columns `used` of lines (fast path): only the text from the first used field to the
    last is gathered and tokenised (e.g. "14.83" of "$HEHDT,14.83,T*21"), when every line has
    the first used field; column numbers are those of the whole sentence."""
    lo, hi = used[0], used[-1]
    if lo == 0 or not (nf > lo).all():
        return _csv(_gather32(b, dpos + 1, seg_end), int(nf.max()), used, dpos.size)
    start = commas[ci + lo - 1] + 1
    last = np.minimum(nf - 1, hi)  # the last field kept, per line
    end = np.where(last < nf - 1, commas[ci + np.minimum(last, nf - 2)], seg_end)
    width = min(int(nf.max()), hi + 1) - lo
    sub = _csv(_gather32(b, start, end), width, tuple(c - lo for c in used if c - lo < width), dpos.size)
    return _Frame({k + lo: v for k, v in sub.cols.items()}, sub.n)


def _lone_cr(data: bytes) -> bool:
    """True when `data` holds a CR that is not the first byte of a CR LF pair."""
    a = np.frombuffer(data, np.uint8)
    cr = np.flatnonzero(a == 13)
    if not cr.size:
        return False
    return bool(cr[-1] + 1 >= a.size or (a[cr + 1] != 10).any())


def _split_chunk(b: np.ndarray, line0: int, policy: str, fast: bool = False) -> _Chunk:
    """Lines, families, checksums and field columns of one chunk of whole lines.

    `fast`: field text gathered with 32-bit indices, the sentence ID window read through a
    strided view, line ends left out of the bad-byte search, only the columns the family
    decoders use converted (pandas' TextReader). Else the reference path (64-bit index arrays,
    every column through read_csv). Both give the same result (tests/test_io_nmea.py checks it).
    """
    n = b.size
    nl = np.flatnonzero(b == 10)
    starts = np.concatenate([[0], nl + 1])
    ends = np.concatenate([nl, [n]])  # exclusive, the newline position
    keep = ends > starts
    starts, ends = starts[keep], ends[keep]
    lines = line0 + np.flatnonzero(keep)
    # strip a trailing carriage return
    cr = b[np.maximum(ends - 1, 0)] == 13
    ends = np.where(cr & (ends > starts), ends - 1, ends)
    dollars = np.flatnonzero(b == ord("$"))
    di = np.searchsorted(dollars, starts)
    has = di < dollars.size
    dpos = np.where(has, dollars[np.minimum(di, max(dollars.size - 1, 0))] if dollars.size else 0, n)
    has &= dpos < ends
    sel = np.flatnonzero(has)
    n_nodollar = int(np.sum(~has & (ends > starts)))
    nodollar_lines = lines[~has & (ends > starts)]
    starts, ends, lines, dpos = starts[sel], ends[sel], lines[sel], dpos[sel]
    # family
    if fast:
        # the 10 bytes after each '$' through a strided view (rows of the view overlap)
        room = dpos + 11 <= n
        win = np.zeros((dpos.size, 10), np.uint8)
        if n >= 10:
            view = np.lib.stride_tricks.as_strided(b, shape=(n - 9, 10), strides=(1, 1), writeable=False)
            win[room] = view[dpos[room] + 1]
        edge = np.flatnonzero(~room)
        if edge.size:
            win[edge] = b[np.minimum(dpos[edge, None] + np.arange(1, 11), n - 1)]
        win[np.arange(10) >= (ends - dpos - 1)[:, None]] = 0
    else:
        win_idx = np.minimum(dpos[:, None] + np.arange(1, 11), n - 1)
        win = b[win_idx]
        win[dpos[:, None] + np.arange(1, 11) >= ends[:, None]] = 0
    code = _classify(win)
    # checksum: last '*' of the line, two hex digits after it
    stars = np.flatnonzero(b == ord("*"))
    si = np.searchsorted(stars, ends) - 1
    spos = stars[np.maximum(si, 0)] if stars.size else np.zeros_like(ends)
    has_star = (si >= 0) & (spos > dpos) if stars.size else np.zeros(ends.size, bool)
    seg_end = np.where(has_star, spos, ends)  # exclusive end of the field text
    ok = np.ones(ends.size, bool)
    st = np.flatnonzero(has_star)
    if st.size:
        h1 = _HEX[b[np.minimum(spos[st] + 1, n - 1)]]
        h2 = _HEX[b[np.minimum(spos[st] + 2, n - 1)]]
        after = b[np.minimum(spos[st] + 3, n - 1)]
        # exactly two hex digits (either case), then the end of the line or white space
        valid_hex = ((spos[st] + 2 < ends[st]) & (h1 >= 0) & (h2 >= 0)
                     & ((spos[st] + 3 == ends[st]) | (after == 32) | (after == 9)))
        stored = h1 * 16 + h2
        nonempty = spos[st] > dpos[st] + 1
        idx = np.empty(2 * st.size, np.int64)
        idx[0::2] = np.where(nonempty, dpos[st] + 1, spos[st])
        idx[1::2] = spos[st]
        x = np.bitwise_xor.reduceat(b, idx)[0::2].astype(np.int16)
        ok[st] = valid_hex & nonempty & (x == stored)
    # control or non-ASCII bytes inside the field text make the line unparseable
    badb = np.flatnonzero((b < 32) | (b > 126))
    if fast:  # a line's field text never holds its own line end: leave LF (and CR) out
        badb = badb[(b[badb] != 10) & (b[badb] != 13)]
    nbad = np.searchsorted(badb, seg_end) - np.searchsorted(badb, dpos)
    clean = nbad == 0
    commas = np.flatnonzero(b == ord(","))
    ci = np.searchsorted(commas, dpos)
    nf = np.searchsorted(commas, seg_end) - ci + 1
    # a sentence whose data fields are all empty ("$HEHDT,", a line cut after its first comma)
    # says nothing: drop it as malformed
    first_comma = commas[np.minimum(ci, commas.size - 1)] if commas.size else seg_end
    clean &= ~((nf >= 2) & (seg_end - first_comma - 1 == nf - 2))
    n_unrec = int(np.sum(code == _NONE)) + n_nodollar
    unrec_lines = np.sort(np.concatenate([lines[code == _NONE], nodollar_lines]))
    chunk = _Chunk(lines, code, ok, {}, {}, {}, np.zeros(0, np.int64), np.zeros(0), n_unrec,
                   unrec_lines)
    # numeric prefix tags ("<t> $GPGGA,...")
    pre = np.flatnonzero(clean & (dpos > starts))
    tag_lines = [np.zeros(0, np.int64)]
    tag_vals = [np.zeros(0)]
    if pre.size:
        text = _gather(b, starts[pre], dpos[pre])  # the '$' becomes the newline
        vals = pd.to_numeric(pd.Series(text.decode("latin-1").split("\n")[:-1]).str.strip(),
                             errors="coerce").to_numpy(float)
        good = np.isfinite(vals)
        tag_lines.append(lines[pre][good])
        tag_vals.append(vals[good])
    use = clean & ((ok) | (policy == "keep"))
    for k in range(len(FAMILIES) + 1):
        m = np.flatnonzero((code == k) & use)
        if not m.size:
            continue
        name = FAMILIES[k] if k < _TAG else "UNIXD"
        if k < _TAG:
            m = m[nf[m] >= _MIN_FIELDS[name]]
            if not m.size:
                continue
        if fast:
            df = _fields_used(b, dpos[m], seg_end[m], commas, ci[m], nf[m], _USED[name])
        else:
            text = _gather(b, dpos[m] + 1, seg_end[m])
            df = _csv(text, int(nf[m].max()))
        if len(df) != m.size:  # cannot happen for sanitised lines; guard row alignment
            raise AssertionError(f"NMEA parser row mismatch for {name}: {len(df)} != {m.size}")
        if k == _TAG:
            v = _num(df, 1)
            good = np.isfinite(v)
            tag_lines.append(lines[m][good])
            tag_vals.append(v[good])
        else:
            chunk.frames[name] = df
            chunk.frame_lines[name] = lines[m]
            chunk.frame_ok[name] = ok[m]
    chunk.tag_lines = np.concatenate(tag_lines)
    chunk.tag_values = np.concatenate(tag_vals)
    return chunk


def _family_vars(name: str, df: _Frame) -> dict:
    """Decoded variables of one family: name -> (values, attrs); '_tod' and '_date' private."""
    v: dict = {}
    if name == "GGA":
        v["_tod"] = _tod(_num(df, 1))
        v["lat"] = (_deg(_num(df, 2), _char(df, 3), "S"), _attrs("degrees_north", "latitude", "latitude"))
        v["lon"] = (_deg(_num(df, 4), _char(df, 5), "W"), _attrs("degrees_east", "longitude", "longitude"))
        v["quality"] = (_num(df, 6), _attrs("1", "GPS fix quality indicator (0 invalid, 1 GPS, 2 DGPS, 4 RTK, ...)"))
        v["n_satellites"] = (_num(df, 7), _attrs("1", "satellites in use"))
        v["hdop"] = (_num(df, 8), _attrs("1", "horizontal dilution of precision"))
        v["altitude"] = (_num(df, 9), _attrs("m", "antenna altitude above the geoid"))
        v["geoid_separation"] = (_num(df, 11), _attrs("m", "geoid separation"))
        v["dgps_age"] = (_num(df, 13), _attrs("s", "age of differential corrections"))
    elif name == "RMC":
        v["_tod"] = _tod(_num(df, 1))
        dd = _num(df, 9)
        v["_date"] = dd
        v["status_valid"] = (_char(df, 2) == "A", _attrs("1", "RMC status A (valid)"))
        v["lat"] = (_deg(_num(df, 3), _char(df, 4), "S"), _attrs("degrees_north", "latitude", "latitude"))
        v["lon"] = (_deg(_num(df, 5), _char(df, 6), "W"), _attrs("degrees_east", "longitude", "longitude"))
        v["speed_over_ground"] = (_num(df, 7) * _KNOT, _attrs("m s-1", "speed over ground"))
        v["course_over_ground"] = (_num(df, 8), _attrs(
            "degree", "course over ground, clockwise from true north"))
    elif name == "VTG":
        v["course_true"] = (_num(df, 1), _attrs("degree", "course over ground, clockwise from true north"))
        v["course_magnetic"] = (_num(df, 3), _attrs("degree", "course over ground, clockwise from magnetic north"))
        v["speed_over_ground"] = (_num(df, 5) * _KNOT, _attrs("m s-1", "speed over ground"))
    elif name == "ZDA":
        v["_tod"] = _tod(_num(df, 1))
        day, mon, yr = _num(df, 2), _num(df, 3), _num(df, 4)
        v["_date"] = np.where(np.isfinite(day + mon + yr), day * 10000 + mon * 100 + (yr % 100), np.nan)
        v["_year"] = yr
        v["zone_hours"] = (_num(df, 5), _attrs("h", "local zone hours"))
        v["zone_minutes"] = (_num(df, 6), _attrs("min", "local zone minutes"))
    elif name == "HDT":
        v["heading"] = (_num(df, 1), _attrs("degree", "true heading, clockwise from true north",
                                            "platform_orientation"))
    elif name == "HDG":
        v["heading"] = (_num(df, 1), _attrs("degree", "magnetic sensor heading, clockwise from magnetic north"))
        dev = _num(df, 2)
        var = _num(df, 4)
        v["deviation"] = (np.where(_char(df, 3) == "W", -dev, dev), _attrs("degree", "magnetic deviation, east positive"))
        v["variation"] = (np.where(_char(df, 5) == "W", -var, var), _attrs("degree", "magnetic variation, east positive"))
    elif name == "ATT":
        v["seconds_of_week"] = (_num(df, 2), _attrs("s", "GPS time of week"))
        v["heading"] = (_num(df, 3), _attrs("degree", "GPS-attitude heading, clockwise from true north",
                                            "platform_orientation"))
        v["pitch"] = (_num(df, 4), _attrs("degree", "pitch", "platform_pitch"))
        v["roll"] = (_num(df, 5), _attrs("degree", "roll", "platform_roll"))
        v["mrms"] = (_num(df, 6), _attrs("m", "phase measurement rms error"))
        v["brms"] = (_num(df, 7), _attrs("m", "baseline rms error"))
        v["reacquisition"] = (_num(df, 8), _attrs("1", "attitude reset / reacquisition flag (0 good, 1 reset)"))
    elif name == "PAT":
        # $PASHR,PAT,time,... has one more leading field than $GPPAT,time,...
        sh = np.where(_char(df, 0) == "PASHR", 1, 0)
        out = {}
        for kk in range(1, 14):
            a = _num(df, kk)
            b = _num(df, kk + 1)
            out[kk] = np.where(sh == 1, b, a)
        ns = np.where(sh == 1, _char(df, 4), _char(df, 3))
        ew = np.where(sh == 1, _char(df, 6), _char(df, 5))
        v["_tod"] = _tod(out[1])
        v["lat"] = (_deg(out[2], ns, "S"), _attrs("degrees_north", "latitude", "latitude"))
        v["lon"] = (_deg(out[4], ew, "W"), _attrs("degrees_east", "longitude", "longitude"))
        v["altitude"] = (out[6], _attrs("m", "antenna altitude"))
        v["heading"] = (out[7], _attrs("degree", "GPS-attitude heading, clockwise from true north",
                                       "platform_orientation"))
        v["pitch"] = (out[8], _attrs("degree", "pitch", "platform_pitch"))
        v["roll"] = (out[9], _attrs("degree", "roll", "platform_roll"))
        v["mrms"] = (out[10], _attrs("m", "phase measurement rms error"))
        v["brms"] = (out[11], _attrs("m", "baseline rms error"))
        v["reacquisition"] = (out[12], _attrs("1", "attitude reset / reacquisition flag (0 good, 1 reset)"))
    elif name == "POSMV":
        v["_tod"] = _tod(_num(df, 1))
        v["heading"] = (_num(df, 2), _attrs("degree", "true heading, clockwise from true north",
                                            "platform_orientation"))
        v["roll"] = (_num(df, 4), _attrs("degree", "roll", "platform_roll"))
        v["pitch"] = (_num(df, 5), _attrs("degree", "pitch", "platform_pitch"))
        v["heave"] = (_num(df, 6), _attrs("m", "heave"))
        v["roll_accuracy"] = (_num(df, 7), _attrs("degree", "roll accuracy"))
        v["pitch_accuracy"] = (_num(df, 8), _attrs("degree", "pitch accuracy"))
        v["heading_accuracy"] = (_num(df, 9), _attrs("degree", "heading accuracy"))
        v["aiding_flag"] = (_num(df, 10), _attrs("1", "GPS aiding quality flag"))
        v["gams_flag"] = (_num(df, 11), _attrs("1", "IMU / GAMS heading-aiding status flag"))
    elif name == "PSXN20":
        v["position_quality"] = (_num(df, 2), _attrs("1", "horizontal position quality (0 normal)"))
        v["height_quality"] = (_num(df, 3), _attrs("1", "height quality (0 normal)"))
        v["heading_quality"] = (_num(df, 4), _attrs("1", "heading quality (0 normal)"))
        v["attitude_quality"] = (_num(df, 5), _attrs("1", "roll and pitch quality (0 normal)"))
    elif name == "PSXN23":
        v["roll"] = (_num(df, 2), _attrs("degree", "roll", "platform_roll"))
        v["pitch"] = (_num(df, 3), _attrs("degree", "pitch", "platform_pitch"))
        v["heading"] = (_num(df, 4), _attrs("degree", "true heading, clockwise from true north",
                                            "platform_orientation"))
        v["heave"] = (_num(df, 5), _attrs("m", "heave"))
    elif name == "PADCP":
        ens = _num(df, 1)
        v["ensemble_number"] = (np.where(np.isfinite(ens), ens, -1).astype(np.int64),
                                _attrs("1", "ADCP ensemble number"))
        ymd = _num(df, 2)
        tod = _tod(_num(df, 3))
        ok = np.isfinite(ymd) & np.isfinite(tod)
        y = np.where(ok, ymd // 10000, 1970).astype(np.int64)
        mo = np.where(ok, ymd // 100 % 100, 1).astype(np.int64)
        d = np.where(ok, ymd % 100, 1).astype(np.int64)
        pc = _dates(y, mo, d, ok) + _seconds(np.where(ok, tod, 0.0))
        off = _num(df, 4)
        v["pc_time"] = (pc, _attrs("", "PC clock time of the ensemble (not UTC)"))
        v["pc_clock_offset"] = (off, _attrs("s", "PC clock offset from UTC (PC minus UTC)"))
        utc = pc - _seconds(np.where(np.isfinite(off), off, 0.0))
        utc[~np.isfinite(off)] = np.datetime64("NaT")
        v["time"] = (utc, _attrs("", "UTC time of the ensemble: pc_time minus pc_clock_offset", "time"))
    return v


_MAX_LISTED = 1000  # line numbers listed per attribute


def _listed(parts: list) -> np.ndarray:
    """1-based line numbers (at most the first _MAX_LISTED) as an int64 array attribute."""
    if not parts:
        return np.zeros(0, np.int64)
    return (np.concatenate(parts)[:_MAX_LISTED] + 1).astype(np.int64)


def _seconds(s: np.ndarray) -> np.ndarray:
    """Seconds (float) to timedelta64[ns], exact for large values such as unix times."""
    s = np.asarray(s, float)
    ok = np.isfinite(s) & (np.abs(s) < 9.0e9)  # beyond ~2255 (or NaN, inf: damaged text): NaT
    z = np.where(ok, s, 0.0)
    whole = np.floor(z)
    frac = np.rint((z - whole) * 1e9).astype(np.int64)
    out = (whole.astype(np.int64) * 1_000_000_000 + frac).astype("timedelta64[ns]")
    out[~ok] = np.timedelta64("NaT")
    return out


def _dates(y, mo, d, ok) -> np.ndarray:
    """datetime64[ns] midnight of y-mo-d (NaT where not ok or invalid)."""
    y, mo, d = (np.asarray(x, np.int64) for x in (y, mo, d))
    ok = ok & (mo >= 1) & (mo <= 12) & (d >= 1) & (d <= 31) & (y >= 1970) & (y <= 2200)
    m = np.where(ok, (y - 1970) * 12 + mo - 1, 0).astype("datetime64[M]")
    day = m.astype("datetime64[D]") + np.where(ok, d - 1, 0).astype("timedelta64[D]")
    ok &= day.astype("datetime64[M]") == m
    out = day.astype("datetime64[ns]")
    out[~ok] = np.datetime64("NaT")
    return out


def _nearest_ref(lines: np.ndarray, ref_lines: np.ndarray, ref_time: np.ndarray) -> np.ndarray:
    """Reference time of the nearest preceding reference line (following when none precedes)."""
    if not ref_lines.size:
        return np.full(lines.size, np.datetime64("NaT"), "datetime64[ns]")
    i = np.searchsorted(ref_lines, lines, side="right") - 1
    return ref_time[np.maximum(i, 0)]


def _date_tod(tod: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Time of day (s) on the day of `ref`, moved by a day to lie within 12 h of `ref`."""
    ok = np.isfinite(tod) & ~np.isnat(ref)
    day = ref.astype("datetime64[D]").astype("datetime64[ns]")
    t = day + _seconds(np.where(ok, tod, 0.0))
    diff = (t - ref).astype(np.int64) / 1e9
    shift = np.where(diff > 43200, -1, np.where(diff < -43200, 1, 0))
    t = t + shift.astype("timedelta64[D]").astype("timedelta64[ns]")
    t[~ok] = np.datetime64("NaT")
    return t


def read_nmea(path: str | os.PathLike, *, checksum: Literal["drop", "keep", "raise"] = "drop",
              date: str | np.datetime64 | None = None,
              yearbase: int | None = None) -> dict[str, xr.Dataset]:
    """Read an NMEA log into one Dataset per sentence family.

    Parameters
    ----------
    path : str or path-like
        Text log: plain NMEA, VmDas N1R/N2R (with ``$PADCP`` tags) or UHDAS-style time-tagged
        (``$UNIXD`` lines or a leading time before each ``$``). Never modified.
    checksum : {"drop", "keep", "raise"}, keyword-only
        What to do with sentences whose ``*hh`` checksum is wrong: drop and count them (default),
        keep them with ``checksum_ok`` False, or raise :class:`NMEAChecksumError`.
    date : str or numpy.datetime64, optional, keyword-only
        UTC date (``"2020-08-19"``) for time-of-day sentences when the log has no ZDA/RMC,
        unix-time tags or ``$PADCP`` lines to date them.
    yearbase : int, optional, keyword-only
        Year base of decimal-day (dday) time tags; without it such tags are given as
        ``tag_dday`` (days) instead of ``tag_time``.

    Returns
    -------
    dict of str to xarray.Dataset
        Keyed by family (:data:`FAMILIES`), only families present. Each Dataset has dim
        ``record`` and coordinate ``line``; attributes ``n_lines`` (all lines of the file),
        ``n_bad_checksum`` and ``n_malformed`` (dropped lines of this family),
        ``dropped_lines`` (their 1-based line numbers, the first 1000),
        ``n_bad_checksum_total``, ``n_unrecognised`` (non-empty lines of no known family),
        ``unrecognised_lines`` and ``source_file``.

    Raises
    ------
    FileNotFoundError
        `path` is not a file.
    NMEAChecksumError
        A bad checksum with ``checksum="raise"`` (the message gives the line number).
    ValueError
        An unknown `checksum` policy. No file content raises: damaged lines are dropped and
        counted.
    """
    if checksum not in ("drop", "keep", "raise"):
        raise ValueError(f"checksum must be 'drop', 'keep' or 'raise'; found {checksum!r}")
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileNotFoundError(f"no NMEA file at {p}")
    frames: dict[str, list] = {f: [] for f in FAMILIES}
    flines: dict[str, list] = {f: [] for f in FAMILIES}
    fok: dict[str, list] = {f: [] for f in FAMILIES}
    n_bad = {f: 0 for f in FAMILIES}
    n_malformed = {f: 0 for f in FAMILIES}
    dropped: dict[str, list] = {f: [] for f in FAMILIES}
    unrec_lines = []
    tag_l, tag_v = [], []
    n_lines = 0
    n_unrec = 0
    n_bad_total = 0
    with open(p, "rb") as fh:
        rest = b""
        while True:
            block = fh.read(_CHUNK)
            data = rest + block
            if block and data.endswith(b"\r"):  # a CR LF pair may straddle the read
                data, hold = data[:-1], b"\r"
            else:
                hold = b""
            # CR LF, LF and a lone CR all end a line (mixed and CR-only logs)
            if not _FAST or _lone_cr(data):
                data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
            # else (fast path) only CR LF pairs: the CR before each LF is stripped per line
            if not block:
                if not data:
                    break
                cut = len(data)
            else:
                cut = data.rfind(b"\n") + 1
                if cut == 0:
                    rest = data + hold
                    continue
            piece, rest = data[:cut], data[cut:] + hold
            n_here = piece.count(b"\n")
            n_lines += n_here + (0 if piece.endswith(b"\n") else 1)
            if not piece.endswith(b"\n"):  # the last line of a file without a final newline
                piece += b"\n"
                n_here += 1
            b = np.frombuffer(piece, np.uint8)
            ch = _split_chunk(b, n_lines - n_here, checksum, _FAST)
            bad = ~ch.ok
            if checksum == "raise" and bad.any():
                first = int(ch.lines[np.flatnonzero(bad)[0]]) + 1
                raise NMEAChecksumError(f"{p}: bad NMEA checksum on line {first}; use "
                                        f"checksum='drop' or 'keep' to read past it")
            n_bad_total += int(bad.sum())
            n_unrec += ch.n_unrecognised
            if sum(x.size for x in unrec_lines) < _MAX_LISTED:
                unrec_lines.append(ch.unrecognised_lines)
            for k, name in enumerate(FAMILIES):
                is_k = ch.code == k
                if not is_k.any():
                    continue
                if checksum == "drop":
                    n_bad[name] += int(np.sum(is_k & bad))
                got = ch.frame_lines.get(name)
                considered = is_k & (ch.ok | (checksum == "keep"))
                n_malformed[name] += int(considered.sum()) - (0 if got is None else got.size)
                lost = np.setdiff1d(ch.lines[is_k], np.zeros(0, np.int64) if got is None else got,
                                    assume_unique=True)
                if lost.size and sum(x.size for x in dropped[name]) < _MAX_LISTED:
                    dropped[name].append(lost)
                if got is not None:
                    frames[name].append(_family_vars(name, ch.frames[name]))
                    flines[name].append(got)
                    fok[name].append(ch.frame_ok[name])
            tag_l.append(ch.tag_lines)
            tag_v.append(ch.tag_values)
            if not block:
                break
    tag_lines = np.concatenate(tag_l) if tag_l else np.zeros(0, np.int64)
    tag_vals = np.concatenate(tag_v) if tag_l else np.zeros(0)
    order = np.argsort(tag_lines, kind="stable")
    tag_lines, tag_vals = tag_lines[order], tag_vals[order]
    # tag values to times
    tag_time = None
    if tag_vals.size:
        unix = tag_vals > 1e8
        tag_time = np.full(tag_vals.size, np.datetime64("NaT"), "datetime64[ns]")
        tag_time[unix] = np.datetime64("1970-01-01", "ns") + _seconds(tag_vals[unix])
        if yearbase is not None:
            origin = np.datetime64(f"{int(yearbase):04d}-01-01", "ns")
            tag_time[~unix] = origin + _seconds(tag_vals[~unix] * 86400.0)
    merged = {}
    for name in FAMILIES:
        if not frames[name]:
            continue
        parts = frames[name]
        merged[name] = ({k: np.concatenate([pt[k][0] if isinstance(pt[k], tuple) else pt[k]
                                            for pt in parts])
                         for k in parts[0]},
                        {k: parts[0][k][1] for k in parts[0] if isinstance(parts[0][k], tuple)},
                        np.concatenate(flines[name]), np.concatenate(fok[name]))
    # date references: ZDA / RMC full times, else unix tags, else PADCP UTC, else `date`
    ref_l, ref_t = [], []
    for name in ("ZDA", "RMC"):
        if name in merged:
            vals, _, lines, _ = merged[name]
            dd = vals["_date"]
            ok = np.isfinite(dd) & np.isfinite(vals["_tod"])
            dd_i = np.where(ok, dd, 10170).astype(np.int64)
            if name == "ZDA":
                yr = np.where(ok, vals["_year"], 1970).astype(np.int64)
            else:
                yy = dd_i % 100
                yr = np.where(yy < 80, 2000 + yy, 1900 + yy)
            d0 = _dates(yr, dd_i // 100 % 100, dd_i // 10000, ok)
            full = d0 + _seconds(np.where(ok, vals["_tod"], 0.0))
            full[np.isnat(d0)] = np.datetime64("NaT")
            vals["time"] = full
            good = ~np.isnat(full)
            ref_l.append(lines[good])
            ref_t.append(full[good])
    if not ref_l and tag_time is not None and np.any(~np.isnat(tag_time)):
        g = ~np.isnat(tag_time)
        ref_l.append(tag_lines[g])
        ref_t.append(tag_time[g])
    if not ref_l and "PADCP" in merged:
        vals, _, lines, _ = merged["PADCP"]
        g = ~np.isnat(vals["time"])
        ref_l.append(lines[g])
        ref_t.append(vals["time"][g])
    if ref_l:
        rl = np.concatenate(ref_l)
        rt = np.concatenate(ref_t)
        o = np.argsort(rl, kind="stable")
        rl, rt = rl[o], rt[o]
    else:
        rl = np.zeros(0, np.int64)
        rt = np.zeros(0, "datetime64[ns]")
    fallback = None if date is None else np.datetime64(date, "D").astype("datetime64[ns]")
    padcp = merged.get("PADCP")
    out: dict[str, xr.Dataset] = {}
    for name, (vals, attrs, lines, okf) in merged.items():
        data = {}
        if "_tod" in vals and name not in ("ZDA", "RMC"):
            ref = _nearest_ref(lines, rl, rt)
            if fallback is not None:
                ref = np.where(np.isnat(ref), fallback + np.timedelta64(12, "h"), ref)
            t = _date_tod(vals["_tod"], ref)
            data["time"] = (("record",), t, _attrs("", "UTC time of the sentence", "time"))
            data["time_of_day"] = (("record",), vals["_tod"], _attrs("s", "UTC time of day in the sentence"))
        elif name in ("ZDA", "RMC"):
            data["time"] = (("record",), vals["time"], _attrs("", "UTC time of the sentence", "time"))
        for k, arr in vals.items():
            if not k.startswith("_") and k not in data:
                data[k] = (("record",), arr, attrs[k])
        if tag_vals.size:
            i = np.searchsorted(tag_lines, lines, side="right") - 1
            has = i >= 0
            if tag_time is not None and (yearbase is not None or np.all(tag_vals > 1e8)):
                tt = np.where(has, tag_time[np.maximum(i, 0)], np.datetime64("NaT"))
                data["tag_time"] = (("record",), tt.astype("datetime64[ns]"), _attrs(
                    "", "logging-computer time tag of the sentence (UHDAS style)", "time"))
            else:
                data["tag_dday"] = (("record",), np.where(has, tag_vals[np.maximum(i, 0)], np.nan),
                                    _attrs("days", "time tag of the sentence, decimal day (no yearbase given)"))
        if padcp is not None and name != "PADCP":
            pv, _, pl, _ = padcp
            i = np.searchsorted(pl, lines, side="right") - 1
            data["adcp_ensemble"] = (("record",), np.where(
                i >= 0, pv["ensemble_number"][np.maximum(i, 0)], -1), _attrs(
                "1", "ensemble number of the preceding $PADCP tag (-1: none)"))
        if checksum == "keep":
            data["checksum_ok"] = (("record",), okf, _attrs("1", "checksum valid or absent"))
        ds = xr.Dataset({k: xr.Variable(*v) for k, v in data.items()},
                        coords={"line": ("record", lines + 1, _attrs("1", "line number in the file, 1-based"))})
        ds.attrs = {
            "family": name,
            "source_file": str(p),
            "n_lines": n_lines,
            "n_bad_checksum": n_bad[name],
            "n_malformed": n_malformed[name],
            "n_bad_checksum_total": n_bad_total if checksum == "drop" else 0,
            "n_unrecognised": n_unrec,
            "dropped_lines": _listed(dropped[name]),
            "unrecognised_lines": _listed(unrec_lines),
            "checksum_policy": checksum,
        }
        out[name] = ds
    return out
