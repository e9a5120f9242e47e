"""TRDI WinRiver II PD0 files (boat surveys) to the cruise Dataset.

Entry point: :func:`read_winriver`; errors :class:`WinRiverError`.

What the reader does, and why
-----------------------------
**Coordinates.** WinRiver files are often recorded in ship coordinates (starboard, forward, up,
error), as ``winriver01.PD0`` is: the instrument has applied its alignment EA and (with EX tilt
bit) the tilts, so the velocities are rotated to earth by the heading alone plus an optional
extra `alignment` (degrees clockwise; default 0 for ship coordinates). Instrument- and
beam-coordinate files go through :func:`adcpkit.io.transform.earth_from_beam` (heading +
EA, tilts); earth-coordinate files are used as recorded. Water velocities are water relative to
the instrument (= relative to the boat): the data model's ``u``, ``v``. RDI bottom track is the
bottom's velocity relative to the instrument; ``bt_u``, ``bt_v`` are its negative, the boat's
velocity over ground. ``bt_depth`` is the mean of the beam ranges (at least three), below the
transducer.

**Heading.** ``heading`` is the heading the rotation used: the ``HDT`` heading of the WinRiver
NMEA blocks (``0x2022``) when present (`heading_source` "auto" or "hdt"), else the variable
leader's (the instrument compass plus its heading bias EB; add a magnetic `declination` when EB
does not already hold it).

**Clock.** The ADCP clock of a WinRiver file is the laptop's local time, not UTC. With
``clock_offset="auto"`` (default) the offset is the median of ``GGA time − ADCP time`` over the
ensembles that carry a GGA sentence (wrapped to ±12 h; in ``winriver01.PD0`` +4 h 00 min 25 s:
local EDT plus a 25-s clock error). The GGA sentence precedes the ensemble by its latency
(< 1 s), which is the accuracy of the UTC times. A number gives ``UTC − ADCP clock`` in seconds;
without GGA and without a number the ADCP clock is taken as UTC with a
:class:`~adcpkit.exceptions.CruiseQualityWarning`.

**Cells.** River instruments (Rio Grande, StreamPro, RiverRay, RiverPro) adapt the cell size
and count to the depth on every ensemble. The cells are kept as recorded: ``depth`` is then on
(``time``, ``depth_cell``), each ensemble's cell centres, NaN beyond its last cell (the data
model's per-ensemble cells, docs/data-model.md), and the side-lobe cut uses each ensemble's own
cells. Nothing is re-binned; the stages that use layers of bins work from depth.

**Times.** Each ensemble is stamped at its end (the data model's convention; WinRiver records
the ensemble when it is complete); ``time_start`` is the previous ensemble's end when the
ensembles are contiguous (spacing up to 1.5 times the median), else one median spacing earlier.

**NMEA blocks.** The binary WinRiver II NMEA blocks (``0x2022``) are used where an ensemble has
them; otherwise the raw NMEA text blocks (``0x2101``-``0x2104``, the sentences as received), so
that a file without binary blocks still has positions and HDT headings (``nmea_source``
attribute). A file with no GGA at all is a survey without positions, with a warning.

**Positions.** GGA fixes (quality > 0) from the NMEA blocks go on ``fix_time`` (UTC fix times);
``lon``, ``lat`` (and ``lon_start``, ``lat_start``) are those fixes interpolated linearly to
``time`` (``time_start``), held within `max_fix_gap_s` of the first and last fix and NaN across
longer gaps. The ``userdata.json`` sidecar files WinRiver writes are **not** read: their
latitude and longitude can belong to another site (``winriver01.userdata.json`` does).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr

from adcpkit.core.interp import interp_circular_deg, interp_linear
from adcpkit.core.schema import cf_attrs
from adcpkit.core.timeutil import ns_from_time
from adcpkit.exceptions import AdcpkitError, CruiseQualityWarning
from adcpkit.io.assemble import (
    ProfileOptions,
    assemble_profile,
    attrs_from_instrument,
    cell_geometry,
    coords_from_times,
    finish_cruise,
    instrument_name,
    sort_unique,
    unwrap_lon,
    variables_from_fixes,
    variables_from_positions,
    yearbase_from_times,
)
from adcpkit.io.pd0 import read_pd0

__all__ = ["WinRiverError", "read_winriver"]


class WinRiverError(AdcpkitError):
    """A WinRiver file that cannot make a cruise (for example HDT requested but absent)."""


def _with_raw_nmea(raw: xr.Dataset) -> xr.Dataset:
    """`raw` with its binary WinRiver NMEA values (0x2022: ``gga_*``, ``hdt_heading``) filled,
    ensemble by ensemble, from the raw NMEA text blocks (0x2101-0x2104: ``nmea_gga_*``,
    ``nmea_hdt_heading``) where an ensemble has no binary sentence. A file with binary blocks
    everywhere reads as before; a file with only raw blocks still has positions and headings."""
    pairs = [("gga_" + k, "nmea_gga_" + k) for k in
             ("time", "lat", "lon", "quality", "n_satellites", "hdop", "altitude")]
    pairs.append(("hdt_heading", "nmea_hdt_heading"))
    out = raw.copy()
    used = []
    for binary, text in pairs:
        if text not in raw:
            continue
        t = raw[text].values
        if binary not in raw:
            out[binary] = raw[text]
            used.append(binary)
            continue
        b = raw[binary].values
        miss = np.isnat(b) if b.dtype.kind == "M" else ~np.isfinite(b)
        if binary.startswith("gga_"):  # a fix is taken whole from one source
            miss = ~np.isfinite(raw["gga_lat"].values)
        take = miss & (~np.isnat(t) if t.dtype.kind == "M" else np.isfinite(t))
        if take.any():
            out[binary] = (raw[binary].dims, np.where(take, t, b), dict(raw[binary].attrs))
            used.append(binary)
    if used:
        out.attrs["nmea_source"] = ("binary 0x2022 blocks, raw text blocks 0x2101-0x2104 where an "
                                    "ensemble has none (" + ", ".join(used) + ")")
    elif "gga_lat" in raw or "hdt_heading" in raw:
        out.attrs["nmea_source"] = "binary 0x2022 blocks"
    return out


def _find_clock_offset(raw: xr.Dataset, clock_offset: float | str, path: Path) -> tuple[float, str]:
    """UTC − ADCP clock, s, and how it was found: the median GGA time − ADCP time (wrapped to
    ±12 h) with ``"auto"``, else the number given; 0 with a warning without GGA."""
    if clock_offset != "auto":
        return float(clock_offset), "given"
    clock = ns_from_time(raw["time"].values)
    if "gga_time" in raw and (~np.isnat(raw["gga_time"].values)).any():
        gt = raw["gga_time"].values
        ok = ~np.isnat(gt)
        d = (ns_from_time(gt[ok]) - clock[ok]) / 1e9
        d = (d + 43200.0) % 86400.0 - 43200.0
        return float(np.median(d)), f"median GGA time - ADCP clock over {int(ok.sum())} GGA sentences"
    warnings.warn(f"{path}: no GGA sentences to set the clock; the ADCP clock is taken as "
                  "UTC", CruiseQualityWarning, stacklevel=3)
    return 0.0, "none: ADCP clock taken as UTC"


def _sort_by_utc(raw: xr.Dataset, offset: float, path: Path) -> tuple[xr.Dataset, np.ndarray]:
    """The ensembles sorted by UTC (ADCP clock + `offset`), repeated times dropped with a
    warning; and their UTC times, ns."""
    utc = ns_from_time(raw["time"].values) + int(round(offset * 1e9))
    order = np.argsort(utc, kind="stable")
    keep = np.ones(raw.sizes["time"], bool)
    keep[1:] = np.diff(utc[order]) > 0
    if not keep.all():
        warnings.warn(f"{path}: {int((~keep).sum())} ensembles with duplicate times dropped",
                      CruiseQualityWarning, stacklevel=3)
    order = order[keep]
    return raw.isel(time=order), utc[order]


def _find_ensemble_starts(utc: np.ndarray) -> np.ndarray:
    """Start of each ensemble, ns: the previous ensemble's end when contiguous (spacing up to
    1.5 times the median), else one median spacing earlier."""
    n = utc.size
    spacing = float(np.median(np.diff(utc)) / 1e9) if n > 1 else 1.0
    start = utc - int(round(spacing * 1e9))
    if n > 1:
        d = np.diff(utc)
        start[1:] = np.where(d <= 1.5 * spacing * 1e9, utc[:-1], start[1:])
    return start


def _choose_heading(raw: xr.Dataset, utc: np.ndarray, heading_source: str, declination: float,
                      path: Path) -> tuple[np.ndarray, str]:
    """The heading of the rotation to earth (see `heading_source` of :func:`read_winriver`)
    and its description."""
    lead = (raw["heading"].values.astype(float) + float(declination)) % 360.0
    hdt = raw["hdt_heading"].values.astype(float) if "hdt_heading" in raw else np.full(utc.size, np.nan)
    if heading_source == "hdt" and not np.isfinite(hdt).any():
        raise WinRiverError(f"{path} has no HDT sentences in its NMEA blocks; use "
                            "heading_source='leader'")
    if heading_source == "leader":
        return lead, "variable leader heading" + (f" + declination {declination:g}" if declination else "")
    if np.isfinite(hdt).any():
        hdg = interp_circular_deg(utc, utc[np.isfinite(hdt)], hdt[np.isfinite(hdt)], max_gap_s=5.0, outside_s=5.0)
        miss = ~np.isfinite(hdg)
        hdg[miss] = lead[miss]
        return hdg, "NMEA-block HDT heading (variable leader where none within 5 s)"
    return lead, "variable leader heading (no HDT blocks)" + (
        f" + declination {declination:g}" if declination else "")


def _fixes_from_gga(raw: xr.Dataset, utc: np.ndarray) -> tuple:
    """(time ns, unwrapped longitude, latitude, quality, HDOP) of the GGA fixes with quality >
    0, each moved by whole days to within 12 h of its ensemble (the GGA date is the ADCP
    clock's date)."""
    gt = raw["gga_time"].values
    q = raw["gga_quality"].values.astype(float)
    ok = ~np.isnat(gt) & np.isfinite(raw["gga_lat"].values) & (np.nan_to_num(q, nan=1.0) > 0)
    # the GGA date is the ADCP clock's date: move each fix to within 12 h of its ensemble
    ft = ns_from_time(gt)
    shift = np.rint((ft - utc) / (86400e9)).astype(np.int64) * 86_400 * 10**9
    ft = ft - shift
    t, (flon, flat, fq, fh) = sort_unique(
        ft[ok], raw["gga_lon"].values[ok].astype(float), raw["gga_lat"].values[ok].astype(float),
        q[ok], raw["gga_hdop"].values[ok].astype(float))
    return t, unwrap_lon(flon), flat, fq, fh


def read_winriver(path: str | os.PathLike, *, heading_source: Literal["auto", "leader", "hdt"] = "auto",
                  alignment: float | None = None, declination: float = 0.0,
                  clock_offset: float | Literal["auto"] = "auto",
                  transducer_depth: float | None = None, use_tilts: bool = True,
                  max_fix_gap_s: float = 30.0, mask_below_bottom: bool = True, cruise_id: str | None = None,
                  instrument: str | None = None) -> xr.Dataset:
    """Read a WinRiver II PD0 file into a cruise Dataset, positions from its GGA blocks.

    Parameters
    ----------
    path : str or path-like
        WinRiver II PD0 file (never modified; sidecar json files are ignored).
    heading_source : {"auto", "leader", "hdt"}, keyword-only
        Heading for ``heading`` and the rotation to earth: "hdt" the NMEA-block HDT (error when
        absent), "leader" the variable leader, "auto" (default) HDT where present else leader.
    alignment : float, optional, keyword-only
        Extra transducer alignment, degrees clockwise, added to the heading in the rotation
        (default 0 for ship coordinates, the file's EA for beam/instrument coordinates).
    declination : float, keyword-only
        Degrees (east positive) added to a variable-leader (compass) heading (default 0).
    clock_offset : float or "auto", keyword-only
        UTC minus ADCP clock, s; "auto" (default) from the GGA sentences.
    transducer_depth : float, optional, keyword-only
        Transducer depth, m (default: median of the variable leader's).
    use_tilts : bool, keyword-only
        Use pitch and roll when rotating beam or instrument coordinates (default True).
    max_fix_gap_s : float, keyword-only
        Longest gap between GGA fixes, s, across which positions are interpolated, and how far
        beyond the first and last fix they are held (default 30).
    mask_below_bottom : bool, keyword-only
        Mask (NaN) the cells that reach deeper than the shallowest beam's bottom-track range
        times cos(beam angle), the side-lobe contaminated cells at and below the river bed
        (default True; RDI does not mask them).
    cruise_id : str, optional, keyword-only
        Survey name (default: file name without extension).
    instrument : str, optional, keyword-only
        Sonar name as CODAS spells it (default from the fixed leader, e.g. ``wh300``).

    Returns
    -------
    xarray.Dataset
        A cruise Dataset (docs/data-model.md, passes :func:`adcpkit.check_cruise`): ``u``,
        ``v`` (m/s), ``pg`` (percent), ``heading`` (degrees), ``bt_u``, ``bt_v`` (m/s), ``bt_depth``
        (m), ``time``/``time_start`` (UTC), ``lon``/``lat`` and ``lon_start``/``lat_start``
        (degrees), ``depth`` (m; on (time, depth_cell) when the cells adapt), fixes on
        ``fix_time``; attributes ``yearbase``,
        ``instrument``, ``ensemble_seconds`` (s), ``clock_offset_s``, ``heading_source``,
        ``transform``, ``source``, ``history``.

    Raises
    ------
    WinRiverError
        ``heading_source="hdt"`` without HDT blocks.
    PD0FormatError
        The file holds no valid PD0 ensemble.
    VmDasError
        An up-looking instrument.
    CruiseFormatError
        (its subclasses) The ensembles make no valid survey (:func:`adcpkit.check_cruise`).
    FileNotFoundError
        `path` is not a file.

    A damaged file never raises anything else (every error above is a ``ValueError``
    subclass).

    Warns
    -----
    CruiseQualityWarning
        No GGA to set the clock, no positions at all, damaged ensembles (from the PD0 reader).
    """
    if heading_source not in ("auto", "leader", "hdt"):
        raise ValueError(f"heading_source must be 'auto', 'leader' or 'hdt'; found {heading_source!r}")
    path = Path(os.fspath(path))
    raw = _with_raw_nmea(read_pd0(path))
    has_gga = "gga_time" in raw and (~np.isnat(raw["gga_time"].values)).any()
    offset, how = _find_clock_offset(raw, clock_offset, path)
    raw, utc = _sort_by_utc(raw, offset, path)
    n = utc.size
    start = _find_ensemble_starts(utc)
    hdg, desc = _choose_heading(raw, utc, heading_source, declination, path)
    data, transform, td = assemble_profile(
        raw, hdg, start, ProfileOptions(alignment, use_tilts, transducer_depth, mask_below_bottom))
    data["heading"] = ("time", hdg % 360.0, cf_attrs(
        "degree", "heading used for the rotation to earth, clockwise from north",
        "platform_orientation", comment=desc))
    coords = coords_from_times(utc, raw.sizes["depth_cell"])
    # fixes and positions
    lon = lat = lon_s = lat_s = np.full(n, np.nan)
    if has_gga:
        t, flon, flat, fq, fh = _fixes_from_gga(raw, utc)
        fdata, fcoords = variables_from_fixes(t, flon, flat, fq, fh)
        coords.update(fcoords)
        data.update(fdata)
        lon, lat = interp_linear(utc, t, flon, flat, max_gap_s=max_fix_gap_s, outside_s=max_fix_gap_s)
        lon_s, lat_s = interp_linear(start, t, flon, flat, max_gap_s=max_fix_gap_s, outside_s=max_fix_gap_s)
    pos_desc = "GGA fixes of the WinRiver NMEA blocks, interpolated linearly in time"
    if not (np.isfinite(lon) & np.isfinite(lat)).any():
        pos_desc = "none"
        warnings.warn(f"{path}: no GGA fixes in the NMEA blocks (0x2022 or raw 0x2101-0x2104); "
                      "the survey has no positions (lon, lat are NaN)", CruiseQualityWarning,
                      stacklevel=2)
    data.update(variables_from_positions(lon, lat, lon_s, lat_s, comment=pos_desc))
    attrs = {
        "title": f"WinRiver survey {cruise_id or path.stem}",
        "cruise_id": cruise_id or path.stem,
        "instrument": instrument or instrument_name(raw.attrs),
        "yearbase": yearbase_from_times(utc),
        "ensemble_seconds": float(np.median((utc - start) / 1e9)),
        "transducer_depth_m": td,
        "source": str(path),
        "source_program": "WinRiver II",
        "time_stamp_rule": "ensemble end; time_start the previous ensemble's end when contiguous",
        "clock_offset_s": offset,
        "clock_offset_source": how,
        "heading_source": desc,
        "position_source": pos_desc,
        "nmea_source": raw.attrs.get("nmea_source", "none"),
        "transform": transform,
        "masked_below_bottom": int(bool(mask_below_bottom)),
        "cell_geometry": cell_geometry(raw),
        **attrs_from_instrument(raw),
        "n_bad_ensembles": int(raw.attrs.get("n_bad_ensembles", 0)),
    }
    return finish_cruise(data, coords, attrs, f"adcpkit.io.winriver.read_winriver({path.name!r})")
