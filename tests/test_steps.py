"""adcpkit.chain.steps: the steps that calibrate() and the notebook stages share, and their
decisions (the clock offset, the transducer offset to apply); the two drivers agree."""

from __future__ import annotations

import json
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import adcpkit
from adcpkit.chain.steps import (
    CLOCK_OFFSET_MIN_S,
    NO_BOTTOM_TRACK,
    attempt,
    bottomtrack_step,
    bt_clock_offset,
    clock_offset_step,
    transducer_offset_step,
)
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError


def _wt(dt):
    """A stand-in water-track result with the edited points' dt, s."""
    dt = np.asarray(dt, float)
    return SimpleNamespace(n_used=dt.size, edited={"dt": SimpleNamespace(values=dt)})


def test_attempt():
    assert attempt(lambda: 3) == (3, None)

    def short():
        raise InsufficientDataError("too few points")

    assert attempt(short) == (None, "too few points")
    with pytest.raises(ZeroDivisionError):  # only too-little-data is a reason
        attempt(lambda: 1 / 0)


def test_clock_offset_given_or_none():
    notes = []
    rec = bt_clock_offset("watertrack", {"fix_time_offset_s": -12.0}, _wt([-30] * 10), notes)
    assert (rec["fix_time_offset_s"], rec["applied"], rec["source"]) == (-12.0, True, "given (bottomtrack)")
    assert bt_clock_offset(None, {}, _wt([-30] * 10), notes)["source"] == "none"
    rec = bt_clock_offset(20, {}, None, notes)
    assert (rec["fix_time_offset_s"], rec["applied"], rec["source"]) == (20.0, True, "given")
    assert not bt_clock_offset(0.0, {}, None, notes)["applied"]
    assert notes == []
    for bad in ("gps", [1, 2]):
        with pytest.raises(ValueError, match="bt_clock_offset must be 'watertrack', a number"):
            bt_clock_offset(bad, {}, None, notes)
    with pytest.raises(ValueError, match="must be finite"):
        bt_clock_offset(float("inf"), {}, None, notes)


def test_clock_offset_from_the_water_track():
    """Applied when the median dt is significant (3 SE) and at least CLOCK_OFFSET_MIN_S: a note,
    and a warning unless warn=False."""
    rng = np.random.default_rng(0)
    notes = []
    with pytest.warns(CalibrationQualityWarning, match="GPS clock offset"):
        rec = bt_clock_offset("watertrack", {}, _wt(-30 + rng.normal(0, 5, 40)), notes)
    assert rec["applied"] and rec["source"] == "water track" and rec["n_points"] == 40
    assert rec["fix_time_offset_s"] == rec["dt_median_s"] and abs(rec["dt_median_s"] + 30) < 3
    assert len(notes) == 1 and notes[0].startswith("GPS clock offset: the water-track median dt is -")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bt_clock_offset("watertrack", {}, _wt(-30 + rng.normal(0, 5, 40)), notes, warn=False)
    assert len(notes) == 2
    small = bt_clock_offset("watertrack", {}, _wt(CLOCK_OFFSET_MIN_S / 2 + rng.normal(0, 0.1, 40)), notes)
    assert not small["applied"] and small["source"] == "water track (not significant)"
    assert bt_clock_offset("watertrack", {}, _wt([1, 2]), notes)["source"].startswith("none (no water track")
    assert bt_clock_offset("watertrack", {}, None, notes)["fix_time_offset_s"] == 0.0
    nan = bt_clock_offset("watertrack", {}, _wt([np.nan] * 5), notes)
    assert nan["source"] == "none (no water-track dt for the clock offset)"
    assert len(notes) == 2


def test_clock_offset_step_runs_the_water_track_only_when_needed():
    """No cruise, or an offset given: no water track is run (a cruise of None would fail)."""
    assert clock_offset_step("watertrack", {}, [], wt=None)["source"].startswith("none")
    assert clock_offset_step("watertrack", {"fix_time_offset_s": 5.0}, [], cruise=object())["applied"]
    assert clock_offset_step(None, {}, [], cruise=object())["source"] == "none"


class _Estimate(SimpleNamespace):
    def scalars(self):
        return {"starboard_m": self.starboard_m, "forward_m": self.forward_m, "strength": self.strength,
                "n_turns": self.n_turns}


def test_transducer_offset_step():
    asked = []

    def estimate(options):
        asked.append(options)
        return _Estimate(starboard_m=8.0, forward_m=-35.0, strength="strong", usable=True, n_turns=40)

    assert transducer_offset_step((8, -35), estimate) == (
        (8.0, -35.0), {"source": "given", "starboard_m": 8.0, "forward_m": -35.0})
    move, record = transducer_offset_step("estimate", estimate)
    assert move == (8.0, -35.0) and record["applied"] is True and record["source"] == "estimated"
    transducer_offset_step({"method": "codas"}, estimate)
    assert asked == [{}, {"method": "codas"}]

    def weak(options):
        return _Estimate(starboard_m=np.nan, forward_m=np.nan, strength="weak", usable=False, n_turns=0)

    move, record = transducer_offset_step("estimate", weak)
    assert move is None and record["applied"] is False and record["n_turns"] == 0
    with pytest.raises(ValueError, match="'estimate' or a dict of options; found 'guess'"):
        transducer_offset_step("guess", estimate)
    with pytest.raises(ValueError, match="in metres, 'estimate' or a dict of options; found \\[8\\]"):
        transducer_offset_step([8], estimate)


def test_no_bottom_track_variables():
    ds = adcpkit.open_sample("modern").drop_vars(["bt_u", "bt_v"])
    assert bottomtrack_step(ds, ds, {}) == (None, NO_BOTTOM_TRACK)


def test_calibrate_and_the_notebook_stages_agree(tmp_path):
    """The in-memory chain and the run-folder stages run the same steps: on a one-day cruise the
    final values, their sources and the check are the same numbers (through the JSON files of the
    run folder), and so is the GPS clock offset given to the bottom track."""
    from adcpkit.chain import workbench

    ds, _ = adcpkit.simulate.cruise("modern", seed=2, duration_days=1.0)
    path = adcpkit.save_cruise(ds, tmp_path / "one_day.nc")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        result = adcpkit.calibrate(adcpkit.open_cruise(path))
        run = tmp_path / "run"
        workbench.stage_load_and_heading(path, run)
        workbench.stage_bottom_track(run)
        workbench.stage_water_track(run)
        final = workbench.stage_final_rotation(run)
    summary = json.loads((run / "summary.json").read_text())
    for key in ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg"):
        assert summary[key] == pytest.approx(getattr(result, key), rel=1e-12, abs=1e-15), key
    assert summary["phase_sources"] == list(result.phase_sources)
    assert summary["amplitude_source"] == result.amplitude_source
    assert summary["check_amplitude"] == pytest.approx(result.check.amplitude, rel=1e-9)
    assert summary["check_phase_deg"] == pytest.approx(result.check.phase_deg, rel=1e-6, abs=1e-9)
    clock = json.loads((run / "bottomtrack.json").read_text())["clock_offset"]
    assert clock == pytest.approx(result.bt_clock_offset, nan_ok=True)
    assert final["calibration"].phase_deg == summary["phase_deg"]
