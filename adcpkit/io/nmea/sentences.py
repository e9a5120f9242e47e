"""The NMEA sentence families and their decoders: field columns to physical variables.

:data:`FAMILIES` are the families the reader knows (see :mod:`adcpkit.io.nmea`);
:func:`decode_family` turns the field columns of one family's sentences into
``name -> (values, attrs)``, with the time of day (``_tod``) and date fields (``_date``,
``_year``) left for the reader to date, and ``_valid``: the sentence passes its field checks.

Field checks (a sentence failing one is dropped and counted as malformed by the reader): it has
the standard number of fields of its family (:data:`MIN_FIELDS` to :data:`MAX_FIELDS`), its
position hemispheres are ``N``/``S`` and ``E``/``W``, every numeric field is empty or a number,
and the numbers are in range (time of day, date, latitude within 90 degrees and longitude within
180 with minutes below 60, headings within 0-360 degrees, pitch and roll within 90, counts and
flags whole numbers, accuracies and dilutions not negative). A line cut short loses at least its
last field (too few fields: ``$HEHDT,14`` of ``$HEHDT,140.52,T``); a cut that keeps every field
can shorten only the last one, which is a fixed text (HDT's ``T``: the heading before it is
whole), a flag (POS MV, Ashtech: an empty flag fails the QC) or a field the streams do not use.
Commas inserted in pairs keep the XOR checksum and shift the fields after them: too many fields.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from adcpkit.io.nmea._helpers import _attrs, _dates, _seconds
from adcpkit.io.nmea.fields import FieldColumns, floats_from_column, strings_from_column

__all__ = ["FAMILIES", "KNOT", "MAX_FIELDS", "MIN_FIELDS", "USED_FIELDS", "decode_family", "degrees_from_ddmm",
           "seconds_from_hhmmss"]

#: The sentence families (keys of :func:`adcpkit.io.read_nmea`'s result).
FAMILIES = ("GGA", "RMC", "VTG", "ZDA", "HDT", "HDG", "ATT", "PAT", "POSMV", "PSXN20",
            "PSXN23", "PADCP")
#: Fields (the sentence ID included) a sentence of each family must have: the standard count
#: (NMEA 0183 2.0 for RMC and VTG; later versions add fields after these). Shorter lines have
#: been cut and are dropped as malformed.
MIN_FIELDS = {"GGA": 15, "RMC": 12, "VTG": 9, "ZDA": 7, "HDT": 3, "HDG": 6, "ATT": 9,
              "PAT": 13, "POSMV": 12, "PSXN20": 6, "PSXN23": 6, "PADCP": 5}
#: Most fields a sentence of each family may have: the standard count of a fixed-format
#: sentence, the latest version's for RMC (NMEA 4.1) and VTG (2.3), 14 for Ashtech's
#: ``$PASHR,PAT`` (one more leading field than ``$GPPAT``). More fields than these mean damage
#: the XOR checksum cannot see (an even run of inserted commas: ``,,,,`` XORs to zero) and the
#: line is dropped as malformed: the fields after the insertion would be read shifted.
MAX_FIELDS = {"GGA": 15, "RMC": 14, "VTG": 10, "ZDA": 7, "HDT": 3, "HDG": 6, "ATT": 9,
              "PAT": 14, "POSMV": 12, "PSXN20": 6, "PSXN23": 6, "PADCP": 5}
#: The field columns each family's decoder and checks read (the fast path converts only these).
USED_FIELDS = {"GGA": (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 13), "RMC": tuple(range(1, 10)), "VTG": (1, 2, 3, 4, 5),
               "ZDA": tuple(range(1, 7)), "HDT": (1,), "HDG": tuple(range(1, 6)), "ATT": tuple(range(2, 9)),
               "PAT": tuple(range(0, 15)), "POSMV": (1, 2) + tuple(range(4, 12)), "PSXN20": (2, 3, 4, 5),
               "PSXN23": (2, 3, 4, 5), "PADCP": (1, 2, 3, 4), "UNIXD": (1,)}
#: Metres per second in one knot.
KNOT = 1852.0 / 3600.0


def seconds_from_hhmmss(x: np.ndarray) -> np.ndarray:
    """hhmmss.sss as a float to seconds of day (NaN when invalid)."""
    h = np.floor(x / 10000.0)
    m = np.floor(x / 100.0) % 100
    s = x - h * 10000 - m * 100
    ok = (h >= 0) & (h < 24) & (m < 60) & (s >= 0) & (s < 61)
    return np.where(ok, h * 3600 + m * 60 + s, np.nan)


def degrees_from_ddmm(x: np.ndarray, hemi: np.ndarray, neg: str) -> np.ndarray:
    """dddmm.mmmm and hemisphere letter to signed decimal degrees."""
    d = np.floor(x / 100.0)
    v = d + (x - 100.0 * d) / 60.0
    return np.where(hemi == neg, -v, v)


# ---------------------------------------------------------------------------------------------
# the field checks


def _numbers(df: FieldColumns, *ks: int) -> np.ndarray:
    """Fields `ks` each empty (or absent) or a number: not text such as ``1\x2e5`` or ``12a``."""
    ok = np.ones(len(df), bool)
    for k in ks:
        if k in df.columns and df[k].dtype.kind not in "fiub":
            col = pd.Series(df[k])
            ok &= (col.isna() | pd.to_numeric(col, errors="coerce").notna()).to_numpy()
    return ok


def _within(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """`x` NaN (empty) or within [lo, hi]."""
    with np.errstate(invalid="ignore"):
        return np.isnan(x) | ((x >= lo) & (x <= hi))


def _whole(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """`x` NaN (empty) or a whole number within [lo, hi]."""
    with np.errstate(invalid="ignore"):
        return np.isnan(x) | ((x >= lo) & (x <= hi) & (x == np.floor(x)))


def _text(df: FieldColumns, k: int, allowed: tuple[str, ...], *, empty: bool) -> np.ndarray:
    """Field `k` one of `allowed` (or empty, when `empty`)."""
    s = strings_from_column(df, k)
    ok = np.zeros(len(s), bool)
    for a in allowed:  # object comparison, element by element in C (no string conversion)
        ok |= s == a
    if empty:
        ok |= pd.isna(s) | (s == "")
    return ok


def _time_ok(x: np.ndarray, tod: np.ndarray) -> np.ndarray:
    """A time-of-day field `x` (hhmmss.ss as a float) empty or valid (`tod` its seconds)."""
    return np.isnan(x) | np.isfinite(tod)


def _position_ok(df: FieldColumns, k: int, max_deg: float, letters: tuple[str, str]) -> np.ndarray:
    """(d)ddmm.mmmm field `k` empty or below `max_deg` degrees with minutes below 60, and
    field k + 1 one of `letters` where the position is given."""
    x = floats_from_column(df, k)
    with np.errstate(invalid="ignore"):
        deg = np.floor(x / 100.0)
        ok = np.isnan(x) | ((x >= 0) & (x - 100.0 * deg < 60.0) & (deg + (x - 100.0 * deg) / 60.0 <= max_deg))
    return ok & (np.isnan(x) | _text(df, k + 1, letters, empty=False))


def _attitude_ok(v: dict) -> np.ndarray:
    """Heading (if any) within 0-360 degrees, pitch and roll (if any) within 90."""
    ok = _within(v["heading"][0], 0, 360) if "heading" in v else np.ones(len(v["roll"][0]), bool)
    for k in ("pitch", "roll"):
        if k in v:
            ok &= _within(v[k][0], -90, 90)
    return ok


# ---------------------------------------------------------------------------------------------
# one decoder per family


def _gga(df: FieldColumns) -> dict:
    """GGA: fix: time of day, position, quality, satellites, HDOP, altitude, geoid separation, age."""
    v: dict = {}
    v["_tod"] = seconds_from_hhmmss(floats_from_column(df, 1))
    v["lat"] = (degrees_from_ddmm(floats_from_column(df, 2), strings_from_column(df, 3), "S"),
                _attrs("degrees_north", "latitude", "latitude"))
    v["lon"] = (degrees_from_ddmm(floats_from_column(df, 4), strings_from_column(df, 5), "W"),
                _attrs("degrees_east", "longitude", "longitude"))
    v["quality"] = (floats_from_column(df, 6),
                    _attrs("1", "GPS fix quality indicator (0 invalid, 1 GPS, 2 DGPS, 4 RTK, ...)"))
    v["n_satellites"] = (floats_from_column(df, 7), _attrs("1", "satellites in use"))
    v["hdop"] = (floats_from_column(df, 8), _attrs("1", "horizontal dilution of precision"))
    v["altitude"] = (floats_from_column(df, 9), _attrs("m", "antenna altitude above the geoid"))
    v["geoid_separation"] = (floats_from_column(df, 11), _attrs("m", "geoid separation"))
    v["dgps_age"] = (floats_from_column(df, 13), _attrs("s", "age of differential corrections"))
    v["_valid"] = (_numbers(df, 1, 2, 4, 6, 7, 8, 9, 11, 13) & _time_ok(floats_from_column(df, 1), v["_tod"])
                   & _position_ok(df, 2, 90.0, ("N", "S")) & _position_ok(df, 4, 180.0, ("E", "W"))
                   & _whole(v["quality"][0], 0, 9) & _whole(v["n_satellites"][0], 0, 99)
                   & _within(v["hdop"][0], 0, 1e4) & _within(v["dgps_age"][0], 0, 1e6))
    return v


def _rmc(df: FieldColumns) -> dict:
    """RMC: fix: time of day and date, status, position, speed and course over ground."""
    v: dict = {}
    v["_tod"] = seconds_from_hhmmss(floats_from_column(df, 1))
    dd = floats_from_column(df, 9)
    v["_date"] = dd
    v["status_valid"] = (strings_from_column(df, 2) == "A", _attrs("1", "RMC status A (valid)"))
    v["lat"] = (degrees_from_ddmm(floats_from_column(df, 3), strings_from_column(df, 4), "S"),
                _attrs("degrees_north", "latitude", "latitude"))
    v["lon"] = (degrees_from_ddmm(floats_from_column(df, 5), strings_from_column(df, 6), "W"),
                _attrs("degrees_east", "longitude", "longitude"))
    v["speed_over_ground"] = (floats_from_column(df, 7) * KNOT, _attrs("m s-1", "speed over ground"))
    v["course_over_ground"] = (floats_from_column(df, 8), _attrs(
        "degree", "course over ground, clockwise from true north"))
    with np.errstate(invalid="ignore"):
        day, mon = np.floor(dd / 10000.0), np.floor(dd / 100.0) % 100
    v["_valid"] = (_numbers(df, 1, 3, 5, 7, 8, 9) & _time_ok(floats_from_column(df, 1), v["_tod"])
                   & _text(df, 2, ("A", "V"), empty=False)
                   & _position_ok(df, 3, 90.0, ("N", "S")) & _position_ok(df, 5, 180.0, ("E", "W"))
                   & _within(v["speed_over_ground"][0], 0, 1e3) & _within(v["course_over_ground"][0], 0, 360)
                   & (np.isnan(dd) | (_whole(dd, 10100, 311299) & _within(day, 1, 31) & _within(mon, 1, 12))))
    return v


def _vtg(df: FieldColumns) -> dict:
    """VTG: course (true, magnetic) and speed over ground."""
    v: dict = {}
    v["course_true"] = (floats_from_column(df, 1), _attrs("degree", "course over ground, clockwise from true north"))
    v["course_magnetic"] = (floats_from_column(df, 3),
                            _attrs("degree", "course over ground, clockwise from magnetic north"))
    v["speed_over_ground"] = (floats_from_column(df, 5) * KNOT, _attrs("m s-1", "speed over ground"))
    v["_valid"] = (_numbers(df, 1, 3, 5) & _within(v["course_true"][0], 0, 360)
                   & _within(v["course_magnetic"][0], 0, 360) & _within(v["speed_over_ground"][0], 0, 1e3)
                   & _text(df, 2, ("T",), empty=True) & _text(df, 4, ("M",), empty=True))
    return v


def _zda(df: FieldColumns) -> dict:
    """ZDA: time of day with date, local zone."""
    v: dict = {}
    v["_tod"] = seconds_from_hhmmss(floats_from_column(df, 1))
    day, mon, yr = floats_from_column(df, 2), floats_from_column(df, 3), floats_from_column(df, 4)
    v["_date"] = np.where(np.isfinite(day + mon + yr), day * 10000 + mon * 100 + (yr % 100), np.nan)
    v["_year"] = yr
    v["zone_hours"] = (floats_from_column(df, 5), _attrs("h", "local zone hours"))
    v["zone_minutes"] = (floats_from_column(df, 6), _attrs("min", "local zone minutes"))
    v["_valid"] = (_numbers(df, 1, 2, 3, 4, 5, 6) & _time_ok(floats_from_column(df, 1), v["_tod"])
                   & _whole(day, 1, 31) & _whole(mon, 1, 12) & _whole(yr, 1980, 2200)
                   & _whole(v["zone_hours"][0], -13, 13) & _whole(v["zone_minutes"][0], 0, 59))
    return v


def _hdt(df: FieldColumns) -> dict:
    """HDT: true heading (gyro)."""
    v: dict = {}
    v["heading"] = (floats_from_column(df, 1), _attrs("degree", "true heading, clockwise from true north",
                                           "platform_orientation"))
    v["_valid"] = _numbers(df, 1) & _within(v["heading"][0], 0, 360)
    return v


def _hdg(df: FieldColumns) -> dict:
    """HDG: magnetic-sensor heading, deviation, variation."""
    v: dict = {}
    v["heading"] = (floats_from_column(df, 1),
                    _attrs("degree", "magnetic sensor heading, clockwise from magnetic north"))
    dev = floats_from_column(df, 2)
    var = floats_from_column(df, 4)
    v["deviation"] = (np.where(strings_from_column(df, 3) == "W", -dev, dev),
                      _attrs("degree", "magnetic deviation, east positive"))
    v["variation"] = (np.where(strings_from_column(df, 5) == "W", -var, var),
                      _attrs("degree", "magnetic variation, east positive"))
    v["_valid"] = (_numbers(df, 1, 2, 4) & _within(v["heading"][0], 0, 360) & _within(dev, 0, 180)
                   & _within(var, 0, 180) & _text(df, 3, ("E", "W"), empty=True) & _text(df, 5, ("E", "W"), empty=True))
    return v


def _att(df: FieldColumns) -> dict:
    """ATT: Ashtech ``$PASHR,ATT``: GPS seconds of week, heading, pitch, roll, mrms, brms, reset."""
    v: dict = {}
    v["seconds_of_week"] = (floats_from_column(df, 2), _attrs("s", "GPS time of week"))
    v["heading"] = (floats_from_column(df, 3), _attrs("degree", "GPS-attitude heading, clockwise from true north",
                                           "platform_orientation"))
    v["pitch"] = (floats_from_column(df, 4), _attrs("degree", "pitch", "platform_pitch"))
    v["roll"] = (floats_from_column(df, 5), _attrs("degree", "roll", "platform_roll"))
    v["mrms"] = (floats_from_column(df, 6), _attrs("m", "phase measurement rms error"))
    v["brms"] = (floats_from_column(df, 7), _attrs("m", "baseline rms error"))
    v["reacquisition"] = (floats_from_column(df, 8),
                          _attrs("1", "attitude reset / reacquisition flag (0 good, 1 reset)"))
    v["_valid"] = (_numbers(df, *range(2, 9)) & _within(v["seconds_of_week"][0], 0, 604800)
                   & _attitude_ok(v) & _whole(v["reacquisition"][0], 0, 9))
    return v


def _pat(df: FieldColumns) -> dict:
    """PAT: Ashtech ``$PASHR,PAT`` / ``$GPPAT``: time, position, heading, pitch, roll, mrms, brms, reacquisition."""
    v: dict = {}
    # $PASHR,PAT,time,... has one more leading field than $GPPAT,time,...
    sh = np.where(strings_from_column(df, 0) == "PASHR", 1, 0)
    out = {}
    for kk in range(1, 14):
        a = floats_from_column(df, kk)
        b = floats_from_column(df, kk + 1)
        out[kk] = np.where(sh == 1, b, a)
    ns = np.where(sh == 1, strings_from_column(df, 4), strings_from_column(df, 3))
    ew = np.where(sh == 1, strings_from_column(df, 6), strings_from_column(df, 5))
    v["_tod"] = seconds_from_hhmmss(out[1])
    v["lat"] = (degrees_from_ddmm(out[2], ns, "S"), _attrs("degrees_north", "latitude", "latitude"))
    v["lon"] = (degrees_from_ddmm(out[4], ew, "W"), _attrs("degrees_east", "longitude", "longitude"))
    v["altitude"] = (out[6], _attrs("m", "antenna altitude"))
    v["heading"] = (out[7], _attrs("degree", "GPS-attitude heading, clockwise from true north",
                                   "platform_orientation"))
    v["pitch"] = (out[8], _attrs("degree", "pitch", "platform_pitch"))
    v["roll"] = (out[9], _attrs("degree", "roll", "platform_roll"))
    v["mrms"] = (out[10], _attrs("m", "phase measurement rms error"))
    v["brms"] = (out[11], _attrs("m", "baseline rms error"))
    v["reacquisition"] = (out[12], _attrs("1", "attitude reset / reacquisition flag (0 good, 1 reset)"))
    pos_ok = np.where(sh == 1, _position_ok(df, 3, 90.0, ("N", "S")) & _position_ok(df, 5, 180.0, ("E", "W")),
                      _position_ok(df, 2, 90.0, ("N", "S")) & _position_ok(df, 4, 180.0, ("E", "W")))
    # the last field (the reacquisition flag) must be there: a cut line may have lost it
    nums = np.where(sh == 1, _numbers(df, 2, 3, 5, *range(7, 15)), _numbers(df, 1, 2, 4, *range(6, 14)))
    v["_valid"] = (nums & _time_ok(out[1], v["_tod"]) & pos_ok & _attitude_ok(v)
                   & np.isfinite(out[12]) & _whole(out[12], 0, 9))
    return v


def _posmv(df: FieldColumns) -> dict:
    """POSMV: POS MV ``$PASHR,hhmmss.sss,...``: heading, roll, pitch, heave, accuracies, flags."""
    v: dict = {}
    v["_tod"] = seconds_from_hhmmss(floats_from_column(df, 1))
    v["heading"] = (floats_from_column(df, 2), _attrs("degree", "true heading, clockwise from true north",
                                           "platform_orientation"))
    v["roll"] = (floats_from_column(df, 4), _attrs("degree", "roll", "platform_roll"))
    v["pitch"] = (floats_from_column(df, 5), _attrs("degree", "pitch", "platform_pitch"))
    v["heave"] = (floats_from_column(df, 6), _attrs("m", "heave"))
    v["roll_accuracy"] = (floats_from_column(df, 7), _attrs("degree", "roll accuracy"))
    v["pitch_accuracy"] = (floats_from_column(df, 8), _attrs("degree", "pitch accuracy"))
    v["heading_accuracy"] = (floats_from_column(df, 9), _attrs("degree", "heading accuracy"))
    v["aiding_flag"] = (floats_from_column(df, 10), _attrs("1", "GPS aiding quality flag"))
    v["gams_flag"] = (floats_from_column(df, 11), _attrs("1", "IMU / GAMS heading-aiding status flag"))
    v["_valid"] = (_numbers(df, 1, 2, *range(4, 12)) & _time_ok(floats_from_column(df, 1), v["_tod"])
                   & _attitude_ok(v)
                   & _within(v["roll_accuracy"][0], 0, 1e3) & _within(v["pitch_accuracy"][0], 0, 1e3)
                   & _within(v["heading_accuracy"][0], 0, 1e3)
                   & _whole(v["aiding_flag"][0], 0, 99) & _whole(v["gams_flag"][0], 0, 99))
    return v


def _psxn20(df: FieldColumns) -> dict:
    """PSXN20: Seapath ``$PSXN,20``: quality flags."""
    v: dict = {}
    v["position_quality"] = (floats_from_column(df, 2), _attrs("1", "horizontal position quality (0 normal)"))
    v["height_quality"] = (floats_from_column(df, 3), _attrs("1", "height quality (0 normal)"))
    v["heading_quality"] = (floats_from_column(df, 4), _attrs("1", "heading quality (0 normal)"))
    v["attitude_quality"] = (floats_from_column(df, 5), _attrs("1", "roll and pitch quality (0 normal)"))
    v["_valid"] = _numbers(df, 2, 3, 4, 5) & np.logical_and.reduce(
        [_whole(v[k][0], 0, 99) for k in ("position_quality", "height_quality", "heading_quality", "attitude_quality")])
    return v


def _psxn23(df: FieldColumns) -> dict:
    """PSXN23: Seapath ``$PSXN,23``: roll, pitch, heading, heave."""
    v: dict = {}
    v["roll"] = (floats_from_column(df, 2), _attrs("degree", "roll", "platform_roll"))
    v["pitch"] = (floats_from_column(df, 3), _attrs("degree", "pitch", "platform_pitch"))
    v["heading"] = (floats_from_column(df, 4), _attrs("degree", "true heading, clockwise from true north",
                                           "platform_orientation"))
    v["heave"] = (floats_from_column(df, 5), _attrs("m", "heave"))
    v["_valid"] = _numbers(df, 2, 3, 4, 5) & _attitude_ok(v)
    return v


def _padcp(df: FieldColumns) -> dict:
    """PADCP: VmDas ``$PADCP`` ensemble tags: ensemble number, PC time, PC clock offset, UTC."""
    v: dict = {}
    ens = floats_from_column(df, 1)
    v["ensemble_number"] = (np.where(np.isfinite(ens), ens, -1).astype(np.int64),
                            _attrs("1", "ADCP ensemble number"))
    ymd = floats_from_column(df, 2)
    tod = seconds_from_hhmmss(floats_from_column(df, 3))
    ok = np.isfinite(ymd) & np.isfinite(tod)
    y = np.where(ok, ymd // 10000, 1970).astype(np.int64)
    mo = np.where(ok, ymd // 100 % 100, 1).astype(np.int64)
    d = np.where(ok, ymd % 100, 1).astype(np.int64)
    pc = _dates(y, mo, d, ok) + _seconds(np.where(ok, tod, 0.0))
    off = floats_from_column(df, 4)
    v["pc_time"] = (pc, _attrs("", "PC clock time of the ensemble (not UTC)"))
    v["pc_clock_offset"] = (off, _attrs("s", "PC clock offset from UTC (PC minus UTC)"))
    utc = pc - _seconds(np.where(np.isfinite(off), off, 0.0))
    utc[~np.isfinite(off)] = np.datetime64("NaT")
    v["time"] = (utc, _attrs("", "UTC time of the ensemble: pc_time minus pc_clock_offset", "time"))
    # every field is needed: a tag without its date, time or offset (a cut line) says nothing
    v["_valid"] = (_numbers(df, 1, 2, 3, 4) & np.isfinite(ens) & _whole(ens, 0, 2.0 ** 32)
                   & ~np.isnat(pc) & np.isfinite(off) & _whole(ymd, 19800101, 22001231))
    return v


_DECODERS = {
    "GGA": _gga,
    "RMC": _rmc,
    "VTG": _vtg,
    "ZDA": _zda,
    "HDT": _hdt,
    "HDG": _hdg,
    "ATT": _att,
    "PAT": _pat,
    "POSMV": _posmv,
    "PSXN20": _psxn20,
    "PSXN23": _psxn23,
    "PADCP": _padcp,
}


def decode_family(name: str, df: FieldColumns) -> dict:
    """Decoded variables of one family: name -> (values, attrs); '_tod', '_date' and '_year'
    (the fields the reader dates the sentences with) and '_valid' (the field checks passed)
    private.

    Parameters
    ----------
    name : str
        The family (one of :data:`FAMILIES`).
    df : FieldColumns
        The field columns of its sentences (column 0: the sentence ID).
    """
    return _DECODERS[name](df)
