"""One chunk of the cruise: the pings of a UTC range from its ENR files (read one at a time in
clock order, in batches of ``chunk_pings``), with the logs of that window read as the pings
advance, to per-ensemble rows.

The pings of the last, incomplete ensemble of a batch are carried into the next (across file
boundaries); pings at or before the last ping already processed (duplicated across file
boundaries) are dropped and counted, and so are the pings whose clock disagrees with their
ensemble-number neighbours (:func:`~adcpkit.stages.pings.clock.clock_outliers`); time gaps between
pings are noted. Memory is one file, one
batch and one log window plus the per-ensemble results.

The batches run in a pipeline: while one batch is processed in a thread (earth velocities,
edits, the accumulator: numpy and BLAS kernels that release the GIL), this thread reads the
next file, its clock, its logs and the headings at its pings. One batch is in the pipeline at a time (memory:
one more batch), and the thread's code sets no warnings filter (``np.errstate`` is per thread,
a warnings filter is global). The numbers are those of one thread.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from adcpkit.stages.pings._helpers import NAT, NS, WIDE, PingAverageError, check_configuration, gap_warn_ns
from adcpkit.stages.pings.accumulate import EnsembleAccumulator, GrowingArray, decimated_fixes
from adcpkit.stages.pings.amplitude import BeamGeometry, ensemble_edits
from adcpkit.stages.pings.attitude import GYRO_MAX_GAP_S, dh_at_pings, gyro_at_pings
from adcpkit.stages.pings.batch import PingBatch, process_pings
from adcpkit.stages.pings.clock import clock_outliers, utc_from_pc_clock
from adcpkit.stages.pings.editing import PingEditOptions
from adcpkit.stages.pings.logs import ATTITUDE_COUNTS, LogWindow, log_reader_pool, merge_fixes
from adcpkit.stages.pings.options import AverageOptions
from adcpkit.stages.pings.plan import LogSpan, PD0Span
from adcpkit.stages.pings.reading import FilePings, PingArrays, read_file_pings

__all__ = ["ChunkResult", "average_chunk"]


@dataclass
class ChunkResult:
    """What a chunk hands to the whole-cruise step (:func:`~adcpkit.stages.pings.output.cruise_from_chunks`)."""

    rows: dict | None  # per-ensemble rows (EnsembleAccumulator.result), None without pings
    ref_attrs: dict | None  # fixed-leader attributes of the chunk's first file
    edit: PingEditOptions | None  # the editing thresholds, family defaults resolved
    cell_distance: np.ndarray | None  # distance of the bin centres from the transducer, m
    alignment: float  # transducer alignment EA used, degrees clockwise from the bow to beam 3
    n_cells: int | None  # bins
    stats: dict  # counts of pings read, used, dropped (per kind), with the leader's heading
    att_counts: dict  # counts of attitude samples (ATTITUDE_COUNTS)
    gaps: list  # (last ping before, first ping after) of each gap, ns
    first_utc: int  # first ping used, ns (NaT: none)
    last_utc: int  # last ping used, ns (NaT: none)
    clock_notes: set  # sources of the PC-clock offsets
    pos_notes: set  # sources of the positions
    td_values: list  # median transducer depth of each file counted, m
    has_bt: bool
    used_hdt: bool  # the gyro heading came from HDT
    bad_logs: dict  # damaged lines per log
    fixes: tuple | None  # the kept (decimated) fixes: time ns, lon, lat
    n_log_reads: int
    log_notes: dict = field(default_factory=dict)  # what reading each log found (logs.LogNote)


def _log_pad_ns(opts: AverageOptions) -> int:
    """How far the logs must reach beyond the pings, ns: fix interpolation, the ensemble start
    one ping interval before its first ping, the HDT and attitude brackets."""
    return int((max(float(opts.max_fix_gap_s), opts.heading.attitude_max_gap_s, GYRO_MAX_GAP_S) + 60.0) * NS) \
        + 2 * int(opts.ping_dt)


@dataclass
class _Attitude:
    """The despiked attitude samples that can reach the pings of a file: times (ns), dh relative
    to the reference and the reference (degrees)."""

    t: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    dh: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ref: float = 0.0


class _ChunkAverager:
    """The state of one chunk's pass over its files (see the module docstring)."""

    def __init__(self, files: list[PD0Span], logs: list[LogSpan], lo: int, hi: int, opts: AverageOptions,
                 pool=None, bar=None, pipeline=None):
        self.files, self.lo, self.hi, self.opts, self.bar = files, lo, hi, opts, bar
        self.pipeline = pipeline  # a one-thread executor for the batches (None: in this thread)
        self.pending = None  # the batch in the pipeline
        self.win = LogWindow(logs, pool)
        self.ens_ns = opts.ensemble_ns
        self.pad = _log_pad_ns(opts)
        self.thr = int(gap_warn_ns(opts.gap_warn_s, int(opts.ping_dt)))
        # planned sizes of the cruise-length results (allocated once)
        span_ns = min(max((max(f.pc1 for f in files) - min(f.pc0 for f in files)) if files else 0, 0),
                      400 * 86400 * NS)
        self.n_ens_planned = int(span_ns // self.ens_ns) + 2 * len(files) + 8
        step_ns = opts.stream_ns if opts.stream_ns > 0 else max(int(opts.ping_dt), NS)
        self.n_stream_planned = int(span_ns // step_ns) + self.n_ens_planned
        self.fixes_out = [GrowingArray(self.n_stream_planned) for _ in range(3)]
        self.ref_attrs = self.edit = self.acc = self.cell_distance = self.geom = None
        self.alignment = 0.0
        self.carry: list[PingBatch] = []
        self.carry_k: list[np.ndarray] = []
        self.carry_t: list[np.ndarray] = []  # the times of the carried pings, kept by this thread
        self.last_utc = lo - 1 if lo > -WIDE else NAT
        self.first_utc = NAT
        self.stats = dict(n_pings_read=0, n_duplicate_pings=0, n_no_clock_pings=0, n_clock_outlier_pings=0,
                          n_bad_tag_pings=0, n_damaged_pings=0, n_leader_heading_pings=0, n_pings_used=0)
        self.att_counts = dict.fromkeys(ATTITUDE_COUNTS, 0)
        self.gaps: list[tuple[int, int]] = []
        self.clock_notes: set[str] = set()
        self.pos_notes: set[str] = set()
        self.td_values: list[float] = []
        self.nav_buf: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.has_bt = self.used_hdt = False
        self.own_lo = lo
        self.cur_fix = None

    # ------------------------------------------------------------------ the pass

    def run(self, own_files: list[bool]) -> None:
        """Average the pings of every file; `own_files` marks the files whose counts are this
        chunk's."""
        for j, (span, mine) in enumerate(zip(self.files, own_files)):
            self._file(span, mine, self.files[j + 1] if j + 1 < len(self.files) else None)
        self._wait()
        self._flush(final=True, fix=self.cur_fix)
        # the attitude samples after the last ping, up to the end of the chunk
        for key, v in self.win.counts(self.own_lo, self.hi).items():
            self.att_counts[key] += v
        self._keep_fixes(self.hi)

    def _file(self, span: PD0Span, mine: bool, nxt: PD0Span | None) -> None:
        """The pings of one file, and the logs they need."""
        fp = read_file_pings(span.path, self.opts.ping)
        if mine:
            self.stats["n_damaged_pings"] += fp.n_bad
        self._configure(fp)
        n = fp.n
        if mine:
            self.stats["n_pings_read"] += n
            if fp.transducer_depth is not None:
                self.td_values.append(fp.transducer_depth)
        utc, offset, notes, n_bad_tags = utc_from_pc_clock(fp.pc, fp.ensemble_number, fp.nav_offset, self.win,
                                                           self.opts.pc_clock_offset,
                                                           offset_source=fp.offset_source)
        self.clock_notes |= notes
        outlier = clock_outliers(utc, fp.ensemble_number)
        if mine:
            self.stats["n_no_clock_pings"] += int((utc == NAT).sum())
            self.stats["n_clock_outlier_pings"] += int(outlier.sum())
            self.stats["n_bad_tag_pings"] += n_bad_tags
        utc = np.where(outlier, NAT, utc)
        inside = (utc != NAT) & (utc >= self.lo) & (utc < self.hi)
        t_in = utc[inside]
        if t_in.size:
            self.win.ensure_time(int(t_in.min()) - self.pad, int(t_in.max()) + self.pad)
        if nxt is not None:
            o_est = int(float(np.nanmedian(offset)) * NS) if n else 0
            self.win.prefetch(nxt.pc0 - o_est - self.pad, nxt.pc1 - o_est + self.pad, nxt.e0, nxt.e1)
        if fp.nav_fixes is not None:
            self.nav_buf.append(fp.nav_fixes)
        self.has_bt = self.has_bt or fp.has_bt
        pings, attrs = fp.arrays, fp.attrs
        del fp
        # the streams of the window
        st = self.win.streams()
        if self.opts.heading.gyro == "hdt" and "hdt" not in st and t_in.size:
            raise PingAverageError(f"gyro='hdt' but the NMEA logs given have no HDT sentences "
                                   f"for the pings of {span.path}")
        use_hdt = "hdt" in st and self.opts.heading.gyro in ("auto", "hdt")
        self.used_hdt |= use_hdt and bool(t_in.size)
        self.cur_fix = self._fix_source(st)
        own_hi = max(int(t_in.max()) + 1, self.own_lo) if t_in.size else self.own_lo
        att = self._attitude(t_in, own_hi)
        self._keep_fixes(own_hi)
        self.own_lo = own_hi
        step = int(self.opts.chunk_pings)
        for a in range(0, n, step):
            s = slice(a, min(n, a + step))
            self._batch(pings, attrs, utc, inside, s, st["hdt"] if use_hdt else None, att)
        del pings
        self._release()
        if self.bar is not None:
            self.bar.update(span.path.stat().st_size)

    def _configure(self, fp: FilePings) -> None:
        """The first file sets the configuration (editing thresholds, bins, alignment); the
        others must have the same."""
        if self.ref_attrs is not None:
            check_configuration(fp.attrs, self.ref_attrs, fp.path)
            return
        opts = self.opts
        self.ref_attrs = dict(fp.attrs)
        self.edit = opts.edit.resolved(self.ref_attrs)
        self.cell_distance = fp.cell_distance
        self.geom = BeamGeometry.from_attrs(self.ref_attrs, fp.cell_distance)
        self.alignment = (float(self.ref_attrs.get("heading_alignment", 0.0)) if opts.alignment is None
                      else float(opts.alignment))
        self.acc = EnsembleAccumulator(fp.n_cells, opts, self.edit, self.n_ens_planned, self.n_stream_planned)

    def _fix_source(self, st: dict):
        """The fixes for the positions: the logs' GGA, else the navigation blocks' last fixes."""
        if "fix" in st:
            self.pos_notes.add("NMEA GGA fixes interpolated to time and time_start")
            return st["fix"]
        if self.nav_buf:
            self.pos_notes.add("navigation-block last fixes interpolated to time and time_start")
            return merge_fixes(self.nav_buf)
        return None

    def _attitude(self, t_in: np.ndarray, own_hi: int) -> _Attitude:
        """The despiked dh of the window for the pings `t_in`; counts of the owned samples."""
        if not t_in.size:
            return _Attitude()
        h = self.opts.heading
        t, dh, ref, cnt = self.win.despiked(int(t_in.min()), int(t_in.max()), (self.own_lo, own_hi),
                                            h.despike_window, h.despike_tol_deg, h.attitude_max_gap_s)
        for key, v in cnt.items():
            self.att_counts[key] += v
        return _Attitude(t, dh, ref)

    def _keep_fixes(self, own_hi: int) -> None:
        """Keep the (decimated) fixes of the owned range up to `own_hi` (ns)."""
        if self.cur_fix is not None:
            for g, x in zip(self.fixes_out, decimated_fixes(self.cur_fix, (self.own_lo, own_hi), self.opts.stream_ns)):
                g.append(x)

    # ------------------------------------------------------------------ batches of pings

    def _select(self, utc: np.ndarray, inside: np.ndarray, s: slice) -> tuple[np.ndarray, np.ndarray]:
        """The pings of slice `s` of the file to use, in time order: inside the chunk, after
        the last ping used, not duplicated (the others counted). Returns their indices in the
        file and times."""
        n = utc.size
        t = utc[s]
        o = np.argsort(t, kind="stable")
        t = t[o]
        keep = inside[s][o]
        newer = t > self.last_utc
        dup = np.zeros(t.size, bool)
        dup[1:] = t[1:] == t[:-1]
        self.stats["n_duplicate_pings"] += int((keep & (~newer | dup)).sum())
        keep &= newer & ~dup
        return np.arange(n)[s][o][keep], t[keep]

    def _note_gaps(self, t: np.ndarray) -> None:
        """Note the gaps longer than the warning threshold before and between the pings `t`."""
        if self.last_utc != NAT and self.last_utc >= self.lo:
            steps = np.diff(np.r_[self.last_utc, t])
            big = np.flatnonzero(steps > self.thr)
            prev = np.r_[self.last_utc, t[:-1]]
            self.gaps.extend((int(prev[i]), int(t[i])) for i in big)
        else:
            steps = np.diff(t)
            big = np.flatnonzero(steps > self.thr)
            self.gaps.extend((int(t[i]), int(t[i + 1])) for i in big)

    def _batch(self, pings: PingArrays, attrs: dict, utc: np.ndarray, inside: np.ndarray, s: slice,
               hdt: tuple | None, att: _Attitude) -> None:
        """Process the pings of slice `s` of the file and hand the complete ensembles on."""
        idx, t = self._select(utc, inside, s)
        if t.size == 0:
            return
        if self.first_utc == NAT:
            self.first_utc = int(t[0])
        self._note_gaps(t)
        self.last_utc = int(t[-1])
        # a run of consecutive pings (the usual case) as views, else a copy
        run = bool((np.diff(idx) == 1).all())
        sel = pings.take(slice(int(idx[0]), int(idx[-1]) + 1) if run else idx)
        g, n_leader = gyro_at_pings(t, sel.heading, hdt)
        self.stats["n_leader_heading_pings"] += n_leader
        dh = dh_at_pings(t, att.t, att.dh, att.ref, self.opts.heading.attitude_max_gap_s)
        self.stats["n_pings_used"] += int(t.size)
        self._carry_times(t)
        job = (sel, t, g, dh, attrs, self.cur_fix)
        if self.pipeline is None:
            self._process(*job)
            return
        self._wait()  # one batch in the pipeline at a time: the memory of one more batch
        self.pending = self.pipeline.submit(self._process, *job)

    def _wait(self) -> None:
        """Wait for the batch in the pipeline (its exception raised here)."""
        fut, self.pending = self.pending, None
        if fut is not None:
            fut.result()

    def raise_pending(self) -> None:
        """Raise the exception of the batch in the pipeline, if it failed."""
        fut, self.pending = self.pending, None
        if fut is not None and fut.exception() is not None:
            raise fut.exception()

    def _carry_times(self, t: np.ndarray) -> None:
        """Follow in this thread which pings :meth:`_flush` will carry after the pings `t`."""
        tt = np.concatenate(self.carry_t + [t]) if self.carry_t else t
        k = tt // self.ens_ns
        self.carry_t = [tt[int(np.searchsorted(k, k[-1])):]]

    def _process(self, sel: PingArrays, t: np.ndarray, g: np.ndarray, dh: np.ndarray, attrs: dict, fix) -> None:
        """Process a batch of pings (the pipeline's thread): earth velocities with the gyro
        headings `g`, edits, and the complete ensembles to the accumulator. It reads only what
        the batch was handed and writes only the carried pings and the accumulator."""
        b = process_pings(sel, t, g, dh, attrs=attrs, cell_distance=self.cell_distance, alignment=self.alignment,
                          use_tilts=bool(self.opts.use_tilts), edit=self.edit)
        self.carry.append(b)
        self.carry_k.append(t // self.ens_ns)
        self._flush(final=False, fix=fix)

    def _flush(self, final: bool, fix) -> None:
        """Hand the complete ensembles of the carried pings (all of them when `final`) to the
        accumulator, with the fixes `fix` of their file; keep the last, incomplete one."""
        if not self.carry:
            return
        if not final and self._flush_beside_carry(fix):
            return
        b = PingBatch.cat(self.carry)
        k = np.concatenate(self.carry_k)
        self.carry, self.carry_k = [], []
        if final:
            self._add(b, k, fix)
            return
        # the pings are in time order: the complete ensembles are the first nd (a view, not a copy)
        nd = int(np.searchsorted(k, k[-1]))
        if nd:
            self._add(b.take(slice(0, nd)), k[:nd], fix)
        rest = np.arange(nd, k.size)  # a copy: the carried pings do not hold the batch
        self.carry, self.carry_k = [b.take(rest)], [k[rest]]

    def _add(self, b: PingBatch, k: np.ndarray, fix) -> None:
        """Complete ensembles `k` of the pings `b` to the accumulator, with their ensemble edits."""
        self.acc.add(ensemble_edits(b, k, self.edit, self.geom, fix), k, fix)

    def _flush_beside_carry(self, fix) -> bool:
        """:meth:`_flush` of a carried ensemble and a new batch without joining them: the carried
        ensemble with the batch's first pings of it, then the batch's other complete ensembles
        (views), each ensemble whole in one call as before (the accumulator's numbers are per
        ensemble). False (nothing done) unless that is the case at hand."""
        if len(self.carry) != 2 or self.carry[0].amp.shape[1:] != self.carry[1].amp.shape[1:]:
            return False  # (echo intensity in some parts only: the joined batch has none)
        (c, b), (kc, kb) = self.carry, self.carry_k
        if kb[-1] == kc[-1]:  # the carried ensemble is still incomplete
            return False
        h = int(np.searchsorted(kb, kc[-1], "right"))  # the batch's pings of the carried ensemble
        nd = int(np.searchsorted(kb, kb[-1]))  # its complete ensembles end here
        self.carry, self.carry_k = [], []
        self._add(PingBatch.cat([c, b.take(slice(0, h))]), np.concatenate([kc, kb[:h]]), fix)
        if nd > h:
            self._add(b.take(slice(h, nd)), kb[h:nd], fix)
        rest = np.arange(nd, kb.size)  # a copy: the carried pings do not hold the batch
        self.carry, self.carry_k = [b.take(rest)], [kb[rest]]
        return True

    def _release(self) -> None:
        """Drop what the pings have passed: keep what the carried ensemble and the next file's
        first pings can still reach."""
        keep_from = (int(self.carry_t[0][0]) if self.carry_t
                     else (self.last_utc if self.last_utc != NAT else self.lo)) - self.pad
        self.win.release(keep_from)
        if self.nav_buf:
            self.nav_buf = [(f[0][f[0] >= keep_from], f[1][f[0] >= keep_from], f[2][f[0] >= keep_from])
                            for f in self.nav_buf]

    def result(self) -> ChunkResult:
        """The chunk's rows and counts."""
        fixes = (tuple(g.get(dt) for g, dt in zip(self.fixes_out, (np.int64, float, float)))
                 if self.fixes_out[0].n else None)
        return ChunkResult(
            rows=self.acc.result() if self.acc is not None else None, ref_attrs=self.ref_attrs, edit=self.edit,
            cell_distance=self.cell_distance, alignment=self.alignment,
            n_cells=None if self.acc is None else self.acc.nc, stats=self.stats,
            att_counts=self.att_counts, gaps=self.gaps, first_utc=self.first_utc,
            last_utc=self.last_utc if self.last_utc >= self.lo else NAT, clock_notes=self.clock_notes,
            pos_notes=self.pos_notes, td_values=self.td_values, has_bt=self.has_bt, used_hdt=self.used_hdt,
            bad_logs=dict(self.win.bad), fixes=fixes, n_log_reads=self.win.n_reads, log_notes=dict(self.win.notes))


def average_chunk(files: list[PD0Span], own_files: list[bool], logs: list[LogSpan], lo: int, hi: int,
                  opts: AverageOptions, bar=None) -> ChunkResult:
    """Average the pings with UTC in [lo, hi) (ns) of `files` (sorted by clock), reading the
    logs of that window as the pings advance.

    Parameters
    ----------
    files : list of PD0Span
        The ENR files that may hold pings of the range, sorted by PC clock.
    own_files : list of bool
        The files whose counts this chunk reports (a file read by two chunks is counted once).
    logs : list of LogSpan
        All the logs of the cruise.
    lo, hi : int
        The UTC range, ns (ensemble boundaries).
    opts : AverageOptions
        The options of the run.
    bar : tqdm progress bar, optional
        Advanced by the size of each file read.

    Returns
    -------
    ChunkResult
    """
    pool = log_reader_pool(opts.log_workers)
    # the batches of one file are processed in a thread while this one reads the next file and
    # its logs (numpy and BLAS release the GIL in the kernels)
    pipeline = ThreadPoolExecutor(max_workers=1, thread_name_prefix="adcpkit-pings")
    averager = _ChunkAverager(files, logs, lo, hi, opts, pool, bar, pipeline)
    try:
        averager.run(own_files)
    except BaseException:
        averager.raise_pending()  # an error of the batch before comes first, as in one thread
        raise
    finally:
        pipeline.shutdown(wait=True, cancel_futures=True)
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    return averager.result()
