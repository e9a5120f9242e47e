"""The command line: python -m adcpkit demo | simulate | check."""

from __future__ import annotations

import adcpkit
from adcpkit.ui.cli import main


def test_verify_sample_modern(capsys):
    assert main(["verify-sample", "--sample", "modern"]) == 0
    out = capsys.readouterr().out
    assert "sample check: OK" in out
    assert "modernsim" in out and "amplitude A = 1.0061" in out


def test_simulate_and_check(tmp_path, capsys):
    assert main(["simulate", "--preset", "modern", "--seed", "3", "--out", str(tmp_path),
                 "--name", "x"]) == 0
    assert (tmp_path / "x.nc").exists() and (tmp_path / "x_truth.nc").exists()
    assert main(["check", str(tmp_path / "x.nc")]) == 0
    assert "check_cruise: OK" in capsys.readouterr().out
    # refuses to overwrite: exit code 2 with a one-line reason
    assert main(["simulate", "--preset", "modern", "--seed", "3", "--out", str(tmp_path),
                 "--name", "x"]) == 2
    assert "exists" in capsys.readouterr().err


def test_check_reports_bad_file(tmp_path, capsys):
    ds, _ = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.2)
    ds = ds.assign(u=ds["u"] * 100)
    adcpkit.save_cruise(ds, tmp_path / "bad.nc")
    assert main(["check", str(tmp_path / "bad.nc")]) == 2
    assert "cm/s" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------
# Every user error is one line and a non-zero exit, for every subcommand
# ---------------------------------------------------------------------------------------------

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from adcpkit.ui.cli import SUBCOMMANDS, build_parser  # noqa: E402

README = Path(__file__).resolve().parents[1] / "README.md"
LTA = Path(__file__).resolve().parents[1] / "data" / "sample" / "raw" / "modern_raw.LTA"
ENR = sorted((Path(__file__).resolve().parents[1] / "data" / "sample" / "raw").glob("*.ENR"))[0]


@pytest.fixture()
def bad_files(tmp_path):
    (tmp_path / "empty.nc").write_bytes(b"")
    (tmp_path / "folder").mkdir()
    (tmp_path / "empty.yaml").write_text("")
    (tmp_path / "list.yaml").write_text("- cruise: sample:p10\n")
    (tmp_path / "binary.yaml").write_bytes(LTA.read_bytes()[:2000])
    (tmp_path / "manifest_run").mkdir()
    (tmp_path / "manifest_run" / "manifest.json").write_text("{not json")
    return tmp_path


def _one_line_error(capsys, argv, code, *fragments):
    assert main(argv) == code
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for f in fragments:
        assert f in err, (f, err)
    return err


@pytest.mark.parametrize("argv, fragments", [
    (["check", str(README)], ["adcpkit check:", "README.md is not a netCDF cruise file"]),
    (["check", str(LTA)], ["modern_raw.LTA is a PD0 (RDI binary) file, not a netCDF cruise file: VmDas long-term "
                           "averages (LTA): read them with adcpkit.read_vmdas('modern_raw.LTA'"]),
    (["check", str(ENR)], ["is a PD0 (RDI binary) file, not a netCDF cruise file: raw single pings (VmDas ENR): "
                           "average them with their logs, `adcpkit average"]),
    (["check", "{d}/missing.nc"], ["missing.nc: no such file"]),
    (["check", "{d}/empty.nc"], ["empty.nc is empty"]),
    (["check", "{d}/folder"], ["folder is a folder, not a netCDF cruise file"]),
    (["run", str(README)], ["adcpkit run:", "README.md: not valid YAML", "docs/configuration.md"]),
    (["run", "{d}/binary.yaml"], ["binary.yaml is not a YAML configuration file"]),
    (["run", "{d}/empty.yaml"], ["empty.yaml is empty"]),
    (["run", "{d}/list.yaml"], ["list.yaml: expected a mapping of settings"]),
    (["run", "{d}/missing.yaml"], ["missing.yaml: no such file"]),
    (["run", "{d}/folder"], ["folder is a folder, not a YAML run configuration"]),
    (["batch", "{d}/list.yaml", "{d}/binary.yaml"], ["adcpkit batch:", "list.yaml: expected a mapping",
                                                     "binary.yaml is not a YAML configuration file"]),
    (["batch", "{d}/empty.yaml"], ["empty.yaml is empty"]),
    (["batch", "{d}/folder"], ["folder is a folder"]),
    (["batch", "--workers", "0", "x.yaml"], ["--workers: expected a positive whole number, found '0'"]),
    (["verify", str(README)], ["adcpkit verify:", "README.md is not a folder"]),
    (["verify", "{d}/folder"], ["folder has no manifest.json: not a run folder"]),
    (["verify", "{d}/manifest_run"], ["manifest.json is not valid JSON"]),
    (["simulate", "--out", str(README)], ["adcpkit simulate: --out", "is a file, not a folder"]),
    (["simulate", "--seed", "one"], ["argument --seed: expected a whole number >= 0, found 'one'"]),
    (["simulate", "--seed", "-1"], ["argument --seed: expected a whole number >= 0, found '-1'"]),
    (["demo", "--runs-dir", str(README)], ["adcpkit demo:", "is not a folder"]),
    (["verify-sample", "--sample", "p11"], ["invalid choice: 'p11'"]),
    (["frobnicate"], ["invalid choice: 'frobnicate'"]),
])
def test_bad_inputs_are_one_line_exit_2(bad_files, capsys, argv, fragments):
    argv = [a.format(d=bad_files) for a in argv]
    _one_line_error(capsys, argv, 2, *fragments)


def test_unexpected_errors_are_one_line_too(capsys, monkeypatch):
    def boom(args):
        raise TypeError("a bug\nover two lines")
    monkeypatch.setattr(SUBCOMMANDS["verify-sample"], "func", boom)
    err = _one_line_error(capsys, ["verify-sample"], 3, "unexpected error TypeError: a bug over two lines")
    assert "ADCPKIT_TRACEBACK=1" in err


def _actions(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from ((name, a) for a in sub._actions)


def test_help_is_clean():
    """Every option of every subcommand has a help line; no reST markup in any help text; the
    run help lists every configuration key and links docs/configuration.md."""
    from adcpkit.chain.config import RUN_KEYS

    parser = build_parser()
    for name, action in _actions(parser):
        assert action.help, (name, action.dest)
    texts = [parser.format_help()] + [sub.format_help() for sub in
                                      next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices.values()]
    for text in texts:
        for markup in ("``", ":func:", ":class:", ":data:", ":mod:", "`"):
            assert markup not in text, (markup, text)
    run_help = build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    assert "docs/configuration.md" in run_help
    for key in (*RUN_KEYS, "raw_files", "raw_parameters"):
        assert f"  {key}" in run_help, key
    words = {w.strip(".,;:()") for t in texts for w in t.split()}
    assert not any(w.endswith("-") and len(w) > 1 and w != "--" for w in words)  # no word broken at a hyphen


def test_simulate_gives_each_preset_and_seed_its_cruise_id(tmp_path, capsys):
    assert main(["simulate", "--preset", "modern", "--seed", "2", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "modern_seed2.nc" in out
    with adcpkit.open_cruise(tmp_path / "modern_seed2.nc") as ds:
        assert ds.attrs["cruise_id"] == "modernsim_seed2"
    err = _one_line_error(capsys, ["simulate", "--preset", "modern", "--seed", "2", "--out", str(tmp_path)], 2,
                          "modern_seed2.nc exists; give --overwrite to replace it")
    assert "overwrite=True" not in err


def test_numbers_rounded_by_their_se():
    from adcpkit.report.summary import format_estimate

    assert format_estimate(1.0063841061437184, 0.0007563581236316898) == "1.00638 +/- 0.00076"
    assert format_estimate(2.507767248378211, 0.04310608405830773) == "2.508 +/- 0.043"
    assert format_estimate(0.5, float("nan")) == "0.5"


def test_acquisition_text_never_subtracts_a_negative():
    from adcpkit.stages.combine import acquisition_settings

    text = acquisition_settings(-1.7, 1.002)["text"]
    assert "add 1.70 deg to the current alignment" in text and "-1.70" not in text
    text = acquisition_settings(-1.7, 1.002, transducer_angle_deg=45.0)["text"]
    assert "45.00 + 1.70 = 46.70 deg" in text and "- (" not in text
    assert "subtract 2.51 deg from" in acquisition_settings(2.51, 0.99)["text"]


def test_offset_line_of_the_printout():
    """The transducer-offset line of ``adcpkit demo``/``run`` from summary.json: what was applied
    (given or estimated) and the estimate of notebook 05 with its SEs and the joint test of "no
    offset" (significant or not), or "weak signal". A simulated cruise without an offset gave
    "starboard 1.5 +/- 1.6 m, forward 2.6 +/- 1.4 m (probably worth using)": now it says it is
    not significant, and the hint to apply it is left out."""
    from adcpkit.ui.cli import _offset_line

    est = {"source": "estimated", "starboard_m": 7.93, "starboard_se_m": 0.41, "forward_m": -35.2,
           "forward_se_m": 0.52, "strength": "significant", "p_value": 1e-30, "n_turns": 44}
    none = {"source": "estimated", "starboard_m": 1.5, "starboard_se_m": 1.6, "forward_m": 2.6,
            "forward_se_m": 1.4, "strength": "not significant", "p_value": 0.115, "n_turns": 12}
    weak = {"source": "estimated", "starboard_m": float("nan"), "starboard_se_m": float("nan"),
            "forward_m": float("nan"), "forward_se_m": float("nan"), "strength": "weak", "n_turns": 0}
    assert _offset_line({}) is None
    assert _offset_line({"transducer_offset": est}) == (
        "transducer offset (estimated, not applied): starboard 7.93 +/- 0.41 m, forward -35.20 +/- 0.52 m "
        "(significant, joint test p < 0.001) (notebook 01 parameter transducer_offset applies it)")
    assert _offset_line({"transducer_offset": none}) == (
        "transducer offset (estimated, not applied): starboard 1.5 +/- 1.6 m, forward 2.6 +/- 1.4 m: not "
        "significant (joint test p = 0.12, 12 turns), no evidence of an offset")
    assert _offset_line({"transducer_offset": weak}) == "transducer offset (estimated, not applied): weak signal (0 turns)"
    given = {"source": "given", "starboard_m": 8.0, "forward_m": -35.0, "applied": True}
    assert _offset_line({"transducer_offset_applied": given, "transducer_offset": {**weak, "n_turns": 7}}) == (
        "transducer offset applied (given): starboard 8.00 m, forward -35.00 m; estimate after it: "
        "weak signal (7 turns)")
    assert _offset_line({"transducer_offset_applied": {**est, "applied": True}}).startswith(
        "transducer offset applied (estimated): starboard 7.93 +/- 0.41 m")
    assert _offset_line({"transducer_offset_applied": {**weak, "applied": False}}) == (
        "transducer offset not applied: weak signal (0 turns)")


def test_acquisition_numbers_hold_only_a_significant_offset():
    """acquisition_with_offset: a significant estimate gives xducer_dx/dy; one that is not
    significant, or weak, leaves them out and says to keep the current setting; an applied
    offset stays the number, a significant residual named in the text."""
    from adcpkit.stages.combine import acquisition_settings, acquisition_with_offset

    base = acquisition_settings(2.5, 1.004)
    sig = {"starboard_m": 7.93, "starboard_se_m": 0.41, "forward_m": -35.2, "forward_se_m": 0.52,
           "strength": "significant", "p_value": 1e-30, "n_turns": 44}
    ns = {**sig, "starboard_m": 1.5, "starboard_se_m": 1.6, "forward_m": 2.6, "forward_se_m": 1.4,
          "strength": "not significant", "p_value": 0.115}
    a = acquisition_with_offset(base, sig)
    assert (a["xducer_dx"], a["xducer_dy"]) == (7.93, -35.2)
    assert a["text"].endswith("transducer offset from the GPS antenna: starboard 7.9 +/- 0.4 m, forward -35.2 "
                              "+/- 0.5 m (significant, p < 0.001)")
    b = acquisition_with_offset(a, ns)  # replaces the earlier offset part, keeps A and phi
    assert "xducer_dx" not in b and "1.5" not in b["text"] and "2.6" not in b["text"]
    assert b["text"] == (base["text"] + "; transducer offset: keep the current setting (the estimate is not "
                         "significant, p = 0.12)")
    assert "too few turns" in acquisition_with_offset(base, {"strength": "weak", "n_turns": 1})["text"]
    given = {"source": "given", "starboard_m": 8.0, "forward_m": -35.0, "applied": True}
    c = acquisition_with_offset(base, ns, given)
    assert (c["xducer_dx"], c["xducer_dy"]) == (8.0, -35.0) and "residual after it is not significant" in c["text"]
    d = acquisition_with_offset(base, sig, given)
    assert (d["xducer_dx"], d["xducer_dy"]) == (8.0, -35.0) and "check the applied offset" in d["text"]


def test_longitude_bounds_over_the_dateline():
    """The longitude range is the shortest arc holding the track: over the dateline it reads
    179.500°E to 179.500°W (it read 179.500°W to 179.500°E, the whole globe the other way);
    the same in any wrapping, and a plain track is its minimum and maximum."""
    import numpy as np

    from adcpkit.report.summary import cruise_summary, longitude_bounds

    assert longitude_bounds([179.5, 179.9, -179.8, -179.5]) == (179.5, -179.5)
    assert longitude_bounds([179.5, 180.1, 180.5]) == pytest.approx((179.5, -179.5))
    assert longitude_bounds([-158.0, -157.3, -157.5]) == (-158.0, -157.3)
    assert longitude_bounds([10.0]) == (10.0, 10.0) and np.isnan(longitude_bounds([np.nan])[0])
    ds, _ = adcpkit.simulate.cruise("p10", seed=1, duration_days=0.5)
    lon = ds["lon"].values
    over = ds.assign(lon=("time", ((lon - lon.mean() + 360.0) % 360.0) - 180.0))  # centred on 180°
    text = cruise_summary(over)
    west, east = longitude_bounds(over["lon"].values)
    line = next(t for t in text.splitlines() if "position" in t)
    assert west > 0 > east and line.split("lon ")[1].endswith("°W") and "°E to " in line, line


def test_check_prints_hemispheres(tmp_path, capsys):
    """``check`` prints positions with their hemisphere (it printed ``lon -157.998 to -157.303
    E``): west longitudes as °W, an unwrapped longitude east of 180 as °W too, south as °S."""
    from adcpkit.report.summary import latitude_text, longitude_text

    assert longitude_text(-157.998) == "157.998°W" and longitude_text(3.25) == "3.250°E"
    assert longitude_text(190.0) == "170.000°W" and longitude_text(-180.0) == "180.000°W"
    assert longitude_text(179.9996) == "180.000°E" and longitude_text(float("nan")) == "nan"
    assert latitude_text(-12.5) == "12.500°S" and latitude_text(21.3) == "21.300°N"
    ds, _ = adcpkit.simulate.cruise("p10", seed=1, duration_days=0.5)
    adcpkit.save_cruise(ds, tmp_path / "c.nc")
    assert main(["check", str(tmp_path / "c.nc")]) == 0
    line = next(t for t in capsys.readouterr().out.splitlines() if "position" in t)
    west = float(ds["lon"].min()) < 0
    assert ("°W to " if west else "°E to ") in line and " -" not in line.split("lon", 1)[1], line


def test_average_refuses_pings_without_positions(tmp_path, capsys):
    """``average`` with an ENR file and no logs exited 0 and wrote a cruise that fails
    check_cruise (NaN positions). Now: the warnings, then exit 2 with one line naming the
    missing .N1R logs, and nothing written."""
    out = tmp_path / "x.nc"
    import warnings

    from adcpkit.exceptions import CruiseQualityWarning

    with warnings.catch_warnings():
        warnings.simplefilter("always", CruiseQualityWarning)  # expected: the cli prints them
        assert main(["average", str(ENR), "--out", str(out), "--no-progress"]) == 2
    *warned, err = capsys.readouterr().err.strip().splitlines()
    assert any("CruiseQualityWarning: no navigation" in w for w in warned)
    assert err.startswith("adcpkit average: the averaged ensembles have no positions: no NMEA log was given")
    assert ".N1R" in err and "nothing was written" in err
    assert not out.exists()


def test_printed_paths_are_normalised(tmp_path, capsys, monkeypatch):
    """Paths the command line prints carry no ``..`` (``cfg/../runs/modern3`` was printed as
    given): relative to the working folder inside it, absolute outside."""
    from adcpkit.ui.cli import shown_path

    (tmp_path / "cfg").mkdir()
    monkeypatch.chdir(tmp_path)
    assert shown_path("cfg/../runs/modern3") == str(Path("runs") / "modern3")
    assert shown_path(tmp_path) == "."
    assert shown_path(tmp_path.parent / "elsewhere" / ".." / "y.nc") == str(tmp_path.parent / "y.nc")
    assert main(["simulate", "--preset", "modern", "--seed", "4", "--out", "cfg/../sims", "--name", "s"]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(Path("sims") / "s.nc"), str(Path("sims") / "s_truth.nc")]


def test_check_names_a_damaged_file_and_the_truth_file(tmp_path, capsys):
    """``check`` says what ``run`` says of the same file: a netCDF cut short is damaged (it said
    "not a netCDF cruise file (NetCDF: HDF error)"), and the simulator's truth file is named as
    such with its cruise beside it (it said "required variable 'depth_cell' is missing")."""
    paths = adcpkit.simulate.write_sample("modern", 1, tmp_path, name="m", duration_days=0.3)
    cruise, truth = (p for p in paths if p.suffix == ".nc")
    cut = tmp_path / "cut.nc"
    data = cruise.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    err = _one_line_error(capsys, ["check", str(cut)], 2, f"adcpkit check: cannot read {cut} (",
                          "starts like netCDF but is damaged or was not written in full")
    assert "not a netCDF" not in err
    _one_line_error(capsys, ["check", str(truth)], 2,
                    f"adcpkit check: {truth} is the simulator's truth file (truth of simulated cruise",
                    f"; give {cruise}")
