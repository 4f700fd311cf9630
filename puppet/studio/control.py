"""The studio's control loop: the one thread that owns the ``LiveRig``.

It streams at a fixed rate through ``LiveRig.stream`` (so every goal passes the safety layer) and reads the
present positions back in the same bus cycle. Everything else — the browser's sliders, pose buttons, effector
handles, the script panel — only *sets targets* here (thread-safe methods that change state under a lock);
the next frame picks them up. The one exception is the emergency stop, which calls ``LiveRig.estop``
directly (built to be called from another thread: the frame on its way finishes, then the hold goes out).

Modes of the loop: streaming (hold the targets, or play a script), or idle (e-stop engaged, torque off, or
— on a remote rig — the daemon's state unknown: no goal is sent, positions are still read so the view
follows a puppet moved by hand). What it reads about the rig each frame (e-stop, ramp, alarms) and every
second (status, torque) comes from ``readings`` (``puppet/studio/readings.py``): on a remote rig, the
daemon's published state, so a frame makes no Zenoh query.

Units: joint values [rad or m], times [s] on the runtime's clock.
"""
from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import ConfigError, EmergencyStop, PuppetError, SafetyError, UnknownNameError
from puppet.kinematics import solve_ik
from puppet.motion.player import Player
from puppet.motion.record import Recording, save_recording
from puppet.motion.runner import start_q
from puppet.motion.timeline import Timeline
from puppet.rig.model import Rig
from puppet.safety import check_finite
from puppet.studio.readings import readings_for

log = logging.getLogger("puppet.studio")

#: script speed range (multiplier of real time)
SPEED_RANGE = (0.25, 2.0)
#: a lead-in ends when every goal is this close to the script's first frame [rad or m]
LEAD_IN_TOLERANCE = 1e-3
#: how often per-servo status (temperature, load, voltage, errors, torque) is read [s]
STATUS_PERIOD = 1.0
#: position read rate while idle (e-stop or torque off) [Hz]
IDLE_READ_RATE = 30.0
#: IK options for an effector drag (warm start from the current targets: no random restarts)
DRAG_IK_OPTIONS: dict[str, Any] = {"restarts": 0, "max_iterations": 60}


@dataclass
class ScriptState:
    """The loaded script: ``t`` is script time [s], ``loop`` a (start, end) section [s] or None."""

    name: str = ""
    path: str = ""
    duration: float = 0.0
    t: float = 0.0
    playing: bool = False
    speed: float = 1.0
    loop: tuple[float, float] | None = None
    leading_in: bool = False


@dataclass
class Snapshot:
    """What the page shows, copied under the loop's lock (safe to read from any thread).

    Attributes:
        present: DoF -> present position read from the bus [rad or m] (the newest read).
        goals: DoF -> goal the safety layer last sent [rad or m].
        targets: DoF -> what the sources ask [rad or m].
        targets_version: increases when the targets change from something other than a slider.
        state: ``streaming``, ``estop``, ``limp``, ``unknown`` (remote rig: no daemon state), ``error`` or
            ``stopped``.
        script: the script panel's state (None when no script is loaded).
        status: DoF -> status fields (see ``LiveRig.status``) plus ``torque`` (bool or None).
        alarms: DoF -> alarm text (hardware error, status alarm, missing servo).
        rate: frames per second over the last second [Hz]; frames: frames sent so far.
        late_frames: frames that started more than 1.5 periods after the previous one.
        deadline_misses: the runtime's own count (``StreamStats.deadline_misses``) of finished streams.
        keyframes: keyframes recorded; record_path: the script file they are written to.
        error: the last failure, or "".
        read_at: runtime time of the newest position read [s].
        link: how fresh the rig's state is ("" for a local rig; a remote one: the daemon's state age).
    """

    present: dict[str, float]
    goals: dict[str, float]
    targets: dict[str, float]
    targets_version: int
    state: str
    script: ScriptState | None
    status: dict[str, dict[str, Any]]
    alarms: dict[str, str]
    rate: float
    frames: int
    late_frames: int
    deadline_misses: int
    keyframes: int
    record_path: str
    error: str
    read_at: float
    rate_target: float = 0.0
    link: str = ""


@dataclass
class _Script:
    timeline: Timeline
    state: ScriptState
    player: Player | None = None
    player_t: float = 0.0


@dataclass
class _Keyframes:
    path: Path
    spacing: float
    samples: list[dict[str, float]] = field(default_factory=list)


class ControlLoop:
    """Owns a started ``LiveRig`` in one thread and streams the targets the page sets.

    Args:
        live: a connected ``LiveRig`` (started by ``run``; closed by its owner after ``stop``).
        rig: the rig ``live`` drives.
        rate: frame rate [Hz] (capped by what the buses carry, ``LiveRig.rate_limit``).
        record_dir: folder for keyframe scripts; keyframe_spacing: time between recorded keyframes [s].
        on_frame: called in the loop's thread after every frame and every idle read (for the view).
        readings: where e-stop, ramp, alarms, status and torque are read (default ``readings_for(live)``).
    """

    def __init__(self, live: Any, rig: Rig, rate: float = 50.0, record_dir: str | Path = ".",
                 keyframe_spacing: float = 1.0, on_frame: Callable[[], None] | None = None,
                 readings: Any = None) -> None:
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and 1 <= rate <= 1000):
            raise ConfigError("--rate", str(rate), "must be a number of frames per second in 1..1000")
        if not (math.isfinite(keyframe_spacing) and keyframe_spacing > 0):
            raise ConfigError("--keyframe-spacing", str(keyframe_spacing), "must be > 0 s")
        self.live, self.rig = live, rig
        self.rate = float(rate)
        self.dofs = [d for d in rig.skeleton.dof_names if d in rig.servos]
        self.on_frame = on_frame
        self.readings = readings if readings is not None else readings_for(live, rig)
        self._lock = threading.RLock()
        self._wake = threading.Event()
        self._quit = threading.Event()
        self._thread: threading.Thread | None = None
        self._targets: dict[str, float] = {}
        self._targets_version = 0
        self._present: dict[str, float] = {}
        self._goals: dict[str, float] = {}
        self._read_at = 0.0
        self._state = "stopped"
        self._actions: deque[str] = deque()
        self._script: _Script | None = None
        self._last_stream_t: float | None = None
        self._status: dict[str, dict[str, Any]] = {}
        self._alarms: dict[str, str] = {}
        self._frame_times: deque[float] = deque(maxlen=512)
        self._frames = 0
        self._late = 0
        self._deadline_misses = 0
        self._next_status = 0.0
        self._error = ""
        self._record_dir = Path(record_dir)
        self._keys = _Keyframes(self._new_record_path(), float(keyframe_spacing))
        self._estop_requested = False
        self._limp = False

    # ================================================================== page side (sets state only)
    def set_targets(self, q: Mapping[str, float], *, from_slider: bool = False) -> None:
        """Ask for DoF -> value [rad or m] (servo-driven DoFs; others are ignored). Stops a playing script
        (the page's sources never mix); the safety layer slews and clamps as for any source."""
        check_finite(q)
        bad = [d for d in q if d not in self.rig.skeleton.dof_names]
        if bad:
            raise UnknownNameError("DoF", bad[0], self.rig.skeleton.dof_names)
        with self._lock:
            self._pause_script()
            for d, v in q.items():
                if d in self.rig.servos:
                    self._targets[d] = float(v)
            if not from_slider:
                self._targets_version += 1

    def go_pose(self, name: str) -> None:
        """Move to the rig's named pose (through the safety layer's slew limits)."""
        q = self.rig.pose(name)
        self.set_targets({d: float(q[self.rig.skeleton.index(d)]) for d in self.dofs})

    def drag_effector(self, name: str, position: Any) -> bool:
        """Solve IK (``solve_ik``, warm-started from the current targets) for effector ``name`` at world
        ``position`` [m] and make the result the targets. Returns whether IK converged (the closest
        solution is used either way)."""
        sk = self.rig.skeleton
        if name not in {e.name for e in sk.effectors}:
            raise UnknownNameError("effector", name, [e.name for e in sk.effectors])
        p = np.asarray(position, dtype=float).reshape(3)
        with self._lock:
            q0 = start_q(self.rig, {**self._present, **self._targets})
        res = solve_ik(sk, {name: p}, q0, **DRAG_IK_OPTIONS)
        self.set_targets({d: float(res.q[sk.index(d)]) for d in self.dofs})
        return bool(res.converged)

    def target_q(self) -> np.ndarray:
        """Whole-body q of the current targets [rad or m] (rest pose where no target is known)."""
        with self._lock:
            return start_q(self.rig, {**self._present, **self._targets})

    def load_script(self, timeline: Timeline, path: str = "") -> None:
        """Load a compiled script (paused at t = 0; ``play`` starts it)."""
        with self._lock:
            self._script = _Script(timeline, ScriptState(timeline.name, str(path), float(timeline.duration)))

    def play(self) -> None:
        """Play the loaded script from its current time (a lead-in first brings the puppet to that frame
        within the slew limits; from the end: from the start)."""
        with self._lock:
            s = self._need_script()
            if s.state.t >= s.state.duration - 1e-9:
                s.state.t = s.state.loop[0] if s.state.loop else 0.0
            s.state.playing = True
            s.state.leading_in = True
            s.player = None
            self._wake.set()

    def pause(self) -> None:
        """Pause the script where it is (the puppet holds that frame)."""
        with self._lock:
            self._pause_script()

    def stop(self) -> None:
        """Stop the script, rewind it to its start; the puppet holds where it is."""
        with self._lock:
            if self._script is not None:
                self._pause_script()
                self._script.state.t = self._script.state.loop[0] if self._script.state.loop else 0.0
            self._hold_goals()

    def seek(self, t: float) -> None:
        """Scrub: set the script time [s]; paused, the puppet goes to that frame (slew-limited)."""
        with self._lock:
            s = self._need_script()
            s.state.t = min(max(float(t), 0.0), s.state.duration)
            s.player = None
            if not s.state.playing:
                q = self._script_frame(s, s.state.t)
                self._targets.update(q)
                self._targets_version += 1

    def set_speed(self, speed: float) -> None:
        """Playback speed, a multiple of real time in ``SPEED_RANGE``."""
        lo, hi = SPEED_RANGE
        if not (math.isfinite(speed) and lo <= speed <= hi):
            raise ConfigError("speed", str(speed), f"must be in {lo:g}..{hi:g} (times real time)")
        with self._lock:
            self._need_script().state.speed = float(speed)

    def set_loop(self, section: tuple[float, float] | None) -> None:
        """Loop the script between two times [s] (None: play to the end once)."""
        with self._lock:
            s = self._need_script()
            if section is None:
                s.state.loop = None
                return
            a, b = (min(max(float(x), 0.0), s.state.duration) for x in section)
            if not b - a > 1e-3:
                raise ConfigError("loop", f"{a:g}..{b:g}", "the loop section must be longer than 1 ms")
            s.state.loop = (a, b)

    def estop(self) -> None:
        """Emergency stop, at once (from any thread): the servos hold where they are, no further goal goes
        out until ``release``. A playing script is paused."""
        with self._lock:
            self._pause_script()
            self._estop_requested = True
        self.live.estop()
        self._wake.set()

    def release(self) -> None:
        """Release the emergency stop (the puppet then ramps from where it is)."""
        self._queue("release")

    def set_torque(self, on: bool) -> None:
        """Torque on (hold where it is, then ramp) or off (limp: move the puppet by hand; the view follows)."""
        self._queue("torque_on" if on else "torque_off")

    def hold(self) -> None:
        """Stop whatever moves (a playing script, a target in flight) and hold the current goals."""
        with self._lock:
            self._pause_script()
            self._hold_goals()

    def add_keyframe(self) -> Path:
        """Record the present pose (as read from the bus) as the next keyframe of a new script file, written
        at once (``puppet record``'s format: one linear keyframe track). Returns the file."""
        with self._lock:
            if not self._present or any(d not in self._present for d in self.dofs):
                raise SafetyError("no present position of every servo has been read yet: cannot record a keyframe")
            self._keys.samples.append({d: float(self._present[d]) for d in self.dofs})
            rec = Recording(self.dofs, 1.0 / self._keys.spacing,
                            [round(k * self._keys.spacing, 4) for k in range(len(self._keys.samples))],
                            list(self._keys.samples))
            path = self._keys.path
        save_recording(rec, self.rig, path)
        return path

    def snapshot(self) -> Snapshot:
        """A consistent copy of the state the page shows."""
        with self._lock:
            s = self._script
            script = None if s is None else ScriptState(**vars(s.state))
            times = [t for t in self._frame_times if t >= self._read_at - 1.0]
            rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 2 and times[-1] > times[0] else 0.0
            return Snapshot(dict(self._present), dict(self._goals), dict(self._targets), self._targets_version,
                            self._state, script, {d: dict(v) for d, v in self._status.items()},
                            dict(self._alarms), rate, self._frames, self._late, self._deadline_misses,
                            len(self._keys.samples), str(self._keys.path), self._error, self._read_at, self.rate,
                            self.readings.link())

    # ================================================================== the loop's thread
    def start(self) -> None:
        """Start the loop's thread (it starts the rig: the start-up sequence)."""
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name="puppet-studio-control", daemon=True)
        self._thread.start()

    def stop_loop(self, timeout: float = 10.0) -> None:
        """Stop the loop after its current frame and wait for the thread (the rig's owner then closes it:
        the exit sequence). Raises ``SafetyError`` if the thread does not stop in ``timeout`` [s]."""
        self._quit.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                raise SafetyError(f"the studio's control loop did not stop within {timeout:g} s")

    def _run(self) -> None:
        try:
            self.live.start()
            present = self.live.read_positions()
            with self._lock:
                self._present = dict(present)
                self._goals = dict(self.live.safety.last_goals())
                self._targets = dict(self._goals)
                self._targets_version += 1
        except PuppetError as exc:
            self._fail(f"start-up failed: {exc}")
            return
        while not self._quit.is_set():
            try:
                engaged = self.readings.engaged()
                if engaged or self._estop_requested:
                    self._state = "estop"
                    self._idle()
                elif engaged is None:                 # remote rig, no daemon state: send nothing, show it
                    self._state = "unknown"
                    self._idle()
                elif self._limp:
                    self._state = "limp"
                    self._idle()
                else:
                    self._state = "streaming"
                    self._stream()
                self._do_actions()
            except EmergencyStop:
                continue                          # engaged from the page during a frame: idle next
            except PuppetError as exc:
                if self.live.closed:
                    self._fail(str(exc))
                    return
                self._fail(str(exc))
                self._quit.wait(0.5)              # then try again (a bus fault may be transient)
        self._state = "stopped"

    def _fail(self, why: str) -> None:
        log.warning("studio: %s", why)
        with self._lock:
            self._error = why
            self._state = "error"

    def _queue(self, action: str) -> None:
        with self._lock:
            self._actions.append(action)
        self._wake.set()

    def _do_actions(self) -> None:
        while True:
            with self._lock:
                if not self._actions:
                    return
                action = self._actions.popleft()
            if action == "release" and self.live.safety.engaged:
                self.live.release()               # re-arms every servo: torque on, ramping from where it is
                self._estop_requested = False
                self._limp = False
            elif action == "release":             # released elsewhere (another client of a daemon)
                self._estop_requested = False
            elif action == "torque_off":
                with self._lock:
                    self._pause_script()
                self.live.torque(False)
                self._limp = True
            elif action == "torque_on":
                if self.live.safety.engaged:
                    self._error = "release the emergency stop first"
                    continue
                self.live.torque(True)
                self._limp = False
            else:
                continue
            present = self.live.read_positions(strict=False)
            with self._lock:
                self._present.update(present)
                self._targets.update({d: self.live.limits[d].clamp(v) for d, v in present.items()
                                      if d in self.live.limits})
                self._goals = dict(self.live.safety.last_goals())
                self._targets_version += 1
                self._error = ""

    def _stream(self) -> None:
        self._last_stream_t = None
        stats = self.live.stream(self._source, self.rate, read_back=True, on_frame=self._frame_done)
        self._deadline_misses += stats.deadline_misses

    def _source(self, t: float) -> dict[str, float] | None:
        """The stream's source: the targets (or the script's frame), ``None`` to leave the stream."""
        with self._lock:
            if self._quit.is_set() or self._actions or self._estop_requested:
                return None
            if not self.readings.known():          # a remote rig whose state stopped arriving: stop sending
                return None
            dt = 0.0 if self._last_stream_t is None else t - self._last_stream_t
            self._last_stream_t = t
            s = self._script
            if s is not None and s.state.playing:
                self._advance(s, dt)
            return dict(self._targets)

    def _advance(self, s: _Script, dt: float) -> None:
        st = s.state
        if st.leading_in:
            q = self._script_frame(s, st.t)
            self._targets.update(q)
            near = all(abs(self._goals.get(d, math.inf) - self.live.limits[d].clamp(v)) < LEAD_IN_TOLERANCE
                       for d, v in q.items())
            if near and self.readings.ramping() is False:
                st.leading_in = False
            return
        t = st.t + dt * st.speed
        end = st.loop[1] if st.loop else st.duration
        if t >= end - 1e-9:
            if st.loop:
                t = st.loop[0] + (t - end) % max(st.loop[1] - st.loop[0], 1e-9)
                s.player = None
            else:
                t = st.duration
                st.playing = False
        st.t = t
        self._targets.update(self._script_frame(s, t))
        self._targets_version += 1

    def _script_frame(self, s: _Script, t: float) -> dict[str, float]:
        """The script's frame at ``t`` [s] for the servo DoFs; a new player (warm-started at the current
        targets) when time goes backwards."""
        if s.player is None or t < s.player_t:
            s.player = Player(s.timeline, self.rig.skeleton, start_q(self.rig, {**self._present, **self._targets}))
        s.player_t = t
        fr = s.player.frame(t)
        sk = self.rig.skeleton
        return {d: float(fr.q[sk.index(d)]) for d in self.dofs}

    def _frame_done(self, report: Any, positions: dict[str, float]) -> None:
        """After every stream frame (the loop's thread): keep what was sent and read, read status now and
        then."""
        now = self.live.now()
        with self._lock:
            self._goals = dict(report.goals)
            self._present.update(positions)
            self._read_at = now
            if self._frame_times and now - self._frame_times[-1] > 1.5 / self.rate:
                self._late += 1
            self._frame_times.append(now)
            self._frames += 1
            missing = {d: "no position read (not answering)" for d in self.dofs if d not in positions}
            missing.update({d: "goal withheld (absent or torque lost)" for d in getattr(report, "torque_lost", ())})
            self._alarms = {**missing, **self.readings.alarms()}
        if now >= self._next_status:
            self._read_status()
        if self.on_frame is not None:
            self.on_frame()

    def _idle(self) -> None:
        """E-stop or torque off: no goal goes out; read positions (the view follows) until something changes."""
        period = 1.0 / IDLE_READ_RATE
        while not self._quit.is_set():
            with self._lock:
                if self._actions:
                    return
            if self._state == "estop" and self.readings.engaged() is False and not self._estop_requested:
                return
            if self._state == "unknown" and self.readings.engaged() is not None:
                return
            t0 = time.monotonic()
            pos = self.readings.idle_positions()
            now = self.live.now()
            with self._lock:
                self._present.update(pos)
                self._read_at = now
            if now >= self._next_status:
                self._read_status()
            if self.on_frame is not None:
                self.on_frame()
            self._wake.wait(max(0.0, period - (time.monotonic() - t0)))
            self._wake.clear()

    def _read_status(self) -> None:
        self._next_status = self.live.now() + STATUS_PERIOD
        status = self.readings.status(self.dofs)
        with self._lock:
            self._status = status
            for d, v in status.items():
                if v.get("error"):
                    self._alarms[d] = str(v["error"])

    # ================================================================== helpers (lock held)
    def _need_script(self) -> _Script:
        if self._script is None:
            raise ConfigError("script", "", "no script is loaded: load one first")
        return self._script

    def _pause_script(self) -> None:
        if self._script is not None and self._script.state.playing:
            self._script.state.playing = False
            self._script.state.leading_in = False
            self._targets_version += 1

    def _hold_goals(self) -> None:
        if self._goals:
            self._targets.update(self._goals)
            self._targets_version += 1

    def _new_record_path(self) -> Path:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        base = self._record_dir / f"studio-{self.rig.name}-{stamp}"
        path, k = base.with_suffix(".yaml"), 1
        while path.exists():
            k += 1
            path = Path(f"{base}-{k}.yaml")
        return path
