"""Navigation: local metres, fix velocities per ensemble, lever arm (method notes §1, §2.3, §7)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import adcpkit
from adcpkit.core.navigation import (
    fixes_from_cruise,
    local_metres_from_lonlat,
    lonlat_from_local_metres,
    metres_per_degree,
    positions_at,
    ship_velocity_from_fixes,
    translate_fixes,
)
from adcpkit.exceptions import InsufficientDataError


def test_metric_factors():
    """APN (1975) values: 111,320.58 m per degree longitude and 110,567.24 m per degree
    latitude at the equator (the formula's own values); 1852 m per minute of latitude at 45 N."""
    hx, hy = metres_per_degree(0.0)
    assert hx == pytest.approx(111320.58, abs=0.01)
    assert hy == pytest.approx(110567.24, abs=0.01)
    assert metres_per_degree(45.0)[1] / 60 == pytest.approx(1852.0, abs=1.0)


def test_local_metres_unwraps_dateline():
    """The equirectangular local metres use the WGS84 factors (a·π/180 per degree of longitude
    at the equator)."""
    lon = np.array([179.9, 179.95, -179.95, -179.9])
    x, y = local_metres_from_lonlat(lon, np.zeros(4))
    np.testing.assert_allclose(np.diff(x), np.array([0.05, 0.1, 0.05]) * 6378137.0 * np.pi / 180, rtol=1e-9)
    lon2, lat2 = lonlat_from_local_metres(x, y, 179.9, 0.0, 0.0)
    np.testing.assert_allclose(((lon2 + 180) % 360) - 180, lon, atol=1e-9)


def test_fix_velocity_p10(p10_sim):
    """Fix velocity per 5-min ensemble minus the true ship velocity: GPS noise of the two end
    fixes, sqrt(2 (1 - rho)) sigma_p / T per component = sqrt(2 (1 - 0.19)) 30/300 = 0.127 m/s,
    mean zero (SE ~0.0015 m/s over ~8600 ensembles)."""
    ds, truth = p10_sim
    V = ship_velocity_from_fixes(ds)
    five = (ds["time"] - ds["time_start"]).values.astype("timedelta64[s]").astype(int) == 300
    for c in ("u", "v"):
        err = (V[f"{c}_ship"] - truth[f"{c}_ship"]).values[five]
        assert np.mean(err) == pytest.approx(0.0, abs=0.006)
        assert np.std(err) == pytest.approx(np.sqrt(2 * (1 - np.exp(-300 / 180))) * 30 / 300, rel=0.08)
    assert V["u_ship"].attrs["units"] == "m s-1"


def test_fix_velocity_modern_uses_high_rate_fixes(modern_sim):
    """With 1-s fixes (sigma 3 m, tau 60 s) the 5-min velocity error is ~sqrt(2) 3/300 =
    0.014 m/s per component."""
    ds, truth = modern_sim
    assert fixes_from_cruise(ds).sizes["fix_time"] == ds.sizes["fix_time"]
    V = ship_velocity_from_fixes(ds)
    err = (V["u_ship"] - truth["u_ship"]).values
    assert np.nanstd(err) == pytest.approx(np.sqrt(2) * 3 / 300, rel=0.3)


def test_positions_not_interpolated_across_gaps():
    t = np.array(["2024-01-01T00:00", "2024-01-01T00:05", "2024-01-01T02:00"], dtype="datetime64[ns]")
    fixes = xr.Dataset({"lon": ("fix_time", [0.0, 3.0, 9.0]), "lat": ("fix_time", [0.0, 0.0, 0.0])},
                       coords={"fix_time": t})
    q = np.array(["2024-01-01T00:02:30", "2024-01-01T01:00", "2024-01-01T02:00", "2024-01-01T03:00"],
                 dtype="datetime64[ns]")
    x, _ = positions_at(fixes, q)
    assert x[0] == pytest.approx(1.5)
    assert np.isnan(x[1]) and x[2] == 9.0 and np.isnan(x[3])


def test_lever_arm_translation_undoes_simulated_offset():
    """Fixes of an antenna 1 m port and 30 m aft of the transducer, translated by the lever arm,
    land on the transducer to within gyro error x arm (1 deg x 30 m = 0.5 m), except during
    fast heading slews on station, where the interpolated ensemble heading lags (a few m)."""
    kw = dict(duration_days=0.3, gps_sigma_m=1e-6, bt_runs=())
    base, _ = adcpkit.simulate.cruise("modern", seed=9, **kw)
    arm, _ = adcpkit.simulate.cruise("modern", seed=9, lever_arm_m=(1.0, -30.0), **kw)
    fixed = translate_fixes(arm, 1.0, -30.0)
    hx, hy = metres_per_degree(base["lat"].values)
    err = np.hypot((fixed["lon"] - base["lon"]).values * hx, (fixed["lat"] - base["lat"]).values * hy)
    assert np.percentile(err, 95) < 1.0
    assert err.max() < 6.0
    assert fixed.attrs["lever_arm_forward_m"] == -30.0
    assert "translate_fixes" in fixed.attrs["history"]
    assert "lever_arm_forward_m" not in arm.attrs  # input not modified


def test_too_few_fixes():
    ds, _ = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.2)
    ds = ds.drop_dims("fix_time")
    ds = ds.assign(lon=ds["lon"] * np.nan, lat=ds["lat"] * np.nan,
                   lon_start=ds["lon_start"] * np.nan, lat_start=ds["lat_start"] * np.nan)
    with pytest.raises(InsufficientDataError, match="fix"):
        fixes_from_cruise(ds)
