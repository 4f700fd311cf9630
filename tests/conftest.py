"""Fixtures shared by every test folder: the simulator package, simulated buses, the small driver-test
rigs (``tests/bus/rigs``), and a check that no test leaves a bus open."""
from __future__ import annotations

from pathlib import Path

import pytest

BUS_RIGS = Path(__file__).parent / "bus" / "rigs"


@pytest.fixture
def fs():
    """The ``firmware_sim`` package."""
    import firmware_sim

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
    """Three Dynamixel 2.0 servos on one bus (XL430, XM430, XL330)."""
    from puppet.rig.loader import load_rig
    return load_rig(BUS_RIGS / "arm3.yaml")


@pytest.fixture
def mixed2():
    """One servo family per bus: Dynamixel 2.0, STS, Dynamixel 1.0 (AX) and SCS."""
    from puppet.rig.loader import load_rig
    return load_rig(BUS_RIGS / "mixed2.yaml")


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
