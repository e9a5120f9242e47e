"""Decimal days (CODAS ``dday``) and datetime64 conversions.

CODAS decimal day: days since 00:00 UTC on 1 January of ``yearbase``; noon on 1 January is
0.5, and the count keeps going past 365 (366) for cruises that cross New Year ([P10] Table 3:
"Julian day minus one"). Times in adcpkit are ``datetime64[ns]`` UTC; ``dday`` is derived.
"""

from __future__ import annotations

import numpy as np

__all__ = ["dday_from_time", "time_from_dday", "yearbase_origin", "ns_from_time", "NS_PER_DAY"]

NS_PER_DAY = 86_400 * 10**9


def yearbase_origin(yearbase: int) -> np.datetime64:
    """Return 00:00 UTC on 1 January of `yearbase` as ``datetime64[ns]``.

    Parameters
    ----------
    yearbase : int
        Year base of the decimal-day clock, e.g. 1993.
    """
    if int(yearbase) != yearbase or not 1900 <= int(yearbase) <= 2200:
        raise ValueError(f"yearbase must be an integer year in 1900..2200; found {yearbase!r}")
    return np.datetime64(f"{int(yearbase):04d}-01-01T00:00:00", "ns")


def dday_from_time(time, yearbase: int) -> np.ndarray:
    """Decimal days since `yearbase`-01-01 00:00 UTC.

    Parameters
    ----------
    time : array-like of datetime64
        UTC times.
    yearbase : int
        Year base, e.g. 1993.

    Returns
    -------
    numpy.ndarray of float64
        Decimal day, days (noon on 1 January = 0.5).

    Examples
    --------
    >>> float(dday_from_time(np.datetime64("1993-10-12T13:21:05"), 1993).round(6))
    284.556308
    """
    t = np.asarray(time).astype("datetime64[ns]")
    ns = (t - yearbase_origin(yearbase)).astype("int64")
    return ns / NS_PER_DAY


def time_from_dday(dday, yearbase: int) -> np.ndarray:
    """UTC ``datetime64[ns]`` from decimal days since `yearbase`-01-01 00:00 UTC.

    Parameters
    ----------
    dday : array-like of float
        Decimal day, days.
    yearbase : int
        Year base, e.g. 1993.

    Examples
    --------
    >>> str(time_from_dday(284.556308, 1993).astype("datetime64[s]"))
    '1993-10-12T13:21:05'
    """
    d = np.asarray(dday, dtype=float)
    ns = np.rint(d * NS_PER_DAY).astype("int64")
    return yearbase_origin(yearbase) + ns.astype("timedelta64[ns]")


def ns_from_time(values) -> np.ndarray:
    """Datetime64 values (or anything numpy casts to them) as int64 nanoseconds since 1970.

    Parameters
    ----------
    values : array-like of datetime64
        Times, UTC.

    Returns
    -------
    numpy.ndarray of int64
        ns since 1970-01-01 00:00 UTC (NaT becomes the int64 minimum).
    """
    return np.asarray(values).astype("datetime64[ns]").astype(np.int64)
