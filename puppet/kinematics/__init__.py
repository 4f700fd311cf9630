"""Kinematics: transforms, the Skeleton (FK, Jacobians) and the IK solver (pure numpy).

Knows nothing of servos or buses. Units are SI: q in [rad] or [m], positions in [m], world frame.
See docs/kinematics.md.
"""
from puppet.kinematics.aim import Aim
from puppet.kinematics.batch import BatchIKResult, solve_ik_batch
from puppet.kinematics.ik import IKOptions, IKResult, TargetResidual, solve_ik
from puppet.kinematics.model import JOINT_TYPES, Dof, Effector, Joint, Mimic
from puppet.kinematics.skeleton import Skeleton, numeric_jacobian

__all__ = ["Aim", "Skeleton", "solve_ik", "solve_ik_batch", "BatchIKResult", "IKResult", "IKOptions", "TargetResidual",
           "numeric_jacobian", "Joint", "Dof", "Effector", "Mimic", "JOINT_TYPES"]
