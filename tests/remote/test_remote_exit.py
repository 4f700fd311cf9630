"""A client of a served rig that ends — Ctrl-C, SIGTERM, an exception, mid-motion — never makes the rig jump:
its motion ends on the daemon after the current frame, and the daemon brakes each DoF to a stop within its
``max_acceleration`` (the safety layer's own braking, from the goals' velocity when the motion ended), then
holds there (torque on, frames still going), checked on the traffic log and on every frame the safety layer
computed; the verdict says the daemon holds the rig."""
from __future__ import annotations

import _thread
import math
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

import puppet
from puppet.safety import limits_from_rig

from remote_helpers import (REPO, RIGS, check_braked, check_braked_log, check_invariants, free_port, held_in_last,
                            wait_for)

pytestmark = pytest.mark.timeout(180)
ARM3 = REPO / "tests" / "bus" / "rigs" / "arm3.yaml"
PLANAR = RIGS / "seed_planar.yaml"
ENV = {**os.environ, "PYTHONUNBUFFERED": "1", "OPENBLAS_NUM_THREADS": "1"}


def _spy(daemon, monkeypatch, dof):
    """Every frame the daemon's safety layer computes from now on: (t, goal of ``dof``, its target or None)."""
    frames = []
    step = daemon.live.safety.step

    def spy(target, t):
        frame = step(target, t)
        frames.append((t, frame.goals[dof], target.get(dof)))
        return frame
    monkeypatch.setattr(daemon.live.safety, "step", spy)
    return frames


def _sim_goals(sim, since=0):
    return [(r["t"], int(k), v) for r in sim.log_records[since:] if r.get("register") == "goal_position"
            and r.get("values") for k, v in r["values"].items() if isinstance(v, int)]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_streaming_client_stopped_by_a_signal_leaves_the_rig_holding_where_it_is(daemon_proc, sig):
    pytest.importorskip("pythonosc")
    from puppet.puppeteering.osc import send
    rig = puppet.load_rig(PLANAR)
    d = daemon_proc(PLANAR, "planar")
    lim = limits_from_rig(rig)["j1"]
    start, aim = lim.to_ticks(0.0), lim.to_ticks(math.radians(150))
    osc = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "puppet", "live", str(PLANAR), "--port",
                             f"zenoh:planar@{d.endpoint}", "--osc", f"127.0.0.1:{osc}"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=ENV)
    try:
        assert "listening for OSC" in proc.stdout.readline()
        send("127.0.0.1", osc, "/puppet/joint/j1", 150.0)         # 1.7 s at the rig's 90 deg/s
        wait_for(lambda: any(s == 1 and abs(v - start) > 100 for _, s, v in d.goals()), "j1 on its way")
        before = d.records()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == (130 if sig == signal.SIGINT else 128 + sig), err
    assert "(the daemon holds the rig)" in err, err
    mark = d.records()
    time.sleep(0.8)
    values, writes = held_in_last(d.goals(since=mark), 0.6)
    assert all(len(v) == 1 for v in values.values()), values      # holding: one goal per servo
    assert writes >= 3 * 15                                       # frames still going (Bus Watchdog fed)
    held = next(iter(values[1]))
    assert start + 100 < held < aim                               # stopped short of the aim: no jump to it
    assert check_braked_log(d.goals(since=before), lim, 1) > 10   # braked to that stop within the limit
    check_invariants(d.goals(), rig)                              # no step beyond the slew limit, ever
    with puppet.connect(rig, f"zenoh:planar@{d.endpoint}") as live:
        assert live.problems() == [] and live.published(max_age=2.0).torque


def test_ctrl_c_during_a_remote_move_halts_it_and_the_rig_brakes_then_holds(fs, served, monkeypatch):
    rig = puppet.load_rig(ARM3)
    daemon, ep = served(rig)
    sim = daemon.live.simulator["main"]
    lim = limits_from_rig(rig)["shoulder"]
    with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live:
        live.move_to({"shoulder": 0.0}, 0.3)
        mark = len(sim.log_records)
        frames = _spy(daemon, monkeypatch, "shoulder")
        timer = threading.Timer(0.6, _thread.interrupt_main, args=(signal.SIGINT,))
        timer.start()
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            live.move_to({"shoulder": math.radians(80)}, 3.0)      # Ctrl-C 0.6 s into a 3 s move
        assert time.monotonic() - t0 < 2.0
        time.sleep(0.8)
        goals = _sim_goals(sim, mark)
        values, writes = held_in_last(goals, 0.5)
        assert all(len(v) == 1 for v in values.values()), values
        assert lim.to_ticks(0.0) < next(iter(values[1])) < lim.to_ticks(math.radians(40))   # halted early
        assert live.published().mode == "idle" and live.problems() == []
    v0, braking = check_braked(frames, lim)       # from well under way: braked over several frames
    assert v0 > 0.3 and braking >= 2, (v0, braking)
    assert check_braked_log(goals, lim, 1) > 0
    check_invariants(_sim_goals(sim), rig)


def test_an_exception_in_a_stream_or_a_with_block_leaves_the_rig_braked_and_holding(fs, served, monkeypatch):
    rig = puppet.load_rig(ARM3)
    daemon, ep = served(rig)
    sim = daemon.live.simulator["main"]
    lim = limits_from_rig(rig)["shoulder"]

    with pytest.raises(RuntimeError):
        with puppet.connect(rig, f"zenoh:{daemon.name}@{ep}") as live:
            q0 = live.read_positions()["shoulder"]

            def source(t):
                if t > 0.5:
                    raise ValueError("the source broke")
                return {"shoulder": q0 + 2.0 * t}                 # 2 rad/s when it breaks
            mark = len(sim.log_records)
            frames = _spy(daemon, monkeypatch, "shoulder")
            with pytest.raises(ValueError, match="the source broke"):
                live.stream(source, rate=50)
            time.sleep(0.9)                                       # the brake from 2 rad/s, then 0.5 s held
            values, _ = held_in_last(_sim_goals(sim, mark), 0.5)
            assert all(len(v) == 1 for v in values.values()), values
            v0, braking = check_braked(frames, lim)               # braked from 2 rad/s, not cut
            assert v0 > 1.5 and braking >= 5, (v0, braking)
            assert check_braked_log(_sim_goals(sim, mark), lim, 1) > 0.9 * abs(lim.mapping.scale)
            live.publish_target({"shoulder": -0.3})               # outside a stream: followed while fresh
            raise RuntimeError("the client's own code broke")
    assert live.closed
    time.sleep(rig.network.timeout + 0.8)                         # the target went stale: the deadman holds
    goals = _sim_goals(sim)
    values, writes = held_in_last(goals, 0.5)
    assert all(len(v) == 1 for v in values.values()) and writes >= 3 * 15
    assert daemon.deadman_trips == 1
    check_invariants(goals, rig)
