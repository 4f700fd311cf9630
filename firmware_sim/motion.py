"""Motion profiles (pure functions): time-optimal moves under velocity and acceleration bounds.

A :class:`Profile` is a list of constant-acceleration segments starting at ``t0`` from position
``p0``; positions in ticks, velocities in ticks/s, accelerations in ticks/s^2, times in s. An
infinite acceleration bound gives a rectangular profile (velocity jumps), as the Dynamixel firmware
does when Profile Acceleration is 0.
"""
from __future__ import annotations

import math

from firmware_sim.errors import SimConfigError

INF = math.inf


class Profile:
    """Piecewise constant-acceleration trajectory.

    Attributes:
        t0: start time [s]; p0: start position [ticks].
        segments: ``(duration [s], start velocity [ticks/s], acceleration [ticks/s^2])``.
        v_end: velocity held after the last segment [ticks/s] (0 for a position move).
        kind: profile type for Moving Status: "trapezoid", "triangle", "rectangle", "step", "velocity".
    """

    __slots__ = ("t0", "p0", "segments", "v_end", "kind", "_end")

    def __init__(self, t0: float, p0: float, segments: list[tuple[float, float, float]] | None = None,
                 v_end: float = 0.0, kind: str = "step") -> None:
        self.t0 = t0
        self.p0 = p0
        self.segments = segments = [] if segments is None else segments
        self.v_end = v_end
        self.kind = kind
        total: float = 0                          # (no comprehension: this runs for every goal write)
        for seg in segments:
            total += seg[0]
        self._end = t0 + total

    def __repr__(self) -> str:
        return (f"Profile(t0={self.t0!r}, p0={self.p0!r}, segments={self.segments!r}, v_end={self.v_end!r}, "
                f"kind={self.kind!r})")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Profile):
            return NotImplemented
        return (self.t0, self.p0, self.segments, self.v_end, self.kind) == \
            (other.t0, other.p0, other.segments, other.v_end, other.kind)

    __hash__ = None  # type: ignore[assignment]

    @property
    def duration(self) -> float:
        """Total time of the segments [s]."""
        return self._end - self.t0

    def end_time(self) -> float:
        """Time [s] at which the segments are over."""
        return self._end

    def state(self, t: float) -> tuple[float, float, float]:
        """Position [ticks], velocity [ticks/s] and acceleration [ticks/s^2] at time ``t`` [s]."""
        tau = t - self.t0
        if tau < 0.0:
            tau = 0.0
        p = self.p0
        for dur, v0, acc in self.segments:
            if tau <= dur:
                return p + v0 * tau + 0.5 * acc * tau * tau, v0 + acc * tau, acc
            p += v0 * dur + 0.5 * acc * dur * dur
            tau -= dur
        return p + self.v_end * tau, self.v_end, 0.0

    def running(self, t: float) -> bool:
        """True while the profile is still moving (segments not finished, or a velocity hold)."""
        return t < self._end or self.v_end != 0.0


def _sign(x: float) -> float:
    return 1.0 if x > 0 else -1.0 if x < 0 else 0.0


def plan_position(t0: float, p0: float, v0: float, goal: float, vmax: float, amax: float) -> Profile:
    """Time-optimal move from ``(p0, v0)`` to ``goal`` at rest under ``|v| <= vmax``, ``|a| <= amax``.

    Args:
        t0: start time [s]; p0: start position [ticks]; v0: start velocity [ticks/s].
        goal: target position [ticks]; vmax: velocity bound [ticks/s] (> 0, may be INF);
        amax: acceleration bound [ticks/s^2] (> 0, INF for a rectangular profile).
    """
    d = goal - p0
    if vmax <= 0:
        raise SimConfigError(f"plan_position: vmax must be > 0 ticks/s, got {vmax}")
    if amax == INF:
        if vmax == INF or d == 0:
            return Profile(t0, goal if vmax == INF else p0, [], 0.0, "step")
        return Profile(t0, p0, [(abs(d) / vmax, _sign(d) * vmax, 0.0)], 0.0, "rectangle")
    a = amax
    e = d - v0 * abs(v0) / (2 * a)
    if -1e-9 < e < 1e-9:
        if v0 == 0:
            return Profile(t0, p0, [], 0.0, "step")
        return Profile(t0, p0, [(abs(v0) / a, v0, -_sign(v0) * a)], 0.0, "triangle")
    s = 1.0 if e > 0 else -1.0
    u0, dist = s * v0, s * d
    vp = math.sqrt(max(0.0, (2 * a * dist + u0 * u0) / 2))
    segs = []                                     # segments of positive duration, in the move's direction
    if vp <= vmax:
        dur = (vp - u0) / a
        if dur > 0:
            segs.append((dur, s * u0, s * a))
        dur = vp / a
        if dur > 0:
            segs.append((dur, s * vp, s * -a))
        kind = "triangle"
    else:
        acc1 = a if u0 <= vmax else -a
        d1 = (vmax * vmax - u0 * u0) / (2 * acc1)
        d3 = vmax * vmax / (2 * a)
        d2 = max(0.0, dist - d1 - d3)
        for dur, v, acc in ((abs(vmax - u0) / a, u0, acc1), (d2 / vmax, vmax, 0.0), (vmax / a, vmax, -a)):
            if dur > 0:
                segs.append((dur, s * v, s * acc))
        kind = "trapezoid"
    return Profile(t0, p0, segs, 0.0, kind)


def plan_velocity(t0: float, p0: float, v0: float, v_goal: float, amax: float) -> Profile:
    """Ramp from ``v0`` to ``v_goal`` [ticks/s] at ``amax`` [ticks/s^2] (INF: jump), then hold it."""
    if math.isinf(amax) or v0 == v_goal:
        return Profile(t0, p0, [], v_goal, "velocity")
    dv = v_goal - v0
    return Profile(t0, p0, [(abs(dv) / amax, v0, _sign(dv) * amax)], v_goal, "velocity")


def time_based_limits(distance: float, total_ms: int, accel_ms: int) -> tuple[float, float]:
    """Dynamixel time-based profile (Drive Mode bit 2): ``(vmax, amax)`` that cover ``distance``
    [ticks] in ``total_ms`` with ``accel_ms`` ramps (ramps clipped to half the time)."""
    if total_ms <= 0 or distance == 0:
        return INF, INF
    total = total_ms / 1000.0
    ta = min(accel_ms / 1000.0, total / 2)
    vpeak = abs(distance) / (total - ta)
    return vpeak, (INF if ta <= 0 else vpeak / ta)
