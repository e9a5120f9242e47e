"""UTC from the logging computer's monotonic clock, as UHDAS computes it (pycurrents
``pycurrents/adcp/gbin.py``, ``TimeCal`` and ``linfit``).

The UHDAS loggers stamp every record with two clocks of the logging PC (``serial_c/clocks.c``
``clocks_read``): the realtime clock (``u_dday``, ``unix_dday``), which NTP or a person may step
at any time, and the monotonic clock (``m_dday``, ``monotonic_dday``; seconds since boot / 86400),
which never steps but runs at the rate of the PC's crystal and restarts at a reboot. Neither is
UTC. The GPS fixes carry UTC; the time from the receiver's fix to the logger's stamp (serial
latency) is positive and varies. So, per segment of files:

1. ``dt = dday_gps − m_dday`` for every fix of the segment's position messages;
2. the running maximum of ``dt`` over ``nwindow`` = 61 fixes (full windows only): the fixes with
   the least latency;
3. a straight line ``dt ≈ p0 + p1·m_dday`` fitted by least squares to those maxima; with fewer than
   ``2·nwindow`` fixes, ``p0 = max(dt)`` and ``p1 = 0``;
4. UTC of anything stamped in the segment: ``dday = p0 + (1 + p1)·m_dday``.

Segments: a new segment starts at a file whose first monotonic time differs from the previous
file's last by more than 10 s (a reboot or a stop of logging), and a segment of more than
``max_files`` files (6: 12 h of 2-h files) is cut into pieces of at most that many. UHDAS cuts with
``numpy.arange`` steps, which can leave a one-file tail; adcpkit cuts into equal pieces
(``numpy.array_split``), which never does. The file ranges here come from the position messages
and the ping index of each file (UHDAS: the position messages alone), so a file without fixes
still gets the fit of its segment.

Days are decimal days of the cruise's year base (the year of the first file); the monotonic
clock has no year base.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["NWINDOW", "SEGMENT_JUMP_S", "MAX_FILES_PER_SEGMENT", "fit_monotonic_clock", "clock_segments",
           "ClockFit", "FileClock", "yearbase_days", "infer_yearbase"]

#: Running-maximum window of the fit, fixes (gbin ``TimeCal.fit(nwindow=61)``).
NWINDOW = 61
#: Monotonic-clock jump between files that starts a new segment, s (``TimeCal.split``).
SEGMENT_JUMP_S = 10.0
#: Most files per fitted segment (``Gbinner(max_files_per_seg=6)``).
MAX_FILES_PER_SEGMENT = 6


@dataclass(frozen=True)
class ClockFit:
    """The fit of one segment: ``dday = p0 + (1 + p1)·m_dday``.

    Attributes
    ----------
    p0 : float
        Offset, days (of the cruise year base).
    p1 : float
        Rate of the monotonic clock relative to UTC, minus one (dimensionless; 1e-5 is 0.86 s/day).
    n_fixes : int
        Fixes used.
    method : {"line", "max", "none"}
        A line through the running maxima, the maximum alone (fewer than ``2·nwindow`` fixes), or
        no fixes at all (the segment's times are unknown).
    resid_s : float
        Root-mean-square of the running maxima about the line, s (NaN unless ``"line"``).
    """

    p0: float
    p1: float
    n_fixes: int
    method: str
    resid_s: float = float("nan")

    @property
    def ok(self) -> bool:
        """Whether the fit gives times (it had fixes)."""
        return self.method != "none"

    def dday(self, m_dday) -> np.ndarray:
        """UTC decimal day of monotonic times `m_dday` (days), days."""
        return self.p0 + (1.0 + self.p1) * np.asarray(m_dday, float)


def fit_monotonic_clock(m_dday: np.ndarray, dday: np.ndarray, nwindow: int = NWINDOW) -> ClockFit:
    """Fit UTC against the monotonic clock for one segment (module docstring, steps 1-3).

    Parameters
    ----------
    m_dday : numpy.ndarray
        Monotonic clock of the logger's stamp of each fix, days.
    dday : numpy.ndarray
        UTC of the fixes, decimal days.
    nwindow : int
        Running-maximum window, fixes (61).

    Returns
    -------
    ClockFit
    """
    ok = np.isfinite(m_dday) & np.isfinite(dday)
    tm, dt = np.asarray(m_dday, float)[ok], (np.asarray(dday, float) - np.asarray(m_dday, float))[ok]
    if tm.size:  # in monotonic order (files are; a segment of several files may not be)
        o = np.argsort(tm, kind="stable")
        tm, dt = tm[o], dt[o]
    n = int(tm.size)
    if n == 0:
        return ClockFit(0.0, 0.0, 0, "none")
    if n < 2 * nwindow:
        return ClockFit(float(dt.max()), 0.0, n, "max")
    from numpy.lib.stride_tricks import sliding_window_view

    rmax = sliding_window_view(dt, nwindow).max(axis=1)
    centre = tm[nwindow // 2: nwindow // 2 + rmax.size]
    A = np.column_stack([np.ones(centre.size), centre - centre.mean()])
    (a, p1), *_ = np.linalg.lstsq(A, rmax, rcond=None)
    p0 = a - p1 * centre.mean()
    resid = rmax - (p0 + p1 * centre)
    return ClockFit(float(p0), float(p1), n, "line", float(np.sqrt(np.mean(resid ** 2)) * 86400.0))


def clock_segments(first_m: np.ndarray, last_m: np.ndarray, *, jump_s: float = SEGMENT_JUMP_S,
                   max_files: int = MAX_FILES_PER_SEGMENT) -> tuple[list[tuple[int, int]], np.ndarray]:
    """The fitted segments of a run of files (module docstring).

    Parameters
    ----------
    first_m, last_m : numpy.ndarray
        First and last monotonic time of each file, in file order, days (NaN: unknown; such a
        file joins the segment before it, and the next file starts a new one).
    jump_s : keyword-only
        Jump that starts a new segment, s (10).
    max_files : keyword-only
        Most files per piece (6).

    Returns
    -------
    (list of (int, int), numpy.ndarray of bool)
        Pieces as file index ranges ``[i0, i1)``, and per file whether a new time segment (not
        just a new piece) starts there.
    """
    n = int(np.asarray(first_m).size)
    start = np.zeros(n, bool)
    if n == 0:
        return [], start
    start[0] = True
    prev_end = np.nan
    for i in range(n):  # the last known end before each file
        if i and np.isfinite(first_m[i]) and np.isfinite(prev_end):
            start[i] = abs(first_m[i] - prev_end) * 86400.0 > jump_s
        if np.isfinite(last_m[i]):
            prev_end = last_m[i]
    edges = list(np.flatnonzero(start)) + [n]
    pieces = []
    for a, b in zip(edges[:-1], edges[1:]):
        k = -(-(b - a) // int(max_files))
        for part in np.array_split(np.arange(a, b), k):
            pieces.append((int(part[0]), int(part[-1]) + 1))
    return pieces, start


@dataclass(frozen=True)
class FileClock:
    """The clock of one file base: the year base of its logs' decimal days and the fit of its
    segment.

    Attributes
    ----------
    yearbase : int
        Year base of the base's ``u_dday``/``dday`` (the logger's; inferred from the file name).
    cruise_yearbase : int
        Year base of the fit's decimal days (the year of the cruise's first file).
    fit : ClockFit
        The segment's fit.
    segment : int
        Index of the time segment (a new one after each reboot or stop of logging).
    """

    yearbase: int
    cruise_yearbase: int
    fit: ClockFit
    segment: int = 0

    def ns_from_dday(self, dday) -> np.ndarray:
        """Times of decimal days of the base's own year base, int64 ns (the int64 minimum where
        NaN)."""
        return _ns(self.yearbase, dday)

    def ns_from_monotonic(self, m_dday) -> np.ndarray:
        """UTC of monotonic-clock times through the fit, int64 ns (the int64 minimum where NaN or
        without a fit)."""
        m = np.asarray(m_dday, float)
        if not self.fit.ok:
            return np.full(m.shape, np.iinfo(np.int64).min, np.int64)
        return _ns(self.cruise_yearbase, self.fit.dday(m))


def _ns(yearbase: int, dday) -> np.ndarray:
    d = np.asarray(dday, float)
    origin = np.datetime64(f"{int(yearbase):04d}-01-01", "ns").astype(np.int64)
    ok = np.isfinite(d)
    return np.where(ok, origin + np.rint(np.where(ok, d, 0.0) * 86400e9).astype(np.int64), np.iinfo(np.int64).min)


def yearbase_days(yearbase: int, cruise_yearbase: int) -> float:
    """Days from 1 January of `cruise_yearbase` to 1 January of `yearbase`."""
    a = np.datetime64(f"{int(yearbase):04d}-01-01")
    b = np.datetime64(f"{int(cruise_yearbase):04d}-01-01")
    return float((a - b).astype("timedelta64[D]").astype(int))


def infer_yearbase(u_dday: float, name_ns: int, year: int) -> int:
    """The year base that puts a PC-clock decimal day `u_dday` nearest the PC time in the file's
    name (`name_ns`, ns), among the name's `year` and its neighbours."""
    if not np.isfinite(u_dday):
        return int(year)
    cands = (year - 1, year, year + 1)
    err = [abs(int(_ns(y, u_dday)) - name_ns) for y in cands]
    return int(cands[int(np.argmin(err))])
