"""Issue 10's "done when" end to end, every part a separate process as a user runs it: ``puppet sim RIG
--factory --unplugged`` (servos plugged in one at a time through its stdin), ``puppet setup`` answered
through stdin, ``puppet calibrate`` scripted through stdin (the shafts moved with the simulator's ``move``
command while it waits), then ``puppet run``. Needs the factory simulator (skipped without it)."""
from __future__ import annotations

import sys
import time

import pytest
import yaml

from sim_driver import ROOT, FactorySim, Proc, factory_sim_available, patient_buses

pytestmark = [pytest.mark.timeout(300),
              pytest.mark.skipif(not factory_sim_available(), reason="needs puppet sim --factory (sim branch)")]


@pytest.mark.parametrize("rig_name,script", [("so101_arm", "so101_pick"), ("animatronic_head", "look_around")])
def test_factory_box_to_running_script_over_a_pty(tmp_path, rig_name, script):
    import puppet
    rig = tmp_path / f"{rig_name}.yaml"
    rig.write_text((ROOT / "configs" / "rigs" / f"{rig_name}.yaml").read_text())
    patient_buses(rig)
    loaded = puppet.load_rig(rig, calibration=False)
    dofs = list(loaded.servos)
    sim = FactorySim(rig)
    try:
        # --- setup: plug each servo alone when the wizard asks for it
        setup = Proc([sys.executable, "-m", "puppet", "setup", str(rig), "--port", sim.port])
        try:
            previous = None
            for dof in dofs:
                setup.expect(f"connect only the servo for {dof} ")
                setup.expect("(s: skip, q: quit) ")
                if previous:
                    sim.command(f"unplug {previous}")
                sim.command(f"plug {dof}")
                setup.send("")
                setup.expect("verified")
                previous = dof
            rc, out, err = setup.wait()
        finally:
            setup.stop()
        assert rc == 0, out + err
        assert f"setup: {len(dofs)} set up, 0 skipped, 0 failed" in out
        for dof in dofs:
            sim.command(f"plug {dof}")
        time.sleep(1.0)                                  # boot
        # --- every servo answers at the rig's ID and baud
        from puppet.bus.ops import scan_port
        spec = next(iter(loaded.buses.values()))
        found = scan_port(sim.port, [spec.protocol], [spec.baud], timeout=0.05)
        assert sorted(r.id for r in found) == sorted(s.id for s in loaded.servos.values())

        # --- calibrate, answered through stdin; the "hand" is the simulator's move command
        cal = Proc([sys.executable, "-m", "puppet", "calibrate", str(rig), "--port", sim.port, "--direction",
                    "keep", "--no-picture"])
        try:
            cal.expect("press Enter to switch torque off")
            cal.send("")
            cal.expect("press Enter when ready ")
            for dof in dofs:                              # the person puts the puppet in its zero pose
                sim.command(f"move {dof} 2048")
            cal.send("")
            cal.expect("press Enter when every joint has been through its travel ")
            for ticks in (2348, 1748, 2048):
                for dof in dofs:
                    sim.command(f"move {dof} {ticks}")
                time.sleep(0.6)
            cal.send("")
            rc, out, err = cal.wait()
        finally:
            cal.stop()
        assert rc == 0, out + err
        doc = yaml.safe_load(rig.with_name(f"{rig_name}.calibration.yaml").read_text())
        assert {d: e["zero"] for d, e in doc["calibration"].items()} == {d: 2048 for d in dofs}
        assert all(e["registers"] == {"homing_offset": 0} for e in doc["calibration"].values())
        text = rig.with_name(f"{rig_name}.calibration.yaml").read_text()
        for d in dofs:
            assert f"#   {d}: ticks 1748..2348, " in text, d

        # --- run a script on the brought-up rig
        script_doc = yaml.safe_load((ROOT / "configs" / "scripts" / f"{script}.yaml").read_text())
        script_doc["rig"] = str(rig)
        script_path = tmp_path / f"{script}.yaml"
        script_path.write_text(yaml.safe_dump(script_doc))
        run = Proc([sys.executable, "-m", "puppet", "run", str(script_path), "--port", sim.port, "--quiet",
                    "--no-plot"])
        try:
            rc, out, err = run.wait(timeout=120)
        finally:
            run.stop()
        assert rc == 0, out + err
    finally:
        sim.stop()
