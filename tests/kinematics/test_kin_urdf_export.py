"""URDF export: structure, and FK equality with pinocchio (an independent implementation) on random rigs."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from kin_strategies import random_q, random_skeleton

from puppet.kinematics.examples import planar_3link
from puppet.kinematics.urdf_export import skeleton_to_urdf


def test_structure() -> None:
    sk = random_skeleton(3, n_joints=6, limits=True)
    root = ET.fromstring(skeleton_to_urdf(sk, "bot"))
    assert root.get("name") == "bot"
    joints = root.findall("joint")
    movable = [j for j in joints if j.get("type") != "fixed"]
    assert [j.get("name") for j in movable] == sk.dof_names
    links = {ln.get("name") for ln in root.findall("link")}
    assert set(sk.frame_names) <= links
    for j in joints:
        assert j.find("parent").get("link") in links and j.find("child").get("link") in links


def test_continuous_and_limits() -> None:
    sk = planar_3link()
    root = ET.fromstring(skeleton_to_urdf(sk))
    j1 = next(j for j in root.findall("joint") if j.get("name") == "j1")
    assert j1.get("type") == "revolute"
    assert float(j1.find("limit").get("upper")) == pytest.approx(np.pi)
    sk2 = random_skeleton(8, n_joints=4, types=("revolute",), limits=False)
    assert all(j.get("type") in ("continuous", "fixed") for j in ET.fromstring(skeleton_to_urdf(sk2)).findall("joint"))


@pytest.mark.parametrize("seed", range(8))
def test_fk_matches_pinocchio_on_random_rigs(seed: int) -> None:
    import pinocchio as pin  # the test extra installs it (pin): the reference must not skip silently
    # every joint type except free/planar roots would do; pinocchio gets them as chains of 1-DoF joints
    sk = random_skeleton(seed, n_joints=7, limits=True)
    model = pin.buildModelFromXML(skeleton_to_urdf(sk))
    data = model.createData()
    rng = np.random.default_rng(seed)
    for _ in range(3):
        q = random_q(sk, rng)
        qp = pin.neutral(model)
        for i, name in enumerate(sk.dof_names):      # pinocchio orders its q on its own: map by joint name
            jm = model.joints[model.getJointId(name)]
            if jm.nq == 2:                           # continuous joint: (cos, sin)
                qp[jm.idx_q:jm.idx_q + 2] = [np.cos(q[i]), np.sin(q[i])]
            else:
                qp[jm.idx_q] = q[i]
        pin.framesForwardKinematics(model, data, qp)
        F = sk.fk(q)
        for name in sk.frame_names:
            np.testing.assert_allclose(data.oMf[model.getFrameId(name, pin.BODY)].homogeneous, F[name], atol=1e-10)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_round_trip_through_the_rig_loader(tmp_path, seed: int) -> None:
    from puppet.rig.loader import load_rig

    sk = random_skeleton(seed, n_joints=6, types=("revolute", "prismatic", "fixed", "ball", "universal"))
    path = tmp_path / "export.urdf"
    path.write_text(skeleton_to_urdf(sk, "export"))
    back = load_rig(path).skeleton
    assert sorted(back.dof_names) == sorted(sk.dof_names)
    q = random_q(sk, np.random.default_rng(seed))
    F1 = sk.fk(q)
    F2 = back.fk(np.array([q[sk.index(n)] for n in back.dof_names]))
    for name in sk.frame_names:
        np.testing.assert_allclose(F2[name], F1[name], atol=1e-12)
