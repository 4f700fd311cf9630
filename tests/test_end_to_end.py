"""The whole hardware path, end to end: `puppet sim` serves a rig's bus on a pty in its own process (as a
USB adapter would appear), and `puppet run` drives a script through it by device path."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

import puppet
from puppet.safety import limits_from_rig

SHIPPED = Path(__file__).parents[1] / "configs" / "rigs" / "seed_planar.yaml"


@pytest.mark.timeout(60)
def test_run_a_script_over_a_pty_served_by_puppet_sim(tmp_path):
    # the shipped rig, with a patient timeout: the simulator is another process on a loaded 2-core machine
    doc = yaml.safe_load(SHIPPED.read_text())
    doc["buses"]["main"].update(timeout_ms=200, retries=3)
    RIG = tmp_path / "seed_planar.yaml"
    RIG.write_text(yaml.safe_dump(doc, sort_keys=False))
    script = tmp_path / "swing.yaml"
    script.write_text(textwrap.dedent(f"""\
        name: swing
        rig: {RIG}
        rate: 50
        steps:
          - {{joints: {{j1: 40, j2: -200, j3: 30}}, duration: 0.6}}   # j2 beyond its limit: clamped
          - {{pose: rest, duration: 0.6}}
        """))
    log = tmp_path / "traffic.jsonl"
    sim = subprocess.Popen([sys.executable, "-m", "puppet", "sim", str(RIG), "--timing", "realistic",
                            "--log", str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = sim.stdout.readline()
        assert line.startswith("port: /dev/pts/"), line + sim.stderr.read() if sim.poll() is not None else line
        port = line.split(": ", 1)[1].strip()
        stats = tmp_path / "stats.json"
        run = subprocess.run([sys.executable, "-m", "puppet", "run", str(script), "--port", port, "--no-plot",
                              "--quiet", "--stats", str(stats)], capture_output=True, text=True, timeout=45)
        assert run.returncode == 0, run.stderr
        report = json.loads(stats.read_text())
        assert report["frames"] > 50 and report["clamped"].get("j2", 0) > 0
    finally:
        sim.send_signal(signal.SIGINT)
        assert sim.wait(timeout=10) == 0
    # every goal that reached the wire was inside the limits, and the exit sequence turned torque off
    rig = puppet.load_rig(RIG)
    limits = {s.id: limits_from_rig(rig)[s.dof] for s in rig.servos.values()}
    records = [json.loads(x) for x in log.read_text().splitlines()]
    goals = [(int(i), v) for r in records if r["instruction"] == "sync_write" and r["register"] == "goal_position"
             for i, v in r["values"].items()]
    assert len(goals) > 3 * 50
    assert all(limits[i].tick_lo <= v <= limits[i].tick_hi for i, v in goals)
    torque = [r for r in records if r["register"] == "torque_enable" and r["instruction"] in ("write", "sync_write")]
    assert torque and all(v == 0 for v in torque[-1]["values"].values())
