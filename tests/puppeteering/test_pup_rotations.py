"""Rotation helpers against Rodrigues' formula and reconstruction."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.puppeteering.rotations import (axis_rotations, euler_channels, rotations_about,
                                           signed_permutation, split_rotation, twist_angle)

angles = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(angles)
def test_axis_rotations_match_rodrigues(a):
    for axis, u in zip("xyz", np.eye(3)):
        np.testing.assert_allclose(axis_rotations(axis, np.array([a]))[0], rotations_about(u, [a])[0],
                                   atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(angles, st.floats(-1.4, 1.4), angles, st.sampled_from(["XYZ", "ZXY", "YZX", "ZYX", "XZY", "YXZ"]))
def test_euler_channels_reconstruct_the_rotation(a, b, c, order):
    r = (axis_rotations(order[0].lower(), [a]) @ axis_rotations(order[1].lower(), [b])
         @ axis_rotations(order[2].lower(), [c]))
    got = euler_channels(r, order)[0]
    np.testing.assert_allclose(got, [a, b, c], atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(angles, st.floats(-1.4, 1.4), angles)
def test_split_rotation_on_arbitrary_orthogonal_axes(a, b, c):
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    a1, a2, a3 = q[:, 0], q[:, 1], -np.cross(q[:, 0], q[:, 1])     # a left-handed third axis
    r = rotations_about(a1, [a]) @ rotations_about(a2, [b]) @ rotations_about(a3, [c])
    np.testing.assert_allclose(split_rotation(r, [a1, a2, a3])[0], [a, b, c], atol=1e-9)
    r2 = rotations_about(a1, [a]) @ rotations_about(a2, [b])
    np.testing.assert_allclose(split_rotation(r2, [a1, a2])[0], [a, b], atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.floats(-3.1, 3.1), st.floats(-1.0, 1.0))
def test_twist_angle_of_pure_and_swung_rotations(a, swing):
    u = np.array([0.0, 0.6, 0.8])
    assert twist_angle(rotations_about(u, [a]), u)[0] == pytest.approx(a, abs=1e-9)
    # a swing about an axis perpendicular to u, applied after the twist, leaves the twist unchanged
    v = np.array([1.0, 0, 0])
    r = rotations_about(v, [swing]) @ rotations_about(u, [a])
    assert twist_angle(r, u)[0] == pytest.approx(a, abs=1e-9)


def test_split_rotation_rejects_non_orthogonal_axes():
    with pytest.raises(ValueError, match="orthogonal"):
        split_rotation(np.eye(3)[None], [np.array([1.0, 0, 0]), np.array([1.0, 1, 0])])


def test_signed_permutation():
    p = signed_permutation(["z", "x", "y"])
    np.testing.assert_array_equal(p @ [1, 2, 3], [3, 1, 2])
    np.testing.assert_array_equal(signed_permutation(["x", "-z", "y"]) @ [1, 2, 3], [1, -3, 2])
    for bad in (["x", "x", "y"], ["x", "y"], ["x", "y", "w"]):
        with pytest.raises(ValueError):
            signed_permutation(bad)
