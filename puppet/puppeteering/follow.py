"""Leader-follower (waldo) control: a limp leader rig's present positions drive a follower rig live.

Every frame: read the leader's present positions, map them (``FollowMap``: scale and offset per DoF),
command the follower through its safety layer (``LiveRig.stream``, so limits, slew and the start-up
ramp apply) and read the follower back in the same bus cycle. Units: [rad or m], [s] on the
follower's clock.

The report gives the tracking error (follower present position minus mapped leader position) and
the leader-to-follower latency: the delay L that best aligns the follower's motion with the leader's
(``present(t) ~ target(t - L)``, least squares over the moving DoFs), which covers the loop, the bus
and the servos' own motion.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from puppet.errors import BusError
from puppet.puppeteering.mapping import FollowMap, MapError


#: frames a follow session keeps for its report (the last ones; 60 s at 50 Hz, about 1 MB for 24 DoFs): the
#: latency and the lag-corrected errors are measured over them, the plain tracking errors and the counts over
#: the whole run, so a session's memory does not grow with its length
KEEP_FRAMES = 3000


@dataclass(frozen=True)
class FollowReport:
    """What a follow session achieved.

    Attributes:
        frames: frames sent; rate: achieved frame rate [Hz]; duration: [s].
        dofs: the follower DoFs driven (columns of the arrays below).
        times: frame times [s] since the start, shape (n,): from a ``Follower`` run, the last
            ``KEEP_FRAMES`` (or ``keep``) frames only.
        targets: mapped leader positions [rad or m], clamped into the follower's limits, shape (n, k).
        present: follower present positions read back in the same cycle, shape (n, k).
        latency: leader-to-follower delay [s] (``nan`` when nothing moved enough to measure it), measured
            over the kept frames.
        error_rms, error_max: per DoF |present - target| [rad or m] after ``settle`` [s], over every frame.
        lagged_rms, lagged_max: the same against the target delayed by ``latency``, over the kept frames.
        leader_misses: frames in which some leader servo did not answer (its last value was held).
        deadline_misses: frames that finished late.
        settle: start-up time [s] left out of the error figures (the follower's start-up ramp).
        extra: ``clamped``: DoF -> frames in which the mapped leader position was outside the
            follower's limits (the safety layer clamped it).
    """

    frames: int
    rate: float
    duration: float
    dofs: tuple[str, ...]
    times: np.ndarray
    targets: np.ndarray
    present: np.ndarray
    latency: float
    error_rms: dict[str, float]
    error_max: dict[str, float]
    lagged_rms: dict[str, float]
    lagged_max: dict[str, float]
    leader_misses: int = 0
    deadline_misses: int = 0
    settle: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


def estimate_latency(times: np.ndarray, targets: np.ndarray, present: np.ndarray,
                     max_lag: float = 1.0, min_motion: float = math.radians(2.0)) -> float:
    """The delay L [s] in [0, max_lag] minimising sum |present(t) - target(t - L)|^2 over the DoFs whose
    target moves by at least ``min_motion``; ``nan`` if none does. Resolution: a tenth of a frame."""
    times = np.asarray(times, float)
    if len(times) < 4:
        return math.nan
    moving = np.ptp(targets, axis=0) >= min_motion
    if not np.any(moving):
        return math.nan
    tg, pr = targets[:, moving], present[:, moving]
    period = float(np.median(np.diff(times)))
    lags = np.arange(0.0, max_lag + 1e-12, period / 10.0)
    valid = times >= times[0] + max_lag
    if np.count_nonzero(valid) < 3:
        return math.nan
    cost = np.empty(len(lags))
    for i, lag in enumerate(lags):
        shifted = np.stack([np.interp(times[valid] - lag, times, tg[:, k]) for k in range(tg.shape[1])], axis=1)
        cost[i] = float(np.mean((pr[valid] - shifted) ** 2))
    return float(lags[int(np.argmin(cost))])


def tracking_report(times: np.ndarray, targets: np.ndarray, present: np.ndarray, dofs: tuple[str, ...],
                    settle: float = 0.0, **extra: Any) -> FollowReport:
    """Latency and tracking errors of recorded frames (see ``FollowReport``); pure."""
    times, targets, present = (np.asarray(a, float) for a in (times, targets, present))
    keep = times >= (times[0] if len(times) else 0.0) + settle
    t, tg, pr = times[keep], targets[keep], present[keep]
    latency = estimate_latency(t, tg, pr)
    err = np.abs(pr - tg) if len(t) else np.zeros((0, len(dofs)))
    lag = 0.0 if math.isnan(latency) else latency
    # the delayed target is interpolated on the whole record, so the first kept frames have a past
    lagged = (np.abs(pr - np.stack([np.interp(t - lag, times, targets[:, k]) for k in range(len(dofs))],
                                   axis=1)) if len(t) else err)

    def per(a: np.ndarray, f: Callable[[np.ndarray], float]) -> dict[str, float]:
        return {d: (f(a[:, k]) if len(a) else math.nan) for k, d in enumerate(dofs)}

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x ** 2)))

    def peak(x: np.ndarray) -> float:
        return float(np.max(x))

    frames = int(extra.pop("frames", len(times)))
    duration = float(extra.pop("duration", (times[-1] - times[0]) if len(times) > 1 else 0.0))
    rate = float(extra.pop("rate", frames / duration if duration > 0 else 0.0))
    return FollowReport(frames, rate, duration, tuple(dofs), times, targets, present, latency,
                        per(err, rms), per(err, peak), per(lagged, rms), per(lagged, peak),
                        int(extra.pop("leader_misses", 0)), int(extra.pop("deadline_misses", 0)),
                        float(settle), extra)


class FollowRecord:
    """A bounded record of a follow session: the last ``keep`` frames (a ring buffer, allocated once) and
    running per-DoF error statistics (sum of squares, peak) over every frame after ``settle`` [s].

    ``report()`` gives the same figures as ``tracking_report`` over the whole run as long as the run has at
    most ``keep`` frames; beyond that, latency and lag-corrected errors come from the kept frames."""

    def __init__(self, dofs: tuple[str, ...], settle: float = 0.0, keep: int = KEEP_FRAMES) -> None:
        if keep < 1:
            raise ValueError(f"keep must be at least 1 frame, got {keep}")
        k = len(dofs)
        self.dofs, self.settle, self.keep = tuple(dofs), float(settle), int(keep)
        self._t = np.empty(self.keep)
        self._targets = np.empty((self.keep, k))
        self._present = np.empty((self.keep, k))
        self.count = 0                                   # frames added in all
        self._t0: float | None = None
        self._n_err = 0
        self._sq = np.zeros(k)
        self._peak = np.zeros(k)

    @property
    def kept(self) -> int:
        """Frames held now (at most ``keep``)."""
        return min(self.count, self.keep)

    def add(self, t: float, target: list[float], present: list[float]) -> None:
        """One frame: time [s], clamped target and present positions [rad or m], in ``dofs`` order."""
        i = self.count % self.keep
        self._t[i] = t
        self._targets[i] = target
        self._present[i] = present
        self.count += 1
        if self._t0 is None:
            self._t0 = float(t)
        if t >= self._t0 + self.settle:
            err = np.abs(self._present[i] - self._targets[i])
            self._sq += err ** 2
            self._peak = np.maximum(self._peak, err)     # a nan (no reading) stays nan, as in tracking_report
            self._n_err += 1

    def window(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The kept frames, oldest first: (times (n,), targets (n, k), present (n, k))."""
        n = self.kept
        order = np.arange(self.count - n, self.count) % self.keep
        return self._t[order].copy(), self._targets[order].copy(), self._present[order].copy()

    def report(self, **extra: Any) -> FollowReport:
        """The ``FollowReport`` (``extra`` as for ``tracking_report``)."""
        times, targets, present = self.window()
        start = self._t0 if self._t0 is not None else 0.0
        settle = max(0.0, start + self.settle - (float(times[0]) if len(times) else start))
        extra.setdefault("frames", self.count)
        rep = tracking_report(times, targets, present, self.dofs, settle=settle, **extra)
        if self._n_err:
            rms = np.sqrt(self._sq / self._n_err)
            rep = replace(rep, error_rms={d: float(rms[k]) for k, d in enumerate(self.dofs)},
                          error_max={d: float(self._peak[k]) for k, d in enumerate(self.dofs)})
        return replace(rep, settle=self.settle)


class Follower:
    """Couples a leader ``LiveRig`` (torque off, read only) to a follower ``LiveRig`` through a map.

    Args:
        leader, follower: connected runtimes (``puppet.connect``).
        fmap: the joint map; every leader DoF must be servo-driven on the leader and every follower DoF
            on the follower.
        hold: follower DoF -> value [rad or m] for servo-driven DoFs the map does not drive
            (default: the follower rig's rest pose).
        limp_leader: turn the leader's torque off at the start (default True).
    """

    def __init__(self, leader: Any, follower: Any, fmap: FollowMap,
                 hold: Mapping[str, float] | None = None, limp_leader: bool = True) -> None:
        for link in fmap.links:
            if link.leader not in leader.rig.servos:
                raise MapError(fmap.file, f"follow.joints.{link.follower}.leader", f"leader DoF "
                               f"{link.leader!r} has no servo, so it cannot be read", leader.rig.servos)
            mimic = follower.rig.followers.get(link.follower)
            if mimic is not None:
                raise MapError(fmap.file, f"follow.joints.{link.follower}", f"follower DoF follows "
                               f"{mimic[0]!r} (URDF mimic): map {mimic[0]!r} and its servo moves with it",
                               follower.rig.driven_dofs())
            if link.follower not in follower.rig.servos:
                raise MapError(fmap.file, f"follow.joints.{link.follower}", "follower DoF has no servo, so "
                               "it cannot be driven", follower.rig.driven_dofs())
        self.leader, self.follower, self.fmap = leader, follower, fmap
        if hold is None:
            rest = follower.rig.rest()
            sk = follower.rig.skeleton
            hold = {d: float(rest[sk.index(d)]) for d in follower.rig.driven_dofs()}
        # the DoFs that move servos (a mimic follower's servo moves with its leader: the runtime derives it)
        driven = set(follower.rig.driven_dofs())
        self.hold = {d: float(v) for d, v in hold.items() if d in driven}
        self.limp_leader = limp_leader
        self._last_leader: dict[str, float] = {}
        self.leader_misses = 0
        self.record: FollowRecord | None = None

    def read_leader(self) -> dict[str, float]:
        """The leader's present positions [rad or m] of the mapped DoFs; a servo that does not answer
        keeps its last value (counted in ``leader_misses``)."""
        try:
            pos = self.leader.read_positions(strict=False)
        except BusError:
            pos = {}
        wanted = self.fmap.leader_dofs
        if any(d not in pos for d in wanted):
            self.leader_misses += 1
            if not self._last_leader:
                missing = [d for d in wanted if d not in pos]
                raise BusError(f"leader rig {self.leader.rig.name!r}: no position from {', '.join(missing)}")
        self._last_leader.update({d: pos[d] for d in wanted if d in pos})
        return dict(self._last_leader)

    def goals(self) -> dict[str, float]:
        """One frame of follower goals [rad or m]: held DoFs plus the mapped leader positions."""
        out = dict(self.hold)
        out.update(self.fmap.apply(self.read_leader()))
        return out

    def run(self, duration: float | None = None, rate: float = 50.0,
            hand: Callable[[float], None] | None = None, should_stop: Callable[[], bool] | None = None,
            on_frame: Callable[[float, dict[str, float], dict[str, float]], None] | None = None,
            keep: int = KEEP_FRAMES) -> FollowReport:
        """Follow for ``duration`` [s] (``None``: until ``should_stop()``) at ``rate`` [Hz].

        ``hand(t)`` is called before each leader read (a simulated puppeteer, for demos and tests);
        ``on_frame(t, targets, present)`` after each frame. Returns the ``FollowReport`` (errors leave
        out the follower's start-up ramp); it keeps the last ``keep`` frames (``FollowRecord``), so memory
        stays bounded however long the session runs. ``self.record`` is the record while it runs.
        """
        if self.limp_leader:
            self.leader.torque(False)
        dofs = tuple(link.follower for link in self.fmap.links)
        record = FollowRecord(dofs, float(self.follower.rig.safety.startup_duration), keep)
        self.record = record
        pending: dict[str, Any] = {}

        def source(t: float) -> dict[str, float] | None:
            if duration is not None and t > duration + 1e-9:
                return None
            if should_stop is not None and should_stop():
                return None
            if hand is not None:
                hand(t)
            goals = self.goals()
            pending["t"], pending["goals"] = t, goals
            return goals

        limits = self.follower.limits
        clamped: dict[str, int] = {}

        def frame(report: Any, positions: dict[str, float]) -> None:
            t, goals = pending["t"], pending["goals"]
            last = self.follower.last_positions
            for d in report.clamped:
                if d in dofs:
                    clamped[d] = clamped.get(d, 0) + 1
            now = [positions.get(d, last.get(d, math.nan)) for d in dofs]
            record.add(t, [limits[d].clamp(goals[d]) for d in dofs], now)
            if on_frame is not None:
                on_frame(t, {d: goals[d] for d in dofs}, {d: now[k] for k, d in enumerate(dofs)})

        stats = self.follower.stream(source, rate, read_back=True, on_frame=frame)
        return record.report(frames=stats.frames, duration=stats.duration, rate=stats.rate,
                             leader_misses=self.leader_misses, deadline_misses=stats.deadline_misses,
                             clamped=clamped)


class SimulatedHand:
    """A puppeteer's hand on a simulated leader: puts limp simulated joints where ``path(t)`` says.

    ``path(t)`` returns leader DoF -> value [rad or m] at time ``t`` [s]; each value is turned into
    ticks with the rig's servo mapping and set with ``SimServo.move_to`` (torque off only).
    """

    def __init__(self, leader: Any, path: Callable[[float], Mapping[str, float]]) -> None:
        if not leader.simulator:
            raise BusError("a simulated hand needs a simulated leader (connect it without a port)")
        self.leader, self.path = leader, path

    def __call__(self, t: float) -> None:
        for dof, value in self.path(t).items():
            spec = self.leader.rig.servos[dof]
            servo = self.leader.simulator[spec.bus].servo(spec.id)
            servo.move_to(spec.mapping.to_ticks(float(value)))


def demo_path(rig: Any, dofs: list[str], start: Mapping[str, float], amplitude: float = 0.35,
              period: float = 4.0, ramp: float = 1.0) -> Callable[[float], dict[str, float]]:
    """A smooth hand motion for a demo: each DoF moves from ``start`` half-way to the middle of its
    range and swings there by ``amplitude`` of its half-range (capped at 60 deg), phase-shifted per
    DoF, fading in over ``ramp`` [s]; within the leader's limits."""
    sk = rig.skeleton
    idx = [sk.index(d) for d in dofs]
    lo, hi = sk.lower[idx], sk.upper[idx]
    half = np.minimum((hi - lo) / 2.0, math.pi)
    amp = np.minimum(amplitude * half, math.radians(60.0))
    base = np.array([start[d] for d in dofs])
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), (lo + hi) / 2.0, base)
    centre = base + 0.5 * (mid - base)             # half-way to mid-range: away from the stops
    phase = np.linspace(0, math.pi, len(dofs), endpoint=False)

    def path(t: float) -> dict[str, float]:
        fade = min(max(t / ramp, 0.0), 1.0) if ramp > 0 else 1.0
        fade = fade * fade * (3 - 2 * fade)
        v = base + fade * (centre - base + amp * np.sin(2 * math.pi * t / period + phase))
        return dict(zip(dofs, map(float, np.clip(v, lo, hi))))

    return path
