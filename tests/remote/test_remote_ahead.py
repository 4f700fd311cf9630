"""A daemon's script run plans IK scripts ahead exactly as ``puppet run`` does (``puppet.motion.ahead``): the
frames are evaluated before the start, the IK of stretches of absolute targets in ``solve_ik_batch`` calls, and
no IK (no ``Player.frame``) runs inside a live frame on the daemon; the frames equal the local run's."""
from __future__ import annotations

import numpy as np
import pytest

import puppet
from puppet.motion import load_timeline
from puppet.motion.ahead import run_times
from puppet.motion.player import Player
from puppet.motion.runner import run_timeline

from remote_helpers import REPO, check_invariants

pytestmark = pytest.mark.timeout(120)
# planar_square's first edges, shortened (played in real time): an absolute IK step, then offsets (which read
# the state: the stretch ends there)
SQUARE = """name: short_square
rig: {rig}
rate: 50
tracks:
  - name: tip
    steps:
      - {{pose: seed, duration: 0.2}}
      - {{ik: {{tip: {{position: [8, 3, 0]}}}}, duration: 0.6}}
      - {{ik: {{tip: {{offset: [2, 0, 0]}}}}, duration: 0.5, interp: linear}}
      - {{ik: {{tip: {{offset: [0, 2, 0]}}}}, duration: 0.5, interp: linear}}
"""


@pytest.fixture
def script(tmp_path):
    p = tmp_path / "short_square.yaml"
    p.write_text(SQUARE.format(rig=REPO / "configs" / "rigs" / "seed_planar.yaml"))
    return p


def test_a_served_ik_script_streams_the_frames_a_local_run_plans(fs, served, monkeypatch, script):
    from puppet.remote.client import Remote
    tl, rig = load_timeline(script)
    with puppet.connect(rig, virtual_time=True) as local:      # the local run: every grid frame, in order
        log = run_timeline(tl, rig, local)
    assert log.plan is not None and log.plan.batched == log.plan.ik_frames == 81 and log.plan.batches == 3
    local_q = np.array(log.q)

    daemon, ep = served(rig)
    streamed: list[dict[str, float]] = []
    step = daemon.live.safety.step

    def spy(target, t):                        # what the run hands the safety layer, frame by frame
        if daemon._mode == "run":
            streamed.append(dict(target))
        return step(target, t)
    monkeypatch.setattr(daemon.live.safety, "step", spy)
    calls = {"run": 0}
    frame = Player.frame

    def counted(self, t):                      # a frame evaluated (IK solved) while the run streams
        calls["run"] += daemon._mode == "run"
        return frame(self, t)
    monkeypatch.setattr(Player, "frame", counted)

    with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live:
        remote = Remote(live.session, daemon.name)
        remote.ask("run", timeout=60, script=script.read_text(), file=str(script), run="sq")
        result = remote.ask("result", timeout=60, run="sq", wait=50)
    assert result["played"] and not result["stopped"] and result["problems"] == []
    plan = daemon._runs["sq"].plan
    assert plan is not None and result["plan"]["ik_frames"] == log.plan.ik_frames
    assert result["plan"]["batched"] == 81 and result["plan"]["batches"] == 3 and result["plan"]["mismatches"] == 0
    # the daemon's planned frames are the local run's frames (the same grid, the same start positions)
    assert len(plan.frames) == len(log.t)
    assert np.array_equal(plan.times, run_times(tl.duration, tl.rate))
    assert np.abs(np.array([f.q for f in plan.frames]) - local_q).max() <= 1e-12
    # every frame the run streamed is a planned grid frame, in order, ending on the last one; no IK meanwhile
    assert calls["run"] == 0 and len(streamed) == result["frames"] > 0.8 * len(plan.frames)
    dofs = rig.driven_dofs()
    cols = [rig.skeleton.index(d) for d in dofs]
    k = 0
    for target in streamed:
        row = np.array([target[d] for d in dofs])
        while k < len(local_q) and not np.array_equal(row, local_q[k, cols]):
            k += 1
        assert k < len(local_q), "a streamed frame that the local run does not have (or out of order)"
    assert k == len(local_q) - 1
    sim = daemon.live.simulator["main"]
    check_invariants([(r["t"], int(s), v) for r in sim.log_records if r.get("register") == "goal_position"
                      and r.get("values") for s, v in r["values"].items()], rig)


def test_the_daemon_keeps_its_frames_going_while_it_plans(fs, served, monkeypatch, script):
    """Planning runs beside the worker: the rig holds with frames still going (Bus Watchdog fed, state
    published) however long it takes; a plan that fails is the run's error, and nothing of it is played."""
    import time

    from puppet.errors import SafetyError
    from puppet.motion import ahead
    from puppet.remote.client import Remote
    tl, rig = load_timeline(script)
    daemon, ep = served(rig)
    sim = daemon.live.simulator["main"]
    plan_frames = ahead.plan_frames
    window = {}

    def slow(*a, **k):                         # a long plan: 0.6 s
        window["start"] = time.monotonic()
        time.sleep(0.6)
        out = plan_frames(*a, **k)
        window["end"] = time.monotonic()
        return out
    monkeypatch.setattr(ahead, "plan_frames", slow)
    with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live:
        remote = Remote(live.session, daemon.name)
        mark = len(sim.log_records)
        remote.ask("run", timeout=60, script=script.read_text(), file=str(script), run="sq")
        seen = live.published(max_age=0.2)
        assert seen is not None                # state kept coming while it planned
        assert remote.ask("result", timeout=60, run="sq", wait=50)["played"]

        def broken(*a, **k):
            raise SafetyError("planning failed here")
        monkeypatch.setattr(ahead, "plan_frames", broken)
        with pytest.raises(SafetyError, match="planning failed here"):
            remote.ask("run", timeout=60, script=script.read_text(), file=str(script), run="bad")
        assert live.published(max_age=0.5).mode == "idle"
    assert window["end"] - window["start"] >= 0.6
    times = [r["t"] for r in sim.log_records[mark:] if r.get("register") == "goal_position"]
    assert len(times) > 90
    assert max(b - a for a, b in zip(times, times[1:])) < 0.1     # no gap in the goals, planning or not
