"""Tests of adcpkit.stages.heading (method notes §3; pitfalls 3, 7, 12, 13).

Noise model used for the tolerances (method notes §9.3-9.4, simulator ``adcpkit.simulate``):
per-sample attitude noise σ_a (0.05° p10, 0.02° modern), white gyro noise 0.02° per 1-s grid
point. The truth ``dh`` is the ensemble mean over every 1-s grid point; the estimate is the
mean of the n accepted stream samples.

- p10 stores the stream every 10 s, so the estimate samples the gyro noise at n of the ~300
  grid points: σ(error) ≈ sqrt(0.05² + 0.02²)/√n = 0.054°/√n.
- modern stores the 1-Hz stream at the grid points themselves, so the gyro noise is common to
  truth and estimate: σ(error) ≈ 0.02°/√n.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import xarray as xr

import adcpkit
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.report.codas import ang_text, ens_hcorr_text
from adcpkit.stages.heading import (
    DYNAMICS_SET,
    MODEL_SETS,
    HeadingCorrection,
    heading_correction,
    segment_label,
    wrap_deg,
)

SIGMA_P10 = float(np.hypot(0.05, 0.02))  # degrees per sample, see the module docstring
SIGMA_MODERN = 0.02


# ------------------------------------------------------------------------------------------
# fixtures and helpers
# ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def p10_hc(p10_sim):
    cruise, _ = p10_sim
    return heading_correction(cruise)


@pytest.fixture(scope="module")
def p10_hc_ensemble(p10_sim):
    cruise, _ = p10_sim
    return heading_correction(cruise, source="ensemble")


@pytest.fixture(scope="module")
def harmonic_sim():
    """8-day p10 cruise whose gyro error is purely harmonic in heading (+ 0.02° white noise)."""
    return adcpkit.simulate.cruise("p10", seed=3, duration_days=8.0, gyro_wander_sigma_deg=0.0,
                                   steaming_error_factor=0.0, schuler_gain=0.0,
                                   gyro_harmonics_deg=(0.8, -0.5, 0.3, 0.2), bt_runs=())


def _tiny_cruise(gyro, acc, *, n_ens=24, ens_s=300.0, rate_s=10.0, stream=True, ensemble=True):
    """Hand-made cruise: `gyro(t)`, `acc(t)` give headings (degrees) at times t (s)."""
    t0 = np.datetime64("1993-10-20T00:00:00", "ns")
    edges = np.arange(n_ens + 1) * ens_s
    ts = np.arange(rate_s, edges[-1] + 0.5 * rate_s, rate_s)
    tg = np.arange(1.0, edges[-1] + 0.5, 1.0)
    k = (np.ceil(tg / ens_s) - 1).astype(int)

    def ens_circmean(h):
        z = np.exp(1j * np.deg2rad(h))
        m = np.bincount(k, z.real, n_ens) + 1j * np.bincount(k, z.imag, n_ens)
        return np.rad2deg(np.angle(m)) % 360

    def to_time(s):
        return t0 + (np.asarray(s) * 1e9).astype("int64").astype("timedelta64[ns]")

    ds = xr.Dataset(
        {"time_start": ("time", to_time(edges[:-1])),
         "heading": ("time", ens_circmean(gyro(tg))),
         "lon": ("time", np.full(n_ens, 150.0)),
         "lat": ("time", 10.0 + 1e-4 * np.arange(n_ens))},
        coords={"time": to_time(edges[1:])},
        attrs={"yearbase": 1993})
    if ensemble:
        ds["heading_attitude"] = ("time", ens_circmean(acc(tg)))
    if stream:
        ds = ds.assign_coords(attitude_time=to_time(ts))
        ds["attitude_heading"] = ("attitude_time", np.asarray(acc(ts), float))
        ds["attitude_gyro_heading"] = ("attitude_time", np.asarray(gyro(ts), float))
    return ds


def _merged_gaps(truth):
    g0 = truth["gap_start"].values.astype("int64")
    g1 = truth["gap_end"].values.astype("int64")
    o = np.argsort(g0)
    m0, m1 = [g0[o][0]], [g1[o][0]]
    for a, b in zip(g0[o][1:], g1[o][1:]):
        if a <= m1[-1]:
            m1[-1] = max(m1[-1], b)
        else:
            m0.append(a)
            m1.append(b)
    return np.array(m0), np.array(m1)


def _drop_samples(cruise, mask):
    return cruise.isel(attitude_time=np.flatnonzero(~mask))


# ------------------------------------------------------------------------------------------
# sign convention and wrapping (pitfalls 3 and 7)
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("source", ["stream", "ensemble"])
def test_sign_gyro_reading_high(source):
    """A gyro reading high by ε = 0.7° with attitude offset β = 0.3° gives dh = ε − β = +0.4°.

    Noise-free input: exact to rounding (1e-9°).
    """
    eps, beta = 0.7, 0.3

    def h_true(t):
        return 40.0 + 20.0 * np.sin(2 * np.pi * t / 7200.0)

    ds = _tiny_cruise(lambda t: h_true(t) + eps, lambda t: h_true(t) + beta)
    hc = heading_correction(ds, source=source, ens_max_turn_deg=None)
    assert np.all(hc.source.values == 0)
    np.testing.assert_allclose(hc.dh.values, eps - beta, atol=1e-9)


@pytest.mark.parametrize("source", ["stream", "ensemble"])
def test_wrap_across_north(source):
    """Gyro 359.9°, attitude 0.1° → dh = −0.2°, not 359.8° (wrap per sample; 1e-6°: float)."""
    ds = _tiny_cruise(lambda t: np.full(np.shape(t), 359.9), lambda t: np.full(np.shape(t), 0.1))
    hc = heading_correction(ds, source=source)
    np.testing.assert_allclose(hc.dh.values, -0.2, atol=1e-6)


def test_wrap_per_sample_before_averaging():
    """Headings wandering across north in the ensemble: per-sample wrap keeps dh = 0.5°.

    Averaging raw degrees would give a mean near 180°; exact to 1e-6°.
    """
    def h(t):
        return (2.0 * np.sin(2 * np.pi * t / 600.0)) % 360.0

    ds = _tiny_cruise(lambda t: (h(t) + 0.5) % 360.0, h)
    hc = heading_correction(ds, source="stream")
    np.testing.assert_allclose(hc.dh.values, 0.5, atol=1e-6)


@pytest.mark.parametrize("source", ["stream", "ensemble"])
def test_heading_plus_360_changes_nothing(source):
    """Adding 360° to every heading (gyro and attitude) leaves dh unchanged (1e-9°)."""
    def g(t):
        return 100.0 + 30.0 * np.sin(2 * np.pi * t / 5000.0) + 0.8

    def a(t):
        return 100.0 + 30.0 * np.sin(2 * np.pi * t / 5000.0) - 0.2

    ds = _tiny_cruise(g, a)
    ds360 = ds.copy(deep=True)
    for v in ("heading", "heading_attitude", "attitude_heading", "attitude_gyro_heading"):
        ds360[v] = ds360[v] + 360.0
    h1 = heading_correction(ds, source=source)
    h2 = heading_correction(ds360, source=source)
    np.testing.assert_allclose(h2.dh.values, h1.dh.values, atol=1e-9)
    np.testing.assert_allclose(h1.dh.values, 1.0, atol=1e-9)


def test_wrap_deg_range():
    """wrap_deg maps to (−180, 180]: 180 stays 180, −180 becomes 180, 359.8 becomes −0.2."""
    np.testing.assert_allclose(wrap_deg([180.0, -180.0, 359.8, -359.8, 540.0, 0.0]),
                               [180.0, 180.0, -0.2, 0.2, 180.0, 0.0], atol=1e-12)


def test_segment_label():
    """All 0 → attitude; all 2 → model; anything else → mix (method notes §3.5)."""
    assert segment_label([0, 0, 0]) == "attitude"
    assert segment_label(np.array([2, 2], np.int8)) == "model"
    assert segment_label([0, 1, 0]) == "mix"
    assert segment_label([0, 2]) == "mix"
    assert segment_label([1, 1]) == "mix"
    with pytest.raises(ValueError):
        segment_label([])


# ------------------------------------------------------------------------------------------
# p10 simulation: accuracy by source and the flags
# ------------------------------------------------------------------------------------------

def test_p10_attitude_within_noise(p10_sim, p10_hc):
    """Where the source is attitude, dh − truth is the ensemble-averaged sample noise.

    z = (dh − truth)/(0.054°/√n) (module docstring): its rms must be 1 within ±0.15 (6995
    ensembles; the 10-s stream makes the gyro noise count). A few ensembles that are partly
    covered while the heading slews on station carry an extra sampling error (the heading
    harmonics of the gyro error vary inside the ensemble; measured up to 0.11°): at most 0.1 %
    of ensembles may exceed |z| = 4, and none may exceed 0.15°.
    """
    cruise, truth = p10_sim
    hc = p10_hc
    sel = hc.source.values == 0
    n = hc.n_samples.values[sel]
    err = wrap_deg(hc.dh.values[sel] - truth["dh"].values[sel])
    z = err / (SIGMA_P10 / np.sqrt(n))
    assert 0.85 < np.sqrt(np.mean(z**2)) < 1.15
    assert np.mean(np.abs(z) > 4) < 1e-3
    assert np.abs(err).max() < 0.15
    length_s = (cruise["time"] - cruise["time_start"]).values[sel] / np.timedelta64(1, "s")
    assert np.all(n >= 0.5 * length_s / 10.0)  # ≥ 50 % of the expected 10-s samples


def test_p10_interpolated_and_model_rms(p10_sim, p10_hc):
    """Rms error of interpolated and modelled dh, bounded by what gap length and model allow.

    Measured on seed 0: interpolated 0.045°, model 0.19° (0.22° over the 2 offline days,
    0.17° inside long gaps). Bounds [DERIVED]: after the model (Schuler, steaming, harmonics) the
    residual is the gyro wander, an OU process σ_w = 0.3°, τ = 12 h. Linear interpolation across
    a gap of L ≤ 1 h has a mid-gap error variance σ_w²·L/(2τ) → ≤ 0.06°, so the interpolated rms
    must stay below 0.08°; an OU bridge across 8-16 h gaps has mid-gap error σ_w·sqrt(tanh(L/2τ))
    ≈ 0.2° and the one-sided extrapolation over the first 2 days up to σ_w·√2 ≈ 0.4°, so the
    model rms must stay below 0.3° — and well below the constant-model rms (the dh std, 0.47°).
    """
    _, truth = p10_sim
    rms = p10_hc.rms_by_source(truth["dh"])
    assert rms["attitude"] < 0.02
    assert rms["interpolated"] < 0.08
    assert rms["model"] < 0.30
    assert rms["model"] < 0.6 * p10_hc.model.cv_rms_anchored["constant"]


def test_p10_flags_match_gap_structure(p10_sim, p10_hc):
    """Source flags follow the attitude outages of the truth (gap_start, gap_end).

    Ensembles untouched by any outage are attitude (all but 0.1 %: QC/despike may reject a few);
    ensembles at least half inside an outage are never attitude; ensembles inside an outage of
    ≤ 0.8 h are interpolated, inside one longer than 1.3 h modelled (the 1-h threshold is
    measured between accepted ensembles, so gaps within ±2 ensembles of it are not asserted).
    """
    cruise, truth = p10_sim
    s = p10_hc.source.values
    te = cruise["time"].values.astype("int64")
    ts = cruise["time_start"].values.astype("int64")
    m0, m1 = _merged_gaps(truth)
    cover = np.zeros(te.size)
    for a, b in zip(m0, m1):
        cover += np.clip(np.minimum(te, b) - np.maximum(ts, a), 0, None) / (te - ts)
    assert np.mean(s[cover == 0] != 0) < 1e-3
    assert not np.any(s[cover >= 0.5] == 0)
    for a, b in zip(m0, m1):
        inside = (ts >= a) & (te <= b)
        hours = (b - a) / 3.6e12
        if not inside.any():
            continue
        if hours <= 0.8:
            assert np.all(s[inside] == 1), hours
        elif hours > 1.3:
            assert np.all(s[inside] == 2), hours
    counts = np.bincount(s.astype(int), minlength=3)
    assert (counts[0], counts[1], counts[2]) == (p10_hc.n_attitude, p10_hc.n_interpolated,
                                                 p10_hc.n_model)


def test_p10_model_before_attitude_online(p10_sim, p10_hc):
    """The attitude comes online at dday 285 in p10: every earlier ensemble is flagged 2."""
    cruise, _ = p10_sim
    before = cruise["dday"].values < 285.0
    assert before.sum() > 500
    assert np.all(p10_hc.source.values[before] == 2)
    assert segment_label(p10_hc.source.values[before]) == "model"


def test_p10_ensemble_level_despike(p10_sim, p10_hc_ensemble):
    """Ensemble-level input: the slew/partial-coverage mismatches (several degrees) are caught.

    The simulator makes a few ensembles where ``heading − heading_attitude`` is off the truth by
    0.3-16° (the heading slews while attitude samples are missing); none may stay flagged 0,
    and the remaining attitude ensembles agree with the truth within 0.15°.
    """
    cruise, truth = p10_sim
    hc = p10_hc_ensemble
    assert hc.input == "ensemble"
    raw = wrap_deg(cruise["heading"].values - cruise["heading_attitude"].values - truth["dh"].values)
    bad = np.abs(raw) > 0.3
    assert bad.sum() >= 3
    assert not np.any(hc.source.values[bad] == 0)
    err = wrap_deg(hc.dh.values - truth["dh"].values)[hc.source.values == 0]
    assert np.abs(err).max() < 0.15


def test_p10_model_recovers_gyro_terms(p10_sim, p10_hc):
    """The chosen model recovers the simulator's gyro terms.

    Truth (method notes §9.3): Schuler gain K = 1 with damping 1.5 h, harmonics (a₁, b₁) =
    (0.3, −0.2)°; CV must prefer a Schuler-aware set (it explains the 84-min oscillation). The
    "physics" model fits the damping on a grid (steps ~15 %), which trades off against the gain:
    the gain must be within 3 SE or 0.05 of 1 (measured 0.993 ± 0.006, damping 1.5 h), the
    harmonics too (cos h measured −0.203 ± 0.007; −0.175 ± 0.004 before the regressors were
    averaged over the accepted samples, docs/calibration.md). The choice follows the gap-shaped
    CV: a model holding the Schuler term (one of :data:`AUTO_MODELS`), whose held-out fill rms
    beats the straight line between the gap edges ("constant").
    """
    from adcpkit.stages.heading import AUTO_MODELS

    m = p10_hc.model
    assert "schuler" in m.regressors
    coef = m.coefficients()
    c, se = coef["schuler"]
    assert abs(c - 1.0) < max(3 * se, 0.05), (c, se)
    for name, true in (("sin_h", 0.3), ("cos_h", -0.2)):
        c, se = coef[name]
        assert abs(c - true) < max(3 * se, 0.05), (name, c, se)
    assert m.name in AUTO_MODELS and m.chosen_by == "cross-validation" and m.anchored
    assert abs(m.schuler_damping_hours - 1.5) <= 0.5
    assert m.cv_rms_anchored[m.name] < m.cv_rms_anchored["constant"]


# ------------------------------------------------------------------------------------------
# model choice
# ------------------------------------------------------------------------------------------

def test_model_choice_purely_harmonic(harmonic_sim):
    """Gyro error purely harmonic in heading: CV picks a harmonic set, which predicts within noise.

    Truth dh = 0.7 − 0.3 + 0.8 sin h − 0.5 cos h + 0.3 sin 2h + 0.2 cos 2h (degrees). The
    blocked-CV rms of the chosen set must be below a tenth of the constant model's (measured
    0.028° vs 0.59°); the held-out error is the ensemble noise (0.054°/√30 ≈ 0.01°) plus the
    10-s sampling of ensembles in which the heading slews. Modelled ensembles (2 offline days
    and long gaps) must match the truth within 0.03° rms (3× the ensemble noise).
    """
    cruise, truth = harmonic_sim
    hc = heading_correction(cruise)
    m = hc.model
    assert {"sin_h", "cos_h", "sin_2h", "cos_2h"} <= set(m.regressors)
    assert m.cv_rms_anchored[m.name] < 0.1 * m.cv_rms_anchored["constant"]
    assert m.cv_rms_anchored[m.name] < 0.05
    coef = m.coefficients()
    for name, true in (("sin_h", 0.8), ("cos_h", -0.5), ("sin_2h", 0.3), ("cos_2h", 0.2)):
        assert abs(coef[name][0] - true) < 0.02
    assert hc.rms_by_source(truth["dh"])["model"] < 0.03
    forced = heading_correction(cruise, model="constant")
    assert forced.model.name == "constant" and forced.model.chosen_by == "user"
    assert forced.rms_by_source(truth["dh"])["model"] > 0.3


# ------------------------------------------------------------------------------------------
# QC, zeros, missing attitude, immutability
# ------------------------------------------------------------------------------------------

def _pick_samples(cruise, dday0=290.0, hours=2.0):
    """Every third stream sample of the first gap-free `hours` window after `dday0`."""
    t = cruise["attitude_time"].values
    step = np.median(np.diff(t))
    expected = np.timedelta64(int(hours * 3600), "s") / step
    for k in range(200):
        start = adcpkit.core.timeutil.time_from_dday(dday0 + 0.1 * k, int(cruise.attrs["yearbase"]))
        win = (t > start) & (t < start + np.timedelta64(int(hours * 3600), "s"))
        if win.sum() >= expected - 1:
            return win & (np.arange(t.size) % 3 == 0)
    raise AssertionError("no gap-free window found")  # pragma: no cover


@pytest.mark.parametrize("field,value", [("attitude_mrms", 0.02), ("attitude_brms", 0.3),
                                         ("attitude_reacq", 1)])
def test_qc_ashtech_flags_excluded(p10_sim, field, value):
    """Ashtech samples with mrms > 0.015, brms > 0.2 or reacq = 1 are excluded.

    Corrupted (+0.6°) and flagged samples must give exactly the dh of the cruise without them
    (despike disabled so that only the QC acts); with qc="none" they must change dh.
    """
    cruise, _ = p10_sim
    sel = _pick_samples(cruise)
    bad = cruise.copy(deep=True)
    bad["attitude_heading"].values[sel] += np.float32(0.6)
    bad[field].values[sel] = value
    kw = dict(despike_tol_deg=np.inf)
    h_bad = heading_correction(bad, **kw)
    h_ref = heading_correction(_drop_samples(cruise, sel), **kw)
    np.testing.assert_allclose(h_bad.dh.values, h_ref.dh.values, atol=1e-9)
    h_none = heading_correction(bad, qc="none", **kw)
    assert np.abs(h_none.dh.values - h_ref.dh.values).max() > 0.05


@pytest.mark.parametrize("field,value", [("attitude_acc_heading", 0.05), ("attitude_gams", 0)])
def test_qc_posmv_flags_excluded(modern_sim, field, value):
    """POSMV samples with acc_heading > 0.02 or gams = 0 are excluded (as the Ashtech test)."""
    cruise, _ = modern_sim
    t = cruise["attitude_time"].values
    sel = (t > t[0] + np.timedelta64(20, "h")) & (t < t[0] + np.timedelta64(21, "h"))
    sel &= np.arange(t.size) % 2 == 0
    bad = cruise.copy(deep=True)
    bad["attitude_heading"].values[sel] += np.float32(0.6)
    bad[field].values[sel] = value
    kw = dict(despike_tol_deg=np.inf)
    h_bad = heading_correction(bad, **kw)
    assert h_bad.qc == "posmv"
    h_ref = heading_correction(_drop_samples(cruise, sel), **kw)
    np.testing.assert_allclose(h_bad.dh.values, h_ref.dh.values, atol=1e-9)
    h_none = heading_correction(bad, qc="none", **kw)
    assert np.abs(h_none.dh.values - h_ref.dh.values).max() > 0.05


def test_stream_zeros_are_missing(p10_sim):
    """Accurate heading written as exactly 0.0 in a stream gap is missing data (pitfall 12)."""
    cruise, _ = p10_sim
    sel = _pick_samples(cruise, dday0=295.3, hours=0.5)
    z = cruise.copy(deep=True)
    z["attitude_heading"].values[sel] = 0.0
    kw = dict(despike_tol_deg=np.inf)
    with pytest.warns(CalibrationQualityWarning, match="zero"):
        h_z = heading_correction(z, **kw)
    h_ref = heading_correction(_drop_samples(cruise, sel), **kw)
    np.testing.assert_allclose(h_z.dh.values, h_ref.dh.values, atol=1e-9)


def test_ensemble_zeros_are_missing(p10_sim):
    """heading_attitude exactly 0, or dh exactly 0.0 over a run of ensembles, is missing data.

    Those ensembles must not be flagged attitude, and their dh must stay a gyro-error-sized
    value (|dh − truth| < 0.3°), not the gyro heading or zero.
    """
    cruise, truth = p10_sim
    d = cruise["dday"].values
    z = cruise.copy(deep=True)
    run1 = (d > 296.0) & (d <= 296.05)  # 0.05 d = 1.2 h: heading_attitude = 0
    run2 = (d > 298.0) & (d <= 298.03)  # dh = 0: heading_attitude = heading
    assert np.isfinite(cruise["heading_attitude"].values[run1 | run2]).all()
    z["heading_attitude"].values[run1] = 0.0
    z["heading_attitude"].values[run2] = z["heading"].values[run2]
    with pytest.warns(CalibrationQualityWarning, match="zero"):
        hc = heading_correction(z, source="ensemble")
    s = hc.source.values
    assert not np.any(s[run1 | run2] == 0)
    err = wrap_deg(hc.dh.values - truth["dh"].values)[run1 | run2]
    assert np.abs(err).max() < 0.3


def test_no_attitude_raises(p10_sim):
    """No stream and heading_attitude absent or all NaN → InsufficientDataError (no invention)."""
    cruise, _ = p10_sim
    bare = cruise.drop_vars([v for v in cruise.variables if str(v).startswith("attitude_")]
                            + ["heading_attitude"])
    with pytest.raises(InsufficientDataError, match="no accurate heading"):
        heading_correction(bare)
    nan = bare.assign(heading_attitude=("time", np.full(bare.sizes["time"], np.nan)))
    with pytest.raises(InsufficientDataError, match="no accurate heading"):
        heading_correction(nan)
    with pytest.raises(InsufficientDataError):
        heading_correction(nan, source="stream")
    assert issubclass(InsufficientDataError, ValueError)


def test_input_not_mutated(p10_sim):
    """The input Dataset is identical after the call (deep-copy comparison)."""
    cruise, _ = p10_sim
    before = cruise.copy(deep=True)
    heading_correction(cruise)
    heading_correction(cruise, source="ensemble")
    xr.testing.assert_identical(cruise, before)


def test_invalid_options(p10_sim):
    cruise, _ = p10_sim
    with pytest.raises(ValueError, match="model"):
        heading_correction(cruise, model="spline")
    with pytest.raises(ValueError, match="source"):
        heading_correction(cruise, source="gyro")


def test_low_coverage_warns():
    """Attitude on fewer than 20 % of the ensembles warns CalibrationQualityWarning."""
    def g(t):
        return 50.0 + 0.5 + 0 * t

    def a(t):
        return np.where(t < 1800.0, 50.0, np.nan)

    ds = _tiny_cruise(g, a, n_ens=48)
    with pytest.warns(CalibrationQualityWarning, match="covers only"):
        hc = heading_correction(ds)
    assert hc.n_attitude < 10 and hc.n_model > 30


# ------------------------------------------------------------------------------------------
# modern preset
# ------------------------------------------------------------------------------------------

def test_modern_posmv_within_noise(modern_sim):
    """dh from the 1-Hz POSMV stream matches the truth within 0.02°/√n (module docstring).

    rms z within 1 ± 0.2 (721 ensembles), no |z| above 5.
    """
    cruise, truth = modern_sim
    hc = heading_correction(cruise)
    assert hc.input == "stream" and hc.qc == "posmv"
    sel = hc.source.values == 0
    assert sel.mean() > 0.95
    err = wrap_deg(hc.dh.values[sel] - truth["dh"].values[sel])
    z = err / (SIGMA_MODERN / np.sqrt(hc.n_samples.values[sel]))
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.2
    assert np.abs(z).max() < 5


# ------------------------------------------------------------------------------------------
# result object and text formats
# ------------------------------------------------------------------------------------------

def test_result_object_and_xarray(p10_hc, tmp_path):
    """Frozen result with CF attributes; to_xarray() carries the parameters and writes netCDF."""
    hc = p10_hc
    assert isinstance(hc, HeadingCorrection)
    with pytest.raises(AttributeError):
        hc.n_model = 0
    assert hc.dh.attrs["units"] == "degree"
    assert "counter-clockwise" in hc.dh.attrs["comment"]
    assert list(hc.source.attrs["flag_values"]) == [-1, 0, 1, 2]
    assert hc.source.dtype == np.int8
    ds = hc.to_xarray()
    for v in ("dh", "dh_source", "dh_std", "dh_n", "dh_measured", "dh_model", "heading"):
        assert v in ds and ds[v].dims == ("time",)
    assert ds.attrs["hcorr_interp_max_hours"] == 1.0
    assert ds.attrs["hcorr_model"] == hc.model.name
    assert f"hcorr_model_cv_rms_anchored_{hc.model.name}" in ds.attrs
    ds.to_netcdf(tmp_path / "hcorr.nc")
    text = hc.summary()
    assert "attitude" in text and hc.model.name in text
    assert set(hc.model.regressors) <= set(MODEL_SETS["full+schuler"]) | set(DYNAMICS_SET)


def test_ens_hcorr_and_ang_text(p10_hc):
    """ens_hcorr.asc: '#' header then 7 CODAS columns + source; .ang: '%11.7f %7.2f'."""
    hc = p10_hc
    text = ens_hcorr_text(hc)
    lines = text.splitlines()
    assert lines[0].startswith("#")
    body = [ln for ln in lines if not ln.startswith("#")]
    assert len(body) == hc.dh.size
    arr = np.loadtxt(body)
    assert arr.shape == (hc.dh.size, 8)
    np.testing.assert_allclose(arr[:, 0], hc.dh["dday"].values, atol=1e-7)
    np.testing.assert_allclose(arr[:, 3], hc.dh.values, atol=0.006)
    np.testing.assert_array_equal(arr[:, 7], hc.source.values)
    np.testing.assert_array_equal(arr[:, 6], (hc.source.values != 0).astype(int))
    np.testing.assert_array_equal(arr[:, 5], hc.n_samples.values)
    ang = ang_text(hc).splitlines()
    assert len(ang) == hc.dh.size
    assert re.fullmatch(r"[ \d]{2}\d\.\d{7} [ \-\d]{3}\d\.\d{2}", ang[0]), ang[0]
    assert float(ang[5].split()[1]) == pytest.approx(hc.dh.values[5], abs=0.006)


# ------------------------------------------------------------------------------------------
# speed
# ------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_one_minute_month(p10_one_minute_sim):
    """30 days of 1-min ensembles (~43,000): every ensemble gets a correction and a source (the
    speed budget, < 1 s, is shown by ``python benchmarks/bench_chain.py --stages``, not here)."""
    cruise, truth = p10_one_minute_sim
    n = cruise.sizes["time"]
    assert n > 43_000
    hc = heading_correction(cruise)
    assert hc.dh.size == n and np.isin(hc.source.values, (0, 1, 2, 3)).all()
    ok = np.isfinite(hc.dh.values)
    assert ok.mean() > 0.99
    assert np.sqrt(np.mean(wrap_deg(hc.dh.values - truth["dh"].values)[ok] ** 2)) < 0.2


# ------------------------------------------------------------------------------------------
# long gaps with turns: the physics model and the per-ensemble uncertainty (issue 13)
# ------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def survey_gap():
    """3-day p10 cruise, a non-default gyro (K = 2, damping 2.5 h, wander τ 24 h), station
    slews ±180° (every heading steamed with attitude), and a forced 10-h attitude gap over a
    survey with four 90° turns at relative day 1.2 (as ``benchmarks/mc_heading_gaps.py``)."""
    d0 = 284.2
    ds, truth = adcpkit.simulate.cruise(
        "p10", seed=501, duration_days=3.0, dt=5.0, attitude_online_dday=None,
        initial_transit_days=0.1, bt_runs=(), n_long_gaps=0, forced_gaps_dday=((d0, d0 + 10 / 24),),
        survey_patterns=((d0, 10.0, 4),), schuler_gain=2.0, schuler_damping_hours=2.5,
        gyro_wander_tau_hours=24.0, station_heading_slew_deg=180.0)
    inside = (ds["dday"].values > d0 + 300 / 86400) & (ds["dday"].values <= d0 + 10 / 24)
    return ds, truth, inside


def test_physics_model_fills_a_survey_gap(survey_gap):
    """The physics model fits the Schuler damping and fills the 10-h/4-turn gap.

    Monte Carlo (16 seeds, docs/calibration.md): rms 0.106°, the target ≤ 0.15°; this seed
    0.08°. Bound 0.15° rms and 0.1° mean, against 0.45° rms of the regression sets before.
    The fitted damping is within a grid step or two of the true 2.5 h, the gain within 0.3 of 2.
    """
    ds, truth, inside = survey_gap
    hc = heading_correction(ds)
    m = hc.model
    assert "schuler" in m.regressors and m.anchored and m.chosen_by == "cross-validation"
    assert 1.8 <= m.schuler_damping_hours <= 3.5
    assert abs(m.coefficients()["schuler"][0] - 2.0) < 0.3
    src = hc.source.values
    assert np.all(src[inside] == 2)
    err = wrap_deg(hc.dh.values - truth["dh"].values)[inside]
    assert np.sqrt(np.mean(err**2)) < 0.15
    assert abs(err.mean()) < 0.1
    forced = heading_correction(ds, model="physics")
    assert forced.model.name == "physics" and forced.model.chosen_by == "user"
    with pytest.raises(ValueError):
        heading_correction(ds, model="kalman")


def test_dh_uncertainty_is_not_too_small(survey_gap):
    """``dh_se``: attitude ensembles carry the error of their mean, here white noise only
    (0.054°/√n, the module docstring). The white + AR(1) fit of the per-sample residuals
    (``attitude_noise.py``) takes part of the gyro error the ensemble-mean model does not
    follow within minutes (0.015° rms), and on this cruise an AR(1) of 24-600 s fits the
    semivariogram as well as any other (the slow ones taking the wander's growth, up to 0.034°
    at 600 s): the weighted mean over τ gives se·√n 1.91× the white value (conservative: with
    no multipath the slow members are wrong, with a 0.03° multipath of 400 s added to this
    cruise the same fit gives rms(error/dh_se) 1.13 on its attitude ensembles; one fit chosen
    by a χ² threshold gave 1.55× here and 3-4× too small an SE on slow multipath); bound
    0.9-2.1× (was 0.7-1.3× with ``std/√n``, which misses a multipath slower than the samples). Filled ones an uncertainty that grows into the gap and that the fill
    error does not exceed: rms(error)/rms(dh_se) ≤ 1.1 (Monte Carlo 0.89-0.91 in 10-h gaps) and
    at most 5 % of the gap ensembles off by more than 2·dh_se. ``rotate`` records it."""
    ds, truth, inside = survey_gap
    hc = heading_correction(ds)
    se = hc.dh_se.values
    src = hc.source.values
    assert np.all(np.isfinite(se)) and np.all(se >= 0)
    att = src == 0
    n = hc.n_samples.values[att]
    assert 0.9 * SIGMA_P10 < np.median(se[att] * np.sqrt(n)) < 2.1 * SIGMA_P10
    err = wrap_deg(hc.dh.values - truth["dh"].values)[inside]
    s = se[inside]
    assert np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(s**2)) <= 1.1
    assert np.mean(np.abs(err) > 2 * s) <= 0.05
    mid = s[s.size // 2]
    assert mid > s[0] and mid > s[-1]  # largest far from the gap edges
    assert mid > 5 * np.median(se[att])
    assert "dh_se" in hc.to_xarray()
    rot = adcpkit.core.rotation.rotate(ds, dh=hc)
    assert np.allclose(rot["heading_correction_se"].values, se)
    assert rot["heading_correction_se"].attrs["units"] == "degree"
    twice = adcpkit.core.rotation.rotate(rot, dh=hc)
    assert np.allclose(twice["heading_correction_se"].values, np.hypot(se, se))


@pytest.fixture(scope="module")
def survey_gap_preset_slews():
    """As `survey_gap`, with the preset's ±90° station slews: the survey's southbound leg
    (175°) is a heading never steamed with attitude (the issue-13 case)."""
    d0 = 284.2
    ds, truth = adcpkit.simulate.cruise(
        "p10", seed=501, duration_days=3.0, dt=5.0, attitude_online_dday=None,
        initial_transit_days=0.1, bt_runs=(), n_long_gaps=0, forced_gaps_dday=((d0, d0 + 10 / 24),),
        survey_patterns=((d0, 10.0, 4),), schuler_gain=2.0, schuler_damping_hours=2.5,
        gyro_wander_tau_hours=24.0, truth_gyro_components=True)
    inside = (ds["dday"].values > d0 + 300 / 86400) & (ds["dday"].values <= d0 + 10 / 24)
    return ds, truth, inside


def test_physics_fill_with_unseen_headings(survey_gap_preset_slews):
    """With ±90° slews the heading harmonics are extrapolated to the reciprocal course.

    Monte Carlo (``benchmarks/mc_heading_gaps.py --seeds 16``, docs/calibration.md): 0.136°
    rms (0.252° before), the target ≤ 0.15°; this seed 0.08°. Bound 0.15° rms, and every
    gyro-error part recovered: the Schuler gain within 0.1 of 2 (its regressor starts in
    equilibrium, so the initial steaming does not look like a step), the steaming factor
    within 0.1 of 0.3 (measured 0.30 ± 0.03: identified only where the north speed changes),
    the first harmonics within 0.1° of (0.3, −0.2)° (measured 0.299, −0.195, SEs 0.02).
    The simulator's gyro parts add up to its gyro error.
    """
    ds, truth, inside = survey_gap_preset_slews
    parts = ("wander_error", "harmonic_error", "steaming_error", "schuler_error", "gyro_noise")
    total = 0.7 + sum(truth[p].values for p in parts)
    assert np.allclose(total, truth["gyro_error"].values, atol=1e-9)
    hc = heading_correction(ds, model="physics")
    coef = hc.model.coefficients()
    assert abs(coef["schuler"][0] - 2.0) < 0.1
    assert abs(coef["steaming"][0] - 0.3) < 0.1
    assert abs(coef["sin_h"][0] - 0.3) < 0.1 and abs(coef["cos_h"][0] + 0.2) < 0.1
    err = wrap_deg(hc.dh.values - truth["dh"].values)[inside]
    assert np.all(hc.source.values[inside] == 2)
    assert np.sqrt(np.mean(err**2)) < 0.15


def test_truth_gyro_components_off_by_default(survey_gap):
    """The gyro-part diagnostics are an option: the default truth has none of them."""
    _, truth, _ = survey_gap
    assert not {"wander_error", "harmonic_error", "gyro_noise"} & set(truth.data_vars)
    assert "truth_gyro_components" not in truth.attrs["config_json"]


def test_schuler_regressor_starts_in_equilibrium():
    """A ship steaming north at a steady 6 m/s from the first ensemble has no Schuler error:
    the regressor starts in equilibrium with the first forcing value (starting at rest would
    inject a step of the whole north speed, a 0.74° peak for K = 1)."""
    from adcpkit.stages.heading import schuler_regressor_deg

    t = np.datetime64("2024-01-01T00:00:00") + np.arange(0, 6 * 3600, 300).astype("timedelta64[s]")
    lat = 6.0 * np.arange(t.size) * 300.0 / 110574.0  # metres per degree of latitude at the equator
    ds = xr.Dataset({"lat": ("time", lat), "lon": ("time", np.zeros(t.size)),
                     "time_start": ("time", t - np.timedelta64(300, "s"))}, coords={"time": t})
    sch = schuler_regressor_deg(ds)
    assert np.abs(sch).max() < 0.01


def test_north_path_places_a_stop_at_its_centroid():
    """A stop inside a 5-min interval is put back as a step at its centroid; the distance
    travelled at every position time is kept (positions from a 6 m/s → 0 stop at 130 s into
    the third interval, on the equator)."""
    from adcpkit.stages.heading.motion_errors import north_path

    te = np.arange(7) * 300.0
    stop = 2 * 300.0 + 130.0
    y = 6.0 * np.minimum(te, stop)
    lat = y / 110574.0
    kt, ky = north_path(te, lat, min_change=1.0)
    scale = ky[-1] / y[-1]  # the metric factor used inside
    assert np.allclose(np.interp(te, kt, ky) / scale, y, atol=1e-6)
    inner = kt[(kt > te[2]) & (kt < te[3])]
    assert inner.size == 1 and abs(inner[0] - stop) < 1.0
    # steady steaming: no step is invented
    kt2, _ = north_path(te, 6.0 * te / 110574.0)
    assert np.array_equal(kt2, te)


def test_option_objects_keep_the_keyword_defaults():
    """The option objects that heading_correction passes inside carry its keyword defaults
    (one set of CODAS defaults: a drift between the two would be a silent second default)."""
    import dataclasses
    import inspect

    from adcpkit.stages.heading.attitude import AttitudeQCOptions
    from adcpkit.stages.heading.ensembles import AcceptanceOptions
    from adcpkit.stages.heading.gyro_model import GapModelOptions

    params = inspect.signature(heading_correction).parameters
    for cls in (AttitudeQCOptions, AcceptanceOptions, GapModelOptions):
        for f in dataclasses.fields(cls):
            assert f.default == params[f.name].default, (cls.__name__, f.name)


def test_schuler_filter_equals_lfilter():
    """The Schuler band-pass of the gyro model (a banded triangular solve started in equilibrium,
    motion_errors.biquad_from_rest) equals the reference implementation, scipy.signal.lfilter
    from lfilter_zi's steady state, to 1e-11 of the signal's scale (rounding only: the two
    evaluate the same recursion in a different order; the worst seen is 2e-13) for the damping
    times the fit tries (0.5-200 h), a low-pass with a non-zero steady state, and lengths 1 to
    43 200 (30 days on the 60-s grid)."""
    from scipy.signal import lfilter, lfilter_zi

    from adcpkit.stages.heading.motion_errors import biquad_from_rest
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 10, 5000, 43200):
        for hours in (0.5, 2.0, 24.0, 200.0):
            omega, k = 2 * np.pi / 5063.0, 2 / 60.0
            zeta = 1 / (omega * hours * 3600)
            a0 = k**2 + 2 * zeta * omega * k + omega**2
            band = (np.array([k, 0.0, -k]) / a0,
                    np.array([1.0, (2 * omega**2 - 2 * k**2) / a0, (k**2 - 2 * zeta * omega * k + omega**2) / a0]))
            x = omega * np.cumsum(rng.normal(0, 1e-3, n)) + 0.3
            for num, den in (band, (np.array([0.2, 0.3, 0.1]), np.array([1.0, -1.2, 0.5]))):
                ref, _ = lfilter(num, den, x, zi=lfilter_zi(num, den) * x[0])
                scale = max(np.abs(ref).max(), np.abs(num[0] * x).max())
                assert np.abs(biquad_from_rest(num, den, x) - ref).max() <= 1e-11 * scale, (n, hours)
# ------------------------------------------------------------------------------------------
# gap-shaped model choice and correlated attitude noise (issue 18 §2)
# ------------------------------------------------------------------------------------------

def _walk_cruise(seed, days=3.0, step_s=300.0, sigma_per_sqrt_h=0.1, noise=0.01):
    """Covered-ensemble times (s), a random-walk dh with white noise (degrees), a 10-h gap."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, days * 86400.0, step_s)
    y = np.cumsum(rng.standard_normal(t.size)) * sigma_per_sqrt_h * np.sqrt(step_s / 3600.0)
    y += rng.standard_normal(t.size) * noise
    ok = np.ones(t.size, bool)
    gap = (t > 1.2 * 86400.0) & (t <= 1.2 * 86400.0 + 10 * 3600.0)
    ok[gap] = False
    return t, y, ok, gap


def _overfit_predictor(t, y, degree=12):
    """A richer model that cannot win on a random walk: a degree-12 polynomial in time."""
    x = (t - t.mean()) / (t.max() - t.min())
    X = np.column_stack([x**k for k in range(degree + 1)])

    def predict(train):
        return X @ np.linalg.lstsq(X[train], y[train], rcond=None)[0]

    return predict


def test_gap_shaped_blocks_match_the_gap():
    """Held-out blocks have the gap's span between covered edges, are disjoint, and hold
    covered rows only (no truth needed)."""
    from adcpkit.stages.heading.gap_cv import gap_shapes, heldout_windows

    t, _, ok, gap = _walk_cruise(0)
    heading = np.zeros(t.size)
    vn = np.zeros(t.size)
    shapes = gap_shapes(t, ok, ~ok, heading, vn, 300.0)
    assert len(shapes) == 1 and shapes[0].left and shapes[0].right
    assert shapes[0].n_fill == gap.sum()
    assert shapes[0].span_s == pytest.approx((gap.sum() + 1) * 300.0)
    win = heldout_windows(t, ok, heading, vn, shapes, 300.0)
    assert len(win) >= 3
    tc = t[ok]
    used = np.zeros(tc.size, int)
    for w in win:
        assert abs((tc[w.hi] - tc[w.lo - 1]) - shapes[0].span_s) <= 2 * 300.0
        used[w.lo - 1 : w.hi + 1] += 1
    assert used.max() == 1
    assert sum(w.weight for w in win) == pytest.approx(1.0)


def test_no_gap_shaped_block_of_a_gap_longer_than_the_coverage():
    """An attitude that comes online late leaves a one-sided gap longer than the coverage: a
    block of its shape would leave almost no covered row to refit on (the mc_se_honesty
    "model" cruises: one row), so none is held out (``MIN_TRAIN_FRACTION``), and the fill
    uncertainty is then not rescaled (``heldout_scale`` = 1 for plain blocks)."""
    from adcpkit.stages.heading.gap_cv import MIN_TRAIN_FRACTION, CVResult, gap_shapes, heldout_windows
    from adcpkit.stages.heading.uncertainty import heldout_scale

    t = np.arange(500) * 300.0
    ok = t >= 0.6 * t[-1]
    heading = np.zeros(t.size)
    shapes = gap_shapes(t, ok, ~ok, heading, heading, 300.0)
    assert len(shapes) == 1 and shapes[0].right and not shapes[0].left
    assert heldout_windows(t, ok, heading, heading, shapes, 300.0) == []
    # a gap of a tenth of the coverage, at the same (start) edge: blocks leaving ≥ half the rows
    ok2 = t >= 0.1 * t[-1]
    shapes2 = gap_shapes(t, ok2, ~ok2, heading, heading, 300.0)
    win = heldout_windows(t, ok2, heading, heading, shapes2, 300.0)
    m = int(ok2.sum())
    assert win and all(m - (w.hi - w.lo) >= MIN_TRAIN_FRACTION * m and w.right and not w.left for w in win)
    cv = CVResult(ms=np.full((1, len(win)), 10.0), windows=win, errors=[], gap_shaped=False)
    resid = np.random.default_rng(0).normal(0, 0.01, m)
    assert heldout_scale(cv, 0, t, ok2, resid, None, None, True, step_s=300.0) == 1.0
    shaped = CVResult(ms=cv.ms, windows=win, errors=[], gap_shaped=True)
    assert heldout_scale(shaped, 0, t, ok2, resid, None, None, True, step_s=300.0) > 1.0


def test_model_choice_keeps_the_simpler_model_when_the_richer_cannot_win():
    """On a random-walk dh the straight line between the gap edges is the best fill (the
    Brownian bridge); a degree-12 polynomial in time can only fit noise. Over 8 cruises the
    gap-shaped CV with the one-SE rule must keep the simpler model every time, and its
    CV-predicted fill rms must be within a factor 2 of the rms of a Brownian bridge across
    the gap, σ·√(L/6) (the CV has ~5 blocks: a relative SE of its rms of ~1/√(2·5·n_eff)).
    """
    from adcpkit.stages.heading.gap_cv import Candidate, gap_cv, gap_shapes, heldout_windows, one_se_choice

    sigma, L_h = 0.1, 10.0 + 5 / 60
    for seed in range(8):
        t, y, ok, _ = _walk_cruise(seed, sigma_per_sqrt_h=sigma)
        tc, yc = t[ok], y[ok]
        heading = np.zeros(t.size)
        shapes = gap_shapes(t, ok, ~ok, heading, heading, 300.0)
        win = heldout_windows(t, ok, heading, heading, shapes, 300.0)
        cands = [Candidate("constant", True, lambda train, n=yc.size: np.zeros(n)),
                 Candidate("rich", True, _overfit_predictor(tc, yc))]
        cv = gap_cv(cands, yc, np.ones(yc.size), tc, win, np.full(yc.size, 0.01**2))
        assert one_se_choice(cv) == 0, (seed, cv.rms())
        bridge = sigma * np.sqrt(L_h / 6.0)
        assert 0.5 * bridge < cv.rms()[0] < 2.0 * bridge, (seed, cv.rms()[0], bridge)


def test_model_choice_takes_the_richer_model_when_it_wins():
    """The one-SE rule is not stuck on the simpler model: with a strong periodic term that the
    richer model holds, the richer one is chosen on every seed."""
    from adcpkit.stages.heading.gap_cv import Candidate, gap_cv, gap_shapes, heldout_windows, one_se_choice

    for seed in range(4):
        t, y, ok, _ = _walk_cruise(seed, sigma_per_sqrt_h=0.02)
        per = 0.5 * np.sin(2 * np.pi * t / (7 * 3600.0))
        y = y + per
        tc, yc = t[ok], y[ok]
        heading = np.zeros(t.size)
        shapes = gap_shapes(t, ok, ~ok, heading, heading, 300.0)
        win = heldout_windows(t, ok, heading, heading, shapes, 300.0)
        X = np.column_stack([np.sin(2 * np.pi * tc / (7 * 3600.0)), np.cos(2 * np.pi * tc / (7 * 3600.0))])

        def rich(train, X=X, yc=yc):
            return X @ np.linalg.lstsq(X[train], yc[train], rcond=None)[0]

        cands = [Candidate("constant", True, lambda train, n=yc.size: np.zeros(n)), Candidate("rich", True, rich)]
        cv = gap_cv(cands, yc, np.ones(yc.size), tc, win, np.zeros(yc.size))
        assert one_se_choice(cv) == 1, (seed, cv.rms())


@pytest.mark.parametrize("tau_s", [20.0, 60.0])
def test_attitude_noise_fit_calibrates_ensemble_means(tau_s):
    """White + AR(1) (multipath) attitude noise: the per-sample semivariogram fit gives the
    variance of 5-min ensemble means, where ``std/√n`` (independent samples) is 3-7× too small.

    3 days of 1-Hz samples, white 0.05° plus AR(1) 0.03° with e-folding 20 s or 60 s, on top
    of a random-walk gyro signal of 0.1°/√h (what the model leaves). The 864 ensemble means are
    the truth: the rms of mean/se has a relative SE of about √(1/(2·864))·√((1+ρ)/(1−ρ)) ≈ 3-4 %
    (ρ the lag-1 correlation of the means, ≤ 0.2 here) plus the fit's own error, which is
    biased conservative (the AR(1) takes part of the walk): bound 0.65-1.25, below the issue's
    0.8. Slower multipath, where the AR(1) and the walk trade off, is
    :func:`test_attitude_noise_se_matches_the_scatter_of_ensemble_means`.
    """
    from adcpkit.simulate._noise import ou_process
    from adcpkit.stages.heading.attitude_noise import fit_sample_noise

    rng = np.random.default_rng(int(tau_s))
    dt, ens_s = 1.0, 300.0
    n = int(3 * 86400 / dt)
    t = np.arange(n) * dt
    noise = rng.standard_normal(n) * 0.05 + ou_process(n, dt, 0.03, tau_s, rng)
    signal = np.cumsum(rng.standard_normal(n)) * 0.1 * np.sqrt(dt / 3600.0)
    fit = fit_sample_noise(t, noise + signal)
    assert fit is not None and fit.corr_var > 0
    m = int(ens_s / dt)
    means = noise.reshape(-1, m).mean(axis=1)
    var = fit.ensemble_variance(None, np.full(means.size, m))
    z = np.sqrt(np.mean(means**2 / var))
    assert 0.65 < z < 1.25, (z, fit)
    assert abs(np.sqrt(fit.white_var) - 0.05) < 0.005  # 1-s lags: ~40 000 pairs, 1 % each
    naive = np.sqrt(np.mean(means**2)) / (np.sqrt(0.05**2 + 0.03**2) / np.sqrt(m))
    assert naive > 3.0  # what the per-ensemble std/√n would miss


@pytest.mark.parametrize("tau_s", [60.0, 400.0])
def test_attitude_noise_se_matches_the_scatter_of_ensemble_means(tau_s):
    """No simulator truth: on pure white + AR(1) noise of known form (0.05° white, 0.03° AR(1)
    of e-folding `tau_s`, sampled every 10 s for 3 days, a random walk of 0.1°/√h beside it),
    the per-ensemble SE of 5-min means, fitted on each realisation, matches the scatter of
    those means over 8 realisations: rms(mean/SE) pooled over the 6912 means.

    At τ = 400 s the knee of the AR(1) hides under the walk's growth at lags of an hour, and
    one fit chosen by a χ² threshold fell back to white noise on such realisations (SE 3-4×
    too small); the weighted mean over τ keeps that ambiguity in the SE. Measured 0.82 (60 s)
    and 1.10 (400 s) on 12 realisations; the pooled ratio's own relative SE over 8 is ~5 %
    plus the spread of the fits (per realisation 0.6-1.4): bound 0.7-1.3.
    """
    from adcpkit.simulate._noise import ou_process
    from adcpkit.stages.heading.attitude_noise import fit_sample_noise

    dt, m = 10.0, 30
    n = int(3 * 86400 / dt)
    t = np.arange(n) * dt
    ratios = []
    for k in range(8):
        rng = np.random.default_rng([int(tau_s), k])
        noise = rng.standard_normal(n) * 0.05 + ou_process(n, dt, 0.03, tau_s, rng)
        walk = np.cumsum(rng.standard_normal(n)) * 0.1 * np.sqrt(dt / 3600.0)
        fit = fit_sample_noise(t, noise + walk)
        assert fit is not None and abs(sum(fit.weights) - 1.0) < 1e-12
        means = noise.reshape(-1, m).mean(axis=1)
        ratios.append(means**2 / fit.ensemble_variance(None, np.full(means.size, m)))
    z = np.sqrt(np.mean(np.concatenate(ratios)))
    assert 0.7 < z < 1.3, z


def test_attitude_noise_se_ignores_a_constant_offset():
    """No truth: a constant added to every residual (an antenna offset the model's constant
    would take) leaves the fitted noise, and so every ensemble's SE, unchanged: the
    semivariogram sees differences only."""
    from adcpkit.simulate._noise import ou_process
    from adcpkit.stages.heading.attitude_noise import fit_sample_noise

    rng = np.random.default_rng(11)
    dt, n = 10.0, 20000
    t = np.arange(n) * dt
    r = rng.standard_normal(n) * 0.05 + ou_process(n, dt, 0.03, 200.0, rng)
    a, b = fit_sample_noise(t, r), fit_sample_noise(t, r + 1.7)
    nn = np.array([1, 12, 30])
    np.testing.assert_allclose(b.ensemble_variance(None, nn), a.ensemble_variance(None, nn), rtol=1e-9)


def test_ensemble_noise_fit_over_neighbouring_ensembles():
    """Ensemble-level input: white + AR(1) of the ensemble means from the residuals' variogram
    over 1-12 ensembles, a random-walk signal beside it. 2000 means, white 0.02° plus AR(1)
    0.03° with ρ = 0.5 between ensembles. The fitted total variance against the realised
    variance of the errors: γ(k) comes from ~2000 pairs each (3 % relative error), but the
    walk and the AR(1) trade off over 12 lags, which biases the fit up (measured 1.2×,
    conservative): bound 0.85-1.4."""
    from adcpkit.stages.heading.attitude_noise import fit_ensemble_noise

    rng = np.random.default_rng(3)
    n = 2000
    ar = np.zeros(n)
    for i in range(1, n):
        ar[i] = 0.5 * ar[i - 1] + rng.standard_normal() * 0.03 * np.sqrt(1 - 0.25)
    e = rng.standard_normal(n) * 0.02 + ar
    walk = np.cumsum(rng.standard_normal(n)) * 0.01
    t = np.arange(n) * 300.0
    fit = fit_ensemble_noise(t, e + walk, 300.0)
    assert fit is not None
    assert 0.85 < fit.total_var / np.mean(e**2) < 1.4, (fit, np.mean(e**2))


@pytest.fixture(scope="module")
def heldout_cruise():
    """The `survey_gap` cruise without its forced gap (attitude everywhere), and the same with
    its 10-h survey stretch blanked by hand: a gap whose attitude dh is known."""
    d0 = 284.2
    ds, _ = adcpkit.simulate.cruise(
        "p10", seed=501, duration_days=3.0, dt=5.0, attitude_online_dday=None,
        initial_transit_days=0.1, bt_runs=(), n_long_gaps=0, survey_patterns=((d0, 10.0, 4),),
        schuler_gain=2.0, schuler_damping_hours=2.5, gyro_wander_tau_hours=24.0,
        station_heading_slew_deg=180.0)
    d1 = d0 + 10 / 24
    dday = ds["dday"].values
    inside = (dday > d0 + 300 / 86400) & (dday <= d1)
    ta = ds["attitude_dday"].values if "attitude_dday" in ds else None
    if ta is None:
        t_att = (ds["attitude_time"].values - np.datetime64("1970-01-01")) / np.timedelta64(1, "s")
        t_ens = (ds["time"].values - np.datetime64("1970-01-01")) / np.timedelta64(1, "s")
        ta = np.interp(t_att, t_ens, dday)
    blank = _drop_samples(ds, (ta > d0) & (ta <= d1))
    blank["heading_attitude"] = blank["heading_attitude"].where(~((dday > d0) & (dday <= d1 + 300 / 86400)))
    return ds, blank, inside


def test_cv_predicts_the_fill_error_of_a_gap_without_truth(heldout_cruise):
    """No truth: the 10-h gap blanked by hand is filled, and its fill error against the
    attitude dh measured there (less that dh's own error variance, from its dh_se) is compared
    with the CV-predicted fill rms of the chosen model. One gap's fill error is about one
    draw of the wander across it (its mean square has a relative SD near 1, the Monte Carlo's
    CV-predicted/actual ratio per seed spans 0.5-2): bound a factor 3 either way; and
    dh_se in the gap within a factor 3 of the actual error."""
    full, blank, inside = heldout_cruise
    ref = heading_correction(full)
    hc = heading_correction(blank)
    assert np.all(hc.source.values[inside] == 2) and np.all(ref.source.values[inside] == 0)
    e = wrap_deg(hc.dh.values - ref.dh.values)[inside]
    ms = np.mean(e**2) - np.mean(ref.dh_se.values[inside] ** 2)
    actual = np.sqrt(max(ms, 0.0))
    m = hc.model
    pred = (m.cv_rms_anchored if m.anchored else m.cv_rms)[m.name]
    assert actual / 3 < pred < 3 * actual, (m.name, pred, actual)
    se = np.sqrt(np.mean(hc.dh_se.values[inside] ** 2))
    assert actual / 3 < se < 3 * actual, (se, actual)


def test_fill_is_invariant_under_a_constant_heading_rotation(heldout_cruise):
    """No truth: rotating every heading of the cruise (gyro and attitude, stream and ensemble)
    by 37° leaves dh, dh_se and the model choice unchanged: the harmonic pairs span the same
    space at rotated headings and their priors are isotropic within a pair, and nothing else
    depends on the absolute heading. 1e-6° (rounding through the solves)."""
    _, blank, _ = heldout_cruise
    rot = blank.copy(deep=True)
    for v in ("heading", "heading_attitude", "attitude_heading", "attitude_gyro_heading"):
        if v in rot:
            rot[v] = (rot[v].astype(np.float64) + 37.0) % 360.0  # float64: no float32 rounding
    h1 = heading_correction(blank)
    h2 = heading_correction(rot)
    assert h1.model.name == h2.model.name
    np.testing.assert_array_equal(h1.source.values, h2.source.values)
    np.testing.assert_allclose(wrap_deg(h2.dh.values - h1.dh.values), 0.0, atol=1e-6)
    np.testing.assert_allclose(h2.dh_se.values, h1.dh_se.values, rtol=1e-5, atol=1e-7)


def test_auto_is_cheap_on_the_p10_sample():
    """``model="auto"`` on the p10 sample (30 days, 36 held-out blocks, six candidates) takes
    a small multiple of the physics model alone: the held-out refits downdate the normal
    equations instead of refitting the grids (182 s before). Bound 4× the CPU time of
    ``model="physics"`` plus 0.3 s (a shared machine)."""
    import time

    ds = adcpkit.open_sample("p10")
    heading_correction(ds, model="physics")
    t0 = time.process_time()
    heading_correction(ds, model="physics")
    phys = time.process_time() - t0
    t0 = time.process_time()
    hc = heading_correction(ds)
    auto = time.process_time() - t0
    assert hc.model.cv_blocks > 10
    assert auto < 4 * phys + 0.3, (auto, phys)


def test_first_order_lag_from_rest_equals_lfilter():
    """The lag of the "dynamics" model's harmonics (physics.lagged_harmonics: a first-order
    filter through the banded solve) equals scipy.signal.lfilter started in equilibrium, to
    rounding, for lags of 1 minute to 1 day on the 60-s grid."""
    from scipy.signal import lfilter

    from adcpkit.stages.heading.motion_errors import biquad_from_rest

    x = np.sin(np.linspace(0, 40, 5000)) + 0.3
    for tau in (60.0, 600.0, 86400.0):
        r = np.exp(-60.0 / tau)
        ref = lfilter([1.0 - r], [1.0, -r], x, zi=[r * x[0]])[0]
        got = biquad_from_rest(np.array([1.0 - r, 0.0, 0.0]), np.array([1.0, -r, 0.0]), x)
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------------------
# model averaging of the auto candidates (issue 18 §2)
# ------------------------------------------------------------------------------------------

def _synthetic_cv(seed=0, n_cand=4, n_blocks=5):
    """A CVResult of `n_cand` candidates over `n_blocks` blocks of random errors (degrees)."""
    from adcpkit.stages.heading.gap_cv import CVResult, Window

    rng = np.random.default_rng(seed)
    wins, errs, lo = [], [[] for _ in range(n_cand)], 0
    for j in range(n_blocks):
        n = 6 + j
        wins.append(Window(lo=lo + 1, hi=lo + 1 + n, left=True, right=True, weight=1.0 / n_blocks))
        common = rng.normal(0, 0.1, n)
        for c in range(n_cand):
            errs[c].append(common * (0.5 + c) + rng.normal(0, 0.05 * (1 + c), n))
        lo += n + 2
    row_w = np.ones(lo + 2)
    ms = np.array([[np.mean(e**2) for e in ec] for ec in errs])
    return CVResult(ms=ms, windows=wins, errors=errs), row_w


@pytest.mark.parametrize("rule", ["stack", "inverse_ms", "one_se_set", "bootstrap"])
def test_average_weights_are_a_truth_free_simplex_point(rule):
    """No truth: the weights are non-negative and sum to 1; permuting the candidates permutes
    them (the combined fill does not depend on the order of the candidates); a candidate
    without a held-out error in every block gets 0; stacking is no worse on the blocks than
    the best single candidate or than inverse-MS weights (it minimises that mean square)."""
    from adcpkit.stages.heading.gap_cv import CVResult, append_mixture, average_weights

    cv, row_w = _synthetic_cv()
    w = average_weights(cv, row_w, rule)
    assert np.all(w >= 0) and abs(w.sum() - 1.0) < 1e-12
    perm = np.array([2, 0, 3, 1])
    cvp = CVResult(ms=cv.ms[perm], windows=cv.windows, errors=[cv.errors[c] for c in perm])
    np.testing.assert_allclose(average_weights(cvp, row_w, rule), w[perm], atol=1e-9)
    nv = np.zeros(row_w.size)
    mix, mixp = append_mixture(cv, w, row_w, nv), append_mixture(cvp, w[perm], row_w, nv)
    for a, b in zip(mix.errors[-1], mixp.errors[-1]):
        np.testing.assert_allclose(a, b, atol=1e-12)
    bad = CVResult(ms=np.vstack([cv.ms, np.full((1, cv.ms.shape[1]), np.nan)]), windows=cv.windows,
                   errors=[*cv.errors, [np.zeros(0)] * len(cv.windows)])
    assert average_weights(bad, row_w, rule)[-1] == 0.0
    if rule == "stack":
        m_stack = mix.mean_ms()[-1]
        assert m_stack <= cv.mean_ms().min() + 1e-12
        assert m_stack <= append_mixture(cv, average_weights(cv, row_w, "inverse_ms"), row_w, nv).mean_ms()[-1] + 1e-12


def test_mixture_with_all_the_weight_on_one_candidate_is_that_candidate():
    """No truth: the mixture's held-out errors with a one-hot weight are that candidate's."""
    from adcpkit.stages.heading.gap_cv import append_mixture

    cv, row_w = _synthetic_cv(seed=1)
    w = np.zeros(cv.ms.shape[0])
    w[2] = 1.0
    mix = append_mixture(cv, w, row_w, np.zeros(row_w.size))
    for a, b in zip(mix.errors[-1], cv.errors[2]):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(mix.ms[-1], cv.ms[2], rtol=1e-12)


@pytest.mark.parametrize("rule", ["stack", "inverse_ms", "one_se_set", "bootstrap"])
def test_averaged_fill_is_invariant_to_the_order_of_the_candidates(heldout_cruise, monkeypatch, rule):
    """No truth: the averaged fill (dh, dh_se) does not depend on the order in which the six
    candidates are offered, weights sum to 1, and the result says what it did."""
    from adcpkit.stages.heading import gyro_model

    _, blank, _ = heldout_cruise
    h1 = heading_correction(blank, model_average=rule)
    m = h1.model
    assert abs(sum(m.weights.values()) - 1.0) < 1e-9 and all(v > 0 for v in m.weights.values())
    assert m.average == rule and m.name == max(m.weights, key=m.weights.get)
    assert m.cv_choice in gyro_model.AUTO_MODELS
    ds = h1.to_xarray()
    assert ds.attrs["hcorr_model_average"] == rule and ds.attrs["hcorr_model_cv_choice"] == m.cv_choice
    for k, v in m.weights.items():
        assert ds.attrs[f"hcorr_model_weight_{k}"] == pytest.approx(v)
    if len(m.weights) > 1:
        assert "weighted mean of" in h1.summary()
    monkeypatch.setattr(gyro_model, "AUTO_MODELS", tuple(reversed(gyro_model.AUTO_MODELS)))
    h2 = heading_correction(blank, model_average=rule)
    assert h2.model.weights.keys() == m.weights.keys()
    for k, v in m.weights.items():
        assert h2.model.weights[k] == pytest.approx(v, abs=1e-6)
    np.testing.assert_allclose(wrap_deg(h2.dh.values - h1.dh.values), 0.0, atol=1e-6)
    np.testing.assert_allclose(h2.dh_se.values, h1.dh_se.values, rtol=1e-5, atol=1e-7)


def test_averaged_fill_with_one_hot_weights_is_the_single_candidate(heldout_cruise, monkeypatch):
    """No truth: weights with all the mass on the one-SE choice give exactly the fill and
    dh_se of ``model_average="none"`` (the mixture code adds nothing of its own)."""
    from adcpkit.stages.heading import gyro_model

    _, blank, _ = heldout_cruise
    single = heading_correction(blank, model_average="none")
    k = gyro_model.AUTO_MODELS.index(single.model.cv_choice)

    def one_hot(cv, row_w, rule="stack"):
        w = np.zeros(cv.ms.shape[0])
        w[k] = 1.0
        return w

    monkeypatch.setattr(gyro_model, "average_weights", one_hot)
    hc = heading_correction(blank, model_average="stack")
    assert hc.model.weights == {single.model.name: 1.0} and hc.model.name == single.model.name
    np.testing.assert_array_equal(hc.dh.values, single.dh.values)
    np.testing.assert_array_equal(hc.dh_se.values, single.dh_se.values)


def test_forced_model_is_unchanged_by_the_averaging_option(heldout_cruise):
    """A forced model (``model="physics"``) ignores `model_average`: same dh and dh_se, its
    own weight 1."""
    _, blank, _ = heldout_cruise
    a = heading_correction(blank, model="physics", model_average="none")
    b = heading_correction(blank, model="physics", model_average="stack")
    assert a.model.weights == b.model.weights == {"physics": 1.0} and b.model.average == "none"
    np.testing.assert_array_equal(a.dh.values, b.dh.values)
    np.testing.assert_array_equal(a.dh_se.values, b.dh_se.values)


def test_hedge_weights_keep_the_one_se_choice():
    """No truth: "hedge" weights sum to 1, are (1 − λ) on the one-SE choice plus λ times the
    inverse-MS weights."""
    from adcpkit.stages.heading.gap_cv import HEDGE_FRACTION, average_weights, one_se_choice

    cv, row_w = _synthetic_cv(seed=2)
    w = average_weights(cv, row_w, "hedge")
    expect = HEDGE_FRACTION * average_weights(cv, row_w, "inverse_ms")
    expect[one_se_choice(cv)] += 1.0 - HEDGE_FRACTION
    assert np.all(w >= 0) and abs(w.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(w, expect, atol=1e-12)


def test_hedged_auto_fill_keeps_the_one_se_choice(heldout_cruise):
    """No truth: ``model_average="hedge"`` fills with the one-SE choice hedged by the other
    candidates: weights sum to 1 with at least 1 − λ on the one-SE choice, and the default
    (``"none"``) is that choice alone."""
    from adcpkit.stages.heading.gap_cv import HEDGE_FRACTION

    _, blank, _ = heldout_cruise
    m = heading_correction(blank, model_average="hedge").model
    assert m.average == "hedge" and abs(sum(m.weights.values()) - 1.0) < 1e-9
    assert m.weights[m.cv_choice] >= 1.0 - HEDGE_FRACTION - 1e-12
    single = heading_correction(blank).model
    assert single.average == "none"
    assert single.weights == {m.cv_choice: 1.0} and single.name == m.cv_choice


def _walk_gaps(step_deg, seed):
    """Fill errors and dh_se of 39 two-sided 2-h gaps (24 ensembles of 5 min) in a random walk
    of 0.01° per ensemble plus 0.005° white noise, filled by linear interpolation (no model);
    a step of ± `step_deg` at the middle of each gap (a gyro restart, never seen in the covered
    record)."""
    from adcpkit.stages.heading.uncertainty import dh_uncertainty

    rng = np.random.default_rng(seed)
    n, T, L = 6000, 300.0, 24
    t = np.arange(n) * T
    walk = np.cumsum(rng.standard_normal(n)) * 0.01 + rng.standard_normal(n) * 0.005
    ok = np.ones(n, bool)
    for a in range(100, n - 100, 150):
        ok[a:a + L] = False
        walk[a + L // 2:] += step_deg * rng.choice([-1, 1])
    src = np.where(ok, 0, 2).astype(np.int8)
    se = dh_uncertainty(t, src, ok, walk[ok], None, None, True, np.full(n, 0.005), step_s=T)
    fill = np.interp(t, t[ok], walk[ok])
    return (walk - fill)[~ok], se[~ok]


def test_fill_se_follows_the_step_across_a_gap():
    """No simulator: the fill SE of a gap scales with the residual step seen across it
    (:func:`~adcpkit.stages.heading.uncertainty.edge_scale`). On a stationary random walk the
    kriging variance is right on average (rms(error)/rms(dh_se) 1.01) and the edge factor only
    adds scatter (rms(error/dh_se) 1.00 → 1.07, its expected Jensen cost at ν₀ = 2); with a
    0.3° step inside every gap, which no variogram of the covered rows can see,
    rms(error/dh_se) is 3.7 without the factor and 1.09 with it. Bounds 0.85-1.15 and 1.2
    (stationary), 1.35 (steps); 936 gap ensembles in 39 gaps each."""
    from adcpkit.stages.heading.uncertainty import edge_scale

    e, s = _walk_gaps(0.0, 1)
    assert 0.85 < np.sqrt(np.mean(e**2) / np.mean(s**2)) < 1.15
    assert np.sqrt(np.mean((e / s) ** 2)) < 1.2
    e, s = _walk_gaps(0.3, 1)
    assert np.sqrt(np.mean((e / s) ** 2)) < 1.35
    x = np.random.default_rng(0).standard_normal(200000)
    assert abs(edge_scale(x, np.ones_like(x)).mean() - 1.0) < 0.01  # unbiased in variance
    assert edge_scale(np.array([np.nan]), np.array([1.0]))[0] == 1.0  # one-sided: no step seen
