"""Per-model servo facts (data) and joint <-> tick conversion. Takes plain numbers, never the rig."""
from puppet.servos.models import MODELS, ServoModel, get_model
from puppet.servos.tables import ControlTable, Register, control_table, get_table
from puppet.servos.units import JointMapping

__all__ = ["MODELS", "ServoModel", "get_model", "JointMapping", "ControlTable", "Register", "control_table",
           "get_table"]
