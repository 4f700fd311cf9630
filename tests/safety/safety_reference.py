"""The safety layer's frame algorithm as it was before the vectorised rewrite (``puppet/safety.py`` at commit
b5056c7), kept verbatim as the reference the equivalence tests and ``benchmarks/stream.py`` compare against:
one Python loop over the DoFs per frame. Only ``SafetyLayer`` (renamed ``ReferenceSafetyLayer``, its frame ``RefFrame``)
and its helpers are kept; ``DofLimit``/``make_limit`` are the product's own (unchanged)."""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from puppet.errors import EmergencyStop, SafetyError, UnknownNameError
from puppet.safety import MAX_STEP, DofLimit


def check_finite(targets: Mapping[str, float]) -> None:
    """Raise ``SafetyError`` naming the DoF for a target [rad or m] that is not a finite number (a ``bool`` is
    refused too: ``True`` would otherwise be taken as 1 rad)."""
    for d, v in targets.items():
        if isinstance(v, bool):
            raise SafetyError(f"DoF {d!r}: target {v!r} is a bool, not a position [rad or m]")
        try:
            finite = math.isfinite(v)
        except TypeError:
            raise SafetyError(f"DoF {d!r}: target {v!r} is not a number") from None
        if not finite:
            raise SafetyError(f"DoF {d!r}: non-finite target {v!r}")


def smoothstep(s: float) -> float:
    """Cubic ease 3s^2 - 2s^3 on [0, 1] (clipped); peak slope 1.5, peak curvature 6."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)



def _stopping_distance(speed: float, amax: float, dt: float) -> float:
    """How far a goal moving at ``speed`` [unit/s] travels while braking by ``amax * dt`` per step (the
    inverse of ``_braking_speed``); 0 when the acceleration is unlimited."""
    speed = abs(speed)
    if not math.isfinite(amax) or speed == 0.0:
        return 0.0
    u = amax * dt
    n = math.floor(speed / u)
    r = speed - n * u
    return dt * (n + 1) * (r + n * u / 2.0)


def _braking_speed(distance: float, amax: float, dt: float) -> float:
    """The highest speed [unit/s] for the next step of length ``dt`` from which the goal can still stop
    exactly ``distance`` ahead, decelerating by at most ``amax * dt`` per step (discrete, so the last step
    lands on the target without exceeding the acceleration limit)."""
    if not math.isfinite(amax):
        return math.inf
    u = amax * dt
    steps = distance / dt                       # distance in units of (speed * dt)
    k = math.floor((math.sqrt(1.0 + 8.0 * steps / u) - 1.0) / 2.0)
    r = (steps - u * k * (k + 1) / 2.0) / (k + 1)
    return k * u + min(max(r, 0.0), u)


@dataclass
class RefFrame:
    """The outcome of one frame through the safety layer.

    Attributes:
        goals: DoF -> goal sent [rad or m] (on the tick grid's limits).
        ticks: DoF -> goal tick sent.
        clamped: DoFs whose target was outside the limits.
        slew_limited: DoFs whose goal was held back by the velocity/acceleration limits or the start-up ramp.
    """

    goals: dict[str, float]
    ticks: dict[str, int]
    clamped: set[str] = field(default_factory=set)
    slew_limited: set[str] = field(default_factory=set)


class ReferenceSafetyLayer:
    """Stateful per-frame guard for one live rig (see the module docstring for the guarantees)."""

    def __init__(self, limits: Mapping[str, DofLimit], startup_duration: float = 1.0) -> None:
        """``limits``: DoF -> DofLimit; ``startup_duration``: minimum ramp-in time [s]."""
        self.limits = dict(limits)
        self.startup_duration = max(float(startup_duration), 0.0)
        self._goal: dict[str, float] = {}
        self._vel: dict[str, float] = {}
        self._want: dict[str, float] | None = None
        self._t: float | None = None
        self._sent: float | None = None           # when the last frame's write returned [s]
        self._origin: dict[str, float] = {}       # DoF -> where its ramp-in started [rad or m]
        self._ramp_elapsed: dict[str, float | None] = {}   # DoF -> ramp time credited so far [s] (None: pending)
        self._estop = False
        self._started = False

    # --- state -------------------------------------------------------------------------------------
    @property
    def started(self) -> bool:
        """Whether ``start`` has been called (present positions known)."""
        return self._started

    @property
    def engaged(self) -> bool:
        """Whether the emergency stop is engaged."""
        return self._estop

    @property
    def ramping(self) -> bool:
        """Whether a start-up (or rejoin) ramp is still pending or running."""
        return bool(self._origin)

    def last_goals(self) -> dict[str, float]:
        """The goals of the last frame [rad or m] (the start-up positions before any frame)."""
        return dict(self._goal)

    def start(self, present: Mapping[str, float]) -> dict[str, int]:
        """Begin (or restart) from the present positions [rad or m]: the next frames ramp from there over at
        least ``startup_duration``. Returns the hold ticks (the present positions, as ``hold_ticks``), which
        the caller sends as the first goal so that the servos hold exactly where they are — a joint outside
        its limits included (the ramp then brings it in)."""
        self._check_names(present)
        missing = set(self.limits) - set(present)
        if missing:
            raise SafetyError(f"start-up needs the present position of every DoF; missing: "
                              f"{', '.join(sorted(missing))}")
        self._goal = {d: self.limits[d].reachable(float(v)) for d, v in present.items()}
        self._vel = {d: 0.0 for d in self._goal}
        self._origin = dict(self._goal)
        self._ramp_elapsed = {d: None for d in self._goal}
        self._want = None
        self._t = None
        self._sent = None
        self._started = True
        return {d: self.limits[d].hold_ticks(q) for d, q in self._goal.items()}

    def outside(self) -> dict[str, float]:
        """DoF -> current goal [rad or m] for the DoFs whose goal is still outside their limits (brought in
        from a start outside them)."""
        return {d: q for d, q in self._goal.items()
                if not self.limits[d].lower - 1e-12 <= q <= self.limits[d].upper + 1e-12}

    def rejoin(self, dof: str, present: float) -> int:
        """Restart one DoF from its present position ``present`` [rad or m] (a servo back on the bus): it holds
        there, then ramps to the live target over at least ``startup_duration`` within its rate limits.
        Returns its hold tick."""
        self._check_names({dof: present})
        if not self._started:
            raise SafetyError("the safety layer has not been started from present positions")
        q = self.limits[dof].reachable(float(present))
        self._goal[dof] = q
        self._vel[dof] = 0.0
        self._origin[dof] = q
        self._ramp_elapsed[dof] = None
        if self._want is not None:
            self._want[dof] = q
        return self.limits[dof].hold_ticks(q)

    def sent(self, t: float) -> None:
        """The last frame's write returned at ``t`` [s]: the next step is also capped by ``max_velocity`` over
        the time since then, so a frame held up on its way to the bus cannot make the next one arrive as a
        bigger step than the limit allows."""
        if self._sent is None or t > self._sent:
            self._sent = t

    def estop(self) -> None:
        """Engage the emergency stop: every further ``step`` raises ``EmergencyStop``."""
        self._estop = True

    def release(self, present: Mapping[str, float]) -> dict[str, int]:
        """Release the emergency stop and restart the ramp from ``present`` [rad or m] (see ``start``)."""
        self._estop = False
        return self.start(present)

    # --- the frame ---------------------------------------------------------------------------------
    def step(self, target: Mapping[str, float], t: float) -> RefFrame:
        """One frame: ``target`` DoF -> value [rad or m] (DoFs left out keep their goal) at time ``t`` [s].

        Raises ``EmergencyStop`` when engaged, ``SafetyError`` before ``start`` or for a non-finite target,
        ``UnknownNameError`` for a DoF that is not servo-driven."""
        if self._estop:
            raise EmergencyStop("emergency stop engaged: no goal is sent until it is released")
        if not self._started:
            raise SafetyError("the safety layer has not been started from present positions")
        self._check_names(target)
        check_finite(target)
        dt = 0.0 if self._t is None else min(max(t - self._t, 0.0), MAX_STEP)
        # the window since the previous frame actually went out (<= dt): the hard cap on this step's size
        window = dt if self._sent is None else min(max(t - self._sent, 0.0), dt)
        if self._t is None or t > self._t:
            self._t = t
        frame = RefFrame({}, {})
        # DoFs left out keep their goal (one outside its limits after a start there is still brought in)
        wanted = {d: self.limits[d].clamp(q) for d, q in self._goal.items()}
        for d, v in target.items():
            c = self.limits[d].clamp(float(v))
            if c != float(v):
                frame.clamped.add(d)
            wanted[d] = c
        if self._origin:
            wanted = self._apply_ramp(wanted, dt, frame)
        previous = self._want
        self._want = wanted
        for d, lim in self.limits.items():
            v_target = (wanted[d] - previous[d]) / dt if previous is not None and dt > 0 else 0.0
            q, v = self._slew(lim, self._goal[d], self._vel[d], wanted[d], v_target, dt)
            cap = lim.max_velocity * window
            if abs(q - self._goal[d]) > cap:            # only binds when the previous frame went out late
                q = self._goal[d] + math.copysign(cap, q - self._goal[d])
            if abs(q - wanted[d]) > 1e-12:
                frame.slew_limited.add(d)
            self._vel[d] = (q - self._goal[d]) / dt if dt > 0 else 0.0
            self._goal[d] = q
            frame.goals[d] = q
            frame.ticks[d] = lim.hold_ticks(q)
        return frame

    def _apply_ramp(self, wanted: dict[str, float], dt: float, frame: RefFrame) -> dict[str, float]:
        # each ramping DoF advances by the credited step min(t - t_prev, MAX_STEP), not by the clock: a
        # stalled caller (or a clock that jumps) cannot skip it
        out = dict(wanted)
        for d in list(self._origin):
            elapsed = self._ramp_elapsed.get(d)
            elapsed = 0.0 if elapsed is None else elapsed + dt
            self._ramp_elapsed[d] = elapsed
            s = 1.0 if self.startup_duration <= 0 else smoothstep(elapsed / self.startup_duration)
            if s >= 1.0:
                del self._origin[d]
                self._ramp_elapsed.pop(d, None)
                continue
            o = self._origin[d]
            out[d] = o + s * (wanted[d] - o)
            if abs(out[d] - wanted[d]) > 1e-12:
                frame.slew_limited.add(d)
        return out

    @staticmethod
    def _slew(lim: DofLimit, q: float, v: float, want: float, v_target: float, dt: float) -> tuple[float, float]:
        """Advance goal ``q`` (velocity ``v``) toward ``want`` (moving at ``v_target``) within the rate limits
        over ``dt``. The goal follows the target's velocity and closes the gap at a speed from which it can
        still stop on the target, never aiming past the point where the target itself could stop; it never
        heads for a limit faster than it can stop at that limit."""
        if dt <= 0:
            return q, v
        vmax, amax = lim.max_velocity, lim.max_acceleration
        if not math.isfinite(vmax) and not math.isfinite(amax):
            return want, (want - q) / dt
        v_ff = min(max(v_target, -vmax), vmax)
        e = want - (q + v_ff * dt)  # the gap left after moving with the target for this step
        closing = min(_braking_speed(abs(e), amax, dt), abs(e) / dt)
        v_des = v_ff + math.copysign(closing, e)
        # never aim past where the target itself could stop: an infeasible target costs lag, not overshoot
        stop = want + math.copysign(_stopping_distance(v_ff, amax, dt), v_ff) - q
        if v_des * stop > 0:
            v_des = math.copysign(min(abs(v_des), _braking_speed(abs(stop), amax, dt)), v_des)
        elif v_des != 0.0:
            v_des = 0.0
        if math.isfinite(amax):
            v_des = min(max(v_des, v - amax * dt), v + amax * dt)
        v_des = min(max(v_des, -vmax), vmax)
        if v_des > 0:  # the walls: position limits beat the acceleration window
            room = lim.upper - q
            v_des = 0.0 if room < 0 else min(v_des, _braking_speed(room, amax, dt), room / dt)
        elif v_des < 0:
            room = q - lim.lower
            v_des = 0.0 if room < 0 else max(v_des, -_braking_speed(room, amax, dt), -room / dt)
        # a goal outside the limits (a start outside them) may only move inwards; inside, it stays inside
        q_new = min(max(q + v_des * dt, min(lim.lower, q)), max(lim.upper, q))
        return q_new, v_des

    def _check_names(self, values: Mapping[str, float]) -> None:
        for d in values:
            if d not in self.limits:
                raise UnknownNameError("servo-driven DoF", d, self.limits)
