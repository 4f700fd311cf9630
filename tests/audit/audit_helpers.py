"""Helpers of the audit tests (imported by name)."""
from __future__ import annotations

from goal_spy import goal_writes  # noqa: F401 - re-exported for this folder's tests


def writes_of(sim, register: str, since: int = 0):
    """(id, value) of every write of ``register`` the simulator received after record ``since``."""
    out = []
    for r in sim.log_records[since:]:
        if r.get("register") == register and r.get("values"):
            out.extend((int(sid), v) for sid, v in r["values"].items())
    return out
