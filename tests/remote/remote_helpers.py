"""Helpers of the remote tests (imported by name)."""
from __future__ import annotations

import socket
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RIGS = REPO / "configs" / "rigs"


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
