"""Rotations, quaternions and transforms: hand-computed values and round trips."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.errors import KinematicsError
from puppet.kinematics import transforms as tf

finite = st.floats(-10.0, 10.0, allow_nan=False)
quats = st.lists(finite, min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 1e-3)


def Rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def test_hand_values() -> None:
    h = math.sqrt(0.5)
    np.testing.assert_allclose(tf.quat_to_matrix([h, 0, 0, h]), Rz(math.pi / 2), atol=1e-15)
    np.testing.assert_allclose(tf.quat_to_matrix([2 * h, 0, 0, 2 * h]), Rz(math.pi / 2), atol=1e-15)  # normalised
    np.testing.assert_allclose(tf.matrix_to_quat(Rz(math.pi / 2)), [h, 0, 0, h], atol=1e-15)
    np.testing.assert_allclose(tf.matrix_to_quat(np.diag([1.0, -1, -1])), [0, 1, 0, 0], atol=1e-15)
    # URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll); rpy (90, 0, 90) deg maps x -> y... and z -> x
    R = tf.rpy_to_matrix(math.pi / 2, 0, math.pi / 2)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(tf.axis_angle_to_matrix([0, 0, 2.0], 0.3), Rz(0.3), atol=1e-15)
    assert tf.skew([1, 2, 3]) @ np.array([4, 5, 6.0]) == pytest.approx(np.cross([1, 2, 3], [4, 5, 6]))
    assert tf.quat_multiply([h, 0, 0, h], [h, 0, 0, h]) == pytest.approx([0, 0, 0, 1], abs=1e-15)


@settings(max_examples=50, deadline=None)
@given(q=quats)
def test_quaternion_round_trip(q) -> None:
    R = tf.quat_to_matrix(q)
    assert tf.is_rotation(R)
    q2 = tf.matrix_to_quat(R)
    qn = np.asarray(q) / np.linalg.norm(q)
    assert min(np.abs(q2 - qn).max(), np.abs(q2 + qn).max()) < 1e-9
    np.testing.assert_allclose(tf.quat_to_matrix(q2), R, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(r=st.floats(-3.1, 3.1), p=st.floats(-1.55, 1.55), y=st.floats(-3.1, 3.1))
def test_rpy_round_trip(r, p, y) -> None:
    R = tf.rpy_to_matrix(r, p, y)
    np.testing.assert_allclose(R, Rz(y) @ tf.axis_angle_to_matrix([0, 1, 0], p) @ tf.axis_angle_to_matrix([1, 0, 0], r),
                               atol=1e-12)
    np.testing.assert_allclose(tf.rpy_to_matrix(*tf.matrix_to_rpy(R)), R, atol=1e-9)


def test_rpy_gimbal_lock() -> None:
    R = tf.rpy_to_matrix(0.4, math.pi / 2, 0.1)
    np.testing.assert_allclose(tf.rpy_to_matrix(*tf.matrix_to_rpy(R)), R, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(q=quats, angle=st.one_of(st.floats(0.0, math.pi), st.floats(math.pi - 1e-6, math.pi), st.floats(0, 1e-7)))
def test_log_exp_round_trip_including_near_pi_and_zero(q, angle) -> None:
    axis = np.asarray(q[:3]) if np.linalg.norm(q[:3]) > 1e-3 else np.array([1.0, 0, 0])
    axis = axis / np.linalg.norm(axis)
    R = tf.axis_angle_to_matrix(axis, angle)
    w = tf.rotation_log(R)
    assert np.linalg.norm(w) == pytest.approx(angle, abs=1e-7)
    np.testing.assert_allclose(tf.rotation_exp(w), R, atol=1e-7)
    assert tf.rotation_angle(R, np.eye(3)) == pytest.approx(angle, abs=1e-7)


def test_rotation_error_is_world_frame() -> None:
    R = tf.rpy_to_matrix(0.1, 0.2, 0.3)
    w = np.array([0.01, -0.02, 0.015])
    Rt = tf.rotation_exp(w) @ R
    np.testing.assert_allclose(tf.rotation_error(Rt, R), w, atol=1e-12)


def test_transforms() -> None:
    R = tf.rpy_to_matrix(0.3, -0.2, 1.0)
    T = tf.make_transform(R, [1, 2, 3])
    np.testing.assert_allclose(T @ tf.transform_inverse(T), np.eye(4), atol=1e-15)
    np.testing.assert_allclose(tf.translation([1, 2, 3])[:3, 3], [1, 2, 3])
    assert tf.make_transform().tolist() == np.eye(4).tolist()


@pytest.mark.parametrize("call,match", [
    (lambda: tf.quat_to_matrix([0, 0, 0, 0]), "zero norm"),
    (lambda: tf.quat_to_matrix([1, 0, 0]), "expected a 4-vector"),
    (lambda: tf.quat_to_matrix([1, np.nan, 0, 0]), "NaN or inf"),
    (lambda: tf.axis_angle_to_matrix([0, 0, 0], 1.0), "zero vector"),
    (lambda: tf.axis_angle_to_matrix([0, 0, 1], float("inf")), "not finite"),
    (lambda: tf.make_transform(np.eye(2)), "expected a 3x3"),
    (lambda: tf.rpy_to_matrix(0, float("nan"), 0), "NaN or inf"),
])
def test_errors(call, match) -> None:
    with pytest.raises(KinematicsError, match=match):
        call()
