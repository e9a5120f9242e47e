"""The cruise data model: one :class:`xarray.Dataset` per cruise.

The names, units, dimensions and sign conventions are documented in ``docs/data-model.md``;
this module holds the same table in code (:data:`VARIABLES`), fills CF attributes
(:func:`with_cf_attrs`), derives the ``dday`` coordinate (:func:`with_dday`) and guards the
model (:func:`check_cruise`).

Conventions, written once:

- velocities are m/s, complex ``U = u + i v`` (east, north);
- ``u``, ``v`` are water velocity **relative to the ship**, rotated to earth coordinates with the
  gyro heading; ``bt_u``, ``bt_v`` are **ship velocity over the ground** (same frame);
- headings are degrees **clockwise from true north**;
- ``time`` is the **end** of each ensemble (UTC), ``time_start`` its start;
- ``depth`` is metres, positive down, at bin centres; ``depth_cell`` is the 1-based bin number;
  ``depth`` is on ``depth_cell`` (fixed cells) or on (``time``, ``depth_cell``) (cells that
  change from ensemble to ensemble, NaN beyond each ensemble's last cell);
- longitude is degrees east and **continuous** along the cruise (unwrapped across the dateline).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import xarray as xr

from adcpkit.core.timeutil import dday_from_time
from adcpkit.exceptions import (
    CruiseFormatError,
    CruiseQualityWarning,
    MissingVariableError,
    PositionError,
    TimeOrderError,
    TimeSpanError,
    UnitsError,
)

__all__ = [
    "VarSpec",
    "VARIABLES",
    "REQUIRED_VARIABLES",
    "REQUIRED_ATTRS",
    "CONVENTIONS",
    "check_cruise",
    "MAX_SPAN_DAYS",
    "MAX_GAP_DAYS",
    "with_cf_attrs",
    "cf_attrs",
    "with_dday",
    "append_history",
]

CONVENTIONS = "CF-1.8"
#: Longest time span of one cruise that :func:`check_cruise` accepts by default, days.
MAX_SPAN_DAYS = 366.0
#: Longest gap between two ensembles of one cruise that :func:`check_cruise` accepts by default,
#: days.
MAX_GAP_DAYS = 31.0


@dataclass(frozen=True, slots=True)
class VarSpec:
    """Specification of one variable of the cruise data model.

    Attributes
    ----------
    dims : tuple of str
        Dimension names, in order.
    units : str
        UDUNITS string ("1" for dimensionless, "" for times encoded by xarray).
    long_name : str
        CF long name.
    standard_name : str or None
        CF standard name, where one exists.
    required : bool
        Whether :func:`check_cruise` requires the variable.
    alt_dims : tuple of tuple of str
        Other dimensions the variable may have (``depth`` on (time, depth_cell): cells that
        change from ensemble to ensemble).
    """

    dims: tuple[str, ...]
    units: str
    long_name: str
    standard_name: str | None = None
    required: bool = False
    alt_dims: tuple[tuple[str, ...], ...] = ()


VARIABLES: dict[str, VarSpec] = {
    # coordinates
    "time": VarSpec(("time",), "", "end time of ensemble (UTC)", "time", True),
    "depth_cell": VarSpec(("depth_cell",), "1", "depth cell (bin) number, 1-based", None, True),
    "dday": VarSpec(("time",), "days", "decimal day of ensemble end since yearbase-01-01 00:00 UTC"),
    "fix_time": VarSpec(("fix_time",), "", "time of GPS fix (UTC)", "time"),
    "attitude_time": VarSpec(("attitude_time",), "", "time of heading sample (UTC)", "time"),
    # ensembles
    "time_start": VarSpec(("time",), "", "start time of ensemble (UTC)", None, True),
    "depth": VarSpec(("depth_cell",), "m", "depth of bin centre, positive down", "depth", True,
                     (("time", "depth_cell"),)),
    "u": VarSpec(("time", "depth_cell"), "m s-1",
                 "eastward water velocity relative to the ship (gyro heading)", None, True),
    "v": VarSpec(("time", "depth_cell"), "m s-1",
                 "northward water velocity relative to the ship (gyro heading)", None, True),
    "pg": VarSpec(("time", "depth_cell"), "percent", "percent good pings"),
    "heading": VarSpec(("time",), "degree",
                       "gyro heading, ensemble circular mean, clockwise from true north",
                       "platform_orientation", True),
    "heading_attitude": VarSpec(("time",), "degree",
                                "GPS-attitude heading, ensemble circular mean, clockwise from true north",
                                "platform_orientation"),
    "bt_u": VarSpec(("time",), "m s-1", "eastward ship velocity over ground from bottom track"),
    "bt_v": VarSpec(("time",), "m s-1", "northward ship velocity over ground from bottom track"),
    "bt_depth": VarSpec(("time",), "m", "water depth from bottom track, below transducer",
                        "sea_floor_depth_below_sea_surface"),
    "lon": VarSpec(("time",), "degrees_east", "longitude at ensemble end (unwrapped)", "longitude", True),
    "lat": VarSpec(("time",), "degrees_north", "latitude at ensemble end", "latitude", True),
    "lon_start": VarSpec(("time",), "degrees_east", "longitude at ensemble start (unwrapped)", "longitude"),
    "lat_start": VarSpec(("time",), "degrees_north", "latitude at ensemble start", "latitude"),
    # fixes
    "fix_lon": VarSpec(("fix_time",), "degrees_east", "longitude of GPS fix (unwrapped)", "longitude"),
    "fix_lat": VarSpec(("fix_time",), "degrees_north", "latitude of GPS fix", "latitude"),
    "fix_quality": VarSpec(("fix_time",), "1", "GPS fix quality indicator (GGA convention)"),
    "fix_hdop": VarSpec(("fix_time",), "1", "horizontal dilution of precision"),
    # attitude streams
    "attitude_heading": VarSpec(("attitude_time",), "degree",
                                "GPS-attitude heading sample, clockwise from true north",
                                "platform_orientation"),
    "attitude_gyro_heading": VarSpec(("attitude_time",), "degree",
                                     "gyro heading at the attitude sample time, clockwise from true north",
                                     "platform_orientation"),
    "attitude_mrms": VarSpec(("attitude_time",), "m", "Ashtech phase measurement rms error"),
    "attitude_brms": VarSpec(("attitude_time",), "m", "Ashtech baseline rms error"),
    "attitude_reacq": VarSpec(("attitude_time",), "1", "Ashtech reacquisition flag (1 = reset)"),
    "attitude_acc_heading": VarSpec(("attitude_time",), "degree", "POSMV heading accuracy"),
    "attitude_gams": VarSpec(("attitude_time",), "1", "POSMV GAMS status flag (1 = solution ok)"),
}

REQUIRED_VARIABLES = tuple(k for k, s in VARIABLES.items() if s.required)
REQUIRED_ATTRS = ("yearbase",)

_VELOCITY_PAIRS = (("u", "v"), ("bt_u", "bt_v"))
_HEADING_VARS = ("heading", "heading_attitude", "attitude_heading", "attitude_gyro_heading")
_TIME_VARS = ("time", "time_start", "fix_time", "attitude_time")


def cf_attrs(units: str | None, long_name: str, standard_name: str | None = None, **extra) -> dict:
    """CF attribute dict: ``long_name``, ``units`` (unless None) and ``standard_name`` (when
    given), plus any `extra` attributes.

    Parameters
    ----------
    units : str or None
        UDUNITS string (None for times and strings).
    long_name : str
        CF long name.
    standard_name : str, optional
        CF standard name.
    """
    a = {"long_name": long_name}
    if units is not None:
        a["units"] = units
    if standard_name:
        a["standard_name"] = standard_name
    a.update(extra)
    return a


def with_cf_attrs(ds: xr.Dataset) -> xr.Dataset:
    """Return a copy of `ds` with the CF attributes of :data:`VARIABLES` filled in.

    Attributes already present are kept. Time variables get no ``units`` attribute (xarray
    encodes them on write).

    Parameters
    ----------
    ds : xarray.Dataset
        A cruise Dataset.
    """
    out = ds.copy()
    for name in list(out.variables):
        spec = VARIABLES.get(name)
        if spec is None:
            continue
        attrs = dict(out[name].attrs)
        if spec.units and name not in _TIME_VARS:
            attrs.setdefault("units", spec.units)
        attrs.setdefault("long_name", spec.long_name)
        if spec.standard_name:
            attrs.setdefault("standard_name", spec.standard_name)
        if name == "depth":
            attrs.setdefault("positive", "down")
        out[name].attrs = attrs
    out.attrs.setdefault("Conventions", CONVENTIONS)
    return out


def with_dday(ds: xr.Dataset) -> xr.Dataset:
    """Return a copy of `ds` with the ``dday`` coordinate derived from ``time`` and ``yearbase``.

    Parameters
    ----------
    ds : xarray.Dataset
        A cruise Dataset with a ``yearbase`` attribute.
    """
    if "yearbase" not in ds.attrs:
        raise MissingVariableError("attribute 'yearbase' is missing; set ds.attrs['yearbase'] "
                                   "to the year of the first day of the cruise", "yearbase")
    dday = dday_from_time(ds["time"].values, int(ds.attrs["yearbase"]))
    spec = VARIABLES["dday"]
    return ds.assign_coords(dday=("time", dday, {"units": spec.units, "long_name": spec.long_name}))


def append_history(ds: xr.Dataset, entry: str) -> xr.Dataset:
    """Return a shallow copy of `ds` with a time-stamped line appended to ``attrs['history']``.

    Parameters
    ----------
    ds : xarray.Dataset
        Any Dataset.
    entry : str
        What was done, e.g. ``"adcpkit.simulate.cruise(preset='p10', seed=0)"``.
    """
    stamp = np.datetime64("now", "s")
    old = ds.attrs.get("history", "")
    line = f"{stamp}Z {entry}"
    out = ds.copy()
    out.attrs = dict(ds.attrs)
    out.attrs["history"] = f"{old}\n{line}" if old else line
    return out


# --------------------------------------------------------------------------------------------
# check_cruise
# --------------------------------------------------------------------------------------------

def check_cruise(ds: xr.Dataset, *, max_span_days: float | None = None,
                 max_gap_days: float | None = None) -> xr.Dataset:
    """Check that `ds` follows the cruise data model; return it unchanged.

    Raises a :class:`~adcpkit.exceptions.CruiseFormatError` subclass (a ``ValueError``) that
    names the variable and what was found, for: a missing required variable or attribute,
    wrong dimensions, non-datetime, non-monotonic or duplicate times, times whose span or gaps
    are implausible for one cruise (:class:`~adcpkit.exceptions.TimeSpanError`: a clock stamped
    in another year, two cruises in one file), velocities that look like cm/s or mm/s, headings
    that look like radians, longitudes not unwrapped across the dateline, and positions out of
    range. Suspicious but legal input (time gaps over a day, implausible speeds, a ``yearbase``
    that does not match the times) gives a :class:`~adcpkit.exceptions.CruiseQualityWarning`.

    Parameters
    ----------
    ds : xarray.Dataset
        A cruise Dataset (docs/data-model.md).
    max_span_days : float, optional, keyword-only
        Longest span of ``time`` accepted, days. Default: the Dataset's ``max_span_days``
        attribute when it has one (so that a data set known to be longer says so once and every
        stage accepts it), else :data:`MAX_SPAN_DAYS` (366).
    max_gap_days : float, optional, keyword-only
        Longest gap between consecutive ensembles accepted, days. Default: the
        ``max_gap_days`` attribute, else :data:`MAX_GAP_DAYS` (31).

    Returns
    -------
    xarray.Dataset
        `ds` itself, so that ``ds = check_cruise(open_cruise(path))`` reads naturally.
    """
    if not isinstance(ds, xr.Dataset):
        raise CruiseFormatError(f"expected an xarray.Dataset; found {type(ds).__name__}")
    _check_presence(ds)
    _check_times(ds)
    _check_span(ds, max_span_days, max_gap_days)
    _check_depth(ds)
    for pair in _VELOCITY_PAIRS:
        if pair[0] in ds and pair[1] in ds:
            _check_velocity(ds, pair)
    for name in _HEADING_VARS:
        if name in ds:
            _check_heading(ds, name)
    _check_positions(ds, "lon", "lat", "time")
    if "lon_start" in ds and "lat_start" in ds:
        _check_positions(ds, "lon_start", "lat_start", "time")
    if "fix_lon" in ds and "fix_lat" in ds:
        _check_positions(ds, "fix_lon", "fix_lat", "fix_time")
    _check_suspicious(ds)
    return ds


def _check_presence(ds: xr.Dataset) -> None:
    for name in REQUIRED_VARIABLES:
        if name not in ds.variables:
            raise MissingVariableError(
                f"required variable {name!r} is missing ({VARIABLES[name].long_name}); "
                f"see docs/data-model.md", name)
    for name in REQUIRED_ATTRS:
        if name not in ds.attrs:
            raise MissingVariableError(
                f"required attribute {name!r} is missing; set ds.attrs[{name!r}] "
                "(the year of the first day of the cruise)", name)
    for name, spec in VARIABLES.items():
        if name in ds.variables and name not in ("dday",):
            dims = ds[name].dims
            if dims != spec.dims and dims not in spec.alt_dims:
                want = " or ".join(str(d) for d in (spec.dims,) + spec.alt_dims)
                raise CruiseFormatError(
                    f"variable {name!r} has dimensions {dims}; the data model wants {want}", name)
    yb = ds.attrs["yearbase"]
    try:
        ok = int(yb) == float(yb)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise CruiseFormatError(f"attribute 'yearbase' must be an integer year; found {yb!r}", "yearbase")


def _check_monotonic(values: np.ndarray, name: str) -> None:
    if not np.issubdtype(values.dtype, np.datetime64):
        raise TimeOrderError(f"{name!r} must be datetime64 (UTC); found dtype {values.dtype}", name)
    if np.isnat(values).any():
        i = int(np.flatnonzero(np.isnat(values))[0])
        raise TimeOrderError(f"{name!r} has a missing time (NaT) at index {i}; drop that record", name)
    d = np.diff(values.astype("datetime64[ns]").astype("int64"))
    if (d == 0).any():
        i = int(np.flatnonzero(d == 0)[0])
        raise TimeOrderError(
            f"{name!r} has duplicate times: index {i} and {i + 1} are both {values[i]}; "
            "remove duplicated records", name)
    if (d < 0).any():
        i = int(np.flatnonzero(d < 0)[0])
        raise TimeOrderError(
            f"{name!r} is not increasing: index {i + 1} ({values[i + 1]}) is before index {i} "
            f"({values[i]}); sort by time or fix the clock step", name)


def _check_times(ds: xr.Dataset) -> None:
    for name in ("time", "fix_time", "attitude_time"):
        if name in ds.variables:
            _check_monotonic(ds[name].values, name)
    t = ds["time"].values.astype("datetime64[ns]")
    ts = ds["time_start"].values
    if not np.issubdtype(ts.dtype, np.datetime64):
        raise TimeOrderError(f"'time_start' must be datetime64 (UTC); found dtype {ts.dtype}", "time_start")
    ts = ts.astype("datetime64[ns]")
    length = (t - ts).astype("int64") / 1e9
    if np.isnat(ts).any() or (length <= 0).any():
        i = int(np.flatnonzero(np.isnat(ts) | (length <= 0))[0])
        raise TimeOrderError(
            f"'time_start' must be before 'time' (the ensemble end); at index {i} found start "
            f"{ts[i]} and end {t[i]}. Is 'time' the ensemble start or middle? The data model "
            "stamps the end.", "time_start")
    if t.size > 1:
        overlap = (ts[1:] - t[:-1]).astype("int64") / 1e9
        if (overlap < -1.0).any():
            i = int(np.flatnonzero(overlap < -1.0)[0]) + 1
            warnings.warn(
                f"ensemble {i} starts {-overlap[i - 1]:.1f} s before the previous one ends; "
                "overlapping ensembles", CruiseQualityWarning, stacklevel=3)


def _limit(ds: xr.Dataset, given: float | None, name: str, default: float) -> float:
    if given is not None:
        return float(given)
    try:
        return float(ds.attrs.get(name, default))
    except (TypeError, ValueError):
        raise CruiseFormatError(f"attribute {name!r} must be a number of days; found {ds.attrs[name]!r}",
                                name) from None


def _check_span(ds: xr.Dataset, max_span_days: float | None, max_gap_days: float | None) -> None:
    """Refuse a span or a gap of ``time`` longer than one cruise plausibly has."""
    t = ds["time"].values.astype("datetime64[ns]")
    if t.size < 2:
        return
    day = 86400e9
    span_max = _limit(ds, max_span_days, "max_span_days", MAX_SPAN_DAYS)
    gap_max = _limit(ds, max_gap_days, "max_gap_days", MAX_GAP_DAYS)
    span = (t[-1] - t[0]).astype("int64") / day
    if span > span_max:
        raise TimeSpanError(
            f"'time' spans {span:.2f} days ({t[0].astype('datetime64[s]')} to {t[-1].astype('datetime64[s]')}), "
            f"longer than one cruise plausibly lasts ({span_max:g} days): a clock stamped in another year, or "
            "two cruises together? Drop the bad records or split the cruise; if it is one data set, pass "
            "max_span_days or set the attribute 'max_span_days'", "time")
    gaps = np.diff(t).astype("int64") / day
    i = int(np.argmax(gaps))
    if gaps[i] > gap_max:
        raise TimeSpanError(
            f"'time' has a gap of {gaps[i]:.2f} days after {t[i].astype('datetime64[s]')} (index {i}), longer "
            f"than one cruise plausibly has ({gap_max:g} days): a damaged clock, or two cruises together? Drop "
            "the bad records or split the cruise; if it is one data set, pass max_gap_days or set the "
            "attribute 'max_gap_days'", "time")


def _check_depth(ds: xr.Dataset) -> None:
    cell = ds["depth_cell"].values
    if cell.size and (cell[0] != 1 or np.any(np.diff(cell) != 1)):
        raise CruiseFormatError(
            f"'depth_cell' must be the 1-based bin number 1, 2, ...; found {cell[:3]}...", "depth_cell")
    depth = ds["depth"].values
    if depth.ndim == 1:
        if depth.size > 1 and not np.all(np.diff(depth) > 0):
            raise CruiseFormatError(
                "'depth' must increase with depth_cell (metres, positive down); found "
                f"{depth[:3]}...; is it height (positive up)?", "depth")
        return
    _check_cells_per_ensemble(ds, depth.astype(float))


def _check_cells_per_ensemble(ds: xr.Dataset, depth: np.ndarray) -> None:
    """``depth`` on (time, depth_cell): in each ensemble the cells it has (finite depths, first
    in line), increasing; NaN beyond them, where u and v must be NaN too."""
    have = np.isfinite(depth)
    n_have = have.sum(axis=1)
    if np.any(have & (np.arange(depth.shape[1])[None, :] >= n_have[:, None])):
        i = int(np.flatnonzero(np.any(have & (np.arange(depth.shape[1]) >= n_have[:, None]), axis=1))[0])
        raise CruiseFormatError(
            f"'depth' (time, depth_cell) has a missing cell between valid ones in ensemble {i}; "
            "an ensemble's cells are 1..n with NaN only beyond its last cell", "depth")
    with np.errstate(invalid="ignore"):
        bad = have[:, 1:] & ~(np.diff(depth, axis=1) > 0)
    if bad.any():
        i = int(np.flatnonzero(bad.any(axis=1))[0])
        raise CruiseFormatError(
            "'depth' must increase with depth_cell in every ensemble (metres, positive down); "
            f"ensemble {i} has {depth[i, :3]}...; is it height (positive up)?", "depth")
    for name in ("u", "v"):
        vals = np.asarray(ds[name].transpose("time", "depth_cell").values, float)
        extra = ~have & np.isfinite(vals)
        if extra.any():
            i = int(np.flatnonzero(extra.any(axis=1))[0])
            raise CruiseFormatError(
                f"{name!r} has values in cells without a depth (ensemble {i}); with per-ensemble "
                "cells every velocity needs its cell's depth", name)


def _check_velocity(ds: xr.Dataset, names: tuple[str, str]) -> None:
    for name in names:
        units = str(ds[name].attrs.get("units", "m s-1")).replace(" ", "").lower()
        if units not in ("ms-1", "m/s", "m.s-1", "ms^-1", "meter/second", "meters/second"):
            raise UnitsError(f"{name!r} has units {ds[name].attrs['units']!r}; the data model "
                             "wants m/s (divide cm/s by 100, mm/s by 1000)", name)
        vals = np.asarray(ds[name].values, dtype=float)
        if (np.abs(vals[np.isfinite(vals)]) > 1e30).any():
            raise UnitsError(f"{name!r} holds the CODAS bad value 1e38; replace it with NaN", name)
    # judge the magnitude of the vector (east and north together): one component alone can be
    # small on a meridional cruise
    speed = np.hypot(np.asarray(ds[names[0]].values, float), np.asarray(ds[names[1]].values, float))
    speed = speed[np.isfinite(speed)]
    if speed.size == 0:
        return
    p99 = float(np.percentile(speed, 99))
    label = f"|{names[0]} + i {names[1]}|"
    if p99 > 25.0:
        guess, factor = ("mm/s", 1000) if p99 > 2500 else ("cm/s", 100)
        raise UnitsError(
            f"{names[0]!r}/{names[1]!r} look like {guess}, not m/s: 99th percentile of {label} "
            f"is {p99:.4g}; divide by {factor}", names[0])
    if p99 > 12.0:
        warnings.warn(f"{names[0]!r}/{names[1]!r}: 99th percentile of {label} is {p99:.3g} m/s, "
                      "more than a ship can steam; check the units and bad-value masking",
                      CruiseQualityWarning, stacklevel=4)


def _check_heading(ds: xr.Dataset, name: str) -> None:
    h = np.asarray(ds[name].values, dtype=float)
    h = h[np.isfinite(h)]
    if h.size == 0:
        return
    units = str(ds[name].attrs.get("units", "degree")).lower()
    if units.startswith("rad"):
        raise UnitsError(f"{name!r} has units {units!r}; the data model wants degrees clockwise from "
                         "north (multiply by 180/pi)", name)
    if h.min() < -360 or h.max() > 720:
        raise UnitsError(f"{name!r} ranges {h.min():.4g} to {h.max():.4g}; headings are degrees "
                         "clockwise from north in [0, 360)", name)
    if h.size >= 10 and h.max() <= 2 * np.pi + 1e-3 and h.min() >= -np.pi - 1e-3:
        spread = float(np.ptp(h))
        as_deg, as_rad = _course_misfit(ds, name)
        if as_rad is not None and as_rad < 30.0 and as_rad < as_deg / 2:
            raise UnitsError(
                f"{name!r} looks like radians: all {h.size} values lie in [{h.min():.3f}, "
                f"{h.max():.3f}]; read as degrees they differ from the course over ground by "
                f"{as_deg:.0f}° (median, ship underway), read as radians by {as_rad:.0f}°; the data "
                "model wants degrees clockwise from north (multiply by 180/pi)", name)
        if as_deg is not None and as_deg < 30.0 and as_deg < as_rad / 2:
            return  # a course of 0-6° steered in degrees: the course over ground agrees
        if spread > 1.0 and as_deg is None:
            msg = (f"{name!r}: all values lie within {h.min():.3f}..{h.max():.3f} yet vary by "
                   f"{spread:.3f}, and there is no course over ground (ship underway) to tell "
                   "radians from a course steered within 6° of north; if these are radians, "
                   "convert to degrees")
        else:
            msg = (f"{name!r}: all values lie within {h.min():.3f}..{h.max():.3f}; if these are "
                   "radians, convert to degrees")
        warnings.warn(msg, CruiseQualityWarning, stacklevel=4)


def _course_misfit(ds: xr.Dataset, name: str, *, min_speed: float = 2.0):
    """Median |heading − course over ground| of the ensembles underway, degrees, with the
    heading read as degrees and as radians; (None, None) without positions or way on.

    The course is from consecutive ensemble positions (``lon``/``lat`` on ``time``); a ship's
    heading is within its drift angle (rarely 30°) of its course when it makes `min_speed` m/s.
    """
    from adcpkit.core.geodesy import interval_displacement_m

    if ds[name].dims != ("time",) or "lon" not in ds or "lat" not in ds or ds.sizes["time"] < 3:
        return None, None
    lon = np.asarray(ds["lon"].values, dtype=float)
    lat = np.asarray(ds["lat"].values, dtype=float)
    t = ds["time"].values.astype("datetime64[ns]").astype(np.int64) / 1e9
    with np.errstate(invalid="ignore"):
        dx, dy = interval_displacement_m(lon[:-1], lat[:-1], lon[1:], lat[1:])
        dt = np.diff(t)
        speed = np.hypot(dx, dy) / np.where(dt > 0, dt, np.nan)
        underway = np.isfinite(speed) & (speed >= min_speed) & (speed < 30.0)
    h = np.asarray(ds[name].values, dtype=float)
    hm = np.rad2deg(np.angle(np.exp(1j * np.deg2rad(h[:-1])) + np.exp(1j * np.deg2rad(h[1:]))))
    hr = np.rad2deg(np.angle(np.exp(1j * h[:-1]) + np.exp(1j * h[1:])))
    ok = underway & np.isfinite(hm) & np.isfinite(hr)
    if ok.sum() < 5:
        return None, None
    cog = np.rad2deg(np.arctan2(dx[ok], dy[ok]))

    def misfit(hh):
        return float(np.median(np.abs((hh[ok] - cog + 180.0) % 360.0 - 180.0)))

    return misfit(hm), misfit(hr)


def _check_positions(ds: xr.Dataset, lon_name: str, lat_name: str, dim: str) -> None:
    lon = np.asarray(ds[lon_name].values, dtype=float)
    lat = np.asarray(ds[lat_name].values, dtype=float)
    ok = np.isfinite(lon) & np.isfinite(lat)
    if not ok.any():
        if dim == "time" and ds.attrs.get("position_source") == "none":
            # a reader found no navigation at all (e.g. a VmDas ENR without its NMEA logs) and
            # said so in a warning: a cruise without positions, which the stages that need
            # positions refuse
            return
        if dim == "time":
            raise PositionError(f"{lon_name!r}/{lat_name!r} are all missing; a cruise needs "
                                "positions at the ensemble ends", lon_name)
        return
    bad_lat = np.abs(lat[ok]) > 90
    if bad_lat.any():
        v = lat[ok][bad_lat][0]
        raise PositionError(f"{lat_name!r} out of range: found {v:.4g}; latitude must be in "
                            "[-90, 90] degrees north (are lon and lat swapped?)", lat_name)
    if (np.abs(lon[ok]) > 540).any():
        v = lon[ok][np.abs(lon[ok]) > 540][0]
        raise PositionError(f"{lon_name!r} out of range: found {v:.4g} degrees east", lon_name)
    lo = lon[ok]
    if lo.size > 1:
        jump = np.abs(np.diff(lo))
        if (jump > 180).any():
            i = int(np.flatnonzero(jump > 180)[0])
            raise PositionError(
                f"{lon_name!r} jumps from {lo[i]:.4f} to {lo[i + 1]:.4f} degrees: longitude is "
                "not unwrapped across the dateline; use np.unwrap(lon, period=360)", lon_name)
    if (~ok).mean() > 0.5:
        warnings.warn(f"{lon_name!r}/{lat_name!r}: {(~ok).mean():.0%} of positions are missing",
                      CruiseQualityWarning, stacklevel=4)


def _check_suspicious(ds: xr.Dataset) -> None:
    t = ds["time"].values.astype("datetime64[ns]")
    yb = int(ds.attrs["yearbase"])
    d0 = dday_from_time(t[:1], yb)[0] if t.size else 0.0
    if t.size and not (-1.0 <= d0 < 367.0):
        warnings.warn(f"yearbase {yb} does not match the first time {t[0]} (dday {d0:.2f}); "
                      "yearbase should be the year of the first day of the cruise",
                      CruiseQualityWarning, stacklevel=3)
    if t.size > 1:
        gaps = np.diff(t).astype("int64") / 1e9
        if gaps.max() > 86400.0:
            i = int(np.argmax(gaps))
            warnings.warn(f"time gap of {gaps[i] / 86400:.2f} days after {t[i]}; is this one cruise?",
                          CruiseQualityWarning, stacklevel=3)
        # implied ship speed from positions
        lon = ds["lon"].values.astype(float)
        lat = ds["lat"].values.astype(float)
        dx = np.diff(lon) * 111e3 * np.cos(np.deg2rad(lat[1:]))
        dy = np.diff(lat) * 111e3
        with np.errstate(invalid="ignore", divide="ignore"):
            speed = np.hypot(dx, dy) / gaps
        speed = speed[np.isfinite(speed)]
        if speed.size and np.percentile(speed, 99) > 15.0:
            warnings.warn(f"positions imply ship speeds above 15 m/s in more than 1% of ensembles "
                          f"(99th percentile {np.percentile(speed, 99):.3g} m/s); check the fixes",
                          CruiseQualityWarning, stacklevel=3)
