"""Chain.forward: both forms of the local rotations (short chains: one matrix product; long ones: the
complex form) against a plain product of homogeneous transforms."""
from __future__ import annotations

import numpy as np
import pytest

import puppet.kinematics.chain as chain_module
from puppet.kinematics import Dof, Effector, Joint, Skeleton
from puppet.kinematics.transforms import axis_angle_to_matrix, make_transform, quat_to_matrix


def _serial(n: int, seed: int) -> tuple[Skeleton, list[tuple[np.ndarray, np.ndarray]]]:
    rng = np.random.default_rng(seed)
    joints, spec = [], []
    for i in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        offset, rot = rng.normal(size=3) * 0.1, quat_to_matrix(rng.normal(size=4))
        joints.append(Joint(f"j{i}", None if i == 0 else f"j{i - 1}", "revolute", offset, rot,
                            (Dof(f"d{i}", "rotation", axis, -np.pi, np.pi),)))
        spec.append((make_transform(rot, offset), axis))
    return Skeleton(joints, [Effector("tip", f"j{n - 1}", [0.05, 0.0, 0.02])]), spec


def _reference(spec: list[tuple[np.ndarray, np.ndarray]], q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    for (M, axis), a in zip(spec, q):
        T = T @ M @ make_transform(axis_angle_to_matrix(axis, a))
    return T @ make_transform(None, [0.05, 0.0, 0.02])


@pytest.mark.parametrize("n", [3, chain_module._MIX_MAX, chain_module._MIX_MAX + 1, 45])
def test_forward_matches_plain_products(n: int) -> None:
    sk, spec = _serial(n, seed=n)
    assert (sk.chain(("tip",)).rot_mix is not None) == (n <= chain_module._MIX_MAX)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        np.testing.assert_allclose(sk.frame(q, "tip"), _reference(spec, q), atol=1e-12)


def test_both_forms_agree(monkeypatch) -> None:
    sk, _ = _serial(12, seed=3)
    q = np.random.default_rng(2).uniform(-np.pi, np.pi, 12)
    short = sk.chain(sk.frame_names).forward(q)
    monkeypatch.setattr(chain_module, "_MIX_MAX", 0)
    sk2, _ = _serial(12, seed=3)
    assert sk2.chain(sk2.frame_names).rot_mix is None
    np.testing.assert_allclose(sk2.chain(sk2.frame_names).forward(q), short, atol=1e-14)
