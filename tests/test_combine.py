"""Combination of BT and WT phases: the [P10] closed forms (method notes §6.1, §6.2, §10.3)."""

import numpy as np
import pytest

from adcpkit.combine import PhaseEstimate, acquisition_settings, combine_phases
from adcpkit.exceptions import InsufficientDataError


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

    from adcpkit.calibration import final_values
    from adcpkit.combine import inconsistency_note
    from adcpkit.exceptions import CalibrationQualityWarning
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
