"""Errors raised by firmware_sim (independent of ``puppet``)."""
from __future__ import annotations


class SimError(Exception):
    """Root of every error the simulator raises on purpose."""


class SimConfigError(SimError, ValueError):
    """Bad construction or CLI input; the message names the problem and the valid choices."""


class SimClosedError(SimError):
    """The bus (or a port on it) was used after ``close()``."""
