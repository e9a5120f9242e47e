"""The plan of a cruise: where each ENR file and each log lies in time, from its head and tail
only, and the split of the files into chunks at ensemble boundaries.

A file's span is taken from the clocks of its first 64 and last 16 valid pings with the clock
outliers among them left out (:func:`~adcpkit.stages.pings.clock.clock_outliers`), so that one
ping stamped 1999 does not stretch the plan over 25 years. A log with no dated sentence in its
head and tail (and every gzip log) has no span: it is read once up front, with a date reference
for its time-of-day sentences in case it has no date of its own (:func:`log_spans`).
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.io.nmea.streams import log_stem
from adcpkit.io.pd0 import read_pd0_profiles
from adcpkit.stages.pings._helpers import NAT, NS, WIDE
from adcpkit.stages.pings.clock import clock_outliers
from adcpkit.stages.pings.reading import clock_of_pings

__all__ = ["LogSpan", "PD0Span", "pd0_span", "log_span", "log_spans", "plan_chunks"]

_SCAN_BYTES = 1 << 16
_SPAN_PAD_NS = 120 * NS  # a log's span from its head and tail is widened by this


@dataclass(frozen=True)
class LogSpan:
    """A log file and where it lies: UTC span (ns, None if its head and tail hold no dated
    sentence) and the range of ``$PADCP`` ensemble numbers (None without tags); `date_ref`: a
    UTC time (ns) near its start that dates its time-of-day sentences if the log has no date of
    its own (None: none known)."""

    path: Path
    t0: int | None
    t1: int | None
    e0: int | None
    e1: int | None
    date_ref: int | None = None


@dataclass(frozen=True)
class PD0Span:
    """An ENR file: PC clock of its first and last valid ensembles (ns), their ensemble numbers,
    and the median PC-clock interval of the pings in its head (ns, 0 if unknown)."""

    path: Path
    pc0: int
    pc1: int
    e0: int
    e1: int
    dt: int


def _ens_clock(b: np.ndarray, i: int):
    """(PC clock ns, ensemble number) of the ensemble starting at byte `i` of `b`, or None when
    it is incomplete, fails its checksum or has no valid RTC."""
    if i + 6 > b.size:
        return None
    nbytes = int(b[i + 2]) | int(b[i + 3]) << 8
    if i + nbytes + 2 > b.size or nbytes < 20:
        return None
    cs = int(b[i + nbytes]) | int(b[i + nbytes + 1]) << 8
    if int(b[i:i + nbytes].sum(dtype=np.uint64) % 65536) != cs:
        return None
    ndt = int(b[i + 5])
    for k in range(ndt):
        if i + 7 + 2 * k >= b.size:
            return None
        off = int(b[i + 6 + 2 * k]) | int(b[i + 7 + 2 * k]) << 8
        a = i + off
        if a + 12 <= b.size and b[a] == 0x80 and b[a + 1] == 0x00:
            yy, mo, dd, hh, mi, ss, cc = (int(x) for x in b[a + 4:a + 11])
            year = 2000 + yy if yy < 80 else 1900 + yy
            try:
                t = np.datetime64(f"{year:04d}-{mo:02d}-{dd:02d}T{hh:02d}:{mi:02d}:{ss:02d}", "ns")
            except ValueError:
                return None
            en = int(b[a + 2]) | int(b[a + 3]) << 8 | int(b[a + 11]) << 16
            return int(t.astype(np.int64)) + cc * 10_000_000, en
    return None


def _scan_clocks(b: np.ndarray, from_end: bool, want: int) -> list:
    """Up to `want` valid ensembles of buffer `b`, from its start (or its end)."""
    cand = np.flatnonzero((b[:-1] == 0x7F) & (b[1:] == 0x7F))
    out = []
    for i in (cand[::-1] if from_end else cand):
        got = _ens_clock(b, int(i))
        if got is not None:
            out.append(got)
            if len(out) >= want:
                break
    return out[::-1] if from_end else out


def _inliers(clocks: list) -> list:
    """The (PC clock, ensemble number) pairs that are not clock outliers."""
    if len(clocks) < 3:
        return clocks
    pc = np.array([c for c, _ in clocks], np.int64)
    en = np.array([e for _, e in clocks], np.int64)
    bad = clock_outliers(pc, en)
    return [c for c, b in zip(clocks, bad) if not b]


def pd0_span(path: Path) -> PD0Span:
    """Where an ENR file lies, from its first and last 64 kB (the whole file when those hold
    no valid ensemble)."""
    if hasattr(path, "span"):  # a file of another acquisition system knows its own span
        return path.span()
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = np.frombuffer(fh.read(_SCAN_BYTES), np.uint8)
        fh.seek(max(size - _SCAN_BYTES, 0))
        tail = np.frombuffer(fh.read(_SCAN_BYTES), np.uint8)
    first = _inliers(_scan_clocks(head, False, 64))
    last = _inliers(_scan_clocks(tail, True, 16))
    if first and last:
        pcs = np.array([c for c, _ in first], np.int64)
        dt = int(np.median(np.diff(pcs))) if pcs.size > 1 else 0
        return PD0Span(path, first[0][0], last[-1][0], first[0][1], last[-1][1], max(dt, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CruiseQualityWarning)
        ds = read_pd0_profiles(path)[0]
    pc, en = clock_of_pings(ds)
    good = (pc != NAT) & ~clock_outliers(pc, en)
    if not good.any():
        return PD0Span(path, WIDE, WIDE, 0, 0, 0)
    pc, en = pc[good], en[good]
    dt = int(np.median(np.diff(pc[:64]))) if pc.size > 1 else 0
    return PD0Span(path, int(pc[0]), int(pc[-1]), int(en[0]), int(en[-1]), max(dt, 0))


_PADCP_RE = re.compile(rb"\$PADCP,(\d+),(\d{8}),(\d{6}(?:\.\d*)?),(-?\d+(?:\.\d*)?)")
_ZDA_RE = re.compile(rb"\$..ZDA,(\d{6}(?:\.\d*)?),(\d\d),(\d\d),(\d{4})")


def _dated(text: bytes, keep: int = 4) -> tuple[list[int], list[int]]:
    """UTC times (ns) of the first and last `keep` dated sentences of each kind ($PADCP, $--ZDA)
    of a piece of log, and the ensemble numbers of those $PADCP tags."""
    times, ens = [], []

    def utc(ymd: str, hms: bytes) -> int | None:
        try:
            day = np.datetime64(ymd, "ns")
        except ValueError:
            return None
        s = float(hms[:2]) * 3600 + float(hms[2:4]) * 60 + float(hms[4:])
        return int(day.astype(np.int64)) + int(round(s * 1e9))

    def ends(it):
        got = list(it)
        return got if len(got) <= 2 * keep else got[:keep] + got[-keep:]

    for m in ends(_PADCP_RE.finditer(text)):
        d = m.group(2).decode()
        t = utc(f"{d[:4]}-{d[4:6]}-{d[6:]}", m.group(3))
        if t is not None:
            times.append(t - int(round(float(m.group(4)) * 1e9)))
            ens.append(int(m.group(1)))
    for m in ends(_ZDA_RE.finditer(text)):
        t = utc(f"{m.group(4).decode()}-{m.group(3).decode()}-{m.group(2).decode()}", m.group(1))
        if t is not None:
            times.append(t)
    return times, ens


def log_span(path: Path) -> LogSpan:
    """Where a log lies, from the dated sentences of its first and last 64 kB (gzip logs and logs
    without dated sentences there: unknown, and then read up front)."""
    if path.suffix.lower() == ".gz":
        return LogSpan(path, None, None, None, None)
    size = path.stat().st_size
    for nbytes in (_SCAN_BYTES // 4, _SCAN_BYTES):
        with open(path, "rb") as fh:
            head = fh.read(nbytes)
            fh.seek(max(size - nbytes, 0))
            tail = fh.read(nbytes)
        th, eh = _dated(head)
        tt, et = _dated(tail)
        if th and tt:
            break
    else:
        return LogSpan(path, None, None, None, None)
    e = eh + et
    return LogSpan(path, min(th + tt) - _SPAN_PAD_NS, max(th + tt) + _SPAN_PAD_NS,
                   min(e) if e else None, max(e) if e else None)


def log_spans(paths: list[Path], files: list[PD0Span]) -> list[LogSpan]:
    """Where each log lies (:func:`log_span`), each log without a span given a date reference:
    the start of a dated log of the same recording (the same name but its extension: the N2R
    of an N1R), else the first clock of the ENR file of the same recording (its PC clock: UTC
    within the PC clock offset, which must be below 12 h), else the middle of the ENR files'
    clocks when they span less than 12 h."""
    spans = [log_span(p) for p in paths]
    dated = {}
    for sp in spans:
        if sp.t0 is not None:
            stem = log_stem(sp.path)
            dated[stem] = min(dated.get(stem, sp.t0 + _SPAN_PAD_NS), sp.t0 + _SPAN_PAD_NS)
    enr = {log_stem(f.path): f.pc0 for f in files if f.pc0 != WIDE}
    clocks = [c for f in files if f.pc0 != WIDE for c in (f.pc0, f.pc1)]
    mid = None
    if clocks and max(clocks) - min(clocks) < 12 * 3600 * NS:
        mid = (max(clocks) + min(clocks)) // 2
    out = []
    for sp in spans:
        if sp.t0 is None:
            stem = log_stem(sp.path)
            ref = dated.get(stem, enr.get(stem, mid))
            sp = LogSpan(sp.path, sp.t0, sp.t1, sp.e0, sp.e1, ref)
        out.append(sp)
    return out


def plan_chunks(spans: list[PD0Span], n_chunks: int, ens_ns: int, margin_ns: int):
    """Split the files (sorted by clock) into `n_chunks` runs of consecutive files; each chunk is
    the UTC range from an ensemble boundary at (or before) its first file's first clock to the
    next chunk's, with the files whose clock span, widened by `margin_ns` for the PC clock
    offset, overlaps it (the neighbours' are read but not counted)."""
    n_chunks = max(1, min(int(n_chunks), len(spans)))
    edges = np.linspace(0, len(spans), n_chunks + 1).round().astype(int)
    starts = [int(edges[i]) for i in range(n_chunks)]
    bounds = [-WIDE] + [(spans[s].pc0 // ens_ns) * ens_ns for s in starts[1:]] + [WIDE]
    out = []
    for c in range(n_chunks):
        lo, hi = bounds[c], bounds[c + 1]
        own = set(range(int(edges[c]), int(edges[c + 1])))
        sel = [i for i, s in enumerate(spans)
               if i in own or (s.pc1 + margin_ns >= lo and s.pc0 - margin_ns < hi)]
        out.append(([spans[i] for i in sel], [i in own for i in sel], lo, hi))
    return out
