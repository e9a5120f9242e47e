"""Combination of BT and WT phases: the [P10] closed forms (method notes §6.1, §6.2, §10.3)."""

import numpy as np
import pytest

from adcpkit.exceptions import InsufficientDataError
from adcpkit.stages.combine import PhaseEstimate, acquisition_settings, combine_phases


def test_p10_plain_mean():
    """[P10]: phi = (2.463 + 2.504)/2 = 2.4835 (BT segment 4 Ashtech part and WT no-gap mean)."""
    c = combine_phases([("BT 4 Ashtech", 2.463, 0.078), ("WT no gaps", 2.504, 0.048)])
    assert c.plain_mean_deg == pytest.approx(2.4835, abs=1e-12)


def test_p10_inverse_variance():
    """WT 2.504 +/- 0.048, BT 2.463 +/- sqrt(0.078^2 + 0.1^2): 2.499 +/- 0.045, chi2 0.09 on 1
    dof (consistent)."""
    c = combine_phases([PhaseEstimate("WT", 2.504, 0.048), PhaseEstimate("BT", 2.463, 0.078, 0.1)])
    assert c.phase_deg == pytest.approx(2.499, abs=5e-4)
    assert c.phase_se_deg == pytest.approx(0.045, abs=5e-4)
    assert c.chi2 == pytest.approx(0.09, abs=0.005)
    assert c.dof == 1 and c.consistent
    assert sum(c.weights) == pytest.approx(1.0)
    ds = c.to_xarray()
    assert ds.attrs["phase_deg"] == c.phase_deg and ds["phase"].attrs["units"] == "degree"
    assert "consistent" in c.summary()


def test_inconsistent_flagged():
    c = combine_phases([("a", 2.0, 0.05), ("b", 3.0, 0.05)])
    assert not c.consistent and c.p_value < 0.01
    assert "INCONSISTENT" in c.summary()


def test_single_and_empty():
    c = combine_phases([("WT", 1.0, 0.1)])
    assert c.phase_deg == 1.0 and c.consistent and np.isnan(c.p_value)
    with pytest.raises(InsufficientDataError):
        combine_phases([("WT", np.nan, 0.1)])
    # a zero SE (zero scatter) is a legitimate limit: the estimate is exact (issue 13 part 4)
    c = combine_phases([("WT", 1.0, 0.0), ("BT", 1.2, 0.1)])
    assert c.phase_deg == 1.0 and c.phase_se_deg == 0.0 and c.exact_labels == ("WT",)
    assert c.chi2 == pytest.approx(4.0) and c.consistent
    with pytest.raises(ValueError, match="negative"):
        combine_phases([("WT", 1.0, -0.1)])


def test_acquisition_settings():
    """UH practice: new transducer angle = old - phase (clockwise convention), e.g.
    xxx - (-3.0); new scale = old x A."""
    s = acquisition_settings(-3.0, 1.008, transducer_angle_deg=45.0)
    assert s["transducer_angle_deg"] == pytest.approx(48.0)
    assert s["scale"] == pytest.approx(1.008)
    s = acquisition_settings(2.484, 0.9922)
    assert s["transducer_angle_change_deg"] == pytest.approx(-2.484)


def test_note_says_what_was_compared():
    """With only bottom-track segments the note says the segments disagree (issue 8); with both
    kinds it says BT and WT are inconsistent; the chi-square and labels are in the text."""
    import warnings

    from adcpkit.chain.calibration import final_values
    from adcpkit.exceptions import CalibrationQualityWarning
    from adcpkit.stages.combine import inconsistency_note
    bt = [{"label": f"segment {k}", "segment": k, "kind": "segment", "heading_source": "attitude",
           "phase_deg": ph, "phase_se_deg": 0.02, "amplitude": 1.0, "amplitude_se": 0.001,
           "start_dday": float(k)} for k, ph in ((1, 1.0), (2, 2.0))]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always", CalibrationQualityWarning)
        fv = final_values(None, bt, amplitude_from="bottomtrack")
    note = [n for n in fv.notes if "disagree" in n]
    assert note and note[0].startswith("the bottom-track segments disagree (χ² ")
    assert "compared: BT segment 1, BT segment 2" in note[0] and "water-track" not in note[0]
    assert any("disagree" in str(w.message) for w in rec)
    both = combine_phases([("WT all", 2.0, 0.01), ("BT segment 1", 3.0, 0.01)])
    assert inconsistency_note(both).startswith("bottom-track and water-track phases are inconsistent (χ² ")


def test_estimate_without_se_is_left_out_with_a_note_and_a_warning():
    """An estimate whose SE was withheld (NaN: e.g. a water-track mean of < 5 points) cannot
    be weighted: it is left out, and the combination names it and why (``left_out``,
    ``summary()``, ``to_xarray()``) and warns; with nothing left the error names it."""
    from adcpkit.exceptions import CalibrationQualityWarning

    with pytest.warns(CalibrationQualityWarning, match="left out 'WT no attitude gaps'"):
        c = combine_phases([("WT no attitude gaps", 2.9, np.nan), ("BT segment 1", 2.5, 0.05, 0.1)])
    assert c.phase_deg == 2.5 and len(c.estimates) == 1
    assert len(c.left_out) == 1 and c.left_out[0].startswith("'WT no attitude gaps' (2.900 deg): no standard error")
    assert "left out: 'WT no attitude gaps'" in c.summary()
    assert "WT no attitude gaps" in c.to_xarray().attrs["left_out"]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet = combine_phases([("WT", 2.9, np.nan), ("BT", 2.5, 0.05)], warn=False)
    assert quiet.left_out
    with pytest.raises(InsufficientDataError, match="left out 'WT' .*no standard error"):
        combine_phases([("WT", 2.9, np.nan)], warn=False)


def test_combine_amplitudes_inverse_variance_exact_and_left_out():
    """Inverse-variance mean of amplitudes: (1.002, 0.001) and (1.004, 0.002) give weights
    0.8/0.2, 1.0024 ± 0.000894; a NaN-SE fit is left out with a note; zero SEs are exact."""
    from adcpkit.exceptions import CalibrationQualityWarning
    from adcpkit.stages.combine import combine_amplitudes

    with pytest.warns(CalibrationQualityWarning, match="amplitude combination: left out 'BT 3'"):
        c = combine_amplitudes([("BT 1", 1.002, 0.001), ("BT 2", 1.004, 0.002), ("BT 3", 1.01, np.nan)])
    assert c.amplitude == pytest.approx(1.0024) and c.amplitude_se == pytest.approx(1 / np.sqrt(1e6 + 2.5e5))
    assert c.weights == pytest.approx((0.8, 0.2)) and c.labels == ("BT 1", "BT 2")
    assert "left out: 'BT 3'" in c.summary() and "BT 3" in c.to_xarray().attrs["left_out"]
    e = combine_amplitudes([("a", 1.0, 0.0), ("b", 1.1, 0.01)], warn=False)
    assert e.amplitude == 1.0 and e.amplitude_se == 0.0 and e.exact_labels == ("a",)
    with pytest.raises(InsufficientDataError, match="left out 'a'"):
        combine_amplitudes([("a", 1.0, np.nan)], warn=False)


def test_final_values_say_what_was_left_out():
    """calibration.final_values: a water-track record without an SE (3 points) is left out of
    the phase, with the water track's own note and a CalibrationQualityWarning; a bottom-track
    fit without an amplitude SE is left out of the amplitude, said in the notes."""
    import warnings

    from adcpkit.chain.calibration import final_values
    from adcpkit.exceptions import CalibrationQualityWarning

    wt = {"selection": "all points", "amplitude": 1.0, "amplitude_se": np.nan, "phase_deg": 2.9,
          "phase_se_deg": np.nan, "n_used": 3, "n_total": 3,
          "notes": ["only 3 edited point(s): no standard errors (...)"]}
    bt = [{"label": f"segment {k}", "segment": k, "kind": "segment", "heading_source": "attitude",
           "phase_deg": 2.5, "phase_se_deg": 0.05, "amplitude": a, "amplitude_se": se,
           "start_dday": float(k)} for k, a, se in ((1, 1.002, 0.001), (2, 1.01, np.nan))]
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always", CalibrationQualityWarning)
        fv = final_values(wt, bt, amplitude_from="bottomtrack")
    assert fv.phase_deg == pytest.approx(2.5) and "WT all points" not in [e.label for e in fv.combination.estimates]
    assert any(n.startswith("water track all points: only 3 edited point(s)") for n in fv.notes)
    assert any(n.startswith("left out of the phase combination: 'WT all points' (2.900 deg): no standard error")
               for n in fv.notes)
    assert any(n.startswith("left out of the amplitude combination: 'BT segment 2'") for n in fv.notes)
    assert fv.amplitude == pytest.approx(1.002)
    messages = [str(w.message) for w in rec]
    assert any("left out of the phase combination" in m for m in messages)
