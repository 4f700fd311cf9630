"""Compiled guiding tracks: look-at, point-at, reach, idle layers and the audio-driven jaw.

Each is a :class:`~puppet.motion.timeline.Track`: the player samples it every frame like any other
track, layers it (``set`` or ``add``), solves IK for its effector targets, and the runner streams the
result through the safety layer. The tracks that move DoFs themselves (look-at, jaw) pass every value
through a :class:`~puppet.guiding.follow.Follower` at ``MARGIN`` x the rig's ``max_velocity`` and
``max_acceleration``, so what they ask is something the servo can do.
``compile_guide`` is the one place a guiding kind is dispatched on.
"""
from __future__ import annotations

import math
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, NoReturn

import numpy as np

from puppet.guiding.audio import Audio, AudioError, JawEnvelope, delay, jaw_envelope, read_audio
from puppet.guiding.follow import Follower
from puppet.guiding.gaze import GazeSolver
from puppet.guiding.idle import BlinkShape, GradientNoise, breath
from puppet.guiding.rigspec import GazeSpec
from puppet.kinematics.aim import Aim
from puppet.kinematics.transforms import rotation_exp
from puppet.motion.guide_specs import (AimTarget, BlinkSpec, BreatheSpec, GuideSpec, JawFromAudioSpec, LookAtSpec,
                                       NoiseSpec, PointAtSpec, ReachSpec, SaccadesSpec)
from puppet.motion.interp import Curve, easing
from puppet.motion.timeline import EffectorTarget, State, Track, TrackSample

if TYPE_CHECKING:
    from puppet.motion.compile import _Names
    from puppet.motion.script import TrackSpec, Where

if sys.version_info >= (3, 11):
    from typing import assert_never
else:  # pragma: no cover - Python 3.10
    def assert_never(value: NoReturn) -> NoReturn:
        """A branch a type checker proves unreachable."""
        raise AssertionError(f"unhandled guiding kind {type(value).__name__}")

#: fraction of the rig's max_velocity / max_acceleration the guiding followers use: the rest leaves the
#: safety layer's send-time cap (max_velocity x the time since the previous write returned) room for the
#: bus write and timing jitter in real time
MARGIN = 0.75


class GuideTrack(Track):
    """Base of the guiding tracks: plays from ``start`` for ``duration`` [s] (None: to the script's end)."""

    def __init__(self, name: str, mode: str, start: float, duration: float | None) -> None:
        super().__init__(name, mode, start, duration is None, 1, math.inf if duration is None else duration)
        self.reset()

    def reset(self) -> None:
        """Forget the state so the track plays again from its start."""
        self._last: float | None = None

    def _time(self, t: float) -> tuple[float, float] | None:
        """(time since the track's start [s], time since the previous sample [s]) or None."""
        tl = t - self.start
        if tl < -1e-12 or t > self.end + 1e-9:
            return None
        dt = 0.0 if self._last is None else max(tl - self._last, 0.0)
        self._last = tl
        return max(tl, 0.0), dt


class _Aim:
    """Where an aim target is at track time ``tl`` [s]."""

    def __init__(self, target: AimTarget) -> None:
        self.target = target
        self.curve: Curve | None = None
        if target.path is not None:
            keys = list(target.path)
            if keys[0][0] > 0:
                keys.insert(0, (0.0, keys[0][1], keys[0][2]))
            if len(keys) == 1:
                keys.append((keys[0][0] + 1.0, keys[0][1], keys[0][2]))
            self.curve = Curve([k[0] for k in keys], [k[1] for k in keys], [k[2] for k in keys[1:]])

    def __call__(self, tl: float, state: State) -> np.ndarray:
        if self.target.point is not None:
            return np.array(self.target.point, dtype=float)
        if self.target.effector is not None:
            return state.effector_pose(self.target.effector)[:3, 3].copy()
        assert self.curve is not None
        return np.asarray(self.curve(tl), dtype=float)


def _followers(names: _Names, dofs: list[int], q: np.ndarray) -> dict[int, Follower]:
    """A follower per DoF at ``MARGIN`` x its rates, within its limits (for a servo DoF: on the tick grid, as
    the safety layer clamps them)."""
    from puppet.safety import limits_from_rig

    rig = names.rig
    sk = rig.skeleton
    grid = limits_from_rig(rig)
    out = {}
    for i in dofs:
        d = sk.dof_names[i]
        lo, hi = (grid[d].lower, grid[d].upper) if d in grid else (float(sk.lower[i]), float(sk.upper[i]))
        out[i] = Follower(q[i], MARGIN * rig.safety.max_velocity[d], MARGIN * rig.safety.max_acceleration[d],
                          lo, hi)
    return out


def _layered(state: State, n: int) -> np.ndarray:
    return np.array([state.joint_value(i) for i in range(n)], dtype=float)


class LookAtTrack(GuideTrack):
    """The gaze chain aimed at a target: the fastest stage (eyes) keeps the gaze on the target within its
    servos' speed (a jump is a saccade at that speed, a moving target is pursued), the slower stages
    follow their weighted share with their ``follow_ms`` lag, the eyes taking up the difference; then
    vergence. ``saccades`` lists the track times [s] at which a saccade started."""

    def __init__(self, name: str, start: float, duration: float | None, names: _Names, gaze: GazeSpec,
                 target: AimTarget, vergence: bool) -> None:
        self.names, self.gaze, self.aim, self.vergence = names, gaze, _Aim(target), vergence
        self.solver = GazeSolver(names.rig.skeleton, gaze)
        # stages that move an effector target are left out: turning them does not change where it is seen
        moves: set[int] = set()
        if target.effector is not None:
            from puppet.motion.chains import chain_dofs

            moves = set(chain_dofs(names.rig.skeleton, [target.effector]).tolist())
        self.free = [k for k, s in enumerate(gaze.stages) if k == 0 or not ({s.pan, s.tilt} & moves)]
        super().__init__(name, "set", start, duration)
        self.active_dofs.update(gaze.dofs if vergence else [i for s in gaze.stages for i in (s.pan, s.tilt)
                                                            if i is not None])

    def reset(self) -> None:
        super().reset()
        self.saccades: list[float] = []
        self._f: dict[int, Follower] = {}
        self._lag: dict[int, float] = {}
        self._prev: np.ndarray | None = None

    def sample(self, t: float, state: State) -> TrackSample | None:
        times = self._time(t)
        if times is None:
            return None
        tl, dt = times
        n = self.names.rig.skeleton.n
        q = _layered(state, n)
        if not self._f:
            self._f = _followers(self.names, sorted(self.active_dofs), q)
            self._lag = {i: q[i] for i in self._f}
        for i, fo in self._f.items():
            q[i] = fo.x
        point = self.aim(tl, state)
        stages = self.gaze.stages
        want = self.solver.solve(q, point, self.free)        # every stage at its share (the rest solution)
        for n, s in enumerate(stages[1:], start=1):
            if n not in self.free:                           # it moves the target: it keeps its layered value
                for j in (s.pan, s.tilt):
                    if j is not None:
                        q[j] = self._f[j].step(state.joint_value(j), dt)
                continue
            k = 1.0 if s.follow <= 0 else 1.0 - math.exp(-dt / s.follow)
            for j in (s.pan, s.tilt):
                if j is not None:
                    self._lag[j] += (want[j] - self._lag[j]) * k
                    q[j] = self._f[j].step(self._lag[j], dt)
        fast = self.solver.solve(q, point, free=[0])          # the eyes take up what the rest has not
        if self.vergence:
            fast = self.solver.converge(fast, point)
        first = [i for i in (stages[0].pan, stages[0].tilt) if i is not None]
        jump = np.abs(fast[first] - (self._prev if self._prev is not None else fast[first]))
        if self._prev is not None and float(np.max(jump, initial=0.0)) > self.gaze.saccade:
            self.saccades.append(tl)
        self._prev = fast[first].copy()
        eye_dofs = first + ([e.pan for e in self.gaze.eyes] if self.vergence else [])
        for i in eye_dofs:
            q[i] = self._f[i].step(float(fast[i]), dt)
        return TrackSample({i: float(q[i]) for i in self._f}, {})


def _turn(a: np.ndarray, b: np.ndarray, limit: float) -> np.ndarray:
    """Rotation (3x3) turning unit vector ``a`` toward ``b`` by at most ``limit`` [rad]."""
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.dot(a, b))
    angle = math.atan2(s, c)
    if angle < 1e-9:
        return np.eye(3)
    if s < 1e-9:                                       # opposite: any perpendicular axis
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        s = float(np.linalg.norm(axis))
    return rotation_exp(axis / s * min(angle, limit))


class PointAtTrack(GuideTrack):
    """An IK aim target (``puppet.kinematics.Aim``): every frame the effector's ``axis`` (its own frame) is
    aimed along its current direction turned toward the target by at most ``speed`` [rad/s] x the frame's
    time, and at the target point itself once it is within that turn. Position and roll are left to IK
    (the null space keeps the posture), so a pan/tilt chain meets it exactly on every frame."""

    def __init__(self, name: str, start: float, duration: float | None, effector: str, axis: np.ndarray,
                 target: AimTarget, speed: float) -> None:
        self.effector, self.aim, self.speed = effector, _Aim(target), speed
        self.axis = np.asarray(axis, dtype=float) / float(np.linalg.norm(axis))
        super().__init__(name, "set", start, duration)
        self.effector_names.add(effector)

    def sample(self, t: float, state: State) -> TrackSample | None:
        times = self._time(t)
        if times is None:
            return None
        tl, dt = times
        T = state.effector_pose(self.effector)
        a = T[:3, :3] @ self.axis                        # where the axis points now
        c = self.aim(tl, state)
        d = c - T[:3, 3]
        norm = float(np.linalg.norm(d))
        axis = tuple(self.axis.tolist())
        if norm < 1e-9:                                  # the point is on the effector: hold the direction
            return TrackSample({}, {self.effector: EffectorTarget(c, aim=Aim(axis, direction=a))})
        want = d / norm
        limit = self.speed * dt
        if math.atan2(float(np.linalg.norm(np.cross(a, want))), float(a @ want)) <= limit:
            goal = Aim(axis, point=c)
        else:
            goal = Aim(axis, direction=_turn(a, want, limit) @ a)
        return TrackSample({}, {self.effector: EffectorTarget(c, aim=goal)})


class ReachTrack(GuideTrack):
    """An IK position target moving in a straight line from where the effector is to ``point`` in
    ``move`` [s] (eased), with the chain's layered values set to ``posture`` (the IK null space pulls
    toward them); after the move the target is held."""

    def __init__(self, name: str, start: float, duration: float | None, effector: str, point: np.ndarray,
                 posture: dict[int, float], move: float, ease_name: str, handles: tuple | None) -> None:
        self.effector, self.point, self.posture, self.move = effector, point, posture, move
        self.ease = easing(ease_name, handles)
        super().__init__(name, "set", start, duration)
        self.effector_names.add(effector)
        self.active_dofs.update(posture)

    def reset(self) -> None:
        super().reset()
        self._from: np.ndarray | None = None

    def sample(self, t: float, state: State) -> TrackSample | None:
        times = self._time(t)
        if times is None:
            return None
        tl, _ = times
        if self._from is None:
            self._from = state.effector_pose(self.effector)[:3, 3].copy()
        u = 1.0 if self.move <= 0 else self.ease(min(tl / self.move, 1.0))
        target = EffectorTarget(self._from + (self.point - self._from) * u)
        return TrackSample(dict(self.posture), {self.effector: target})


class SignalTrack(GuideTrack):
    """An additive idle layer: ``signal(tl, state)`` gives the offsets {DoF index: rad or m}."""

    def __init__(self, name: str, start: float, duration: float | None, dofs: list[int],
                 signal: Callable[[float, State], dict[int, float]]) -> None:
        self.signal = signal
        super().__init__(name, "add", start, duration)
        self.active_dofs.update(dofs)

    def reset(self) -> None:
        super().reset()
        reset = getattr(self.signal, "reset", None)
        if reset is not None:
            reset()

    def sample(self, t: float, state: State) -> TrackSample | None:
        times = self._time(t)
        if times is None:
            return None
        return TrackSample(self.signal(times[0], state), {})


class _Events:
    """Seeded random event times, drawn lazily (the same seed gives the same times however far it goes)."""

    def __init__(self, seed: int, interval: tuple[float, float], draws: int = 0) -> None:
        self.seed, self.interval, self.draws = seed, interval, draws
        self.reset()

    def reset(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.starts: list[float] = []
        self.extra: list[np.ndarray] = []
        self._next = float(self.rng.uniform(*self.interval))

    def upto(self, t: float) -> int:
        """Index of the last event at or before ``t`` [s] (-1: none yet)."""
        while self._next <= t:
            self.starts.append(self._next)
            self.extra.append(self.rng.uniform(0.0, 1.0, self.draws))
            self._next += float(self.rng.uniform(*self.interval))
        return len(self.starts) - 1


class BlinkSignal:
    """Lid offsets of random blinks: each lid goes from its layered value to its closed value and back."""

    def __init__(self, spec: BlinkSpec, closed: dict[int, float], shortest: float = 0.0) -> None:
        self.shape = BlinkShape(max(spec.close_ms / 1000, shortest), spec.hold_ms / 1000,
                                max(spec.open_ms / 1000, shortest))
        lo, hi = spec.interval
        self.events = _Events(spec.seed, (max(lo, self.shape.length), max(hi, self.shape.length)))
        self.closed = closed

    def reset(self) -> None:
        self.events.reset()

    def level(self, tl: float) -> float:
        """How shut the lids are at track time ``tl`` [s] (0 open .. 1 shut)."""
        k = self.events.upto(tl)
        return self.shape(tl - self.events.starts[k]) if k >= 0 else 0.0

    def __call__(self, tl: float, state: State) -> dict[int, float]:
        e = self.level(tl)
        return {i: (c - state.joint_value(i)) * e for i, c in self.closed.items()}


class SaccadeSignal:
    """Small random gaze shifts: at random times the (pan, tilt) offset moves (min-jerk, ``move`` [s])
    to a new point drawn uniformly in a disc of radius ``amplitude`` [rad] and stays there."""

    def __init__(self, spec: SaccadesSpec, dofs: list[int], move: float) -> None:
        self.events = _Events(spec.seed, spec.interval, draws=2)
        self.dofs, self.move = dofs, move
        self.amplitude = math.radians(spec.amplitude)

    def reset(self) -> None:
        self.events.reset()

    def point(self, k: int) -> np.ndarray:
        """Offset (pan, tilt) [rad] after event ``k`` (0 before the first)."""
        if k < 0:
            return np.zeros(2)
        u, v = self.events.extra[k]
        r, a = self.amplitude * math.sqrt(u), 2 * math.pi * v
        return np.array([r * math.cos(a), r * math.sin(a)])

    def offset(self, tl: float) -> np.ndarray:
        """(pan, tilt) offset [rad] at track time ``tl`` [s]."""
        k = self.events.upto(tl)
        if k < 0:
            return np.zeros(2)
        a, b = self.point(k - 1), self.point(k)
        u = min(max((tl - self.events.starts[k]) / self.move, 0.0), 1.0) if self.move > 0 else 1.0
        return a + (b - a) * (u * u * u * (10.0 + u * (-15.0 + 6.0 * u)))

    def __call__(self, tl: float, state: State) -> dict[int, float]:
        o = self.offset(tl)
        return {i: float(o[k]) for k, i in enumerate(self.dofs)}


class JawTrack(GuideTrack):
    """The jaw following a voice's envelope ``look`` [s] ahead (compensating the lag of the envelope
    follower and the servo), through a speed/acceleration-limited follower."""

    def __init__(self, name: str, start: float, duration: float | None, names: _Names, dof: int,
                 envelope: JawEnvelope, closed: float, opened: float, look: float, file: str,
                 audio: Audio | None = None) -> None:
        self.names, self.dof, self.envelope, self.audio = names, dof, envelope, audio
        self.closed, self.opened, self.look, self.file = closed, opened, look, file
        super().__init__(name, "set", start, duration)
        self.active_dofs.add(dof)

    def reset(self) -> None:
        super().reset()
        self._f: Follower | None = None

    def goal(self, tl: float) -> float:
        """Jaw value [rad] asked at track time ``tl`` [s] (before the speed limits)."""
        return self.closed + (self.opened - self.closed) * self.envelope(tl + self.look)

    def sample(self, t: float, state: State) -> TrackSample | None:
        times = self._time(t)
        if times is None:
            return None
        tl, dt = times
        if self._f is None:
            self._f = _followers(self.names, [self.dof], _layered(state, self.names.rig.skeleton.n))[self.dof]
        return TrackSample({self.dof: self._f.step(self.goal(tl), dt)}, {})


def jaw_lag(envelope: JawEnvelope, closed: float, opened: float, vmax: float, amax: float, rate: float) -> float:
    """Lag [s] of the jaw behind the voice's loudness without look-ahead: the follower's delay plus the
    speed-limited motion's, measured by cross-correlation on a dry run at ``rate`` [Hz], plus the one
    frame between a goal going out and the servo being there."""
    times = np.arange(0.0, len(envelope.level) * envelope.hop, 1.0 / rate)
    f = Follower(closed, vmax, amax, min(closed, opened), max(closed, opened))
    motion = np.array([f.step(closed + (opened - closed) * envelope(t), 1.0 / rate) for t in times])
    loud = np.interp(times, np.arange(len(envelope.loudness)) * envelope.hop, envelope.loudness)
    return max(delay(loud, motion, hop=1.0 / rate), 0.0) + 1.0 / rate


def _min_jerk_time(distance: float, vmax: float, amax: float) -> float:
    """Shortest min-jerk move of ``distance`` within ``vmax`` and ``amax``: it peaks at 1.875 d/T (speed)
    and 5.774 d/T^2 (acceleration)."""
    return max(1.875 * distance / vmax, math.sqrt(5.774 * distance / amax))


def compile_guide(spec: TrackSpec, guide: GuideSpec, names: _Names, rate: float) -> Track:
    """The compiled track of a guiding track spec (the one place a guiding kind is dispatched on)."""
    rig, sk = names.rig, names.rig.skeleton
    section = getattr(rig, "guiding", None)
    start, duration = spec.start, spec.guide_duration

    def gaze(where: Where) -> GazeSpec:
        if section is None or section.gaze is None:
            raise where.error(f"rig {rig.name!r} has no guiding.gaze section (the chain of DoFs that share "
                              "the gaze): add one to the rig (docs/motion.md, 'Guiding tracks')")
        return section.gaze

    def check_aim(target: AimTarget) -> None:
        if target.effector is not None and target.effector not in sk.frame_names:
            raise target.where.error(f"unknown effector {target.effector!r} of rig {rig.name!r}", names.effectors)

    def joints(values: dict[str, float], where: Where, key: str) -> dict[int, float]:
        return names.joints(values, {k: where_of(where, f"{key}.{k}") for k in values})

    match guide:
        case LookAtSpec():
            check_aim(guide.target)
            return LookAtTrack(spec.name, start, duration, names, gaze(guide.where), guide.target, guide.vergence)
        case PointAtSpec():
            check_aim(guide.target)
            if guide.effector not in names.effectors:
                raise guide.where.error(f"unknown effector {guide.effector!r} of rig {rig.name!r}",
                                        names.effectors, key="effector")
            return PointAtTrack(spec.name, start, duration, guide.effector, np.array(guide.axis), guide.target,
                                math.radians(guide.speed))
        case ReachSpec():
            if guide.effector not in names.effectors:
                raise guide.where.error(f"unknown effector {guide.effector!r} of rig {rig.name!r}",
                                        names.effectors, key="effector")
            posture: dict[int, float] = {}
            if guide.posture is not None:
                if guide.posture not in rig.poses:
                    raise guide.where.error(f"unknown pose {guide.posture!r} of rig {rig.name!r}", sorted(rig.poses),
                                            key="posture")
                q = rig.pose(guide.posture)
                posture = {i: float(q[i]) for i in sorted(names.chains[guide.effector])}
            return ReachTrack(spec.name, start, duration, guide.effector, np.array(guide.point), posture,
                              guide.move, guide.segment.method, guide.segment.handles)
        case BlinkSpec():
            if guide.closed is not None:
                closed = joints(guide.closed, guide.where, "closed")
            elif section is not None and section.blink:
                closed = dict(section.blink)
            else:
                raise guide.where.error(f"give the lids' closed values (closed: {{DOF: deg}}) or a guiding.blink "
                                        f"section in rig {rig.name!r}", list(names.dofs))
            rest = rig.rest()
            shortest = max(_min_jerk_time(abs(c - rest[i]), rig.safety.max_velocity[sk.dof_names[i]] * MARGIN,
                                          rig.safety.max_acceleration[sk.dof_names[i]] * MARGIN)
                           for i, c in closed.items())
            return SignalTrack(spec.name, start, duration, list(closed), BlinkSignal(guide, closed, shortest))
        case SaccadesSpec():
            if guide.dofs is not None:
                dofs = [names.dof(d, where_of(guide.where, "dofs")) for d in guide.dofs]
            else:
                first = gaze(guide.where).stages[0]
                dofs = [i for i in (first.pan, first.tilt) if i is not None]
            amp = math.radians(guide.amplitude)
            vmax = min(rig.safety.max_velocity[sk.dof_names[i]] for i in dofs) * MARGIN
            amax = min(rig.safety.max_acceleration[sk.dof_names[i]] for i in dofs) * MARGIN
            move = max(guide.move_ms / 1000, _min_jerk_time(2 * amp, vmax, amax))
            return SignalTrack(spec.name, start, duration, dofs, SaccadeSignal(guide, dofs, move))
        case BreatheSpec():
            amps = joints(guide.joints, guide.where, "joints")
            period, inhale = guide.period, guide.inhale

            def breathe(tl: float, state: State) -> dict[int, float]:
                b = breath(tl / period, inhale)
                return {i: a * b for i, a in amps.items()}

            return SignalTrack(spec.name, start, duration, list(amps), breathe)
        case NoiseSpec():
            amps = joints(guide.joints, guide.where, "joints")
            gens = {i: GradientNoise(guide.seed * 1_000_003 + k, guide.frequency, guide.octaves, guide.persistence)
                    for k, i in enumerate(sorted(amps))}
            fade, end = guide.fade, duration

            def noise(tl: float, state: State) -> dict[int, float]:
                w = 1.0
                if fade > 0:
                    u = min(tl / fade, 1.0) if end is None else min(tl / fade, max(end - tl, 0.0) / fade, 1.0)
                    w = u * u * (3 - 2 * u)
                return {i: amps[i] * w * gens[i](tl) for i in amps}

            return SignalTrack(spec.name, start, duration, list(amps), noise)
        case JawFromAudioSpec():
            name = guide.dof or (section.jaw if section is not None else None)
            if name is None:
                raise guide.where.error(f"give the jaw's DoF (dof: NAME) or a guiding.jaw entry in rig "
                                        f"{rig.name!r}", list(names.dofs), key="dof")
            i = names.dof(name, where_of(guide.where, "dof"))
            try:
                audio = read_audio(guide.file)
            except AudioError as exc:
                raise guide.where.error(f"{guide.file}: {exc}", key="file") from None
            env = jaw_envelope(audio, guide.attack_ms / 1000, guide.release_ms / 1000, guide.follower, guide.gain,
                               guide.threshold)
            shut = names.value(i, guide.closed) if guide.closed is not None else float(sk.lower[i])
            opened = names.value(i, guide.open)
            for what, v in (("closed", shut), ("open", opened)):
                if not sk.lower[i] - 1e-9 <= v <= sk.upper[i] + 1e-9:
                    raise guide.where.error(f"{what} value is outside the limits of DoF {name!r}", key=what)
            d = sk.dof_names[i]
            vmax, amax = rig.safety.max_velocity[d] * MARGIN, rig.safety.max_acceleration[d] * MARGIN
            look = (guide.lookahead_ms / 1000 if guide.lookahead_ms is not None
                    else jaw_lag(env, shut, opened, vmax, amax, rate))
            length = audio.duration if duration is None else duration
            return JawTrack(spec.name, start, length, names, i, env, shut, opened, look, str(guide.file), audio)
        case _:
            assert_never(guide)


def where_of(where: Where, key: str) -> Where:
    """``where`` one key deeper."""
    from puppet.motion.script import Where as W

    return W(where.file, f"{where.key}.{key}", where.line)
