"""docs/hardware.md is executed: every ```bash block's commands run in a copy of the repo's configs against
``puppet sim RIG --factory --unplugged`` (``/dev/ttyACM0`` -> the SO-101's simulated line, ``/dev/ttyUSB0``
-> the head's), the wizard's and calibrate's prompts answered as a person would (plugging each servo alone,
holding the zero pose, moving the joints). ```bash-root blocks (sudo, udev) are syntax-checked with
``bash -n``; the udev rule is checked for its keys. Needs the factory simulator (skipped without it)."""
from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
import time

import pytest

from sim_driver import ROOT, FactorySim, Proc, factory_sim_available, patient_buses

DOC = ROOT / "docs" / "hardware.md"
PORTS = {"/dev/ttyACM0": "so101_arm", "/dev/ttyUSB0": "animatronic_head"}


def blocks(kind: str) -> list[str]:
    return re.findall(rf"```{re.escape(kind)}\n(.*?)```", DOC.read_text(), flags=re.S)


def commands() -> list[str]:
    return [ln.strip() for b in blocks("bash") for ln in b.splitlines() if ln.strip()]


def test_the_doc_has_the_steps():
    cmds = commands()
    for sub in ("find-port", "setup", "scan", "calibrate", "pose", "run", "servo"):
        assert any(c.startswith(f"puppet {sub}") for c in cmds), sub
    assert all(c.startswith("puppet ") for c in cmds)


def test_root_blocks_are_valid_shell_and_the_udev_rule_is_well_formed():
    for b in blocks("bash-root"):
        assert subprocess.run(["bash", "-n"], input=b, text=True).returncode == 0, b
    rule = next(b for b in blocks("text") if "ACTION==" in b).strip()
    pairs = re.findall(r'(\w+(?:\{\w+\})?)(==|=)"([^"]*)"', rule)
    assert [(k, op) for k, op, _ in pairs] == [("ACTION", "=="), ("SUBSYSTEM", "=="), ("DRIVER", "=="),
                                               ("ATTR{latency_timer}", "=")]
    assert dict((k, v) for k, _, v in pairs)["ATTR{latency_timer}"] == "1"
    assert rule in "".join(blocks("bash-root"))           # the command installs exactly this rule


@pytest.mark.timeout(900)
@pytest.mark.skipif(not factory_sim_available(), reason="needs puppet sim --factory (sim branch)")
def test_every_command_runs_on_the_factory_simulator(tmp_path):
    import puppet
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    for rig in set(PORTS.values()):
        patient_buses(tmp_path / "configs" / "rigs" / f"{rig}.yaml")
    sims = {dev: FactorySim(tmp_path / "configs" / "rigs" / f"{rig}.yaml") for dev, rig in PORTS.items()}
    try:
        for cmd in commands():
            dev = next((d for d in PORTS if d in cmd), None)
            argv = [sys.executable, "-m"] + shlex.split(cmd.replace(dev, sims[dev].port) if dev else cmd)
            sub = argv[3]
            proc = Proc(argv, cwd=tmp_path)
            try:
                if sub == "setup":
                    sim = sims[dev]
                    rig = puppet.load_rig(tmp_path / argv[4], calibration=False)
                    previous = None
                    for dof in rig.servos:
                        proc.expect(f"connect only the servo for {dof} ")
                        proc.expect("(s: skip, q: quit) ")
                        if previous:
                            sim.command(f"unplug {previous}")
                        sim.command(f"plug {dof}")
                        proc.send("")
                        proc.expect("verified")
                        previous = dof
                elif sub == "calibrate":
                    sim = sims[dev]
                    rig = puppet.load_rig(tmp_path / argv[4], calibration=False)
                    proc.expect("press Enter to switch torque off")
                    proc.send("")
                    proc.expect("press Enter when ready ")
                    for dof in rig.servos:
                        sim.command(f"move {dof} 2048")
                    proc.send("")
                    proc.expect("press Enter when every joint has been through its travel ")
                    for ticks in (2248, 1848, 2048):
                        for dof in rig.servos:
                            sim.command(f"move {dof} {ticks}")
                        time.sleep(0.5)
                    proc.send("")
                rc, out, err = proc.wait(timeout=300)
            finally:
                proc.stop()
            assert rc == 0, f"{cmd}\n{out}\n{err}"
            if sub == "setup":                      # "now connect all servos in a chain"
                for dof in puppet.load_rig(tmp_path / argv[4], calibration=False).servos:
                    sims[dev].command(f"plug {dof}")
                time.sleep(1.0)
            if sub == "calibrate":
                assert "wrote " in out
    finally:
        for s in sims.values():
            s.stop()
