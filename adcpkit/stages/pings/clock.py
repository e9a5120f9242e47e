"""UTC of the pings: the PC clock VmDas writes minus the PC−UTC offset, from the navigation
block, else the ``$PADCP`` tags of the logs, else the given offset, else interpolated between
known offsets, else none (the PC clock taken as UTC); and the pings whose clock disagrees with
their neighbours (:func:`clock_outliers`).

**Clock outliers.** Consecutive pings of a file carry consecutive ensemble numbers, so a
ping's time is predicted by its neighbours': ``t ≈ t_j + τ·(e − e_j)`` with τ the median time
per ensemble number. The residual ``r = t − τ·e`` is constant along a file, steps where the
clock or the ensemble count was reset (a new deployment, a PC clock set), and jumps for a single
ping whose clock (or ensemble number) was damaged: a ping stamped 1999 in a 2024 file, or an hour
early. A ping whose residual differs from the running median of the residuals of the 21 pings
around it (in file order) by more than :data:`CLOCK_OUTLIER_S` or :data:`CLOCK_OUTLIER_PINGS` ping
intervals, whichever is larger, is a clock outlier: dropped and counted
(``n_clock_outlier_pings``). A running median follows a step at once, so a real reset drops
nothing; ten bad pings in a row are still outvoted. A file of fewer than 3 pings with a clock
cannot be judged and is kept.

**Damaged tags.** The ``$PADCP`` tags carry no checksum, but VmDas writes each one into both the
N1R and the N2R: copies that disagree, and an offset more than :data:`TAG_OFFSET_TOL_S` from its
neighbours', are a damaged tag; the ping's offset is then taken from the next source (counted as
``n_bad_tag_pings``). A damaged digit that moves one copy by less than that, with only one log
given, is not seen (the ping moves by less than a second).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from adcpkit.stages.pings._helpers import NAT, WIDE

if TYPE_CHECKING:  # the type only: the logs module imports the plan, which imports this
    from adcpkit.stages.pings.logs import LogWindow

__all__ = ["utc_from_pc_clock", "clock_outliers", "tag_offset_outliers", "CLOCK_OUTLIER_S", "CLOCK_OUTLIER_PINGS",
           "TAG_OFFSET_TOL_S"]

#: Smallest disagreement with the neighbours that makes a ping's clock an outlier, s.
CLOCK_OUTLIER_S = 10.0
#: The same in ping intervals (the larger of the two applies), pings.
CLOCK_OUTLIER_PINGS = 5
#: Largest departure of a ping's ``$PADCP`` PC − UTC offset from its neighbours', s.
TAG_OFFSET_TOL_S = 1.0
_HALF = 10  # half-width of the running median, pings


def running_median(x: np.ndarray) -> np.ndarray:
    """The running median of the 2·_HALF + 1 values around each of `x` (fewer at the ends).

    Parameters
    ----------
    x : numpy.ndarray
        Finite values (n,), in file order.

    Returns
    -------
    numpy.ndarray of float
        (n,): the median of ``x[i − _HALF : i + _HALF + 1]`` (the part inside `x`), as
        ``np.nanmedian`` of the NaN-padded windows gives it (without its masked-array cost).
    """
    n = x.size
    if n == 0:
        return np.zeros(0)
    pad = np.concatenate([np.full(_HALF, np.nan), np.asarray(x, float), np.full(_HALF, np.nan)])
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * _HALF + 1)
    i = np.arange(n)
    ends = (i < _HALF) | (i >= n - _HALF)
    med = np.empty(n)
    med[~ends] = np.median(win[~ends], axis=1)
    # the end windows: the middle of their sorted values inside `x` (NaN sorts last)
    w = np.sort(win[ends], axis=1)
    c = np.isfinite(w).sum(axis=1)
    r = np.arange(w.shape[0])
    lo, hi = w[r, (c - 1) // 2], w[r, c // 2]
    med[ends] = np.where(c % 2 == 1, lo, (lo + hi) / 2.0)
    return med


def clock_outliers(t: np.ndarray, en: np.ndarray) -> np.ndarray:
    """The pings whose clock disagrees with their ensemble-number neighbours (module docstring).

    Parameters
    ----------
    t : numpy.ndarray of int64
        Time of each ping in file order, ns (NaT: none; never an outlier).
    en : numpy.ndarray of int64
        Its ensemble number.

    Returns
    -------
    numpy.ndarray of bool
        True for a clock outlier.
    """
    out = np.zeros(t.size, bool)
    idx = np.flatnonzero(t != NAT)
    if idx.size < 3:
        return out
    tt, ee = t[idx], en[idx].astype(np.int64)
    de, dt = np.diff(ee), np.diff(tt)
    step = de > 0
    if not step.any():
        return out
    tau = float(np.median(dt[step] / de[step]))  # ns per ensemble number
    r = (tt - tt[0]).astype(float) - tau * (ee - ee[0]).astype(float)
    med = running_median(r)
    tol = max(CLOCK_OUTLIER_S * 1e9, CLOCK_OUTLIER_PINGS * abs(tau))
    out[idx[np.abs(r - med) > tol]] = True
    return out


def tag_offset_outliers(offset: np.ndarray) -> np.ndarray:
    """Per-ping PC − UTC offsets (s, file order; NaN: none) more than :data:`TAG_OFFSET_TOL_S`
    off the running median of the 21 around them: a damaged ``$PADCP`` tag (its digits carry no
    checksum). The offset of a PC clock moves by steps (the clock set) and slow drift, which the
    running median follows."""
    out = np.zeros(offset.size, bool)
    idx = np.flatnonzero(np.isfinite(offset))
    if idx.size < 3:
        return out
    x = offset[idx]
    med = running_median(x)
    out[idx[np.abs(x - med) > TAG_OFFSET_TOL_S]] = True
    return out


def utc_from_pc_clock(pc: np.ndarray, en: np.ndarray, nav_offset: np.ndarray, window: LogWindow,
                      pc_clock_offset: float | None, *,
                      offset_source: str = "navigation block") -> tuple[np.ndarray, np.ndarray, set[str], int]:
    """UTC of the pings of one file.

    Parameters
    ----------
    pc : numpy.ndarray of int64
        PC clock of each ping, ns (NaT: none).
    en : numpy.ndarray of int64
        Ensemble number of each ping.
    nav_offset : numpy.ndarray
        PC clock minus UTC from the navigation block, s (NaN where none).
    window : LogWindow
        The logs; those with the ``$PADCP`` tags of these ensembles are loaded if needed.
    pc_clock_offset : float or None
        PC clock minus UTC, s, for the pings that have neither.
    offset_source : str, keyword-only
        Where `nav_offset` comes from, as noted ("navigation block"; UHDAS: its clock fit).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray, set of str, int)
        UTC of each ping (int64 ns, NaT without a PC clock), the offset used (s), where the
        offsets came from, and the number of pings whose ``$PADCP`` tag was damaged (its copies
        in the N1R and N2R disagree, or its offset is off its neighbours' by more than
        :data:`TAG_OFFSET_TOL_S`): those take the next source (`pc_clock_offset`, else the
        offsets interpolated between their neighbours').
    """
    notes = set()
    n_bad_tags = 0
    offset = nav_offset
    n = pc.size
    if np.isfinite(offset).any():
        notes.add(offset_source)
    if np.isnan(offset).any() and n:
        good_pc = pc[pc != NAT]
        window.ensure_ens(int(en.min()), int(en.max()), int(good_pc.min()) if good_pc.size else -WIDE,
                          int(good_pc.max()) if good_pc.size else WIDE)
        padcp = window.padcp()
        if padcp is not None and padcp[0].size:
            i = np.clip(np.searchsorted(padcp[0], en), 0, padcp[0].size - 1)
            hit = padcp[0][i] == en
            fill = np.where(hit, padcp[1][i], np.nan)
            damaged = np.isnan(offset) & hit & np.isnan(fill)  # copies that disagree
            bad = tag_offset_outliers(np.where(np.isnan(offset), fill, np.nan))
            fill[bad] = np.nan
            n_bad_tags = int((damaged | bad).sum())
            took = np.isnan(offset) & np.isfinite(fill)
            if took.any():
                offset = np.where(took, fill, offset)
                notes.add("$PADCP tags")
    if np.isnan(offset).any() and pc_clock_offset is not None:
        offset = np.where(np.isnan(offset), float(pc_clock_offset), offset)
        notes.add("pc_clock_offset argument")
    if np.isnan(offset).any():
        known = np.isfinite(offset)
        if known.any():
            offset = np.interp(np.arange(n), np.flatnonzero(known), offset[known])
            notes.add("interpolated between known offsets")
        else:
            offset = np.zeros(n)
            notes.add("none known: PC clock taken as UTC")
    utc = np.where(pc == NAT, NAT, pc - np.rint(offset * 1e9).astype(np.int64))
    return utc, offset, notes, n_bad_tags
