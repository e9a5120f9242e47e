"""Invariance of the calibration under turning the world (issue 18 §1): tests that need no truth.

The same simulated cruise is made in transformed worlds (:class:`adcpkit.simulate.world.WorldTransform`,
a **world transform** applied to the simulator's truth inputs and its noise draws, not to the
output files): rotated by an arbitrary angle, with east and north swapped, and mirrored east ↔
west. Track, currents, true and gyro headings, attitude headings, GPS errors and every sensor's
noise turn with it; the random draws are the same. A calibration that is right gives:

- **rotation** (by any θ): the same A and the same φ;
- **mirror** (east ↔ west, and east ↔ north, which is the mirror turned by −90°): the same A and
  **−φ**. A mirror turns the whole ship with the world, so its transducer is misaligned the other
  way (φ → −φ, β → −β; the gyro error, dh and the transducer alignment EA change sign, the roll
  too, and beams 1 and 2 trade places), and the truth's ``phase_deg`` changes sign. "The same"
  for a mirror therefore means ``A' = A`` and ``φ' = −φ``, each within the tolerance.

Tolerance, from the brief of the issue: 0.2 standard errors (the calibration's own SE of A and
of φ on the untransformed world), for the final A and φ of :func:`adcpkit.calibrate`, the
water track, and each bottom-track fit. With the same draws the differences are numerical only
(the formats' resolution: 0.01° headings, mm/s velocities, 1e-6 minute positions), 0.00-0.01 SE
here. The cruises have no attitude gaps: a gap is filled by a gyro-error model whose steaming
and Schuler terms follow the north velocity, which a world rotation changes while the simulated
gyro error is carried unchanged (the real gyro's physics knows north; a world-rotated cruise is
not a physical cruise for it). With the gaps of the ``modern`` preset that model moves the
water-track φ by up to 0.08 SE (measured, seed 3).

With the pre-fix ping-editing fill (rejected bins ``nan + 0j``: a north part of 0) the raw
cruise below moves A by about 1 SE under a rotation: the test fails (the closing note of issue 18
quotes it).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import adcpkit
from adcpkit.simulate import config_from_preset, cruise
from adcpkit.simulate.raw import write_raw_pings
from adcpkit.simulate.world import WorldTransform
from adcpkit.stages.pings import average_pings

TOL_SE = 0.2
TRANSFORMS = {
    "rotated 67 deg": WorldTransform(67.0),
    "east and north swapped": WorldTransform.swap_east_north(),
    "mirrored east-west": WorldTransform(0.0, mirror=True),
}
#: A station-rich meridional ``modern`` cruise: legs of 15-25 km with 0.5-1 h stations, so that
#: the water-track events are many and along one axis (the most sensitive to an editing that
#: treats north and east differently); 48 bins of 16 m reach into the range tail of the raw pings.
RAW_CRUISE = dict(duration_days=1.0, ping_interval_s=3.0, n_bins=48, leg_km=(15.0, 25.0),
                  station_hours=(0.5, 1.0), turn_probability=0.0, short_gaps_per_day=0.0)


def _calibrate(ds):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adcpkit.exceptions.AdcpkitWarning)
        return adcpkit.calibrate(ds)


def _assert_same(res, ref, world: WorldTransform, label: str) -> None:
    """A and sense·φ of `res` equal those of `ref` within TOL_SE of `ref`'s SEs: the final values,
    the water track and every bottom-track fit."""
    s = world.sense
    pairs = [("final", res, ref)]
    if ref.watertrack is not None:
        pairs.append(("water track", res.watertrack, ref.watertrack))
    if ref.bottomtrack is not None:
        assert len(res.bottomtrack.fits) == len(ref.bottomtrack.fits), label
        pairs += [(f"BT fit {i}", f.fit, g.fit) for i, (f, g) in enumerate(zip(res.bottomtrack.fits,
                                                                                ref.bottomtrack.fits))]
    for what, a, b in pairs:
        dA = (a.amplitude - b.amplitude) / b.amplitude_se
        dphi = (s * a.phase_deg - b.phase_deg) / b.phase_se_deg
        assert abs(dA) < TOL_SE, f"{label}, {what}: A changed by {dA:+.3f} SE"
        assert abs(dphi) < TOL_SE, f"{label}, {what}: phase changed by {dphi:+.3f} SE"


def test_transform_algebra():
    """The transform acts consistently on vectors and headings: the course over ground of a
    transformed velocity is the transformed course; the east-north swap maps (u, v) to (v, u);
    a mirror twice is the identity; angles change sign under a mirror only."""
    z = np.array([3.0 + 4.0j, -1.0 + 0.5j, 0.2 - 2.0j])
    course = 90.0 - np.rad2deg(np.angle(z))  # clockwise from north
    for w in (WorldTransform(67.0), WorldTransform(-123.0, mirror=True), WorldTransform.swap_east_north()):
        c2 = 90.0 - np.rad2deg(np.angle(w.vector(z)))
        np.testing.assert_allclose((c2 - w.heading(course) + 180.0) % 360.0 - 180.0, 0.0, atol=1e-9)
        np.testing.assert_allclose(np.abs(w.vector(z)), np.abs(z))
    sw = WorldTransform.swap_east_north().vector(z)
    np.testing.assert_allclose(sw, z.imag + 1j * z.real, atol=1e-12)
    m = WorldTransform(0.0, mirror=True)
    np.testing.assert_allclose(m.vector(m.vector(z)), z)
    assert m.angle(2.0) == -2.0 and WorldTransform(30.0).angle(2.0) == 2.0
    assert list(m.beams) == [1, 0, 2, 3]


def test_identity_transform_keeps_every_draw():
    """The identity transform goes through the transform path and changes nothing but the
    positions: every velocity, heading and attitude sample is the untransformed simulator's,
    bit for bit; the positions, integrated with the WGS84 metric factors instead of the
    simulator's CODAS ones, differ by the factors' relative difference (< 10⁻⁴ of the distance
    run; 8 m in 180 km here)."""
    a, _ = cruise("modern", 3, duration_days=0.5)
    b, truth = cruise("modern", 3, duration_days=0.5, world=WorldTransform())
    for name in ("u", "v", "bt_u", "bt_v", "heading", "heading_attitude", "attitude_heading", "pg"):
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    start = config_from_preset("modern").start_lat  # the track starts there (at t = 0)
    for name in ("lat", "fix_lat"):
        run = np.abs(a[name].values - start)
        assert np.nanmax(np.abs(a[name].values - b[name].values) - 1e-4 * run) < 1e-9, name
    assert truth.attrs["world_rotation_deg"] == 0.0 and truth.attrs["world_mirror"] == 0


@pytest.fixture(scope="module")
def ensemble_cruises():
    """The ``modern`` cruise (2.5 days, no attitude gaps) in each transformed world."""
    worlds = {"identity": WorldTransform(), **TRANSFORMS}
    out = {}
    for name, w in worlds.items():
        ds, truth = cruise("modern", 11, world=w, short_gaps_per_day=0.0)
        out[name] = (w, truth, _calibrate(ds))
    return out


@pytest.mark.parametrize("name", sorted(TRANSFORMS))
def test_ensemble_cruise_calibrates_invariantly(ensemble_cruises, name):
    """An ensemble cruise through calibrate alone: A unchanged and φ unchanged (rotation) or
    negated (mirror), within 0.2 SE, for the final values, the water track and each bottom-track
    fit; the truth's φ follows the same rule."""
    w, truth, res = ensemble_cruises[name]
    _, truth0, ref = ensemble_cruises["identity"]
    assert truth.attrs["phase_deg"] == pytest.approx(w.sense * truth0.attrs["phase_deg"])
    assert res.watertrack is not None and res.watertrack.n_used >= 10
    _assert_same(res, ref, w, name)


@pytest.fixture(scope="module")
def raw_cruises(tmp_path_factory):
    """:data:`RAW_CRUISE` as raw pings (ENR + N1R/N2R) in each transformed world, averaged by
    :func:`average_pings` and calibrated."""
    worlds = {"identity": WorldTransform(), **TRANSFORMS}
    out = {}
    for name, w in worlds.items():
        d = tmp_path_factory.mktemp("world")
        files, truth = write_raw_pings(d, "modern", 4, pings_per_file=20000, world=w, **RAW_CRUISE)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", adcpkit.exceptions.AdcpkitWarning)
            ds = average_pings(*files["enr"], *files["n1r"], *files["n2r"], progress=False)
        out[name] = (w, truth, ds, _calibrate(ds))
    return out


@pytest.mark.parametrize("name", sorted(TRANSFORMS))
def test_raw_cruise_calibrates_invariantly(raw_cruises, name):
    """A raw cruise through average_pings → calibrate: the same A and (sense·)φ within 0.2 SE in
    every transformed world, and the ping editing rejects the same share of ping-bins test by
    test (it does not know where north is)."""
    w, truth, ds, res = raw_cruises[name]
    _, truth0, ds0, ref = raw_cruises["identity"]
    assert truth.attrs["phase_deg"] == pytest.approx(w.sense * truth0.attrs["phase_deg"])
    assert ref.watertrack.n_used >= 10 and ref.bottomtrack is not None
    _assert_same(res, ref, w, name)
    for test in ("spike", "correlation", "error_velocity", "sidelobe"):
        n, n0 = int(ds[f"n_rejected_{test}"].sum()), int(ds0[f"n_rejected_{test}"].sum())
        assert abs(n - n0) <= 0.02 * n0 + 10, (test, n, n0)
