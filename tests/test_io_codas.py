"""Tests of adcpkit.io.codas: CODAS text products and the UHDAS/CODAS short-form netCDF.

The files are written here from the documented formats (method notes §1, §8.1, §8.5; pycurrents
``adcp_nc.py`` for the short form): comment lines with ``%`` or ``#``, a ``%`` line as a gap
in ``.btm``, the bad value 1e38, 7- and 8-column ``ens_hcorr.asc``.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import adcpkit
import adcpkit.core.navigation
import adcpkit.core.timeutil
from adcpkit.exceptions import CruiseQualityWarning
from adcpkit.io.codas import (
    CodasFormatError,
    read_codas_btm,
    read_codas_nav,
    read_codas_shortform,
    read_ens_hcorr,
    read_fix_file,
)


def test_nav_file_percent_comments(tmp_path):
    p = tmp_path / "aship.nav"
    p.write_text("% adcpsect navigation output\n%  dday  u  v\n"
                 "  150.003472   -0.1234    5.6789\n"
                 "  150.006944    1e38      1e38\n"
                 "\n"
                 "  150.010417    0.0100   -2.5000   17\n")
    ds = read_codas_nav(p, yearbase=2024)
    np.testing.assert_allclose(ds["dday"].values, [150.003472, 150.006944, 150.010417])
    np.testing.assert_allclose(ds["u_ship_water"].values, [-0.1234, np.nan, 0.01])
    np.testing.assert_allclose(ds["v_ship_water"].values, [5.6789, np.nan, -2.5])
    assert ds["u_ship_water"].attrs["units"] == "m s-1"
    dt = ds["time"].values[0] - np.datetime64("2024-05-30T00:05:00", "ns")
    assert abs(dt / np.timedelta64(1, "s")) < 0.1
    assert "time" not in read_codas_nav(p).coords  # no yearbase: dday only
    assert ds.attrs["codas_header"].startswith("% adcpsect")


def test_btm_gaps_and_hash_comments(tmp_path):
    p = tmp_path / "a.btm"
    p.write_text("# lst_btrk output\n"
                 "10.0 1.0 2.0 300.0\n10.1 1.1 2.1 310.0\n%\n"
                 "11.0 -1.0 0.5 1200.0\n%\n%\n12.0 0.0 0.0 1e38\n")
    ds = read_codas_btm(p, yearbase=1993)
    np.testing.assert_array_equal(ds["segment"].values, [0, 0, 1, 1 + 2])
    np.testing.assert_allclose(ds["bt_u"].values, [1.0, 1.1, -1.0, 0.0])
    np.testing.assert_allclose(ds["bt_depth"].values, [300.0, 310.0, 1200.0, np.nan])
    assert ds["time"].values[0] == np.datetime64("1993-01-11", "ns")
    bad = tmp_path / "bad.btm"
    bad.write_text("10.0 1.0 2.0\n")
    with pytest.raises(CodasFormatError, match="at least 4"):
        read_codas_btm(bad)
    empty = tmp_path / "empty.btm"
    empty.write_text("% nothing\n")
    with pytest.raises(CodasFormatError, match="no data"):
        read_codas_btm(empty)
    assert issubclass(CodasFormatError, ValueError)


def test_fix_file_unwraps_dateline(tmp_path):
    p = tmp_path / "a.gps"
    rows = [(283.0 + k / 288, 179.99 + 0.004 * k, -10.0 + 0.001 * k) for k in range(6)]
    lon = [((x + 180) % 360) - 180 for _, x, _ in rows]
    p.write_text("% fixes\n" + "".join("%14.7f %14.7f %14.7f\n" % (d, lo, la)
                                      for (d, _, la), lo in zip(rows, lon)))
    ds = read_fix_file(p, yearbase=1993)
    assert ds["fix_lon"].dims == ("fix_time",)
    assert np.all(np.diff(ds["fix_lon"].values) > 0)
    np.testing.assert_allclose(ds["fix_lon"].values, [x for _, x, _ in rows], atol=1e-6)
    assert ds["fix_time"].values.dtype.kind == "M"


def test_ens_hcorr_7_and_8_columns(tmp_path):
    p7 = tmp_path / "ens_hcorr.asc"
    p7.write_text("# heading correction\n# dday mean_hdg last_hdg mean_dh std_dh num badflag\n"
                  "150.0034722   10.00   10.50  0.95  0.20    300     0\n"
                  "150.0069444   11.00   11.50  0.00  0.00      0     1\n")
    d7 = read_ens_hcorr(p7)
    np.testing.assert_allclose(d7["dh"].values, [0.95, np.nan])  # the CODAS 0 in a gap is missing
    np.testing.assert_allclose(d7["dh_recorded"].values, [0.95, 0.0])
    assert "npersist" not in d7 and "source" not in d7
    p8 = tmp_path / "ens_hcorr8.asc"
    p8.write_text("# dday mean_hdg last_hdg mean_dh std_dh num badflag Npersist\n"
                  "150.0034722   10.00   10.50  0.95  0.20    300     0  0\n"
                  "150.0069444   11.00   11.50  0.00  0.00      0     1  3\n")
    d8 = read_ens_hcorr(p8, yearbase=2024)
    np.testing.assert_array_equal(d8["npersist"].values, [0, 3])
    assert np.isnan(d8["dh"].values[1])


def test_ens_hcorr_written_by_adcpkit(tmp_path):
    """adcpkit's own ens_hcorr text (8th column: source flag) reads back, filled values kept."""
    text = ("# adcpkit heading correction: dh = gyro - accurate heading (degrees)\n"
            "# source flag: 0 attitude, 1 interpolated, 2 model, -1 none\n"
            "150.0034722    10.00    10.50   0.95  0.20    300     0  0\n"
            "150.0069444    11.00    11.50   0.90  0.00      0     1  1\n"
            "150.0104167    12.00    12.50   0.00  0.00      0     1 -1\n")
    p = tmp_path / "ens_hcorr.asc"
    p.write_text(text)
    ds = read_ens_hcorr(p)
    np.testing.assert_array_equal(ds["source"].values, [0, 1, -1])
    np.testing.assert_allclose(ds["dh"].values, [0.95, 0.90, np.nan])


@pytest.fixture(scope="module")
def small_sim():
    cruise, _ = adcpkit.simulate.cruise("modern", seed=0, duration_days=0.25)
    return cruise.drop_dims(["fix_time", "attitude_time"])


def _short_form(path, cruise, *, with_yearbase_attr=True):
    """A CODAS short-form file from a cruise: absolute u = relative u + ship velocity."""
    ship = adcpkit.core.navigation.ship_velocity_from_fixes(cruise)
    us, vs = ship["u_ship"].values, ship["v_ship"].values
    n, nc = cruise.sizes["time"], cruise.sizes["depth_cell"]
    fill = 1e38
    u_abs = cruise["u"].values.astype(float) + us[:, None]
    v_abs = cruise["v"].values.astype(float) + vs[:, None]
    dday = adcpkit.core.timeutil.dday_from_time(cruise["time"].values, 2024)
    ds = xr.Dataset(
        {
            "lon": ("time", cruise["lon"].values),
            "lat": ("time", cruise["lat"].values),
            "depth": (("time", "depth_cell"), np.repeat(cruise["depth"].values[None, :], n, axis=0)),
            "u": (("time", "depth_cell"), np.where(np.isfinite(u_abs), u_abs, fill).astype("f4")),
            "v": (("time", "depth_cell"), np.where(np.isfinite(v_abs), v_abs, fill).astype("f4")),
            "pg": (("time", "depth_cell"), cruise["pg"].values.astype("i1")),
            "pflag": (("time", "depth_cell"), np.zeros((n, nc), "i1")),
            "heading": ("time", cruise["heading"].values.astype("f4")),
            "uship": ("time", np.where(np.isfinite(us), us, fill).astype("f4")),
            "vship": ("time", np.where(np.isfinite(vs), vs, fill).astype("f4")),
            "num_pings": ("time", np.full(n, 107, "i2")),
            "ensemble_seconds": ("num_configs", np.array([300.0], "f4")),
            "index_config_start": ("num_configs", np.array([0], "i4")),
        },
        coords={"time": ("time", dday)},
    )
    ds["time"].attrs["units"] = "days since 2024-01-01 00:00:00"
    for k in ("u", "v", "uship", "vship"):
        ds[k].encoding["_FillValue"] = np.float32(fill)
        ds[k].attrs["units"] = "meter second-1"
    ds.attrs = {"cruise_id": "km2405", "sonar": "os75nb", "Conventions": "COARDS CF-1.8"}
    if with_yearbase_attr:
        ds.attrs["yearbase"] = np.int32(2024)
    ds.to_netcdf(path)
    return us, vs


def test_short_form_to_cruise(tmp_path, small_sim):
    cruise = small_sim.isel(time=slice(0, 60))
    p = tmp_path / "os75nb.nc"
    us, vs = _short_form(p, cruise)
    ds = read_codas_shortform(p)
    assert ds.attrs["instrument"] == "os75nb" and ds.attrs["yearbase"] == 2024
    assert ds.attrs["cruise_id"] == "km2405"
    ok = np.isfinite(us)
    # ship-relative velocity = absolute - ship velocity (float32 storage)
    np.testing.assert_allclose(ds["u"].values[ok], cruise["u"].values[ok], atol=2e-6, equal_nan=True)
    np.testing.assert_allclose(ds["v"].values[ok], cruise["v"].values[ok], atol=2e-6, equal_nan=True)
    assert np.all(np.isnan(ds["u"].values[~ok]))
    assert not np.any(np.abs(np.nan_to_num(ds["u_absolute"].values)) > 1e30)
    def close(a, b):  # dday as float64 keeps times to about a microsecond
        return np.abs((a - b) / np.timedelta64(1, "ms")).max() < 1

    assert close(ds["time"].values, cruise["time"].values)
    # contiguous ensembles start where the previous one ended (120-s ensembles stay 120 s)
    assert close(ds["time_start"].values[1:], cruise["time_start"].values[1:])
    assert (ds["time"] - ds["time_start"]).values[0] == np.timedelta64(300, "s")
    np.testing.assert_allclose(ds["depth"].values, cruise["depth"].values)
    adcpkit.check_cruise(ds)
    # yearbase from the time units when the attribute is missing
    p2 = tmp_path / "noyb.nc"
    _short_form(p2, cruise, with_yearbase_attr=False)
    assert read_codas_shortform(p2).attrs["yearbase"] == 2024


def test_short_form_missing_variable_and_depth_warning(tmp_path, small_sim):
    cruise = small_sim.isel(time=slice(0, 20))
    p = tmp_path / "a.nc"
    _short_form(p, cruise)
    with xr.open_dataset(p) as src:
        full = src.load()
    full.drop_vars("uship").to_netcdf(tmp_path / "b.nc")
    with pytest.raises(CodasFormatError, match="uship"):
        read_codas_shortform(tmp_path / "b.nc")
    with xr.open_dataset(p, decode_times=False) as src:
        full = src.load()
    dep = full["depth"].values.copy()
    dep[10:] += 8.0
    full["depth"] = (("time", "depth_cell"), dep)
    full.to_netcdf(tmp_path / "c.nc")
    with pytest.warns(CruiseQualityWarning, match="bin depths vary"):
        read_codas_shortform(tmp_path / "c.nc")
