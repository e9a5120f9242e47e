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
    # the file holds CODAS's statistics (std of the edited points, to 4 decimals): the history
    # takes std/√n as the SE, not the package's cluster-robust SE
    assert row["amplitude_se"] == pytest.approx(wt.amplitude_std / np.sqrt(wt.n_used), rel=0.02)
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


# ---------------------------------------------------------------------------------------------
# Issue 21 §2: history on CODAS files
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def codas_runs(tmp_path_factory, modern_sim):
    """Two adcpkit run folders (summary.json, data/cruise.nc, codas/adcpcal.out) of different
    cruises, as adcpkit run writes them; their adcpcal.out blocks from our writer."""
    root = tmp_path_factory.mktemp("codas_runs")
    out = []
    for k, seed in enumerate((21, 22)):
        ds, _ = adcpkit.simulate.cruise("modern", seed=seed, duration_days=0.5, start_dday=40.0 + 60 * k,
                                        cruise_id=f"km24{k:02d}", bt_runs=())
        ds.attrs["platform"] = "R/V Kilo Moana"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CalibrationQualityWarning)
            wt = watertrack_calibration(ds)
        run = root / f"km24{k:02d}"
        (run / "data").mkdir(parents=True)
        (run / "codas").mkdir()
        adcpkit.save_cruise(ds, run / "data" / "cruise.nc")
        (run / "summary.json").write_text(json.dumps({"cruise_id": f"km24{k:02d}"}))
        (run / "codas" / "adcpcal.out").write_text(adcpcal_text(wt))
        out.append((run, ds, wt))
    return root, out


def test_codas_files_of_run_folders_take_their_run(codas_runs, capsys):
    """adcpcal.out of two run folders: the cruises are named after their runs (not "codas"), with
    the instrument, platform and times of the run's cruise (its year base; none asked for); two
    cruises are too few for the jump test, and the summary says so rather than "0 jumps"."""
    _, out = codas_runs
    files = [run / "codas" / "adcpcal.out" for run, _, _ in out]
    hist = calibration_history(files)
    t = hist.table
    assert list(t["cruise_id"]) == ["km2400", "km2401"]
    assert (t["instrument"] == "os75nb").all() and (t["platform"] == "R/V Kilo Moana").all()
    for (_, ds, wt), (_, row) in zip(out, t.iterrows()):
        # the block's "Time range" is that of its calibration points, inside the cruise
        assert pd.Timestamp(ds["time_start"].values[0]) <= row["start_utc"] < row["end_utc"] <= pd.Timestamp(
            ds["time"].values[-1])
        assert row["phase_deg"] == pytest.approx(wt.phase_deg, abs=1e-3)
    text = hist.summary()
    assert "too few cruises to test for jumps" in text and "0 jump(s)" not in text
    assert "codas" not in text
    assert main(["history", *map(str, files), "--out", str(files[0].parents[2] / "hist")]) == 0
    printed = capsys.readouterr().out
    assert "R/V Kilo Moana os75nb: 2 cruise(s): too few cruises to test for jumps (the test needs 3)" in printed
    md = (files[0].parents[2] / "hist" / "calibration_history.md").read_text()
    assert md.rstrip().endswith("Too few cruises to test for jumps: R/V Kilo Moana os75nb.")


def test_codas_files_outside_runs_need_the_year_base(tmp_path, codas_runs, capsys):
    """A CODAS file outside a run folder counts decimal days without a year: the year base is
    asked for (library: YearbaseError naming yearbase=; CLI: --yearbase), one for all or one
    per file."""
    from adcpkit.stages.history import YearbaseError

    _, out = codas_runs
    files = []
    for k, (_, _, wt) in enumerate(out):
        f = tmp_path / f"HLY{k}" / "proc" / "os75nb" / "cal" / "watertrk" / "adcpcal.out"
        f.parent.mkdir(parents=True)
        f.write_text(adcpcal_text(wt))
        files.append(f)
    with pytest.raises(YearbaseError, match=r"count time in decimal days without a year: give the year base.*"
                                            r"\(yearbase=YYYY; adcpkit history --yearbase YYYY\)"):
        calibration_history(files)
    assert main(["history", *map(str, files), "--out", str(tmp_path / "h")]) == 2
    err = capsys.readouterr().err
    assert "give the year base, the year of the cruise's first day with --yearbase YYYY" in err
    assert not (tmp_path / "h").exists()
    t = calibration_history(files, yearbase=[2023, 2024]).table
    assert sorted(t["start_utc"].dt.year) == [2023, 2024]
    assert list(t["cruise_id"]) == ["HLY0", "HLY1"] or set(t["cruise_id"]) == {"HLY0", "HLY1"}
    with pytest.raises(YearbaseError, match="3 year bases given for 2 CODAS file"):
        calibration_history(files, yearbase=[2023, 2024, 2025])
    assert main(["history", *map(str, files), "--yearbase", "2024", "--out", str(tmp_path / "h")]) == 0


def test_the_same_calibration_twice_is_used_once(codas_runs, tmp_path):
    """The same file twice, or a copy of it, is used once with a warning naming both."""
    import shutil

    _, out = codas_runs
    f = out[0][0] / "codas" / "adcpcal.out"
    with pytest.warns(CalibrationQualityWarning, match=r"the same calibration twice, used once: .*given twice"):
        hist = calibration_history([f, f])
    assert len(hist.table) == 1
    copy = tmp_path / "copy" / "proc" / "os75nb" / "adcpcal.out"
    copy.parent.mkdir(parents=True)
    shutil.copy(f, copy)
    with pytest.warns(CalibrationQualityWarning, match="the same content as"):
        assert len(calibration_history([f, copy], yearbase=2024).table) == 1


def test_a_folder_of_runs_is_searched_once_per_cruise(runs, codas_runs, tmp_path):
    """A folder of run folders: each run's summary.json once; the CODAS files inside those run
    folders and the outputs of earlier runs (previous/) are not counted again."""
    import shutil

    root, dirs = runs
    folder = tmp_path / "all"
    for d in dirs[:3]:
        shutil.copytree(d, folder / d.name)
    run0 = folder / dirs[0].name
    (run0 / "codas").mkdir()
    shutil.copy(codas_runs[1][0][0] / "codas" / "adcpcal.out", run0 / "codas" / "adcpcal.out")
    (run0 / "previous" / "20240101T000000Z").mkdir(parents=True)
    shutil.copy(run0 / "summary.json", run0 / "previous" / "20240101T000000Z" / "summary.json")
    hist = calibration_history([folder])
    assert sorted(hist.table["cruise_id"]) == [d.name for d in dirs[:3]]


def test_history_figure_axes(codas_runs, runs):
    """No placeholder platform in the title; one date on a span of weeks, not years; round,
    evenly spaced amplitude and phase ticks."""
    from adcpkit.report import figures

    _, out = codas_runs
    one = calibration_history([out[0][0] / "codas" / "adcpcal.out"])
    hist = calibration_history([run / "codas" / "adcpcal.out" for run, _, _ in out])
    for h in (one, hist):
        fig = figures.calibration_history_figure(h)
        ax_p, ax_a = fig.axes
        title = ax_p.get_title(loc="left")
        assert title.startswith("R/V Kilo Moana os75nb: ") and "ship" not in title
        assert "too few cruises to test for jumps" in title
        lo, hi = ax_a.get_xlim()
        assert 59 <= hi - lo <= 120  # days (matplotlib dates)
        fig.canvas.draw()
        for ax in (ax_p, ax_a):
            ticks = np.asarray(ax.get_yticks())
            steps = np.diff(ticks)
            assert_steps = np.allclose(steps, steps[0], rtol=1e-6)
            assert assert_steps, ticks
            mantissa = steps[0] / 10 ** np.floor(np.log10(steps[0]))
            assert min(abs(mantissa - m) for m in (1, 2, 5, 10)) < 1e-6, steps[0]
            labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
            assert len({len(x.split(".")[-1]) for x in labels if "." in x}) <= 1, labels  # one decimals count
    _, dirs = runs
    fig = figures.calibration_history_figure(calibration_history(dirs))
    assert "dashed = jump" in fig.axes[0].get_title(loc="left")
