"""The remote ``LiveRig`` (``zenoh:NAME``) passes the same behaviour tests as the local one: each test below is
one of the runtime's (tests/bus/test_drv_runtime.py), on wall time, run once on ``puppet.connect(rig)`` and
once on ``puppet.connect(rig, "zenoh:NAME@ENDPOINT")`` against a daemon serving the same rig; the servos'
side is checked on the simulator that received the goals."""
from __future__ import annotations

import math

import pytest

import puppet
from puppet.errors import ConfigError, EmergencyStop, SafetyError, UnknownNameError
from puppet.safety import MAX_STEP, limits_from_rig

from goal_spy import goal_writes

pytestmark = pytest.mark.timeout(90)


@pytest.fixture(params=["local", "remote"])
def drive(request, served):
    """drive(rig) -> (live, simulators): a local LiveRig, or a remote one and its daemon's simulators."""
    lives = []

    def make(rig):
        if request.param == "local":
            live = puppet.connect(rig)
            lives.append(live)
            return live, live.simulator
        daemon, ep = served(rig)
        live = puppet.connect(rig, f"zenoh:{daemon.name}@{ep}")
        lives.append(live)
        return live, daemon.live.simulator

    yield make
    for live in lives:
        live.close()


def test_move_to_reaches_the_pose_and_the_servos_follow(fs, arm3, drive):
    live, sims = drive(arm3)
    with live:
        target = live.pose("up")
        stats = live.move_to(target, 0.6)
        live.sleep_until(live.now() + 1.0)
        pos = live.read_positions()
        for d, v in target.items():
            assert pos[d] == pytest.approx(v, abs=2 * 2 * math.pi / 4096)
            s = arm3.servos[d]
            assert sims[s.bus].servo(s.id).read("goal_position") == limits_from_rig(arm3)[d].to_ticks(v)
        assert stats.frames > 30 and not stats.servo_errors


def test_stream_holds_the_rate_and_reports(fs, arm3, drive):
    live, _ = drive(arm3)
    seen = []
    with live:
        stats = live.stream(lambda t: None if t >= 0.5 else {"shoulder": 0.2 * math.sin(4 * t)}, rate=50,
                            on_frame=lambda report, pos: seen.append((report, pos)))
    assert 20 <= stats.frames <= 30               # remote: one frame per target that arrived (plus late holds)
    assert 30 <= stats.rate <= 60                 # loose: a shared 2-core machine
    assert stats.requested_rate == 50 and stats.rate_limit > 100
    assert set(stats.positions) == {"shoulder", "elbow", "wrist"}
    assert len(seen) >= stats.frames - 2
    assert all(set(r.goals) == {"shoulder", "elbow", "wrist"} for r, _ in seen)


def test_estop_holds_and_refuses_frames_until_released(fs, arm3, drive):
    live, sims = drive(arm3)
    with live:
        live.move_to({"shoulder": 0.5}, 0.3)
        live.estop()
        with pytest.raises(EmergencyStop):
            live.command({"shoulder": -0.5})
        servo = sims["main"].servo(1)
        assert servo.read("goal_position") == pytest.approx(servo.position, abs=2)
        live.release()
        live.command({"shoulder": 0.0})


def test_write_refuses_goal_registers(fs, arm3, drive):
    live, sims = drive(arm3)
    with live:
        with pytest.raises(SafetyError, match="goals go through the safety layer"):
            live.write("shoulder", "goal_position", 4000)
        live.write("shoulder", "led", 1)
        assert live.read("shoulder", "led") == 1
    assert sims["main"].servo(1).read("goal_position") != 4000


def test_unknown_names_are_rejected_with_the_valid_choices(fs, arm3, drive):
    live, _ = drive(arm3)
    with live:
        with pytest.raises(UnknownNameError, match="valid choices: elbow, shoulder, wrist"):
            live.command({"wirst": 0.1})
        with pytest.raises(ConfigError, match="duration"):
            live.move_to({"shoulder": 0.1}, -1.0)
        with pytest.raises(UnknownNameError, match="unknown pose"):
            live.pose("nope")


def test_torque_off_refuses_frames_until_torque_on(fs, arm3, drive):
    live, sims = drive(arm3)
    with live:
        live.torque(False)
        assert not sims["main"].servo(1).torque_enabled
        with pytest.raises(SafetyError, match="torque is off"):
            live.command({"shoulder": 0.2})
        live.torque(True)
        assert sims["main"].servo(1).torque_enabled
        report = live.command({"shoulder": 0.2})
        assert "shoulder" in report.goals


def test_status_reports_every_servo(fs, arm3, drive):
    live, _ = drive(arm3)
    with live:
        st = live.status()
        assert set(st) == {"shoulder", "elbow", "wrist"}
        assert all(v["error"] == "" and v["temperature"] > 0 for v in st.values())
        assert live.hardware_errors() == {}
        assert live.problems() == []


def test_hostile_targets_never_leave_the_limits_or_outrun_the_slew_limit(fs, arm3, drive):
    live, sims = drive(arm3)
    limits = limits_from_rig(arm3)
    wild = [{"shoulder": 50.0, "elbow": -50.0, "wrist": 3.0}, {"shoulder": -50.0, "wrist": -3.0},
            {"elbow": 1e3}, {"shoulder": 0.3, "elbow": -0.2, "wrist": 0.1}]
    with live:
        live.stream(lambda t: None if t >= 0.8 else wild[int(t * 10) % len(wild)], rate=50)
        live.command({"shoulder": -1e3})
    by_id = {s.id: d for d, s in arm3.servos.items()}
    last = {}
    for t, sid, v in goal_writes(sims["main"]):
        lim = limits[by_id[sid]]
        assert lim.tick_lo <= v <= lim.tick_hi
        if sid in last:
            t0, v0 = last[sid]
            bound = lim.max_velocity * min(t - t0, MAX_STEP) * abs(lim.mapping.scale) + 1.0 + 1e-6
            assert abs(v - v0) <= bound or abs(v - v0) <= 1, (sid, t0, v0, t, v)
        last[sid] = (t, v)


def test_an_error_reply_comes_back_at_once_even_without_the_garbage_collector(fs, arm3, served):
    """The daemon finalises every query when it has replied: a query re-raised as an error sat in a
    reference cycle until the cyclic GC ran, and the caller waited out its whole 10 s query timeout."""
    import gc
    import time

    daemon, ep = served(arm3)
    live = puppet.connect(arm3, f"zenoh:{daemon.name}@{ep}")
    was = gc.isenabled()
    gc.disable()
    try:
        with live:
            for _ in range(3):
                t0 = time.monotonic()
                with pytest.raises(UnknownNameError):
                    live.command({"wirst": 0.1})
                assert time.monotonic() - t0 < 5.0          # answered, not timed out (the timeout is 10 s)
    finally:
        if was:
            gc.enable()
