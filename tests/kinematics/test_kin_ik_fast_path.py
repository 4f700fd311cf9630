"""solve_ik's cached per-call path: a repeated (names, kinds) call reuses the parsed structure and checks
only the target values; it must refuse what the full parse refuses and give what the full parse gives."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from puppet.errors import KinematicsError
from puppet.kinematics import Aim, solve_ik
from puppet.kinematics.examples import panda_arm


def _warm(sk, q):
    """A call that fills the cache for {"hand": 4x4 float64} and {"hand": 3-vector float64}."""
    T = sk.frame(q, "hand")
    solve_ik(sk, {"hand": T}, q0=q)
    solve_ik(sk, {"hand": T[:3, 3].copy()}, q0=q)
    return T


def _reflected(T: np.ndarray) -> np.ndarray:
    R = T.copy()
    R[:3, 0] *= -1.0                        # orthonormal, det -1
    return R


@pytest.mark.parametrize("bad,match", [
    (lambda T: T + np.diag([np.nan, 0, 0, 0]), "contains NaN or inf"),
    (lambda T: T + np.diag([0, 0, 0, np.inf]), "contains NaN or inf"),
    (lambda T: np.diag([2.0, 1.0, 1.0, 1.0]) @ T, "must be a rigid transform"),
    (_reflected, "must be a rigid transform"),
    (lambda T: T + np.array([[0, 0, 0, 0]] * 3 + [[0.1, 0, 0, 0]]), "must be a rigid transform"),
])
def test_the_cached_path_refuses_bad_poses(bad, match) -> None:
    sk = panda_arm()
    T = _warm(sk, sk.rest.copy())
    with pytest.raises(KinematicsError, match=f"target 'hand': .*{match}"):
        solve_ik(sk, {"hand": bad(T)})
    with pytest.raises(KinematicsError, match=match):       # the full parse says the same
        solve_ik(panda_arm(), {"hand": bad(T)})


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_the_cached_path_refuses_bad_positions(value) -> None:
    sk = panda_arm()
    _warm(sk, sk.rest.copy())
    with pytest.raises(KinematicsError, match="target 'hand': contains NaN or inf"):
        solve_ik(sk, {"hand": np.array([0.3, value, 0.4])})


@pytest.mark.parametrize("backend", ["numpy", "auto"])
def test_cached_and_full_parse_give_the_same_result(backend: str) -> None:
    rng = np.random.default_rng(3)
    sk = panda_arm()
    q_ans = sk.clip(sk.rest + rng.uniform(-0.8, 0.8, sk.n))
    q0 = sk.clip(q_ans + rng.uniform(-0.05, 0.05, sk.n))
    T = _warm(sk, q_ans)
    for targets in ({"hand": T}, {"hand": T[:3, 3].copy()},
                    {"hand": Aim((0, 0, 1), point=T[:3, 3] + 0.5 * T[:3, 2])}):
        cached = solve_ik(sk, targets, q0=q0, backend=backend)
        cached = solve_ik(sk, targets, q0=q0, backend=backend)          # (second call: a cache hit)
        full = solve_ik(panda_arm(), targets, q0=q0, backend=backend)   # (a fresh skeleton: the full parse)
        assert np.array_equal(cached.q, full.q)
        assert cached.iterations == full.iterations and cached.converged == full.converged
        assert cached.position_error == full.position_error
        assert cached.orientation_error == full.orientation_error
        assert cached.residuals.keys() == full.residuals.keys()
        for name, r in cached.residuals.items():
            f = full.residuals[name]
            assert (r.kind, r.position_error, r.orientation_error) == (f.kind, f.position_error, f.orientation_error)
            np.testing.assert_array_equal(r.position, f.position)
            np.testing.assert_allclose(r.position, sk.frame(cached.q, name)[:3, 3], atol=1e-12)


def test_results_are_ordinary_frozen_dataclasses() -> None:
    sk = panda_arm()
    q = sk.rest.copy()
    T = _warm(sk, q)
    res = solve_ik(sk, {"hand": T}, q0=q)
    assert res.converged and res.iterations == 0 and res.restarts == 0
    assert res.residuals["hand"].kind == "pose" and res.residuals["hand"].position.shape == (3,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.converged = False  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.residuals["hand"].position_error = 1.0  # type: ignore[misc]
    other = dataclasses.replace(res, restarts=3)
    assert other.restarts == 3 and other.q is res.q and other.dof_names == tuple(sk.dof_names)
    assert {f.name for f in dataclasses.fields(res)} == set(vars(res))
    assert res.as_dict() == dict(zip(sk.dof_names, res.q.tolist()))


def test_a_rest_option_is_not_confused_with_the_cached_default_rest() -> None:
    """The default rest's solved entries are cached with the problem; another rest must be used as given."""
    sk = panda_arm()
    T = sk.frame(sk.clip(sk.rest + 0.3), "hand")
    pos = {"hand": T[:3, 3].copy()}                 # redundant (7 DoFs, 3 rows): the rest shapes the answer
    default = solve_ik(sk, pos, backend="numpy")
    other_rest = sk.clip(sk.rest + 0.5)
    moved = solve_ik(sk, pos, rest=other_rest, backend="numpy")
    again = solve_ik(sk, pos, backend="numpy")
    assert default.converged and moved.converged
    assert np.array_equal(default.q, again.q)
    assert not np.allclose(default.q, moved.q)
    assert np.array_equal(moved.q, solve_ik(panda_arm(), pos, rest=other_rest, backend="numpy").q)
