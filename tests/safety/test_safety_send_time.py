"""The send-time slew cap with batched frame writes, checked on the simulator's traffic log (the ground truth
of what reached a servo, and when).

A frame's goals leave in one write with its position read (``Bus.batched``); the cap allows each step
``max_velocity * (t - sent)``, ``sent`` being when the previous frame's write *returned*. The in-process
simulator decodes the goals and answers the read inside that write call, so the write returns later than the
goals arrived: a DoF asked for more than ``(1 - write time / dt)`` of its limit is trimmed (by a fraction of a
tick), one asked for less is not (virtual time: the write time is exact). In real time, with the frames held
up at random, no goal in the traffic log moves more than ``max_velocity`` times the time since the previous
one (+1 tick of rounding)."""
from __future__ import annotations

import math
import random
import time
from pathlib import Path

import pytest
from goal_spy import goal_writes

import puppet
from puppet.safety import MAX_STEP

pytestmark = pytest.mark.timeout(60)
RIG = Path(__file__).parents[2] / "configs" / "rigs" / "seed_planar.yaml"


def log_violations(live, sim, dof):
    """Steps of ``dof``'s goal in the traffic log larger than ``max_velocity`` x the logged time between them
    (credited up to ``MAX_STEP``) + 1 tick; and the number of goal writes."""
    lim, sid = live.limits[dof], live.rig.servos[dof].id
    per_tick = abs(lim.mapping.scale)
    goals = [(t, v) for t, i, v in goal_writes(sim) if i == sid]
    bad = [(t0, t1, g0, g1) for (t0, g0), (t1, g1) in zip(goals, goals[1:])
           if abs(g1 - g0) > lim.max_velocity * per_tick * min(max(t1 - t0, 0.0), MAX_STEP) + 1]
    return bad, len(goals)


def write_takes(live, seconds):
    """Make every write to the in-process simulator take ``seconds`` of (virtual) time after the simulator has
    taken its bytes, as its decoding and replies do in real time."""
    sim = live.simulator["main"]
    original = sim.host_write

    def slow(ep, data, host_baud=None):
        original(ep, data, host_baud)
        live._clock.advance_to(live._clock() + seconds)
    sim.host_write = slow
    return sim


@pytest.mark.parametrize("write_ms, trimmed", [(1.0, False), (3.0, True)])
def test_the_cap_trims_only_a_dof_faster_than_the_time_left_after_the_write(write_ms, trimmed):
    """50 Hz, a smooth target peaking at 0.9 of the velocity limit (half the acceleration limit): a 1 ms write
    leaves 0.95 of the frame for the cap (never binds); a 3 ms one leaves 0.85 (binds near peak speed)."""
    rig = puppet.load_rig(RIG)
    with puppet.connect(rig, virtual_time=True) as live:
        dof = next(iter(rig.servos))
        lim = live.limits[dof]
        w = 0.5 * lim.max_acceleration / (0.9 * lim.max_velocity)
        amp, mid = 0.9 * lim.max_velocity / w, (lim.lower + lim.upper) / 2
        live.move_to({dof: mid - amp}, 0.5)
        sim = write_takes(live, write_ms / 1000.0)
        since = len(sim.log_records)
        stats = live.stream(lambda t: None if t > 2.0 else {dof: mid - amp * math.cos(w * t)}, 50.0)
        assert stats.frames >= 100
        assert bool(stats.slew_limited.get(dof)) is trimmed, stats.slew_limited
        if trimmed:
            assert stats.max_lag < math.radians(2.0)          # trims, not a stall
        bad, n = log_violations(live, sim, dof)
        assert n >= stats.frames and not bad, bad[:3]
        assert all(t >= 0 for t, _, _ in goal_writes(sim, since))


def test_real_time_batched_frames_held_up_at_random_stay_within_the_velocity_limit_in_the_traffic_log():
    """Real time, in-process simulator, position read batched with the goals: a target far beyond the limits,
    flipping sides (the goal moves at the velocity limit all the time); each frame held up 0-8 ms at random on
    its way to the bus (the simulator takes the bytes late) and its script 0-4 ms late."""
    rig = puppet.load_rig(RIG)
    rng = random.Random(11)
    with puppet.connect(rig) as live:
        dof = next(iter(rig.servos))
        sim = live.simulator["main"]
        original = sim.host_write

        def held_up(ep, data, host_baud=None):
            time.sleep(rng.uniform(0.0, 0.008))
            original(ep, data, host_baud)
        sim.host_write = held_up

        def source(t):
            if t > 1.5:
                return None
            time.sleep(rng.uniform(0.0, 0.004))
            return {dof: 10.0 if int(t / 0.6) % 2 == 0 else -10.0}
        stats = live.stream(source, 50.0)
        assert stats.frames >= 40 and stats.slew_limited.get(dof, 0) >= 20     # at the limit, not idle
        bad, n = log_violations(live, sim, dof)
        assert n >= stats.frames and not bad, bad[:3]
