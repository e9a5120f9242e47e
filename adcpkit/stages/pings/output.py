"""The cruise Dataset from the chunks' rows: the chunks joined, warnings on the input, the
ensembles' times, headings, counts and positions, the kept streams, the heading stage run on the
attitude stream for the per-ensemble ``dh_k``, and the stored velocities referred to it."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit._version import __version__
from adcpkit.core.missing import complex_missing
from adcpkit.core.schema import CONVENTIONS, append_history, cf_attrs, check_cruise, with_cf_attrs, with_dday
from adcpkit.exceptions import CruiseQualityWarning, InsufficientDataError
from adcpkit.io.vmdas import instrument_name, undated_message, unwrap_lon
from adcpkit.stages.heading import SOURCE_NONE, heading_correction
from adcpkit.stages.pings._helpers import NAT, PingAverageError, check_configuration, gap_warn_ns
from adcpkit.stages.pings.chunk import ChunkResult
from adcpkit.stages.pings.clock import CLOCK_OUTLIER_PINGS, CLOCK_OUTLIER_S, TAG_OFFSET_TOL_S
from adcpkit.stages.pings.editing import EDIT_TESTS
from adcpkit.stages.pings.logs import merge_fixes
from adcpkit.stages.pings.options import AverageOptions

__all__ = ["join_chunks", "cruise_from_chunks", "log_coverage_message"]


def join_chunks(parts: list[ChunkResult], opts: AverageOptions) -> ChunkResult:
    """The chunks' results (in time order) as one: rows joined key by key (each chunk's copy
    dropped at once), counts summed, the gaps between chunks added, the fixes merged.

    Raises
    ------
    PingAverageError
        No file could be read, the chunks' files differ in configuration, no pings left.
    """
    got = [q for q in parts if q.ref_attrs is not None]
    if not got:
        raise PingAverageError("no PD0 file could be read")
    ref_attrs = got[0].ref_attrs
    for q in got[1:]:
        check_configuration(q.ref_attrs, ref_attrs, q.ref_attrs.get("source_file"))
    rows = [q.rows for q in parts if q.rows is not None]
    if not rows:
        raise PingAverageError("no pings left to average (all files empty, duplicated or "
                               "without a valid clock)")
    if len(rows) == 1:
        R = rows[0]
    else:  # joined key by key, each chunk's copy dropped at once
        R = {}
        for key in list(rows[0]):
            R[key] = np.concatenate([r.pop(key) for r in rows])
    del rows
    for q in parts:
        q.rows = None
    bad_logs: dict[str, int] = {}
    log_notes: dict = {}
    for q in parts:
        bad_logs.update(q.bad_logs)
        log_notes.update(q.log_notes)
    thr = gap_warn_ns(opts.gap_warn_s, opts.ping_dt)
    gaps = []
    prev_last = NAT
    for q in parts:
        if q.first_utc == NAT:
            continue
        if prev_last != NAT and q.first_utc - prev_last > thr:
            gaps.append((prev_last, q.first_utc))
        gaps.extend(q.gaps)
        prev_last = q.last_utc
    # the same ensemble split over two chunks cannot happen: chunk bounds are ensemble bounds
    if np.any(np.diff(R["k"]) <= 0):
        raise AssertionError("ensembles out of order across chunks")  # pragma: no cover
    fx = [q.fixes for q in parts if q.fixes is not None and q.fixes[0].size]
    first = got[0]
    return ChunkResult(
        rows=R, ref_attrs=ref_attrs, edit=first.edit, cell_distance=first.cell_distance, alignment=first.alignment,
        n_cells=first.n_cells,
        stats={key: sum(q.stats[key] for q in parts) for key in parts[0].stats},
        att_counts={key: sum(q.att_counts[key] for q in parts) for key in parts[0].att_counts},
        gaps=gaps, first_utc=next((q.first_utc for q in parts if q.first_utc != NAT), NAT), last_utc=prev_last,
        clock_notes=set().union(*(q.clock_notes for q in parts)),
        pos_notes=set().union(*(q.pos_notes for q in parts)),
        td_values=[v for q in parts for v in q.td_values], has_bt=any(q.has_bt for q in parts),
        used_hdt=any(q.used_hdt for q in parts), bad_logs=bad_logs, fixes=merge_fixes(fx) if fx else None,
        n_log_reads=int(sum(q.n_log_reads for q in parts)), log_notes=log_notes)


def _warn_about_input(c: ChunkResult) -> None:
    """The warnings on what was dropped or missing in the input (stack: the caller of
    :func:`average_pings`)."""
    stats, n_bad_log = c.stats, int(sum(c.bad_logs.values()))
    if stats["n_damaged_pings"]:
        warnings.warn(f"{stats['n_damaged_pings']} damaged pings (bad checksum, truncated, bad "
                      "header) dropped by the PD0 reader", CruiseQualityWarning, stacklevel=4)
    if n_bad_log:
        warnings.warn(f"{n_bad_log} damaged NMEA log line(s) (bad checksum or malformed) dropped",
                      CruiseQualityWarning, stacklevel=4)
    if stats["n_duplicate_pings"]:
        warnings.warn(f"{stats['n_duplicate_pings']} pings at or before an earlier ping's time "
                      "(duplicated across file boundaries) dropped", CruiseQualityWarning, stacklevel=4)
    if stats["n_no_clock_pings"]:
        warnings.warn(f"{stats['n_no_clock_pings']} pings without a valid PC clock dropped",
                      CruiseQualityWarning, stacklevel=4)
    if stats["n_clock_outlier_pings"]:
        warnings.warn(f"{stats['n_clock_outlier_pings']} ping(s) whose clock disagrees with their ensemble-number "
                      f"neighbours by more than max({CLOCK_OUTLIER_S:g} s, {CLOCK_OUTLIER_PINGS} ping intervals) "
                      "dropped (a damaged clock: see adcpkit.stages.pings.clock)", CruiseQualityWarning, stacklevel=4)
    if stats["n_bad_tag_pings"]:
        warnings.warn(f"{stats['n_bad_tag_pings']} ping(s) with a damaged $PADCP tag (the N1R and N2R copies "
                      f"disagree, or the PC-UTC offset is more than {TAG_OFFSET_TOL_S:g} s off its neighbours'): "
                      "their offset was taken from the neighbouring tags", CruiseQualityWarning, stacklevel=4)
    undated = {note.path: note.undated for note in c.log_notes.values() if note.undated}
    if undated:
        warnings.warn(undated_message(undated), CruiseQualityWarning, stacklevel=4)
    coverage = log_coverage_message(c)
    if coverage:
        warnings.warn(coverage, CruiseQualityWarning, stacklevel=4)
    if "none known: PC clock taken as UTC" in c.clock_notes:
        warnings.warn("no PC clock offset from UTC for some pings (no navigation block, no $PADCP "
                      "tag, no pc_clock_offset): the PC clock is taken as UTC there",
                      CruiseQualityWarning, stacklevel=4)
    gaps = c.gaps
    if gaps:
        desc = "; ".join(f"{np.datetime64(a, 'ns').astype('datetime64[s]')} to "
                         f"{np.datetime64(b, 'ns').astype('datetime64[s]')} ({(b - a) / 1e9:.0f} s)"
                         for a, b in gaps[:5])
        more = f" and {len(gaps) - 5} more" if len(gaps) > 5 else ""
        warnings.warn(f"{len(gaps)} time gap(s) between pings (a missing ENR file?): {desc}{more}",
                      CruiseQualityWarning, stacklevel=4)


_STREAM_NAMES = {"hdt": "HDT gyro", "attitude": "attitude", "fix": "GGA fixes"}


def _clock(t: int) -> str:
    return str(np.datetime64(int(t), "ns").astype("datetime64[s]")).replace("T", " ")


def log_coverage_message(c: ChunkResult, tol_s: float = 60.0) -> str | None:
    """The warning text when the logs do not cover the pings: a stream (HDT gyro, attitude,
    GGA fixes) that some log has but that starts more than `tol_s` after the first ping, ends
    more than `tol_s` before the last, or has a hole longer than `tol_s` between its logs where
    there are pings (not within a gap of the pings); with the time span of each stream of each
    log and what the pings used instead. None when every stream covers the pings."""
    if c.first_utc == NAT or not c.log_notes:
        return None
    lo, hi, tol = c.first_utc, c.last_utc, int(tol_s * 1e9)
    short = []
    for key, label in _STREAM_NAMES.items():
        spans = sorted(n.spans[key][:2] for n in c.log_notes.values() if key in n.spans)
        if not spans:
            continue
        holes, reach = [], lo
        for a, b in spans:  # the stream's union over the logs, against the pings' span
            if a > reach + tol and a > lo + tol and reach < hi - tol:
                holes.append((reach, min(a, hi)))
            reach = max(reach, b)
        if reach < hi - tol:
            holes.append((reach, hi))
        # a hole where there are no pings either (a missing ENR file with its logs) is the
        # ping gap's business, warned about on its own
        holes = [(a, b) for a, b in holes
                 if (b - a) - sum(max(0, min(b, g1) - max(a, g0)) for g0, g1 in c.gaps) > tol]
        if holes:
            short.append(f"{label} missing " + ", ".join(f"{_clock(a)} to {_clock(b)}" for a, b in holes[:3])
                         + (f" and {len(holes) - 3} more" if len(holes) > 3 else ""))
    if not short:
        return None
    stats = c.stats
    n = max(int(stats["n_pings_used"]), 1)
    per_log = "; ".join(
        f"{Path(n_.path).name}: " + ", ".join(f"{_STREAM_NAMES[k]} {_clock(v[0])} to {_clock(v[1])}"
                                              for k, v in n_.spans.items())
        for n_ in sorted(c.log_notes.values(), key=lambda x: x.path) if n_.spans)
    return (f"the NMEA logs do not cover the pings ({_clock(lo)} to {_clock(hi)} UTC): {'; '.join(short)}. "
            f"{stats['n_leader_heading_pings']} of {n} pings ({stats['n_leader_heading_pings'] / n:.1%}) took the "
            f"variable-leader heading (see gyro_source) and those without an accurate heading have none "
            f"(heading_attitude_fraction). The logs cover: {per_log}")


def _gyro_source(c: ChunkResult) -> str:
    """``gyro_source``: what the pings' gyro heading came from, with the fractions."""
    n = int(c.stats["n_pings_used"])
    leader = int(c.stats["n_leader_heading_pings"])
    if not c.used_hdt or n == 0:
        return "variable leader heading (no HDT in the logs for these pings)" if n else "variable leader heading"
    if leader == 0:
        return f"NMEA HDT interpolated to the pings: all {n} pings"
    return (f"NMEA HDT interpolated to the pings: {n - leader} of {n} pings ({(n - leader) / n:.1%}); "
            f"variable leader heading where no HDT was within 5 s: {leader} ({leader / n:.1%})")


def _ensemble_variables(R: dict, t_start: np.ndarray, min_fraction: float) -> dict:
    """Start time, headings, the fraction of pings with an accurate heading, mean ping dh and the
    counts of each ensemble: {name: (dims, values, attrs)}."""
    n_p = R["n"]
    heading_mean = np.rad2deg(np.arctan2(R["hsin"], R["hcos"])) % 360.0
    natt = R["natt"]
    frac = natt / n_p
    with np.errstate(invalid="ignore", divide="ignore"):
        h_att = np.rad2deg(np.arctan2(R["asin"], R["acos"])) % 360.0
        ping_dh = np.where(natt > 0, R["dhsum"] / natt, np.nan)
    h_att = np.where(frac >= min_fraction, h_att, np.nan)
    data = {
        "time_start": ("time", t_start.astype("datetime64[ns]"), cf_attrs(None, "start time of ensemble (UTC)")),
        "heading": ("time", heading_mean, cf_attrs(
            "degree", "gyro heading, ensemble circular mean, clockwise from true north",
            "platform_orientation", comment="circular mean of the pings' gyro headings")),
        "heading_attitude": ("time", h_att, cf_attrs(
            "degree", "GPS-attitude heading, ensemble circular mean, clockwise from true north",
            "platform_orientation", comment=f"circular mean over the pings with an accurate heading; "
                                            f"NaN where fewer than {min_fraction:.0%} have one")),
        "heading_attitude_fraction": ("time", frac, cf_attrs("1", "fraction of pings with an accurate heading")),
        "ping_dh": ("time", ping_dh, cf_attrs(
            "degree", "mean per-ping heading correction dh = gyro - accurate heading over the pings that have one")),
        "n_pings": ("time", n_p.astype(np.int32), cf_attrs("1", "pings in the ensemble")),
        "n_bt_pings": ("time", R["nbt"].astype(np.int32), cf_attrs("1", "accepted bottom-track pings in the ensemble")),
        "n_accepted": ("time", R["codes"][:, 0].astype(np.int32), cf_attrs("1", "accepted ping-bins in the ensemble")),
    }
    for j, name in enumerate(EDIT_TESTS):
        data[f"n_rejected_{name}"] = ("time", R["codes"][:, j + 1].astype(np.int32), cf_attrs(
            "1", f"ping-bins rejected by the {name.replace('_', ' ')} test (first failing test)"))
    return data


def _positions(R: dict, contiguous: np.ndarray) -> dict[str, np.ndarray]:
    """Positions at the end and start of each ensemble (each chunk's window unwraps its own
    longitudes, so the cruise is unwrapped again here)."""
    lon = unwrap_lon(R["lon"])
    lat = R["lat"]
    both = np.isfinite(lon) & np.isfinite(R["lon_first"])
    lon_first = R["lon_first"] + np.where(both, 360.0 * np.round((np.where(both, lon, 0.0)
                                                                  - np.where(both, R["lon_first"], 0.0)) / 360.0), 0.0)
    lon_s = np.where(contiguous, np.r_[np.nan, lon[:-1]], lon_first)
    lat_s = np.where(contiguous, np.r_[np.nan, lat[:-1]], R["lat_first"])
    return {"lon": lon, "lat": lat, "lon_start": lon_s, "lat_start": lat_s}


def _kept_fixes(fixes, lon: np.ndarray, t_end: np.ndarray):
    """The kept fixes on the same branch of the longitude unwrapping as the ensemble positions."""
    if fixes is None:
        return None
    ft, flon, flat = fixes
    good = np.isfinite(lon)
    if good.any():
        i = int(np.flatnonzero(good)[0])
        ref = np.interp(t_end[i] / 1e9, ft / 1e9, flon)
        flon = flon + 360.0 * np.round((lon[i] - ref) / 360.0)
    return ft, flon, flat


def _stream_variables(R: dict, fix, stream_seconds: float) -> tuple[dict, dict]:
    """The kept fix and attitude streams: (data, coords) entries {name: (dims, values, attrs)}."""
    data, coords = {}, {}
    fix_note = ("every fix" if stream_seconds <= 0 else
                f"the first fix of every {stream_seconds:g} s (stream_seconds); lon/lat at time and "
                "time_start are interpolated from all fixes")
    if fix is not None:
        coords["fix_time"] = ("fix_time", fix[0].astype("datetime64[ns]"), cf_attrs(
            None, "time of GPS fix (UTC)", "time", comment=fix_note))
        data["fix_lon"] = ("fix_time", fix[1], cf_attrs("degrees_east", "longitude of GPS fix (unwrapped)",
                                                         "longitude"))
        data["fix_lat"] = ("fix_time", fix[2], cf_attrs("degrees_north", "latitude of GPS fix", "latitude"))
    at_t = R["att_t"]
    if at_t.size:
        at_g, at_dh = R["att_g"], R["att_dh"]
        level = ("at each ping with a valid dh" if stream_seconds <= 0 else
                 f"mean over blocks of {stream_seconds:g} s of the pings of an ensemble, where at least "
                 "half the block's pings have a valid dh (stream_seconds)")
        coords["attitude_time"] = ("attitude_time", at_t.astype("datetime64[ns]"),
                                   cf_attrs(None, "time of heading sample (UTC)", "time"))
        data["attitude_heading"] = ("attitude_time", (at_g - at_dh) % 360.0, cf_attrs(
            "degree", "GPS-attitude heading at the ping, clockwise from true north", "platform_orientation",
            comment="QC-passing, despiked attitude dh interpolated to the ping time, subtracted from "
                    f"the ping's gyro heading; {level}"))
        data["attitude_gyro_heading"] = ("attitude_time", at_g, cf_attrs(
            "degree", "gyro heading of the ping, clockwise from true north", "platform_orientation"))
    return data, coords


def _attributes(c: ChunkResult, opts: AverageOptions, *, order: list[Path], nmea_paths: list[Path],
                t_end: np.ndarray, depth_td: float, pos_desc: str, n_chunks: int) -> dict:
    """The Dataset's attributes: provenance, sources, counts and every threshold."""
    first_year = int(t_end[0].astype("datetime64[ns]").astype("datetime64[Y]").astype(int) + 1970)
    name = opts.instrument or instrument_name(c.ref_attrs, opts.ping)
    sources = [str(pth) for pth in order + list(nmea_paths)]
    attrs = {
        "title": f"ping-averaged cruise {opts.cruise_id or order[0].stem}",
        "cruise_id": opts.cruise_id or order[0].stem,
        "instrument": name,
        "yearbase": first_year,
        "ensemble_seconds": float(opts.ensemble_seconds),
        "transducer_depth_m": depth_td,
        "source": ", ".join(sources),
        "source_program": "VmDas (single pings)",
        "heading_correction_level": "ping" if opts.heading.mode == "attitude" else "ensemble",
        "gyro_source": _gyro_source(c),
        "position_source": pos_desc,
        "pc_clock_offset_source": "; ".join(sorted(c.clock_notes)),
        "instrument_coordinate_system": str(c.ref_attrs.get("coordinate_system")),
        "heading_alignment_ea": c.alignment,
        "ping_interval_s": float(opts.ping_dt / 1e9),
        "n_gaps": len(c.gaps),
        "n_bad_log_lines": int(sum(c.bad_logs.values())),
        "n_undated_log_lines": int(sum(sum(n.undated.values()) for n in c.log_notes.values())),
        **{f"n_{key}_gaps": int(sum(n.spans[key][3] for n in c.log_notes.values() if key in n.spans))
           for key in ("fix", "hdt", "attitude")},
        "stream_seconds": float(opts.stream_seconds),
        "n_chunks": int(n_chunks),
        "n_log_reads": c.n_log_reads,
        "Conventions": CONVENTIONS,
        "adcpkit_version": __version__,
    }
    attrs.update({k2: int(v) for k2, v in c.stats.items()})
    attrs.update({k2: int(v) for k2, v in c.att_counts.items()})
    attrs.update(c.edit.to_attrs())
    h = opts.heading
    attrs.update(ping_edit_attitude_max_gap_s=float(h.attitude_max_gap_s),
                 ping_edit_attitude_despike_window=int(h.despike_window),
                 ping_edit_attitude_despike_tol_deg=float(h.despike_tol_deg))
    attrs.update(dict(opts.source_attrs))
    return attrs


def _dataset(data: dict, coords: dict, attrs: dict) -> xr.Dataset:
    ds = xr.Dataset({kk: xr.Variable(*vv) for kk, vv in data.items()},
                    coords={kk: xr.Variable(*vv) for kk, vv in coords.items()})
    ds.attrs = attrs
    return ds


def _heading_reference(prov: xr.Dataset, heading_params: dict | None) -> tuple[np.ndarray, np.ndarray]:
    """The heading stage's ``dh_k`` (degrees, 0 where none) and source per ensemble, from the
    kept attitude stream of `prov`."""
    ne = prov.sizes["time"]
    dh_k = np.zeros(ne)
    src = np.full(ne, SOURCE_NONE, np.int8)
    if "attitude_time" in prov.coords:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                hc = heading_correction(with_dday(prov), **(heading_params or {}))
            dh_k = np.where(np.isfinite(hc.dh.values), hc.dh.values, 0.0)
            src = hc.source.values.astype(np.int8)
        except InsufficientDataError:
            pass
    else:
        warnings.warn("no accurate heading at any ping (no attitude sentences with HDT in the logs, or "
                      "none passed QC): the ensembles are gyro-only", CruiseQualityWarning, stacklevel=4)
    return dh_k, src


def _velocity_variables(R: dict, dh_k: np.ndarray, mode: str, has_bt: bool) -> dict:
    """``u``, ``v``, ``pg`` and the bottom track of each ensemble, the velocities rotated by
    ``-dh_k`` where the pings were rotated by their own dh (computed in blocks of ensembles: no
    cruise-length complex temporaries)."""
    ne, nc = R["S1"].shape
    n_p, ngood = R["n"], R["ngood"]
    u = np.empty((ne, nc), np.float32)
    v = np.empty((ne, nc), np.float32)
    rot_k = np.exp(-1j * np.deg2rad(dh_k)) if mode == "attitude" else np.ones(ne, complex)
    with np.errstate(invalid="ignore", divide="ignore"):
        for a in range(0, ne, 2048):
            s = slice(a, min(ne, a + 2048))
            W = rot_k[s, None] * R["S1"][s].astype(complex) + R["S0"][s]
            W = complex_missing(W / ngood[s], ngood[s] > 0)
            u[s], v[s] = W.real, W.imag
        Wb = rot_k * R["bt1"] + R["bt0"]
        bt_mean = complex_missing(Wb / R["nbt"], R["nbt"] > 0)
    del R["S1"], R["S0"]
    data = {}
    data["u"] = (("time", "depth_cell"), u, cf_attrs(
        "m s-1", "eastward water velocity relative to the ship (gyro heading)",
        comment="mean of the accepted pings; with heading_correction_level 'ping' each ping was rotated "
                "by its own dh and the ensemble by -ping_dh_reference (see adcpkit.stages.pings)"))
    data["v"] = (("time", "depth_cell"), v, cf_attrs(
        "m s-1", "northward water velocity relative to the ship (gyro heading)"))
    data["pg"] = (("time", "depth_cell"), np.round(100.0 * ngood / n_p[:, None]).astype(np.int8),
                  cf_attrs("percent", "percent good pings", comment="accepted pings / pings in the ensemble"))
    if has_bt:
        data["bt_u"] = ("time", bt_mean.real, cf_attrs("m s-1", "eastward ship velocity over ground from bottom track"))
        data["bt_v"] = ("time", bt_mean.imag, cf_attrs("m s-1",
                                                       "northward ship velocity over ground from bottom track"))
        data["bt_depth"] = ("time", np.where(R["nbt"] > 0, R["btd"], np.nan), cf_attrs(
            "m", "water depth from bottom track, below transducer", "sea_floor_depth_below_sea_surface"))
    return data


def cruise_from_chunks(parts: list[ChunkResult], opts: AverageOptions, *, order: list[Path],
                       nmea_paths: list[Path], n_chunks: int) -> xr.Dataset:
    """The cruise Dataset from the chunks' results.

    Parameters
    ----------
    parts : list of ChunkResult
        The chunks' results, in time order (their rows are handed over).
    opts : AverageOptions
        The options of the run.
    order : list of pathlib.Path
        The ENR files in clock order.
    nmea_paths : list of pathlib.Path
        The logs.
    n_chunks : int
        Number of chunks the cruise was split into.

    Returns
    -------
    xarray.Dataset
        The cruise (see :func:`average_pings`); checked by :func:`adcpkit.check_cruise` when it
        has positions.
    """
    c = join_chunks(parts, opts)
    _warn_about_input(c)
    R = c.rows
    k, t_end = R["k"], R["t_last"]
    contiguous = np.r_[False, k[1:] == k[:-1] + 1]
    t_start = np.where(contiguous, np.r_[0, t_end[:-1]], R["t_first"] - opts.ping_dt)
    data = _ensemble_variables(R, t_start, opts.heading.attitude_min_fraction)
    depth_td = float(opts.transducer_depth) if opts.transducer_depth is not None else (
        float(np.median(c.td_values)) if c.td_values else 0.0)
    coords = {
        "time": ("time", t_end.astype("datetime64[ns]"), cf_attrs(None, "end time of ensemble (UTC)", "time")),
        "depth_cell": ("depth_cell", np.arange(1, c.n_cells + 1, dtype=np.int32),
                       cf_attrs("1", "depth cell (bin) number, 1-based")),
    }
    data["depth"] = ("depth_cell", depth_td + c.cell_distance,
                     cf_attrs("m", "depth of bin centre, positive down", "depth", positive="down"))
    pos = _positions(R, contiguous)
    for name, long in (("lon", "longitude at ensemble end (unwrapped)"), ("lat", "latitude at ensemble end"),
                       ("lon_start", "longitude at ensemble start (unwrapped)"),
                       ("lat_start", "latitude at ensemble start")):
        unit, std = ("degrees_east", "longitude") if name.startswith("lon") else ("degrees_north", "latitude")
        data[name] = ("time", pos[name], cf_attrs(unit, long, std))
    lon = pos["lon"]
    pos_desc = "; ".join(sorted(c.pos_notes)) if c.pos_notes else "none"
    if not np.isfinite(lon).any():
        pos_desc = "none"
    stream_data, stream_coords = _stream_variables(R, _kept_fixes(c.fixes, lon, t_end), float(opts.stream_seconds))
    data.update(stream_data)
    coords.update(stream_coords)
    attrs = _attributes(c, opts, order=order, nmea_paths=nmea_paths, t_end=t_end, depth_td=depth_td,
                        pos_desc=pos_desc, n_chunks=n_chunks)
    # the heading stage on the kept attitude stream, then the stored velocities
    dh_k, src = _heading_reference(_dataset(data, coords, attrs), opts.heading.heading_params)
    data.update(_velocity_variables(R, dh_k, opts.heading.mode, c.has_bt))
    data["ping_dh_reference"] = ("time", dh_k, cf_attrs(
        "degree", "heading-stage dh per ensemble that the stored u, v are referred to"))
    data["ping_dh_source"] = ("time", src, cf_attrs(
        "1", "source of ping_dh_reference", flag_values=np.array([-1, 0, 1, 2], np.int8),
        flag_meanings="none attitude interpolated model"))
    ds = with_dday(with_cf_attrs(_dataset(data, coords, attrs)))
    ds = append_history(ds, f"adcpkit.stages.pings.average_pings({len(order)} PD0 file(s), {len(nmea_paths)} "
                            f"log(s), ensemble_seconds={float(opts.ensemble_seconds)!r}, "
                            f"heading={opts.heading.mode!r}, stream_seconds={float(opts.stream_seconds)!r}, "
                            f"chunks={int(n_chunks)})")
    if not np.isfinite(lon).any():
        n_undated = sum(n.undated.get("GGA", 0) for n in c.log_notes.values())
        why = (f"the logs' {n_undated} GGA fixes have no date (see the warning naming them)" if n_undated
               else "no GGA fixes in the logs")
        warnings.warn(f"no navigation: {why} and no navigation block in the PD0 files, so lon/lat are NaN; "
                      "water track and bottom track need positions (give the .N1R logs); the Dataset does "
                      "not pass check_cruise until then", CruiseQualityWarning, stacklevel=3)
        return ds
    return check_cruise(ds)
