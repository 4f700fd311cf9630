"""Malformed rigs: each gives a RigError naming the file, the key path and the problem."""
from __future__ import annotations

import copy
import subprocess
import sys
import textwrap

import pytest
import yaml

import puppet
from puppet.errors import RigError

BASE = {
    "name": "t",
    "buses": {"main": {"driver": "dynamixel", "protocol": 2, "baud": 1000000}},
    "joints": {
        "base": {"type": "fixed"},
        "a": {"parent": "base", "type": "revolute", "axis": [0, 0, 1], "limits": [-90, 90],
              "servo": {"bus": "main", "id": 1, "model": "XL430-W250"}},
        "b": {"parent": "a", "type": "ball", "offset": [0.1, 0, 0],
              "dofs": [{"name": "x", "axis": [1, 0, 0], "limits": [-45, 45],
                        "servo": {"bus": "main", "id": 2, "model": "XL330-M288"}},
                       {"name": "y", "axis": [0, 1, 0]}, {"name": "z", "axis": [0, 0, 1]}]},
    },
    "effectors": {"tip": {"joint": "b", "offset": [0.05, 0, 0]}},
    "poses": {"rest": {"a": 10}},
}


def write(tmp_path, doc, name="rig.yaml"):
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else yaml.safe_dump(doc, sort_keys=False))
    return p


def mutate(fn):
    doc = copy.deepcopy(BASE)
    fn(doc)
    return doc


def test_base_rig_is_valid(tmp_path):
    rig = puppet.load_rig(write(tmp_path, BASE))
    assert rig.skeleton.dof_names == ["a", "b.x", "b.y", "b.z"]
    assert set(rig.servos) == {"a", "b.x"}


CASES = [
    ("unknown parent", lambda d: d["joints"]["a"].update(parent="bsae"),
     "joints.a.parent: unknown joint 'bsae' (valid choices: base, b)"),
    ("unknown joint type", lambda d: d["joints"]["a"].update(type="hinj"),
     "joints.a.type: unknown value 'hinj' (valid choices: fixed, revolute, prismatic, universal, ball"),
    ("limit min > max", lambda d: d["joints"]["a"].update(limits=[90, -90]),
     "joints.a.limits: min 90 deg > max -90 deg"),
    ("DoF without axis", lambda d: d["joints"]["a"].pop("axis"),
     "joints.a.axis: missing: every rotation DoF needs its axis"),
    ("zero axis", lambda d: d["joints"]["a"].update(axis=[0, 0, 0]),
     "joints.a.axis: axis is the zero vector"),
    ("unknown model", lambda d: d["joints"]["a"]["servo"].update(model="XL430"),
     "joints.a.servo.model: unknown value 'XL430' (valid choices: XL330-M288, XL430-W250"),
    ("duplicate servo id", lambda d: d["joints"]["b"]["dofs"][0]["servo"].update(id=1),
     "joints.b.dofs[0].servo.id: servo ID 1 on bus 'main' is already used by DoF 'a'"),
    ("limit outside servo range", lambda d: d["joints"]["a"].update(limits=[-90, 200]),
     "joints.a.limits: max 200 deg maps to tick"),
    ("non-unit quaternion", lambda d: d["joints"]["b"].update(orientation={"quaternion": [1, 1, 0, 0]}),
     "joints.b.orientation.quaternion: not a unit quaternion [w, x, y, z] (norm 1.41421)"),
    ("zero quaternion", lambda d: d["joints"]["b"].update(orientation={"quaternion": [0, 0, 0, 0]}),
     "joints.b.orientation.quaternion: zero quaternion"),
    ("unknown bus", lambda d: d["joints"]["a"]["servo"].update(bus="bus2"),
     "joints.a.servo.bus: unknown value 'bus2' (valid choices: main)"),
    ("bad direction", lambda d: d["joints"]["a"]["servo"].update(direction=2),
     "joints.a.servo.direction: must be +1 or -1, got 2 (valid choices: 1, -1)"),
    ("unknown key", lambda d: d["joints"]["a"].update(axsi=[0, 0, 1]),
     "joints.a.axsi: unknown key (valid choices: parent, type, offset"),
    ("two roots", lambda d: d["joints"]["a"].pop("parent"),
     "joints: exactly one root joint (without parent) allowed, found 2: ['base', 'a']"),
    ("cycle", lambda d: (d["joints"]["base"].update(parent="b")),
     "cycle in the joint tree"),
    ("effector on unknown joint", lambda d: d["effectors"]["tip"].update(joint="c"),
     "effectors.tip.joint: unknown value 'c' (valid choices: base, a, b)"),
    ("pose names unknown DoF", lambda d: d["poses"]["rest"].update(elbow=3),
     "poses.rest.elbow: unknown key (valid choices: a, b.x, b.y, b.z)"),
    ("pose outside limits", lambda d: d["poses"]["rest"].update(a=100),
     "poses.rest.a: 100 deg is outside the limits -90..90 deg"),
    ("unknown rest pose", lambda d: d.update(ik={"rest_pose": "sit"}),
     "ik.rest_pose: unknown pose 'sit' (valid choices: rest)"),
    ("model of the wrong family", lambda d: d["joints"]["a"]["servo"].update(model="STS3215"),
     "joints.a.servo.model: STS3215 is a feetech servo but bus 'main' uses the dynamixel driver"),
    ("protocol mismatch", lambda d: d["joints"]["a"]["servo"].update(model="AX-12A"),
     "joints.a.servo.model: AX-12A speaks protocol 1, bus 'main' is protocol 2"),
    ("wrong DoF count", lambda d: d["joints"]["b"]["dofs"].pop(),
     "joints.b.dofs: a ball joint has 3 DoF(s), 2 listed"),
    ("universal without dofs", lambda d: d["joints"]["b"].update(type="universal") or d["joints"]["b"].pop("dofs"),
     "joints.b.dofs: a universal joint needs its 2 DoFs listed"),
    ("bad baud", lambda d: d["buses"]["main"].update(baud=4500000),
     "buses.main.baud: 4500000 is not a baud rate the dynamixel SDK accepts"),
    ("unknown driver", lambda d: d["buses"]["main"].update(driver="herkulex"),
     "buses.main.driver: unknown value 'herkulex' (valid choices: dynamixel, feetech)"),
    ("offset not a 3-vector", lambda d: d["joints"]["b"].update(offset=[0.1, 0]),
     "joints.b.offset: expected a list of 3 numbers, got a list of 2"),
    ("non-rotation matrix", lambda d: d["joints"]["b"].update(orientation={"matrix": [[2, 0, 0, 0], [0, 1, 0, 0],
                                                                                    [0, 0, 1, 0], [0, 0, 0, 1]]}),
     "joints.b.orientation.matrix: the upper-left 3x3 block is not a rotation"),
    ("effector named like a joint", lambda d: d["effectors"].update(a={"joint": "b"}),
     "effectors.a: name 'a' is already a joint"),
    ("exit pose unknown", lambda d: d.update(safety={"on_exit": {"pose": "sleep"}}),
     "safety.on_exit.pose: unknown value 'sleep' (valid choices: rest)"),
    ("id out of range", lambda d: d["joints"]["a"]["servo"].update(id=253),
     "joints.a.servo.id: must be in 0..252, got 253"),
    ("zero rig-wide speed limit", lambda d: d.update(safety={"max_velocity": 0}),
     "safety.max_velocity: must be > 0"),
    ("negative per-joint acceleration", lambda d: d["joints"]["a"].update(max_acceleration=-1),
     "joints.a.max_acceleration: must be > 0"),
]


@pytest.mark.parametrize("fn,expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_malformed(tmp_path, fn, expected):
    path = write(tmp_path, mutate(fn))
    with pytest.raises(RigError) as info:
        puppet.load_rig(path)
    msg = str(info.value)
    assert msg.startswith(str(path)), msg
    assert expected in msg, msg


def test_duplicate_joint_name_is_caught_with_line(tmp_path):
    text = textwrap.dedent("""\
        joints:
          base: {type: fixed}
          a: {parent: base, type: revolute, axis: [0, 0, 1]}
          a: {parent: base, type: revolute, axis: [0, 1, 0]}
        """)
    path = write(tmp_path, text)
    with pytest.raises(RigError) as info:
        puppet.load_rig(path)
    assert str(info.value) == f"{path}:4: a: duplicate key (first defined on line 3)"


def test_yaml_syntax_error_names_line(tmp_path):
    path = write(tmp_path, "joints:\n  base: {type: fixed\n")
    with pytest.raises(RigError, match=r"rig.yaml:\d+: YAML syntax error"):
        puppet.load_rig(path)


def test_unknown_suffix_lists_choices(tmp_path):
    path = write(tmp_path, BASE, name="rig.json")
    with pytest.raises(RigError, match=r"unknown rig file type '.json' \(valid choices: .yaml, .yml, .urdf\)"):
        puppet.load_rig(path)


def test_cli_prints_error_without_traceback_and_exits_2(tmp_path):
    path = write(tmp_path, mutate(lambda d: d["joints"]["a"].update(parent="nope")))
    proc = subprocess.run([sys.executable, "-m", "puppet", "check", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip() == f"error: {path}:11: joints.a.parent: unknown joint 'nope' (valid choices: base, b)"


def test_mixed_feetech_byte_orders_rejected(tmp_path):
    doc = {"buses": {"f": {"driver": "feetech"}},
           "joints": {"base": {"type": "fixed"},
                      "a": {"parent": "base", "type": "revolute", "axis": [0, 0, 1], "limits": [-90, 90],
                            "servo": {"bus": "f", "id": 1, "model": "STS3215"}},
                      "b": {"parent": "a", "type": "revolute", "axis": [0, 0, 1], "limits": [-90, 90],
                            "servo": {"bus": "f", "id": 2, "model": "SCS0009"}}}}
    with pytest.raises(RigError, match="buses.f: mixes servo protocols"):
        puppet.load_rig(write(tmp_path, doc))


def test_calibration_file_beside_the_rig_overrides_zero_and_direction(tmp_path):
    path = write(tmp_path, BASE)
    (tmp_path / "rig.calibration.yaml").write_text("calibration:\n  a: {zero: 2100, direction: -1}\n")
    rig = puppet.load_rig(path)
    m = rig.servos["a"].mapping
    assert (m.zero, m.direction) == (2100, -1)
    assert puppet.load_rig(path, calibration=False).servos["a"].mapping.zero == 2048
    (tmp_path / "rig.calibration.yaml").write_text("calibration:\n  b.y: {zero: 2100}\n")
    with pytest.raises(RigError, match=r"rig.calibration.yaml: calibration.b.y: not a servo-driven DoF of the rig "
                                       r"\(valid choices: a, b.x\)"):
        puppet.load_rig(path)


def test_direction_written_as_a_float_is_stored_as_an_int_and_booleans_are_rejected(tmp_path):
    path = write(tmp_path, mutate(lambda d: d["joints"]["a"]["servo"].update(direction=-1.0)))
    direction = puppet.load_rig(path).servos["a"].mapping.direction
    assert direction == -1 and type(direction) is int
    proc = subprocess.run([sys.executable, "-m", "puppet", "check", str(path)], capture_output=True, text=True)
    assert proc.returncode == 0 and "dir -1" in proc.stdout, proc.stderr
    (tmp_path / "rig.calibration.yaml").write_text("calibration:\n  a: {direction: true}\n")
    with pytest.raises(RigError, match=r"calibration.a.direction: must be \+1 or -1, got True"):
        puppet.load_rig(path)
