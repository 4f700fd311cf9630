"""Joint value (SI, after zero/direction/ratio) <-> servo ticks."""
from __future__ import annotations

from dataclasses import dataclass

from puppet.servos.models import ServoModel


@dataclass(frozen=True)
class JointMapping:
    """How one DoF maps onto one servo.

    ``ticks = zero + direction * ratio * q * ticks_per_rad``, where q is the joint value [rad] for a
    rotation DoF or [m] for a translation DoF (then ``ratio`` is servo radians per metre).

    Attributes:
        model: the servo model.
        zero: tick at joint value 0.
        direction: +1 or -1.
        ratio: servo turns per joint turn (rotation) or servo rad per metre (translation).
    """

    model: ServoModel
    zero: float
    direction: int = 1
    ratio: float = 1.0

    @property
    def scale(self) -> float:
        """Ticks per joint unit (signed)."""
        return self.direction * self.ratio * self.model.ticks_per_rad

    def to_ticks(self, q: float) -> int:
        """Joint value [rad or m] -> nearest servo tick."""
        return int(round(self.zero + self.scale * q))

    def to_joint(self, ticks: float) -> float:
        """Servo ticks -> joint value [rad or m]."""
        return (ticks - self.zero) / self.scale

    def joint_range(self) -> tuple[float, float]:
        """The joint values [rad or m] the servo's position range can reach, low to high."""
        a, b = (self.to_joint(t) for t in self.model.position)
        return (min(a, b), max(a, b))
