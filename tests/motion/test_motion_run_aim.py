"""`puppet run`'s summary for aim (point_at) targets: the IK line gives the aim angle error besides the
position error, checked against the nose's angle recomputed from the run's frames by forward kinematics."""
from __future__ import annotations

import json
import math
import re

import numpy as np

import puppet
from puppet.cli import main
from puppet.motion import compile_script, load_script
from puppet.motion import runner
from puppet.motion.ahead import plan_frames
from puppet.motion.runner import run_timeline
from puppet.motion.stats import summarize

from motion_helpers import RIGS

#: a reachable point, then one straight up past the neck's tilt limit (IK misses it by degrees)
SCRIPT = ("rig: {rigs}/animatronic_head.yaml\nrate: 50\nduration: 2.0\ntracks:\n"
          "  - name: nose\n    point_at:\n      effector: nose\n      speed: 120\n      path:\n"
          "        - {at: 0.0, point: [0.6, 0.3, 0.4]}\n"
          "        - {at: 0.9, point: [0.6, 0.3, 0.4]}\n"
          "        - {at: 1.0, point: [0.05, 0.0, 3.0]}\n")


def _aim_angle(sk, q, effector, aim) -> float:
    """Angle [rad] between ``effector``'s aimed axis (world) and the direction to ``aim``'s point (or its
    direction), by forward kinematics."""
    T = sk.frame(q, effector)
    a = T[:3, :3] @ np.asarray(aim.axis)
    d = np.asarray(aim.point) - T[:3, 3] if aim.point is not None else np.asarray(aim.direction)
    return math.atan2(float(np.linalg.norm(np.cross(a, d))), float(a @ d))


def test_the_aim_error_in_the_stats_is_the_nose_angle_recomputed_from_the_frames(write_script,
                                                                                  monkeypatch) -> None:
    head = puppet.load_rig(RIGS / "animatronic_head.yaml")
    tl = compile_script(load_script(write_script(SCRIPT)), head)
    plans = []

    def keep(*args, **kwargs):
        plans.append(plan_frames(*args, **kwargs))
        return plans[-1]
    monkeypatch.setattr(runner, "plan_frames", keep)
    with puppet.connect(head, virtual_time=True) as live:
        log = run_timeline(tl, head, live)
    stats = summarize(log, tl, head)
    sk = head.skeleton
    used = [plans[0].at(t) for t in log.t]              # the frames the stream played (virtual time: the grid)
    assert all(np.array_equal(f.q, q) for f, q in zip(used, log.q))
    worst = max(_aim_angle(sk, f.q, "nose", f.targets["nose"].aim) for f in used)
    assert stats.ik_aim_frames == len(log.t)
    assert math.degrees(worst) > 1.0                  # turning up past the tilt limit: IK misses
    assert abs(stats.max_ik_aim_error_rad - worst) < 1e-6
    assert stats.max_ik_error_m == 0.0                # an aim target has no position to miss
    assert stats.to_dict()["max_ik_aim_error_rad"] == stats.max_ik_aim_error_rad


def test_the_run_summary_prints_the_aim_angle(write_script, tmp_path, capsys) -> None:
    out_json = tmp_path / "s.json"
    rc = main(["run", str(write_script(SCRIPT)), "--fast", "--timing", "instant", "--no-plot", "--quiet",
               "--allow-ik-failures", "--stats", str(out_json)])
    out = capsys.readouterr().out
    assert rc == 0, out
    s = json.loads(out_json.read_text())
    line = next(x for x in out.splitlines() if x.strip().startswith("IK:"))
    m = re.search(r"aim \((\d+) frames\): max ([\d.]+) deg", line)
    assert m, line
    assert int(m.group(1)) == s["ik_aim_frames"] > 0
    assert float(m.group(2)) == round(math.degrees(s["max_ik_aim_error_rad"]), 2)


def test_a_script_without_aim_targets_keeps_the_position_line(capsys) -> None:
    rc = main(["run", str(RIGS.parent / "scripts" / "planar_square.yaml"), "--fast", "--no-plot", "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0, out
    line = next(x for x in out.splitlines() if x.strip().startswith("IK:"))
    assert "mm" in line and "aim" not in line
