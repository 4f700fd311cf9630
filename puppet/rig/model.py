"""The rig model: skeleton + buses + servo mapping + poses + safety settings (frozen, SI units)."""
from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import UnknownNameError
from puppet.kinematics.model import Dof
from puppet.kinematics.skeleton import Skeleton
from puppet.servos.models import ServoModel
from puppet.servos.units import JointMapping


def pose_vector(skeleton: Skeleton, pose: dict[str, float]) -> np.ndarray:
    """A partial pose (DoF name -> value [rad or m]) as a full q, the other DoFs neutral."""
    q = skeleton.neutral()
    for dof, value in pose.items():
        q[skeleton.index(dof)] = value
    return q


@dataclass(frozen=True)
class BusSpec:
    """One serial bus of the rig.

    Attributes:
        name: bus name used by servo mappings.
        driver: ``dynamixel`` or ``feetech``.
        protocol: 1 or 2 for Dynamixel; ``sts`` or ``scs`` for Feetech (byte order).
        port: device path or pyserial URL; ``None`` when not given (then the simulator is the default).
        baud: [bit/s].
        timeout: per-transaction timeout [s] the driver enforces.
        retries: how many times a failed transaction is retried.
    """

    name: str
    driver: str
    protocol: int | str
    port: str | None
    baud: int
    timeout: float = 0.02
    retries: int = 2


@dataclass(frozen=True)
class ServoSpec:
    """The servo that drives one DoF.

    Attributes:
        dof: the DoF name it drives.
        bus: bus name.
        id: servo ID on that bus.
        model: servo model facts.
        mapping: joint value <-> ticks (zero [ticks], direction, ratio).
        registers: servo-side registers the mapping depends on, as ``puppet calibrate`` wrote them
            (register name -> value [register units]); checked against the servo at connect.
    """

    dof: str
    bus: str
    id: int
    model: ServoModel
    mapping: JointMapping
    registers: Mapping[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class SafetySpec:
    """Per-DoF motion limits and the start/exit behaviour, SI units.

    Attributes:
        max_velocity: DoF name -> slew limit on commanded goals [rad/s or m/s].
        max_acceleration: DoF name -> acceleration limit on commanded goals [rad/s^2 or m/s^2].
        startup_duration: minimum time to ramp from present positions to the first goal [s].
        exit_pose: pose name to ramp to on exit, or ``None`` to stay where it is.
        exit_torque: ``off`` (go limp) or ``hold`` (keep torque on) after the exit ramp.
        watchdog: Dynamixel Bus Watchdog time [s] armed where the model has one (0 = off).
        outside_limits_at_start: a joint found outside its limits at start-up: ``ramp`` (move it into the
            limits from where it is, at the slew limits) or ``refuse`` (raise, naming the joint).
    """

    max_velocity: dict[str, float]
    max_acceleration: dict[str, float]
    startup_duration: float = 1.0
    exit_pose: str | None = None
    exit_torque: str = "off"
    watchdog: float = 0.5
    outside_limits_at_start: str = "ramp"


@dataclass
class NetworkSpec:
    """How a rig daemon (``puppet serve``) treats its network, SI units.

    Attributes:
        timeout: deadman time [s]: streamed targets older than this are dropped and the rig holds.
        on_timeout: ``hold`` (keep the goals where they are) or the name of a pose to ramp to (through the
            safety layer, at the slew limits).
    """

    timeout: float = 0.25
    on_timeout: str = "hold"


@dataclass(frozen=True)
class Rig:
    """A loaded, validated rig.

    Attributes:
        name: rig name.
        path: file it was loaded from.
        skeleton: the kinematic model.
        buses: bus name -> BusSpec.
        servos: DoF name -> ServoSpec (only servo-driven DoFs appear).
        poses: pose name -> {DoF name: value [rad or m]} (partial poses allowed: other DoFs neutral).
        rest_pose: the pose IK's null space pulls toward (name), or ``None`` for neutral.
        safety: motion limits and start/exit behaviour.
        guiding: the ``guiding:`` section (gaze chain, blink, jaw; ``puppet.guiding.rigspec``) or None.
        network: the deadman of a rig daemon (``network:`` in the rig file).
    """

    name: str
    path: Path
    skeleton: Skeleton
    buses: dict[str, BusSpec]
    servos: dict[str, ServoSpec]
    poses: dict[str, dict[str, float]]
    rest_pose: str | None
    safety: SafetySpec
    guiding: Any = None          # the guiding: section (puppet.guiding.rigspec.GuidingSpec) or None
    network: NetworkSpec = field(default_factory=NetworkSpec)

    def pose(self, name: str) -> np.ndarray:
        """The named pose as a full state vector q (order ``skeleton.dof_names``) [rad or m]."""
        if name not in self.poses:
            raise UnknownNameError("pose", name, self.poses)
        return pose_vector(self.skeleton, self.poses[name])

    def rest(self) -> np.ndarray:
        """The rest pose q [rad or m] (neutral if the rig names none)."""
        return self.pose(self.rest_pose) if self.rest_pose else self.skeleton.neutral()

    def servos_on(self, bus: str) -> list[ServoSpec]:
        """The servos of one bus, in ID order."""
        if bus not in self.buses:
            raise UnknownNameError("bus", bus, self.buses)
        return sorted((s for s in self.servos.values() if s.bus == bus), key=lambda s: s.id)

    # ---- mimic (URDF ``<mimic>``) DoFs: a follower's servo follows its leader ----------------------
    def dof(self, name: str) -> Dof:
        """Any DoF of the skeleton by name, a mimic (follower) DoF included; ``UnknownNameError`` lists them."""
        for d in self.skeleton.all_dofs:
            if d.name == name:
                return d
        raise UnknownNameError("DoF", str(name), self.skeleton.all_dof_names)

    def dof_limits(self, name: str) -> tuple[float, float]:
        """A DoF's own limits [rad or m] (a follower's too: the limits of the joint it names)."""
        d = self.dof(name)
        return float(d.lower), float(d.upper)

    def mimic(self, name: str) -> tuple[str, float, float] | None:
        """For a mimic (follower) DoF: ``(independent DoF it follows, multiplier, offset)`` with mimic chains
        composed (value = multiplier * leader + offset [rad or m]); ``None`` for an independent DoF."""
        sk = self.skeleton
        d = self.dof(name)
        if d.mimic is None:
            return None
        i = sk.all_dof_names.index(name)
        return (sk.dof_names[int(sk._mimic_src[i])], float(sk._mimic_mult[i]), float(sk._mimic_off[i]))

    @functools.cached_property
    def followers(self) -> dict[str, tuple[str, float, float]]:
        """The servo-driven mimic DoFs: DoF -> ``(leader, multiplier, offset)`` as ``mimic`` gives it."""
        out = {}
        for d in self.servos:
            m = self.mimic(d)
            if m is not None:
                out[d] = m
        return out

    def driven_dofs(self) -> list[str]:
        """The independent DoFs that move a servo (``dof_names`` order): those with a servo and the leaders
        of mimic DoFs with a servo. These are what commands name; a follower's servo gets its mimic value."""
        used = {d for d in self.servos if d not in self.followers} | {m[0] for m in self.followers.values()}
        return [d for d in self.skeleton.dof_names if d in used]

    def servo_values(self, q: Mapping[str, float]) -> dict[str, float]:
        """Servo DoF -> value [rad or m] from independent DoF values ``q``: a DoF with a servo takes its own
        value, a mimic DoF with a servo ``multiplier * leader + offset``; servos whose DoF (or leader) is
        not in ``q`` are left out. No limits are applied here (the safety layer clamps)."""
        followers = self.followers
        out: dict[str, float] = {}
        for d in self.servos:
            m = followers.get(d)
            if m is None:
                if d in q:
                    out[d] = float(q[d])
            elif m[0] in q:
                out[d] = m[1] * float(q[m[0]]) + m[2]
        return out
