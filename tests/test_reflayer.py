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
