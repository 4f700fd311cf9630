"""IK option ``locked``: locked DoFs keep q0 and leave the solve; the others still solve."""
from __future__ import annotations

import math

import numpy as np
import pytest
from kin_strategies import random_q, random_skeleton

from puppet.errors import KinematicsError, UnknownNameError
from puppet.kinematics import solve_ik
from puppet.kinematics.examples import panda_arm, planar_3link

D = np.deg2rad


def test_locked_dof_keeps_q0_and_others_solve() -> None:
    sk = planar_3link()
    q0 = D([10.0, 40.0, -10.0])
    target = sk.fk(D([-20.0, 40.0, 60.0]))["tip"][:3, 3]     # reachable with j2 at 40 deg
    res = solve_ik(sk, {"tip": target}, q0=q0, locked=["j2"])
    assert res.converged
    assert res.q[1] == q0[1]                                   # exactly, not merely close
    assert abs(res.q[0] - q0[0]) > 0.1 and abs(res.q[2] - q0[2]) > 0.1
    np.testing.assert_allclose(sk.fk(res.q)["tip"][:3, 3], target, atol=1e-4)
    # without the lock the solver is free to move j2 from the same start
    free = solve_ik(sk, {"tip": target}, q0=q0)
    assert free.converged and free.q[1] != q0[1]


@pytest.mark.timeout(30)
@pytest.mark.parametrize("seed", range(6))
def test_locked_arm_dofs_unchanged_position_and_pose(seed: int) -> None:
    sk = panda_arm()
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(sk.lower, sk.upper)
    names = [str(n) for n in rng.choice(sk.dof_names, size=2, replace=False)]
    idx = [sk.index(n) for n in names]
    q = rng.uniform(sk.lower, sk.upper)
    q[idx] = q0[idx]                                           # a goal the free DoFs can reach
    T = sk.fk(q)["hand"]
    for target in (T[:3, 3], T):
        res = solve_ik(sk, {"hand": target}, q0=q0, locked=tuple(names))
        assert sk.within_limits(res.q)
        np.testing.assert_array_equal(res.q[idx], q0[idx])
        assert res.converged, (names, res)
        F = sk.fk(res.q)["hand"]
        assert np.linalg.norm(F[:3, 3] - T[:3, 3]) <= 1e-4


@pytest.mark.timeout(30)
@pytest.mark.parametrize("seed", range(8))
def test_locked_on_random_trees(seed: int) -> None:
    sk = random_skeleton(seed, n_joints=5, n_effectors=2)
    rng = np.random.default_rng(seed)
    q0 = sk.clip(random_q(sk, rng))
    lock = rng.random(sk.n) < 0.3
    names = [n for n, m in zip(sk.dof_names, lock) if m]
    q = random_q(sk, rng)
    q[lock] = q0[lock]
    F = sk.fk(q)
    targets = {e.name: F[e.name][:3, 3] for e in sk.effectors}
    res = solve_ik(sk, targets, q0=q0, locked=names, restarts=60)
    assert sk.within_limits(res.q)
    np.testing.assert_array_equal(res.q[lock], q0[lock])
    assert res.converged, (names, res)


def test_locked_value_is_the_clipped_q0() -> None:
    sk = panda_arm()
    q0 = sk.neutral()
    q0[3] = 1.0                                                # above joint4's upper limit (-0.0698 rad)
    target = sk.fk(sk.clip(q0) + 0.2 * (np.arange(7) != 3))["hand"][:3, 3]
    res = solve_ik(sk, {"hand": target}, q0=q0, locked=["joint4"])
    assert res.q[3] == sk.upper[3]
    assert res.converged


def test_locked_only_target_is_not_converged_and_reports_residuals() -> None:
    sk = planar_3link()
    q0 = D([10.0, 20.0, 30.0])
    target = np.array([1.0, 2.0, 0.0])
    res = solve_ik(sk, {"tip": target}, q0=q0, locked=("j1", "j2", "j3"))
    assert not res.converged
    np.testing.assert_array_equal(res.q, q0)
    tip = sk.fk(q0)["tip"][:3, 3]
    assert res.residuals["tip"].position_error == pytest.approx(float(np.linalg.norm(target - tip)), abs=1e-12)
    assert res.position_error == res.residuals["tip"].position_error
    np.testing.assert_allclose(res.residuals["tip"].position, tip, atol=1e-12)
    assert res.restarts == 0                                   # nothing left to restart


def test_target_moved_only_by_locked_dofs_does_not_stop_the_others() -> None:
    sk = panda_arm()
    rng = np.random.default_rng(3)
    q0 = sk.neutral()
    q = rng.uniform(sk.lower, sk.upper)
    q[0] = q0[0]
    hand = sk.fk(q)["hand"][:3, 3]
    elbow = sk.fk(q0)["joint2"][:3, 3] + [0.0, 0.05, 0.0]      # joint2's origin moves with joint1 only
    res = solve_ik(sk, {"hand": hand, "joint2": elbow}, q0=q0, locked=["joint1"])
    assert not res.converged
    assert res.q[0] == q0[0]
    assert res.residuals["hand"].position_error <= 1e-4
    assert res.residuals["joint2"].position_error == pytest.approx(0.05, abs=1e-9)


def test_locked_and_unlocked_solves_share_a_skeleton() -> None:
    # the solver caches per-chain data: a locked solve must not leak into an unlocked one and back
    sk = planar_3link()
    q0 = D([10.0, 40.0, -10.0])
    target = sk.fk(D([-20.0, 40.0, 60.0]))["tip"][:3, 3]
    for _ in range(2):
        a = solve_ik(sk, {"tip": target}, q0=q0, locked=["j2"])
        b = solve_ik(sk, {"tip": target}, q0=q0)
        c = solve_ik(sk, {"tip": target}, q0=q0, locked=["j1"])
        assert a.converged and b.converged
        assert a.q[1] == q0[1] and b.q[1] != q0[1] and c.q[0] == q0[0]


def test_locked_dof_outside_the_chain_and_empty_lock() -> None:
    sk = panda_arm()
    q0 = sk.neutral()
    target = sk.fk(sk.neutral() + 0.1)["joint3"][:3, 3]       # moved by joint1, joint2 only
    res = solve_ik(sk, {"joint3": target}, q0=q0, locked=["joint6"])
    assert res.converged and res.q[5] == q0[5]
    assert solve_ik(sk, {"joint3": target}, q0=q0, locked=()).converged


def test_unknown_locked_name_lists_the_dofs() -> None:
    sk = planar_3link()
    with pytest.raises(UnknownNameError, match=r"unknown DoF 'j9' \(valid choices: j1, j2, j3\)"):
        solve_ik(sk, {"tip": [1, 2, 0]}, locked=["j1", "j9"])


@pytest.mark.parametrize("locked", ["j1", 3, [1.5]])
def test_bad_locked_option(locked) -> None:
    with pytest.raises(KinematicsError, match="IK option locked"):
        solve_ik(planar_3link(), {"tip": [1, 2, 0]}, locked=locked)


def test_locked_accepts_any_iterable_of_names() -> None:
    sk = planar_3link()
    q0 = D([0.0, 90.0, 0.0])
    target = sk.fk(D([30.0, 90.0, -45.0]))["tip"][:3, 3]
    for locked in ({"j2"}, ("j2",), (n for n in ["j2"]), {"j2": 1}.keys()):
        res = solve_ik(sk, {"tip": target}, q0=q0, locked=locked)
        assert res.converged and res.q[1] == q0[1]
        assert math.isclose(float(np.linalg.norm(sk.fk(res.q)["tip"][:3, 3] - target)), 0.0, abs_tol=1e-4)
