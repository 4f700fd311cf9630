"""Fixtures of the safety audit: simulated rigs with unusual mappings, traffic-log helpers, a leak check."""
from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).parent
BUS_RIGS = HERE.parent / "bus" / "rigs"   # read-only use of the driver tests' rigs


@pytest.fixture
def fs():
    return pytest.importorskip("firmware_sim")


@pytest.fixture
def odd():
    """Dynamixel bus (direction -1 with ratio 2; a prismatic slider with a ratio) + a Feetech STS bus."""
    from puppet.rig.loader import load_rig
    return load_rig(HERE / "rigs" / "odd.yaml")


@pytest.fixture
def arm3():
    from puppet.rig.loader import load_rig
    return load_rig(BUS_RIGS / "arm3.yaml")


@pytest.fixture
def mixed2():
    """One servo family per bus: Dynamixel 2.0, STS, Dynamixel 1.0 (AX) and SCS."""
    from puppet.rig.loader import load_rig
    return load_rig(BUS_RIGS / "mixed2.yaml")


@pytest.fixture(autouse=True)
def no_leaked_buses():
    """Every path, failing or not, must close the ports it opened."""
    from puppet.bus.base import OPEN_BUSES
    before = set(OPEN_BUSES)
    yield
    leaked = [b for b in OPEN_BUSES if b not in before and not b.closed]
    for b in leaked:
        b.close()
    assert not leaked, f"buses left open: {[(b.name, b.port) for b in leaked]}"
