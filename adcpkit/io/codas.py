"""Import the text products of a CODAS processing directory and the UHDAS/CODAS short-form netCDF.

Entry points: :func:`read_codas_nav`, :func:`read_codas_btm`, :func:`read_fix_file`,
:func:`read_ens_hcorr`, :func:`read_codas_shortform`; error :class:`CodasFormatError`.

Formats (method notes §1, §8.1, §8.5)
-------------------------------------
- ``.nav`` (``adcpsect`` "navigation" output, ``cal/watertrk``): ``dday u v``, the **ship
  velocity relative to the reference layer**, m/s (``U_R = −S``, pitfall 4). Read into
  ``u_ship_water``, ``v_ship_water``, the names :func:`adcpkit.core.reflayer.reference_layer` uses.
- ``.btm`` (``lst_btrk``, ``cal/botmtrk``): ``dday u v depth``, the **ship velocity over the
  ground** from bottom track, m/s, and the bottom depth, m; a line holding only ``%`` marks a gap
  (a new segment). Read into the data model's ``bt_u``, ``bt_v``, ``bt_depth`` plus ``segment``.
- fix files (``.gps``, ``.agt``, ``nav/*.ags``): ``dday lon lat`` (degrees), read onto
  ``fix_time`` as ``fix_lon`` (unwrapped), ``fix_lat``.
- ``ens_hcorr.asc`` (``cal/rotate``): ``#`` header lines, then ``dday mean_hdg last_hdg mean_dh
  std_dh num badflag`` and an optional 8th column (CODAS ``Npersist``; adcpkit's source flag when
  the header says "source"). CODAS writes dh = 0 for bad ensembles (pitfall 12): ``dh`` is NaN
  where ``badflag`` is set unless an adcpkit source column says the value was filled
  (interpolated or modelled); the recorded values stay in ``dh_recorded``.

Comment lines start with ``%`` (older, Matlab) or ``#`` (Python); both are recognised in any
file, as pycurrents does. Columns are whitespace separated; extra columns are ignored. The CODAS
bad value 1e38 (any ``|x| >= 1e37``) becomes NaN. Velocities stay in m/s (CODAS text products
are m/s; ``adcpsect`` statistics in cm/s are not read here, pitfall 10).

Times: every function takes `yearbase`; with it, a datetime64 coordinate (``time`` or
``fix_time``) is made from ``dday`` (days since ``yearbase``-01-01 00:00 UTC); without it the
dimension carries ``dday`` only.

Short form: the UHDAS/CODAS ``adcp_nc.py`` short netCDF (``contour/<sonar>.nc``) has dims
``time``, ``depth_cell``; ``time`` in days since ``yearbase``-01-01, ``lon``, ``lat`` at the
ensemble end, ``depth`` (time, depth_cell), **absolute** velocities ``u``, ``v`` (earth
referenced: relative velocity plus ship velocity), ``uship``, ``vship`` (the ship velocity over
ground CODAS added), ``pg``, ``pflag``, ``heading``, ``num_pings`` and configuration variables
(``ensemble_seconds``, ``transducer_depth`` ... on ``num_configs``). The data model wants the
velocity **relative to the ship**, so :func:`read_codas_shortform` returns
``u = u_abs − uship``, ``v = v_abs − vship`` (NaN where the ship velocity is missing). These are
the velocities *as CODAS processed them* (edited, heading-corrected and with any calibration
rotation and scale already applied), not the raw gyro-referenced ones; the attributes say so.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from adcpkit._version import __version__
from adcpkit.core.missing import uv_missing
from adcpkit.core.schema import CONVENTIONS
from adcpkit.core.schema import cf_attrs as _attrs
from adcpkit.core.timeutil import time_from_dday
from adcpkit.exceptions import AdcpkitError, CruiseQualityWarning
from adcpkit.io.assemble import coords_from_times, finish_cruise, unwrap_lon

__all__ = ["CodasFormatError", "read_codas_nav", "read_codas_btm", "read_fix_file",
           "read_ens_hcorr", "read_codas_shortform"]

_BAD = 1e37


class CodasFormatError(AdcpkitError):
    """A CODAS file that does not have the documented layout (too few columns, no data)."""


def _lines(path) -> tuple[Path, list[str]]:
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileNotFoundError(f"no CODAS file at {p}")
    return p, p.read_text(encoding="ascii", errors="replace").splitlines()


def _is_comment(line: str) -> bool:
    s = line.lstrip()
    return s.startswith("%") or s.startswith("#")


def _table(p: Path, lines: list[str], ncols: int, what: str, gap_marker: bool = False):
    """(array (n, >= ncols), segment numbers, header lines) from whitespace columns."""
    rows, seg, header = [], [], []
    k = 0
    width = None
    for i, line in enumerate(lines):
        s = line.strip()
        if not s:
            continue
        if gap_marker and s == "%":
            k += 1
            continue
        if _is_comment(s):
            header.append(s)
            continue
        parts = s.split()
        if len(parts) < ncols:
            raise CodasFormatError(f"{p}, line {i + 1}: {len(parts)} columns, {what} needs at least "
                                   f"{ncols}: {s[:60]!r}")
        try:
            vals = [float(x) for x in parts]
        except ValueError as exc:
            raise CodasFormatError(f"{p}, line {i + 1}: not numbers: {s[:60]!r}") from exc
        width = len(vals) if width is None else min(width, len(vals))
        rows.append(vals)
        seg.append(k)
    if not rows:
        raise CodasFormatError(f"{p} holds no data lines ({what})")
    arr = np.array([r[:width] for r in rows], float)
    arr[np.abs(arr) >= _BAD] = np.nan
    return arr, np.array(seg, np.int32), header




def _coords(dday: np.ndarray, dim: str, yearbase: int | None) -> dict:
    coords = {"dday": (dim, dday, _attrs("days", "decimal day since yearbase-01-01 00:00 UTC"))}
    if yearbase is not None:
        coords[dim] = (dim, time_from_dday(dday, int(yearbase)), _attrs(None, "UTC time", "time"))
    return coords


def _file_attrs(p: Path, what: str, yearbase: int | None, header: list[str]) -> dict:
    a = {"source_file": str(p), "codas_product": what, "Conventions": CONVENTIONS,
         "adcpkit_version": __version__}
    if yearbase is not None:
        a["yearbase"] = int(yearbase)
    if header:
        a["codas_header"] = "\n".join(header)
    return a


def read_codas_nav(path: str | os.PathLike, *, yearbase: int | None = None) -> xr.Dataset:
    """Read an ``adcpsect`` ``.nav`` file: ship velocity relative to the reference layer.

    Parameters
    ----------
    path : str or path-like
        Text file ``dday u v [...]`` (days, m/s, m/s); ``%``/``#`` comments. Never modified.
    yearbase : int, optional, keyword-only
        Year base of ``dday``; gives a ``time`` coordinate (UTC).

    Returns
    -------
    xarray.Dataset
        Dim ``time`` with coordinate ``dday`` (days; and ``time`` with `yearbase`);
        ``u_ship_water``, ``v_ship_water`` (m/s): eastward, northward ship velocity relative to
        the reference layer (``U_R = −S``).

    Raises
    ------
    CodasFormatError
        Fewer than 3 columns, non-numeric lines, or no data.
    """
    p, lines = _lines(path)
    a, _, header = _table(p, lines, 3, "an adcpsect .nav file (dday u v)")
    data = {
        "u_ship_water": ("time", a[:, 1], _attrs("m s-1", "eastward ship velocity relative to the reference layer")),
        "v_ship_water": ("time", a[:, 2], _attrs("m s-1", "northward ship velocity relative to the reference layer")),
    }
    ds = xr.Dataset(data, coords=_coords(a[:, 0], "time", yearbase))
    ds.attrs = _file_attrs(p, "adcpsect .nav (ship velocity relative to the reference layer, U_R = -S)",
                           yearbase, header)
    return ds


def read_codas_btm(path: str | os.PathLike, *, yearbase: int | None = None) -> xr.Dataset:
    """Read a ``lst_btrk`` ``.btm`` file: bottom-track ship velocity over the ground.

    Parameters
    ----------
    path : str or path-like
        Text file ``dday u v depth`` (days, m/s, m/s, m); a line of just ``%`` marks a gap;
        other ``%``/``#`` lines are comments. Never modified.
    yearbase : int, optional, keyword-only
        Year base of ``dday``; gives a ``time`` coordinate (UTC).

    Returns
    -------
    xarray.Dataset
        Dim ``time`` with ``dday`` (days; and ``time`` with `yearbase`); ``bt_u``, ``bt_v``
        (m/s, ship velocity over ground), ``bt_depth`` (m), ``segment`` (0, 1, ...: incremented
        at every gap line).

    Raises
    ------
    CodasFormatError
        Fewer than 4 columns, non-numeric lines, or no data.
    """
    p, lines = _lines(path)
    a, seg, header = _table(p, lines, 4, "a lst_btrk .btm file (dday u v depth)", gap_marker=True)
    seg = seg - seg[0]
    data = {
        "bt_u": ("time", a[:, 1], _attrs("m s-1", "eastward ship velocity over ground from bottom track")),
        "bt_v": ("time", a[:, 2], _attrs("m s-1", "northward ship velocity over ground from bottom track")),
        "bt_depth": ("time", a[:, 3], _attrs("m", "water depth from bottom track", "sea_floor_depth_below_sea_surface")),
        "segment": ("time", seg, _attrs("1", "bottom-track segment number (a '%' line in the file starts a new one)")),
    }
    ds = xr.Dataset(data, coords=_coords(a[:, 0], "time", yearbase))
    ds.attrs = _file_attrs(p, "lst_btrk .btm (bottom-track ship velocity over ground)", yearbase, header)
    return ds


def read_fix_file(path: str | os.PathLike, *, yearbase: int | None = None) -> xr.Dataset:
    """Read a CODAS fix file ``dday lon lat`` (``.gps``, ``.agt``, ...).

    Parameters
    ----------
    path : str or path-like
        Text file ``dday lon lat`` (days, degrees east, degrees north); ``%``/``#`` comments.
        Never modified.
    yearbase : int, optional, keyword-only
        Year base of ``dday``; gives a ``fix_time`` coordinate (UTC).

    Returns
    -------
    xarray.Dataset
        Dim ``fix_time`` with ``dday`` (days; and ``fix_time`` with `yearbase`); ``fix_lon``
        (degrees east, unwrapped across the dateline), ``fix_lat`` (degrees north).

    Raises
    ------
    CodasFormatError
        Fewer than 3 columns, non-numeric lines, or no data.
    """
    p, lines = _lines(path)
    a, _, header = _table(p, lines, 3, "a fix file (dday lon lat)")
    lon = unwrap_lon(a[:, 1])
    data = {
        "fix_lon": ("fix_time", lon, _attrs("degrees_east", "longitude of fix (unwrapped)", "longitude")),
        "fix_lat": ("fix_time", a[:, 2], _attrs("degrees_north", "latitude of fix", "latitude")),
    }
    ds = xr.Dataset(data, coords=_coords(a[:, 0], "fix_time", yearbase))
    ds.attrs = _file_attrs(p, "fix file (dday lon lat)", yearbase, header)
    return ds


def read_ens_hcorr(path: str | os.PathLike, *, yearbase: int | None = None) -> xr.Dataset:
    """Read a CODAS ``ens_hcorr.asc`` heading-correction file (7 or 8 columns).

    Parameters
    ----------
    path : str or path-like
        ``#`` header lines, then ``dday mean_hdg last_hdg mean_dh std_dh num badflag
        [npersist|source]`` (days; degrees; degrees; degrees; degrees; count; flag; count or
        flag). Never modified.
    yearbase : int, optional, keyword-only
        Year base of ``dday``; gives a ``time`` coordinate (UTC).

    Returns
    -------
    xarray.Dataset
        Dim ``time`` with ``dday`` (days, ensemble end; and ``time`` with `yearbase`);
        ``heading_mean``, ``heading_last`` (degrees, gyro), ``dh`` (degrees, gyro − accurate,
        NaN where the ensemble is flagged bad and was not filled), ``dh_recorded`` (degrees, as
        in the file), ``dh_std`` (degrees), ``n_samples``, ``badflag``, and ``npersist`` or
        ``source`` from an 8th column.

    Raises
    ------
    CodasFormatError
        Fewer than 7 columns, non-numeric lines, or no data.
    """
    p, lines = _lines(path)
    a, _, header = _table(p, lines, 7, "ens_hcorr.asc (7 or 8 columns)")
    bad = np.nan_to_num(a[:, 6], nan=1.0) != 0
    dh = a[:, 3].copy()
    data = {
        "heading_mean": ("time", a[:, 1], _attrs("degree", "gyro heading, ensemble mean", "platform_orientation")),
        "heading_last": ("time", a[:, 2], _attrs("degree", "gyro heading, last of the ensemble", "platform_orientation")),
        "dh_recorded": ("time", a[:, 3], _attrs("degree", "heading correction gyro - accurate, as recorded")),
        "dh_std": ("time", a[:, 4], _attrs("degree", "standard deviation of dh within the ensemble")),
        "n_samples": ("time", a[:, 5], _attrs("1", "attitude samples accepted in the ensemble")),
        "badflag": ("time", a[:, 6].astype(np.int32), _attrs("1", "1 where the ensemble's own attitude value was not used")),
    }
    filled = np.zeros(a.shape[0], bool)
    if a.shape[1] >= 8:
        is_source = any("source" in h.lower() for h in header)
        name = "source" if is_source else "npersist"
        long = ("source of dh: 0 attitude, 1 interpolated, 2 model, -1 none" if is_source
                else "number of ensembles the last good dh was persisted (CODAS Npersist)")
        data[name] = ("time", a[:, 7].astype(np.int32), _attrs("1", long))
        if is_source:
            filled = np.isin(a[:, 7], (1, 2))
    dh[bad & ~filled] = np.nan
    data["dh"] = ("time", dh, _attrs("degree", "heading correction gyro - accurate heading",
                                     comment="NaN where badflag is set and the value was not filled "
                                             "(CODAS writes 0 there, pitfall 12)"))
    ds = xr.Dataset(data, coords=_coords(a[:, 0], "time", yearbase))
    ds.attrs = _file_attrs(p, "ens_hcorr.asc (heading correction, dh = gyro - accurate)", yearbase, header)
    return ds


def _yearbase_from_units(units: str) -> int | None:
    m = re.search(r"since\s+(\d{4})-", units or "")
    return int(m.group(1)) if m else None


def _find_ensemble_seconds(nc: xr.Dataset, dday: np.ndarray) -> np.ndarray:
    """Averaging interval of each ensemble, s: the file's ``ensemble_seconds`` (per
    configuration with ``index_config_start``), else the median spacing (300 s for one)."""
    n = dday.size
    ens_s = None
    if "ensemble_seconds" in nc:
        es = nc["ensemble_seconds"].values.astype(float).ravel()
        if "index_config_start" in nc and es.size > 1:
            idx = nc["index_config_start"].values.astype(int)
            per = np.empty(n)
            for k, i0 in enumerate(idx):
                per[i0:] = es[k]
            ens_s = per
        elif es.size:
            ens_s = np.full(n, es[0])
    if ens_s is None or not np.all(np.isfinite(ens_s)):
        step = float(np.median(np.diff(dday)) * 86400.0) if n > 1 else 300.0
        ens_s = np.full(n, step)
    return ens_s


def _find_start_times(time: np.ndarray, ens_s: np.ndarray) -> np.ndarray:
    """``time_start``: the previous ensemble's end when contiguous, else `ens_s` earlier."""
    # ensembles averaged back to back: start at the previous end when the spacing is at most
    # 1.5 averaging intervals (shorter ensembles, e.g. in bottom-track runs, stay short)
    t_ns = time.astype("datetime64[ns]").astype(np.int64)
    start_ns = t_ns - np.rint(ens_s * 1e9).astype(np.int64)
    if t_ns.size > 1:
        d = np.diff(t_ns)
        contiguous = (d > 0) & (d <= 1.5 * ens_s[1:] * 1e9)
        start_ns[1:] = np.where(contiguous, t_ns[:-1], start_ns[1:])
    return start_ns.astype("datetime64[ns]")


def _median_bin_depths(depth2: np.ndarray, p: Path) -> np.ndarray:
    """One depth per bin: the median over time of (time, bin) depths, with a warning when they
    vary by more than 1 m."""
    if depth2.ndim != 2:
        return depth2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        depth = np.nanmedian(depth2, axis=0)
        spread = np.nanmax(depth2, axis=0) - np.nanmin(depth2, axis=0)
    if np.nanmax(spread) > 1.0:
        warnings.warn(f"{p}: bin depths vary along the cruise by up to {np.nanmax(spread):.1f} m "
                      "(configuration changes?); the median depth of each bin is used",
                      CruiseQualityWarning, stacklevel=3)
    return depth


def read_codas_shortform(path: str | os.PathLike, *, cruise_id: str | None = None,
                         instrument: str | None = None) -> xr.Dataset:
    """Read a UHDAS/CODAS short-form netCDF (``adcp_nc.py``) into a cruise Dataset.

    Parameters
    ----------
    path : str or path-like
        The short-form file (``contour/<sonar>.nc``). Read fully into memory and closed; never
        modified.
    cruise_id : str, optional, keyword-only
        Cruise name (default: the file's ``cruise_id`` attribute, else the file name).
    instrument : str, optional, keyword-only
        Sonar name (default: the file's ``sonar`` attribute, e.g. ``os75nb``).

    Returns
    -------
    xarray.Dataset
        A cruise Dataset (passes :func:`adcpkit.check_cruise`): ``u``, ``v`` (m/s, water
        relative to the ship: absolute minus ``uship``/``vship``), ``u_absolute``,
        ``v_absolute`` (m/s, as in the file), ``uship``, ``vship`` (m/s), ``pg`` (percent),
        ``heading`` (degrees), ``lon``, ``lat`` (degrees, ensemble end), ``time`` (ensemble end,
        UTC), ``time_start`` (the previous ensemble's end when the ensembles are contiguous,
        spacing up to 1.5 times the configured ``ensemble_seconds``, else ``time`` minus that
        interval; without the configuration the median spacing), ``depth`` (m, the median over time of the file's depth), and
        attributes ``yearbase``, ``instrument``, ``ensemble_seconds``, ``cruise_id``,
        ``source``, ``history``.

    Raises
    ------
    CodasFormatError
        A required variable (time, lon, lat, depth, u, v, uship, vship) is missing or the time
        units give no year base.

    Warns
    -----
    CruiseQualityWarning
        Bin depths that vary along the cruise by more than 1 m (one ``depth`` is kept).
    """
    p = Path(os.fspath(path))
    if not p.is_file():
        raise FileNotFoundError(f"no short-form netCDF at {p}")
    with xr.open_dataset(p, decode_times=False, mask_and_scale=True) as src:
        nc = src.load()
    missing = [k for k in ("time", "lon", "lat", "depth", "u", "v", "uship", "vship") if k not in nc]
    if missing:
        raise CodasFormatError(f"{p} lacks {missing}; is it a CODAS short-form file (adcp_nc.py)?")

    def arr(name):
        x = nc[name].values.astype(float)
        x[~np.isfinite(x) | (np.abs(x) >= _BAD)] = np.nan
        return x

    yb = nc.attrs.get("yearbase")
    yb = int(yb) if yb is not None else _yearbase_from_units(nc["time"].attrs.get("units", ""))
    if yb is None:
        raise CodasFormatError(f"{p}: no yearbase attribute and no 'days since YYYY-...' time units")
    dday = nc["time"].values.astype(float)
    time = time_from_dday(dday, yb)
    ens_s = _find_ensemble_seconds(nc, dday)
    time_start = _find_start_times(time, ens_s)
    depth = _median_bin_depths(arr("depth"), p)
    u_abs, v_abs = arr("u"), arr("v")
    us, vs = arr("uship"), arr("vship")
    u, v = uv_missing(u_abs - us[:, None], v_abs - vs[:, None])
    comment = ("water velocity relative to the ship = CODAS absolute velocity minus uship/vship; "
               "as CODAS processed it (edited, heading-corrected, calibration applied)")
    data = {
        "time_start": ("time", time_start, _attrs(None, "start time of ensemble (UTC)")),
        "depth": ("depth_cell", depth, _attrs("m", "depth of bin centre, positive down", "depth", positive="down")),
        "u": (("time", "depth_cell"), u, _attrs("m s-1", "eastward water velocity relative to the ship", comment=comment)),
        "v": (("time", "depth_cell"), v, _attrs("m s-1", "northward water velocity relative to the ship", comment=comment)),
        "u_absolute": (("time", "depth_cell"), u_abs, _attrs("m s-1", "eastward absolute water velocity (CODAS u)")),
        "v_absolute": (("time", "depth_cell"), v_abs, _attrs("m s-1", "northward absolute water velocity (CODAS v)")),
        "uship": ("time", us, _attrs("m s-1", "eastward ship velocity over ground used by CODAS")),
        "vship": ("time", vs, _attrs("m s-1", "northward ship velocity over ground used by CODAS")),
        "lon": ("time", unwrap_lon(arr("lon")), _attrs("degrees_east", "longitude at ensemble end (unwrapped)", "longitude")),
        "lat": ("time", arr("lat"), _attrs("degrees_north", "latitude at ensemble end", "latitude")),
    }
    if "heading" in nc:
        data["heading"] = ("time", arr("heading") % 360.0, _attrs(
            "degree", "ship heading (CODAS), clockwise from true north", "platform_orientation"))
    else:
        raise CodasFormatError(f"{p} has no 'heading' variable")
    if "pg" in nc:
        pg = np.clip(np.nan_to_num(arr("pg"), nan=0.0), 0, 100).astype(np.int8)
        data["pg"] = (("time", "depth_cell"), pg, _attrs("percent", "percent good pings"))
    if "pflag" in nc:
        data["pflag"] = (("time", "depth_cell"), np.nan_to_num(arr("pflag"), nan=0).astype(np.int8),
                         _attrs("1", "CODAS editing flags (0 good)"))
    if "num_pings" in nc:
        data["num_pings"] = ("time", arr("num_pings"), _attrs("1", "pings averaged per ensemble"))
    attrs = {
        "title": f"CODAS short-form cruise {cruise_id or nc.attrs.get('cruise_id', p.stem)}",
        "cruise_id": str(cruise_id or nc.attrs.get("cruise_id", p.stem)),
        "instrument": str(instrument or nc.attrs.get("sonar", "")),
        "yearbase": int(yb),
        "ensemble_seconds": float(np.median(ens_s)),
        "time_stamp_rule": "CODAS: ensemble end; time_start the previous end when contiguous",
        "source": str(p),
        "source_program": "CODAS short form (adcp_nc.py)",
        "velocity_conversion": "u, v = absolute u, v minus uship, vship (water relative to the ship)",
    }
    return finish_cruise(data, coords_from_times(time, depth.size), attrs,
                         f"adcpkit.io.codas.read_codas_shortform({p.name!r})")
