"""The cruise Dataset from PD0 profiles: the steps :func:`adcpkit.io.vmdas.read_vmdas` and
:func:`adcpkit.io.winriver.read_winriver` share.

- :func:`rotate_to_earth`: velocity and bottom-track velocity in earth coordinates (beam and
  instrument coordinates through :func:`adcpkit.io.transform.earth_from_beam`, ship coordinates
  by the heading alone, earth coordinates as recorded);
- :func:`variables_from_profile`: ``u``, ``v`` (water relative to the ship), ``pg``, and from
  bottom track ``bt_u``, ``bt_v`` (ship over ground: minus the RDI bottom-track velocity) and
  ``bt_depth``; :func:`depth_from_cells`: ``depth`` of the cells (on (time, depth_cell) when the
  cells adapt, :func:`cells_adapt`; :func:`cell_reach` for the side-lobe cut);
  :func:`assemble_profile` all
  of them at once, with ``time_start``, as the :class:`ProfileOptions` say;
- :func:`variables_from_positions`, :func:`variables_from_fixes`, :func:`coords_from_times`:
  positions, GPS fixes and the ``time``/``depth_cell`` coordinates;
- :func:`attrs_from_instrument`, :func:`instrument_name`, :func:`yearbase_from_times`: attributes;
- :func:`finish_cruise`: the checked cruise Dataset (CF attributes, ``dday``, history);
- :func:`unwrap_lon`, :func:`sort_unique`: small array steps of both readers.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import xarray as xr

from adcpkit._version import __version__
from adcpkit.core.missing import uv_missing
from adcpkit.core.schema import CONVENTIONS, append_history, cf_attrs, check_cruise, with_cf_attrs, with_dday
from adcpkit.exceptions import AdcpkitError
from adcpkit.io.transform import earth_from_beam, earth_from_instrument

__all__ = ["ProfileOptions", "VmDasError", "assemble_profile", "attrs_from_instrument", "cell_geometry", "cell_reach", "cells_adapt",
           "coords_from_times", "depth_from_cells", "finish_cruise", "instrument_name", "rotate_to_earth", "sort_unique", "unwrap_lon",
           "variables_from_fixes", "variables_from_positions", "variables_from_profile", "yearbase_from_times"]


class VmDasError(AdcpkitError):
    """VmDas input that cannot make a cruise (no PD0 file, mixed configurations, no clock).

    The assembly steps raise it for WinRiver files too (an up-looking instrument); it is
    importable from :mod:`adcpkit.io.vmdas`.
    """


# ---------------------------------------------------------------------------------------------
# small array steps


def unwrap_lon(lon: np.ndarray) -> np.ndarray:
    """Longitudes unwrapped across the dateline (no jump larger than 180° between the finite
    values), NaN kept.

    Parameters
    ----------
    lon : array-like
        Longitudes in time order, degrees east.

    Returns
    -------
    numpy.ndarray
        A new float array, degrees east; the first finite value is unchanged.
    """
    lon = np.asarray(lon, float).copy()
    ok = np.isfinite(lon)
    if ok.sum() > 1:
        lon[ok] = np.unwrap(lon[ok], period=360.0)
    return lon


def sort_unique(t_ns: np.ndarray, *arrays):
    """Samples sorted by time with the invalid times and the repeated times dropped.

    Parameters
    ----------
    t_ns : numpy.ndarray
        Times, int64 ns (the int64 minimum: no time, dropped).
    *arrays : numpy.ndarray
        Values of the same length.

    Returns
    -------
    (numpy.ndarray, list of numpy.ndarray)
        The times, increasing, and the values at them (the first of each repeated time).
    """
    ok = t_ns > np.iinfo(np.int64).min
    t_ns = t_ns[ok]
    arrays = [a[ok] for a in arrays]
    order = np.argsort(t_ns, kind="stable")
    t_ns = t_ns[order]
    keep = np.ones(t_ns.size, bool)
    keep[1:] = t_ns[1:] != t_ns[:-1]
    return t_ns[keep], [a[order][keep] for a in arrays]


def yearbase_from_times(t_ns: np.ndarray) -> int:
    """The year of the first time `t_ns` (int64 ns), the cruise's ``yearbase``."""
    return int(t_ns[0].astype("datetime64[ns]").astype("datetime64[Y]").astype(int) + 1970)


# ---------------------------------------------------------------------------------------------
# velocities and cells


def rotate_to_earth(ds: xr.Dataset, heading_deg: np.ndarray, alignment: float | None,
                     use_tilts: bool) -> tuple[xr.Dataset, str]:
    """`ds` with ``velocity`` and ``bt_velocity`` in earth coordinates, and how.

    Parameters
    ----------
    ds : xarray.Dataset
        A :func:`~adcpkit.io.pd0.read_pd0` Dataset (attribute ``coordinate_system``).
    heading_deg : numpy.ndarray
        Heading of each ensemble, degrees clockwise from north.
    alignment : float or None
        Transducer alignment, degrees clockwise (None: the file's EA for beam and instrument
        coordinates, 0 for ship coordinates).
    use_tilts : bool
        Use pitch and roll when rotating beam or instrument coordinates.

    Returns
    -------
    (xarray.Dataset, str)
        The Dataset (as recorded for earth coordinates) and a description of the rotation.

    Raises
    ------
    VmDasError
        An unknown coordinate system.
    """
    cs = ds.attrs.get("coordinate_system")
    if cs == "earth":
        return ds, "earth coordinates as recorded"
    if cs in ("beam", "instrument"):
        out = earth_from_beam(ds, heading=heading_deg, alignment=alignment, use_tilts=use_tilts)
        return out, out.attrs["transform_history"]
    if cs == "ship":
        align = 0.0 if alignment is None else float(alignment)
        out = ds.copy()
        for name in ("velocity", "bt_velocity"):
            if name not in ds:
                continue
            v = ds[name].transpose("time", ..., "beam").values.astype(float)
            e = earth_from_instrument(v, heading_deg, 0.0, 0.0, alignment=align, gimbal_pitch=False)
            out[name] = (ds[name].transpose("time", ..., "beam").dims, e.astype(ds[name].dtype),
                         dict(ds[name].attrs))
        out.attrs["coordinate_system"] = "earth"
        return out, f"ship coordinates rotated to earth with heading + {align:g} degrees"
    raise VmDasError(f"unknown coordinate system {cs!r} in {ds.attrs.get('source_file')}")


def cell_reach(ds: xr.Dataset) -> np.ndarray:
    """(time, depth_cell) distance from the transducer to the far edge of each cell, m: the
    cell-centre distance plus half a cell, per ensemble where the cells change (``distance``,
    ``cell_size`` on ``time``), else the same for every ensemble; NaN beyond an ensemble's cells.

    Parameters
    ----------
    ds : xarray.Dataset
        A :func:`~adcpkit.io.pd0.read_pd0` Dataset.
    """
    n = ds.sizes["time"]
    if "distance" in ds:
        dist = ds["distance"].transpose("time", "depth_cell").values.astype(float)
    else:
        dist = np.broadcast_to(ds["cell_distance"].values.astype(float), (n, ds.sizes["depth_cell"]))
    size = (ds["cell_size"].values.astype(float) if "cell_size" in ds and ds["cell_size"].dims == ("time",)
            else np.full(n, float(ds.attrs.get("cell_size", 0.0))))
    return dist + 0.5 * size[:, None]


def _below_bottom(ds: xr.Dataset) -> np.ndarray:
    """(time, depth_cell) True for the cells reaching deeper than the shallowest beam's bottom
    range times cos(beam angle) (side-lobe contamination), with each ensemble's own cells."""
    r = ds["bt_range"].transpose("time", "beam").values.astype(float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        rmin = np.nanmin(r, axis=1)
    cut = rmin * np.cos(np.deg2rad(float(ds.attrs.get("beam_angle", 20.0))))
    with np.errstate(invalid="ignore"):
        return np.isfinite(cut)[:, None] & (cell_reach(ds) > cut[:, None])


def _percent_good(ds: xr.Dataset) -> tuple:
    """The ``pg`` variable: for beam data the minimum over the beams, else 3-beam plus 4-beam
    solutions."""
    pgr = ds["percent_good"].transpose("time", "depth_cell", "beam").values.astype(float)
    if ds.attrs.get("_original_coordinates", ds.attrs.get("coordinate_system")) == "beam":
        pg = np.nanmin(pgr, axis=-1)
        how = "minimum over the beams of the beam percent good"
    else:
        pg = pgr[..., 0] + pgr[..., 3]
        how = "3-beam plus 4-beam solutions (percent-good fields 1 and 4)"
    pg = np.clip(np.nan_to_num(pg, nan=0.0), 0, 100).astype(np.int8)
    return (("time", "depth_cell"), pg, cf_attrs("percent", "percent good pings", comment=how))


def _bottom_track(ds: xr.Dataset) -> dict:
    """``bt_u``, ``bt_v`` (minus the RDI bottom-track velocity) and ``bt_depth``."""
    data = {}
    btv = ds["bt_velocity"].transpose("time", "beam").values.astype(float)
    bu, bv = uv_missing(-btv[:, 0], -btv[:, 1])
    comment = "minus the RDI bottom-track velocity (bottom relative to the instrument)"
    data["bt_u"] = ("time", bu, cf_attrs("m s-1", "eastward ship velocity over ground from bottom track",
                                         comment=comment))
    data["bt_v"] = ("time", bv, cf_attrs("m s-1", "northward ship velocity over ground from bottom track",
                                         comment=comment))
    if "bt_range" in ds:
        r = ds["bt_range"].transpose("time", "beam").values.astype(float)
        nvalid = np.isfinite(r).sum(axis=1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            depth = np.nanmean(r, axis=1)
        depth[nvalid < min(3, r.shape[1])] = np.nan
        data["bt_depth"] = ("time", depth, cf_attrs(
            "m", "water depth from bottom track, below transducer", "sea_floor_depth_below_sea_surface",
            comment="mean of the vertical beam ranges (at least 3 beams), below the transducer"))
    return data


def variables_from_profile(ds: xr.Dataset, mask_below_bottom: bool = False) -> dict:
    """u, v, pg, bt_u, bt_v, bt_depth from an earth-coordinate PD0 Dataset.

    Parameters
    ----------
    ds : xarray.Dataset
        The Dataset of :func:`rotate_to_earth` (attribute ``_original_coordinates``: the
        coordinate system recorded, which decides how ``pg`` is formed).
    mask_below_bottom : bool
        Mask in u and v the cells reaching deeper than the shallowest beam's bottom range times
        cos(beam angle) (side-lobe contamination).

    Returns
    -------
    dict
        ``name -> (dims, values, attrs)``: ``u``, ``v`` (m/s, water relative to the ship),
        ``pg`` (percent) when the file has percent good, ``bt_u``, ``bt_v`` (m/s, ship over
        ground) and ``bt_depth`` (m below the transducer) when it has bottom track.
    """
    vel = ds["velocity"].transpose("time", "depth_cell", "beam").values
    u, v = uv_missing(vel[..., 0].astype(float), vel[..., 1].astype(float))
    if mask_below_bottom and "bt_range" in ds:
        below = _below_bottom(ds)
        u[below] = np.nan
        v[below] = np.nan
    data = {
        "u": (("time", "depth_cell"), u,
              cf_attrs("m s-1", "eastward water velocity relative to the ship (gyro heading)")),
        "v": (("time", "depth_cell"), v,
              cf_attrs("m s-1", "northward water velocity relative to the ship (gyro heading)")),
    }
    if "percent_good" in ds:
        data["pg"] = _percent_good(ds)
    if "bt_velocity" in ds:
        data.update(_bottom_track(ds))
    return data


def cells_adapt(ds: xr.Dataset) -> bool:
    """True when the cell count or size of a :func:`~adcpkit.io.pd0.read_pd0` Dataset changes
    from ensemble to ensemble (adaptive cells of river instruments)."""
    return any(k in ds and ds[k].dims == ("time",) and ds.sizes["time"] and np.ptp(ds[k].values) > 0
               for k in ("n_cells_used", "cell_size"))


def cell_geometry(ds: xr.Dataset) -> str:
    """How the cells of a :func:`~adcpkit.io.pd0.read_pd0` Dataset are laid out, for the
    cruise's ``cell_geometry`` attribute: "fixed", or "per ensemble (adaptive: N cell sizes
    a-b m, M cell counts c-d)"."""
    if not cells_adapt(ds):
        return "fixed"
    size = np.unique(ds["cell_size"].values.astype(float))
    count = (np.unique(ds["n_cells_used"].values) if "n_cells_used" in ds
             else np.array([ds.sizes["depth_cell"]]))
    return (f"per ensemble (adaptive: {size.size} cell sizes {size.min():g}-{size.max():g} m, "
            f"{count.size} cell counts {int(count.min())}-{int(count.max())})")


def depth_from_cells(ds: xr.Dataset, transducer_depth: float | None) -> tuple[np.ndarray, float]:
    """Depth of the cell centres below the surface, m, and the transducer depth used.

    Parameters
    ----------
    ds : xarray.Dataset
        A :func:`~adcpkit.io.pd0.read_pd0` Dataset.
    transducer_depth : float or None
        Transducer depth, m (None: the median of the variable leader's, else 0).

    Returns
    -------
    (numpy.ndarray, float)
        ``transducer_depth + cell_distance`` (depth_cell,), or with adaptive cells
        (:func:`cells_adapt`) ``transducer_depth + distance`` (time, depth_cell), NaN beyond each
        ensemble's cells (the data model's per-ensemble cells, never re-binned); and the
        transducer depth.

    Raises
    ------
    VmDasError
        An up-looking instrument.
    """
    if transducer_depth is None:
        if "transducer_depth" in ds:
            td = ds["transducer_depth"].values.astype(float)
            td = td[np.isfinite(td)]
            transducer_depth = float(np.median(td)) if td.size else 0.0
        else:
            transducer_depth = 0.0
    dist = ds["cell_distance"].values.astype(float)
    up = (ds["orientation"].values.astype(str) == "up").any() if "orientation" in ds else \
        ds.attrs.get("orientation", "down") == "up"
    if up:
        raise VmDasError("an up-looking instrument is not a shipboard ADCP (the orientation "
                         "variable says 'up'); depth is undefined here")
    if cells_adapt(ds):
        d2 = ds["distance"].transpose("time", "depth_cell").values.astype(float)
        return float(transducer_depth) + d2, float(transducer_depth)
    return float(transducer_depth) + dist, float(transducer_depth)


@dataclass(frozen=True, slots=True)
class ProfileOptions:
    """How the profiles of a PD0 file become the cruise's profile variables (the keywords of
    :func:`~adcpkit.io.vmdas.read_vmdas` and :func:`~adcpkit.io.winriver.read_winriver` that
    travel together to :func:`assemble_profile`).

    Attributes
    ----------
    alignment : float or None
        Transducer alignment, degrees clockwise, used when rotating beam or instrument
        coordinates (None: the file's EA) or ship coordinates (None: 0) to earth; ignored for
        earth coordinates.
    use_tilts : bool
        Use pitch and roll in the rotation of beam or instrument coordinates (default True).
    transducer_depth : float or None
        Transducer depth below the surface, m, added to the cell distances (None: the median of
        the variable leader's).
    mask_below_bottom : bool
        Mask (NaN) in u and v the cells reaching deeper than the shallowest beam's bottom-track
        range times cos(beam angle) (default False; read_winriver's default is True).
    """

    alignment: float | None = None
    use_tilts: bool = True
    transducer_depth: float | None = None
    mask_below_bottom: bool = False


def assemble_profile(raw: xr.Dataset, heading_deg: np.ndarray, start_ns: np.ndarray,
                       options: ProfileOptions) -> tuple[dict, str, float]:
    """The profile variables of a PD0 cruise in earth coordinates, ``time_start`` and ``depth``.

    Parameters
    ----------
    raw : xarray.Dataset
        A :func:`~adcpkit.io.pd0.read_pd0` Dataset in ensemble order.
    heading_deg : numpy.ndarray
        Heading of the rotation to earth, degrees clockwise from north.
    start_ns : numpy.ndarray
        Start time of each ensemble, int64 ns UTC.
    options : ProfileOptions
        Alignment, tilts, transducer depth, masking below the bottom.

    Returns
    -------
    (dict, str, float)
        ``name -> (dims, values, attrs)`` (:func:`variables_from_profile`, then ``time_start`` and
        ``depth``), the description of the rotation (:func:`rotate_to_earth`), and the
        transducer depth, m (:func:`depth_from_cells`).
    """
    raw2 = raw.copy()
    raw2.attrs = dict(raw.attrs)
    raw2.attrs["_original_coordinates"] = raw.attrs.get("coordinate_system")
    earth, transform = rotate_to_earth(raw2, heading_deg, options.alignment, options.use_tilts)
    data = variables_from_profile(earth, options.mask_below_bottom)
    depth, td = depth_from_cells(raw, options.transducer_depth)
    data["time_start"] = ("time", start_ns.astype("datetime64[ns]"), cf_attrs(None, "start time of ensemble (UTC)"))
    dims = ("depth_cell",) if depth.ndim == 1 else ("time", "depth_cell")
    comment = {} if depth.ndim == 1 else {"comment": "cells of each ensemble (adaptive cells), NaN beyond its last cell"}
    data["depth"] = (dims, depth, cf_attrs("m", "depth of bin centre, positive down", "depth", positive="down",
                                           **comment))
    if depth.ndim == 2:  # a cell beyond an ensemble's own cells has no velocity
        for name in ("u", "v"):
            data[name][1][~np.isfinite(depth)] = np.nan
    return data, transform, td


# ---------------------------------------------------------------------------------------------
# positions and coordinates


def variables_from_positions(lon, lat, lon_start, lat_start, comment: str | None = None) -> dict:
    """``lon``, ``lat`` (ensemble end) and ``lon_start``, ``lat_start`` on ``time``.

    Parameters
    ----------
    lon, lat, lon_start, lat_start : numpy.ndarray
        Degrees east (unwrapped) and north.
    comment : str, optional
        ``comment`` attribute of the four (how the positions were found).

    Returns
    -------
    dict
        ``name -> (dims, values, attrs)``.
    """
    extra = {} if comment is None else {"comment": comment}
    data = {}
    for name, vals, long in (("lon", lon, "longitude at ensemble end (unwrapped)"),
                             ("lat", lat, "latitude at ensemble end"),
                             ("lon_start", lon_start, "longitude at ensemble start (unwrapped)"),
                             ("lat_start", lat_start, "latitude at ensemble start")):
        unit = "degrees_east" if name.startswith("lon") else "degrees_north"
        std = "longitude" if name.startswith("lon") else "latitude"
        data[name] = ("time", vals, cf_attrs(unit, long, std, **extra))
    return data


def variables_from_fixes(t_ns: np.ndarray, lon, lat, quality, hdop) -> tuple[dict, dict]:
    """The GPS fixes on ``fix_time``: (data variables, coordinates).

    Parameters
    ----------
    t_ns : numpy.ndarray
        Fix times, int64 ns UTC, increasing.
    lon, lat : numpy.ndarray
        Degrees east (unwrapped) and north.
    quality, hdop : numpy.ndarray
        GGA fix quality and horizontal dilution of precision.

    Returns
    -------
    (dict, dict)
        ``fix_lon``, ``fix_lat``, ``fix_quality``, ``fix_hdop``; the ``fix_time`` coordinate.
    """
    coords = {"fix_time": ("fix_time", t_ns.astype("datetime64[ns]"), cf_attrs(None, "time of GPS fix (UTC)", "time"))}
    data = {
        "fix_lon": ("fix_time", lon, cf_attrs("degrees_east", "longitude of GPS fix (unwrapped)", "longitude")),
        "fix_lat": ("fix_time", lat, cf_attrs("degrees_north", "latitude of GPS fix", "latitude")),
        "fix_quality": ("fix_time", quality, cf_attrs("1", "GPS fix quality indicator (GGA convention)")),
        "fix_hdop": ("fix_time", hdop, cf_attrs("1", "horizontal dilution of precision")),
    }
    return data, coords


def coords_from_times(end_ns: np.ndarray, n_cells: int) -> dict:
    """The ``time`` (ensemble end, UTC; from int64 ns or datetime64) and ``depth_cell``
    (1-based, `n_cells` of them) coordinates."""
    return {
        "time": ("time", end_ns.astype("datetime64[ns]"), cf_attrs(None, "end time of ensemble (UTC)", "time")),
        "depth_cell": ("depth_cell", np.arange(1, n_cells + 1, dtype=np.int32),
                       cf_attrs("1", "depth cell (bin) number, 1-based")),
    }


# ---------------------------------------------------------------------------------------------
# attributes and the checked Dataset


#: Model prefixes of instruments CODAS has no name for, by firmware version (fixed-leader byte 2):
#: StreamPro 31, Explorer DVL 34, RiverRay 44, RiverPro 56.
_MODEL_BY_FIRMWARE = {31: "sp", 34: "ex", 44: "rr", 56: "rp"}


def instrument_name(attrs: dict, ping: str | None = None) -> str:
    """The sonar name as CODAS spells it (``wh300``, ``os75nb``, ``bb150``) from PD0 attributes.

    Parameters
    ----------
    attrs : dict
        Attributes of a :func:`~adcpkit.io.pd0.read_pd0` Dataset (``firmware_version``,
        ``frequency`` in kHz, ``profiling_mode``).
    ping : {"nb", "bb"}, optional
        Ping type of an Ocean Surveyor profile (default: from ``profiling_mode``: 10 is
        narrowband, 1 or 2 broadband).

    Returns
    -------
    str
        Model prefix (``wh`` Workhorse and Rio Grande, ``os`` Ocean Surveyor/Observer, ``bb``
        BroadBand, ``sv`` Sentinel V, ``pn`` Pinnacle, and the river and DVL instruments CODAS has
        no name for: ``sp`` StreamPro, ``rr`` RiverRay, ``rp`` RiverPro, ``ex`` Explorer),
        frequency in kHz, and for ``os`` the ping type.
    """
    fw = int(str(attrs.get("firmware_version", "0.0")).split(".")[0] or 0)
    freq = int(attrs.get("frequency", 0))
    if fw in (14, 23, 59):
        model = "os"
    elif fw in (47, 66):
        model = "sv"
    elif fw == 61:
        model = "pn"
    elif fw in _MODEL_BY_FIRMWARE:
        model = _MODEL_BY_FIRMWARE[fw]
    elif fw < 6:
        model = "bb"
    else:
        model = "wh"
    name = f"{model}{freq}"
    if model in ("os", "pn"):
        if ping is None:
            ping = "nb" if int(attrs.get("profiling_mode", 1)) == 10 else "bb"
        name += ping
    return name


def attrs_from_instrument(raw: xr.Dataset) -> dict:
    """``instrument_coordinate_system``, ``heading_alignment_ea``, ``heading_bias_eb`` (degrees)
    and ``firmware_version`` of a :func:`~adcpkit.io.pd0.read_pd0` Dataset."""
    return {
        "instrument_coordinate_system": str(raw.attrs.get("coordinate_system")),
        "heading_alignment_ea": float(raw.attrs.get("heading_alignment", 0.0)),
        "heading_bias_eb": float(raw.attrs.get("heading_bias", 0.0)),
        "firmware_version": str(raw.attrs.get("firmware_version", "")),
    }


def finish_cruise(data: dict, coords: dict, attrs: dict, history: str) -> xr.Dataset:
    """The checked cruise Dataset of `data` and `coords` (``name -> (dims, values, attrs)``).

    `attrs` get ``Conventions`` and ``adcpkit_version`` last; then the CF attributes of the data
    model, ``dday``, the `history` line, and :func:`adcpkit.check_cruise`.

    Raises
    ------
    CruiseFormatError
        (its subclasses) The Dataset is no valid cruise.
    """
    ds = xr.Dataset({k: xr.Variable(*v) for k, v in data.items()},
                    coords={k: xr.Variable(*v) for k, v in coords.items()})
    ds.attrs = {**attrs, "Conventions": CONVENTIONS, "adcpkit_version": __version__}
    ds = with_cf_attrs(ds)
    ds = with_dday(ds)
    ds = append_history(ds, history)
    return check_cruise(ds)
