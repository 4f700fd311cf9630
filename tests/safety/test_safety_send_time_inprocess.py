"""The send-time slew cap on the in-process simulator, judged on its traffic log: the quickstart's wave is
trimmed only where the limits really bind.

On a port that delivers synchronously (``sim://``) the held goals leave in a write of their own, so the cap
counts from when the simulator has taken the goals, not from after it has also answered the position read.
Each slew-limited frame of a run is sorted by replaying the safety layer with and without the cap and by
the goals' arrival times in the traffic log:
* ``limit``: the velocity/acceleration limits trim it without the cap too (the script itself);
* ``held up``: without the cap the step would exceed ``max_velocity`` x the logged time between the two
  frames' goals (they really arrived closer: the cap did its job);
* ``stamp``: the step without the cap fits in the time from the previous goals' logged arrival to this
  frame's time — the cap trimmed only because its stamp came later than the goals arrived. Those are the
  artefact; on the in-process port they are bounded by the goals' own write.
"""
from __future__ import annotations

import copy
import time
from pathlib import Path

import pytest
from goal_spy import goal_writes

import puppet
from puppet.bus import frame as wire_module
from puppet.motion import load_timeline
from puppet.motion.runner import run_timeline
from puppet.safety import MAX_STEP

pytestmark = pytest.mark.timeout(120)
WAVE = Path(__file__).parents[2] / "configs" / "scripts" / "wave.yaml"


def record_safety(live, sim, work=None):
    """Spy on ``live.safety``: a copy of its state before the first step, then every step (target, time,
    frame, how far the traffic log was) and every ``sent`` stamp, in order. ``work()`` runs after each
    step (the frame's own work before its write, in virtual time)."""
    safety = live.safety
    events: list[tuple] = []
    first: list = []
    step, sent = safety.step, safety.sent

    def spy_step(target, t):
        if not first:
            c = copy.deepcopy(safety)
            del c.step, c.sent
            first.append(c)
        f = step(target, t)
        events.append(("step", dict(target), t, f, len(sim.log_records)))
        if work is not None:
            work()
        return f

    def spy_sent(t):
        events.append(("sent", t))
        sent(t)
    safety.step, safety.sent = spy_step, spy_sent
    return first, events


def sort_trims(live, sim, first, events, offset):
    """(frame, dof, kind, fraction of the frame lost to the stamp) for every slew-limited DoF of every frame
    (see the module docstring). ``offset``: the traffic log's time minus the runtime's clock [s]."""
    records = list(sim.log_records)
    ids = {d: live.rig.servos[d].id for d in live.limits}
    replay = first[0]
    out, prev, stamp, k = [], None, None, 0
    for e in events:
        if e[0] == "sent":
            replay.sent(e[1])
            stamp = e[1]
            continue
        _, target, t, frame, n = e
        k += 1
        free = copy.deepcopy(replay)
        free._sent = None                                  # the same state, no send-time cap
        uncapped = free.step(target, t)
        assert replay.step(target, t).ticks == frame.ticks   # the replay is the run
        rec = next((r for r in records[n:] if r.get("register") == "goal_position"), None)
        if rec is not None and prev is not None and stamp is not None:
            t0, frame0, rec0 = prev
            logged = {int(i): v for i, v in rec["values"].items()}
            for d in frame.slew_limited:
                assert logged[ids[d]] == frame.ticks[d]        # the log record is this frame's write
                vmax, dt = live.limits[d].max_velocity, min(t - t0, MAX_STEP)
                ask = abs(uncapped.goals[d] - frame0.goals[d])
                if d in uncapped.slew_limited:
                    kind = "limit"
                elif ask > vmax * (rec["t"] - rec0["t"]):
                    kind = "held up"
                elif ask <= vmax * (t + offset - rec0["t"]):
                    kind = "stamp"
                else:
                    kind = "own work"          # the frame's own work before its goals reached the bus
                out.append((k, d, kind, (stamp + offset - rec0["t"]) / dt))
        prev = (t, frame, rec)
    return out


def stamps_in_the_log(sim, events, offset):
    """Per frame: (logged arrival of its goals, its ``sent`` stamp on the log's clock, logged arrival of the
    position read that followed them) [s]."""
    records = list(sim.log_records)
    out = []
    for e, nxt in zip(events, events[1:]):
        if e[0] != "step" or nxt[0] != "sent":
            continue
        i = next((j for j in range(e[4], len(records)) if records[j].get("register") == "goal_position"), None)
        if i is None:
            continue
        read = next((r for r in records[i + 1:] if r.get("register") == "present_position"), None)
        if read is not None:
            out.append((records[i]["t"], nxt[1] + offset, read["t"]))
    return out


def log_violations(live, sim, since):
    """Goal steps in the traffic log larger than ``max_velocity`` x the logged time between them + 1 tick."""
    bad = []
    for d, lim in live.limits.items():
        sid, per_tick = live.rig.servos[d].id, abs(lim.mapping.scale)
        goals = [(t, v) for t, i, v in goal_writes(sim, since) if i == sid]
        bad += [(d, t1, g0, g1) for (t0, g0), (t1, g1) in zip(goals, goals[1:])
                if abs(g1 - g0) > lim.max_velocity * per_tick * min(max(t1 - t0, 0.0), MAX_STEP) + 1]
    return bad


def writes_take(sim, clock, goals_s, read_s):
    """Model the in-process simulator's cost in virtual time: each write takes ``goals_s`` after the
    simulator has taken its bytes, and ``read_s`` more when it answered a read inside it (what the real
    clock shows: the goals' decode, then the read's reply)."""
    original = sim.host_write

    def costly(ep, data, host_baud=None):
        n = len(sim.log_records)
        original(ep, data, host_baud)
        reads = any(r.get("instruction") in ("sync_read", "fast_sync_read", "read")
                    for r in sim.log_records[n:])
        clock.advance_to(clock() + goals_s + (read_s if reads else 0.0))
    sim.host_write = costly


def run_wave(live, work=None):
    sim = live.simulator["main"]
    timeline, rig = load_timeline(WAVE, None)
    first, events = record_safety(live, sim, work)
    since = len(sim.log_records)
    log = run_timeline(timeline, rig, live)
    offset = sim.now() - sim._t_start - live.now()      # the log's times count from the bus's start
    return sim, log, sort_trims(live, sim, first, events, offset), since, stamps_in_the_log(sim, events, offset)


def test_wave_in_virtual_time_with_the_simulators_write_costs_is_trimmed_only_at_its_limits():
    """Deterministic: the real-time costs modelled in virtual time at their 90th percentiles on this
    machine (load ~3): the frame's own work after its time 0.6 ms, the goals' write 0.7 ms, the read's reply
    1.2 ms more. Counting from the end of the whole write left 0.875 of each frame, and the shoulder, asked
    0.90 of its limit, was trimmed by the stamp; counting from the goals' own write leaves 0.935: every trim
    is the script's own (limits) and the traffic log keeps the velocity rule."""
    rig = puppet.load_rig(Path(__file__).parents[2] / "configs" / "rigs" / "marionette.yaml")
    with puppet.connect(rig, virtual_time=True) as live:
        clock = live._clock
        writes_take(live.simulator["main"], clock, 0.0007, 0.0012)
        sim, log, trims, since, stamps = run_wave(live, work=lambda: clock.advance_to(clock() + 0.0006))
        assert trims, "the wave's elbow reverses at its acceleration limit: some frames are trimmed"
        assert {kind for _, _, kind, _ in trims} == {"limit"}, [t for t in trims if t[2] != "limit"][:5]
        assert max(f for *_, f in trims) <= 0.0007 / 0.02 + 1e-9     # the stamp lags the goals by their write
        assert not log_violations(live, sim, since)


def test_wave_in_real_time_stamps_each_frame_between_its_goals_and_its_read():
    """The quickstart as ``puppet run`` plays it (real time). On the traffic log's clock every frame's stamp
    comes after its goals arrived (the cap's bound) and before the simulator took the position read (the
    read's reply is no longer inside the window: on the previous main the stamp came after it, every frame).
    How many trims a real-time run has follows the machine's load (a write pre-empted after the simulator
    took the goals still shortens the next window); the virtual-time test above judges them. Every goal in
    the traffic log moves at most ``max_velocity`` x the logged time since the previous one + 1 tick."""
    rig = puppet.load_rig(Path(__file__).parents[2] / "configs" / "rigs" / "marionette.yaml")
    with puppet.connect(rig) as live:
        t0 = time.monotonic()
        sim, log, _, since, stamps = run_wave(live)
        assert time.monotonic() - t0 < 60
        assert len(stamps) >= len(log.t)
        late = [(a, s, r) for a, s, r in stamps if not a - 2e-6 <= s <= r + 2e-6]    # the log rounds to 1 us
        assert not late, late[:3]
        assert not log_violations(live, sim, since)


def test_the_in_process_port_is_the_only_one_that_sends_the_goals_on_their_own():
    """``Wire.synchronous`` is set for ``sim://`` ports only (ptys, serial devices, ``socket://`` keep the
    goals in one write with the read and stamp its return)."""

    class Fake:
        def __init__(self, port):
            self.port = port
    assert wire_module.Wire(Fake("sim://bus-3")).synchronous
    for port in ("/dev/ttyUSB0", "socket://127.0.0.1:4000", "rfc2217://host:1", None):
        assert not wire_module.Wire(Fake(port)).synchronous


def test_on_the_in_process_port_the_goals_leave_alone_and_are_stamped_before_the_read():
    """``Bus.batched`` on ``sim://``: two writes — the goals exactly, then the read — and ``on_sent`` between
    them; the simulator logs the goals, then the read (the goals written are the ones already held)."""
    rig = puppet.load_rig(Path(__file__).parents[2] / "configs" / "rigs" / "seed_planar.yaml")
    with puppet.connect(rig) as live:
        name = next(iter(live.buses))
        bus, sim = live.buses[name], live.simulator[name]
        ids = [s.id for s in rig.servos.values()]
        held = {i: bus.read(i, "goal_position") for i in ids}
        wire = bus._wire()
        assert wire.synchronous
        sends, real = [], wire.send
        wire.send = lambda packet: (sends.append(bytes(packet)), real(packet))[1]
        stamps: list[int] = []
        n = len(sim.log_records)
        with bus.batched(lambda: stamps.append(len(sends))):
            bus.sync_write("goal_position", held)
            assert sends == []                                   # held until the read
            res = bus.sync_read("present_position")
        assert not res.missing and len(sends) == 2 and stamps == [1]
        log = [r["instruction"] for r in sim.log_records[n:]]
        assert log[0] == "sync_write" and log[1] in ("sync_read", "fast_sync_read") and len(log) == 2
        assert {int(i): v for i, v in sim.log_records[n]["values"].items()} == held
