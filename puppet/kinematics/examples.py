"""Reference skeletons built in Python: the textbook planar chain, a Panda-like 7-DoF arm, a UR5-like
6-DoF arm. Used by the tests and ``benchmarks/ik.py``; handy for trying the API without a rig file.

Geometry data follows the public URDF origins (xyz [m], rpy [rad]) of the arms they imitate.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from puppet.kinematics.model import Dof, Effector, Joint
from puppet.kinematics.skeleton import Skeleton
from puppet.kinematics.transforms import rpy_to_matrix

__all__ = ["serial_chain", "planar_3link", "panda_arm", "six_dof_arm"]

#: (name, xyz [m], rpy [rad], axis or None for fixed, (lower, upper) [rad])
ChainSpec = Sequence[tuple[str, Sequence[float], Sequence[float], Sequence[float] | None, tuple[float, float]]]

_PI = math.pi

_PANDA: ChainSpec = [
    ("joint1", (0, 0, 0.333), (0, 0, 0), (0, 0, 1), (-2.8973, 2.8973)),
    ("joint2", (0, 0, 0), (-_PI / 2, 0, 0), (0, 0, 1), (-1.7628, 1.7628)),
    ("joint3", (0, -0.316, 0), (_PI / 2, 0, 0), (0, 0, 1), (-2.8973, 2.8973)),
    ("joint4", (0.0825, 0, 0), (_PI / 2, 0, 0), (0, 0, 1), (-3.0718, -0.0698)),
    ("joint5", (-0.0825, 0.384, 0), (-_PI / 2, 0, 0), (0, 0, 1), (-2.8973, 2.8973)),
    ("joint6", (0, 0, 0), (_PI / 2, 0, 0), (0, 0, 1), (-0.0175, 3.7525)),
    ("joint7", (0.088, 0, 0), (_PI / 2, 0, 0), (0, 0, 1), (-2.8973, 2.8973)),
]

_UR5: ChainSpec = [
    ("shoulder_pan", (0, 0, 0.089159), (0, 0, 0), (0, 0, 1), (-_PI, _PI)),
    ("shoulder_lift", (0, 0.13585, 0), (0, _PI / 2, 0), (0, 1, 0), (-_PI, _PI)),
    ("elbow", (0, -0.1197, 0.425), (0, 0, 0), (0, 1, 0), (-_PI, _PI)),
    ("wrist_1", (0, 0, 0.39225), (0, _PI / 2, 0), (0, 1, 0), (-_PI, _PI)),
    ("wrist_2", (0, 0.093, 0), (0, 0, 0), (0, 0, 1), (-_PI, _PI)),
    ("wrist_3", (0, 0, 0.09465), (0, 0, 0), (0, 1, 0), (-_PI, _PI)),
]


def serial_chain(spec: ChainSpec, effector: tuple[str, Sequence[float], Sequence[float]] | None = None,
                 base: str = "base") -> Skeleton:
    """A serial chain: a fixed root ``base`` and one revolute (or fixed) joint per spec row.

    Args:
        spec: rows ``(name, xyz [m], rpy [rad], axis | None, (lower, upper) [rad])``.
        effector: optional ``(name, xyz [m], rpy [rad])`` fixed to the last joint.
        base: name of the fixed root joint.
    """
    joints = [Joint(base, None, "fixed")]
    parent = base
    for name, xyz, rpy, axis, (lo, hi) in spec:
        dofs = () if axis is None else (Dof(name, "rotation", np.asarray(axis, float), lo, hi),)
        joints.append(Joint(name, parent, "fixed" if axis is None else "revolute", np.asarray(xyz, float),
                            rpy_to_matrix(*rpy), dofs))
        parent = name
    effectors = []
    if effector is not None:
        ename, exyz, erpy = effector
        effectors.append(Effector(ename, parent, np.asarray(exyz, float), rpy_to_matrix(*erpy)))
    return Skeleton(joints, effectors)


def planar_3link() -> Skeleton:
    """The textbook planar chain: joint 1 at (0, 6), links of 5 and 4, effector ``tip`` 2 beyond joint 3.

    All three joints turn about +z, limits +-180 deg; at q = (-45, 50, 30) deg the tip is at
    (9.1586, 3.9602, 0).
    """
    z = np.array([0.0, 0.0, 1.0])
    joints = [Joint("base", None, "fixed")]
    for name, parent, off in (("j1", "base", (0, 6, 0)), ("j2", "j1", (5, 0, 0)), ("j3", "j2", (4, 0, 0))):
        joints.append(Joint(name, parent, "revolute", np.asarray(off, float),
                            dofs=(Dof(name, "rotation", z, -_PI, _PI),)))
    return Skeleton(joints, [Effector("tip", "j3", np.array([2.0, 0.0, 0.0]))])


def panda_arm() -> Skeleton:
    """A Franka-Panda-like 7-DoF arm (its URDF geometry and limits) with effector ``hand`` (the TCP)."""
    return serial_chain(_PANDA, ("hand", (0, 0, 0.107 + 0.1034), (0, 0, -_PI / 4)))


def six_dof_arm() -> Skeleton:
    """A UR5-like 6-DoF arm (its URDF geometry, limits +-180 deg) with effector ``tool``."""
    return serial_chain(_UR5, ("tool", (0, 0.0823, 0), (0, 0, _PI / 2)))
