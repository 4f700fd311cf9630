"""Script specs + rig -> a :class:`Timeline` in SI units, with names checked against the rig.

Degrees become radians for rotation DoFs (translation DoFs stay in metres), ``rpy``/``rpy_offset`` degrees become a
rotation matrix (``Rz(yaw) Ry(pitch) Rx(roll)``, the rig format's convention). Unknown DoF, pose or
effector names raise ``ScriptError`` at the key and line that named them, listing the valid names.
"""
from __future__ import annotations

import fnmatch
import math
import sys
from typing import NoReturn

import numpy as np

from puppet import limits
from puppet.errors import ScriptError
from puppet.kinematics.backend import warm_up
from puppet.kinematics.transforms import rpy_to_matrix
from puppet.motion.chains import chain_dofs
from puppet.motion.samples import SampleTrack, SamplesSpec
from puppet.motion.script import (HoldStep, IkStep, JointsStep, KeySpec, PoseStep, Script, StepSpec, TargetSpec,
                                  TrackSpec, Where)
from puppet.motion.timeline import (EffectorKey, JointKey, KeyframeTrack, Step, StepTrack, Target,
                                    Timeline, Track)
from puppet.rig.model import Rig

if sys.version_info >= (3, 11):
    from typing import assert_never
else:  # pragma: no cover - Python 3.10
    def assert_never(value: NoReturn) -> NoReturn:
        """A branch a type checker proves unreachable."""
        raise AssertionError(f"unhandled step kind {type(value).__name__}")


class _Names:
    def __init__(self, rig: Rig) -> None:
        sk = rig.skeleton
        self.rig = rig
        self.dofs = {n: i for i, n in enumerate(sk.dof_names)}
        self.rotation = sk.rotational
        self.effectors = [e.name for e in sk.effectors]
        self.chains = {e: set(chain_dofs(sk, [e]).tolist()) for e in self.effectors}

    def releases(self, dofs: set[int]) -> frozenset[str]:
        return frozenset(e for e, chain in self.chains.items() if chain & dofs)

    def dof(self, name: str, where: Where) -> int:
        if name not in self.dofs:
            raise where.error(f"unknown DoF {name!r} of rig {self.rig.name!r}", list(self.dofs))
        return self.dofs[name]

    def value(self, index: int, v: float) -> float:
        return math.radians(v) if self.rotation[index] else float(v)

    def joints(self, values: dict[str, float], where: dict[str, Where]) -> dict[int, float]:
        out = {}
        for name, v in values.items():
            i = self.dof(name, where[name])
            out[i] = self.value(i, v)
        return out

    def target(self, name: str, spec: TargetSpec) -> Target:
        if name not in self.effectors:
            raise spec.where.error(f"unknown effector {name!r} of rig {self.rig.name!r}", self.effectors)
        R = turn = None
        if spec.rpy is not None:
            R = rpy_to_matrix(*(math.radians(a) for a in spec.rpy))
        if spec.rpy_offset is not None:
            turn = rpy_to_matrix(*(math.radians(a) for a in spec.rpy_offset))
        return Target(None if spec.position is None else np.array(spec.position, dtype=float),
                      None if spec.offset is None else np.array(spec.offset, dtype=float), R, turn)


def _step(s: StepSpec, names: _Names) -> Step:
    """The one place a step's kind is dispatched on (a type checker flags a kind without a branch)."""
    match s:
        case PoseStep():
            if s.pose not in names.rig.poses:
                raise s.where.error(f"unknown pose {s.pose!r} of rig {names.rig.name!r}",
                                    sorted(names.rig.poses), key="pose")
            pose = names.rig.pose(s.pose)
            return Step(s.duration, s.segment, joints={i: float(v) for i, v in enumerate(pose)},
                        releases=frozenset(names.effectors))
        case JointsStep():
            joints = names.joints(s.joints, s.joint_where)
            return Step(s.duration, s.segment, joints=joints, relative=s.relative,
                        releases=names.releases(set(joints)))
        case IkStep():
            targets = {e: names.target(e, t) for e, t in s.targets.items()}
            chain = frozenset().union(*(names.chains[e] for e in targets))
            return Step(s.duration, s.segment, targets=targets, chain=chain)
        case HoldStep():
            return Step(s.duration, s.segment)
        case _:
            assert_never(s)


def _keyframes(spec: TrackSpec, keys: tuple[KeySpec, ...], names: _Names) -> KeyframeTrack:
    joints: dict[int, list[JointKey]] = {}
    effs: dict[str, list[EffectorKey]] = {}
    for k in keys:
        for i, v in names.joints(k.joints, k.joint_where).items():
            joints.setdefault(i, []).append(JointKey(k.at, v, k.segment))
        for e, t in k.targets.items():
            effs.setdefault(e, []).append(EffectorKey(k.at, names.target(e, t), k.segment))
    period = keys[-1].at
    if (spec.loop or spec.repeat > 1) and spec.mode == "set":
        late = [names.rig.skeleton.dof_names[i] for i, ks in joints.items() if ks[0].at > 0]
        late += [e for e, ks in effs.items() if ks[0].at > 0]
        if late:
            raise spec.where.error(f"a repeating keyframe track must give every channel a key at 0 s; "
                                   f"missing for {', '.join(late)}")
    return KeyframeTrack(spec.name, spec.mode, spec.start, spec.loop, spec.repeat, period, joints, effs)


def _samples(spec: TrackSpec, table: SamplesSpec, names: _Names) -> SampleTrack:
    """A ``samples:`` table in SI units (rotation columns degrees -> rad), its columns checked against the rig."""
    dofs = []
    for name in table.joints:
        if name not in names.dofs:
            raise table.error(f"unknown DoF {name!r} of rig {names.rig.name!r}", list(names.dofs))
        dofs.append(names.dofs[name])
    rot = names.rotation[dofs]
    values = np.where(rot, np.radians(table.values), table.values)
    if (spec.loop or spec.repeat > 1) and spec.mode == "set" and table.times[0] > 0:
        raise spec.where.error("a repeating table must have a row at 0 s (it gives every channel its start)")
    return SampleTrack(spec.name, spec.mode, spec.start, spec.loop, spec.repeat, table.times, values, dofs)


def _lock(spec: TrackSpec, names: _Names) -> frozenset[int]:
    out: set[int] = set()
    for pattern in spec.ik_lock:
        hits = [i for n, i in names.dofs.items() if fnmatch.fnmatchcase(n, pattern)]
        if not hits:
            raise spec.where.error(f"ik_lock pattern {pattern!r} matches no DoF of rig {names.rig.name!r}",
                                   list(names.dofs), key="ik_lock")
        out.update(hits)
    return frozenset(out)


def compile_script(script: Script, rig: Rig) -> Timeline:
    """Turn a parsed script into a timeline for ``rig`` (SI units, DoF indices in skeleton order).

    Raises:
        ScriptError: unknown DoF/pose/effector names, or a length that cannot be worked out.
    """
    names = _Names(rig)
    tracks: list[Track] = []
    for spec in script.tracks:
        if spec.guide is not None:
            from puppet.motion.guided import compile_guide

            track: Track = compile_guide(spec, spec.guide, names, script.rate)
        elif spec.steps is not None:
            step_track = StepTrack(spec.name, spec.mode, spec.start, spec.loop, spec.repeat,
                                   [_step(s, names) for s in spec.steps])
            step_track.chains = {e: frozenset(c) for e, c in names.chains.items()}
            track = step_track
        elif spec.samples is not None:
            track = _samples(spec, spec.samples, names)
        else:
            assert spec.keyframes is not None
            track = _keyframes(spec, spec.keyframes, names)
        track.ik_lock = _lock(spec, names)
        tracks.append(track)
    if script.duration is not None:
        duration = script.duration
    else:
        ends = [t.end for t in tracks if not t.loop]
        if not ends:
            raise ScriptError(str(script.path), "duration", "every track loops: give the script a duration "
                              "[s]")
        duration = max(ends)
    check_frames(float(duration), script.rate, str(script.path),
                 "duration" if script.duration is not None else _longest(script, tracks))
    timeline = Timeline(script.name, script.rate, float(duration), tracks, list(rig.skeleton.dof_names))
    if timeline.effectors:       # IK ahead: load the compiled IK kernel now, before a rig goes live
        warm_up()
    return timeline


def _longest(script: Script, tracks: list[Track]) -> str:
    """Key path of the track that ends last (what makes the script long)."""
    ends = [t.end for t in tracks]
    return script.tracks[ends.index(max(ends))].where.key


def check_frames(duration: float, rate: float, file: str, key: str = "duration", what: str = "the script") -> None:
    """Refuse a timeline of more than ``MAX_FRAMES`` control frames (``duration`` [s] x ``rate`` [Hz])."""
    frames = duration * rate
    if not frames <= limits.MAX_FRAMES:
        raise ScriptError(file, key, f"{what} lasts {duration:.6g} s: {frames:.3g} frames at {rate:g} Hz, "
                          f"more than the {limits.MAX_FRAMES:,} allowed")
