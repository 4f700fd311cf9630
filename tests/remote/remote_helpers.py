"""Helpers of the remote tests (imported by name)."""
from __future__ import annotations

import socket
from pathlib import Path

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
