"""Joint <-> ticks, velocities, accelerations; the seam."""
import math

import pytest
from hypothesis import given, settings, strategies as st

from puppet.servos import JointMapping, MODELS, get_model


@settings(max_examples=50, deadline=None)
@given(st.sampled_from(sorted(MODELS)), st.integers(0, 4095), st.sampled_from([1, -1]),
       st.floats(0.25, 4.0), st.integers(0, 4095))
def test_round_trip_exact_to_the_tick(name, zero, direction, ratio, tick):
    m = get_model(name)
    zero = min(zero, m.position[1])
    tick = min(tick, m.position[1])
    jm = JointMapping(m, zero, direction, ratio)
    assert jm.to_ticks(jm.to_joint(tick)) == tick


def test_hand_computed_ticks():
    jm = JointMapping(get_model("XL430-W250"), 2048, 1, 1.0)
    assert jm.to_ticks(math.pi / 2) == 3072
    assert jm.to_ticks(-math.pi / 2) == 1024
    ax = JointMapping(get_model("AX-12A"), 512, -1, 1.0)
    assert ax.to_ticks(math.radians(150)) == 0          # 1024 ticks over 300 degrees, reversed
    assert ax.to_joint(0) == pytest.approx(math.radians(150))


def test_velocity_and_acceleration_units():
    jm = JointMapping(get_model("XL430-W250"), 2048, 1, 1.0)
    # 0.229 rev/min per unit: 1 rad/s = 9.549 rpm = 41.7 units -> 42
    assert jm.velocity_to_units(1.0) == 42
    assert jm.velocity_from_units(42) == pytest.approx(42 * 0.229 * 2 * math.pi / 60, rel=1e-6)
    assert jm.acceleration_to_units(0.374529 * 10) == 10
    assert JointMapping(get_model("AX-12A"), 512).acceleration_to_units(1.0) is None
    geared = JointMapping(get_model("STS3215"), 2048, -1, 2.0)  # servo turns twice per joint turn
    assert geared.velocity_to_units(1.0) == math.ceil(2.0 / (2 * math.pi / 4096))
    assert geared.velocity_from_units(100) == pytest.approx(-100 * (2 * math.pi / 4096) / 2.0)


def test_seam_rejected_with_a_fix():
    jm = JointMapping(get_model("XL430-W250"), 0, 1, 1.0)     # zero on the seam
    problem = jm.seam_problem(math.radians(-90), math.radians(90))
    assert problem is not None and "seam" in problem and "zero" in problem
    assert JointMapping(get_model("XL430-W250"), 2048).seam_problem(math.radians(-90), math.radians(90)) is None
    ax = JointMapping(get_model("AX-12A"), 512)
    assert "range" in ax.seam_problem(math.radians(-170), math.radians(10))


def test_unwrap_reading_across_the_seam():
    jm = JointMapping(get_model("XL430-W250"), 4000, 1, 1.0)
    # a limp joint pushed past the seam reads 10 ticks; it is 106 ticks past zero, not 3990 before it
    assert jm.to_joint_unwrapped(10) == pytest.approx(jm.to_joint(4106))
    assert jm.to_joint_unwrapped(3990) == pytest.approx(jm.to_joint(3990))
