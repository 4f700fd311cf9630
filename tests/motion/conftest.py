"""Shared fixtures: the shipped rigs and a helper that writes a script next to them."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

import puppet

from motion_helpers import RIGS


@pytest.fixture(scope="session")
def planar():
    return puppet.load_rig(RIGS / "seed_planar.yaml")


@pytest.fixture(scope="session")
def marionette():
    return puppet.load_rig(RIGS / "marionette.yaml")


@pytest.fixture(scope="session")
def so101():
    return puppet.load_rig(RIGS / "so101_arm.yaml")


@pytest.fixture
def write_script(tmp_path: Path) -> Callable[[str, str], Path]:
    """Write YAML text to tmp_path/name; ``{rigs}`` in the text is replaced by the rigs folder."""

    def write(text: str, name: str = "s.yaml") -> Path:
        p = tmp_path / name
        p.write_text(text.replace("{rigs}", str(RIGS)))
        return p

    return write

