"""Audit: hostile time steps and values reaching the safety layer and the runtime.

* a caller that stalls (or a clock that jumps) during the start-up ramp must not skip the ramp: the ramp
  advances by at most ``MAX_STEP`` per frame, like the slew limiter;
* a clock going backwards freezes the goals, never moves them;
* non-numeric targets are a ``SafetyError``, not a ``TypeError``;
* ``move_to`` with a non-finite duration must not hang (``inf``) or silently mean 0 (``nan``), and the CLI
  reports it as bad input without a traceback.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

import puppet
from puppet.errors import ConfigError, SafetyError
from puppet.safety import MAX_STEP, SafetyLayer, make_limit, smoothstep
from puppet.servos.models import MODELS
from puppet.servos.units import JointMapping

pytestmark = pytest.mark.timeout(20)


def _layer(vmax=math.inf, amax=math.inf, startup=1.0):
    m = JointMapping(MODELS["XL430-W250"], 2048, 1, 1)
    lim = make_limit("j", m, -2.0, 2.0, vmax, amax)
    s = SafetyLayer({"j": lim}, startup_duration=startup)
    s.start({"j": 0.0})
    return s


@pytest.mark.parametrize("vmax", [math.inf, 3.0])
def test_a_stalled_caller_does_not_skip_the_startup_ramp(vmax):
    s = _layer(vmax=vmax)
    s.step({"j": 1.5}, 0.0)
    s.step({"j": 1.5}, 0.01)
    g = s.step({"j": 1.5}, 5.0).goals["j"]          # 5 s stall in the middle of a 1 s ramp
    # at most MAX_STEP more of the ramp was credited: the goal is where the ramp is after 0.11 s
    assert g <= 1.5 * smoothstep((0.01 + MAX_STEP) / 1.0) + 1e-9


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-5.0, 5.0), min_size=2, max_size=30), st.floats(0.2, 2.0))
def test_the_startup_ramp_never_moves_faster_than_its_own_profile_whatever_the_clock(times, startup):
    """However the caller's clock behaves (stalls, jumps back), the goal moves at most as far as the ramp
    (peak slope 1.5 / startup_duration) over the credited time min(dt, MAX_STEP), dt >= 0."""
    s = _layer(startup=startup)
    prev, t_prev = None, None
    for t in times:
        g = s.step({"j": 1.5}, t).goals["j"]
        if prev is not None:
            credited = min(max(t - t_prev, 0.0), MAX_STEP)
            assert abs(g - prev) <= 1.5 * 1.5 * credited / startup + 1e-9
        if t_prev is None or t > t_prev:
            t_prev = t
        prev = g


def test_a_clock_going_backwards_freezes_the_goals():
    s = _layer(vmax=2.0, startup=0.0)
    s.step({"j": 0.0}, 10.0)
    a = s.step({"j": 1.0}, 10.05).goals["j"]
    for t in (9.0, 5.0, 10.0, 10.05):
        assert s.step({"j": 1.0}, t).goals["j"] == a


@pytest.mark.parametrize("bad", ["1.0", None, 1j, [0.5]])
def test_non_numeric_targets_are_a_safety_error(bad):
    s = _layer()
    with pytest.raises(SafetyError, match="j"):
        s.step({"j": bad}, 0.0)


@pytest.mark.parametrize("duration", [math.inf, math.nan, -1.0])
def test_move_to_refuses_a_duration_that_would_hang_or_mean_nothing(fs, arm3, duration):
    with puppet.connect(arm3, virtual_time=True) as live:
        with pytest.raises(ConfigError, match="duration"):
            live.move_to(live.pose("up"), duration)
        with pytest.raises(ConfigError, match="settle"):
            live.move_to(live.pose("up"), 1.0, settle=duration)


def test_cli_pose_with_an_infinite_duration_exits_2_without_a_traceback(fs, capsys):
    from puppet.cli import main
    BUS_RIGS = Path(__file__).parent.parent / "bus" / "rigs"
    code = main(["pose", str(BUS_RIGS / "arm3.yaml"), "up", "--duration", "inf"])
    err = capsys.readouterr().err
    assert code == 2 and "duration" in err and "Traceback" not in err


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan])
def test_move_to_refuses_non_finite_targets_like_command_does(fs, arm3, value):
    with puppet.connect(arm3, virtual_time=True) as live:
        sim = live.simulator["main"]
        live.command({})
        n = len(sim.log_records)
        with pytest.raises(SafetyError, match="shoulder"):
            live.move_to({"shoulder": value}, 0.5)
        assert not [r for r in sim.log_records[n:] if r.get("register") == "goal_position"]
