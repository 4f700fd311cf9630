"""Helpers of the studio tests (imported by name): the simulator's traffic log as the record of what reached a servo."""
from __future__ import annotations

import time
from pathlib import Path

import pytest
from goal_spy import goal_writes  # noqa: F401 - re-exported for this folder's tests

ROOT = Path(__file__).resolve().parents[2]
RIGS = ROOT / "configs" / "rigs"
SCRIPTS = ROOT / "configs" / "scripts"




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
