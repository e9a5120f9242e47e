"""Transducer offset relative to the GPS antenna (adcpkit.stages.offset; method notes §7, pitfall 17).

The simulator puts the GPS antenna at ``−lever_arm`` from the transducer (truth attrs
``transducer_offset_starboard_m``, ``transducer_offset_forward_m``), so the estimate must
recover the truth within 3 of its own SEs. The SEs are HAC (Newey–West) SEs of the
differenced regression; ``benchmarks/mc_offset.py`` (12 seeds of the same configuration)
found z-score std 0.65–0.8, i.e. the SEs are honest to slightly conservative, which makes a
3-SE tolerance safe rather than lucky.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import adcpkit
from adcpkit.core.averaging import average_ensembles
from adcpkit.core.rotation import rotate
from adcpkit.exceptions import CalibrationQualityWarning
from adcpkit.stages.heading import heading_correction
from adcpkit.stages.offset import TransducerOffset, apply_transducer_offset, heading_at, transducer_offset
from adcpkit.stages.watertrack import watertrack_events

TRUE = (8.0, -35.0)


@pytest.fixture(scope="module")
def offset_sim():
    """Modern preset, 5 days, a sharp turn on every leg (>= 40 turns), transducer at (8, -35) m."""
    ds, truth = adcpkit.simulate.cruise("modern", seed=1, lever_arm_m=TRUE, duration_days=5.0,
                                        turn_probability=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        hc = heading_correction(ds)
    return ds, truth, hc


@pytest.fixture(scope="module")
def joint_fit(offset_sim):
    ds, _, hc = offset_sim
    return transducer_offset(ds, heading_correction=hc)


@pytest.fixture(scope="module")
def short_sim():
    """Modern preset, 1 day, transducer at (8, -35) m."""
    return adcpkit.simulate.cruise("modern", seed=5, lever_arm_m=TRUE, duration_days=1.0)


def test_truth_attrs_of_the_lever_arm(offset_sim):
    _, truth, _ = offset_sim
    assert truth.attrs["transducer_offset_starboard_m"] == TRUE[0]
    assert truth.attrs["transducer_offset_forward_m"] == TRUE[1]


def test_recovers_the_offset_within_3_se(offset_sim, joint_fit):
    """(8, −35) m with >= 40 turns: within 3 SE of the truth and SE <= 2 m (the joint fit)."""
    ds, truth, hc = offset_sim
    r = joint_fit
    assert isinstance(r, TransducerOffset) and r.method == "joint"
    assert r.n_turns >= 40
    assert r.starboard_se_m <= 2.0 and r.forward_se_m <= 2.0
    assert abs(r.starboard_m - truth.attrs["transducer_offset_starboard_m"]) < 3 * r.starboard_se_m
    assert abs(r.forward_m - truth.attrs["transducer_offset_forward_m"]) < 3 * r.forward_se_m
    assert r.strength == "significant" and r.significant and r.p_value < 1e-6
    assert abs(r.z_forward) > 10
    # the joint fit also gives the water-track calibration: A and phi close to the truth
    assert r.amplitude == pytest.approx(truth.attrs["amplitude"], abs=0.005)
    assert r.phase_deg == pytest.approx(truth.attrs["phase_deg"], abs=0.2)
    text = r.summary()
    assert "xducer_dx = " in text and "starboard" in text
    ds_out = r.to_xarray()
    assert ds_out.attrs["starboard_m"] == r.starboard_m
    assert ds_out["residual_u"].attrs["units"] == "m s-1"


def test_codas_regression_option(offset_sim, joint_fit):
    """The CODAS regression (A·e^{iφ} fixed at 1, ndiff 2) also works, less precisely."""
    ds, truth, hc = offset_sim
    r = transducer_offset(ds, heading_correction=hc, method="codas", ndiff=2)
    joint = joint_fit
    assert np.isfinite(r.starboard_m) and r.amplitude == 1.0
    assert abs(r.forward_m - TRUE[1]) < 4 * r.forward_se_m
    assert r.forward_se_m > joint.forward_se_m


def test_no_turns_is_weak_and_nan():
    """Straight legs, no slews on station: 'weak' signal and NaN, with a warning."""
    ds, _ = adcpkit.simulate.cruise("modern", seed=2, duration_days=1.0, turn_probability=0.0,
                                    station_heading_slew_deg=0.0, course_spread_deg=0.0, course_deg=45.0,
                                    bt_course_change_deg=0.0, lever_arm_m=TRUE)
    with pytest.warns(CalibrationQualityWarning, match="weak signal"):
        r = transducer_offset(ds)
    assert r.strength == "weak" and r.n_turns == 0
    assert np.isnan(r.starboard_m) and np.isnan(r.forward_m) and not r.usable


def test_apply_moves_the_fixes_and_back(short_sim):
    """Applying (dx, dy) then (−dx, −dy) restores the positions; the offsets accumulate in attrs;
    the input is untouched."""
    ds, _ = short_sim
    hc = None
    lon0 = ds["fix_lon"].values.copy()
    moved = apply_transducer_offset(ds, 8.0, -35.0, heading_correction=hc)
    assert moved.attrs["transducer_offset_forward_m"] == -35.0
    assert np.array_equal(ds["fix_lon"].values, lon0)
    back = apply_transducer_offset(moved, -8.0, 35.0, heading_correction=hc)
    np.testing.assert_allclose(back["fix_lat"].values, ds["fix_lat"].values, atol=1e-11)
    np.testing.assert_allclose(back["lon"].values, ds["lon"].values, atol=1e-11)
    assert back.attrs["transducer_offset_starboard_m"] == 0.0
    # heading north: the forward offset moves the position north by 35 m
    h = heading_at(ds, ds["time"].values, heading_correction=hc)
    k = int(np.argmin(np.abs(((h + 180) % 360) - 180)))
    dlat_m = (moved["lat"].values[k] - ds["lat"].values[k]) * 111_000
    assert dlat_m == pytest.approx(-35.0 * np.cos(np.deg2rad(h[k])), abs=1.0)
    with pytest.raises(ValueError, match="finite"):
        apply_transducer_offset(ds, float("nan"), 1.0)


def test_turn_point_bias_of_a_30_m_offset_goes_away():
    """A 30-m forward offset biases the water-track points whose before/after sets hold heading
    changes (slow turns, slews on station); translated fixes remove it.

    Paired comparison on one seed: the same cruise simulated with the offset and without it has
    the same noise, so the per-event phase differences isolate the lever effect. Before: the
    turn points' φ differ from the no-offset cruise by up to ~0.1°; after applying the offset,
    by less than 0.01° (what is left is the heading interpolation inside the 1-s fix stream).
    """
    kw = dict(duration_days=3.0, turn_probability=1.0, turn_rate_deg_s=0.1)
    d0, _ = adcpkit.simulate.cruise("modern", seed=3, **kw)
    d1, _ = adcpkit.simulate.cruise("modern", seed=3, lever_arm_m=(0.0, 30.0), **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        hc = heading_correction(d1)
    fixed = apply_transducer_offset(d1, 0.0, 30.0, heading_correction=hc)

    def events(c):
        return watertrack_events(average_ensembles(rotate(c, dh=hc), 300))

    e0, e1, e2 = events(d0), events(d1), events(fixed)
    assert np.array_equal(e0["i_start"].values, e1["i_start"].values)
    assert np.array_equal(e0["i_start"].values, e2["i_start"].values)
    turn = np.abs(e0["updn"].values) == 2
    assert turn.sum() >= 3
    before = e1["ph"].values - e0["ph"].values
    after = e2["ph"].values - e0["ph"].values
    assert np.max(np.abs(before[turn])) > 0.05
    assert np.max(np.abs(after[turn])) < 0.01
    assert np.max(np.abs(after)) < 0.01 < np.max(np.abs(before[~turn]))


def test_calibrate_applies_and_records_the_offset(offset_sim, short_sim):
    """calibrate(transducer_offset=...) translates the fixes and records the offset used."""
    ds, truth, _ = offset_sim
    short, _ = short_sim
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        given = adcpkit.calibrate(short, transducer_offset=TRUE)
        est = adcpkit.calibrate(ds, transducer_offset="estimate")
    assert given.transducer_offset == {"source": "given", "starboard_m": 8.0, "forward_m": -35.0}
    assert given.rotated.attrs["transducer_offset_forward_m"] == -35.0
    assert est.transducer_offset["source"] == "estimated" and est.transducer_offset["applied"]
    assert abs(est.transducer_offset["forward_m"] - TRUE[1]) < 3 * est.transducer_offset["forward_se_m"]
    assert "transducer offset applied (estimated)" in est.summary()
    assert est.to_xarray().attrs["transducer_offset_source"] == "estimated"
    assert abs(est.phase_deg - truth.attrs["phase_deg"]) < 3 * est.phase_se_deg + 0.05
    from adcpkit.stages.history import summary_from_result

    s = summary_from_result(given, short)
    assert (s["acquisition"]["xducer_dx"], s["acquisition"]["xducer_dy"]) == (8.0, -35.0)
    assert s["transducer_offset"]["source"] == "given"
    with pytest.raises(ValueError, match="transducer_offset"):
        adcpkit.calibrate(short, transducer_offset="guess")


def test_figure(joint_fit):
    from adcpkit.report import figures

    fig = figures.transducer_offset_figure(joint_fit)
    ax, zoom = fig.axes
    assert ax.get_xlabel() == "starboard [m]" and ax.get_ylabel() == "forward [m]"
    assert len(ax.lines) == 2 and len(zoom.lines) == 3  # antenna, estimate; estimate, two ellipses
    lo, hi = zoom.get_xlim()
    assert lo < joint_fit.starboard_m < hi and hi - lo == pytest.approx(6 * max(joint_fit.starboard_se_m,
                                                                                 joint_fit.forward_se_m))


def test_stage_apply_transducer_offset(tmp_path):
    """The run-folder stage rewrites cruise.nc and cruise_corrected.nc with translated fixes."""
    from adcpkit.chain import workbench

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        first = workbench.stage_load_and_heading("sample:modern", tmp_path)
        out = workbench.stage_apply_transducer_offset(tmp_path, (8.0, -35.0))
    run = out.run
    moved = run.open_dataset("cruise", cruise=True)
    corr = run.open_dataset("cruise_corrected", cruise=True)
    assert moved.attrs["transducer_offset_forward_m"] == -35.0
    assert corr.attrs["transducer_offset_starboard_m"] == 8.0
    d = np.hypot((moved["lat"].values - first["cruise"]["lat"].values) * 111e3,
                 (moved["lon"].values - first["cruise"]["lon"].values) * 111e3 * np.cos(np.deg2rad(moved["lat"].values)))
    assert np.nanmedian(d) == pytest.approx(np.hypot(8.0, 35.0), rel=0.02)
    assert run.load_json("transducer_offset")["source"] == "given"
    with pytest.raises(ValueError, match="estimate"):
        workbench.stage_apply_transducer_offset(tmp_path, "guess")


def test_offset_significance_is_the_joint_wald_test():
    """χ² = r·C⁻¹·r on 2 dof, p = exp(−χ²/2): checked against the two-variable formula with
    correlation, and the issue's case (1.5 ± 1.6, 2.6 ± 1.4 m) is not significant."""
    from adcpkit.stages.offset import offset_significance

    chi2, p = offset_significance(1.5, 2.6, 1.6, 1.4, 0.0)
    assert chi2 == pytest.approx((1.5 / 1.6) ** 2 + (2.6 / 1.4) ** 2) and p == pytest.approx(np.exp(-chi2 / 2))
    assert p > 0.05
    rho = 0.6
    z1, z2 = 1.5 / 1.6, 2.6 / 1.4
    chi2, _ = offset_significance(1.5, 2.6, 1.6, 1.4, rho)
    assert chi2 == pytest.approx((z1 ** 2 - 2 * rho * z1 * z2 + z2 ** 2) / (1 - rho ** 2))
    assert np.isnan(offset_significance(np.nan, 1.0, 1.0, 1.0, 0.0)[0])
    assert np.isnan(offset_significance(1.0, 1.0, 0.0, 1.0, 0.0)[1])


def test_no_offset_is_not_significant_and_stays_out(short_sim):
    """A cruise simulated without an offset (the modern preset's default, lever arm 0; 1 day):
    the estimate is a number with SEs but "not significant"; calibrate(transducer_offset=
    "estimate") does not apply it, and its acquisition numbers hold no offset.

    The joint test's false-alarm rate is alpha = 0.01 if the SEs are honest (conservative SEs
    make it lower; ``benchmarks/mc_offset_significance.py`` measures it), so this seed fails
    by chance with probability about 0.01.
    """
    ds, _ = adcpkit.simulate.cruise("modern", seed=5, duration_days=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        hc = heading_correction(ds)
        r = transducer_offset(ds, heading_correction=hc)
        res = adcpkit.calibrate(ds, transducer_offset="estimate")
    assert r.usable and r.strength == "not significant" and not r.significant and r.p_value >= r.alpha
    assert "not significant (no evidence of an offset)" in r.summary()
    assert r.scalars()["significant"] is False and r.to_xarray().attrs["significant"] == 0
    rec = res.transducer_offset
    assert rec["applied"] is False and rec["strength"] == "not significant"
    assert any("not applied: not significant" in n for n in res.notes)
    from adcpkit.stages.history import summary_from_result

    acq = summary_from_result(res, ds)["acquisition"]
    assert "xducer_dx" not in acq and "keep the current setting" in acq["text"]


def test_calibrate_does_not_apply_a_weak_estimate():
    """No turns: calibrate(transducer_offset="estimate") leaves the fixes alone and says why."""
    ds, _ = adcpkit.simulate.cruise("modern", seed=2, duration_days=1.0, turn_probability=0.0,
                                    station_heading_slew_deg=0.0, course_spread_deg=0.0, course_deg=45.0,
                                    bt_course_change_deg=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        res = adcpkit.calibrate(ds, transducer_offset="estimate")
    assert res.transducer_offset["applied"] is False and res.transducer_offset["strength"] == "weak"
    assert any("not applied: weak signal" in n for n in res.notes)
    assert "transducer_offset_starboard_m" not in res.rotated.attrs
    assert "NOT applied" in res.summary()
