"""Exact local metres on WGS84 (adcpkit.core.geodesy; issue 13 part 1).

The property tests build noise-free cruises whose positions are integrated on the WGS84
ellipsoid by a track integrator written here, independent of adcpkit: RK4 on
``dλ/dt = u_E/(N cos φ)``, ``dφ/dt = u_N/M`` with 1-s steps (its truncation error is below
10⁻⁹ m over a loop), with the ship's velocity ``u_E + i·u_N`` in the local east/north frame
(constant speed, constant course or constant turn rate per piece). The bottom track is the
exact ensemble mean of that velocity (the same RK4 integrating ``dD/dt = u``), A = 1 and φ = 0,
and the ADCP water velocity relative to the ship is minus it (ocean at rest). Any error in A
or φ is then the metric's: the tolerances |A − 1| ≤ 2·10⁻⁵ and |φ| ≤ 0.002° are those of the
issue. The old equirectangular metric (one American Practical Navigator factor at the mean
latitude) gave A − 1 = −4.6·10⁻⁴ and φ = −0.028° on the 62° S loop.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import xarray as xr

from adcpkit.core.geodesy import (
    lonlat_from_path_metres,
    metres_per_degree_wgs84,
    offset_lonlat,
    path_metres_from_lonlat,
    radii_of_curvature,
)
from adcpkit.core.navigation import displacement_m, ship_velocity_from_fixes, translate_fixes
from adcpkit.exceptions import CalibrationQualityWarning
from adcpkit.stages.bottomtrack import bottomtrack_calibration, fit_displacement
from adcpkit.stages.watertrack import watertrack_calibration

A_TOL = 2e-5
PHI_TOL_DEG = 0.002

# ------------------------------------------------------------------ independent track integrator

_A = 6378137.0
_E2 = (1 / 298.257223563) * (2 - 1 / 298.257223563)


def _radii(lat_rad):
    """WGS84 M and N (written again here so the test does not lean on adcpkit.core.geodesy)."""
    w = 1.0 - _E2 * np.sin(lat_rad) ** 2
    return _A * (1 - _E2) / w ** 1.5, _A / np.sqrt(w)


def _velocity(pieces, t):
    """Ship velocity (complex, east + i north, m/s) at time t (s) for `pieces` =
    [(t_start, t_end, speed, course0_deg, turn_rate_deg_s), ...]."""
    for t0, t1, speed, c0, rate in pieces:
        if t0 <= t < t1 or (t == t1 and t1 == pieces[-1][1]):
            c = np.deg2rad(c0 + rate * (t - t0))
            return speed * (np.sin(c) + 1j * np.cos(c))
    raise AssertionError("time outside the track")


def _track(legs, *, turn_rate=0.5, speed=6.0):
    """Pieces for straight legs [(course_deg, seconds), ...] joined by turns at `turn_rate`
    deg/s (the turn takes whole seconds: the angle is rounded to a multiple of the rate)."""
    pieces, t = [], 0.0
    for k, (course, dur) in enumerate(legs):
        if k:
            prev = pieces[-1][3]
            d = (course - prev + 180.0) % 360.0 - 180.0
            n = int(round(abs(d) / turn_rate))
            if n:
                pieces.append((t, t + n, speed, prev, np.sign(d) * turn_rate))
                t += n
            course = prev + np.sign(d) * turn_rate * n
        pieces.append((t, t + dur, speed, course, 0.0))
        t += dur
    return pieces


def _integrate(pieces, lon0, lat0, dt=1.0):
    """RK4 on the ellipsoid: times (s), lon, lat (degrees), D (complex integrated velocity, m)."""
    t_end = pieces[-1][1]
    n = int(round(t_end / dt))
    ts = np.arange(n + 1) * dt
    th = np.minimum(np.arange(2 * n + 1) * dt / 2, t_end)
    u = np.array([_velocity(pieces, t) for t in th])  # velocity at the half steps
    ue, un = u.real.tolist(), u.imag.tolist()
    lam = np.empty(n + 1)
    phi = np.empty(n + 1)
    lam[0], phi[0] = math.radians(lon0), math.radians(lat0)
    a, e2 = _A, _E2

    def rates(j, ph):
        w = 1.0 - e2 * math.sin(ph) ** 2
        return ue[j] / (a / math.sqrt(w) * math.cos(ph)), un[j] / (a * (1 - e2) / w ** 1.5)

    la, ph = lam[0], phi[0]
    for i in range(n):
        j = 2 * i
        k1 = rates(j, ph)
        k2 = rates(j + 1, ph + dt / 2 * k1[1])
        k3 = rates(j + 1, ph + dt / 2 * k2[1])
        k4 = rates(j + 2, ph + dt * k3[1])
        la += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        ph += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        lam[i + 1], phi[i + 1] = la, ph
    # D by Simpson's rule on the same half steps (RK4 of dD/dt = u(t))
    inc = dt / 6 * (u[0:-1:2] + 4 * u[1::2] + u[2::2])
    D = np.concatenate([[0j], np.cumsum(inc)])
    return ts, np.rad2deg(lam), np.rad2deg(phi), D


def _cruise(legs, lon0, lat0, *, ens_s=60.0, fix_s=None, n_bins=0, speed=6.0):
    """A noise-free cruise Dataset on the track (A = 1, φ = 0): BT = exact ensemble-mean ground
    velocity; with `n_bins`, water velocity relative to the ship = −that; fixes every `fix_s`
    seconds (None: ensemble start/end positions only)."""
    pieces = _track(legs, speed=speed)
    ts, lon, lat, D = _integrate(pieces, lon0, lat0)
    n = int(ts[-1] // ens_s)
    te = ens_s * np.arange(1, n + 1)
    idx_e = np.round(te).astype(int)
    idx_s = idx_e - int(ens_s)
    U = (D[idx_e] - D[idx_s]) / ens_s
    t0 = np.datetime64("2021-03-01T00:00:00", "ns")
    to_t = lambda s: t0 + np.round(np.asarray(s) * 1e9).astype("int64").astype("timedelta64[ns]")
    data = {
        "time_start": ("time", to_t(te - ens_s)),
        "bt_u": ("time", U.real), "bt_v": ("time", U.imag),
        "bt_depth": ("time", np.full(n, 200.0)),
        "lon": ("time", lon[idx_e]), "lat": ("time", lat[idx_e]),
        "lon_start": ("time", lon[idx_s]), "lat_start": ("time", lat[idx_s]),
        "heading": ("time", np.rad2deg(np.angle(1j * np.conj(U))) % 360.0),
    }
    coords = {"time": to_t(te)}
    if fix_s is not None:
        k = np.arange(0, ts.size, int(fix_s))
        data["fix_lon"], data["fix_lat"] = ("fix_time", lon[k]), ("fix_time", lat[k])
        coords["fix_time"] = to_t(ts[k])
    if n_bins:
        S = np.repeat(-U[:, None], n_bins, axis=1)
        data["u"], data["v"] = (("time", "depth_cell"), S.real), (("time", "depth_cell"), S.imag)
        data["depth"] = ("depth_cell", 20.0 + 8.0 * np.arange(n_bins))
        data["pg"] = (("time", "depth_cell"), np.full((n, n_bins), 100, np.int8))
        coords["depth_cell"] = np.arange(1, n_bins + 1)
    return xr.Dataset(data, coords=coords,
                      attrs={"yearbase": 2021, "instrument": "nb150", "cruise_id": "geodesy",
                             "ensemble_seconds": ens_s})


def _square(side_m=9000.0, speed=6.0, loops=1, start_course=0.0, turn="right"):
    dur = round(side_m / speed)
    sgn = 1 if turn == "right" else -1
    return [((start_course + sgn * 90.0 * k) % 360.0, dur) for k in range(4 * loops)]


def _grid(leg_m=9000.0, step_m=1500.0, n_legs=5, speed=6.0):
    """Lawn-mower survey: north-south legs stepped east."""
    legs = []
    for k in range(n_legs):
        legs.append((0.0 if k % 2 == 0 else 180.0, round(leg_m / speed)))
        if k < n_legs - 1:
            legs.append((90.0, round(step_m / speed)))
    return legs


def _assert_exact(A, phi_deg, what):
    assert abs(A - 1.0) <= A_TOL, f"{what}: A - 1 = {A - 1:.3g}"
    assert abs(phi_deg) <= PHI_TOL_DEG, f"{what}: phi = {phi_deg:.3g} deg"


# ------------------------------------------------------------------ unit checks of the module

def test_radii_and_metric_factors():
    """WGS84 values: N = a at the equator, M = a(1 − e²); 111,319.491 m per degree longitude
    and 110,574.276 m per degree latitude at the equator, 111,693.9 m per degree latitude at
    the pole (standard tables)."""
    m, n = radii_of_curvature(0.0)
    assert n == pytest.approx(6378137.0, abs=1e-6)
    assert m == pytest.approx(6378137.0 * (1 - _E2), abs=1e-6)
    hx, hy = metres_per_degree_wgs84(np.array([0.0, 90.0]))
    assert hx[0] == pytest.approx(111319.491, abs=1e-3)
    assert hy[0] == pytest.approx(110574.276, abs=1e-3)
    assert hy[1] == pytest.approx(111693.98, abs=0.01)


def test_meridian_arc_matches_series():
    """North displacement from the equator to 62° equals the meridian arc length of the Helmert
    series (an independent closed form) to 1 mm over 62° in 1-degree steps."""
    n3 = (1 / 298.257223563) / (2 - 1 / 298.257223563)
    p = np.deg2rad(62.0)
    arc = _A / (1 + n3) * ((1 + n3 ** 2 / 4 + n3 ** 4 / 64) * p
                           - 1.5 * (n3 - n3 ** 3 / 8) * np.sin(2 * p)
                           + 15 / 16 * (n3 ** 2 - n3 ** 4 / 4) * np.sin(4 * p)
                           - 35 / 48 * n3 ** 3 * np.sin(6 * p))
    lat = np.linspace(0.0, 62.0, 63)
    x, y = path_metres_from_lonlat(np.zeros(63), lat)
    assert y[-1] == pytest.approx(arc, abs=1e-3)
    np.testing.assert_allclose(x, 0.0)


def test_path_metres_roundtrip_nan_and_dateline():
    """lonlat_from_path_metres inverts path_metres_from_lonlat (1e-10 degrees); NaN positions
    stay NaN and the track continues across them; wrapped longitudes are unwrapped."""
    lon = np.array([179.99, 179.995, -179.998, np.nan, -179.99])
    lat = np.array([-62.0, -61.99, -61.98, np.nan, -61.97])
    x, y = path_metres_from_lonlat(lon, lat)
    assert np.isnan(x[3]) and np.isnan(y[3])
    assert x[0] == y[0] == 0.0 and (np.diff(x[[0, 1, 2, 4]]) > 0).all()
    ok = np.isfinite(x)
    lon2, lat2 = lonlat_from_path_metres(x[ok], y[ok], 179.99, -62.0)
    np.testing.assert_allclose(lon2, np.unwrap(lon[ok], period=360.0), atol=1e-10)
    np.testing.assert_allclose(lat2, lat[ok], atol=1e-10)
    dx, dy = displacement_m(lon[0], lat[0], lon[1] , lat[1])
    assert (dx, dy) == pytest.approx((x[1], y[1]))


def test_offset_lonlat_against_integrator():
    """A 30-m lever-arm offset at 62° S equals a fine RK integration of the same displacement
    (straight in the local frame) to 0.1 mm."""
    e, nn = 12.0, -27.5
    pieces = [(0.0, 10.0, np.hypot(e, nn) / 10.0, np.rad2deg(np.arctan2(e, nn)), 0.0)]
    _, lon, lat, _ = _integrate(pieces, 150.0, -62.0, dt=0.5)
    lon2, lat2 = offset_lonlat(150.0, -62.0, e, nn)
    hx, hy = metres_per_degree_wgs84(-62.0)
    assert abs(lon2 - lon[-1]) * hx < 1e-4 and abs(lat2 - lat[-1]) * hy < 1e-4


# ------------------------------------------------------------------ property tests, bottom track

CASES = [
    # (name, lon0, lat0)
    ("equator", 150.0, 0.0),
    ("26N", -40.0, 26.0),
    ("26S", 30.0, -26.0),
    ("62N", -20.0, 62.0),
    ("62S", 150.0, -62.0),
]


@pytest.mark.parametrize("name,lon0,lat0", CASES, ids=[c[0] for c in CASES])
def test_bt_square_loop_is_exact(name, lon0, lat0):
    """9-km square loop, 1-min ensembles, positions at the ensemble ends (SA-era layout):
    the displacement fit gives A = 1, φ = 0 within 2e-5 and 0.002° (the equirectangular
    metric gave −4.6e-4 and −0.028° at 62° S, −1.4e-4 at 26° S)."""
    ds = _cruise(_square(), lon0, lat0)
    fit = fit_displacement(ds, se="white")
    _assert_exact(fit.amplitude, fit.phase_deg, f"BT loop at {name}")
    assert fit.rms_2d_m < 0.05
    vel = fit_displacement(ds, method="velocity", se="white")
    _assert_exact(vel.amplitude, vel.phase_deg, f"BT loop (velocity form) at {name}")


@pytest.mark.parametrize("name,lon0,lat0", [("26N", 10.0, 26.0), ("62S", -70.0, -62.0),
                                             ("equator", 0.0, 0.0)],
                         ids=["26N", "62S", "equator"])
def test_bt_survey_grid_with_high_rate_fixes_is_exact(name, lon0, lat0):
    """Lawn-mower grid (five 9-km legs 1.5 km apart, 0.5°/s turns), 10-s ensembles and 10-s
    fixes on ``fix_time``: exact. (With 1-min ensembles the fixes inside a turning ensemble sit
    up to the sagitta, 23 m, off the linearly interpolated BT displacement: A − 1 = 2.3e-4 on
    this grid, a limit of ensemble-mean BT, not of the metric; docs/calibration.md.)"""
    ds = _cruise(_grid(), lon0, lat0, ens_s=10.0, fix_s=10)
    fit = fit_displacement(ds, se="white")
    _assert_exact(fit.amplitude, fit.phase_deg, f"BT grid at {name}")


@pytest.mark.parametrize("lat0", [-62.0, 26.0])
def test_bt_loop_across_the_dateline_is_exact(lat0):
    """A loop centred on the 180° meridian (longitudes continue past 180, the data model's
    unwrapped convention): exact."""
    hx, _ = metres_per_degree_wgs84(lat0)
    ds = _cruise(_square(start_course=90.0, turn="left"), 180.0 - 4500.0 / hx, lat0, ens_s=10.0,
                 fix_s=10)
    assert ds["fix_lon"].max() > 180.0 > ds["fix_lon"].min()
    fit = fit_displacement(ds, se="white")
    _assert_exact(fit.amplitude, fit.phase_deg, f"BT dateline loop at {lat0}")


# ------------------------------------------------------------------ property tests, GPS velocities

@pytest.mark.parametrize("name,lon0,lat0", CASES + [("dateline62S", 179.9, -62.0)],
                         ids=[c[0] for c in CASES] + ["dateline62S"])
def test_watertrack_gps_velocities_are_exact(name, lon0, lat0):
    """Two 15-km square loops (50-min legs at 5 m/s, 5-min ensembles, 10-s fixes): every turn
    is a water-track event and their mean is A = 1, φ = 0 within 2e-5 and 0.002° (the APN
    metric alone was off by up to 6e-5 in north, 4e-5 in east)."""
    ds = _cruise(_square(15000.0, speed=5.0, loops=2, start_course=45.0), lon0, lat0,
                 ens_s=300.0, fix_s=10, n_bins=20, speed=5.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wt = watertrack_calibration(ds)
    assert wt.n_total >= 5
    _assert_exact(wt.amplitude, wt.phase_deg, f"WT at {name}")
    _assert_exact(wt.amplitude_ls, wt.phase_ls_deg, f"WT least squares at {name}")
    V = ship_velocity_from_fixes(ds)
    straight = np.abs(np.diff(ds["heading"].values, prepend=np.nan)) < 1e-6
    err = (V["u_ship"] + 1j * V["v_ship"]).values - (ds["bt_u"] + 1j * ds["bt_v"]).values
    assert np.abs(err[straight]).max() < 1e-6  # m/s, ensembles on a constant course


def test_lever_arm_translation_is_exact_at_high_latitude():
    """translate_fixes moves ensemble positions by the arm rotated into east/north (WGS84
    radii): on a constant course the move, measured with this file's own radii, is the arm to
    1 mm at 62° S (the APN factors were off by 4e-5 x 31 m, about 1 mm, too)."""
    ds = _cruise(_square(3000.0), 150.0, -62.0)
    starboard, forward = 1.5, -31.0
    moved = translate_fixes(ds, starboard, forward)
    hd = ds["heading"].values
    straight = np.concatenate([[False], (hd[1:-1] == hd[:-2]) & (hd[1:-1] == hd[2:]), [False]])
    assert straight.sum() > 10
    h = np.deg2rad(hd)
    e = starboard * np.cos(h) + forward * np.sin(h)
    n = -starboard * np.sin(h) + forward * np.cos(h)
    lat_m = np.deg2rad(0.5 * (ds["lat"].values + moved["lat"].values))
    m, nn = _radii(lat_m)
    dx = np.deg2rad(moved["lon"].values - ds["lon"].values) * nn * np.cos(lat_m)
    dy = np.deg2rad(moved["lat"].values - ds["lat"].values) * m
    np.testing.assert_allclose(dx[straight], e[straight], atol=2e-4)
    np.testing.assert_allclose(dy[straight], n[straight], atol=2e-4)


def test_docstring_examples():
    """The examples in adcpkit.core.geodesy run (tests/test_docstrings.py practice)."""
    import doctest

    import adcpkit.core.geodesy

    result = doctest.testmod(adcpkit.core.geodesy, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 2 and result.failed == 0


def test_bt_positions_at_ensemble_edges_remove_the_mid_ensemble_bias():
    """5-min BT ensembles with 10-s fixes on the 26° N grid: every fix (``positions="fixes"``,
    which warns) compares
    mid-ensemble positions with the linearly interpolated BT displacement and is off by the
    turn sagitta (A − 1 ≈ +9e-3, φ ≈ −0.15°); ``positions="edges"`` compares positions at the
    ensemble edges only, where the integrated BT is exact: within 2e-5 and 0.002°."""
    ds = _cruise(_grid(), 10.0, 26.0, ens_s=300.0, fix_s=10)
    with pytest.warns(CalibrationQualityWarning, match="positions='fixes'"):
        every = fit_displacement(ds, se="white", positions="fixes")
    assert every.amplitude - 1 > 1e-3 and every.phase_deg < -0.05
    auto = fit_displacement(ds, se="white")  # the default, "auto": dense fixes -> the edges
    assert auto.positions == "edges" and auto.n_total == ds.sizes["time"] + 1
    edges = fit_displacement(ds, se="white", positions="edges")
    _assert_exact(edges.amplitude, edges.phase_deg, "BT grid, positions at the edges")
    assert edges.n_total == ds.sizes["time"] + 1
    with pytest.raises(ValueError, match="positions"):
        fit_displacement(ds, positions="mid")
    res = bottomtrack_calibration(ds, positions="edges", btplot=False)
    fit = res.fits[0].fit
    _assert_exact(fit.amplitude, fit.phase_deg, "bottomtrack_calibration, edges")
    assert res.thresholds["positions"] == "edges"
