"""Exact local metres on the WGS84 ellipsoid (method notes §1 "Local metres"; issue 13 part 1).

Every place where positions become metres (bottom-track displacement, ship velocity from
fixes, water-track GPS velocities, the lever-arm translation) uses these functions. Entry
points:

- :func:`radii_of_curvature`: meridional radius ``M`` and prime-vertical radius ``N``.
- :func:`metres_per_degree_wgs84`: ``(π/180)·N·cos φ`` and ``(π/180)·M``, m per degree.
- :func:`interval_displacement_m`: east and north metres from one position to the next,
  ``Δx = ∫ N cos φ dλ``, ``Δy = ∫ M dφ`` along the straight line in (λ, φ) between them
  (Simpson's rule over the interval: exact to ~Δφ⁴, i.e. far below a millimetre for fixes
  kilometres apart).
- :func:`path_metres_from_lonlat`: the cumulative sum of those interval displacements along a
  track ("path metres"), the quantity that integrated ship velocities (bottom track) measure.
- :func:`lonlat_from_path_metres`: its inverse (march along the track).
- :func:`offset_lonlat`: a position moved by a small east/north offset in metres (lever arm).

Why path metres and not a projection
------------------------------------
A velocity measured aboard (bottom track, ship velocity relative to water) has components in
the *local* east and north of the ship's position at each instant. Integrated over time it
gives ``∫ (N cos φ dλ/dt, M dφ/dt) dt``: exactly the sum of per-interval displacements with the
radii at each interval's latitude. A single metric factor at the mean latitude (the
equirectangular projection of the American Practical Navigator factors) errs by
``tan φ·(φ − φ_m)`` in the east scale, first order in the latitude span (−4.6·10⁻⁴ in A for a
9-km loop at 62° S); a tangent-plane (ENU) projection keeps the scale but rotates the local
east by the meridian convergence ``Δλ·sin φ`` (0.15° across a 9-km loop at 62°). Path metres
have neither error: the only approximation is the straight line in (λ, φ) between two fixes.

The American Practical Navigator factors (:func:`adcpkit.core.navigation.metres_per_degree`, CODAS
``navcalc.lonlat_metrics``) differ from WGS84 by up to 6·10⁻⁵ (north, at the equator) and
4·10⁻⁵ (east, at high latitude); they stay in adcpkit for CODAS compatibility and the
simulator only.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "WGS84_A",
    "WGS84_F",
    "WGS84_E2",
    "radii_of_curvature",
    "metres_per_degree_wgs84",
    "interval_displacement_m",
    "path_metres_from_lonlat",
    "lonlat_from_path_metres",
    "offset_lonlat",
]

#: WGS84 semi-major axis, m.
WGS84_A = 6378137.0
#: WGS84 flattening.
WGS84_F = 1.0 / 298.257223563
#: WGS84 first eccentricity squared, ``f(2 − f)``.
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)

_DEG = np.pi / 180.0


def radii_of_curvature(lat_deg):
    """Meridional and prime-vertical radii of curvature of the WGS84 ellipsoid.

    ``M = a(1 − e²)/(1 − e² sin²φ)^{3/2}``, ``N = a/(1 − e² sin²φ)^{1/2}``.

    Parameters
    ----------
    lat_deg : float or array
        Geodetic latitude, degrees north.

    Returns
    -------
    (M, N) : arrays, m
    """
    s = np.sin(np.asarray(lat_deg, dtype=float) * _DEG)
    w2 = 1.0 - WGS84_E2 * s * s
    n = WGS84_A / np.sqrt(w2)
    return n * (1.0 - WGS84_E2) / w2, n


def metres_per_degree_wgs84(lat_deg):
    """Metres per degree of longitude and of latitude at `lat_deg` on WGS84 (exact).

    Parameters
    ----------
    lat_deg : float or array
        Latitude, degrees north.

    Returns
    -------
    (h_x, h_y) : m per degree longitude, m per degree latitude

    Examples
    --------
    >>> hx, hy = metres_per_degree_wgs84(0.0)
    >>> round(float(hx), 3), round(float(hy), 3)
    (111319.491, 110574.276)
    """
    m, n = radii_of_curvature(lat_deg)
    return _DEG * n * np.cos(np.asarray(lat_deg, dtype=float) * _DEG), _DEG * m


def _simpson_factors(lat1, lat2):
    """Interval means of ``N cos φ`` and ``M`` (Simpson's rule), m per radian."""
    lat1 = np.asarray(lat1, dtype=float)
    lat2 = np.asarray(lat2, dtype=float)
    lats = (lat1, 0.5 * (lat1 + lat2), lat2)
    g, m = [], []
    for la in lats:
        mm, nn = radii_of_curvature(la)
        g.append(nn * np.cos(la * _DEG))
        m.append(mm)
    return (g[0] + 4.0 * g[1] + g[2]) / 6.0, (m[0] + 4.0 * m[1] + m[2]) / 6.0


def interval_displacement_m(lon1, lat1, lon2, lat2):
    """East and north metres from point 1 to point 2 on WGS84, the radii at the interval.

    ``Δx = Δλ·⟨N cos φ⟩``, ``Δy = Δφ·⟨M⟩`` with the means over the interval by Simpson's rule
    (λ, φ in radians): the local-frame displacement along the straight line in longitude and
    latitude between the points (a rhumb line, what a ship steering a constant course sails).

    Parameters
    ----------
    lon1, lat1, lon2, lat2 : array
        Unwrapped longitudes (degrees east) and latitudes (degrees north).

    Returns
    -------
    (dx, dy) : arrays, m east and m north
    """
    g, m = _simpson_factors(lat1, lat2)
    dlon = (np.asarray(lon2, dtype=float) - np.asarray(lon1, dtype=float)) * _DEG
    dlat = (np.asarray(lat2, dtype=float) - np.asarray(lat1, dtype=float)) * _DEG
    return dlon * g, dlat * m


def path_metres_from_lonlat(lon, lat):
    """Local metres along a track: the running sum of :func:`interval_displacement_m`.

    Longitude is unwrapped first. The first finite position is the origin (0, 0); a NaN
    position stays NaN and the next finite one continues from the last finite one.

    Parameters
    ----------
    lon, lat : array
        Longitude, degrees east; latitude, degrees north, in track order.

    Returns
    -------
    (x, y) : arrays, m east and m north of the first finite position along the track
    """
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    x = np.full(lon.shape, np.nan)
    y = np.full(lon.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(lon) & np.isfinite(lat))
    if ok.size == 0:
        return x, y
    lo = np.unwrap(lon[ok], period=360.0)
    la = lat[ok]
    dx, dy = interval_displacement_m(lo[:-1], la[:-1], lo[1:], la[1:])
    x[ok] = np.concatenate([[0.0], np.cumsum(dx)])
    y[ok] = np.concatenate([[0.0], np.cumsum(dy)])
    return x, y


def lonlat_from_path_metres(x, y, lon0: float, lat0: float):
    """Inverse of :func:`path_metres_from_lonlat`: positions from path metres and an origin.

    Marches along the track, solving each interval's Simpson relation for Δφ (fixed point,
    converged to 10⁻¹⁴ degrees) and then Δλ.

    Parameters
    ----------
    x, y : array
        Path metres east and north of the origin, in track order (all finite).
    lon0, lat0 : float
        Position of the point ``(x[0], y[0])``, degrees.

    Returns
    -------
    (lon, lat) : arrays, degrees (longitude unwrapped)
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    dx, dy = np.diff(x), np.diff(y)
    lon = np.empty(x.shape)
    lat = np.empty(x.shape)
    lon[0], lat[0] = lon0, lat0
    for k in range(dx.size):
        la1 = lat[k]
        m1, _ = radii_of_curvature(la1)
        la2 = la1 + dy[k] / m1 / _DEG
        for _ in range(8):
            _, m = _simpson_factors(la1, la2)
            new = la1 + dy[k] / m / _DEG
            if abs(new - la2) < 1e-14:
                la2 = new
                break
            la2 = new
        g, _ = _simpson_factors(la1, la2)
        lat[k + 1] = la2
        lon[k + 1] = lon[k] + dx[k] / g / _DEG
    return lon, lat


def offset_lonlat(lon, lat, east_m, north_m):
    """Positions moved by small east and north offsets (m), radii at the mid latitude.

    For lever arms (tens of metres) the straight line in (λ, φ) and the local east/north of
    the start point agree to far below a millimetre.

    Parameters
    ----------
    lon, lat : array
        Longitude, degrees east; latitude, degrees north.
    east_m, north_m : array
        Offsets, m east and m north.

    Returns
    -------
    (lon, lat) : arrays, degrees
    """
    lon = np.asarray(lon, dtype=float)
    lat = np.asarray(lat, dtype=float)
    east_m = np.asarray(east_m, dtype=float)
    north_m = np.asarray(north_m, dtype=float)
    lat2 = lat
    for _ in range(3):
        g, m = _simpson_factors(lat, lat2)
        lat2 = lat + north_m / m / _DEG
    g, _ = _simpson_factors(lat, lat2)
    return lon + east_m / g / _DEG, lat2
