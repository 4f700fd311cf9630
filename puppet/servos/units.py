"""Joint value (SI, after zero/direction/ratio) <-> servo ticks, velocities and accelerations; the seam."""
from __future__ import annotations

import functools
import math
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

    @functools.cached_property
    def scale(self) -> float:
        """Ticks per joint unit (signed; computed once: it is on every goal's and reading's path)."""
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

    def to_joint_unwrapped(self, ticks: float) -> float:
        """Servo ticks -> joint value [rad or m], taking the turn of a full-turn servo nearest the joint's
        zero (so a reading that wrapped across the 4095/0 seam does not jump by a whole turn)."""
        if self.model.full_turn:
            n = self.model.resolution
            ticks = ticks + n * round((self.zero - ticks) / n)
        return self.to_joint(ticks)

    def clamp_ticks(self, ticks: int) -> int:
        """Clip a tick value into the model's position range."""
        lo, hi = self.model.position
        return min(max(int(ticks), lo), hi)

    def velocity_to_units(self, qd: float) -> int:
        """|joint velocity| [rad/s or m/s] -> the model's velocity register units (rounded up, >= 1).

        Used for profile/moving-speed registers, which take a magnitude."""
        units = abs(qd * self.ratio) / self.model.velocity_unit
        return max(1, int(math.ceil(units - 1e-9)))

    def velocity_from_units(self, units: float) -> float:
        """Signed velocity register value -> joint velocity [rad/s or m/s] (direction applied)."""
        return self.direction * units * self.model.velocity_unit / self.ratio

    def acceleration_to_units(self, qdd: float) -> int | None:
        """|joint acceleration| [rad/s^2 or m/s^2] -> the model's acceleration units (rounded up, >= 1);
        ``None`` when the model has no acceleration register."""
        if self.model.acceleration_unit is None:
            return None
        units = abs(qdd * self.ratio) / self.model.acceleration_unit
        return max(1, int(math.ceil(units - 1e-9)))

    def seam_problem(self, lower: float, upper: float) -> str | None:
        """Why the travel [lower, upper] [rad or m] cannot be driven, or ``None`` when it can.

        A travel whose ticks leave the position range would cross the encoder seam (0/max) on a full-turn
        servo, or leave the reachable range otherwise. Infinite limits are judged by the servo range alone
        (the safety layer then clamps to it)."""
        lo_t, hi_t = self.model.position
        bad = []
        for q in (lower, upper):
            if math.isfinite(q):
                t = self.zero + self.scale * q
                if t < lo_t - 0.5 or t > hi_t + 0.5:
                    bad.append(f"{q:g} maps to tick {t:.0f}")
        if not bad:
            return None
        what = "crosses the encoder seam" if self.model.full_turn else "leaves the servo's range"
        needed = abs(self.scale) * (upper - lower) if math.isfinite(upper - lower) else math.inf
        hint = (f"; the travel needs {needed:.0f} of {self.model.resolution} ticks" if math.isfinite(needed)
                else "")
        fix = (f"move zero so the travel fits {lo_t}..{hi_t} (e.g. zero near {self.model.center})"
               if needed <= self.model.resolution - 1 else "reduce the limits or the ratio")
        return f"travel {what} ({', '.join(bad)}, range {lo_t}..{hi_t}){hint}: {fix}"
