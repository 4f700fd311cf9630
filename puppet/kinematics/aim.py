"""Aim targets for ``solve_ik``: a frame's local axis pointed at a world point or along a world direction.

``Aim(axis=(1, 0, 0), point=(0.6, 0.3, 0.4))`` asks that frame F's unit axis ``a`` (F's own coordinates)
point at the world point ``c`` [m]; ``Aim(axis, direction=d)`` along the fixed world direction ``d``.
Roll about the axis is free: a 2-DoF constraint, so a pan/tilt chain meets it exactly.

Residual (3 rows, world frame): ``e = w (u_hat - a_w)`` with ``a_w = R_F a`` and ``u_hat = (c - p_F) / |c - p_F|``
(``u_hat = d`` for a direction); ``|e| = 2 w sin(theta / 2)``, monotone in the angle theta [rad] between the
two, which is the reported error (checked against ``orientation_tolerance``). Jacobian of ``a_w - u_hat``
per DoF column: ``omega_j x a_w + (I - u_hat u_hat^T) J_p,j / |c - p_F|`` (no ``J_p`` term for a direction),
``omega_j`` the world rotation axis of the DoF (0 for a translation) and ``J_p,j`` the frame's linear
Jacobian column. ``w`` is the target's weight times ``orientation_weight``, as for pose targets.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from puppet.errors import KinematicsError

__all__ = ["Aim", "AIM_POINT", "AIM_DIRECTION", "TARGET_KINDS"]

AIM_POINT, AIM_DIRECTION = 1, 2          # the kind codes of aim targets (0: position or pose)
#: what ``solve_ik`` accepts as a target value (for error messages)
TARGET_KINDS = "a 3-vector (position [m]), a 4x4 rigid transform (pose) or an Aim (axis at a point or direction)"
_MIN_DISTANCE = 1e-12    # [m] below this the direction to an aim point is undefined (see aim_rows)
Vector3 = tuple[float, float, float]


def _vector(value: npt.ArrayLike, what: str, unit: bool) -> Vector3:
    if type(value) is np.ndarray and value.shape == (3,):
        value = value.tolist()
    if type(value) in (tuple, list) and len(value) == 3:          # type: ignore[arg-type]
        try:
            x, y, z = (float(c) for c in value)                       # type: ignore[union-attr, arg-type]
        except (TypeError, ValueError):
            raise KinematicsError(f"Aim {what}: not numeric: {value!r}") from None
    else:
        try:
            v = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise KinematicsError(f"Aim {what}: not numeric: {value!r}") from None
        if v.shape != (3,):
            raise KinematicsError(f"Aim {what}: expected a 3-vector, got shape {v.shape}")
        x, y, z = v.tolist()
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise KinematicsError(f"Aim {what}: contains NaN or inf")
    if unit:
        n = math.sqrt(x * x + y * y + z * z)
        if n < 1e-9:
            raise KinematicsError(f"Aim {what}: a zero vector has no direction")
        x, y, z = x / n, y / n, z / n
    return x, y, z


@dataclass(frozen=True, init=False)
class Aim:
    """An aim target: the frame's local ``axis`` points at world ``point`` [m] or along world ``direction``.

    Give exactly one of ``point`` and ``direction``. ``axis`` (frame coordinates) and ``direction`` (world)
    are normalised; roll about the axis is left free.

    Raises:
        KinematicsError: a zero axis or direction, NaN/inf, not a 3-vector, neither or both of point and
            direction.
    """

    axis: Vector3
    point: Vector3 | None
    direction: Vector3 | None

    def __init__(self, axis: npt.ArrayLike, point: npt.ArrayLike | None = None,
                 direction: npt.ArrayLike | None = None) -> None:
        if (point is None) == (direction is None):
            raise KinematicsError("Aim: give exactly one of point (a world point [m] to aim at) or direction "
                                  "(a world direction to aim along)")
        object.__setattr__(self, "axis", _vector(axis, "axis", unit=True))
        object.__setattr__(self, "point", None if point is None else _vector(point, "point", unit=False))
        object.__setattr__(self, "direction", None if direction is None else _vector(direction, "direction",
                                                                                     unit=True))

    @property
    def kind(self) -> int:
        """``AIM_POINT`` or ``AIM_DIRECTION``."""
        return AIM_POINT if self.point is not None else AIM_DIRECTION

    @property
    def goal(self) -> Vector3:
        """The point [m] or the unit direction."""
        g = self.point if self.point is not None else self.direction
        assert g is not None
        return g


def aim_rows(R: np.ndarray, p: np.ndarray, axes: np.ndarray, goals: np.ndarray, point: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The aim residuals of any batch shape ``(..., )``: frame rotations R (..., 3, 3), positions p (..., 3)
    [m], local axes (..., 3), goals (..., 3) (points [m] or unit directions), ``point`` (...,) 1.0 for a
    point, 0.0 for a direction. Returns (u_hat - a_w (..., 3), angle theta (...,) [rad], a_w (..., 3), u_hat
    (..., 3), the scale of the ``J_p`` term (...,): 1 / distance for a point, 0 for a direction or an
    undefined one).

    With the frame's origin on the point (distance < 1e-12 m) u_hat is taken as ``-a_w``: the worst
    residual (theta = pi), so no step is accepted into it, and no ``J_p`` term.
    """
    a = np.einsum("...ij,...j->...i", R, axes)
    u = goals - p * point[..., None]
    n = np.sqrt(np.einsum("...i,...i->...", u, u))
    ok = n >= _MIN_DISTANCE
    uh = np.where(ok[..., None], u / np.where(ok, n, 1.0)[..., None], -a)
    c = np.cross(a, uh)
    theta = np.arctan2(np.sqrt(np.einsum("...i,...i->...", c, c)), np.einsum("...i,...i->...", a, uh))
    inv = np.where(ok, point / np.where(ok, n, 1.0), 0.0)
    return uh - a, theta, a, uh, inv


def aim_one(v: list[float], axis: Vector3, goal: list[float], point: bool
            ) -> tuple[float, float, float, float, float, float, float, float]:
    """One aim target in plain floats (the solver's hot path; ``aim_rows`` for batches): ``v`` the frame's
    rotation entries (row-major) and origin [m], 12 floats. Returns a_w (3), u_hat (3), the ``J_p`` scale and
    theta [rad], with the same conventions as ``aim_rows``."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22, px, py, pz = v
    x, y, z = axis
    a0, a1, a2 = r00 * x + r01 * y + r02 * z, r10 * x + r11 * y + r12 * z, r20 * x + r21 * y + r22 * z
    if point:
        u0, u1, u2 = goal[0] - px, goal[1] - py, goal[2] - pz
    else:
        u0, u1, u2 = goal
    n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    if n < _MIN_DISTANCE:
        return a0, a1, a2, -a0, -a1, -a2, 0.0, math.pi
    u0, u1, u2 = u0 / n, u1 / n, u2 / n
    c0, c1, c2 = a1 * u2 - a2 * u1, a2 * u0 - a0 * u2, a0 * u1 - a1 * u0
    theta = math.atan2(math.sqrt(c0 * c0 + c1 * c1 + c2 * c2), a0 * u0 + a1 * u1 + a2 * u2)
    return a0, a1, a2, u0, u1, u2, (1.0 / n if point else 0.0), theta


def aim_angle(R: np.ndarray, p: np.ndarray, aim: Aim) -> float:
    """The angle [rad] between the frame's aimed axis (rotation R, origin p [m]) and its goal."""
    a = R @ np.array(aim.axis)
    u = np.array(aim.goal) - (p if aim.point is not None else 0.0)
    n = float(np.linalg.norm(u))
    if n < _MIN_DISTANCE:
        return math.pi
    u = u / n
    return math.atan2(float(np.linalg.norm(np.cross(a, u))), float(a @ u))
