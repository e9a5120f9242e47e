"""The per-ping index of a UHDAS ``.raw`` file (``.raw.log.bin``, else ``.raw.log``) and its match
to the PD0 ensembles the reader decoded.

The logger ``ser_bin`` (``serial_c/ser_bin.c``, ``ser_subs.c`` ``write_block``) writes, for every
ensemble it receives, one record of six float64: ``unix_dday`` (PC realtime clock when the first
bytes of the ensemble arrived, decimal day of the logging year base), ``offset`` and ``n_bytes`` (of
the ensemble in the ``.raw`` file), ``pingnum`` (the ensemble number, -1 when the logger did not
check the ensemble), ``instrument_dday`` (the ADCP's own clock, 1e38 when unchecked) and
``monotonic_dday`` (the monotonic clock at the same moment). The text ``.raw.log`` has the same
numbers, ``%.7f`` days (8.6 ms): ``pc offset n_bytes [pingnum pingdday] monotonic``; old logs
have five columns without the monotonic clock, for which the instrument clock stands in (as
pycurrents ``scripts/make_rawlogbin.py`` does), and logs written after ``$PYRTM`` came in a
seventh, the year base.

Matching: the ensemble number is read from the ``.raw`` bytes at each record's offset (the second
data type of the ensemble, bytes 2, 3 and 11, as ``ser_subs.c`` ``get_pingnum``) where the bytes
there are a whole ensemble with a valid checksum, and the decoded ensembles are matched to the
records by ensemble number (repeated numbers in order). Records whose bytes are damaged, and
ensembles without a record, are dropped and counted.
"""

from __future__ import annotations

import gzip
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adcpkit.io.uhdas.binfile import read_binfile, read_binfile_ends

__all__ = ["PING_COLUMNS", "PingIndex", "read_ping_index", "read_ping_index_ends", "ensemble_numbers_at",
           "match_ensembles"]

#: Columns of the ``.raw.log.bin`` records.
PING_COLUMNS = ("unix_dday", "offset", "n_bytes", "pingnum", "instrument_dday", "monotonic_dday")


@dataclass
class PingIndex:
    """The records of a ping index.

    Attributes
    ----------
    columns : dict of str to numpy.ndarray
        :data:`PING_COLUMNS` (float64); ``yearbase`` too when the text log has it.
    n_damaged : int
        Records dropped: unreadable text lines, a partial binary record at the end.
    """

    columns: dict
    n_damaged: int = 0

    @property
    def n(self) -> int:
        """Number of records."""
        return int(self.columns["offset"].size)


def _from_text_rows(rows: list[list[str]]) -> tuple[dict, int]:
    cols = {c: [] for c in PING_COLUMNS}
    cols["yearbase"] = []
    bad = 0
    for f in rows:
        try:
            v = [float(x) for x in f]
        except ValueError:
            bad += 1
            continue
        if len(v) == 6:
            pc, off, nb, pn, idd, mono, yb = *v, np.nan
        elif len(v) == 7:
            pc, off, nb, pn, idd, mono, yb = v
        elif len(v) == 5:  # before the monotonic clock: the instrument clock stands in
            pc, off, nb, pn, idd = v
            mono, yb = idd, np.nan
        elif len(v) == 4:  # logger without ensemble checks: no ping number or instrument clock
            pc, off, nb, mono = v
            pn, idd, yb = -1.0, 1e38, np.nan
        else:
            bad += 1
            continue
        for c, x in zip(PING_COLUMNS + ("yearbase",), (pc, off, nb, pn, idd, mono, yb)):
            cols[c].append(x)
    return {c: np.array(v, float) for c, v in cols.items()}, bad


def read_ping_index(path: str | os.PathLike) -> PingIndex:
    """Read a ``.raw.log.bin`` (binfile) or ``.raw.log`` (text) ping index.

    Parameters
    ----------
    path : str or path-like
        The index file (never modified).

    Returns
    -------
    PingIndex
    """
    path = Path(os.fspath(path))
    if path.name.lower().endswith((".bin", ".bin.gz")):
        bf = read_binfile(path)
        cols = {c: bf.column(c).copy() for c in PING_COLUMNS}
        return PingIndex(cols, bf.n_partial)
    opener = gzip.open if path.suffix.lower() == ".gz" else open
    with opener(path, "rb") as fh:
        text = fh.read().decode("ascii", errors="replace").replace("\r", "\n")
    lines = text.split("\n")
    cut = int(bool(lines[-1].strip()))  # a last line without its newline: cut by the logger
    rows = [ln.split() for ln in lines[:len(lines) - 1] if ln.strip()]
    cols, bad = _from_text_rows(rows)
    return PingIndex(cols, bad + cut)


def read_ping_index_ends(path: str | os.PathLike) -> PingIndex:
    """The first and last records of a ping index, without reading the rest (text indexes:
    from their first and last 4 kB; gzip indexes are read whole)."""
    path = Path(os.fspath(path))
    if path.name.lower().endswith((".bin", ".bin.gz")):
        bf = read_binfile_ends(path, 1)
        return PingIndex({c: bf.column(c).copy() for c in PING_COLUMNS})
    if path.suffix.lower() == ".gz":
        full = read_ping_index(path).columns
        n = full["offset"].size
        return PingIndex({c: v[[0, n - 1]] if n else v for c, v in full.items()})
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(4096)
        fh.seek(max(size - 4096, 0))
        tail = fh.read(4096)
    lines = [ln for ln in head.decode("ascii", "replace").splitlines()[:-1] if ln.strip()][:1]
    last = [ln for ln in tail.decode("ascii", "replace").splitlines()[1:] if ln.strip()][-1:]
    cols, _ = _from_text_rows([ln.split() for ln in lines + last])
    return PingIndex(cols)


def ensemble_numbers_at(raw: np.ndarray, offsets: np.ndarray, n_bytes: np.ndarray) -> np.ndarray:
    """The ensemble number of the PD0 ensemble at each byte offset of `raw`, -1 where the bytes
    there are not a whole ensemble of that length with a valid checksum.

    Parameters
    ----------
    raw : numpy.ndarray of uint8
        The ``.raw`` file's bytes.
    offsets, n_bytes : numpy.ndarray
        Offset and length (with the 2-byte checksum) of each ensemble, bytes.
    """
    off = np.asarray(offsets, np.float64)
    nb = np.asarray(n_bytes, np.float64)
    out = np.full(off.size, -1, np.int64)
    ok = np.isfinite(off) & np.isfinite(nb) & (off >= 0) & (nb >= 30) & (off + nb <= raw.size)
    o = np.where(ok, off, 0).astype(np.int64)
    n = np.where(ok, nb, 0).astype(np.int64)

    def at(pos):
        return raw[np.clip(pos, 0, max(raw.size - 1, 0))].astype(np.int64)

    if raw.size == 0:
        return out
    ok &= (at(o) == 0x7F) & (at(o + 1) == 0x7F) & ((at(o + 2) | at(o + 3) << 8) == n - 2)
    cs = at(o + n - 2) | at(o + n - 1) << 8
    cand = np.flatnonzero(ok)
    for length in np.unique(n[cand]):  # the checksums, by ensemble length, in blocks of rows
        rows = cand[n[cand] == length]
        cols = np.arange(int(length) - 2)
        for a in range(0, rows.size, 2048):
            r = rows[a:a + 2048]
            sums = raw[o[r][:, None] + cols].sum(axis=1, dtype=np.int64)
            ok[r] = (sums % 65536) == cs[r]
    vl = at(o + 8) | at(o + 9) << 8  # offset of the second data type (the variable leader)
    ok &= (vl > 0) & (vl + 12 <= n)
    ens = at(o + vl + 2) | at(o + vl + 3) << 8 | at(o + vl + 11) << 16
    out[ok] = ens[ok]
    return out


def match_ensembles(decoded: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The record of each decoded ensemble: the record with the same ensemble number, the k-th
    occurrence of a number to its k-th record; -1 where there is none.

    Parameters
    ----------
    decoded : numpy.ndarray of int
        Ensemble numbers of the decoded ensembles, in file order.
    rows : numpy.ndarray of int
        Ensemble numbers of the records (:func:`ensemble_numbers_at`; -1: damaged), in order.
    """
    decoded = np.asarray(decoded, np.int64)
    rows = np.asarray(rows, np.int64)

    def keyed(x):
        o = np.argsort(x, kind="stable")
        xs = x[o]
        first = np.r_[0, np.flatnonzero(xs[1:] != xs[:-1]) + 1]
        rank = np.arange(xs.size) - np.repeat(first, np.diff(np.r_[first, xs.size]))
        key = np.empty(x.size, np.int64)
        key[o] = rank
        return key

    out = np.full(decoded.size, -1, np.int64)
    valid = np.flatnonzero(rows >= 0)
    if not valid.size or not decoded.size:
        return out
    rk = keyed(rows[valid])
    dk = keyed(decoded)
    big = np.int64(1) << 32
    rkey = rows[valid] * big + rk
    dkey = decoded * big + dk
    o = np.argsort(rkey)
    i = np.clip(np.searchsorted(rkey[o], dkey), 0, o.size - 1)
    hit = rkey[o][i] == dkey
    out[hit] = valid[o[i[hit]]]
    return out
