"""The simulator checked against its own specification (method notes §9).

Tolerances come from the sampling error of each statistic; each test says how.
"""

from __future__ import annotations

import numpy as np
import pytest

import adcpkit
from adcpkit.simulate import config_from_preset
from adcpkit.simulate.config import SCHULER_PERIOD_S
from adcpkit.simulate.gyro import schuler_response_deg, steaming_error_deg
from adcpkit.simulate.track import metres_per_degree


def _seconds(td):
    return td.astype("timedelta64[ns]").astype("int64") / 1e9


# ---------------------------------------------------------------------------------- basics

def test_returns_cruise_and_separate_truth(p10_sim):
    ds, truth = p10_sim
    adcpkit.check_cruise(ds)
    for name in ("gyro_error", "dh", "u_ocean_ref", "amplitude", "phase_deg"):
        assert name not in ds.variables and name not in ds.attrs
    for name in ("amplitude", "amplitude_bt", "phase_deg", "transducer_phase_deg",
                 "antenna_offset_deg", "clock_offset_s"):
        assert name in truth.attrs
    assert truth.attrs["phase_deg"] == pytest.approx(2.184 + 0.30)
    assert truth.attrs["amplitude_bt"] == pytest.approx(1.003 * 0.9922)
    np.testing.assert_array_equal(truth["time"].values, ds["time"].values)
    np.testing.assert_allclose(truth["dh"], truth["gyro_error"] - 0.30)


def test_determinism_by_seed():
    a, ta = adcpkit.simulate.cruise("modern", seed=5, duration_days=0.5)
    b, tb = adcpkit.simulate.cruise("modern", seed=5, duration_days=0.5)
    c, _ = adcpkit.simulate.cruise("modern", seed=6, duration_days=0.5)
    for name in ("u", "v", "heading", "lon", "bt_u", "attitude_heading", "fix_lat"):
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    np.testing.assert_array_equal(ta["gyro_error"].values, tb["gyro_error"].values)
    assert not np.allclose(a["u"].values, c["u"].values, equal_nan=True)


def test_unknown_override_is_an_error():
    with pytest.raises(TypeError, match="unknown simulator parameter"):
        adcpkit.simulate.cruise("modern", seed=0, gps_sigma=3)
    with pytest.raises(ValueError, match="preset"):
        adcpkit.simulate.cruise("p11")


# ----------------------------------------------------------------------- schedule and track

def test_p10_schedule(p10_sim):
    """30 days from dday 283, ~4 stations a day, 200-260 acceleration/turn events (§9.2)."""
    ds, truth = p10_sim
    assert float(ds["dday"][0]) == pytest.approx(283.0 + 300 / 86400)
    assert float(ds["dday"][-1]) == pytest.approx(313.0)
    assert 200 <= truth.sizes["event"] <= 260
    assert 3.2 <= truth.sizes["station"] / 28.5 <= 4.5
    hold = _seconds(truth["station_departure"].values - truth["station_arrival"].values) / 3600
    assert hold.min() >= 2.5 - 1e-9 and hold.max() <= 4.5 + 1e-9
    # the line runs north from 5 S and folds at 40 N
    assert float(ds["lat"][0]) == pytest.approx(-5.0, abs=0.1)
    assert 40.0 <= float(ds["lat"].max()) < 41.5
    assert float(ds["lat"][-1]) < float(ds["lat"].max()) - 3


def test_events_visible_in_ship_velocity(p10_sim):
    """A speed-change and turn detector on the true ship velocity (9-ensemble windows, before
    1:3, after 6:8) finds the scheduled events: speed changes > 3 m/s and turns > 60 deg at
    >= 2 m/s, the same thresholds as water tracking."""
    ds, truth = p10_sim
    length = _seconds(ds["time"].values - ds["time_start"].values)
    U = truth["u_ship"].values + 1j * truth["v_ship"].values
    five = length == 300
    n, k, found = U.size, 1, 0
    while k < n - 9:
        if not five[k : k + 9].all():
            k += 1
            continue
        b, a = U[k : k + 3].mean(), U[k + 5 : k + 8].mean()
        turn = abs(np.angle(a / b, deg=True)) > 60 if min(abs(a), abs(b)) >= 2 else False
        if abs(abs(a) - abs(b)) > 3 or turn:
            found += 1
            k += 9
        else:
            k += 1
    assert 200 <= found <= 260
    assert abs(found - truth.sizes["event"]) <= 15


def test_bt_runs_match_table3(p10_sim):
    """Bottom-track runs at the [P10] Table 3 times, with their ensemble counts and lengths."""
    ds, truth = p10_sim
    valid = np.isfinite(ds["bt_u"].values)
    length = _seconds(ds["time"].values - ds["time_start"].values)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], valid.astype(int), [0]])))
    runs = edges.reshape(-1, 2)
    assert len(runs) == 4
    expected = [(284.556308, 21, 300), (284.865752, 48, 60), (312.11056, 71, 60), (312.196563, 163, 60)]
    tstart = ds["time_start"].values
    for (i0, i1), (d0, n, ens) in zip(runs, expected):
        assert i1 - i0 == n
        np.testing.assert_allclose(length[i0:i1], ens)
        start = adcpkit.core.timeutil.dday_from_time(tstart[i0], 1993)
        assert start == pytest.approx(d0, abs=1.0 / 86400)
    # the ship is underway (>= 2 m/s) during bottom tracking
    speed = np.hypot(truth["u_ship"], truth["v_ship"]).values
    assert speed[valid].min() > 2.0


def test_bt_only_within_range(p10_sim):
    ds, truth = p10_sim
    valid = np.isfinite(ds["bt_u"].values)
    depth = truth["bottom_depth"].values
    assert (depth[valid] >= 40).all() and (depth[valid] <= 450).all()
    assert np.isnan(ds["bt_depth"].values[~valid]).all()
    # outside the runs the ocean is deep
    assert np.median(depth[~valid]) > 3000


def test_bt_measurement_model(p10_sim):
    """BT = (1/A_bt) e^{-i(phi + eps)} U_ship + noise (eq. 2.1); noise per ensemble
    sigma_bt/sqrt(N_ping) per component = 0.05/sqrt(46) = 0.0074 m/s for 1-min ensembles."""
    ds, truth = p10_sim
    valid = np.isfinite(ds["bt_u"].values)
    phi = truth.attrs["transducer_phase_deg"]
    pred = (np.exp(-1j * np.deg2rad(phi + truth["gyro_error"].values)) / truth.attrs["amplitude_bt"]
            * (truth["u_ship"].values + 1j * truth["v_ship"].values))
    r = (ds["bt_u"].values + 1j * ds["bt_v"].values - pred)[valid]
    length = _seconds(ds["time"].values - ds["time_start"].values)[valid]
    z = r / (0.05 / np.sqrt(length / 1.3))
    # std of z per component: chi-square sampling error for 2*303 values is ~3 %
    assert np.std(np.concatenate([z.real, z.imag])) == pytest.approx(1.0, abs=0.12)


# ---------------------------------------------------------------------------------- ADCP

def test_ensemble_noise_is_ping_noise_over_sqrt_n():
    """With shear off the measured profile minus the model (2.1) is the ensemble noise, whose
    std per bin and component is 0.30/sqrt(N_good); with N = 230 pings x pg/100 the standardised
    residual has unit variance (sampling error ~1 % for ~10^5 values)."""
    ds, truth = adcpkit.simulate.cruise("p10", seed=3, duration_days=3.0, shear_sigma=0.0,
                                        bt_runs=(), start_dday=283.0)
    phi = truth.attrs["transducer_phase_deg"]
    R = np.exp(-1j * np.deg2rad(phi + truth["gyro_error"].values)) / truth.attrs["amplitude"]
    rel = (truth["u_ocean_ref"].values - truth["u_ship"].values
           + 1j * (truth["v_ocean_ref"].values - truth["v_ship"].values))
    pred = (R * rel)[:, None]
    U = ds["u"].values + 1j * ds["v"].values
    length = _seconds(ds["time"].values - ds["time_start"].values)
    n_good = (length / 1.3)[:, None] * ds["pg"].values / 100.0
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (U - pred) / (0.30 / np.sqrt(n_good))
    zz = z[:, :25][np.isfinite(z[:, :25])]
    assert np.std(np.concatenate([zz.real, zz.imag])) == pytest.approx(1.0, abs=0.05)
    # reference layer (bins 5-20): effective independence 0.67 -> sigma_R ~ 0.006 m/s at 5 min
    S = np.nanmean(U[:, 4:20] - pred, axis=1)
    underway = np.hypot(truth["u_ship"], truth["v_ship"]).values > 4
    assert np.std(S[underway].real) == pytest.approx(0.30 / np.sqrt(230 * 0.9 * 16 * 0.67), rel=0.15)


def test_percent_good_falls_with_range(p10_sim):
    ds, _ = p10_sim
    pg = ds["pg"].values.astype(float)
    profile = np.median(pg, axis=0)
    assert profile[:20].min() >= 85
    assert np.all(np.diff(profile[25:]) <= 1)
    rng_m = ds["depth"].values - 5.0
    assert (profile[rng_m >= 350] == 0).all()
    assert np.isnan(ds["u"].values[:, rng_m >= 350]).all()


# ---------------------------------------------------------------------------------- gyro

def test_schuler_period_in_gyro_error_spectrum():
    """With the other gyro terms off and light damping (e-folding 6 h, so that the resonance
    is sharp: the peak of |H|^2 sits at T_S/sqrt(1 - 2 zeta^2), 0.1 % above T_S), the Welch
    spectrum of the gyro error (2-day segments of a 20-day record, peak refined by a parabola
    through three bins) peaks at the Schuler period 84.4 min to within 3 %."""
    from scipy.signal import welch

    ds, truth = adcpkit.simulate.cruise(
        "p10", seed=4, duration_days=20.0, bt_runs=(), gyro_wander_sigma_deg=0.0,
        gyro_harmonics_deg=(0, 0, 0, 0), steaming_error_factor=0.0, gyro_noise_deg=0.0,
        gyro_offset_deg=0.0, schuler_gain=3.0, schuler_damping_hours=6.0)
    eps = truth["gyro_error"].values
    f, p = welch(eps - eps.mean(), fs=1 / 300.0, nperseg=576)
    i = int(np.argmax(p[1:])) + 1
    a, b, c = np.log(p[i - 1 : i + 2])
    df = f[1] - f[0]
    peak = f[i] + 0.5 * (a - c) / (a - 2 * b + c) * df
    assert SCHULER_PERIOD_S == pytest.approx(84.4 * 60, abs=5)
    assert 1 / peak == pytest.approx(SCHULER_PERIOD_S, rel=0.03)


def test_schuler_step_response():
    """A step of north speed dv excites eps(t) = (gamma dv / omega_d) e^{-zeta omega t}
    sin(omega_d t): period T_S / sqrt(1 - zeta^2), e-folding 1.5 h, and a peak of
    K dv/(Omega R cos lat) x e^{-zeta omega t_p} (omega/omega_d) sin(omega_d t_p)."""
    dt = 1.0
    t = np.arange(0, 8 * 3600.0, dt)
    t0 = 600.0
    v = np.where(t > t0, 6.0, 0.0)
    a = np.gradient(v, dt)
    eps = schuler_response_deg(a, np.zeros_like(t), dt, gain=1.0)
    omega = 2 * np.pi / SCHULER_PERIOD_S
    zeta = 1 / (omega * 5400.0)
    omega_d = omega * np.sqrt(1 - zeta**2)
    tp = np.arctan(omega_d / (zeta * omega)) / omega_d
    expected = (np.rad2deg(6.0 / 464.6) * np.exp(-zeta * omega * tp) * omega / omega_d
                * np.sin(omega_d * tp))
    assert np.max(eps) == pytest.approx(expected, rel=0.01)
    zc = t[1:][np.diff(np.sign(eps)) != 0]
    zc = zc[zc > t0 + 10]
    np.testing.assert_allclose(np.diff(zc[:4]), np.pi / omega_d, rtol=0.01)
    i1 = (t > t0) & (t < t0 + SCHULER_PERIOD_S)
    i2 = (t > t0 + SCHULER_PERIOD_S) & (t < t0 + 2 * SCHULER_PERIOD_S)
    ratio = np.abs(eps[i2]).max() / np.abs(eps[i1]).max()
    assert ratio == pytest.approx(np.exp(-zeta * omega * 2 * np.pi / omega_d), rel=0.05)


def test_steaming_error_values():
    """6 m/s north: 0.74 deg at the equator, 0.85 deg at 30 N (method notes §9.3)."""
    assert steaming_error_deg(np.array([6j]), np.array([0.0]))[0] == pytest.approx(0.74, abs=0.005)
    assert steaming_error_deg(np.array([6j]), np.array([30.0]))[0] == pytest.approx(0.85, abs=0.005)


def test_gyro_error_size(p10_sim):
    """Constant 0.7 deg plus wander (0.3), harmonics, steaming and Schuler: mean ~0.7 deg, std
    a few tenths of a degree."""
    _, truth = p10_sim
    assert float(truth["gyro_error"].mean()) == pytest.approx(0.7, abs=0.35)
    assert 0.2 < float(truth["gyro_error"].std()) < 1.0


# ------------------------------------------------------------------------------- attitude

def test_attitude_online_and_gap_fraction(p10_sim):
    """No attitude before dday 285; afterwards the missing fraction of ensembles matches the
    union of the scheduled outages (within 3 % of ensembles: partial ensembles count either
    way, and QC outliers/reacquisitions remove a few more)."""
    ds, truth = p10_sim
    dday = ds["dday"].values
    ha = ds["heading_attitude"].values
    assert np.isnan(ha[dday < 285.0]).all()
    after = dday >= 285.0 + 1 / 24
    t = ds["time"].values
    in_gap = np.zeros(t.size, bool)
    for g0, g1 in zip(truth["gap_start"].values, truth["gap_end"].values):
        in_gap |= (t > g0) & (t <= g1 + np.timedelta64(300, "s"))
    expected = in_gap[after].mean()
    assert np.isnan(ha[after]).mean() == pytest.approx(expected, abs=0.03)
    # the notes' design: 5 long gaps of 8-16 h, ~2 short gaps a day, 2 forced gaps
    long_ = _seconds(truth["gap_end"].values - truth["gap_start"].values) > 8 * 3600 - 1
    assert long_.sum() >= 5
    assert 0.05 < np.isnan(ha[after]).mean() < 0.35


def test_attitude_heading_accuracy(p10_sim):
    """Where present, gyro - attitude heading equals the true dh to within the attitude noise
    averaged over an ensemble (0.05 deg/sqrt(n)), except ensembles where the heading slews
    while samples are missing (the averaging-window mismatch the heading stage must handle)."""
    ds, truth = p10_sim
    dh = ((ds["heading"] - ds["heading_attitude"] + 180) % 360 - 180).values
    err = (dh - truth["dh"].values)[np.isfinite(dh)]
    assert np.median(np.abs(err)) < 0.01
    assert np.mean(np.abs(err) < 0.05) > 0.97


def test_attitude_stream_and_qc_fields(p10_sim):
    ds, _ = p10_sim
    for name in ("attitude_heading", "attitude_gyro_heading", "attitude_mrms", "attitude_brms",
                 "attitude_reacq"):
        assert ds[name].dims == ("attitude_time",)
    flagged = (ds["attitude_mrms"] > 0.015) | (ds["attitude_brms"] > 0.2)
    # 0.5 % outliers, 80 % of them flagged by mrms/brms
    assert 0.002 < float(flagged.mean()) < 0.007
    d = ((ds["attitude_gyro_heading"] - ds["attitude_heading"] + 180) % 360 - 180)
    good = ~flagged & (ds["attitude_reacq"] == 0)
    bad = d[flagged] - float(d[good].median())
    assert float(np.abs(bad).median()) > 0.9  # flagged samples carry 1-5 deg errors


def test_modern_attitude_posmv(modern_sim):
    ds, _ = modern_sim
    assert "attitude_acc_heading" in ds and "attitude_gams" in ds
    assert float(np.isfinite(ds["heading_attitude"]).mean()) > 0.9


# ---------------------------------------------------------------------------------- GPS

def _fix_errors(ds, truth):
    hx, hy = metres_per_degree(truth["lat_true"].values)
    ex = (ds["lon"].values - truth["lon_true"].values) * hx
    ey = (ds["lat"].values - truth["lat_true"].values) * hy
    return ex, ey


def test_gps_error_sigma_and_correlation(p10_sim):
    """AR(1) fix error, sigma 30 m and tau 180 s per component: at 5-min fix spacing the lag-1
    correlation is exp(-300/180) = 0.19. With ~8600 fixes the std is known to ~2 % and the
    correlation to ~0.02."""
    ds, truth = p10_sim
    ex, ey = _fix_errors(ds, truth)
    five = _seconds(ds["time"].values - ds["time_start"].values) == 300
    for e in (ex, ey):
        assert np.std(e) == pytest.approx(30.0, rel=0.06)
        r = np.corrcoef(e[:-1][five[1:]], e[1:][five[1:]])[0, 1]
        assert r == pytest.approx(np.exp(-300 / 180), abs=0.05)


def test_modern_gps(modern_sim):
    """1-s fixes, sigma 3 m, tau 60 s: lag-1 correlation exp(-1/60) = 0.983."""
    ds, truth = modern_sim
    assert np.all(np.diff(ds["fix_time"].values).astype("timedelta64[ms]").astype(int) == 1000)
    ex, ey = _fix_errors(ds, truth)
    assert np.std(ex) == pytest.approx(3.0, rel=0.25)  # 2.5 days = 3600 tau: ~5 % sampling, x
    fx = (ds["fix_lon"].values - ds["fix_lon"].values.mean())
    d = np.diff(fx) * metres_per_degree(float(ds["lat"].mean()))[0]
    # first differences of an AR(1): var = 2 sigma^2 (1 - rho) on top of the ship's motion
    d = d - np.convolve(d, np.ones(61) / 61, mode="same")
    assert np.std(d[100:-100]) == pytest.approx(3.0 * np.sqrt(2 * (1 - np.exp(-1 / 60))), rel=0.25)


def test_clock_offset_and_lever_arm():
    """A fix stamped t is taken at t + clock_offset_s; the antenna sits at -lever_arm from the
    transducer (starboard, forward), rotated by the heading."""
    kw = dict(duration_days=0.3, gps_sigma_m=1e-6, bt_runs=())
    base, truth = adcpkit.simulate.cruise("modern", seed=9, **kw)
    shifted, t2 = adcpkit.simulate.cruise("modern", seed=9, clock_offset_s=30.0, **kw)
    assert t2.attrs["clock_offset_s"] == 30.0
    hx, hy = metres_per_degree(base["lat"].values)
    disp = np.hypot((shifted["lon"] - base["lon"]).values * hx, (shifted["lat"] - base["lat"]).values * hy)
    speed = np.hypot(truth["u_ship"], truth["v_ship"]).values
    steady = speed > 5.99  # whole ensemble at transit speed, so 30 s of track is 180 m
    assert steady.sum() > 20
    np.testing.assert_allclose(disp[steady], 30.0 * speed[steady], rtol=0.01)
    arm, _ = adcpkit.simulate.cruise("modern", seed=9, lever_arm_m=(1.0, -30.0), **kw)
    off = np.hypot((arm["lon"] - base["lon"]).values * hx, (arm["lat"] - base["lat"]).values * hy)
    np.testing.assert_allclose(off, np.hypot(1.0, 30.0), rtol=1e-3)


def test_presets_differ_as_documented():
    p10 = config_from_preset("p10")
    modern = config_from_preset("modern")
    assert (p10.instrument, p10.bin_m, p10.gps_sigma_m, p10.fix_interval_s) == ("nb150", 8.0, 30.0, None)
    assert (modern.instrument, modern.bin_m, modern.gps_sigma_m, modern.fix_interval_s) == ("os75nb", 16.0, 3.0, 1.0)
    assert modern.small_scale_sigma == 0.035


def test_survey_pattern_turns_at_transit_speed():
    """``survey_patterns=((dday, hours, n),)``: n equally spaced 90° lawnmower turns at transit
    speed (+90, +90, −90, −90: headings 0 → 90 → 180 → 90 → 0 about the line course), no station
    inside the window, and the same cruise as before outside it when the option is off."""
    kw = dict(duration_days=1.5, dt=5.0, bt_runs=(), initial_transit_days=0.05,
              attitude_online_dday=None, n_long_gaps=0, forced_gaps_dday=())
    ds, truth = adcpkit.simulate.cruise("p10", seed=4, survey_patterns=((283.5, 10.0, 4),), **kw)
    dday = truth["dday"].values
    win = (dday > 283.5 + 0.3 / 24) & (dday < 283.5 + 9.7 / 24)
    speed = np.hypot(truth["u_ship"].values, truth["v_ship"].values)[win]
    assert speed.min() > 5.0
    h = truth["heading_true"].values[win]
    legs = [h[(dday[win] > 283.5 + (2 * k + 0.5) / 24) & (dday[win] < 283.5 + (2 * k + 1.5) / 24)].mean()
            for k in range(5)]
    steps = np.diff(legs)
    assert np.allclose(steps, [90, 90, -90, -90], atol=1.0), steps
    st = truth["station_arrival"].values.astype("datetime64[ns]")
    t0 = ds["time"].values[0] + np.timedelta64(int((283.5 - 283.0) * 86400e9), "ns")
    assert not np.any((st > t0 - np.timedelta64(600, "s")) & (st < t0 + np.timedelta64(10 * 3600, "s")))
    plain, _ = adcpkit.simulate.cruise("p10", seed=4, **kw)
    default, _ = adcpkit.simulate.cruise("p10", seed=4, survey_patterns=(), **kw)
    assert np.array_equal(plain["heading"].values, default["heading"].values)


def test_cruise_ending_before_attitude_comes_online():
    """The p10 preset's attitude comes online two days in (dday 285: a late start); a shorter
    cruise is all gyro, not an error."""
    ds, truth = adcpkit.simulate.cruise("p10", seed=1, duration_days=0.5)
    assert ds.sizes["time"] == truth.sizes["time"] > 100
    assert not np.isfinite(ds["heading_attitude"].values).any()


# ------------------------------------------------------------------------------------------
# gyro-error families of other forms and attitude multipath (issue 18 §2)
# ------------------------------------------------------------------------------------------

def _quiet_gyro(dt=5.0, **over):
    """p10 config on a `dt`-s grid whose gyro error holds only the family under test (no
    noise, no wander, no harmonics, no constant unless given)."""
    base = dict(dt=dt, gyro_noise_deg=0.0, gyro_wander_sigma_deg=0.0, gyro_harmonics_deg=(0.0, 0.0, 0.0, 0.0),
                gyro_offset_deg=0.0, steaming_error_factor=0.0, schuler_gain=0.0)
    base.update(over)
    return config_from_preset("p10", **base)


def _north_step(hours=8.0, dt=5.0, speed=5.0, at_hours=1.0):
    """Grid times (s), heading 0 and a ship that starts steaming north at `speed` (m/s)."""
    t = np.arange(0.0, hours * 3600.0, dt)
    u = np.where(t >= at_hours * 3600.0, 1j * speed, 0j)
    return t, np.zeros(t.size), u, np.full(t.size, 30.0)


def test_gyro_families_default_is_ou_and_unknown_kind_fails():
    """The default family is the §9.3 OU wander + Schuler; an unknown kind is a clear error."""
    from adcpkit.simulate.gyro import gyro_error

    cfg = config_from_preset("p10")
    assert cfg.gyro_wander_kind == "ou" and cfg.gyro_motion_kind == "schuler"
    assert cfg.attitude_multipath_deg == 0.0 and cfg.gyro_restarts == ()
    t, h, u, lat = _north_step(hours=1.0)
    for bad in (dict(gyro_wander_kind="brownian"), dict(gyro_motion_kind="kalman")):
        with pytest.raises(ValueError, match="must be one of"):
            gyro_error(config_from_preset("p10", **bad), t, h, u, lat, np.random.default_rng(0))


def test_random_walk_variance_grows_linearly():
    """Random-walk wander: Var ε_w(t) = σ²·t/1 h from 0 at the start.

    4000 independent paths of 0.1°/√h: the sample variance at 2, 8 and 24 h has a relative SE
    of √(2/4000) = 2.2 %; bound 4 SE = 9 %. The OU default, by contrast, is stationary.
    """
    from adcpkit.simulate.gyro import random_walk

    rng = np.random.default_rng(18)
    dt, n, paths, s = 60.0, 24 * 60 + 1, 4000, 0.1
    x = np.array([random_walk(n, dt, s, rng) for _ in range(paths)])
    assert np.all(x[:, 0] == 0.0)
    tol = 4 * np.sqrt(2.0 / paths)
    for hours in (2, 8, 24):
        var = np.var(x[:, int(hours * 60)])
        assert abs(var / (s**2 * hours) - 1.0) < tol, (hours, var)


def test_random_walk_selected_through_simconfig():
    """``gyro_wander_kind="random_walk"`` puts a random walk into the gyro error's wander part."""
    from adcpkit.simulate.gyro import gyro_error

    t, h, u, lat = _north_step(hours=48.0, dt=60.0)
    cfg = _quiet_gyro(dt=60.0, gyro_wander_kind="random_walk", gyro_wander_walk_deg_per_sqrt_hour=0.2)
    var = []
    for seed in range(300):
        g = gyro_error(cfg, t, h, u, lat, np.random.default_rng(seed))
        assert np.array_equal(g.total, g.wander)
        var.append(g.wander[[len(t) // 4, len(t) - 1]])
    v = np.var(np.array(var), axis=0)
    # 12 h vs 48 h: a ratio of 4 (OU with τ 12 h would give 1.25); relative SE √(4/300) = 12 %
    assert 2.8 < v[1] / v[0] < 5.2, v


def test_sinusoid_wander_is_a_few_lines_of_the_given_rms():
    """Sinusoid wander: exactly n sinusoids with periods in the given range and total rms σ.

    Over 40 days (≥ 20 periods of the slowest) the mean square is σ² within the cross terms'
    leakage (≈ period/span); bound 15 %. Least squares on the drawn periods leaves nothing.
    """
    from adcpkit.simulate.gyro import sinusoid_wander

    t = np.arange(0.0, 40 * 86400.0, 300.0)
    rng = np.random.default_rng(3)
    x = sinusoid_wander(t, 0.4, 3, (6.0, 48.0), rng)
    assert abs(np.mean(x**2) / 0.16 - 1.0) < 0.15
    rng = np.random.default_rng(3)
    periods = np.exp(rng.uniform(np.log(6.0), np.log(48.0), 3)) * 3600.0
    X = np.column_stack([f(2 * np.pi * t / p) for p in periods for f in (np.sin, np.cos)])
    r = x - X @ np.linalg.lstsq(X, x, rcond=None)[0]
    assert np.abs(r).max() < 1e-9


@pytest.mark.parametrize("zeta", [0.3, 0.6, 1.0])
def test_settling_steaming_error_lags_through_schuler_dynamics(zeta):
    """With k_s = 1 and ballistic gain 0 the whole steaming error reaches the gyro through its
    damped Schuler dynamics: nothing at once, the second-order step response after.

    Analytic step response of ``y'' + 2ζωy' + ω²y = ω²S``: overshoot exp(−πζ/√(1−ζ²)) at
    t = T/(2√(1−ζ²)) (ζ < 1), 1 − (1 + ωt)e^{−ωt} for ζ = 1. Bounds: 1 % of the step (the
    5-s grid and the zero-order hold).
    """
    from adcpkit.simulate.gyro import gyro_error

    t, h, u, lat = _north_step(hours=10.0)
    cfg = _quiet_gyro(gyro_motion_kind="settling", steaming_error_factor=1.0, gyro_ballistic_gain=0.0,
                      gyro_damping_ratio=zeta)
    g = gyro_error(cfg, t, h, u, lat, np.random.default_rng(0))
    S = steaming_error_deg(u, lat)
    step = S[-1]
    after = t >= 3600.0
    i0 = np.flatnonzero(after)[0]
    assert abs(g.total[i0]) < 0.01 * abs(step)  # lags: nothing reaches the gyro at once
    assert abs(g.total[-1] / step - 1.0) < 0.01  # settled on the steaming error
    w = 2 * np.pi / SCHULER_PERIOD_S
    y = g.total[after] / step
    tt = t[after] - 3600.0
    if zeta < 1:
        wd = w * np.sqrt(1 - zeta**2)
        assert abs(y.max() - (1 + np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)))) < 0.01
        assert abs(tt[np.argmax(y)] - np.pi / wd) < 0.02 * np.pi / wd
    else:
        k = np.searchsorted(tt, SCHULER_PERIOD_S / 4)
        assert abs(y[k] - (1 - (1 + w * tt[k]) * np.exp(-w * tt[k]))) < 0.01
        assert y.max() <= 1.0 + 1e-6


def test_ballistic_gain_off_the_matched_one():
    """A ballistic deflection b·ΔS at once: the error jumps by (k_s + b − 1)·ΔS at the speed
    change and decays to k_s·ΔS; the matched gyro (b = 1) has no transient at all."""
    from adcpkit.simulate.gyro import gyro_error

    t, h, u, lat = _north_step(hours=12.0)
    S = steaming_error_deg(u, lat)
    i0 = np.flatnonzero(t >= 3600.0)[0]
    for b, ks in ((1.0, 0.3), (0.4, 0.3), (1.8, 0.0)):
        cfg = _quiet_gyro(gyro_motion_kind="settling", steaming_error_factor=ks, gyro_ballistic_gain=b,
                          gyro_damping_ratio=0.7)
        g = gyro_error(cfg, t, h, u, lat, np.random.default_rng(0))
        assert abs(g.total[i0] - (ks + b - 1.0) * S[i0]) < 0.01 * abs(S[i0]), b
        assert abs(g.total[-1] - ks * S[-1]) < 0.01 * abs(S[-1]), b
        if b == 1.0:
            assert np.allclose(g.total, ks * S, atol=1e-9)


def test_heading_lag_and_turn_hysteresis():
    """Heading-dependent error with a lag: after a 90° turn the harmonic error moves to its new
    value with the e-folding time; the hysteresis is +h after a right turn, −h after a left one,
    held while the course is steady."""
    from adcpkit.simulate.gyro import gyro_error

    dt = 5.0
    t = np.arange(0.0, 6 * 3600.0, dt)
    turn = np.clip((t - 3600.0) / 180.0, 0.0, 1.0) * 90.0  # right turn 0 → 90° over 3 min at 1 h
    back = np.clip((t - 4 * 3600.0) / 180.0, 0.0, 1.0) * 90.0  # left turn back at 4 h
    h = turn - back
    u = np.zeros(t.size, complex)
    lat = np.full(t.size, 30.0)
    tau_min = 20.0
    cfg = _quiet_gyro(gyro_harmonics_deg=(0.5, 0.0, 0.0, 0.0), gyro_heading_lag_minutes=tau_min)
    g = gyro_error(cfg, t, h, u, lat, np.random.default_rng(0))
    # sin h goes 0 → 1 at 1 h; one e-folding after the end of the turn it is ≈ (1 − e⁻¹)·0.5
    k = np.searchsorted(t, 3600.0 + 180.0 + tau_min * 60.0)
    assert 0.5 * (1 - np.exp(-1)) - 0.03 < g.total[k] < 0.5 * (1 - np.exp(-1)) + 0.05
    assert abs(g.total[np.searchsorted(t, 3.9 * 3600)] - 0.5) < 0.01
    cfg = _quiet_gyro(gyro_turn_hysteresis_deg=0.2)
    g = gyro_error(cfg, t, h, u, lat, np.random.default_rng(0))
    assert np.all(g.total[t < 3600.0] == 0.0)
    assert abs(g.total[np.searchsorted(t, 3.9 * 3600)] - 0.2) < 0.005  # after the right turn
    assert abs(g.total[-1] + 0.2) < 0.005  # after the left turn


def test_gyro_restart_step():
    """``gyro_restarts``: the error steps by the given amount at the restart time."""
    from adcpkit.simulate.gyro import gyro_error

    cfg = _quiet_gyro(gyro_restarts=((283.0 + 2.0 / 24, 0.6), (283.0 + 5.0 / 24, -0.25)))
    t, h, u, lat = _north_step(hours=8.0, speed=0.0)
    g = gyro_error(cfg, t, h, u, lat, np.random.default_rng(0))
    hours = t / 3600.0
    assert np.all(g.total[hours < 2] == 0.0)
    assert np.allclose(g.total[(hours >= 2) & (hours < 5)], 0.6)
    assert np.allclose(g.total[hours >= 5], 0.35)


def _attitude_errors(**over):
    """Per-sample accurate-heading error of the attitude stream (truth and antenna offset
    removed) on a steady 1-day course with no gaps, outliers or reacquisitions."""
    from types import SimpleNamespace

    from adcpkit.simulate.sensors import attitude_stream, ensembles_from_edges

    cfg = config_from_preset("p10", attitude_online_dday=None, short_gaps_per_day=0.0, n_long_gaps=0,
                             qc_outlier_fraction=0.0, **over)
    t = np.arange(0.0, 86400.0 + 5.0, 5.0)
    kin = SimpleNamespace(t=t, heading=np.full(t.size, 45.0))
    ens = ensembles_from_edges(np.arange(0.0, 86400.0 + 1.0, 300.0), 5.0)
    att = attitude_stream(cfg, kin, np.full(t.size, 45.5), ens, np.random.default_rng(7))
    return ((att["heading"] - 45.0 - cfg.antenna_offset_deg + 180.0) % 360.0) - 180.0


def test_attitude_multipath_is_ar1():
    """``attitude_multipath_deg``: an AR(1) on top of the white noise, correlation e^{−lag/τ}.

    1 day at 2 Hz with τ = 60 s: ≈ 1440 e-folding times, so the variance has a relative SE of
    about √(2·2/1440)·... ≈ 5 %; bounds 20 % on the variance and ±0.08 on the correlation at
    one τ (e⁻¹ = 0.37). Without multipath the errors are white (lag-1 correlation within
    4/√n of 0).
    """
    e = _attitude_errors(attitude_noise_deg=0.02, attitude_multipath_deg=0.1, attitude_multipath_tau_s=60.0)
    assert abs(np.var(e) / (0.02**2 + 0.1**2) - 1.0) < 0.2
    lag = 120  # samples at 2 Hz = 60 s
    r = np.corrcoef(e[:-lag], e[lag:])[0, 1] * (0.02**2 + 0.1**2) / 0.1**2
    assert abs(r - np.exp(-1.0)) < 0.08
    w = _attitude_errors(attitude_noise_deg=0.05)
    assert abs(np.std(w) / 0.05 - 1.0) < 0.02
    assert abs(np.corrcoef(w[:-1], w[1:])[0, 1]) < 4 / np.sqrt(w.size)
# ------------------------------------------------- error structures of other forms (issue 18)

LAWNMOWER_FAST = dict(dt=5.0, attitude_output_interval_s=None)


@pytest.fixture(scope="module")
def lawnmower_sim():
    """The lawnmower preset (2 days, one 10-line survey), seed 0, on a 5-s grid."""
    return adcpkit.simulate.cruise("lawnmower", seed=0, **LAWNMOWER_FAST)


def test_lawnmower_survey_geometry(lawnmower_sim):
    """``lawnmower_surveys=((dday, 10),)``: 10 lines of 28 km at transit speed, joined by pairs
    of 90° turns the same way (right-right, then left-left) with 6-km crossing legs, turn
    rates within 0.2-0.45 deg/s, the turn back onto the course after the last line (18 + 1
    turns in the truth's schedule), no station inside, and 2-min ensembles, a 29-m lever arm
    and A varying with depth in the preset. Tolerances: the 5-s grid (one step of a turn at
    0.45 deg/s is 2.25 deg) and the 10-s sampling of the heading below."""
    ds, truth = lawnmower_sim
    cfg = config_from_preset("lawnmower")
    assert cfg.ensemble_seconds == 120.0 and cfg.lever_arm_m == (1.0, -29.0)
    assert cfg.amplitude_slope_per_100m == 0.003 and truth.attrs["amplitude_slope_per_100m"] == 0.003
    assert np.median(_seconds(ds["time"].values - ds["time_start"].values)) == 120.0
    from adcpkit.simulate.track import lawnmower_duration_s
    t0 = (150.25 - cfg.start_dday) * 86400
    t1 = t0 + lawnmower_duration_s(cfg, 10)
    ev_t = _seconds(truth["event_time"].values - np.datetime64("2024-01-01", "ns")) - (cfg.start_dday) * 86400
    inside = (ev_t > t0) & (ev_t < t1)
    kinds = truth["event_kind"].values[inside]
    assert np.all(np.abs(kinds) == 2) and kinds.size == 19
    np.testing.assert_array_equal(np.sign(kinds[:18]), np.tile([1, 1, -1, -1], 5)[:18])
    arr = _seconds(truth["station_arrival"].values - np.datetime64("2024-01-01", "ns")) - cfg.start_dday * 86400
    dep = _seconds(truth["station_departure"].values - np.datetime64("2024-01-01", "ns")) - cfg.start_dday * 86400
    assert not np.any((arr < t1) & (dep > t0))
    # speed and heading along the survey: constant speed, courses base and base + 180 on the
    # lines, base + 90 on the crossings; turn durations give the rates
    from adcpkit.simulate.track import kinematics
    rng = np.random.default_rng(np.random.SeedSequence(0).spawn(7)[0])
    kin = kinematics(cfg.replace(**LAWNMOWER_FAST), rng)
    w = (kin.t > t0) & (kin.t < t1 - 900)
    assert np.allclose(np.abs(kin.u_ship[w]), cfg.transit_speed, atol=1e-9)
    rate = np.abs(np.diff(kin.heading[w])) / 5.0
    turning = np.r_[False, rate > 1e-6, False]
    starts = np.flatnonzero(np.diff(turning.astype(int)) == 1)   # first step of each turn
    ends = np.flatnonzero(np.diff(turning.astype(int)) == -1)    # one past its last step
    tw = kin.t[w]
    angle = np.array([kin.heading[w][e] - kin.heading[w][s] for s, e in zip(starts, ends)])
    dur = tw[ends] - tw[starts]
    pair_turns = np.abs(np.abs(angle) - 90.0) < 1e-6
    assert pair_turns.sum() == 18
    rates = 90.0 / dur[pair_turns]            # the knots fall between grid steps: ±5 s
    assert np.all(rates <= 90.0 / (90.0 / 0.45 - 10.0)) and np.all(rates >= 90.0 / (90.0 / 0.2 + 10.0))
    # the crossing legs are 6 km (1000 s at 6 m/s) between the end of one turn and the start of
    # the next; the lines 28 km (4667 s)
    gaps = tw[starts[1:]] - tw[ends[:-1]]
    assert np.sum(np.abs(gaps - 1000.0) <= 10.0) == 9
    assert np.sum(np.abs(gaps - 28e3 / 6.0) <= 10.0) in (8, 9)


def test_lawnmower_slope_moves_the_side_lobe_through_the_reference_layer(lawnmower_sim):
    """Over the survey the water depth follows the 250-600 m slope (±10 % undulation), so the
    side-lobe cut (85 % of the depth) removes deep reference bins over the shallow part: the
    layer's depth changes along the track, which ``watertrack``'s common bins handle."""
    ds, truth = lawnmower_sim
    from adcpkit.core.reflayer import reference_layer
    dday = truth["dday"].values
    survey = (dday > 150.3) & (dday < 150.9)
    depth = truth["bottom_depth"].values[survey]
    assert 0.9 * 250.0 <= depth.min() and depth.max() <= 1.1 * 600.0 and np.ptp(depth) > 250.0
    n_bins = reference_layer(ds)["ref_n_bins"].values
    assert np.all(n_bins[~survey & (truth["bottom_depth"].values > 1000)] == 16)
    assert (n_bins[survey] < 16).mean() > 0.2 and n_bins[survey].min() >= 3


def test_new_options_off_by_default_and_not_recorded():
    """The error-structure options of issue 18 are off by default, and a default run records
    none of them (the samples' recorded configuration stays what a default run gives)."""
    import json
    cfg = config_from_preset("p10")
    assert (cfg.gps_noise_model, cfg.ocean_model, cfg.lawnmower_surveys) == ("ar1", "modes", ())
    _, truth = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.2, bt_runs=())
    rec = json.loads(truth.attrs["config_json"])
    for name in ("gps_noise_model", "ocean_model", "lawnmower_surveys", "ocean_spectrum_slope"):
        assert name not in rec
    same, _ = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.2, bt_runs=(), gps_noise_model="ar1",
                                      ocean_model="modes")
    base, _ = adcpkit.simulate.cruise("modern", seed=1, duration_days=0.2, bt_runs=())
    np.testing.assert_array_equal(same["fix_lon"].values, base["fix_lon"].values)
    np.testing.assert_array_equal(same["u"].values, base["u"].values)
    with pytest.raises(ValueError, match="gps_noise_model"):
        adcpkit.simulate.cruise("modern", seed=1, duration_days=0.1, gps_noise_model="pink")
    with pytest.raises(ValueError, match="ocean_model"):
        adcpkit.simulate.cruise("modern", seed=1, duration_days=0.1, ocean_model="eddies")


def _log_slope(x, dt, f_lo, f_hi):
    """Least-squares slope of log(periodogram) against log(frequency) between f_lo and f_hi."""
    f = np.fft.rfftfreq(x.size, dt)
    p = np.abs(np.fft.rfft(x - x.mean())) ** 2
    band = (f >= f_lo) & (f <= f_hi)
    # average the periodogram in log-spaced bins first (each raw value is chi-square(2))
    edges = np.geomspace(f_lo, f_hi, 25)
    k = np.digitize(f[band], edges)
    fm = np.array([f[band][k == j].mean() for j in np.unique(k)])
    pm = np.array([p[band][k == j].mean() for j in np.unique(k)])
    return np.polyfit(np.log(fm), np.log(pm), 1)[0]


def test_gps_noise_on_a_one_second_grid():
    """``gps_noise_model`` "white+ar1": AR(1) (σ, τ) plus white noise per 1-s fix, so the lag-1
    autocorrelation is ``σ² e^{−1/τ}/(σ² + σ_w²)``; "powerlaw": std σ per component and a
    periodogram slope of −α between 10 f₀ and 0.1 Hz. Two days of 1-s values: the std to ~2 %
    (white), the slope to ~0.1 (24 log-spaced bins), the correlation to ~0.01."""
    from adcpkit.simulate.sensors import gps_error_1s
    cfg = config_from_preset("modern", gps_noise_model="white+ar1", gps_sigma_m=3.0, gps_tau_s=60.0,
                             gps_white_sigma_m=1.5)
    e = gps_error_1s(cfg, 172800, np.random.default_rng(1))
    assert e.size == 172800
    for x in (e.real, e.imag):
        assert np.std(x) == pytest.approx(np.hypot(3.0, 1.5), rel=0.1)
        r1 = np.corrcoef(x[:-1], x[1:])[0, 1]
        assert r1 == pytest.approx(9.0 * np.exp(-1 / 60) / (9.0 + 2.25), abs=0.02)
    for alpha in (1.0, 1.5):
        cfg = config_from_preset("p10", gps_noise_model="powerlaw", gps_sigma_m=30.0, gps_tau_s=180.0,
                                 gps_noise_exponent=alpha)
        e = gps_error_1s(cfg, 172800, np.random.default_rng(2))
        f0 = 1 / (2 * np.pi * 180.0)
        for x in (e.real, e.imag):
            assert _log_slope(x, 1.0, 10 * f0, 0.1) == pytest.approx(-alpha, abs=0.15)
        # the std over many independent draws is the configured sigma (one draw's long-memory
        # part makes a single 2-day std uncertain by ~10 %)
        draws = [gps_error_1s(cfg, 20000, np.random.default_rng(s)) for s in range(20)]
        assert np.sqrt(np.mean([np.mean(np.abs(d) ** 2) / 2 for d in draws])) == pytest.approx(30.0, rel=0.1)


def test_ocean_with_a_spectrum():
    """``ocean_model="spectrum"``: eddies with a power-law wavenumber spectrum (rms eddy_rms per
    component) and an internal-wave-like part with an ω⁻² frequency spectrum between f and
    1/(10 min) (rms small_scale_sigma), instead of 40 plane waves and an OU process. Along a
    straight line through the frozen eddy field the wavenumber spectrum has the configured slope
    (the 1-D spectrum of an isotropic power law has the same exponent); the time-varying part
    has the ω⁻² slope and no power above 1/600 Hz. Tolerances: 6 draws of 2000 km (the rms to
    ~20 %, the slope to ~0.3), 4 days of 10-s values."""
    from adcpkit.simulate.ocean import _internal_wave_noise, _spectral_eddies
    cfg = config_from_preset("p10", ocean_model="spectrum", eddy_rms=0.15, ocean_spectrum_slope=2.5,
                             eddy_drift_west=0.0)
    x = np.arange(0.0, 2000e3, 100.0)          # 2000 km east along a line, 100-m steps
    tc = np.zeros(x.size)
    rms = []
    slopes = []
    for seed in range(6):
        u = _spectral_eddies(cfg, tc, x, np.zeros(x.size), np.random.default_rng(seed))
        rms.append(np.mean(u.real ** 2 + u.imag ** 2) / 2)
        slopes.append(_log_slope(u.imag, 100.0, 1 / 200e3, 1 / 5e3))
    assert np.sqrt(np.mean(rms)) == pytest.approx(0.15, rel=0.2)
    assert np.mean(slopes) == pytest.approx(-2.5, abs=0.3)
    cfg = config_from_preset("p10", ocean_model="spectrum", small_scale_sigma=0.02)
    t = np.arange(0.0, 4 * 86400.0, 10.0)
    w = _internal_wave_noise(cfg, t, 30.0, np.random.default_rng(3))
    assert np.sqrt(np.mean(np.abs(w) ** 2) / 2) == pytest.approx(0.02, rel=0.15)
    f = np.fft.rfftfreq(t.size, 10.0)
    p = np.abs(np.fft.rfft(w.real)) ** 2
    assert p[f > 1 / 500].sum() < 1e-3 * p.sum()     # nothing but the truncation's leakage
    assert _log_slope(w.real, 10.0, 1 / 20000, 1 / 1200) == pytest.approx(-2.0, abs=0.3)
    ds, truth = adcpkit.simulate.cruise("p10", seed=3, duration_days=0.5, dt=5.0, ocean_model="spectrum")
    ref = truth["u_ocean_ref"].values + 1j * truth["v_ocean_ref"].values
    assert np.all(np.isfinite(ref)) and 0.02 < np.std(ref.real) < 0.5
