"""Pings to ensembles: the spike test over each ensemble's pings, the per-ensemble sums (the
heading-rotated and the rest), positions at the ends of each ensemble, and the decimated attitude
and fix streams kept for the heading stage; in arrays sized once for the cruise."""

from __future__ import annotations

import numpy as np

from adcpkit.core.interp import interp_linear
from adcpkit.core.missing import complex_missing, complex_nanmean
from adcpkit.stages.pings.batch import PingBatch
from adcpkit.stages.pings.editing import EDIT_TESTS, PingEditOptions, edit_code
from adcpkit.stages.pings.options import AverageOptions

__all__ = ["group_median", "flag_spikes", "ensemble_bin_sums", "GrowingArray", "EnsembleAccumulator", "decimated_fixes"]


#: Ping-bins of the spike test and of the per-bin sums worked on at once (whole ensembles: the
#: temporaries stay in the cache instead of being mapped afresh for every batch), ping-bins.
BLOCK_PING_BINS = 1 << 17


def group_median(x: np.ndarray, g: np.ndarray, pos: np.ndarray, ne: int, m: int) -> np.ndarray:
    """Median over the pings of each ensemble, per bin, ignoring NaN.

    Parameters
    ----------
    x : numpy.ndarray
        Values (n pings, nc bins); rounded to float32.
    g, pos : numpy.ndarray of int
        Ensemble of each ping (0 … ne − 1) and the ping's position within it.
    ne, m : int
        Number of ensembles and most pings in one.

    Returns
    -------
    numpy.ndarray of float32
        (ne, nc); NaN where an ensemble has no value in a bin.
    """
    nc = x.shape[1]
    # the values with the pings last (the sorts run along memory), in float32
    n = x.shape[0]
    if n == ne * m and np.array_equal(g * m + pos, np.arange(n)):  # every ensemble full, in order
        P = np.empty((ne, nc, m), np.float32)
        P[...] = x.reshape(ne, m, nc).transpose(0, 2, 1)
        P = P.reshape(ne * nc, m)
    else:  # a row per ping (a scatter of whole rows), padded, then the transposing copy
        Q = np.full((ne, m, nc), np.inf, np.float32)
        Q[g, pos] = x
        P = Q.transpose(0, 2, 1).reshape(ne * nc, m)
    np.fmin(P, np.inf, out=P)  # NaN → inf: sorted last and not counted
    cnt = np.isfinite(P).sum(axis=-1)
    out = np.full(ne * nc, np.nan, np.float32)
    live = np.flatnonzero(cnt > 0)  # only the ensemble-bins with a value are sorted
    if live.size:
        S = P[live]
        S.sort(axis=-1)
        c = cnt[live]
        r = np.arange(live.size)
        lo, hi = S[r, (c - 1) // 2], S[r, c // 2]
        hi = np.where(c % 2 == 1, lo, hi)
        out[live] = 0.5 * (lo + hi)
    return out.reshape(ne, nc)


def _spikes_of_block(U: np.ndarray, acc: np.ndarray, g: np.ndarray, pos: np.ndarray, ne: int,
                     edit: PingEditOptions) -> np.ndarray:
    """The accepted ping-bins of whole ensembles that fail the spike test (:func:`flag_spikes`;
    `g` counts the block's ensembles from 0)."""
    nc = U.shape[1]
    r0, r1 = edit.reference_bins
    ref = slice(r0 - 1, min(r1, nc))
    # rejected bins are missing in both parts (np.where(acc, U, np.nan) would give nan+0j: a
    # north part of 0 in the reference-layer mean and in the ensemble median below, issue 18)
    Ua = complex_missing(U, acc)
    uref, _ = complex_nanmean(Ua[:, ref], axis=1)
    dev = Ua - uref[:, None]
    # the medians of both parts in one sort: the parts side by side (east, north of each bin)
    med = group_median(dev.view(np.float64), g, pos, ne, int(pos.max()) + 1)
    medc = med[:, 0::2] + 1j * med[:, 1::2]
    dev -= medc[g]
    return acc & (np.abs(dev) > edit.spike_max)


def flag_spikes(U: np.ndarray, code: np.ndarray, g: np.ndarray, pos: np.ndarray, ne: int, m: int,
                edit: PingEditOptions) -> np.ndarray:
    """The edit codes with the spike test of every ensemble added: each bin's deviation from its
    ping's reference-layer mean, against the ensemble median of that deviation (robust to the
    ship's own acceleration and turning within the ensemble).

    Parameters
    ----------
    U : numpy.ndarray of complex64
        Earth velocities east + i north of the pings (n, nc), m/s.
    code : numpy.ndarray of int8
        Their edit codes from the single-ping tests (n, nc).
    g, pos, ne, m
        The ensembles, as :func:`group_median`; pings in ensemble order (`g` non-decreasing)
        are worked on in blocks of whole ensembles (:data:`BLOCK_PING_BINS`), others at once.
    edit : PingEditOptions
        ``reference_bins`` and ``spike_max`` (m/s).

    Returns
    -------
    numpy.ndarray of int8
        A new array: `code` with the accepted bins that fail the spike test flagged.
    """
    n, nc = U.shape
    out = code.copy()
    if n == 0:
        return out
    if np.any(g[1:] < g[:-1]):
        edges = [0, ne]
    else:
        edges = list(range(0, ne, max(1, BLOCK_PING_BINS // max(nc * m, 1)))) + [ne]
    at = np.searchsorted(g, edges) if len(edges) > 2 else [0, n]
    # floating-point errors ignored per thread (np.errstate; a warnings filter would be global)
    with np.errstate(all="ignore"):
        for e0, e1, a, b in zip(edges[:-1], edges[1:], at[:-1], at[1:]):
            s = slice(a, b)
            spike = _spikes_of_block(U[s], code[s] == 0, g[s] - e0, pos[s], e1 - e0, edit)
            out[s][spike] = edit_code("spike")
    return out


def ensemble_bin_sums(U: np.ndarray, code: np.ndarray, rotated: np.ndarray, rot: np.ndarray, starts: np.ndarray,
                      n_codes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-ensemble, per-bin sums of the accepted velocities and the counts of the edit codes,
    in blocks of whole ensembles (:data:`BLOCK_PING_BINS`).

    Parameters
    ----------
    U : numpy.ndarray of complex64
        Earth velocities east + i north of the pings (n, nc), m/s.
    code : numpy.ndarray of int8
        Their edit codes (n, nc), 0 … `n_codes` − 1; 0 accepted.
    rotated : numpy.ndarray of bool
        The pings whose velocities are rotated by `rot` (n,).
    rot : numpy.ndarray of complex
        The rotation of each ping (n,), applied in complex64.
    starts : numpy.ndarray of int
        First ping of each ensemble (increasing, the first 0).
    n_codes : int
        Number of edit codes.

    Returns
    -------
    (S1, S0, ngood, codes) : numpy.ndarray
        (ne, nc) complex64 sums of the accepted velocities of the rotated pings (rotated) and of
        the others, m/s; (ne, nc) int32 accepted counts; (ne, n_codes) int64 ping-bins per code.
    """
    n, nc = U.shape
    ne = starts.size
    ends = np.r_[starts[1:], n]
    S1 = np.empty((ne, nc), np.complex64)
    S0 = np.empty((ne, nc), np.complex64)
    ngood = np.empty((ne, nc), np.int32)
    codes = np.empty((ne, n_codes), np.int64)
    step = max(1, BLOCK_PING_BINS // max(nc * int(np.max(ends - starts, initial=1)), 1))
    r32 = rot.astype(np.complex64)
    zero = np.complex64(0)
    for e0 in range(0, ne, step):
        e1 = min(ne, e0 + step)
        a, b = int(starts[e0]), int(ends[e1 - 1])
        st = starts[e0:e1] - a
        c = code[a:b]
        acc = c == 0
        U0 = np.where(acc, U[a:b], zero)
        w1 = rotated[a:b, None] & acc
        S1[e0:e1] = np.add.reduceat(np.where(w1, U0 * r32[a:b, None], zero), st, axis=0)
        if rotated[a:b].all():  # nothing left unrotated: sums of +0 (as the reduction gives them)
            S0[e0:e1] = zero
        else:
            S0[e0:e1] = np.add.reduceat(np.where(w1, zero, U0), st, axis=0)
        ngood[e0:e1] = np.add.reduceat(acc.astype(np.int32), st, axis=0)
        gl = np.repeat(np.arange(e1 - e0), np.diff(np.r_[st, b - a]))
        codes[e0:e1] = np.bincount((gl[:, None] * n_codes + c).ravel(),
                                   minlength=(e1 - e0) * n_codes).reshape(e1 - e0, n_codes)
    return S1, S0, ngood, codes


class GrowingArray:
    """A cruise-length result array, allocated once for the planned size (and doubled when that
    is exceeded), so that what accumulates over the cruise does not sit in small pieces between
    the per-file temporaries and pin the heap (memory that grows with the cruise)."""

    def __init__(self, capacity: int):
        self.cap = max(int(capacity), 16)
        self.buf = None
        self.n = 0

    def append(self, x) -> None:
        """Append the rows `x` (first axis)."""
        x = np.asarray(x)
        if self.buf is None:
            self.buf = np.empty((max(self.cap, x.shape[0]),) + x.shape[1:], x.dtype)
        need = self.n + x.shape[0]
        if need > self.buf.shape[0]:
            new = np.empty((max(need, 2 * self.buf.shape[0]),) + self.buf.shape[1:], self.buf.dtype)
            new[:self.n] = self.buf[:self.n]
            self.buf = new
        self.buf[self.n:need] = x
        self.n = need

    def get(self, dtype=None) -> np.ndarray:
        """The rows appended (empty, of `dtype`, when none were)."""
        if self.buf is None:
            return np.zeros(0, dtype or float)
        return self.buf[:self.n].copy() if self.n < 0.9 * self.buf.shape[0] else self.buf[:self.n]


class _Rows(dict):
    """Per-ensemble rows: a :class:`GrowingArray` per key, created at the first append."""

    def __init__(self, capacity: int):
        super().__init__()
        self.capacity = capacity

    def __missing__(self, key):
        g = self[key] = GrowingArray(self.capacity)
        return g


def decimated_fixes(fix, own: tuple[int, int], stream_ns: int):
    """The fixes (time ns, lon, lat) of the owned range [a, b) (ns): all, or the first of each
    `stream_ns` interval."""
    t = fix[0]
    keep = (t >= own[0]) & (t < own[1])
    if stream_ns > 0 and t.size:
        bin_ = t // stream_ns
        keep &= np.r_[True, bin_[1:] != bin_[:-1]]
    return t[keep], fix[1][keep], fix[2][keep]


class EnsembleAccumulator:
    """Per-ensemble sums of complete ensembles, their positions and the decimated streams.

    Parameters
    ----------
    nc : int
        Bins per ping.
    opts : AverageOptions
        Ensemble and stream lengths, heading mode, ping interval, fix gap.
    edit : PingEditOptions
        The editing thresholds (family defaults resolved) of the spike test.
    n_ens_planned, n_stream_planned : int
        Planned numbers of ensembles and of stream samples (the arrays' first allocation).
    """

    def __init__(self, nc: int, opts: AverageOptions, edit: PingEditOptions, n_ens_planned: int = 1024,
                 n_stream_planned: int = 4096):
        self.nc, self.ens_ns, self.mode, self.edit = nc, opts.ensemble_ns, opts.heading.mode, edit
        self.stream_ns, self.ping_dt, self.max_fix_gap_s = opts.stream_ns, int(opts.ping_dt), float(opts.max_fix_gap_s)
        self.rows = _Rows(n_ens_planned)
        self.att_t = GrowingArray(n_stream_planned)
        self.att_g = GrowingArray(n_stream_planned)
        self.att_dh = GrowingArray(n_stream_planned)

    def add(self, b: PingBatch, k: np.ndarray, fix) -> None:
        """Aggregate the pings of `b` (sorted by time) into their ensembles `k`; `fix` (time,
        lon, lat) covers their positions."""
        if b.utc.size == 0:
            return
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        counts = np.diff(np.r_[starts, k.size])
        g = np.repeat(np.arange(starts.size), counts)
        pos = np.arange(k.size) - starts[g]
        code = flag_spikes(b.U, b.code, g, pos, starts.size, int(counts.max()), self.edit)
        self._add_sums(b, k, code, starts, counts)
        self._add_positions(b.utc[starts], b.utc[starts + counts - 1], fix)
        self._add_stream(b, k)

    def _add_sums(self, b: PingBatch, k: np.ndarray, code: np.ndarray, starts: np.ndarray,
                  counts: np.ndarray) -> None:
        """The sums over each ensemble's pings: velocities rotated by their dh (attitude mode)
        and the rest, counts, bottom track, headings, dh and the edit codes."""
        hasdh = np.isfinite(b.dh)
        if self.mode == "attitude":
            rot = np.where(hasdh, np.exp(1j * np.deg2rad(np.nan_to_num(b.dh))), 1.0)
        else:
            rot = np.ones(k.size, complex)

        def per_ens(x):
            return np.add.reduceat(x, starts, axis=0)

        S1, S0, ngood, codes = ensemble_bin_sums(b.U, code, hasdh, rot, starts, len(EDIT_TESTS) + 1)
        btok = np.isfinite(b.bt)
        rb = np.where(btok, b.bt, 0)
        bd = np.isfinite(b.bt_depth) & btok
        nbd = per_ens(bd.astype(float))
        h = np.deg2rad(b.gyro)
        ha = np.deg2rad(b.gyro - np.nan_to_num(b.dh))
        R = self.rows
        R["k"].append(k[starts])
        R["t_first"].append(b.utc[starts])
        R["t_last"].append(b.utc[starts + counts - 1])
        R["n"].append(counts)
        R["S1"].append(S1)
        R["S0"].append(S0)
        R["ngood"].append(ngood)
        R["bt1"].append(per_ens(np.where(hasdh, rb * rot, 0)))
        R["bt0"].append(per_ens(np.where(hasdh, 0, rb)))
        R["nbt"].append(per_ens(btok.astype(float)))
        with np.errstate(invalid="ignore", divide="ignore"):
            R["btd"].append(np.where(nbd > 0, per_ens(np.where(bd, b.bt_depth, 0.0)) / nbd, np.nan))
        R["hsin"].append(per_ens(np.sin(h)))
        R["hcos"].append(per_ens(np.cos(h)))
        R["asin"].append(per_ens(np.where(hasdh, np.sin(ha), 0.0)))
        R["acos"].append(per_ens(np.where(hasdh, np.cos(ha), 0.0)))
        R["natt"].append(per_ens(hasdh.astype(float)))
        R["dhsum"].append(per_ens(np.where(hasdh, b.dh, 0.0)))
        R["codes"].append(codes)

    def _add_positions(self, t_first: np.ndarray, t_last: np.ndarray, fix) -> None:
        """Positions at the last ping of each ensemble, and one ping interval before its first
        (the start of an ensemble that does not follow its predecessor)."""
        if fix is not None:
            lo, la = interp_linear(t_last, fix[0], fix[1], fix[2], max_gap_s=self.max_fix_gap_s)
            lo1, la1 = interp_linear(t_first - self.ping_dt, fix[0], fix[1], fix[2], max_gap_s=self.max_fix_gap_s)
        else:
            lo = la = lo1 = la1 = np.full(t_last.size, np.nan)
        R = self.rows
        R["lon"].append(lo)
        R["lat"].append(la)
        R["lon_first"].append(lo1)
        R["lat_first"].append(la1)

    def _add_stream(self, b: PingBatch, k: np.ndarray) -> None:
        """The attitude stream kept for the heading stage: per ping (stream_seconds 0) or the
        means over blocks of stream_seconds within each ensemble with at least half their pings
        having an accurate heading."""
        hasdh = np.isfinite(b.dh)
        if self.stream_ns <= 0:
            self.att_t.append(b.utc[hasdh])
            self.att_g.append(b.gyro[hasdh])
            self.att_dh.append(b.dh[hasdh])
            return
        sub = (b.utc - k * self.ens_ns) // self.stream_ns
        bs = np.flatnonzero(np.r_[True, (k[1:] != k[:-1]) | (sub[1:] != sub[:-1])])
        nb = np.diff(np.r_[bs, k.size])
        nd = np.add.reduceat(hasdh.astype(np.int64), bs)
        keep = (nd > 0) & (2 * nd >= nb)
        if not keep.any():
            return
        t0 = b.utc[bs]
        dt_sum = np.add.reduceat(np.where(hasdh, b.utc - np.repeat(t0, nb), 0), bs)
        zg = np.add.reduceat(np.where(hasdh, np.exp(1j * np.deg2rad(b.gyro)), 0), bs)
        zd = np.add.reduceat(np.where(hasdh, np.exp(1j * np.deg2rad(np.nan_to_num(b.dh))), 0), bs)
        nd, t0, dt_sum, zg, zd = nd[keep], t0[keep], dt_sum[keep], zg[keep], zd[keep]
        self.att_t.append(t0 + np.rint(dt_sum / nd).astype(np.int64))
        self.att_g.append(np.rad2deg(np.angle(zg)) % 360.0)
        self.att_dh.append(np.rad2deg(np.angle(zd)))

    def result(self) -> dict | None:
        """The per-ensemble rows and the attitude stream (``att_t``, ``att_g``, ``att_dh``) as
        arrays, None without any ensemble; the rows are handed over (not kept)."""
        if "k" not in self.rows or self.rows["k"].n == 0:
            return None
        out = {key: g.get() for key, g in self.rows.items()}
        for name in ("att_t", "att_g", "att_dh"):
            out[name] = getattr(self, name).get(np.int64 if name == "att_t" else float)
        self.rows = _Rows(0)
        return out
