"""Known answers for the rotation helpers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from kneetrack.rotations import axis_angle_matrix, quat_rotate, quat_to_matrix, rot_z, rotation_aligning

vec = st.lists(st.floats(-10, 10, allow_nan=False), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 1e-3)


@given(vec)
@settings(max_examples=100, deadline=None)
def test_rotation_aligning_maps_gravity_to_plus_z(g):
    R = rotation_aligning(np.array(g), np.array([0, 0, 1.0]))
    assert np.allclose(R @ (np.array(g) / np.linalg.norm(g)), [0, 0, 1], atol=1e-9)
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_rotation_aligning_antiparallel():
    R = rotation_aligning(np.array([0, 0, -2.0]), np.array([0, 0, 1.0]))
    assert np.allclose(R @ [0, 0, -1], [0, 0, 1])


@given(vec, st.floats(-np.pi, np.pi))
@settings(max_examples=100, deadline=None)
def test_rodrigues_matches_scipy(axis, angle):
    axis = np.array(axis) / np.linalg.norm(axis)
    assert np.allclose(axis_angle_matrix(axis, angle), Rotation.from_rotvec(axis * angle).as_matrix(), atol=1e-9)


def test_rot_z_is_eq3():
    b = 0.3
    assert np.allclose(rot_z(b), [[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1]])


def test_quaternion_matrix_matches_scipy():
    q = Rotation.random(20, random_state=3)
    wxyz = np.roll(q.as_quat(), 1, axis=1)
    assert np.allclose(quat_to_matrix(wxyz), q.as_matrix())
    v = np.random.default_rng(0).standard_normal((20, 3))
    assert np.allclose(quat_rotate(wxyz, v), q.apply(v))


def test_angle_between_directions_and_lines():
    from kneetrack.rotations import angle_between_deg

    x, y = np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.5, 0.0])
    assert angle_between_deg(x, y) == pytest.approx(90.0)
    assert angle_between_deg(x, -x) == pytest.approx(180.0)
    assert angle_between_deg(x, -x, lines=True) == pytest.approx(0.0)
    tilted = np.array([np.cos(np.radians(30)), np.sin(np.radians(30)), 0.0]) * 3
    assert angle_between_deg(x, -tilted, lines=True) == pytest.approx(30.0)
    assert angle_between_deg(x, x * 1.0000001) == pytest.approx(0.0, abs=1e-5)  # no NaN from rounding past 1
