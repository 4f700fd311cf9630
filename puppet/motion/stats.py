"""The dry-run report of a run: rates, deadline misses, IK failures, tracking, speeds, clamps, bus load.

JSON keys carry their units (``_rad``, ``_rad_s``, ``_hz``, ``_s``); a translation DoF's values are in
[m] and [m/s] under the same keys.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from puppet.motion.runner import RunLog
from puppet.motion.timeline import Timeline
from puppet.rig.model import Rig


@dataclass
class RunStats:
    """Summary of one run (see the module docstring for units)."""

    script: str
    rig: str
    frames: int
    script_duration_s: float
    played_s: float
    rate_hz: float
    achieved_rate_hz: float
    rate_limit_hz: float
    wall_time_s: float
    realtime_factor: float
    deadline_misses: int
    interrupted: bool
    ik_frames: int
    ik_failures: int
    max_ik_error_m: float
    max_tracking_error_rad: float
    max_lag_rad: float = 0.0
    tracking_error_rad: dict[str, float] = field(default_factory=dict)
    lag_rad: dict[str, float] = field(default_factory=dict)
    peak_velocity_rad_s: dict[str, float] = field(default_factory=dict)
    requested_peak_velocity_rad_s: dict[str, float] = field(default_factory=dict)
    servo_max_speed_rad_s: dict[str, float] = field(default_factory=dict)
    too_fast_for_servo: list[str] = field(default_factory=list)
    clamped_frames: int = 0
    clamped: dict[str, int] = field(default_factory=dict)
    slew_limited_frames: int = 0
    slew_limited: dict[str, int] = field(default_factory=dict)
    bus_load: float = 0.0
    bauds: dict[str, int] = field(default_factory=dict)
    servo_errors: dict[str, int] = field(default_factory=dict)
    alarms: dict[str, str] = field(default_factory=dict)
    torque_lost: dict[str, int] = field(default_factory=dict)
    ik_aim_frames: int = 0              # frames with an aim target (point_at)
    max_ik_aim_error_rad: float = 0.0   # their largest aim angle error

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (inf/NaN become None)."""
        def clean(v: Any) -> Any:
            if isinstance(v, float):
                return v if math.isfinite(v) else None
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, list):
                return [clean(x) for x in v]
            return v
        return clean(asdict(self))


def _peak_speed(values: np.ndarray, times: np.ndarray) -> np.ndarray:
    if len(values) < 2:
        return np.zeros(values.shape[1] if values.ndim == 2 else 0)
    dt = np.diff(times)
    ok = dt > 1e-9
    if not ok.any():
        return np.zeros(values.shape[1])
    v = np.abs(np.diff(values, axis=0)[ok] / dt[ok, None])
    return v.max(axis=0)


def summarize(log: RunLog, timeline: Timeline, rig: Rig) -> RunStats:
    """Build the report of ``log`` (a run of ``timeline`` on ``rig``)."""
    n = len(log.t)
    t = np.array(log.t, dtype=float)
    sent = np.array(log.sent_at, dtype=float)
    goals, cmd, present = log.array("goals"), log.array("commanded"), log.array("present")
    stream = log.stream
    achieved = float(stream.rate) if stream is not None and stream.rate else (
        (n - 1) / (sent[-1] - sent[0]) if n > 1 and sent[-1] > sent[0] else 0.0)
    misses = int(stream.deadline_misses) if stream is not None else 0
    track = np.zeros(len(log.dofs))
    if log.read_back and n > 1:
        err = np.abs(present[1:] - goals[:-1])
        err = np.where(np.isnan(err), 0.0, err)
        track = err.max(axis=0)
    lag = np.abs(cmd - goals).max(axis=0) if n else np.zeros(len(log.dofs))
    peak = _peak_speed(goals, sent if n > 1 and sent[-1] > sent[0] else t)
    wanted = _peak_speed(cmd, t)
    ik = [c for c in log.ik_converged if c is not None]
    ik_err = [e for e in log.ik_error if not math.isnan(e)]
    aim_err = [e for e in log.ik_aim_error if not math.isnan(e)]
    max_speed = {d: rig.servos[d].model.max_speed / abs(rig.servos[d].mapping.ratio)
                 for d in log.dofs}
    clamped: dict[str, int] = {}
    slew: dict[str, int] = {}
    for frame in log.clamped:
        for d in frame:
            clamped[d] = clamped.get(d, 0) + 1
    for frame in log.slew_limited:
        for d in frame:
            slew[d] = slew.get(d, 0) + 1
    used_rate = achieved if achieved > 0 else timeline.rate
    return RunStats(
        script=timeline.name, rig=rig.name, frames=n, script_duration_s=float(timeline.duration),
        played_s=float(t[-1]) if n else 0.0,
        rate_hz=float(timeline.rate), achieved_rate_hz=achieved, rate_limit_hz=float(log.rate_limit),
        wall_time_s=float(log.wall_time),
        realtime_factor=float(t[-1] / log.wall_time) if n and log.wall_time > 0 else 0.0,
        deadline_misses=misses, interrupted=log.interrupted,
        servo_errors=dict(getattr(stream, "servo_errors", {}) or {}),
        alarms=dict(getattr(stream, "alarms", {}) or {}),
        torque_lost=dict(getattr(stream, "torque_lost", {}) or {}),
        ik_frames=len(ik), ik_failures=sum(1 for c in ik if not c),
        max_ik_error_m=max(ik_err) if ik_err else 0.0,
        ik_aim_frames=len(aim_err), max_ik_aim_error_rad=max(aim_err) if aim_err else 0.0,
        max_tracking_error_rad=float(track.max()) if len(track) else 0.0,
        max_lag_rad=float(lag.max()) if len(lag) else 0.0,
        tracking_error_rad={d: float(v) for d, v in zip(log.dofs, track)},
        lag_rad={d: float(v) for d, v in zip(log.dofs, lag)},
        peak_velocity_rad_s={d: float(v) for d, v in zip(log.dofs, peak)},
        requested_peak_velocity_rad_s={d: float(v) for d, v in zip(log.dofs, wanted)},
        servo_max_speed_rad_s=max_speed,
        too_fast_for_servo=[d for d, v in zip(log.dofs, wanted) if v > max_speed[d]],
        clamped_frames=sum(1 for f in log.clamped if f), clamped=clamped,
        slew_limited_frames=sum(1 for f in log.slew_limited if f), slew_limited=slew,
        bus_load=float(used_rate / log.rate_limit) if math.isfinite(log.rate_limit) else 0.0,
        bauds={b: int(spec.baud) for b, spec in rig.buses.items()},
    )
