"""Bottom-track calibration (method notes §4, §8.2-8.3, §10.2-10.3; pitfalls 1, 2, 4, 13, 19).

Tolerances are k = 3 standard errors (§10.3 item 2) with the SE stated in each docstring; the
simulator tests use a perfect heading correction (truth dh), so the heading term of §10.2 is
zero and only GPS and BT noise remain.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from _benchmarks import load_benchmark

import adcpkit
from adcpkit.core.geodesy import lonlat_from_path_metres
from adcpkit.core.navigation import lonlat_from_local_metres
from adcpkit.core.rotation import rotate
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError, MissingVariableError
from adcpkit.report.codas import btcal_edited_text, btcaluv_text
from adcpkit.report.tables import table3, table3_latex, table3_markdown
from adcpkit.stages.bottomtrack import (
    BT_DEPTH_RANGE,
    BottomTrackResult,
    bottomtrack_calibration,
    bt_depth_range,
    bt_segments,
    fit_btplot,
    fit_displacement,
)

P10_STARTS = (284.556308, 284.865752, 312.11056, 312.196563)  # [P10] Table 3
P10_COUNTS = (21, 48, 71, 163)
ONE_MINUTE_DAYS = 1 / 1440


# ---------------------------------------------------------------------------- synthetic cruises

def _synthetic(*, A=0.99, phi_deg=2.0, sigma_m=10.0, n=120, seed=1, ens_s=60.0, sign=1.0,
               speed=6.0, lat0=10.0, lon0=150.0, instrument="nb150", depth=200.0,
               outliers=()):
    """A cruise where nav = A e^{i phi} BT + white position noise (method notes §10.3 item 6).

    The true ship velocity turns from course 30 to 80 degrees at `speed` m/s; the measured BT is
    ``U_true / z`` (times `sign`); fixes at the ensemble ends (and the first start) carry white
    noise of `sigma_m` per component; `outliers` adds (index, metres) east offsets. Positions are
    converted to lon/lat with the metric at their own mean latitude (the fit's metric).
    """
    rng = np.random.default_rng(seed)
    z = A * np.exp(1j * np.deg2rad(phi_deg))
    course = np.deg2rad(np.linspace(30.0, 80.0, n))
    U = speed * (np.sin(course) + 1j * np.cos(course))
    X = sign * U / z
    P = np.concatenate([[0.0], np.cumsum(U * ens_s)])
    P = P + sigma_m * (rng.standard_normal(n + 1) + 1j * rng.standard_normal(n + 1))
    for i, off in outliers:
        P[i] += off
    lat_ref = lat0
    for _ in range(4):
        lon, lat = lonlat_from_local_metres(P.real, P.imag, lon0, lat0, lat_ref)
        lat_ref = float(np.mean(lat))
    t0 = np.datetime64("2020-03-01T00:00:00", "ns")
    edges = t0 + (np.arange(n + 1) * ens_s * 1e9).astype("int64").astype("timedelta64[ns]")
    ds = xr.Dataset(
        {
            "time_start": ("time", edges[:-1]),
            "bt_u": ("time", X.real), "bt_v": ("time", X.imag),
            "bt_depth": ("time", np.full(n, depth)),
            "lon": ("time", lon[1:]), "lat": ("time", lat[1:]),
            "lon_start": ("time", lon[:-1]), "lat_start": ("time", lat[:-1]),
        },
        coords={"time": edges[1:]},
        attrs={"yearbase": 2020, "instrument": instrument, "cruise_id": "synth"},
    )
    return ds


def _white_se_phase_deg(sigma_m, n, ens_s, speed):
    """Eq. (4.6) for a straight run, degrees: (s/L) sqrt(12/M)."""
    L = speed * n * ens_s
    return np.rad2deg(sigma_m / L * np.sqrt(12 / (n + 1)))


# ---------------------------------------------------------------------------- p10 sample

@pytest.fixture(scope="module")
def p10():
    """The p10 sample (seed 0) rotated with the true dh (a perfect heading correction), with
    source flags built from the truth: 2 (model) before dday 285, 0 (attitude) where
    ``heading_attitude`` is finite, 2 elsewhere."""
    ds = adcpkit.open_sample("p10")
    truth = adcpkit.open_sample("p10", truth=True)
    rot = rotate(ds, dh=truth["dh"])
    flags = np.where(np.isfinite(ds["heading_attitude"].values), 0, 2).astype(np.int8)
    flags[ds["dday"].values < 285.0] = 2
    rot["heading_correction_source"] = ("time", flags)
    return ds, truth, rot, bottomtrack_calibration(rot)


def test_synthetic_recovers_amplitude_and_phase():
    """nav = 0.99 e^{+2 deg i} BT + 10 m white noise, 121 fixes over a 43-km turning run:
    SE(phi) = s/(A sqrt(S_DD)) ~ 0.004 deg by (4.5), ~(4.6) within a factor 1.5 (the track is
    curved). Phase positive CCW (pitfall 1), amplitude multiplies (pitfall 2): the estimate is
    3 SE from 0.99 and thousands of SE from 1/0.99."""
    fit = fit_displacement(_synthetic(A=0.99, phi_deg=2.0))
    assert fit.method == "displacement" and fit.n_used == fit.n_total == 121
    se_46 = _white_se_phase_deg(10.0, 120, 60.0, 6.0)
    assert 0.67 < fit.phase_se_deg_white / se_46 < 1.5
    assert abs(fit.phase_deg - 2.0) < 3 * fit.phase_se_deg_white
    assert abs(fit.amplitude - 0.99) < 3 * fit.amplitude_se_white
    assert abs(fit.amplitude - 1 / 0.99) > 100 * fit.amplitude_se_white
    assert fit.phase_deg > 0
    # residual: 2-D rms of white 10-m noise is 10 sqrt(2) (4 of 242 dof used)
    assert 10 * np.sqrt(2) * 0.8 < fit.rms_2d_m < 10 * np.sqrt(2) * 1.2
    # s is the noise level with the smooth heading drift (HEADING_DRIFT_TERMS) projected out:
    # on white noise that removes ~2 of 242 degrees of freedom' worth, so within a few % of
    # the raw per-component residual
    raw_s = fit.rms_2d_m * np.sqrt(2 * 121 / (2 * 121 - 4)) / np.sqrt(2)
    assert 0.95 * raw_s < fit.s <= raw_s * np.sqrt((2 * 121 - 4) / (2 * 121 - 6))
    assert fit.residuals.sizes["fix_time"] == 121 and bool(fit.residuals["used"].all())
    assert fit.z == pytest.approx(fit.amplitude * np.exp(1j * np.deg2rad(fit.phase_deg)))


def test_synthetic_negative_phase_and_velocity_form():
    """phi = -1.5 deg gives -1.5 (sign); the velocity form (4.1) estimates the same z. Its white
    SE (4.2) ignores the shared end points of adjacent fix velocities and is conservative here
    (white position noise telescopes, §4.2 caveat), so 3 of its SEs bound the error."""
    ds = _synthetic(A=1.004, phi_deg=-1.5, seed=2)
    disp = fit_displacement(ds)
    vel = fit_displacement(ds, method="velocity")
    assert abs(disp.phase_deg + 1.5) < 3 * disp.phase_se_deg_white
    assert abs(vel.phase_deg + 1.5) < 3 * vel.phase_se_deg_white
    assert abs(vel.amplitude - 1.004) < 3 * vel.amplitude_se_white
    assert vel.n_total == 120 and vel.method == "velocity"
    assert vel.rho < -0.3  # adjacent fix velocities share a fix: rho ~ -1/2


def test_reversed_bt_sign_is_flagged():
    """BT reported as the bottom's velocity relative to the ship (RDI sign) gives phi near
    -180 + 2 deg: the fit warns (pitfall 4) instead of returning it silently."""
    with pytest.warns(CalibrationQualityWarning, match="sign"):
        fit = fit_displacement(_synthetic(phi_deg=2.0, sign=-1.0))
    assert abs(((fit.phase_deg - (2.0 - 180.0)) + 180) % 360 - 180) < 3 * fit.phase_se_deg_white


def test_white_noise_se_is_honest_on_synthetic():
    """Over 40 seeds of white position noise, z = (phi - truth)/SE_white has std 1 (sampling
    sd of a 40-sample std ~ 1/sqrt(80) = 0.11: band ±3 of that) and mean 0 (sd 0.16: band
    0.5); the AR(1) factor stays near 1 for white noise (rho floored at 0)."""
    z_w, infl = [], []
    for seed in range(40):
        fit = fit_displacement(_synthetic(seed=100 + seed, n=60))
        z_w.append((fit.phase_deg - 2.0) / fit.phase_se_deg_white)
        infl.append(fit.ar1_inflation)
    z_w = np.array(z_w)
    assert abs(z_w.mean()) < 0.5
    assert 0.67 < z_w.std(ddof=1) < 1.33
    assert 1.0 <= np.median(infl) < 1.25


def test_bootstrap_se_and_rejection():
    """The block bootstrap (white noise: block length 1) reproduces the white SE within ±30 %
    (500 draws: sd of the SE ~3 %, plus the sd of the s estimate); three 400-m fix outliers
    (28 sigma of the 2-D rms) are rejected by the 2.5-sigma iteration and the estimate returns
    to within 3 SE of truth."""
    ds = _synthetic(seed=5)
    w = fit_displacement(ds, se="white")
    b = fit_displacement(ds, se="bootstrap", random_state=1)
    assert b.se_method == "bootstrap" and w.se_method == "white"
    assert 0.7 < b.phase_se_deg / w.phase_se_deg < 1.3
    assert 0.7 < b.amplitude_se / w.amplitude_se < 1.3
    bad = _synthetic(seed=5, outliers=((10, 400.0), (50, -400.0), (90, 400.0)))
    raw = fit_displacement(bad)
    cleaned = fit_displacement(bad, reject_sigma=2.5)
    assert raw.rms_2d_m > 3 * w.rms_2d_m
    assert cleaned.n_used == 118 and cleaned.n_total == 121
    assert not cleaned.residuals["used"].values[[10, 50, 90]].any()
    assert abs(cleaned.phase_deg - 2.0) < 3 * cleaned.phase_se_deg_white


# ---------------------------------------------------------------------------- simulator

def test_p10_table3_segments_and_labels(p10):
    """The four [P10] segments at their start times (± 1 min) with 21/48/71/163 ensembles, the
    labels model/model/mix/mix, and the attitude-only sub-periods of the mix segments from
    the end of the forced attitude gaps (312.133, 312.264; [P10]: 38 and 65 ensembles)."""
    _, _, _, res = p10
    assert isinstance(res, BottomTrackResult)
    segs = res.segments
    assert list(segs.index) == [1, 2, 3, 4]
    np.testing.assert_allclose(segs["start_dday"], P10_STARTS, atol=ONE_MINUTE_DAYS)
    assert list(segs["n_ensembles"]) == list(P10_COUNTS)
    t3 = table3(res)
    assert list(t3["segment"]) == [1, 2, 3, 3, 4, 4]
    assert list(t3["heading correction"]) == ["model", "model", "mix", "attitude", "mix", "attitude"]
    assert list(t3["ensemble length"]) == ["5 min", "1 min", "1 min", "1 min", "1 min", "1 min"]
    np.testing.assert_allclose(t3["start dday"].iloc[[3, 5]], [312.133, 312.264], atol=ONE_MINUTE_DAYS)
    assert abs(t3["n ensembles"].iloc[3] - 38) <= 2 and abs(t3["n ensembles"].iloc[5] - 65) <= 2
    assert list(table3(res, attitude_label="Ashtech")["heading correction"])[3] == "Ashtech"


def test_p10_perfect_heading_correction_recovers_truth(p10):
    """Rotated with the true dh, each row recovers phi + beta within 3 SE_eff and A_bt within
    3 SE_eff, SE_eff = the AR(1)-inflated (4.5) (§10.2: 0.02-0.08 deg here; the sub-periods up
    to 0.16 deg). The 2-D rms residual is in the §10.3 item 4 band [30, 70] m (SA GPS, sigma_p =
    30 m per component: 42 m 2-D)."""
    _, truth, _, res = p10
    phi, amp = truth.attrs["phase_deg"], truth.attrs["amplitude_bt"]
    for row in res.fits:
        f = row.fit
        assert abs(f.phase_deg - phi) < 3 * f.phase_se_deg_ar1, (row.segment, row.kind)
        assert abs(f.amplitude - amp) < 3 * f.amplitude_se_ar1, (row.segment, row.kind)
        assert 30.0 <= f.rms_2d_m <= 70.0
        # the default SE is the noise model's: the AR(1) GPS variance plus the BT walk (a
        # short fit with the cruise's pooled GPS correlation time has its exact GPS variance
        # instead, which can be below the asymptotic AR(1) one)
        assert f.se_method.startswith("model") and f.bt_walk_m2_s > 0
        if np.isnan(f.gps_tau_s):
            assert f.phase_se_deg >= f.phase_se_deg_ar1 and f.amplitude_se >= f.amplitude_se_ar1
        else:
            assert 0 < f.phase_se_deg < np.inf and 0 < f.amplitude_se < np.inf
    seg4 = res.fits[4]
    assert seg4.segment == 4 and seg4.kind == "segment"
    assert 0.01 < seg4.fit.phase_se_deg_ar1 < 0.04  # §10.2 worked example: 0.021 deg
    assert seg4.fit.ar1_inflation > 1.8  # 1-min fixes, tau_p = 180 s: rho = 0.72, factor 2.46


def test_p10_unrotated_is_phase_plus_mean_gyro_error(p10):
    """Without heading correction BT recovers phi + mean gyro error over the segment
    (pitfall 13, Table 3 brackets): tolerance 3 SE_eff plus the std of the gyro error within
    the segment (the LS weighting of a time-varying error differs from the plain mean by at
    most about its spread). The rotated-minus-unrotated difference is the mean applied dh."""
    _, truth, _, res = p10
    eps = truth["gyro_error"].values
    dh = truth["dh"].values
    for row in res.fits:
        sl = slice(row.first, row.last + 1)
        u = row.fit_unrotated
        expected = truth.attrs["transducer_phase_deg"] + eps[sl].mean()
        assert abs(u.phase_deg - expected) < 3 * u.phase_se_deg_ar1 + eps[sl].std()
        assert abs((u.phase_deg - row.fit.phase_deg) - dh[sl].mean()) < 0.5 * dh[sl].std() + 0.02
    # amplitude is untouched by heading errors (§10.2): same within 3 SE
    for row in res.fits:
        assert abs(row.fit_unrotated.amplitude - row.fit.amplitude) < 3 * row.fit.amplitude_se_ar1


def test_explicit_unrotated_matches_undo(p10):
    """unrotated= the cruise as recorded gives the same bracketed numbers as undoing the
    recorded heading correction (same BT to rounding)."""
    ds, _, rot, res = p10
    again = bottomtrack_calibration(rot, unrotated=ds, btplot=False)
    for a, b in zip(res.fits, again.fits):
        assert a.fit_unrotated.phase_deg == pytest.approx(b.fit_unrotated.phase_deg, abs=1e-9)
        assert a.fit_unrotated.amplitude == pytest.approx(b.fit_unrotated.amplitude, abs=1e-12)
    assert "given" in again.thresholds["unrotated"]


def test_no_heading_correction_gives_label_none(p10):
    """A cruise with no recorded heading correction: label "none", no sub-periods, bracketed
    values equal to the main ones."""
    ds, _, _, _ = p10
    res = bottomtrack_calibration(ds, btplot=False)
    assert [f.heading_source for f in res.fits] == ["none"] * 4
    for f in res.fits:
        assert f.fit_unrotated.phase_deg == f.fit.phase_deg


def test_rotated_heading_correction_without_flags_is_unknown(p10):
    ds, truth, _, _ = p10
    res = bottomtrack_calibration(rotate(ds, dh=truth["dh"]), btplot=False)
    assert {f.heading_source for f in res.fits} == {"unknown"}


def test_honest_standard_errors_over_seeds():
    """16 seeds of a 2-day p10 cruise with two BT runs after the initial transit (21 x 5 min:
    rho = e^{-300/180} = 0.19; 163 x 1 min: rho = 0.72), perfect heading correction: the phase
    z-scores (phi - (phi+beta))/SE_ar1 of the 32 attitude-corrected runs have |mean| < 0.6 and
    std in [0.6, 1.6] (§10.3 item 3), while the white-noise SE of the 1-min runs is too small
    by ~2.5 (z std > 1.6: pitfall 19, which the AR(1) factor fixes)."""
    z_ar1, z_white_1min, z_ar1_amp = [], [], []
    for seed in range(16):
        ds, truth = adcpkit.simulate.cruise("p10", seed=seed, duration_days=2.0,
                                            bt_runs=((284.6, 21, 300.0), (284.8, 163, 60.0)))
        res = bottomtrack_calibration(rotate(ds, dh=truth["dh"]), btplot=False)
        assert [f.n_ensembles for f in res.fits] == [21, 163]
        for f in res.fits:
            z_ar1.append((f.fit.phase_deg - truth.attrs["phase_deg"]) / f.fit.phase_se_deg_ar1)
            z_ar1_amp.append((f.fit.amplitude - truth.attrs["amplitude_bt"]) / f.fit.amplitude_se_ar1)
            if f.n_ensembles == 163:
                z_white_1min.append((f.fit.phase_deg - truth.attrs["phase_deg"])
                                    / f.fit.phase_se_deg_white)
    z_ar1, z_ar1_amp = np.array(z_ar1), np.array(z_ar1_amp)
    assert abs(z_ar1.mean()) < 0.6 and 0.6 <= z_ar1.std(ddof=1) <= 1.6
    assert abs(z_ar1_amp.mean()) < 0.6 and 0.6 <= z_ar1_amp.std(ddof=1) <= 1.6
    assert np.std(z_white_1min, ddof=1) > 1.6


def test_one_minute_month_segments(p10_one_minute_sim):
    """The whole BT stage on a 30-day cruise of 1-min ensembles (~43,000) finds the P10 Table 3
    segments (the speed budget, < 1 s, is shown by ``python benchmarks/bench_chain.py --stages``)."""
    ds, truth = p10_one_minute_sim
    assert ds.sizes["time"] > 43_000
    res = bottomtrack_calibration(rotate(ds, dh=truth["dh"]))
    assert list(res.segments["n_ensembles"]) == list(P10_COUNTS)


# ---------------------------------------------------------------------------- Btplot and formats

def _btplot_cruise():
    """12 one-minute ensembles, BT 6 m/s east (1.5 m/s in ensemble 6), nav displacement =
    a_k e^{i ph_k} x BT per ensemble with the values of the hand case."""
    a = [np.nan, 1.00, 1.01, 0.99, 1.00, 1.02, 1.00, 0.98, 1.00, 1.01, 0.99, 1.06]
    ph = [0.0, 2.0, 2.5, 1.5, 2.0, 3.0, 2.0, 1.0, 2.0, 2.2, 1.8, 2.0]
    X = np.full(12, 6.0 + 0j)
    X[6] = 1.5
    ratio = np.nan_to_num(np.array(a), nan=1.0) * np.exp(1j * np.deg2rad(ph))
    disp = ratio * X * 60.0
    P = np.concatenate([[0.0], np.cumsum(disp)])
    lon, lat = lonlat_from_local_metres(P.real, P.imag, 150.0, 0.0, 0.0)
    t0 = np.datetime64("2020-03-01T00:00:00", "ns")
    edges = t0 + (np.arange(13) * 60 * 10**9).astype("timedelta64[ns]")
    return xr.Dataset(
        {"time_start": ("time", edges[:-1]), "bt_u": ("time", X.real), "bt_v": ("time", X.imag),
         "bt_depth": ("time", np.full(12, 200.0)), "lon": ("time", lon[1:]), "lat": ("time", lat[1:]),
         "lon_start": ("time", lon[:-1]), "lat_start": ("time", lat[:-1])},
        coords={"time": edges[1:]}, attrs={"yearbase": 2020, "instrument": "nb150"})


def test_btplot_hand_computed_case():
    """11 intervals (12 rows; the first row only opens the cumulative sums). Interval 6 has nav
    speed 1.5 m/s < 2: masked. Of the other 10, the ratio 1.06 is 2.56 std devs (ddof 0) from
    the mean 1.006 and is rejected (with ddof 1 it would be 2.43 and kept); nothing else
    exceeds 2.5. Survivors: ratios 1, 1.01, .99, 1, 1.02, .98, 1, 1.01, .99 -> median 1, mean 1,
    std (N-1) sqrt(12e-4/8) = 0.012247; phases 2, 2.5, 1.5, 2, 3, 1, 2, 2.2, 1.8 -> median 2,
    mean 2, std sqrt(2.58/8) = 0.567891."""
    b = fit_btplot(_btplot_cruise())
    assert b.n_unedited == 11 and b.n_edited == 9
    assert not b.edited[5] and not b.edited[10]
    assert b.amplitude_median == pytest.approx(1.0, abs=1e-7)
    assert b.amplitude_mean == pytest.approx(1.0, abs=1e-7)
    assert b.amplitude_std == pytest.approx(np.sqrt(12e-4 / 8), abs=1e-7)
    assert b.phase_median_deg == pytest.approx(2.0, abs=1e-6)
    assert b.phase_mean_deg == pytest.approx(2.0, abs=1e-6)
    assert b.phase_std_deg == pytest.approx(np.sqrt(2.58 / 8), abs=1e-6)
    np.testing.assert_allclose(np.diff(b.dayuv), ONE_MINUTE_DAYS, rtol=1e-6)
    assert (b.min_depth, b.max_depth) == BT_DEPTH_RANGE["nb150"]


def test_btcaluv_block_parses_with_catbt_rule(p10):
    """The btcaluv.out block (§8.2): exact line formats; two appended runs split on the literal
    'ADCP bottomtrack calibration' (scripts/catbt.py) and the 5 lines from 'unedited' of the
    last chunk carry the counts and the median/mean/std of the result."""
    _, _, _, res = p10
    block = btcaluv_text(res, asctime="Mon Nov 15 12:00:00 1993")
    lines = block.split("\n")
    assert lines[0] == "ADCP bottomtrack calibration" and lines[1] == ""
    assert lines[2].startswith("Time range ")
    assert lines[3] == "   Calculation done at Mon Nov 15 12:00:00 1993"
    assert lines[4] == "    step: 1"
    assert lines[5] == "    min_depth:  20   max_depth: 800"
    assert lines[6] == "    min_speed:  2.0 m/s   max_sig:  2.5 std devs"
    assert lines[7] == "    max_gap:  0.10 minutes   tol_dt: 0.02 (fraction)"
    assert lines[10] == "            median     mean      std"
    assert block.endswith("\n\n") and len(lines) == 15
    seg4 = btcaluv_text(res, segment=4, asctime="x")
    text = block + seg4  # btcaluv.out is appended per run
    chunk = text.split("ADCP bottomtrack calibration")[-1].split("\n")
    k = next(i for i, line in enumerate(chunk) if "unedited" in line)
    five = chunk[k:k + 5]
    b = res.fits[4].btplot
    assert five[0] == f"unedited: {b.n_unedited} points"
    assert five[1] == f"edited:   {b.n_edited} points, 2.0 min speed, 2.5 max dev"
    amp = [float(v) for v in five[3].split()[1:]]
    pha = [float(v) for v in five[4].split()[1:]]
    np.testing.assert_allclose(amp, [b.amplitude_median, b.amplitude_mean, b.amplitude_std], atol=5e-5)
    np.testing.assert_allclose(pha, [b.phase_median_deg, b.phase_mean_deg, b.phase_std_deg], atol=5e-5)
    assert five[3].startswith("amplitude  ") and five[4].startswith("phase      ")


def test_btplot_agrees_with_least_squares_on_long_segment(p10):
    """Btplot's mean phase over segment 4 (159 one-minute intervals, per-interval scatter ~3.5
    deg from 30-m GPS noise with rho = 0.72: SE of the mean ~0.3 deg) agrees with the LS phase
    within 3 x 0.3 deg; the whole-cruise run keeps CODAS's tol_dt quirk (the 5-min intervals
    of segment 1 differ from the 1-min median interval and are masked)."""
    _, _, _, res = p10
    b4 = res.fits[4].btplot
    assert b4.n_unedited == 162
    assert abs(b4.phase_mean_deg - res.fits[4].fit.phase_deg) < 0.9
    all_ = res.btplot
    seg1 = (all_.dayuv > res.fits[0].start_dday) & (all_.dayuv < res.fits[0].end_dday)
    assert seg1.sum() == 20 and not all_.edited[seg1].any()
    assert res.fits[0].btplot.n_edited >= 18  # run alone, segment 1 is fine


def test_edited_text_format(p10):
    """btcal_edited.txt (§8.3): a header, then '%10.4f  %10.3f   %10.3f' per interval, NaN for
    the masked ones."""
    _, _, _, res = p10
    b = res.fits[4].btplot
    text = btcal_edited_text(res, segment=4)
    lines = text.splitlines()
    assert lines[0] == "#decimal_day   amplitude     phase"
    assert len(lines) == 1 + b.n_unedited
    for line, d, a, p, ok in zip(lines[1:], b.dayuv, b.amplitude, b.phase_deg, b.edited):
        assert line == "%10.4f  %10.3f   %10.3f" % (d, a if ok else np.nan, p if ok else np.nan)
    assert sum("nan" in line for line in lines[1:]) == b.n_unedited - b.n_edited


def test_table3_renderings(p10):
    """Table 3 as DataFrame (seed columns), markdown (no tabulate), LaTeX (jinja2), CSV, netCDF
    Dataset and the CODAS-like summary."""
    _, _, _, res = p10
    t3 = table3(res)
    for col in ("segment", "start dday", "n ensembles", "ensemble length", "amplitude",
                "phase (deg)", "SE amplitude", "SE phase (deg)", "SE amplitude (white)",
                "SE phase (white, deg)", "residual (m)", "heading correction",
                "amplitude (gyro only)", "phase (gyro only, deg)"):
        assert col in t3.columns
    md = table3_markdown(res, attitude_label="Ashtech")
    rows = md.strip().split("\n")
    assert len(rows) == 2 + 6 and rows[0].startswith("| segment | start dday")
    assert "| 284.556308 |" in rows[2] and "Ashtech" in rows[5]
    tex = table3_latex(res)
    assert "\\begin{tabular}" in tex and "284.556308" in tex
    back = pd.read_csv(io.StringIO(table3(res).to_csv(index=False)))
    np.testing.assert_allclose(back["phase (deg)"], t3["phase (deg)"])
    ds = res.to_xarray()
    assert ds.sizes["row"] == 6 and ds["phase"].attrs["units"] == "degree"
    assert ds["residual_east"].sizes["residual_point"] == sum(f.fit.n_total for f in res.fits)
    assert ds.attrs["method"] == "displacement"
    summary = res.summary()
    assert "bottomtrack calibration" in summary and summary.count("\n") >= 10


def test_input_not_modified(p10):
    _, _, rot, _ = p10
    before = rot.copy(deep=True)
    bottomtrack_calibration(rot, btplot=False)
    xr.testing.assert_identical(rot, before)


# ---------------------------------------------------------------------------- degenerate inputs

def test_no_bottom_track_raises():
    ds = _synthetic()
    ds["bt_u"][:] = np.nan
    ds["bt_v"][:] = np.nan
    with pytest.raises(InsufficientDataError, match="no bottom track"):
        bt_segments(ds)
    with pytest.raises(InsufficientDataError, match="no bottom track"):
        bottomtrack_calibration(ds)
    with pytest.raises(InsufficientDataError):
        fit_displacement(ds)
    with pytest.raises(InsufficientDataError):
        fit_btplot(ds)


def test_missing_bt_variable_raises():
    with pytest.raises(MissingVariableError, match="bt_u"):
        bottomtrack_calibration(_synthetic().drop_vars("bt_u"))


def test_bottom_out_of_range_or_ship_too_slow_raises():
    with pytest.raises(InsufficientDataError, match="bt_depth"):
        bt_segments(_synthetic(depth=2000.0))  # nb150: 20-800 m
    with pytest.raises(InsufficientDataError, match="speed"):
        bt_segments(_synthetic(speed=1.0))


def test_short_segment_skipped_with_warning():
    """A 5-ensemble BT piece is skipped with a warning naming it; the 100-ensemble segment is
    fitted. When every piece is short, the calibration raises."""
    ds = _synthetic()
    ds["bt_u"][5:15] = np.nan
    with pytest.warns(CalibrationQualityWarning, match=r"dday 60\.0000 \(5 ensembles\)"):
        res = bottomtrack_calibration(ds)
    assert [f.n_ensembles for f in res.fits] == [105]
    short = _synthetic(n=8)
    with pytest.warns(CalibrationQualityWarning, match="shorter than min_ensembles"):
        with pytest.raises(InsufficientDataError, match="no bottom-track segment"):
            bottomtrack_calibration(short)


def test_too_few_fixes_or_gap_inside_period_raises():
    ds = _synthetic()
    with pytest.raises(InsufficientDataError, match="fix"):
        fit_displacement(ds, (ds["time_start"].values[0], ds["time"].values[2]), min_fixes=5)
    gappy = ds.copy(deep=True)
    gappy["bt_v"][50] = np.nan
    with pytest.raises(InsufficientDataError, match="contiguous"):
        fit_displacement(gappy)


def test_unknown_instrument_warns_and_uses_p10_band():
    with pytest.warns(CalibrationQualityWarning, match="unknown sonar"):
        lo, hi, src = bt_depth_range("xyz99")
    assert (lo, hi) == (40.0, 450.0)
    assert bt_depth_range("os75nb")[:2] == (40.0, 1000.0)
    with pytest.warns(CalibrationQualityWarning, match="unknown sonar"):
        segs = bt_segments(_synthetic(instrument="mystery", depth=300.0))
    assert segs.attrs["thresholds"]["max_depth_m"] == 450.0


def test_bad_options_raise():
    ds = _synthetic()
    with pytest.raises(ValueError, match="method"):
        fit_displacement(ds, method="ratio")
    with pytest.raises(ValueError, match="se must"):
        bottomtrack_calibration(ds, se="gls")
    with pytest.raises(InsufficientDataError, match="Btplot"):
        fit_btplot(ds, (60.0, 60.0005))


def test_heading_uncertainty_adds_to_the_segment_phase_se(p10):
    """A cruise that records ``heading_correction_se`` (from ``rotate(..., dh=hc)``) gets, per
    segment, ``SE(φ) = hypot(SE_GPS/BT, σ_hdg)`` (§10.2 ``⊕ σ_hdg,segment``), σ_hdg the sd of
    the heading-weighted mean dh error: the filled ensembles' errors one common error, the
    attitude ensembles' correlated by ``e^{−Δt/600 s}`` (written out here from the formula);
    SE(A) is unchanged, and the SE method says so. A segment of attitude ensembles only gets
    less than their mean heading SE (their errors average down over the segment), one of
    filled ensembles exactly their weighted mean."""
    from adcpkit.stages.bottomtrack.displacement import ATTITUDE_ERROR_TAU_S

    _, _, cruise, _ = p10
    base = bottomtrack_calibration(cruise, btplot=False)
    n = cruise.sizes["time"]
    se = np.where(cruise["dday"].values < 300.0, 0.25, 0.02)
    src = cruise["heading_correction_source"].values

    class _HC:
        dh = np.zeros(n)
        source = src
        dh_se = se

    t_mid = 0.5 * (cruise["time"].values.astype("datetime64[ns]").astype(np.int64)
                   + cruise["time_start"].values.astype("datetime64[ns]").astype(np.int64)) / 1e9
    with_se = bottomtrack_calibration(rotate(cruise, dh=_HC()), btplot=False)
    kinds = set()
    for a, b in zip(base.fits, with_se.fits):
        sl = slice(b.first, b.last + 1)
        g = b.fit.heading_weights
        w = g * se[sl] / g.sum()
        att = src[sl] == 0
        tm = t_mid[sl][att]
        corr = np.exp(-np.abs(tm[:, None] - tm[None, :]) / ATTITUDE_ERROR_TAU_S)
        h = np.hypot(abs(w[~att].sum()), np.sqrt(w[att] @ corr @ w[att]))
        assert b.fit.phase_se_deg == pytest.approx(np.hypot(a.fit.phase_se_deg, h))
        assert b.fit.amplitude_se == pytest.approx(a.fit.amplitude_se)
        assert b.fit.phase_deg == pytest.approx(a.fit.phase_deg)
        assert "heading" in b.fit.se_method
        if att.all():
            kinds.add("attitude")
            assert h < 0.99 * np.sum(g * se[sl]) / g.sum()
        elif not att.any():
            kinds.add("filled")
            assert h == pytest.approx(abs(np.sum(g * se[sl]) / g.sum()))
    assert kinds, "the p10 cruise has no segment of a single source"


def test_fix_time_offset_corrects_a_gps_clock_offset():
    """GPS stamps 30 s early (simulator ``clock_offset_s = 30``; water-track dt ≈ −30 s):
    with ``fix_time_offset_s = −30`` the two BT runs of a 2-day cruise (true dh applied) agree
    with the truth within 3 SE, without it the 1-min run's phase is off by more than 3 SE (the
    track turns 40° mid-run while the fixes lag by 180 m) and the lag, which looks like a lever
    arm in the turn, is not fitted as one (too long for a ship; a warning)."""
    ds, truth = adcpkit.simulate.cruise("p10", seed=2, duration_days=2.0, dt=5.0,
                                        bt_runs=((284.6, 21, 300.0), (284.8, 100, 60.0)),
                                        clock_offset_s=30.0)
    rot = rotate(ds, dh=truth["dh"])
    phi = truth.attrs["phase_deg"]
    fixed = bottomtrack_calibration(rot, btplot=False, fix_time_offset_s=-30.0)
    for f in fixed.fits:
        assert abs(f.fit.phase_deg - phi) < 3 * f.fit.phase_se_deg
        assert abs(f.fit.amplitude - truth.attrs["amplitude_bt"]) < 3 * f.fit.amplitude_se
    # uncorrected, the lag in the turn fits as a lever arm of ~160 m: left out, with a warning
    with pytest.warns(CalibrationQualityWarning, match="longer than any ship's.*GPS clock offset"):
        off = bottomtrack_calibration(rot, btplot=False)
    z = [abs(f.fit.phase_deg - phi) / f.fit.phase_se_deg for f in off.fits]
    assert max(z) > 3


def test_an_empty_given_period_drops_only_itself(tmp_path):
    """segments= with one empty and one too-short period: the other periods are fitted (and
    keep their numbers), a warning names the dropped ones; the workbench stage turns it into a
    note and still writes Table 3 (added with issue 11)."""
    import adcpkit
    from adcpkit.chain import workbench
    from adcpkit.exceptions import CalibrationQualityWarning

    cruise = adcpkit.open_sample("modern")
    good = adcpkit.stages.bottomtrack.bt_segments(cruise)
    periods = [[float(r.start_dday), float(r.end_dday)] for _, r in good.iterrows()]
    t = periods[0][0]
    given = [periods[0], [t, t], [t, t + 1e-3]] + periods[1:]
    with pytest.warns(CalibrationQualityWarning, match=r"2 bottom-track period\(s\) of segments= dropped"):
        bt = adcpkit.stages.bottomtrack.bottomtrack_calibration(cruise, segments=given, subperiods=None)
    numbers = sorted({f.segment for f in bt.fits})
    assert numbers == [1] + list(range(4, len(given) + 1))
    run = tmp_path / "run"
    workbench.stage_load_and_heading("sample:modern", run)
    out = workbench.stage_bottom_track(run, segments=given, subperiods=None)
    assert out["bottomtrack"] is not None and any("dropped" in n for n in out.notes)
    assert (run / "tables" / "table3.tex").exists()


# ---------------------------------------------------------------------------- issue 13: honest SEs

def _on_track(ds, eps_deg, ens_s, *, sigma_m=0.0, seed=0, speed=6.0):
    """`ds` (from :func:`_synthetic`, its BT unchanged) with positions on the true track of
    its turning run whose ground velocity is rotated by `eps_deg` per ensemble (a heading
    error), plus white noise; exact WGS84 path metres (no metric approximation)."""
    n = ds.sizes["time"]
    course = np.deg2rad(np.linspace(30.0, 80.0, n))
    U = speed * (np.sin(course) + 1j * np.cos(course))
    P = np.concatenate([[0.0], np.cumsum(U * np.exp(1j * np.deg2rad(eps_deg)) * ens_s)])
    rng = np.random.default_rng(seed)
    P = P + sigma_m * (rng.standard_normal(n + 1) + 1j * rng.standard_normal(n + 1))
    lon, lat = lonlat_from_path_metres(P.real, P.imag, 150.0, 10.0)
    return ds.assign(lon=("time", lon[1:]), lat=("time", lat[1:]),
                     lon_start=("time", lon[:-1]), lat_start=("time", lat[:-1]))


def test_heading_weights_give_the_first_order_response_to_a_heading_error():
    """A heading error ε_k (here a 0.5° wave plus 0.3° over a 90° turning run) rotates each
    ensemble's true ground velocity; the fitted phase moves by Σ g_k ε_k and ln A by Σ h_k ε_k
    (``heading_weights``, ``amplitude_heading_weights``) to first order: noise-free, the
    change agrees to 1e-3 deg and 5e-5 (second order: ε² ~ 1e-4). g sums to 1, h to 0; for the
    displacement fit g is largest mid-run (a straight run's t(T − t)), and the weighted mean
    differs from the plain mean of ε by far more than the agreement."""
    n, ens_s = 60, 60.0
    eps = 0.5 * np.sin(np.linspace(0.0, 5.0, n)) + 0.3  # degrees
    base = _on_track(_synthetic(A=0.99, phi_deg=2.0, sigma_m=0.0, n=n, seed=3), np.zeros(n), ens_s)
    bent = _on_track(base, eps, ens_s)
    for method in ("displacement", "velocity"):
        f0 = fit_displacement(base, se="white", method=method)
        f1 = fit_displacement(bent, se="white", method=method)
        g, h = f0.heading_weights, f0.amplitude_heading_weights
        assert g.size == h.size == n
        assert g.sum() == pytest.approx(1.0, abs=1e-9) and h.sum() == pytest.approx(0.0, abs=1e-9)
        assert f1.phase_deg - f0.phase_deg == pytest.approx(g @ eps, abs=1e-3)
        assert np.log(f1.amplitude / f0.amplitude) == pytest.approx(h @ np.deg2rad(eps), abs=5e-5)
    g = fit_displacement(base, se="white").heading_weights
    assert np.argmax(g) in range(n // 3, 2 * n // 3)
    assert abs(g @ eps - eps.mean()) > 0.05


def test_heading_drift_projection_keeps_white_noise_se_and_removes_a_drift():
    """The noise level (s, ρ) is estimated with a smooth heading drift (Legendre degrees 1, 2
    in time) projected out of the residuals. On white 10-m noise the SE barely moves (within
    the ±30 % band of the white formula's sampling spread, test above), while a 0.3° linear
    heading drift over the run, which leaves the estimate of φ + Σ g ε unbiased, would inflate
    the raw residual rms many times: the reported s stays near 10 m."""
    n, ens_s = 120, 60.0
    drift = np.linspace(-0.3, 0.3, n)  # degrees
    base = _on_track(_synthetic(A=1.0, phi_deg=0.0, n=n), np.zeros(n), ens_s, sigma_m=10.0, seed=7)
    drifting = _on_track(base, drift, ens_s, sigma_m=10.0, seed=7)
    w = fit_displacement(base, se="white")
    d = fit_displacement(drifting, se="white")
    assert 8.0 < w.s < 12.0 and 8.0 < d.s < 12.0
    assert d.rms_2d_m > 1.5 * w.rms_2d_m  # the raw residuals carry the drift
    assert abs(d.phase_deg - d.heading_weights @ drift) < 3 * d.phase_se_deg


def test_too_few_fixes_give_nan_se_with_a_note():
    """A period of 6 ensembles with fixes at their ends (7 fixes) leaves 2·7 − 4 − 2 = 8
    residual degrees of freedom (two heading-drift terms, or 10 without them): an SE. Four
    ensembles (5 fixes, ≤ 6 dof) give the estimate with NaN SEs and ``se_note`` (a z from an
    SE with ν dof has std √(ν/(ν − 2)) > 1.15 for ν < 8), a note in the BT result and its
    summary, and the combination leaves such a row out with a note."""
    ds = _synthetic(n=40, seed=4)
    ok = fit_displacement(ds, (ds["time_start"].values[0], ds["time"].values[5]), min_fixes=5)
    assert ok.n_used == 7 and np.isfinite(ok.phase_se_deg) and ok.se_note == ""
    few = fit_displacement(ds, (ds["time_start"].values[0], ds["time"].values[3]), min_fixes=5)
    assert few.n_used == 5 and np.isfinite(few.phase_deg) and np.isfinite(few.amplitude)
    for v in (few.phase_se_deg, few.amplitude_se, few.phase_se_deg_white, few.amplitude_se_ar1):
        assert np.isnan(v)
    assert "degrees of freedom" in few.se_note
    res = bottomtrack_calibration(ds, segments=[(ds["time_start"].values[0], ds["time"].values[3])],
                                  min_ensembles=3, btplot=False)
    assert np.isnan(table3(res)["SE phase (deg)"].iloc[0])
    assert len(res.notes) == 1 and "no standard error" in res.notes[0]
    assert "no standard error" in res.summary()
    from adcpkit.chain.calibration import bt_estimate_records, final_values

    with pytest.raises(InsufficientDataError, match="left out"):
        final_values(None, bt_estimate_records(res))


def test_bt_walk_rate_from_the_bt_velocity_scatter():
    """β of white BT noise (per-component variance β/T_k, 5-min and 1-min ensembles) on a run
    with a 40° course jump, a speed ramp and a steady turn (0.1°/s, 6° per 1-min ensemble:
    second differences 2.1 noise sd, third ones 0.2) is recovered from the third differences
    within 4·√Var(ln β̂) + 0.03 (the stated sampling variance, plus the −2.7 % truncation bias);
    second differences gave β 1.27-1.58 times too large on seeds 0-4 of this run (checked)."""
    from adcpkit.stages.bottomtrack.noise import THIRD_DIFFERENCE_OVERLAP, bt_walk_rate

    rng = np.random.default_rng(5)
    T = np.r_[np.full(150, 300.0), np.full(450, 60.0)]
    k = np.arange(T.size)
    course = np.deg2rad(np.where(k < 300, 30.0, 70.0) + np.clip(k - 350, 0, 150) * 6.0)
    speed = np.clip(k / 5.0, 0.0, 5.0)  # a ramp from rest
    beta = 0.007
    X = speed * np.exp(1j * course) + np.sqrt(beta / T) * (rng.standard_normal(T.size)
                                                           + 1j * rng.standard_normal(T.size))
    contiguous = np.ones(T.size - 1, bool)
    contiguous[200] = False
    b, var_ln = bt_walk_rate(X, T, contiguous)
    assert abs(np.log(b / beta)) < 4 * np.sqrt(var_ln) + 0.03, (b, var_ln)
    assert THIRD_DIFFERENCE_OVERLAP / T.size < var_ln < THIRD_DIFFERENCE_OVERLAP / (T.size - 30)
    i = np.arange(1, T.size - 1)  # the second differences, truncated the same way
    u2 = np.abs(X[i + 1] - 2 * X[i] + X[i - 1]) ** 2 / (1 / T[i + 1] + 4 / T[i] + 1 / T[i - 1])
    keep = np.ones(u2.size, bool)
    for _ in range(2):
        keep = u2 <= 2 * np.median(u2[keep]) / (2 * np.log(2)) * np.log(200)
    assert np.mean(u2[keep]) / 2 > 1.2 * beta
    assert np.isnan(bt_walk_rate(X[:5], T[:5], contiguous[:4])[0])


def test_modern_gps_bt_se_includes_the_bt_random_walk():
    """Modern preset (1-s fixes, σ_p = 3 m, τ = 60 s; one 40 × 5-min run), true dh applied,
    16 seeds. With precise GPS the error of the integrated BT displacement is dominated by the
    random walk of the BT velocity noise (method notes §4.3, eq. 4.7: ≈ 0.008° here), which the
    GPS-residual (AR(1)) SE leaves out: its z-std is 2-4. The default noise-model SE must give
    z-stds in [0.6, 1.45] (the sampling sd of a z-std from 16 values is 0.18; ±2.5 sd) and
    |mean z| < 0.75 (A carries the simulator's metric-factor bias of ~+0.4 SE, see
    docs/calibration.md); the AR(1) z-std stays above 1.8, so the test tells them apart."""
    z, z_ar1 = [], []
    for seed in range(16):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ds, truth = adcpkit.simulate.cruise("modern", seed=seed, duration_days=1.0, dt=5.0)
            res = bottomtrack_calibration(rotate(ds, dh=truth["dh"]), btplot=False,
                                          subperiods=None)
        for row in res.fits:
            f = row.fit
            e = (f.phase_deg - truth.attrs["phase_deg"], f.amplitude - truth.attrs["amplitude_bt"])
            z.append((e[0] / f.phase_se_deg, e[1] / f.amplitude_se))
            z_ar1.append((e[0] / f.phase_se_deg_ar1, e[1] / f.amplitude_se_ar1))
    z, z_ar1 = np.array(z), np.array(z_ar1)
    assert z.shape == (16, 2)
    for k in range(2):
        assert 0.6 <= z[:, k].std(ddof=1) <= 1.45, (k, z[:, k].std(ddof=1))
        assert abs(z[:, k].mean()) < 0.75, (k, z[:, k].mean())
        assert z_ar1[:, k].std(ddof=1) > 1.8, (k, z_ar1[:, k].std(ddof=1))


def test_pooled_gps_correlation_time_by_reml():
    """The cruise's GPS correlation time by REML pooled over short fits: 40 straight 20-fix
    runs at 1-min fixes with exponentially correlated noise (σ 30 m, τ 180 s: ρ = 0.72 at lag
    1) recover τ within 40 % and σ within 20 % (800 positions; over 16 such sets τ̂ had mean
    192 s and sd 30 s, σ̂ 30.7 ± 1.9 m: the bands are ≥ 2.5 sd), where the plain lag-1
    autocorrelation of one run's residuals is biased low (the fit absorbs the noise's slow
    part: mean ρ̂ < 0.5 here)."""
    from adcpkit.stages.bottomtrack.displacement import least_squares_with_intercept
    from adcpkit.stages.bottomtrack.noise import GpsNoise, lag1_autocorrelation, reml_gps_tau

    rng = np.random.default_rng(7)
    tau, dt, M = 180.0, 60.0, 20
    t = dt * np.arange(M)
    C = np.exp(-np.abs(t[:, None] - t[None, :]) / tau)
    L = np.linalg.cholesky(C)
    noises, rhos = [], []
    for _ in range(40):
        D = (5.0 + 0.5j) * t  # integrated BT of a straight run, m
        e = 30.0 * (L @ rng.standard_normal(M) + 1j * (L @ rng.standard_normal(M)))
        P = 100.0 + 1.01 * np.exp(0.02j) * D + e
        z, c, _ = least_squares_with_intercept(D, P)
        r = P - c - z * D
        noises.append(GpsNoise(t, np.array([np.ones(M), 1j * np.ones(M), D, 1j * D]).T, r))
        rhos.append(lag1_autocorrelation(r))
    tau_hat, sigma2, dof = reml_gps_tau(noises)
    assert 0.6 * tau < tau_hat < 1.4 * tau, tau_hat
    assert 0.8 * 30.0 < np.sqrt(sigma2) < 1.2 * 30.0 and dof == 40 * (2 * M - 4)
    assert np.mean(rhos) < 0.5


@pytest.mark.parametrize("spacing", ["even", "irregular", "unsorted"])
@pytest.mark.parametrize("M", [3, 7, 24, 90])
def test_banded_reml_equals_the_dense_computation(M, spacing):
    """The O(M) restricted likelihood (tridiagonal precision of the Gauss–Markov GPS noise,
    ``GpsNoise.reml_grid``) equals the dense one (M × M Cholesky factors of the same covariance,
    ``reml_grid_dense``) on every τ of the grid, white noise included, to 1e-10 relative (both
    are exact; what is left is the dense path's rounding, ≤ 2e-12 here): 60-s, irregular
    (0.5–300 s) and shuffled times, with heading-drift columns in the fit when M allows."""
    from adcpkit.stages.bottomtrack.noise import GPS_TAU_GRID_S, GpsNoise

    rng = np.random.default_rng(M)
    t = 60.0 * np.arange(M) if spacing == "even" else np.cumsum(rng.uniform(0.5, 300.0, M))
    D = (5.0 + 0.5j) * t + 40.0 * rng.standard_normal(M)
    cols = [np.ones(M), 1j * np.ones(M), D, 1j * D]
    if M > 8:
        cols += [1j * D * (t - t.mean()) / np.ptp(t), 1j * D * ((t - t.mean()) / np.ptp(t)) ** 2]
    B, r = np.array(cols).T, 30.0 * (rng.standard_normal(M) + 1j * rng.standard_normal(M))
    if spacing == "unsorted":
        order = rng.permutation(M)
        t, B, r = t[order], B[order], r[order]
    noise = GpsNoise(t, B, r)
    fast, dense = noise.reml_grid(), noise.reml_grid_dense()
    assert fast.shape == dense.shape == (GPS_TAU_GRID_S.size, 2)
    assert np.isfinite(fast).all() and np.isfinite(dense).all()
    np.testing.assert_allclose(fast, dense, rtol=1e-10, atol=1e-10 * np.abs(dense).max())


def test_ou_gram_handles_coincident_times():
    """Two positions at one time (a singular Σ; the white floor ε keeps C = Σ + εI regular):
    the O(M) terms stay finite and close to the dense ones' log-determinant (``d = ε`` for
    C's own ``≈ 2ε``: ln(3/2) per coincident pair), never NaN."""
    from adcpkit.stages.bottomtrack.noise import GPS_WHITE_FLOOR, ou_gram

    t = np.array([0.0, 60.0, 60.0, 120.0, 180.0])
    Z = np.random.default_rng(0).standard_normal((5, 3))
    for tau in (0.0, 30.0, 600.0, 1e5):
        logdet, H = ou_gram(t, Z, tau)
        C = (np.eye(5) if tau == 0 else np.exp(-np.abs(t[:, None] - t[None, :]) / tau)) + GPS_WHITE_FLOOR * np.eye(5)
        assert np.isfinite(logdet) and np.isfinite(H).all()
        assert abs(logdet - np.linalg.slogdet(C)[1]) < 0.41 + 1e-6
    logdet, H = ou_gram(t[[0, 1, 3, 4]], Z[[0, 1, 3, 4]], 600.0)
    C = np.exp(-np.abs(t[[0, 1, 3, 4], None] - t[None, [0, 1, 3, 4]]) / 600.0) + GPS_WHITE_FLOOR * np.eye(4)
    np.testing.assert_allclose(H, Z[[0, 1, 3, 4]].T @ np.linalg.solve(C, Z[[0, 1, 3, 4]]), rtol=1e-10)
    assert logdet == pytest.approx(np.linalg.slogdet(C)[1], rel=1e-10)


def test_gps_correlation_pooled_over_the_cruise():
    """``gps_correlation="cruise"`` (default) pools τ (with the BT walk in the likelihood) over
    the segments and every fit's GPS part uses it with its exact position weights; the
    estimates are those of ``"segment"`` (each fit's own AR(1) ρ, the earlier SEs), only the
    SEs differ."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, truth = adcpkit.simulate.cruise("p10", seed=3, duration_days=2.0,
                                            bt_runs=((283.6, 150, 60.0), (283.9, 12, 60.0),
                                                     (284.2, 20, 60.0)))
        rot = rotate(ds, dh=truth["dh"])
        pooled = bottomtrack_calibration(rot, btplot=False)
        own = bottomtrack_calibration(rot, btplot=False, gps_correlation="segment")
    assert np.isfinite(pooled.thresholds["gps_tau_s"]) and np.isnan(own.thresholds["gps_tau_s"])
    assert 60.0 < pooled.thresholds["gps_tau_s"] < 600.0
    by_n = {f.n_ensembles: (f.fit, g.fit) for f, g in zip(pooled.fits, own.fits)}
    assert sorted(by_n) == [12, 20, 150]
    for n, (fp, fo) in by_n.items():
        assert fp.phase_deg == fo.phase_deg and fp.amplitude == fo.amplitude
        assert np.isnan(fo.gps_tau_s) and fp.gps_tau_s == pooled.thresholds["gps_tau_s"]
        assert fp.phase_se_deg != fo.phase_se_deg
    with pytest.raises(ValueError, match="gps_correlation"):
        bottomtrack_calibration(rot, btplot=False, gps_correlation="fixes")


# ---------------------------------------------------------------------------- issue 18 §3

def _lawnmower(*, arm=(1.0, -29.0), A=1.004, phi_deg=1.5, sigma_m=3.0, rotate_deg=0.0, mirror=False,
               seed=0, ens_s=60.0, n_legs=8, leg_s=900.0, speed=5.0, bt_sigma=0.01):
    """A lawn-mower survey on bottom track seen from a GPS antenna `arm` (starboard, forward,
    m) from the transducer: legs of `leg_s` s joined by 90° turns at 0.5°/s (+, +, −, −, ...),
    1-min ensembles whose BT is the exact ensemble-mean velocity over z = A·e^{iφ} plus white
    noise `bt_sigma` m/s per component, antenna fixes at the ensemble ends with white noise
    `sigma_m` m, and the heading stream at 1 s (``attitude_gyro_heading``, the true heading).
    ``rotate_deg`` turns the whole cruise clockwise (track, headings, noise); ``mirror``
    reflects it east–west (headings h → −h, so φ → −φ and the starboard offset changes sign: the
    truth given is that of the cruise before either)."""
    rng = np.random.default_rng(seed)
    if mirror:
        phi_deg, arm = -phi_deg, (-arm[0], arm[1])
    z = A * np.exp(1j * np.deg2rad(phi_deg))
    t_knots, h_knots, t, h = [0.0], [30.0], 0.0, 30.0
    for k in range(n_legs):
        t += leg_s
        t_knots.append(t)
        h_knots.append(h)
        h += 90.0 if (k // 2) % 2 == 0 else -90.0
        t += 180.0
        t_knots.append(t)
        h_knots.append(h)
    t_knots.append(t + leg_s)
    h_knots.append(h)
    n_ens = int((t + leg_s) // ens_s)
    ts = np.arange(0.0, n_ens * ens_s + 1.0, 1.0)
    head = np.interp(ts, t_knots, h_knots)
    head = (-head if mirror else head) + rotate_deg
    U = speed * np.exp(1j * np.deg2rad(90.0 - head))  # east + i north, course = heading
    P = np.concatenate([[0.0], np.cumsum(0.5 * (U[1:] + U[:-1]))])
    antenna = P - (arm[0] + 1j * arm[1]) * np.exp(-1j * np.deg2rad(head))
    idx = (np.arange(n_ens + 1) * ens_s).astype(int)
    turn = np.exp(-1j * np.deg2rad(rotate_deg))  # the noise turns (and mirrors) with the cruise
    e_fix = sigma_m * (rng.standard_normal(idx.size) + 1j * rng.standard_normal(idx.size))
    e_bt = bt_sigma * (rng.standard_normal(n_ens) + 1j * rng.standard_normal(n_ens))
    if mirror:
        e_fix, e_bt = -np.conj(e_fix), -np.conj(e_bt)
    fix = antenna[idx] + e_fix * turn
    X = (np.diff(P[idx]) / ens_s) / z + e_bt * turn
    hz = np.exp(1j * np.deg2rad(head))
    h_ens = np.rad2deg(np.angle([hz[idx[k] + 1: idx[k + 1] + 1].mean() for k in range(n_ens)])) % 360.0
    lon, lat = lonlat_from_path_metres(fix.real, fix.imag, 150.0, 10.0)  # the fit's own metres
    t0 = np.datetime64("2020-03-01T00:00:00", "ns")
    stamp = t0 + (idx * 1e9).astype("int64").astype("timedelta64[ns]")
    ds = xr.Dataset(
        {"time_start": ("time", stamp[:-1]), "bt_u": ("time", X.real), "bt_v": ("time", X.imag),
         "bt_depth": ("time", np.full(n_ens, 100.0)), "heading": ("time", h_ens),
         "lon": ("time", lon[1:]), "lat": ("time", lat[1:]), "lon_start": ("time", lon[:-1]),
         "lat_start": ("time", lat[:-1]),
         "attitude_gyro_heading": ("attitude_time", head % 360.0)},
        coords={"time": stamp[1:], "attitude_time": t0 + (ts * 1e9).astype("int64").astype("timedelta64[ns]")},
        attrs={"yearbase": 2020, "instrument": "wh300", "cruise_id": "lawnmower"})
    return ds


def _lawnmower_fit(ds, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        res = bottomtrack_calibration(ds, btplot=False, min_speed=1.0, **kw)
    assert len(res.fits) == 1
    return res.fits[0].fit


def test_lever_arm_is_fitted_in_turns():
    """A 29-m lever arm on a lawn-mower survey (eight 90° turns, 1-min ensembles, σ_p 3 m):
    without the term the residuals hold its ~40-m jumps (rms ≥ 20 m, and an SE ≥ 3 times the
    fitted one); with it (``lever_arm="auto"``, found by the F test) the rms is that of the noise
    (≤ 7 m: 4.2 m of GPS plus the BT walk), A and φ lie within 3 SE of the truth over six
    seeds, and the arm within 2.5 m of (1, −29) m (its scatter over the seeds is ~0.6 m
    starboard, 0.9 m forward)."""
    for seed in range(6):
        ds = _lawnmower(seed=seed)
        f = _lawnmower_fit(ds)
        plain = _lawnmower_fit(ds, lever_arm=None)
        assert np.isnan(plain.lever_arm_starboard_m) and plain.rms_2d_m > 20.0
        assert plain.amplitude_se > 3 * f.amplitude_se
        assert f.rms_2d_m < 7.0
        assert abs(f.amplitude - 1.004) < 3 * f.amplitude_se, (seed, f.amplitude, f.amplitude_se)
        assert abs(f.phase_deg - 1.5) < 3 * f.phase_se_deg, (seed, f.phase_deg, f.phase_se_deg)
        assert abs(f.lever_arm_starboard_m - 1.0) < 2.5 and abs(f.lever_arm_forward_m + 29.0) < 2.5
    # a straight run: the arm is not separable from the start position and is never fitted
    straight = _synthetic(n=60)
    straight["heading"] = ("time", np.full(60, 55.0))
    assert np.isnan(_lawnmower_fit(straight, lever_arm="fit").lever_arm_starboard_m)
    # no arm: "auto" does not fit one (the F test at 1 %)
    assert np.isnan(_lawnmower_fit(_lawnmower(arm=(0.0, 0.0), seed=1)).lever_arm_starboard_m)
    with pytest.raises(ValueError, match="lever_arm"):
        bottomtrack_calibration(ds, btplot=False, lever_arm="yes")


@pytest.mark.parametrize("rotate_deg, mirror", [(37.0, False), (-151.0, False), (0.0, True), (64.0, True)])
def test_lever_arm_fit_is_invariant_under_rotation_and_mirroring(rotate_deg, mirror):
    """Turning the whole survey (track, headings and noise) by any angle leaves A, φ and the
    fitted arm (ship coordinates) unchanged; mirroring it east–west keeps A, turns φ into −φ
    and the starboard offset into its negative. No truth needed (the positions are written in
    the fit's own path metres, so only rounding is left: 10⁻⁹ in A, 10⁻⁷°, 10⁻⁵ m)."""
    ref = _lawnmower_fit(_lawnmower(seed=2))
    f = _lawnmower_fit(_lawnmower(seed=2, rotate_deg=rotate_deg, mirror=mirror))
    sign = -1.0 if mirror else 1.0
    assert f.amplitude == pytest.approx(ref.amplitude, abs=1e-9)
    assert f.phase_deg == pytest.approx(sign * ref.phase_deg, abs=1e-7)
    assert f.lever_arm_starboard_m == pytest.approx(sign * ref.lever_arm_starboard_m, abs=1e-5)
    assert f.lever_arm_forward_m == pytest.approx(ref.lever_arm_forward_m, abs=1e-5)
    assert f.amplitude_se == pytest.approx(ref.amplitude_se, rel=1e-6)


def test_pooled_walk_likelihood_equals_the_dense_computation():
    """The pooled restricted likelihood of GPS noise plus BT walk (``pooled_noise``: all fits in
    one block-tridiagonal system) equals the dense one (per fit, Cholesky of ``Σ_τ + θK``) to
    1e-10 on every (τ, θ) tried, with the walk's start variance κ of the dense one chosen
    differently (123 s): the start position absorbs it, so the likelihood does not depend on it."""
    from adcpkit.stages.bottomtrack.noise import GpsNoise
    from adcpkit.stages.bottomtrack.pooled_noise import _PooledSystem

    rng = np.random.default_rng(3)
    noises = []
    for M in (9, 15, 30):
        t = np.cumsum(rng.uniform(30.0, 300.0, M))
        D = (5.0 + 0.5j) * (t - t[0]) + 40.0 * rng.standard_normal(M)
        B = np.array([np.ones(M), 1j * np.ones(M), D, 1j * D]).T
        r = 3.0 * (rng.standard_normal(M) + 1j * rng.standard_normal(M))
        noises.append(GpsNoise(t, B, r, walk_s=t - t[0]))
    system = _PooledSystem(noises)

    def dense(tau, theta):
        c_sum = q_sum = dof = 0.0
        for n in noises:
            S = np.exp(-np.abs(n.t[:, None] - n.t[None, :]) / tau) if tau > 0 else np.eye(n.M)
            L = np.linalg.cholesky(S + theta * (np.minimum(n.walk_s[:, None], n.walk_s[None, :]) + 123.0))
            Zw = np.linalg.solve(L, np.column_stack([n.Qx, n.r.real, n.Qy, n.r.imag]))
            H = Zw.T @ Zw
            k = n.p + 1
            Hs = H[:k, :k] + H[k:, k:]
            G, b = Hs[:n.p, :n.p], Hs[:n.p, n.p]
            c_sum += 4.0 * np.sum(np.log(np.diag(L))) + np.linalg.slogdet(G)[1]
            q_sum += Hs[n.p, n.p] - b @ np.linalg.solve(G, b)
            dof += 2 * n.M - n.p
        return dof * np.log(q_sum / dof) + c_sum, q_sum / dof

    for tau in (0.0, 20.0, 200.0, 5000.0):
        for theta in (0.0, 1e-6, 1e-3, 1e-1):
            fast, ref = system.m2l(tau, theta), dense(tau, theta)
            assert fast[0] == pytest.approx(ref[0], rel=1e-10, abs=1e-9), (tau, theta)
            assert fast[1] == pytest.approx(ref[1], rel=1e-10), (tau, theta)


def test_ship_yaw_leaves_the_walk_rate_to_the_positions():
    """A ship that yaws (±1.5° rms, 40-150 s: ``benchmarks/mc_bottomtrack.py`` variant "survey,
    yaw") puts its own velocity changes into the BT scatter, whose β comes out several times
    the instrument's (0.05² m²/s² × 2.8 s = 0.007 m² s⁻¹; 6.3 and 3.9 times on these seeds, 6-16
    times with second differences); the positions reject it (likelihood ratio > 5.4) and give
    β within a factor 1.6 of the truth (their Var(ln β) ≈ 0.2). Without the yaw the
    scatter's β is kept (the same survey)."""
    mc = load_benchmark("mc_bottomtrack")
    for seed in (0, 1):
        for name, source in (("survey, yaw", "positions"), ("survey", "bt scatter")):
            rot, truth = mc.variant_cruise(name, seed)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                th = bottomtrack_calibration(rot, btplot=False, subperiods=None).thresholds
            assert th["bt_walk_source"] == source, (name, seed, th)
            assert abs(np.log(th["bt_walk_m2_s"] / 0.007)) < np.log(1.6), (name, seed, th["bt_walk_m2_s"])
            if source == "positions":
                assert th["bt_walk_scatter_m2_s"] > 2.5 * 0.007 and th["bt_walk_lr"] > 5.4
                assert 0.0 < th["bt_walk_var_ln"] < 0.5


def test_rejection_that_never_settles_is_warned():
    """A rejection whose point set keeps changing (here: residuals that move the largest
    point in and out on every solve) stops after MAX_REJECTION_SOLVES solves with a warning
    naming the count, not silently."""
    from types import SimpleNamespace

    from adcpkit.exceptions import CalibrationQualityWarning
    from adcpkit.stages.bottomtrack import displacement

    calls = []

    def solve(used):
        calls.append(used.copy())
        r = np.ones(10, complex)
        r[0] = 10.0 if used[0] else 1.0  # rejected when in, back in when out
        return SimpleNamespace(r_all=r)

    with pytest.warns(CalibrationQualityWarning, match=r"still changed its points after 20 solves"):
        _, used = displacement._iterate_rejection(solve, 10, 3, 2.5)
    assert len(calls) == displacement.MAX_REJECTION_SOLVES and used.sum() in (9, 10)


def test_turn_warning_said_once_per_period():
    """positions="fixes" on 1-Hz fixes in turns warns once for the period, not once for the
    pooled-noise first pass and again for the final fit (it was said twice)."""
    ds, _ = adcpkit.simulate.cruise("modern", seed=0, duration_days=2.0)
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        res = bottomtrack_calibration(ds, btplot=False, positions="fixes")
    turn = [w for w in got if "positions='fixes'" in str(w.message)]
    assert len(res.fits) == 1 and len(turn) == 1
