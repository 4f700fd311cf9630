"""Compiled timelines: tracks of steps or keyframes in SI units, sampled forward in time.

A track is sampled with a non-decreasing time ``t`` [s] (script time) and a :class:`State` that says
where the puppet is (the last frame), because steps start "from where it is": a step's start value for a
channel is the track's own last value for it, or else the puppet's current value (captured the first time
the step is sampled). Keyframe tracks capture the starting value of a channel whose first key is after 0.

A sample gives joint values by DoF index (absolute for ``mode: set``, offsets for ``mode: add``) and
effector targets (world position [m] and optional rotation) by effector name.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from puppet.kinematics.aim import Aim
from puppet.kinematics.transforms import make_transform, rotation_exp, rotation_log
from puppet.motion.interp import SPLINES, Curve, Easing, Segment, easing


class State(Protocol):
    """Where the puppet is, as the timeline needs it."""

    def joint_value(self, index: int) -> float:
        """Current value of DoF ``index`` without additive layers [rad or m]."""

    def effector_pose(self, name: str, overlay: dict[int, float] | None = None) -> np.ndarray:
        """Current world transform (4x4) of an effector [m]; ``overlay`` DoF values [rad or m] replace
        the current ones first (a track's own just-finished values)."""


@dataclass(frozen=True)
class EffectorTarget:
    """A world-frame target: ``position`` [m] (3,), ``rotation`` 3x3 or None (position only); or, with
    ``aim``, an aim target (the effector's axis at a point or along a direction, position free: then
    ``position`` is only the point aimed at [m], for the run log and plots)."""

    position: np.ndarray
    rotation: np.ndarray | None = None
    aim: Aim | None = None

    def goal(self) -> np.ndarray | Aim:
        """The ``solve_ik`` target value: the Aim, the 4x4 pose [m] or the position [m]."""
        if self.aim is not None:
            return self.aim
        return self.position if self.rotation is None else make_transform(self.rotation, self.position)


@dataclass
class TrackSample:
    """What one track asks for at one instant."""

    joints: dict[int, float]
    effectors: dict[str, EffectorTarget]


@dataclass(frozen=True)
class Target:
    """A compiled effector target: exactly one of ``position``/``offset`` [m]; at most one of ``rotation``
    (absolute world orientation, 3x3) or ``turn`` (world-frame rotation applied to where it is)."""

    position: np.ndarray | None
    offset: np.ndarray | None
    rotation: np.ndarray | None
    turn: np.ndarray | None = None

    def resolve(self, start: np.ndarray) -> np.ndarray:
        """World position [m] given the effector's start position [m]."""
        return self.position.copy() if self.position is not None else start + self.offset

    def orientation(self, start: np.ndarray | None) -> np.ndarray | None:
        """World orientation (3x3) given the effector's start orientation, or None (position only)."""
        if self.turn is not None and start is not None:
            return self.turn @ start
        return self.rotation


@dataclass(frozen=True)
class Step:
    """A compiled step of ``duration`` [s], whatever its kind in the script: it moves ``joints``
    {index: value [rad or m]} (by those amounts when ``relative``) and/or effectors to ``targets``;
    a step with neither holds.

    ``releases``: effectors whose held targets the step drops (it moves DoFs of their chains);
    ``chain``: the DoFs its IK targets move.
    """

    duration: float
    segment: Segment
    joints: dict[int, float] = field(default_factory=dict)
    relative: bool = False
    targets: dict[str, Target] = field(default_factory=dict)
    releases: frozenset[str] = frozenset()
    chain: frozenset[int] = frozenset()


def slerp(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    """Rotation a fraction ``s`` of the way from R0 to R1 (geodesic; s outside [0, 1] extrapolates)."""
    return R0 @ rotation_exp(s * rotation_log(R0.T @ R1))


class Track:
    """Base of the compiled tracks: layering ``mode``, ``start`` [s], loops and repeats."""

    def __init__(self, name: str, mode: str, start: float, loop: bool, repeat: int, period: float) -> None:
        self.name, self.mode, self.start, self.loop, self.repeat = name, mode, start, loop, repeat
        self.period = period
        self.ik_lock: frozenset[int] = frozenset()       # DoFs IK must not move for this track's targets
        self.active_dofs: set[int] = set()
        self.effector_names: set[str] = set()

    @property
    def end(self) -> float:
        """Script time the track ends [s] (inf when it loops)."""
        return math.inf if self.loop else self.start + self.period * self.repeat

    def _local(self, t: float) -> tuple[int, float] | None:
        """(pass index, time within the pass) or None before the start / after the end."""
        tl = t - self.start
        if tl < -1e-12 or t > self.end + 1e-9:
            return None
        if self.period <= 0:
            return 0, 0.0
        n = int(max(tl, 0.0) // self.period)
        if not self.loop:
            n = min(n, self.repeat - 1)
        return n, min(max(tl - n * self.period, 0.0), self.period)

    def sample(self, t: float, state: State) -> TrackSample | None:
        """What this track asks for at script time ``t`` [s], or None when it is not playing."""
        raise NotImplementedError

    def reset(self) -> None:
        """Forget captured state so the track can be played again."""
        raise NotImplementedError


class StepTrack(Track):
    """Steps one after another, each from where the previous one left the puppet."""

    def __init__(self, name: str, mode: str, start: float, loop: bool, repeat: int,
                 steps: list[Step]) -> None:
        super().__init__(name, mode, start, loop, repeat, sum(s.duration for s in steps))
        self.steps = steps
        self.chains: dict[str, frozenset[int]] = {}     # effector -> DoFs that move it (from the IK steps)
        self.t0 = np.cumsum([0.0] + [s.duration for s in steps])
        self._ease: list[Easing] = [easing(s.segment.method, s.segment.handles) for s in steps]
        for s in steps:
            self.active_dofs.update(s.joints)
            self.effector_names.update(s.targets)
        self.reset()

    def reset(self) -> None:
        """Forget what was captured so the track can be played again from the start."""
        self._pass = -1
        self._k = -1
        self._joints: dict[int, float] = {}            # the track's held values (end of finished steps)
        self._stale: set[int] = set()                  # held values IK has since moved
        self._just: dict[int, float] = {}              # values of steps finished in this sample
        self._effs: dict[str, EffectorTarget] = {}
        self._from: dict[int, float] = {}
        self._to: dict[int, float] = {}
        self._efrom: dict[str, EffectorTarget] = {}
        self._eto: dict[str, EffectorTarget] = {}

    def _initial(self, index: int, state: State) -> float:
        if self.mode == "add":                           # offsets continue from the track's own last value
            return self._joints.get(index, 0.0)
        if index in self._joints and index not in self._stale:
            return self._joints[index]                   # what this track last asked for
        return state.joint_value(index)                  # else from where the puppet is

    def _begin(self, k: int, state: State) -> None:
        step = self.steps[k]
        self._from, self._to, self._efrom, self._eto = {}, {}, {}, {}
        released = [name for name in step.releases if name in self._effs]
        for name in released:                            # joint moves in an effector's chain free it
            del self._effs[name]
        if released and self._stale:                     # IK moved those DoFs: hold them where they are
            for i in list(self._stale):
                if i in self._joints:
                    self._joints[i] = state.joint_value(i)
            self._stale -= set().union(*(self.chains.get(n, frozenset()) for n in released))
        for i, v in step.joints.items():
            a = self._initial(i, state)
            self._from[i] = a
            self._to[i] = a + v if step.relative else v
        if step.targets:
            for name, tgt in step.targets.items():
                if name in self._effs:
                    start = self._effs[name]
                    if start.rotation is None:
                        T = state.effector_pose(name, self._fresh())
                        start = EffectorTarget(start.position, T[:3, :3].copy())
                else:
                    T = state.effector_pose(name, self._fresh())
                    start = EffectorTarget(T[:3, 3].copy(), T[:3, :3].copy())
                self._efrom[name] = start
                self._eto[name] = EffectorTarget(tgt.resolve(start.position), tgt.orientation(start.rotation))
        self._stale |= step.chain                        # IK will move these: held values go stale

    def _fresh(self) -> dict[int, float] | None:
        """Values of steps that finished within this sample (the last frame does not show them yet)."""
        if self.mode == "add":
            return None
        return {i: v for i, v in self._just.items() if i not in self._stale}

    def _finish(self) -> None:
        self._joints.update(self._to)
        self._just.update(self._to)
        self._stale -= set(self._to)
        for name, tgt in self._eto.items():
            self._effs[name] = tgt
        self._from, self._to, self._efrom, self._eto = {}, {}, {}, {}

    def sample(self, t: float, state: State) -> TrackSample | None:
        self._just = {}
        loc = self._local(t)
        if loc is None:
            if self._k >= 0 and t > self.end:                  # finish what is left of the last pass
                self._advance(len(self.steps) - 1, state)
                self._finish()
                self._k = len(self.steps)
            return None
        n, tl = loc
        if n != self._pass:
            if self._k >= 0:
                self._advance(len(self.steps) - 1, state)
                self._finish()
            self._pass, self._k = n, -1
        k = int(np.searchsorted(self.t0[1:], tl, side="right"))
        k = min(k, len(self.steps) - 1)
        self._advance(k, state)
        step = self.steps[k]
        u = 1.0 if step.duration <= 0 else min(max((tl - self.t0[k]) / step.duration, 0.0), 1.0)
        e = self._ease[k](u)
        joints = dict(self._joints)
        for i, a in self._from.items():
            joints[i] = a + (self._to[i] - a) * e
        effs = dict(self._effs)
        for name, ea in self._efrom.items():
            b = self._eto[name]
            p = ea.position + (b.position - ea.position) * e
            R = None
            if b.rotation is not None:
                R = slerp(ea.rotation, b.rotation, e) if ea.rotation is not None else b.rotation
            effs[name] = EffectorTarget(p, R)
        return TrackSample(joints, effs)

    def _advance(self, k: int, state: State) -> None:
        while self._k < k:
            if self._k >= 0:
                self._finish()
            self._k += 1
            self._begin(self._k, state)


@dataclass(frozen=True)
class JointKey:
    """A keyframe value of one DoF: time [s], value [rad or m], the segment arriving at it."""

    at: float
    value: float
    segment: Segment


@dataclass(frozen=True)
class EffectorKey:
    """A keyframe target of one effector: time [s], target, the segment arriving at it."""

    at: float
    target: Target
    segment: Segment


class KeyframeTrack(Track):
    """Per-channel curves through keyframes (joint values or effector positions/rotations)."""

    def __init__(self, name: str, mode: str, start: float, loop: bool, repeat: int, period: float,
                 joints: dict[int, list[JointKey]], effectors: dict[str, list[EffectorKey]]) -> None:
        super().__init__(name, mode, start, loop, repeat, period)
        self.joint_keys, self.effector_keys = joints, effectors
        self.active_dofs.update(joints)
        self.effector_names.update(effectors)
        self.reset()

    def reset(self) -> None:
        """Forget the captured start values so the track can be played again from the start."""
        self._curves: dict[int, Curve] | None = None
        self._pcurves: dict[str, Curve] = {}
        self._rkeys: dict[str, tuple[np.ndarray, list[np.ndarray], list[Easing]]] = {}

    def _build(self, state: State) -> None:
        self._curves = {}
        for i, keys in self.joint_keys.items():
            times = [k.at for k in keys]
            values = [k.value for k in keys]
            segs = [k.segment for k in keys[1:]]
            if times[0] > 0:
                start = 0.0 if self.mode == "add" else state.joint_value(i)
                times, values, segs = [0.0, *times], [start, *values], [keys[0].segment, *segs]
            self._curves[i] = Curve(times, values, segs, periodic=self.loop)
        for name, ekeys in self.effector_keys.items():
            T = state.effector_pose(name)
            p0, R0 = T[:3, 3].copy(), T[:3, :3].copy()
            times = [k.at for k in ekeys]
            points = [k.target.resolve(p0) for k in ekeys]
            segs = [k.segment for k in ekeys[1:]]
            if times[0] > 0:
                times, points, segs = [0.0, *times], [p0, *points], [ekeys[0].segment, *segs]
            self._pcurves[name] = Curve(times, points, segs, periodic=self.loop)
            rot = [(k.at, k.target.orientation(R0), k.segment) for k in ekeys
                   if k.target.rotation is not None or k.target.turn is not None]
            if rot:
                if rot[0][0] > 0:
                    rot.insert(0, (0.0, R0, rot[0][2]))
                eases = [easing("ease-in-out" if s.method in SPLINES else s.method, s.handles)
                         for _, _, s in rot[1:]]
                rots = [r[1] for r in rot]
                self._rkeys[name] = (np.array([r[0] for r in rot]), [R for R in rots if R is not None], eases)

    def sample(self, t: float, state: State) -> TrackSample | None:
        loc = self._local(t)
        if loc is None:
            return None
        if self._curves is None:
            self._build(state)
        assert self._curves is not None
        _, tl = loc
        joints = {i: float(c(tl)) for i, c in self._curves.items()}
        effs = {}
        for name, c in self._pcurves.items():
            R = None
            if name in self._rkeys:
                times, rots, eases = self._rkeys[name]
                if tl <= times[0] or len(times) == 1:
                    R = rots[0]
                elif tl >= times[-1]:
                    R = rots[-1]
                else:
                    j = int(np.searchsorted(times, tl, side="right")) - 1
                    u = (tl - times[j]) / (times[j + 1] - times[j])
                    R = slerp(rots[j], rots[j + 1], eases[j](u))
            effs[name] = EffectorTarget(np.asarray(c(tl), dtype=float), R)
        return TrackSample(joints, effs)


@dataclass
class Timeline:
    """A compiled script: tracks bottom layer first, control ``rate`` [Hz], ``duration`` [s]."""

    name: str
    rate: float
    duration: float
    tracks: list[Track]
    dof_names: list[str]

    @property
    def effectors(self) -> list[str]:
        """Every effector some track targets."""
        return sorted({e for t in self.tracks for e in t.effector_names})

    @property
    def dofs(self) -> list[str]:
        """Every DoF some track sets or offsets, in skeleton order."""
        used = set().union(*(t.active_dofs for t in self.tracks)) if self.tracks else set()
        return [n for i, n in enumerate(self.dof_names) if i in used]

    def reset(self) -> None:
        """Make every track ready to play again from t = 0."""
        for t in self.tracks:
            t.reset()

    def times(self) -> np.ndarray:
        """Frame times [s] at the control rate from 0 to ``duration`` (the last frame at ``duration``)."""
        n = int(math.floor(self.duration * self.rate + 1e-9))
        t = np.arange(n + 1) / self.rate
        if self.duration - t[-1] > 1e-9:
            t = np.append(t, self.duration)
        return t
