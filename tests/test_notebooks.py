"""The notebook chain: clean committed notebooks, papermill runs on the samples, nbval, the CLI.

Executes the real notebooks (the chain in one kernel), so this file takes a minute or so.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import nbformat
import numpy as np
import pytest
import yaml

import adcpkit
from adcpkit.chain.config import NOTEBOOK_PARAMETERS
from adcpkit.chain.runner import NOTEBOOKS, SUMMARY_KEYS, load_config
from adcpkit.ui.cli import main

ROOT = Path(__file__).resolve().parents[1]
NB_DIR = ROOT / "notebooks"


@pytest.mark.parametrize("name", list(NOTEBOOK_PARAMETERS))
def test_committed_notebooks_are_clean(name):
    """No outputs, no execution counts, a tagged parameters cell of literals first among code
    cells, no function definitions (notebooks only call the package)."""
    nb = nbformat.read(str(NB_DIR / f"{name}.ipynb"), 4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in code)
    assert "parameters" in code[0].metadata.get("tags", [])
    for line in code[0].source.splitlines():
        name_, _, value = line.partition("=")
        compile(value.split("#")[0].strip(), "<param>", "eval")  # a literal expression
    assert not any("def " in c.source or "class " in c.source for c in code)


def test_chain_on_modern(modern_run):
    """Every notebook runs headless on the short modern sample (one kernel); the run folder holds
    the tables, figures, rotated cruise and a summary with the agreed keys; the check is ~(1, 0)."""
    summary, run, _ = modern_run
    assert set(SUMMARY_KEYS) <= set(summary)
    for rel in ("tables/table3.csv", "tables/table3.md", "tables/table3.tex", "tables/table4.csv",
                "tables/table4.md", "tables/table4.tex", "data/cruise_rotated.nc", "codas/adcpcal.out",
                "codas/btcaluv.out", "codas/ens_hcorr.asc", "figures/heading_correction.png",
                "figures/bottomtrack_residuals.pdf", "figures/watertrack_points.png",
                "figures/watertrack_histograms.png", "figures/calibration_check.pdf",
                "figures/transducer_offset.png", "figures/calibration_by_depth.pdf",
                "data/transducer_offset.nc", "tables/calibration_by_depth.md"):
        assert (run / rel).exists(), rel
    for name in NOTEBOOKS:
        assert (run / "notebooks" / f"{name}.ipynb").exists()
    assert abs(summary["check_amplitude"] - 1) < 3 * summary["check_amplitude_se"]
    assert abs(summary["check_phase_deg"]) < 3 * summary["check_phase_se_deg"]
    rotated = adcpkit.open_cruise(run / "data" / "cruise_rotated.nc")
    assert rotated.attrs["rotation_amplitude"] == pytest.approx(summary["amplitude"])
    # notebook 05 (default chain): the offset estimate and the by-depth test; nothing applied
    assert {"strength", "starboard_m", "n_turns"} <= set(summary["transducer_offset"])
    assert "amplitude_slope_per_100m" in summary["by_depth"]
    assert "transducer_offset_applied" not in summary and not (run / "transducer_offset.json").exists()


def test_provenance_of_the_chain(modern_run):
    """The input is unchanged by the run (sha256 before = after = the manifest's); the manifest
    lists every output with its sha256 and each notebook's full parameters; the rotated cruise's
    history names the run; the executed notebooks show their figures."""
    import hashlib

    from adcpkit.io.sample import sample_path

    summary, run, before = modern_run
    after = hashlib.sha256(sample_path("modern").read_bytes()).hexdigest()
    man = json.loads((run / "manifest.json").read_text())
    cruise = next(r for r in man["inputs"] if r["role"] == "cruise")
    assert before == after == cruise["sha256"]
    assert man["status"] == "complete" and not (run / "INCOMPLETE").exists()
    outputs = {r["path"]: r["sha256"] for r in man["outputs"]}
    assert outputs["data/cruise_rotated.nc"] == hashlib.sha256(
        (run / "data" / "cruise_rotated.nc").read_bytes()).hexdigest()
    for name in NOTEBOOKS:
        assert set(man["parameters"][name]) == set(NOTEBOOK_PARAMETERS[name]) - {"cruise", "run_dir"}
    rotated = adcpkit.open_cruise(run / "data" / "cruise_rotated.nc")
    assert f"run {summary['run_id']}" in rotated.attrs["history"]
    nb = nbformat.read(str(run / "notebooks" / "02_bottom_track.ipynb"), 4)
    assert any("image/png" in o.get("data", {}) for c in nb.cells if c.cell_type == "code" for o in c.outputs)


def test_run_with_a_given_transducer_offset(tmp_path, capsys):
    """``adcpkit run`` with ``transducer_offset: [8, -35]`` for notebook 01 on a simulated cruise
    whose transducer is 8 m starboard, 35 m aft of the antenna: the fixes of the run's cruise are
    moved (attrs), stages 2-4 use them, and summary.json, the acquisition numbers, the stage-4
    result and the printout record the offset used. The calibration stays within 3 SE of the
    truth (1 day: the SE of phi is ~0.08 deg) and the rotated cruise's check within 3 SE of (1, 0)."""
    from adcpkit.chain.workbench import stage_final_rotation

    ds, truth = adcpkit.simulate.cruise("modern", seed=5, lever_arm_m=(8.0, -35.0), duration_days=1.0)
    adcpkit.save_cruise(ds, tmp_path / "lever.nc")
    cfg = tmp_path / "lever.yaml"
    cfg.write_text(yaml.safe_dump({"cruise": "lever.nc", "cruise_id": "lever", "runs_dir": "runs",
                                   "notebook_parameters": {"01_load_and_heading": {"transducer_offset": [8, -35]}}}))
    assert main(["run", str(cfg), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "transducer offset applied (given): starboard 8.00 m, forward -35.00 m" in out
    run = tmp_path / "runs" / "lever"
    summary = json.loads((run / "summary.json").read_text())
    applied = summary["transducer_offset_applied"]
    assert (applied["source"], applied["applied"], applied["starboard_m"], applied["forward_m"]) == (
        "given", True, 8.0, -35.0)
    assert (summary["acquisition"]["xducer_dx"], summary["acquisition"]["xducer_dy"]) == (8.0, -35.0)
    assert "transducer offset from the GPS antenna (given, applied)" in summary["acquisition"]["text"]
    assert summary["transducer_offset"]["relative_to"] == "applied"  # notebook 05: the residual
    for name in ("cruise", "cruise_corrected", "cruise_rotated"):
        moved = adcpkit.open_cruise(run / "data" / f"{name}.nc")
        assert (moved.attrs["transducer_offset_starboard_m"], moved.attrs["transducer_offset_forward_m"]) == (8.0, -35.0)
    assert not np.allclose(moved["lat"].values, ds["lat"].values)
    assert abs(summary["phase_deg"] - truth.attrs["phase_deg"]) < 3 * summary["phase_se_deg"]
    assert abs(summary["amplitude"] - truth.attrs["amplitude"]) < 3 * summary["amplitude_se"]
    assert abs(summary["check_phase_deg"]) < 3 * summary["check_phase_se_deg"]
    man = json.loads((run / "manifest.json").read_text())
    assert man["parameters"]["01_load_and_heading"]["transducer_offset"] == [8, -35]
    result = stage_final_rotation(run)["calibration"]  # the stage-4 result records it too
    assert result.transducer_offset == {"source": "given", "starboard_m": 8.0, "forward_m": -35.0, "applied": True}


def test_interrupted_run_claims_no_result(tmp_path):
    """``adcpkit run`` killed (SIGKILL, no clean-up possible) while notebook 03 runs: the folder
    keeps the INCOMPLETE marker naming 03 (and 02 when they run side by side), the manifest says
    incomplete, there is no summary.json; a new run there is refused until --overwrite."""
    import signal
    import time

    cfg = tmp_path / "modern.yaml"
    cfg.write_text(yaml.safe_dump({"cruise": "sample:modern", "runs_dir": str(tmp_path / "runs")}))
    run = tmp_path / "runs" / "modernsim"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "adcpkit", "run", str(cfg), "--no-progress"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            marker = run / "INCOMPLETE"
            if marker.exists() and "running notebook 03_water_track" in marker.read_text():
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before notebook 03"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    marker = (run / "INCOMPLETE").read_text()
    assert "running notebook 03_water_track" in marker
    assert json.loads((run / "manifest.json").read_text())["status"] == "incomplete"
    assert not (run / "summary.json").exists()
    # 02 ran before 03 (saved), or beside it (02 and 03 side by side: the marker names both)
    assert (run / "notebooks" / "02_bottom_track.ipynb").exists() or "running notebook 02_bottom_track" in marker
    from adcpkit.exceptions import RunFolderWarning

    # the killed run's lock, if it was left, is stale: broken with a warning; the folder is
    # refused either way
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["run", str(cfg), "--no-progress"]) == 2
    assert all("broke the stale lock" in str(w.message) for w in caught if issubclass(w.category, RunFolderWarning))


def test_report_run_on_p10(tmp_path, capsys):
    """``adcpkit run`` on p10 (the main job's chain): Tables 3 and 4, figures, the rotated
    cruise, and its water track gives A = 1 and phi = 0 within 3 SE."""
    cfg = tmp_path / "p10.yaml"
    cfg.write_text(yaml.safe_dump({"cruise": "sample:p10", "runs_dir": str(tmp_path / "runs")}))
    assert main(["run", str(cfg), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "p10sim" in out and "run folder" in out
    # p10 has no offset: the estimate is not significant and stays out of the acquisition numbers
    assert "transducer offset (estimated, not applied): starboard " in out
    assert ": not significant (joint test p = " in out and "no evidence of an offset" in out
    run = tmp_path / "runs" / "p10sim"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["transducer_offset"]["strength"] == "not significant"
    assert "xducer_dx" not in summary["acquisition"] and "keep the current setting" in summary["acquisition"]["text"]
    t3 = (run / "tables" / "table3.md").read_text()
    assert t3.count("\n") >= 8 and "mix" in t3
    assert "no attitude gaps" in (run / "tables" / "table4.md").read_text()
    assert abs(summary["check_amplitude"] - 1) < 3 * summary["check_amplitude_se"]
    assert abs(summary["check_phase_deg"]) < 3 * summary["check_phase_se_deg"]
    truth = adcpkit.open_sample("p10", truth=True)
    assert abs(summary["phase_deg"] - truth.attrs["phase_deg"]) < 3 * summary["phase_se_deg"]


def test_bad_parameter_value_is_a_clear_failure(tmp_path, capsys):
    """A bad value for notebook 03 is found before notebook 01 runs."""
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump({"cruise": "sample:modern", "runs_dir": str(tmp_path),
                                   "notebook_parameters": {"03_water_track": {"clip_amp": -0.04}}}))
    assert main(["run", str(cfg), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "clip_amp" in err and "03_water_track" in err
    assert not (tmp_path / "modernsim").exists()


def test_unknown_parameter_name(tmp_path):
    with pytest.raises(adcpkit.chain.runner.RunError, match="clip_ampp"):
        load_config({"cruise": "sample:modern", "runs_dir": str(tmp_path),
                     "notebook_parameters": {"03_water_track": {"clip_ampp": 0.04}}})


def test_nbval_over_notebooks(tmp_path):
    """nbval (--nbval-lax: cells must run without error; outputs are not compared) over the
    notebooks with their default parameters (the p10 sample), writing into a scratch runs dir.

    Where the browser test runs (tests/test_browser.py: chromium, Playwright and JupyterLab
    present, as ``.ci/run`` requires), it runs notebooks 01-06 as committed, in JupyterLab,
    failing on any error or stderr output; nbval then runs the other (00, the raw pings), so
    that each notebook runs as committed once. Without the browser, nbval runs all of them."""
    from _browser_env import BROWSER_NOTEBOOKS, browser_skip_reason

    left_to_browser = () if browser_skip_reason() else BROWSER_NOTEBOOKS
    paths = sorted(NB_DIR.glob("*.ipynb"))
    assert set(left_to_browser) <= {p.stem for p in paths}
    ours = [str(p) for p in paths if p.stem not in left_to_browser]
    assert ours
    env = dict(os.environ, ADCPKIT_RUNS_DIR=str(tmp_path), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "pytest", "--nbval-lax", "-q", "-p", "no:cacheprovider",
                           "-o", "addopts=", "-o", "filterwarnings=", *ours],
                          cwd=str(tmp_path), env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert f"{sum(_code_cells(p) for p in ours)} passed" in proc.stdout, proc.stdout[-2000:]
    assert list(tmp_path.glob("*/data/cruise_pings.nc"))  # 00's averaged raw pings
    if "04_final_rotation" in {Path(p).stem for p in ours}:
        assert (tmp_path / "p10sim" / "summary.json").exists()


def _code_cells(path: str) -> int:
    return sum(c.cell_type == "code" for c in nbformat.read(path, 4).cells)
