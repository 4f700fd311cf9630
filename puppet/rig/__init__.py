"""Rig model and loaders (YAML, URDF)."""
from puppet.rig.model import BusSpec, Rig, SafetySpec, ServoSpec

__all__ = ["BusSpec", "Rig", "SafetySpec", "ServoSpec"]
