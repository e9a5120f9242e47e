"""Small helpers of the PD0 reader's modules: the file's bytes, little-endian words, calendar
fields to times, variable attributes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def _read_bytes(path) -> tuple[str, bytes]:
    """The path as a string and the whole file; ``FileNotFoundError`` when it is not a file."""
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileNotFoundError(f"no PD0 file at {p}")
    return str(p), p.read_bytes()


def _u16(b: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """The little-endian uint16 at each byte position `pos` of `b`, as int64."""
    return b[pos].astype(np.int64) | (b[pos + 1].astype(np.int64) << 8)


_MONTH_DAYS = np.array([0, 31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31], np.int64)


def _datetime64(year, month, day, hour, minute, second, hundredth) -> np.ndarray:
    """Vectorised calendar fields to ``datetime64[ns]``; invalid fields give NaT.

    Integer arithmetic only: days since 1970-01-01 from the proleptic Gregorian calendar
    (H. Hinnant's ``days_from_civil``), a day beyond its month's length (31 June, 29 February
    of a common year) invalid."""
    year = np.asarray(year, np.int64)
    month = np.asarray(month, np.int64)
    day = np.asarray(day, np.int64)
    hour = np.asarray(hour, np.int64)
    minute = np.asarray(minute, np.int64)
    second = np.asarray(second, np.int64)
    hundredth = np.asarray(hundredth, np.int64)
    ok = ((year >= 1970) & (year <= 2200) & (month >= 1) & (month <= 12) & (day >= 1)
          & (day <= 31) & (hour <= 23) & (minute <= 59) & (second <= 60) & (hundredth <= 99)
          & (hour >= 0) & (minute >= 0) & (second >= 0) & (hundredth >= 0))
    mo = np.where(ok, month, 1)
    leap = (year % 4 == 0) & ((year % 100 != 0) | (year % 400 == 0))
    ok &= day <= _MONTH_DAYS[mo] + ((mo == 2) & leap)
    y = year - (mo <= 2)  # the year of a March-based calendar (year >= 1969: no negative eras)
    era = y // 400
    yoe = y - era * 400
    doy = (153 * (mo + np.where(mo > 2, -3, 9)) + 2) // 5 + day - 1
    days = era * 146097 + yoe * 365 + yoe // 4 - yoe // 100 + doy - 719468
    ns = days * 86_400_000_000_000 + (((hour * 60 + minute) * 60 + second) * 100 + hundredth) * 10_000_000
    return np.where(ok, ns, np.iinfo(np.int64).min).view("datetime64[ns]")


def _attrs(units: str, long_name: str, standard_name: str | None = None, **extra) -> dict:
    """Variable attributes: ``units``, ``long_name``, ``standard_name`` (when given), `extra`."""
    a = {"units": units, "long_name": long_name}
    if standard_name:
        a["standard_name"] = standard_name
    a.update(extra)
    return a
