"""solve_ik_batch's per-frame mode (``rest`` (frames, n), ``rest_follows``, ``q0`` (frames, n), ``smooth``):
the same frames as a per-frame loop of ``solve_ik`` warm-started from the previous solution, on both
backends, and clear errors for bad shapes."""
from __future__ import annotations

import numpy as np
import pytest

from puppet.errors import KinematicsError
from puppet.kinematics import solve_ik, solve_ik_batch
from puppet.kinematics.backend import available
from puppet.kinematics.examples import panda_arm

BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(not available(), reason="no numba"))]
OPTS = {"restarts": 0, "max_iterations": 50}


def _clip(sk, frames=60, seed=1):
    """Hand targets along a smooth path of a redundant 7-DoF arm (positions: a 4-D null space), a
    per-frame rest with some DoFs following the previous solution, and per-frame values of a locked DoF."""
    rng = np.random.default_rng(seed)
    q = sk.clip((sk.lower + sk.upper) / 2)
    t = np.linspace(0.0, 1.0, frames)[:, None]
    Q = np.clip(q + 0.4 * np.sin(2 * np.pi * (t * rng.uniform(0.3, 0.8, sk.n) + rng.uniform(0, 1, sk.n))),
                sk.lower, sk.upper)
    targets = [{"hand": sk.frame(qq, "hand")[:3, 3].copy()} for qq in Q]
    R = np.tile(q, (frames, 1)) + 0.05 * rng.normal(size=(frames, sk.n))
    follows = np.zeros((frames, sk.n), dtype=bool)
    follows[:, [1, 3, 5]] = True
    R[:, [1, 3, 5]] = 0.002 * rng.normal(size=(frames, 3))          # offsets from the previous solution
    Q0 = np.tile(Q[0], (frames, 1))
    Q0[:, 0] = Q[:, 0]                                               # the locked DoF moves frame to frame
    return targets, R, follows, Q0


def _loop(sk, targets, R, follows, Q0, **options):
    """The per-frame reference: solve_ik per frame from the previous solution (locked DoFs at that frame's
    Q0), with that frame's rest."""
    out, prev = [], Q0[0]
    free = [i for i, n in enumerate(sk.dof_names) if n not in options.get("locked", ())]
    for i, tg in enumerate(targets):
        seed = Q0[i].copy()
        if i:
            seed[free] = prev[free]
        rest = sk.clip(np.where(follows[i], prev + R[i], R[i]))
        res = solve_ik(sk, tg, q0=seed, rest=rest, **options)
        out.append(res)
        prev = res.q
    return out


@pytest.mark.parametrize("backend", BACKENDS)
def test_per_frame_rest_q0_and_follows_give_the_per_frame_loop(backend: str) -> None:
    sk = panda_arm()
    targets, R, follows, Q0 = _clip(sk)
    options = {**OPTS, "backend": backend, "locked": (sk.dof_names[0],)}
    ref = _loop(sk, targets, R, follows, Q0, **options)
    res = solve_ik_batch(sk, targets, Q0, rest=R, rest_follows=follows, smooth=False, **options)
    assert np.abs(res.q - np.array([r.q for r in ref])).max() <= 1e-9
    assert list(res.converged) == [r.converged for r in ref] and res.converged.all()
    assert np.array_equal(res.q[:, 0], np.clip(Q0[:, 0], sk.lower[0], sk.upper[0]))   # locked: each frame's q0


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_rest_matters_and_follows_means_the_previous_solution(backend: str) -> None:
    """Not vacuous: with the skeleton's rest instead, the redundant arm drifts elsewhere; a rest that
    follows with zero offsets is the rest 'where the previous frame ended'."""
    sk = panda_arm()
    targets, R, follows, Q0 = _clip(sk)
    options = {**OPTS, "backend": backend}
    per = solve_ik_batch(sk, targets, Q0[0], rest=R, rest_follows=follows, smooth=False, **options)
    one = solve_ik_batch(sk, targets, Q0[0], smooth=False, **options)
    assert np.abs(per.q - one.q).max() > 1e-3
    zero = np.zeros_like(R)
    prev = solve_ik_batch(sk, targets, Q0[0], rest=zero, rest_follows=np.ones(sk.n, dtype=bool),
                          smooth=False, **options)
    ref = _loop(sk, targets, zero, np.ones_like(follows), np.tile(Q0[0], (len(targets), 1)), **options)
    assert np.abs(prev.q - np.array([r.q for r in ref])).max() <= 1e-9


def test_bad_per_frame_shapes_are_clear_errors() -> None:
    sk = panda_arm()
    targets, R, follows, Q0 = _clip(sk, frames=5)
    with pytest.raises(KinematicsError, match=r"IK option rest: expected shape \(7,\) or \(5, 7\)"):
        solve_ik_batch(sk, targets, rest=R[:3])
    with pytest.raises(KinematicsError, match="rest_follows: expected booleans"):
        solve_ik_batch(sk, targets, rest=R, rest_follows=follows.astype(int))
    with pytest.raises(KinematicsError, match=r"q0: expected shape \(7,\) or \(5, 7\)"):
        solve_ik_batch(sk, targets, Q0[:2])
    bad = R.copy()
    bad[2, 3] = np.nan
    with pytest.raises(KinematicsError, match="rest: contains NaN"):
        solve_ik_batch(sk, targets, rest=bad)
