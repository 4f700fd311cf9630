"""IK ahead (``puppet.motion.ahead``): a run's frames evaluated before the start, stretches of IK frames in
``solve_ik_batch`` calls -- the same frames as the per-frame ``Player``, the same IK failures, the same goals
on the wire."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import puppet
from puppet.cli import main
from puppet.motion import compile_script, load_script, load_timeline
from puppet.motion.ahead import plan_frames, run_times
from puppet.motion.player import FRAME_IK_OPTIONS, Player
from puppet.motion.runner import run_timeline
from puppet.motion.stats import summarize

from motion_helpers import Q_TOL, assert_same_frames
from goal_spy import goal_writes

SCRIPTS = Path(__file__).resolve().parents[2] / "configs" / "scripts"
IK_SCRIPTS = ["so101_pick", "planar_square", "marionette_routine"]   # the shipped scripts with IK steps

# a pose keyframe track on the left hand (absolute targets: one stretch), a set track shaping a chain DoF
# (a fixed null-space rest), an add track on the locked waist and on a chain DoF (offsets that change the
# locked value and the rest every frame)
SYNTHETIC = """rate: 50
duration: 3
tracks:
  - name: shape
    keyframes:
      - {at: 0, joints: {left_shoulder.yaw: 0}}
      - {at: 3, joints: {left_shoulder.yaw: 25}}
  - name: reach
    ik_lock: [waist]
    keyframes:
      - {at: 0, effectors: {left_hand: {position: [0.03, 0.163, 0.06], rpy: [8, 19, 9]}}}
      - {at: 1.5, effectors: {left_hand: {position: [0.18, 0.21, 0.12], rpy: [7, -11, 18]}}}
      - {at: 3, effectors: {left_hand: {position: [0.10, 0.19, 0.09], rpy: [7, 4, 13]}}}
  - name: sway
    mode: add
    keyframes:
      - {at: 0, joints: {waist: 0, left_shoulder.pitch: 0}}
      - {at: 1.5, joints: {waist: 4, left_shoulder.pitch: 5}}
      - {at: 3, joints: {waist: 0, left_shoulder.pitch: 0}}
"""
# absolute hand targets, the middle one out of reach: IK misses on a stretch of frames
UNREACHABLE = """rate: 50
rig: {rigs}/so101_arm.yaml
tracks:
  - name: reach
    keyframes:
      - {at: 0, effectors: {tool: {position: [0.24, 0.10, 0.12]}}}
      - {at: 0.8, effectors: {tool: {position: [0.9, 0.0, 0.3]}}}
      - {at: 1.6, effectors: {tool: {position: [0.24, -0.10, 0.12]}}}
"""


def _both(tl, rig, ik_options=None):
    """(per-frame frames, planned frames, plan stats) at the script's frame times."""
    times = run_times(tl.duration, tl.rate)
    per_frame = Player(tl, rig.skeleton, rig.rest(), ik_options).frames(times)
    plan = plan_frames(Player(tl, rig.skeleton, rig.rest(), ik_options), times, tl.rate)
    return per_frame, plan.frames, plan.stats


@pytest.mark.parametrize("name", IK_SCRIPTS)
def test_planned_frames_equal_the_per_frame_player_on_the_shipped_ik_scripts(name: str) -> None:
    tl, rig = load_timeline(SCRIPTS / f"{name}.yaml")
    a, b, st = _both(tl, rig)
    assert_same_frames(a, b, rig.skeleton)
    ik = sum(1 for f in a if f.ik is not None)
    assert st.ik_frames == ik > 100
    assert st.mismatches == 0
    assert st.batched == ik                  # every IK frame of these scripts came out of a batch ...
    assert 1 <= st.batches <= ik / 20        # ... in a handful of stretches (one per IK step or so)


def test_planned_frames_equal_the_per_frame_player_with_poses_layers_and_locked_offsets(
        write_script, marionette) -> None:
    tl = compile_script(load_script(write_script(SYNTHETIC)), marionette)
    a, b, st = _both(tl, marionette)
    assert_same_frames(a, b, marionette.skeleton)
    assert st.ik_frames == len(a) == 151 and st.mismatches == 0
    assert st.batches == 1 and st.batched == 151            # absolute keyframes: one stretch
    assert all(f.ik is not None and f.ik.converged for f in b)
    # the layers did reach IK: the locked waist moved with the sway, the shaped DoF is not IK's alone
    w = marionette.skeleton.index("waist")
    assert np.ptp([f.q[w] for f in b]) > np.radians(3)


def test_planned_frames_equal_the_per_frame_player_on_the_numpy_path(write_script, marionette) -> None:
    tl = compile_script(load_script(write_script(SYNTHETIC.replace("duration: 3", "duration: 0.5"))), marionette)
    a, b, st = _both(tl, marionette, {**FRAME_IK_OPTIONS, "backend": "numpy"})
    assert_same_frames(a, b, marionette.skeleton)
    assert st.batched == st.ik_frames == 26 and st.mismatches == 0


def test_ik_failures_are_the_same_frames_as_per_frame_and_counted_by_the_run(write_script, so101) -> None:
    tl = compile_script(load_script(write_script(UNREACHABLE)), so101)
    a, b, st = _both(tl, so101)
    assert_same_frames(a, b, so101.skeleton)
    missed = [f.t for f in b if not f.ik.converged]
    assert 5 <= len(missed) < len(b) - 20 and st.batched > 0
    logs = {}
    for ahead in (False, True):
        with puppet.connect(so101, virtual_time=True) as live:
            logs[ahead] = run_timeline(tl, so101, live, ahead=ahead)
    assert logs[True].ik_converged == logs[False].ik_converged
    s_ahead, s_frame = summarize(logs[True], tl, so101), summarize(logs[False], tl, so101)
    assert s_ahead.ik_failures == s_frame.ik_failures == len(missed)
    assert s_ahead.max_ik_error_m == pytest.approx(s_frame.max_ik_error_m, abs=1e-9)


@pytest.mark.timeout(120)
def test_the_cli_reports_batched_ik_failures_as_before(write_script, capsys) -> None:
    path = write_script(UNREACHABLE)
    assert main(["run", str(path), "--fast", "--no-plot", "--quiet"]) == 1
    out = "".join(capsys.readouterr())
    assert "IK missed its tolerance on" in out and "--allow-ik-failures" in out
    assert "IK ahead: 81 frames evaluated before the start" in out
    assert main(["run", str(path), "--fast", "--no-plot", "--quiet", "--allow-ik-failures"]) == 0
    assert "puppet run: OK" in "".join(capsys.readouterr())


@pytest.mark.timeout(120)
def test_the_traffic_log_of_a_run_is_the_same_as_per_frame(so101) -> None:
    """What reached the servos (the simulator's traffic log), and what the safety layer clamped or
    slew-limited, is the same with the frames planned ahead as with the per-frame player."""
    tl, rig = load_timeline(SCRIPTS / "so101_pick.yaml")
    out = {}
    for ahead in (False, True):
        with puppet.connect(rig, virtual_time=True) as live:
            mark = len(live.simulator["arm"].log_records)
            log = run_timeline(tl, rig, live, ahead=ahead)
            writes = [(sid, tick) for _, sid, tick in goal_writes(live.simulator["arm"], mark)]
        out[ahead] = (log, writes)
    (la, wa), (lb, wb) = out[False], out[True]
    assert lb.plan is not None and lb.plan.batched == 360 and la.plan is None
    assert len(wa) > 2000 and wa == wb
    assert la.clamped == lb.clamped and la.slew_limited == lb.slew_limited
    # (the per-frame player samples at the virtual clock's times, k / rate to within 1e-15 s)
    assert la.t == pytest.approx(lb.t, abs=1e-12)
    assert np.abs(la.array("goals") - lb.array("goals")).max() <= Q_TOL
    assert np.abs(la.array("commanded") - lb.array("commanded")).max() <= Q_TOL


@pytest.mark.timeout(60)
def test_a_real_time_run_streams_the_planned_frames_in_their_slots(write_script, so101) -> None:
    tl = compile_script(load_script(write_script(UNREACHABLE.replace("0.9, 0.0, 0.3", "0.26, 0.0, 0.16"))), so101)
    with puppet.connect(so101) as live:
        log = run_timeline(tl, so101, live, lead_in=False)
    assert log.plan is not None and log.plan.batched == log.plan.ik_frames == 81
    grid = run_times(tl.duration, tl.rate)
    assert set(log.t) <= set(grid.tolist())           # every frame sent is a planned grid frame
    assert log.t == sorted(log.t) and log.t[-1] == grid[-1]
    assert summarize(log, tl, so101).ik_failures == 0


def test_a_fixed_rest_in_the_ik_options_is_kept_for_every_batched_frame(write_script, marionette) -> None:
    tl = compile_script(load_script(write_script(SYNTHETIC.replace("duration: 3", "duration: 1"))), marionette)
    rest = marionette.rest() + 0.3                   # partly outside the limits: clipped alike on both paths
    a, b, st = _both(tl, marionette, {**FRAME_IK_OPTIONS, "rest": rest})
    assert_same_frames(a, b, marionette.skeleton)
    assert st.batched == st.ik_frames == 51 and st.mismatches == 0


def test_a_frame_the_batch_did_not_foresee_is_solved_per_frame_and_the_rest_rebatched(
        write_script, marionette, monkeypatch) -> None:
    from puppet.motion import ahead
    tl = compile_script(load_script(write_script(SYNTHETIC.replace("duration: 3", "duration: 1"))), marionette)
    take = ahead._Stretch.take
    monkeypatch.setattr(ahead._Stretch, "take",
                        lambda self, row, *a: None if self.start + row == 20 else take(self, row, *a))
    a, b, st = _both(tl, marionette)
    assert_same_frames(a, b, marionette.skeleton)
    assert st.mismatches == 1 and st.batches == 2 and st.batched == st.ik_frames - 1 == 50


def test_ctrl_c_while_planning_is_an_interrupted_run_with_no_frame_sent(write_script, so101, monkeypatch) -> None:
    from puppet.motion import runner

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(runner, "plan_frames", interrupted)
    tl = compile_script(load_script(write_script(UNREACHABLE)), so101)
    with puppet.connect(so101, virtual_time=True) as live:
        mark = len(live.simulator["arm"].log_records)
        log = run_timeline(tl, so101, live)
        assert goal_writes(live.simulator["arm"], mark) == []
    assert log.interrupted and log.t == []
    stats = summarize(log, tl, so101)
    assert stats.interrupted and stats.frames == 0
