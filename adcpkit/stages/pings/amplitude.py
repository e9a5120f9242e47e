"""The editing tests that need an ensemble's pings, before the spike test: UHDAS's amplitude
spike test (``ampfilt``), the bottom found in the echo amplitude, UHDAS's weak-profile test, and
the CODAS wire test.

Learnt from pycurrents (``adcp/pingavg.py`` ``Pingavg.edit`` and ``weak_profile_edit``,
``adcp/pingedit.py`` ``BottomEdit``, ``adcp/src/_bottombounce.pyx`` ``bump_coeff``,
``adcp/adcp_specs.py`` ``ping_editparams`` and ``codas_editparams``); written here, in the order
UHDAS applies them, each on the ping-bins the earlier tests accepted, counted under its own name
(:data:`~adcpkit.stages.pings.editing.EDIT_TESTS`):

1. **amplitude** (``ampfilt``, 40 counts): per beam, the amplitude of each ping against the mean
   of its neighbours in the ensemble (``(a[i-1] + a[i+1]) // 2``; the first ping against the next
   two, the last against the two before; ensembles of fewer than three pings are not tested). A
   bin more than the threshold above is rejected with the bins above and below it (in any beam);
   its amplitude is replaced by the neighbours' mean for the bottom search. Ocean Surveyor files
   have their last bin's amplitude replaced by the one before (an old OS firmware fault, as
   UHDAS does).
2. **bottom** (``bigtarget_ampthresh`` 55 counts, ``bigtarget_mab_window`` 11 pings): the
   amplitude with the spreading loss added back (``(20/0.45)·log10(d)`` counts, ``d`` the range in
   bins), its bump coefficient (the regression slope of the amplitude on a Blackman window of
   half-width ``round((1 − cos θ)·d + 1)`` bins, centred on each bin), and per ping and beam the
   bin of largest amplitude among those with a coefficient of at least the threshold. Bins that
   differ from the running median over 11 pings (at least 5 with a value) by more than
   ``max(2, bin // 25)`` are dropped; the shallowest of the beams (at least two) is the bottom bin
   ``b``, and the last good bin ``cos θ·(b + b₀) − b₀ − (cell + pulse)/(4 cell)`` (``b₀`` the
   first bin's range in bins). Deeper bins are rejected. This finds the bottom without bottom
   track (UHDAS's ``max_search_depth`` 0: always look).
3. **weak_profile** with ``weak_profile_method="uhdas"`` (``weakprof_percent`` 30): pings with
   fewer good bins than that percentage of the bins down to the ensemble's median last good bin
   (when at least ``max(0.8 n, 15)`` pings have one), else down to the 90th percentile of the
   pings' good-bin counts; good here is not failing the bad-value, correlation, percent-good,
   error-velocity or amplitude test. (The default, ``"reference"``, is the per-ping test of the
   reference layer in :func:`~adcpkit.stages.pings.editing.edit_codes`.)
4. **wire** (CODAS ``wire``: ``wire_ecutoff`` 0.12 m/s, ``wire_lastbin`` 20; disabled by default
   as CODAS starts it): on station (ship speed over ground below ``wire_speed_max`` between the
   ensemble's first and last pings), bins 1 to ``wire_bins`` whose mean error velocity over the
   accepted pings reaches the threshold are rejected with the bins above and below. CODAS tests
   averaged profiles and also rejects the neighbouring profiles in time; here the ensembles are
   streamed, so only the depth neighbours are.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from adcpkit.core.geodesy import interval_displacement_m
from adcpkit.core.interp import interp_linear
from adcpkit.stages.pings.batch import PingBatch
from adcpkit.stages.pings.editing import PingEditOptions, edit_code

__all__ = ["BeamGeometry", "amplitude_spikes", "bump_coefficient", "bottom_last_good_bin",
           "uhdas_weak_profiles", "ensemble_edits", "SPREADING_COUNTS"]

#: Spreading loss in counts per decade of range (UHDAS: 20 dB at 0.45 dB per count).
SPREADING_COUNTS = 20.0 / 0.45
_GOOD_FOR_WEAK = ("bad_value", "correlation", "percent_good", "error_velocity", "amplitude")


@dataclass(frozen=True)
class BeamGeometry:
    """What the amplitude tests need of the configuration.

    Attributes
    ----------
    beam_angle : float
        Beam angle from the vertical, degrees.
    bin0 : float
        Range of the first bin's centre in bins (bin-1 distance / cell size).
    margin : float
        UHDAS's margin above the bottom, bins ((cell + pulse) / (4 cell)).
    ocean_surveyor : bool
        Copy the last bin's amplitude from the one before (an Ocean Surveyor).
    """

    beam_angle: float
    bin0: float
    margin: float
    ocean_surveyor: bool = False

    @classmethod
    def from_attrs(cls, attrs: dict, cell_distance: np.ndarray) -> BeamGeometry:
        """From the fixed-leader attributes and the bin distances (m)."""
        cell = float(attrs.get("cell_size", 0.0)) or (float(np.diff(cell_distance[:2])[0])
                                                      if cell_distance.size > 1 else 1.0)
        pulse = float(attrs.get("transmit_pulse_length", cell))
        family = str(attrs.get("instrument_family", "")).lower()
        return cls(float(attrs.get("beam_angle", 20.0)), float(cell_distance[0]) / cell,
                   (cell + pulse) / (4.0 * cell), family.startswith(("os", "ocean")))


def _groups(k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(first ping, count, ensemble of each ping, position in it) of the ensembles `k` (sorted)."""
    starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
    counts = np.diff(np.r_[starts, k.size])
    g = np.repeat(np.arange(starts.size), counts)
    return starts, counts, g, np.arange(k.size) - starts[g]


def amplitude_spikes(amp: np.ndarray, k: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """UHDAS ``ampfilt``: the amplitude spikes against the neighbouring pings (module docstring).

    Parameters
    ----------
    amp : numpy.ndarray
        Echo amplitude (n, nc, beams), counts.
    k : numpy.ndarray
        Ensemble of each ping (sorted).
    threshold : float
        Counts above the neighbours' mean.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Rejected ping-bins (n, nc) (the spike's bin and its depth neighbours, any beam), and the
        amplitude with the spikes replaced by the neighbours' mean (int16).
    """
    a = amp.astype(np.int16)
    n = a.shape[0]
    starts, counts, g, pos = _groups(k)
    c = counts[g]
    i = np.arange(n)
    prev = np.where(pos == 0, i + 1, np.where(pos == c - 1, i - 1, i - 1))
    nxt = np.where(pos == 0, i + 2, np.where(pos == c - 1, i - 2, i + 1))
    tested = c > 2
    prev, nxt = np.where(tested, prev, i), np.where(tested, nxt, i)
    amed = (a[prev] + a[nxt]) // 2
    spike = ((a - amed) > threshold) & tested[:, None, None]
    clean = np.where(spike, amed, a)
    slid = spike.copy()  # one bin up and down, from the spikes themselves
    slid[:, 1:] |= spike[:, :-1]
    slid[:, :-1] |= spike[:, 1:]
    return slid.any(axis=-1), clean


def _blackman(h: int) -> np.ndarray:
    x = np.linspace(-1.0, 1.0, 2 * h + 1) * np.pi
    return 0.42 + 0.5 * np.cos(x) + 0.08 * np.cos(2 * x)


def bump_coefficient(ampq: np.ndarray, d: np.ndarray, beam_angle: float) -> np.ndarray:
    """The bump coefficient of each bin (pycurrents ``bump_coeff``): the regression slope of the
    amplitude on a Blackman window centred on the bin, of half-width ``round((1 − cos θ)·d + 1)``
    bins, over the window's bins inside the profile (0 where the window starts above the first
    bin or has fewer than two bins).

    Parameters
    ----------
    ampq : numpy.ndarray
        Amplitude with the spreading loss added back (n, nc, beams), counts.
    d : numpy.ndarray
        Range of each bin, bins.
    beam_angle : float
        Beam angle, degrees.

    Returns
    -------
    numpy.ndarray
        (n, nc, beams), counts (positive for peaks).
    """
    n, nc = ampq.shape[:2]
    hw = np.maximum(1, np.round((1 - np.cos(np.deg2rad(beam_angle))) * d + 1).astype(int))
    out = np.zeros(ampq.shape, float)
    x = ampq.astype(float)
    for j in range(int(hw[0]), nc):
        h = int(hw[j])
        lo, hi = j - h, min(j + h + 1, nc)
        ng = hi - lo
        if lo < 0 or ng < 2:
            continue
        w = _blackman(h)[:ng]
        sw, sww = w.sum(), (w * w).sum()
        seg = x[:, lo:hi]
        sx = seg.sum(axis=1)
        sxw = np.tensordot(seg, w, axes=([1], [0]))
        out[:, j] = (sxw - sx * sw / ng) / (sww - sw * sw / ng)
    return out


def _running_median(x: np.ndarray, g: np.ndarray, pos: np.ndarray, ne: int, m: int, window: int,
                    min_count: int) -> np.ndarray:
    """Centred running median over each ensemble's pings (NaN-aware, truncated at the ends;
    NaN with fewer than `min_count` values) of `x` (n, beams)."""
    half = window // 2
    P = np.full((ne, m + 2 * half) + x.shape[1:], np.nan)
    P[g, pos + half] = x
    from numpy.lib.stride_tricks import sliding_window_view
    W = sliding_window_view(P, window, axis=1)  # (ne, m, beams, window)
    cnt = np.isfinite(W).sum(axis=-1)
    # the windows with a value only (each window's median is its own: the same numbers), so
    # that no all-NaN slice warns (no warnings filter: this runs beside the main thread)
    med = np.full(cnt.shape, np.nan)
    live = cnt > 0
    if live.any():
        med[live] = np.nanmedian(W[live], axis=-1)
    med = np.where(cnt >= min_count, med, np.nan)
    return med[g, pos]


def bottom_last_good_bin(amp: np.ndarray, k: np.ndarray, geom: BeamGeometry, threshold: float,
                         window: int = 11) -> np.ndarray:
    """The last good bin above the bottom found in the amplitude, per ping (module docstring).

    Parameters
    ----------
    amp : numpy.ndarray
        Echo amplitude (n, nc, beams), counts (spikes already replaced).
    k : numpy.ndarray
        Ensemble of each ping (sorted).
    geom : BeamGeometry
        Beam angle, first bin's range, margin.
    threshold : float
        Least bump coefficient of the bottom, counts.
    window : int
        Running-median window over pings, pings.

    Returns
    -------
    numpy.ndarray of int
        0-based last good bin of each ping; -1 where no bottom was found.
    """
    a = amp.astype(float)
    if geom.ocean_surveyor and a.shape[1] > 1:
        a[:, -1] = a[:, -2]
    nc = a.shape[1]
    d = geom.bin0 + np.arange(nc)
    ampq = a + SPREADING_COUNTS * np.log10(np.maximum(d, 1e-3))[None, :, None]
    bump = bump_coefficient(ampq, d, geom.beam_angle)
    cand = np.where(bump >= threshold, ampq, -np.inf)
    mab = np.argmax(cand, axis=1).astype(float)  # (n, beams)
    mab[~np.isfinite(cand.max(axis=1)) | (mab == 0)] = np.nan
    starts, counts, g, pos = _groups(k)
    med = _running_median(mab, g, pos, starts.size, int(counts.max()), int(window), int(window) // 2)
    with np.errstate(invalid="ignore"):
        keep = np.abs(mab - med) <= np.maximum(2.0, np.floor(mab / 25.0))
    filt = np.where(keep, mab, np.nan)
    ngood = np.isfinite(filt).sum(axis=1)
    mabmin = np.fmin.reduce(np.where(np.isfinite(filt), filt, np.inf), axis=1)  # nanmin's numbers, no NaN
    ok = (ngood >= 2) & np.isfinite(mabmin)
    cosb = np.cos(np.deg2rad(geom.beam_angle))
    lgb = np.where(ok, cosb * (np.where(ok, mabmin, 0.0) + geom.bin0) - geom.bin0 - geom.margin, -1.0)
    lgb = np.trunc(lgb).astype(int)  # as UHDAS: toward zero
    return np.where(ok & (lgb >= 0), lgb, -1)


def uhdas_weak_profiles(bad: np.ndarray, lgb: np.ndarray | None, k: np.ndarray, percent: float) -> np.ndarray:
    """UHDAS's weak-profile test per ensemble (module docstring, 3).

    Parameters
    ----------
    bad : numpy.ndarray of bool
        Ping-bins rejected by the tests that count here (n, nc).
    lgb : numpy.ndarray of int or None
        Last good bin of each ping (-1: none), or None without a bottom search.
    k : numpy.ndarray
        Ensemble of each ping (sorted).
    percent : float
        ``weakprof_percent``, percent.

    Returns
    -------
    numpy.ndarray of bool
        Weak pings (n,).
    """
    n, nc = bad.shape
    out = np.zeros(n, bool)
    starts, counts, _, _ = _groups(k)
    for s, c in zip(starts, counts):
        sl = slice(s, s + c)
        maxbin = None
        if lgb is not None:
            lg = lgb[sl]
            if (lg >= 0).sum() > max(0.8 * c, 15):
                maxbin = int(np.median(lg[lg >= 0]))
        if maxbin is None:
            nv = np.sort(nc - bad[sl].sum(axis=1))
            maxbin = max(1, int(nv[int(np.floor(0.9 * c))]) if c else 1)
        maxbin = min(maxbin, nc - 1)
        ngood = maxbin + 1 - bad[sl, :maxbin + 1].sum(axis=1)
        out[sl] = ngood < max(1, int(percent / 100.0 * maxbin))
    return out


def _ship_speed(t_first: np.ndarray, t_last: np.ndarray, fix) -> np.ndarray:
    """Ship speed over ground between the ensembles' first and last pings, m/s (NaN unknown)."""
    if fix is None:
        return np.full(t_first.size, np.nan)
    lo0, la0 = interp_linear(t_first, fix[0], fix[1], fix[2], max_gap_s=60.0)
    lo1, la1 = interp_linear(t_last, fix[0], fix[1], fix[2], max_gap_s=60.0)
    de, dn = interval_displacement_m(lo0, la0, lo1, la1)
    dist = np.hypot(de, dn)
    with np.errstate(invalid="ignore", divide="ignore"):
        return dist / ((t_last - t_first) / 1e9)


def _wire(b: PingBatch, code: np.ndarray, k: np.ndarray, edit: PingEditOptions, fix) -> np.ndarray:
    """The ping-bins the CODAS wire test rejects (module docstring, 4)."""
    starts, counts, g, _ = _groups(k)
    speed = _ship_speed(b.utc[starts], b.utc[starts + counts - 1], fix)
    nb = min(int(edit.wire_bins), code.shape[1])
    acc = code[:, :nb] == 0
    e = np.where(acc, b.error[:, :nb], 0.0)
    n_acc = np.add.reduceat(acc.astype(np.int64), starts, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        e_mean = np.add.reduceat(e, starts, axis=0) / n_acc
    on = speed < float(edit.wire_speed_max)
    wire = on[:, None] & (np.abs(np.nan_to_num(e_mean)) >= float(edit.wire_error_velocity_max)) & (n_acc > 0)
    slid = wire.copy()
    slid[:, 1:] |= wire[:, :-1]
    slid[:, :-1] |= wire[:, 1:]
    out = np.zeros(code.shape, bool)
    out[:, :nb] = slid[g]
    return out


def ensemble_edits(b: PingBatch, k: np.ndarray, edit: PingEditOptions, geom: BeamGeometry | None,
                   fix=None) -> PingBatch:
    """The batch `b` of complete ensembles `k` with the tests of this module added to its codes.

    Parameters
    ----------
    b : PingBatch
        Pings of complete ensembles, sorted by time.
    k : numpy.ndarray
        Ensemble of each ping.
    edit : PingEditOptions
        The thresholds (0 disables a test; the amplitude tests need echo intensity in the file).
    geom : BeamGeometry or None
        The configuration (None: no amplitude tests).
    fix : tuple, optional
        The fixes (time ns, lon, lat) for the ship speed of the wire test.

    Returns
    -------
    PingBatch
        A new batch (`b` is not modified).
    """
    if b.utc.size == 0:
        return b
    code = b.code.copy()

    def flag(mask, name):
        code[(code == 0) & mask] = edit_code(name)

    has_amp = b.amp.ndim == 3 and b.amp.shape[1] == code.shape[1] and b.amp.shape[2] > 0 and geom is not None
    lgb = None
    if has_amp:
        clean = b.amp
        if edit.amplitude_spike_max > 0:
            spikes, clean = amplitude_spikes(b.amp, k, edit.amplitude_spike_max)
            flag(spikes, "amplitude")
        if edit.bottom_bump_min > 0:
            lgb = bottom_last_good_bin(clean, k, geom, edit.bottom_bump_min, edit.bottom_median_pings)
            flag((lgb >= 0)[:, None] & (np.arange(code.shape[1])[None, :] > lgb[:, None]), "bottom")
    if edit.weak_profile_method == "uhdas":
        bad = np.isin(code, [edit_code(t) for t in _GOOD_FOR_WEAK])
        weak = uhdas_weak_profiles(bad, lgb, k, edit.weak_profile_percent)
        flag(np.broadcast_to(weak[:, None], code.shape), "weak_profile")
    if edit.wire_error_velocity_max > 0:
        flag(_wire(b, code, k, edit, fix), "wire")
    return replace(b, code=code)
