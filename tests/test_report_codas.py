"""CODAS-format text rendered from the results (adcpkit.report.codas).

Each function is checked twice: byte for byte against the result method it replaces (on the
p10 and modern samples; these comparisons go when the methods do), and on its own (line
formats, counts, values of the sample)."""

from __future__ import annotations

import io
import warnings

import numpy as np
import pytest

import adcpkit
from adcpkit.report.codas import (
    CAL_FORMAT,
    adcpcal_text,
    ang_text,
    btcal_edited_text,
    btcaluv_text,
    cal_text,
    ens_hcorr_text,
    wtcal_edited_text,
)
from adcpkit.stages.watertrack import WTPLOT_DTYPE, events_from_cal

STAMP = "Mon Jan  1 00:00:00 2024"


@pytest.fixture(scope="module", params=["p10", "modern"])
def result(request):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return request.param, adcpkit.calibrate(adcpkit.open_sample(request.param))


@pytest.fixture(scope="module")
def p10():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return adcpkit.calibrate(adcpkit.open_sample("p10"))


# --------------------------------------------------------------------------------------------
# the formats on their own
# --------------------------------------------------------------------------------------------

def test_ens_hcorr_and_ang_formats(result):
    name, r = result
    hc = r.heading
    lines = ens_hcorr_text(hc).splitlines()
    assert lines[0] == "# adcpkit heading correction: dh = gyro - accurate heading (degrees)"
    assert lines[1] == f"# yearbase {hc.yearbase}; input stream; qc {hc.qc}; model {hc.model.name}"
    assert lines[3] == "# dday mean_hdg last_hdg mean_dh std_dh num badflag source"
    body = lines[4:]
    assert len(body) == hc.dh.size
    cols = np.loadtxt(io.StringIO("\n".join(body)))
    np.testing.assert_allclose(cols[:, 0], hc.dh["dday"].values, atol=5e-8)
    np.testing.assert_allclose(cols[:, 3], hc.dh.values, atol=0.005)
    np.testing.assert_array_equal(cols[:, 5], hc.n_samples.values)
    np.testing.assert_array_equal(cols[:, 6], hc.source.values != 0)  # badflag
    np.testing.assert_array_equal(cols[:, 7], hc.source.values)
    if name == "modern":  # the first ensemble of the modern sample: 300 attitude samples
        assert body[0] == "150.0034722    14.79    14.85   1.38  0.03    300     0  0"
    ang = ang_text(hc).splitlines()
    assert len(ang) == hc.dh.size
    d0, h0 = hc.dh["dday"].values[0], hc.dh.values[0]
    assert ang[0] == "%11.7f %7.2f" % (d0, h0)


def test_btcaluv_block(p10):
    bt = p10.bottomtrack
    b = bt.btplot
    block = btcaluv_text(bt, asctime=STAMP)
    lines = block.split("\n")
    assert len(lines) == 15 and block.endswith("\n\n")
    assert lines[0] == "ADCP bottomtrack calibration" and lines[1] == ""
    assert lines[2] == "Time range 284.56 to 312.31"
    assert lines[3] == f"   Calculation done at {STAMP}"
    assert lines[5] == "    min_depth:  20   max_depth: 800"
    assert lines[8] == f"unedited: {b.n_unedited} points"
    assert lines[9] == f"edited:   {b.n_edited} points, 2.0 min speed, 2.5 max dev"
    assert lines[11] == "amplitude  %7.4f  %7.4f  %7.4f" % (b.amplitude_median, b.amplitude_mean, b.amplitude_std)
    assert (b.n_unedited, b.n_edited) == (302, 273)
    with pytest.raises(ValueError, match="segment 99"):
        btcaluv_text(bt, segment=99)
    with pytest.raises(ValueError, match="BottomTrackResult"):
        btcaluv_text(b, segment=1)


def test_btcal_edited_lines(p10):
    bt = p10.bottomtrack
    b = bt.fits[4].btplot
    lines = btcal_edited_text(bt, segment=4).splitlines()
    assert lines[0] == "#decimal_day   amplitude     phase"
    assert len(lines) == 1 + b.n_unedited
    assert sum("nan" in ln for ln in lines[1:]) == b.n_unedited - b.n_edited
    ok = np.flatnonzero(b.edited)[0]
    assert lines[1 + ok] == "%10.4f  %10.3f   %10.3f" % (b.dayuv[ok], b.amplitude[ok], b.phase_deg[ok])


def test_cal_text_reads_back(p10):
    wt = p10.watertrack
    text = cal_text(wt)
    lines = text.splitlines()
    assert lines[:2] == ["# adcpkit water-track calibration points (timslip .cal columns)",
                         "# updn t nabs nfix du dv var mvar dt amp ph"]
    assert len(lines) == 2 + wt.n_total == 2 + 251
    assert lines[2] == " -1   284.638889   9   9    0.264   -6.052   0.026399   0.021924   -14.3   0.98285    1.7756"
    rec = np.loadtxt(io.StringIO(text), dtype=WTPLOT_DTYPE, comments="#")
    np.testing.assert_allclose(rec["amp"], wt.events["amp"].values, atol=5e-6)
    back = events_from_cal(text)
    np.testing.assert_array_equal(back["updn"].values, wt.events["updn"].values)
    assert CAL_FORMAT.count("%") == 11


def test_adcpcal_block(result):
    name, r = result
    wt = r.watertrack
    lines = adcpcal_text(wt, when=STAMP).split("\n")
    assert len(lines) == 21 and lines[-1] == "" and lines[-2] == ""  # 20 lines, the last empty
    assert lines[0] == " ADCP watertrack calibration" and lines[1] == "##"
    assert lines[3] == f"   Calculation done at {STAMP}"
    assert lines[8] == "Number of edited points: %3.0f out of %3.0f" % (wt.n_used, wt.n_total)
    assert lines[12].startswith("amplitude ") and lines[13].startswith("phase ")
    mean_a, mean_p = float(lines[12].split()[2]), float(lines[13].split()[2])
    assert mean_a == pytest.approx(wt.amplitude, abs=5e-5)
    assert mean_p == pytest.approx(wt.phase_deg, abs=5e-5)
    if name == "p10":
        assert lines[8] == "Number of edited points: 242 out of 251"
        assert lines[13] == "phase       2.5350   2.4967   0.6798"


def test_wtcal_edited_kept_points_and_schuler_header(p10):
    wt, wtu = p10.watertrack, p10.watertrack_unrotated
    lines = wtcal_edited_text(wt).splitlines()
    assert lines[0] == "#decimal_day   amplitude     phase   (points kept by the editing)"
    assert len(lines) == 1 + wt.n_used
    kept = wt.edited
    assert lines[1] == "%10.4f  %10.3f   %10.3f" % (kept["t"].values[0], kept["amp"].values[0], kept["ph"].values[0])
    # the gyro-only (unrotated) p10 result: the phases are Schuler-corrected, and the header says so
    assert wtu.schuler_corrected
    u = wtcal_edited_text(wtu).splitlines()
    assert u[0].endswith("(points kept by the editing; phase Schuler-corrected)")
    ph = np.array([float(ln.split()[2]) for ln in u[1:]])
    np.testing.assert_allclose(ph, wtu.phases_used(wtu.edited), atol=5e-4)
