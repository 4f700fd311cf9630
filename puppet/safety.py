"""The safety layer: every goal any path sends (scripts, IK, replay, teleop) passes through here.

Pure and clock-agnostic: callers pass the time ``t`` [s] of each frame (the runtime's virtual or wall clock).

Guarantees, per servo-driven DoF:
* goals stay inside the DoF's limits intersected with the servo's position range, enforced on the final
  **ticks** (the tick range is rounded inwards), so quantisation cannot push a goal outside;
* successive goals move no faster than ``max_velocity`` and (while the target is reachable) accelerate no
  harder than ``max_acceleration``; the step uses ``min(t - t_prev, MAX_STEP)``, so a stalled caller cannot
  make a goal jump; a goal never approaches a limit faster than it can stop there;
* a target that itself moves within those limits is passed through unchanged (the limiter follows the
  target's own velocity and brakes only on the gap to it), so smooth motion is not made to lag;
* the first goals ramp from the present positions read at start-up over at least ``startup_duration``
  (smoothstep; the ramp too advances by at most ``MAX_STEP`` per frame), so no stale goal is ever jumped to;
  a joint found *outside* its limits starts from where it truly is (its hold goal is its present tick) and
  is brought into the limits by the ramp and the rate limits, never by a step; once inside it stays inside;
* a single DoF can rejoin (``rejoin``: a servo back on the bus after a dropout): it restarts from its
  present position with zero velocity and ramps to the live target within the same limits;
* each step is also capped by ``max_velocity`` over the time since the previous frame's write actually
  returned (``sent``), not only since it was planned, so a frame held up on its way to the bus cannot make
  the next one arrive as a bigger step than the limit allows;
* an engaged emergency stop refuses every frame (``EmergencyStop``) until released, and a release restarts
  the start-up ramp from fresh present positions.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from puppet.errors import EmergencyStop, SafetyError, UnknownNameError
from puppet.servos.units import JointMapping

if TYPE_CHECKING:
    from puppet.rig.model import Rig

#: longest time step [s] the slew limiter credits between two frames
MAX_STEP = 0.1



@dataclass(frozen=True)
class DofLimit:
    """The motion envelope of one servo-driven DoF.

    Attributes:
        name: DoF name.
        mapping: joint value <-> ticks.
        lower, upper: effective position limits [rad or m] (joint limits intersected with the servo range).
        tick_lo, tick_hi: the same limits as goal ticks, rounded inwards (``tick_lo <= tick_hi``).
        max_velocity: slew limit [rad/s or m/s] (``inf`` = none).
        max_acceleration: [rad/s^2 or m/s^2] (``inf`` = none).
    """

    name: str
    mapping: JointMapping
    lower: float
    upper: float
    tick_lo: int
    tick_hi: int
    max_velocity: float = math.inf
    max_acceleration: float = math.inf

    def clamp(self, q: float) -> float:
        """Clip a joint value [rad or m] into [lower, upper]."""
        return min(max(q, self.lower), self.upper)

    def to_ticks(self, q: float) -> int:
        """Joint value [rad or m] -> goal tick, clipped into [tick_lo, tick_hi] (the last guard)."""
        return min(max(self.mapping.to_ticks(q), self.tick_lo), self.tick_hi)

    def hold_ticks(self, q: float) -> int:
        """The goal tick that holds a servo where it is, at joint value ``q`` [rad or m]: inside the limits as
        ``to_ticks``; outside them (a joint found there at start-up) the servo's own tick for ``q``, within
        its position range, so that holding it does not move it."""
        if self.lower <= q <= self.upper:
            return self.to_ticks(q)
        return self.mapping.clamp_ticks(self.mapping.to_ticks(q))

    def reachable(self, q: float) -> float:
        """``q`` [rad or m] clipped into the servo's reachable joint range (not the DoF's limits)."""
        lo, hi = self.mapping.joint_range()
        return min(max(q, lo), hi)


def make_limit(name: str, mapping: JointMapping, lower: float, upper: float,
               max_velocity: float = math.inf, max_acceleration: float = math.inf) -> DofLimit:
    """Intersect a DoF's limits [rad or m] with its servo's reachable range and round the ticks inwards.

    Raises ``SafetyError`` when the intersection is empty or a rate limit is not positive."""
    lo_j, hi_j = mapping.joint_range()
    lower, upper = max(lower, lo_j), min(upper, hi_j)
    if not lower <= upper:
        raise SafetyError(f"DoF {name!r}: its limits do not overlap the servo's range "
                          f"[{lo_j:.4g}, {hi_j:.4g}]")
    for what, v in (("max_velocity", max_velocity), ("max_acceleration", max_acceleration)):
        if not v > 0:
            raise SafetyError(f"DoF {name!r}: {what} must be > 0, got {v}")
    ta, tb = (mapping.zero + mapping.scale * q for q in (lower, upper))
    t_lo, t_hi = min(ta, tb), max(ta, tb)
    tick_lo = max(math.ceil(t_lo - 1e-9), mapping.model.position[0])
    tick_hi = min(math.floor(t_hi + 1e-9), mapping.model.position[1])
    if tick_lo > tick_hi:  # the limits fall between two ticks: allow the nearest one
        tick_lo = tick_hi = mapping.clamp_ticks(round((t_lo + t_hi) / 2))
    # the joint limits, re-expressed on the tick grid so that clamp() and to_ticks() agree
    qa, qb = mapping.to_joint(tick_lo), mapping.to_joint(tick_hi)
    lower, upper = max(lower, min(qa, qb)), min(upper, max(qa, qb))
    if lower > upper:
        lower = upper = (qa + qb) / 2
    return DofLimit(name, mapping, lower, upper, tick_lo, tick_hi, max_velocity, max_acceleration)


def limits_from_rig(rig: "Rig") -> dict[str, DofLimit]:
    """The ``DofLimit`` of every servo-driven DoF of a rig (the DoF's own limits, servo range, safety rates).

    A mimic (follower) DoF with a servo gets its own envelope: its joint's limits and its own
    ``max_velocity``/``max_acceleration``; the runtime gives it ``multiplier * leader + offset`` as target."""
    out = {}
    for dof, servo in rig.servos.items():
        lo, hi = rig.dof_limits(dof)
        out[dof] = make_limit(dof, servo.mapping, lo, hi,
                              float(rig.safety.max_velocity.get(dof, math.inf)),
                              float(rig.safety.max_acceleration.get(dof, math.inf)))
    return out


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


def ramp_duration(start: Mapping[str, float], goal: Mapping[str, float], limits: Mapping[str, DofLimit],
                  minimum: float = 0.0) -> float:
    """Shortest smoothstep ramp [s] from ``start`` to ``goal`` [rad or m] that respects every DoF's velocity
    (peak 1.5 d/T) and acceleration (peak 6 d/T^2) limits, and at least ``minimum``."""
    duration = minimum
    for dof, b in goal.items():
        lim = limits[dof]
        d = abs(lim.clamp(b) - lim.clamp(start.get(dof, b)))
        if d == 0:
            continue
        if math.isfinite(lim.max_velocity):
            duration = max(duration, 1.5 * d / lim.max_velocity)
        if math.isfinite(lim.max_acceleration):
            duration = max(duration, math.sqrt(6.0 * d / lim.max_acceleration))
    return duration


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


class _Table:
    """The per-DoF constants of the frame, in the order of ``names`` (built once per set of limits): the frame
    loop reads them from one tuple per DoF instead of from dataclass attributes and method calls."""

    def __init__(self, limits: Mapping[str, DofLimit]) -> None:
        self.names = tuple(limits)
        self.index = {d: i for i, d in enumerate(self.names)}
        self.lower = [limits[d].lower for d in self.names]
        self.upper = [limits[d].upper for d in self.names]
        #: per DoF: (lower, upper, max_velocity, -max_velocity, max_acceleration, acceleration limited, no rate
        #: limit at all, zero, scale, tick_lo, tick_hi, lowest and highest tick of the servo)
        self.rows = [(lim.lower, lim.upper, lim.max_velocity, -lim.max_velocity, lim.max_acceleration,
                      math.isfinite(lim.max_acceleration),
                      not math.isfinite(lim.max_velocity) and not math.isfinite(lim.max_acceleration),
                      lim.mapping.zero, lim.mapping.scale, lim.tick_lo, lim.tick_hi,
                      lim.mapping.model.position[0], lim.mapping.model.position[1])
                     for lim in (limits[d] for d in self.names)]


class _LimitTable(dict):  # type: ignore[type-arg]
    """``SafetyLayer.limits``: a dict of DoF -> DofLimit whose changes (the runtime adopting a servo's
    narrower range) tell the layer to rebuild its table of constants."""

    def __init__(self, limits: Mapping[str, DofLimit], changed: Callable[[], None]) -> None:
        super().__init__(limits)
        self._changed = changed

    def __setitem__(self, key: str, value: DofLimit) -> None:
        super().__setitem__(key, value)
        self._changed()

    def __delitem__(self, key: str) -> None:
        super().__delitem__(key)
        self._changed()

    def _mutator(name: str) -> Any:  # type: ignore[misc]  # noqa: N805 - builds the methods below
        def method(self: "_LimitTable", *args: Any, **kwargs: Any) -> Any:
            out = getattr(dict, name)(self, *args, **kwargs)
            self._changed()
            return out
        method.__name__ = name
        return method

    update = _mutator("update")
    pop = _mutator("pop")
    popitem = _mutator("popitem")
    clear = _mutator("clear")
    setdefault = _mutator("setdefault")
    __ior__ = _mutator("__ior__")
    del _mutator


@dataclass
class SafeFrame:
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


class SafetyLayer:
    """Stateful per-frame guard for one live rig (see the module docstring for the guarantees)."""

    def __init__(self, limits: Mapping[str, DofLimit], startup_duration: float = 1.0) -> None:
        """``limits``: DoF -> DofLimit; ``startup_duration``: minimum ramp-in time [s]."""
        self._tab: _Table | None = None
        self.limits = limits
        self.startup_duration = max(float(startup_duration), 0.0)
        # the state, per DoF in the order of ``_names`` (set by ``start``)
        self._names: tuple[str, ...] = ()
        self._goal: list[float] = []              # goals of the last frame [rad or m]
        self._vel: list[float] = []               # their velocities [unit/s]
        self._want: list[float] | None = None     # the last frame's (ramped) targets [rad or m]
        self._t: float | None = None
        self._sent: float | None = None           # when the last frame's write returned [s]
        self._origin: dict[int, float] = {}       # DoF index -> where its ramp-in started [rad or m]
        self._ramp_elapsed: dict[int, float | None] = {}   # DoF index -> ramp time credited [s] (None: pending)
        self._estop = False
        self._started = False

    @property
    def limits(self) -> dict[str, DofLimit]:
        """DoF -> DofLimit (replacing an entry before ``start`` is how the runtime narrows a DoF)."""
        return self._limits

    @limits.setter
    def limits(self, limits: Mapping[str, DofLimit]) -> None:
        self._limits: dict[str, DofLimit] = _LimitTable(limits, self._stale)
        self._tab = None

    def _stale(self) -> None:
        self._tab = None

    def _table(self) -> _Table:
        tab = self._tab
        if tab is None:
            tab = self._tab = _Table(self._limits)
            if self._started and tab.names != self._names:
                raise SafetyError("the servo-driven DoFs changed after start-up: start again from present "
                                  "positions")
        return tab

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
        return dict(zip(self._names, self._goal))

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
        goal = {d: self.limits[d].reachable(float(v)) for d, v in present.items()}
        self._started = False                   # the DoF set may be new: nothing to check it against
        tab = self._table()
        self._names = tab.names
        self._goal = [goal[d] for d in tab.names]
        self._vel = [0.0] * len(tab.names)
        self._origin = dict(enumerate(self._goal))
        self._ramp_elapsed = dict.fromkeys(self._origin)
        self._want = None
        self._t = None
        self._sent = None
        self._started = True
        return {d: self.limits[d].hold_ticks(q) for d, q in goal.items()}

    def outside(self) -> dict[str, float]:
        """DoF -> current goal [rad or m] for the DoFs whose goal is still outside their limits (brought in
        from a start outside them)."""
        return {d: q for d, q in zip(self._names, self._goal)
                if not self.limits[d].lower - 1e-12 <= q <= self.limits[d].upper + 1e-12}

    def rejoin(self, dof: str, present: float) -> int:
        """Restart one DoF from its present position ``present`` [rad or m] (a servo back on the bus): it holds
        there, then ramps to the live target over at least ``startup_duration`` within its rate limits.
        Returns its hold tick."""
        self._check_names({dof: present})
        if not self._started:
            raise SafetyError("the safety layer has not been started from present positions")
        q = self.limits[dof].reachable(float(present))
        i = self._table().index[dof]
        self._goal[i] = q
        self._vel[i] = 0.0
        self._origin[i] = q
        self._ramp_elapsed[i] = None
        if self._want is not None:
            self._want[i] = q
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
    def step(self, target: Mapping[str, float], t: float) -> SafeFrame:
        """One frame: ``target`` DoF -> value [rad or m] (DoFs left out keep their goal) at time ``t`` [s].

        Raises ``EmergencyStop`` when engaged, ``SafetyError`` before ``start`` or for a non-finite target,
        ``UnknownNameError`` for a DoF that is not servo-driven."""
        if self._estop:
            raise EmergencyStop("emergency stop engaged: no goal is sent until it is released")
        if not self._started:
            raise SafetyError("the safety layer has not been started from present positions")
        self._check_names(target)
        check_finite(target)
        tab = self._table()
        dt = 0.0 if self._t is None else min(max(t - self._t, 0.0), MAX_STEP)
        # the window since the previous frame actually went out (<= dt): the hard cap on this step's size
        window = dt if self._sent is None else min(max(t - self._sent, 0.0), dt)
        if self._t is None or t > self._t:
            self._t = t
        names = tab.names
        frame = SafeFrame({}, {})
        # DoFs left out keep their goal (one outside its limits after a start there is still brought in)
        lower, upper = tab.lower, tab.upper
        wanted = [min(max(q, lo), hi) for q, lo, hi in zip(self._goal, lower, upper)]
        index = tab.index
        for d, v in target.items():
            i = index[d]
            fv = float(v)
            lo, hi = lower[i], upper[i]
            c = lo if lo > fv else fv           # min(max(fv, lo), hi), ties as the builtins
            c = hi if hi < c else c
            if c != fv:
                frame.clamped.add(d)
            wanted[i] = c
        if self._origin:
            self._apply_ramp(wanted, dt, frame)
        previous = self._want
        self._want = wanted
        goals, ticks = self._frame(tab, wanted, previous, dt, window, frame.slew_limited)
        frame.goals = dict(zip(names, goals))
        frame.ticks = dict(zip(names, ticks))
        return frame

    def _frame(self, tab: _Table, wanted: list[float], previous: list[float] | None, dt: float, window: float,
               limited: set[str]) -> tuple[list[float], list[int]]:
        """Every DoF's goal and tick of one frame (the slew limiter ``_slew``, the send-time cap, the tick grid
        ``DofLimit.hold_ticks``) and the new goal/velocity state.

        One Python loop with the formulas of ``_slew``, ``_braking_speed`` and ``_stopping_distance`` written
        out, term for term in the same order, so each goal is the same float, bit for bit (no call per DoF and
        formula: this is the runtime's per-frame cost). ``min``/``max`` are written as comparisons that keep
        the first argument on a tie, as the builtins do (only the sign of a zero could tell)."""
        goals: list[float] = []
        ticks: list[int] = []
        old, vel = self._goal, self._vel
        new_vel: list[float] = []
        names = tab.names
        sqrt, floor, copysign = math.sqrt, math.floor, math.copysign
        for i, (lo, hi, vmax, nvmax, amax, alim, free, zero, scale, tick_lo, tick_hi, pos_lo, pos_hi) in \
                enumerate(tab.rows):
            g = old[i]
            want = wanted[i]
            if dt <= 0:
                q = g                              # no time credited: the goal stays
            elif free:
                q = want
            elif want == g and vel[i] == 0.0 and (previous is None or previous[i] == want):
                q = g + 0.0                        # at rest on a target at rest: what the formulas give
            else:
                v_target = (want - previous[i]) / dt if previous is not None else 0.0
                x = nvmax if nvmax > v_target else v_target
                v_ff = vmax if vmax < x else x
                e = want - (g + v_ff * dt)         # the gap left after moving with the target for this step
                gap = abs(e)
                x = gap / dt
                if alim:
                    u = amax * dt
                    steps = gap / dt
                    k = floor((sqrt(1.0 + 8.0 * steps / u) - 1.0) / 2.0)
                    r = (steps - u * k * (k + 1) / 2.0) / (k + 1)
                    r = 0.0 if r < 0.0 else r
                    brake = k * u + (u if u < r else r)
                    closing = x if x < brake else brake
                    v_des = v_ff + copysign(closing, e)
                    # never aim past where the target itself could stop: lag, not overshoot
                    speed = abs(v_ff)
                    if speed == 0.0:
                        coast = 0.0
                    else:
                        n = floor(speed / u)
                        r = speed - n * u
                        coast = dt * (n + 1) * (r + n * u / 2.0)
                    stop = want + copysign(coast, v_ff) - g
                    if v_des * stop > 0:
                        steps = abs(stop) / dt
                        k = floor((sqrt(1.0 + 8.0 * steps / u) - 1.0) / 2.0)
                        r = (steps - u * k * (k + 1) / 2.0) / (k + 1)
                        r = 0.0 if r < 0.0 else r
                        brake = k * u + (u if u < r else r)
                        x = abs(v_des)
                        v_des = copysign(brake if brake < x else x, v_des)
                    elif v_des != 0.0:
                        v_des = 0.0
                    x = vel[i] - u                 # the acceleration window
                    v_des = x if x > v_des else v_des
                    x = vel[i] + u
                    v_des = x if x < v_des else v_des
                else:                              # no acceleration limit: braking speeds are infinite
                    v_des = v_ff + copysign(x, e)
                    stop = want + copysign(0.0, v_ff) - g
                    if not v_des * stop > 0 and v_des != 0.0:
                        v_des = 0.0
                v_des = nvmax if nvmax > v_des else v_des
                v_des = vmax if vmax < v_des else v_des
                if v_des > 0 or v_des < 0:         # the walls: position limits beat the acceleration window
                    room = hi - g if v_des > 0 else g - lo
                    if room < 0:
                        v_des = 0.0
                    else:
                        if alim:
                            steps = room / dt
                            k = floor((sqrt(1.0 + 8.0 * steps / u) - 1.0) / 2.0)
                            r = (steps - u * k * (k + 1) / 2.0) / (k + 1)
                            r = 0.0 if r < 0.0 else r
                            brake = k * u + (u if u < r else r)
                        else:
                            brake = math.inf
                        x = room / dt
                        if v_des > 0:
                            v_des = brake if brake < v_des else v_des
                            v_des = x if x < v_des else v_des
                        else:
                            brake, x = -brake, -room / dt
                            v_des = brake if brake > v_des else v_des
                            v_des = x if x > v_des else v_des
                # a goal outside the limits (a start outside them) may only move inwards; inside, it stays in
                x = g + v_des * dt
                y = g if g < lo else lo
                x = y if y > x else x
                y = g if g > hi else hi
                q = y if y < x else x
            cap = vmax * window
            if abs(q - g) > cap:                   # only binds when the previous frame went out late
                q = g + copysign(cap, q - g)
            if abs(q - want) > 1e-12:
                limited.add(names[i])
            new_vel.append((q - g) / dt if dt > 0 else 0.0)
            goals.append(q)
            raw = round(zero + scale * q)
            if lo <= q <= hi:
                raw = tick_lo if tick_lo > raw else raw
                ticks.append(tick_hi if tick_hi < raw else raw)
            else:
                raw = pos_lo if pos_lo > raw else raw
                ticks.append(pos_hi if pos_hi < raw else raw)
        self._goal = goals
        self._vel = new_vel
        return goals, ticks

    def _apply_ramp(self, wanted: list[float], dt: float, frame: SafeFrame) -> None:
        # each ramping DoF advances by the credited step min(t - t_prev, MAX_STEP), not by the clock: a
        # stalled caller (or a clock that jumps) cannot skip it
        names = self._names
        for i in list(self._origin):
            elapsed = self._ramp_elapsed.get(i)
            elapsed = 0.0 if elapsed is None else elapsed + dt
            self._ramp_elapsed[i] = elapsed
            s = 1.0 if self.startup_duration <= 0 else smoothstep(elapsed / self.startup_duration)
            if s >= 1.0:
                del self._origin[i]
                self._ramp_elapsed.pop(i, None)
                continue
            o = self._origin[i]
            w = o + s * (wanted[i] - o)
            if abs(w - wanted[i]) > 1e-12:
                frame.slew_limited.add(names[i])
            wanted[i] = w

    def _check_names(self, values: Mapping[str, float]) -> None:
        limits = self._limits
        for d in values:
            if d not in limits:
                raise UnknownNameError("servo-driven DoF", d, limits)
