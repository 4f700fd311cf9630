"""Issue 10's "done when", on the in-process factory line: the wizard brings a factory-state SO-101 and a
factory-state Dynamixel head to their rigs' IDs and bauds (every check of the wizard's own test in
``test_bringup_setup.py``: one prompt per DoF, each servo found at ID 1 and the factory baud, the summary,
a scan of the chain), then ``puppet calibrate`` (answers scripted, the simulated shafts moved while it
waits) and ``puppet run`` work on them."""
from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import yaml

from puppet.cli import main

from sim_driver import check_wizard_setup

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.timeout(120)


@pytest.mark.parametrize("rig_name,script", [("so101_arm", "so101_pick"), ("animatronic_head", "look_around")])
def test_factory_box_to_running_script(factory_line, plug_on_prompt, rig_copy, monkeypatch, capsys, tmp_path,
                                       rig_name, script):
    rig = rig_copy(rig_name)
    line = factory_line(rig)
    prompts = plug_on_prompt(line)
    assert all(line.state(s.dof)[0] == 1 for s in line.servos)          # factory: every servo is ID 1
    assert main(["setup", str(rig), "--port", line.url]) == 0
    out = capsys.readouterr().out
    check_wizard_setup(line, out, prompts)

    def move_joints():
        for srv in line.sim.servos:
            srv.push(+150)
        time.sleep(0.3)
        for srv in line.sim.servos:
            srv.push(-300)
        time.sleep(0.3)
        for srv in line.sim.servos:
            srv.push(+150)
        return ""
    answers = ["", "", move_joints, "y", "y", "y"]
    monkeypatch.setattr("builtins.input", lambda prompt="": (lambda a: a() if callable(a) else a)(
        answers.pop(0) if answers else ""))
    rc = main(["calibrate", str(rig), "--port", line.url, "--direction", "keep", "--no-picture"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    cal = yaml.safe_load(rig.with_name(f"{rig_name}.calibration.yaml").read_text())
    assert set(cal["calibration"]) == {s.dof for s in line.servos}
    assert all("homing_offset" in e["registers"] for e in cal["calibration"].values())
    text = rig.with_name(f"{rig_name}.calibration.yaml").read_text()
    assert all(f"#   {s.dof}: ticks " in text for s in line.servos)         # the range of motion, as comments

    # the script runs on the real-port path (sim:// URL) with the calibrated rig
    script_path = tmp_path / f"{script}.yaml"
    doc = yaml.safe_load((ROOT / "configs" / "scripts" / f"{script}.yaml").read_text())
    doc["rig"] = str(rig)
    script_path.write_text(yaml.safe_dump(doc))
    stats = tmp_path / "stats.json"
    rc = main(["run", str(script_path), "--port", line.url, "--quiet", "--no-plot", "--stats", str(stats)])
    out = capsys.readouterr()
    assert rc == 0, out.err
    run = json.loads(stats.read_text())
    assert run["frames"] > 100
    goals = [r for r in line.sim.log_records if r["instruction"] == "sync_write" and r["register"] == "goal_position"]
    assert goals and all(sorted(map(int, g["values"])) == sorted(s.id for s in line.servos) for g in goals[-5:])
