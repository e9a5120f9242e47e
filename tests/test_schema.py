"""The cruise data model and its guard, check_cruise (docs/data-model.md)."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import adcpkit
from adcpkit.core.schema import REQUIRED_VARIABLES, VARIABLES, with_cf_attrs
from adcpkit.exceptions import (
    CruiseFormatError,
    CruiseQualityWarning,
    MissingVariableError,
    PositionError,
    TimeOrderError,
    UnitsError,
)


@pytest.fixture(scope="module")
def cruise():
    ds, _ = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.5, bt_runs=())
    return ds


def test_simulated_cruise_passes(cruise):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert adcpkit.check_cruise(cruise) is cruise


def test_errors_are_value_errors():
    for cls in (CruiseFormatError, MissingVariableError, TimeOrderError, UnitsError, PositionError):
        assert issubclass(cls, ValueError)


@pytest.mark.parametrize("name", REQUIRED_VARIABLES)
def test_missing_required_variable(cruise, name):
    bad = cruise.drop_vars(name) if name not in cruise.dims else cruise.drop_vars(name)
    with pytest.raises(MissingVariableError, match=repr(name)):
        adcpkit.check_cruise(bad)


def test_missing_yearbase(cruise):
    bad = cruise.copy()
    bad.attrs = {k: v for k, v in cruise.attrs.items() if k != "yearbase"}
    with pytest.raises(MissingVariableError, match="yearbase"):
        adcpkit.check_cruise(bad)


def test_duplicate_times(cruise):
    t = cruise["time"].values.copy()
    t[10] = t[9]
    with pytest.raises(TimeOrderError, match="duplicate"):
        adcpkit.check_cruise(cruise.assign_coords(time=t))


def test_decreasing_times(cruise):
    t = cruise["time"].values.copy()
    t[10], t[11] = t[11], t[10]
    with pytest.raises(TimeOrderError, match="not increasing"):
        adcpkit.check_cruise(cruise.assign_coords(time=t))


def test_time_start_after_end(cruise):
    """A Dataset stamped at the ensemble start (VmDas style) instead of the end is caught."""
    bad = cruise.assign(time_start=("time", cruise["time"].values + np.timedelta64(1, "s")))
    with pytest.raises(TimeOrderError, match="time_start"):
        adcpkit.check_cruise(bad)


def test_non_datetime_time(cruise):
    bad = cruise.assign_coords(time=np.arange(cruise.sizes["time"], dtype=float))
    with pytest.raises(TimeOrderError, match="datetime64"):
        adcpkit.check_cruise(bad)


@pytest.mark.parametrize("factor, unit", [(100.0, "cm/s"), (1000.0, "mm/s")])
def test_velocity_units(cruise, factor, unit):
    bad = cruise.assign(u=cruise["u"] * factor, v=cruise["v"] * factor)
    with pytest.raises(UnitsError, match=re.escape(unit)):
        adcpkit.check_cruise(bad)


def test_bt_velocity_units(cruise):
    ds, _ = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.3)
    bad = ds.assign(bt_u=ds["bt_u"] * 100)
    with pytest.raises(UnitsError, match="bt_u"):
        adcpkit.check_cruise(bad)


def test_velocity_units_attribute(cruise):
    bad = cruise.copy()
    bad["v"] = cruise["v"].copy()
    bad["v"].attrs["units"] = "cm s-1"
    with pytest.raises(UnitsError, match="'v' has units"):
        adcpkit.check_cruise(bad)


def test_codas_bad_value_left_in(cruise):
    u = cruise["u"].values.copy()
    u[0, :] = 1e38
    with pytest.raises(UnitsError):
        adcpkit.check_cruise(cruise.assign(u=(cruise["u"].dims, u)))


def test_heading_in_radians(cruise):
    bad = cruise.assign(heading=np.deg2rad(cruise["heading"]))
    with pytest.raises(UnitsError, match="radians"):
        adcpkit.check_cruise(bad)


def _northward(cruise, heading, course_deg=0.0):
    """The cruise on a straight course (`course_deg`, default due north) at 5 m/s, steering
    `heading`."""
    t = (cruise["time"].values - cruise["time"].values[0]) / np.timedelta64(1, "s")
    c = np.deg2rad(course_deg)
    lat = -10.0 + 5.0 * np.cos(c) * t / 110_600.0
    lon = 150.0 + 5.0 * np.sin(c) * t / 109_600.0
    return cruise.assign(lat=("time", lat), lon=("time", lon), heading=("time", heading))


def test_course_within_6_degrees_of_north_is_not_radians(cruise):
    """A ship steering 0.5-5.5° (degrees) has headings inside [0, 2π]: the course over ground
    shows they are degrees, so no error and no warning."""
    n = cruise.sizes["time"]
    h = 3.0 + 2.5 * np.sin(np.arange(n) / 7.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", CruiseQualityWarning)
        adcpkit.check_cruise(_northward(cruise, h))
    with pytest.raises(UnitsError, match="read as radians"):  # radians steering 84-94°
        adcpkit.check_cruise(_northward(cruise, np.deg2rad(h + 86.0), course_deg=89.0))
    still = _northward(cruise, h).assign(lat=("time", np.full(n, -10.0)))  # on station: cannot tell
    with pytest.warns(CruiseQualityWarning, match="no course over ground"):
        adcpkit.check_cruise(still)


def test_heading_out_of_range(cruise):
    with pytest.raises(UnitsError, match="heading"):
        adcpkit.check_cruise(cruise.assign(heading=cruise["heading"] + 1000.0))


def test_longitude_not_unwrapped(cruise):
    lon = cruise["lon"].values.copy()
    lon[100:] += 360.0  # a wrap into [0, 360) half way: as if it crossed the dateline
    with pytest.raises(PositionError, match="unwrap"):
        adcpkit.check_cruise(cruise.assign(lon=("time", lon)))


def test_unwrapped_longitude_across_dateline_is_fine(cruise):
    lon = np.linspace(178.0, 182.0, cruise.sizes["time"])  # continuous past 180
    adcpkit.check_cruise(cruise.assign(lon=("time", lon), lon_start=("time", lon)))


def test_latitude_out_of_range(cruise):
    with pytest.raises(PositionError, match="lat"):
        adcpkit.check_cruise(cruise.assign(lat=cruise["lat"] + 100.0))


def test_longitude_out_of_range(cruise):
    with pytest.raises(PositionError, match="lon"):
        adcpkit.check_cruise(cruise.assign(lon=cruise["lon"] + 1000.0))


def test_wrong_dimensions(cruise):
    bad = cruise.assign(u=cruise["u"].transpose())
    with pytest.raises(CruiseFormatError, match="dimensions"):
        adcpkit.check_cruise(bad)


def test_depth_cell_must_be_one_based(cruise):
    bad = cruise.assign_coords(depth_cell=cruise["depth_cell"].values - 1)
    with pytest.raises(CruiseFormatError, match="1-based"):
        adcpkit.check_cruise(bad)


def test_depth_positive_down(cruise):
    bad = cruise.assign(depth=-cruise["depth"])
    with pytest.raises(CruiseFormatError, match="positive down"):
        adcpkit.check_cruise(bad)


def test_fix_time_checked(modern_sim):
    ds, _ = modern_sim
    t = ds["fix_time"].values.copy()
    t[5] = t[4]
    with pytest.raises(TimeOrderError, match="fix_time"):
        adcpkit.check_cruise(ds.assign_coords(fix_time=t))


def test_warns_on_implausible_speeds(cruise):
    u = cruise["u"].values.copy()
    u[:, :10] = 15.0
    with pytest.warns(CruiseQualityWarning, match="more than a ship"):
        adcpkit.check_cruise(cruise.assign(u=(cruise["u"].dims, u)))


def test_warns_on_wrong_yearbase(cruise):
    bad = cruise.copy()
    bad.attrs = dict(cruise.attrs, yearbase=2020)
    with pytest.warns(CruiseQualityWarning, match="yearbase"):
        adcpkit.check_cruise(bad)


def test_warns_on_long_gap(cruise):
    shift = np.where(np.arange(cruise.sizes["time"]) >= 50, np.timedelta64(2, "D"), np.timedelta64(0, "D"))
    bad = cruise.assign_coords(time=cruise["time"].values + shift)
    bad = bad.assign(time_start=("time", cruise["time_start"].values + shift))
    with pytest.warns(CruiseQualityWarning) as rec:
        adcpkit.check_cruise(bad)
    assert any("time gap" in str(w.message) for w in rec)


def test_check_does_not_modify(cruise):
    before = cruise.copy(deep=True)
    adcpkit.check_cruise(cruise)
    xr.testing.assert_identical(cruise, before)


def test_cf_attributes_on_every_variable(cruise):
    ds = with_cf_attrs(cruise)
    for name, var in ds.variables.items():
        assert "long_name" in var.attrs, name
        if not np.issubdtype(var.dtype, np.datetime64):
            assert "units" in var.attrs, name


def test_every_variable_documented():
    doc = (Path(__file__).resolve().parents[1] / "docs" / "data-model.md").read_text()
    for name in VARIABLES:
        assert f"`{name}`" in doc, f"{name} is not documented in docs/data-model.md"


def _with_cells_per_ensemble(ds):
    """`ds` with ``depth`` on (time, depth_cell): every other ensemble 2 m deeper with its last
    three cells missing (velocities NaN there)."""
    depth = np.tile(ds["depth"].values, (ds.sizes["time"], 1)).astype(float)
    depth[::2] += 2.0
    depth[::2, -3:] = np.nan
    u, v = ds["u"].values.copy(), ds["v"].values.copy()
    u[::2, -3:] = np.nan
    v[::2, -3:] = np.nan
    return ds.assign(depth=(("time", "depth_cell"), depth, dict(ds["depth"].attrs)),
                     u=(ds["u"].dims, u, dict(ds["u"].attrs)), v=(ds["v"].dims, v, dict(ds["v"].attrs)))


def test_cells_per_ensemble_pass(cruise):
    """``depth`` on (time, depth_cell) (adaptive cells) is part of the data model."""
    ds = _with_cells_per_ensemble(cruise)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert adcpkit.check_cruise(ds) is ds


def test_cells_per_ensemble_errors(cruise):
    """Per-ensemble cells must increase in depth, have no hole before an ensemble's last cell,
    and every velocity needs its cell's depth."""
    ds = _with_cells_per_ensemble(cruise)
    d = ds["depth"].values.copy()
    d[3, 5] = d[3, 4] - 1.0
    with pytest.raises(CruiseFormatError, match="increase with depth_cell in every ensemble"):
        adcpkit.check_cruise(ds.assign(depth=(ds["depth"].dims, d)))
    d = ds["depth"].values.copy()
    d[5, 2] = np.nan
    with pytest.raises(CruiseFormatError, match="missing cell between valid ones"):
        adcpkit.check_cruise(ds.assign(depth=(ds["depth"].dims, d)))
    u = ds["u"].values.copy()
    u[0, -1] = 0.1
    with pytest.raises(CruiseFormatError, match="cells without a depth"):
        adcpkit.check_cruise(ds.assign(u=(ds["u"].dims, u, dict(ds["u"].attrs))))
    with pytest.raises(CruiseFormatError, match=r"wants \('depth_cell',\) or \('time', 'depth_cell'\)"):
        adcpkit.check_cruise(ds.assign(depth=(("depth_cell", "time"), ds["depth"].values.T)))
