"""Water-track calibration by depth (adcpkit.stages.bydepth).

Truth: the simulator's ``amplitude_slope_per_100m`` (A(z) = A·(1 + s·(z − z_ref)/100 m)). The
slope's SE is the sandwich SE of a robust mean of independent per-event slopes, so a 3-SE
tolerance follows from the noise; the same seed with and without the slope keeps the noise
identical, which makes the pair a clean check.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import xarray as xr

import adcpkit
from adcpkit.core.rotation import rotate
from adcpkit.exceptions import CalibrationQualityWarning
from adcpkit.stages.bydepth import calibrate_by_depth, default_layers, huber_location
from adcpkit.stages.heading import heading_correction


def _by_depth(slope):
    ds, truth = adcpkit.simulate.cruise("modern", seed=4, duration_days=3.0, amplitude_slope_per_100m=slope)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        hc = heading_correction(ds)
    return calibrate_by_depth(rotate(ds, dh=hc)), truth


@pytest.fixture(scope="module")
def constant():
    return _by_depth(0.0)


@pytest.fixture(scope="module")
def sloped():
    return _by_depth(0.003)


def test_layers_and_variables(constant):
    r, truth = constant
    for name in ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg", "n_points"):
        assert name in r and r[name].dims == ("depth",)
        assert "units" in r[name].attrs
    assert r["depth"].attrs["units"] == "m" and np.all(np.diff(r["depth"].values) > 0)
    assert r.attrs["reference_depth_top"] < r.attrs["reference_depth_bottom"]
    assert (r["n_points"] > 0).all() and r["in_test"].sum() >= 5
    assert truth.attrs["amplitude_slope_per_100m"] == 0.0
    # every layer near the truth (the layer SEs contain the common GPS noise)
    assert np.all(np.abs(r["amplitude"] - truth.attrs["amplitude"]) < 4 * r["amplitude_se"] + 0.002)


def test_constant_amplitude_gives_a_slope_consistent_with_zero(constant):
    r, _ = constant
    a = r.attrs
    assert abs(a["amplitude_slope_per_100m"]) < 3 * a["amplitude_slope_per_100m_se"]
    assert abs(a["phase_slope_deg_per_100m"]) < 3 * a["phase_slope_deg_per_100m_se"]
    assert a["p_amplitude"] > 0.01 and a["chi2_dof"] == int(r["in_test"].sum()) - 1


def test_slope_of_0_3_percent_per_100_m_is_recovered(sloped):
    r, truth = sloped
    a = r.attrs
    s = truth.attrs["amplitude_slope_per_100m"]
    assert s == 0.003
    assert abs(a["amplitude_slope_per_100m"] - s) < 3 * a["amplitude_slope_per_100m_se"]
    assert a["amplitude_slope_per_100m"] > 3 * a["amplitude_slope_per_100m_se"]  # detected
    deep, shallow = r["amplitude"].values[-1], r["amplitude"].values[0]
    assert deep > shallow


def test_huber_location_downweights_outliers():
    rng = np.random.default_rng(0)
    x = np.r_[rng.normal(1.0, 0.1, 50), rng.normal(1.0, 5.0, 50)]
    mu, se = huber_location(x)
    assert abs(mu - 1.0) < 3 * se and se < 0.1
    assert np.isnan(huber_location([1.0, 2.0])[0])


def test_default_layers(modern_sim):
    ds, _ = modern_sim
    layers = default_layers(ds, bins_per_layer=5)
    assert layers[0] == (1, 5) and all(b - a == 4 for a, b in layers)


def test_figure(constant):
    from adcpkit.report import figures

    r, _ = constant
    fig = figures.calibration_by_depth_figure(r)
    ax_a, ax_p = fig.axes[:2]
    assert ax_a.get_ylim()[0] > ax_a.get_ylim()[1]  # depth down
    assert "amplitude" in ax_a.get_xlabel() and "phase" in ax_p.get_xlabel()
    assert "%/100 m" in ax_a.get_title(loc="left")


def test_batch_path_with_notebook_05(tmp_path):
    """Notebook 05_offset_and_depth alone in a run configuration (``notebooks:
    [05_offset_and_depth]``; in the default chain it follows 04, see tests/test_notebooks.py):
    on a fresh run folder it runs stage 1 itself, calls workbench.stage_offset_and_depth, and
    its figures and files land in the run folder (a run never reuses a finished run's folder)."""
    from adcpkit.chain.runner import run_chain

    run_chain({"cruise": "sample:modern", "runs_dir": str(tmp_path), "cell_timeout_s": 600,
               "notebooks": ["05_offset_and_depth"]})
    run = tmp_path / "modernsim"
    for rel in ("figures/calibration_by_depth.png", "figures/transducer_offset.png",
                "notebooks/05_offset_and_depth.ipynb", "data/calibration_by_depth.nc",
                "data/cruise_corrected.nc", "codas/guess_xducerxy.out", "tables/calibration_by_depth.csv"):
        assert (run / rel).exists(), rel
    bd = xr.open_dataset(run / "data" / "calibration_by_depth.nc")
    assert bd.attrs["n_events_test"] > 0 and bd.sizes["depth"] >= 3


def test_cells_per_ensemble_give_the_fixed_grid_result():
    """Two implementations of one layer agree: the cruise with ``depth`` on (time, depth_cell)
    (every ensemble with the fixed grid's cells, so the layers are depth ranges found per
    ensemble) gives the fixed-grid calibration by depth to rounding."""
    ds, _ = adcpkit.simulate.cruise("modern", seed=4, duration_days=1.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        rot = rotate(ds, dh=heading_correction(ds))
        fixed = calibrate_by_depth(rot)
        d2 = rot.assign(depth=(("time", "depth_cell"), np.tile(rot["depth"].values, (rot.sizes["time"], 1)),
                               dict(rot["depth"].attrs)))
        per_ensemble = calibrate_by_depth(d2)
    for name in ("amplitude", "phase_deg", "n_points", "depth_top", "depth_bottom"):
        np.testing.assert_allclose(per_ensemble[name].values, fixed[name].values, rtol=0, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(per_ensemble["depth"].values, fixed["depth"].values)
    assert per_ensemble.attrs["reference_depth_top"] == fixed.attrs["reference_depth_top"]
