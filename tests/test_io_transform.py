"""Tests of adcpkit.io.transform: known rotations, inverses and invariants.

Exact geometry, so tolerances are floating-point (1e-12) except where float32 data are used.
"""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr
from hypothesis import given, settings
from hypothesis import strategies as st

from adcpkit.io.transform import (
    TransformError,
    beam_from_instrument,
    beam_matrix,
    earth_from_beam,
    earth_from_instrument,
    instrument_from_beam,
    instrument_from_earth,
    rotation_matrix,
    ship_from_instrument,
)

angles = st.floats(-360, 720, allow_nan=False)
tilts = st.floats(-30, 30, allow_nan=False)


def test_beam_matrix_values_20_degree_convex():
    m = beam_matrix(20.0, "convex")
    a = 1 / (2 * np.sin(np.deg2rad(20)))
    b = 1 / (4 * np.cos(np.deg2rad(20)))
    np.testing.assert_allclose(m[0], [a, -a, 0, 0])
    np.testing.assert_allclose(m[1], [0, 0, -a, a])
    np.testing.assert_allclose(m[2], [b, b, b, b])
    np.testing.assert_allclose(m[3], [a / np.sqrt(2), a / np.sqrt(2), -a / np.sqrt(2), -a / np.sqrt(2)])
    np.testing.assert_allclose(beam_matrix(20.0, "concave")[:2], -m[:2])


def test_pure_vertical_flow_gives_equal_beams():
    # w (toward the transducer along Z) projects as cos(theta) on every beam
    beams = beam_from_instrument([0.0, 0.0, 0.3, 0.0], 30.0)
    np.testing.assert_allclose(beams, 0.3 * np.cos(np.deg2rad(30)) * np.ones(4), atol=1e-12)


def test_horizontal_flow_on_x_splits_beams_1_and_2():
    beams = beam_from_instrument([1.0, 0.0, 0.0, 0.0], 20.0, "convex")
    s = np.sin(np.deg2rad(20))
    np.testing.assert_allclose(beams, [s, -s, 0, 0], atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=4, max_size=4), st.floats(10, 40),
       st.sampled_from(["convex", "concave"]))
def test_beam_instrument_round_trip(v, angle, pattern):
    back = instrument_from_beam(beam_from_instrument(v, angle, pattern), angle, pattern)
    np.testing.assert_allclose(back, v, atol=1e-9)


def test_three_beam_solution_recovers_consistent_flow():
    xyz = np.array([0.4, -0.2, 0.05, 0.0])
    beams = beam_from_instrument(xyz, 20.0)
    for k in range(4):
        bad = beams.copy()
        bad[k] = np.nan
        out = instrument_from_beam(bad, 20.0, three_beam=True)
        np.testing.assert_allclose(out[:3], xyz[:3], atol=1e-12)
        assert np.isnan(out[3])
        assert np.isnan(instrument_from_beam(bad, 20.0)).all()


def test_known_heading_rotations():
    # instrument Y (beam 3) points along the heading; X is 90 degrees clockwise of it
    for heading, x_to, y_to in [(0, [1, 0, 0], [0, 1, 0]), (90, [0, -1, 0], [1, 0, 0]),
                                (180, [-1, 0, 0], [0, -1, 0]), (270, [0, 1, 0], [-1, 0, 0])]:
        m = rotation_matrix(heading, 0, 0)
        np.testing.assert_allclose(m @ [1, 0, 0], x_to, atol=1e-12)
        np.testing.assert_allclose(m @ [0, 1, 0], y_to, atol=1e-12)


def test_known_tilt_rotations():
    # pitch up 10 degrees (heading 0): the Y axis tilts up
    m = rotation_matrix(0, 10, 0, gimbal_pitch=False)
    np.testing.assert_allclose(m @ [0, 1, 0], [0, np.cos(np.deg2rad(10)), np.sin(np.deg2rad(10))], atol=1e-12)
    # up-looking instrument: Z points down, X mirrored
    m = rotation_matrix(0, 0, 0, orientation="up")
    np.testing.assert_allclose(m, np.diag([-1.0, 1.0, -1.0]), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(angles, tilts, tilts, st.sampled_from(["down", "up"]))
def test_rotation_is_orthonormal_and_inverse_is_transpose(h, p, r, orient):
    m = rotation_matrix(h, p, r, orientation=orient)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m), 1.0, atol=1e-12)
    v = np.array([[0.3, -1.2, 0.1, 0.05]])
    e = earth_from_instrument(v, [h], [p], [r], orientation=orient)
    np.testing.assert_allclose(instrument_from_earth(e, [h], [p], [r], orientation=orient), v, atol=1e-12)
    assert e[0, 3] == 0.05  # error velocity passes through


@settings(max_examples=50, deadline=None)
@given(angles, tilts, tilts)
def test_heading_plus_360_changes_nothing(h, p, r):
    np.testing.assert_allclose(rotation_matrix(h + 360, p, r), rotation_matrix(h, p, r), atol=1e-12)


def test_alignment_adds_to_heading():
    v = np.array([[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(earth_from_instrument(v, [30.0], [0], [0], alignment=45.0),
                               earth_from_instrument(v, [75.0], [0], [0]), atol=1e-12)
    np.testing.assert_allclose(ship_from_instrument(v, 90.0), [[0, -1, 0]], atol=1e-12)


def test_profile_shaped_input_broadcasts_over_cells():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(5, 7, 4))
    h, p, r = rng.uniform(0, 360, 5), rng.normal(0, 5, 5), rng.normal(0, 5, 5)
    e = earth_from_instrument(v, h, p, r)
    for t in range(5):
        m = rotation_matrix(h[t], p[t], r[t])
        np.testing.assert_allclose(e[t, :, :3], v[t, :, :3] @ m.T, atol=1e-12)


def _beam_dataset(earth_truth, heading, pitch, roll, orientation="down"):
    n, nc, _ = earth_truth.shape
    inst = instrument_from_earth(earth_truth, heading, pitch, roll, orientation=orientation)
    beams = beam_from_instrument(inst, 20.0, "convex")
    ds = xr.Dataset(
        {"velocity": (("time", "depth_cell", "beam"), beams.astype(np.float32)),
         "bt_velocity": (("time", "beam"), beams[:, 0, :]),
         "heading": ("time", heading), "pitch": ("time", pitch), "roll": ("time", roll)},
        coords={"time": np.arange(n).astype("datetime64[s]"), "depth_cell": np.arange(1, nc + 1),
                "beam": np.arange(1, 5)})
    ds.attrs = {"coordinate_system": "beam", "beam_angle": 20.0, "beam_pattern": "convex",
                "orientation": orientation, "heading_alignment": 45.0}
    return ds


@pytest.mark.parametrize("orientation", ["down", "up"])
def test_earth_from_beam_dataset_recovers_truth(orientation):
    rng = np.random.default_rng(1)
    truth = np.zeros((6, 3, 4))
    truth[..., :3] = rng.normal(0, 0.5, (6, 3, 3))
    h, p, r = rng.uniform(0, 360, 6), rng.normal(0, 4, 6), rng.normal(0, 4, 6)
    ds = _beam_dataset(truth, h, p, r, orientation)
    before = ds.copy(deep=True)
    out = earth_from_beam(ds)
    xr.testing.assert_identical(ds, before)  # input not mutated
    assert out.attrs["coordinate_system"] == "earth" and "earth_from_beam" in out.attrs["transform_history"]
    np.testing.assert_allclose(out.velocity.values, truth, atol=2e-6)  # float32 storage
    np.testing.assert_allclose(out.bt_velocity.values, truth[:, 0, :], atol=1e-12)


def test_earth_from_beam_with_gyro_heading_uses_alignment():
    rng = np.random.default_rng(2)
    truth = np.zeros((4, 2, 4))
    truth[..., :3] = rng.normal(0, 0.5, (4, 2, 3))
    gyro = rng.uniform(0, 360, 4)
    ds = _beam_dataset(truth, gyro + 45.0, np.zeros(4), np.zeros(4))
    out = earth_from_beam(ds, heading=gyro)  # EA = 45 from the attributes
    np.testing.assert_allclose(out.velocity.values, truth, atol=2e-6)


def test_errors():
    ds = _beam_dataset(np.zeros((2, 1, 4)), np.zeros(2), np.zeros(2), np.zeros(2))
    ds.attrs["coordinate_system"] = "earth"
    with pytest.raises(TransformError, match="coordinate_system='earth'"):
        earth_from_beam(ds)
    with pytest.raises(TransformError):
        beam_matrix(95.0)
    with pytest.raises(TransformError):
        instrument_from_beam(np.zeros((3, 3)), 20.0)
    with pytest.raises(ValueError):  # TransformError is a ValueError
        rotation_matrix(0, 0, 0, orientation="sideways")
