"""Helpers of the remote tests (imported by name)."""
from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest

from puppet.safety import MAX_STEP, limits_from_rig

REPO = Path(__file__).resolve().parents[2]
RIGS = REPO / "configs" / "rigs"


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def check_invariants(goals, rig):
    """Every goal inside its DoF's tick limits and within the slew limit of the previous one (+1 tick)."""
    limits = limits_from_rig(rig)
    by_id = {s.id: limits[d] for d, s in rig.servos.items()}
    last = {}
    for t, sid, v in goals:
        lim = by_id[sid]
        assert lim.tick_lo <= v <= lim.tick_hi, (sid, v)
        if sid in last:
            t0, v0 = last[sid]
            bound = lim.max_velocity * min(t - t0, MAX_STEP) * abs(lim.mapping.scale) + 1.0 + 1e-6
            assert abs(v - v0) <= bound, (sid, t0, v0, t, v)
        last[sid] = (t, v)
    assert last, "no goal reached the servos"


def held_in_last(goals, seconds):
    """Per servo, the distinct goals of the last ``seconds`` of the log, and how many goal writes that was."""
    end = goals[-1][0]
    window = [(sid, v) for t, sid, v in goals if t >= end - seconds]
    values = {}
    for sid, v in window:
        values.setdefault(sid, set()).add(v)
    return values, len(window)


def check_braked(frames, lim, tol=1e-9):
    """``frames``: (t [s, the safety layer's clock], goal [rad or m], target) of one DoF, every frame from a
    motion into the daemon's hold (``target`` of the DoF, None in the hold). From the first hold frame after the
    motion on, the goal brakes to a stop and holds: each change of its velocity is within ``max_acceleration``
    over the credited step, it never reverses nor exceeds the velocity it had when the motion ended, reaches 0
    within the braking time of the limit (+ 3 frames) and stays there. (Not checked: that it falls every
    frame. When the hold's frames come faster than the motion's did, the safety layer reads a left-out DoF's
    last step over the shorter frame and may speed it up by one acceleration step before it brakes on.)
    Returns (velocity when the hold began, how many frames it braked) [unit/s]."""
    frames = list(frames)
    h = next(i for i in range(2, len(frames)) if frames[i][2] is None and frames[i - 1][2] is not None)
    amax = lim.max_acceleration

    def vel(i):
        dt = min(frames[i][0] - frames[i - 1][0], MAX_STEP)
        return (frames[i][1] - frames[i - 1][1]) / dt if dt > 0 else 0.0, dt
    v0, _ = vel(h - 1)
    prev, braking, stopped_at = v0, 0, None
    for i in range(h, len(frames)):
        v, dt = vel(i)
        assert abs(v - prev) <= amax * dt + tol / max(dt, 1e-6), (i, prev, v, dt)   # within the limit
        assert abs(v) <= abs(v0) + tol and v * v0 >= -tol, (i, v0, v)              # no faster, no reversal
        if stopped_at is None and abs(v) <= tol:
            stopped_at = frames[i][0]
        if stopped_at is not None:
            assert abs(v) <= tol, (i, v)                                               # then holds
        else:
            braking += 1
        prev = v
    assert stopped_at is not None, "never came to a stop"
    t_brake = stopped_at - frames[h - 1][0]
    period = max(frames[h][0] - frames[h - 1][0], 1e-3)
    assert t_brake <= abs(v0) / amax + 3 * period + 1e-6, (t_brake, v0)      # braked about as hard as allowed
    return v0, braking


def check_braked_log(goals, lim, sid, start_tick=None):
    """The traffic log of servo ``sid`` from before a halt to its hold: the goals never reverse, end holding,
    and approach where they stop no faster than ``max_acceleration`` allows: ``|rest - x| <= a/2 (tau + J)^2
    + 1 tick`` with ``tau`` the time left until the stop and ``J`` 1.5 frame periods (the log's times are when
    the goals arrived, not when they were planned). A stop without braking (a goal moving at speed, then
    the same goal) fails it. Returns the number of ticks it moved."""
    xs = [(t, v) for t, s, v in goals if s == sid]
    rest = xs[-1][1]
    k = len(xs) - 1
    while k > 0 and xs[k - 1][1] == rest:
        k -= 1
    t_stop = xs[k][0]
    gaps = sorted(b[0] - a[0] for a, b in zip(xs, xs[1:]))
    jitter = 1.5 * gaps[len(gaps) // 2]
    a_ticks = lim.max_acceleration * abs(lim.mapping.scale)
    direction = (rest > xs[0][1]) - (rest < xs[0][1])
    for (_, x0), (_, x1) in zip(xs, xs[1:]):
        assert (x1 - x0) * direction >= -1, (x0, x1)                       # no reversal (+1 tick rounding)
    for t, x in xs[:k]:
        assert abs(rest - x) <= a_ticks / 2 * (t_stop - t + jitter) ** 2 + 1, (t, x, rest, t_stop)
    return abs(rest - (xs[0][1] if start_tick is None else start_tick))


def wait_for(cond, what, timeout=30.0, poll=0.02):
    """Poll ``cond()`` until it is truthy (returned) or ``timeout`` [s] passes (the test fails naming ``what``)."""
    end = time.monotonic() + timeout
    while not (value := cond()):
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(poll)
    return value
