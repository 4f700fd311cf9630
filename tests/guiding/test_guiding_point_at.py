"""point_at on IK aim targets: the head's nose aimed at points that jump and move, on the simulator: IK
converges on every frame (the turn included), no goal any servo received is past its limit (traffic log),
the nose ends on each point within 0.5 deg and never turns faster than the track's speed; `puppet run`
reports no IK failure."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

import puppet
from puppet.cli import main
from puppet.motion import Player, compile_script, load_script
from puppet.motion.runner import run_timeline

from guiding_helpers import received, ticks_to_q

#: points in front of the head [m] (base frame) the nose can aim at within the neck's limits
POINTS = [(0.6, 0.3, 0.4), (0.8, -0.4, 0.1), (0.5, 0.5, 0.0), (1.0, 0.0, 0.5), (0.4, -0.6, 0.3)]
HOLD = 1.2            # [s] per point
SPEED = 120.0         # [deg/s]


def _script(write_script, rate: int = 50) -> str:
    keys = []
    for n, p in enumerate(POINTS):
        keys.append(f"        - {{at: {n * HOLD:.2f}, point: {list(p)}}}")
        keys.append(f"        - {{at: {(n + 1) * HOLD - 0.1:.2f}, point: {list(p)}, interp: linear}}")
    return str(write_script("rig: {rigs}/animatronic_head.yaml\n"
                            f"rate: {rate}\nduration: {len(POINTS) * HOLD:.2f}\ntracks:\n"
                            f"  - name: nose\n    point_at:\n      effector: nose\n      speed: {SPEED}\n"
                            "      path:\n" + "\n".join(keys) + "\n"))


def _nose_error_deg(sk, q, point) -> float:
    T = sk.frame(q, "nose")
    d = np.asarray(point) - T[:3, 3]
    return math.degrees(math.atan2(np.linalg.norm(np.cross(T[:3, 0], d)), T[:3, 0] @ d))


def test_point_at_converges_every_frame_within_limits_on_the_simulator(head, write_script) -> None:
    tl = compile_script(load_script(_script(write_script)), head)
    with puppet.connect(head, virtual_time=True) as live:
        log = run_timeline(tl, head, live)
        times, ticks, col = received(live, head)
        limits = live.limits
        rows = [ticks_to_q(live, head, r, col) for r in ticks]
    ik = [c for c in log.ik_converged if c is not None]
    assert len(ik) == len(log.t) and all(ik)                 # every frame had an aim target and met it
    for d, k in col.items():                                 # no goal tick past a limit
        seen = ticks[:, k][np.isfinite(ticks[:, k])]
        assert limits[d].tick_lo <= seen.min() and seen.max() <= limits[d].tick_hi, d
    sk = head.skeleton
    t0 = log.sent_at[0]
    for n, p in enumerate(POINTS):                           # on each point at the end of its hold
        row = rows[int(np.searchsorted(times, t0 + (n + 1) * HOLD - 0.12)) - 1]
        assert _nose_error_deg(sk, row, p) <= 0.5, p
    # the commanded frames turn the nose no faster than the track's speed
    axes = np.array([sk.frame(q, "nose")[:3, 0] for q in log.q])
    steps = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", axes[1:], axes[:-1]), -1.0, 1.0)))
    assert np.max(steps) <= SPEED / tl.rate * 1.05
    assert np.max(steps) > 0.9 * SPEED / tl.rate             # (it did turn at its speed)


def test_a_point_at_run_reports_no_ik_failure(write_script, tmp_path, capsys) -> None:
    stats = tmp_path / "s.json"
    rc = main(["run", _script(write_script, rate=50), "--fast", "--no-plot", "--stats", str(stats), "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0, out
    s = json.loads(stats.read_text())
    assert s["ik_frames"] > 0 and s["ik_failures"] == 0
    assert s["clamped_frames"] == 0


def test_a_point_out_of_reach_is_reported_not_hidden(head, write_script) -> None:
    """Straight up is past the neck's 35 deg tilt: IK says it missed (the dry run counts it), and the nose
    stops at the tilt limit aiming as close as it can."""
    path = write_script("rig: {rigs}/animatronic_head.yaml\nduration: 2\ntracks:\n"
                        "  - {name: p, point_at: {effector: nose, point: [0.05, 0, 3.0], speed: 180}}\n")
    frames = Player(compile_script(load_script(path), head), head.skeleton, head.rest()).frames()
    last = frames[-1]
    assert last.ik is not None and not last.ik.converged
    tilt = head.skeleton.index("neck.tilt")
    assert last.q[tilt] == pytest.approx(head.skeleton.lower[tilt])


def test_a_point_on_the_effector_holds_its_direction(head, write_script) -> None:
    nose = head.skeleton.frame(head.rest(), "nose")[:3, 3].tolist()
    path = write_script("rig: {rigs}/animatronic_head.yaml\nduration: 0.5\ntracks:\n"
                        f"  - {{name: p, point_at: {{effector: nose, point: {nose}}}}}\n")
    frames = Player(compile_script(load_script(path), head), head.skeleton, head.rest()).frames()
    assert all(f.ik is not None and f.ik.converged for f in frames)
    np.testing.assert_allclose(frames[-1].q, head.rest(), atol=1e-9)
