"""A DoF that follows a moving goal within a speed and an acceleration (time-optimal, no overshoot on a
goal that holds still).

Used by the guiding tracks so that what they ask is something the servo can do: a gaze jump becomes a
saccade at the eye servo's speed, the neck follows more slowly, and the safety layer (which would only
hold goals back) has nothing to correct. The braking is the safety layer's own discrete rule (a goal
moving at ``v`` per step of ``dt`` can still stop exactly on the goal decelerating by ``amax * dt`` a step).
"""
from __future__ import annotations

import math

from puppet.safety import _braking_speed


class Follower:
    """Position ``x`` and velocity ``v`` chasing a goal with ``|v| <= vmax`` [unit/s] and
    ``|a| <= amax`` [unit/s^2], staying within [``lower``, ``upper``]."""

    def __init__(self, x: float, vmax: float, amax: float, lower: float = -math.inf,
                 upper: float = math.inf) -> None:
        self.x, self.v = float(x), 0.0
        self.vmax, self.amax = float(vmax), float(amax)
        self.lower, self.upper = float(lower), float(upper)

    def step(self, goal: float, dt: float) -> float:
        """Advance by ``dt`` [s] toward ``goal`` (clamped to the limits); returns the new position."""
        if dt <= 0:
            return self.x
        d = min(max(goal, self.lower), self.upper) - self.x
        speed = min(self.vmax, _braking_speed(abs(d), self.amax, dt), abs(d) / dt)
        want = math.copysign(speed, d)
        v = min(max(want, self.v - self.amax * dt), self.v + self.amax * dt)
        self.x = min(max(self.x + v * dt, self.lower), self.upper)
        self.v = v
        return self.x
