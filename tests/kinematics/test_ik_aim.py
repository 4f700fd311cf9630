"""Aim targets (``Aim``: a frame's local axis at a world point or along a world direction, roll free): the
residual's Jacobian against finite differences, the compiled kernel against the numpy reference (1e-12),
hand-computed pan/tilt gimbals, FK round trips, roll left free where a full pose over-constrains it, mixed
targets, and bad inputs."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from puppet.errors import KinematicsError
from puppet.kinematics import Aim, solve_ik, solve_ik_batch
from puppet.kinematics.aim import aim_angle
from puppet.kinematics.examples import panda_arm, serial_chain
from puppet.kinematics.ik import IKOptions, _parse_targets, _Solver
from puppet.kinematics.transforms import rotation_exp
from puppet.rig.loader import load_rig
from kin_strategies import random_q, random_skeleton, random_unit

ROOT = Path(__file__).resolve().parents[2]
PATHS = ["numpy", "numba"]


def _solver(sk, targets, q, backend="numpy", locked=frozenset()):
    opts = IKOptions(backend=backend)
    return _Solver(sk, _parse_targets(sk, targets, opts), opts, sk.rest, q, locked)


def _gimbal(offset: float = 0.05):
    """Pan about z, then tilt about y, both at the origin; the effector ``eye`` ``offset`` [m] along x."""
    return serial_chain([("pan", (0, 0, 0), (0, 0, 0), (0, 0, 1), (-math.pi, math.pi)),
                         ("tilt", (0, 0, 0), (0, 0, 0), (0, 1, 0), (-1.4, 1.4))],
                        effector=("eye", (offset, 0, 0), (0, 0, 0)))


def _random_aims(sk, rng, names):
    """Aim targets (alternating point / direction, random axes) and a position and a pose target."""
    F = sk.fk(random_q(sk, rng))
    out = {}
    for i, n in enumerate(names):
        if i % 4 == 0:
            out[n] = Aim(random_unit(rng), point=F[n][:3, 3] + rng.normal(size=3))
        elif i % 4 == 1:
            out[n] = Aim(random_unit(rng), direction=random_unit(rng))
        elif i % 4 == 2:
            out[n] = F[n][:3, 3].copy()
        else:
            out[n] = F[n]
    return out


@pytest.mark.parametrize("seed", range(8))
def test_the_jacobian_matches_finite_differences_of_the_residual(seed: int) -> None:
    rng = np.random.default_rng(seed)
    sk = random_skeleton(seed, n_joints=7, mimic=0.3 if seed % 2 else 0.0, n_effectors=4)
    names = [e.name for e in sk.effectors]
    targets = _random_aims(sk, rng, names)
    q = random_q(sk, rng)
    st = _solver(sk, targets, q)
    assert st.n_aim >= 1
    qk = q[st.dofs]
    J = st.jacobian(st.forward(qk))
    h = 1e-6
    num = np.empty_like(J)
    for c in range(len(qk)):
        dq = np.zeros(len(qk))
        dq[c] = h
        ep = st.residual(st.forward(qk + dq))[0].copy()
        em = st.residual(st.forward(qk - dq))[0].copy()
        num[:, c] = -(ep - em) / (2 * h)        # J is the Jacobian of the reached value: e = goal - reached
    rows = np.concatenate([np.arange(3 * i, 3 * i + 3) for i in st.aim_idx.tolist()])
    assert np.abs(J[rows]).max() > 1e-2                      # (not trivially zero)
    np.testing.assert_allclose(J[rows], num[rows], atol=2e-6)
    # the position rows too (the pose targets' rotation rows use the angular velocity, exact only at
    # zero error: not compared)
    np.testing.assert_allclose(J[:3 * st.t], num[:3 * st.t], atol=2e-6)


kernel = None
try:
    from puppet.kinematics import _kernel as kernel      # type: ignore[no-redef]
except ImportError:                                       # pragma: no cover - numba missing
    pass


@pytest.mark.skipif(kernel is None, reason="numba not installed (the fast extra)")
@pytest.mark.parametrize("seed", range(8))
def test_the_kernel_residual_and_jacobian_equal_the_numpy_reference(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    sk = random_skeleton(100 + seed, n_joints=7, mimic=0.3 if seed % 2 else 0.0, n_effectors=4)
    names = [e.name for e in sk.effectors]
    targets = _random_aims(sk, rng, names)
    q = random_q(sk, rng)
    chain = sk.chain(names)
    locked = frozenset({int(chain.dofs[0])}) if seed % 3 == 0 and chain.k > 1 else frozenset()
    ref = _solver(sk, targets, q, locked=locked)
    kch, kst, ksv = ref.kdata
    qk = q[ref.dofs]
    W = ref.forward(qk).copy()
    e_ref, cost_ref, perr_ref, oerr_ref = ref.residual(W)
    m = len(e_ref)
    e, perr, oerr = np.empty(m), np.empty(ref.t), np.empty(ref.n_orient)
    cost = kernel.residual(W, kst[0], kst[2], kst[3], kst[4], ref.pb.positions, ref.pb.rotations, ref.wp_arr,
                           ref.wo_arr, e, perr, oerr)
    np.testing.assert_allclose(e, e_ref, atol=1e-12)
    assert cost == pytest.approx(cost_ref, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(perr, perr_ref, atol=1e-12)
    np.testing.assert_allclose(oerr, oerr_ref, atol=1e-12)
    J = np.empty((m, len(qk)))
    kernel.jacobian(W, kst[0], kst[1], *kst[3:], ref.pb.positions, ref.wp_arr, ref.wo_arr, J)
    np.testing.assert_allclose(J, ref.jacobian(W), atol=1e-12)
    Q = np.stack([qk, random_q(sk, rng)[ref.dofs]])
    fast = _solver(sk, targets, q, backend="numba", locked=locked)
    np.testing.assert_allclose(fast.costs(Q), ref.costs(Q), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("backend", PATHS)
@pytest.mark.parametrize("point", [(1.0, 0.0, 0.0), (0.6, 0.3, 0.4), (-0.2, 0.9, -0.5), (0.3, -1.0, 0.25),
                                   (-1.0, -0.1, 0.05)])
def test_a_pan_tilt_gimbal_aims_at_points_exactly(backend: str, point) -> None:
    """The eye sits 5 cm in front of the gimbal centre on its own axis, so the line of sight passes through
    the centre: pan = atan2(y, x), tilt = -atan2(z, hypot(x, y)) exactly (the J_p term at work)."""
    if backend == "numba":
        pytest.importorskip("numba")
    sk = _gimbal()
    x, y, z = point
    pan, tilt = math.atan2(y, x), -math.atan2(z, math.hypot(x, y))
    for goal in (Aim((1, 0, 0), point=point), Aim((1, 0, 0), direction=point)):
        r = solve_ik(sk, {"eye": goal}, backend=backend, orientation_tolerance=1e-9)
        assert r.converged and r.residuals["eye"].kind == "aim"
        assert r.q == pytest.approx([pan, tilt], abs=1e-7)
        T = sk.frame(r.q, "eye")
        assert aim_angle(T[:3, :3], T[:3, 3], goal) <= 1e-9
        assert r.orientation_error <= 1e-9 and r.position_error == 0.0


@pytest.mark.parametrize("backend", PATHS)
def test_fk_of_the_solution_meets_the_aim_within_the_tolerance(backend: str) -> None:
    """Panda hand: its z axis (the approach direction) at random points, from the rest pose; the error
    recomputed from FK of the returned q, independently of the solver."""
    if backend == "numba":
        pytest.importorskip("numba")
    sk = panda_arm()
    rng = np.random.default_rng(4)
    for _ in range(20):
        c = rng.uniform([-0.8, -0.8, -0.2], [0.8, 0.8, 1.2])
        goal = Aim((0, 0, 1), point=c)
        r = solve_ik(sk, {"hand": goal}, backend=backend)
        assert r.converged
        T = sk.frame(r.q, "hand")
        a = T[:3, 2]
        u = (c - T[:3, 3]) / np.linalg.norm(c - T[:3, 3])
        angle = math.atan2(np.linalg.norm(np.cross(a, u)), a @ u)
        assert angle <= 1e-3 and angle == pytest.approx(r.residuals["hand"].orientation_error, abs=1e-12)
        assert np.all(r.q >= sk.lower) and np.all(r.q <= sk.upper)


@pytest.mark.parametrize("backend", PATHS)
def test_roll_is_free_where_a_full_pose_over_constrains_the_head(backend: str) -> None:
    """The head's neck is pan then tilt (Fick): the minimal rotation taking x to an oblique direction has
    a roll the gimbal cannot make, so the pose target misses while the aim target converges."""
    if backend == "numba":
        pytest.importorskip("numba")
    rig = load_rig(ROOT / "configs" / "rigs" / "animatronic_head.yaml")
    sk = rig.skeleton
    d = np.array([1.0, 0.7, 0.5])
    d /= np.linalg.norm(d)
    x = np.array([1.0, 0.0, 0.0])
    axis = np.cross(x, d)
    R = rotation_exp(axis / np.linalg.norm(axis) * math.acos(float(x @ d)))    # Listing: no twist
    T = sk.frame(sk.rest, "nose")
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = R, T[:3, 3]
    full = solve_ik(sk, {"nose": pose}, sk.rest, backend=backend, restarts=5)
    assert not full.converged
    r = solve_ik(sk, {"nose": Aim((1, 0, 0), direction=d)}, sk.rest, backend=backend)
    assert r.converged
    nose = sk.frame(r.q, "nose")
    assert math.degrees(math.acos(min(1.0, float(nose[:3, 0] @ d)))) < 0.06
    moved = {n for n, v in r.as_dict().items() if v != sk.rest[sk.index(n)]}
    assert moved == {"neck.pan", "neck.tilt"}                                  # nothing else turned


@pytest.mark.parametrize("backend", PATHS)
def test_aim_and_position_targets_together(backend: str) -> None:
    """Panda: the wrist (joint7's frame) at a point and the hand's z axis along a direction, both from FK
    of a random q (so reachable); the residuals report each kind."""
    if backend == "numba":
        pytest.importorskip("numba")
    sk = panda_arm()
    rng = np.random.default_rng(2)
    for _ in range(10):
        F = sk.fk(random_q(sk, rng))
        p, d = F["joint7"][:3, 3].copy(), F["hand"][:3, 2].copy()
        r = solve_ik(sk, {"joint7": p, "hand": Aim((0, 0, 1), direction=d)}, backend=backend)
        assert r.converged
        assert r.residuals["joint7"].kind == "position" and r.residuals["hand"].kind == "aim"
        assert r.residuals["joint7"].position_error <= 1e-4 and r.residuals["hand"].position_error == 0.0
        assert float(sk.frame(r.q, "hand")[:3, 2] @ d) >= math.cos(1e-3)


def test_numpy_and_kernel_solves_agree() -> None:
    pytest.importorskip("numba")
    sk = panda_arm()
    rng = np.random.default_rng(9)
    for _ in range(10):
        targets = {"hand": Aim(random_unit(rng), point=rng.uniform(-0.6, 0.6, 3) + [0, 0, 0.5])}
        a = solve_ik(sk, targets, backend="numpy")
        b = solve_ik(sk, targets, backend="numba")
        assert a.converged and b.converged and a.iterations == b.iterations
        np.testing.assert_allclose(a.q, b.q, atol=1e-9)


def test_the_parse_cache_keeps_axes_and_kinds_apart() -> None:
    sk = _gimbal()
    a = solve_ik(sk, {"eye": Aim((1, 0, 0), direction=(0, 1, 0))})
    b = solve_ik(sk, {"eye": Aim((0, 1, 0), direction=(-1, 0, 0))})     # same kind, other axis
    c = solve_ik(sk, {"eye": Aim((1, 0, 0), point=(0, 1, 0))})           # other kind
    assert a.converged and b.converged and c.converged
    assert a.q == pytest.approx([math.pi / 2, 0.0], abs=1e-3)
    assert b.q == pytest.approx([math.pi / 2, 0.0], abs=1e-3)          # y turned to -x: pan only
    assert c.q == pytest.approx(a.q, abs=1e-3)


@pytest.mark.parametrize("make,message", [
    (lambda: Aim((0, 0, 0), point=(1, 0, 0)), r"Aim axis: a zero vector has no direction"),
    (lambda: Aim((1, 0, 0), direction=(0, 0, 0)), r"Aim direction: a zero vector has no direction"),
    (lambda: Aim((1, 0, 0), point=(1, math.nan, 0)), r"Aim point: contains NaN or inf"),
    (lambda: Aim((1, 0, math.inf), point=(1, 0, 0)), r"Aim axis: contains NaN or inf"),
    (lambda: Aim((1, 0), point=(1, 0, 0)), r"Aim axis: expected a 3-vector, got shape \(2,\)"),
    (lambda: Aim((1, 0, 0), point=np.eye(4)), r"Aim point: expected a 3-vector, got shape \(4, 4\)"),
    (lambda: Aim((1, 0, 0)), r"Aim: give exactly one of point .* or direction"),
    (lambda: Aim((1, 0, 0), point=(1, 0, 0), direction=(1, 0, 0)), r"Aim: give exactly one of point"),
    (lambda: Aim(("x", 0, 0), point=(1, 0, 0)), r"Aim axis: not numeric"),
])
def test_bad_aims_are_refused(make, message) -> None:
    with pytest.raises(KinematicsError, match=message):
        make()


def test_bad_aim_targets_in_solve_ik_name_the_target_and_the_accepted_kinds() -> None:
    sk = _gimbal()
    with pytest.raises(KinematicsError, match=r"target 'eye': the aim point \[0.05, 0.0, 0.0\] is at the "
                                              r"frame's origin .*Aim\(axis, direction=...\)"):
        solve_ik(sk, {"eye": Aim((1, 0, 0), point=(0.05, 0, 0))})
    with pytest.raises(KinematicsError, match=r"target 'eye': expected a 3-vector \(position \[m\]\), a 4x4 "
                                              r"rigid transform \(pose\) or an Aim"):
        solve_ik(sk, {"eye": np.zeros(6)})
    with pytest.raises(KinematicsError, match=r"target 'eye': not numeric: 'up'; expected .* or an Aim"):
        solve_ik(sk, {"eye": "up"})


def _aim_clip(sk, frames: int = 90):
    """The Panda's wrist (joint7) on a smooth path and its hand's z axis at a point 0.5 m along it, from FK."""
    from test_kin_ik_batch import smooth_clip
    Q = smooth_clip(sk, frames, seed=3, amp=0.4)
    out = []
    for q in Q:
        F = sk.fk(q)
        out.append({"joint7": F["joint7"][:3, 3].copy(),
                    "hand": Aim((0, 0, 1), point=F["hand"][:3, 3] + 0.5 * F["hand"][:3, 2])})
    return Q, out


@pytest.mark.parametrize("backend", PATHS)
def test_solve_ik_batch_takes_aim_targets(backend: str) -> None:
    if backend == "numba":
        pytest.importorskip("numba")
    sk = panda_arm()
    Q, frames = _aim_clip(sk)
    res = solve_ik_batch(sk, frames, q0=Q[0], backend=backend)
    assert res.all_converged and res.fallbacks <= 2
    for q, tg in zip(res.q, frames):
        T = sk.frame(q, "hand")
        assert np.linalg.norm(sk.frame(q, "joint7")[:3, 3] - tg["joint7"]) <= 1e-4
        assert aim_angle(T[:3, :3], T[:3, 3], tg["hand"]) <= 1e-3
    assert np.all(res.orientation_error <= 1e-3) and np.all(res.orientation_error > 0)
    # the mapping layout: one Aim per frame
    again = solve_ik_batch(sk, {"joint7": [f["joint7"] for f in frames], "hand": [f["hand"] for f in frames]},
                           q0=Q[0], backend=backend)
    np.testing.assert_allclose(again.q, res.q, atol=1e-12)


def test_the_batched_aim_jacobian_and_residual_equal_solve_iks() -> None:
    """The numpy path's vectorised loop (residuals and Jacobians of many frames at once) against solve_ik's
    per-frame reference, on random states of the clip's frames."""
    from puppet.kinematics.batch import _Batch, _BatchProblem, _stack_targets
    from puppet.kinematics.chain import forward_batch
    sk = panda_arm()
    Q, frames = _aim_clip(sk, 12)
    opts = IKOptions()
    names, arrays, F, aims = _stack_targets(sk, frames)
    bp = _BatchProblem(sk, names, arrays, opts, sk.rest, aims)
    batch = _Batch(bp, opts)
    rng = np.random.default_rng(1)
    states = np.stack([random_q(sk, rng) for _ in range(F)])[:, bp.dofs]
    W = forward_batch(bp.chain, batch.state(states))
    idx = np.arange(F)
    e, cost, perr, oerr = batch.residual(W, idx)
    J = batch.jacobian(W, idx)
    for i in range(F):
        ref = _solver(sk, frames[i], sk.rest)
        Wi = ref.forward(states[i])
        e_ref, cost_ref, perr_ref, oerr_ref = ref.residual(Wi)
        np.testing.assert_allclose(e[i], e_ref, atol=1e-12)
        np.testing.assert_allclose(oerr[i], oerr_ref, atol=1e-12)
        np.testing.assert_allclose(J[i], ref.jacobian(Wi), atol=1e-12)


def test_bad_aim_clips_are_refused() -> None:
    sk = _gimbal()
    up, side = Aim((1, 0, 0), direction=(0, 0, 1)), Aim((0, 1, 0), direction=(0, 0, 1))
    with pytest.raises(KinematicsError, match=r"target 'eye': frame 1 changes the aim's axis or its kind"):
        solve_ik_batch(sk, [{"eye": up}, {"eye": side}])
    with pytest.raises(KinematicsError, match=r"target 'eye': frame 1 changes the aim's axis or its kind"):
        solve_ik_batch(sk, [{"eye": up}, {"eye": Aim((1, 0, 0), point=(0, 0, 1))}])
    with pytest.raises(KinematicsError, match=r"target 'eye': frame 1 is not an Aim, frame 0 is"):
        solve_ik_batch(sk, [{"eye": up}, {"eye": np.zeros(3)}])
    with pytest.raises(KinematicsError, match=r"target 'eye': frame 0 is not an Aim, a later frame is"):
        solve_ik_batch(sk, {"eye": [np.zeros(3), up]})
    with pytest.raises(KinematicsError, match=r"target 'eye': one Aim for the whole clip; give one per frame"):
        solve_ik_batch(sk, {"eye": up})


def test_an_aim_moved_only_by_locked_dofs_is_reported_unconverged() -> None:
    sk = _gimbal()
    r = solve_ik(sk, {"eye": Aim((1, 0, 0), direction=(0, 1, 0))}, locked=("pan", "tilt"))
    assert not r.converged
    assert r.residuals["eye"].orientation_error == pytest.approx(math.pi / 2)
