"""Analytic Jacobians against central finite differences on random trees with every joint type."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from kin_strategies import random_q, random_skeleton, seeds

from puppet.errors import KinematicsError, UnknownNameError
from puppet.kinematics import numeric_jacobian
from puppet.kinematics.examples import panda_arm, planar_3link


@pytest.mark.timeout(60)
@settings(max_examples=40, deadline=None)
@given(seed=seeds, n=st.integers(1, 7), kind=st.sampled_from(["position", "pose"]))
def test_analytic_matches_numeric_on_random_trees(seed: int, n: int, kind: str) -> None:
    sk = random_skeleton(seed, n_joints=n)
    q = random_q(sk, np.random.default_rng(seed + 1))
    for frame in sk.frame_names:
        Ja = sk.jacobian(q, frame, kind)
        Jn = numeric_jacobian(sk, q, frame, kind, eps=1e-6)
        assert Ja.shape == (3 if kind == "position" else 6, sk.n)
        np.testing.assert_allclose(Ja, Jn, atol=2e-7, rtol=1e-6, err_msg=f"frame {frame}")


def test_columns_zero_for_dofs_that_do_not_move_the_frame() -> None:
    sk = random_skeleton(11, n_joints=7)
    q = random_q(sk, np.random.default_rng(0))
    for frame in sk.frame_names:
        J = sk.jacobian(q, frame, "pose")
        chain = sk.chain((frame,))
        others = np.setdiff1d(np.arange(sk.n), chain.dofs)
        assert np.all(J[:, others] == 0.0)


def test_planar_chain_by_hand() -> None:
    sk = planar_3link()
    q = np.deg2rad([-45, 50, 30])
    J = sk.jacobian(q, "tip", "pose")
    p = sk.fk(q)["tip"][:3, 3]
    pivots = [sk.fk(q)[n][:3, 3] for n in ("j1", "j2", "j3")]
    for i, s in enumerate(pivots):       # z x (p - s) = (-(p - s)_y, (p - s)_x, 0)
        r = p - s
        assert J[:, i] == pytest.approx([-r[1], r[0], 0, 0, 0, 1])


def test_jacobian_errors() -> None:
    sk = panda_arm()
    q = sk.neutral()
    with pytest.raises(UnknownNameError, match="unknown frame 'hnd'.*hand"):
        sk.jacobian(q, "hnd")
    with pytest.raises(UnknownNameError, match="Jacobian kind.*pose, position"):
        sk.jacobian(q, "hand", "orientation")  # type: ignore[arg-type]
    with pytest.raises(KinematicsError, match="shape"):
        sk.jacobian(q[:3], "hand")
    with pytest.raises(KinematicsError, match="NaN or inf for DoF.*joint2"):
        sk.jacobian(np.where(np.arange(7) == 1, np.nan, q), "hand")
