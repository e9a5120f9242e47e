"""TRDI VmDas files (STA, LTA, ENX, ENS, ENR with N1R/N2R NMEA logs) to the cruise Dataset.

Entry point: :func:`read_vmdas`; errors :class:`VmDasError`.

What the reader does, and why
-----------------------------
**Velocities and signs.** VmDas earth-coordinate water velocities (STA, LTA, ENX, ENS) are the
velocity of the water relative to the instrument, i.e. relative to the ship, rotated to earth
with the heading VmDas used (the gyro, from its NMEA heading port, plus the transducer alignment
EA): exactly the data model's ``u``, ``v`` (method notes pitfall 4: ``S`` is water relative to
the ship; the ship relative to the water is ``−S``). They are taken as recorded (mm/s → m/s).
Beam-coordinate data (ENR) are rotated with :func:`adcpkit.io.transform.earth_from_beam`, using
the gyro heading interpolated from the NMEA ``HDT`` sentences when a log is given, else the
heading in the variable leader, plus the EA alignment of the fixed leader (or `alignment`).
RDI bottom track is the velocity of the **bottom relative to the instrument**; the ship's
velocity over ground is its negative, so ``bt_u = −BT_east``, ``bt_v = −BT_north``. ``bt_depth``
is the mean of the beam ranges (at least three beams; RDI ranges are vertical), below the
transducer.

**Clocks.** A VmDas file holds two clocks in the variable leader: the RTC field, which VmDas
overwrites with the PC clock, and the instrument's own Y2K clock; neither is UTC. The navigation
block (``0x2000``) gives the PC clock's offset from UTC (``PC − UTC``), so the UTC time of the
record is ``PC time − offset`` (a PC clock at UTC−7 h has offset −25200 s). Where the block has no
valid offset (flag bit 10), the offset of the ``$PADCP`` tag with the same ensemble number in an
N1R/N2R log is used, then `pc_clock_offset`, and finally the PC clock is taken as UTC with a
:class:`~adcpkit.exceptions.CruiseQualityWarning`.

**Ensemble start and end (method notes pitfall 5).** The data model stamps ``time`` at the
**end** of each ensemble. VmDas does not document where it stamps an STA/LTA average, so the
reader decides from the data: the navigation block of an averaged ensemble holds the first and
the last fix of the averaging interval, and the record's UTC time lies next to one of them. With
``stamp="auto"`` (default) a file whose median record spacing is at least 10 s (an average) is
taken as stamped at the start when its UTC times are, in the median, nearer the first-fix times
than the last-fix times, else at the end. Single-ping files (ENR, ENS, ENX: spacing of seconds)
are stamped at the ping, which is the end of a one-ping "ensemble". The other end of each
ensemble is then taken from the neighbouring record when the averages are contiguous (spacing up
to 1.5 averaging intervals: VmDas averages back to back), otherwise from the navigation block's
first (or last) fix time when it lies within 1.5 intervals, otherwise one averaging interval
away. The averaging interval is `ensemble_seconds`, default the median record spacing. The choice
is recorded in the ``time_stamp_rule`` attribute.

**Positions.** ``lon``, ``lat`` are the navigation block's last fix (at the ensemble end, or the
closest fix before it) and ``lon_start``, ``lat_start`` its first fix, masked where the block
says the position is not valid. Without a navigation block (ENR) positions are interpolated from
the GGA fixes of the NMEA log to ``time`` and ``time_start``. Longitudes are unwrapped across the
dateline.

**NMEA logs.** GGA fixes (quality > 0) go on ``fix_time`` (``fix_lon``, ``fix_lat``,
``fix_quality``, ``fix_hdop``). Attitude sentences go on ``attitude_time``: POS MV ``$PASHR``
(``attitude_heading``, ``attitude_acc_heading``, ``attitude_gams``), Ashtech ``PAT`` or
``$PASHR,ATT`` (``attitude_heading``, ``attitude_mrms``, ``attitude_brms``, ``attitude_reacq``);
``attitude_gyro_heading`` is the ``HDT`` gyro heading interpolated (circularly) to those times.
A log with HDT but no attitude sentence gives ``attitude_gyro_heading`` alone. When an attitude
stream is present ``heading_attitude`` is the circular mean of the QC-passing samples inside each
ensemble (POS MV: heading accuracy <= 0.02 degree and GAMS >= 0.5; Ashtech: mrms <= 0.015 m,
brms <= 0.2 m, no reacquisition), NaN where fewer than `attitude_min_fraction` of the samples
expected at the stream's median rate pass. NMEA files may be gzip-compressed (``.gz``).
A log without dates of its own (an N1R with GGA but no ZDA or ``$PADCP``) is dated from its
partner log of the same recording, else from the PD0 file of the same name (its UTC, or PC
clock), else from the middle of a set shorter than 12 h; what nothing dates is dropped with a
warning naming the log and the count (:mod:`adcpkit.io.nmea.streams`).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.core.interp import interp_circular_deg, interp_linear
from adcpkit.core.schema import cf_attrs as _attrs
from adcpkit.core.timeutil import ns_from_time
from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.io.assemble import (
    ProfileOptions,
    VmDasError,
    assemble_profile,
    attrs_from_instrument,
    cell_geometry,
    coords_from_times,
    finish_cruise,
    instrument_name,
    unwrap_lon,
    variables_from_fixes,
    variables_from_positions,
    yearbase_from_times,
)
from adcpkit.io.nmea.streams import log_stem, nmea_streams, open_nmea
from adcpkit.io.pd0 import PD0ProfileError, read_pd0_profiles

__all__ = ["VmDasError", "read_vmdas", "instrument_name", "classify_files", "open_nmea",
           "navigation_clock_offset", "undated_message", "log_stem",
           "nmea_streams", "unwrap_lon"]

_PD0_EXT = {".sta", ".lta", ".enx", ".ens", ".enr", ".pd0", ".000"}
_NMEA_EXT = {".n1r", ".n2r", ".nmea", ".nms", ".txt", ".log", ".gps"}
_AVERAGED_MIN_S = 10.0
_NS = 1_000_000_000
_NAT = np.iinfo(np.int64).min


# ---------------------------------------------------------------------------------------------
# the PD0 files


def classify_files(paths) -> tuple[list[Path], list[Path]]:
    """Split paths into PD0 files and NMEA logs: by extension (``.ENR``, ``.ENS``, ``.ENX``,
    ``.STA``, ``.LTA``, ``.PD0``, ``.000`` against ``.N1R``, ``.N2R``, ``.NMEA``, ``.gz`` ...),
    else by the first two bytes (``7F 7F``: PD0).

    Parameters
    ----------
    paths : iterable of str or path-like
        Files.

    Returns
    -------
    (list of pathlib.Path, list of pathlib.Path)
        The PD0 files and the logs, each in the order given.

    Raises
    ------
    FileNotFoundError
        A path is not a file.
    """
    pd0, nmea = [], []
    for p in paths:
        p = Path(os.fspath(p))
        if not p.is_file():
            raise FileNotFoundError(f"no file at {p}")
        ext = p.suffix.lower()
        base_ext = p.with_suffix("").suffix.lower() if ext == ".gz" else ext
        if ext == ".gz" or base_ext in _NMEA_EXT:
            nmea.append(p)
        elif ext in _PD0_EXT:
            pd0.append(p)
        else:
            with open(p, "rb") as fh:
                head = fh.read(2)
            if head == b"\x7f\x7f":
                pd0.append(p)
            else:
                nmea.append(p)
    return pd0, nmea


def _select_profile(path: Path, ping: str | None) -> xr.Dataset:
    """The profile of `path` to read: Ocean Surveyor NB/BB by `ping` (default broadband, with a
    warning), and of a reconfigured file the longest (with a warning naming what differs)."""
    profiles = read_pd0_profiles(path)
    if len(profiles) == 1:
        only = profiles[0]
        if ping is not None and not instrument_name(only.attrs).endswith(ping) \
                and instrument_name(only.attrs)[:2] in ("os", "pn"):
            raise PD0ProfileError(f"{path} has no {ping!r} profile (found "
                                  f"{instrument_name(only.attrs)})")
        return only
    names = {k: instrument_name(ds.attrs) for k, ds in profiles.items()}
    desc = profiles[0].attrs.get("profile_description", "")
    kinds = {nm[-2:] for nm in names.values() if nm[:2] in ("os", "pn")}
    chosen = list(profiles)
    if ping is not None:
        chosen = [k for k in chosen if names[k].endswith(ping)]
        if not chosen:
            raise PD0ProfileError(f"{path} has no {ping!r} profile (found "
                                  f"{sorted(set(names.values()))}; {desc})")
    elif len(kinds) > 1:
        chosen = [k for k in chosen if names[k].endswith("bb")]
        warnings.warn(f"{path} holds narrowband and broadband Ocean Surveyor pings ({desc}); "
                      "reading broadband: pass ping='nb' for the narrowband profile",
                      CruiseQualityWarning, stacklevel=3)
    if len(chosen) > 1:
        best = max(chosen, key=lambda k: profiles[k].sizes["time"])
        warnings.warn(f"{path} was reconfigured mid-file ({desc}); reading profile {best}, the "
                      f"longest of {chosen} ({profiles[best].sizes['time']} ensembles); use "
                      "read_pd0_profiles for the others", CruiseQualityWarning, stacklevel=3)
        chosen = [best]
    return profiles[chosen[0]]


# (the bin-1 distance is not among them: it moves by a centimetre with the sound speed)
_CONFIG_KEYS = ("n_cells", "cell_size", "n_beams", "coordinate_system", "frequency",
                "beam_angle", "profiling_mode")


def _concat_pd0(dss: list[xr.Dataset]) -> xr.Dataset:
    """The profiles of several files as one, on the variables they all have (error when their
    configurations differ)."""
    if len(dss) == 1:
        return dss[0]
    ref = dss[0].attrs
    adaptive = any("distance" in d for d in dss)  # cell size per ensemble: not a configuration
    for ds in dss[1:]:
        diff = [k for k in _CONFIG_KEYS if ds.attrs.get(k) != ref.get(k) and not (adaptive and k == "cell_size")]
        if diff:
            raise VmDasError(
                f"{ds.attrs.get('source_file')} differs from {ref.get('source_file')} in "
                f"{', '.join(f'{k} ({ds.attrs.get(k)!r} vs {ref.get(k)!r})' for k in diff)}; read "
                "files of one configuration together")
    common = set.intersection(*(set(d.data_vars) for d in dss))
    parts = [d[sorted(common)] for d in dss]
    out = xr.concat(parts, dim="time", data_vars="minimal", coords="minimal", compat="override",
                    join="override", combine_attrs="override")
    out.attrs = dict(ref)
    out.attrs["source_file"] = ", ".join(str(d.attrs.get("source_file")) for d in dss)
    return out


# ---------------------------------------------------------------------------------------------
# clock and ensemble times


def navigation_clock_offset(raw: xr.Dataset) -> np.ndarray:
    """Per-ensemble "PC clock − UTC" offset from the VmDas navigation block, s; NaN where the
    block is absent or flags it invalid (``nav_pc_clock_offset``, ``nav_clock_offset_valid``)."""
    if "nav_pc_clock_offset" not in raw:
        return np.full(raw.sizes.get("time", 0), np.nan)
    off = raw["nav_pc_clock_offset"].values.astype(float)
    valid = raw["nav_clock_offset_valid"].values if "nav_clock_offset_valid" in raw else np.isfinite(off)
    return np.where(valid, off, np.nan)


def _find_utc_offset(raw: xr.Dataset, streams: dict, pc_clock_offset: float | None) -> tuple[np.ndarray, list[str]]:
    """PC clock − UTC of each record, s: the navigation block, else the ``$PADCP`` tag of the
    same ensemble, else `pc_clock_offset`, else interpolated between known offsets, else 0 (the
    PC clock taken as UTC, with a warning); and the sources used."""
    n = raw.sizes["time"]
    offset = navigation_clock_offset(raw)
    how_offset = []
    if np.isfinite(offset).any():
        how_offset.append("navigation block")
    if np.isnan(offset).any() and "padcp" in streams:
        ens_no, poff = streams["padcp"]
        good = np.isfinite(poff)
        lut = dict(zip(ens_no[good].tolist(), poff[good].tolist()))
        fill = np.array([lut.get(int(e), np.nan) for e in raw["ensemble_number"].values])
        took = np.isnan(offset) & np.isfinite(fill)
        if took.any():
            offset = np.where(took, fill, offset)
            how_offset.append("$PADCP tags")
    if np.isnan(offset).any() and pc_clock_offset is not None:
        offset = np.where(np.isnan(offset), float(pc_clock_offset), offset)
        how_offset.append("pc_clock_offset argument")
    if np.isnan(offset).any():
        known = np.isfinite(offset)
        if known.any():
            offset = np.where(known, offset, np.interp(np.arange(n), np.flatnonzero(known), offset[known]))
            how_offset.append("interpolated between known offsets")
        else:
            warnings.warn(f"{raw.attrs.get('source_file')}: no PC clock offset from UTC (no valid "
                          "navigation-block offset, no $PADCP tags, no pc_clock_offset); the PC "
                          "clock is taken as UTC", CruiseQualityWarning, stacklevel=3)
            offset = np.zeros(n)
            how_offset.append("none known: PC clock taken as UTC")
    return offset, how_offset


def _sort_by_utc(raw: xr.Dataset, offset: np.ndarray) -> tuple[xr.Dataset, np.ndarray, np.ndarray]:
    """The records sorted by UTC (PC time minus `offset`), those without a PC clock time and
    repeated times dropped (with warnings); with their UTC times (ns) and offsets."""
    if "rtc_time" in raw:
        pc = raw["rtc_time"].values.astype("datetime64[ns]")
    else:
        pc = raw["time"].values.astype("datetime64[ns]")
    utc = ns_from_time(pc) - np.rint(offset * 1e9).astype(np.int64)
    bad_t = np.isnat(pc)
    if bad_t.any():
        warnings.warn(f"{int(bad_t.sum())} ensembles without a valid PC clock time dropped",
                      CruiseQualityWarning, stacklevel=3)
    order = np.argsort(np.where(bad_t, np.iinfo(np.int64).max, utc), kind="stable")
    order = order[~bad_t[order]]
    dup = np.zeros(order.size, bool)
    dup[1:] = utc[order][1:] == utc[order][:-1]
    if dup.any():
        warnings.warn(f"{int(dup.sum())} ensembles with duplicate times dropped (overlapping files?)",
                      CruiseQualityWarning, stacklevel=3)
    order = order[~dup]
    return raw.isel(time=order), utc[order], offset[order]


def _fix_times_from_navigation(raw: xr.Dataset) -> tuple[np.ndarray | None, np.ndarray | None]:
    """First and last fix times (ns; the int64 minimum where invalid) of the navigation block;
    None without any valid one."""
    if "nav_time_last" not in raw:
        return None, None
    tl = raw["nav_time_last"].values.astype("datetime64[ns]")
    tf = raw["nav_time_first"].values.astype("datetime64[ns]")
    okf = ~np.isnat(tf) & ~np.isnat(tl)
    if "nav_datetime_valid" in raw:
        okf &= raw["nav_datetime_valid"].values
    if not okf.any():
        return None, None
    return np.where(okf, ns_from_time(tf), _NAT), np.where(okf, ns_from_time(tl), _NAT)


def _decide_stamp(utc: np.ndarray, nav_first: np.ndarray | None, nav_last: np.ndarray | None,
                stamp: str, averaged: bool, spacing: float) -> tuple[str, str]:
    """Where the records are stamped ("start" or "end") and the rule that says so."""
    if stamp != "auto":
        return stamp, f"given: records stamped at the ensemble {stamp}"
    if averaged and nav_first is not None:
        ok = nav_first > _NAT
        d_first = np.median(np.abs(utc[ok] - nav_first[ok]))
        d_last = np.median(np.abs(utc[ok] - nav_last[ok]))
        kind = "start" if d_first < d_last else "end"
        return kind, (f"auto: averaged records stamped at the ensemble {kind} (median |UTC - first "
                      f"fix| {d_first / 1e9:.1f} s, |UTC - last fix| {d_last / 1e9:.1f} s)")
    if averaged:
        return "end", "auto: averaged records without navigation block; taken as stamped at the end"
    return "end", f"auto: single-ping records (spacing {spacing:.2f} s) stamped at the ping (end)"


def _edges(stamp_ns: np.ndarray, kind: str, ens_s: float, nav_first_ns: np.ndarray | None,
           nav_last_ns: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(time_start, time) in ns from record stamps at the ensemble `kind` ("start" or "end")."""
    n = stamp_ns.size
    step = ens_s * _NS
    tol = 1.5 * step
    if kind == "end":
        end = stamp_ns.copy()
        start = end - int(round(step))
        if n > 1:
            prev = end[:-1]
            d = end[1:] - prev
            contiguous = (d > 0) & (d <= tol)
            start[1:] = np.where(contiguous, prev, start[1:])
        else:
            contiguous = np.zeros(0, bool)
        if nav_first_ns is not None:
            nf = nav_first_ns
            usable = (nf > end - tol) & (nf < end)
            lone = np.ones(n, bool)
            lone[1:] = ~contiguous
            start = np.where(lone & usable, nf, start)
    else:
        start = stamp_ns.copy()
        end = start + int(round(step))
        if n > 1:
            nxt = start[1:]
            d = nxt - start[:-1]
            contiguous = (d > 0) & (d <= tol)
            end[:-1] = np.where(contiguous, nxt, end[:-1])
        else:
            contiguous = np.zeros(0, bool)
        if nav_last_ns is not None:
            nl = nav_last_ns
            usable = (nl < start + tol) & (nl > start)
            lone = np.ones(n, bool)
            lone[:-1] = ~contiguous
            end = np.where(lone & usable, nl, end)
    return start, end


def _find_ensemble_edges(raw: xr.Dataset, utc: np.ndarray, exts: set, stamp: str,
                    ensemble_seconds: float | None) -> tuple[np.ndarray, np.ndarray, str]:
    """(time_start, time) of each record in ns UTC, and the ``time_stamp_rule`` text."""
    n = raw.sizes["time"]
    nav_first, nav_last = _fix_times_from_navigation(raw)
    spacing = float(np.median(np.diff(utc)) / 1e9) if n > 1 else float(ensemble_seconds or 1.0)
    ens_s = float(ensemble_seconds) if ensemble_seconds is not None else spacing
    averaged = spacing >= _AVERAGED_MIN_S or bool(exts & {".STA", ".LTA"})
    kind, rule = _decide_stamp(utc, nav_first, nav_last, stamp, averaged, spacing)
    nf = None if nav_first is None else np.where(nav_first > _NAT, nav_first, 0)
    nl = None if nav_last is None else np.where(nav_last > _NAT, nav_last, 0)
    start_ns, end_ns = _edges(utc, kind, ens_s, nf, nl)
    rule += (f"; other end from the neighbouring record when contiguous (spacing <= 1.5 x "
             f"{ens_s:g} s), else the navigation block fix time, else {ens_s:g} s away")
    return start_ns, end_ns, rule


# ---------------------------------------------------------------------------------------------
# logs without dates


def _log_date_references(nmea_paths: list[Path], dss: list[xr.Dataset]) -> list[int | None]:
    """A UTC reference (ns) near the start of each log, for a log that cannot date its own
    time-of-day sentences (:func:`adcpkit.io.nmea.streams.nmea_streams`): the first record of
    the PD0 file of the same recording (its PC clock minus the navigation block's PC − UTC
    offset where it has one), else the middle of the PD0 records when they span less than 12 h,
    else None."""
    firsts = {}
    allt = []
    for ds in dss:
        pc = (ds["rtc_time"] if "rtc_time" in ds else ds["time"]).values.astype("datetime64[ns]")
        off = navigation_clock_offset(ds)
        ok = ~np.isnat(pc)
        if not ok.any():
            continue
        t = ns_from_time(pc[ok]) - np.rint(np.nan_to_num(off[ok]) * 1e9).astype(np.int64)
        allt.append(t)
        firsts[log_stem(ds.attrs.get("source_file", ""))] = int(np.median(t[:16]))
    mid = None
    if allt:
        t = np.concatenate(allt)
        lo, hi = np.percentile(t, [1, 99])  # a few damaged clocks do not widen the span
        if hi - lo < 12 * 3600 * _NS:
            mid = int((lo + hi) // 2)
    return [firsts.get(log_stem(p), mid) for p in nmea_paths]


def undated_message(undated: dict) -> str:
    """The warning text for the time-of-day sentences that no date could be found for
    (``nmea_streams(...)["undated"]``)."""
    parts = [f"{Path(log).name}: {n} {fam}" for log, fams in undated.items() for fam, n in fams.items()]
    return (f"{'; '.join(parts)} sentence(s) have a time of day but no date: the log has no ZDA, "
            "RMC or $PADCP line, no dated log of the same recording (its .N1R/.N2R partner) was "
            "given, and no PD0 file of the same name dates it; they are not used (give the "
            "partner log, or the date with read_nmea(date=...))")


def _warn_undated(streams: dict) -> None:
    if streams.get("undated"):
        warnings.warn(undated_message(streams["undated"]), CruiseQualityWarning, stacklevel=4)


# ---------------------------------------------------------------------------------------------
# heading and positions


def _choose_heading(raw: xr.Dataset, streams: dict, utc: np.ndarray, heading_source: str) -> tuple[np.ndarray, str]:
    """The heading of the records (the variable leader, or the HDT gyro interpolated to the
    records; see `heading_source` of :func:`read_vmdas`) and its description."""
    cs = raw.attrs.get("coordinate_system")
    n = raw.sizes["time"]
    hdg_leader = raw["heading"].values.astype(float)
    use_hdt = heading_source == "hdt" or (heading_source == "auto" and cs != "earth" and "hdt" in streams)
    if use_hdt:
        if "hdt" not in streams:
            raise VmDasError("heading_source='hdt' but no HDT sentences in the NMEA logs given")
        th, hv = streams["hdt"]
        hdg = interp_circular_deg(utc, th, hv, max_gap_s=5.0, outside_s=5.0)
        miss = ~np.isfinite(hdg)
        if miss.any():
            warnings.warn(f"{int(miss.sum())} records have no HDT heading within 5 s; the variable "
                          "leader heading is used there", CruiseQualityWarning, stacklevel=3)
            hdg[miss] = hdg_leader[miss]
        return hdg, "NMEA HDT gyro interpolated to the record times"
    if cs != "earth" and n and np.all(hdg_leader == 0):
        warnings.warn(f"{raw.attrs.get('source_file')}: the variable-leader heading is 0 in "
                      "every ensemble (no heading input to the ADCP) and no HDT sentences were "
                      "given; the beam velocities are rotated to earth with heading 0: give "
                      "the .N1R/.N2R logs", CruiseQualityWarning, stacklevel=3)
    return hdg_leader, "variable leader heading (the heading VmDas recorded)"


def _positions_from_navigation(raw: xr.Dataset) -> dict:
    """Last fix (lon, lat) and first fix (lon_start, lat_start) of the navigation block, NaN
    where the block says the position is not valid or it is (0, 0); longitudes unwrapped."""
    n = raw.sizes["time"]
    okp = np.ones(n, bool)
    if "nav_position_valid" in raw:
        okp &= raw["nav_position_valid"].values
    pos = {}
    for name, src in (("lon", "nav_lon_last"), ("lat", "nav_lat_last"),
                      ("lon_start", "nav_lon_first"), ("lat_start", "nav_lat_first")):
        pos[name] = np.where(okp, raw[src].values.astype(float), np.nan)
    zero = (pos["lon"] == 0) & (pos["lat"] == 0)
    pos["lon"][zero] = pos["lat"][zero] = np.nan
    zero = (pos["lon_start"] == 0) & (pos["lat_start"] == 0)
    pos["lon_start"][zero] = pos["lat_start"][zero] = np.nan
    both = np.concatenate([pos["lon_start"][:, None], pos["lon"][:, None]], axis=1).ravel()
    both = unwrap_lon(both).reshape(n, 2)
    pos["lon_start"], pos["lon"] = both[:, 0], both[:, 1]
    return pos


def _find_positions(raw: xr.Dataset, streams: dict, start_ns: np.ndarray, end_ns: np.ndarray,
                     max_fix_gap_s: float, pd0_paths: list[Path]) -> tuple[dict, str]:
    """Positions at the ensemble ends and starts (the navigation block, else the GGA fixes of
    the logs interpolated, else NaN with a warning) and their description."""
    n = raw.sizes["time"]
    if "nav_lat_last" in raw and np.isfinite(raw["nav_lat_last"].values).any():
        return _positions_from_navigation(raw), ("navigation block: last fix (lon, lat) and first fix "
                                            "(lon_start, lat_start) of each ensemble")
    if "fix" in streams:
        t, lon, lat, _, _ = streams["fix"]
        lo, la = interp_linear(end_ns, t, lon, lat, max_gap_s=max_fix_gap_s, outside_s=max_fix_gap_s)
        los, las = interp_linear(start_ns, t, lon, lat, max_gap_s=max_fix_gap_s, outside_s=max_fix_gap_s)
        return {"lon": lo, "lat": la, "lon_start": los, "lat_start": las}, \
            "NMEA GGA fixes interpolated to time and time_start"
    n_undated = sum(f.get("GGA", 0) for f in streams.get("undated", {}).values())
    why = (f"the NMEA logs' {n_undated} GGA fixes have no date (see the warning naming them)" if n_undated
           else "no GGA/RMC fixes in the NMEA logs given (an ENR needs its .N1R/.N2R logs)")
    warnings.warn(f"{', '.join(str(p) for p in pd0_paths)}: no navigation block and {why}; the cruise "
                  "has no positions (lon, lat are NaN)", CruiseQualityWarning, stacklevel=3)
    return {k: np.full(n, np.nan) for k in ("lon", "lat", "lon_start", "lat_start")}, "none"


# ---------------------------------------------------------------------------------------------
# the NMEA streams as variables


def _heading_attitude(att: dict, start_ns: np.ndarray, end_ns: np.ndarray,
                      min_fraction: float) -> np.ndarray:
    """Circular mean of the QC-passing attitude headings in each ensemble (start, end]; NaN
    where fewer than `min_fraction` of the samples expected at the stream's median rate pass."""
    t = att["t"]
    n = end_ns.size
    mean = np.full(n, np.nan)
    if t.size < 2:
        return mean
    dt = np.median(np.diff(t)) / 1e9
    k = np.searchsorted(end_ns, t, side="left")
    inside = (k < n) & (t > start_ns[np.minimum(k, n - 1)])
    sel = att["valid"] & inside
    z = np.exp(1j * np.deg2rad(att["heading"][sel]))
    cnt = np.bincount(k[sel], minlength=n)
    sre = np.bincount(k[sel], weights=z.real, minlength=n)
    sim = np.bincount(k[sel], weights=z.imag, minlength=n)
    expected = (end_ns - start_ns) / 1e9 / dt
    with np.errstate(invalid="ignore"):
        mean = np.rad2deg(np.arctan2(sim, sre)) % 360.0
    mean[(cnt == 0) | (cnt < min_fraction * expected)] = np.nan
    return mean


def _variables_from_streams(streams: dict, start_ns, end_ns, min_fraction: float) -> tuple[dict, dict]:
    """Data variables and coordinates for fixes and attitude streams."""
    data, coords = {}, {}
    if "fix" in streams:
        data, coords = variables_from_fixes(*streams["fix"])
    att = streams.get("attitude")
    if att is not None:
        t = att["t"]
        coords["attitude_time"] = ("attitude_time", t.astype("datetime64[ns]"),
                                   _attrs(None, "time of heading sample (UTC)", "time"))
        data["attitude_heading"] = ("attitude_time", att["heading"], _attrs(
            "degree", "GPS-attitude heading sample, clockwise from true north", "platform_orientation"))
        if "hdt" in streams:
            th, hv = streams["hdt"]
            gyro = interp_circular_deg(t, th, hv, max_gap_s=5.0, outside_s=5.0)
            data["attitude_gyro_heading"] = ("attitude_time", gyro, _attrs(
                "degree", "gyro heading (NMEA HDT) at the attitude sample time, clockwise from true north",
                "platform_orientation"))
        names = {"attitude_acc_heading": ("degree", "POSMV heading accuracy"),
                 "attitude_gams": ("1", "POSMV GAMS status flag (1 = solution ok)"),
                 "attitude_mrms": ("m", "Ashtech phase measurement rms error"),
                 "attitude_brms": ("m", "Ashtech baseline rms error"),
                 "attitude_reacq": ("1", "Ashtech reacquisition flag (1 = reset)")}
        for k, (u, ln) in names.items():
            if k in att:
                data[k] = ("attitude_time", att[k], _attrs(u, ln))
        data["heading_attitude"] = ("time", _heading_attitude(att, start_ns, end_ns, min_fraction), _attrs(
            "degree", "GPS-attitude heading, ensemble circular mean, clockwise from true north",
            "platform_orientation",
            comment=f"circular mean of QC-passing {att['kind']} samples in (time_start, time]; "
                    f"NaN where fewer than {min_fraction:.0%} of the expected samples pass"))
    elif "hdt" in streams:
        th, hv = streams["hdt"]
        coords["attitude_time"] = ("attitude_time", th.astype("datetime64[ns]"),
                                   _attrs(None, "time of heading sample (UTC)", "time"))
        data["attitude_gyro_heading"] = ("attitude_time", hv, _attrs(
            "degree", "gyro heading (NMEA HDT), clockwise from true north", "platform_orientation"))
    return data, coords


# ---------------------------------------------------------------------------------------------
# the reader


def read_vmdas(*paths: str | os.PathLike, ping: Literal["nb", "bb"] | None = None,
               stamp: Literal["auto", "start", "end"] = "auto",
               ensemble_seconds: float | None = None,
               transducer_depth: float | None = None, alignment: float | None = None,
               pc_clock_offset: float | None = None, heading_source: Literal["auto", "leader", "hdt"] = "auto",
               use_tilts: bool = True, attitude_min_fraction: float = 0.5,
               max_fix_gap_s: float = 360.0, cruise_id: str | None = None,
               instrument: str | None = None) -> xr.Dataset:
    """Read VmDas PD0 files (STA, LTA, ENX, ENS or ENR) and their NMEA logs into a cruise Dataset.

    Parameters
    ----------
    *paths : str or path-like
        One or more PD0 files of one configuration (read in the order given, then sorted by
        time) and optionally NMEA logs (``.N1R``, ``.N2R``, plain NMEA; ``.gz`` allowed). Kind is
        decided by extension, else by the first bytes (``7F 7F``: PD0). Never modified.
    ping : {"nb", "bb"}, optional, keyword-only
        Ping type of an Ocean Surveyor file holding narrowband and broadband pings (default:
        broadband, with a warning). A file reconfigured mid-file is read as its longest
        profile, with a warning naming what changed.
    stamp : {"auto", "start", "end"}, keyword-only
        Where the records are stamped within their ensemble (see the module docstring): decided
        from the navigation block by default.
    ensemble_seconds : float, optional, keyword-only
        Averaging interval, s (default: the median record spacing).
    transducer_depth : float, optional, keyword-only
        Transducer depth below the surface, m, added to the cell distances to make ``depth``
        (default: the median of the variable leader's transducer depth).
    alignment : float, optional, keyword-only
        Transducer alignment, degrees clockwise, used when rotating beam or instrument
        coordinates (default: the file's EA) or ship coordinates (default 0) to earth; ignored
        for earth-coordinate files (VmDas has applied its own).
    pc_clock_offset : float, optional, keyword-only
        PC clock offset from UTC, s (PC − UTC), used where neither the navigation block nor a
        ``$PADCP`` tag gives one; with neither the PC clock is taken as UTC and a warning given.
    heading_source : {"auto", "leader", "hdt"}, keyword-only
        Heading of ``heading`` and of the beam-to-earth rotation: the variable leader (what VmDas
        recorded) or the NMEA HDT gyro interpolated to the records. "auto" uses the leader for
        earth-coordinate files and HDT (when present) for beam-coordinate files.
    use_tilts : bool, keyword-only
        Use pitch and roll in the beam-to-earth rotation (default True).
    attitude_min_fraction : float, keyword-only
        Fraction of the expected attitude samples (0-1) that must pass QC for
        ``heading_attitude`` (default 0.5).
    max_fix_gap_s : float, keyword-only
        Longest fix gap, s, across which positions are interpolated when the PD0 files have no
        navigation block (default 360).
    cruise_id : str, optional, keyword-only
        Cruise name (default: the first PD0 file's name without extension).
    instrument : str, optional, keyword-only
        Sonar name as CODAS spells it (default: from the fixed leader, e.g. ``wh300``,
        ``os75nb``).

    Returns
    -------
    xarray.Dataset
        A cruise Dataset (docs/data-model.md) that passes :func:`adcpkit.check_cruise`: ``u``,
        ``v`` (m/s, water relative to the ship, earth coordinates), ``pg`` (percent),
        ``heading`` (degrees), ``bt_u``, ``bt_v`` (m/s, ship over ground) and ``bt_depth`` (m)
        when the files have bottom track, ``time`` (ensemble end, UTC), ``time_start``,
        ``lon``, ``lat``, ``lon_start``, ``lat_start`` (degrees), ``depth`` (m; on (time,
        depth_cell) when the cells adapt from ensemble to ensemble), and from NMEA
        logs the fixes on ``fix_time`` and the attitude streams on ``attitude_time`` with
        ``heading_attitude``. Attributes ``yearbase``, ``instrument``, ``ensemble_seconds`` (s),
        ``cruise_id``, ``source``, ``history``, ``time_stamp_rule``, ``pc_clock_offset_s``,
        ``transducer_depth_m``, ``heading_source``, ``transform``, and the PD0 report counts.

    Raises
    ------
    VmDasError
        No PD0 file, files of different configurations (several files with adaptive cells
        must share their largest cell count), up-looking instrument.
    PD0ProfileError
        `ping` names a ping type the file does not hold.
    PD0FormatError
        A PD0 file holds no valid ensemble at all.
    CruiseFormatError
        (its subclasses) The records make no valid cruise, for example no ensemble with a valid
        clock (:func:`adcpkit.check_cruise`).
    FileNotFoundError
        A path is not a file.

    Damaged files and logs never raise anything else: damaged ensembles and NMEA lines are
    dropped and counted (every error above is a ``ValueError`` subclass from
    :mod:`adcpkit.exceptions` or :mod:`adcpkit.io`).

    Warns
    -----
    CruiseQualityWarning
        Damaged ensembles (from the PD0 reader), a PC clock without a known UTC offset,
        time-of-day sentences (GGA, PAT, POS MV) of a log that nothing could date,
        duplicate ensemble times (dropped), no positions at all (an ENR without its NMEA logs),
        NB/BB or reconfigured files read as one profile.
    """
    if not paths:
        raise VmDasError("read_vmdas needs at least one PD0 file (STA, LTA, ENX, ENS or ENR)")
    if stamp not in ("auto", "start", "end"):
        raise ValueError(f"stamp must be 'auto', 'start' or 'end'; found {stamp!r}")
    if heading_source not in ("auto", "leader", "hdt"):
        raise ValueError(f"heading_source must be 'auto', 'leader' or 'hdt'; found {heading_source!r}")
    pd0_paths, nmea_paths = classify_files(paths)
    if not pd0_paths:
        raise VmDasError(f"no PD0 file among {[str(p) for p in paths]}; give the STA/LTA/ENX/ENS/ENR "
                         "file(s) as well as the NMEA logs")
    exts = {p.suffix.upper() for p in pd0_paths}
    dss = [_select_profile(p, ping) for p in pd0_paths]
    raw = _concat_pd0(dss)
    streams = {}
    if nmea_paths:
        streams = nmea_streams(open_nmea(nmea_paths), date_references=_log_date_references(nmea_paths, dss))
        _warn_undated(streams)
    offset, how_offset = _find_utc_offset(raw, streams, pc_clock_offset)
    raw, utc, offset = _sort_by_utc(raw, offset)
    start_ns, end_ns, rule = _find_ensemble_edges(raw, utc, exts, stamp, ensemble_seconds)

    hdg, heading_desc = _choose_heading(raw, streams, utc, heading_source)
    data, transform, td = assemble_profile(
        raw, hdg, start_ns, ProfileOptions(alignment, use_tilts, transducer_depth))
    data["heading"] = ("time", hdg % 360.0, _attrs(
        "degree", "gyro heading, ensemble circular mean, clockwise from true north",
        "platform_orientation", comment=heading_desc))
    pos, pos_desc = _find_positions(raw, streams, start_ns, end_ns, max_fix_gap_s, pd0_paths)
    data.update(variables_from_positions(pos["lon"], pos["lat"], pos["lon_start"], pos["lat_start"]))

    sdata, scoords = _variables_from_streams(streams, start_ns, end_ns, attitude_min_fraction)
    data.update(sdata)
    coords = coords_from_times(end_ns, raw.sizes["depth_cell"])
    coords.update(scoords)
    sources = [str(p) for p in pd0_paths + nmea_paths]
    attrs = {
        "title": f"VmDas cruise {cruise_id or pd0_paths[0].stem}",
        "cruise_id": cruise_id or pd0_paths[0].stem,
        "instrument": instrument or instrument_name(raw.attrs, ping),
        "yearbase": yearbase_from_times(end_ns),
        "ensemble_seconds": float(np.median((end_ns - start_ns) / 1e9)),
        "transducer_depth_m": td,
        "source": ", ".join(sources),
        "source_program": "VmDas",
        "time_stamp_rule": rule,
        "pc_clock_offset_s": float(np.median(offset)),
        "pc_clock_offset_source": "; ".join(how_offset),
        "heading_source": heading_desc,
        "position_source": pos_desc,
        "transform": transform,
        "cell_geometry": cell_geometry(raw),
        **attrs_from_instrument(raw),
        "n_bad_ensembles": int(sum(d.attrs.get("n_bad_ensembles", 0) for d in dss)),
        "n_skipped_ensembles": int(sum(d.attrs.get("n_skipped_ensembles", 0) for d in dss)),
    }
    history = f"adcpkit.io.vmdas.read_vmdas({', '.join(repr(Path(s).name) for s in sources)})"
    return finish_cruise(data, coords, attrs, history)


# the names pings.py and older code used (kept working)
_classify = classify_files
_open_nmea = open_nmea
_nmea_streams = nmea_streams
_unwrap_lon = unwrap_lon
