"""Small vectorised rotation helpers for retargeting (pure numpy, batched over frames).

All angles are in [rad]; rotation matrices act on column vectors (``v_parent = R @ v_child``).
"""
from __future__ import annotations

import numpy as np

from puppet.errors import MotionError

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


def axis_rotations(axis: str, angles: np.ndarray) -> np.ndarray:
    """Rotations about a coordinate axis ``x``/``y``/``z`` by ``angles`` [rad], shape (n,) -> (n, 3, 3)."""
    a = np.asarray(angles, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros(a.shape + (3, 3))
    i = _AXIS_INDEX[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    out[..., i, i] = 1.0
    out[..., j, j] = c
    out[..., k, k] = c
    out[..., j, k] = -s
    out[..., k, j] = s
    return out


def rotations_about(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotations about a unit ``axis`` (3,) by ``angles`` [rad], shape (n,) -> (n, 3, 3) (Rodrigues)."""
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u)
    a = np.asarray(angles, dtype=float)[..., None, None]
    k = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + np.sin(a) * k + (1.0 - np.cos(a)) * (k @ k)


def decompose_xyz(r: np.ndarray) -> np.ndarray:
    """Angles (a, b, c) [rad] with ``R = Rx(a) @ Ry(b) @ Rz(c)``, batched: (n, 3, 3) -> (n, 3).

    b is in [-pi/2, pi/2]; at the singularity (|b| = pi/2) c is set to 0.
    """
    r = np.asarray(r, dtype=float)
    a = np.arctan2(-r[..., 1, 2], r[..., 2, 2])
    b = np.arctan2(r[..., 0, 2], np.hypot(r[..., 0, 0], r[..., 0, 1]))
    c = np.arctan2(-r[..., 0, 1], r[..., 0, 0])
    singular = np.hypot(r[..., 0, 0], r[..., 0, 1]) < 1e-9
    if np.any(singular):  # gimbal lock: only a - c (or a + c) is defined; put it all in a
        a = np.where(singular, np.arctan2(r[..., 2, 1], r[..., 1, 1]), a)
        c = np.where(singular, 0.0, c)
    return np.stack([a, b, c], axis=-1)


def twist_angle(r: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The twist [rad] of rotations ``r`` (n, 3, 3) about a unit ``axis`` (swing-twist decomposition).

    For a pure rotation about ``axis`` this is exactly its angle, in (-pi, pi].
    """
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u)
    r = np.asarray(r, dtype=float)
    # quaternion (w, v) of R: 4 w^2 = 1 + trace, 4 w v = d below; twist = 2 atan2(v.u, w)
    # = 2 atan2(d.u, 4 w^2) for w > 0, which needs no square root.
    w4 = 1.0 + r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    d = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]],
                 axis=-1)
    angle = 2.0 * np.arctan2(d @ u, w4)
    return np.arctan2(np.sin(angle), np.cos(angle))


def signed_permutation(spec: list[str] | tuple[str, ...]) -> np.ndarray:
    """The matrix P with ``v_target = P @ v_source`` for an axis remap such as ``["x", "-z", "y"]``.

    ``spec[i]`` names the source axis (optionally negated) that becomes target axis i. Raises
    ``ValueError`` if ``spec`` is not a signed permutation of x, y, z.
    """
    if len(spec) != 3:
        raise MotionError("an axis remap lists exactly 3 axes")
    p = np.zeros((3, 3))
    used = set()
    for i, item in enumerate(spec):
        text = str(item).strip().lower()
        sign = -1.0 if text.startswith("-") else 1.0
        name = text.lstrip("+-")
        if name not in _AXIS_INDEX or name in used:
            raise MotionError(f"axis remap {list(spec)!r} is not a signed permutation of x, y, z")
        used.add(name)
        p[i, _AXIS_INDEX[name]] = sign
    if abs(abs(np.linalg.det(p)) - 1.0) > 1e-9:  # pragma: no cover - guarded by the checks above
        raise MotionError("axis remap is singular")
    return p


def split_rotation(r: np.ndarray, axes: list[np.ndarray] | tuple[np.ndarray, ...]) -> np.ndarray:
    """Angles (n, k) [rad] with ``r ~= Rot(a_1, q_1) @ ... @ Rot(a_k, q_k)`` for k = 1, 2 or 3 axes.

    1 axis: the twist about it. 2 or 3 axes: Tait-Bryan angles in the given order; the first two axes
    must be orthogonal and a third must be +-(a_1 x a_2); with 2 axes the third angle is dropped (a
    best fit, exact when r has no such component). Raises ``ValueError`` for other axis sets.
    """
    units = [np.asarray(a, float) / np.linalg.norm(a) for a in axes]
    r = np.asarray(r, float)
    if len(units) == 1:
        return twist_angle(r, units[0])[..., None]
    if len(units) not in (2, 3):
        raise MotionError(f"can split a rotation into 1, 2 or 3 axes, not {len(units)}")
    a1, a2 = units[0], units[1]
    if abs(float(a1 @ a2)) > 1e-6:
        raise MotionError("the first two axes must be orthogonal")
    a3 = np.cross(a1, a2)
    sign3 = 1.0
    if len(units) == 3:
        dot = float(units[2] @ a3)
        if abs(abs(dot) - 1.0) > 1e-6:
            raise MotionError("the three axes must be mutually orthogonal")
        sign3 = float(np.sign(dot))
    basis = np.stack([a1, a2, a3], axis=1)
    angles = decompose_xyz(basis.T @ r @ basis)
    if len(units) == 2:
        return angles[..., :2]
    angles[..., 2] *= sign3
    return angles


_UNIT = {"x": np.array([1.0, 0, 0]), "y": np.array([0, 1.0, 0]), "z": np.array([0, 0, 1.0])}


def euler_channels(r: np.ndarray, order: str) -> np.ndarray:
    """BVH-style Euler angles [rad] for channel order such as ``"ZXY"``: ``r = Rz(a) @ Rx(b) @ Ry(c)``."""
    return split_rotation(r, [_UNIT[c] for c in order.lower()])
