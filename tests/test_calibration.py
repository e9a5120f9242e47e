"""The whole chain, adcpkit.calibrate, on the p10 sample and on degenerate cruises."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import xarray as xr

import adcpkit
from adcpkit.chain.calibration import calibrate
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError


@pytest.fixture(scope="module")
def p10():
    return adcpkit.open_sample("p10"), adcpkit.open_sample("p10", truth=True)


@pytest.fixture(scope="module")
def result(p10):
    return calibrate(p10[0])


def test_final_values_recover_truth(result, p10):
    """Combined phase within 3 SE of phi + beta and WT amplitude within 3 SE of A (method
    notes §10.3 item 2; SE from the no-gap water-track scatter over sqrt(N), ~0.047 deg and
    0.0008, combined with the attitude-only BT fits)."""
    _, truth = p10
    assert abs(result.phase_deg - truth.attrs["phase_deg"]) < 3 * result.phase_se_deg
    assert abs(result.amplitude - truth.attrs["amplitude"]) < 3 * result.amplitude_se
    assert 0.02 < result.phase_se_deg < 0.08 and 0.0004 < result.amplitude_se < 0.0015
    assert result.combination is not None and result.combination.consistent
    assert "water track" in result.amplitude_source


def test_check_after_rotation(result):
    """Water track on the rotated cruise gives A = 1 and phi = 0 within 3 SE (§6.4: re-editing
    about new medians changes the retained set, so not exactly)."""
    c = result.check
    assert abs(c.amplitude - 1.0) < 3 * c.amplitude_se
    assert abs(c.phase_deg) < 3 * c.phase_se_deg


def test_p10_scatter_bands(result):
    """Method notes §10.3 item 4 (±3 sd of the 16-seed spread of the §9.7 simulation)."""
    wt = result.watertrack.subset(source_max=1, warn=False)
    assert 0.0095 <= wt.amplitude_std <= 0.0135
    assert 0.55 <= wt.phase_std_deg <= 0.76
    assert 0.82 <= wt.n_used / wt.n_total <= 1.0
    rms = [f.fit.rms_2d_m for f in result.bottomtrack.fits if f.kind == "segment"]
    assert all(30.0 <= r <= 70.0 for r in rms)


def test_tables(result):
    t3 = result.table3()
    assert list(t3["segment"]) == [1, 2, 3, 3, 4, 4]
    assert list(t3["heading correction"])[:3] == ["model", "model", "mix"]
    t4 = result.table4()
    assert list(t4.index) == ["all points", "no attitude gaps", "all, no heading correction (gyro only)"]
    assert (t4["n"] <= t4["N"]).all()


def test_rotated_cruise_records_what_was_applied(result, p10):
    ds, _ = p10
    rot = result.rotated
    assert rot.attrs["rotation_amplitude"] == pytest.approx(result.amplitude)
    assert rot.attrs["rotation_phase_deg"] == pytest.approx(result.phase_deg)
    np.testing.assert_allclose(rot["heading_correction"], result.heading.dh)
    back = adcpkit.core.rotation.unrotate(rot)
    np.testing.assert_allclose(back["u"].values, ds["u"].values, atol=1e-5, equal_nan=True)
    assert "calibrate" in rot.attrs["history"]
    assert "rotation_amplitude" not in ds.attrs  # input untouched


def test_summary_and_xarray(result):
    text = result.summary()
    assert "amplitude A" in text and "check on the rotated cruise" in text
    attrs = result.to_xarray().attrs
    for k in ("amplitude", "amplitude_se", "phase_deg", "phase_se_deg", "check_amplitude", "check_phase_deg"):
        assert np.isfinite(attrs[k])


def test_parameter_routing(p10):
    ds, _ = p10
    r = calibrate(ds, clip_var=0.07, bottomtrack={"se": "white"})
    assert r.params["watertrack"] == {"clip_var": 0.07}
    assert r.params["bottomtrack"] == {"se": "white"}
    with pytest.raises(TypeError, match="no calibration stage"):
        calibrate(ds, clip_vra=0.07)
    from adcpkit.chain.calibration import _route_params

    with pytest.raises(TypeError, match="ambiguous"):
        _route_params({"min_speed": 2.0}, {"bottomtrack": {"min_speed"}, "watertrack": {"min_speed"}})
    assert _route_params({"watertrack": {"min_speed": 1.0}},
                         {"bottomtrack": {"min_speed"}, "watertrack": {"min_speed"}})["watertrack"] == {"min_speed": 1.0}
    with pytest.raises(TypeError, match="must be a dict"):
        calibrate(ds, watertrack=0.07)
    with pytest.raises(TypeError, match="watertrack has no parameter"):
        calibrate(ds, watertrack={"se": "white"})


@pytest.fixture(scope="module")
def short_modern():
    ds, truth = adcpkit.simulate.cruise("modern", seed=11, duration_days=1.5)
    return ds, truth


def test_no_bottom_track(short_modern):
    """Water track alone: a warning, a note, and the phase from WT only."""
    ds, truth = short_modern
    ds = ds.drop_vars(["bt_u", "bt_v", "bt_depth"])
    with pytest.warns(CalibrationQualityWarning, match="bottom track not usable"):
        r = calibrate(ds)
    assert r.bottomtrack is None and any("bottom track" in n for n in r.notes)
    assert abs(r.phase_deg - truth.attrs["phase_deg"]) < 3.5 * r.phase_se_deg
    with pytest.raises(InsufficientDataError):
        r.table3()


def test_no_attitude_is_gyro_only(short_modern):
    """Without an accurate heading the calibration recovers phi + mean gyro error (pitfall 13)
    and says so."""
    ds, truth = short_modern
    gyro_only = ds.drop_dims("attitude_time").drop_vars("heading_attitude")
    with pytest.warns(CalibrationQualityWarning, match="gyro heading only"):
        r = calibrate(gyro_only)
    assert r.heading is None and r.watertrack_unrotated is None
    expected = truth.attrs["transducer_phase_deg"] + float(truth["gyro_error"].mean())
    assert abs(r.phase_deg - expected) < 0.5


def test_no_water_track(short_modern):
    """Bottom track alone (reference layer all NaN): amplitude from BT, with a warning."""
    ds, truth = short_modern
    no_wt = ds.assign(u=ds["u"] * np.nan, v=ds["v"] * np.nan)
    with pytest.warns(CalibrationQualityWarning):
        r = calibrate(no_wt)
    assert r.watertrack is None and r.check is None
    assert "bottom track" in r.amplitude_source
    assert abs(r.amplitude - truth.attrs["amplitude_bt"]) < 0.01


def test_neither_method(short_modern):
    ds, _ = short_modern
    nothing = ds.drop_vars(["bt_u", "bt_v", "bt_depth"]).assign(u=ds["u"] * np.nan, v=ds["v"] * np.nan)
    with pytest.warns(CalibrationQualityWarning):
        with pytest.raises(InsufficientDataError, match="neither"):
            calibrate(nothing)


def test_input_not_modified(short_modern):
    ds, _ = short_modern
    before = ds.copy(deep=True)
    calibrate(ds)
    xr.testing.assert_identical(ds, before)


def test_rotation_closed_form_on_water_track(p10):
    """Rotating by amplitude 1.008 and 0.25 deg divides the water-track amplitude by 1.008 and
    lowers its phase by 0.25 deg (pycurrents HLY regression, method notes §6.4). The per-event
    ratios scale exactly; the edited set is re-chosen about the new medians, so the means agree
    to far better than their SEs (0.0008, 0.047 deg) rather than exactly."""
    from adcpkit.core.rotation import rotate
    from adcpkit.stages.watertrack import watertrack_calibration

    ds, _ = p10
    before = watertrack_calibration(ds)
    after = watertrack_calibration(rotate(ds, amplitude=1.008, phase_deg=0.25))
    np.testing.assert_allclose(after.events["amp"].values, before.events["amp"].values / 1.008, rtol=1e-5)
    np.testing.assert_allclose(after.events["ph"].values, before.events["ph"].values - 0.25, atol=1e-4)
    assert after.amplitude == pytest.approx(before.amplitude / 1.008, abs=2e-4)
    assert after.phase_deg == pytest.approx(before.phase_deg - 0.25, abs=0.01)


def test_clock_offset_from_the_water_track_goes_to_the_bottom_track():
    """GPS fixes stamped 30 s early (pitfall 5; simulator ``clock_offset_s = 30``) on a 2-day
    p10-preset cruise with a 21 × 5-min and a 100 × 1-min BT run (the scenario of
    benchmarks/mc_se_honesty.py, seed 3): ``calibrate`` takes the water-track median dt
    (≈ −30 s, many SEs from 0), evaluates the BT fixes at the corrected times and records it;
    every BT row's A and φ are then within 3 SE of truth (SE: AR(1) GPS/BT ⊕ heading term).
    Without it (``bt_clock_offset=None``) the 1-min run, which turns 40° mid-run while the
    fixes lag by 180 m, is more than 2.5 SE off in φ (3.06 with the default noise-model SE). In
    those turns the lag looks like a lever arm (the fixes move along the ship's velocity, which
    turns with the heading): fitted, it would be a 130-280 m arm, so ``lever_arm="auto"`` leaves
    it out with a warning naming the clock offset. On the p10 sample (no offset) nothing is
    applied."""
    from _benchmarks import load_benchmark

    mc = load_benchmark("mc_se_honesty")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, truth = adcpkit.simulate.cruise("p10", seed=3, **{**mc.BASE, "clock_offset_s": 30.0})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = calibrate(ds)
    assert any(issubclass(w.category, CalibrationQualityWarning) and "GPS clock offset" in str(w.message)
               for w in caught)
    c = r.bt_clock_offset
    assert c["applied"] and c["source"] == "water track"
    assert abs(c["fix_time_offset_s"] + 30.0) < 3 * c["dt_se_s"] + 1.0
    assert r.bottomtrack.thresholds["fix_time_offset_s"] == c["fix_time_offset_s"]
    assert r.to_xarray().attrs["bt_clock_fix_time_offset_s"] == c["fix_time_offset_s"]
    assert "GPS clock offset" in r.summary() and "bottom-track fixes" in r.rotated.attrs["history"]
    phi, amp = truth.attrs["phase_deg"], truth.attrs["amplitude_bt"]
    for f in r.bottomtrack.fits:
        assert abs(f.fit.phase_deg - phi) < 3 * f.fit.phase_se_deg, (f.segment, f.kind)
        assert abs(f.fit.amplitude - amp) < 3 * f.fit.amplitude_se, (f.segment, f.kind)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r0 = calibrate(ds, bt_clock_offset=None)
    assert any("longer than any ship's" in str(w.message) and "GPS clock offset" in str(w.message)
               for w in caught)
    assert not r0.bt_clock_offset["applied"] and r0.bottomtrack.thresholds["fix_time_offset_s"] == 0.0
    z = [abs(f.fit.phase_deg - phi) / f.fit.phase_se_deg for f in r0.bottomtrack.fits]
    assert max(z) > 2.5
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        given = calibrate(ds, bottomtrack={"fix_time_offset_s": -30.0})
    assert given.bt_clock_offset["source"].startswith("given")
    with pytest.raises(ValueError, match="bt_clock_offset"):
        calibrate(ds, bt_clock_offset="gps")


def test_no_clock_offset_applied_without_one(result):
    c = result.bt_clock_offset
    assert not c["applied"] and c["fix_time_offset_s"] == 0.0 and c["n_points"] > 100
    assert np.isfinite(c["dt_se_s"])


def test_water_track_without_se_leaves_amplitude_and_phase_to_bottom_track():
    """12 hours of the modern preset have 2 water-track points: the water track withholds its
    SEs (too few points), so the combination leaves its phase out and A comes from the bottom
    track, each with a note; the phase sources name only what was combined."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, truth = adcpkit.simulate.cruise("modern", seed=0, duration_days=0.5)
        r = adcpkit.calibrate(ds)
    assert r.watertrack is not None and r.watertrack.n_used < 5
    assert np.isnan(r.watertrack.amplitude_se)
    assert r.amplitude_source.startswith("bottom track") and np.isfinite(r.amplitude_se)
    assert all(not s.startswith("water track") for s in r.phase_sources)
    assert any("amplitude from bottom track: the water-track amplitude" in n for n in r.notes)
    assert any("left out of the phase combination" in n for n in r.notes)
    assert abs(r.amplitude - truth.attrs["amplitude_bt"]) < 4 * r.amplitude_se


def test_import_and_first_calibrate_need_no_scipy_stats():
    """Importing the calibration module and the first calibrate (modern sample, every stage)
    import neither scipy.stats nor scipy.signal (seconds of import: the p-values use the
    scipy.special functions scipy.stats calls, the Schuler filter a banded solve), in a fresh
    interpreter."""
    import subprocess
    import sys

    code = ("import sys, warnings\nwarnings.simplefilter('ignore')\nimport adcpkit.chain.calibration as c\n"
            "at_import = [m for m in ('scipy.stats', 'scipy.signal') if m in sys.modules]\n"
            "import adcpkit\nc.calibrate(adcpkit.open_sample('modern'))\n"
            "print(at_import, [m for m in ('scipy.stats', 'scipy.signal') if m in sys.modules])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[] []", out.stdout + out.stderr
