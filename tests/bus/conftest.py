"""Shared helpers for the driver/runtime tests: simulated buses, small rigs, traffic-log checks."""
from __future__ import annotations

from pathlib import Path

import pytest

RIGS = Path(__file__).parent / "rigs"


@pytest.fixture
def fs():
    firmware_sim = pytest.importorskip("firmware_sim")
    if not hasattr(firmware_sim, "SimBus"):
        pytest.skip("firmware_sim not ready")
    return firmware_sim


@pytest.fixture
def make_sim(fs):
    """make_sim(servos, **kw) -> SimBus; all closed at teardown."""
    made = []

    def make(servos, **kw):
        bus = fs.SimBus(servos=servos, **kw)
        made.append(bus)
        return bus
    yield make
    for b in made:
        b.close()


@pytest.fixture
def arm3():
    from puppet.rig.loader import load_rig
    return load_rig(RIGS / "arm3.yaml")


@pytest.fixture
def mixed2():
    from puppet.rig.loader import load_rig
    return load_rig(RIGS / "mixed2.yaml")


@pytest.fixture(autouse=True)
def no_leaked_buses():
    """Fail a test that leaves a bus it opened still open (every path must close its ports)."""
    from puppet.bus.base import OPEN_BUSES
    before = set(OPEN_BUSES)
    yield
    leaked = [b for b in OPEN_BUSES if b not in before and not b.closed]
    for b in leaked:
        b.close()
    assert not leaked, f"buses left open: {[(b.name, b.port) for b in leaked]}"
