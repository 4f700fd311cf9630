"""Issue 10's "done when" end to end, every part a separate process as a user runs it: the commands of
docs/hardware.md (sections 3 and 4) take a factory-state SO-101 and the Dynamixel head from the box to a
running script over a pty — ``puppet sim RIG --factory --unplugged`` (servos plugged in one at a time through
its stdin), ``puppet setup`` answered through stdin, ``puppet scan``, ``puppet calibrate`` scripted through
stdin (the shafts moved with the simulator's ``move`` command while it waits), ``puppet pose``, then
``puppet run``. The commands run once per session (``hardware_doc_run``, shared with
``test_bringup_hardware_doc.py``, which checks that every command of the doc succeeds); this file checks what
each step must have done. Needs the factory simulator (skipped without it)."""
from __future__ import annotations

import re

import pytest
import yaml

from sim_driver import RANGE_TICKS

pytestmark = pytest.mark.timeout(900)      # the first test to ask for the shared run waits for all of it

RIGS = {"so101_arm": ("/dev/ttyACM0", "so101_pick"), "animatronic_head": ("/dev/ttyUSB0", "look_around")}


@pytest.mark.parametrize("rig_name", list(RIGS))
def test_factory_box_to_running_script_over_a_pty(hardware_doc_run, rig_name):
    import puppet
    run = hardware_doc_run
    port, script = RIGS[rig_name]
    rig_path = run.root / "configs" / "rigs" / f"{rig_name}.yaml"
    rig = puppet.load_rig(rig_path, calibration=False)
    dofs = list(rig.servos)

    # --- setup: one prompt per DoF, each servo found at the factory ID and baud, all set up
    setup = run.step(f"puppet setup configs/rigs/{rig_name}.yaml")
    assert setup.rc == 0, setup.out + setup.err
    assert f"setup: {len(dofs)} set up, 0 skipped, 0 failed" in setup.out
    assert setup.out.count("verified") >= len(dofs)

    # --- every servo answers at the rig's ID and baud (the scan's table: protocol, baud, id, model, ...)
    scan = run.step(f"puppet scan --port {port}")
    assert scan.rc == 0, scan.out + scan.err
    spec = next(iter(rig.buses.values()))
    rows = [ln.split() for ln in scan.out.splitlines() if re.match(r"\S+\s+\d+\s+\d+\s", ln)]
    assert sorted((int(r[2]), r[3]) for r in rows) == sorted((s.id, s.model.name) for s in rig.servos.values())
    assert {int(r[1]) for r in rows} == {spec.baud}

    # --- calibrate: the zero pose is 2048 everywhere, no offset needed, the range of motion recorded
    cal = run.step(f"puppet calibrate configs/rigs/{rig_name}.yaml")
    assert cal.rc == 0 and "wrote " in cal.out, cal.out + cal.err
    text = rig_path.with_name(f"{rig_name}.calibration.yaml").read_text()
    doc = yaml.safe_load(text)
    assert {d: e["zero"] for d, e in doc["calibration"].items()} == {d: 2048 for d in dofs}
    assert all(e["registers"] == {"homing_offset": 0} for e in doc["calibration"].values())
    lo, hi = min(RANGE_TICKS), max(RANGE_TICKS)
    for d in dofs:
        assert f"#   {d}: ticks {lo}..{hi}, " in text, d

    # --- a pose and a script run on the brought-up rig
    for prefix in (f"puppet pose configs/rigs/{rig_name}.yaml", f"puppet run configs/scripts/{script}.yaml"):
        step = run.step(prefix)
        assert step.rc == 0, step.cmd + step.out + step.err
