"""Plain-text summaries of cruise and truth Datasets (for the command line and notebooks)."""

from __future__ import annotations

import numpy as np
import xarray as xr

__all__ = ["cruise_summary", "truth_summary", "format_estimate", "latitude_text", "longitude_bounds", "longitude_text"]


def _fraction(mask) -> str:
    return f"{100.0 * float(np.mean(mask)):.1f} %"


def latitude_text(lat: float, *, decimals: int = 3) -> str:
    """A latitude with its hemisphere: ``21.300°N``, ``12.500°S``.

    Parameters
    ----------
    lat : float
        Latitude, degrees north.
    decimals : int, keyword-only
        Decimals of the degrees (default 3).
    """
    if not np.isfinite(lat):
        return "nan"
    return f"{abs(lat):.{decimals}f}°{'S' if lat < 0 else 'N'}"


def longitude_text(lon: float, *, decimals: int = 3) -> str:
    """A longitude with its hemisphere, wrapped to [-180, 180): ``157.998°W``, ``3.250°E``
    (an unwrapped 190.0 east reads ``170.000°W``).

    Parameters
    ----------
    lon : float
        Longitude, degrees east (any multiple of 360 off).
    decimals : int, keyword-only
        Decimals of the degrees (default 3).
    """
    if not np.isfinite(lon):
        return "nan"
    wrapped = (lon + 180.0) % 360.0 - 180.0
    rounded = round(wrapped, decimals)
    if rounded == -180.0:
        return f"{180:.{decimals}f}°W"
    return f"{abs(rounded):.{decimals}f}°{'W' if rounded < 0 else 'E'}"


def longitude_bounds(lon) -> tuple[float, float]:
    """The western and eastern ends of the shortest arc of longitude holding every value:
    a track over the dateline (179.9°E to 179.9°W) gives (179.9, -179.9), not the whole
    globe that its minimum and maximum would say.

    Parameters
    ----------
    lon : array_like
        Longitudes, degrees east (any wrapping; NaN ignored).

    Returns
    -------
    (float, float)
        West end, east end, degrees east in [-180, 180) (NaN, NaN without a finite value).
    """
    x = np.asarray(lon, float)
    x = np.sort((x[np.isfinite(x)] + 180.0) % 360.0 - 180.0)
    if x.size == 0:
        return np.nan, np.nan
    gaps = np.diff(np.concatenate([x, [x[0] + 360.0]]))  # the last one: across the dateline
    k = int(np.argmax(gaps))  # the arc left out is the widest gap between neighbours
    return float(x[(k + 1) % x.size]), float(x[k])


def cruise_summary(ds: xr.Dataset) -> str:
    """Text summary of a cruise Dataset: span, ensembles, bins, BT, attitude and fix coverage.

    Parameters
    ----------
    ds : xarray.Dataset
        A cruise Dataset (docs/data-model.md).
    """
    length = (ds["time"] - ds["time_start"]).values.astype("timedelta64[ms]").astype(float) / 1e3
    lens, counts = np.unique(np.round(length), return_counts=True)
    common = ", ".join(f"{int(c)} x {lv:g} s" for lv, c in sorted(zip(lens, counts), key=lambda x: -x[1])[:3])
    u = ds["u"].values
    lines = [
        f"cruise {ds.attrs.get('cruise_id', '?')} ({ds.attrs.get('instrument', '?')}), "
        f"yearbase {ds.attrs['yearbase']}",
        f"  time      {str(ds['time'].values[0])[:19]} to {str(ds['time'].values[-1])[:19]} UTC "
        f"(dday {float(ds['dday'][0]):.4f} to {float(ds['dday'][-1]):.4f})",
        f"  ensembles {ds.sizes['time']} ({common}{', ...' if lens.size > 3 else ''})",
        f"  bins      {ds.sizes['depth_cell']}, centres {float(np.nanmin(ds['depth'].values)):.1f} to "
        f"{float(np.nanmax(ds['depth'].values)):.1f} m; good velocities {_fraction(np.isfinite(u))}",
        f"  position  lat {latitude_text(float(ds['lat'].min()))} to {latitude_text(float(ds['lat'].max()))}, "
        f"lon {longitude_text(longitude_bounds(ds['lon'].values)[0])} to "
        f"{longitude_text(longitude_bounds(ds['lon'].values)[1])}",
    ]
    if "bt_u" in ds:
        lines.append(f"  bottom track in {int(np.isfinite(ds['bt_u']).sum())} ensembles "
                     f"({_fraction(np.isfinite(ds['bt_u']))})")
    if "heading_attitude" in ds:
        lines.append(f"  attitude heading in {_fraction(np.isfinite(ds['heading_attitude']))} of ensembles")
    if "attitude_time" in ds.dims:
        lines.append(f"  attitude stream: {ds.sizes['attitude_time']} samples")
    if "fix_time" in ds.dims:
        lines.append(f"  GPS fixes: {ds.sizes['fix_time']} on fix_time")
    return "\n".join(lines)


def truth_summary(truth: xr.Dataset) -> str:
    """Text summary of a simulator truth Dataset.

    Parameters
    ----------
    truth : xarray.Dataset
        Truth Dataset from :func:`adcpkit.simulate.cruise`.
    """
    a = truth.attrs
    kinds = truth["event_kind"].values
    return "\n".join([
        f"truth of {a.get('cruise_id', '?')} (preset {a.get('preset')!r}, seed {a.get('seed')})",
        f"  amplitude A = {a['amplitude']:.4f}, A_bt = {a['amplitude_bt']:.4f}",
        f"  phase phi + beta = {a['phase_deg']:.3f} deg (phi = {a['transducer_phase_deg']:.3f}, "
        f"beta = {a['antenna_offset_deg']:.3f})",
        f"  gyro error: mean {float(truth['gyro_error'].mean()):.3f} deg, "
        f"std {float(truth['gyro_error'].std()):.3f} deg",
        f"  events: {kinds.size} ({int((np.abs(kinds) == 1).sum())} speed changes, "
        f"{int((np.abs(kinds) == 2).sum())} turns); stations {truth.sizes.get('station', 0)}; "
        f"attitude outages {truth.sizes.get('attitude_gap', 0)}",
    ])


def format_estimate(value: float, se: float, *, digits: int = 2) -> str:
    """An estimate and its standard error, both rounded at the SE's second significant digit.

    Parameters
    ----------
    value : float
        The estimate (any unit).
    se : float
        Its standard error (same unit); NaN or 0 prints the value with 4 significant digits.
    digits : int, keyword-only
        Significant digits kept of the SE.

    Examples
    --------
    >>> format_estimate(1.0063841061437184, 0.000756)
    '1.00638 +/- 0.00076'
    >>> format_estimate(-1.7012, 0.0431)
    '-1.701 +/- 0.043'
    """
    import math

    if not (math.isfinite(se) and se > 0) or not math.isfinite(value):
        return f"{value:.4g}" + ("" if math.isnan(se) else f" +/- {se:.2g}")
    decimals = max(0, digits - 1 - math.floor(math.log10(se)))
    return f"{value:.{decimals}f} +/- {se:.{decimals}f}"
