"""look_at: gaze error <= 1 deg at reachable rest targets, weights, redistribution at limits, vergence,
saccade vs smooth pursuit; on the simulator, from what the servos received (traffic log)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import puppet
from puppet.guiding.gaze import GazeSolver
from puppet.motion import compile_script, load_script, Player
from puppet.motion.runner import run_timeline

from guiding_helpers import received, ticks_to_q

EYES = ("eyes", "left_eye", "right_eye")
#: visitor positions within reach of the chain [m] (head base frame; the eyes are at z = 0.16)
TARGETS = [(0.8, 0.2, 0.3), (0.5, -0.3, 0.0), (0.3, 0.05, 0.2), (1.5, 0.0, 0.16), (0.6, 0.45, 0.5),
           (0.4, -0.5, 0.35)]


def _err_deg(solver, q, point, frame):
    return math.degrees(solver.angle_error(q, np.array(point), frame))


@pytest.mark.parametrize("point", TARGETS)
def test_rest_solution_points_every_eye_at_the_target(head, point) -> None:
    solver = GazeSolver(head.skeleton, head.guiding.gaze)
    q = solver.aim(head.rest(), np.array(point))
    assert head.skeleton.within_limits(q)
    for frame in EYES:
        assert _err_deg(solver, q, point, frame) <= 1.0


def test_weights_split_the_gaze_angle(head) -> None:
    sk = head.skeleton
    solver = GazeSolver(sk, head.guiding.gaze)
    q = solver.solve(head.rest(), np.array([0.8, 0.25, 0.3]))
    pan = q[sk.index("eyes.pan")], q[sk.index("neck.pan")]
    tilt = q[sk.index("eyes.tilt")], q[sk.index("neck.tilt")]
    # eyes 60 %, neck 40 % of the angle (the two axes are parallel at these angles, so the sums add)
    assert pan[0] / (pan[0] + pan[1]) == pytest.approx(0.6, abs=0.02)
    assert tilt[0] / (tilt[0] + tilt[1]) == pytest.approx(0.6, abs=0.02)


def test_a_stage_at_its_limit_passes_the_rest_to_the_next(head) -> None:
    sk = head.skeleton
    solver = GazeSolver(sk, head.guiding.gaze)
    point = np.array([0.1, 0.8, 0.16])                      # ~80 deg to the left: 60 % is past the eyes' 35
    q = solver.solve(head.rest(), point)
    eyes_pan, neck_pan = q[sk.index("eyes.pan")], q[sk.index("neck.pan")]
    assert eyes_pan == pytest.approx(sk.upper[sk.index("eyes.pan")], abs=1e-9)
    assert math.degrees(neck_pan) > 0.4 * 80                # more than its own share
    assert _err_deg(solver, q, point, "eyes") <= 1.0
    # and back: past the neck's 90 deg the rest goes back to the eyes... both at their limits, error remains
    far = solver.solve(head.rest(), np.array([-0.5, 0.05, 0.16]))
    assert far[sk.index("neck.pan")] == pytest.approx(sk.upper[sk.index("neck.pan")])
    assert far[sk.index("eyes.pan")] == pytest.approx(sk.upper[sk.index("eyes.pan")])
    assert head.skeleton.within_limits(far)


def test_eyes_converge_more_on_nearer_points(head) -> None:
    sk = head.skeleton
    solver = GazeSolver(sk, head.guiding.gaze)
    left, right = sk.index("left_eye"), sk.index("right_eye")
    vergence = []
    for dist in (2.0, 0.8, 0.35, 0.2):
        p = np.array([0.06 + dist, 0.0, 0.16])
        q = solver.aim(head.rest(), p)
        assert q[left] < 0 < q[right]                      # each eye turns inwards
        vergence.append(math.degrees(q[right] - q[left]))
        for frame in EYES[1:]:
            assert _err_deg(solver, q, p, frame) <= 1.0
    assert vergence == sorted(vergence)
    # hand computation: each eye is 3 cm off the midline: 2 atan(0.03 / d)
    assert vergence[-1] == pytest.approx(2 * math.degrees(math.atan2(0.03, 0.2)), abs=0.5)


def _hold_script(points, hold=1.6):
    keys, t = [], 0.0
    for p in points:
        keys.append(f"{{at: {t:g}, point: {list(p)}, interp: linear}}")
        keys.append(f"{{at: {t + hold:g}, point: {list(p)}, interp: linear}}")
        t += hold + 0.02
    return ("rig: {rigs}/animatronic_head.yaml\nrate: 50\nduration: " + f"{t:g}" + "\ntracks:\n  - name: look\n"
            "    look_at: {path: [" + ", ".join(keys) + "]}\n")


@pytest.mark.timeout(120)
def test_on_the_simulator_the_servos_point_every_eye_at_each_rest_target(head, write_script) -> None:
    hold = 1.6
    tl = compile_script(load_script(write_script(_hold_script(TARGETS, hold))), head)
    solver = GazeSolver(head.skeleton, head.guiding.gaze)
    with puppet.connect(head, virtual_time=True) as live:
        log = run_timeline(tl, head, live)
        times, ticks, col = received(live, head)
        limits = live.limits
    # no DoF ever past its limit: every goal tick any servo received
    for d, k in col.items():
        seen = ticks[:, k][np.isfinite(ticks[:, k])]
        assert limits[d].tick_lo <= seen.min() and seen.max() <= limits[d].tick_hi, d
    # at the end of each hold, the received goals aim each eye within 1 deg
    t0 = log.sent_at[0]
    for n, p in enumerate(TARGETS):
        t_end = t0 + (n + 1) * (hold + 0.02) - 0.05
        row = ticks[np.searchsorted(times, t_end) - 1]
        q = ticks_to_q(live, head, row, col)
        for frame in EYES:
            assert _err_deg(solver, q, p, frame) <= 1.0, (p, frame)
    stats_clamped = sum(1 for c in log.clamped if c)
    assert stats_clamped == 0


def test_a_jump_is_a_saccade_at_eye_speed_the_neck_follows_slower(head, write_script) -> None:
    text = ("rig: {rigs}/animatronic_head.yaml\nrate: 100\nduration: 3\ntracks:\n  - name: look\n"
            "    look_at: {path: [{at: 0, point: [1, 0.5, 0.16]}, {at: 1, point: [1, 0.5, 0.16], interp: linear},"
            " {at: 1.01, point: [1, -0.5, 0.16], interp: linear}, {at: 3, point: [1, -0.5, 0.16]}]}\n")
    tl = compile_script(load_script(write_script(text)), head)
    sk = head.skeleton
    frames = Player(tl, sk, head.rest()).frames()
    q = np.array([f.q for f in frames])
    t = np.array([f.t for f in frames])
    v = np.diff(q, axis=0) / np.diff(t)[:, None]
    after = t[1:] > 1.0
    e, n = sk.index("eyes.pan"), sk.index("neck.pan")
    vmax_eye = head.safety.max_velocity["eyes.pan"]
    assert np.abs(v[after, e]).max() >= 0.7 * vmax_eye            # the eyes jump at (0.75 x) their speed
    assert np.abs(v[after, e]).max() <= vmax_eye + 1e-9
    assert np.abs(v[after, n]).max() < 0.7 * np.abs(v[after, e]).max()
    # the eyes arrive first: when the eyes' gaze reaches the target the neck is still far from its share
    solver = GazeSolver(sk, head.guiding.gaze)
    err = np.array([_err_deg(solver, qq, (1, -0.5, 0.16), "eyes") for qq in q])
    k_on = int(np.argmax((t > 1.0) & (err < 1.0)))
    rest = solver.solve(q[k_on], np.array([1, -0.5, 0.16]))
    assert abs(q[k_on, n] - rest[n]) > math.radians(3)
    assert err[-1] < 0.2
    assert len(tl.tracks[0].saccades) >= 1 and 1.0 <= tl.tracks[0].saccades[0] <= 1.05


def test_a_slowly_moving_target_is_pursued_without_saccades(head, write_script) -> None:
    text = ("rig: {rigs}/animatronic_head.yaml\nrate: 50\nduration: 6\ntracks:\n  - name: look\n"
            "    look_at: {path: [{at: 0, point: [1, 0.6, 0.3]}, {at: 1, point: [1, 0.6, 0.3]},"
            " {at: 5, point: [1, -0.6, 0.1], interp: linear}, {at: 6, point: [1, -0.6, 0.1]}]}\n")
    tl = compile_script(load_script(write_script(text)), head)
    solver = GazeSolver(head.skeleton, head.guiding.gaze)
    frames = Player(tl, head.skeleton, head.rest()).frames()
    track = tl.tracks[0]
    assert track.saccades == []
    aim = [np.interp(f.t, [1, 5], [0.6, -0.6]) for f in frames]
    err = [_err_deg(solver, f.q, (1, y, np.interp(f.t, [1, 5], [0.3, 0.1])), "eyes")
           for f, y in zip(frames, aim) if 2.0 <= f.t <= 5.0]
    assert max(err) < 1.0                                    # the eyes keep the moving target in view


def test_looking_at_an_effector_the_marionette_follows_its_own_hand(write_script) -> None:
    """An effector target: the marionette watches its right hand as the arm rises. The waist also moves
    the hand, so it is left out of the look (turning it would not change where the hand is seen)."""
    rig = puppet.load_rig(puppet_rigs() / "marionette.yaml")
    text = ("rig: {rigs}/marionette.yaml\nrate: 50\nduration: 4\ntracks:\n"
            "  - {name: arm, keyframes: [{at: 0, joints: {right_shoulder.roll: -10, right_elbow: -20}},"
            " {at: 2.5, joints: {right_shoulder.roll: -80, right_elbow: -60}}]}\n"
            "  - {name: watch, look_at: {effector: right_hand}}\n")
    tl = compile_script(load_script(write_script(text)), rig)
    assert tl.tracks[1].free == [0]
    frames = Player(tl, rig.skeleton, rig.rest()).frames()
    solver = GazeSolver(rig.skeleton, rig.guiding.gaze)
    last = frames[-1].q
    hand = rig.skeleton.frame(last, "right_hand")[:3, 3]
    assert math.degrees(solver.angle_error(last, hand, "head")) <= 1.0
    assert last[rig.skeleton.index("waist")] == pytest.approx(rig.rest()[rig.skeleton.index("waist")])
    assert all(rig.skeleton.within_limits(f.q, 1e-9) for f in frames)


def test_the_marionette_waist_takes_its_share_of_a_point(write_script) -> None:
    rig = puppet.load_rig(puppet_rigs() / "marionette.yaml")
    sk = rig.skeleton
    q = GazeSolver(sk, rig.guiding.gaze).solve(rig.rest(), np.array([1.0, 0.8, 0.49]))
    yaw, waist = q[sk.index("neck.yaw")], q[sk.index("waist")]
    assert waist / (yaw + waist) == pytest.approx(0.2, abs=0.02)


def puppet_rigs():
    from guiding_helpers import RIGS

    return RIGS
