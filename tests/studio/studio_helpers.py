"""Helpers of the studio tests (imported by name): the simulator's traffic log as the record of what reached a servo."""
from __future__ import annotations

import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RIGS = ROOT / "configs" / "rigs"
SCRIPTS = ROOT / "configs" / "scripts"


def goal_writes(sim, since: int = 0) -> list[tuple[float, int, int]]:
    """(t, servo id, tick) of every Goal Position the simulated bus received after record ``since``."""
    out = []
    for r in sim.log_records[since:]:
        if r.get("register") == "goal_position" and r.get("values"):
            for sid, v in r["values"].items():
                if isinstance(v, int):
                    out.append((r["t"], int(sid), v))
    return out


def wait_until(cond, timeout: float = 10.0, every: float = 0.02, what: str = "condition"):
    """Poll ``cond()`` until it is truthy (returned) or fail after ``timeout`` [s] (patient: loaded CI)."""
    end = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        if time.monotonic() > end:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(every)
