"""Run a timeline on a live rig: lead-in ramp, then stream every frame through the safety layer.

The runner asks the runtime for everything that touches servos (``read_positions``, ``move_to``,
``stream``); it never bypasses the safety layer. What happened is kept in a :class:`RunLog` (script
values, goals sent, positions read back, IK results) from which :mod:`puppet.motion.stats` builds the
report. Ctrl-C stops the stream; the log so far is returned with ``interrupted=True`` and the caller's
``with connect(...)`` block then runs the exit sequence.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from puppet.motion.ahead import PlanStats, plan_frames, run_times
from puppet.motion.player import Frame, Player
from puppet.motion.timeline import Timeline
from puppet.rig.model import Rig


class Live(Protocol):
    """The part of ``puppet.runtime.LiveRig`` the runner uses."""

    def read_positions(self, strict: bool = True) -> dict[str, float]: ...
    def move_to(self, q: Mapping[str, float], duration: float = 1.0, rate: float | None = None,
                settle: float = 2.0) -> Any: ...
    def stream(self, source: Callable[[float], Mapping[str, float] | None], rate: float,
               read_back: bool = True, on_frame: Callable[[Any, dict[str, float]], None] | None = None
               ) -> Any: ...
    def rate_limit(self, read_back: bool = True) -> float: ...


@dataclass
class RunLog:
    """Everything one run produced, frame by frame (servo-driven DoFs in ``dofs`` order).

    Attributes:
        dofs: servo-driven DoF names (the columns).
        t: script time of each frame [s].
        sent_at: runtime clock when each frame went out [s].
        commanded: what the script asked [rad or m], (frames, dofs).
        goals: what the safety layer sent [rad or m].
        present: positions read back in the same bus cycle [rad or m] (NaN when not read).
        clamped, slew_limited: DoFs the safety layer changed, per frame.
        q: whole-body script frames [rad or m] (all skeleton DoFs), for effector paths.
        targets: effector -> list of (frame index, target position [m]) for the frames it had one.
        ik_converged, ik_error: per frame (None / NaN when the frame had no IK).
        ik_aim_error: per frame, the largest angle [rad] between an aim target's axis and its point or
            direction (NaN when the frame had no aim target; see ``aim_error``).
        stream: the runtime's ``StreamStats`` of the script; lead_in: that of the lead-in ramp.
        wall_time: wall-clock duration of the script part [s].
        interrupted: Ctrl-C stopped it (``interrupt``: the exception, e.g. a SIGTERM the CLI raised).
        read_back, rate_limit: whether positions were read; highest frame rate the buses carry [Hz].
        plan: what evaluating the frames ahead did (None when they were evaluated during the stream).
    """

    dofs: list[str]
    t: list[float] = field(default_factory=list)
    sent_at: list[float] = field(default_factory=list)
    commanded: list[np.ndarray] = field(default_factory=list)
    goals: list[np.ndarray] = field(default_factory=list)
    present: list[np.ndarray] = field(default_factory=list)
    clamped: list[set[str]] = field(default_factory=list)
    slew_limited: list[set[str]] = field(default_factory=list)
    q: list[np.ndarray] = field(default_factory=list)
    targets: dict[str, list[tuple[int, np.ndarray]]] = field(default_factory=dict)
    ik_converged: list[bool | None] = field(default_factory=list)
    ik_error: list[float] = field(default_factory=list)
    ik_aim_error: list[float] = field(default_factory=list)
    stream: Any = None
    lead_in: Any = None
    wall_time: float = 0.0
    interrupted: bool = False
    interrupt: BaseException | None = None
    read_back: bool = True
    rate_limit: float = float("inf")
    plan: PlanStats | None = None

    def array(self, name: str) -> np.ndarray:
        """``commanded``, ``goals`` or ``present`` as a (frames, dofs) array."""
        rows = getattr(self, name)
        return np.array(rows, dtype=float).reshape(len(rows), len(self.dofs))


def aim_error(fr: Frame) -> float:
    """The largest aim-target angle error [rad] of frame ``fr``: over its ``"aim"`` residuals; a batched
    frame has none, and then its IK orientation error, which is the aim targets' own when the frame has no
    pose target (with one, it bounds theirs from above). NaN when the frame has no aim target."""
    if fr.ik is None or not any(t.aim is not None for t in fr.targets.values()):
        return float("nan")
    aims = [r.orientation_error for r in fr.ik.residuals.values() if r.kind == "aim"]
    return float(max(aims)) if aims else float(fr.ik.orientation_error)


def start_q(rig: Rig, present: Mapping[str, float]) -> np.ndarray:
    """Whole-body q [rad or m]: present positions for servo DoFs, the rest pose for the others. A mimic
    (follower) DoF's reading is not part of q; it places its leader only when the leader has no servo
    (``(reading - offset) / multiplier``, clipped into the leader's limits)."""
    q = rig.rest().copy()
    sk = rig.skeleton
    for d, v in present.items():
        m = rig.followers.get(d)
        if m is None:
            q[sk.index(d)] = v
        elif m[0] not in present and m[1] != 0.0:
            i = sk.index(m[0])
            q[i] = min(max((v - m[2]) / m[1], float(sk.lower[i])), float(sk.upper[i]))
    return q


def run_timeline(timeline: Timeline, rig: Rig, live: Live, *, read_back: bool = True,
                 lead_in: bool = True, progress: Callable[[float, float], None] | None = None,
                 ik_options: dict[str, Any] | None = None, ahead: bool = True) -> RunLog:
    """Play ``timeline`` on ``live`` at ``timeline.rate`` [Hz] and return the log.

    Args:
        timeline: compiled script for ``rig``.
        rig: the rig ``live`` drives.
        live: a connected, started ``LiveRig`` (or anything with the same methods).
        read_back: read present positions every frame (same bus cycle as the goals).
        lead_in: first ramp (``move_to``, within the safety limits) to the script's first frame, so the
            script's timing is not bent by the start-up ramp.
        progress: called as ``progress(t, duration)`` [s] after each frame.
        ik_options: per-frame ``solve_ik`` options (default ``FRAME_IK_OPTIONS``).
        ahead: a script with IK targets is evaluated whole before the stream starts (``plan_frames``: IK
            of stretches of absolute targets in ``solve_ik_batch`` calls, the same frames as per frame),
            and each stream time gets the frame of its slot on the grid; False evaluates each frame when
            the stream asks for it (``Player.frame`` at the stream's time).
    """
    sk = rig.skeleton
    # the log's columns: every servo-driven DoF (mimic followers too, at their mimic value); the stream gets
    # the driven independent DoFs and the runtime derives the followers' targets from their leaders
    dofs = [d for d in sk.all_dof_names if d in rig.servos]
    driven = rig.driven_dofs()
    cols = np.array([sk.index(d) for d in driven], dtype=int)
    index_all = {n: i for i, n in enumerate(sk.all_dof_names)}
    log_cols = np.array([index_all[d] for d in dofs], dtype=int)
    log = RunLog(dofs, read_back=read_back, rate_limit=float(live.rate_limit(read_back)))
    player = Player(timeline, sk, start_q(rig, live.read_positions()), ik_options)
    duration = timeline.duration

    def as_goals(fr: Frame) -> dict[str, float]:
        return {d: float(v) for d, v in zip(driven, fr.q[cols])}

    def commanded(fr: Frame) -> np.ndarray:
        return (sk.expand(fr.q) if sk.has_mimic else fr.q)[log_cols]

    try:
        plan = None
        if ahead and timeline.effectors:  # IK ahead: every frame before the start (Ctrl-C: interrupted)
            rate = min(float(timeline.rate), log.rate_limit)
            plan = plan_frames(player, run_times(timeline.duration, rate), rate)
            log.plan = plan.stats
        first = plan.frames[0] if plan is not None else player.frame(0.0)
        pending: dict[str, Any] = {"frame": first, "done": False, "reuse": True}
        if lead_in:
            log.lead_in = live.move_to(as_goals(first), 0.0)

        def source(t: float) -> dict[str, float] | None:
            if pending["done"]:
                return None
            if t >= duration - 1e-9:
                t = duration
                pending["done"] = True
            if plan is not None:
                fr = plan.at(t)
            else:
                fr = first if pending["reuse"] and t == 0.0 else player.frame(t)
            pending["reuse"] = False
            pending["frame"] = fr
            return as_goals(fr)

        def on_frame(report: Any, positions: dict[str, float]) -> None:
            fr: Frame = pending["frame"]
            log.t.append(fr.t)
            log.sent_at.append(float(report.t))
            log.commanded.append(commanded(fr))
            log.goals.append(np.array([report.goals[d] for d in dofs]))
            log.present.append(np.array([positions.get(d, np.nan) for d in dofs]))
            log.clamped.append(set(report.clamped))
            log.slew_limited.append(set(report.slew_limited))
            log.q.append(fr.q.copy())
            for name, tgt in fr.targets.items():
                log.targets.setdefault(name, []).append((len(log.t) - 1, tgt.position.copy()))
            log.ik_converged.append(None if fr.ik is None else bool(fr.ik.converged))
            log.ik_error.append(np.nan if fr.ik is None else float(fr.ik.position_error))
            log.ik_aim_error.append(aim_error(fr))
            if progress is not None:
                progress(fr.t, duration)

        wall = time.monotonic()
        try:
            log.stream = live.stream(source, timeline.rate, read_back=read_back, on_frame=on_frame)
        finally:
            log.wall_time = time.monotonic() - wall
    except KeyboardInterrupt as exc:
        log.interrupted = True
        log.interrupt = exc
    return log
