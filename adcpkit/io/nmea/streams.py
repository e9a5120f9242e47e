"""The navigation streams of a cruise's NMEA logs as plain arrays: GPS fixes, the gyro (HDT),
the GPS-attitude heading (POS MV or Ashtech) with its QC verdict, and VmDas ``$PADCP`` tags.

:func:`open_nmea` reads the logs (gzip allowed) with :func:`adcpkit.io.read_nmea`;
:func:`nmea_streams` merges the files and gives each stream sorted by time, duplicate times
dropped. Sentences without a UTC time (HDT; Ashtech ``ATT`` has GPS seconds of week only) take
the time of the nearest preceding timed sentence of their file.

**Logs without dates.** GGA, PAT and POS MV sentences carry a time of day only. A log with no
date of its own (no ZDA, RMC, unix time tags or ``$PADCP`` lines: an N1R with GGA alone) cannot
date them, and the reader leaves their ``time`` NaT. :func:`nmea_streams` then dates them from the
set: from the first dated sentence of another log of the same recording (the same name but its
extension, :func:`log_stem`: the N2R of an N1R), else from the `date_references` it is given
(the ENR file of the same recording, or the middle of a set shorter than 12 h). The first
sentence is put within 12 h of the reference and the others follow it in file order, a day
added at each midnight (a time of day falling by more than 12 h). Sentences that stay undated
are counted in ``"undated"`` (per log and family), never used, and the callers warn about them.
"""

from __future__ import annotations

import gzip
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit.core.timeutil import ns_from_time
from adcpkit.io.assemble import sort_unique, unwrap_lon
from adcpkit.io.nmea.read import FamilyColumns, read_nmea, read_nmea_columns

__all__ = ["nmea_streams", "open_nmea", "log_stem", "times_from_time_of_day", "DATED_BY_TIME_OF_DAY"]

_NAT = np.iinfo(np.int64).min
_DAY_NS = 86_400 * 1_000_000_000
_HALF_DAY_S = 43_200.0
#: The families whose sentences carry a time of day but no date.
DATED_BY_TIME_OF_DAY = ("GGA", "PAT", "POSMV")


def log_stem(path) -> str:
    """The name of a VmDas file without its extensions: ``a_000_000000.N1R.gz`` and
    ``a_000_000000.ENR`` are both ``a_000_000000`` (VmDas names the files of one recording
    alike)."""
    name = Path(os.fspath(path)).name
    if name.lower().endswith(".gz"):
        name = name[:-3]
    return name.rsplit(".", 1)[0] if "." in name else name


def _undated(ds: xr.Dataset) -> np.ndarray:
    """Sentences of a time-of-day family with a time of day but no time (no date to give it)."""
    if "time_of_day" not in ds or "time" not in ds:
        return np.zeros(_col(ds, "line").size, bool)
    return np.isnat(_col(ds, "time")) & np.isfinite(_col(ds, "time_of_day"))


def _first_dated(f: dict[str, xr.Dataset]) -> int | None:
    """The earliest UTC time (ns) of the dated sentences of one log, or None."""
    best = None
    for ds in f.values():
        if "time" in ds and np.issubdtype(_col(ds, "time").dtype, np.datetime64):
            tt = _col(ds, "time")
            tt = tt[~np.isnat(tt)]
            if tt.size:
                t0 = int(ns_from_time(tt).min())
                best = t0 if best is None else min(best, t0)
    return best


def times_from_time_of_day(tod: np.ndarray, reference_ns: int) -> np.ndarray:
    """UTC times (int64 ns; the int64 minimum where `tod` is NaN) of sentences in file order
    with times of day `tod` (s): the first within 12 h of `reference_ns`, then a day added at
    each midnight crossing (a fall of more than 12 h; a rise of more than 12 h takes one off)."""
    out = np.full(tod.size, _NAT, np.int64)
    ok = np.isfinite(tod)
    if not ok.any():
        return out
    x = tod[ok]
    step = np.diff(x)
    days = np.concatenate([[0], np.cumsum(np.where(step < -_HALF_DAY_S, 1, np.where(step > _HALF_DAY_S, -1, 0)))])
    first = (int(reference_ns) // _DAY_NS) * _DAY_NS + int(round(x[0] * 1e9))
    shift = round((int(reference_ns) - first) / _DAY_NS)  # the day within 12 h of the reference
    base = (int(reference_ns) // _DAY_NS + shift) * _DAY_NS
    out[ok] = base + days.astype(np.int64) * _DAY_NS + np.rint(x * 1e9).astype(np.int64)
    return out


def _date_the_undated(files: list[dict[str, xr.Dataset]],
                      references: Sequence[int | None] | None) -> tuple[list[dict], dict]:
    """The logs with their undated time-of-day sentences dated (module docstring), and the
    counts of those left undated, per log and family."""
    refs = list(references) if references is not None else [None] * len(files)
    if len(refs) != len(files):
        raise ValueError(f"date_references has {len(refs)} entries for {len(files)} logs")
    stems = [log_stem(next(iter(f.values())).attrs.get("source_file", "")) if f else "" for f in files]
    firsts = [_first_dated(f) for f in files]
    out, left = [], {}
    for j, f in enumerate(files):
        todo = [k for k in DATED_BY_TIME_OF_DAY if k in f and _undated(f[k]).any()]
        if not todo:
            out.append(f)
            continue
        sibling = [firsts[i] for i in range(len(files)) if i != j and stems[i] == stems[j] and firsts[i] is not None]
        ref = min(sibling) if sibling else refs[j]
        g = dict(f)
        for k in todo:
            miss = _undated(f[k])
            if ref is None:
                left.setdefault(f[k].attrs.get("source_file", f"log {j}"), {})[k] = int(miss.sum())
                continue
            t = ns_from_time(_col(f[k], "time")).copy()
            t[miss] = times_from_time_of_day(_col(f[k], "time_of_day")[miss], ref)
            how = ("the first dated sentence of the log of the same recording"
                   if sibling else "the date reference given (the ENR clock)")
            if isinstance(f[k], FamilyColumns):
                v = dict(f[k].variables)
                v["time"] = (t.astype("datetime64[ns]"), v["time"][1])
                g[k] = FamilyColumns(v, f[k].line, {**f[k].attrs, "dated_from": how})
            else:
                g[k] = f[k].assign(time=(f[k]["time"].dims, t.astype("datetime64[ns]"), f[k]["time"].attrs))
                g[k].attrs["dated_from"] = how
        out.append(g)
    return out, left


def open_nmea(paths: Sequence[str | os.PathLike], *, columns: bool = False) -> list[dict]:
    """Read NMEA logs, one dict of sentence families per file (:func:`adcpkit.io.read_nmea`).

    Parameters
    ----------
    paths : sequence of str or path-like
        Plain or gzip-compressed (``.gz``) NMEA logs (VmDas N1R/N2R, UHDAS, plain); gzip logs
        are decompressed to a temporary file first. The inputs are never modified.
    columns : bool, keyword-only
        Give each family as :class:`~adcpkit.io.nmea.read.FamilyColumns` (plain arrays, no
        Dataset built: what :func:`nmea_streams` needs, faster) instead of a Dataset.

    Returns
    -------
    list of dict of str to xarray.Dataset (or FamilyColumns)
        Per file, in the order given, the families found (see :func:`adcpkit.io.read_nmea`).
    """
    reader = read_nmea_columns if columns else read_nmea
    files = []
    for p in map(Path, map(os.fspath, paths)):
        if p.suffix.lower() == ".gz":
            with tempfile.TemporaryDirectory(prefix="adcpkit_nmea_") as tmp:
                plain = Path(tmp) / p.with_suffix("").name
                with gzip.open(p, "rb") as src, open(plain, "wb") as dst:
                    shutil.copyfileobj(src, dst)
                got = {k: v if columns else v.load() for k, v in reader(plain).items()}
                for v in got.values():
                    v.attrs["source_file"] = str(p)
        else:
            got = reader(p)
        files.append(got)
    return files


def _col(fam, name: str) -> np.ndarray:
    """The values of variable (or coordinate) `name` of a family's Dataset or FamilyColumns."""
    return fam.values(name) if isinstance(fam, FamilyColumns) else fam[name].values


def _cat(parts: list):
    """One family's Datasets (or FamilyColumns) of several files as one (on ``record``, without
    ``line``)."""
    if len(parts) == 1:
        return parts[0]
    if isinstance(parts[0], FamilyColumns):
        names = [k for k in parts[0].variables if all(k in p.variables for p in parts)]
        return FamilyColumns({k: (np.concatenate([p.variables[k][0] for p in parts]), parts[0].variables[k][1])
                              for k in names}, np.zeros(0, np.int64), dict(parts[0].attrs))
    return xr.concat([p.drop_vars("line", errors="ignore") for p in parts], dim="record")


def _group_families(files: list[dict[str, xr.Dataset]]) -> dict[str, list[xr.Dataset]]:
    """Family -> its Datasets of all the files, in file order."""
    fams: dict[str, list[xr.Dataset]] = {}
    for f in files:
        for k, v in f.items():
            fams.setdefault(k, []).append(v)
    return fams


def _stream_fixes(fams: dict) -> tuple | None:
    """(time ns, unwrapped longitude, latitude, quality, HDOP) of the GGA fixes with quality >
    0, else of the valid RMC fixes (quality and HDOP NaN); None without fixes."""
    if "GGA" in fams:
        g = _cat(fams["GGA"])
        t = ns_from_time(_col(g, "time"))
        lon, lat = _col(g, "lon").astype(float), _col(g, "lat").astype(float)
        q = _col(g, "quality").astype(float)
        hd = _col(g, "hdop").astype(float)
        ok = np.isfinite(lon) & np.isfinite(lat) & (np.nan_to_num(q, nan=1.0) > 0) & ~np.isnat(_col(g, "time"))
        t, (lon, lat, q, hd) = sort_unique(t[ok], lon[ok], lat[ok], q[ok], hd[ok])
        if t.size:
            return t, unwrap_lon(lon), lat, q, hd
    elif "RMC" in fams:
        g = _cat(fams["RMC"])
        t = ns_from_time(_col(g, "time"))
        lon, lat = _col(g, "lon").astype(float), _col(g, "lat").astype(float)
        ok = np.isfinite(lon) & np.isfinite(lat) & _col(g, "status_valid") & ~np.isnat(_col(g, "time"))
        t, (lon, lat) = sort_unique(t[ok], lon[ok], lat[ok])
        if t.size:
            return t, unwrap_lon(lon), lat, np.full(t.size, np.nan), np.full(t.size, np.nan)
    return None


def _stream_hdt(files: list[dict[str, xr.Dataset]], fams: dict) -> tuple | None:
    """(time ns, gyro heading degrees) of the HDT sentences; None without any."""
    if "HDT" not in fams:
        return None
    # HDT carries no time: it is given the time of the nearest preceding timed sentence.
    h = _cat(fams["HDT"])
    hdt_time = _time_from_neighbours(files, "HDT")
    ok = hdt_time > _NAT
    hv = _col(h, "heading").astype(float)
    ok &= np.isfinite(hv)
    t, (hv,) = sort_unique(hdt_time[ok], hv[ok])
    return (t, hv % 360.0) if t.size else None


def _stream_attitude(files: list[dict[str, xr.Dataset]], fams: dict) -> dict | None:
    """The GPS-attitude stream: POS MV (QC: heading accuracy <= 0.02 degree, GAMS >= 0.5), else
    Ashtech PAT and ATT (QC: mrms <= 0.015 m, brms <= 0.2 m, no reacquisition)."""
    att = None
    if "POSMV" in fams:
        a = _cat(fams["POSMV"])
        t = ns_from_time(_col(a, "time"))
        t, (hh, acc, gams) = sort_unique(
            np.where(np.isnat(_col(a, "time")), _NAT, t),
            _col(a, "heading").astype(float), _col(a, "heading_accuracy").astype(float),
            _col(a, "gams_flag").astype(float))
        valid = np.isfinite(hh) & (acc <= 0.02) & (gams >= 0.5)
        att = {"kind": "posmv", "t": t, "heading": hh % 360.0, "valid": valid,
               "attitude_acc_heading": acc, "attitude_gams": gams}
    elif "PAT" in fams or "ATT" in fams:
        parts_t, parts = [], {"heading": [], "mrms": [], "brms": [], "reacquisition": []}
        if "PAT" in fams:
            a = _cat(fams["PAT"])
            parts_t.append(np.where(np.isnat(_col(a, "time")), _NAT, ns_from_time(_col(a, "time"))))
            for k in parts:
                parts[k].append(_col(a, k).astype(float))
        if "ATT" in fams:
            a = _cat(fams["ATT"])
            parts_t.append(_att_time(files, a))
            for k in parts:
                parts[k].append(_col(a, k).astype(float))
        t, (hh, mrms, brms, reacq) = sort_unique(
            np.concatenate(parts_t), *(np.concatenate(parts[k]) for k in parts))
        valid = np.isfinite(hh) & (mrms <= 0.015) & (brms <= 0.2) & (np.nan_to_num(reacq) == 0)
        att = {"kind": "ashtech", "t": t, "heading": hh % 360.0, "valid": valid,
               "attitude_mrms": mrms, "attitude_brms": brms, "attitude_reacq": reacq}
    return att if att is not None and att["t"].size else None


def nmea_streams(files: list[dict[str, xr.Dataset]], *,
                 date_references: Sequence[int | None] | None = None) -> dict:
    """Fixes, gyro (HDT), attitude and ``$PADCP`` streams of NMEA logs, as plain arrays.

    Parameters
    ----------
    files : list of dict of str to xarray.Dataset (or FamilyColumns)
        The families of each log (:func:`open_nmea`, with or without ``columns``: the same
        streams).
    date_references : sequence of int or None, keyword-only
        Per log, a UTC time (int64 ns since 1970) near its start, or None: dates the time-of-day
        sentences of a log that has no date of its own and no dated log of the same recording
        in `files` (module docstring).

    Returns
    -------
    dict
        Only the streams present, each sorted by time with duplicate times dropped:
        ``"fix"``: (time ns, unwrapped longitude, latitude (degrees), GGA quality, HDOP) from
        GGA, else RMC; ``"hdt"``: (time ns, gyro heading degrees), each HDT timed by the nearest
        preceding timed sentence; ``"attitude"``: dict with ``kind`` ("posmv" or "ashtech"),
        ``t`` (ns), ``heading`` (degrees), ``valid`` (the UHDAS QC verdict) and the QC fields;
        ``"padcp"``: (ensemble number, PC clock minus UTC in s); ``"undated"``: {log: {family:
        count}} of the time-of-day sentences that nothing could date (not used).
    """
    files, undated = _date_the_undated(files, date_references)
    fams = _group_families(files)
    out: dict = {}
    fix = _stream_fixes(fams)
    if fix is not None:
        out["fix"] = fix
    hdt = _stream_hdt(files, fams)
    if hdt is not None:
        out["hdt"] = hdt
    att = _stream_attitude(files, fams)
    if att is not None:
        out["attitude"] = att
    if "PADCP" in fams:
        p = _cat(fams["PADCP"])
        out["padcp"] = (_col(p, "ensemble_number").astype(np.int64),
                        _col(p, "pc_clock_offset").astype(float))
    if undated:
        out["undated"] = undated
    return out


def _time_from_neighbours(files: list[dict[str, xr.Dataset]], family: str) -> np.ndarray:
    """Time (ns) of the nearest preceding timed sentence in the same file for each sentence of
    `family` (HDT and ATT carry no UTC time of day); the following one when none precedes."""
    nat = _NAT
    out = []
    for f in files:
        if family not in f:
            continue
        lines = _col(f[family], "line")
        ref_l, ref_t = [], []
        for name in ("GGA", "RMC", "ZDA", "POSMV", "PAT", "PADCP"):
            if name in f and "time" in f[name]:
                tt = _col(f[name], "time")
                good = ~np.isnat(tt)
                ref_l.append(_col(f[name], "line")[good])
                ref_t.append(ns_from_time(tt[good]))
        if not ref_l or not sum(r.size for r in ref_l):
            out.append(np.full(lines.size, nat, np.int64))
            continue
        rl = np.concatenate(ref_l)
        rt = np.concatenate(ref_t)
        o = np.argsort(rl, kind="stable")
        rl, rt = rl[o], rt[o]
        i = np.searchsorted(rl, lines, side="right") - 1
        out.append(rt[np.maximum(i, 0)])
    return np.concatenate(out) if out else np.zeros(0, np.int64)


_LEAP = [(np.datetime64(d, "ns"), s) for d, s in (
    ("1981-07-01", 1), ("1982-07-01", 2), ("1983-07-01", 3), ("1985-07-01", 4), ("1988-01-01", 5),
    ("1990-01-01", 6), ("1991-01-01", 7), ("1992-07-01", 8), ("1993-07-01", 9), ("1994-07-01", 10),
    ("1996-01-01", 11), ("1997-07-01", 12), ("1999-01-01", 13), ("2006-01-01", 14),
    ("2009-01-01", 15), ("2012-07-01", 16), ("2015-07-01", 17), ("2017-01-01", 18))]


def _gps_minus_utc(t: np.ndarray) -> np.ndarray:
    out = np.zeros(t.size)
    for d, s in _LEAP:
        out[t >= d] = s
    return out


def _att_time(files, att: xr.Dataset) -> np.ndarray:
    """UTC (ns) of Ashtech ``$PASHR,ATT`` (GPS seconds of week) from neighbouring dated sentences."""
    ref = _time_from_neighbours(files, "ATT")
    nat = _NAT
    ok = ref > nat
    sow = _col(att, "seconds_of_week").astype(float)
    ok &= np.isfinite(sow)
    out = np.full(sow.size, nat, np.int64)
    if not ok.any():
        return out
    reft = ref[ok].astype("datetime64[ns]")
    gps_epoch = np.datetime64("1980-01-06", "ns")
    leap = _gps_minus_utc(reft)
    ref_gps = (reft - gps_epoch).astype(np.int64) / 1e9 + leap
    week_start = np.floor(ref_gps / 604800.0) * 604800.0
    tg = week_start + sow[ok]
    tg = np.where(tg - ref_gps > 302400, tg - 604800, np.where(tg - ref_gps < -302400, tg + 604800, tg))
    out[ok] = ns_from_time(gps_epoch) + np.rint((tg - leap) * 1e9).astype(np.int64)
    return out
