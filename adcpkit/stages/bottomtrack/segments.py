"""Bottom-track depth range and contiguous segments (method notes §4.1).

Segments end at a BT gap, a time gap between ensembles longer than ``max_gap_s`` (default 6 s
= Btplot's ``max_gap`` of 0.1 min), a depth outside the per-sonar range (§4.1 table,
``cruise.attrs["instrument"]``) or a nav speed below ``min_speed``. Segments shorter than
``min_ensembles`` are dropped with one :class:`~adcpkit.exceptions.CalibrationQualityWarning`
naming them.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr

from adcpkit.core.timeutil import ns_from_time
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.stages.bottomtrack.prepared import PreparedCruise

__all__ = [
    "BT_DEPTH_RANGE",
    "DEFAULT_BT_DEPTH_RANGE",
    "bt_depth_range",
    "depth_limits",
    "SegmentOptions",
    "find_segments",
    "segments_from_periods",
    "bt_segments",
    "resolve_period",
]

#: UHDAS per-sonar BT depth limits (min, max), m (pycurrents ``uhdas_defaults``; method notes §4.1).
BT_DEPTH_RANGE: dict[str, tuple[float, float]] = {
    "wh1200": (2.0, 50.0),
    "wh600": (5.0, 80.0), "bb600": (5.0, 80.0),
    "wh300": (10.0, 300.0), "bb300": (10.0, 300.0), "nb300": (10.0, 300.0),
    "wh150": (20.0, 800.0), "nb150": (20.0, 800.0), "os150": (20.0, 800.0), "ec150": (20.0, 800.0),
    "bb150": (10.0, 800.0),
    "os75": (40.0, 1000.0), "wh75": (40.0, 1000.0), "bb75": (40.0, 1000.0), "ec75": (40.0, 1000.0),
    "os38": (80.0, 1800.0), "pn45": (80.0, 1800.0), "ec38": (80.0, 1800.0),
    "sv300": (10.0, 120.0), "sv500": (5.0, 60.0), "sv1000": (2.0, 25.0),
    # river instruments (not in UHDAS; adcpkit.io.instrument_name): [ASSUMPTION] near TRDI's
    # stated bottom-tracking ranges, StreamPro (2 MHz, written 2000 or 2400) to about 10 m,
    # RiverPro 1200 kHz to about 30 m, RiverRay 600 kHz to about 100 m
    "sp2000": (0.2, 10.0), "sp2400": (0.2, 10.0), "rp1200": (0.3, 30.0), "rr600": (0.4, 100.0),
}
#: [P10] "about 40 to 450 meters" for a 150 kHz transducer: the fallback for unknown sonars, m.
DEFAULT_BT_DEPTH_RANGE: tuple[float, float] = (40.0, 450.0)

_NS = 1_000_000_000


def bt_depth_range(instrument: str | None) -> tuple[float, float, str]:
    """BT depth limits for a sonar name as CODAS spells it.

    Mixed-ping names (``os75nb``, ``os38bb``) use their base entry (pycurrents ``quick_run``).
    An unknown or missing name gives a :class:`CalibrationQualityWarning` and the [P10] band.

    Parameters
    ----------
    instrument : str or None
        Sonar name, e.g. ``"nb150"``, ``"os75nb"`` (``cruise.attrs["instrument"]``).

    Returns
    -------
    (min_depth, max_depth, source) : float, float, str
        Limits in m and where they came from (the table key or "[P10] default").
    """
    name = str(instrument or "").strip().lower()
    if name in BT_DEPTH_RANGE:
        return (*BT_DEPTH_RANGE[name], name)
    m = re.match(r"^([a-z]+\d+)", name)
    if m and m.group(1) in BT_DEPTH_RANGE:
        return (*BT_DEPTH_RANGE[m.group(1)], m.group(1))
    warnings.warn(
        f"unknown sonar {instrument!r} (cruise.attrs['instrument']): no UHDAS BT depth range; "
        f"using the [P10] 150-kHz band {DEFAULT_BT_DEPTH_RANGE[0]:g}-{DEFAULT_BT_DEPTH_RANGE[1]:g} m "
        "(pass min_depth=, max_depth= to choose)", CalibrationQualityWarning, stacklevel=3)
    return (*DEFAULT_BT_DEPTH_RANGE, "[P10] default")


def depth_limits(cruise: xr.Dataset, min_depth: float | None,
                 max_depth: float | None) -> tuple[float, float, str]:
    """(min, max, source) of the BT depth range, m: the ones given, the rest from the sonar
    table (:func:`bt_depth_range`; source "user" when both are given)."""
    if min_depth is not None and max_depth is not None:
        return float(min_depth), float(max_depth), "user"
    lo, hi, src = bt_depth_range(cruise.attrs.get("instrument"))
    return (lo if min_depth is None else float(min_depth),
            hi if max_depth is None else float(max_depth), src)


@dataclass(frozen=True)
class SegmentOptions:
    """The editing thresholds that make bottom-track segments (method notes §4.1).

    Attributes
    ----------
    min_depth, max_depth : float
        BT depth range, m (resolved per sonar by :func:`depth_limits`).
    depth_source : str
        Where the depth range came from (the sonar key, "[P10] default" or "user").
    min_speed : float
        Minimum ship speed over ground from the fixes, m/s (default 2, CODAS).
    max_gap_s : float
        Longest time gap between consecutive ensembles inside a segment, s (default 6 = the
        Btplot ``max_gap`` of 0.1 min).
    min_ensembles : int
        Shortest usable segment, ensembles (default 10).
    """

    min_depth: float
    max_depth: float
    depth_source: str = "user"
    min_speed: float = 2.0
    max_gap_s: float = 6.0
    min_ensembles: int = 10

    def thresholds(self) -> dict:
        """The thresholds as recorded in ``attrs["thresholds"]`` (units in the key names)."""
        return {
            "min_depth_m": float(self.min_depth), "max_depth_m": float(self.max_depth),
            "depth_range_source": self.depth_source, "min_speed_m_s": float(self.min_speed),
            "max_gap_s": float(self.max_gap_s), "min_ensembles": int(self.min_ensembles)}


def find_segments(prep: PreparedCruise, options: SegmentOptions) -> pd.DataFrame:
    """The :func:`bt_segments` table of the prepared cruise (module docstring)."""
    min_depth, max_depth, min_speed = options.min_depth, options.max_depth, options.min_speed
    min_ensembles = options.min_ensembles
    finite = np.isfinite(prep.X)
    if not finite.any():
        raise InsufficientDataError(
            "no bottom track: bt_u/bt_v are NaN in every ensemble (the water was too deep for "
            "the sonar, or BT was off); use the water-track calibration")
    if prep.depth is None:
        depth_ok = np.ones(finite.size, bool)
    else:
        with np.errstate(invalid="ignore"):
            depth_ok = (prep.depth >= min_depth) & (prep.depth <= max_depth)
    with np.errstate(invalid="ignore"):
        speed_ok = prep.speed_nav >= min_speed
    valid = finite & depth_ok & speed_ok
    idx = np.flatnonzero(valid)
    if idx.size == 0:
        raise InsufficientDataError(
            f"no usable bottom track: {int(finite.sum())} ensemble(s) with BT, "
            f"{int((finite & depth_ok).sum())} of them with bt_depth in [{min_depth:g}, "
            f"{max_depth:g}] m, {int(valid.sum())} also with nav speed >= {min_speed:g} m/s; "
            "relax min_depth/max_depth/min_speed if that is wrong")
    gap = np.abs(prep.ts[idx[1:]] - prep.te[idx[:-1]])
    brk = (np.diff(idx) > 1) | (gap > options.max_gap_s)
    first = idx[np.concatenate([[True], brk])]
    last = idx[np.concatenate([brk, [True]])]
    n = last - first + 1
    short = n < min_ensembles
    if short.any():
        desc = ", ".join(f"dday {prep.dday_start[f]:.4f} ({k} ensemble{'s' if k > 1 else ''})"
                         for f, k in list(zip(first[short], n[short]))[:8])
        more = f" and {int(short.sum()) - 8} more" if short.sum() > 8 else ""
        warnings.warn(
            f"{int(short.sum())} bottom-track segment(s) shorter than min_ensembles="
            f"{min_ensembles} skipped: {desc}{more}", CalibrationQualityWarning, stacklevel=3)
    first, last, n = first[~short], last[~short], n[~short]
    T = prep.T
    rows = {
        "start_time": prep.time_start[first],
        "end_time": prep.time[last],
        "start_dday": prep.dday_start[first],
        "end_dday": prep.dday_end[last],
        "n_ensembles": n.astype(int),
        "ensemble_seconds": np.array([float(np.median(T[a:b + 1])) for a, b in zip(first, last)]),
        "duration_s": prep.te[last] - prep.ts[first],
        "first": first.astype(int),
        "last": last.astype(int),
    }
    df = pd.DataFrame(rows, index=pd.RangeIndex(1, first.size + 1, name="segment"))
    df.attrs["thresholds"] = options.thresholds()
    return df


def segments_from_periods(prep: PreparedCruise, cruise: xr.Dataset, periods,
                          min_ensembles: int) -> pd.DataFrame:
    """The segment table of the periods a caller gives (``segments=`` of
    :func:`~adcpkit.stages.bottomtrack.bottomtrack_calibration`): a DataFrame with the columns of
    :func:`bt_segments` as it is, or a list of (start, end) pairs. A period that is empty or
    shorter than `min_ensembles` drops only itself (one warning names them); the others keep
    their numbers (1, 2, ... in the order given)."""
    if isinstance(periods, pd.DataFrame):
        missing = {"first", "last", "start_dday", "end_dday"} - set(periods.columns)
        if missing:
            raise ValueError(f"segments= needs the columns of bt_segments(); missing {sorted(missing)}")
        return periods
    rows, numbers, bad = [], [], []
    for k, p in enumerate(periods, start=1):
        try:
            a, b = resolve_period(prep, cruise, tuple(p))
        except InsufficientDataError as err:
            bad.append(f"period {k} {list(p)}: {err}")
            continue
        if b - a + 1 < min_ensembles:
            bad.append(f"period {k} {list(p)}: {b - a + 1} ensembles, fewer than "
                       f"min_ensembles={min_ensembles}")
            continue
        rows.append((a, b))
        numbers.append(k)
    if bad:
        warnings.warn(f"{len(bad)} bottom-track period(s) of segments= dropped: " + "; ".join(bad),
                      CalibrationQualityWarning, stacklevel=3)
    return pd.DataFrame({
        "start_time": [prep.time_start[a] for a, _ in rows],
        "end_time": [prep.time[b] for _, b in rows],
        "start_dday": [prep.dday_start[a] for a, _ in rows],
        "end_dday": [prep.dday_end[b] for _, b in rows],
        "n_ensembles": [b - a + 1 for a, b in rows],
        "ensemble_seconds": [float(np.median(prep.T[a:b + 1])) for a, b in rows],
        "duration_s": [prep.te[b] - prep.ts[a] for a, b in rows],
        "first": [a for a, _ in rows], "last": [b for _, b in rows],
    }, index=pd.Index(numbers, dtype=int, name="segment"))


def bt_segments(cruise: xr.Dataset, *, min_depth: float | None = None,
                max_depth: float | None = None, min_speed: float = 2.0, max_gap_s: float = 6.0,
                min_ensembles: int = 10, max_fix_gap_s: float = 360.0) -> pd.DataFrame:
    """Contiguous bottom-track segments after depth and speed editing (method notes §4.1).

    An ensemble is usable when ``bt_u``, ``bt_v`` are finite, ``bt_depth`` is within
    [`min_depth`, `max_depth`] and the nav (fix) speed over the ensemble is at least
    `min_speed`. A segment is a run of usable ensembles with no time gap longer than
    `max_gap_s` between one's end and the next one's start ([P10]: "the time during which bottom
    tracking was contiguous").

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md) with ``bt_u``, ``bt_v`` (m/s, ship over ground).
    min_depth, max_depth : float, keyword-only
        BT depth range, m (default: the UHDAS per-sonar table keyed by
        ``cruise.attrs["instrument"]``, e.g. nb150 20–800 m; an unknown sonar warns and uses the
        [P10] 40–450 m band).
    min_speed : float, keyword-only
        Minimum ship speed over ground from the fixes, m/s (default 2, CODAS).
    max_gap_s : float, keyword-only
        Longest time gap between consecutive ensembles inside a segment, s (default 6 = the
        Btplot ``max_gap`` of 0.1 min).
    min_ensembles : int, keyword-only
        Shorter segments are skipped with a :class:`CalibrationQualityWarning` (default 10).
    max_fix_gap_s : float, keyword-only
        Longest fix interval to interpolate positions across, s (default 360).

    Returns
    -------
    pandas.DataFrame
        One row per segment, index ``segment`` (1, 2, …): ``start_time``, ``end_time``
        (datetime64, UTC; start of the first and end of the last ensemble), ``start_dday``,
        ``end_dday`` (days), ``n_ensembles``, ``ensemble_seconds`` (median ensemble length, s),
        ``duration_s`` (s), ``first``, ``last`` (0-based ensemble positions, inclusive).
        ``attrs["thresholds"]`` holds the editing thresholds. Possibly empty (with the warning)
        when every segment is too short.

    Raises
    ------
    InsufficientDataError
        No bottom track at all, or none that passes the depth and speed editing.
    """
    prep = PreparedCruise(cruise, max_fix_gap_s=max_fix_gap_s)
    lo, hi, src = depth_limits(cruise, min_depth, max_depth)
    return find_segments(prep, SegmentOptions(min_depth=lo, max_depth=hi, depth_source=src,
                                              min_speed=min_speed, max_gap_s=max_gap_s,
                                              min_ensembles=min_ensembles))


def resolve_period(prep: PreparedCruise, cruise: xr.Dataset, segment) -> tuple[int, int]:
    """(first, last) ensemble positions (inclusive) of a period given as a segment number of
    :func:`bt_segments`, a row of that table, a (start, end) pair of datetime64 (UTC) or decimal
    days, or None (the span of all BT)."""
    finite = np.isfinite(prep.X)
    if segment is None:
        idx = np.flatnonzero(finite)
        if idx.size == 0:
            raise InsufficientDataError("no bottom track: bt_u/bt_v are NaN in every ensemble")
        return int(idx[0]), int(idx[-1])
    if isinstance(segment, (int, np.integer)):
        segs = bt_segments(cruise)
        if int(segment) not in segs.index:
            raise ValueError(f"segment {segment} not found; the cruise has segments "
                             f"{list(segs.index)}")
        segment = segs.loc[int(segment)]
    if isinstance(segment, (pd.Series, dict)) and "first" in segment:
        first, last = int(segment["first"]), int(segment["last"])
        if "start_time" in segment and ns_from_time(segment["start_time"]) != ns_from_time(prep.time_start[first]):
            raise ValueError("the segment row does not belong to this cruise (start_time differs "
                             "from time_start of its first ensemble)")
        return first, last
    start, end = segment
    if isinstance(start, (float, int, np.floating, np.integer)):
        inside = (prep.dday_start >= start - 1e-5) & (prep.dday_end <= end + 1e-5)
    else:
        s_ns, e_ns = ns_from_time(start), ns_from_time(end)
        inside = (ns_from_time(prep.time_start) >= s_ns - _NS // 2) & (ns_from_time(prep.time) <= e_ns + _NS // 2)
    idx = np.flatnonzero(inside & finite)
    if idx.size == 0:
        raise InsufficientDataError(f"no bottom track between {start} and {end}")
    return int(idx[0]), int(idx[-1])
