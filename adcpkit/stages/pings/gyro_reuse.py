"""The gyro heading at the attitude samples of a log window, reusing the values of the previous
window where they cannot differ (:class:`GyroAtSamples`).

The window of logs moves with the pings: each new window holds most of the samples of the one
before. The circular interpolation of HDT to an attitude sample
(:func:`adcpkit.core.interp.interp_circular_deg`) uses only the finite HDT samples next to it,
so where both windows hold the same HDT samples (times and headings, bit for bit) and the same
attitude times, the values inside that stretch (one finite HDT sample in from either end) are
those of the window before; the rest is interpolated afresh. The numbers are those of
interpolating the whole window.
"""

from __future__ import annotations

import numpy as np

from adcpkit.core.interp import interp_circular_deg

__all__ = ["GyroAtSamples"]


def _same_stretch(th: np.ndarray, hh: np.ndarray, pt: np.ndarray, ph: np.ndarray) -> tuple[int, int] | None:
    """The times (ns) strictly inside which the HDT streams (`th`, `hh`) and (`pt`, `ph`) hold
    the same samples with a finite sample to spare on either side, or None."""
    if not (th.size and pt.size):
        return None
    lo, hi = max(int(th[0]), int(pt[0])), min(int(th[-1]), int(pt[-1]))
    if hi <= lo:
        return None
    a, b = int(np.searchsorted(th, lo, "left")), int(np.searchsorted(th, hi, "right"))
    c, d = int(np.searchsorted(pt, lo, "left")), int(np.searchsorted(pt, hi, "right"))
    if b - a != d - c or not np.array_equal(th[a:b], pt[c:d]) or hh[a:b].tobytes() != ph[c:d].tobytes():
        return None
    f = np.flatnonzero(np.isfinite(hh[a:b]))
    if f.size < 4:
        return None
    return int(th[a + f[1]]), int(th[a + f[-2]])


class GyroAtSamples:
    """The gyro heading at the attitude samples of successive windows (see the module
    docstring); `max_gap_s` is the longest HDT interval interpolated across, s."""

    def __init__(self, max_gap_s: float):
        self.max_gap_s = float(max_gap_s)
        self.prev: tuple | None = None  # (attitude times, HDT times, HDT headings, gyro)

    def _interp(self, ta: np.ndarray, th: np.ndarray, hh: np.ndarray) -> np.ndarray:
        return interp_circular_deg(ta, th, hh, max_gap_s=self.max_gap_s)

    def _reuse(self, ta: np.ndarray, th: np.ndarray, hh: np.ndarray) -> tuple[int, int, np.ndarray] | None:
        """(first, end, values): attitude samples first:end of `ta` keep the previous values."""
        if self.prev is None:
            return None
        pa, pt, ph, pg = self.prev
        got = _same_stretch(th, hh, pt, ph)
        if got is None:
            return None
        lo, hi = got
        qa, qb = int(np.searchsorted(ta, lo, "right")), int(np.searchsorted(ta, hi, "left"))
        ra, rb = int(np.searchsorted(pa, lo, "right")), int(np.searchsorted(pa, hi, "left"))
        if qb <= qa or qb - qa != rb - ra or not np.array_equal(ta[qa:qb], pa[ra:rb]):
            return None
        return qa, qb, pg[ra:rb]

    def gyro(self, ta: np.ndarray, th: np.ndarray, hh: np.ndarray) -> np.ndarray:
        """Gyro heading at the attitude times `ta` (ns, sorted) from the HDT stream (`th` ns,
        sorted; `hh` degrees), degrees in [0, 360), NaN across gaps."""
        got = self._reuse(ta, th, hh)
        if got is None:
            g = self._interp(ta, th, hh)
        else:
            qa, qb, kept = got
            g = np.empty(ta.size)
            g[qa:qb] = kept
            g[:qa] = self._interp(ta[:qa], th, hh)
            g[qb:] = self._interp(ta[qb:], th, hh)
        self.prev = (ta, th, hh, g)
        return g
