"""Audit: the exit sequence and bus faults at awkward moments.

* Ctrl-C while the exit sequence switches the servos off must not leave the remaining servos torqued on;
* on a two-bus rig, a port that disappears mid-stream raises a ``PuppetError``, never hangs, and the
  healthy bus still gets its exit sequence (torque off);
* the CLI turns hostile arguments into an error message and exit status 2, not a traceback;
* OSC: an IK solve that returns non-finite joint values is reported and ignored (the show goes on),
  and joint values far outside the limits reach the servos clamped.
"""
from __future__ import annotations

import math
from pathlib import Path
import time
from types import SimpleNamespace

import numpy as np
import pytest

import puppet
from puppet.safety import limits_from_rig

from audit_helpers import goal_writes

pytestmark = pytest.mark.timeout(20)


def test_ctrl_c_while_the_exit_sequence_switches_torque_off_still_reaches_every_servo(fs, arm3):
    live = puppet.connect(arm3, virtual_time=True)
    bus, sim = live.buses["main"], live.simulator["main"]
    with pytest.raises(KeyboardInterrupt), live:
        live.command({"shoulder": 0.1})
        write = bus.write

        def impatient(sid, register, value):       # Ctrl-C pressed again during the torque-off writes
            if register == "torque_enable" and value == 0 and sid == 1:
                raise KeyboardInterrupt
            return write(sid, register, value)
        bus.write = impatient
    assert [sim.servo(i).torque_enabled for i in (2, 3)] == [False, False]
    assert "exit shoulder" in live.errors
    assert bus.closed


def test_a_port_that_vanishes_on_one_of_two_buses_mid_stream(fs, odd):
    dxl = fs.SimBus(servos=[("XL430-W250", 1), ("XM430-W350", 2)])
    h = fs.serve_pty(dxl)
    try:
        live = puppet.connect(odd, {"dxl": h.path})
        sts = live.simulator["sts"]
        t0 = time.monotonic()
        with pytest.raises(puppet.PuppetError):
            with live:
                def source(t):
                    if t > 0.3:
                        h.close()
                    return None if t > 3.0 else {"tilt": 0.2, "geared": 0.1}
                live.stream(source, rate=50)
        assert time.monotonic() - t0 < 12.0
        assert live.closed
        assert not sts.servo(5).torque_enabled          # the healthy bus got its exit sequence
        lim = limits_from_rig(odd)["tilt"]
        assert all(lim.tick_lo <= v <= lim.tick_hi for _, _, v in goal_writes(sts))
    finally:
        h.close()
        dxl.close()


@pytest.mark.parametrize("argv,key", [
    (["monitor", "{arm3}", "--count", "2", "--rate", "0"], "rate"),
    (["monitor", "{arm3}", "--count", "2", "--rate", "nan"], "rate"),
    (["pose", "{arm3}", "up", "--duration", "nan"], "duration"),
])
def test_cli_hostile_arguments_are_errors_not_tracebacks(fs, capsys, argv, key):
    from puppet.cli import main
    BUS_RIGS = Path(__file__).parent.parent / "bus" / "rigs"
    argv = [a.replace("{arm3}", str(BUS_RIGS / "arm3.yaml")) for a in argv]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2 and key in err and "Traceback" not in err


def test_osc_a_non_finite_ik_result_is_reported_and_ignored(fs, arm3):
    from puppet.puppeteering.osc import OscCommands
    errors = []

    def broken_solver(skeleton, targets, q0=None, **options):
        q = np.array(q0, float)
        q[0] = math.nan
        return SimpleNamespace(q=q, converged=False, position_error=math.nan)

    with puppet.connect(arm3, virtual_time=True) as live:
        cmds = OscCommands(arm3, start=live.read_positions(), solve=broken_solver, on_error=errors.append)
        before = cmds.targets()
        event = cmds.handle("/puppet/effector/wrist", 0.1, 0.0, 0.0)
        assert event.error and errors
        assert cmds.targets() == before                 # ignored: the show goes on
        live.command(cmds.targets())


def test_osc_joint_values_far_outside_the_limits_reach_the_servos_clamped(fs, arm3):
    from puppet.puppeteering.osc import OscCommands, run_live
    lim = limits_from_rig(arm3)
    with puppet.connect(arm3, virtual_time=True) as live:
        sim = live.simulator["main"]
        cmds = OscCommands(arm3, start=live.read_positions())
        for v in (1e300, -1e300, 1e9):
            assert cmds.handle("/puppet/joint/elbow", v).error is None
        cmds.handle("/puppet/joint/shoulder", -1e12)
        stats = run_live(live, cmds, rate=50, duration=3.0)
        assert stats.clamped.get("elbow") and stats.clamped.get("shoulder")
        pos = live.read_positions()
    assert pos["shoulder"] == pytest.approx(lim["shoulder"].lower, abs=0.01)
    by_id = {s.id: d for d, s in arm3.servos.items()}
    assert all(lim[by_id[sid]].tick_lo <= v <= lim[by_id[sid]].tick_hi for _, sid, v in goal_writes(sim))


@pytest.mark.parametrize("torque_off", [False, True])
def test_after_an_estop_the_exit_sequence_sends_no_goal_and_applies_the_exit_torque(fs, mixed2, arm3, torque_off):
    for rig in (arm3, mixed2):
        live = puppet.connect(rig, virtual_time=True)
        with live:
            live.move_to(live.pose("rest"), 0.2)
            live.stream(lambda t: None if t > 0.2 else {d: 0.3 for d in rig.servos}, rate=50)
            live.estop(torque_off=torque_off)
            marks = {b: len(sim.log_records) for b, sim in live.simulator.items()}
        for b, sim in live.simulator.items():
            assert goal_writes(sim, marks[b]) == []          # no exit ramp after an e-stop
            for s in rig.servos_on(b):
                # arm3 exits torque off; mixed2 holds (unless the e-stop went limp)
                want_on = rig.safety.exit_torque == "hold" and not torque_off
                assert sim.servo(s.id).torque_enabled == want_on, (rig.name, s.dof)
