"""The studio's control loop without a browser: what the page's callbacks set reaches the simulated servos
(traffic log) only through the LiveRig's one stream, and the e-stop, hold, scripts and keyframes behave."""
from __future__ import annotations

import math

import pytest

from puppet.errors import ConfigError, SafetyError, UnknownNameError
from puppet.motion import load_timeline
from puppet.motion.script import load_script
from puppet.rig.loader import load_rig
from puppet.runtime import connect
from puppet.studio.control import ControlLoop

from studio_helpers import RIGS, SCRIPTS, goal_writes, wait_until


@pytest.fixture
def planar(tmp_path):
    rig = load_rig(RIGS / "seed_planar.yaml")
    live = connect(rig, None)
    loop = ControlLoop(live, rig, rate=50.0, record_dir=tmp_path)
    loop.start()
    wait_until(lambda: loop.snapshot().state == "streaming" and loop.snapshot().frames > 3, what="streaming")
    yield rig, live, loop
    loop.stop_loop()
    live.close()


def test_a_target_reaches_the_servo_through_the_safety_layer(planar):
    rig, live, loop = planar
    sim = live.simulator["main"]
    tick = live.limits["j2"].to_ticks(math.radians(30))
    since = len(sim.log_records)
    loop.set_targets({"j2": math.radians(30)}, from_slider=True)
    wait_until(lambda: any(sid == 2 and v == tick for _, sid, v in goal_writes(sim, since)), what="goal 30 deg")
    writes = [(t, v) for t, sid, v in goal_writes(sim, since) if sid == 2]
    # slew-limited on the way (90 deg/s: 30 deg takes >= 1/3 s), never a jump
    assert writes[-1][0] - writes[0][0] >= 0.3
    steps = [abs(b[1] - a[1]) for a, b in zip(writes, writes[1:])]
    per_tick = abs(live.limits["j2"].mapping.scale)
    assert max(steps) <= math.radians(90) * 0.1 * per_tick + 2
    wait_until(lambda: abs(sim.servo(2).position - tick) <= 2, what="servo 2 at the goal")


def test_targets_outside_the_limits_are_clamped_and_bad_ones_refused(planar):
    rig, live, loop = planar
    sim = live.simulator["main"]
    since = len(sim.log_records)
    loop.set_targets({"j1": math.radians(400)})
    hi = live.limits["j1"].tick_hi
    wait_until(lambda: any(sid == 1 and v == hi for _, sid, v in goal_writes(sim, since)), timeout=15,
               what="j1 at its upper limit")
    assert all(v <= hi for _, sid, v in goal_writes(sim, since) if sid == 1)
    with pytest.raises(SafetyError):
        loop.set_targets({"j1": float("nan")})
    with pytest.raises(UnknownNameError):
        loop.set_targets({"elbow": 0.0})


def test_estop_stops_goals_at_once_and_release_resumes(planar):
    rig, live, loop = planar
    sim = live.simulator["main"]
    loop.set_targets({"j1": math.radians(120)})
    wait_until(lambda: abs(loop.snapshot().goals.get("j1", 0)) > math.radians(10), what="j1 moving")
    loop.estop()
    assert live.safety.engaged
    wait_until(lambda: loop.snapshot().state == "estop", what="idle in e-stop")
    since = len(sim.log_records)
    n_reads = loop.snapshot().read_at
    wait_until(lambda: loop.snapshot().read_at > n_reads + 0.3, what="positions still read in e-stop")
    assert goal_writes(sim, since) == []
    loop.release()
    wait_until(lambda: loop.snapshot().state == "streaming", what="streaming again")
    since = len(sim.log_records)
    loop.set_targets({"j1": 0.0})
    wait_until(lambda: goal_writes(sim, since), what="goals after the release")


def test_hold_stops_motion_where_it_is(planar):
    rig, live, loop = planar
    sim = live.simulator["main"]
    loop.set_targets({"j3": math.radians(150)})
    wait_until(lambda: loop.snapshot().goals.get("j3", 0) > math.radians(20), what="j3 moving")
    loop.hold()
    held = loop.snapshot().goals["j3"]
    assert held < math.radians(140)
    since = len(sim.log_records)
    wait_until(lambda: len(goal_writes(sim, since)) > 150, what="a second of frames")
    ticks = {v for _, sid, v in goal_writes(sim, since)[-15:] if sid == 3}
    assert max(ticks) < live.limits["j3"].to_ticks(math.radians(140))
    assert len(ticks) == 1                         # settled: holding one goal


def test_script_plays_its_frames_to_the_bus_with_speed_loop_and_seek(planar):
    rig, live, loop = planar
    sim = live.simulator["main"]
    timeline, _ = load_timeline(SCRIPTS / "planar_square.yaml", rig)
    loop.load_script(timeline, "planar_square.yaml")
    loop.set_speed(2.0)
    since = len(sim.log_records)
    loop.play()
    wait_until(lambda: loop.snapshot().script.t > 1.5, what="script time advancing")
    wait_until(lambda: not loop.snapshot().script.playing, timeout=20, what="script end")
    assert loop.snapshot().script.t == pytest.approx(timeline.duration)
    # the last frame of the script (its rest pose) is what the servos were sent last
    end = {d: live.limits[d].to_ticks(v) for d, v in loop.snapshot().targets.items()}
    wait_until(lambda: all(abs(sim.servo(s.id).position - end[s.dof]) <= 3 for s in rig.servos.values()),
               what="servos at the script's last frame")
    assert len({v for _, sid, v in goal_writes(sim, since) if sid == 1}) > 20      # many distinct frames
    with pytest.raises(ConfigError):
        loop.set_speed(3.0)
    loop.set_loop((1.0, 2.0))
    loop.seek(1.0)
    loop.play()
    wait_until(lambda: loop.snapshot().script.t > 1.8, what="in the loop")
    wait_until(lambda: loop.snapshot().script.t < 1.3, what="looped back")
    assert loop.snapshot().script.playing
    loop.stop()
    assert not loop.snapshot().script.playing


def test_keyframes_make_a_new_script_that_loads(planar, tmp_path):
    rig, live, loop = planar
    loop.set_targets({"j1": math.radians(20)})
    first = loop.add_keyframe()
    wait_until(lambda: abs(loop.snapshot().present["j1"] - math.radians(20)) < 0.01, what="j1 at 20 deg")
    path = loop.add_keyframe()
    assert path == first and path.parent == tmp_path and path.name.startswith("studio-seed_planar-")
    script = load_script(path)
    assert script.rig is not None and script.rig.resolve() == (RIGS / "seed_planar.yaml").resolve()
    timeline, _ = load_timeline(path, rig)
    assert timeline.duration == pytest.approx(1.0)
    assert loop.snapshot().keyframes == 2


def test_torque_off_goes_limp_and_on_holds_where_it_is(planar):
    rig, live, loop = planar
    sim = live.simulator["main"]
    loop.set_torque(False)
    wait_until(lambda: loop.snapshot().state == "limp", what="limp")
    assert not any(sim.servo(s.id).torque_enabled for s in rig.servos.values())
    since = len(sim.log_records)
    moved = sim.servo(1).position + 200
    sim.servo(1).push(200)
    wait_until(lambda: abs(live.limits["j1"].to_ticks(loop.snapshot().present["j1"]) - moved) <= 3,
               what="the view follows a hand-moved joint")
    assert goal_writes(sim, since) == []
    loop.set_torque(True)
    wait_until(lambda: loop.snapshot().state == "streaming", what="torque back on")
    wait_until(lambda: loop.snapshot().frames > 0, what="frames")
    assert abs(live.limits["j1"].to_ticks(loop.snapshot().targets["j1"]) - moved) <= 3   # holds where it is


def test_an_effector_drag_solves_ik_and_the_servos_follow(planar):
    rig, live, loop = planar
    sim = live.simulator["main"]
    target = [8.0, 4.0, 0.0]                        # reachable by the 5-4-2 chain from (0, 6)
    assert loop.drag_effector("tip", target)
    q = loop.target_q()
    assert rig.skeleton.frame(q, "tip")[:3, 3] == pytest.approx(target, abs=1e-3)
    ticks = {s.id: live.limits[s.dof].to_ticks(loop.snapshot().targets[s.dof]) for s in rig.servos.values()}
    wait_until(lambda: all(abs(sim.servo(i).position - t) <= 3 for i, t in ticks.items()), timeout=15,
               what="the servos at the IK solution")
    with pytest.raises(UnknownNameError):
        loop.drag_effector("hand", target)
