"""Byte layouts of PD0: the data-type IDs, the fixed leader's configuration fields, and the
structured dtypes of the variable leader, bottom track and VmDas navigation blocks (as read, and
as written by :mod:`adcpkit.io.pd0.write`).

Offsets are from the start of the block (its 2-byte ID), little-endian, as in the TRDI "PD0
output format" (Workhorse, Ocean Surveyor, Rio Grande) and VmDas navigation block documents.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "BAM16", "BAM32", "BEAM_ANGLES", "BOTTOM_TRACK", "BT_FIELDS", "CORRELATION", "COORDS",
    "ECHO_INTENSITY", "FIXED_LEADER", "FREQ_KHZ", "INSTRUMENT_FAMILIES", "NAVIGATION", "NAV_FIELDS",
    "NAV_FLAG_BITS", "NAV_LEN", "PERCENT_GOOD", "RAW_NMEA_IDS", "UP_BIT", "VARIABLE_LEADER", "VELOCITY",
    "VL_FIELDS", "WINRIVER_NMEA", "WRITE_BOTTOM_TRACK", "WRITE_FIXED_LEADER", "WRITE_NAVIGATION",
    "WRITE_VARIABLE_LEADER", "attrs_from_fixed_leader", "dtype_from_fields",
]

# ---------------------------------------------------------------------------------------------
# data-type IDs (the second ping type of interleaved Ocean Surveyor ensembles adds 1)

FIXED_LEADER = 0x0000
VARIABLE_LEADER = 0x0080
VELOCITY = 0x0100
CORRELATION = 0x0200
ECHO_INTENSITY = 0x0300
PERCENT_GOOD = 0x0400
BOTTOM_TRACK = 0x0600
#: VmDas navigation block.
NAVIGATION = 0x2000
#: WinRiver II binary NMEA block (GGA, VTG, DBT, HDT).
WINRIVER_NMEA = 0x2022
#: WinRiver II raw NMEA text blocks (the sentences as received).
RAW_NMEA_IDS = (0x2101, 0x2102, 0x2103, 0x2104)

# ---------------------------------------------------------------------------------------------
# fixed leader

#: Instrument family by firmware version (fixed-leader byte 2).
INSTRUMENT_FAMILIES = {
    8: "Workhorse", 9: "Workhorse", 16: "Workhorse", 50: "Workhorse", 51: "Workhorse",
    52: "Workhorse", 10: "Rio Grande", 11: "H-ADCP", 14: "Ocean Surveyor", 23: "Ocean Surveyor",
    31: "StreamPro", 34: "Explorer", 44: "RiverRay", 56: "RiverPro", 47: "Sentinel V", 66: "Sentinel V",
}
#: System frequency, kHz, by the code in bits 0-2 of the system configuration word.
FREQ_KHZ = (75, 150, 300, 600, 1200, 2400, 38)
#: Beam angle, degrees, by the code in bits 8-9 of the system configuration word (3: other, see
#: the beam-angle byte 58).
BEAM_ANGLES = (15.0, 20.0, 30.0, 0.0)
#: Coordinate system by the code in bits 3-4 of the coordinate transform byte (EX).
COORDS = ("beam", "instrument", "ship", "earth")
#: The beam-facing bit of the system configuration word (set: up-looking).
UP_BIT = 0x80


def attrs_from_fixed_leader(fl: bytes) -> dict:
    """Configuration attributes from one fixed leader.

    Parameters
    ----------
    fl : bytes
        The bytes of the block (at least 50; the bandwidth needs 52, the serial number 58 and
        the beam-angle byte 59).

    Returns
    -------
    dict
        ``instrument_family``, ``firmware_version``, ``frequency`` (kHz), ``beam_angle``
        (degrees), ``n_beams``, ``n_cells``, ``cell_size``, ``blank``, ``bin1_distance`` (m),
        ``coordinate_system``, ... and ``config_units`` naming the units.
    """
    h = lambda o: int.from_bytes(fl[o:o + 2], "little") if o + 2 <= len(fl) else None  # noqa: E731
    s = lambda o: int.from_bytes(fl[o:o + 2], "little", signed=True)  # noqa: E731
    fw, rev = fl[2], fl[3]
    cfg = fl[4] | fl[5] << 8
    fcode = cfg & 7
    ex = fl[25]
    angle_code = (cfg >> 8) & 3
    beam_angle = BEAM_ANGLES[angle_code]
    if len(fl) >= 59 and 0 < fl[58] < 90:
        beam_angle = float(fl[58])
    attrs = {
        "instrument_family": INSTRUMENT_FAMILIES.get(fw, f"unknown (firmware {fw}.{rev:02d})"),
        "firmware_version": f"{fw}.{rev:02d}",
        "system_configuration": cfg,
        "frequency": FREQ_KHZ[fcode] if fcode < len(FREQ_KHZ) else 0,
        "beam_angle": beam_angle,
        "beam_pattern": "convex" if cfg & 0x08 else "concave",
        "orientation": "up" if cfg & 0x80 else "down",
        "n_beams": fl[8],
        "n_cells": fl[9],
        "pings_per_ensemble": h(10),
        "cell_size": h(12) / 100.0,
        "blank": h(14) / 100.0,
        "profiling_mode": fl[16],
        "correlation_threshold": fl[17],
        "percent_good_minimum": fl[19],
        "error_velocity_maximum": h(20) / 1000.0,
        "time_between_pings": fl[22] * 60 + fl[23] + fl[24] / 100.0,
        "coordinate_transform": ex,
        "coordinate_system": COORDS[(ex >> 3) & 3],
        "tilts_used": int(bool(ex & 4)),
        "three_beam_solutions": int(bool(ex & 2)),
        "bin_mapping": int(bool(ex & 1)),
        "heading_alignment": s(26) / 100.0,
        "heading_bias": s(28) / 100.0,
        "sensor_source": fl[30],
        "sensors_available": fl[31],
        "bin1_distance": h(32) / 100.0,
        "transmit_pulse_length": h(34) / 100.0,
        "simulated": int(fl[6] != 0),
    }
    if len(fl) >= 52:
        attrs["bandwidth"] = h(50)
    if len(fl) >= 58:
        attrs["serial_number"] = int.from_bytes(fl[54:58], "little")
    units = {"frequency": "kHz", "beam_angle": "degree", "cell_size": "m", "blank": "m",
             "bin1_distance": "m", "transmit_pulse_length": "m", "heading_alignment": "degree",
             "heading_bias": "degree", "error_velocity_maximum": "m s-1",
             "time_between_pings": "s"}
    attrs["config_units"] = "; ".join(f"{k}: {v}" for k, v in units.items())
    return attrs


# ---------------------------------------------------------------------------------------------
# structured dtypes of the blocks, as read: (name, format, offset[, count]); the fields that do
# not fit a shorter block are left out (dtype_from_fields)


def dtype_from_fields(fields: list[tuple[str, str, int]], itemsize: int) -> np.dtype:
    """Structured dtype of a block of `itemsize` bytes with the `fields` that fit in it."""
    fields = [f for f in fields if f[2] + np.dtype(f[1]).itemsize <= itemsize]
    return np.dtype({"names": [f[0] for f in fields], "formats": [f[1] for f in fields],
                     "offsets": [f[2] for f in fields], "itemsize": itemsize})


def _with_counts(fields):
    """Fields with a count (name, format, offset, count) as subarray fields."""
    out = []
    for f in fields:
        if len(f) == 4:
            out.append((f[0], f"({f[3]},){f[1]}", f[2]))
        else:
            out.append(f)
    return out


#: Variable leader (0x0080).
VL_FIELDS = [
    ("ens", "<u2", 2), ("rtc", "u1,u1,u1,u1,u1,u1,u1", 4), ("ens_msb", "u1", 11),
    ("bit", "<u2", 12), ("c", "<u2", 14), ("xdcr_depth", "<u2", 16), ("heading", "<u2", 18),
    ("pitch", "<i2", 20), ("roll", "<i2", 22), ("salinity", "<u2", 24), ("temp", "<i2", 26),
    ("hdg_std", "u1", 31), ("pitch_std", "u1", 32), ("roll_std", "u1", 33),
    ("status", "<u4", 42), ("pressure", "<i4", 48), ("pressure_var", "<u4", 52),
    ("y2k", "u1,u1,u1,u1,u1,u1,u1,u1", 57),
]
#: Bottom track (0x0600), four beams.
BT_FIELDS = _with_counts([
    ("pings", "<u2", 2), ("mode", "u1", 9), ("range", "<u2", 16, 4), ("vel", "<i2", 24, 4),
    ("corr", "u1", 32, 4), ("amp", "u1", 36, 4), ("pg", "u1", 40, 4), ("max_depth", "<u2", 70),
    ("range_msb", "u1", 77, 4),
])
#: VmDas navigation block (0x2000).
NAV_FIELDS = [
    ("day", "u1", 2), ("month", "u1", 3), ("year", "<u2", 4), ("t_first", "<u4", 6),
    ("offset", "<i4", 10), ("lat_first", "<i4", 14), ("lon_first", "<i4", 18),
    ("t_last", "<u4", 22), ("lat_last", "<i4", 26), ("lon_last", "<i4", 30),
    ("avg_speed", "<i2", 34), ("avg_track", "<u2", 36), ("avg_mag_track", "<u2", 38),
    ("smg", "<i2", 40), ("dmg", "<u2", 42), ("flags", "<u2", 46), ("adcp_ens", "<u4", 50),
    ("adcp_year", "<u2", 54), ("adcp_day", "u1", 56), ("adcp_month", "u1", 57),
    ("adcp_t", "<u4", 58), ("pitch", "<i2", 62), ("roll", "<i2", 64), ("heading", "<u2", 66),
]
#: Length of the VmDas navigation block, bytes.
NAV_LEN = 78
#: Documented bits of the navigation flags word: variable name -> (bit, meaning).
NAV_FLAG_BITS = {
    "nav_updated": (0, "navigation data updated since the previous ensemble"),
    "nav_position_valid": (1, "position valid"),
    "nav_datetime_valid": (5, "UTC date and time valid"),
    "nav_heading_valid": (8, "navigation heading valid"),
    "nav_adcp_time_valid": (9, "ADCP (PC) time valid"),
    "nav_clock_offset_valid": (10, "PC clock offset from UTC valid"),
}
#: Degrees per count of 32-bit and 16-bit binary angles.
BAM32 = 180.0 / 2**31
BAM16 = 180.0 / 2**15


# ---------------------------------------------------------------------------------------------
# the complete records the writer fills (ID field first)


def _write_dtype(fields: list[tuple[str, str, int]], size: int) -> np.dtype:
    return np.dtype({"names": ["id"] + [f[0] for f in fields],
                     "formats": ["<u2"] + [f[1] for f in fields],
                     "offsets": [0] + [f[2] for f in fields], "itemsize": size})


#: Fixed leader, 59 bytes (Workhorse layout).
WRITE_FIXED_LEADER = _write_dtype(
    [("fw", "u1", 2), ("rev", "u1", 3), ("cfg", "<u2", 4), ("lag", "u1", 7),
     ("nbeams", "u1", 8), ("ncells", "u1", 9), ("pings", "<u2", 10), ("cell", "<u2", 12),
     ("blank", "<u2", 14), ("mode", "u1", 16), ("corr_thr", "u1", 17), ("reps", "u1", 18),
     ("pg_min", "u1", 19), ("err_max", "<u2", 20), ("tpp", "3u1", 22), ("ex", "u1", 25),
     ("ea", "<i2", 26), ("eb", "<i2", 28), ("ez", "u1", 30), ("sensors", "u1", 31),
     ("bin1", "<u2", 32), ("xmit", "<u2", 34), ("ref", "2u1", 36), ("wa", "u1", 38),
     ("lagd", "<u2", 40), ("bw", "<u2", 50), ("power", "u1", 52), ("serial", "<u4", 54),
     ("angle", "u1", 58)], 59)
#: Variable leader, 65 bytes with the Y2K clock.
WRITE_VARIABLE_LEADER = _write_dtype(
    [("ens", "<u2", 2), ("rtc", "7u1", 4), ("ens_msb", "u1", 11), ("c", "<u2", 14),
     ("depth", "<u2", 16), ("heading", "<u2", 18), ("pitch", "<i2", 20),
     ("roll", "<i2", 22), ("salinity", "<u2", 24), ("temp", "<i2", 26),
     ("status", "<u4", 42), ("pressure", "<i4", 48), ("y2k", "8u1", 57)], 65)
#: Bottom track, 85 bytes with the range MSB.
WRITE_BOTTOM_TRACK = _write_dtype(
    [("pings", "<u2", 2), ("range", "(4,)<u2", 16), ("vel", "(4,)<i2", 24),
     ("corr", "(4,)u1", 32), ("amp", "(4,)u1", 36), ("pg", "(4,)u1", 40),
     ("range_msb", "(4,)u1", 77)], 85)
#: VmDas navigation block, 78 bytes.
WRITE_NAVIGATION = _write_dtype(
    [("day", "u1", 2), ("month", "u1", 3), ("year", "<u2", 4), ("t_first", "<u4", 6),
     ("offset", "<i4", 10), ("lat_first", "<i4", 14), ("lon_first", "<i4", 18),
     ("t_last", "<u4", 22), ("lat_last", "<i4", 26), ("lon_last", "<i4", 30),
     ("avg_speed", "<i2", 34), ("avg_track", "<u2", 36), ("smg", "<i2", 40),
     ("dmg", "<u2", 42), ("flags", "<u2", 46), ("adcp_ens", "<u4", 50),
     ("adcp_year", "<u2", 54), ("adcp_day", "u1", 56), ("adcp_month", "u1", 57),
     ("adcp_t", "<u4", 58), ("pitch", "<i2", 62), ("roll", "<i2", 64),
     ("heading", "<u2", 66)], 78)
