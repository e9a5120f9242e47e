"""The NMEA logs read alongside the pings: compact streams of each log, merged in time order, in
a window that follows the pings (read ahead in a pool of processes when asked) and drops what
they have passed; the attitude despike of a window, identical to that of the whole stream."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from adcpkit.io.vmdas import nmea_streams, open_nmea, unwrap_lon
from adcpkit.stages.heading import wrap_deg
from adcpkit.stages.pings._helpers import NS
from adcpkit.stages.pings.attitude import GYRO_MAX_GAP_S, despike_dh, wrap_reference
from adcpkit.stages.pings.gyro_reuse import GyroAtSamples
from adcpkit.stages.pings.plan import LogSpan

__all__ = ["ATTITUDE_COUNTS", "LogNote", "log_streams", "sort_unique", "merge_fixes", "merge_streams", "log_reader_pool",
           "LogWindow"]

#: Counts of the attitude samples a window reports (all, failing QC, exact zeros, despiked,
#: without a gyro heading), in the order of the Dataset's attributes.
ATTITUDE_COUNTS = ("attitude_samples", "attitude_qc_rejected", "attitude_zero", "attitude_despiked",
                   "attitude_no_gyro")


@dataclass(frozen=True)
class LogNote:
    """What reading one log found besides its streams: its damaged lines (bad or missing
    checksum, malformed), its time-of-day sentences that nothing could date (per family), and
    for each of its streams (``fix``, ``hdt``, ``attitude``) the UTC span (first and last sample,
    ns), the number of samples and the number of gaps (intervals longer than 1.5 times the
    median interval: dropouts, lost lines)."""

    path: str
    n_bad: int
    undated: dict
    spans: dict


def log_streams(path, date_reference: int | None = None) -> tuple[dict, LogNote]:
    """Compact streams of one log (fixes, HDT gyro, attitude with its QC verdict, $PADCP tags)
    and what the reading found (:class:`LogNote`); the reader's Datasets are dropped at once.
    `date_reference` (UTC ns): dates the log's time-of-day sentences when it has no date of its
    own (:func:`adcpkit.io.nmea.streams.nmea_streams`)."""
    if hasattr(path, "read_streams"):  # the logs of another acquisition system (a UHDAS base)
        st, bad = path.read_streams()
        undated: dict = {}
    else:
        fams = open_nmea([path], columns=True)[0]  # plain arrays: no Dataset per family
        bad = sum(int(f.attrs.get("n_bad_checksum", 0)) + int(f.attrs.get("n_malformed", 0))
                  for f in fams.values())
        st = nmea_streams([fams], date_references=[date_reference])
        undated = {fam: n for fams_ in st.pop("undated", {}).values() for fam, n in fams_.items()}
    if "fix" in st:
        st["fix"] = st["fix"][:3]  # time, longitude, latitude (quality and HDOP unused)
    if "attitude" in st:
        a = st["attitude"]
        st["attitude"] = {"kind": a["kind"], "t": a["t"], "heading": a["heading"], "valid": a["valid"]}
    spans = {}
    for key, t in (("fix", st.get("fix", (None,))[0]), ("hdt", st.get("hdt", (None,))[0]),
                   ("attitude", st["attitude"]["t"] if "attitude" in st else None)):
        if t is not None and t.size:
            step = np.diff(t)
            n_gaps = int((step > 1.5 * np.median(step)).sum()) if step.size else 0
            spans[key] = (int(t[0]), int(t[-1]), int(t.size), n_gaps)
    return st, LogNote(str(path), int(bad), undated, spans)


def sort_unique(t: np.ndarray, *arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """`t` sorted (stably) and the `arrays` in its order, with the later samples of equal times
    dropped."""
    if t.size > 1 and not (t[1:] >= t[:-1]).all():  # logs in time order: usually sorted already
        o = np.argsort(t, kind="stable")
        t = t[o]
        arrays = tuple(x[o] for x in arrays)
    keep = t[1:] != t[:-1]
    if keep.all():
        return (t,) + tuple(arrays)
    keep = np.r_[True, keep]
    return (t[keep],) + tuple(x[keep] for x in arrays)


def merge_fixes(parts: list[tuple]) -> tuple[np.ndarray, ...]:
    """Fixes (time ns, longitude, latitude, ...) of several sources in time order, duplicates
    (same time) dropped, longitudes unwrapped."""
    cols = sort_unique(*(np.concatenate([p[k] for p in parts]) for k in range(len(parts[0]))))
    return (cols[0], unwrap_lon(cols[1])) + cols[2:]


def merge_streams(parts: list[dict]) -> dict:
    """The streams of the logs `parts` (in log order) in time order, duplicates (same time)
    dropped; longitudes unwrapped within the window."""
    out: dict = {}
    fix = [p["fix"] for p in parts if "fix" in p]
    if fix:
        out["fix"] = merge_fixes(fix)
    hdt = [p["hdt"] for p in parts if "hdt" in p]
    if hdt:
        out["hdt"] = sort_unique(*(np.concatenate([g[k] for g in hdt]) for k in range(len(hdt[0]))))
    att = [p["attitude"] for p in parts if "attitude" in p]
    if att:
        t, h, v = sort_unique(*(np.concatenate([a[k] for a in att]) for k in ("t", "heading", "valid")))
        out["attitude"] = {"kind": att[0]["kind"], "t": t, "heading": h, "valid": v}
    tags = [p["padcp"] for p in parts if "padcp" in p]
    if tags:
        en = np.concatenate([g[0] for g in tags])
        off = np.concatenate([g[1] for g in tags])
        ok = np.isfinite(off)
        en, off = en[ok], off[ok]
        o = np.lexsort((off, en))
        en, off = en[o], off[o]
        # the same tag is in the N1R and the N2R: copies that disagree are damaged (VmDas tags
        # carry no checksum), and that ensemble's offset is left unknown (NaN)
        u, first, count = np.unique(en, return_index=True, return_counts=True)
        last = first + count - 1
        differ = off[first] != off[last]
        out["padcp"] = (u, np.where(differ, np.nan, off[first]))
        out["padcp_conflicts"] = u[differ]
    return out


def log_reader_pool(n: int):
    """A pool of `n` processes that read logs ahead of the pings (None for ``n <= 1``)."""
    if int(n) <= 1:
        return None
    import multiprocessing
    import threading
    from concurrent.futures import ProcessPoolExecutor
    # fork (cheap: the workers share the imported modules) unless this process runs other
    # threads (notebook kernels, progress bars), which a fork must not copy mid-operation
    ctx = "fork" if threading.active_count() == 1 and os.name == "posix" else "forkserver"
    if ctx not in multiprocessing.get_all_start_methods():
        ctx = "spawn"
    return ProcessPoolExecutor(max_workers=int(n), mp_context=multiprocessing.get_context(ctx))


class LogWindow:
    """The logs the pings currently need, read file by file in time order and dropped once the
    pings have passed them; logs of unknown span are read once and kept."""

    def __init__(self, spans: list[LogSpan], pool=None):
        self.timed = sorted((s for s in spans if s.t0 is not None), key=lambda s: (s.t0, s.t1, str(s.path)))
        self.untimed = [s for s in spans if s.t0 is None]
        self.loaded: dict[int, dict] = {}
        self.fixed: list[dict] | None = None
        self.bad: dict[str, int] = {}
        self.notes: dict[str, LogNote] = {}
        self.pool = pool
        self.pending: dict[int, object] = {}
        self._merged = None
        self.n_reads = 0
        self.gyro = GyroAtSamples(GYRO_MAX_GAP_S)

    def _read(self, span: LogSpan, fut=None) -> dict:
        st, note = fut.result() if fut is not None else log_streams(span.path, span.date_ref)
        self.bad[str(span.path)] = note.n_bad
        self.notes[str(span.path)] = note
        self.n_reads += 1
        return st

    def _load(self, idx) -> bool:
        new = [i for i in sorted(set(idx)) if i not in self.loaded]
        if self.pool is not None:
            for i in new:
                if i not in self.pending:
                    self.pending[i] = self.pool.submit(log_streams, self.timed[i].path, self.timed[i].date_ref)
        for i in new:
            self.loaded[i] = self._read(self.timed[i], self.pending.pop(i, None))
        if new:
            self._merged = None
        if self.fixed is None:
            self.fixed = [self._read(s) for s in self.untimed]
            self._merged = None
        return bool(new)

    def _overlapping(self, lo: int, hi: int) -> list[int]:
        return [i for i, s in enumerate(self.timed) if s.t1 >= lo and s.t0 <= hi]

    def ensure_time(self, lo: int, hi: int) -> bool:
        """Load every log whose span overlaps [lo, hi] (ns)."""
        return self._load(self._overlapping(lo, hi))

    def ensure_ens(self, e0: int, e1: int, pc0: int, pc1: int) -> bool:
        """Load every log whose $PADCP tags overlap ensemble numbers [e0, e1] and whose span is
        within a day of the PC clocks [pc0, pc1] (ns; ensemble numbers restart with a new
        deployment)."""
        day = 86400 * NS
        return self._load([i for i, s in enumerate(self.timed)
                           if s.e0 is not None and s.e1 >= e0 and s.e0 <= e1
                           and s.t1 >= pc0 - day and s.t0 <= pc1 + day])

    def prefetch(self, lo: int, hi: int, e0: int, e1: int) -> None:
        """Start reading (in the pool) the logs a coming file will need."""
        if self.pool is None:
            return
        day = 86400 * NS
        want = set(self._overlapping(lo, hi)) | {i for i, s in enumerate(self.timed)
                                                 if s.e0 is not None and s.e1 >= e0 and s.e0 <= e1
                                                 and s.t1 >= lo - day and s.t0 <= hi + day}
        for i in sorted(want):
            if i not in self.loaded and i not in self.pending:
                self.pending[i] = self.pool.submit(log_streams, self.timed[i].path, self.timed[i].date_ref)

    def release(self, before: int) -> None:
        """Drop the logs that end before `before` (ns)."""
        gone = [i for i in self.loaded if self.timed[i].t1 < before]
        for i in gone:
            del self.loaded[i]
        if gone:
            self._merged = None

    def streams(self) -> dict:
        """The merged streams of the loaded logs (:func:`merge_streams`), the attitude samples
        with the gyro heading at each (``"gyro"``, degrees; NaN beyond :data:`GYRO_MAX_GAP_S`)."""
        if self._merged is None:
            if self.fixed is None:
                self._load([])
            self._merged = merge_streams([self.loaded[i] for i in sorted(self.loaded)] + list(self.fixed))
            att, hdt = self._merged.get("attitude"), self._merged.get("hdt")
            if att is not None:  # the gyro at each attitude sample, once per window
                att["gyro"] = (self.gyro.gyro(att["t"], hdt[0], hdt[1])
                               if hdt is not None else np.full(att["t"].size, np.nan))
        return self._merged

    def padcp(self) -> tuple | None:
        """The ``$PADCP`` tags of the loaded logs, as ``streams()["padcp"]`` (ensemble numbers,
        PC − UTC offsets s; None without any), merged alone when the other streams are not
        merged yet (the clock needs the tags before the window is complete)."""
        if self._merged is not None:
            return self._merged.get("padcp")
        if self.fixed is None:
            self._load([])
        parts = [self.loaded[i] for i in sorted(self.loaded)] + list(self.fixed)
        return merge_streams([{"padcp": p["padcp"]} for p in parts if "padcp" in p]).get("padcp")

    def _covers(self, end: bool) -> bool:
        if not self.timed:
            return True
        return (len(self.timed) - 1 if end else 0) in self.loaded

    def _extend(self, end: bool) -> bool:
        """Load the next log before (or after) the loaded ones, and those overlapping it."""
        if not self.loaded:
            return False
        i = max(self.loaded) + 1 if end else min(self.loaded) - 1
        if not 0 <= i < len(self.timed):
            return False
        s = self.timed[i]
        self._load([i] + self._overlapping(s.t0, s.t1))
        return True

    def counts(self, a: int, b: int) -> dict:
        """Counts of the loaded attitude samples with time in [a, b) (ns): all, failing QC,
        exact zeros, without a gyro heading within 5 s."""
        st = self.streams()
        att, _hdt = st.get("attitude"), st.get("hdt")
        out = {"attitude_samples": 0, "attitude_qc_rejected": 0, "attitude_zero": 0, "attitude_no_gyro": 0}
        if att is None or att["t"].size == 0 or b <= a:
            return out
        t = att["t"]
        w = slice(int(np.searchsorted(t, a, "left")), int(np.searchsorted(t, b, "left")))
        t, acc, valid, gyr = t[w], att["heading"][w], att["valid"][w], att["gyro"][w]
        out.update(attitude_samples=int(t.size), attitude_qc_rejected=int((~valid).sum()),
                   attitude_zero=int((acc == 0.0).sum()), attitude_no_gyro=int((~np.isfinite(gyr)).sum()))
        return out

    def despiked(self, lo: int, hi: int, own: tuple[int, int], window: int, tol: float,
                 gap_s: float) -> tuple[np.ndarray, np.ndarray, float, dict]:
        """Despiked dh of the attitude samples that can reach pings in [lo, hi] (ns): times,
        dh relative to the reference, the reference (degrees), and the counts of the samples in
        the owned range ``own`` = [a, b).

        Identical to the despike of the whole stream (:func:`despike_dh`): logs are added on
        either side until the samples used have ``window // 2`` QC-passing samples beyond them
        that are at least 5 s (the gyro interpolation) inside the loaded logs, or the loaded
        logs reach the start (end) of the cruise."""
        half = int(window) // 2
        gap = int(gap_s * NS)
        gyro_gap = int(GYRO_MAX_GAP_S * NS)
        counts = dict.fromkeys(ATTITUDE_COUNTS, 0)
        empty = (np.zeros(0, np.int64), np.zeros(0), 0.0, counts)
        while True:
            st = self.streams()
            att, hdt = st.get("attitude"), st.get("hdt")
            if att is None or hdt is None or att["t"].size == 0:
                if (self._covers(False) or not self._extend(False)) and \
                        (self._covers(True) or not self._extend(True)):
                    return empty
                continue
            t, acc, gyr = att["t"], att["heading"], att["gyro"]
            dh = wrap_deg(gyr - acc)
            ok = att["valid"] & (acc != 0.0) & np.isfinite(dh)
            to = t[ok]
            i_lo = int(np.searchsorted(to, lo - gap, "left"))
            i_hi = int(np.searchsorted(to, hi + gap, "right"))
            edge_lo = max(int(t[0]), int(hdt[0][0])) + gyro_gap
            edge_hi = min(int(t[-1]), int(hdt[0][-1])) - gyro_gap
            short_lo = not self._covers(False) and i_lo - int(np.searchsorted(to, edge_lo, "left")) < half
            short_hi = not self._covers(True) and int(np.searchsorted(to, edge_hi, "right")) - i_hi < half
            grew = False
            if short_lo:
                grew |= self._extend(False)
            if short_hi:
                grew |= self._extend(True)
            if not grew:
                break
        a, b = own
        counts.update(self.counts(a, b))
        if i_hi <= i_lo:
            return empty[:3] + (counts,)
        s0, s1 = max(i_lo - half, 0), min(i_hi + half, to.size)
        dho = dh[ok]
        ref = wrap_reference(dho[i_lo:i_hi])
        spike, _ = despike_dh(to[s0:s1], dho[s0:s1], window, tol, ref=ref)
        spike = spike[i_lo - s0:i_hi - s0]
        tu = to[i_lo:i_hi]
        counts["attitude_despiked"] = int((spike & (tu >= a) & (tu < b)).sum())
        d = wrap_deg(dho[i_lo:i_hi] - ref)
        return tu[~spike], d[~spike], ref, counts

