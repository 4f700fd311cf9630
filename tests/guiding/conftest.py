"""Fixtures for the guiding tracks: the head rig and a script writer (helpers: guiding_helpers.py)."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

import puppet

from guiding_helpers import RIGS, SCRIPTS


@pytest.fixture(scope="session")
def head():
    return puppet.load_rig(RIGS / "animatronic_head.yaml")


@pytest.fixture
def write_script(tmp_path: Path) -> Callable[..., Path]:
    """Write YAML text to tmp_path/name; ``{rigs}`` / ``{scripts}`` are replaced by those folders."""

    def write(text: str, name: str = "s.yaml") -> Path:
        p = tmp_path / name
        p.write_text(text.replace("{rigs}", str(RIGS)).replace("{scripts}", str(SCRIPTS)))
        return p

    return write
