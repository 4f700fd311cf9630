"""puppet: drive servo puppets from a YAML skeleton — kinematics, Dynamixel/Feetech buses, a simulator.

The public names are imported lazily so that ``import puppet`` stays cheap:
``load_rig``, ``Rig``, ``Skeleton``, ``solve_ik``, ``IKResult``, ``connect``, ``PuppetError``.
"""
from __future__ import annotations

import importlib
from typing import Any

from puppet.errors import PuppetError

__version__ = "0.1.0"

_LAZY = {
    "load_rig": "puppet.rig.loader",
    "Rig": "puppet.rig.model",
    "Skeleton": "puppet.kinematics.skeleton",
    "solve_ik": "puppet.kinematics.ik",
    "IKResult": "puppet.kinematics.ik",
    "connect": "puppet.runtime",
}

__all__ = ["PuppetError", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'puppet' has no attribute {name!r}")
