"""``puppet setup``: the wizard brings factory-state servos (all ID 1, factory baud) to the rig's IDs and baud,
one at a time, and refuses the wrong model, two servos at once, and an empty line."""
from __future__ import annotations

import json

import pytest

from puppet.cli import main

from sim_driver import check_wizard_setup

from pathlib import Path

RIGS = Path(__file__).resolve().parents[2] / "configs" / "rigs"


# The head (nine Dynamixel servos, each found by a broadcast ping whose window dynamixel_sdk fixes at
# ~1.4 s at 57600 bit/s) goes through these same checks in test_bringup_e2e.py, which sets it up first.
@pytest.mark.parametrize("rig", ["so101_arm"])
def test_wizard_brings_factory_servos_to_rig_ids_and_baud(factory_line, plug_on_prompt, rig, capsys):
    line = factory_line(RIGS / f"{rig}.yaml")
    prompts = plug_on_prompt(line)
    assert all(line.state(s.dof)[0] == 1 for s in line.servos)          # factory: every servo is ID 1
    assert main(["setup", str(RIGS / f"{rig}.yaml"), "--port", line.url]) == 0
    out = capsys.readouterr().out
    check_wizard_setup(line, out, prompts)


def test_wizard_is_resumable_and_only(factory_line, plug_on_prompt, capsys):
    line = factory_line(RIGS / "so101_arm.yaml")
    prompts = plug_on_prompt(line)
    assert main(["setup", str(RIGS / "so101_arm.yaml"), "--port", line.url, "--only", "shoulder_pan",
                 "--only", "shoulder_lift"]) == 0
    assert len(prompts) == 2
    assert line.state("shoulder_lift")[0] == 2 and line.state("elbow_flex")[0] == 1
    # run again on the whole rig with the two finished servos still connected: they are skipped
    prompts.clear()
    line.plug("shoulder_pan")
    line.plug("shoulder_lift")
    rc = main(["setup", str(RIGS / "so101_arm.yaml"), "--port", line.url, "--json"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "shoulder_pan: already set up" in out and "shoulder_lift: already set up" in out
    assert len(prompts) == 4
    report = json.loads(out[out.index("{"):])
    assert [r["dof"] for r in report["servos"] if r.get("skipped")] == ["shoulder_pan", "shoulder_lift"]


def test_wizard_refuses_the_wrong_model(factory_line, monkeypatch, capsys, fs):
    # an XL430 where the head's neck wants an XM430
    sim = fs.SimBus([("XL430-W250", 1)], baud=57600)
    try:
        rc = main(["setup", str(RIGS / "animatronic_head.yaml"), "--port", sim.url, "--only", "neck.pan", "--yes"])
        err = capsys.readouterr().err
        assert rc == 2
        assert "the connected servo is XL430-W250, the rig says XM430-W350" in err
        assert sim.servo(1).read("id") == 1 and sim.servo(1).read("baud_rate") == 1   # nothing written
        assert not [r for r in sim.log_records if r["instruction"] == "write"]
    finally:
        sim.close()


def test_wizard_refuses_two_servos_answering(factory_line, capsys):
    line = factory_line(RIGS / "so101_arm.yaml")
    line.plug("shoulder_pan")
    line.plug("shoulder_lift")           # two factory servos, both ID 1: their replies collide
    rc = main(["setup", str(RIGS / "so101_arm.yaml"), "--port", line.url, "--only", "shoulder_pan", "--yes"])
    err = capsys.readouterr().err
    assert rc == 1
    assert "more than one servo answers as ID 1" in err or "several servos answer" in err
    assert not [r for r in line.sim.log_records if r["instruction"] == "write"]
    assert line.state("shoulder_pan")[0] == 1 and line.state("shoulder_lift")[0] == 1


def test_wizard_two_ids_answering_dynamixel(fs, capsys):
    sim = fs.SimBus([("XM430-W350", 1), ("XM430-W350", 7)], baud=57600)
    try:
        rc = main(["setup", str(RIGS / "animatronic_head.yaml"), "--port", sim.url, "--only", "neck.pan", "--yes"])
        err = capsys.readouterr().err
        assert rc == 1 and "2 servos answer (IDs 1, 7)" in err
    finally:
        sim.close()


def test_wizard_two_feetech_ids_with_different_return_delays(fs, capsys):
    sim = fs.SimBus([("STS3215", 1, {"return_delay_time": 0}), ("STS3215", 5, {"present_position": 900})],
                    baud=1000000)
    try:
        rc = main(["setup", str(RIGS / "so101_arm.yaml"), "--port", sim.url, "--only", "gripper", "--yes"])
        err = capsys.readouterr().err
        assert rc == 1 and "several servos answer at once" in err
        assert not [r for r in sim.log_records if r["instruction"] == "write"]
    finally:
        sim.close()


def test_wizard_two_dynamixels_on_id_1(fs, capsys):
    sim = fs.SimBus([("XM430-W350", 1, {"present_position": 1000}), ("XM430-W350", 1)], baud=57600)
    try:
        rc = main(["setup", str(RIGS / "animatronic_head.yaml"), "--port", sim.url, "--only", "neck.pan", "--yes"])
        err = capsys.readouterr().err
        assert rc == 1 and ("garbled" in err or "more than one servo answers as ID 1" in err)
        assert not [r for r in sim.log_records if r["instruction"] == "write"]
    finally:
        sim.close()


def test_wizard_warns_about_the_supply_voltage(fs, capsys):
    sim = fs.SimBus([("XM430-W350", 1)], baud=57600)
    try:
        sim.inject("voltage", id=1, volts=5.0)            # an XM430 on a 5 V supply
        rc = main(["setup", str(RIGS / "animatronic_head.yaml"), "--port", sim.url, "--only", "neck.pan", "--yes"])
        err = capsys.readouterr().err
        assert rc == 0 and "supply 5.0 V is outside 10-14.8 V for XM430-W350" in err
    finally:
        sim.close()


def test_wizard_no_servo(factory_line, capsys):
    line = factory_line(RIGS / "so101_arm.yaml")          # nothing plugged
    rc = main(["setup", str(RIGS / "so101_arm.yaml"), "--port", line.url, "--only", "gripper", "--yes"])
    err = capsys.readouterr().err
    assert rc == 1 and "no servo answers on" in err and "1000000" in err


def test_wizard_retries_after_an_error_and_quits_at_end_of_input(factory_line, plug_on_prompt, capsys):
    line = factory_line(RIGS / "so101_arm.yaml")
    prompts = plug_on_prompt(line, answers=["", None], keep_plugged=True)
    line.plug("gripper")                  # a second servo already on the line: the first try collides
    rc = main(["setup", str(RIGS / "so101_arm.yaml"), "--port", line.url, "--only", "shoulder_pan"])
    captured = capsys.readouterr()
    assert rc == 1
    assert len(prompts) == 2 and "run it again to resume" in captured.err


def test_wizard_port_errors(capsys):
    assert main(["setup", str(RIGS / "so101_arm.yaml")]) == 2
    assert "setup needs the serial port" in capsys.readouterr().err
    assert main(["setup", str(RIGS / "so101_arm.yaml"), "--port", "x", "--only", "elbow"]) == 2
    assert "no servo-driven DoF 'elbow'" in capsys.readouterr().err
