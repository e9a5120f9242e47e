"""netCDF round trips, no overwriting, nothing half-written."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import adcpkit


@pytest.fixture(scope="module")
def cruise():
    ds, _ = adcpkit.simulate.cruise("modern", seed=2, duration_days=0.4)
    return ds


def test_round_trip(cruise, tmp_path):
    path = adcpkit.save_cruise(cruise, tmp_path / "c.nc")
    back = adcpkit.open_cruise(path)
    for name in cruise.variables:
        a, b = cruise[name].values, back[name].values
        if np.issubdtype(a.dtype, np.datetime64):
            np.testing.assert_array_equal(a, b)
        else:
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12, equal_nan=True, err_msg=name)
    assert back.attrs["yearbase"] == cruise.attrs["yearbase"]
    assert "save_cruise" in back.attrs["history"]
    np.testing.assert_allclose(back["dday"], cruise["dday"])


def test_input_not_mutated(cruise, tmp_path):
    before = cruise.copy(deep=True)
    adcpkit.save_cruise(cruise, tmp_path / "c.nc")
    xr.testing.assert_identical(cruise, before)


def test_refuses_to_overwrite(cruise, tmp_path):
    path = tmp_path / "c.nc"
    adcpkit.save_cruise(cruise, path)
    size = path.stat().st_size
    with pytest.raises(FileExistsError):
        adcpkit.save_cruise(cruise.isel(time=slice(0, 10)), path)
    assert path.stat().st_size == size
    adcpkit.save_cruise(cruise.isel(time=slice(0, 10)), path, overwrite=True)
    assert adcpkit.open_cruise(path).sizes["time"] == 10


def test_failed_write_keeps_existing_file(cruise, tmp_path):
    path = tmp_path / "c.nc"
    adcpkit.save_cruise(cruise, path)
    bad = cruise.copy()
    bad.attrs = dict(cruise.attrs, unserialisable={"a": 1})  # netCDF cannot store a dict
    with pytest.raises(Exception):
        adcpkit.save_cruise(bad, path, overwrite=True)
    assert adcpkit.open_cruise(path).sizes["time"] == cruise.sizes["time"]
    assert [p.name for p in tmp_path.iterdir()] == ["c.nc"]  # no partial file left


def test_open_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        adcpkit.open_cruise(tmp_path / "nope.nc")
