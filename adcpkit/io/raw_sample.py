"""Write a cruise Dataset (for example a simulated one) as VmDas-style raw files.

Entry point: :func:`write_raw_cruise`; error :class:`RawSampleError`.

What is written
---------------
``<stem>.LTA`` (or ``.STA``): one PD0 ensemble per cruise ensemble, written with
:func:`adcpkit.io.pd0.encode_pd0`, in **earth coordinates** as VmDas writes averages:

- velocity beams 1-4 = east, north, up, error, mm/s: the cruise's ``u``, ``v`` (water relative
  to the ship = relative to the instrument, RDI's sign), up and error 0; missing = −32768;
- percent good field 4 (4-beam solutions) = ``pg``, the other fields 0;
- bottom track (when the cruise has ``bt_u``): RDI's sign, the bottom's velocity relative to the
  instrument, i.e. ``−bt_u``, ``−bt_v`` (mm/s), and ``bt_depth`` as the vertical range of all four
  beams (cm);
- variable leader: gyro ``heading`` (0.01 degree), pitch and roll 0, the transducer depth, the
  RTC field = the **PC clock** (UTC + `pc_clock_offset_s`) at the record stamp, the Y2K clock =
  the instrument's clock (UTC + `instrument_clock_offset_s`), as VmDas files carry both;
- the VmDas navigation block (``0x2000``): first fix = (``time_start``, ``lon_start``,
  ``lat_start``), last fix = (``time``, ``lon``, ``lat``) with 1e-4 s and 180/2**31 degree
  resolution, the PC − UTC clock offset (ms), speed and direction made good between them, flags
  0x0623 (updated, position valid, date/time valid, ADCP time valid, clock offset valid);
- the fixed leader: the instrument from ``attrs["instrument"]`` (``wh300`` → Workhorse
  firmware 51.42, 20 degrees; ``os75nb``/``os75bb`` → Ocean Surveyor firmware 23.17, 30 degrees,
  profiling mode 10/1; ``nb``/``bb`` prefixes → BroadBand firmware 5.59, 30 degrees, which reads
  back as ``bb``), cell size and first-cell distance from ``depth``.

The record stamp is the ensemble end (`stamp` "end", default) or start ("start");
:func:`adcpkit.io.vmdas.read_vmdas` works out which from the navigation block.

``<stem>.N2R`` (or ``.N2R.gz`` with `compress`): an N2R-style NMEA log in time order: per
ensemble a ``$PADCP,ens,yyyymmdd,hhmmss.ss,offset`` tag (PC time of the record stamp) and a
``$GPZDA``; a ``$GPGGA`` per fix (every ``fix_time`` when the cruise has 1-s fixes, else the
ensemble ends and starts); ``$HEHDT`` gyro headings (``attitude_gyro_heading`` at the attitude
times, else the ensemble headings); and the attitude sentence of the stream: POS MV ``$PASHR``
(with heading accuracy and GAMS flag) when the cruise has ``attitude_acc_heading``, Ashtech
``$GPPAT`` (with mrms, brms, reacquisition) when it has ``attitude_mrms``. Checksums are
computed; lines end with CR LF as VmDas writes them. Gzip output is reproducible (no time stamp
in the gzip header).
"""

from __future__ import annotations

import gzip
import os
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.core.navigation import displacement_m
from adcpkit.exceptions import AdcpkitError, MissingVariableError
from adcpkit.io.files import check_writable, write_atomically
from adcpkit.io.pd0 import encode_pd0

__all__ = ["RawSampleError", "write_raw_cruise"]


class RawSampleError(AdcpkitError):
    """The cruise cannot be written as VmDas raw files (for example an unknown instrument)."""


_NS = 1_000_000_000


def _instrument_config(name: str) -> dict:
    name = str(name).lower()
    model = "".join(c for c in name if c.isalpha())
    digits = "".join(c for c in name if c.isdigit())
    if not digits:
        raise RawSampleError(f"instrument {name!r} has no frequency; use e.g. 'wh300' or 'os75nb'")
    freq = int(digits)
    if model.startswith("wh"):
        return {"frequency": freq, "firmware_version": "51.42", "beam_angle": 20.0, "profiling_mode": 1}
    if model.startswith("os"):
        ping = "bb" if model.endswith("bb") else "nb"
        return {"frequency": freq, "firmware_version": "23.17", "beam_angle": 30.0,
                "profiling_mode": 10 if ping == "nb" else 1}
    if model in ("nb", "bb"):
        return {"frequency": freq, "firmware_version": "5.59", "beam_angle": 30.0, "profiling_mode": 1}
    raise RawSampleError(f"instrument {name!r} is not one written here (wh<kHz>, os<kHz>nb/bb, "
                         "nb<kHz>, bb<kHz>)")


def _tod(t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(yyyymmdd strings, hhmmss.ss strings) of UTC times in ns, rounded to 0.01 s."""
    cs = np.rint(t_ns / 1e7).astype(np.int64)
    day = cs // 8_640_000
    rem = cs - day * 8_640_000
    dates = (day.astype("datetime64[D]")).astype(str)
    s = rem // 100
    hms = np.char.add(np.char.add(np.char.add(np.char.zfill((s // 3600).astype(str), 2),
                                              np.char.zfill((s // 60 % 60).astype(str), 2)),
                                  np.char.zfill((s % 60).astype(str), 2)),
                      np.char.add(".", np.char.zfill((rem % 100).astype(str), 2)))
    return dates, hms


def _ddmm(value: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """NMEA ``(d)ddmm.mmmmmm`` strings and hemisphere flags for degrees."""
    a = np.abs(value)
    micro = np.rint(a * 60e6).astype(np.int64)  # micro-minutes
    deg = micro // 60_000_000
    mm = micro - deg * 60_000_000
    txt = np.array([f"{d:0{width}d}{m // 1_000_000:02d}.{m % 1_000_000:06d}" for d, m in zip(deg, mm)])
    return txt, value >= 0


def _with_checksums(bodies: list[str]) -> list[str]:
    """``$body*hh`` for every body (vectorised XOR over the bytes)."""
    if not bodies:
        return []
    joined = "\n".join(bodies).encode("ascii")
    b = np.frombuffer(joined, np.uint8)
    acc = np.bitwise_xor.accumulate(b)
    ends = np.flatnonzero(b == 10)
    last = np.concatenate([ends - 1, [b.size - 1]])
    before = np.concatenate([[-1], ends])  # index of the byte before each body (the newline)
    cs = acc[last] ^ np.where(before >= 0, acc[np.maximum(before, 0)], 0)
    return [f"${body}*{c:02X}" for body, c in zip(bodies, cs.tolist())]


def _pd0_dataset(cruise: xr.Dataset, stamp: str, pc_off: float, inst_off: float,
                 transducer_depth: float, alignment: float) -> xr.Dataset:
    n, nc = cruise.sizes["time"], cruise.sizes["depth_cell"]
    end = cruise["time"].values.astype("datetime64[ns]")
    start = cruise["time_start"].values.astype("datetime64[ns]")
    stamp_t = end if stamp == "end" else start
    u = cruise["u"].transpose("time", "depth_cell").values.astype(float)
    v = cruise["v"].transpose("time", "depth_cell").values.astype(float)
    bad = ~np.isfinite(u) | ~np.isfinite(v)
    vel = np.zeros((n, nc, 4))
    vel[..., 0], vel[..., 1] = u, v
    vel[bad] = np.nan
    depth = cruise["depth"].values.astype(float)
    cell = float(np.median(np.diff(depth))) if nc > 1 else float(cruise.attrs.get("bin_length_m", 1.0))
    bin1 = float(depth[0] - transducer_depth)
    if bin1 <= 0:
        raise RawSampleError(f"first bin at {depth[0]:g} m is not below the transducer at "
                             f"{transducer_depth:g} m")
    inst = cruise.attrs.get("instrument", "wh300")
    cfg = _instrument_config(inst)
    data = {
        "velocity": (("time", "depth_cell", "beam"), vel),
        "heading": ("time", np.mod(cruise["heading"].values.astype(float), 360.0)),
        "pitch": ("time", np.zeros(n)),
        "roll": ("time", np.zeros(n)),
        "transducer_depth": ("time", np.full(n, transducer_depth)),
        "ensemble_number": ("time", np.arange(1, n + 1)),
        "rtc_time": ("time", stamp_t + np.int64(round(pc_off * 1e9)).astype("timedelta64[ns]")),
    }
    if "pg" in cruise:
        pg = np.zeros((n, nc, 4), np.uint8)
        pg[..., 3] = np.clip(np.nan_to_num(cruise["pg"].values.astype(float)), 0, 100).astype(np.uint8)
        data["percent_good"] = (("time", "depth_cell", "beam"), pg)
    if "bt_u" in cruise:
        btv = np.full((n, 4), np.nan)
        bu, bv = cruise["bt_u"].values.astype(float), cruise["bt_v"].values.astype(float)
        ok = np.isfinite(bu) & np.isfinite(bv)
        btv[ok, 0], btv[ok, 1] = -bu[ok], -bv[ok]  # RDI: bottom relative to the instrument
        btv[ok, 2] = btv[ok, 3] = 0.0
        rng = np.repeat(cruise["bt_depth"].values.astype(float)[:, None], 4, axis=1) \
            if "bt_depth" in cruise else np.full((n, 4), np.nan)
        data["bt_velocity"] = (("time", "beam"), btv)
        data["bt_range"] = (("time", "beam"), rng)
    # navigation block
    lon, lat = cruise["lon"].values.astype(float), cruise["lat"].values.astype(float)
    if "lon_start" in cruise:
        lon_s, lat_s = cruise["lon_start"].values.astype(float), cruise["lat_start"].values.astype(float)
    else:
        lon_s = np.concatenate([lon[:1], lon[:-1]])
        lat_s = np.concatenate([lat[:1], lat[:-1]])
    okpos = np.isfinite(lon) & np.isfinite(lat) & np.isfinite(lon_s) & np.isfinite(lat_s)
    flags = np.where(okpos, 0x0623, 0x0621)
    lon = np.where(okpos, lon, 0.0)
    lat = np.where(okpos, lat, 0.0)
    lon_s = np.where(okpos, lon_s, 0.0)
    lat_s = np.where(okpos, lat_s, 0.0)
    dx, dy = displacement_m(lon_s, lat_s, lon, lat)
    dt = (end - start).astype(np.int64) / 1e9
    with np.errstate(invalid="ignore", divide="ignore"):
        smg = np.where(okpos & (dt > 0), np.hypot(dx, dy) / dt, 0.0)
    dmg = np.where(okpos, np.rad2deg(np.arctan2(dx, dy)) % 360.0, 0.0)
    data.update({
        "nav_time_first": ("time", start),
        "nav_time_last": ("time", end),
        "nav_lat_first": ("time", lat_s),
        "nav_lon_first": ("time", lon_s),
        "nav_lat_last": ("time", lat),
        "nav_lon_last": ("time", lon),
        "nav_pc_clock_offset": ("time", np.full(n, pc_off)),
        "nav_speed_made_good": ("time", smg),
        "nav_avg_speed": ("time", smg),
        "nav_direction_made_good": ("time", dmg),
        "nav_avg_track": ("time", dmg),
        "nav_flags": ("time", flags),
    })
    ds = xr.Dataset({k: xr.Variable(*val) for k, val in data.items()},
                    coords={"time": stamp_t + np.int64(round(inst_off * 1e9)).astype("timedelta64[ns]")})
    ds.attrs = {
        **cfg,
        "coordinate_system": "earth",
        "beam_pattern": "convex",
        "orientation": "down",
        "cell_size": cell,
        "bin1_distance": bin1,
        "blank": float(cruise.attrs.get("blank_m", max(bin1 - cell, 0.0))),
        "transmit_pulse_length": cell,
        "heading_alignment": float(alignment),
        "pings_per_ensemble": int(round(float(cruise.attrs.get("ensemble_seconds", 300.0))
                                        / float(cruise.attrs.get("ping_interval_s", 2.0)))),
        "coordinate_transform": 0x1F,
    }
    return ds


def _nmea_lines(cruise: xr.Dataset, stamp: str, pc_off: float) -> list[str]:
    """(time ns, order, text) for every line of the log, sorted."""
    end = cruise["time"].values.astype("datetime64[ns]").astype(np.int64)
    start = cruise["time_start"].values.astype("datetime64[ns]").astype(np.int64)
    stamp_ns = end if stamp == "end" else start
    t_parts, o_parts, lines = [], [], []

    def add(t, order, texts):
        t_parts.append(np.asarray(t, np.int64))
        o_parts.append(np.full(len(texts), order, np.int8))
        lines.extend(texts)

    # $PADCP tags (PC time) and ZDA (UTC) per ensemble
    pday, ptod = _tod(stamp_ns + int(round(pc_off * 1e9)))
    add(stamp_ns, 0, [f"$PADCP,{k + 1},{d.replace('-', '')},{h},{pc_off:.2f}"
                      for k, (d, h) in enumerate(zip(pday, ptod))])
    zday, ztod = _tod(stamp_ns)
    add(stamp_ns, 1, _with_checksums([f"GPZDA,{h},{d[8:10]},{d[5:7]},{d[0:4]},00,00"
                                      for d, h in zip(zday, ztod)]))
    # GGA fixes
    if "fix_time" in cruise.dims and "fix_lon" in cruise:
        ft = cruise["fix_time"].values.astype("datetime64[ns]").astype(np.int64)
        flon, flat = cruise["fix_lon"].values.astype(float), cruise["fix_lat"].values.astype(float)
        q = cruise["fix_quality"].values if "fix_quality" in cruise else np.full(ft.size, 2)
        hd = cruise["fix_hdop"].values if "fix_hdop" in cruise else np.full(ft.size, 0.9)
    else:
        ft = np.concatenate([start, end])
        flon = np.concatenate([cruise["lon_start"].values if "lon_start" in cruise else cruise["lon"].values,
                               cruise["lon"].values]).astype(float)
        flat = np.concatenate([cruise["lat_start"].values if "lat_start" in cruise else cruise["lat"].values,
                               cruise["lat"].values]).astype(float)
        ft, idx = np.unique(ft, return_index=True)
        flon, flat = flon[idx], flat[idx]
        q, hd = np.full(ft.size, 2), np.full(ft.size, 0.9)
    ok = np.isfinite(flon) & np.isfinite(flat)
    ft, flon, flat = ft[ok], flon[ok], flat[ok]
    q, hd = np.nan_to_num(np.asarray(q, float)[ok], nan=2).astype(int), np.nan_to_num(np.asarray(hd, float)[ok], nan=0.9)
    lo = (flon + 180.0) % 360.0 - 180.0
    _, gtod = _tod(ft)
    lat_t, north = _ddmm(flat, 2)
    lon_t, east = _ddmm(lo, 3)
    add(ft, 2, _with_checksums([
        f"GPGGA,{h},{la},{'N' if nn else 'S'},{lo_},{'E' if ee else 'W'},{qq},10,{hh:.1f},12.0,M,-18.0,M,,"
        for h, la, nn, lo_, ee, qq, hh in zip(gtod, lat_t, north, lon_t, east, q, hd)]))
    # gyro
    if "attitude_gyro_heading" in cruise:
        at = cruise["attitude_time"].values.astype("datetime64[ns]").astype(np.int64)
        g = cruise["attitude_gyro_heading"].values.astype(float)
        okg = np.isfinite(g)
        add(at[okg], 3, _with_checksums([f"HEHDT,{x % 360.0:.2f},T" for x in g[okg]]))
    else:
        g = cruise["heading"].values.astype(float)
        okg = np.isfinite(g)
        add(stamp_ns[okg], 3, _with_checksums([f"HEHDT,{x % 360.0:.2f},T" for x in g[okg]]))
    # attitude
    if "attitude_heading" in cruise:
        at = cruise["attitude_time"].values.astype("datetime64[ns]").astype(np.int64)
        ah = cruise["attitude_heading"].values.astype(float)
        oka = np.isfinite(ah)
        _, atod3 = _tod(at)
        if "attitude_acc_heading" in cruise:
            acc = cruise["attitude_acc_heading"].values.astype(float)
            gams = cruise["attitude_gams"].values.astype(float) if "attitude_gams" in cruise else np.ones(at.size)
            acc = np.nan_to_num(acc, nan=9.9)
            gams = np.nan_to_num(gams, nan=0).astype(int)
            add(at[oka], 4, _with_checksums([
                f"PASHR,{h}0,{x % 360.0:.3f},T,0.000,0.000,0.00,0.010,0.010,{a:.5f},2,{gg}"
                for h, x, a, gg in zip(atod3[oka], ah[oka], acc[oka], gams[oka])]))
        else:
            mrms = np.nan_to_num(cruise["attitude_mrms"].values.astype(float), nan=9.9) \
                if "attitude_mrms" in cruise else np.full(at.size, 0.001)
            brms = np.nan_to_num(cruise["attitude_brms"].values.astype(float), nan=9.9) \
                if "attitude_brms" in cruise else np.full(at.size, 0.01)
            reacq = np.nan_to_num(cruise["attitude_reacq"].values.astype(float), nan=1).astype(int) \
                if "attitude_reacq" in cruise else np.zeros(at.size, int)
            if ft.size:
                plon = np.interp(at, ft, lo)
                plat = np.interp(at, ft, flat)
            else:
                plon = plat = np.zeros(at.size)
            la_t, nn = _ddmm(plat, 2)
            lo_t, ee = _ddmm(plon, 3)
            add(at[oka], 4, _with_checksums([
                f"GPPAT,{h},{la},{'N' if n_ else 'S'},{lo_},{'E' if e_ else 'W'},12.00,{x % 360.0:.3f},"
                f"0.00,0.00,{m:.4f},{b:.4f},{r}"
                for h, la, n_, lo_, e_, x, m, b, r in zip(atod3[oka], la_t[oka], nn[oka], lo_t[oka],
                                                          ee[oka], ah[oka], mrms[oka], brms[oka], reacq[oka])]))
    t = np.concatenate(t_parts)
    o = np.concatenate(o_parts)
    order = np.lexsort((o, t))
    return [lines[i] for i in order]


def write_raw_cruise(cruise: xr.Dataset, directory: str | os.PathLike, *, stem: str,
                     kind: Literal["LTA", "STA"] = "LTA", stamp: Literal["end", "start"] = "end",
                     pc_clock_offset_s: float = 2.5, instrument_clock_offset_s: float = 70.0,
                     transducer_depth: float | None = None, alignment: float = 0.0,
                     nmea: bool = True, compress: bool = False,
                     overwrite: bool = False) -> dict[str, Path]:
    """Write a cruise Dataset as a VmDas-style LTA/STA PD0 file and an N2R-style NMEA log.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md), for example from :func:`adcpkit.simulate.cruise`;
        velocities within ±32.767 m/s. Not modified.
    directory : str or path-like
        Output folder (created if missing).
    stem : str, keyword-only
        File name without extension, e.g. ``"modern_raw"``.
    kind : {"LTA", "STA"}, keyword-only
        Extension of the PD0 file (the content is the same: one record per cruise ensemble).
    stamp : {"end", "start"}, keyword-only
        Where the records are stamped in their ensemble (RTC field and ``$PADCP`` tags).
    pc_clock_offset_s : float, keyword-only
        PC clock offset from UTC written to the navigation block and the tags, s (PC − UTC;
        default 2.5).
    instrument_clock_offset_s : float, keyword-only
        Offset of the instrument's own Y2K clock from UTC, s (default 70, as in a real VmDas file).
    transducer_depth : float, optional, keyword-only
        Transducer depth, m (default ``attrs["transducer_depth_m"]``, else 0).
    alignment : float, keyword-only
        EA transducer alignment written to the fixed leader, degrees (default 0; the velocities
        are already in earth coordinates).
    nmea : bool, keyword-only
        Also write the N2R log (default True).
    compress : bool, keyword-only
        Write the log gzip-compressed as ``<stem>.N2R.gz`` (default False).
    overwrite : bool, keyword-only
        Replace existing files (default False: raise ``FileExistsError``).

    Returns
    -------
    dict of str to pathlib.Path
        ``{"pd0": ..., "nmea": ...}`` (``"nmea"`` only with `nmea`).

    Raises
    ------
    MissingVariableError
        A required cruise variable is absent.
    RawSampleError
        Unknown instrument name, or bins not below the transducer.
    PD0EncodeError
        A value does not fit its PD0 field.
    FileExistsError
        An output file exists and `overwrite` is False.
    """
    for name in ("u", "v", "heading", "time_start", "lon", "lat", "depth"):
        if name not in cruise:
            raise MissingVariableError(f"write_raw_cruise needs {name!r} in the cruise", name)
    if kind not in ("LTA", "STA"):
        raise ValueError(f"kind must be 'LTA' or 'STA'; found {kind!r}")
    if stamp not in ("end", "start"):
        raise ValueError(f"stamp must be 'end' or 'start'; found {stamp!r}")
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    pd0_path = out_dir / f"{stem}.{kind}"
    nmea_path = out_dir / (f"{stem}.N2R.gz" if compress else f"{stem}.N2R")
    targets = [pd0_path] + ([nmea_path] if nmea else [])
    for p in targets:
        check_writable(p, overwrite)
    td = float(cruise.attrs.get("transducer_depth_m", 0.0)) if transducer_depth is None else float(transducer_depth)
    ds = _pd0_dataset(cruise, stamp, float(pc_clock_offset_s), float(instrument_clock_offset_s), td,
                      alignment)
    blob = encode_pd0(ds)
    written = {}
    written["pd0"] = write_atomically(pd0_path, lambda tmp: tmp.write_bytes(blob), overwrite=overwrite)
    if nmea:
        text = ("\r\n".join(_nmea_lines(cruise, stamp, float(pc_clock_offset_s))) + "\r\n").encode("ascii")

        def write_log(tmp):
            if not compress:
                tmp.write_bytes(text)
                return
            with open(tmp, "wb") as raw_fh:
                with gzip.GzipFile(filename=nmea_path.with_suffix("").name, mode="wb", fileobj=raw_fh,
                                   mtime=0, compresslevel=9) as gz:
                    gz.write(text)

        written["nmea"] = write_atomically(nmea_path, write_log, overwrite=overwrite)
    return written
