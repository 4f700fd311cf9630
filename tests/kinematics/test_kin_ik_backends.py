"""The compiled IK kernel (numba) against the pure-numpy reference: its FK, residual and Jacobian on random
trees with every joint type, mimic and locked DoFs; whole solves (same convergence, same solution where the
run is the same); solve_ik_batch on both paths; the backend option and PUPPET_IK_BACKEND."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from puppet.errors import KinematicsError
from puppet.kinematics import backend, solve_ik, solve_ik_batch
from puppet.kinematics.examples import panda_arm, six_dof_arm
from puppet.kinematics.ik import _DEFAULT_OPTIONS, _parse_targets, _Solver
from puppet.rig.loader import load_rig
from kin_strategies import random_q, random_skeleton
from test_kin_ik_batch import check, smooth_clip, targets_of

kernel = pytest.importorskip("puppet.kinematics._kernel", reason="numba not installed (the fast extra)")
ROOT = Path(__file__).resolve().parents[2]


def _solver(sk, targets, q, locked=frozenset(), backend_name="numpy"):
    opts = type(_DEFAULT_OPTIONS)(backend=backend_name)
    pb = _parse_targets(sk, targets, opts)
    return _Solver(sk, pb, opts, sk.rest, q, locked)


@pytest.mark.parametrize("seed", range(12))
def test_kernel_fk_residual_jacobian_match_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    sk = random_skeleton(seed, n_joints=7, mimic=0.3 if seed % 2 else 0.0, n_effectors=3)
    names = [e.name for e in sk.effectors]
    q = random_q(sk, rng)
    F = sk.fk(random_q(sk, rng))
    targets = {n: (F[n] if i % 2 == 0 else F[n][:3, 3].copy()) for i, n in enumerate(names)}
    chain = sk.chain(names)
    locked = frozenset({int(chain.dofs[0])}) if seed % 3 == 0 and chain.k > 1 else frozenset()
    ref = _solver(sk, targets, q, locked)
    kch, kst, ksv = ref.kdata
    qk = q[ref.dofs]
    W_ref = ref.forward(qk)
    full = q[chain.dofs].copy()
    full[ksv[0]] = qk
    W = np.empty_like(W_ref)
    kernel.fk(*kch, full, W)
    np.testing.assert_allclose(W, W_ref, atol=1e-12)
    e_ref, cost_ref, perr_ref, oerr_ref = ref.residual(W_ref)
    m = len(e_ref)
    e, perr, oerr = np.empty(m), np.empty(ref.t), np.empty(ref.n_pose)
    cost = kernel.residual(W, kst[0], kst[2], kst[3], kst[4], ref.pb.positions, ref.pb.rotations, ref.wp_arr,
                           ref.wo_arr, e, perr, oerr)
    np.testing.assert_allclose(e, e_ref, atol=1e-12)
    assert cost == pytest.approx(cost_ref, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(perr, perr_ref, atol=1e-12)
    if ref.n_pose:
        np.testing.assert_allclose(oerr, oerr_ref, atol=1e-12)
    J = np.empty((m, len(qk)))
    kernel.jacobian(W, kst[0], kst[1], *kst[3:], ref.pb.positions, ref.wp_arr, ref.wo_arr, J)
    np.testing.assert_allclose(J, ref.jacobian(W_ref), atol=1e-12)


def test_kernel_log_near_pi_matches_numpy() -> None:
    from puppet.kinematics.transforms import _log3, axis_angle_to_matrix
    rng = np.random.default_rng(3)
    for angle in (0.0, 1e-10, 0.5, np.pi - 0.2, np.pi - 1e-7, np.pi):
        axis = rng.normal(size=3)
        R = axis_angle_to_matrix(axis / np.linalg.norm(axis), angle)
        np.testing.assert_allclose(kernel.log3(*R.ravel()), _log3(*R.ravel()), atol=1e-9)


@pytest.mark.parametrize("pose", [False, True])
def test_solves_agree_on_the_arm(pose: bool) -> None:
    """Same algorithm: from the rest pose and tracking, both paths converge on every target and (floating
    point aside) take the same path: the same solution on nearly every target."""
    sk = panda_arm()
    rng = np.random.default_rng(7)
    same = 0
    n = 40
    for i in range(n):
        q_true = random_q(sk, rng)
        T = sk.frame(q_true, "hand")
        tg = {"hand": T if pose else T[:3, 3].copy()}
        q0 = None if i % 2 else sk.clip(q_true + rng.uniform(-0.05, 0.05, sk.n))
        a = solve_ik(sk, tg, q0=q0, backend="numpy")
        b = solve_ik(sk, tg, q0=q0, backend="numba")
        assert a.converged and b.converged
        assert np.all(b.q >= sk.lower) and np.all(b.q <= sk.upper)
        same += bool(np.allclose(a.q, b.q, atol=1e-6)) and a.iterations == b.iterations
    assert same >= 0.9 * n


def test_solves_agree_with_mimic_locked_and_several_targets() -> None:
    for seed in range(10):
        rng = np.random.default_rng(seed)
        sk = random_skeleton(seed, n_joints=6, mimic=0.3, n_effectors=2)
        names = [e.name for e in sk.effectors]
        F = sk.fk(random_q(sk, rng))
        tg = {n: F[n][:3, 3].copy() for n in names}
        locked = (sk.dof_names[0],) if seed % 2 else ()
        q0 = random_q(sk, rng)
        a = solve_ik(sk, tg, q0=q0, locked=locked, backend="numpy", restarts=0)
        b = solve_ik(sk, tg, q0=q0, locked=locked, backend="numba", restarts=0)
        assert a.converged == b.converged
        if a.iterations == b.iterations:
            np.testing.assert_allclose(a.q, b.q, atol=1e-6)
        if locked:
            assert b.q[0] == pytest.approx(sk.clip(q0)[0])


def test_unreachable_target_within_limits_on_both() -> None:
    sk = panda_arm()
    for name in ("numpy", "numba"):
        r = solve_ik(sk, {"hand": np.array([5.0, 0.0, 0.0])}, backend=name, restarts=2)
        assert not r.converged
        assert np.all(r.q >= sk.lower) and np.all(r.q <= sk.upper)
        assert r.position_error > 3.0


def test_batch_both_paths_meet_the_targets_and_agree_on_a_six_dof_arm() -> None:
    sk = six_dof_arm()
    Q = smooth_clip(sk, 120, seed=1, amp=0.3)          # (a clip that stays away from the wrist singularity)
    frames = targets_of(sk, Q, ["tool"], pose={"tool"})
    a = solve_ik_batch(sk, frames, q0=Q[0], backend="numpy")
    b = solve_ik_batch(sk, frames, q0=Q[0], backend="numba")
    check(sk, a, frames)
    check(sk, b, frames)
    # one branch, a locally unique solution: both give the source clip (to the tolerances' worth of q)
    np.testing.assert_allclose(a.q, Q, atol=3e-3)
    np.testing.assert_allclose(b.q, Q, atol=3e-3)


def test_batch_compiled_keeps_a_fast_clip_continuous() -> None:
    """A fast marionette clip where frame-to-frame tracking runs an arm into its limits and the restart at
    the stuck frame switches branch (a 2.3 rad step without the smoothing, 0.13 with it, here)."""
    sk = load_rig(ROOT / "configs" / "rigs" / "marionette.yaml").skeleton
    effs = [e.name for e in sk.effectors]
    Q = smooth_clip(sk, 1000, seed=5, fps=120.0)
    frames = targets_of(sk, Q, effs, pose={"head"})
    res = solve_ik_batch(sk, frames, q0=sk.clip(Q[0] + 0.05), backend="numba")
    check(sk, res, frames)
    assert res.smoothed >= 1
    assert np.abs(np.diff(res.q, axis=0)).max() < 0.3


def test_backend_option_and_environment(monkeypatch) -> None:
    sk = panda_arm()
    tg = {"hand": sk.frame(sk.neutral() + 0.2, "hand")[:3, 3].copy()}
    with pytest.raises(KinematicsError, match="backend: expected one of auto, numpy, numba"):
        solve_ik(sk, tg, backend="fortran")
    monkeypatch.setenv(backend.ENV_VAR, "numpy")
    backend.reread_environment()
    assert backend.kernel("auto") is None
    assert backend.kernel("numba") is kernel
    monkeypatch.setenv(backend.ENV_VAR, "cuda")
    backend.reread_environment()
    with pytest.raises(KinematicsError, match="PUPPET_IK_BACKEND='cuda': expected one of auto, numpy, numba"):
        solve_ik(sk, tg)
    monkeypatch.delenv(backend.ENV_VAR)
    backend.reread_environment()
    assert backend.kernel("auto") is kernel
    assert backend.kernel("numpy") is None


def test_numba_without_numba_is_a_clear_error(monkeypatch) -> None:
    monkeypatch.setitem(backend._state, "kernel", None)
    monkeypatch.setitem(backend._state, "why", "No module named 'numba'")
    sk = panda_arm()
    with pytest.raises(KinematicsError, match=r"numba is not importable .*pip install 'puppet\[fast\]'"):
        solve_ik(sk, {"hand": np.array([0.3, 0.0, 0.5])}, backend="numba")
    r = solve_ik(sk, {"hand": sk.frame(sk.neutral() + 0.2, "hand")[:3, 3].copy()})   # auto: the numpy path
    assert r.converged
