"""Field safety 8 and 9: ``close()`` from two threads runs one exit sequence; the slew limit holds at the
time goals actually reach the bus, however late a frame goes out."""
from __future__ import annotations

import dataclasses
import random
import threading
import time

import pytest

import puppet
from puppet.errors import SafetyError
from puppet.safety import MAX_STEP

from field_helpers import RIGS, slew_violations, spy_goals

pytestmark = pytest.mark.timeout(90)


def _backtrack(seen, bus, sid):
    """How far [ticks] the goals of one servo ever came back from the furthest point reached in their main
    direction (0 for one monotone ramp; two interleaved ramps go back and forth)."""
    goals = [g for _, b, i, g, _ in seen if b == bus and i == sid]
    sign = 1 if goals[-1] >= goals[0] else -1
    furthest, worst = goals[0], 0
    for g in goals:
        furthest = max(furthest, g) if sign > 0 else min(furthest, g)
        worst = max(worst, abs(furthest - g))
    return worst


def test_two_threads_closing_run_one_exit_sequence():
    # a patient Bus Watchdog (2.54 s, the register's largest): what is checked is one exit sequence, not
    # the keepalive, whose worst idle gap (half the 0.5 s watchdog) a loaded CI machine once stretched past it
    rig = puppet.load_rig(RIGS / "marionette.yaml")
    rig = dataclasses.replace(rig, safety=dataclasses.replace(rig.safety, watchdog=2.54))
    live = puppet.connect(rig, start=True)
    dof = "right_elbow"
    s = rig.servos[dof]
    live.move_to({dof: live.limits[dof].lower * 0.8}, 0.0)
    seen = spy_goals(live)
    barrier = threading.Barrier(2)
    errors = []

    def closer():
        barrier.wait()
        try:
            live.close()
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)
    threads = [threading.Thread(target=closer) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not errors and live.closed
    assert _backtrack(seen, s.bus, s.id) <= 10            # one ramp, not two interleaved
    assert not slew_violations(seen, live, s.bus, s.id)
    assert not live.problems()


def test_closing_while_another_thread_streams_stops_the_stream_first():
    rig = puppet.load_rig(RIGS / "marionette.yaml")
    live = puppet.connect(rig, start=True)
    dof = "right_elbow"
    s = rig.servos[dof]
    seen = spy_goals(live)
    lim = live.limits[dof]
    outcome = {}

    def streamer():
        try:
            live.stream(lambda t: {dof: lim.lower * 0.8 if int(t) % 2 == 0 else lim.upper * 0.8}, 50.0)
        except SafetyError as exc:
            outcome["error"] = str(exc)
    th = threading.Thread(target=streamer)
    th.start()
    time.sleep(1.5)
    live.close()
    th.join(timeout=30)
    assert "closing" in outcome.get("error", "") or "closed" in outcome.get("error", "")
    assert not slew_violations(seen, live, s.bus, s.id)


def test_slew_is_limited_at_the_time_goals_reach_the_bus():
    rig = puppet.load_rig(RIGS / "seed_planar.yaml")
    live = puppet.connect(rig, start=True)
    rng = random.Random(7)
    arrivals = []
    try:
        bus_name, bus = next(iter(live.buses.items()))
        original = bus.sync_write

        def late(register, values):
            if register == "goal_position":
                time.sleep(rng.uniform(0.0, 0.015))      # the frame is held up on its way out
                t = live.now()
                for sid, v in values.items():
                    arrivals.append((t, sid, int(v)))
            return original(register, values)
        bus.sync_write = late
        dof = next(iter(rig.servos))
        lim = live.limits[dof]
        # a target far away, flipping: the goal moves at max_velocity all the time
        live.stream(lambda t: None if t > 2.0 else {dof: lim.upper if int(t / 0.7) % 2 == 0 else lim.lower},
                    50.0, read_back=False)
    finally:
        live.close()
    sid = rig.servos[dof].id
    per_rad = abs(lim.mapping.scale)
    mine = [(t, v) for t, i, v in arrivals if i == sid]
    worst = 0.0
    for (t0, g0), (t1, g1) in zip(mine, mine[1:]):
        dt = min(t1 - t0, MAX_STEP)
        if dt > 0:
            worst = max(worst, (abs(g1 - g0) - 1) / per_rad / dt)
    assert worst <= lim.max_velocity * 1.02, f"{worst / lim.max_velocity:.2f} x max_velocity at arrival"
