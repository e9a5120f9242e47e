"""The header walk of a PD0 file: finding the ensembles, checking their checksums, and the
:class:`PD0Report` of what was found.

Every ``0x7F7F`` (ensemble) and ``0x7F79`` (TRDI auxiliary record) pair of bytes is a candidate;
a candidate is valid when its byte count fits in the file and the checksum (sum of the
ensemble's bytes modulo 65536, stored in the two bytes after it) matches. Checksums come from one
chunked cumulative sum over the file, not a loop over ensembles. Valid ``0x7F7F`` ensembles whose
data-type offsets are inconsistent are rejected (``bad_header``). Overlaps are resolved in file
order. Bytes not covered by a valid record are classified: a plausible header whose ensemble
does not fit before the next valid record is ``truncated``, one that fits but fails its checksum
is ``bad_checksum``, anything else is ``junk``. ``0x7F79`` records are counted and skipped.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from adcpkit.io.pd0._helpers import _read_bytes, _u16

__all__ = ["ANOMALY_KINDS", "BlockLayout", "HeaderWalk", "PD0Report", "scan_pd0", "walk_headers"]

#: Kinds of anomaly reported by the header walk and the decoder.
ANOMALY_KINDS = ("bad_checksum", "truncated", "bad_header", "junk", "no_leader", "short_block")

_CHUNK = 1 << 22  # bytes per chunk of the candidate search and the checksum prefix sums


@dataclass(frozen=True, slots=True)
class PD0Report:
    """What the header walk and the decoder found in a PD0 file.

    Attributes
    ----------
    path : str
        The file read.
    file_size : int
        Size of the file, bytes.
    n_ensembles : int
        Ensembles decoded (all profiles).
    n_profiles : int
        Number of distinct profile configurations found.
    n_bad_checksum : int
        Plausible ensemble headers whose checksum did not match (ensemble skipped).
    n_truncated : int
        Ensembles cut short by the end of the file or by the next valid header (skipped).
    n_bad_header : int
        Ensembles with a valid checksum but inconsistent data-type offsets (skipped).
    n_skipped : int
        Valid ensembles not decoded because they lack a fixed or variable leader.
    n_junk_regions : int
        Stretches of bytes that belong to no recognisable record (for example an ensemble whose
        header was zeroed, or padding).
    n_junk_bytes : int
        Total length of those stretches, bytes.
    n_short_blocks : int
        Data blocks shorter than the configuration requires (that block is NaN in its ensemble;
        the ensemble is kept).
    n_7f79_records : int
        Valid ``0x7F79`` auxiliary records, skipped (not anomalies).
    anomalies : tuple of (int, str)
        ``(byte_offset, kind)`` for every anomaly, in file order; kinds are ``bad_checksum``,
        ``truncated``, ``bad_header``, ``junk``, ``no_leader``, ``short_block``.
    """

    path: str
    file_size: int
    n_ensembles: int
    n_profiles: int
    n_bad_checksum: int
    n_truncated: int
    n_bad_header: int
    n_skipped: int
    n_junk_regions: int
    n_junk_bytes: int
    n_short_blocks: int
    n_7f79_records: int
    anomalies: tuple[tuple[int, str], ...] = field(default=())

    @property
    def n_bad_ensembles(self) -> int:
        """Damaged ensembles lost: bad checksum + truncated + bad header."""
        return self.n_bad_checksum + self.n_truncated + self.n_bad_header

    @property
    def clean(self) -> bool:
        """True when nothing at all was skipped or damaged."""
        return not self.anomalies

    def summary(self) -> str:
        """One-paragraph text summary (the ``pd0_report`` attribute of the Datasets)."""
        text = (f"{self.n_ensembles} ensembles decoded in {self.n_profiles} profile(s) from "
                f"{self.file_size} bytes; {self.n_bad_checksum} bad checksum, {self.n_truncated} "
                f"truncated, {self.n_bad_header} bad header, {self.n_skipped} without leaders, "
                f"{self.n_junk_regions} junk regions ({self.n_junk_bytes} bytes), "
                f"{self.n_short_blocks} short blocks, {self.n_7f79_records} 0x7F79 records skipped")
        if self.anomalies:
            shown = ", ".join(f"{kind}@{off}" for off, kind in self.anomalies[:20])
            more = f" (+{len(self.anomalies) - 20} more)" if len(self.anomalies) > 20 else ""
            text += f". Anomalies (kind@byte offset): {shown}{more}"
        return text

    def to_attrs(self) -> dict[str, int | str]:
        """Counts as netCDF-safe Dataset attributes."""
        return {
            "n_bad_ensembles": self.n_bad_ensembles,
            "n_skipped_ensembles": self.n_skipped,
            "n_bad_checksum": self.n_bad_checksum,
            "n_truncated_ensembles": self.n_truncated,
            "n_bad_header": self.n_bad_header,
            "n_junk_regions": self.n_junk_regions,
            "n_junk_bytes": self.n_junk_bytes,
            "n_short_blocks": self.n_short_blocks,
            "n_7f79_records": self.n_7f79_records,
            "pd0_report": self.summary(),
        }


@dataclass(frozen=True, slots=True)
class BlockLayout:
    """The block table shared by every ensemble of a regular file.

    Attributes
    ----------
    offsets : numpy.ndarray
        Offset of each data block from the start of its ensemble, bytes (int64).
    lengths : numpy.ndarray
        Length of each block up to the next one or the checksum, bytes (int64).
    ids : numpy.ndarray
        Data-type ID of each block (int64).
    """

    offsets: np.ndarray
    lengths: np.ndarray
    ids: np.ndarray


@dataclass(frozen=True, slots=True)
class HeaderWalk:
    """The valid ensembles of a file and the table of their data blocks.

    Attributes
    ----------
    starts : numpy.ndarray
        Byte offset of each valid ``0x7F7F`` ensemble (int64), in file order.
    nbytes : numpy.ndarray
        Byte count of each ensemble (without its checksum).
    blk_ens, blk_addr, blk_id, blk_len : numpy.ndarray
        The block table, in file order: ensemble index, absolute byte address, data-type ID and
        length (bytes, up to the next block or the checksum) of every data block.
    anomalies : list of (int, str)
        ``(byte_offset, kind)`` of the walk's anomalies, sorted.
    n_7f79 : int
        Valid ``0x7F79`` records (skipped).
    record_starts : numpy.ndarray
        Byte offset of every accepted record (ensembles, bad headers, ``0x7F79``).
    layout : BlockLayout or None
        The one block table of every ensemble when the file is a regular run of ensembles of
        one layout (see :func:`walk_headers`), else None.
    n_regular : int
        Ensembles found by the fast path of a regular file (the run from the start of the
        file; 0 when the general walk did all).
    """

    starts: np.ndarray
    nbytes: np.ndarray
    blk_ens: np.ndarray
    blk_addr: np.ndarray
    blk_id: np.ndarray
    blk_len: np.ndarray
    anomalies: list
    n_7f79: int
    record_starts: np.ndarray
    layout: BlockLayout | None = None
    n_regular: int = 0


def _find_candidates(b: np.ndarray) -> np.ndarray:
    """Positions of ``7F 7F`` and ``7F 79`` byte pairs, int64, sorted."""
    out = []
    n = b.size
    for c0 in range(0, n - 1, _CHUNK):
        c1 = min(n, c0 + _CHUNK + 1)
        chunk = b[c0:c1]
        p = np.flatnonzero(chunk[:-1] == 0x7F)
        second = chunk[p + 1]
        p = p[(second == 0x7F) | (second == 0x79)]
        out.append(p.astype(np.int64) + c0)
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def _prefix_sums_at(b: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """``sum(b[:p]) mod 65536`` for every p in `pos` (int64, 0 <= p < len(b)), as uint16.

    One pass over the buffer: ``np.add.reduceat`` in uint16 (which wraps modulo 65536, exactly
    the PD0 checksum arithmetic) over the sorted distinct positions, then a short cumulative sum.
    """
    marks = np.arange(0, b.size, _CHUNK, dtype=np.int64)  # chunking bounds the uint16 cast
    uniq, inv = np.unique(np.concatenate([marks, pos]), return_inverse=True)
    inv = inv.reshape(-1)[marks.size:]
    seg = np.empty(uniq.size, np.uint16)
    cut = np.searchsorted(uniq, marks)
    for k, c0 in enumerate(marks):
        i0 = int(cut[k])
        i1 = int(cut[k + 1]) if k + 1 < marks.size else uniq.size
        c1 = min(b.size, int(c0) + _CHUNK)
        seg[i0:i1] = np.add.reduceat(b[c0:c1], uniq[i0:i1] - c0, dtype=np.uint16)
    at = np.zeros(uniq.size, np.uint16)
    np.cumsum(seg[:-1], dtype=np.uint16, out=at[1:])
    return at[inv]


def _block_table(b: np.ndarray, starts: np.ndarray, nbytes: np.ndarray):
    """Per data block of the ensembles at `starts`: ensemble index, position in the ensemble's
    offset table, offset, length; and the number of data types of each ensemble."""
    ndt = b[starts + 5].astype(np.int64)
    tot = int(ndt.sum())
    ens = np.repeat(np.arange(starts.size, dtype=np.int64), ndt)
    first = np.cumsum(ndt) - ndt
    j = np.arange(tot, dtype=np.int64) - np.repeat(first, ndt)
    off = _u16(b, starts[ens] + 6 + 2 * j)
    last = j == ndt[ens] - 1
    nxt = np.empty(tot, np.int64)
    nxt[:-1] = off[1:]
    nxt[last] = nbytes[ens[last]]
    return ens, j, off, nxt - off, ndt


def _match_checksums(b: np.ndarray, tc: np.ndarray, tnb: np.ndarray) -> np.ndarray:
    """Whether the checksum stored after each candidate record (at `tc`, `tnb` bytes) matches."""
    if not tc.size:
        return np.zeros(0, bool)
    sums = _prefix_sums_at(b, np.concatenate([tc, tc + tnb]))
    got = (sums[tc.size:] - sums[:tc.size]).astype(np.uint16)
    stored = _u16(b, tc + tnb).astype(np.uint16)
    return got == stored


def _classify_records(b: np.ndarray, vc: np.ndarray, vnb: np.ndarray, v7f: np.ndarray) -> np.ndarray:
    """Kind of each checksum-valid record: 0 ensemble, 1 bad header (inconsistent data-type
    offsets), 2 ``0x7F79`` record."""
    kind = np.where(v7f, 0, 2)
    e7 = np.flatnonzero(v7f)
    if e7.size:
        ens, j, off, length, nd = _block_table(b, vc[e7], vnb[e7])
        bad = (length < 2)
        bad |= (j == 0) & (off < 6 + 2 * nd[ens])
        badens = np.zeros(e7.size, bool)
        np.logical_or.at(badens, ens[bad], True)
        kind[e7[badens]] = 1
    return kind


def _resolve_overlaps(vc: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Which records to keep when they overlap: in file order, a record starting inside the
    previous kept one loses (spurious in-data candidates lose to the enclosing record)."""
    keep = np.ones(vc.size, bool)
    if vc.size > 1 and np.any(vc[1:] < ends[:-1]):
        last_end = -1
        for i in range(vc.size):
            if vc[i] < last_end:
                keep[i] = False
            else:
                last_end = ends[i]
    return keep


def _classify_gaps(n: int, vc: np.ndarray, ends: np.ndarray, hdr: np.ndarray,
                   hdr_nb: np.ndarray) -> list[tuple[int, str]]:
    """``junk``, ``bad_checksum`` and ``truncated`` anomalies in the bytes between the kept
    records, from the plausible ensemble headers `hdr` (byte counts `hdr_nb`) found there."""
    anomalies: list[tuple[int, str]] = []
    gap_lo = np.concatenate([[0], ends])
    gap_hi = np.concatenate([vc, [n]])
    gaps = np.flatnonzero(gap_hi > gap_lo)
    for g in gaps:
        g0, g1 = int(gap_lo[g]), int(gap_hi[g])
        cursor = g0
        i0 = int(np.searchsorted(hdr, g0, side="left"))
        i1 = int(np.searchsorted(hdr, g1, side="left"))
        for c, cnb in zip(hdr[i0:i1].tolist(), hdr_nb[i0:i1].tolist()):
            if c < cursor:
                continue
            if c > cursor:
                anomalies.append((cursor, "junk"))
            if c + cnb + 2 <= g1:
                anomalies.append((c, "bad_checksum"))
                cursor = c + cnb + 2
            else:
                anomalies.append((c, "truncated"))
                cursor = g1
        if cursor < g1:
            anomalies.append((cursor, "junk"))
    return anomalies


def _regular_run(b: np.ndarray) -> tuple[int, int, BlockLayout] | None:
    """``(ensembles, record size, layout)`` of the regular run of ensembles at the start of `b`,
    or None: the file starts with a valid ``0x7F7F`` ensemble and ensembles of its byte count
    follow it back to back with the same header (byte count, data-type count and offsets),
    consistent offsets, the same data-type IDs at the same offsets and valid checksums. The
    run ends at the first record that departs (a damaged ensemble, another configuration,
    junk, the end of the file)."""
    n = b.size
    if n < 10 or b[0] != 0x7F or b[1] != 0x7F:
        return None
    nb = int(b[2]) | int(b[3]) << 8
    ndt = int(b[5])
    if not (nb >= 8 and ndt >= 1 and 6 + 2 * ndt + 2 <= nb):
        return None
    size = nb + 2
    m = n // size
    if m < 1:
        return None
    rec = b[:m * size].reshape(m, size)
    hdr = rec[:, :6 + 2 * ndt]
    off = hdr[0, 6::2].astype(np.int64) | (hdr[0, 7::2].astype(np.int64) << 8)
    length = np.diff(np.r_[off, nb])
    if (length < 2).any() or off[0] < 6 + 2 * ndt:
        return None
    ids = rec[:, off].astype(np.int64) | (rec[:, off + 1].astype(np.int64) << 8)
    stored = rec[:, nb].astype(np.uint16) | (rec[:, nb + 1].astype(np.uint16) << 8)
    good = (hdr == hdr[0]).all(axis=1) & (ids == ids[0]).all(axis=1)
    good &= rec[:, :nb].sum(axis=1, dtype=np.uint16) == stored
    m = int(np.argmin(good)) if not good.all() else m
    if m < 1:
        return None
    return m, size, BlockLayout(off, length, ids[0].copy())


def walk_headers(b: np.ndarray, *, regular: bool = True) -> HeaderWalk:
    """Find the valid ensembles of the file bytes `b` (uint8) and the blocks they hold.

    Parameters
    ----------
    b : numpy.ndarray
        The whole file as uint8.
    regular : bool, keyword-only
        Take the fast path for a file that is a regular run of ensembles of one layout (the
        common case: every ensemble of one configuration, back to back, all valid): the run
        of such ensembles from the start of the file is checked with one view of the records
        (equal headers and data-type IDs, the checksums as one row sum), its block table is
        the one layout repeated, and only the bytes after it (a truncated tail, or everything
        from the first damaged or different record on) go through the general walk. Default True; False runs the general walk
        on the whole file. Both give the same result (tests/test_io_pd0.py checks it).

    Returns
    -------
    HeaderWalk
        Valid ensembles, their block table and the anomalies of the walk (see the module
        docstring).
    """
    run = _regular_run(b) if regular else None
    if run is None:
        return _walk_general(b)
    m, size, lay = run
    starts = np.arange(m, dtype=np.int64) * size
    nbytes = np.full(m, size - 2, np.int64)
    ndt = lay.offsets.size
    ens = np.repeat(np.arange(m, dtype=np.int32), ndt)
    addr = (starts[:, None] + lay.offsets[None, :]).ravel()
    bid = np.tile(lay.ids.astype(np.int32), m)
    length = np.tile(lay.lengths.astype(np.int32), m)
    cut = m * size
    if cut == b.size:
        return HeaderWalk(starts, nbytes, ens, addr, bid, length, [], 0, starts, lay, m)
    # the bytes after the run: the general walk, shifted (records starting inside the run
    # lose to it, so the result is that of the whole file)
    t = _walk_general(b[cut:])
    return HeaderWalk(
        np.concatenate([starts, t.starts + cut]), np.concatenate([nbytes, t.nbytes]),
        np.concatenate([ens, t.blk_ens.astype(np.int32) + m]), np.concatenate([addr, t.blk_addr + cut]),
        np.concatenate([bid, t.blk_id.astype(np.int32)]), np.concatenate([length, t.blk_len.astype(np.int32)]),
        [(o + cut, k) for o, k in t.anomalies], t.n_7f79, np.concatenate([starts, t.record_starts + cut]),
        lay if t.starts.size == 0 else None, m)


def _walk_general(b: np.ndarray) -> HeaderWalk:
    """:func:`walk_headers` of any bytes: every candidate header, checksums, overlaps, gaps."""
    n = b.size
    cand = _find_candidates(b)
    # a 0x7F7F too close to the end of the file to hold its header is a truncated ensemble
    tail = cand[(cand + 6 > n) & (b[np.minimum(cand + 1, n - 1)] == 0x7F)]
    cand = cand[cand + 4 <= n]
    is7f = b[cand + 1] == 0x7F
    nb = _u16(b, cand + 2)
    ndt = np.where(cand + 6 <= n, b[np.minimum(cand + 5, n - 1)], 0).astype(np.int64)
    plausible = np.where(is7f, (nb >= 8) & (ndt >= 1) & (6 + 2 * ndt + 2 <= nb), nb >= 4)
    fits = cand + nb + 2 <= n
    test = plausible & fits
    tc, tnb = cand[test], nb[test]
    good = _match_checksums(b, tc, tnb)
    vc, vnb, v7f = tc[good], tnb[good], is7f[test][good]
    kind = _classify_records(b, vc, vnb, v7f)
    ends = vc + vnb + 2
    keep = _resolve_overlaps(vc, ends)
    vc, vnb, kind, ends = vc[keep], vnb[keep], kind[keep], ends[keep]
    anomalies: list[tuple[int, str]] = [(int(p), "bad_header") for p in vc[kind == 1]]
    hdr = cand[is7f & plausible]
    hdr_nb = nb[is7f & plausible]
    if tail.size:
        hdr = np.concatenate([hdr, tail[:1]])
        hdr_nb = np.concatenate([hdr_nb, [n]])
        order = np.argsort(hdr, kind="stable")
        hdr, hdr_nb = hdr[order], hdr_nb[order]
    anomalies += _classify_gaps(n, vc, ends, hdr, hdr_nb)
    anomalies.sort()
    ens_sel = kind == 0
    starts, nbytes = vc[ens_sel], vnb[ens_sel]
    if starts.size:
        ens, j, off, length, _ = _block_table(b, starts, nbytes)
        addr = starts[ens] + off
        bid = _u16(b, addr).astype(np.int32)
        ens, length = ens.astype(np.int32), length.astype(np.int32)
        del j, off
    else:
        ens = addr = bid = length = np.zeros(0, np.int64)
    return HeaderWalk(starts, nbytes, ens, addr, bid, length, anomalies, int(np.sum(kind == 2)), vc)


def count_junk_bytes(anomalies: list, walk: HeaderWalk, size: int) -> int:
    """Total length of the junk regions of a header walk, in bytes: each region ends at the
    next anomaly or valid record (`size`: the file's length in bytes)."""
    junk_bytes = 0
    if "junk" in (k for _, k in anomalies):
        marks = np.array(sorted({o for o, _ in anomalies} | set(walk.record_starts.tolist())
                                | {size}))
        for o, k in anomalies:
            if k == "junk":
                junk_bytes += int(marks[np.searchsorted(marks, o, side="right")] - o)
    return junk_bytes


def scan_pd0(path: str | os.PathLike) -> PD0Report:
    """Walk the headers of a PD0 file and report what is there, without decoding the blocks.

    Parameters
    ----------
    path : str or path-like
        PD0 file (never modified).

    Returns
    -------
    PD0Report
        Counts and anomalies of the header walk (``n_ensembles`` counts valid ensembles;
        ``n_profiles`` is 0 because profiles are not resolved; no ``no_leader`` or
        ``short_block`` checks). Never warns; never raises for content.
    """
    name, raw = _read_bytes(path)
    b = np.frombuffer(raw, np.uint8)
    walk = walk_headers(b)
    kinds = [k for _, k in walk.anomalies]
    return PD0Report(
        path=name, file_size=b.size, n_ensembles=int(walk.starts.size), n_profiles=0,
        n_bad_checksum=kinds.count("bad_checksum"), n_truncated=kinds.count("truncated"),
        n_bad_header=kinds.count("bad_header"), n_skipped=0, n_junk_regions=kinds.count("junk"),
        n_junk_bytes=count_junk_bytes(walk.anomalies, walk, b.size), n_short_blocks=0,
        n_7f79_records=walk.n_7f79,
        anomalies=tuple(walk.anomalies))
