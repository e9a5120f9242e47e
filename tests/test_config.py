"""The configuration schema (adcpkit.chain.config): every bad configuration is one line naming the key,
the type expected and the value found, all checked before anything runs; the notebooks'
parameters cells hold the defaults of the one parameter spec."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from adcpkit.chain.config import (
    NOTEBOOK_PARAMETERS,
    ConfigError,
    check_notebook_parameters,
    notebook_defaults,
    validate_config,
)
from adcpkit.chain.runner import NOTEBOOKS, RunError, declared_parameters, load_config, notebook_dir
from adcpkit.ui.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("extra, expected", [
    ({"cell_timeout_s": "fifteen minutes"},
     "cell_timeout_s: expected a number >= 1 (per-cell timeout, seconds), found 'fifteen minutes' (string)"),
    ({"cell_timeout_s": [1]}, "cell_timeout_s: expected a number >= 1 (per-cell timeout, seconds), found [1] (list)"),
    ({"parameters": 5}, "parameters: expected a mapping (parameters given to every notebook that has them), "
                        "found 5 (integer)"),
    ({"notebook_parameters": {"03_water_track": 0.07}},
     "notebook_parameters.03_water_track: expected a mapping of parameter names to values, found 0.07 (number)"),
    ({"notebooks": "01_load_and_heading"}, "notebooks: expected a list (the notebooks to run, in order, as names "
                                           "without .ipynb), found '01_load_and_heading' (string)"),
    ({"cruise": ["sample:modern"]}, "cruise: expected a string (a cruise netCDF path, relative to the "
                                    "configuration file, or sample:<name>), found ['sample:modern'] (list)"),
    ({"notebook_parameters": {"03_water_track": {"clip_var": "high"}}},
     "notebook_parameters.03_water_track.clip_var: expected a number in [0, 100], found 'high' (string)"),
    ({"overwrite": "yes"}, "overwrite: expected true or false"),
    ({"crusie_id": "x"}, "unknown configuration key(s) 'crusie_id' (did you mean 'cruise_id'?); allowed: cruise, "
                         "cruise_id"),
    ({"notebook_parameters": {"03_water_track": {"n_refs": 8}}},
     "notebook_parameters.03_water_track.n_refs: expected one of 5, 7, 9, 11, 13, found 8 (integer)"),
    ({"cruise": "sample:p11"}, "cruise: unknown sample 'sample:p11'"),
    ({"figure_formats": ["png", "jpeg"]}, "figure_formats[1]: expected one of 'pdf', 'png', 'svg', found 'jpeg'"),
    ({"notebook_parameters": {"01_load_and_heading": {"transducer_offset": "guess"}}},
     "notebook_parameters.01_load_and_heading.transducer_offset: expected null, 'estimate' or a list of 2 "
     "numbers [starboard_m, forward_m], found 'guess' (string)"),
    ({"parameters": {"transducer_offset": [8]}},
     "parameters.transducer_offset (for 01_load_and_heading): expected null, 'estimate' or a list of 2 numbers "
     "[starboard_m, forward_m], found [8] (list)"),
    ({"parameters": {"transducer_offset": [8, "-35"]}}, "found [8, '-35'] (list)"),
    ({"notebook_parameters": {"05_offset_and_depth": {"reference_bins": [5.5, 20]}}},
     "notebook_parameters.05_offset_and_depth.reference_bins: expected a list of 2 integers [first_bin, last_bin]"),
])
def test_bad_configuration_is_one_cli_line(tmp_path, capsys, extra, expected):
    """``adcpkit run`` on each bad configuration: exit 2, one line on stderr naming the file, the
    key, what was expected and the value found; no run folder is made."""
    cfg = {"cruise": "sample:modern", "runs_dir": str(tmp_path / "runs"), **extra}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    assert main(["run", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"adcpkit run: {path}: ") and expected in err, err
    assert not (tmp_path / "runs").exists()


def test_every_problem_reported_at_once():
    """All notebooks' parameters are checked before the first runs: a bad value for 03 is found
    with one for 02, and an unknown key with a bad type."""
    with pytest.raises(RunError) as info:
        load_config({"cruise": "sample:modern", "parameters": {"min_speed": -1},
                     "notebook_parameters": {"03_water_track": {"clip_var": "high", "clip_ampp": 1}}})
    msg = str(info.value)
    assert "\n" not in msg
    assert "parameters.min_speed (for 02_bottom_track): expected a number in [0, 10], found -1" in msg
    assert "notebook_parameters.03_water_track.clip_var: expected a number in [0, 100]" in msg
    assert "notebook_parameters.03_water_track: no parameter 'clip_ampp' (did you mean 'clip_amp'?)" in msg
    with pytest.raises(RunError, match="unknown configuration key.*; cell_timeout_s: expected"):
        load_config({"cruise": "sample:modern", "x": 1, "cell_timeout_s": "soon"})


def test_the_chain_is_01_to_05():
    """The default chain is 01-05; notebooks 00 (raw pings, run first for raw_files) and 06 (the
    history) have parameter specs too but are not in it."""
    assert NOTEBOOKS == ("01_load_and_heading", "02_bottom_track", "03_water_track", "04_final_rotation",
                         "05_offset_and_depth")
    assert list(NOTEBOOK_PARAMETERS) == ["00_pings_to_ensembles", *NOTEBOOKS, "06_calibration_history"]
    assert sorted(p.stem for p in notebook_dir().glob("*.ipynb")) == list(NOTEBOOK_PARAMETERS)


def test_integers_accepted_for_numbers_and_resolved_parameters_complete():
    cfg = load_config({"cruise": "sample:modern", "notebook_parameters": {"03_water_track": {"clip_var": 1}}})
    assert cfg.resolved["03_water_track"]["clip_var"] == 1
    for name in NOTEBOOKS:  # the full parameters of every notebook, defaults included
        assert set(cfg.resolved[name]) == set(NOTEBOOK_PARAMETERS[name]) - {"cruise", "run_dir"}


@pytest.mark.parametrize("name", list(NOTEBOOK_PARAMETERS))
def test_parameters_cells_hold_the_spec_defaults(name):
    """The one spec (adcpkit.chain.config.NOTEBOOK_PARAMETERS) and each notebook's parameters cell have
    the same names, order and defaults; the notebook checks itself with the spec (the chain 01-05,
    and 00 in front of it and 06 beside it)."""
    path = notebook_dir() / f"{name}.ipynb"
    declared = declared_parameters(path)
    assert list(declared) == list(NOTEBOOK_PARAMETERS[name])
    assert declared == notebook_defaults(name)
    check_notebook_parameters(name, declared)  # the defaults are valid
    sources = ["".join(c["source"]) for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    assert any(f'workbench.check_notebook_parameters("{name}", globals())' in s for s in sources)


@pytest.mark.parametrize("value", [None, "estimate", [8, -35], [8.0, -35.5], (0, 0)])
def test_transducer_offset_values_accepted(value):
    """Notebook 01's transducer_offset: null (default, not applied), "estimate" or a pair of
    numbers (integers accepted), in a configuration and in the notebook's own check."""
    cfg = load_config({"cruise": "sample:modern",
                       "notebook_parameters": {"01_load_and_heading": {"transducer_offset": value}}})
    assert cfg.resolved["01_load_and_heading"]["transducer_offset"] == value
    check_notebook_parameters("01_load_and_heading",
                              {**notebook_defaults("01_load_and_heading"), "transducer_offset": value})


@pytest.mark.parametrize("value", ["guess", [8], [8, -35, 0], [True, 1], [float("nan"), 1.0], 8.0, {"x": 1}])
def test_transducer_offset_values_rejected(value):
    with pytest.raises(ConfigError, match="notebook 01_load_and_heading: parameter 'transducer_offset': "
                                          "expected null, 'estimate' or a list of 2 numbers"):
        check_notebook_parameters("01_load_and_heading",
                                  {**notebook_defaults("01_load_and_heading"), "transducer_offset": value})


def test_notebook_check_names_the_notebook():
    values = {**notebook_defaults("02_bottom_track"), "min_ensembles": 2.5, "se": "robust"}
    with pytest.raises(ConfigError) as info:
        check_notebook_parameters("02_bottom_track", values)
    assert str(info.value) == ("notebook 02_bottom_track: 2 problems: parameter 'se': expected one of 'ar1', 'bootstrap', "
                               "'model', 'white', found 'robust' (string); parameter 'min_ensembles': expected an "
                               "integer in [2, 10000], found 2.5 (number)")


def test_configuration_doc_lists_every_key():
    from adcpkit.chain.config import RUN_KEYS

    text = (ROOT / "docs" / "configuration.md").read_text()
    for key in RUN_KEYS:
        assert f"`{key}`" in text, key
    for name, params in NOTEBOOK_PARAMETERS.items():
        for p in params:
            assert f"`{p}`" in text, (name, p)
    examples = yaml_blocks(text)
    assert len(examples) >= 4  # sample, cruise file, raw files, batch
    for example in examples:  # raw-file examples included: the same schema (RAW_CONFIG_KEYS)
        validate_config(yaml.safe_load(example))


def yaml_blocks(text: str) -> list[str]:
    parts = text.split("```yaml\n")[1:]
    return [p.split("```", 1)[0] for p in parts]


def test_raw_file_configuration_is_validated_as_a_whole():
    """raw_files replaces cruise: the rest of the file is checked by the same schema, and each
    wrong raw key is named with the type expected and the value found."""
    out = validate_config({"raw_files": "sample:raw", "cruise_id": "x"})
    assert out["raw_files"] == "sample:raw" and out["raw_parameters"] == {} and "cruise" not in out
    cases = [
        ({"raw_files": 5}, "raw_files: expected a folder, a glob, sample:raw or a list of paths"),
        ({"raw_files": []}, "raw_files: expected"),
        ({"raw_files": "sample:raw", "raw_parameters": 3}, "raw_parameters: expected a mapping"),
        ({"raw_parameters": {}}, "raw_parameters: given without raw_files"),
        ({"raw_files": "sample:raw", "cruise": "sample:p10"}, "give either cruise"),
        ({"raw_files": "sample:raw", "cell_timeout_s": "soon"}, "cell_timeout_s: expected a number"),
    ]
    for raw, fragment in cases:
        with pytest.raises(ConfigError, match=fragment.replace("(", r"\(")) as err:
            validate_config(raw)
        assert "\n" not in str(err.value)
    # raw_parameters beside a cruise: one problem, not also "give either cruise ... not both"
    with pytest.raises(ConfigError) as err:
        validate_config({"cruise": "sample:p10", "raw_parameters": {"pg_min": 40}})
    assert "not both" not in str(err.value)
    assert ("raw_parameters: given without raw_files (the raw ENR + N1R/N2R files); a cruise netCDF is averaged "
            "already: leave raw_parameters out") in str(err.value)


# ---------------------------------------------------------------------------------------------
# Issue 21 §1: everything checked before anything runs, every problem listed
# ---------------------------------------------------------------------------------------------

def test_every_problem_of_the_file_is_listed(tmp_path, capsys):
    """A bad cell_timeout_s and three bad notebook parameters: all four on the one line, with
    their count; nothing runs and no run folder is made."""
    cfg = {"cruise": "sample:modern", "runs_dir": str(tmp_path / "runs"), "cell_timeout_s": 0,
           "notebook_parameters": {"02_bottom_track": {"min_speed": -1, "se": "robust"},
                                   "03_water_track": {"clip_var": "high"}}}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    assert main(["run", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith(f"adcpkit run: {path}: 4 problems: cell_timeout_s: expected a number >= 1")
    for fragment in ("notebook_parameters.02_bottom_track.min_speed: expected a number in [0, 10], found -1",
                     "notebook_parameters.02_bottom_track.se: expected one of 'ar1', 'bootstrap', 'model', 'white'",
                     "notebook_parameters.03_water_track.clip_var: expected a number in [0, 100], found 'high'"):
        assert fragment in err, fragment
    assert not (tmp_path / "runs").exists()


def test_typos_get_a_did_you_mean_and_the_full_key_list():
    """A mistyped key, notebook, parameter or raw parameter is named with its closest match; the
    allowed keys include raw_files and raw_parameters."""
    with pytest.raises(RunError) as info:
        load_config({"cruise": "sample:modern", "notebook_paramters": {},
                     "notebook_parameters": {"03_watertrack": {}, "02_bottom_track": {"min_sped": 3}},
                     "parameters": {"clip_ampp": 0.05}})
    msg = str(info.value)
    assert ("unknown configuration key(s) 'notebook_paramters' (did you mean 'notebook_parameters'?); allowed: "
            "cruise, cruise_id, runs_dir, cell_timeout_s, notebooks, parameters, notebook_parameters, notebook_dir, "
            "overwrite, figure_formats, engine, raw_files, raw_parameters") in msg
    assert "notebook_parameters.03_watertrack: not a notebook of the chain (did you mean '03_water_track'?)" in msg
    assert "notebook_parameters.02_bottom_track: no parameter 'min_sped' (did you mean 'min_speed'?)" in msg
    assert "parameters: no notebook in the chain has parameter 'clip_ampp' (did you mean 'clip_amp'?)" in msg
    with pytest.raises(ConfigError, match=r"raw_parameters: no parameter 'pg_mn' \(did you mean 'pg_min'\?\)"):
        validate_config({"raw_files": "sample:raw", "raw_parameters": {"pg_mn": 40}})


def test_raw_parameters_take_the_ping_editing_thresholds():
    """raw_parameters: the editing thresholds of average_pings by their keyword names (the
    docs' names), each checked; the runner's own parameters are refused; notebook 00 declares
    the thresholds with average_pings' defaults."""
    from adcpkit.chain.config import PING_EDIT_PARAMETERS
    from adcpkit.stages.pings import EDIT_DEFAULTS

    out = validate_config({"raw_files": "sample:raw", "raw_parameters": {
        "pg_min": 40, "correlation_min": 64, "error_velocity_max": 0.6, "sidelobe": False, "top_bins": 2,
        "weak_profile_percent": 20.0, "spike_max": 0.8, "bt_error_velocity_max": 0.4, "ensemble_seconds": 120}})
    assert out["raw_parameters"]["pg_min"] == 40
    for name, p in PING_EDIT_PARAMETERS.items():  # the defaults are average_pings' own
        default = EDIT_DEFAULTS[name]
        assert p.default == (None if isinstance(default, dict) else default), name
        assert notebook_defaults("00_pings_to_ensembles")[name] == p.default
    for bad, fragment in (({"pg_min": 140}, "raw_parameters.pg_min: expected a number in [0, 100], found 140"),
                          ({"sidelobe": "no"}, "raw_parameters.sidelobe: expected true or false"),
                          ({"out": "x.nc"}, "raw_parameters.out: set by the runner")):
        with pytest.raises(ConfigError, match=fragment.replace("[", r"\[").replace("(", r"\(")):
            validate_config({"raw_files": "sample:raw", "raw_parameters": bad})


def test_a_chain_that_skips_a_stage_is_refused():
    """notebooks: [1, 3, 4] (numbers name the notebooks) skips 02, which 04 reads; a later
    place or a duplicate is refused too; the message names the file read and the fix."""
    with pytest.raises(RunError) as info:
        load_config({"cruise": "sample:modern", "notebooks": [1, 3, 4]})
    msg = str(info.value)
    assert ("notebooks: 04_final_rotation reads bottomtrack.json of 02_bottom_track, which is not in the list; "
            "put 02_bottom_track before 04_final_rotation") in msg
    with pytest.raises(RunError, match="03_water_track, which runs after it"):
        load_config({"cruise": "sample:modern", "notebooks": ["01", "02", "04_final_rotation", "03"]})
    with pytest.raises(RunError, match="02_bottom_track is listed twice"):
        load_config({"cruise": "sample:modern", "notebooks": ["01", "02", "02"]})
    with pytest.raises(RunError, match=r"notebooks: '03_watertrack' not found in .* \(did you mean '03_water_track'\?"):
        load_config({"cruise": "sample:modern", "notebooks": ["01", "03_watertrack"]})
    cfg = load_config({"cruise": "sample:modern", "notebooks": [1, "02", 3]})
    assert cfg.notebooks == ("01_load_and_heading", "02_bottom_track", "03_water_track")


def test_the_cruise_is_opened_and_checked_before_anything_runs(tmp_path):
    """A truncated netCDF, the simulator's truth file and a PD0 file given as the cruise are
    refused by load_config (before the run folder exists), each named for what it is."""
    import adcpkit

    paths = adcpkit.simulate.write_sample("modern", 1, tmp_path, name="m", duration_days=0.3)
    cruise, truth = (p for p in paths if p.suffix == ".nc")
    cut = tmp_path / "cut.nc"
    data = cruise.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    lta = ROOT / "data" / "sample" / "raw" / "modern_raw.LTA"
    cases = [(cut, f"cruise: cannot read {cut} ("),
             (truth, f"cruise: {truth} is the simulator's truth file (truth of simulated cruise"),
             (lta, "is a PD0 (RDI binary) file, not a netCDF cruise file: VmDas long-term averages (LTA): read "
                   "them with adcpkit.read_vmdas")]
    for path, fragment in cases:
        for extra in ({}, {"cruise_id": "given"}):  # a given cruise_id does not skip the check
            with pytest.raises(RunError) as info:
                load_config({"cruise": str(path), "runs_dir": str(tmp_path / "runs"), **extra})
            assert fragment in str(info.value), str(info.value)
    assert f"; give {cruise}" in str(_error(truth))
    assert "was not written in full" in str(_error(cut))
    assert not (tmp_path / "runs").exists()


def _error(path):
    with pytest.raises(RunError) as info:
        load_config({"cruise": str(path)})
    return info.value


def test_paths_are_normalised(tmp_path):
    """runs_dir given as cfg/../runs is recorded and printed as runs (no '..')."""
    (tmp_path / "cfg").mkdir()
    path = tmp_path / "cfg" / "c.yaml"
    path.write_text(yaml.safe_dump({"cruise": "sample:modern", "runs_dir": "../runs"}))
    cfg = load_config(path)
    assert cfg.runs_dir == tmp_path / "runs" and ".." not in str(cfg.run_dir)
