"""Calibration history across cruises (adcpkit.stages.history), its files (adcpkit.report.history)
and the ``history`` CLI.

Eight short simulated cruises of one ship (modern preset, 1 day each, 30 days apart), each
calibrated by the real ``calibrate()``; the transducer is turned by 1° after the fourth cruise.
The summary.json of each is built from its result (:func:`summary_from_result`). The
change-point test has a false-alarm rate of 0.01 per test, so "nothing else flagged" fails by
chance with probability ~0.02 at most (two series); the step (1°) is ~20 SEs.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest
import xarray as xr

import adcpkit
from adcpkit.exceptions import CalibrationQualityWarning
from adcpkit.report.codas import adcpcal_text, btcaluv_text
from adcpkit.report.history import history_markdown, write_history
from adcpkit.stages.history import calibration_history, change_points, read_adcpcal_out, summary_from_result
from adcpkit.stages.watertrack import watertrack_calibration
from adcpkit.ui.cli import main


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("history")
    dirs = []
    for k in range(8):
        phase = -1.35 + (1.0 if k >= 4 else 0.0)
        ds, _ = adcpkit.simulate.cruise("modern", seed=10 + k, duration_days=1.0, start_dday=20.0 + 30 * k,
                                        cruise_id=f"ship{k:02d}", transducer_phase_deg=phase, bt_runs=())
        ds.attrs["platform"] = "R/V Simulated"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CalibrationQualityWarning)
            res = adcpkit.calibrate(ds)
        d = root / f"ship{k:02d}"
        d.mkdir()
        (d / "summary.json").write_text(json.dumps(summary_from_result(res, ds), default=float))
        dirs.append(d)
    return root, dirs


def test_step_after_the_fourth_cruise_is_found_and_nothing_else(runs):
    root, dirs = runs
    hist = calibration_history(dirs)
    t = hist.table
    assert list(t["cruise_id"]) == [f"ship{k:02d}" for k in range(8)]
    assert (t["platform"] == "R/V Simulated").all() and (t["instrument"] == "os75nb").all()
    assert t["start_utc"].is_monotonic_increasing
    assert list(t["phase_jump"]) == [False] * 4 + [True] + [False] * 3
    assert not t["amplitude_jump"].any()
    assert len(hist.jumps) == 1
    j = hist.jumps.iloc[0]
    assert (j["before"], j["after"], j["quantity"]) == ("ship03", "ship04", "phase_deg")
    assert j["step"] == pytest.approx(1.0, abs=0.2)
    assert "A' = " in t["check"].iloc[0] and "water track" in t["methods"].iloc[0]


def test_outputs_and_cli(runs, tmp_path, capsys):
    root, dirs = runs
    out = tmp_path / "hist"
    assert main(["history", *map(str, dirs), "--out", str(out)]) == 0
    assert "1 jump(s) flagged" in capsys.readouterr().out
    csv = pd.read_csv(out / "calibration_history.csv")
    assert len(csv) == 8
    md = (out / "calibration_history.md").read_text()
    assert md.startswith("| cruise |") and "ship04" in md
    with xr.open_dataset(out / "calibration_history.nc") as nc:
        assert nc.sizes["cruise"] == 8 and nc["phase_deg"].attrs["units"] == "degree"
        assert int(nc["phase_jump"].sum()) == 1
    assert list(out.glob("calibration_history_R_V_Simulated_os75nb.png"))
    assert main(["history", str(tmp_path / "nothing"), "--out", str(out)]) == 2


def test_write_history_and_markdown(runs, tmp_path):
    """write_history: the three tables and a PNG and PDF per instrument, the paths returned; the
    Markdown has one row per cruise, the jump marked on the first cruise after it."""
    _, dirs = runs
    hist = calibration_history(dirs)
    written = write_history(hist, tmp_path / "new" / "hist")
    names = [p.name for p in written]
    assert names == ["calibration_history.csv", "calibration_history.md", "calibration_history.nc",
                     "calibration_history_R_V_Simulated_os75nb.png", "calibration_history_R_V_Simulated_os75nb.pdf"]
    assert all(p.exists() for p in written)
    md = history_markdown(hist)
    assert (tmp_path / "new" / "hist" / "calibration_history.md").read_text() == md
    lines = md.splitlines()
    assert lines[0] == ("| cruise | platform | instrument | start UTC | end UTC | A | SE(A) | φ (°) | SE(φ) | methods "
                        "| check | jump |")
    assert lines[1] == "|" + "---|" * 12
    rows = lines[2:10]
    assert [r.split(" | ")[0] for r in rows] == [f"| ship{k:02d}" for k in range(8)]
    assert rows[4].endswith(" | φ |") and all(r.endswith(" |  |") for i, r in enumerate(rows) if i != 4)
    t = hist.table
    assert f" | {t['amplitude'].iloc[0]:.4f} | {t['amplitude_se'].iloc[0]:.4f} | {t['phase_deg'].iloc[0]:.3f} | " in rows[0]
    assert lines[-1] == ("Jumps: change-point test per instrument, false-alarm rate 0.01 per test; systematic floors "
                         "0.1° and 0.001.")


def test_codas_file_from_our_writer(tmp_path, modern_sim):
    """An adcpcal.out block written by adcpkit.report.codas.adcpcal_text() joins the history."""
    ds, _ = modern_sim
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        wt = watertrack_calibration(ds)
    f = tmp_path / "KM2401" / "proc" / "os75nb" / "cal" / "watertrk" / "adcpcal.out"
    f.parent.mkdir(parents=True)
    f.write_text("old block\n ADCP watertrack calibration\nNumber of edited points:   1 out of   1\n"
                 + adcpcal_text(wt))
    row = read_adcpcal_out(f, yearbase=2024)
    assert row["cruise_id"] == "KM2401" and row["instrument"] == "os75nb"
    assert row["amplitude"] == pytest.approx(wt.amplitude, abs=1e-4)
    assert row["phase_deg"] == pytest.approx(wt.phase_deg, abs=1e-4)
    assert row["amplitude_se"] == pytest.approx(wt.amplitude_se, rel=0.02)  # std printed to 4 decimals
    assert row["start_utc"].year == 2024
    hist = calibration_history([tmp_path], yearbase=2024)
    assert len(hist.table) == 1 and hist.jumps.empty


def test_change_points_false_alarm_rate():
    """No step: the max-T test flags in about alpha of random series (Monte Carlo null)."""
    rng = np.random.default_rng(1)
    se = np.full(10, 0.05)
    flagged = sum(bool(change_points(rng.normal(0, 0.05, 10), se, alpha=0.05, n_mc=2000, seed=s))
                  for s in range(200))
    assert 2 <= flagged <= 22  # 10 expected; binomial(200, 0.05) 99.9 % range
    steps = change_points(np.r_[np.zeros(5), np.ones(5)], se)
    assert [s["after_index"] for s in steps] == [4]


def test_notebook_06_calibration_history(runs, tmp_path):
    """The history notebook runs headless (papermill) with the folders as its parameter."""
    import papermill as pm

    from adcpkit.chain.runner import notebook_dir

    root, dirs = runs
    out = tmp_path / "nb_out"
    pm.execute_notebook(str(notebook_dir() / "06_calibration_history.ipynb"), str(tmp_path / "hist.ipynb"),
                        parameters={"folders": [str(d) for d in dirs], "out_dir": str(out)},
                        kernel_name="python3", progress_bar=False, cwd=str(tmp_path))
    assert (out / "calibration_history.csv").exists()
    assert len(pd.read_csv(out / "calibration_history.csv")) == 8
    assert list(out.glob("calibration_history_*.png"))


def test_btcaluv_file_from_our_writer(tmp_path, modern_sim):
    """A btcaluv.out block written by adcpkit.report.codas.btcaluv_text() joins the history."""
    from adcpkit.stages.bottomtrack import bottomtrack_calibration
    from adcpkit.stages.history import read_btcaluv_out

    ds, _ = modern_sim
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        bt = bottomtrack_calibration(ds)
    b = bt.btplot
    f = tmp_path / "HLY18" / "proc" / "os75nb" / "cal" / "botmtrk" / "btcaluv.out"
    f.parent.mkdir(parents=True)
    f.write_text(btcaluv_text(bt, asctime="Mon Jan  1 00:00:00 2024") * 2)
    row = read_btcaluv_out(f, yearbase=2024)
    assert (row["cruise_id"], row["instrument"]) == ("HLY18", "os75nb")
    assert row["amplitude"] == pytest.approx(b.amplitude_mean, abs=1e-4)
    assert row["phase_deg"] == pytest.approx(b.phase_mean_deg, abs=1e-4)
    assert row["phase_se_deg"] == pytest.approx(b.phase_std_deg / np.sqrt(b.n_edited), rel=0.02)
    assert "bottom track" in row["methods"]


@pytest.mark.parametrize("name", ["06_calibration_history", "05_offset_and_depth"])
def test_committed_notebooks_are_clean(name):
    """As tests/test_notebooks.py asks of 01-04: no outputs, a tagged parameters cell of
    literals first among the code cells, no function or class definitions."""
    import nbformat

    from adcpkit.chain.runner import notebook_dir

    nb = nbformat.read(str(notebook_dir() / f"{name}.ipynb"), 4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in code)
    assert "parameters" in code[0].metadata.get("tags", [])
    for line in code[0].source.splitlines():
        compile(line.partition("=")[2].split("#")[0].strip(), "<param>", "eval")
    assert not any("def " in c.source or "class " in c.source for c in code)


def test_stage4_summary_takes_metadata_from_the_run_cruise(tmp_path):
    """A summary.json as stage 4 writes it (no platform, instrument or times) gets them from the
    run folder's data/cruise.nc."""
    ds, _ = adcpkit.simulate.cruise("modern", seed=3, duration_days=0.5, bt_runs=())
    ds.attrs["platform"] = "R/V Test"
    (tmp_path / "data").mkdir()
    adcpkit.save_cruise(ds, tmp_path / "data" / "cruise.nc")
    (tmp_path / "summary.json").write_text(json.dumps({
        "cruise_id": "modernsim", "amplitude": 1.006, "amplitude_se": 0.001, "phase_deg": -1.8,
        "phase_se_deg": 0.05, "phase_sources": ["water track no attitude gaps (20 of 21 points)"],
        "amplitude_source": "water track", "check_amplitude": 1.0001, "check_amplitude_se": 0.001,
        "check_phase_deg": 0.01, "check_phase_se_deg": 0.05, "acquisition": {}, "notes": []}))
    row = calibration_history([tmp_path]).table.iloc[0]
    assert (row["platform"], row["instrument"]) == ("R/V Test", "os75nb")
    assert row["start_utc"] == pd.Timestamp(ds["time_start"].values[0])
    assert row["end_utc"] == pd.Timestamp(ds["time"].values[-1])
    assert row["check"].endswith("; ok")
