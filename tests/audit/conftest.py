"""Fixtures of the safety audit: a rig with unusual mappings (the shared ``fs``, ``make_sim``, ``arm3``,
``mixed2`` and the bus-leak check come from ``tests/conftest.py``)."""
from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).parent


@pytest.fixture
def odd():
    """Dynamixel bus (direction -1 with ratio 2; a prismatic slider with a ratio) + a Feetech STS bus."""
    from puppet.rig.loader import load_rig
    return load_rig(HERE / "rigs" / "odd.yaml")
