"""Navigation: fixes in local metres, ship velocity over ground per ensemble, lever arm.

Stage 1 of the calibration chain (method notes §1 "Local metres", §2.3, §7). Entry points:

- :func:`local_metres_from_lonlat`: unwrapped longitude and latitude to local x (east), y (north)
  metres with the exact WGS84 metric factors at one reference latitude (an equirectangular
  projection: for maps and short segments; calibrations use :func:`displacement_m` and
  :func:`adcpkit.core.geodesy.path_metres_from_lonlat`, which are exact).
- :func:`displacement_m`: exact east/north metres between positions (WGS84 radii at each
  interval, :mod:`adcpkit.core.geodesy`).
- :func:`fixes_from_cruise`: the GPS fixes of a cruise, as a small Dataset on ``fix_time``
  (high-rate fixes when present, else the ensemble start and end positions).
- :func:`positions_at`: fix positions interpolated to arbitrary times, NaN across fix gaps.
- :func:`ship_velocity_from_fixes`: ship velocity over ground per ensemble, the CODAS
  ``grid: ensemble`` velocity ``V_k = (P(t_k) − P(t_start,k)) / T_k``.
- :func:`translate_fixes`: move the fixes from the GPS antenna to the transducer by a lever arm.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from adcpkit.core.geodesy import interval_displacement_m, metres_per_degree_wgs84, offset_lonlat
from adcpkit.core.schema import append_history
from adcpkit.exceptions import InsufficientDataError

__all__ = [
    "metres_per_degree",
    "local_metres_from_lonlat",
    "lonlat_from_local_metres",
    "fixes_from_cruise",
    "positions_at",
    "interpolation_gaps",
    "displacement_m",
    "ship_velocity_from_fixes",
    "translate_fixes",
    "translated_positions",
]


def metres_per_degree(lat_deg):
    """Metres per degree of longitude and of latitude at `lat_deg` (CODAS approximation).

    Kept for CODAS compatibility and the simulator; the calibration chain uses the exact WGS84
    factors (:func:`adcpkit.core.geodesy.metres_per_degree_wgs84`), from which these differ by up
    to 6·10⁻⁵. American Practical Navigator (1975), as pycurrents ``navcalc.lonlat_metrics``:
    ``h_x = 111415.13 cos φ − 94.55 cos 3φ``, ``h_y = 111132.09 − 566.05 cos 2φ + 1.2 cos 4φ``.

    Parameters
    ----------
    lat_deg : float or array
        Latitude, degrees north.

    Returns
    -------
    (h_x, h_y) : m per degree longitude, m per degree latitude
    """
    lat = np.deg2rad(lat_deg)
    h_x = 111415.13 * np.cos(lat) - 94.55 * np.cos(3 * lat)
    h_y = 111132.09 - 566.05 * np.cos(2 * lat) + 1.2 * np.cos(4 * lat)
    return h_x, h_y


def local_metres_from_lonlat(lon, lat, *, lon0: float | None = None, lat0: float | None = None,
                             lat_ref: float | None = None):
    """Local Cartesian metres from longitude and latitude.

    Longitude is unwrapped first (the data model already asks for it; this makes the function
    safe on raw fixes). ``x = (lon − lon0)·h_x(lat_ref)``, ``y = (lat − lat0)·h_y(lat_ref)``
    with the WGS84 factors (:func:`adcpkit.core.geodesy.metres_per_degree_wgs84`). One metric factor
    errs by ``tan(lat_ref)·Δlat`` in the east scale over a latitude span Δlat (radians); the
    calibrations use the exact :func:`adcpkit.core.geodesy.path_metres_from_lonlat` instead.

    Parameters
    ----------
    lon, lat : array
        Longitude, degrees east; latitude, degrees north.
    lon0, lat0 : float, keyword-only
        Origin, degrees (default: the first finite position).
    lat_ref : float, keyword-only
        Latitude of the metric factors, degrees north (default: the mean latitude).

    Returns
    -------
    (x, y) : arrays, m east and m north of the origin
    """
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    ok = np.isfinite(lon)
    lon_u = lon.copy()
    if ok.any():
        lon_u[ok] = np.unwrap(lon[ok], period=360.0)
    finite = np.flatnonzero(np.isfinite(lon_u) & np.isfinite(lat))
    if finite.size == 0:
        raise InsufficientDataError("no finite positions to convert to local metres")
    lon0 = lon_u[finite[0]] if lon0 is None else lon0
    lat0 = lat[finite[0]] if lat0 is None else lat0
    lat_ref = float(np.nanmean(lat)) if lat_ref is None else lat_ref
    h_x, h_y = metres_per_degree_wgs84(lat_ref)
    return (lon_u - lon0) * h_x, (lat - lat0) * h_y


def lonlat_from_local_metres(x, y, lon0: float, lat0: float, lat_ref: float):
    """Inverse of :func:`local_metres_from_lonlat` for the same origin and reference latitude.

    Parameters
    ----------
    x, y : array
        m east and m north of the origin.
    lon0, lat0 : float
        Origin, degrees.
    lat_ref : float
        Latitude of the metric factors, degrees north.
    """
    h_x, h_y = metres_per_degree_wgs84(lat_ref)
    return lon0 + np.asarray(x) / h_x, lat0 + np.asarray(y) / h_y


def fixes_from_cruise(cruise: xr.Dataset) -> xr.Dataset:
    """The GPS fixes of a cruise on a ``fix_time`` dimension, with local metres.

    High-rate fixes (``fix_lon``, ``fix_lat`` on ``fix_time``) when the cruise has them;
    otherwise the positions at the ensemble ends (``lon``, ``lat``) together with the ensemble
    starts (``lon_start``, ``lat_start``) where those are not already an earlier ensemble's end.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset (docs/data-model.md).

    Returns
    -------
    xarray.Dataset
        ``lon`` (unwrapped), ``lat`` (degrees) on ``fix_time``. Convert to metres locally
        (:func:`displacement_m`, or :func:`local_metres_from_lonlat` over a short segment): one
        metric for a whole cruise distorts east distances by cos(lat)/cos(lat_ref).
    """
    if "fix_time" in cruise.dims and "fix_lon" in cruise:
        t = cruise["fix_time"].values
        lon, lat = cruise["fix_lon"].values.astype(float), cruise["fix_lat"].values.astype(float)
    else:
        t = cruise["time"].values
        lon, lat = cruise["lon"].values.astype(float), cruise["lat"].values.astype(float)
        if "lon_start" in cruise and "lat_start" in cruise:
            ts = cruise["time_start"].values
            extra = ~np.isin(ts, t)
            t = np.concatenate([t, ts[extra]])
            lon = np.concatenate([lon, cruise["lon_start"].values[extra]])
            lat = np.concatenate([lat, cruise["lat_start"].values[extra]])
            order = np.argsort(t, kind="stable")
            t, lon, lat = t[order], lon[order], lat[order]
    ok = np.isfinite(lon) & np.isfinite(lat)
    t, lon, lat = t[ok], lon[ok], lat[ok]
    if t.size < 2:
        raise InsufficientDataError(f"the cruise has {t.size} valid fix(es); at least 2 are needed")
    lon = np.unwrap(lon, period=360.0)
    out = xr.Dataset(
        {
            "lon": ("fix_time", lon, {"units": "degrees_east", "long_name": "fix longitude (unwrapped)", "standard_name": "longitude"}),
            "lat": ("fix_time", lat, {"units": "degrees_north", "long_name": "fix latitude", "standard_name": "latitude"}),
        },
        coords={"fix_time": t},
    )
    return out


def interpolation_gaps(tq_ns: np.ndarray, t_ns: np.ndarray, max_gap_s: float, *,
                       outside_s: float) -> np.ndarray:
    """Where interpolating samples at `t_ns` to `tq_ns` would be wrong.

    True for a query time inside an interval between samples longer than `max_gap_s` (unless
    it falls exactly on a sample) or more than `outside_s` before the first or after the last
    sample.

    Parameters
    ----------
    tq_ns, t_ns : array of int64
        Query and sample times, ns (sample times increasing).
    max_gap_s : float
        Longest sample interval to interpolate across, s.
    outside_s : float, keyword-only
        Tolerance outside the sampled span, s.
    """
    tq_ns = np.asarray(tq_ns, np.int64)
    t_ns = np.asarray(t_ns, np.int64)
    if t_ns.size == 0:
        return np.ones(tq_ns.size, bool)
    tq, tf = tq_ns / 1e9, t_ns / 1e9
    if tf.size == 1:
        return np.abs(tq - tf[0]) > outside_s
    i = np.clip(np.searchsorted(tf, tq), 1, tf.size - 1)
    gap = tf[i] - tf[i - 1]
    exact = t_ns[np.minimum(np.searchsorted(t_ns, tq_ns), t_ns.size - 1)] == tq_ns  # sorted: O(m log n)
    return ((gap > max_gap_s) & ~exact) | (tq < tf[0] - outside_s) | (tq > tf[-1] + outside_s)


def positions_at(fixes: xr.Dataset, times, *, max_gap_s: float = 360.0):
    """Fix positions linearly interpolated (in longitude and latitude) to `times`.

    A time that falls in an interval between fixes longer than `max_gap_s`, or outside the fixes
    by more than one second, gives NaN: positions are never extrapolated across a fix gap.

    Parameters
    ----------
    fixes : xarray.Dataset
        From :func:`fixes_from_cruise`.
    times : array of datetime64
        Times to interpolate to (UTC).
    max_gap_s : float, keyword-only
        Longest fix interval to interpolate across, s (default 360, one 5-min ensemble plus
        tolerance).

    Returns
    -------
    (lon, lat) : arrays, degrees (longitude unwrapped)
    """
    tf_ns = fixes["fix_time"].values.astype("datetime64[ns]").astype("int64")
    tq_ns = np.asarray(times).astype("datetime64[ns]").astype("int64")
    lon = np.interp(tq_ns / 1e9, tf_ns / 1e9, fixes["lon"].values)
    lat = np.interp(tq_ns / 1e9, tf_ns / 1e9, fixes["lat"].values)
    bad = interpolation_gaps(tq_ns, tf_ns, max_gap_s, outside_s=1.0)
    lon[bad] = np.nan
    lat[bad] = np.nan
    return lon, lat


def displacement_m(lon1, lat1, lon2, lat2):
    """East and north displacement from point 1 to point 2, m, exact on WGS84.

    ``Δx = Δλ·⟨N cos φ⟩``, ``Δy = Δφ·⟨M⟩`` with the radii averaged over the interval
    (:func:`adcpkit.core.geodesy.interval_displacement_m`): the displacement in the local frame that
    an integrated ship velocity measures, for a constant course between the points.

    Parameters
    ----------
    lon1, lat1, lon2, lat2 : array
        Unwrapped longitudes (degrees east) and latitudes (degrees north).

    Returns
    -------
    (dx, dy) : arrays, m east and m north
    """
    return interval_displacement_m(lon1, lat1, lon2, lat2)


def ship_velocity_from_fixes(cruise: xr.Dataset, *, max_gap_s: float = 360.0) -> xr.Dataset:
    """Ship velocity over ground per ensemble from the fixes (CODAS ``grid: ensemble``).

    ``V_k = (P(t_k) − P(t_start,k)) / (t_k − t_start,k)``: the mean velocity over exactly the
    ensemble interval, so it matches the ensemble-mean ADCP velocity (pitfall 5).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset.
    max_gap_s : float, keyword-only
        Longest fix interval to interpolate across, s.

    Returns
    -------
    xarray.Dataset
        ``u_ship``, ``v_ship`` (time), m/s; NaN where a fix is missing.
    """
    fixes = fixes_from_cruise(cruise)
    lon_e, lat_e = positions_at(fixes, cruise["time"].values, max_gap_s=max_gap_s)
    lon_s, lat_s = positions_at(fixes, cruise["time_start"].values, max_gap_s=max_gap_s)
    dx, dy = displacement_m(lon_s, lat_s, lon_e, lat_e)
    length = (cruise["time"].values - cruise["time_start"].values).astype("timedelta64[ns]").astype("int64") / 1e9
    out = xr.Dataset(
        {
            "u_ship": ("time", dx / length, {"units": "m s-1", "long_name": "eastward ship velocity over ground from fixes"}),
            "v_ship": ("time", dy / length, {"units": "m s-1", "long_name": "northward ship velocity over ground from fixes"}),
        },
        coords={"time": cruise["time"].values},
    )
    out.attrs = {"method": "grid: ensemble (end minus start position over the ensemble length)",
                 "max_gap_s": float(max_gap_s)}
    return out


def translate_fixes(cruise: xr.Dataset, starboard_m: float, forward_m: float, *,
                    heading: str = "heading") -> xr.Dataset:
    """Move the fixes from the GPS antenna to the transducer by a lever arm.

    The ADCP sits `starboard_m`, `forward_m` from the antenna (ship frame); its east/north offset
    is ``(dx + i·dy)·e^{−i h}``, i.e. ``E = dx cos h + dy sin h``, ``N = −dx sin h + dy cos h``
    (method notes §7), added to the positions with the WGS84 radii
    (:func:`adcpkit.core.geodesy.offset_lonlat`). Ensemble positions use the ensemble heading;
    high-rate fixes use the heading interpolated (circularly) to the fix times.

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset; not modified.
    starboard_m, forward_m : float
        Transducer position relative to the GPS antenna, m (starboard, forward).
    heading : str, keyword-only
        Heading variable to use, degrees clockwise from north (default the gyro ``heading``;
        pass a corrected heading variable name if the cruise has one).

    Returns
    -------
    xarray.Dataset
        A copy with ``lon``/``lat`` (and ``lon_start``/``lat_start``, ``fix_lon``/``fix_lat``)
        translated; attrs ``lever_arm_starboard_m`` and ``lever_arm_forward_m`` accumulate.
    """
    out = cruise.copy()
    h_mean = np.deg2rad(cruise[heading].values)
    t_end = cruise["time"].values.astype("datetime64[ns]").astype("int64")
    t_mid = (t_end + cruise["time_start"].values.astype("datetime64[ns]").astype("int64")) // 2

    def heading_at(tq):
        z = np.exp(1j * h_mean)
        tq = tq.astype("datetime64[ns]").astype("int64")
        zr = np.interp(tq, t_mid, z.real)
        zi = np.interp(tq, t_mid, z.imag)
        return np.arctan2(zi, zr)

    for (lon_name, lat_name), (lon, lat) in translated_positions(cruise, starboard_m, forward_m,
                                                                 heading_at).items():
        out[lon_name] = cruise[lon_name].copy(data=lon)
        out[lat_name] = cruise[lat_name].copy(data=lat)
    out.attrs = dict(cruise.attrs)
    out.attrs["lever_arm_starboard_m"] = float(cruise.attrs.get("lever_arm_starboard_m", 0.0)) + starboard_m
    out.attrs["lever_arm_forward_m"] = float(cruise.attrs.get("lever_arm_forward_m", 0.0)) + forward_m
    return append_history(out, f"adcpkit.core.navigation.translate_fixes(starboard_m={starboard_m}, "
                               f"forward_m={forward_m}, heading={heading!r})")


#: The position pairs of a cruise and the times they belong to: ensemble ends, ensemble starts,
#: high-rate fixes.
POSITION_PAIRS = (("lon", "lat", "time"), ("lon_start", "lat_start", "time_start"),
                  ("fix_lon", "fix_lat", "fix_time"))


def translated_positions(cruise: xr.Dataset, starboard_m: float, forward_m: float,
                         heading_rad_at) -> dict:
    """Every position pair of `cruise` moved by a ship-frame lever arm (method notes §7).

    The east/north offset is ``(dx + i·dy)·e^{−i h}``: ``E = dx cos h + dy sin h``,
    ``N = −dx sin h + dy cos h``, added with the WGS84 radii (:func:`adcpkit.core.geodesy.offset_lonlat`).

    Parameters
    ----------
    cruise : xarray.Dataset
        A cruise Dataset; not modified.
    starboard_m, forward_m : float
        Lever arm, m (starboard, forward).
    heading_rad_at : callable
        ``heading_rad_at(times)`` → heading at those times (datetime64 array), radians
        clockwise from north.

    Returns
    -------
    dict
        ``{(lon_name, lat_name): (lon, lat)}`` for each pair of :data:`POSITION_PAIRS` present,
        degrees.
    """
    out = {}
    for lon_name, lat_name, t_name in POSITION_PAIRS:
        if lon_name not in cruise or lat_name not in cruise:
            continue
        h = heading_rad_at(cruise[t_name].values)
        e = starboard_m * np.cos(h) + forward_m * np.sin(h)
        n = -starboard_m * np.sin(h) + forward_m * np.cos(h)
        out[(lon_name, lat_name)] = offset_lonlat(cruise[lon_name].values, cruise[lat_name].values, e, n)
    return out
