"""The navigation blocks of PD0 files: the VmDas navigation block (``0x2000``), the WinRiver II
binary NMEA blocks (``0x2022``: GGA, VTG, DBT, HDT) and its raw NMEA text blocks
(``0x2101``-``0x2104``: the same sentences as received).

Each function takes the ensembles of one profile and returns ``name -> (dims, values, attrs)``
on ``time`` (NaN or NaT where an ensemble has no such block or sentence); an empty dict when no
ensemble has the block.
"""

from __future__ import annotations

import numpy as np

from adcpkit.io.pd0._helpers import _attrs, _datetime64, _u16
from adcpkit.io.pd0.decode import BlockDecoder
from adcpkit.io.pd0.layouts import (
    BAM16,
    BAM32,
    NAV_FIELDS,
    NAV_FLAG_BITS,
    NAV_LEN,
    NAVIGATION,
    RAW_NMEA_IDS,
    WINRIVER_NMEA,
    dtype_from_fields,
)

__all__ = ["decode_navigation", "decode_raw_nmea", "decode_winriver_nmea"]


# ---------------------------------------------------------------------------------------------
# VmDas navigation block


def _clock_variables_from_navigation(nav: np.ndarray, present: np.ndarray, rtc_time: np.ndarray) -> dict:
    """``time_utc``, ``nav_time_first``, ``nav_time_last``, ``nav_pc_time`` and
    ``nav_pc_clock_offset`` from the navigation records `nav`."""
    day = _datetime64(nav["year"], nav["month"], nav["day"], 0, 0, 0, 0)
    day[~present] = np.datetime64("NaT")
    offset = np.where(present, nav["offset"] / 1000.0, np.nan)
    pc = _datetime64(nav["adcp_year"], nav["adcp_month"], nav["adcp_day"], 0, 0, 0, 0) + \
        (nav["adcp_t"].astype(np.int64) * 10_000_000).astype("timedelta64[ns]")
    pc[~present] = np.datetime64("NaT")
    time_utc = rtc_time - np.where(np.isfinite(offset), offset * 1e9, 0).astype("timedelta64[ns]")
    time_utc[~np.isfinite(offset)] = np.datetime64("NaT")

    def fix_time(t):
        ft = day + (t.astype(np.int64) * 100_000).astype("timedelta64[ns]")
        # the block has one date; move fix times across midnight to the day nearest time_utc
        diff = (ft - time_utc).astype("timedelta64[s]").astype(np.int64)
        ok = ~np.isnat(ft) & ~np.isnat(time_utc)
        shift = np.where(ok & (diff > 43200), -1, np.where(ok & (diff < -43200), 1, 0))
        return ft + shift.astype("timedelta64[D]")

    t = ("time",)
    return {
        "time_utc": (t, time_utc, _attrs(
            "", "UTC time of the ensemble: RTC (PC clock) minus nav_pc_clock_offset", "time")),
        "nav_time_first": (t, fix_time(nav["t_first"]), _attrs(
            "", "UTC time of the first navigation fix after the previous ensemble", "time")),
        "nav_time_last": (t, fix_time(nav["t_last"]), _attrs(
            "", "UTC time of the last navigation fix before this ensemble", "time")),
        "nav_pc_time": (t, pc, _attrs(
            "", "ADCP (PC clock) time recorded in the navigation block; not UTC")),
        "nav_pc_clock_offset": (t, offset, _attrs(
            "s", "PC clock offset from UTC (PC minus UTC)")),
    }


def _motion_variables_from_navigation(nav: np.ndarray, present: np.ndarray) -> dict:
    """Fix positions, speeds, directions and attitude of the navigation records `nav`."""
    def nanp(x):
        return np.where(present, x, np.nan)

    t = ("time",)
    return {
        "nav_lat_first": (t, nanp(nav["lat_first"] * BAM32), _attrs(
            "degrees_north", "latitude of the first fix", "latitude")),
        "nav_lon_first": (t, nanp(nav["lon_first"] * BAM32), _attrs(
            "degrees_east", "longitude of the first fix", "longitude")),
        "nav_lat_last": (t, nanp(nav["lat_last"] * BAM32), _attrs(
            "degrees_north", "latitude of the last fix", "latitude")),
        "nav_lon_last": (t, nanp(nav["lon_last"] * BAM32), _attrs(
            "degrees_east", "longitude of the last fix", "longitude")),
        "nav_avg_speed": (t, nanp(nav["avg_speed"] / 1000.0), _attrs(
            "m s-1", "average ship speed over the ensemble")),
        "nav_avg_track": (t, nanp(nav["avg_track"] * BAM16), _attrs(
            "degree", "average true track, clockwise from true north")),
        "nav_speed_made_good": (t, nanp(nav["smg"] / 1000.0), _attrs(
            "m s-1", "speed made good between first and last fix")),
        "nav_direction_made_good": (t, nanp(nav["dmg"] * BAM16), _attrs(
            "degree", "direction made good, clockwise from true north")),
        "nav_heading": (t, nanp(nav["heading"] * BAM16), _attrs(
            "degree", "navigation heading, clockwise from true north (see nav_heading_valid)",
            "platform_orientation")),
        "nav_pitch": (t, nanp(nav["pitch"] * BAM16), _attrs(
            "degree", "navigation pitch (signed)", "platform_pitch")),
        "nav_roll": (t, nanp(nav["roll"] * BAM16), _attrs(
            "degree", "navigation roll (signed)", "platform_roll")),
    }


def decode_navigation(dec: BlockDecoder, ens: np.ndarray, rtc_time: np.ndarray) -> dict:
    """The VmDas navigation block (``0x2000``) of ensembles `ens`: ``time_utc`` (`rtc_time`,
    the PC clock, minus the PC clock offset), fix times and positions, speeds and directions,
    attitude, ``nav_flags`` with one boolean per documented bit, ``nav_ensemble_number``."""
    nav_addr, _ = dec.block(ens, NAVIGATION, NAV_LEN)
    if not (nav_addr >= 0).any():
        return {}
    ndt = dtype_from_fields(NAV_FIELDS, NAV_LEN)
    nav = dec.gather(nav_addr, ndt)
    present = nav_addr >= 0
    data = _clock_variables_from_navigation(nav, present, rtc_time)
    data.update(_motion_variables_from_navigation(nav, present))
    flags = np.where(present, nav["flags"], 0).astype(np.uint16)
    data["nav_flags"] = (("time",), flags, _attrs(
        "1", "VmDas navigation flags bit field (0 where no navigation block)",
        flag_masks=[1 << bit for bit, _ in NAV_FLAG_BITS.values()],
        flag_meanings=" ".join(NAV_FLAG_BITS)))
    for name, (bit, meaning) in NAV_FLAG_BITS.items():
        data[name] = (("time",), (flags & (1 << bit)) != 0, _attrs(
            "1", f"navigation flag bit {bit}: {meaning}"))
    data["nav_ensemble_number"] = (("time",), np.where(present, nav["adcp_ens"].astype(np.int64), -1),
                                   _attrs("1", "ADCP ensemble number recorded in the navigation block (-1: absent)"))
    return data


# ---------------------------------------------------------------------------------------------
# WinRiver II binary NMEA blocks (0x2022)


class _SentenceBlocks:
    """The ``0x2022`` blocks attached to ensembles `ens`: their row (position in `ens`),
    address, length and sentence ID, and per-ensemble lookups."""

    def __init__(self, dec: BlockDecoder, ens: np.ndarray, sel: np.ndarray):
        w = dec.w
        self.b = dec.b
        self.n = ens.size
        pos_of = np.full(w.starts.size, -1, np.int64)
        pos_of[ens] = np.arange(ens.size)
        row = pos_of[w.blk_ens[sel]]
        keep = row >= 0
        sel, row = sel[keep], row[keep]
        addr, length = w.blk_addr[sel], w.blk_len[sel]
        okhdr = length >= 14
        self.row, self.addr, self.length = row[okhdr], addr[okhdr], length[okhdr]
        self.spid = _u16(self.b, self.addr + 2)

    def last_per_row(self, ids: tuple[int, int], size: int):
        """(rows, payload addresses) of the last sentence of IDs `ids` with a payload of at
        least `size` bytes in each ensemble (the last one in an ensemble wins)."""
        idx = np.flatnonzero(np.isin(self.spid, ids) & (self.length >= 14 + size))
        r = self.row[idx]
        rr, last = np.unique(r[::-1], return_index=True)
        return rr, self.addr[idx[::-1][last]] + 14

    def payload(self, a: np.ndarray, dt: np.dtype) -> np.ndarray:
        """The payload records at addresses `a` as the structured dtype `dt`."""
        return self.b[a[:, None] + np.arange(dt.itemsize)].view(dt)[:, 0]

    def per_ensemble(self, rr: np.ndarray, vals) -> np.ndarray:
        """`vals` of rows `rr` on all ensembles, NaN where the ensemble had no such sentence."""
        full = np.full(self.n, np.nan)
        full[rr] = vals
        return full

    def time_of_day(self, a: np.ndarray, start: int) -> np.ndarray:
        """"hhmmss.ss" ASCII at a+start .. (10 bytes incl. NUL) -> seconds (NaN when damaged)."""
        d = self.b[a[:, None] + start + np.arange(9)].astype(np.int64) - 48
        ok = np.all((d[:, [0, 1, 2, 3, 4, 5, 7, 8]] >= 0) & (d[:, [0, 1, 2, 3, 4, 5, 7, 8]] <= 9),
                    axis=1)
        sec = ((d[:, 0] * 10 + d[:, 1]) * 3600 + (d[:, 2] * 10 + d[:, 3]) * 60
               + d[:, 4] * 10 + d[:, 5] + d[:, 7] / 10 + d[:, 8] / 100)
        return np.where(ok, sec, np.nan)


_GGA_2022 = np.dtype({"names": ["lat", "ns", "lon", "ew", "q", "nsat", "hdop", "alt"],
                      "formats": ["<f8", "S1", "<f8", "S1", "u1", "u1", "<f4", "<f4"],
                      "offsets": [17, 25, 26, 34, 35, 36, 37, 41], "itemsize": 57})
_VTG_2022 = np.dtype({"names": ["track", "knots"], "formats": ["<f4", "<f4"],
                      "offsets": [7, 17], "itemsize": 28})
_DBT_2022 = np.dtype({"names": ["m"], "formats": ["<f4"], "offsets": [12], "itemsize": 22})
_HDT_2022 = np.dtype({"names": ["h"], "formats": ["<f8"], "offsets": [7], "itemsize": 16})


def _decode_gga(s: _SentenceBlocks, day0: np.ndarray) -> dict:
    """``gga_*`` of the GGA sentences (IDs 4, 104; 57-byte payload)."""
    rr, a = s.last_per_row((4, 104), 57)
    if not rr.size:
        return {}
    rec = s.payload(a, _GGA_2022)
    lat = np.where(rec["ns"] == b"S", -rec["lat"], rec["lat"])
    lon = np.where(rec["ew"] == b"W", -rec["lon"], rec["lon"])
    bad = ~np.isfinite(lat) | (np.abs(lat) > 90) | ~np.isfinite(lon) | (np.abs(lon) > 360)
    lat, lon = np.where(bad, np.nan, lat), np.where(bad, np.nan, lon)
    sec = s.time_of_day(a, 7)
    t = np.full(s.n, np.datetime64("NaT"), "datetime64[ns]")
    tt = day0[rr] + np.where(np.isfinite(sec), sec * 1e9, 0).astype("timedelta64[ns]")
    tt[~np.isfinite(sec) | np.isnat(day0[rr])] = np.datetime64("NaT")
    t[rr] = tt
    out = {}
    for name, vals, attrs in [
        ("gga_lat", lat, _attrs("degrees_north", "GGA latitude (WinRiver II NMEA block)", "latitude")),
        ("gga_lon", lon, _attrs("degrees_east", "GGA longitude (WinRiver II NMEA block)", "longitude")),
        ("gga_quality", rec["q"].astype(float), _attrs("1", "GGA fix quality indicator")),
        ("gga_n_satellites", rec["nsat"].astype(float), _attrs("1", "GGA satellites in use")),
        ("gga_hdop", rec["hdop"].astype(float), _attrs("1", "GGA horizontal dilution of precision")),
        ("gga_altitude", rec["alt"].astype(float), _attrs("m", "GGA antenna altitude above geoid")),
    ]:
        out[name] = (("time",), s.per_ensemble(rr, vals), attrs)
    out["gga_time"] = (("time",), t, _attrs(
        "", "GGA fix time (UTC time of day on the instrument-clock date)", "time"))
    return out


def _decode_vtg(s: _SentenceBlocks) -> dict:
    """``vtg_course``, ``vtg_speed`` of the VTG sentences (IDs 5, 105)."""
    rr, a = s.last_per_row((5, 105), 28)
    if not rr.size:
        return {}
    rec = s.payload(a, _VTG_2022)
    out = {}
    for name, vals, attrs in [
        ("vtg_course", rec["track"].astype(float), _attrs(
            "degree", "VTG course over ground, clockwise from true north")),
        ("vtg_speed", rec["knots"].astype(float) * (1852.0 / 3600.0), _attrs(
            "m s-1", "VTG speed over ground")),
    ]:
        out[name] = (("time",), s.per_ensemble(rr, vals), attrs)
    return out


def _decode_dbt(s: _SentenceBlocks) -> dict:
    """``dbt_depth`` of the DBT sentences (IDs 6, 106)."""
    rr, a = s.last_per_row((6, 106), 22)
    if not rr.size:
        return {}
    rec = s.payload(a, _DBT_2022)
    return {"dbt_depth": (("time",), s.per_ensemble(rr, rec["m"]),
                          _attrs("m", "DBT depth below transducer (echo sounder)"))}


def _decode_hdt(s: _SentenceBlocks) -> dict:
    """``hdt_heading`` of the HDT sentences (IDs 7, 107)."""
    rr, a = s.last_per_row((7, 107), 16)
    if not rr.size:
        return {}
    rec = s.payload(a, _HDT_2022)
    return {"hdt_heading": (("time",), s.per_ensemble(rr, rec["h"]), _attrs(
        "degree", "HDT heading, clockwise from true north", "platform_orientation"))}


def decode_winriver_nmea(dec: BlockDecoder, ens: np.ndarray, day0: np.ndarray) -> dict:
    """WinRiver II NMEA blocks (``0x2022``) attached to the ensembles they came with: ``gga_*``,
    ``vtg_*``, ``dbt_depth``, ``hdt_heading``; the GGA times on the dates `day0` (the instrument
    clock's midnight of each ensemble)."""
    sel = np.flatnonzero(dec.w.blk_id == WINRIVER_NMEA)
    if not sel.size:
        return {}
    s = _SentenceBlocks(dec, ens, sel)
    out = _decode_gga(s, day0)
    out.update(_decode_vtg(s))
    out.update(_decode_dbt(s))
    out.update(_decode_hdt(s))
    return out


# ---------------------------------------------------------------------------------------------
# WinRiver II raw NMEA text blocks (0x2101-0x2104)


def _nmea_text_fields(text: bytes) -> list[str] | None:
    """Fields of one NMEA sentence in a raw text block (None when damaged: no '$', control or
    non-ASCII bytes, or a checksum that does not match)."""
    start = text.find(b"$")
    if start < 0:
        return None
    line = text[start + 1:].split(b"\r")[0].split(b"\n")[0].split(b"\x00")[0]
    if not line or any(c < 32 or c > 126 for c in line):
        return None
    body, star, cs = line.partition(b"*")
    if star:
        want = 0
        for c in body:
            want ^= c
        if len(cs) != 2 or cs.upper() != f"{want:02X}".encode():
            return None
    return body.decode("ascii").split(",")


def _nmea_float(fields: list[str], k: int) -> float:
    try:
        return float(fields[k]) if k < len(fields) and fields[k].strip() and "_" not in fields[k] else np.nan
    except ValueError:
        return np.nan


def _store_sentence(vals: dict, row: int, f: list[str]) -> str | None:
    """Store the values of the sentence with fields `f` at `row` of `vals`; its kind (None when
    it is no GGA, VTG, DBT or HDT with enough fields)."""
    kind = f[0][-3:]
    if kind == "GGA" and len(f) >= 10:
        tod = _nmea_float(f, 1)
        hh, mm = np.floor(tod / 10000), np.floor(tod / 100) % 100
        ss = tod - hh * 10000 - mm * 100
        tod = hh * 3600 + mm * 60 + ss if (0 <= hh < 24 and mm < 60 and 0 <= ss < 61) else np.nan
        lat, lon = _nmea_float(f, 2), _nmea_float(f, 4)
        lat = (np.floor(lat / 100) + (lat % 100) / 60) * (-1 if f[3] == "S" else 1)
        lon = (np.floor(lon / 100) + (lon % 100) / 60) * (-1 if f[5] == "W" else 1)
        if not (abs(lat) <= 90 and abs(lon) <= 360):
            lat = lon = np.nan
        for k, v in (("lat", lat), ("lon", lon), ("tod", tod), ("q", _nmea_float(f, 6)),
                     ("nsat", _nmea_float(f, 7)), ("hdop", _nmea_float(f, 8)),
                     ("alt", _nmea_float(f, 9))):
            vals[k][row] = v
        return "GGA"
    if kind == "VTG" and len(f) >= 6:
        vals["course"][row], vals["knots"][row] = _nmea_float(f, 1), _nmea_float(f, 5)
        return "VTG"
    if kind == "DBT" and len(f) >= 4:
        vals["depth"][row] = _nmea_float(f, 3)
        return "DBT"
    if kind == "HDT" and len(f) >= 2:
        vals["heading"][row] = _nmea_float(f, 1)
        return "HDT"
    return None


def _values_from_raw_sentences(dec: BlockDecoder, ens: np.ndarray, sel: np.ndarray) -> tuple[dict, set]:
    """Per-ensemble values of the raw text blocks `sel`, and the kinds of sentence found."""
    w, b = dec.w, dec.b
    pos_of = np.full(w.starts.size, -1, np.int64)
    pos_of[ens] = np.arange(ens.size)
    n = ens.size
    vals = {k: np.full(n, np.nan) for k in (
        "lat", "lon", "tod", "q", "nsat", "hdop", "alt", "course", "knots", "depth", "heading")}
    found = set()
    for s_ in sel.tolist():
        row = int(pos_of[w.blk_ens[s_]])
        length = int(w.blk_len[s_])
        if row < 0 or length < 5:
            continue
        a = int(w.blk_addr[s_])
        text_len = min(int(_u16(b, np.array([a + 2]))[0]), length - 4)
        f = _nmea_text_fields(bytes(b[a + 4:a + 4 + text_len]))
        if not f or len(f[0]) < 5:
            continue
        kind = _store_sentence(vals, row, f)
        if kind is not None:
            found.add(kind)
    return vals, found


def decode_raw_nmea(dec: BlockDecoder, ens: np.ndarray, day0: np.ndarray) -> dict:
    """WinRiver II raw NMEA text blocks (0x2101-0x2104: the GGA, VTG, DBT and HDT sentences as
    received, after a 2-byte ID and a 2-byte text length) attached to their ensembles. A damaged
    sentence is skipped; the last sentence of each kind in an ensemble wins."""
    sel = np.flatnonzero(np.isin(dec.w.blk_id, RAW_NMEA_IDS))
    if not sel.size:
        return {}
    vals, found = _values_from_raw_sentences(dec, ens, sel)
    out: dict = {}
    src = " (WinRiver II raw NMEA block 0x2101-0x2104)"
    if "GGA" in found:
        t = day0 + np.where(np.isfinite(vals["tod"]), vals["tod"] * 1e9, 0).astype("timedelta64[ns]")
        t[~np.isfinite(vals["tod"]) | np.isnat(day0)] = np.datetime64("NaT")
        out["nmea_gga_time"] = (("time",), t, _attrs(
            "", "GGA fix time (UTC time of day on the instrument-clock date)" + src, "time"))
        for name, k, attrs in (
                ("nmea_gga_lat", "lat", _attrs("degrees_north", "GGA latitude" + src, "latitude")),
                ("nmea_gga_lon", "lon", _attrs("degrees_east", "GGA longitude" + src, "longitude")),
                ("nmea_gga_quality", "q", _attrs("1", "GGA fix quality indicator" + src)),
                ("nmea_gga_n_satellites", "nsat", _attrs("1", "GGA satellites in use" + src)),
                ("nmea_gga_hdop", "hdop", _attrs("1", "GGA horizontal dilution of precision" + src)),
                ("nmea_gga_altitude", "alt", _attrs("m", "GGA antenna altitude above geoid" + src))):
            out[name] = (("time",), vals[k], attrs)
    if "VTG" in found:
        out["nmea_vtg_course"] = (("time",), vals["course"], _attrs(
            "degree", "VTG course over ground, clockwise from true north" + src))
        out["nmea_vtg_speed"] = (("time",), vals["knots"] * (1852.0 / 3600.0), _attrs(
            "m s-1", "VTG speed over ground" + src))
    if "DBT" in found:
        out["nmea_dbt_depth"] = (("time",), vals["depth"], _attrs(
            "m", "DBT depth below transducer (echo sounder)" + src))
    if "HDT" in found:
        out["nmea_hdt_heading"] = (("time",), vals["heading"], _attrs(
            "degree", "HDT heading, clockwise from true north" + src, "platform_orientation"))
    return out
