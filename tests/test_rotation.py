"""Non-destructive rotation (method notes §6.3, §6.4, pitfalls 1-3)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

import adcpkit
from adcpkit.core.rotation import rotate, rotation_applied, unrotate


@pytest.fixture(scope="module")
def cruise():
    ds, _ = adcpkit.simulate.cruise("modern", seed=4, duration_days=0.5)
    return ds


def _U(ds, bt=False):
    if bt:
        return ds["bt_u"].values + 1j * ds["bt_v"].values
    return ds["u"].values.astype(float) + 1j * ds["v"].values.astype(float)


def test_sign_convention():
    """Positive phase rotates counter-clockwise: east (1, 0) rotated by +90 deg points north;
    the amplitude multiplies (pitfall 2)."""
    t = np.array(["2024-01-01T00:05"], dtype="datetime64[ns]")
    ds = xr.Dataset({"u": (("time", "depth_cell"), [[1.0]]), "v": (("time", "depth_cell"), [[0.0]])},
                    coords={"time": t, "depth_cell": [1]})
    out = rotate(ds, amplitude=2.0, phase_deg=90.0, bottom=False)
    assert float(out["u"][0, 0]) == pytest.approx(0.0, abs=1e-12)
    assert float(out["v"][0, 0]) == pytest.approx(2.0)
    # a heading correction dh is the same counter-clockwise rotation, e^{+i dh}
    out = rotate(ds, dh=[90.0], bottom=False)
    assert float(out["v"][0, 0]) == pytest.approx(1.0)


def test_rotation_is_not_in_place(cruise):
    before = cruise.copy(deep=True)
    rotate(cruise, amplitude=1.01, phase_deg=2.0, dh=np.full(cruise.sizes["time"], 0.5))
    xr.testing.assert_identical(cruise, before)


def test_rotations_compose_and_undo(cruise):
    dh = np.linspace(-1, 1, cruise.sizes["time"])
    one = rotate(rotate(cruise, dh=dh), amplitude=1.008, phase_deg=0.25)
    both = rotate(cruise, amplitude=1.008, phase_deg=0.25, dh=dh)
    np.testing.assert_allclose(_U(one), _U(both), rtol=1e-6, equal_nan=True)
    amp, phase, dh_acc = rotation_applied(one)
    assert (amp, phase) == (pytest.approx(1.008), pytest.approx(0.25))
    np.testing.assert_allclose(dh_acc, dh)
    back = unrotate(one)
    np.testing.assert_allclose(_U(back), _U(cruise), rtol=1e-5, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(_U(back, bt=True), _U(cruise, bt=True), atol=1e-12, equal_nan=True)
    assert "rotation_amplitude" not in back.attrs and "heading_correction" not in back
    assert back.attrs["history"].count("rotation.rotate(") == 3
    assert back.attrs["history"].endswith("adcpkit.core.rotation.unrotate()")


def test_hly_closed_form(cruise):
    """Rotating by amplitude 1.008 and 0.25 deg divides a later calibration's amplitude by 1.008
    and lowers its phase by 0.25 deg (pycurrents HLY 2018 regression): the velocities are
    multiplied by exactly 1.008 e^{i 0.25 deg}."""
    out = rotate(cruise, amplitude=1.008, phase_deg=0.25)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = _U(out) / _U(cruise)
    ok = np.isfinite(ratio) & (np.abs(_U(cruise)) > 0.1)
    np.testing.assert_allclose(np.abs(ratio[ok]), 1.008, rtol=1e-6)
    np.testing.assert_allclose(np.angle(ratio[ok], deg=True), 0.25, atol=1e-4)


def test_water_only_rotation(cruise):
    out = rotate(cruise, phase_deg=1.0, bottom=False)
    np.testing.assert_array_equal(out["bt_u"].values, cruise["bt_u"].values)
    with pytest.raises(ValueError, match="compose"):
        rotate(out, phase_deg=1.0)
    np.testing.assert_allclose(_U(unrotate(out)), _U(cruise), atol=1e-6, equal_nan=True)


def test_rejects_missing_dh_and_bad_amplitude(cruise):
    dh = np.zeros(cruise.sizes["time"])
    dh[3] = np.nan
    with pytest.raises(ValueError, match="missing"):
        rotate(cruise, dh=dh)
    with pytest.raises(ValueError, match="positive"):
        rotate(cruise, amplitude=0.0)
