"""Forward kinematics against hand-computed cases and (when installed) pinocchio."""
from __future__ import annotations

import math

import numpy as np
import pytest

from puppet.kinematics import Dof, Effector, Joint, Skeleton
from puppet.kinematics.examples import panda_arm, planar_3link, six_dof_arm
from puppet.kinematics.transforms import axis_angle_to_matrix, rpy_to_matrix

X, Y, Z = np.eye(3)
D = np.deg2rad


def test_seed_planar_chain_textbook_value() -> None:
    sk = planar_3link()
    T = sk.fk(D([-45, 50, 30]))["tip"]
    assert T[:3, 3] == pytest.approx([9.1586, 3.9602, 0.0], abs=5e-5)
    # hand check: the tip heading is the sum of the angles
    assert math.degrees(math.atan2(T[1, 0], T[0, 0])) == pytest.approx(35.0)


def test_seed_planar_chain_by_hand_formula() -> None:
    sk = planar_3link()
    a, b, c = D([20, -70, 110])
    x = 5 * math.cos(a) + 4 * math.cos(a + b) + 2 * math.cos(a + b + c)
    y = 6 + 5 * math.sin(a) + 4 * math.sin(a + b) + 2 * math.sin(a + b + c)
    frames = sk.fk([a, b, c])
    assert frames["tip"][:3, 3] == pytest.approx([x, y, 0.0], abs=1e-12)
    assert frames["j3"][:3, 3] == pytest.approx([5 * math.cos(a) + 4 * math.cos(a + b),
                                                 6 + 5 * math.sin(a) + 4 * math.sin(a + b), 0], abs=1e-12)
    assert frames["j1"][:3, 3] == pytest.approx([0, 6, 0])


def test_fk_keys_and_frame() -> None:
    sk = planar_3link()
    q = D([10, 20, 30])
    frames = sk.fk(q)
    assert list(frames) == ["base", "j1", "j2", "j3", "tip"] == sk.frame_names
    for name, T in frames.items():
        assert T.shape == (4, 4)
        np.testing.assert_allclose(sk.frame(q, name), T, atol=1e-14)
        np.testing.assert_allclose(T[3], [0, 0, 0, 1])


def test_prismatic_slider() -> None:
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    sk = Skeleton([Joint("base", None, "fixed", np.array([0.1, 0, 0])),
                   Joint("slide", "base", "prismatic", np.array([0, 0.5, 0]),
                         dofs=(Dof("slide", "translation", axis, 0.0, 1.0),))],
                  [Effector("tip", "slide", np.array([0, 0, 0.2]))])
    p = sk.fk([0.3])["tip"][:3, 3]
    assert p == pytest.approx(np.array([0.1, 0.5, 0.2]) + 0.3 * axis)


def test_joint_orientation_then_rotation() -> None:
    # joint frame yawed +90 deg, then a hinge about its local x by +90 deg: the offset (0, 0, 1) of the
    # effector goes local z -> -local y (rotation about x) -> world: local y is world -x, so +x world.
    sk = Skeleton([Joint("h", None, "revolute", np.zeros(3), rpy_to_matrix(0, 0, math.pi / 2),
                         (Dof("h", "rotation", X),))],
                  [Effector("e", "h", np.array([0, 0, 1.0]))])
    T = sk.fk([math.pi / 2])["e"]
    assert T[:3, 3] == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)
    np.testing.assert_allclose(T[:3, :3], rpy_to_matrix(0, 0, math.pi / 2) @ axis_angle_to_matrix(X, math.pi / 2),
                               atol=1e-12)


def test_ball_joint_composes_in_listed_order() -> None:
    sk = Skeleton([Joint("b", None, "ball", dofs=(Dof("b.x", "rotation", X), Dof("b.y", "rotation", Y),
                                                  Dof("b.z", "rotation", Z)))],
                  [Effector("e", "b", np.array([1.0, 0, 0]))])
    # Rx(90) Ry(90) Rz(0) applied to x: Ry(90) x = -z; Rx(90) (-z) = +y
    assert sk.fk([math.pi / 2, math.pi / 2, 0])["e"][:3, 3] == pytest.approx([0, 1, 0], abs=1e-12)
    # Rz(90) only: x -> y
    assert sk.fk([0, 0, math.pi / 2])["e"][:3, 3] == pytest.approx([0, 1, 0], abs=1e-12)


def test_planar_universal_and_free() -> None:
    sk = Skeleton([Joint("root", None, "free", dofs=tuple(
        Dof(f"root.{n}", k, a) for n, k, a in (("tx", "translation", X), ("ty", "translation", Y),
                                               ("tz", "translation", Z), ("rx", "rotation", X),
                                               ("ry", "rotation", Y), ("rz", "rotation", Z)))),
        Joint("table", "root", "planar", np.array([0, 0, 1.0]),
              dofs=(Dof("table.tx", "translation", X), Dof("table.ty", "translation", Y))),
        Joint("u", "table", "universal", dofs=(Dof("u.a", "rotation", Z), Dof("u.b", "rotation", Y)))],
        [Effector("e", "u", np.array([1.0, 0, 0]))])
    assert sk.dof_names == ["root.tx", "root.ty", "root.tz", "root.rx", "root.ry", "root.rz",
                            "table.tx", "table.ty", "u.a", "u.b"]
    q = np.zeros(10)
    q[:3] = [1, 2, 3]
    q[6:8] = [0.5, -0.5]
    q[8] = math.pi / 2     # about z: x -> y
    assert sk.fk(q)["e"][:3, 3] == pytest.approx([1.5, 2 - 0.5 + 1, 4], abs=1e-12)
    q[9] = math.pi / 2     # then about the turned y: x -> -z
    assert sk.fk(q)["e"][:3, 3] == pytest.approx([1.5, 1.5, 3], abs=1e-12)


def test_effector_rotation() -> None:
    R = rpy_to_matrix(0.1, 0.2, 0.3)
    sk = Skeleton([Joint("j", None, "revolute", dofs=(Dof("j", "rotation", Z),))],
                  [Effector("e", "j", np.array([1.0, 0, 0]), R)])
    T = sk.fk([0.4])["e"]
    Rz = axis_angle_to_matrix(Z, 0.4)
    np.testing.assert_allclose(T[:3, :3], Rz @ R, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], Rz @ [1, 0, 0], atol=1e-12)


def test_depth_first_order_independent_of_input_order() -> None:
    z = Z
    js = [Joint("c2", "a", "revolute", dofs=(Dof("c2", "rotation", z),)),
          Joint("b", "a", "revolute", dofs=(Dof("b", "rotation", z),)),
          Joint("a", None, "fixed"),
          Joint("b1", "b", "ball", dofs=(Dof("b1.x", "rotation", X), Dof("b1.y", "rotation", Y),
                                         Dof("b1.z", "rotation", Z)))]
    sk = Skeleton(js)
    # children in the order given: c2 before b
    assert [j.name for j in sk.joints] == ["a", "c2", "b", "b1"]
    assert sk.dof_names == ["c2", "b", "b1.x", "b1.y", "b1.z"]
    assert sk.index("b1.y") == 3


@pytest.mark.parametrize("make", [panda_arm, six_dof_arm])
def test_against_pinocchio_on_arms(make) -> None:
    import pinocchio as pin  # in the test extra: the reference must not skip silently
    from puppet.kinematics.urdf_export import skeleton_to_urdf
    sk = make()
    model = pin.buildModelFromXML(skeleton_to_urdf(sk))
    data = model.createData()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(sk.lower, sk.upper)
        pin.framesForwardKinematics(model, data, q)
        frames = sk.fk(q)
        for name in sk.frame_names:
            np.testing.assert_allclose(data.oMf[model.getFrameId(name, pin.BODY)].homogeneous, frames[name],
                                       atol=1e-12)
