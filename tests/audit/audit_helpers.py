"""Helpers of the audit tests (imported by name)."""
from __future__ import annotations


def goal_writes(sim, since: int = 0):
    """(t, id, value) of every Goal Position value the simulator received after record ``since``."""
    out = []
    for r in sim.log_records[since:]:
        if r.get("register") == "goal_position" and r.get("values"):
            for sid, v in r["values"].items():
                if isinstance(v, int):
                    out.append((r["t"], int(sid), v))
    return out


def writes_of(sim, register: str, since: int = 0):
    """(id, value) of every write of ``register`` the simulator received after record ``since``."""
    out = []
    for r in sim.log_records[since:]:
        if r.get("register") == register and r.get("values"):
            out.extend((int(sid), v) for sid, v in r["values"].items())
    return out
