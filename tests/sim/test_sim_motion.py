"""Motion profiles (against closed-form kinematics) and the servos' physics on a virtual clock."""
from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim import motion

VEL_UNIT = 0.229 / 60 * 4096          # ticks/s per Dynamixel velocity unit
ACC_UNIT = 214.577 / 3600 * 4096      # ticks/s^2 per profile acceleration unit


@settings(max_examples=50, deadline=None)
@given(p0=st.floats(-5000, 5000), v0=st.floats(-3000, 3000), goal=st.floats(-5000, 5000),
       vmax=st.floats(50, 4000), amax=st.floats(100, 50000))
def test_profile_reaches_goal_within_bounds(p0, v0, goal, vmax, amax):
    prof = motion.plan_position(0.0, p0, v0, goal, vmax, amax)
    end = prof.end_time()
    p, v, _ = prof.state(end + 1.0)
    assert p == pytest.approx(goal, abs=1e-6 * max(1.0, abs(goal)) + 1e-6)
    assert v == 0.0
    vbound = max(vmax, abs(v0)) * (1 + 1e-9) + 1e-9
    for k in range(41):
        p, v, a = prof.state(end * k / 40)
        assert abs(v) <= vbound and abs(a) <= amax * (1 + 1e-9)
    # continuity of position between segments
    t = 0.0
    for dur, _, _ in prof.segments:
        t += dur
        assert prof.state(t - 1e-9)[0] == pytest.approx(prof.state(t + 1e-9)[0], abs=1e-3)


@pytest.mark.parametrize("dist, vmax, amax, kind", [(4000, 1000, 2000, "trapezoid"), (400, 1000, 2000, "triangle")])
def test_rest_to_rest_duration_is_closed_form(dist, vmax, amax, kind):
    prof = motion.plan_position(0.0, 0.0, 0.0, dist, vmax, amax)
    if kind == "trapezoid":
        expected = dist / vmax + vmax / amax
    else:
        expected = 2 * math.sqrt(dist / amax)
    assert prof.kind == kind and prof.duration == pytest.approx(expected)


def test_rectangle_and_step_profiles():
    assert motion.plan_position(0, 0, 0, 100, 50, math.inf).duration == pytest.approx(2.0)
    assert motion.plan_position(0, 0, 0, 100, math.inf, math.inf).state(0)[0] == 100


@pytest.fixture
def xl(make_bus, vclock):
    bus = make_bus([("XL430-W250", 1), ("XL330-M288", 2)], clock=vclock)
    return bus, bus.servo(1), vclock


def test_trapezoid_time_and_moving_status(xl):
    bus, s, clock = xl
    s.write("profile_velocity", 100)
    s.write("profile_acceleration", 50)
    s.write("torque_enable", 1)
    s.write("goal_position", 4048)
    v, a = 100 * VEL_UNIT, 50 * ACC_UNIT
    expected = 2000 / v + v / a
    clock.advance(0.01)
    assert s.read("moving_status") == 0x32              # trapezoid, profile ongoing
    clock.advance(expected - 0.02)
    assert 3900 < s.position < 4048 and s.read("moving") == 1
    clock.advance(0.02)
    assert s.position == 4048 and s.read("moving") == 0 and s.read("moving_status") & 0x01


def test_time_based_profile(xl):
    bus, s, clock = xl
    s.write("drive_mode", 4)                            # time-based profile
    s.write("profile_velocity", 1500)                   # total 1.5 s
    s.write("profile_acceleration", 300)                # 0.3 s ramps
    s.write("torque_enable", 1)
    s.write("goal_position", 1048)
    clock.advance(0.75)
    assert s.position == pytest.approx(1548, abs=2)      # symmetric profile: half way at half time
    clock.advance(0.45)
    assert 1100 < s.position < 1200                     # in the 0.3 s deceleration ramp
    clock.advance(0.31)
    assert s.position == 1048


def test_velocity_mode_and_reverse_and_offset(xl):
    bus, s, clock = xl
    s.write("operating_mode", 1)
    s.write("torque_enable", 1)
    s.write("goal_velocity", 50)
    clock.advance(1.0)
    assert s.read("present_velocity") == 50
    p1 = s.position
    clock.advance(1.0)
    assert s.position - p1 == pytest.approx(50 * VEL_UNIT, abs=1)
    s.write("torque_enable", 0)
    s.write("drive_mode", 1)                            # reverse
    s.write("homing_offset", 100)
    before = s._p
    assert s.position == round(-before + 100)


def test_torque_off_is_limp_and_push_moves_it(xl):
    bus, s, clock = xl
    s.push(300)
    assert s.position == 2348
    s.move_to(1000)
    assert s.position == 1000
    s.write("torque_enable", 1)
    assert s.read("goal_position") == 1000              # holds where it is
    s.push(40)                                          # a hand pushes against the motor
    assert s.position == pytest.approx(1002, abs=1)     # small compliance
    assert s.read("present_load") == 400                # 40 % load (XL430: 0.1 %)
    clock.advance(1.0)
    assert s.position == 1000 and abs(s.read("present_load")) < 100


def test_push_hard_against_the_motor_overloads(xl):
    bus, s, clock = xl
    s.write("torque_enable", 1)
    s.push(150)
    assert s.read("hardware_error_status") == 0x20 and s.read("torque_enable") == 0


def test_bus_watchdog_stops_motion(make_bus, sdk_port, vclock):
    import dynamixel_sdk as dx
    bus = make_bus([("XM430-W350", 1)], clock=vclock)
    ph = sdk_port(dx, bus)
    pk = dx.PacketHandler(2.0)
    pk.write1ByteTxRx(ph, 1, 11, 1)                     # velocity mode
    pk.write1ByteTxRx(ph, 1, 64, 1)
    assert pk.write1ByteTxRx(ph, 1, 98, 5) == (0, 0)    # 100 ms
    pk.write4ByteTxRx(ph, 1, 104, 100)
    vclock.advance(0.09)
    assert pk.read4ByteTxRx(ph, 1, 128)[0] == 100       # each packet feeds the watchdog
    vclock.advance(0.09)
    assert pk.read4ByteTxRx(ph, 1, 128)[0] == 100
    vclock.advance(0.5)                                 # host silent
    assert pk.read4ByteTxRx(ph, 1, 128)[0] == 0
    assert pk.read1ByteTxRx(ph, 1, 98)[0] == 0xFF       # -1: watchdog error
    assert pk.write4ByteTxRx(ph, 1, 104, 50) == (0, dx.ERRNUM_DATA_RANGE)
    assert pk.write1ByteTxRx(ph, 1, 98, 0) == (0, 0)    # clear
    assert pk.write4ByteTxRx(ph, 1, 104, 50) == (0, 0)


def test_temperature_and_voltage_faults(xl):
    bus, s, clock = xl
    s.write("torque_enable", 1)
    assert 20 <= s.read("present_temperature") <= 40
    bus.inject("overheat", id=1)
    assert s.read("hardware_error_status") == 0x04 and not s.torque_enabled
    assert s.read("present_temperature") > s.read("temperature_limit")
    bus.clear_faults()
    # input voltage: XL430 default Shutdown (52) ignores it, XL330 (53) shuts down
    xl330 = bus.servo(2)
    xl330.write("torque_enable", 1)
    bus.inject("voltage", id=2, volts=3.0)
    assert xl330.read("present_input_voltage") == 30
    assert xl330.read("hardware_error_status") == 0x01 and not xl330.torque_enabled
    s2 = bus.servo(1)
    bus.inject("voltage", id=1, volts=3.0)
    assert s2.read("hardware_error_status") == 0x04          # unchanged (latched overheat only)


def test_feetech_multi_turn_and_calibration(make_bus, vclock):
    bus = make_bus([("STS3215", 1)], clock=vclock)
    s = bus.servo(1)
    s.move_to(3000)
    s.write("torque_enable", 128)                          # midpoint calibration
    assert s.position == 2048 and s.read("homing_offset") == 952
    s.write("min_angle_limit", 0)
    s.write("max_angle_limit", 0)                          # multi-turn
    s.write("goal_position", -1000)
    vclock.advance(5.0)
    assert s.position == -1000 and s.read_bytes(56, 2) == (0x8000 | 1000).to_bytes(2, "little")


def test_torque_on_by_goal_update_and_startup_configuration(xl):
    bus, s, clock = xl
    s.write("drive_mode", 8)                            # bit 3: torque on by goal update
    s.write("goal_position", 2100)
    assert s.torque_enabled
    clock.advance(2.0)
    assert s.position == 2100
    s.write("torque_enable", 0)
    s.write("startup_configuration", 1)                 # bit 0: torque on at boot
    bus.inject("brownout")
    assert s.torque_enabled and s.read("goal_position") == 2100
