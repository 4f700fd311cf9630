"""The runner on the in-process simulator: rate, IK targets reached, stats, Ctrl-C exit sequence."""
from __future__ import annotations

import math

import numpy as np
import pytest

import puppet
from puppet.motion import compile_script, load_script
from puppet.motion.runner import run_timeline
from puppet.motion.stats import summarize


def _timeline(write_script, rig, text: str):
    return compile_script(load_script(write_script(text)), rig)


@pytest.mark.timeout(60)
def test_virtual_time_run_holds_its_rate_and_tracks(write_script, marionette) -> None:
    tl = _timeline(write_script, marionette,
                   "rate: 50\nsteps:\n  - {joints: {right_elbow: -60, neck.yaw: 20}, duration: 1.0}\n"
                   "  - hold: 0.3\n")
    with puppet.connect(marionette, virtual_time=True) as live:
        log = run_timeline(tl, marionette, live)
        ticks = {d: live.limits[d].mapping.scale for d in log.dofs}
    stats = summarize(log, tl, marionette)
    assert stats.frames == len(tl.times()) == 66
    assert stats.achieved_rate_hz == pytest.approx(50.0, rel=0.02)
    assert stats.deadline_misses == 0 and not stats.interrupted
    assert stats.clamped_frames == 0
    # the instant simulator reaches every goal by the next frame: within a tick of the previous goal
    present, goals = log.array("present"), log.array("goals")
    err_ticks = np.abs(present[1:] - goals[:-1]) * np.abs([ticks[d] for d in log.dofs])
    assert err_ticks.max() <= 1.0
    # the end of the script is reached exactly (the goal of the last frame)
    i = log.dofs.index("right_elbow")
    assert goals[-1, i] == pytest.approx(math.radians(-60), abs=2e-3)
    assert log.t[-1] == pytest.approx(1.3)


@pytest.mark.timeout(60)
def test_real_time_run_holds_its_rate_on_the_instant_simulator(write_script, planar) -> None:
    tl = _timeline(write_script, planar, "rate: 50\nsteps:\n  - {joints: {j1: 20}, duration: 0.6}\n")
    with puppet.connect(planar) as live:
        log = run_timeline(tl, planar, live, lead_in=False)
    stats = summarize(log, tl, planar)
    assert stats.frames >= 20                      # 31 scheduled; late frames are skipped, not burst
    assert stats.achieved_rate_hz > 0.6 * 50       # loose: a noisy shared 2-core machine
    assert stats.wall_time_s == pytest.approx(0.6, abs=0.5)


@pytest.mark.timeout(60)
def test_ik_steps_reach_their_targets_on_the_simulator(write_script, so101) -> None:
    rig = so101
    text = ("rate: 50\nsteps:\n  - {pose: ready, duration: 0.6}\n"
            "  - {ik: {tool: {position: [0.24, 0.1, 0.12]}}, duration: 1.0}\n  - hold: 0.4\n"
            "  - {ik: {tool: {offset: [0, -0.15, 0.03]}}, duration: 1.0}\n  - hold: 0.4\n")
    tl = _timeline(write_script, rig, text)
    with puppet.connect(rig, virtual_time=True) as live:
        log = run_timeline(tl, rig, live)
    sk = rig.skeleton
    present = log.array("present")

    def reached(k: int) -> np.ndarray:
        q = log.q[k].copy()
        for j, d in enumerate(log.dofs):
            q[sk.index(d)] = present[k, j]
        return sk.frame(q, "tool")[:3, 3]

    k1 = int(np.argmin(np.abs(np.array(log.t) - 2.0)))
    np.testing.assert_allclose(reached(k1), [0.24, 0.1, 0.12], atol=2e-3)
    np.testing.assert_allclose(reached(len(log.t) - 1), [0.24, -0.05, 0.15], atol=2e-3)
    stats = summarize(log, tl, rig)
    assert stats.ik_frames > 100 and stats.ik_failures == 0 and stats.max_ik_error_m < 1e-3


@pytest.mark.timeout(60)
def test_ctrl_c_stops_and_the_rig_goes_through_its_exit_sequence(write_script, marionette) -> None:
    tl = _timeline(write_script, marionette,
                   "steps:\n  - {joints: {right_elbow: -100, left_elbow: -90}, duration: 2.0}\n")

    def interrupt(t: float, duration: float) -> None:
        if t >= 1.0:
            raise KeyboardInterrupt

    with puppet.connect(marionette, virtual_time=True) as live:
        log = run_timeline(tl, marionette, live, progress=interrupt)
        sims = live.simulator
    assert log.interrupted and 0.9 <= log.t[-1] <= 1.1
    assert live.closed
    # exit sequence: ramp to the exit pose (rest: elbows at -20 deg), then torque off
    exit_q = marionette.pose(marionette.safety.exit_pose)
    for dof in ("right_elbow", "left_elbow"):
        s = marionette.servos[dof]
        servo = sims[s.bus].servo(s.id)
        assert not servo.torque_enabled
        q = s.mapping.to_joint(servo.position)
        assert q == pytest.approx(exit_q[marionette.skeleton.index(dof)], abs=math.radians(0.5))


def test_stats_are_json_with_units(write_script, planar) -> None:
    import json
    tl = _timeline(write_script, planar, "steps:\n  - {joints: {j1: 200}, duration: 0.5}\n")
    with puppet.connect(planar, virtual_time=True) as live:
        log = run_timeline(tl, planar, live)
    stats = summarize(log, tl, planar)
    d = json.loads(json.dumps(stats.to_dict()))
    for key in ("frames", "achieved_rate_hz", "deadline_misses", "ik_failures", "max_tracking_error_rad",
                "peak_velocity_rad_s", "clamped_frames", "bus_load"):
        assert key in d
    assert d["clamped_frames"] > 0 and d["clamped"]["j1"] == d["clamped_frames"]   # 200 deg > limit 170
    assert max(log.array("goals")[:, 0]) <= math.radians(170) + 1e-9
    assert 0 < d["bus_load"] < 1
