"""Write NMEA sentences and VmDas N2R-style logs (for tests and simulated raw cruises).

Entry points: :func:`nmea_checksum`, :func:`format_sentence` (:func:`format_sentences` for many
at once), :func:`write_n2r`; the field
texts :func:`time_text` and :func:`ddmm_text`, shared by the simulator's log writers.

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

__all__ = ["ddmm_text", "format_sentence", "format_sentences", "nmea_checksum", "time_text", "write_n2r"]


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


def format_sentences(bodies) -> list[str]:
    """:func:`format_sentence` of each body, the checksums computed together (one XOR
    reduction over the joined bytes: a simulated raw cruise writes ~10⁵ sentences per day).

    Parameters
    ----------
    bodies : iterable of str
        Sentences without ``$`` and ``*hh`` (ASCII, as for :func:`nmea_checksum`).

    Returns
    -------
    list of str
        ``$`` + body + ``*hh`` for each body, in order.
    """
    bodies = list(bodies)
    if not bodies:
        return []
    lengths = np.fromiter(map(len, bodies), np.int64, len(bodies))
    # one zero byte at the end: the XOR identity, so that a trailing empty body has a start
    data = np.frombuffer("".join(bodies).encode("ascii") + b"\0", np.uint8)
    starts = np.concatenate(([0], np.cumsum(lengths)[:-1]))
    sums = np.bitwise_xor.reduceat(data, starts)
    sums[lengths == 0] = 0
    return [f"${b}*{c:02X}" for b, c in zip(bodies, sums.tolist())]


def ddmm_text(value, width: int) -> tuple[list[str], np.ndarray]:
    """NMEA ``dddmm.mmmmmm`` text of the magnitudes of `value`, and the degrees it says.

    The minutes are rounded to 6 decimals first, so a value that rounds to 60 minutes carries
    into the degrees (``0.99999999`` → ``0100.000000``, never ``0060.000000``).

    Parameters
    ----------
    value : array_like
        Latitudes or longitudes, degrees (the sign goes in the hemisphere field, not here).
    width : int
        Digits of the degrees: 2 for latitude, 3 for longitude.

    Returns
    -------
    (list of str, numpy.ndarray)
        The texts and the degrees they say (float64).
    """
    a = np.abs(np.atleast_1d(np.asarray(value, float)))
    d = np.floor(a).astype(np.int64)
    m = np.round((a - d) * 60.0, 6)
    carry = m >= 60.0
    d, m = np.where(carry, d + 1, d), np.where(carry, 0.0, m)
    return [f"{x:0{width}d}{y:09.6f}" for x, y in zip(d, m)], d + m / 60.0


def time_text(t_ns, decimals: int = 2) -> tuple[list[str], list[str], np.ndarray]:
    """The dates and NMEA ``hhmmss.ss`` texts of UTC times, rounded to `decimals` of a second
    first, so that 23:59:59.996 reads ``000000.00`` of the next day (never ``235960.00``).

    Parameters
    ----------
    t_ns : array_like of int64 or datetime64
        Times, ns since 1970 (UTC, or the PC clock for ``$PADCP`` tags).
    decimals : int
        Decimals of the seconds (VmDas writes 2, some UHDAS feeds 3).

    Returns
    -------
    (list of str, list of str, numpy.ndarray)
        ``yyyy-mm-dd`` of each time, ``hhmmss.ss`` of each time, and the seconds of day said
        (float64, s).
    """
    t = np.atleast_1d(np.asarray(t_ns)).astype("datetime64[ns]").astype(np.int64)
    q = 10 ** (9 - decimals)  # ns per last digit
    r = (t + q // 2) // q  # the time in units of the last digit, rounded half up
    per_day = 86400 * 10 ** decimals
    day, tod = np.divmod(r, per_day)
    sec, frac = np.divmod(tod, 10 ** decimals)
    days = (day.astype("datetime64[D]")).astype(str).tolist()
    w = 3 + decimals if decimals else 2
    texts = [f"{s // 3600:02d}{s // 60 % 60:02d}{(s % 60) + f / 10 ** decimals:0{w}.{decimals}f}"
             for s, f in zip(sec.tolist(), frac.tolist())]
    return days, texts, tod / 10 ** decimals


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
    pdays, ptods, _ = time_text(pc)
    fdays, ftods, _ = time_text(ft)
    lons = ((lon + 180.0) % 360.0) - 180.0
    lat_text, lon_text = ddmm_text(lat, 2)[0], ddmm_text(lons, 3)[0]
    out = []
    for i in range(n):
        pday, ptod, fday, ftod = pdays[i], ptods[i], fdays[i], ftods[i]
        out.append(f"$PADCP,{int(ens[i])},{pday.replace('-', '')},{ptod},{off[i]:.2f}")
        lo = lons[i]
        if "GGA" in sentences:
            out.append(format_sentence(
                f"GPGGA,{ftod},{lat_text[i]},{'N' if lat[i] >= 0 else 'S'},"
                f"{lon_text[i]},{'E' if lo >= 0 else 'W'},{quality},9,0.9,10.0,M,-18.0,M,,"))
        y, m, d = fday.split("-")
        if "ZDA" in sentences:
            out.append(format_sentence(f"GPZDA,{ftod},{d},{m},{y},00,00"))
        if "HDT" in sentences and hdg is not None and np.isfinite(hdg[i]):
            out.append(format_sentence(f"HEHDT,{hdg[i] % 360.0:.2f},T"))
    text = "\r\n".join(out) + "\r\n"
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="ascii"), overwrite=overwrite)
    return path
