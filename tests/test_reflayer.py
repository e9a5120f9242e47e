"""Reference layer (method notes §2.3)."""

from __future__ import annotations

import numpy as np
import pytest

from adcpkit.core.reflayer import reference_layer
from adcpkit.exceptions import InsufficientDataError


def test_reference_layer_is_minus_layer_mean(p10_sim):
    """U_R = -S with S = (1/A) e^{-i(phi + eps)} (U_ocean - U_ship) + noise; the per-ensemble
    noise of the 16-bin mean is ~0.006 m/s at 5 min, and vertical shear (1e-3 1/s, random per
    leg) averages out over a layer centred on z_ref; so the rms misfit is < 0.02 m/s."""
    ds, truth = p10_sim
    ref = reference_layer(ds)
    UR = ref["u_ship_water"].values + 1j * ref["v_ship_water"].values
    phi = truth.attrs["transducer_phase_deg"]
    S = (np.exp(-1j * np.deg2rad(phi + truth["gyro_error"].values)) / truth.attrs["amplitude"]
         * (truth["u_ocean_ref"] + 1j * truth["v_ocean_ref"] - truth["u_ship"] - 1j * truth["v_ship"]).values)
    err = np.abs(UR + S)
    assert np.sqrt(np.nanmean(err**2)) < 0.02
    assert ref.attrs["reference_bins"] == "5-20"
    assert (ref["ref_n_bins"].max() == 16)


def test_pg_threshold_excludes_bins(p10_sim):
    ds, _ = p10_sim
    pg = ds["pg"].values.copy()
    pg[:, 4:10] = 10
    ref = reference_layer(ds.assign(pg=(ds["pg"].dims, pg)), pg_min=30)
    assert int(ref["ref_n_bins"].max()) == 10


def test_bad_bins_and_empty_layer(p10_sim):
    ds, _ = p10_sim
    with pytest.raises(InsufficientDataError, match="do not fit"):  # a profile too short for it
        reference_layer(ds, bins=(5, 200))
    short = ds.isel(depth_cell=slice(0, 16))  # a 16-bin profile and the CODAS default bins 5-20
    with pytest.raises(InsufficientDataError, match=r"inside 1-16"):
        reference_layer(short, bins=(5, 20))
    with pytest.raises(ValueError, match="first <= last"):  # not a layer at all
        reference_layer(ds, bins=(20, 5))
    empty = ds.assign(u=ds["u"] * np.nan)
    with pytest.raises(InsufficientDataError, match="reference layer"):
        reference_layer(empty)


def test_layer_from_depth_with_cells_per_ensemble(p10_sim):
    """With ``depth`` on (time, depth_cell) the layer is a depth range: two implementations
    agree. (1) Every ensemble with the same cells as the fixed grid gives the fixed-grid result
    exactly. (2) A cruise whose cells are shifted down by one bin in half the ensembles (bin k
    then sits where bin k+1 was) gives, in those ensembles, the fixed-grid layer of the same
    depths, not of the same bin numbers."""
    from adcpkit.core.reflayer import layer_mask, nominal_depth

    ds, _ = p10_sim
    ds = ds.isel(time=slice(0, 400))
    ref = reference_layer(ds)
    same = ds.assign(depth=(("time", "depth_cell"), np.tile(ds["depth"].values, (ds.sizes["time"], 1))))
    got = reference_layer(same)
    np.testing.assert_allclose(got["u_ship_water"], ref["u_ship_water"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(got["ref_n_bins"], ref["ref_n_bins"])
    assert got.attrs["depth_top"] == ref.attrs["depth_top"] and "reference_depths" in got.attrs
    # shift the cells of the odd ensembles down by one bin: bin k holds what was bin k+1
    z = ds["depth"].values
    depth = np.tile(z, (ds.sizes["time"], 1))
    u, v = ds["u"].values.copy(), ds["v"].values.copy()
    odd = np.arange(ds.sizes["time"]) % 2 == 1
    depth[odd, :-1] = z[1:]
    depth[odd, -1] = np.nan
    for x in (u, v):
        x[odd, :-1] = ds[("u" if x is u else "v")].values[odd, 1:]
        x[odd, -1] = np.nan
    shifted = ds.assign(depth=(("time", "depth_cell"), depth), u=(ds["u"].dims, u), v=(ds["v"].dims, v),
                        pg=(ds["pg"].dims, np.roll(ds["pg"].values, -1, axis=1)))
    np.testing.assert_allclose(nominal_depth(shifted)[:-1], z[:-1] + 0.5 * np.diff(z))  # median of two
    lay = reference_layer(shifted, depth_range=(z[4], z[19]))
    fixed = reference_layer(ds, bins=(5, 20))
    np.testing.assert_allclose(lay["u_ship_water"].values[odd], fixed["u_ship_water"].values[odd], atol=1e-12)
    np.testing.assert_allclose(lay["v_ship_water"].values[~odd], fixed["v_ship_water"].values[~odd], atol=1e-12)
    mask, top, bottom = layer_mask(shifted, depth_range=(z[4], z[19]))
    assert (mask[odd].sum(axis=1) == 16).all() and (top, bottom) == (z[4], z[19])
