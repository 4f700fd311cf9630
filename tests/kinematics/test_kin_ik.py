"""IK: round trips, limits, unreachable targets, weights, null space, restarts, errors."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from kin_strategies import random_q, random_skeleton, seeds

from puppet.errors import KinematicsError, UnknownNameError
from puppet.kinematics import Dof, Effector, IKResult, Joint, Skeleton, solve_ik
from puppet.kinematics.examples import panda_arm, planar_3link, six_dof_arm
from puppet.kinematics.transforms import rotation_angle

D = np.deg2rad


def test_seed_planar_round_trip() -> None:
    sk = planar_3link()
    target = np.array([9.1586, 3.9602, 0.0])
    res = solve_ik(sk, {"tip": target})
    assert isinstance(res, IKResult)
    assert res.converged
    assert res.position_error <= 1e-4
    assert np.linalg.norm(sk.fk(res.q)["tip"][:3, 3] - target) == pytest.approx(res.position_error, abs=1e-12)
    assert res.residuals["tip"].kind == "position"
    assert res.orientation_error == 0.0
    assert res.iterations >= 1
    assert res.as_dict().keys() == {"j1", "j2", "j3"}


@pytest.mark.parametrize("make,frame", [(panda_arm, "hand"), (six_dof_arm, "tool")])
def test_fk_ik_fk_pose_round_trips(make, frame) -> None:
    sk = make()
    rng = np.random.default_rng(5)
    for _ in range(15):
        q = rng.uniform(sk.lower, sk.upper)
        T = sk.fk(q)[frame]
        res = solve_ik(sk, {frame: T})
        assert res.converged, (q, res)
        T2 = sk.fk(res.q)[frame]
        assert np.linalg.norm(T2[:3, 3] - T[:3, 3]) <= 1e-4
        assert rotation_angle(T2[:3, :3], T[:3, :3]) <= 1e-3
        assert res.orientation_error == pytest.approx(rotation_angle(T2[:3, :3], T[:3, :3]), abs=1e-9)
        assert sk.within_limits(res.q)


@pytest.mark.timeout(60)
@settings(max_examples=30, deadline=None)
@given(seed=seeds, n=st.integers(2, 6), pose=st.booleans())
def test_round_trip_random_trees_several_effectors(seed: int, n: int, pose: bool) -> None:
    sk = random_skeleton(seed, n_joints=n, n_effectors=2)
    rng = np.random.default_rng(seed)
    q = random_q(sk, rng)
    F = sk.fk(q)
    targets = {e.name: (F[e.name] if pose and i == 0 else F[e.name][:3, 3]) for i, e in enumerate(sk.effectors)}
    res = solve_ik(sk, targets, restarts=60)   # a local solver: tightly coupled random rigs may need many
    assert sk.within_limits(res.q)
    assert res.converged, res
    F2 = sk.fk(res.q)
    for name, target in targets.items():
        T = np.asarray(target)
        p = T[:3, 3] if T.shape == (4, 4) else T
        assert np.linalg.norm(F2[name][:3, 3] - p) <= 1e-4
        if T.shape == (4, 4):
            assert rotation_angle(F2[name][:3, :3], T[:3, :3]) <= 1e-3


@pytest.mark.timeout(60)
@settings(max_examples=30, deadline=None)
@given(seed=seeds, far=st.floats(0.0, 5.0))
def test_limits_never_violated_even_for_unreachable_targets(seed: int, far: float) -> None:
    sk = random_skeleton(seed, n_joints=5, n_effectors=2)
    rng = np.random.default_rng(seed)
    targets = {e.name: rng.normal(size=3) * (0.3 + far) for e in sk.effectors}
    q0 = random_q(sk, rng) + rng.normal(size=sk.n) * 3.0      # partly outside the limits: gets clipped
    res = solve_ik(sk, targets, q0=q0, restarts=2, max_iterations=40)
    assert np.all(res.q >= sk.lower) and np.all(res.q <= sk.upper)
    assert np.all(np.isfinite(res.q))
    F = sk.fk(res.q)
    for name, p in targets.items():
        assert res.residuals[name].position_error == pytest.approx(np.linalg.norm(F[name][:3, 3] - p), abs=1e-12)
    assert res.position_error == pytest.approx(max(r.position_error for r in res.residuals.values()))
    assert res.converged == (res.position_error <= 1e-4)


def test_unreachable_returns_closest_point_without_exception() -> None:
    sk = planar_3link()   # reach: 11 from (0, 6)
    res = solve_ik(sk, {"tip": [30.0, 6.0, 0.0]})
    assert not res.converged
    assert res.position_error == pytest.approx(30.0 - 11.0, abs=1e-3)   # stretched out towards the target
    assert sk.fk(res.q)["tip"][:3, 3] == pytest.approx([11.0, 6.0, 0.0], abs=1e-3)
    assert res.restarts == 20


def test_unreachable_because_of_limits_stops_at_the_limit() -> None:
    z = np.array([0.0, 0.0, 1.0])
    sk = Skeleton([Joint("j", None, "revolute", dofs=(Dof("j", "rotation", z, -D(30), D(30)),))],
                  [Effector("e", "j", np.array([1.0, 0, 0]))])
    res = solve_ik(sk, {"e": [0.0, 1.0, 0.0]})      # needs +90 deg
    assert not res.converged
    assert res.q[0] == pytest.approx(D(30))
    assert res.position_error == pytest.approx(math.dist((math.cos(D(30)), math.sin(D(30))), (0, 1)), abs=1e-6)


def test_pinned_dof_stays_and_others_solve() -> None:
    sk = planar_3link()
    j2 = sk.dofs[1]
    pinned = Dof(j2.name, j2.kind, j2.axis, D(40), D(40))
    joints = [j if j.name != "j2" else Joint(j.name, j.parent, j.type, j.offset, j.rotation, (pinned,))
              for j in sk.joints]
    sk2 = Skeleton(joints, sk.effectors)
    q = D([-20, 40, 60])
    target = sk2.fk(q)["tip"][:3, 3]
    res = solve_ik(sk2, {"tip": target}, q0=D([10, 40, -10]))
    assert res.converged
    assert res.q[1] == D(40)


def test_more_weight_wins_when_targets_conflict() -> None:
    sk = planar_3link()
    targets = {"tip": [11.0, 6.0, 0.0], "j2": [0.0, 11.0, 0.0]}   # stretched right vs. first link up
    q0 = [0.3, 0.1, 0.1]
    even = solve_ik(sk, targets, q0=q0, restarts=0)
    tip = solve_ik(sk, targets, q0=q0, weights={"tip": 10.0}, restarts=0)
    j2 = solve_ik(sk, targets, q0=q0, weights={"j2": 10.0}, restarts=0)
    assert not even.converged
    assert tip.residuals["tip"].position_error < even.residuals["tip"].position_error
    assert j2.residuals["j2"].position_error < even.residuals["j2"].position_error


def test_null_space_pulls_toward_rest() -> None:
    sk = panda_arm()
    rng = np.random.default_rng(2)
    q = rng.uniform(sk.lower, sk.upper)
    target = {"hand": sk.fk(q)["hand"][:3, 3]}        # position only: 4 redundant DoFs
    rest_a = sk.clip(q + 0.4)
    rest_b = sk.clip(q - 0.4)
    ra = solve_ik(sk, target, q0=q + 0.05, rest=rest_a, restarts=0)
    rb = solve_ik(sk, target, q0=q + 0.05, rest=rest_b, restarts=0)
    off = solve_ik(sk, target, q0=q + 0.05, rest=rest_a, restarts=0, null_space_gain=0.0)
    assert ra.converged and rb.converged and off.converged
    assert np.linalg.norm(ra.q - rest_a) < np.linalg.norm(rb.q - rest_a)
    assert np.linalg.norm(ra.q - rest_a) < np.linalg.norm(off.q - rest_a)


def test_joint_frames_can_be_targets_and_untouched_dofs_keep_q0() -> None:
    sk = random_skeleton(4, n_joints=7, types=("revolute", "ball", "fixed"), n_effectors=0)
    rng = np.random.default_rng(0)
    q = random_q(sk, rng)
    frame = sk.joints[-1].name
    chain = sk.chain((frame,))
    q0 = sk.clip(random_q(sk, rng))
    res = solve_ik(sk, {frame: sk.fk(q)[frame][:3, 3]}, q0=q0, restarts=20)
    assert res.converged
    others = np.setdiff1d(np.arange(sk.n), chain.dofs)
    np.testing.assert_array_equal(res.q[others], q0[others])


def test_deterministic_for_a_seed() -> None:
    sk = six_dof_arm()
    T = sk.fk(np.array([2.9, 1.41, 0.26, -1.4, -2.13, 2.95]))["tool"]
    r1 = solve_ik(sk, {"tool": T}, seed=3)
    r2 = solve_ik(sk, {"tool": T}, seed=3)
    np.testing.assert_array_equal(r1.q, r2.q)
    assert r1.iterations == r2.iterations


def test_full_turn_joints_wrap_instead_of_sticking_at_the_limit() -> None:
    z = np.array([0.0, 0.0, 1.0])
    sk = Skeleton([Joint("j", None, "revolute", dofs=(Dof("j", "rotation", z, -math.pi, math.pi),))],
                  [Effector("e", "j", np.array([1.0, 0, 0]))])
    target = [math.cos(-3.0), math.sin(-3.0), 0.0]
    res = solve_ik(sk, {"e": target}, q0=[3.0], restarts=0)
    assert res.converged
    assert res.q[0] == pytest.approx(-3.0, abs=1e-3)


def test_tolerance_options() -> None:
    sk = planar_3link()
    target = {"tip": [9.1586, 3.9602, 0.0]}
    coarse = solve_ik(sk, target, position_tolerance=0.5)
    fine = solve_ik(sk, target, position_tolerance=1e-9)
    assert coarse.converged and fine.converged
    assert fine.position_error <= 1e-9
    assert coarse.iterations <= fine.iterations


@pytest.mark.parametrize("targets,match", [
    ({"tip": [1.0, np.nan, 0.0]}, "target 'tip': contains NaN or inf"),
    ({"tip": [1.0, np.inf, 0.0]}, "target 'tip': contains NaN or inf"),
    ({"tip": [1.0, 2.0]}, r"target 'tip': expected a 3-vector .* got shape \(2,\)"),
    ({"tip": np.eye(3)}, r"got shape \(3, 3\)"),
    ({"tip": 2 * np.eye(4)}, "must be a rigid transform"),
    ({"tip": "abc"}, "not numeric"),
    ({}, "targets: empty"),
])
def test_bad_targets(targets, match) -> None:
    with pytest.raises(KinematicsError, match=match):
        solve_ik(planar_3link(), targets)


def test_unknown_names_list_choices() -> None:
    sk = planar_3link()
    with pytest.raises(UnknownNameError, match=r"unknown frame 'tpi' \(valid choices: base, j1, j2, j3, tip\)"):
        solve_ik(sk, {"tpi": [1, 2, 0]})
    with pytest.raises(UnknownNameError, match="unknown IK option 'tolerance'.*position_tolerance"):
        solve_ik(sk, {"tip": [1, 2, 0]}, tolerance=1e-3)
    with pytest.raises(UnknownNameError, match="unknown weighted target 'j9'"):
        solve_ik(sk, {"tip": [1, 2, 0]}, weights={"j9": 2.0})


@pytest.mark.parametrize("options,match", [
    ({"weights": {"tip": -1.0}}, "weight of target 'tip'"),
    ({"position_tolerance": 0.0}, "position_tolerance: must be > 0"),
    ({"max_iterations": -1}, "max_iterations: expected an integer >= 0"),
    ({"damping": float("nan")}, "damping: expected a finite number"),
    ({"restarts": 1.5}, "restarts: expected an integer"),
])
def test_bad_options(options, match) -> None:
    with pytest.raises(KinematicsError, match=match):
        solve_ik(planar_3link(), {"tip": [1, 2, 0]}, **options)


def test_bad_q0() -> None:
    sk = planar_3link()
    with pytest.raises(KinematicsError, match=r"q0: expected shape \(3,\)"):
        solve_ik(sk, {"tip": [1, 2, 0]}, q0=[0.0, 0.0])
    with pytest.raises(KinematicsError, match="q0: NaN or inf for DoF.*j2"):
        solve_ik(sk, {"tip": [1, 2, 0]}, q0=[0.0, np.nan, 0.0])
    with pytest.raises(KinematicsError, match="expected a Skeleton"):
        solve_ik("rig.yaml", {"tip": [1, 2, 0]})  # type: ignore[arg-type]


@pytest.mark.timeout(60)
def test_threads_share_a_skeleton_safely() -> None:
    from concurrent.futures import ThreadPoolExecutor
    sk = panda_arm()
    rng = np.random.default_rng(9)
    targets = [{"hand": sk.fk(rng.uniform(sk.lower, sk.upper))["hand"][:3, 3]} for _ in range(24)]
    sequential = [solve_ik(sk, t).q for t in targets]
    with ThreadPoolExecutor(4) as pool:
        parallel = list(pool.map(lambda t: solve_ik(sk, t).q, targets))
    for a, b in zip(sequential, parallel):
        np.testing.assert_array_equal(a, b)


def test_public_svd_path_gives_the_same_solutions(monkeypatch) -> None:
    import puppet.kinematics.ik as ik_module
    sk = six_dof_arm()
    T = sk.fk(np.array([0.3, -0.5, 1.0, 0.2, -0.4, 0.6]))["tool"]
    fast = solve_ik(sk, {"tool": T})
    monkeypatch.setattr(ik_module, "_svd", ik_module._svd_public)
    public = solve_ik(sk, {"tool": T})
    assert fast.converged and public.converged
    np.testing.assert_allclose(fast.q, public.q, atol=1e-9)


def test_star_import_matches_all() -> None:
    import puppet.kinematics as kin
    namespace: dict = {}
    exec("from puppet.kinematics import *", namespace)
    assert set(kin.__all__) <= set(namespace)
