"""Audit: torque state changes must never let a stale goal reach a servo.

* After ``torque(False)`` the puppet may be moved by hand; a later frame (or the exit ramp) must not send
  the safety layer's stale goals: on AX and Feetech a Goal Position write switches torque back on, so the
  servo would snap back to where it was. Frames are refused until ``torque(True)``, which ramps from the
  present positions.
* ``write(dof, register, value)`` must not switch torque or change what a tick means (offset, direction,
  mode): that would bypass the re-arm ramp or move the configured limits.
* A start-up that fails half-way (a bus fault, Ctrl-C) must leave no servo torqued on against the rig's
  ``on_exit: torque: off`` and no Bus Watchdog armed.
"""
from __future__ import annotations

import pytest

import puppet
from puppet.errors import BusTimeoutError, SafetyError

from audit_helpers import goal_writes

pytestmark = pytest.mark.timeout(20)


@pytest.mark.parametrize("rig_name,dof", [("arm3", "shoulder"), ("mixed2", "pitch"), ("mixed2", "jaw"),
                                          ("mixed2", "brow")])
def test_frames_after_torque_off_are_refused_and_the_exit_sends_no_stale_goal(fs, request, rig_name, dof):
    rig = request.getfixturevalue(rig_name)
    s = rig.servos[dof]
    live = puppet.connect(rig, virtual_time=True)
    sim = live.simulator[s.bus]
    with live:
        live.move_to({dof: 0.3}, 0.3)
        live.torque(False)
        servo = sim.servo(s.id)
        servo.move_to(servo.position + (-150 if s.model.resolution > 1024 else -60))   # a hand moves it
        moved = servo.position
        n = len(sim.log_records)
        with pytest.raises(SafetyError, match="torque"):
            live.command({dof: 0.3})
        with pytest.raises(SafetyError, match="torque"):
            live.stream(lambda t: {dof: 0.3}, 50)
    # neither the refused frames nor the exit sequence sent a goal: the servo stays limp where the hand put it
    assert goal_writes(sim, n) == []
    assert not servo.torque_enabled and servo.position == moved


def test_torque_on_after_torque_off_ramps_from_where_the_hand_left_it(fs, mixed2):
    s = mixed2.servos["pitch"]
    with puppet.connect(mixed2, virtual_time=True) as live:
        sim = live.simulator[s.bus]
        live.move_to({"pitch": 0.3}, 0.3)
        live.torque(False)
        sim.servo(s.id).move_to(sim.servo(s.id).position - 300)
        moved = sim.servo(s.id).position
        live.torque(True)
        n = len(sim.log_records)
        live.command({"pitch": 0.3})
        first = [v for _, sid, v in goal_writes(sim, n) if sid == s.id]
        assert first and abs(first[0] - moved) <= 1          # no snap back to the stale goal


@pytest.mark.parametrize("register", ["torque_enable", "homing_offset", "drive_mode", "operating_mode",
                                      "secondary_id", "profile_velocity", "min_position_limit"])
def test_write_refuses_registers_that_bypass_the_safety_layer(fs, arm3, register):
    # torque off (not started): every one of these writes would be accepted by the servo
    live = puppet.connect(arm3, virtual_time=True)
    try:
        sim = live.simulator["main"]
        before = sim.servo(1).read(register)
        value = {"torque_enable": 1, "homing_offset": 300, "drive_mode": 1, "operating_mode": 1,
                 "secondary_id": 2, "profile_velocity": 0, "min_position_limit": 0}[register]
        with pytest.raises(SafetyError, match=register):
            live.write("shoulder", register, value)
        assert sim.servo(1).read(register) == before
        live.write("shoulder", "led", 1)                      # harmless registers still go through
        assert sim.servo(1).read("led") == 1
    finally:
        live.close(run_exit=False)


@pytest.mark.parametrize("rig_name,dof,register", [("mixed2", "pitch", "homing_offset"),
                                                   ("mixed2", "jaw", "min_position_limit"),
                                                   ("mixed2", "brow", "torque_enable"),
                                                   ("mixed2", "pitch", "lock")])
def test_write_refuses_them_on_every_family(fs, request, rig_name, dof, register):
    live = puppet.connect(request.getfixturevalue(rig_name), virtual_time=True)
    try:
        with pytest.raises(SafetyError, match=register):
            live.write(dof, register, 0)
    finally:
        live.close(run_exit=False)


def test_write_torque_enable_cannot_make_a_hand_moved_servo_snap_back(fs, arm3):
    with puppet.connect(arm3, virtual_time=True) as live:
        sim = live.simulator["main"]
        live.move_to({"shoulder": 0.0}, 0.2)
        with pytest.raises(SafetyError):
            live.write("shoulder", "torque_enable", 0)
        assert sim.servo(1).torque_enabled


@pytest.mark.parametrize("fault", [BusTimeoutError("injected: no reply"), KeyboardInterrupt()])
def test_a_start_up_that_fails_half_way_leaves_no_servo_torqued_on(fs, arm3, fault):
    live = puppet.connect(arm3, virtual_time=True)
    bus, sim = live.buses["main"], live.simulator["main"]
    write = bus.write

    def flaky(sid, register, value):      # the last servo stops answering just after torque went on
        if register == "bus_watchdog" and sid == 3 and value:
            raise fault
        return write(sid, register, value)

    bus.write = flaky
    with pytest.raises(type(fault)):
        with live:
            pass
    assert bus.closed
    assert [sim.servo(i).torque_enabled for i in (1, 2, 3)] == [False] * 3      # on_exit: torque off
    assert [sim.servo(i).read("bus_watchdog") for i in (1, 2, 3)] == [0] * 3


def test_a_failed_start_on_a_hold_rig_keeps_holding_with_the_watchdog_off(fs, arm3):
    import dataclasses
    rig = dataclasses.replace(arm3, safety=dataclasses.replace(arm3.safety, exit_torque="hold"))
    live = puppet.connect(rig, virtual_time=True)
    bus, sim = live.buses["main"], live.simulator["main"]
    write = bus.write

    def flaky(sid, register, value):
        if register == "bus_watchdog" and sid == 3 and value:
            raise BusTimeoutError("injected")
        return write(sid, register, value)

    bus.write = flaky
    with pytest.raises(BusTimeoutError):
        live.start()
    live.close()
    assert all(sim.servo(i).torque_enabled for i in (1, 2, 3))
    assert [sim.servo(i).read("bus_watchdog") for i in (1, 2, 3)] == [0] * 3
