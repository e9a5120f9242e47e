"""Write NMEA sentences and VmDas N2R-style logs (for tests and simulated raw cruises).

Entry points: :func:`nmea_checksum`, :func:`format_sentence`, :func:`write_n2r`.

An N2R-style log is, per ADCP ensemble, a ``$PADCP,ens,yyyymmdd,hhmmss.ss,offset`` tag (PC
clock time of the ensemble and the PC clock offset from UTC, s, PC - UTC; no checksum, as
VmDas writes it) followed by the NMEA sentences received with that ensemble: here a ``$GPGGA``
fix, a ``$GPZDA`` time and, when given, a ``$HEHDT`` heading. :func:`~adcpkit.io.nmea.read_nmea`
reads such files back.
"""

from __future__ import annotations

import os
from functools import reduce
from operator import xor
from pathlib import Path

import numpy as np

from adcpkit.io.files import check_writable, write_atomically

__all__ = ["format_sentence", "nmea_checksum", "write_n2r"]


def nmea_checksum(body: str) -> int:
    """XOR of the characters of a sentence body (between ``$`` and ``*``).

    Parameters
    ----------
    body : str
        Sentence without ``$`` and ``*hh``, e.g. ``"HEHDT,123.4,T"``.

    Returns
    -------
    int
        Checksum, 0-255.
    """
    return reduce(xor, body.encode("ascii"), 0)


def format_sentence(body: str) -> str:
    """``$`` + body + ``*hh`` (hh the checksum in upper-case hex), without line ending.

    Parameters
    ----------
    body : str
        Sentence without ``$`` and ``*hh``.
    """
    return f"${body}*{nmea_checksum(body):02X}"


def _ddmm(value: float, width: int) -> str:
    a = abs(value)
    d = int(a)
    m = (a - d) * 60.0
    if round(m, 6) >= 60.0:
        d, m = d + 1, 0.0
    return f"{d:0{width}d}{m:09.6f}"


def _hms(t: np.datetime64) -> tuple[str, str]:
    t = np.datetime64(t, "ns")
    day = t.astype("datetime64[D]")
    cs = int(round((t - day.astype("datetime64[ns]")).astype(np.int64) / 1e7))
    if cs >= 8_640_000:  # rounds up to midnight
        day, cs = day + np.timedelta64(1, "D"), cs - 8_640_000
    s = cs // 100
    return str(day), f"{s // 3600:02d}{s // 60 % 60:02d}{s % 60:02d}.{cs % 100:02d}"


def write_n2r(path: str | os.PathLike, ensemble_number, pc_time, pc_clock_offset, fix_time,
              lon, lat, *, heading=None, quality: int = 2,
              sentences: tuple[str, ...] = ("GGA", "ZDA", "HDT"), overwrite: bool = False) -> Path:
    """Write a VmDas N2R-style NMEA log: one ``$PADCP`` tag and its sentences per ensemble.

    Parameters
    ----------
    path : str or path-like
        Output file.
    ensemble_number : array-like of int, shape (n,)
        ADCP ensemble numbers.
    pc_time : array-like of datetime64, shape (n,)
        PC clock time of each ensemble (not UTC).
    pc_clock_offset : float or array-like, shape (n,)
        PC clock offset from UTC, s (PC - UTC).
    fix_time : array-like of datetime64, shape (n,)
        UTC time of the fix written with each ensemble.
    lon : array-like, shape (n,)
        Longitude, degrees east.
    lat : array-like, shape (n,)
        Latitude, degrees north.
    heading : array-like, shape (n,), optional, keyword-only
        Gyro heading, degrees clockwise from true north (writes ``$HEHDT``).
    quality : int, keyword-only
        GGA fix quality (default 2, DGPS).
    sentences : tuple of str, keyword-only
        Which sentences follow each tag, of ``"GGA"``, ``"ZDA"``, ``"HDT"`` (default all three;
        HDT only when `heading` is given). VmDas writes the navigation port (GGA, ZDA) to the
        N1R and the heading port (HDT) to the N2R: ``("GGA", "ZDA")`` and ``("HDT",)``.
    overwrite : bool, keyword-only
        Replace an existing file (default False: raise ``FileExistsError``).

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = check_writable(path, overwrite)
    ens = np.asarray(ensemble_number)
    n = ens.size
    pc = np.asarray(pc_time).astype("datetime64[ns]")
    off = np.broadcast_to(np.asarray(pc_clock_offset, float), (n,))
    ft = np.asarray(fix_time).astype("datetime64[ns]")
    lon = np.asarray(lon, float)
    lat = np.asarray(lat, float)
    hdg = None if heading is None else np.asarray(heading, float)
    out = []
    for i in range(n):
        pday, ptod = _hms(pc[i])
        out.append(f"$PADCP,{int(ens[i])},{pday.replace('-', '')},{ptod},{off[i]:.2f}")
        fday, ftod = _hms(ft[i])
        lo = ((lon[i] + 180.0) % 360.0) - 180.0
        if "GGA" in sentences:
            out.append(format_sentence(
                f"GPGGA,{ftod},{_ddmm(lat[i], 2)},{'N' if lat[i] >= 0 else 'S'},"
                f"{_ddmm(lo, 3)},{'E' if lo >= 0 else 'W'},{quality},9,0.9,10.0,M,-18.0,M,,"))
        y, m, d = fday.split("-")
        if "ZDA" in sentences:
            out.append(format_sentence(f"GPZDA,{ftod},{d},{m},{y},00,00"))
        if "HDT" in sentences and hdg is not None and np.isfinite(hdg[i]):
            out.append(format_sentence(f"HEHDT,{hdg[i] % 360.0:.2f},T"))
    text = "\r\n".join(out) + "\r\n"
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="ascii"), overwrite=overwrite)
    return path
