"""docs/hardware.md is executed: every ```bash block's commands run in a copy of the repo's configs against
``puppet sim RIG --factory --unplugged`` (``/dev/ttyACM0`` -> the SO-101's simulated line, ``/dev/ttyUSB0``
-> the head's), the wizard's and calibrate's prompts answered as a person would (plugging each servo alone,
holding the zero pose, moving the joints): ``sim_driver.run_hardware_doc``, run once per session and shared
with ``test_bringup_e2e_factory_sim.py``. ```bash-root blocks (sudo, udev) are syntax-checked with
``bash -n``; the udev rule is checked for its keys. Needs the factory simulator (skipped without it)."""
from __future__ import annotations

import re
import subprocess

import pytest

from sim_driver import doc_blocks, doc_commands


def test_the_doc_has_the_steps():
    cmds = doc_commands()
    for sub in ("find-port", "setup", "scan", "calibrate", "pose", "run", "servo"):
        assert any(c.startswith(f"puppet {sub}") for c in cmds), sub
    assert all(c.startswith("puppet ") for c in cmds)


def test_root_blocks_are_valid_shell_and_the_udev_rule_is_well_formed():
    for b in doc_blocks("bash-root"):
        assert subprocess.run(["bash", "-n"], input=b, text=True).returncode == 0, b
    rule = next(b for b in doc_blocks("text") if "ACTION==" in b).strip()
    pairs = re.findall(r'(\w+(?:\{\w+\})?)(==|=)"([^"]*)"', rule)
    assert [(k, op) for k, op, _ in pairs] == [("ACTION", "=="), ("SUBSYSTEM", "=="), ("DRIVER", "=="),
                                               ("ATTR{latency_timer}", "=")]
    assert dict((k, v) for k, _, v in pairs)["ATTR{latency_timer}"] == "1"
    assert rule in "".join(doc_blocks("bash-root"))           # the command installs exactly this rule


@pytest.mark.timeout(900)
def test_every_command_runs_on_the_factory_simulator(hardware_doc_run):
    # run_hardware_doc stops at the first command that fails (with its output); here: all of them ran, in order
    assert [s.cmd for s in hardware_doc_run.steps] == doc_commands()
    for s in hardware_doc_run.steps:
        assert s.rc == 0, f"{s.cmd}\n{s.out}\n{s.err}"
    assert all("wrote " in s.out for s in hardware_doc_run.steps if s.cmd.startswith("puppet calibrate"))
