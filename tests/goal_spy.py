"""The goal spy shared by the audit, field-safety, studio and remote tests (``tests/`` is on ``sys.path``
through its conftest): every goal write that reaches a simulated bus, with where the servo was at that
instant, and the goal writes in a simulator's traffic log."""
from __future__ import annotations


def spy_goals(live):
    """Record (t, bus, id, goal tick, servo position at that instant) of every goal write that reaches a
    simulated bus (a spy on the bus's sync_write, the runtime's only goal path)."""
    seen = []
    for name, bus in live.buses.items():
        sim = live.simulator[name]
        original = bus.sync_write

        def spy(register, values, _orig=original, _name=name, _sim=sim):
            if register == "goal_position":
                for sid, v in values.items():
                    seen.append((live.now(), _name, sid, int(v), _sim.servo(sid).position))
            return _orig(register, values)
        bus.sync_write = spy
    return seen


def goal_writes(sim, since: int = 0) -> list[tuple[float, int, int]]:
    """(t, servo id, tick) of every Goal Position value the simulated bus ``sim`` received after record
    ``since`` of its traffic log (the ground truth of what reached a servo)."""
    out = []
    for r in sim.log_records[since:]:
        if r.get("register") == "goal_position" and r.get("values"):
            for sid, v in r["values"].items():
                if isinstance(v, int):
                    out.append((r["t"], int(sid), v))
    return out
