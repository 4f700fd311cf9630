"""Frames ahead: a run's frames evaluated before it starts, the IK of whole stretches in one batch.

``plan_frames(player, times, rate)`` evaluates ``player`` at every time of ``times`` (the frame grid the
runner streams) and gives the same frames as calling ``Player.frame`` at those times one after the other,
except that the IK of consecutive frames with the same targets (names, kinds, locked DoFs) is solved by one
``solve_ik_batch`` call: warm-started frame to frame, with each frame's own null-space rest (the layered
joint values, which follow the previous frame's solution), the same ``FRAME_IK_OPTIONS``, no branch
smoothing.

Why frames can be solved ahead although tracks sample against the puppet's state: every frame is sampled
first and its IK left pending; tracks read the state only through ``State`` (``joint_value``,
``effector_pose``), and such a read first finishes every pending frame (their IK in batches), so it sees
exactly the state the per-frame path shows it. Stretches where no track reads the state (absolute effector
keyframes, the inside of a step) are batched whole; a read (a step starting from where the effector is, a
guided track following the puppet) ends the stretch, and frames no batch can take (a single frame, targets
of another kind) are solved per frame as before. Each batched frame is checked against what the player
asks for it (targets, warm start, rest, locked DoFs); a frame that differs is solved per frame
(``PlanStats.mismatches``, 0 on every script tested).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from puppet.kinematics import IKResult, Skeleton, solve_ik
from puppet.kinematics.batch import BatchIKResult, solve_ik_batch
from puppet.kinematics.transforms import make_transform
from puppet.motion.chains import chain_dofs
from puppet.motion.player import Frame, Player, Sampled
from puppet.motion.timeline import EffectorTarget

__all__ = ["FramePlan", "PlanStats", "plan_frames", "run_times"]

MIN_BATCH = 2          # frames in a stretch before it goes to solve_ik_batch
_REST_TOL = 1e-9       # [rad or m]: a batched frame's rest may differ from the player's by float rounding


@dataclass
class PlanStats:
    """What planning ahead did.

    Attributes:
        frames: frames planned; ik_frames: those with IK targets.
        batched: IK frames solved inside ``solve_ik_batch`` calls; batches: how many calls.
        mismatches: frames a batch had assumed otherwise than the player asked (solved per frame instead).
        seconds: wall-clock time the plan took [s] (before the run starts).
    """

    frames: int = 0
    ik_frames: int = 0
    batched: int = 0
    batches: int = 0
    mismatches: int = 0
    seconds: float = 0.0


@dataclass
class FramePlan:
    """Frames at the grid ``times`` [s] (``rate`` [Hz], the last one at the script's end)."""

    times: np.ndarray
    frames: list[Frame]
    rate: float
    stats: PlanStats = field(default_factory=PlanStats)

    def at(self, t: float) -> Frame:
        """The frame for stream time ``t`` [s]: the grid frame nearest to it (the last one from its time
        on). On virtual time the stream's times are the grid; in real time this is the frame scheduled
        for the slot ``t`` falls in."""
        if t >= self.times[-1] - 1e-9:
            return self.frames[-1]
        k = int(round(t * self.rate))
        return self.frames[min(max(k, 0), len(self.frames) - 1)]


def run_times(duration: float, rate: float) -> np.ndarray:
    """Frame times [s] of a stream at ``rate`` [Hz] over ``duration`` [s], the last one at ``duration``
    (as ``Timeline.times`` and the runner, which ends on a frame at the script's end)."""
    n = int(math.floor(duration * rate + 1e-9))
    t = np.arange(n + 1) / rate
    if duration - t[-1] > 1e-9:
        t = np.append(t, duration)
    return t


def plan_frames(player: Player, times: np.ndarray, rate: float, batch: bool = True) -> FramePlan:
    """Evaluate ``player`` at ``times`` [s] (non-decreasing, from the player's current time) ahead.

    Args:
        player: a fresh player (or one whose last frame is before ``times[0]``).
        times: the frame times, e.g. ``run_times(duration, rate)``.
        rate: the grid's rate [Hz] (for ``FramePlan.at``).
        batch: solve stretches of IK frames with ``solve_ik_batch`` (False: every frame by ``solve_ik``,
            the per-frame path, all before the start all the same).

    Returns:
        FramePlan with one frame per time, equal to per-frame ``player.frame(t)`` calls (batched frames
        within the IK tolerance; their ``Frame.ik`` has empty ``residuals``).
    """
    t0 = time.perf_counter()
    ahead = _Ahead(player, batch)
    solver = player.ik_solver
    if batch:
        player.ik_solver = ahead.solve
    try:
        for t in times:
            sampled = player._sample(float(t), ahead)     # (a read in here flushes: a new pending list)
            ahead.pending.append((float(t), sampled))
        ahead.flush()
    finally:
        player.ik_solver = solver
    st = ahead.stats
    st.frames = len(ahead.frames)
    st.ik_frames = sum(1 for f in ahead.frames if f.ik is not None)
    st.seconds = time.perf_counter() - t0
    return FramePlan(np.asarray(times, dtype=float), ahead.frames, float(rate), st)


_EXTRA = [f.name for f in fields(EffectorTarget) if f.name not in ("position", "rotation")]


def _plain(tg: EffectorTarget) -> bool:
    """A position or pose target and nothing else (another kind of target is solved per frame)."""
    return type(tg) is EffectorTarget and all(getattr(tg, name) is None for name in _EXTRA)


def _goal(tg: EffectorTarget) -> np.ndarray:
    return np.asarray(tg.position if tg.rotation is None else make_transform(tg.rotation, tg.position),
                      dtype=float)


def _key(s: Sampled) -> tuple | None:
    """What must stay the same over a batched stretch: target names (in order) and kinds, locked DoFs."""
    if not s.targets:
        return None
    kinds = []
    for name, tg in s.targets.items():
        if not _plain(tg):
            return None
        kinds.append((name, tg.rotation is None))
    return tuple(kinds), tuple(sorted(s.locked))


class _Stretch:
    """One ``solve_ik_batch`` call over pending frames ``start .. start + len``, and the per-frame checks."""

    def __init__(self, sk: Skeleton, start: int, names: list[str], arrays: dict[str, np.ndarray],
                 locked: tuple, solved: np.ndarray, fixed: np.ndarray) -> None:
        self.sk, self.start, self.names, self.arrays = sk, start, names, arrays
        self.locked, self.solved, self.fixed = locked, solved, fixed
        self.stop = start

    def solve(self, Q0: np.ndarray, R: np.ndarray, follows: np.ndarray, options: dict[str, Any]) -> None:
        """One ``solve_ik_batch`` call (q0, rest and its follow flags per frame)."""
        sv, fx, sk = self.solved, self.fixed, self.sk
        self.res: BatchIKResult = solve_ik_batch(sk, self.arrays, Q0, rest=R, rest_follows=follows,
                                                 smooth=False, **options)
        self.stop = self.start + len(R)
        # what take() checks, on the solved and the locked chain DoFs only
        self.lo, self.hi = sk.lower, sk.upper
        self.lo_s, self.hi_s = sk.lower[sv], sk.upper[sv]
        self.Q0_fixed = np.minimum(np.maximum(Q0, sk.lower), sk.upper)[:, fx]
        self.R_s, self.follows_s = R[:, sv], follows[:, sv]
        self.any_follow: np.ndarray = np.asarray(self.follows_s.any(axis=1))
        # rows where no solved DoF follows: the rest as the batch clips it
        self.R_fixed_s = np.minimum(np.maximum(np.where(self.any_follow[:, None], np.nan, self.R_s), self.lo_s),
                                    self.hi_s)
        self.Q_s = self.res.q[:, sv]

    def take(self, row: int, goals: dict[str, Any], q0: np.ndarray, options: dict[str, Any]) -> IKResult | None:
        """Frame ``row``'s solution if the player asks exactly what the batch assumed, else None."""
        res, sv = self.res, self.solved
        q = np.minimum(np.maximum(q0, self.lo), self.hi)
        if row:
            if list(goals) != self.names or tuple(options.get("locked", ())) != self.locked:
                return None
            for n in self.names:
                if not _same(goals[n], self.arrays[n][row]):
                    return None
            prev = self.Q_s[row - 1]
            if not (_same(q[sv], prev) and _same(q[self.fixed], self.Q0_fixed[row])):
                return None
            asked = np.asarray(options.get("rest"), dtype=float)[sv]
            if self.any_follow[row]:
                Rr = self.R_s[row]
                rest = np.minimum(np.maximum(np.where(self.follows_s[row], prev + Rr, Rr), self.lo_s), self.hi_s)
                if not (_same(asked, rest) or np.abs(asked - rest).max(initial=0.0) <= _REST_TOL):
                    return None
            elif not _same(np.minimum(np.maximum(asked, self.lo_s), self.hi_s), self.R_fixed_s[row]):
                return None
        q[sv] = self.Q_s[row]
        return IKResult(q=q, converged=bool(res.converged[row]), position_error=float(res.position_error[row]),
                        orientation_error=float(res.orientation_error[row]), iterations=int(res.iterations[row]),
                        restarts=0, residuals={}, dof_names=self.sk.dof_tuple)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal float arrays (the same bytes, or equal values: -0.0 == 0.0)."""
    return a.tobytes() == b.tobytes() or bool(np.array_equal(a, b))


class _Ahead:
    """The deferred frames of one plan; the tracks' ``State`` (a read finishes what is pending first) and
    the player's ``ik_solver`` while planning."""

    def __init__(self, player: Player, batch: bool) -> None:
        self.player, self.batch = player, batch
        self.pending: list[tuple[float, Sampled]] = []
        self.todo: list[tuple[float, Sampled]] = []
        self.frames: list[Frame] = []
        self.cursor = 0
        self.stretch: _Stretch | None = None
        self.stats = PlanStats()

    # -- State, as the tracks see it -----------------------------------------------------------------
    def joint_value(self, index: int) -> float:
        """``Player.joint_value`` once every pending frame is finished."""
        self.flush()
        return self.player.joint_value(index)

    def effector_pose(self, name: str, overlay: dict[int, float] | None = None) -> np.ndarray:
        """``Player.effector_pose`` once every pending frame is finished."""
        self.flush()
        return self.player.effector_pose(name, overlay)

    # ----------------------------------------------------------------------------------------------
    def flush(self) -> None:
        """Finish the pending frames in order (IK through ``solve``)."""
        if not self.pending:
            return
        self.todo, self.pending = self.pending, []
        for n, (t, s) in enumerate(self.todo):
            self.cursor = n
            self.frames.append(self.player._finish(t, s))
        self.todo, self.stretch = [], None

    def solve(self, skeleton: Skeleton, goals: dict[str, Any], q0: np.ndarray, **options: Any) -> IKResult:
        """The player's IK call for pending frame ``cursor``: from a batched stretch where one applies."""
        n = self.cursor
        st = self.stretch
        if st is not None and st.start <= n < st.stop:
            ik = st.take(n - st.start, goals, q0, options)
            if ik is not None:
                self.stats.batched += 1
                return ik
            self.stats.mismatches += 1
            self.stretch = None
            return solve_ik(skeleton, goals, q0, **options)
        st = self._stretch(n, goals, q0, options)
        ik = st.take(0, goals, q0, options) if st is not None else None
        if st is None or ik is None:
            return solve_ik(skeleton, goals, q0, **options)
        self.stretch = st
        self.stats.batches += 1
        self.stats.batched += 1
        return ik

    def _stretch(self, n: int, goals: dict[str, Any], q0: np.ndarray, options: dict[str, Any]) -> _Stretch | None:
        """Batch the pending frames from ``n`` on that share frame n's targets and locked DoFs."""
        player, sk, todo = self.player, self.player.skeleton, self.todo
        key = _key(todo[n][1])
        names = list(goals)
        if key is None or [k for k, _ in key[0]] != names:
            return None
        stop = n + 1
        while stop < len(todo) and _key(todo[stop][1]) == key:
            stop += 1
        if stop - n < MIN_BATCH:
            return None
        rows = [s for _, s in todo[n:stop]]
        arrays = {name: np.array([_goal(r.targets[name]) for r in rows]) for name in names}
        if not all(np.array_equal(arrays[name][0], np.asarray(goals[name], dtype=float)) for name in names):
            return None
        locked = tuple(options.get("locked", ()))
        lock = {sk.index(name) for name in locked}
        dofs = sk.chain(names).dofs.tolist()
        solved = np.array([d for d in dofs if d not in lock], dtype=int)
        fixed = [d for d in dofs if d in lock]
        F = len(rows)
        Q0 = np.empty((F, sk.n))
        Q0[:] = q0
        R = np.empty((F, sk.n))
        R[:] = np.asarray(options.get("rest", sk.rest), dtype=float)
        follows = np.zeros((F, sk.n), dtype=bool)
        chain = chain_dofs(sk, sorted(names)).tolist()
        lower, upper = sk.lower, sk.upper
        for r in range(1, F):
            s, before = rows[r], rows[r - 1]
            for c in fixed:
                # a locked DoF starts at its layered value: the previous frame's (clipped) value, its offsets
                # removed, unless a track sets it now, plus this frame's offsets (as Player.frame layers it)
                v = min(max(Q0[r - 1, c], lower[c]), upper[c])
                if c in before.offsets:
                    v -= before.offsets[c]
                if c in s.sets:
                    v = s.sets[c]
                Q0[r, c] = v + s.offsets[c] if c in s.offsets else v
            if "rest" not in player.ik_options:
                # the player's rest is the layered q: a chain DoF no track sets keeps the previous frame's IK
                # value (its offsets removed, this frame's added); a set one is the set value plus offsets
                for c in chain:
                    if c in s.sets:
                        R[r, c] = s.sets[c] + s.offsets.get(c, 0.0)
                    else:
                        follows[r, c] = True
                        R[r, c] = s.offsets.get(c, 0.0) - before.offsets.get(c, 0.0)
        st = _Stretch(sk, n, names, arrays, locked, solved, np.array(fixed, dtype=int))
        st.solve(Q0, R, follows, {k: v for k, v in options.items() if k != "rest"})
        return st
