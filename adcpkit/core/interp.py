"""Interpolation of navigation and heading streams to other times, never across a gap.

One rule for every reader and stage: a query time gets a value only when the samples that
bracket it are at most `max_gap_s` apart (or it falls exactly on a sample), and it lies within
`outside_s` of the sampled span (:func:`adcpkit.core.navigation.interpolation_gaps`). The VmDas
and WinRiver readers allow `outside_s` = `max_gap_s` at the ends of a file (a fix a few seconds
after the first ensemble still places it); the ping path allows none.
"""

from __future__ import annotations

import numpy as np

from adcpkit.core.navigation import interpolation_gaps

__all__ = ["interp_linear", "interp_circular_deg", "stream_window"]

_NS = 1_000_000_000


def stream_window(t_ns: np.ndarray, tq_ns: np.ndarray, pad_s: float) -> slice:
    """The part of a sorted stream that interpolation to the sorted times `tq_ns` can touch, so
    that a batch costs its own length, not the cruise's.

    Parameters
    ----------
    t_ns : numpy.ndarray of int64
        Sample times, ns, increasing.
    tq_ns : numpy.ndarray of int64
        Query times, ns, increasing.
    pad_s : float
        Margin on either side, s.

    Returns
    -------
    slice
        Into `t_ns`, one sample beyond the padded span on either side.
    """
    if tq_ns.size == 0 or t_ns.size == 0:
        return slice(0, 0)
    pad = int(pad_s * _NS)
    i0 = max(int(np.searchsorted(t_ns, tq_ns[0] - pad)) - 1, 0)
    i1 = min(int(np.searchsorted(t_ns, tq_ns[-1] + pad)) + 1, t_ns.size)
    return slice(i0, i1)


def _window(tq_ns: np.ndarray, t_ns: np.ndarray, max_gap_s: float, outside_s: float) -> slice:
    """The part of the stream interpolation to `tq_ns` can touch (all of it unless `outside_s`
    is 0 and `tq_ns` is sorted: a window is only safe with no tolerance outside the span, as a
    missing sample at its edge must not turn "across a gap" into "just after the last sample")."""
    if outside_s == 0 and tq_ns.size and t_ns.size and np.all(tq_ns[1:] >= tq_ns[:-1]):
        return stream_window(t_ns, tq_ns, max_gap_s)
    return slice(None)


def _prepare(tq_ns, t_ns, values, max_gap_s, outside_s, windowed: bool = False):
    tq_ns = np.asarray(tq_ns, np.int64)
    t_ns = np.asarray(t_ns, np.int64)
    values = [np.asarray(v, float) for v in values]
    if not windowed:
        w = _window(tq_ns, t_ns, max_gap_s, outside_s)
        t_ns, values = t_ns[w], [v[w] for v in values]
    ok = np.logical_and.reduce([np.isfinite(v) for v in values]) if values else np.ones(t_ns.size, bool)
    t_ns, values = t_ns[ok], [v[ok] for v in values]
    bad = interpolation_gaps(tq_ns, t_ns, max_gap_s, outside_s=outside_s)
    return tq_ns, t_ns, values, bad


def interp_linear(tq_ns, t_ns, *values, max_gap_s: float, outside_s: float = 0.0):
    """Samples interpolated linearly in time to `tq_ns`, NaN across gaps.

    Parameters
    ----------
    tq_ns : array of int64
        Query times, ns.
    t_ns : array of int64
        Sample times, ns, increasing.
    *values : array of float
        One or more sampled quantities (units kept); a sample is used where all are finite.
    max_gap_s : float, keyword-only
        Longest interval between bracketing samples to interpolate across, s.
    outside_s : float, keyword-only
        Tolerance outside the sampled span, s (the nearest sample's value is held there).

    Returns
    -------
    tuple of numpy.ndarray
        One float array per quantity, on `tq_ns`.
    """
    return _interp_prepared(*_prepare(tq_ns, t_ns, values, max_gap_s, outside_s))


def _interp_prepared(tq_ns, t_ns, values, bad) -> tuple:
    """The interpolation of :func:`interp_linear` on its prepared samples (the times in seconds
    computed once for all the quantities)."""
    if not t_ns.size:
        return tuple(np.full(tq_ns.size, np.nan) for _ in values)
    tq_s, t_s = tq_ns / 1e9, t_ns / 1e9
    out = []
    for v in values:
        o = np.interp(tq_s, t_s, v)
        o[bad] = np.nan
        out.append(o)
    return tuple(out)


def interp_circular_deg(tq_ns, t_ns, deg, *, max_gap_s: float, outside_s: float = 0.0) -> np.ndarray:
    """Headings interpolated circularly (through their sine and cosine) to `tq_ns`.

    Parameters
    ----------
    tq_ns : array of int64
        Query times, ns.
    t_ns : array of int64
        Sample times, ns, increasing.
    deg : array of float
        Headings, degrees clockwise from true north.
    max_gap_s : float, keyword-only
        Longest interval between bracketing samples to interpolate across, s.
    outside_s : float, keyword-only
        Tolerance outside the sampled span, s.

    Returns
    -------
    numpy.ndarray
        Headings in [0, 360) degrees, NaN across gaps.
    """
    tq_ns = np.asarray(tq_ns, np.int64)
    t_ns = np.asarray(t_ns, np.int64)
    w = _window(tq_ns, t_ns, max_gap_s, outside_s)  # the sines and cosines of the window only
    r = np.deg2rad(np.asarray(deg, float)[w])
    s, c = _interp_prepared(*_prepare(tq_ns, t_ns[w], (np.sin(r), np.cos(r)), max_gap_s, outside_s, windowed=True))
    return np.rad2deg(np.arctan2(s, c)) % 360.0
