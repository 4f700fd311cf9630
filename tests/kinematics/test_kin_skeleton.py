"""Skeleton structure validation (the backstop behind the rig loader) and its small API."""
from __future__ import annotations

import numpy as np
import pytest

from puppet.errors import KinematicsError, UnknownNameError
from puppet.kinematics import Dof, Effector, Joint, Skeleton
from puppet.kinematics.examples import panda_arm, planar_3link

Z = np.array([0.0, 0.0, 1.0])


def hinge(name: str, parent: str | None, lo: float = -np.inf, hi: float = np.inf, axis=Z) -> Joint:
    return Joint(name, parent, "revolute", dofs=(Dof(name, "rotation", np.asarray(axis, float), lo, hi),))


@pytest.mark.parametrize("joints,effectors,match", [
    ([], [], "needs at least one joint"),
    ([hinge("a", None), hinge("a", "a")], [], "joint 'a': duplicate joint name"),
    ([hinge("a", None), hinge("b", None)], [], "exactly one root joint .* found 2: a, b"),
    ([hinge("a", "b"), hinge("b", "a")], [], "exactly one root joint .* found 0"),
    ([hinge("r", None), hinge("a", "b"), hinge("b", "a")], [], "not connected to the root 'r' .*: a, b"),
    ([hinge("r", None), hinge("a", "a")], [], "joint 'a': is its own parent"),
    ([hinge("r", None), hinge("a", "rr")], [], r"unknown parent joint of 'a': 'rr' \(valid choices: a, r\)"),
    ([hinge("r", None)], [Effector("e", "x")], r"unknown joint of effector 'e': 'x' \(valid choices: r\)"),
    ([hinge("r", None)], [Effector("r", "r")], "effector 'r': name already used"),
    ([hinge("r", None)], [Effector("e", "r"), Effector("e", "r")], "effector 'e': name already used"),
    ([Joint("r", None, "hinge2", dofs=())], [], "unknown type of joint 'r': 'hinge2'.*revolute"),
    ([Joint("r", None, "ball", dofs=(Dof("x", "rotation", Z),))], [], r"type ball needs DoFs \['rotation'"),
    ([Joint("r", None, "prismatic", dofs=(Dof("x", "rotation", Z),))], [], "type prismatic needs DoFs"),
    ([hinge("r", None), Joint("a", "r", "revolute", dofs=(Dof("r", "rotation", Z),))], [],
     "duplicate DoF name 'r'"),
    ([hinge("r", None, axis=[0, 0, 0])], [], "DoF 'r': axis: zero axis"),
    ([hinge("r", None, axis=[0, np.nan, 1])], [], "DoF 'r': axis: contains NaN"),
    ([hinge("r", None, 1.0, -1.0)], [], "DoF 'r': lower limit 1.0 > upper limit -1.0"),
    ([hinge("r", None, np.nan, 1.0)], [], "DoF 'r': limit is NaN"),
    ([Joint("r", None, "fixed", rotation=2 * np.eye(3))], [], "joint 'r': rotation: not a 3x3 rotation"),
    ([Joint("r", None, "fixed", rotation=np.diag([1.0, 1.0, -1.0]))], [], "not a 3x3 rotation"),
    ([Joint("r", None, "fixed", offset=np.zeros(2))], [], r"joint 'r': offset: expected shape \(3,\)"),
    ([hinge("r", None)], [Effector("e", "r", offset=np.array([np.inf, 0, 0]))], "effector 'e': offset: contains"),
    (["r"], [], "expected Joint objects, got str"),
])
def test_malformed_structures(joints, effectors, match) -> None:
    with pytest.raises(KinematicsError, match=match):
        Skeleton(joints, effectors)


def test_attributes() -> None:
    sk = panda_arm()
    assert sk.n == 7 == len(sk.dof_names) == len(sk.dofs)
    assert sk.lower.dtype == float and sk.lower.shape == (7,)
    assert sk.frame_names[-1] == "hand"
    n = sk.neutral()
    assert n[3] == pytest.approx(-0.0698) and n[0] == 0.0         # zeros clipped into the limits
    np.testing.assert_array_equal(sk.rest, n)
    assert sk.clip(np.full(7, 10.0)).tolist() == sk.upper.tolist()
    assert sk.index("joint4") == 3
    assert "7 DoFs" in repr(sk)


def test_infinite_limits_and_rest() -> None:
    sk = Skeleton([hinge("a", None), hinge("b", "a", 0.5, 1.0)], rest=[3.0, 0.75])
    assert sk.lower.tolist() == [-np.inf, 0.5]
    assert sk.neutral().tolist() == [0.0, 0.5]
    assert sk.rest.tolist() == [3.0, 0.75]
    with pytest.raises(KinematicsError, match="rest: outside the joint limits for DoF.*b"):
        Skeleton([hinge("a", None), hinge("b", "a", 0.5, 1.0)], rest=[0.0, 0.0])
    with pytest.raises(KinematicsError, match=r"rest: expected shape \(2,\)"):
        Skeleton([hinge("a", None), hinge("b", "a", 0.5, 1.0)], rest=[0.0])


def test_non_unit_axes_are_normalised() -> None:
    a = Skeleton([hinge("a", None, axis=[0, 0, 5.0])], [Effector("e", "a", np.array([1.0, 0, 0]))])
    b = Skeleton([hinge("a", None, axis=[0, 0, 1.0])], [Effector("e", "a", np.array([1.0, 0, 0]))])
    np.testing.assert_allclose(a.fk([0.3])["e"], b.fk([0.3])["e"], atol=1e-15)


def test_bad_state_vectors_and_names() -> None:
    sk = planar_3link()
    with pytest.raises(KinematicsError, match=r"q: expected shape \(3,\) ordered as dof_names \[j1, j2, j3\]"):
        sk.fk([0, 0])
    with pytest.raises(KinematicsError, match="q: NaN or inf for DoF.*j3"):
        sk.fk([0, 0, np.inf])
    with pytest.raises(KinematicsError, match="not a numeric vector"):
        sk.fk(["a", "b", "c"])
    with pytest.raises(UnknownNameError, match=r"unknown DoF 'j4' \(valid choices: j1, j2, j3\)"):
        sk.index("j4")
    with pytest.raises(UnknownNameError, match="unknown frame 'nose'"):
        sk.frame([0, 0, 0], "nose")
    with pytest.raises(KeyError):              # UnknownNameError is also a KeyError
        sk.frame([0, 0, 0], "nose")


def test_fk_results_are_independent_arrays() -> None:
    sk = planar_3link()
    a = sk.fk([0.1, 0.2, 0.3])
    a["tip"][0, 3] = 99.0
    assert sk.fk([0.1, 0.2, 0.3])["tip"][0, 3] != 99.0


def test_pickle_and_deepcopy_after_use() -> None:
    import copy
    import pickle
    sk = panda_arm()
    q = np.linspace(-0.5, 0.5, 7)
    before = sk.fk(q)                      # builds and caches chains with per-thread buffers
    for clone in (pickle.loads(pickle.dumps(sk)), copy.deepcopy(sk)):
        after = clone.fk(q)
        for name, T in before.items():
            np.testing.assert_array_equal(after[name], T)
        assert not clone.lower.flags.writeable
