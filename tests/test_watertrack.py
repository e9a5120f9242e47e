"""Water-track calibration (method notes §5, §8.1, §8.4, §10.1, §10.3).

Heading-corrected data in these tests never use ``adcpkit.stages.heading``: the p10 data are corrected
with the ensemble-level attitude ``dh = wrap(heading − heading_attitude)`` where it exists
(source 0) and the simulator's true dh elsewhere (source 2), or with the true dh throughout.
"""

from __future__ import annotations

import dataclasses
import inspect
import io
import warnings

import numpy as np
import pytest
import xarray as xr

import adcpkit
from adcpkit.core.averaging import average_ensembles
from adcpkit.core.geodesy import metres_per_degree_wgs84
from adcpkit.core.rotation import rotate
from adcpkit.exceptions import CalibrationQualityWarning, InsufficientDataError
from adcpkit.report.codas import adcpcal_text, cal_text, wtcal_edited_text
from adcpkit.report.tables import TABLE4_COLUMNS, table4, table4_markdown
from adcpkit.stages.watertrack import (
    CAL_COLUMNS,
    WTPLOT_DTYPE,
    WaterTrackResult,
    edit_points,
    events_from_cal,
    watertrack_calibration,
    watertrack_events,
    watertrack_statistics,
)
from adcpkit.stages.watertrack.editing import edit_mask
from adcpkit.stages.watertrack.events import find_events
from adcpkit.stages.watertrack.options import EditOptions, EventOptions

T_ENS = 300.0


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def synthetic_cruise(amplitude=0.98, phase_deg=2.0, clock_offset_s=30.0, current=0.3 + 0.4j,
                     n_cycles=10, fix_interval_s=10.0, pattern=None, tail=True):
    """Noise-free cruise: steady ocean current, ship velocity piecewise constant per 5-min
    ensemble (jumps on ensemble boundaries), measured water velocity relative to the ship
    ``S = e^{−iφ}/A·(U_ocean − U_ship)`` in every bin, and 10-s fixes whose stamps read
    `clock_offset_s` early (a fix stamped t shows the position at t + clock_offset_s, as the
    simulator's ``clock_offset_s``). One cycle: 12 ensembles on station, accelerate to 6 m/s
    north (+1), 14 ensembles, turn right to east (+2), 14 ensembles, stop (−1)."""
    if pattern is None:
        pattern = [0j] * 12 + [6j] * 14 + [6 + 0j] * 14
    ship = np.array(pattern * n_cycles + ([0j] * 12 if tail else []))
    n = ship.size
    t_end = T_ENS * np.arange(1, n + 1)
    lat0, lon0 = 0.5, 160.0
    # true positions on a 10-s grid, integrated with the WGS84 metric at each step's mid latitude
    # (north legs keep the longitude, east legs the latitude, exactly)
    g = np.arange(-1000.0, t_end[-1] + 1000.0 + 1e-9, 10.0)
    k = np.clip(np.searchsorted(t_end, g[:-1] + 5.0), 0, n)   # ensemble of each 10-s step
    vel = np.where((k < n) & (g[:-1] >= 0), ship[np.minimum(k, n - 1)], 0j) * 10.0
    lat = np.empty(g.size)
    lon = np.empty(g.size)
    lat[0], lon[0] = lat0, lon0
    for i in range(g.size - 1):
        h_y = metres_per_degree_wgs84(lat[i])[1]
        la = lat[i] + vel[i].imag / h_y
        h_x, h_y = metres_per_degree_wgs84(0.5 * (lat[i] + la))
        lat[i + 1] = lat[i] + vel[i].imag / h_y
        lon[i + 1] = lon[i] + vel[i].real / h_x

    def true_pos(ts):
        return np.interp(ts, g, lon), np.interp(ts, g, lat)

    stamps = np.arange(-600.0, t_end[-1] + 600.0 + 1e-9, fix_interval_s)  # multiples of 10 s
    flon, flat = true_pos(stamps + clock_offset_s)
    elon, elat = true_pos(t_end + clock_offset_s)
    slon, slat = true_pos(t_end - T_ENS + clock_offset_s)
    S = np.exp(-1j * np.deg2rad(phase_deg)) / amplitude * (current - ship)
    n_bins = 25
    U = np.repeat(S[:, None], n_bins, axis=1)
    t0 = np.datetime64("2001-06-01T00:00:00", "ns")
    to_t = lambda s: t0 + np.round(np.asarray(s) * 1e9).astype("int64").astype("timedelta64[ns]")
    course = (90.0 - np.rad2deg(np.angle(np.where(ship == 0, 1j, ship)))) % 360
    ds = xr.Dataset(
        {
            "time_start": ("time", to_t(t_end - T_ENS)),
            "depth": ("depth_cell", 10.0 + 8.0 * np.arange(n_bins)),
            "u": (("time", "depth_cell"), U.real),
            "v": (("time", "depth_cell"), U.imag),
            "pg": (("time", "depth_cell"), np.full((n, n_bins), 100, np.int8)),
            "heading": ("time", course),
            "lon": ("time", elon), "lat": ("time", elat),
            "lon_start": ("time", slon), "lat_start": ("time", slat),
            "fix_lon": ("fix_time", flon), "fix_lat": ("fix_time", flat),
        },
        coords={"time": to_t(t_end), "depth_cell": np.arange(1, n_bins + 1),
                "fix_time": to_t(stamps)},
        attrs={"yearbase": 2001, "cruise_id": "synthetic", "ensemble_seconds": T_ENS},
    )
    return adcpkit.core.schema.with_dday(ds)


def attitude_corrected(ds, truth):
    """Heading correction from the ensemble attitude where it exists (source 0), the true dh
    elsewhere (source 2); returns the rotated cruise."""

    class _HC:  # duck-typed like adcpkit.stages.heading.HeadingCorrection (dh, source)
        pass

    dh_att = ((ds["heading"] - ds["heading_attitude"] + 180.0) % 360.0 - 180.0).values
    ok = np.isfinite(dh_att)
    hc = _HC()
    hc.dh = np.where(ok, dh_att, truth["dh"].values)
    hc.source = np.where(ok, 0, 2).astype(np.int8)
    return rotate(ds, dh=hc)


def p10_events_like(n=155, std_a=0.0117, std_ph=0.601, span_days=30.0):
    """A points Dataset with exactly the [P10] 'no Ash. gaps' std (normal quantiles scaled to
    sample std 1, so nothing is edited: max |z| = 2.7 -> 0.032 < 0.04 and 1.6 deg < 3 deg)."""
    from scipy.stats import norm

    q = norm.ppf((np.arange(n) + 0.5) / n)
    rng = np.random.default_rng(1)
    za, zp = rng.permutation(q), rng.permutation(q)
    za, zp = (za - za.mean()) / za.std(ddof=1), (zp - zp.mean()) / zp.std(ddof=1)
    t = 283.0 + span_days * (np.arange(n) + 0.5) / n
    amp = 0.9922 + std_a * za
    ph = 2.504 + std_ph * zp
    cols = {"updn": np.where(np.arange(n) % 2, 1, -1).astype(np.int8), "t": t,
            "nabs": np.full(n, 9), "nfix": np.full(n, 9), "du": np.full(n, 0.1),
            "dv": np.full(n, 6.0), "var": np.full(n, 0.03), "mvar": np.full(n, 0.02),
            "dt": np.zeros(n), "amp": amp, "ph": ph}
    return xr.Dataset({k: ("event", v) for k, v in cols.items()},
                      attrs={"phase_prior_deg": 0.0})


# --------------------------------------------------------------------------------------------
# synthetic unit case and sign tests
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def synthetic():
    return synthetic_cruise()


def test_synthetic_recovers_amplitude_phase_and_time_slip(synthetic):
    """Noise-free: every event gives z = A e^{iφ} up to the metric approximation (positions
    built with one metric at 0.5°N, differenced with the mid-latitude metric: < 1e-5), so A and
    φ within 1e-4 and 0.005°. The time-shift search recovers dt = −30 s (stamps 30 s early, fix
    minus PC): with var_scale="median" the absolute velocity Q is exactly the steady current at
    the true shift (mvar = 0), and −30 is on the 2.5-s grid."""
    ev = watertrack_events(synthetic)
    assert ev.sizes["event"] == 30
    assert ev["updn"].values.tolist() == [1, 2, -1] * 10
    np.testing.assert_allclose(ev["amp"].values, 0.98, atol=1e-4)
    np.testing.assert_allclose(ev["ph"].values, 2.0, atol=0.005)
    np.testing.assert_allclose(ev["dt"].values, -30.0, atol=0.01)
    assert (ev["mvar"].values <= ev["var"].values).all()
    assert ev["mvar"].values.max() < 1e-9
    assert (ev["nabs"].values == 9).all() and (ev["nfix"].values == 9).all()
    # t is the decimal day of the middle fix (window index 4)
    times = synthetic["dday"].values
    np.testing.assert_allclose(ev["t"].values, times[ev["i_start"].values + 4])
    r = watertrack_calibration(synthetic)
    assert r.n_used == r.n_total == 30
    assert r.amplitude == pytest.approx(0.98, abs=1e-4)
    assert r.phase_deg == pytest.approx(2.0, abs=0.005)
    assert r.amplitude_ls == pytest.approx(0.98, abs=1e-4)
    assert r.phase_ls_deg == pytest.approx(2.0, abs=0.005)
    assert r.dt_median_s == pytest.approx(-30.0, abs=0.01)


def test_timslip_variance_contains_the_calibration_step(synthetic):
    """var_scale="none" is the timslip Q = V + S: for an acceleration 0 -> 6 m/s north the
    uncalibrated Q steps by ΔV·(1 − e^{−iφ}/A) between the 4 ensembles before and the 4 after
    the jump, so mvar = |ΔV|²·|1 − e^{−iφ}/A|²/4 (noise-free; the kink argument of the
    variance puts the minimum at the true shift since Re(1 − e^{−iφ}/A) < 0 for A = 0.98).
    With var_scale="median" that step is removed and mvar = 0."""
    raw = watertrack_events(synthetic, var_scale="none")
    acc = raw["updn"].values == 1
    step = abs(6j * (1 - np.exp(-1j * np.deg2rad(2.0)) / 0.98)) ** 2 / 4
    np.testing.assert_allclose(raw["mvar"].values[acc], step, rtol=1e-3)
    np.testing.assert_allclose(raw["dt"].values, -30.0, atol=0.01)
    np.testing.assert_allclose(raw["amp"].values, 0.98, atol=1e-4)  # estimates do not change
    fixed = watertrack_events(synthetic, var_scale=0.98 * np.exp(2j * np.pi / 180))
    assert fixed["mvar"].values.max() < 1e-9
    assert fixed.attrs["var_scale_amplitude"] == pytest.approx(0.98)
    with pytest.raises(ValueError, match="var_scale"):
        watertrack_events(synthetic, var_scale="mean")


def test_shifted_times_options(synthetic):
    """With the sets one ensemble away from the jump a 30-s slip does not bias this noise-free
    case, so "yes", a fixed −30 s and "no" agree; a wrong fixed shift of +400 s (370 s after the true one) moves the set
    boundaries across the jump and biases A by more than 1e-3."""
    no = watertrack_events(synthetic)
    yes = watertrack_events(synthetic, use_shifted_times="yes")
    fixed = watertrack_events(synthetic, use_shifted_times=-30.0)
    np.testing.assert_allclose(yes["amp"].values, no["amp"].values, atol=1e-5)
    np.testing.assert_allclose(fixed["amp"].values, yes["amp"].values, atol=1e-9)
    wrong = watertrack_events(synthetic, use_shifted_times=400.0)
    assert np.abs(wrong["amp"].values - 0.98).max() > 1e-3
    with pytest.raises(ValueError, match="use_shifted_times"):
        watertrack_events(synthetic, use_shifted_times="maybe")


def test_phase_sign_ccw_and_multiply_not_divide():
    """Pitfalls 1, 2: a transducer rotated +3° CCW and speeds 2% low (A = 1.02) give ph = +3
    and amp = 1.02 (not −3, not 1/1.02); applying them with rotate leaves (1, 0)."""
    ds = synthetic_cruise(amplitude=1.02, phase_deg=3.0, n_cycles=4)
    r = watertrack_calibration(ds)
    assert r.phase_deg == pytest.approx(3.0, abs=0.005)
    assert r.amplitude == pytest.approx(1.02, abs=1e-4)
    check = watertrack_calibration(rotate(ds, amplitude=r.amplitude, phase_deg=r.phase_deg))
    assert check.amplitude == pytest.approx(1.0, abs=1e-5)
    assert check.phase_deg == pytest.approx(0.0, abs=1e-3)


def test_uses_ship_velocity_relative_to_water():
    """Pitfall 4: the ADCP side is U_R = −S. (a) du, dv are ΔU_R: accelerating north from rest
    gives dv ≈ +6/A (ship speeds up northward relative to the water), not −6/A. (b) Feeding
    −S (a sign error upstream) turns the phase by 180°. (c) A strong steady current changes
    nothing (the absolute velocity V + S would carry it; using it would be circular)."""
    ds = synthetic_cruise(n_cycles=3)
    ev = watertrack_events(ds)
    acc = ev.isel(event=np.flatnonzero(ev["updn"].values == 1))
    rot = np.exp(-1j * np.deg2rad(2.0)) / 0.98 * 6j
    np.testing.assert_allclose(acc["dv"].values, rot.imag, atol=1e-6)
    np.testing.assert_allclose(acc["du"].values, rot.real, atol=1e-6)
    flipped = ds.assign(u=-ds["u"], v=-ds["v"])
    evf = watertrack_events(flipped, min_n_fixes=9)
    assert np.all(np.abs(np.abs(evf["ph"].values) - 178.0) < 0.01)
    strong = watertrack_events(synthetic_cruise(n_cycles=3, current=-1.0 - 1.0j))
    np.testing.assert_allclose(strong["amp"].values, ev["amp"].values, atol=1e-5)
    np.testing.assert_allclose(strong["ph"].values, ev["ph"].values, atol=1e-3)


def test_phase_prior_unwraps_near_180():
    """Pitfall 9: a transducer mounted backwards (φ = 179°) gives phases straddling ±180; they
    are kept near the prior and the median instead of splitting into +179/−179."""
    ds = synthetic_cruise(phase_deg=179.0, n_cycles=3, clock_offset_s=0.0)
    ev = watertrack_events(ds, phase_prior_deg=180.0)
    np.testing.assert_allclose(ev["ph"].values, 179.0, atol=0.01)
    ev0 = watertrack_events(ds)  # prior 0: still unwrapped about the median
    assert np.ptp(ev0["ph"].values) < 0.1


def test_window_rejects_gaps_and_bad_parameters(synthetic):
    """dtmax: a 10-min hole inside every window removes the events it touches; n_refs must be
    odd and i_ref consistent."""
    drop = np.ones(synthetic.sizes["time"], bool)
    ev = watertrack_events(synthetic)
    drop[ev["i_start"].values[0] + 2] = False   # inside the first event's window
    holed = synthetic.isel(time=np.flatnonzero(drop))
    ev2 = watertrack_events(holed)
    assert ev2.sizes["event"] == ev.sizes["event"] - 1
    with pytest.raises(ValueError, match="odd"):
        watertrack_events(synthetic, n_refs=8)
    with pytest.raises(ValueError, match="i_ref"):
        watertrack_events(synthetic, i_ref=(0, 3, 6, 8))
    ev7 = watertrack_events(synthetic, n_refs=7, i_ref=(1, 2, 5, 6))
    assert ev7.sizes["event"] == 30
    np.testing.assert_allclose(ev7["amp"].values, 0.98, atol=1e-4)


def test_public_signatures_are_the_option_objects():
    """The keyword signatures (which adcpkit.chain.calibration routes parameters by) list the
    fields of EventOptions and EditOptions in order with their defaults; watertrack_calibration
    has every event option but max_fix_gap_s."""
    def keywords(func):
        return [(p.name, p.default) for p in inspect.signature(func).parameters.values()
                if p.kind is p.KEYWORD_ONLY]

    event = [(f.name, f.default) for f in dataclasses.fields(EventOptions)]
    edit = [(f.name, f.default) for f in dataclasses.fields(EditOptions)]
    assert keywords(watertrack_events) == event
    assert keywords(edit_points) == edit
    assert keywords(watertrack_statistics) == edit + [("selection", "all points")]
    cal = keywords(watertrack_calibration)
    assert [p for p in cal if p[0] in dict(event)] == [p for p in event if p[0] != "max_fix_gap_s"]
    assert [p for p in cal if p[0] in dict(edit)] == edit
    assert {p[0] for p in cal} - set(dict(event)) - set(dict(edit)) == {"average_seconds", "source_max", "time_range"}


def test_option_objects_check_and_resolve(synthetic):
    """EventOptions checks its values when made (the errors of watertrack_events) and resolves
    the defaults that depend on others; EditOptions keeps its bounds as tuples; both frozen."""
    opts = EventOptions(n_refs=7, i_ref=[1, 2, 5, 6])
    assert opts.sets == (1, 2, 5, 6) and opts.fixes_needed == 7 and opts.fix_gap_s == 360.0
    assert EventOptions(dtmax=400.0, min_n_fixes=5).fix_gap_s == 400.0
    for bad, match in [({"n_refs": 8}, "odd"), ({"i_ref": (0, 3, 6, 8)}, "i_ref"),
                       ({"use_shifted_times": "maybe"}, "use_shifted_times"), ({"shift_step_s": 0.0}, "shift grid"),
                       ({"schuler_correction": "yes"}, "schuler_correction"),
                       ({"schuler_damping_hours": 0.0}, "schuler_damping_hours")]:
        with pytest.raises(ValueError, match=match):
            EventOptions(**bad)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.n_refs = 9
    assert EditOptions(clip_u=[-5.0, 5.0]).clip_u == (-5.0, 5.0)
    ev = watertrack_events(synthetic, n_refs=7, i_ref=(1, 2, 5, 6))
    xr.testing.assert_identical(find_events(synthetic, opts), ev)
    np.testing.assert_array_equal(edit_mask(ev, EditOptions(clip_var=0.01)), edit_points(ev, clip_var=0.01))


def test_steady_threshold_rejects_ramps_spilling_into_the_sets():
    """Pitfall 16: a 3-ensemble ramp (0 -> 2 -> 4 -> 6 m/s) puts 4 m/s into the after set; CODAS
    accepts the event (biased sets), steady_thresh = 0.5 m/s (rms about the set mean, here
    0.94 m/s) rejects it, and leaves clean jumps alone."""
    ramp = [0j] * 12 + [2j, 4j] + [6j] * 14 + [0j] * 12
    ds = synthetic_cruise(pattern=ramp, n_cycles=2, tail=False)
    ev = watertrack_events(ds)
    assert (ev["updn"].values == 1).sum() == 2
    ev_s = watertrack_events(ds, steady_thresh=0.5)
    assert (ev_s["updn"].values == 1).sum() == 0
    clean = synthetic_cruise(n_cycles=2)
    assert watertrack_events(clean, steady_thresh=0.5).sizes["event"] == watertrack_events(clean).sizes["event"]


# --------------------------------------------------------------------------------------------
# the p10 sample
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def p10_sample():
    ds = adcpkit.open_sample("p10")
    truth = adcpkit.open_sample("p10", truth=True)
    return ds, attitude_corrected(ds, truth), truth


@pytest.fixture(scope="module")
def p10_results(p10_sample):
    ds, corrected, truth = p10_sample
    return watertrack_calibration(corrected), watertrack_calibration(ds), truth


def test_p10_no_gap_scatter_keep_rate_and_truth(p10_results):
    """Method notes §10.3 item 4 (P10 preset, 16-seed ±3 sd bands): no-gap std A in
    [0.0095, 0.0135], std φ in [0.55°, 0.76°], keep-rate in [0.82, 1.0], here with the adcpkit
    defaults (clip_var 0.05 on the scaled variance). Mean A and φ within 3 SE of truth
    (A, φ + β): SE = s/√N ≈ 0.011/√198 = 0.0008 and 0.66°/√198 = 0.047°; the attitude
    correction leaves no excess phase noise (§5.8), and events are hours apart (SE not
    inflated)."""
    rotated, _, truth = p10_results
    nog = rotated.subset(source_max=1)
    assert 0.0095 <= nog.amplitude_std <= 0.0135
    assert 0.55 <= nog.phase_std_deg <= 0.76
    assert 0.82 <= nog.keep_rate <= 1.0
    assert 150 <= nog.n_total <= 260
    assert abs(nog.amplitude - truth.attrs["amplitude"]) < 3 * nog.amplitude_se
    assert abs(nog.phase_deg - truth.attrs["phase_deg"]) < 3 * nog.phase_se_deg
    assert abs(rotated.amplitude - truth.attrs["amplitude"]) < 3 * rotated.amplitude_se
    assert abs(rotated.phase_deg - truth.attrs["phase_deg"]) < 3 * rotated.phase_se_deg
    # the pooled LS and the median agree with the mean within their SEs
    assert abs(nog.phase_ls_deg - nog.phase_deg) < 3 * nog.phase_ls_se_deg
    assert abs(nog.amplitude_median - nog.amplitude) < 3 * nog.amplitude_median_se


def test_p10_codas_variance_settings_meet_the_same_bands(p10_sample):
    """The timslip variance with [P10]'s clip_var 0.07 (the §9.8 configuration behind the
    bands) meets them too; with the pycurrents 0.05 it keeps far fewer points (selection on
    the uncalibrated step, module docstring), which is why var_scale="median" is the default."""
    _, corrected, truth = p10_sample
    nog = watertrack_calibration(corrected, clip_var=0.07, var_scale="none").subset(source_max=1)
    assert 0.0095 <= nog.amplitude_std <= 0.0135
    assert 0.55 <= nog.phase_std_deg <= 0.76
    assert 0.82 <= nog.keep_rate <= 1.0
    assert abs(nog.phase_deg - truth.attrs["phase_deg"]) < 3 * nog.phase_se_deg
    tight = watertrack_calibration(corrected, var_scale="none").subset(source_max=1)
    assert tight.keep_rate < 0.8 < nog.keep_rate


def test_p10_table4_rows_and_counts(p10_results):
    """Table 4 rows exist with sensible counts: N(all) > N(no gaps) > n(no gaps); the
    unrotated phase carries the mean gyro error (φ + ε̄, ε₀ = 0.7°): above the rotated one."""
    rotated, unrotated, truth = p10_results
    df = table4(rotated, unrotated)
    assert list(df.index) == ["all points", "no attitude gaps", "all, no heading correction (gyro only)"]
    assert tuple(df.columns) == TABLE4_COLUMNS
    assert df.loc["all points", "N"] > df.loc["no attitude gaps", "N"] > df.loc["no attitude gaps", "n"]
    assert df.loc["all points", "n"] > df.loc["no attitude gaps", "n"]
    assert df.loc["all points", "n of N"] == f"{rotated.n_used} of {rotated.n_total}"
    assert df.loc["all, no heading correction (gyro only)", "N"] == df.loc["all points", "N"]
    assert df.loc["all, no heading correction (gyro only)", "mean φ"] > df.loc["all points", "mean φ"] + 0.2
    md = table4_markdown(df)
    lines = md.strip().splitlines()
    assert len(lines) == 5 and lines[0].startswith("| description | n | N | n of N | mean A")
    assert all(ln.count("|") == len(TABLE4_COLUMNS) + 2 for ln in lines)
    assert "mean φ" in df.to_csv()
    assert "\\begin{tabular}" in df.to_latex()
    assert table4(rotated).shape[0] == 2
    # the per-type diagnostic and the summary text
    assert set(rotated.by_type.index) == {1, -1, 2, -2}
    assert rotated.by_type["N"].sum() == rotated.n_total
    assert "pooled LS" in rotated.summary()


def test_p10_output_formats(p10_results, tmp_path):
    """§8.1/§8.4: the .cal text parses with the Wtplot dtype (11 columns), the adcpcal.out
    block is 20 lines with amplitude at index 12 and phase at 13 (pycurrents
    test_quick_tools), catwt's split string is present, the edited file holds kept points."""
    rotated, _, _ = p10_results
    cal = cal_text(rotated)
    rec = np.loadtxt(io.StringIO(cal), dtype=WTPLOT_DTYPE, comments="#", ndmin=1)
    assert rec.size == rotated.n_total and rec.dtype.names == CAL_COLUMNS and len(CAL_COLUMNS) == 11
    assert all(len(ln.split()) == 11 for ln in cal.splitlines() if not ln.startswith("#"))
    np.testing.assert_allclose(rec["amp"], rotated.events["amp"].values, atol=1e-5)
    np.testing.assert_array_equal(rec["updn"], rotated.events["updn"].values)
    back = watertrack_statistics(events_from_cal(cal))
    assert back.n_used == rotated.n_used
    assert back.amplitude == pytest.approx(rotated.amplitude, abs=1e-5)
    block = adcpcal_text(rotated, when="Mon Jan  1 00:00:00 2024")
    lines = block.split("\n")[:-1]
    assert len(lines) == 20 and lines[-1] == ""
    assert lines[0] == " ADCP watertrack calibration" and lines[1] == "##"
    assert "ADCP watertrack calibration" in block
    assert lines[8] == "Number of edited points: %3.0f out of %3.0f" % (rotated.n_used, rotated.n_total)
    assert lines[12].startswith("amplitude ") and lines[13].startswith("phase ")
    med, mean, std = (float(x) for x in lines[12].split()[1:])
    assert mean == pytest.approx(rotated.amplitude, abs=1e-4)
    assert float(lines[13].split()[2]) == pytest.approx(rotated.phase_deg, abs=1e-4)
    assert [ln.split()[0] for ln in lines[14:19]] == ["nav", "var", "min", "delta-u", "delta-v"]
    assert lines[7] == "   clip_dt =   60,  clip_var = 0.050"
    kept = wtcal_edited_text(rotated).splitlines()
    assert len(kept) == rotated.n_used + 1 and kept[0].startswith("#decimal_day")
    ds = rotated.to_xarray()
    assert ds.attrs["n_used"] == rotated.n_used and ds["edited"].dtype == np.int8
    assert int(ds["edited"].sum()) == rotated.n_used
    ds.to_netcdf(tmp_path / "wt.nc")
    with xr.open_dataset(tmp_path / "wt.nc") as back_nc:
        assert back_nc.attrs["amplitude"] == pytest.approx(rotated.amplitude)
    assert ds["amp"].attrs["units"] == "1" and ds["ph"].attrs["units"] == "degree"


def test_one_minute_cruise_averaged(p10_one_minute_sim):
    """A 30-day cruise of 1-min ensembles averaged to 5 min recovers φ within 3 SE (the speed
    budget, < 1.5 s, is shown by ``python benchmarks/bench_chain.py --stages``)."""
    ds, truth = p10_one_minute_sim
    avg = average_ensembles(rotate(ds, dh=truth["dh"]), 300)
    r = watertrack_calibration(avg, average_seconds=None)
    assert r.n_total > 200
    assert abs(r.phase_deg - truth.attrs["phase_deg"]) < 3 * r.phase_se_deg


# --------------------------------------------------------------------------------------------
# clock offset (pitfall 6)
# --------------------------------------------------------------------------------------------

def test_clock_offset_recovered_by_dt():
    """Modern preset, 1-s fixes, σ_p = 3 m, GPS stamps 30 s early (clock_offset_s = +30): the
    median dt is −30 s within 3 s (method notes §5.6: −30.0 ± 1.8 s per event; the median of
    ~19 events has an SE ~0.5 s); without the offset the median is within 3 s of 0."""
    ds, truth = adcpkit.simulate.cruise("modern", seed=0, clock_offset_s=30.0)
    r = watertrack_calibration(rotate(ds, dh=truth["dh"]))
    assert r.n_total >= 10
    assert abs(np.median(r.events["dt"].values) + 30.0) < 3.0
    assert abs(r.dt_median_s + 30.0) < 3.0
    ds0, truth0 = adcpkit.simulate.cruise("modern", seed=0)
    r0 = watertrack_calibration(rotate(ds0, dh=truth0["dh"]))
    assert abs(r0.dt_median_s) < 3.0


# --------------------------------------------------------------------------------------------
# honest standard errors
# --------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_standard_errors_are_honest():
    """§10.3 item 3: 16 seeds of an 8-day P10-like cruise (attitude from the start, no long
    gaps; true dh applied, so the target is φ + β exactly), z = (est − truth)/SE for the edited
    mean of A and φ: |mean z| < 0.6 and std z in [0.6, 1.6] (16-seed sampling limits; the
    notes' simulation gave z-std 1.12 and 1.15)."""
    za, zp = [], []
    for seed in range(16):
        ds, truth = adcpkit.simulate.cruise("p10", seed=100 + seed, duration_days=8.0,
                                            attitude_online_dday=None, n_long_gaps=0,
                                            forced_gaps_dday=())
        r = watertrack_calibration(rotate(ds, dh=truth["dh"]))
        za.append((r.amplitude - truth.attrs["amplitude"]) / r.amplitude_se)
        zp.append((r.phase_deg - truth.attrs["phase_deg"]) / r.phase_se_deg)
    for z in (np.array(za), np.array(zp)):
        assert abs(z.mean()) < 0.6
        assert 0.6 <= z.std(ddof=1) <= 1.6


# --------------------------------------------------------------------------------------------
# closed forms
# --------------------------------------------------------------------------------------------

def test_table4_standard_errors_and_30_day_slope_closed_form():
    """[P10] 'no Ash. gaps': std A 0.0117, std φ 0.601°, N = 155: SE(φ̄) = 0.601/√155 =
    0.048°, SE(Ā) = 0.0117/√155 = 0.00094 (§10.1), each times the t factor √(154/152)
    (issue 18: 0.0486° and 0.000946, the SE of an SE from 155 points); the 30-day slope is 30 × the per-day
    np.polyfit slope, and its SE ≈ 30·s/(T·√(N/12)) = 30·0.601/(30·√(155/12)) = 0.167° for
    uniform sampling over T = 30 days."""
    ev = p10_events_like()
    r = watertrack_statistics(ev)
    assert r.n_used == r.n_total == 155
    assert r.amplitude_std == pytest.approx(0.0117, rel=1e-9)
    assert r.phase_se_deg == pytest.approx(0.601 / np.sqrt(155) * np.sqrt(154 / 152), rel=1e-6)
    assert round(r.phase_se_deg, 4) == 0.0486
    assert r.amplitude_se == pytest.approx(0.0117 / np.sqrt(155) * np.sqrt(154 / 152), rel=1e-9)
    assert round(r.amplitude_se, 4) == 0.0009
    assert r.amplitude_median_se == pytest.approx(1.2533 * 0.0117 / np.sqrt(155) * np.sqrt(154 / 152))
    t, ph = ev["t"].values, ev["ph"].values
    per_day = np.polyfit(t - t.mean(), ph, 1)[0]
    assert r.phase_slope_per_day == pytest.approx(per_day)
    assert r.phase_slope_30d_deg == pytest.approx(30 * per_day)
    assert r.phase_slope_30d_se_deg == pytest.approx(30 * 0.601 / (30 * np.sqrt(155 / 12)), rel=0.05)
    df = table4(r)
    assert df.loc["all points", "SE φ"] == pytest.approx(0.0486, abs=5e-4)
    assert df.loc["all points", "slope φ (30 d)"] == pytest.approx(30 * per_day)
    assert df.loc["no attitude gaps", "n of N"] == "155 of 155"  # no source flags: all kept


def test_edit_points_rules():
    """§5.7: medians of the NaN-free rows, strict inequalities, AND, one pass; clip_var on
    mvar, not var."""
    ev = p10_events_like(n=11, std_a=0.001, std_ph=0.1)
    amp = np.ones(11)                                     # median of the valid rows: 1.0
    amp[0] = 1.0400001                                    # just outside the +-0.04 window
    amp[4] = 0.9600001                                    # just inside
    mvar = ev["mvar"].values.copy()
    mvar[1] = 0.06                                        # above clip_var 0.05
    var = ev["var"].values.copy()
    var[2] = 1.0                                          # var is not edited on
    ph = ev["ph"].values.copy()
    ph[3] = np.nan                                        # NaN row dropped first
    ev = ev.assign(amp=("event", amp), mvar=("event", mvar), var=("event", var), ph=("event", ph))
    keep = edit_points(ev)
    assert keep.tolist() == [False, False, True, False] + [True] * 7
    assert edit_points(ev, clip_var=0.07)[1]
    assert not edit_points(ev.isel(event=[0])).any()      # fewer than 2 rows: nothing kept


# --------------------------------------------------------------------------------------------
# degenerate inputs
# --------------------------------------------------------------------------------------------

def test_no_events_raises():
    """Steady steaming: no window passes the thresholds."""
    ds = synthetic_cruise(pattern=[6j] * 40, n_cycles=2, tail=False)
    assert watertrack_events(ds).sizes["event"] == 0
    with pytest.raises(InsufficientDataError, match="no water-track events"):
        watertrack_calibration(ds)


def test_everything_edited_out_warns_and_returns_n_used_zero(synthetic):
    """Chosen behaviour: n_used = 0, NaN estimates and a CalibrationQualityWarning (not None,
    not an exception); the text views still work."""
    with pytest.warns(CalibrationQualityWarning, match="edited out"):
        r = watertrack_calibration(synthetic, clip_var=0.0)
    assert isinstance(r, WaterTrackResult)
    assert r.n_used == 0 and r.n_total == 30
    assert np.isnan(r.amplitude) and np.isnan(r.phase_deg) and np.isnan(r.amplitude_se)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lines = adcpcal_text(r, when="x").split("\n")[:-1]
    assert len(lines) == 20 and lines[8].endswith("0 out of  30")


def test_single_event_warns():
    """One event cannot be edited (at least 2 rows): n_used = 0 with a warning."""
    ds = synthetic_cruise(pattern=[0j] * 12 + [6j] * 14, n_cycles=1)
    ds = ds.isel(time=slice(0, 24))
    assert watertrack_events(ds).sizes["event"] == 1
    with pytest.warns(CalibrationQualityWarning, match="at least 2"):
        r = watertrack_calibration(ds)
    assert r.n_used == 0 and r.n_total == 1


def test_nan_reference_layer_raises(synthetic):
    bad = synthetic.assign(u=synthetic["u"] * np.nan)
    with pytest.raises(InsufficientDataError, match="reference layer"):
        watertrack_calibration(bad)


def test_short_ensembles_warn():
    """Pitfall 15: 1-min ensembles used without averaging give a warning."""
    ds = synthetic_cruise(n_cycles=1)
    one_min = ds.assign_coords(time=ds["time_start"].values + np.timedelta64(60, "s"))
    with pytest.warns(CalibrationQualityWarning, match="average first"):
        watertrack_events(one_min)


def test_subsets_by_source_type_and_time(synthetic):
    """subset re-edits the selected rows: by heading-correction source (window maximum), by
    event type and by time range."""
    src = np.zeros(synthetic.sizes["time"], np.int8)
    src[100:140] = 2
    ds = synthetic.assign(heading_correction_source=("time", src))
    r = watertrack_calibration(ds)
    ev = r.events
    bad = (ev["i_start"].values + 8 >= 100) & (ev["i_start"].values <= 139)
    assert (ev["source_max"].values[bad] == 2).all() and (ev["source_max"].values[~bad] == 0).all()
    nog = r.subset(source_max=1)
    assert nog.n_total == int((~bad).sum())
    assert r.subset(updn=[2, -2]).n_total == 10
    t = ev["t"].values
    assert r.subset(time_range=(t[0], t[5])).n_total == 6
    direct = watertrack_calibration(ds, source_max=1)
    assert direct.n_total == nog.n_total


def test_heading_uncertainty_enters_the_phase_se_correlated_by_gap():
    """Per-event heading uncertainty ``ph_hdg_se`` (from ``heading_correction_se``) adds to the
    SE of the mean phase with the events of one filled run fully correlated:
    ``SE² = t·s²/N + (Σ_gaps (Σ h)² + Σ_others h²)/N²`` with the t factor ``t = (N−1)/(N−3)``
    (closed form on the [P10]-like points:
    4 events of gap 0 at 0.3°, 3 of gap 1 at 0.2°, the rest attitude at 0.01°); the amplitude
    SE is unchanged, and without the columns the SE is √t·s/√N exactly."""
    from adcpkit.stages.watertrack import watertrack_statistics

    ev = p10_events_like()
    n = ev.sizes["event"]
    plain = watertrack_statistics(ev)
    tf = np.sqrt((n - 1) / (n - 3))
    assert plain.phase_se_deg == pytest.approx(tf * plain.phase_std_deg / np.sqrt(n))
    h = np.full(n, 0.01)
    g = np.full(n, -1)
    h[:4], g[:4] = 0.3, 0
    h[10:13], g[10:13] = 0.2, 1
    r = watertrack_statistics(ev.assign(ph_hdg_se=("event", h), hdg_gap=("event", g)))
    hdg = np.sqrt((4 * 0.3) ** 2 + (3 * 0.2) ** 2 + (n - 7) * 0.01**2) / n
    assert r.phase_se_heading_deg == pytest.approx(hdg)
    assert r.phase_se_deg == pytest.approx(np.hypot(tf * plain.phase_std_deg / np.sqrt(n), hdg))
    assert r.amplitude_se == pytest.approx(plain.amplitude_se)


def test_events_carry_the_heading_uncertainty(synthetic):
    """``watertrack_events`` on a cruise with ``heading_correction_se``: each event's
    ``ph_hdg_se`` is the window mean, and ``hdg_gap`` names the filled run it touches."""
    cruise = synthetic[0] if isinstance(synthetic, tuple) else synthetic
    n = cruise.sizes["time"]
    se = np.full(n, 0.01)
    src = np.zeros(n, np.int8)
    se[n // 2:] = 0.4
    src[n // 2:] = 2
    c = cruise.assign(heading_correction_se=("time", se),
                      heading_correction_source=("time", src))
    ev = watertrack_calibration(c).events
    assert {"ph_hdg_se", "hdg_gap"} <= set(ev.data_vars)
    late = ev["i_start"].values >= n // 2
    assert np.allclose(ev["ph_hdg_se"].values[late], 0.4)
    assert np.all(ev["hdg_gap"].values[late] == 0)
    early = ev["i_start"].values + 9 <= n // 2
    assert np.allclose(ev["ph_hdg_se"].values[early], 0.01)
    assert np.all(ev["hdg_gap"].values[early] == -1)


# --------------------------------------------------------------------------------------------
# gyro-only cruises: the Schuler deflection (issue 13 part 3)
# --------------------------------------------------------------------------------------------

GYRO_SIM = dict(duration_days=2.0, dt=5.0, initial_transit_days=0.05, attitude_online_dday=None,
                n_long_gaps=0, forced_gaps_dday=(), leg_km=(25.0, 35.0), station_hours=(0.9, 1.3),
                bt_runs=())


def _time_mean_underway(ds, truth):
    """φ + the time-mean gyro error of the ship underway (>= 2 m/s), the gyro-only truth."""
    under = np.hypot(truth["u_ship"].values, truth["v_ship"].values) >= 2.0
    length = (ds["time"].values - ds["time_start"].values) / np.timedelta64(1, "s")
    eps = truth["gyro_error"].values
    return truth.attrs["transducer_phase_deg"] + np.average(eps[under], weights=length[under])


@pytest.fixture(scope="module")
def gyro_k3():
    """A 2-day p10-preset cruise (~30 events, 5-min ensembles throughout) with a badly tuned
    gyro, K = 3 (method notes §9.3), gyro only."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return adcpkit.simulate.cruise("p10", seed=0, schuler_gain=3.0, **GYRO_SIM)


def test_predicted_schuler_deflection_matches_the_simulated_gyro(gyro_k3):
    """``ph_schuler`` (unit gain, from the GPS north velocity) times the true K = 3 against each
    event's deflection computed here from the simulator's own Schuler error (truth
    ``schuler_error``) with the first-order formula ``Re(D·conj(ΔU_R))/|ΔU_R|²``,
    ``D = ⟨ε U_R⟩_after − ⟨ε U_R⟩_before``, relative to its time mean underway: correlated
    (r > 0.999) and of the same size (regression slope 0.97-1.03, mean offset < 0.01°; the
    predicted response is driven by 5-min positions with 30-m GPS noise, the simulated one by
    the 5-s track). The events' mean deflection (+0.33°) is the bias a gyro-only calibration
    would carry."""
    from adcpkit.core.reflayer import reference_layer

    ds, truth = gyro_k3
    r = watertrack_calibration(ds)
    ev = r.events
    ref = reference_layer(ds)
    U = ref["u_ship_water"].values + 1j * ref["v_ship_water"].values
    eps = truth["schuler_error"].values
    length = (ds["time"].values - ds["time_start"].values) / np.timedelta64(1, "s")
    under = np.hypot(truth["u_ship"].values, truth["v_ship"].values) >= 2.0
    mean_under = np.average(eps[under], weights=length[under])
    true_defl = []
    for k in ev["i_start"].values:
        before, after = slice(k + 1, k + 4), slice(k + 6, k + 9)
        dU = np.mean(U[after]) - np.mean(U[before])
        D = np.mean(eps[after] * U[after]) - np.mean(eps[before] * U[before])
        true_defl.append((D * np.conj(dU)).real / abs(dU) ** 2 - mean_under)
    pred = 3.0 * ev["ph_schuler"].values               # the simulator's K
    true_defl = np.asarray(true_defl)
    assert np.corrcoef(pred, true_defl)[0, 1] > 0.999   # measured 0.99995
    assert 0.97 < np.polyfit(true_defl, pred, 1)[0] < 1.03  # 0.992
    assert abs(np.mean(pred - true_defl)) < 0.01          # degrees; -0.004
    assert np.ptp(true_defl) > 1.0 and np.mean(true_defl) > 0.2   # 3.2 deg and +0.33 deg at K = 3


def test_gyro_only_phase_is_corrected_for_the_schuler_deflection(gyro_k3):
    """Gyro only, K = 3: the corrected mean (K fitted against the prior 1 ± 2) is closer to φ +
    the time-mean gyro error underway than the CODAS mean (seed 0: +1.0 against +1.9 SE), the
    fitted K is within 3 sd of 3, and the SE carries the K uncertainty. One cruise's noise
    (SE ≈ 0.2° from ~30 points) cannot show the bias itself; its 32-seed z-scores are in
    benchmarks/mc_se_honesty.py and tests/test_se_honesty.py."""
    ds, truth = gyro_k3
    phi = _time_mean_underway(ds, truth)
    r = watertrack_calibration(ds)
    # the same lever arm (estimated jointly with K on the corrected result), without the correction
    arm = (r.parameters["lever_arm_starboard_m"], r.parameters["lever_arm_forward_m"])
    raw = watertrack_calibration(ds, schuler_correction=False, lever_arm=arm)
    assert r.parameters["schuler_correction"] == 1 and raw.parameters["schuler_correction"] == 0
    assert np.all(raw.events["ph_schuler"].values == 0) and np.isnan(raw.schuler_gain)
    assert abs(r.phase_deg - phi) < abs(raw.phase_deg - phi)
    assert abs(r.phase_deg - phi) < 3 * r.phase_se_deg
    assert abs(r.schuler_gain - 3.0) < 3 * r.schuler_gain_se
    assert r.phase_se_schuler_deg > 0
    g = r.n_clusters  # the scatter part with the t factor (every event its own cluster here)
    assert r.phase_se_deg == pytest.approx(np.sqrt(r.phase_std_deg ** 2 / r.n_used * (g - 1) / (g - 3)
                                                   + r.phase_se_schuler_deg ** 2 + r.phase_se_lever_deg ** 2))
    # the raw timslip column is untouched; the statistics use ph - K·ph_schuler
    np.testing.assert_array_equal(r.events["ph"].values, raw.events["ph"].values)
    k = r.events["edited"].values
    corrected = r.events["ph"].values[k] - r.schuler_gain * r.events["ph_schuler"].values[k]
    assert r.phase_deg == pytest.approx(corrected.mean())
    np.testing.assert_allclose(r.phases_used(r.edited), corrected)
    phase_line = [ln for ln in adcpcal_text(r, when="x").splitlines() if ln.startswith("phase ")][0]
    assert float(phase_line.split()[2]) == pytest.approx(r.phase_deg, abs=1e-4)   # the mean column
    assert "Schuler-corrected" in wtcal_edited_text(r)
    assert r.amplitude == raw.amplitude
    assert "Schuler" in r.summary() and np.isfinite(r.to_xarray().attrs["schuler_gain"])


def test_heading_corrected_cruise_is_not_schuler_corrected(gyro_k3):
    """A cruise with a heading correction (``heading_correction`` recorded by ``rotate``) keeps
    its phases as they are: the correction already removed the gyro error."""
    ds, truth = gyro_k3

    class _HC:
        pass

    hc = _HC()
    hc.dh = truth["dh"].values
    hc.source = np.zeros(ds.sizes["time"], np.int8)
    r = watertrack_calibration(rotate(ds, dh=hc))
    assert r.parameters["schuler_correction"] == 0
    assert np.all(r.events["ph_schuler"].values == 0) and r.phase_se_schuler_deg == 0
    forced = watertrack_calibration(rotate(ds, dh=hc), schuler_correction=True)
    assert forced.parameters["schuler_correction"] == 1
    with pytest.raises(ValueError, match="schuler_correction"):
        watertrack_events(ds, schuler_correction="yes")


# --------------------------------------------------------------------------------------------
# SEs that cannot be honest are withheld, with a note (issue 13 part 3)
# --------------------------------------------------------------------------------------------

def test_few_points_give_no_standard_errors():
    """Fewer than MIN_POINTS_FOR_SE (5) edited points: the estimates are given, every SE is
    NaN and the notes (result, summary, Table 4 attrs and markdown) say why; 5 points give SEs."""
    from adcpkit.stages.watertrack import MIN_POINTS_FOR_SE

    rng = np.random.default_rng(3)
    ev = p10_events_like(n=4)
    ev["ph"] = ev["ph"] + 0.01 * rng.standard_normal(4)
    from adcpkit.stages.watertrack import watertrack_statistics

    r = watertrack_statistics(ev)
    assert r.n_used == 4 < MIN_POINTS_FOR_SE
    assert np.isfinite(r.amplitude) and np.isfinite(r.phase_deg)
    for name in ("amplitude_se", "phase_se_deg", "amplitude_median_se", "phase_median_se_deg",
                 "amplitude_ls_se", "phase_ls_se_deg"):
        assert np.isnan(getattr(r, name)), name
    assert any("only 4 edited point(s): no standard errors" in n for n in r.notes)
    assert "note: only 4 edited point(s)" in r.summary()
    assert "only 4 edited" in r.to_xarray().attrs["notes"]
    t4 = table4(r)
    assert np.isnan(t4.loc["all points", "SE φ"])
    assert "only 4 edited" in t4.attrs["notes"]["all points"]
    assert "- all points: only 4 edited" in table4_markdown(t4)
    from adcpkit.report.tables import table4_report

    rep = table4_report(t4)
    assert rep.loc[0, "φ (deg)"].endswith("(no SE)") and "± nan" not in rep.to_string()
    assert "only 4 edited" in rep.attrs["notes"]["all points"]
    five = watertrack_statistics(p10_events_like(n=5))
    assert five.n_used == 5 and np.isfinite(five.phase_se_deg) and not any("only" in n for n in five.notes)


def test_short_or_sparse_trend_gives_no_trend_se():
    """A trend over < MIN_POINTS_FOR_TREND points or < MIN_DAYS_FOR_TREND day has NaN SEs with
    a note (residuals correlate over about a day); the slope itself is still given."""
    from adcpkit.stages.watertrack import watertrack_statistics

    short = watertrack_statistics(p10_events_like(n=40, span_days=0.5))
    assert np.isfinite(short.phase_se_deg) and np.isfinite(short.phase_slope_per_day)
    assert np.isnan(short.phase_slope_per_day_se) and np.isnan(short.amplitude_slope_30d_se)
    assert any(n.startswith("trend over 40 point(s) spanning 0.49 days") for n in short.notes)
    long = watertrack_statistics(p10_events_like(n=40, span_days=3.0))
    assert np.isfinite(long.phase_slope_per_day_se) and long.notes == ()


def test_point_without_heading_uncertainty_gives_no_phase_se(synthetic):
    """A window with fewer than MIN_HDG_SE_ENSEMBLES (3) ensembles carrying a
    ``heading_correction_se`` gives the point a NaN ``ph_hdg_se`` (``n_hdg_se`` counts them),
    and a mean containing it has no phase SE (a note says why); the amplitude SE stays."""
    n = synthetic.sizes["time"]
    se = np.full(n, 0.05)
    first = int(watertrack_events(synthetic)["i_start"].values[0])
    se[first:first + 8] = np.nan                        # 1 of the 9 ensembles keeps an SE
    c = synthetic.assign(heading_correction_se=("time", se))
    r = watertrack_calibration(c, schuler_correction=False)
    ev = r.events
    assert ev["n_hdg_se"].values[0] == 1 and np.isnan(ev["ph_hdg_se"].values[0])
    assert np.all(np.isfinite(ev["ph_hdg_se"].values[1:]))
    assert np.isnan(r.phase_se_heading_deg) and np.isnan(r.phase_se_deg)
    assert np.isfinite(r.amplitude_se)
    assert any("without a heading-correction uncertainty" in n for n in r.notes)
    rest = r.subset(time_range=(float(ev["t"].values[1]), float(ev["t"].values[-1])))
    assert np.isfinite(rest.phase_se_deg)


def test_p10_sample_gyro_only_phase_recovers_the_time_mean_gyro_error(p10_results, p10_sample):
    """The 30-day p10 sample without heading correction (251 events, default gyro K = 1): the
    Schuler-corrected mean is 2.949 ± 0.050° against φ + the time-mean gyro error underway
    2.952° (within 2 SE; fitted K = 1.20 ± 0.12); the CODAS mean, 3.069 ± 0.057°, is 2 SE off,
    and its scatter 0.88° against 0.75° corrected."""
    _, unrotated, truth = p10_results
    ds, _, _ = p10_sample
    phi = _time_mean_underway(ds, truth)
    raw = watertrack_calibration(ds, schuler_correction=False)
    assert abs(unrotated.phase_deg - phi) < 2 * unrotated.phase_se_deg
    assert (raw.phase_deg - phi) > 1.5 * raw.phase_se_deg
    assert abs(unrotated.schuler_gain - 1.0) < 3 * unrotated.schuler_gain_se
    assert unrotated.phase_std_deg < raw.phase_std_deg - 0.05


# --------------------------------------------------------------------------------------------
# issue 18: the ensemble length, common bins, the depth of A, the lever arm
# --------------------------------------------------------------------------------------------

def _with_layer(ds, *, shear=0j, slope_per_100m=0.0, drop_bins=(15, 20), amplitude=0.98, phase_deg=2.0):
    """The noise-free synthetic cruise with an ocean shear (complex, 1/s; the same water in every
    set) and a depth-dependent scale factor ``A(z) = A·(1 + s·(z − z_ref)/100 m)`` in the
    measured velocities, z_ref the centre of the reference bins 5-20, and bins `drop_bins`
    (1-based, inclusive) bad whenever the ship is underway (a range lost at speed)."""
    z = ds["depth"].values
    z_ref = z[4:20].mean()
    U = ds["u"].values + 1j * ds["v"].values
    U = U + np.exp(-1j * np.deg2rad(phase_deg)) / amplitude * shear * (z - z_ref)[None, :]
    U = U / (1.0 + slope_per_100m * (z - z_ref)[None, :] / 100.0)
    speed = np.abs(U[:, 0] - U[0, 0])          # the first ensembles are on station
    pg = ds["pg"].values.copy()
    pg[np.ix_(speed > 1.0, np.arange(drop_bins[0] - 1, drop_bins[1]))] = 0
    return ds.assign(u=ds["u"].copy(data=U.real), v=ds["v"].copy(data=U.imag), pg=ds["pg"].copy(data=pg))


def test_common_bins_keep_the_shear_out_of_the_jump():
    """Noise-free: an ocean shear of 3.6e-3 s⁻¹ and bins 15-20 lost underway. The CODAS layer
    (each ensemble's own bins) averages 24 m shallower after a start than before it, so the
    jump gains ``shear × 24 m`` = 0.086 m/s the GPS does not see (1.4 % of 6 m/s); over the bins
    both sets share the shear cancels and every event gives A and φ to round-off (the fixes are
    exact; 1e-6 covers the metric of the positions)."""
    ds = _with_layer(synthetic_cruise(clock_offset_s=0.0), shear=3e-3 + 2e-3j)
    common = watertrack_calibration(ds, average_seconds=None, lever_arm=None)
    codas = watertrack_calibration(ds, average_seconds=None, lever_arm=None, common_bins=False)
    ev = common.events
    np.testing.assert_allclose(ev["amp"].values, 0.98, atol=1e-6)
    np.testing.assert_allclose(ev["ph"].values, 2.0, atol=1e-4)
    starts = np.abs(codas.events["updn"].values) == 1
    assert np.max(np.abs(codas.events["amp"].values[starts] - 0.98)) > 5e-3
    # turns keep the same bins in both sets: the CODAS layer is right there too
    turns = np.abs(codas.events["updn"].values) == 2
    np.testing.assert_allclose(codas.events["amp"].values[turns], 0.98, atol=1e-6)
    assert np.all(ev["layer_depth"].values == pytest.approx(10.0 + 8.0 * 8.5))
    assert common.parameters["common_bins"] == 1 and "common_bins" not in codas.parameters


def test_depth_of_a_measured_on_the_bins_and_referred_to_the_layer_centre():
    """Noise-free, A varying by 1 % per 100 m and bins 15-20 lost underway: every event's
    common bins (5-14) are 24 m above the nominal centre, so it measures A(z̄) = A·(1 − 0.0024)
    (first order). The slope from the events' own bins is 0.01 per 100 m to first order in
    s·Δz/100 m = 0.0024 (relative; tolerance 5e-3), and the amplitudes referred to the centre are A to ~(s·Δz)²
    = 6e-6 (tolerance 3e-5); with ``depth_correction=False`` they are 0.0024·A low."""
    ds = _with_layer(synthetic_cruise(clock_offset_s=0.0), slope_per_100m=0.01)
    r = watertrack_calibration(ds, average_seconds=None, lever_arm=None)
    raw = watertrack_calibration(ds, average_seconds=None, lever_arm=None, depth_correction=False)
    assert r.parameters["amplitude_depth_slope_per_100m"] == pytest.approx(0.01, rel=5e-3)
    assert r.parameters["reference_depth_m"] == pytest.approx(10.0 + 8.0 * 11.5)
    np.testing.assert_allclose(r.events["amp"].values, 0.98, atol=3e-5)
    np.testing.assert_allclose(raw.events["amp"].values, 0.98 * (1 - 0.01 * 0.24), atol=3e-5)
    np.testing.assert_allclose(r.events["depth_factor"].values, 1 + 0.01 * 0.24, rtol=1e-4)
    np.testing.assert_allclose(r.events["ph"].values, raw.events["ph"].values, atol=1e-9)
    # noise-free bins: the slope has no uncertainty, so no SE part either
    assert r.amplitude_se_depth == pytest.approx(0.0, abs=1e-9)


def _slewing_cruise(arm=(1.0, -30.0), step_deg=30.0):
    """The noise-free synthetic cruise (5-min ensembles, 10-s fixes, no clock offset) with the
    heading slewing on station in 30° steps (+30°, +60° in the 2nd and 3rd ensembles after each
    arrival: the after set of every stop; to the new course in two steps over the last two
    before each departure: the before set of every start), the fixes of a GPS antenna the
    transducer sits `arm` (starboard, forward; m) from, and the gyro heading of each ensemble.
    The heading is constant within an ensemble and changes at its end, where it is the mean of
    the two sides (what :func:`adcpkit.stages.watertrack.lever.heading_at_ends` assumes), so the
    event algebra is exact."""
    ds = synthetic_cruise(clock_offset_s=0.0, fix_interval_s=10.0)
    moving = (ds["lon"].values != ds["lon_start"].values) | (ds["lat"].values != ds["lat_start"].values)
    h = ds["heading"].values.astype(float)         # the course underway, north on station
    on = np.flatnonzero(np.diff(np.r_[0, (~moving).astype(int), 0]) != 0).reshape(-1, 2)
    for a, b in on:                                # station ensembles a .. b-1
        h_arr = h[a - 1] if a > 0 else 0.0
        h_dep = h[b] if b < h.size else h_arr
        h[a:b] = h_arr + 2 * step_deg
        h[a] = h_arr
        h[a + 1] = h_arr + step_deg
        h[b - 1] = h_arr + 2 * step_deg + 0.5 * (h_dep - h_arr - 2 * step_deg)
    t_end = (ds["time"].values - ds["time"].values[0]) / np.timedelta64(1, "s") + T_ENS
    t0 = ds["time"].values[0] - np.timedelta64(int(T_ENS), "s")
    h_next = np.r_[h[1:], h[-1]]

    def heading_at(ts):                            # the heading at times ts (s after t0)
        k = np.clip(np.searchsorted(t_end, ts, side="left"), 0, h.size - 1)
        at_end = np.isclose(ts, t_end[k])
        return np.where(at_end, 0.5 * (h[k] + h_next[k]), h[k])

    r = arm[0] + 1j * arm[1]
    out = ds.copy()
    for lon_name, lat_name, tname in (("lon", "lat", "time"), ("lon_start", "lat_start", "time_start"),
                                      ("fix_lon", "fix_lat", "fix_time")):
        ts = (ds[tname].values - t0) / np.timedelta64(1, "s")
        off = r * np.exp(-1j * np.deg2rad(heading_at(ts)))     # transducer from antenna, east + i north, m
        hx, hy = metres_per_degree_wgs84(ds[lat_name].values)
        out[lon_name] = ds[lon_name] - off.real / hx
        out[lat_name] = ds[lat_name] - off.imag / hy
    out["heading"] = ("time", h % 360.0)
    return out


def test_lever_arm_estimated_from_the_slewing_stops():
    """A 30-m lever arm and 60° slews inside the stop and start sets: the antenna's set velocity
    is off by ``r·|Δe^{−ih}|/T`` = 30 m / 900 s = 0.033 m/s (0.6 % of the jump) with one sign per
    kind of event. The lever arm estimated from the events recovers it, and with it A and φ, to
    round-off (noise-free and exact headings; 1e-6 and 1e-4° cover the metric of the positions);
    ignored (``lever_arm=None``, CODAS), the stops and starts are off by 1e-3 to 3e-3 in A (the
    part of the error along the jump)."""
    ds = _slewing_cruise()
    r = watertrack_calibration(ds, average_seconds=None)
    none = watertrack_calibration(ds, average_seconds=None, lever_arm=None)
    p = r.parameters
    assert p["lever_arm"].startswith("estimated")
    assert p["lever_arm_starboard_m"] == pytest.approx(1.0, abs=1e-3)
    assert p["lever_arm_forward_m"] == pytest.approx(-30.0, abs=1e-3)
    np.testing.assert_allclose(r.events["amp"].values, 0.98, atol=1e-6)
    np.testing.assert_allclose(r.events["ph"].values, 2.0, atol=1e-4)
    stops = np.abs(none.events["updn"].values) == 1
    assert np.min(np.abs(none.events["amp"].values[stops] - 0.98)) > 1e-3
    assert r.amplitude_se_lever >= 0 and r.phase_se_lever_deg >= 0


def test_given_lever_arm_equals_translated_fixes():
    """No truth needed: calibrating the antenna fixes with the lever arm given gives what
    translating the fixes to the transducer first (:func:`adcpkit.core.navigation.
    translate_fixes`, the same ensemble-mean heading) and ignoring the arm gives: the events
    agree to 1e-5 in A and 1e-3° in φ (the two interpolate the heading between ensembles a little
    differently at the fix times)."""
    from adcpkit.core.navigation import translate_fixes
    ds = _slewing_cruise()
    given = watertrack_calibration(ds, average_seconds=None, lever_arm=(1.0, -30.0))
    moved = watertrack_calibration(translate_fixes(ds, 1.0, -30.0), average_seconds=None, lever_arm=None)
    assert given.parameters["lever_arm"] == "given"
    np.testing.assert_allclose(given.events["amp"].values, moved.events["amp"].values, atol=1e-5)
    np.testing.assert_allclose(given.events["ph"].values, moved.events["ph"].values, atol=1e-3)
    assert given.amplitude_se_lever == 0.0


def test_given_lever_arm_equals_translated_fixes_through_turns():
    """No truth needed: on the lawnmower survey (90° turns of 200-450 s that start and stop
    inside the ensembles beside the sets, 2-min ensembles, a 1-s gyro stream), calibrating the
    antenna fixes with a lever arm given must give what translating every fix to the transducer
    first with its own instantaneous heading (:func:`adcpkit.stages.offset.apply_transducer_offset`)
    and ignoring the arm gives. The two differ only by the interpolation of the heading and the
    heading correction between 1-s samples: per event 1e-5 in A (about 3·10⁻³ of the events'
    amplitude scatter) and 1e-3° in φ cover it. The arm's value is any; no A or φ is compared
    with a truth. With the heading at the set ends from the two ensemble means beside each end
    (before issue 18 §3), the events differed by up to 7·10⁻⁴ in A and 0.17° in φ: the lever
    term of a turn that starts inside an ensemble, one-signed in A for an arm along the keel."""
    from adcpkit.stages.heading import heading_correction
    from adcpkit.stages.offset import apply_transducer_offset
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, _ = adcpkit.simulate.cruise("lawnmower", seed=1, dt=5.0)
        ds = rotate(ds, dh=heading_correction(ds))
        given = watertrack_calibration(ds, average_seconds=None, lever_arm=(1.0, -29.0))
        moved = watertrack_calibration(apply_transducer_offset(ds, 1.0, -29.0), average_seconds=None,
                                       lever_arm=None)
    assert ds.sizes["attitude_time"] > 100_000 and given.n_total >= 20
    turns = np.abs(given.events["updn"].values) == 2
    assert turns.sum() >= 15
    np.testing.assert_array_equal(given.events["i_start"].values, moved.events["i_start"].values)
    np.testing.assert_allclose(given.events["amp"].values, moved.events["amp"].values, atol=1e-5)
    np.testing.assert_allclose(given.events["ph"].values, moved.events["ph"].values, atol=1e-3)


def test_no_lever_arm_is_left_alone():
    """A cruise without a lever arm (the plain synthetic one): the estimate is not significant
    and is not applied (``lever_arm`` says so), so the events are exactly those of
    ``lever_arm=None``."""
    ds = synthetic_cruise(clock_offset_s=0.0)
    r = watertrack_calibration(ds, average_seconds=None)
    none = watertrack_calibration(ds, average_seconds=None, lever_arm=None)
    assert "not applied" in r.parameters["lever_arm"] or r.parameters["lever_arm_starboard_m"] == pytest.approx(0, abs=1e-6)
    np.testing.assert_allclose(r.events["amp"].values, none.events["amp"].values, atol=1e-9)


@pytest.fixture(scope="module")
def lawnmower_cruise():
    """The lawnmower preset (2-min ensembles, a 10-line survey with 18 paired turns, a 29-m
    lever arm, A varying 0.3 %/100 m over a slope), seed 1, heading-corrected with its attitude."""
    from adcpkit.stages.heading import heading_correction
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds, truth = adcpkit.simulate.cruise("lawnmower", seed=1, dt=5.0, attitude_output_interval_s=None)
        return rotate(ds, dh=heading_correction(ds)), truth


def test_auto_ensemble_length_keeps_the_paired_turns(lawnmower_cruise):
    """``average_seconds="auto"`` on 2-min ensembles tries them as recorded and as 5-min
    averages and keeps the smaller SEs: here the native ensembles, with more events (the 45-min
    window of 5-min averages holds both turns of a pair and loses them). The choice and both
    candidates are recorded. On 5-min ensembles "auto" is the 300-s averaging exactly."""
    ds, truth = lawnmower_cruise
    auto = watertrack_calibration(ds)
    with pytest.warns(CalibrationQualityWarning, match="short for the water-track window"):
        native = watertrack_calibration(ds, average_seconds=None)   # asked for: pitfall 15 applies
    avg = watertrack_calibration(ds, average_seconds=300.0)
    assert np.isnan(auto.events.attrs["average_seconds"])
    assert "as recorded" in auto.events.attrs["window_choice"]
    assert native.n_total > avg.n_total + 5
    def q(r):
        return (r.amplitude_se / r.amplitude) ** 2 + np.deg2rad(r.phase_se_deg) ** 2
    assert q(auto) == pytest.approx(q(native)) and q(native) < q(avg)
    # the survey's lever arm and A(z) are found: within 3 SE of the truth
    p = auto.parameters
    cov = np.asarray(p["lever_arm_cov_m2"]).reshape(2, 2)
    assert abs(p["lever_arm_forward_m"] + 29.0) < 3 * np.sqrt(cov[1, 1]) + 1.0
    assert abs(p["amplitude_depth_slope_per_100m"] - 0.003) < 3 * p["amplitude_depth_slope_se_per_100m"]
    # the SE: the turns of a pair (20 min apart) share a cluster; the scatter part from the
    # cluster totals, written out here
    s = auto
    kept = s.events.isel(event=np.flatnonzero(s.events["edited"].values))
    t_s = np.sort(kept["t"].values) * 86400.0
    assert s.n_clusters < s.n_used - 5 and np.sum(np.diff(t_s) < 1800.0) >= 5
    amp = kept["amp"].values
    from adcpkit.stages.watertrack.estimators import event_clusters
    labels = event_clusters(kept["t"].values)
    g = labels.max() + 1
    totals = np.array([np.sum(amp[labels == c] - amp.mean()) for c in range(g)])
    scatter2 = g / (g - 1) * np.sum(totals ** 2) / amp.size ** 2 * (g - 1) / (g - 3)
    expected = np.sqrt(scatter2 + s.amplitude_se_depth ** 2 + s.amplitude_se_lever ** 2)
    assert s.amplitude_se == pytest.approx(expected)
    five = synthetic_cruise(clock_offset_s=0.0)
    a, b = watertrack_calibration(five), watertrack_calibration(five, average_seconds=300.0)
    assert a.amplitude == b.amplitude and a.phase_deg == b.phase_deg and "window_choice" not in a.events.attrs


def test_clustered_se_reduces_to_s_over_root_n_and_is_unbiased_for_correlated_pairs():
    """No truth needed. (1) With every event its own cluster the cluster-robust SE is ``s/√N``
    exactly (times the t factor ``√((N−1)/(N−3))`` with ``small_sample``). (2) Events 20 min
    apart share a cluster, a dense run is cut into clusters of at most 45 min. (3) Pairs of
    events with correlation 0.8 within a pair (a turn pair seeing the same water): over 4000
    replicates of 20 pairs, the mean of SE² equals the true variance of the mean, ``(1 + 0.8)/40``,
    within 4 % (the sampling sd of a mean of 4000 SE² with 19 degrees of freedom is 0.5 %; the
    plain ``s²/N`` would be 1.8× too small)."""
    from adcpkit.stages.watertrack.estimators import clustered_se, event_clusters
    rng = np.random.default_rng(5)
    x = rng.standard_normal(25)
    single = np.arange(25)
    assert clustered_se(x, single, small_sample=False) == pytest.approx(x.std(ddof=1) / 5.0, rel=1e-12)
    assert clustered_se(x, single, small_sample=True) == pytest.approx(x.std(ddof=1) / 5.0 * np.sqrt(24 / 22),
                                                                        rel=1e-12)
    day = 1 / 1440.0
    assert list(event_clusters(np.array([0.0, 20.0, 100.0, 120.0, 300.0]) * day)) == [0, 0, 1, 1, 2]
    assert list(event_clusters(np.arange(7) * 18.0 * day)) == [0, 0, 0, 1, 1, 1, 2]
    rho, n_pairs = 0.8, 20
    labels = np.repeat(np.arange(n_pairs), 2)
    se2 = []
    for _ in range(4000):
        common = rng.standard_normal(n_pairs)
        v = np.sqrt(rho) * np.repeat(common, 2) + np.sqrt(1 - rho) * rng.standard_normal(2 * n_pairs)
        se2.append(clustered_se(v, labels, small_sample=False) ** 2)
    assert np.mean(se2) == pytest.approx((1 + rho) / (2 * n_pairs), rel=0.04)


def test_edited_mean_amplitude_unbiased_on_pure_noise():
    """No truth beyond the construction (A = 1, φ = 2°, nothing but noise): the ratio (5.1),
    the editing and the statistics do not bias A (issue 18 §3, the lawnmower A). 400 cruises of
    28 events: jumps of 8 m/s in random directions, isotropic noise of 0.04 m/s per component on
    both ΔU_R (the denominator) and ΔU_GPS, and 1 event in 10 with 15 times that, which the
    ±0.04 amplitude and ±3° phase clips remove from either side. The ratio of noisy jumps is
    biased only at second order, ``E|z| − A ≈ A·E|ε|²/4`` with ε the relative complex error of
    z: 2.5·10⁻⁵ for the core events, a third of the SE of the mean of the 400 edited means
    (about 7·10⁻⁵, from their own scatter), so that mean must be within 4 SE of A, and the
    phase's within 4 SE of φ; the edit keeps about 91 % (the outliers and a few core events)."""
    from adcpkit.stages.watertrack.events import ratio_columns
    rng = np.random.default_rng(11)
    n_cruise, n_ev, sigma = 400, 28, 0.04
    z_true = np.exp(1j * np.deg2rad(2.0))
    amps, phs, kept = [], [], []
    for _ in range(n_cruise):
        dR_true = 8.0 * np.exp(2j * np.pi * rng.random(n_ev))
        scale = np.where(rng.random(n_ev) < 0.1, 15.0, 1.0)
        noise = [sigma * scale * (rng.standard_normal(n_ev) + 1j * rng.standard_normal(n_ev)) for _ in range(2)]
        dR, dG = dR_true + noise[0], z_true * dR_true + noise[1]
        zeros = np.zeros(n_ev)
        ev = xr.Dataset({"updn": ("event", np.full(n_ev, 2, np.int8)), "t": ("event", np.arange(n_ev) * 0.1),
                         "nabs": ("event", np.full(n_ev, 9)), "nfix": ("event", np.full(n_ev, 9)),
                         "du": ("event", dR.real), "dv": ("event", dR.imag), "var": ("event", zeros),
                         "mvar": ("event", zeros), "dt": ("event", zeros),
                         **{k: ("event", v) for k, v in ratio_columns(dG, dR, 0.0).items()}})
        r = watertrack_statistics(ev)
        amps.append(r.amplitude)
        phs.append(r.phase_deg)
        kept.append(r.n_used / r.n_total)
    amps, phs = np.array(amps), np.array(phs)
    assert abs(amps.mean() - 1.0) < 4 * amps.std(ddof=1) / np.sqrt(n_cruise)
    assert abs(phs.mean() - 2.0) < 4 * phs.std(ddof=1) / np.sqrt(n_cruise)
    assert 0.87 < np.mean(kept) < 0.95
