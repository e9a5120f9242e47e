"""The sample cruises in data/sample and open_sample."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import adcpkit
from adcpkit.io.sample import sample_path

SAMPLE_DIR = Path(__file__).resolve().parents[1] / "data" / "sample"


@pytest.mark.parametrize("name", ["p10", "modern"])
def test_open_sample(name):
    ds = adcpkit.open_sample(name)
    truth = adcpkit.open_sample(name, truth=True)
    adcpkit.check_cruise(ds)
    assert truth.attrs["preset"] == name
    np.testing.assert_array_equal(ds["time"].values, truth["time"].values)
    assert sample_path(name).stat().st_size <= 10 * 2**20


def test_p10_sample_shape():
    ds = adcpkit.open_sample("p10")
    assert ds.attrs["instrument"] == "nb150" and ds.attrs["yearbase"] == 1993
    assert 8500 < ds.sizes["time"] < 9500 and ds.sizes["depth_cell"] == 60
    assert float(ds["dday"][-1] - ds["dday"][0]) == pytest.approx(30.0, abs=0.01)


def test_modern_sample_regenerates_identically():
    """The recorded command (preset modern, seed 0) gives the stored values to within the
    storage resolution (1 mm/s velocities, 1e-7 degree fixes)."""
    stored = adcpkit.open_sample("modern")
    truth = adcpkit.open_sample("modern", truth=True)
    sim, sim_truth = adcpkit.simulate.cruise(truth.attrs["preset"], int(truth.attrs["seed"]))
    for name, tol in (("u", 0.00051), ("v", 0.00051), ("bt_u", 0.00051), ("heading", 1e-4),
                      ("lon", 1e-12), ("lat", 1e-12), ("fix_lon", 1e-7), ("attitude_heading", 1e-4)):
        a, b = sim[name].values, stored[name].values
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), err_msg=name)
        np.testing.assert_allclose(a, b, rtol=0, atol=tol, equal_nan=True, err_msg=name)
    np.testing.assert_array_equal(sim["pg"].values, stored["pg"].values)
    np.testing.assert_allclose(sim_truth["gyro_error"], truth["gyro_error"], atol=1e-12)
    assert sim_truth.attrs["config_json"] == truth.attrs["config_json"]


def test_sample_readme_lists_commands():
    text = (SAMPLE_DIR / "README.md").read_text()
    for name in ("p10", "modern"):
        assert f"python -m adcpkit simulate --preset {name} --seed 0 --out data/sample" in text


def test_unknown_and_missing_sample(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="unknown sample"):
        adcpkit.open_sample("p11")
    monkeypatch.setenv("ADCPKIT_SAMPLE_DIR", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="README"):
        adcpkit.open_sample("p10")


def test_installed_layout_finds_samples_and_notebooks(tmp_path):
    """As in the wheel: data/sample and notebooks inside the package (adcpkit._sample,
    adcpkit._notebooks), no checkout around it."""
    import os
    import shutil
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    site = tmp_path / "site"
    shutil.copytree(root / "adcpkit", site / "adcpkit", ignore=shutil.ignore_patterns("__pycache__"))
    (site / "adcpkit" / "_sample").mkdir()
    for name in ("modern.nc", "modern_truth.nc"):
        os.symlink(SAMPLE_DIR / name, site / "adcpkit" / "_sample" / name)
    shutil.copytree(root / "notebooks", site / "adcpkit" / "_notebooks")
    code = ("import adcpkit, adcpkit.chain.runner as r; ds = adcpkit.open_sample('modern'); "
            "print(adcpkit.__file__); print(ds.sizes['time']); print(r.notebook_dir())")
    env = dict(os.environ, PYTHONPATH=str(site), ADCPKIT_SAMPLE_DIR="", ADCPKIT_NOTEBOOK_DIR="")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split()
    assert lines[0].startswith(str(site)) and lines[1] == "721"
    assert lines[2] == str(site / "adcpkit" / "_notebooks")
