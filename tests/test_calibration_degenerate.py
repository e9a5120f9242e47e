"""Degenerate inputs to the calibration chain (issue 13 part 4).

A zero scatter, a single event, a constant heading, a cruise that is all bottom track or all
gaps, and a single segment each give a result with stated limits (notes, an SE of 0 called a
lower limit) or a clear InsufficientDataError, never an internal ValueError. A hypothesis test
runs ``calibrate`` over random small cruises (random lengths, courses, speeds, gaps, event
counts, with or without bottom track and attitude, with or without noise) and accepts only the
documented outcomes: a result with finite A and φ, or CruiseFormatError / InsufficientDataError.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import adcpkit
from adcpkit.chain.calibration import calibrate, final_values
from adcpkit.core.geodesy import lonlat_from_path_metres
from adcpkit.exceptions import AdcpkitError, CalibrationQualityWarning, CruiseFormatError, InsufficientDataError
from adcpkit.stages.combine import combine_phases

T0 = np.datetime64("2022-05-01T00:00:00", "ns")
N_BINS = 25


def _t(seconds):
    return T0 + np.round(np.asarray(seconds, float) * 1e9).astype("int64").astype("timedelta64[ns]")


def small_cruise(legs, *, ens_s=300.0, z=1.0 + 0j, z_bt=None, current=0j, noise=0.0, seed=0,
                 lat0=10.0, lon0=150.0, gap=None, nan_positions=None, nan_velocity=None,
                 bt="none", bt_block=None, heading=None, attitude=None, attitude_dh=0.5):
    """A small cruise Dataset built directly (no simulator).

    `legs` = [(n_ensembles, speed m/s, course deg), ...], velocity constant per ensemble;
    measured water velocity relative to the ship ``S = (current − U)/z`` in every bin (plus
    white `noise`, m/s); `gap` = (index, ensembles) inserts a time gap; `nan_positions`,
    `nan_velocity`, `bt_block` = (start, stop) ensemble ranges; `bt` in {"none", "all",
    "block", "nan"} with BT ``U/z_bt``; `heading` None (the course) or a constant, degrees;
    `attitude` None (no attitude), "all" or a fraction of ensembles with ``heading_attitude``.
    Positions: the running sum of ``U·T`` as path metres on WGS84. A meridional course (0 or
    180) keeps the longitude exactly constant, so noise-free phases are exactly zero (zero
    scatter to the last bit).
    """
    rng = np.random.default_rng(seed)
    U = np.concatenate([np.full(n, sp * np.exp(1j * np.deg2rad(90.0 - c))) for n, sp, c in legs])
    # meridional legs: exactly zero east velocity
    merid = np.concatenate([np.full(n, c % 180.0 == 0.0) for n, sp, c in legs])
    U = np.where(merid, 1j * U.imag, U)
    n = U.size
    te = ens_s * np.arange(1, n + 1)
    if gap is not None and 0 < gap[0] < n:
        te[gap[0]:] += ens_s * gap[1]
    ts = te - ens_s
    P = np.concatenate([[0j], np.cumsum(U * ens_s)])
    lon, lat = lonlat_from_path_metres(P.real, P.imag, lon0, lat0)
    S = np.repeat(((current - U) / z)[:, None], N_BINS, axis=1)
    if noise:
        S = S + noise * (rng.standard_normal(S.shape) + 1j * rng.standard_normal(S.shape))
    if nan_velocity is not None:
        S[slice(*nan_velocity)] = np.nan
    course = np.rad2deg(np.angle(1j * np.conj(np.where(U == 0, 1j, U)))) % 360.0
    hd = course if heading is None else np.full(n, float(heading))
    data = {
        "time_start": ("time", _t(ts)),
        "u": (("time", "depth_cell"), S.real), "v": (("time", "depth_cell"), S.imag),
        "depth": ("depth_cell", 20.0 + 8.0 * np.arange(N_BINS)),
        "heading": ("time", hd),
        "lon": ("time", lon[1:]), "lat": ("time", lat[1:]),
        "lon_start": ("time", lon[:-1]), "lat_start": ("time", lat[:-1]),
    }
    if nan_positions is not None:
        for name in ("lon", "lat", "lon_start", "lat_start"):
            a = data[name][1].copy()
            a[slice(*nan_positions)] = np.nan
            data[name] = ("time", a)
    if bt != "none":
        X = U / (z if z_bt is None else z_bt)
        if noise:
            X = X + noise * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
        if bt == "block":
            keep = np.zeros(n, bool)
            keep[slice(*bt_block)] = True
            X = np.where(keep, X, np.nan)
        elif bt == "nan":
            X = np.full(n, np.nan + 0j)
        data["bt_u"], data["bt_v"] = ("time", X.real), ("time", X.imag)
        data["bt_depth"] = ("time", np.full(n, 200.0))
    if attitude is not None:
        ha = (hd - attitude_dh) % 360.0
        if attitude != "all":
            ha = np.where(rng.random(n) < float(attitude), ha, np.nan)
        data["heading_attitude"] = ("time", ha)
    return xr.Dataset(data, coords={"time": _t(te), "depth_cell": np.arange(1, N_BINS + 1)},
                      attrs={"yearbase": 2022, "instrument": "nb150", "cruise_id": "degenerate",
                             "ensemble_seconds": ens_s})


def _calibrate(ds, **params):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = calibrate(ds, **params)
    return r, [str(x.message) for x in w if issubclass(x.category, CalibrationQualityWarning)]


# north-south shuttle: station, 6 m/s north, station, 6 m/s south (events +1/-1 each time)
SHUTTLE = [(10, 0.0, 0.0), (12, 6.0, 0.0), (10, 0.0, 0.0), (12, 6.0, 180.0)] * 4 + [(10, 0.0, 0.0)]


# ------------------------------------------------------------------ the named degenerate cases

def test_zero_scatter_gives_exact_result_not_internal_error():
    """Noise-free shuttle on a meridian: every water-track phase is exactly 0 and its SE is 0
    (this raised "estimate 'WT all points' has a zero standard error" before). The result is
    A = 1, φ = 0 with SE 0, and a note that the SE of 0 is a lower limit."""
    r, notes = _calibrate(small_cruise(SHUTTLE))
    assert r.phase_se_deg == 0.0 and r.phase_deg == 0.0
    assert r.amplitude == pytest.approx(1.0, abs=1e-12)
    assert any("zero standard error" in n and "lower limit" in n for n in r.notes)
    assert any("lower limit" in n for n in notes)


def test_zero_scatter_with_bottom_track_and_zero_floors():
    """All bottom track, noise-free, floors set to 0 and the amplitude from BT: every estimate
    is exact; WT and BT agree (A = 1, φ = 0), so the combination is consistent with SE 0."""
    ds = small_cruise(SHUTTLE, bt="all")
    r, _ = _calibrate(ds, combine={"systematic_floor_deg": {"none": 0.0},
                                   "amplitude_from": "bottomtrack"})
    assert r.phase_deg == pytest.approx(0.0, abs=1e-9)
    assert r.amplitude == pytest.approx(1.0, abs=1e-9)
    assert r.combination is not None and r.combination.consistent
    assert r.combination.phase_se_deg == 0.0 and r.combination.exact_labels


def test_exact_estimates_that_disagree_are_inconsistent():
    """Two exact (zero-SE) phases 0.1° apart cannot both be right: chi2 = inf, p = 0."""
    c = combine_phases([("a", 1.0, 0.0), ("b", 1.1, 0.0), ("c", 5.0, 1.0)])
    assert c.phase_deg == pytest.approx(1.05) and c.phase_se_deg == 0.0
    assert not c.consistent and c.chi2 == np.inf and c.p_value == 0.0
    assert c.weights == (0.5, 0.5, 0.0) and c.exact_labels == ("a", "b")
    assert "lower limit" in c.summary()
    with pytest.raises(ValueError, match="negative"):
        combine_phases([("a", 1.0, -0.1)])


def test_final_values_bt_amplitude_with_zero_se():
    """BT-only amplitude when one fit has a zero SE: that fit is exact (weight 1)."""
    rows = [{"label": "segment 1", "segment": 1, "kind": "segment", "heading_source": "none",
             "phase_deg": 0.5, "phase_se_deg": 0.0, "amplitude": 1.002, "amplitude_se": 0.0,
             "start_dday": 1.0},
            {"label": "segment 2", "segment": 2, "kind": "segment", "heading_source": "none",
             "phase_deg": 0.7, "phase_se_deg": 0.1, "amplitude": 1.01, "amplitude_se": 0.001,
             "start_dday": 2.0}]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationQualityWarning)
        fv = final_values(None, rows)
    assert fv.amplitude == 1.002 and fv.amplitude_se == 0.0
    assert any("lower limit" in n for n in fv.notes)


def test_single_event():
    """One water-track event and no bottom track: a clear InsufficientDataError naming the
    water track; with a bottom-track segment the result comes from it, with a note."""
    legs = [(10, 0.0, 0.0), (12, 6.0, 0.0)]
    with pytest.raises(InsufficientDataError, match="neither bottom track nor water track.*kept 0 of 1"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            calibrate(small_cruise(legs, noise=0.01))
    r, _ = _calibrate(small_cruise(legs, noise=0.01, bt="block", bt_block=(11, 22)))
    assert r.bottomtrack is not None and np.isfinite(r.phase_deg) and r.phase_se_deg > 0
    assert any("water track kept 0 of 1 point" in n for n in r.notes)


def test_constant_heading_with_attitude():
    """Gyro and attitude headings constant (a DP-like cruise): the heading correction is a
    constant; the calibration returns finite values."""
    ds = small_cruise(SHUTTLE, noise=0.01, heading=30.0, attitude="all", attitude_dh=0.4)
    r, _ = _calibrate(ds)
    assert np.isfinite(r.phase_deg) and np.isfinite(r.amplitude)


def test_all_bottom_track_single_segment():
    """BT in every ensemble (one segment of the whole cruise) and water track: both used."""
    ds = small_cruise([(3, 0.0, 0.0), (30, 5.0, 40.0), (30, 5.0, 130.0)], ens_s=60.0,
                      noise=0.01, bt="all", z=1.004 * np.exp(1j * np.deg2rad(1.5)))
    r, _ = _calibrate(ds)
    assert r.bottomtrack is not None and len(r.bottomtrack.segments) == 1
    assert r.phase_deg == pytest.approx(1.5, abs=0.1)


def test_all_gaps():
    """No velocity at all: InsufficientDataError; no positions at all: PositionError (a
    CruiseFormatError), both documented."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        n = sum(k for k, _, _ in SHUTTLE)
        with pytest.raises(InsufficientDataError):
            calibrate(small_cruise(SHUTTLE, nan_velocity=(0, n), bt="nan"))
        with pytest.raises(CruiseFormatError):
            calibrate(small_cruise(SHUTTLE, nan_positions=(0, n)))


# ------------------------------------------------------------------ hypothesis over small cruises

@st.composite
def cruises(draw):
    n_legs = draw(st.integers(1, 7))
    legs = [(draw(st.integers(1, 20)), draw(st.sampled_from([0.0, 0.5, 3.0, 6.0, 6.0])),
             draw(st.one_of(st.sampled_from([0.0, 180.0]), st.floats(0.0, 359.0))))
            for _ in range(n_legs)]
    n = sum(k for k, _, _ in legs)
    block = st.tuples(st.integers(0, n), st.integers(1, n)).map(lambda ab: (ab[0], ab[0] + ab[1]))

    def sometimes(strategy):  # None three times in four
        return draw(strategy) if draw(st.integers(0, 3)) == 0 else None

    kw = dict(
        ens_s=draw(st.sampled_from([60.0, 300.0, 300.0])),
        z=draw(st.floats(0.98, 1.02)) * np.exp(1j * np.deg2rad(draw(st.floats(-3.0, 3.0)))),
        current=complex(draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.3, 0.3))),
        noise=draw(st.sampled_from([0.0, 0.0, 0.02])),
        seed=draw(st.integers(0, 2**16)),
        lat0=draw(st.floats(-70.0, 70.0)),
        lon0=draw(st.floats(-179.0, 179.0)),
        gap=sometimes(st.tuples(st.integers(1, max(n - 1, 1)), st.integers(1, 40))),
        nan_positions=sometimes(block),
        nan_velocity=sometimes(block),
        bt=draw(st.sampled_from(["none", "all", "block", "nan"])),
        bt_block=draw(block),
        heading=sometimes(st.floats(0.0, 359.0)),
        attitude=draw(st.sampled_from([None, "all", 0.5, 0.05])),
    )
    return small_cruise(legs, **kw)


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(cruises())
def test_calibrate_returns_or_raises_only_documented_errors(ds):
    """Random small cruises: ``calibrate`` returns finite A and φ with SEs >= 0, or raises a
    documented error (CruiseFormatError family, InsufficientDataError), never a bare
    ValueError or anything else."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            r = calibrate(ds)
        except (CruiseFormatError, InsufficientDataError) as err:
            assert isinstance(err, AdcpkitError) and str(err)
            event(type(err).__name__)
            return
    event("result" + (" (zero SE)" if r.phase_se_deg == 0 else ""))
    assert np.isfinite(r.amplitude) and np.isfinite(r.phase_deg)
    assert r.amplitude_se >= 0 or np.isnan(r.amplitude_se)
    assert r.phase_se_deg >= 0


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(preset=st.sampled_from(["modern", "p10"]), hours=st.floats(1.0, 8.0),
       seed=st.integers(0, 1000), bt=st.booleans(), attitude=st.booleans())
def test_calibrate_on_short_simulated_cruises(preset, hours, seed, bt, attitude):
    """Short simulator cruises with or without a BT run and attitude: same contract."""
    days = hours / 24
    start = 150.0 if preset == "modern" else 284.5
    kw = dict(duration_days=days, bt_runs=((start + 0.2 * days, 12, 300.0),) if bt else ())
    if preset == "p10":
        kw.update(start_dday=start, initial_transit_days=0.0, forced_gaps_dday=(),
                  attitude_online_dday=None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            # (the simulator checks its own output: a short run steering 0-6 degrees can be
            # refused as "radians" by check_cruise, a documented UnitsError)
            ds, _ = adcpkit.simulate.cruise(preset, seed=seed, **kw)
            if not attitude:
                ds = ds.drop_vars([v for v in ds.variables if "attitude" in str(v)])
            r = calibrate(ds)
        except (CruiseFormatError, InsufficientDataError) as err:
            event(type(err).__name__)
            return
    event("result")
    assert np.isfinite(r.amplitude) and np.isfinite(r.phase_deg) and r.phase_se_deg >= 0
