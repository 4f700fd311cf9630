"""URDF loading (against its hand-written YAML translation) and the shipped rigs."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import puppet
from puppet.errors import RigError

DATA = Path(__file__).parent / "data"
RIGS = sorted((Path(__file__).parents[2] / "configs" / "rigs").glob("*.yaml"))


def test_urdf_matches_its_yaml_translation():
    urdf = puppet.load_rig(DATA / "arm.urdf")
    yml = puppet.load_rig(DATA / "arm.yaml")
    assert urdf.skeleton.dof_names == yml.skeleton.dof_names == ["pan", "lift", "roll", "slide"]
    np.testing.assert_allclose(urdf.skeleton.lower, yml.skeleton.lower, atol=1e-12)
    np.testing.assert_allclose(urdf.skeleton.upper, yml.skeleton.upper, atol=1e-12)
    assert sorted(urdf.skeleton.frame_names) == sorted(yml.skeleton.frame_names)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform([-2, -1.5, -3, 0], [2, 1.5, 3, 0.1])
        fu, fy = urdf.skeleton.fk(q), yml.skeleton.fk(q)
        for name in fu:
            np.testing.assert_allclose(fu[name], fy[name], atol=1e-12, err_msg=name)
    assert urdf.safety.max_velocity["slide"] == pytest.approx(0.2)


def test_urdf_fk_hand_computed():
    rig = puppet.load_rig(DATA / "arm.urdf")
    # at q = 0 the pan joint sits at its origin; link1 frame is 0.1 above the base
    T = rig.skeleton.fk(np.zeros(4))
    np.testing.assert_allclose(T["link1"][:3, 3], [0, 0, 0.1])
    # pan by +90 deg about z moves the lift joint's (0.02, 0, 0.05) offset, already yawed 0.3 rad
    T = rig.skeleton.fk(np.array([np.pi / 2, 0, 0, 0]))
    a = 0.3 + np.pi / 2
    np.testing.assert_allclose(T["lift"][:3, 3], [0.02 * np.cos(a), 0.02 * np.sin(a), 0.15], atol=1e-12)


def test_urdf_errors(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="r"><link name="a"/><link name="b"/>'
                   '<joint name="j" type="screw"><parent link="a"/><child link="b"/></joint></robot>')
    with pytest.raises(RigError, match=r"joint\[j\].type: unsupported joint type 'screw' \(valid choices: "
                                       r"revolute, continuous, prismatic, fixed, floating\)"):
        puppet.load_rig(bad)
    bad.write_text('<robot name="r"><link name="a"/>'
                   '<joint name="j" type="fixed"><parent link="a"/><child link="c"/></joint></robot>')
    with pytest.raises(RigError, match=r"joint\[j\].child: unknown link 'c' \(valid choices: a\)"):
        puppet.load_rig(bad)
    bad.write_text("<robot")
    with pytest.raises(RigError, match="XML error"):
        puppet.load_rig(bad)


@pytest.mark.parametrize("joints,match", [
    ('<joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="x" upper="1"/></joint>',
     r"joint\[j\].limit.lower: expected a number, got 'x'"),
    ('<joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="0" upper="nan"/></joint>',
     r"joint\[j\].limit.upper: expected a finite number, got 'nan'"),
    ('<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<limit lower="0" upper="1" velocity="fast"/></joint>', r"joint\[j\].limit.velocity: expected a number"),
    ('<joint type="fixed"><parent link="a"/><child link="b"/></joint>', r"joint: a <joint> needs a name"),
    ('<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>'
     '<joint name="j" type="fixed"><parent link="b"/><child link="c"/></joint>', r"joint\[j\]: duplicate joint name"),
])
def test_urdf_bad_values_name_the_file_and_key(tmp_path, joints, match):
    bad = tmp_path / "bad.urdf"
    bad.write_text(f'<robot name="r"><link name="a"/><link name="b"/><link name="c"/>{joints}</robot>')
    with pytest.raises(RigError, match=f"bad.urdf: {match}"):
        puppet.load_rig(bad)


@pytest.mark.parametrize("path", RIGS, ids=[p.stem for p in RIGS])
def test_shipped_rig_loads_and_checks(path):
    rig = puppet.load_rig(path)
    sk = rig.skeleton
    assert np.all(sk.lower <= sk.upper)
    for name in rig.poses:
        q = rig.pose(name)
        assert np.all(q >= sk.lower - 1e-12) and np.all(q <= sk.upper + 1e-12)
    for s in rig.servos.values():  # every limit is reachable by its servo, so ticks stay in range
        for v in rig.dof_limits(s.dof):               # a mimic (follower) DoF's servo too
            assert s.model.position[0] <= s.mapping.to_ticks(v) <= s.model.position[1]
    proc = subprocess.run([sys.executable, "-m", "puppet", "check", str(path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert f"rig {rig.name!r}" in proc.stdout


def test_marionette_meets_the_brief():
    rig = puppet.load_rig(RIGS[[p.stem for p in RIGS].index("marionette")])
    assert len(rig.servos) >= 20
    assert len(rig.skeleton.effectors) >= 4
    assert len({s.model.name for s in rig.servos.values()}) >= 2 and len(rig.buses) == 1
    assert rig.skeleton.dofs[rig.skeleton.index("neck.yaw")].kind == "rotation"


def test_seed_planar_fk_and_cli_json():
    path = RIGS[[p.stem for p in RIGS].index("seed_planar")]
    proc = subprocess.run([sys.executable, "-m", "puppet", "fk", str(path), "--q", "j1=-45", "--q", "j2=50",
                           "--q", "j3=30", "--json"], capture_output=True, text=True, check=True)
    out = json.loads(proc.stdout)
    np.testing.assert_allclose(out["frames"]["tip"]["position"][:2], [9.1586, 3.9602], atol=1e-4)
    assert out["q"] == {"j1": pytest.approx(-45), "j2": pytest.approx(50), "j3": pytest.approx(30)}
    assert out["frames"]["tip"]["rpy_deg"][2] == pytest.approx(35)

    proc = subprocess.run([sys.executable, "-m", "puppet", "ik", str(path), "--target", "tip=9.1586,3.9602,0",
                           "--json"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["converged"] is True and out["position_error"] < 1e-4
    rig = puppet.load_rig(path)
    q = np.radians([out["q"][n] for n in rig.skeleton.dof_names])
    np.testing.assert_allclose(rig.skeleton.fk(q)["tip"][:2, 3], [9.1586, 3.9602], atol=1e-4)


def test_cli_ik_unreachable_exits_1_with_closest_solution():
    path = RIGS[[p.stem for p in RIGS].index("seed_planar")]
    proc = subprocess.run([sys.executable, "-m", "puppet", "ik", str(path), "--target", "tip=50,0,0", "--json"],
                          capture_output=True, text=True)
    assert proc.returncode == 1
    out = json.loads(proc.stdout)
    assert out["converged"] is False and out["position_error"] > 30


def test_cli_bad_target_is_a_clean_error():
    path = RIGS[[p.stem for p in RIGS].index("seed_planar")]
    proc = subprocess.run([sys.executable, "-m", "puppet", "ik", str(path), "--target", "tip=1,2"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "expected 3 numbers (x,y,z) or 7 (x,y,z,qw,qx,qy,qz), got 2" in proc.stderr


def test_yaml_rig_on_a_urdf_skeleton_adds_servos_and_limits():
    rig = puppet.load_rig(DATA / "arm_servos.yaml")
    base = puppet.load_rig(DATA / "arm.urdf")
    assert rig.skeleton.dof_names == base.skeleton.dof_names
    assert set(rig.servos) == {"pan", "lift", "roll"} and rig.servos["lift"].mapping.direction == -1
    i = rig.skeleton.index("roll")
    assert rig.skeleton.lower[i] == pytest.approx(np.radians(-150))
    assert rig.rest_pose == "rest" and rig.pose("rest")[rig.skeleton.index("lift")] == pytest.approx(np.radians(20))
    q = np.array([0.3, -0.2, 0.5, 0.05])
    np.testing.assert_allclose(rig.skeleton.fk(q)["tool"], base.skeleton.fk(q)["tool"], atol=1e-12)
    assert "pointer" in rig.skeleton.fk(q)


def test_yaml_rig_on_a_urdf_errors(tmp_path):
    (tmp_path / "arm.urdf").write_text((DATA / "arm.urdf").read_text())
    rig = tmp_path / "r.yaml"
    rig.write_text("urdf: arm.urdf\nbuses: {main: {driver: dynamixel}}\nservos:\n  pann: {bus: main, id: 1, "
                   "model: XL430-W250}\n")
    with pytest.raises(RigError, match=r"r.yaml:4: servos.pann: unknown key \(valid choices: pan, lift, roll, "
                                       r"slide\)"):
        puppet.load_rig(rig)
    rig.write_text("urdf: arm.urdf\nbuses: {main: {driver: dynamixel}}\nservos:\n  pan: {bus: main, id: 1, "
                   "model: XL430-W250}\nlimits: {pan: [-190, 0]}\n")
    with pytest.raises(RigError, match=r"limits.pan: min -190 deg maps to tick"):
        puppet.load_rig(rig)
    rig.write_text("urdf: nothere.urdf\n")
    with pytest.raises(RigError, match=r"r.yaml:1: urdf: no such file"):
        puppet.load_rig(rig)


def test_a_yaml_rig_over_a_urdf_keeps_its_mimic_joints(tmp_path):
    (tmp_path / "grip.urdf").write_text("""<robot name="grip">
      <link name="base"/><link name="a"/><link name="b"/>
      <joint name="finger_a" type="prismatic"><parent link="base"/><child link="a"/>
        <axis xyz="1 0 0"/><limit lower="0" upper="0.04" effort="1" velocity="1"/></joint>
      <joint name="finger_b" type="prismatic"><parent link="base"/><child link="b"/>
        <axis xyz="1 0 0"/><limit lower="-0.04" upper="0" effort="1" velocity="1"/>
        <mimic joint="finger_a" multiplier="-1" offset="0"/></joint>
    </robot>""")
    (tmp_path / "grip.yaml").write_text("name: grip\nurdf: grip.urdf\n"
                                        "buses: {main: {driver: dynamixel, protocol: 2, baud: 1000000}}\n"
                                        "servos: {finger_a: {bus: main, id: 1, model: XL430-W250, "
                                        "ratio: 100, zero: 500}}\n")
    rig = puppet.load_rig(tmp_path / "grip.yaml")
    assert rig.skeleton.dof_names == ["finger_a"]                 # the follower is not a DoF of q
    full = rig.skeleton.expand(np.array([0.03]))
    assert list(full) == pytest.approx([0.03, -0.03])
