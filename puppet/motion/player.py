"""Turn a timeline into whole-body frames: layer the tracks, then solve IK (warm-started) where needed.

Layering, bottom track first: ``mode: set`` tracks replace the values of the DoFs they name,
``mode: add`` tracks add offsets to them. DoFs nobody names keep their last value. When effectors have
targets, IK owns the DoFs that move them: it starts from the last frame's values of those DoFs (warm
start) and its null space pulls toward the layered joint values (so joint tracks still shape the posture
of a redundant chain). Pure: no bus, no clock; the runner and the renderer both use it.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from puppet.kinematics import IKResult, Skeleton, solve_ik
from puppet.kinematics.backend import warm_up
from puppet.motion.chains import chain_dofs
from puppet.motion.timeline import EffectorTarget, State, Timeline

#: IK options used per frame unless the caller overrides them (warm start: no random restarts)
FRAME_IK_OPTIONS: dict[str, Any] = {"restarts": 0, "max_iterations": 50}


class Sampled(NamedTuple):
    """What the tracks ask for at one instant: joint sets and offsets by DoF index [rad or m], effector
    targets, and the DoFs IK must not move."""

    sets: dict[int, float]
    offsets: dict[int, float]
    targets: dict[str, EffectorTarget]
    locked: set[int]


@dataclass
class Frame:
    """One evaluated instant.

    Attributes:
        t: script time [s].
        q: whole-body joint values [rad or m], ``skeleton.dof_names`` order.
        targets: effector name -> world target it was asked to reach.
        ik: the IK result of this frame, or None when no effector had a target.
    """

    t: float
    q: np.ndarray
    targets: dict[str, EffectorTarget] = field(default_factory=dict)
    ik: IKResult | None = None


class Player:
    """Evaluates a timeline frame by frame, with non-decreasing times.

    Args:
        timeline: the compiled script (reset here, so a timeline can be played again).
        skeleton: the rig's skeleton.
        q_start: where the puppet is at t = 0 [rad or m], ``dof_names`` order.
        ik_options: options for ``solve_ik`` (default ``FRAME_IK_OPTIONS``).
    """

    def __init__(self, timeline: Timeline, skeleton: Skeleton, q_start: np.ndarray,
                 ik_options: dict[str, Any] | None = None) -> None:
        self.timeline, self.skeleton = timeline, skeleton
        timeline.reset()
        self.q_base = np.array(q_start, dtype=float)      # layered values without additive offsets
        self.q_last = self.q_base.copy()                  # the last frame, offsets and IK included
        self.ik_options = dict(FRAME_IK_OPTIONS if ik_options is None else ik_options)
        self._pose_cache: dict[str, np.ndarray] = {}
        self._sets: dict[int, float] = {}
        self._chains: dict[tuple[str, ...], np.ndarray] = {}
        #: the per-frame IK call, ``solve_ik``'s signature (``puppet.motion.ahead`` puts batched frames here)
        self.ik_solver: Callable[..., IKResult] = solve_ik
        if timeline.effectors:           # IK ahead: load the compiled IK kernel now, not in the first frame
            warm_up(str(self.ik_options.get("backend", "auto")))

    # -- State protocol used by the tracks ---------------------------------------------------------
    def joint_value(self, index: int) -> float:
        """The current layered value of DoF ``index`` [rad or m] (without additive offsets): what the
        lower tracks ask for in this frame, else the last frame's value."""
        if index in self._sets:
            return float(self._sets[index])
        return float(self.q_base[index])

    def effector_pose(self, name: str, overlay: dict[int, float] | None = None) -> np.ndarray:
        """World transform (4x4) of an effector [m]: the last frame, updated with what lower tracks ask
        in this frame and with ``overlay`` (DoF index -> value [rad or m])."""
        if not self._sets and not overlay:
            if name not in self._pose_cache:
                self._pose_cache[name] = self.skeleton.frame(self.q_last, name)
            return self._pose_cache[name]
        q = self.q_last.copy()
        for i, v in self._sets.items():
            q[i] = v
        for i, v in (overlay or {}).items():
            q[i] = v
        return self.skeleton.frame(q, name)

    # ----------------------------------------------------------------------------------------------
    def frame(self, t: float) -> Frame:
        """Evaluate the timeline at script time ``t`` [s] (not before the previous call's ``t``)."""
        return self._finish(t, self._sample(t, self))

    def _sample(self, t: float, state: State) -> Sampled:
        """Sample every track at ``t`` [s] against ``state`` (the player, or a view of it)."""
        sets: dict[int, float] = {}
        offsets: dict[int, float] = {}
        targets: dict[str, EffectorTarget] = {}
        locked: set[int] = set()
        self._sets = sets
        for track in self.timeline.tracks:
            out = track.sample(t, state)
            if out is None:
                continue
            if out.effectors:
                locked |= track.ik_lock
            if track.mode == "add":
                for i, v in out.joints.items():
                    offsets[i] = offsets.get(i, 0.0) + v
            else:
                sets.update(out.joints)
                targets.update(out.effectors)
        return Sampled(sets, offsets, targets, locked)

    def _finish(self, t: float, sampled: Sampled) -> Frame:
        """Layer one sampled instant onto the last frame, solve its IK (``ik_solver``) and make it the last."""
        sets, offsets, targets, locked = sampled
        base = self.q_base.copy()
        for i, v in sets.items():
            base[i] = v
        q = base.copy()
        for i, v in offsets.items():
            q[i] += v
        ik = None
        if targets:
            key = tuple(sorted(targets))
            if key not in self._chains:
                self._chains[key] = chain_dofs(self.skeleton, key)
            chain = self._chains[key]
            q0 = q.copy()
            q0[chain] = self.q_last[chain]
            goals = {n: tg.goal() for n, tg in targets.items()}
            options = dict(self.ik_options)
            options.setdefault("rest", self.skeleton.clip(q))
            if locked:                       # locked DoFs keep this frame's layered value
                idx = sorted(locked)
                q0[idx] = q[idx]
                names = self.skeleton.dof_names
                options["locked"] = (*options.get("locked", ()), *(names[i] for i in idx))
            ik = self.ik_solver(self.skeleton, goals, q0, **options)
            q = ik.q.copy()
            base[chain] = q[chain]
            in_chain = set(chain.tolist())
            for i, v in offsets.items():
                if i in in_chain:
                    base[i] -= v
        self.q_base, self.q_last = base, q
        self._pose_cache = {}
        return Frame(t, q.copy(), targets, ik)

    def frames(self, times: np.ndarray | None = None) -> list[Frame]:
        """Evaluate at ``times`` [s] (default: the timeline's control-rate frame times)."""
        times = self.timeline.times() if times is None else times
        return [self.frame(float(t)) for t in times]
