"""Read Teledyne RD Instruments PD0 ensemble files (VmDas .ENR/.ENS/.ENX/.STA/.LTA, WinRiver II, moorings).

Entry points: :func:`read_pd0` (one profile as a Dataset), :func:`read_pd0_profiles` (every
profile of a dual-profile file), :func:`scan_pd0` (the header walk and its :class:`PD0Report`
without decoding), and the errors :class:`PD0FormatError`, :class:`PD0ProfileError`.

How a file is read
------------------
1. **Header walk** (vectorised). Every ``0x7F7F`` (ensemble) and ``0x7F79`` (TRDI auxiliary
   record) pair of bytes is a candidate; a candidate is valid when its byte count fits in the file
   and the checksum (sum of the ensemble's bytes modulo 65536, stored in the two bytes after it)
   matches. Checksums come from one chunked cumulative sum over the file, not a loop over
   ensembles. Valid ``0x7F7F`` ensembles whose data-type offsets are inconsistent are rejected
   (``bad_header``). Overlaps are resolved in file order. Bytes not covered by a valid record are
   classified: a plausible header whose ensemble does not fit before the next valid record is
   ``truncated``, one that fits but fails its checksum is ``bad_checksum``, anything else is
   ``junk`` (for example an ensemble whose header was zeroed). The scan therefore resynchronises
   at the next valid header and only the damaged ensemble is lost. ``0x7F79`` records are
   counted and skipped.
2. **Block decode** (vectorised). Each data type is decoded for all ensembles at once through
   structured dtypes laid over the file buffer (zero-copy strided views for regularly spaced
   ensembles). Unknown data-type IDs are skipped by their offsets.

Data types decoded: fixed leader ``0x0000``, variable leader ``0x0080``, velocity ``0x0100``,
correlation ``0x0200``, echo intensity ``0x0300``, percent good ``0x0400``, bottom track
``0x0600``, VmDas navigation ``0x2000``, WinRiver II NMEA ``0x2022`` (GGA, VTG, HDT, DBT, binary:
``gga_*``, ``vtg_*``, ``hdt_heading``, ``dbt_depth``) and the WinRiver II raw NMEA text blocks
``0x2101``-``0x2104`` (the same sentences as received: ``nmea_gga_*``, ``nmea_vtg_*``,
``nmea_hdt_heading``, ``nmea_dbt_depth``; damaged sentences skipped).

Clocks
------
``time`` is the instrument's clock from the variable leader: the Y2K real-time clock (bytes
58-65) when the leader has it, else the older two-digit-year RTC (bytes 5-11). The RTC field is
also given as ``rtc_time``. **Neither is UTC in general.** VmDas overwrites the RTC field with the
PC clock, so for VmDas files ``rtc_time`` is the PC time; the navigation block gives the PC clock's
offset from UTC (``nav_pc_clock_offset`` = PC - UTC) and ``time_utc = rtc_time -
nav_pc_clock_offset`` is the UTC time of the ensemble (chosen over the fix times because it
exists even when the fixes are stale). The fix times themselves are ``nav_time_first`` and
``nav_time_last`` (UTC).

Profiles
--------
A profile is a real second ping type, nothing else: the interleaved Ocean Surveyor
narrowband/broadband pings (blocks ``0x0001``, ``0x0081``, ``0x0101``, ... inside one ensemble
form their own profile, as do alternating ensembles of different profiling mode), or a genuine
mid-file reconfiguration. The fields that split are the system configuration word without its
beam-facing bit (frequency, beam pattern and angle, sensor and beam configuration), the beam
count, the beam-angle byte, the profiling mode, the coordinate transform, the bandwidth, and the
cell geometry (cell count, cell size) unless it is *adaptive*: river instruments (Rio Grande,
StreamPro, RiverRay, RiverPro) and any file whose geometry changes at least 10 times among at
least 3 geometries follow the depth with their cells, and are read as one series. Profiles are
numbered 0, 1, ... in order of first appearance; the ``profile_description`` attribute names the
fields that differ, their values, and where the file changes ("cell_size 4.0 m → 8.0 m at
ensemble 1987, byte 1 908 000"). :func:`read_pd0_profiles` returns all of them;
:func:`read_pd0` returns one (the longest, with a warning, when none is asked for).

Per-ensemble fixed-leader fields
--------------------------------
Fields that drift without a change of configuration never split a file; they are variables on
``time``: ``orientation`` ("up"/"down", the beam-facing bit the tilt sensor sets; each ensemble
is transformed with its own), ``cell_size`` and ``bin1_distance`` (m; the bin-1 distance moves
by a centimetre with the sound speed), and, when the cell geometry varies, ``blank`` (m),
``n_cells_used`` and the cell-centre ``distance`` (time, depth_cell), m. With adaptive cells the
file is one series on ``depth_cell`` = the largest cell count; each ensemble's cells sit at
their recorded index, NaN beyond its own count (never re-binned). The ``cell_distance``
coordinate is that of the first ensemble (with adaptive cells, of the first ensemble with the
largest count); ``per_ensemble_fields`` lists the fields that vary.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, overload

import numpy as np
import xarray as xr

from adcpkit.exceptions import AdcpkitError, CruiseQualityWarning

__all__ = [
    "PD0FormatError",
    "PD0ProfileError",
    "PD0Report",
    "read_pd0",
    "read_pd0_profiles",
    "scan_pd0",
]

# ---------------------------------------------------------------------------------------------
# errors and the report


class PD0FormatError(AdcpkitError):
    """The file holds no valid PD0 ensemble at all (no header with a matching checksum)."""


class PD0ProfileError(AdcpkitError):
    """A profile was requested that the file does not hold, or a choice among several is needed."""


#: Kinds of anomaly reported by the header walk and the decoder.
ANOMALY_KINDS = ("bad_checksum", "truncated", "bad_header", "junk", "no_leader", "short_block")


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


# ---------------------------------------------------------------------------------------------
# low-level helpers

_CHUNK = 1 << 22  # bytes per chunk of the candidate search and the checksum prefix sums
_PIECE = 8192  # records per piece in the block decoders (bounds temporaries)


def _u16(b: np.ndarray, pos: np.ndarray) -> np.ndarray:
    return b[pos].astype(np.int64) | (b[pos + 1].astype(np.int64) << 8)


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


def _record_views(raw: bytes, b: np.ndarray, addr: np.ndarray,
                  dtype: np.dtype) -> Iterator[tuple[int, int, np.ndarray]]:
    """Yield ``(i0, i1, records)`` with `records` the structured records at ``addr[i0:i1]``.

    Evenly spaced addresses become zero-copy strided views of the buffer; irregular ones are
    gathered in pieces. Addresses must be increasing and every record must lie in the buffer.
    """
    n = addr.size
    if n == 0:
        return
    size = dtype.itemsize
    d = np.diff(addr)
    breaks = np.flatnonzero(d[1:] != d[:-1]) + 1 if n > 2 else np.zeros(0, np.int64)
    if breaks.size > max(16, n // 32):  # irregular spacing: gather
        ar = np.arange(size, dtype=np.int64)
        for i0 in range(0, n, _PIECE):
            i1 = min(n, i0 + _PIECE)
            rows = b[addr[i0:i1, None] + ar]
            yield i0, i1, rows.view(dtype)[:, 0]
        return
    bnd = np.concatenate([breaks, [max(n - 1, 0)]])
    i = 0
    while i < n:
        if i == n - 1:
            j = n
            step = size
        else:
            k = int(bnd[np.searchsorted(bnd, i, side="right")])
            j = k + 1  # d[i:k] constant, so addr[i:k+1] is evenly spaced
            step = int(d[i])
        for p0 in range(i, j, _PIECE):
            p1 = min(j, p0 + _PIECE)
            rec = np.ndarray((p1 - p0,), dtype=dtype, buffer=raw, offset=int(addr[p0]),
                             strides=(step,))
            yield p0, p1, rec
        i = j


def _datetime64(year, month, day, hour, minute, second, hundredth) -> np.ndarray:
    """Vectorised calendar fields to ``datetime64[ns]``; invalid fields give NaT."""
    year = np.asarray(year, np.int64)
    month = np.asarray(month, np.int64)
    day = np.asarray(day, np.int64)
    hour = np.asarray(hour, np.int64)
    minute = np.asarray(minute, np.int64)
    second = np.asarray(second, np.int64)
    hundredth = np.asarray(hundredth, np.int64)
    ok = ((year >= 1970) & (year <= 2200) & (month >= 1) & (month <= 12) & (day >= 1)
          & (day <= 31) & (hour <= 23) & (minute <= 59) & (second <= 60) & (hundredth <= 99)
          & (hour >= 0) & (minute >= 0) & (second >= 0) & (hundredth >= 0))
    months = np.where(ok, (year - 1970) * 12 + month - 1, 0)
    first = months.astype("datetime64[M]").astype("datetime64[D]")
    days = first + np.where(ok, day - 1, 0).astype("timedelta64[D]")
    ok &= days.astype("datetime64[M]") == first.astype("datetime64[M]")  # e.g. 31 June
    ns = (((hour * 60 + minute) * 60 + second) * 100 + hundredth) * 10_000_000
    t = days.astype("datetime64[ns]") + np.where(ok, ns, 0).astype("timedelta64[ns]")
    t[~ok] = np.datetime64("NaT")
    return t


def _attrs(units: str, long_name: str, standard_name: str | None = None, **extra) -> dict:
    a = {"units": units, "long_name": long_name}
    if standard_name:
        a["standard_name"] = standard_name
    a.update(extra)
    return a


# ---------------------------------------------------------------------------------------------
# the header walk


@dataclass(frozen=True, slots=True)
class _Walk:
    starts: np.ndarray  # int64, valid 0x7F7F ensembles
    nbytes: np.ndarray
    blk_ens: np.ndarray  # block table: ensemble index, absolute address, id, length
    blk_addr: np.ndarray
    blk_id: np.ndarray
    blk_len: np.ndarray
    anomalies: list
    n_7f79: int
    record_starts: np.ndarray  # every accepted record (ensembles, bad headers, 0x7F79)


def _block_table(b: np.ndarray, starts: np.ndarray, nbytes: np.ndarray):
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


def _walk(b: np.ndarray) -> _Walk:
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
    if tc.size:
        sums = _prefix_sums_at(b, np.concatenate([tc, tc + tnb]))
        got = (sums[tc.size:] - sums[:tc.size]).astype(np.uint16)
        stored = _u16(b, tc + tnb).astype(np.uint16)
        good = got == stored
    else:
        good = np.zeros(0, bool)
    vc, vnb, v7f = tc[good], tnb[good], is7f[test][good]
    # structure of the checksum-valid 0x7F7F ensembles
    kind = np.where(v7f, 0, 2)  # 0 ensemble, 1 bad header, 2 0x7F79
    e7 = np.flatnonzero(v7f)
    if e7.size:
        ens, j, off, length, nd = _block_table(b, vc[e7], vnb[e7])
        bad = (length < 2)
        bad |= (j == 0) & (off < 6 + 2 * nd[ens])
        badens = np.zeros(e7.size, bool)
        np.logical_or.at(badens, ens[bad], True)
        kind[e7[badens]] = 1
    # resolve overlaps in file order (spurious in-data candidates lose to the enclosing record)
    ends = vc + vnb + 2
    keep = np.ones(vc.size, bool)
    if vc.size > 1 and np.any(vc[1:] < ends[:-1]):
        last_end = -1
        for i in range(vc.size):
            if vc[i] < last_end:
                keep[i] = False
            else:
                last_end = ends[i]
    vc, vnb, kind, ends = vc[keep], vnb[keep], kind[keep], ends[keep]
    anomalies: list[tuple[int, str]] = [(int(p), "bad_header") for p in vc[kind == 1]]
    # classify the gaps
    gap_lo = np.concatenate([[0], ends])
    gap_hi = np.concatenate([vc, [n]])
    gaps = np.flatnonzero(gap_hi > gap_lo)
    hdr = cand[is7f & plausible]
    hdr_nb = nb[is7f & plausible]
    if tail.size:
        hdr = np.concatenate([hdr, tail[:1]])
        hdr_nb = np.concatenate([hdr_nb, [n]])
        order = np.argsort(hdr, kind="stable")
        hdr, hdr_nb = hdr[order], hdr_nb[order]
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
    return _Walk(starts, nbytes, ens, addr, bid, length, anomalies, int(np.sum(kind == 2)), vc)


# ---------------------------------------------------------------------------------------------
# structured dtypes of the blocks


def _dtype(fields: list[tuple[str, str, int]], itemsize: int) -> np.dtype:
    fields = [f for f in fields if f[2] + np.dtype(f[1]).itemsize <= itemsize]
    return np.dtype({"names": [f[0] for f in fields], "formats": [f[1] for f in fields],
                     "offsets": [f[2] for f in fields], "itemsize": itemsize})


_VL_FIELDS = [
    ("ens", "<u2", 2), ("rtc", "u1,u1,u1,u1,u1,u1,u1", 4), ("ens_msb", "u1", 11),
    ("bit", "<u2", 12), ("c", "<u2", 14), ("xdcr_depth", "<u2", 16), ("heading", "<u2", 18),
    ("pitch", "<i2", 20), ("roll", "<i2", 22), ("salinity", "<u2", 24), ("temp", "<i2", 26),
    ("hdg_std", "u1", 31), ("pitch_std", "u1", 32), ("roll_std", "u1", 33),
    ("status", "<u4", 42), ("pressure", "<i4", 48), ("pressure_var", "<u4", 52),
    ("y2k", "u1,u1,u1,u1,u1,u1,u1,u1", 57),
]
_BT_FIELDS = [
    ("pings", "<u2", 2), ("mode", "u1", 9), ("range", "<u2", 16, 4), ("vel", "<i2", 24, 4),
    ("corr", "u1", 32, 4), ("amp", "u1", 36, 4), ("pg", "u1", 40, 4), ("max_depth", "<u2", 70),
    ("range_msb", "u1", 77, 4),
]
_NAV_FIELDS = [
    ("day", "u1", 2), ("month", "u1", 3), ("year", "<u2", 4), ("t_first", "<u4", 6),
    ("offset", "<i4", 10), ("lat_first", "<i4", 14), ("lon_first", "<i4", 18),
    ("t_last", "<u4", 22), ("lat_last", "<i4", 26), ("lon_last", "<i4", 30),
    ("avg_speed", "<i2", 34), ("avg_track", "<u2", 36), ("avg_mag_track", "<u2", 38),
    ("smg", "<i2", 40), ("dmg", "<u2", 42), ("flags", "<u2", 46), ("adcp_ens", "<u4", 50),
    ("adcp_year", "<u2", 54), ("adcp_day", "u1", 56), ("adcp_month", "u1", 57),
    ("adcp_t", "<u4", 58), ("pitch", "<i2", 62), ("roll", "<i2", 64), ("heading", "<u2", 66),
]
_NAV_LEN = 78
_NAV_FLAG_BITS = {
    "nav_updated": (0, "navigation data updated since the previous ensemble"),
    "nav_position_valid": (1, "position valid"),
    "nav_datetime_valid": (5, "UTC date and time valid"),
    "nav_heading_valid": (8, "navigation heading valid"),
    "nav_adcp_time_valid": (9, "ADCP (PC) time valid"),
    "nav_clock_offset_valid": (10, "PC clock offset from UTC valid"),
}
_BAM32 = 180.0 / 2**31
_BAM16 = 180.0 / 2**15


def _with_counts(fields):
    out = []
    for f in fields:
        if len(f) == 4:
            out.append((f[0], f"({f[3]},){f[1]}", f[2]))
        else:
            out.append(f)
    return out


_BT_FIELDS = _with_counts(_BT_FIELDS)

_FAMILIES = {
    8: "Workhorse", 9: "Workhorse", 16: "Workhorse", 50: "Workhorse", 51: "Workhorse",
    52: "Workhorse", 10: "Rio Grande", 11: "H-ADCP", 14: "Ocean Surveyor", 23: "Ocean Surveyor",
    31: "StreamPro", 44: "RiverRay", 56: "RiverPro", 47: "Sentinel V", 66: "Sentinel V",
}
_FREQ_KHZ = (75, 150, 300, 600, 1200, 2400, 38)
_COORDS = ("beam", "instrument", "ship", "earth")


def _fixed_leader_attrs(fl: bytes) -> dict:
    """Configuration attributes from one fixed leader (bytes of the block)."""
    h = lambda o: int.from_bytes(fl[o:o + 2], "little") if o + 2 <= len(fl) else None  # noqa: E731
    s = lambda o: int.from_bytes(fl[o:o + 2], "little", signed=True)  # noqa: E731
    fw, rev = fl[2], fl[3]
    cfg = fl[4] | fl[5] << 8
    fcode = cfg & 7
    ex = fl[25]
    angle_code = (cfg >> 8) & 3
    beam_angle = float((15, 20, 30, 0)[angle_code])
    if len(fl) >= 59 and 0 < fl[58] < 90:
        beam_angle = float(fl[58])
    attrs = {
        "instrument_family": _FAMILIES.get(fw, f"unknown (firmware {fw}.{rev:02d})"),
        "firmware_version": f"{fw}.{rev:02d}",
        "system_configuration": cfg,
        "frequency": _FREQ_KHZ[fcode] if fcode < len(_FREQ_KHZ) else 0,
        "beam_angle": beam_angle,
        "beam_pattern": "convex" if cfg & 0x08 else "concave",
        "orientation": "up" if cfg & 0x80 else "down",
        "n_beams": fl[8],
        "n_cells": fl[9],
        "pings_per_ensemble": h(10),
        "cell_size": h(12) / 100.0,
        "blank": h(14) / 100.0,
        "profiling_mode": fl[16],
        "correlation_threshold": fl[17],
        "percent_good_minimum": fl[19],
        "error_velocity_maximum": h(20) / 1000.0,
        "time_between_pings": fl[22] * 60 + fl[23] + fl[24] / 100.0,
        "coordinate_transform": ex,
        "coordinate_system": _COORDS[(ex >> 3) & 3],
        "tilts_used": int(bool(ex & 4)),
        "three_beam_solutions": int(bool(ex & 2)),
        "bin_mapping": int(bool(ex & 1)),
        "heading_alignment": s(26) / 100.0,
        "heading_bias": s(28) / 100.0,
        "sensor_source": fl[30],
        "sensors_available": fl[31],
        "bin1_distance": h(32) / 100.0,
        "transmit_pulse_length": h(34) / 100.0,
        "simulated": int(fl[6] != 0),
    }
    if len(fl) >= 52:
        attrs["bandwidth"] = h(50)
    if len(fl) >= 58:
        attrs["serial_number"] = int.from_bytes(fl[54:58], "little")
    units = {"frequency": "kHz", "beam_angle": "degree", "cell_size": "m", "blank": "m",
             "bin1_distance": "m", "transmit_pulse_length": "m", "heading_alignment": "degree",
             "heading_bias": "degree", "error_velocity_maximum": "m s-1",
             "time_between_pings": "s"}
    attrs["config_units"] = "; ".join(f"{k}: {v}" for k, v in units.items())
    return attrs


# What splits a file into profiles (a real second ping type or a reconfiguration): the system
# configuration word without its beam-facing bit (frequency, beam pattern, sensor configuration,
# beam angle, beam configuration), the beam count, the profiling mode and the coordinate
# transform (fixed-leader bytes below), the bandwidth (bytes 50-51) and the beam-angle byte (58),
# and the cell geometry (cells, cell size) unless it is adaptive. The beam-facing bit, the bin-1
# distance and the blank drift from ping to ping and become per-ensemble variables.
_HARD_BYTES = np.array([4, 5, 8, 16, 25], np.int64)
_GEOM_BYTES = np.array([9, 12, 13], np.int64)
_UP_BIT = 0x80
#: Instrument families that adapt the number of cells and the cell size to the depth.
_RIVER_FAMILIES = frozenset({"Rio Grande", "StreamPro", "RiverRay", "RiverPro"})
#: Other instruments count as adaptive when the geometry changes this often, among at least
#: three distinct geometries (a reconfiguration changes it once or twice; an interleave of two
#: ping types alternates between two).
_ADAPTIVE_MIN_CHANGES = 10
_ADAPTIVE_MIN_GEOMETRIES = 3
#: Configuration fields compared when naming what differs between profiles.
_SPLIT_FIELDS = ("frequency", "beam_pattern", "beam_angle", "n_beams", "profiling_mode",
                 "coordinate_system", "coordinate_transform", "bandwidth", "n_cells", "cell_size",
                 "sensor_configuration")
_FIELD_UNITS = {"frequency": " kHz", "beam_angle": " degrees", "cell_size": " m"}


# ---------------------------------------------------------------------------------------------
# decoding


class _Decoder:
    """Decodes the blocks of one set of ensembles (a profile) into arrays."""

    def __init__(self, raw: bytes, b: np.ndarray, walk: _Walk, anomalies: list):
        self.raw, self.b, self.w, self.anomalies = raw, b, walk, anomalies

    def first_block(self, bid: int) -> tuple[np.ndarray, np.ndarray]:
        """Address and length of the first block `bid` of every ensemble (-1 / 0 where absent)."""
        n = self.w.starts.size
        sel = np.flatnonzero(self.w.blk_id == bid)
        addr = np.full(n, -1, np.int64)
        length = np.zeros(n, np.int64)
        e = self.w.blk_ens[sel]  # sorted: the block table is in file order
        first = np.flatnonzero(np.concatenate([[True], e[1:] != e[:-1]])) if e.size else e
        addr[e[first]] = self.w.blk_addr[sel[first]]
        length[e[first]] = self.w.blk_len[sel[first]]
        return addr, length

    def records(self, addr: np.ndarray, dtype: np.dtype):
        """Yield ``(rows, records)`` for the present (addr >= 0) entries of `addr`."""
        pres = np.flatnonzero(addr >= 0)
        full = pres.size == addr.size
        for i0, i1, rec in _record_views(self.raw, self.b, addr[pres], dtype):
            yield (slice(i0, i1) if full else pres[i0:i1]), rec

    def block(self, ens: np.ndarray, bid: int, need: int, cap: int | None = None):
        """Addresses (-1 absent) and common record size of block `bid` for ensembles `ens`."""
        addr, length = self.first_block(bid)
        addr, length = addr[ens].copy(), length[ens]
        short = (addr >= 0) & (length < need)
        for a in addr[short]:
            self.anomalies.append((int(a), "short_block"))
        addr[short] = -1
        ok = addr >= 0
        size = int(length[ok].min()) if ok.any() else need
        if cap is not None:
            size = min(size, cap)
        return addr, max(size, need)


def _array_block(dec: _Decoder, ens: np.ndarray, bid: int, ncs: np.ndarray, nb: int, kind: str):
    """Decode a cells x beams block (velocity int16, or uint8 kinds) for ensembles `ens`.

    `ncs` is the cell count of each ensemble. With one count for all ensembles the block is
    decoded in one pass (uint8 kinds stay uint8 when every ensemble has the block); with
    adaptive cells each count is decoded separately into float32 on the largest count, NaN
    beyond an ensemble's own count.
    """
    nc = int(ncs[0])
    if ncs.size and not np.all(ncs == nc):
        out = np.full((ens.size, int(ncs.max()), nb), np.nan, np.float32)
        found = False
        for k in np.unique(ncs).tolist():
            sel = np.flatnonzero(ncs == k)
            part = _array_block(dec, ens[sel], bid, ncs[sel], nb, kind)
            if part is not None:
                out[sel, :k] = part
                found = True
        return out if found else None
    n = ens.size
    itemtype = "<i2" if kind == "velocity" else "u1"
    isz = np.dtype(itemtype).itemsize
    addr, _ = dec.block(ens, bid, 2 + isz * nc * nb)
    if not (addr >= 0).any():
        return None
    dt = np.dtype({"names": ["v"], "formats": [(itemtype, (nc, nb))], "offsets": [2],
                   "itemsize": 2 + isz * nc * nb})
    all_present = bool((addr >= 0).all())
    if all_present:
        out = np.empty((n, nc, nb), np.float32 if kind == "velocity" else np.uint8)
    else:
        out = np.full((n, nc, nb), np.nan, np.float32)
    for rows, rec in dec.records(addr, dt):
        v = rec["v"]
        if kind == "velocity":
            if isinstance(rows, slice):  # write in place
                o = out[rows]
                np.multiply(v, np.float32(1e-3), out=o, dtype=np.float32)
                o[v == -32768] = np.nan
            else:
                tmp = np.multiply(v, np.float32(1e-3), dtype=np.float32)
                tmp[v == -32768] = np.nan
                out[rows] = tmp
        else:
            out[rows] = v
    return out


def _nmea_2022(dec: _Decoder, ens: np.ndarray, day0: np.ndarray) -> dict:
    """WinRiver II NMEA blocks (0x2022) attached to the ensembles they came with."""
    w, b = dec.w, dec.b
    sel = np.flatnonzero(w.blk_id == 0x2022)
    out: dict = {}
    if not sel.size:
        return out
    pos_of = np.full(w.starts.size, -1, np.int64)
    pos_of[ens] = np.arange(ens.size)
    row = pos_of[w.blk_ens[sel]]
    keep = row >= 0
    sel, row = sel[keep], row[keep]
    addr, length = w.blk_addr[sel], w.blk_len[sel]
    okhdr = length >= 14
    sel, row, addr, length = sel[okhdr], row[okhdr], addr[okhdr], length[okhdr]
    spid = _u16(b, addr + 2)
    n = ens.size

    def last_per_row(mask):
        idx = np.flatnonzero(mask)
        r = row[idx]
        # the last sentence of each type in an ensemble wins
        rr, last = np.unique(r[::-1], return_index=True)
        return rr, idx[::-1][last]

    def per_ensemble(rr, vals):  # NaN where the ensemble had no such sentence
        full = np.full(n, np.nan)
        full[rr] = vals
        return full

    def tod(a, start):  # "hhmmss.ss" ASCII at a+start .. (10 bytes incl. NUL) -> seconds
        d = b[a[:, None] + start + np.arange(9)].astype(np.int64) - 48
        ok = np.all((d[:, [0, 1, 2, 3, 4, 5, 7, 8]] >= 0) & (d[:, [0, 1, 2, 3, 4, 5, 7, 8]] <= 9),
                    axis=1)
        sec = ((d[:, 0] * 10 + d[:, 1]) * 3600 + (d[:, 2] * 10 + d[:, 3]) * 60
               + d[:, 4] * 10 + d[:, 5] + d[:, 7] / 10 + d[:, 8] / 100)
        return np.where(ok, sec, np.nan)

    # GGA: 57-byte payload after the 14-byte block header
    rr, ii = last_per_row(np.isin(spid, (4, 104)) & (length >= 14 + 57))
    if rr.size:
        a = addr[ii] + 14
        dt = np.dtype({"names": ["lat", "ns", "lon", "ew", "q", "nsat", "hdop", "alt"],
                       "formats": ["<f8", "S1", "<f8", "S1", "u1", "u1", "<f4", "<f4"],
                       "offsets": [17, 25, 26, 34, 35, 36, 37, 41], "itemsize": 57})
        rec = b[a[:, None] + np.arange(57)].view(dt)[:, 0]
        lat = np.where(rec["ns"] == b"S", -rec["lat"], rec["lat"])
        lon = np.where(rec["ew"] == b"W", -rec["lon"], rec["lon"])
        bad = ~np.isfinite(lat) | (np.abs(lat) > 90) | ~np.isfinite(lon) | (np.abs(lon) > 360)
        lat, lon = np.where(bad, np.nan, lat), np.where(bad, np.nan, lon)
        sec = tod(a, 7)
        t = np.full(n, np.datetime64("NaT"), "datetime64[ns]")
        tt = day0[rr] + np.where(np.isfinite(sec), sec * 1e9, 0).astype("timedelta64[ns]")
        tt[~np.isfinite(sec) | np.isnat(day0[rr])] = np.datetime64("NaT")
        t[rr] = tt
        for name, vals, attrs in [
            ("gga_lat", lat, _attrs("degrees_north", "GGA latitude (WinRiver II NMEA block)",
                                    "latitude")),
            ("gga_lon", lon, _attrs("degrees_east", "GGA longitude (WinRiver II NMEA block)",
                                    "longitude")),
            ("gga_quality", rec["q"].astype(float), _attrs("1", "GGA fix quality indicator")),
            ("gga_n_satellites", rec["nsat"].astype(float), _attrs("1", "GGA satellites in use")),
            ("gga_hdop", rec["hdop"].astype(float), _attrs("1", "GGA horizontal dilution of precision")),
            ("gga_altitude", rec["alt"].astype(float), _attrs("m", "GGA antenna altitude above geoid")),
        ]:
            out[name] = (("time",), per_ensemble(rr, vals), attrs)
        out["gga_time"] = (("time",), t, _attrs(
            "", "GGA fix time (UTC time of day on the instrument-clock date)", "time"))
    # VTG
    rr, ii = last_per_row(np.isin(spid, (5, 105)) & (length >= 14 + 28))
    if rr.size:
        a = addr[ii] + 14
        dt = np.dtype({"names": ["track", "knots"], "formats": ["<f4", "<f4"],
                       "offsets": [7, 17], "itemsize": 28})
        rec = b[a[:, None] + np.arange(28)].view(dt)[:, 0]
        for name, vals, attrs in [
            ("vtg_course", rec["track"].astype(float), _attrs(
                "degree", "VTG course over ground, clockwise from true north")),
            ("vtg_speed", rec["knots"].astype(float) * (1852.0 / 3600.0), _attrs(
                "m s-1", "VTG speed over ground")),
        ]:
            out[name] = (("time",), per_ensemble(rr, vals), attrs)
    # DBT
    rr, ii = last_per_row(np.isin(spid, (6, 106)) & (length >= 14 + 22))
    if rr.size:
        a = addr[ii] + 14
        dt = np.dtype({"names": ["m"], "formats": ["<f4"], "offsets": [12], "itemsize": 22})
        rec = b[a[:, None] + np.arange(22)].view(dt)[:, 0]
        out["dbt_depth"] = (("time",), per_ensemble(rr, rec["m"]), _attrs("m", "DBT depth below transducer (echo sounder)"))
    # HDT
    rr, ii = last_per_row(np.isin(spid, (7, 107)) & (length >= 14 + 16))
    if rr.size:
        a = addr[ii] + 14
        dt = np.dtype({"names": ["h"], "formats": ["<f8"], "offsets": [7], "itemsize": 16})
        rec = b[a[:, None] + np.arange(16)].view(dt)[:, 0]
        out["hdt_heading"] = (("time",), per_ensemble(rr, rec["h"]), _attrs(
            "degree", "HDT heading, clockwise from true north", "platform_orientation"))
    return out


_RAW_NMEA_IDS = (0x2101, 0x2102, 0x2103, 0x2104)


def _nmea_text_fields(text: bytes) -> list[str] | None:
    """Fields of one NMEA sentence in a raw text block (None when damaged: no '$', control or
    non-ASCII bytes, or a checksum that does not match)."""
    start = text.find(b"$")
    if start < 0:
        return None
    line = text[start + 1:].split(b"\r")[0].split(b"\n")[0].split(b"\x00")[0]
    if not line or any(c < 32 or c > 126 for c in line):
        return None
    body, star, cs = line.partition(b"*")
    if star:
        want = 0
        for c in body:
            want ^= c
        if len(cs) != 2 or cs.upper() != f"{want:02X}".encode():
            return None
    return body.decode("ascii").split(",")


def _nmea_float(fields: list[str], k: int) -> float:
    try:
        return float(fields[k]) if k < len(fields) and fields[k].strip() and "_" not in fields[k] else np.nan
    except ValueError:
        return np.nan


def _nmea_raw_21xx(dec: _Decoder, ens: np.ndarray, day0: np.ndarray) -> dict:
    """WinRiver II raw NMEA text blocks (0x2101-0x2104: the GGA, VTG, DBT and HDT sentences as
    received, after a 2-byte ID and a 2-byte text length) attached to their ensembles. A damaged
    sentence is skipped; the last sentence of each kind in an ensemble wins."""
    w, b = dec.w, dec.b
    sel = np.flatnonzero(np.isin(w.blk_id, _RAW_NMEA_IDS))
    if not sel.size:
        return {}
    pos_of = np.full(w.starts.size, -1, np.int64)
    pos_of[ens] = np.arange(ens.size)
    n = ens.size
    vals = {k: np.full(n, np.nan) for k in (
        "lat", "lon", "tod", "q", "nsat", "hdop", "alt", "course", "knots", "depth", "heading")}
    found = set()
    for s_ in sel.tolist():
        row = int(pos_of[w.blk_ens[s_]])
        length = int(w.blk_len[s_])
        if row < 0 or length < 5:
            continue
        a = int(w.blk_addr[s_])
        text_len = min(int(_u16(b, np.array([a + 2]))[0]), length - 4)
        f = _nmea_text_fields(bytes(b[a + 4:a + 4 + text_len]))
        if not f or len(f[0]) < 5:
            continue
        kind = f[0][-3:]
        if kind == "GGA" and len(f) >= 10:
            tod = _nmea_float(f, 1)
            hh, mm = np.floor(tod / 10000), np.floor(tod / 100) % 100
            ss = tod - hh * 10000 - mm * 100
            tod = hh * 3600 + mm * 60 + ss if (0 <= hh < 24 and mm < 60 and 0 <= ss < 61) else np.nan
            lat, lon = _nmea_float(f, 2), _nmea_float(f, 4)
            lat = (np.floor(lat / 100) + (lat % 100) / 60) * (-1 if f[3] == "S" else 1)
            lon = (np.floor(lon / 100) + (lon % 100) / 60) * (-1 if f[5] == "W" else 1)
            if not (abs(lat) <= 90 and abs(lon) <= 360):
                lat = lon = np.nan
            for k, v in (("lat", lat), ("lon", lon), ("tod", tod), ("q", _nmea_float(f, 6)),
                         ("nsat", _nmea_float(f, 7)), ("hdop", _nmea_float(f, 8)),
                         ("alt", _nmea_float(f, 9))):
                vals[k][row] = v
            found.add("GGA")
        elif kind == "VTG" and len(f) >= 6:
            vals["course"][row], vals["knots"][row] = _nmea_float(f, 1), _nmea_float(f, 5)
            found.add("VTG")
        elif kind == "DBT" and len(f) >= 4:
            vals["depth"][row] = _nmea_float(f, 3)
            found.add("DBT")
        elif kind == "HDT" and len(f) >= 2:
            vals["heading"][row] = _nmea_float(f, 1)
            found.add("HDT")
    out: dict = {}
    src = " (WinRiver II raw NMEA block 0x2101-0x2104)"
    if "GGA" in found:
        t = day0 + np.where(np.isfinite(vals["tod"]), vals["tod"] * 1e9, 0).astype("timedelta64[ns]")
        t[~np.isfinite(vals["tod"]) | np.isnat(day0)] = np.datetime64("NaT")
        out["nmea_gga_time"] = (("time",), t, _attrs(
            "", "GGA fix time (UTC time of day on the instrument-clock date)" + src, "time"))
        for name, k, attrs in (
                ("nmea_gga_lat", "lat", _attrs("degrees_north", "GGA latitude" + src, "latitude")),
                ("nmea_gga_lon", "lon", _attrs("degrees_east", "GGA longitude" + src, "longitude")),
                ("nmea_gga_quality", "q", _attrs("1", "GGA fix quality indicator" + src)),
                ("nmea_gga_n_satellites", "nsat", _attrs("1", "GGA satellites in use" + src)),
                ("nmea_gga_hdop", "hdop", _attrs("1", "GGA horizontal dilution of precision" + src)),
                ("nmea_gga_altitude", "alt", _attrs("m", "GGA antenna altitude above geoid" + src))):
            out[name] = (("time",), vals[k], attrs)
    if "VTG" in found:
        out["nmea_vtg_course"] = (("time",), vals["course"], _attrs(
            "degree", "VTG course over ground, clockwise from true north" + src))
        out["nmea_vtg_speed"] = (("time",), vals["knots"] * (1852.0 / 3600.0), _attrs(
            "m s-1", "VTG speed over ground" + src))
    if "DBT" in found:
        out["nmea_dbt_depth"] = (("time",), vals["depth"], _attrs(
            "m", "DBT depth below transducer (echo sounder)" + src))
    if "HDT" in found:
        out["nmea_hdt_heading"] = (("time",), vals["heading"], _attrs(
            "degree", "HDT heading, clockwise from true north" + src, "platform_orientation"))
    return out


def _decode_profile(dec: _Decoder, ens: np.ndarray, fl_addr: np.ndarray, vl_addr: np.ndarray,
                    vl_len: np.ndarray, id_add: int, path: str) -> xr.Dataset:
    b = dec.b
    n = ens.size
    fl_len = int(dec.first_block(0x0000 + id_add)[1][ens[0]])
    fl0 = bytes(b[fl_addr[0]:fl_addr[0] + min(fl_len, 59)])
    cfg = _fixed_leader_attrs(fl0)
    nb = int(cfg["n_beams"])
    # per-ensemble fixed-leader fields that drift without a change of configuration
    ncs = b[fl_addr + 9].astype(np.int64)
    cell = _u16(b, fl_addr + 12) / 100.0
    bin1 = _u16(b, fl_addr + 32) / 100.0
    blank = _u16(b, fl_addr + 14) / 100.0
    up = (b[fl_addr + 4] & _UP_BIT) != 0
    nc = int(ncs.max())
    varying = [name for name, x in (("n_cells", ncs), ("cell_size", cell), ("bin1_distance", bin1),
                                    ("blank", blank), ("orientation", up)) if np.any(x != x[0])]
    if "n_cells" in varying:  # describe the profile by its largest cell count
        k0 = int(np.argmax(ncs))
        cfg = _fixed_leader_attrs(bytes(b[fl_addr[k0]:fl_addr[k0] + min(fl_len, 59)]))
    else:
        k0 = 0
    if "orientation" in varying:
        cfg["orientation"] = "mixed"

    # variable leader
    size = int(min(vl_len.min(), 65))
    vdt = _dtype(_VL_FIELDS, max(size, 34))
    vl = np.zeros(n, vdt)
    for rows, rec in dec.records(vl_addr, vdt):
        vl[rows] = rec
    rtc = vl["rtc"]
    yy = rtc["f0"].astype(np.int64)
    rtc_time = _datetime64(np.where(yy < 80, 2000 + yy, 1900 + yy), rtc["f1"], rtc["f2"],
                           rtc["f3"], rtc["f4"], rtc["f5"], rtc["f6"])
    if "y2k" in vdt.names:
        y = vl["y2k"]
        y2k_time = _datetime64(y["f0"].astype(np.int64) * 100 + y["f1"], y["f2"], y["f3"],
                               y["f4"], y["f5"], y["f6"], y["f7"])
        time = np.where(np.isnat(y2k_time), rtc_time, y2k_time)
        clock = "Y2K real-time clock of the instrument (variable leader bytes 58-65)"
    else:
        time = rtc_time
        clock = "real-time clock of the variable leader (bytes 5-11, two-digit year)"

    data: dict = {}
    del rtc

    def put(name, dims, values, attrs):
        data[name] = (dims, values, attrs)

    put("ensemble_number", ("time",), vl["ens"].astype(np.int64) + 65536 * vl["ens_msb"].astype(np.int64),
        _attrs("1", "ensemble number (with the high byte counting 65536s)"))
    put("rtc_time", ("time",), rtc_time, _attrs(
        "", "variable-leader RTC field (the PC clock in VmDas files; not UTC)"))
    put("heading", ("time",), vl["heading"] / 100.0, _attrs(
        "degree", "instrument heading, clockwise from north (as recorded, EB applied by the instrument)",
        "platform_orientation"))
    put("pitch", ("time",), vl["pitch"] / 100.0, _attrs("degree", "instrument pitch (tilt 1)",
                                                        "platform_pitch"))
    put("roll", ("time",), vl["roll"] / 100.0, _attrs("degree", "instrument roll (tilt 2)",
                                                      "platform_roll"))
    put("temperature", ("time",), vl["temp"] / 100.0, _attrs(
        "degree_Celsius", "transducer temperature", "sea_water_temperature"))
    put("sound_speed", ("time",), vl["c"].astype(float), _attrs(
        "m s-1", "speed of sound used by the instrument", "speed_of_sound_in_sea_water"))
    put("salinity", ("time",), vl["salinity"].astype(float), _attrs(
        "1e-3", "salinity used by the instrument", "sea_water_salinity"))
    put("transducer_depth", ("time",), vl["xdcr_depth"] / 10.0, _attrs(
        "m", "depth of transducer used by the instrument"))
    put("bit_result", ("time",), vl["bit"].copy(), _attrs("1", "built-in test result word"))
    if "pitch_std" in vdt.names:
        put("heading_std", ("time",), vl["hdg_std"].astype(float), _attrs(
            "degree", "standard deviation of heading within the ensemble"))
        put("pitch_std", ("time",), vl["pitch_std"] / 10.0, _attrs(
            "degree", "standard deviation of pitch within the ensemble"))
        put("roll_std", ("time",), vl["roll_std"] / 10.0, _attrs(
            "degree", "standard deviation of roll within the ensemble"))
    if "pressure" in vdt.names:
        put("pressure", ("time",), vl["pressure"] / 1000.0, _attrs(
            "dbar", "pressure at transducer", "sea_water_pressure"))
    if "status" in vdt.names:
        put("error_status", ("time",), vl["status"].copy(), _attrs("1", "error status word"))
    del vl

    # profile blocks
    names = {0x0100: ("velocity", "m s-1", "velocity in the file's coordinate system (beam "
                      "velocities positive toward the transducer; earth: east, north, up, error)"),
             0x0200: ("correlation", "1", "correlation magnitude (0-255)"),
             0x0300: ("echo_intensity", "1", "echo intensity, counts (about 0.45 dB per count)"),
             0x0400: ("percent_good", "percent", "percent good")}
    for bid, (name, units, long_name) in names.items():
        kind = "velocity" if bid == 0x0100 else "u1"
        arr = _array_block(dec, ens, bid + id_add, ncs, nb, kind)
        if arr is not None:
            put(name, ("time", "depth_cell", "beam"), arr, _attrs(units, long_name))

    # bottom track
    bt_addr, bt_size = dec.block(ens, 0x0600, 44, cap=81)
    if (bt_addr >= 0).any():
        bdt = _dtype(_BT_FIELDS, bt_size)
        btv = np.full((n, 4), np.nan)
        btr = np.full((n, 4), np.nan)
        btc = np.full((n, 4), np.nan)
        bta = np.full((n, 4), np.nan)
        btp = np.full((n, 4), np.nan)
        btd = np.full(n, np.nan)
        for rows, rec in dec.records(bt_addr, bdt):
            v = rec["vel"].astype(float)
            v[rec["vel"] == -32768] = np.nan
            btv[rows] = v / 1000.0
            r = rec["range"].astype(np.int64)
            if "range_msb" in bdt.names:
                r = r + 65536 * rec["range_msb"].astype(np.int64)
            rr = r / 100.0
            rr[r == 0] = np.nan
            btr[rows] = rr
            btc[rows], bta[rows], btp[rows] = rec["corr"], rec["amp"], rec["pg"]
            if "max_depth" in bdt.names:
                btd[rows] = rec["max_depth"] / 10.0
        put("bt_velocity", ("time", "beam"), btv[:, :nb] if nb < 4 else btv, _attrs(
            "m s-1", "bottom-track velocity in the file's coordinate system (NaN: no detection)"))
        put("bt_range", ("time", "beam"), btr[:, :nb] if nb < 4 else btr, _attrs(
            "m", "bottom-track range along the vertical, per beam (NaN: no detection)"))
        put("bt_correlation", ("time", "beam"), btc[:, :nb] if nb < 4 else btc, _attrs(
            "1", "bottom-track correlation magnitude"))
        put("bt_amplitude", ("time", "beam"), bta[:, :nb] if nb < 4 else bta, _attrs(
            "1", "bottom-track evaluation amplitude, counts"))
        put("bt_percent_good", ("time", "beam"), btp[:, :nb] if nb < 4 else btp, _attrs(
            "percent", "bottom-track percent good"))

    # VmDas navigation
    nav_addr, _ = dec.block(ens, 0x2000, _NAV_LEN)
    source = "unknown"
    if (nav_addr >= 0).any():
        source = "VmDas"
        ndt = _dtype(_NAV_FIELDS, _NAV_LEN)
        nav = np.zeros(n, ndt)
        present = nav_addr >= 0
        for rows, rec in dec.records(nav_addr, ndt):
            nav[rows] = rec
        day = _datetime64(nav["year"], nav["month"], nav["day"], 0, 0, 0, 0)
        day[~present] = np.datetime64("NaT")
        offset = np.where(present, nav["offset"] / 1000.0, np.nan)
        pc = _datetime64(nav["adcp_year"], nav["adcp_month"], nav["adcp_day"], 0, 0, 0, 0) + \
            (nav["adcp_t"].astype(np.int64) * 10_000_000).astype("timedelta64[ns]")
        pc[~present] = np.datetime64("NaT")
        time_utc = rtc_time - np.where(np.isfinite(offset), offset * 1e9, 0).astype("timedelta64[ns]")
        time_utc[~np.isfinite(offset)] = np.datetime64("NaT")

        def fix_time(t):
            ft = day + (t.astype(np.int64) * 100_000).astype("timedelta64[ns]")
            # the block has one date; move fix times across midnight to the day nearest time_utc
            diff = (ft - time_utc).astype("timedelta64[s]").astype(np.int64)
            ok = ~np.isnat(ft) & ~np.isnat(time_utc)
            shift = np.where(ok & (diff > 43200), -1, np.where(ok & (diff < -43200), 1, 0))
            return ft + shift.astype("timedelta64[D]")

        def nanp(x):
            return np.where(present, x, np.nan)

        put("time_utc", ("time",), time_utc, _attrs(
            "", "UTC time of the ensemble: RTC (PC clock) minus nav_pc_clock_offset", "time"))
        put("nav_time_first", ("time",), fix_time(nav["t_first"]), _attrs(
            "", "UTC time of the first navigation fix after the previous ensemble", "time"))
        put("nav_time_last", ("time",), fix_time(nav["t_last"]), _attrs(
            "", "UTC time of the last navigation fix before this ensemble", "time"))
        put("nav_pc_time", ("time",), pc, _attrs(
            "", "ADCP (PC clock) time recorded in the navigation block; not UTC"))
        put("nav_pc_clock_offset", ("time",), offset, _attrs(
            "s", "PC clock offset from UTC (PC minus UTC)"))
        put("nav_lat_first", ("time",), nanp(nav["lat_first"] * _BAM32), _attrs(
            "degrees_north", "latitude of the first fix", "latitude"))
        put("nav_lon_first", ("time",), nanp(nav["lon_first"] * _BAM32), _attrs(
            "degrees_east", "longitude of the first fix", "longitude"))
        put("nav_lat_last", ("time",), nanp(nav["lat_last"] * _BAM32), _attrs(
            "degrees_north", "latitude of the last fix", "latitude"))
        put("nav_lon_last", ("time",), nanp(nav["lon_last"] * _BAM32), _attrs(
            "degrees_east", "longitude of the last fix", "longitude"))
        put("nav_avg_speed", ("time",), nanp(nav["avg_speed"] / 1000.0), _attrs(
            "m s-1", "average ship speed over the ensemble"))
        put("nav_avg_track", ("time",), nanp(nav["avg_track"] * _BAM16), _attrs(
            "degree", "average true track, clockwise from true north"))
        put("nav_speed_made_good", ("time",), nanp(nav["smg"] / 1000.0), _attrs(
            "m s-1", "speed made good between first and last fix"))
        put("nav_direction_made_good", ("time",), nanp(nav["dmg"] * _BAM16), _attrs(
            "degree", "direction made good, clockwise from true north"))
        put("nav_heading", ("time",), nanp(nav["heading"] * _BAM16), _attrs(
            "degree", "navigation heading, clockwise from true north (see nav_heading_valid)",
            "platform_orientation"))
        put("nav_pitch", ("time",), nanp(nav["pitch"] * _BAM16), _attrs(
            "degree", "navigation pitch (signed)", "platform_pitch"))
        put("nav_roll", ("time",), nanp(nav["roll"] * _BAM16), _attrs(
            "degree", "navigation roll (signed)", "platform_roll"))
        flags = np.where(present, nav["flags"], 0).astype(np.uint16)
        put("nav_flags", ("time",), flags, _attrs(
            "1", "VmDas navigation flags bit field (0 where no navigation block)",
            flag_masks=[1 << bit for bit, _ in _NAV_FLAG_BITS.values()],
            flag_meanings=" ".join(_NAV_FLAG_BITS)))
        for name, (bit, meaning) in _NAV_FLAG_BITS.items():
            put(name, ("time",), (flags & (1 << bit)) != 0, _attrs(
                "1", f"navigation flag bit {bit}: {meaning}"))
        put("nav_ensemble_number", ("time",), np.where(present, nav["adcp_ens"].astype(np.int64), -1),
            _attrs("1", "ADCP ensemble number recorded in the navigation block (-1: absent)"))
        del nav

    # WinRiver II NMEA blocks
    if id_add == 0:
        day0 = time.astype("datetime64[D]").astype("datetime64[ns]")
        nmea = _nmea_2022(dec, ens, day0)
        nmea.update(_nmea_raw_21xx(dec, ens, day0))
        if nmea:
            source = "WinRiver II"
            data.update(nmea)

    put("orientation", ("time",), np.where(up, "up", "down"), _attrs(
        "", "beam facing of the ensemble (system configuration bit 7, set by the tilt sensor)",
        comment="velocities of each ensemble are transformed with its own orientation"))
    put("cell_size", ("time",), cell, _attrs(
        "m", "depth cell size of the ensemble (fixed leader)"))
    put("bin1_distance", ("time",), bin1, _attrs(
        "m", "distance from the transducer to the centre of cell 1 (fixed leader; moves with the "
        "sound speed)"))
    if {"n_cells", "cell_size", "blank"} & set(varying):
        put("blank", ("time",), blank, _attrs(
            "m", "blank after transmit of the ensemble (fixed leader)"))
    if {"n_cells", "cell_size", "bin1_distance"} & set(varying):
        put("n_cells_used", ("time",), ncs.astype(np.int16), _attrs(
            "1", "number of depth cells recorded in the ensemble (cells beyond it are NaN)"))
        k = np.arange(nc, dtype=np.float32)
        d = bin1.astype(np.float32)[:, None] + cell.astype(np.float32)[:, None] * k
        d[k[None, :] >= ncs[:, None]] = np.nan
        put("distance", ("time", "depth_cell"), d, _attrs(
            "m", "distance from the transducer to the cell centre along the instrument axis, per "
            "ensemble (NaN beyond the ensemble's cell count)"))
    dist = bin1[k0] + cell[k0] * np.arange(nc)
    dist_desc = "distance from the transducer to the cell centre along the instrument axis"
    if varying:
        dist_desc += (f" (ensemble {k0 + 1} of the profile; {', '.join(varying)} vary: see the "
                      f"per-ensemble variables)")
    coords = {
        "time": ("time", time, _attrs("", f"ensemble time: {clock}; not necessarily UTC", "time")),
        "depth_cell": ("depth_cell", np.arange(1, nc + 1), _attrs("1", "depth cell (bin) number, 1-based")),
        "beam": ("beam", np.arange(1, nb + 1), _attrs("1", "beam number (or velocity component)")),
        "cell_distance": ("depth_cell", dist, _attrs("m", dist_desc)),
    }
    ds = xr.Dataset({k: xr.Variable(*v) for k, v in data.items()},
                    coords={k: xr.Variable(*v) for k, v in coords.items()})
    attrs = dict(cfg)
    attrs.update({
        "source_file": path,
        "source_program": source,
        "time_clock": clock,
        "block_id_set": f"0x{id_add:04X}",
        "n_ensembles": n,
        "per_ensemble_fields": ", ".join(varying) if varying else "none",
    })
    ds.attrs = attrs
    return ds


# ---------------------------------------------------------------------------------------------
# profiles


def _group_ids(keys: np.ndarray) -> np.ndarray:
    """Group number of each row of `keys` (n, k), numbered by first appearance."""
    if keys.shape[0] == 0 or np.all(keys == keys[0]):
        return np.zeros(keys.shape[0], np.int64)
    _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inv.reshape(-1)]


def _split_fields(fl: bytes) -> dict:
    """The configuration fields that define a profile, from one fixed leader."""
    a = _fixed_leader_attrs(fl)
    out = {k: a[k] for k in _SPLIT_FIELDS if k in a}
    out["sensor_configuration"] = f"0x{a['system_configuration'] & 0xFC70:04X}"
    out["coordinate_transform"] = f"0x{a['coordinate_transform']:02X}"
    return out


def _fmt_bytes(x: int) -> str:
    return f"{int(x):,}".replace(",", " ")


def _split(b: np.ndarray, starts: np.ndarray, e: np.ndarray, fla: np.ndarray, fll: np.ndarray,
           vla: np.ndarray, id_add: int) -> tuple[np.ndarray, list[str]]:
    """Profile number (by first appearance) of each ensemble of one block-ID set, and the text
    naming what changes where ("cell_size 4.0 m -> 8.0 m at ensemble 1987, byte 1 908 000")."""
    hard = b[fla[:, None] + _HARD_BYTES].astype(np.int32)
    hard[:, 0] &= 0xFF ^ _UP_BIT
    bw = np.where(fll >= 52, _u16(b, np.minimum(fla + 50, b.size - 2)), -1).astype(np.int32)
    ang = np.where(fll >= 59, b[np.minimum(fla + 58, b.size - 1)], -1).astype(np.int32)
    geom = b[fla[:, None] + _GEOM_BYTES].astype(np.int32)
    keys = np.concatenate([hard, bw[:, None], ang[:, None], geom], axis=1)
    if np.all(keys == keys[0]):  # the common case: one configuration
        return np.zeros(e.size, np.int64), []
    hid = _group_ids(keys[:, :-geom.shape[1]])
    family = _FAMILIES.get(int(b[fla[0] + 2]), "")
    for h in range(int(hid.max()) + 1):
        sel = np.flatnonzero(hid == h)
        g = geom[sel]
        if np.all(g == g[0]):
            continue
        n_changes = int(np.count_nonzero(np.any(g[1:] != g[:-1], axis=1)))
        n_geom = np.unique(g, axis=0).shape[0]
        if family in _RIVER_FAMILIES or (n_changes >= _ADAPTIVE_MIN_CHANGES
                                         and n_geom >= _ADAPTIVE_MIN_GEOMETRIES):
            keys[sel, -geom.shape[1]:] = -1  # adaptive cells: per-ensemble variables
    gid = _group_ids(keys)
    at = np.flatnonzero(gid[1:] != gid[:-1]) + 1
    text = []
    seen: set = set()
    for i in at.tolist():
        pair = (int(gid[i - 1]), int(gid[i]))
        if pair in seen:
            continue
        seen.add(pair)
        a = _split_fields(bytes(b[fla[i - 1]:fla[i - 1] + min(int(fll[i - 1]), 59)]))
        c = _split_fields(bytes(b[fla[i]:fla[i] + min(int(fll[i]), 59)]))
        diff = ", ".join(f"{k} {a[k]}{_FIELD_UNITS.get(k, '')} → {c[k]}{_FIELD_UNITS.get(k, '')}"
                         for k in a if a[k] != c.get(k))
        ens_no = int(_u16(b, vla[i:i + 1] + 2)[0]) + 65536 * int(b[vla[i] + 11])
        text.append(f"{diff} at ensemble {ens_no}, byte {_fmt_bytes(starts[e[i]])}"
                    + (f" (blocks 0x{id_add:04X})" if id_add else ""))
        if len(text) == 4:
            break
    if at.size > len(text):
        text.append(f"{at.size} changes in all")
    return gid, text


def _describe_profiles(decoded: list[xr.Dataset], changes: list[str]) -> str:
    """Which fields tell the profiles apart, with their values, and where the file changes."""
    fields = [k for k in _SPLIT_FIELDS if k != "sensor_configuration"
              and len({str(ds.attrs.get(k)) for ds in decoded}) > 1]
    parts = []
    for k, ds in enumerate(decoded):
        what = [f"{f} {ds.attrs.get(f)}{_FIELD_UNITS.get(f, '')}" for f in fields]
        if ds.attrs["block_id_set"] != "0x0000":
            what.append(f"blocks {ds.attrs['block_id_set']} family (second ping type of "
                        "interleaved Ocean Surveyor ensembles)")
        parts.append(f"profile {k}: {ds.attrs['n_ensembles']} ensembles"
                     + (f", {', '.join(what)}" if what else ""))
    text = "; ".join(parts)
    if changes:
        text += "; changes: " + "; ".join(changes)
    return text


# ---------------------------------------------------------------------------------------------
# public functions


def _read_bytes(path) -> tuple[str, bytes]:
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileNotFoundError(f"no PD0 file at {p}")
    return str(p), p.read_bytes()


def _profiles(path) -> tuple[list[xr.Dataset], PD0Report]:
    name, raw = _read_bytes(path)
    b = np.frombuffer(raw, np.uint8)
    walk = _walk(b)
    anomalies = list(walk.anomalies)
    dec = _Decoder(raw, b, walk, anomalies)
    n = walk.starts.size
    # items: (ensemble, id set) with a fixed and a variable leader
    items = []
    has_any = np.zeros(n, bool)
    for id_add in (0, 1):
        fl, fl_len = dec.first_block(0x0000 + id_add)
        vl, vl_len = dec.first_block(0x0080 + id_add)
        if id_add:
            vl0, vl0_len = dec.first_block(0x0080)
            vl = np.where(vl >= 0, vl, vl0)
            vl_len = np.where(vl >= 0, vl_len, vl0_len)
            if not (fl >= 0).any():
                continue
        ok = (fl >= 0) & (fl_len >= 50) & (vl >= 0) & (vl_len >= 34)
        has_any |= ok
        e = np.flatnonzero(ok)
        if e.size:
            items.append((id_add, e, fl[e], vl[e], vl_len[e]))
    for e in np.flatnonzero(~has_any):
        anomalies.append((int(walk.starts[e]), "no_leader"))
    groups = []
    changes: list[str] = []
    for id_add, e, fla, vla, vll in items:
        fll = dec.first_block(0x0000 + id_add)[1][e]
        gid, text = _split(b, walk.starts, e, fla, fll, vla, id_add)
        changes += text
        for g in range(int(gid.max()) + 1):
            sel = np.flatnonzero(gid == g)
            groups.append((int(e[sel[0]]), id_add, e[sel], fla[sel], vla[sel], vll[sel]))
        del gid
    del items
    groups.sort(key=lambda g: (g[0], g[1]))
    n_dec = sum(g[2].size for g in groups)
    # decode (short blocks are added to the anomaly list while decoding)
    decoded = [_decode_profile(dec, e, fla, vla, vll, id_add, name)
               for _, id_add, e, fla, vla, vll in groups]
    anomalies.sort()
    kinds = [k for _, k in anomalies]
    junk_bytes = 0
    if "junk" in kinds:
        # a junk region ends at the next anomaly or valid record after it
        marks = np.array(sorted({o for o, _ in anomalies} | set(walk.record_starts.tolist())
                                | {b.size}))
        for o, k in anomalies:
            if k == "junk":
                junk_bytes += int(marks[np.searchsorted(marks, o, side="right")] - o)
    report = PD0Report(
        path=name, file_size=b.size, n_ensembles=int(n_dec), n_profiles=len(decoded),
        n_bad_checksum=kinds.count("bad_checksum"), n_truncated=kinds.count("truncated"),
        n_bad_header=kinds.count("bad_header"), n_skipped=kinds.count("no_leader"),
        n_junk_regions=kinds.count("junk"), n_junk_bytes=junk_bytes,
        n_short_blocks=kinds.count("short_block"), n_7f79_records=walk.n_7f79,
        anomalies=tuple(anomalies))
    if not decoded:
        raise PD0FormatError(
            f"{name}: no valid PD0 ensemble with fixed and variable leaders found in {b.size} "
            f"bytes ({report.summary()}); is this a TRDI PD0 file?")
    ra = report.to_attrs()
    descs = _describe_profiles(decoded, changes)
    for k, ds in enumerate(decoded):
        ds.attrs.update(ra)
        ds.attrs["profile"] = k
        ds.attrs["n_profiles"] = len(decoded)
        if len(decoded) > 1:
            ds.attrs["profile_description"] = descs
    if not report.clean:
        warnings.warn(f"{name}: {report.summary()}", CruiseQualityWarning, stacklevel=3)
    return decoded, report


@overload
def read_pd0_profiles(path, *, return_report: Literal[False] = False) -> dict[int, xr.Dataset]: ...
@overload
def read_pd0_profiles(path, *, return_report: Literal[True]) -> tuple[dict[int, xr.Dataset], PD0Report]: ...


def read_pd0_profiles(path: str | os.PathLike, *, return_report: bool = False):
    """Read every profile of a PD0 file.

    Parameters
    ----------
    path : str or path-like
        PD0 file (never modified).
    return_report : bool, keyword-only
        Also return the :class:`PD0Report` (default False).

    Returns
    -------
    dict of int to xarray.Dataset
        One Dataset per profile (a real second ping type or a reconfiguration; see the module
        docstring), keyed 0, 1, ... in order of first appearance (see :func:`read_pd0` for the
        Dataset layout). With several, each has the attribute ``profile_description``: the
        fields that differ, their values, and where the file changes. ``(profiles, report)``
        with `return_report`.

    Raises
    ------
    FileNotFoundError
        `path` is not a file.
    PD0FormatError
        No valid ensemble at all.

    Warns
    -----
    CruiseQualityWarning
        Anything was skipped or damaged (the report lists kind and byte offset of each).
    """
    decoded, report = _profiles(path)
    profiles = dict(enumerate(decoded))
    return (profiles, report) if return_report else profiles


def read_pd0(path: str | os.PathLike, *, profile: int | None = None,
             return_report: bool = False):
    """Read a TRDI PD0 file (VmDas, WinRiver II, self-contained) into a Dataset, as recorded.

    Parameters
    ----------
    path : str or path-like
        PD0 file (never modified).
    profile : int or None, keyword-only
        Which profile of a multi-profile file to return (0-based, in order of first appearance).
        None (default): the only profile, or of several the longest, with a
        :class:`~adcpkit.exceptions.CruiseQualityWarning` naming what differs; see
        :func:`read_pd0_profiles` to get all of them.
    return_report : bool, keyword-only
        Also return the :class:`PD0Report` (default False).

    Returns
    -------
    xarray.Dataset
        Dims ``time`` (ensembles), ``depth_cell`` (1-based), ``beam``. Variables include
        ``velocity`` (time, depth_cell, beam), m/s, in the file's coordinate system
        (attribute ``coordinate_system``: beam / instrument / ship / earth; missing = NaN,
        float32); ``correlation``, ``echo_intensity`` (counts), ``percent_good`` (percent)
        as uint8 (float32 with NaN when some ensembles lack the block or the cell count
        varies); ``heading``, ``pitch``, ``roll`` (degrees; heading clockwise from north),
        ``temperature`` (degC),
        ``sound_speed`` (m/s), ``ensemble_number``, ``rtc_time``; bottom track
        ``bt_velocity`` (m/s) and ``bt_range`` (m) per beam (NaN where no detection); for VmDas
        files ``time_utc``, ``nav_time_first``/``_last`` (UTC), ``nav_lat_first``/``_last``
        (degrees north), ``nav_lon_first``/``_last`` (degrees east), ``nav_pc_clock_offset``
        (s, PC - UTC), speed and direction made good, ``nav_heading``, signed ``nav_pitch``
        and ``nav_roll`` (degrees), ``nav_flags`` and one boolean per documented bit; for
        WinRiver II files the GGA/VTG/HDT/DBT values of the ensemble's NMEA blocks (NaN where
        absent). Per-ensemble fixed-leader fields on ``time``: ``orientation``, ``cell_size``,
        ``bin1_distance`` and, for varying cells, ``blank``, ``n_cells_used`` and ``distance``
        (time, depth_cell) (see the module docstring). ``time`` is the instrument clock (Y2K RTC when present; see the module
        docstring), not necessarily UTC. Attributes give the configuration (``instrument_family``,
        ``firmware_version``, ``frequency`` kHz, ``beam_angle`` degrees, ``beam_pattern``,
        ``orientation``, ``cell_size``/``blank``/``bin1_distance`` m, ``n_cells``,
        ``heading_alignment`` EA degrees, ...) and the report counts (``n_bad_ensembles``,
        ``n_skipped_ensembles``, ``pd0_report``). ``(ds, report)`` with `return_report`.

    Raises
    ------
    FileNotFoundError
        `path` is not a file.
    PD0FormatError
        No valid ensemble at all.
    PD0ProfileError
        `profile` is out of range.

    Warns
    -----
    CruiseQualityWarning
        Anything was skipped or damaged (bad checksums, truncation, junk, missing leaders,
        short blocks); the report lists kind and byte offset of each. Several profiles and no
        `profile`: which fields differ, where, and which profile is returned.
    """
    decoded, report = _profiles(path)
    if profile is None:
        profile = 0
        if len(decoded) > 1:
            profile = int(np.argmax([ds.sizes["time"] for ds in decoded]))
            warnings.warn(
                f"{report.path} holds {len(decoded)} profiles ({decoded[0].attrs['profile_description']}"
                f"); returning profile {profile}, the longest; pass profile=k to read_pd0 or use "
                f"read_pd0_profiles for the others", CruiseQualityWarning, stacklevel=2)
    if not 0 <= profile < len(decoded):
        raise PD0ProfileError(
            f"profile={profile} requested but {report.path} holds {len(decoded)} profile(s)")
    ds = decoded[profile]
    return (ds, report) if return_report else ds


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
    walk = _walk(b)
    kinds = [k for _, k in walk.anomalies]
    return PD0Report(
        path=name, file_size=b.size, n_ensembles=int(walk.starts.size), n_profiles=0,
        n_bad_checksum=kinds.count("bad_checksum"), n_truncated=kinds.count("truncated"),
        n_bad_header=kinds.count("bad_header"), n_skipped=0, n_junk_regions=kinds.count("junk"),
        n_junk_bytes=0, n_short_blocks=0, n_7f79_records=walk.n_7f79,
        anomalies=tuple(walk.anomalies))
