"""Helpers shared by the driver tests (imported by name; not fixtures)."""
import time


def goal_writes(sim, address_names=("goal_position",)):
    """(t, id, value) of every goal-position value the simulator received (write, sync write, bulk write)."""
    out = []
    for r in sim.log_records:
        if r.get("register") in address_names and r.get("values"):
            for sid, v in r["values"].items():
                if isinstance(v, int):
                    out.append((r["t"], int(sid), v))
    return out


def wait_for(cond, timeout=2.0):
    """Poll ``cond()`` until true (for replies-less packets crossing a pty/TCP); fails after ``timeout`` s."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError("condition not met in time")
        time.sleep(0.002)
