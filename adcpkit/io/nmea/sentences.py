"""The NMEA sentence families and their decoders: field columns to physical variables.

:data:`FAMILIES` are the families the reader knows (see :mod:`adcpkit.io.nmea`);
:func:`decode_family` turns the field columns of one family's sentences into
``name -> (values, attrs)``, with the time of day (``_tod``) and date fields (``_date``,
``_year``) left for the reader to date.
"""

from __future__ import annotations

import numpy as np

from adcpkit.io.nmea._helpers import _attrs, _dates, _seconds
from adcpkit.io.nmea.fields import FieldColumns, floats_from_column, strings_from_column

__all__ = ["FAMILIES", "KNOT", "MIN_FIELDS", "USED_FIELDS", "decode_family", "degrees_from_ddmm",
           "seconds_from_hhmmss"]

#: The sentence families (keys of :func:`adcpkit.io.read_nmea`'s result).
FAMILIES = ("GGA", "RMC", "VTG", "ZDA", "HDT", "HDG", "ATT", "PAT", "POSMV", "PSXN20",
            "PSXN23", "PADCP")
#: Fewest fields a sentence of each family must have (shorter lines are dropped as malformed).
MIN_FIELDS = {"GGA": 7, "RMC": 10, "VTG": 6, "ZDA": 5, "HDT": 2, "HDG": 2, "ATT": 9,
              "PAT": 13, "POSMV": 10, "PSXN20": 6, "PSXN23": 6, "PADCP": 5}
#: The field columns each family's decoder reads (the fast path converts only these).
USED_FIELDS = {"GGA": (1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 13), "RMC": tuple(range(1, 10)), "VTG": (1, 3, 5),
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
    return v


def _vtg(df: FieldColumns) -> dict:
    """VTG: course (true, magnetic) and speed over ground."""
    v: dict = {}
    v["course_true"] = (floats_from_column(df, 1), _attrs("degree", "course over ground, clockwise from true north"))
    v["course_magnetic"] = (floats_from_column(df, 3),
                            _attrs("degree", "course over ground, clockwise from magnetic north"))
    v["speed_over_ground"] = (floats_from_column(df, 5) * KNOT, _attrs("m s-1", "speed over ground"))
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
    return v


def _hdt(df: FieldColumns) -> dict:
    """HDT: true heading (gyro)."""
    v: dict = {}
    v["heading"] = (floats_from_column(df, 1), _attrs("degree", "true heading, clockwise from true north",
                                           "platform_orientation"))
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
    return v


def _psxn20(df: FieldColumns) -> dict:
    """PSXN20: Seapath ``$PSXN,20``: quality flags."""
    v: dict = {}
    v["position_quality"] = (floats_from_column(df, 2), _attrs("1", "horizontal position quality (0 normal)"))
    v["height_quality"] = (floats_from_column(df, 3), _attrs("1", "height quality (0 normal)"))
    v["heading_quality"] = (floats_from_column(df, 4), _attrs("1", "heading quality (0 normal)"))
    v["attitude_quality"] = (floats_from_column(df, 5), _attrs("1", "roll and pitch quality (0 normal)"))
    return v


def _psxn23(df: FieldColumns) -> dict:
    """PSXN23: Seapath ``$PSXN,23``: roll, pitch, heading, heave."""
    v: dict = {}
    v["roll"] = (floats_from_column(df, 2), _attrs("degree", "roll", "platform_roll"))
    v["pitch"] = (floats_from_column(df, 3), _attrs("degree", "pitch", "platform_pitch"))
    v["heading"] = (floats_from_column(df, 4), _attrs("degree", "true heading, clockwise from true north",
                                           "platform_orientation"))
    v["heave"] = (floats_from_column(df, 5), _attrs("m", "heave"))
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
    """Decoded variables of one family: name -> (values, attrs); '_tod' and '_date' private.

    Parameters
    ----------
    name : str
        The family (one of :data:`FAMILIES`).
    df : FieldColumns
        The field columns of its sentences (column 0: the sentence ID).
    """
    return _DECODERS[name](df)
