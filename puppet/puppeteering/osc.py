"""Live OSC input: show-control software (QLab, TouchOSC, Isadora) moves the puppet.

Messages (UDP, python-osc):

==============================  ===========================================================================
``/puppet/joint/NAME deg``      set the target of a servo-driven DoF (degrees; metres for a translation)
``/puppet/effector/NAME x y z`` move an effector (or any frame) to a world position [m] by IK; the
                                effector targets given since the last joint/pose message are held together
``/puppet/pose NAME``           target a named pose of the rig
``/puppet/look x y z``          aim the rig's gaze chain (``guiding.gaze``) at a world point [m]: eyes and
                                neck by their weights, limits redistributed, eyes converged
``/puppet/stop``                stop: the targets become the goals last sent, so the puppet halts
``/puppet/quit``                end the live session (the rig's exit sequence runs)
==============================  ===========================================================================

Bad messages (unknown address or name, wrong argument count or type, NaN) are reported through
``on_error`` and ignored. Only the last ``OSC_EVENT_HISTORY`` events are kept (``events``; a session of
hours at 60 Hz x 24 joints stays in constant memory); ``received`` and ``ignored`` count them all.
Every target reaches the servos only through ``LiveRig.stream`` (the safety
layer: limits, slew, start-up ramp).
"""
from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from puppet import limits
from puppet.errors import ConfigError, PuppetError

PREFIX = "/puppet/"


class OscUnavailable(PuppetError):
    """python-osc is not installed."""


def _pythonosc() -> Any:
    try:
        import pythonosc.dispatcher
        import pythonosc.osc_server
        import pythonosc.udp_client
    except ImportError:
        raise OscUnavailable("OSC input needs python-osc: pip install 'puppet[osc]' "
                             "(or pip install python-osc)") from None
    return pythonosc


def parse_address(text: str) -> tuple[str, int]:
    """``"127.0.0.1:9000"`` -> (host, port); ``ConfigError`` naming the option otherwise."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host:
        raise ConfigError("--osc", "", f"expected HOST:PORT such as 127.0.0.1:9000, got {text!r}")
    try:
        number = int(port)
    except ValueError:
        raise ConfigError("--osc", "", f"port must be an integer 0..65535, got {port!r}") from None
    if not 0 <= number <= 65535:
        raise ConfigError("--osc", "", f"port must be 0..65535, got {number}")
    return host.strip("[]"), number


@dataclass(frozen=True)
class OscEvent:
    """One message handled: address, arguments, and ``error`` (None when it was applied)."""

    address: str
    args: tuple[Any, ...]
    error: str | None = None


class OscCommands:
    """The state OSC messages change: a target per servo-driven DoF [rad or m] (thread-safe).

    Args:
        rig: the ``Rig``.
        start: initial targets (e.g. the present positions), DoF -> [rad or m]; default the rest pose.
        solve: IK solver ``solve_ik(skeleton, targets, q0=..., **options)`` (default puppet's).
        on_error: called with a message for every bad message (and for unreachable IK targets).
        history: how many of the latest events ``events`` keeps (default ``limits.OSC_EVENT_HISTORY``).
        ik_options: options for the IK solver.

    Attributes:
        events: the latest ``history`` events handled, oldest first.
        received, ignored: every message handled / ignored since the start.
    """

    def __init__(self, rig: Any, start: Mapping[str, float] | None = None,
                 solve: Callable[..., Any] | None = None, on_error: Callable[[str], None] | None = None,
                 history: int = limits.OSC_EVENT_HISTORY, **ik_options: Any) -> None:
        self.rig = rig
        self._index = {d: i for i, d in enumerate(rig.skeleton.dof_names)}
        # the DoFs that move servos (a mimic follower's servo moves with its leader: the runtime derives it)
        self._servo_index = [(d, self._index[d]) for d in rig.driven_dofs()]
        self._followers = dict(getattr(rig, "followers", {}))
        self._rotation = rig.skeleton.rotational
        self._q = np.asarray(rig.rest(), float).copy()
        if start:
            for d, v in start.items():
                if d in self._index:
                    self._q[self._index[d]] = float(v)
        self._lock = threading.Lock()
        self._effectors: dict[str, np.ndarray] = {}
        self._solve = solve
        self._ik_options = {"restarts": 2, "max_iterations": 60, **ik_options}
        self.on_error = on_error
        self.events: deque[OscEvent] = deque(maxlen=max(int(history), 1))
        self.received = 0
        self.ignored = 0
        self.quit = threading.Event()
        self.stop_requested = False
        self.frames_since_stop = 0

    def warm_up(self) -> float:
        """Load the compiled IK kernel now (``puppet.kinematics.backend.warm_up``, this solver's backend
        option) unless a custom ``solve`` was given; returns the seconds it took."""
        if self._solve is not None:
            return 0.0
        from puppet.kinematics.backend import warm_up
        return warm_up(str(self._ik_options.get("backend", "auto")))

    # -- state ---------------------------------------------------------------------------------------
    def targets(self) -> dict[str, float]:
        """Current targets of the DoFs that move servos (``rig.driven_dofs``) [rad or m]."""
        with self._lock:
            return {d: float(self._q[i]) for d, i in self._servo_index}

    def hold(self, goals: Mapping[str, float]) -> None:
        """Make ``goals`` (e.g. the goals last sent) the targets: the puppet stops where it is."""
        with self._lock:
            for d, v in goals.items():
                if d in self._index:
                    self._q[self._index[d]] = float(v)
            self._effectors.clear()

    # -- messages ------------------------------------------------------------------------------------
    def handle(self, address: str, *args: Any) -> OscEvent:
        """Apply one OSC message; returns the event (``error`` set when it was ignored)."""
        try:
            self._apply(address, args)
            event = OscEvent(address, tuple(args))
        except _Bad as bad:
            event = OscEvent(address, tuple(args), str(bad))
            self.ignored += 1
            if self.on_error is not None:
                self.on_error(f"OSC {address} {' '.join(map(str, args))}: {bad}".rstrip())
        self.received += 1
        self.events.append(event)
        return event

    def _apply(self, address: str, args: tuple[Any, ...]) -> None:
        if not address.startswith(PREFIX):
            raise _Bad(f"unknown address; expected {PREFIX}joint/NAME, {PREFIX}effector/NAME, "
                       f"{PREFIX}pose, {PREFIX}stop or {PREFIX}quit")
        parts = address[len(PREFIX):].split("/")
        kind = parts[0]
        if kind == "joint" and len(parts) == 2:
            self._joint(parts[1], args)
        elif kind == "effector" and len(parts) == 2:
            self._effector(parts[1], args)
        elif kind == "pose" and len(parts) == 1:
            self._pose(args)
        elif kind == "look" and len(parts) == 1:
            self._look(args)
        elif kind in ("stop", "quit") and len(parts) == 1:
            if args:
                raise _Bad(f"/puppet/{kind} takes no arguments, got {len(args)}")
            if kind == "stop":
                self.stop_requested = True
            else:
                self.quit.set()
        else:
            raise _Bad("unknown address (valid: /puppet/joint/NAME deg, /puppet/effector/NAME x y z, "
                       "/puppet/pose NAME, /puppet/look x y z, /puppet/stop, /puppet/quit)")

    def _joint(self, name: str, args: tuple[Any, ...]) -> None:
        driven = [d for d, _ in self._servo_index]
        if name in self._followers:
            raise _Bad(f"joint {name!r} follows {self._followers[name][0]!r} (URDF mimic): send "
                       f"/puppet/joint/{self._followers[name][0]}")
        if name not in driven:
            raise _Bad(f"unknown joint {name!r} (valid choices: {', '.join(driven)})")
        (value,) = _numbers(args, 1, "one value in degrees")
        i = self._index[name]
        with self._lock:
            self._q[i] = math.radians(value) if self._rotation[i] else value
            self._effectors.clear()
            self.stop_requested = False

    def _pose(self, args: tuple[Any, ...]) -> None:
        if len(args) != 1 or not isinstance(args[0], str):
            raise _Bad(f"expected one pose name (valid choices: {', '.join(self.rig.poses)})")
        if args[0] not in self.rig.poses:
            raise _Bad(f"unknown pose {args[0]!r} (valid choices: {', '.join(self.rig.poses)})")
        q = self.rig.pose(args[0])
        with self._lock:
            self._q = np.asarray(q, float).copy()
            self._effectors.clear()
            self.stop_requested = False

    def _look(self, args: tuple[Any, ...]) -> None:
        gaze = getattr(getattr(self.rig, "guiding", None), "gaze", None)
        if gaze is None:
            raise _Bad(f"rig {self.rig.name!r} has no guiding.gaze section (the DoFs that share the gaze)")
        point = np.array(_numbers(args, 3, "x y z in metres"))
        from puppet.guiding.gaze import GazeSolver

        with self._lock:
            q0 = self._q.copy()
        q = GazeSolver(self.rig.skeleton, gaze).aim(q0, point)
        with self._lock:
            for i in gaze.dofs:
                self._q[i] = q[i]
            self.stop_requested = False

    def _effector(self, name: str, args: tuple[Any, ...]) -> None:
        frames = self.rig.skeleton.frame_names
        if name not in frames:
            raise _Bad(f"unknown effector {name!r} (valid choices: "
                       f"{', '.join(e.name for e in self.rig.skeleton.effectors)} or a joint frame)")
        position = np.array(_numbers(args, 3, "x y z in metres"))
        solve: Callable[..., Any] | None = self._solve
        if solve is None:
            from puppet.kinematics.ik import solve_ik
            solve = solve_ik
        with self._lock:  # snapshot; the solve runs outside the lock so streaming is never held up
            targets = {**self._effectors, name: position}
            q0 = self._q.copy()
        result = solve(self.rig.skeleton, targets, q0=q0, **self._ik_options)
        if not np.all(np.isfinite(np.asarray(result.q, float))):
            raise _Bad("the IK solve returned non-finite joint values; target ignored")
        with self._lock:
            self._q = np.asarray(result.q, float).copy()
            self._effectors = targets
            self.stop_requested = False
        if not result.converged and self.on_error is not None:
            self.on_error(f"OSC {PREFIX}effector/{name}: target out of reach, moved as close as possible "
                          f"(position error {result.position_error * 1000:.1f} mm)")


class _Bad(Exception):
    """A message that is ignored (internal)."""


def _numbers(args: tuple[Any, ...], n: int, what: str) -> list[float]:
    if len(args) != n:
        raise _Bad(f"expected {what}, got {len(args)} argument(s)")
    out = []
    for a in args:
        if isinstance(a, bool) or not isinstance(a, (int, float)):
            raise _Bad(f"expected {what}, got {a!r}")
        if not math.isfinite(a):
            raise _Bad(f"expected finite numbers, got {a!r}")
        out.append(float(a))
    return out


class OscServer:
    """A UDP OSC server in a background thread feeding ``OscCommands.handle``.

    ``OscServer(commands, host, port)``; ``port`` 0 picks a free one (see ``address``). Use as a context
    manager or call ``close()``.
    """

    def __init__(self, commands: OscCommands, host: str = "127.0.0.1", port: int = 9000) -> None:
        osc = _pythonosc()
        disp = osc.dispatcher.Dispatcher()
        def on_message(address: str, *args: Any) -> None:
            commands.handle(address, *args)   # returns None: python-osc would send a returned value back

        disp.set_default_handler(on_message)
        try:
            # one thread handles the datagrams in arrival order (the threading server would reorder them)
            self._server = osc.osc_server.BlockingOSCUDPServer((host, port), disp)
        except OSError as exc:
            raise ConfigError("--osc", "", f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
        self.commands = commands
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.05},
                                         name="puppet-osc", daemon=True)
        self._thread.start()

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) actually bound."""
        host, port = self._server.server_address[:2]
        return str(host), int(port)

    def close(self) -> None:
        """Stop serving and close the socket (idempotent)."""
        if self._thread.is_alive():
            self._server.shutdown()
            self._thread.join(timeout=2.0)
        self._server.server_close()

    def __enter__(self) -> "OscServer":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def run_live(live: Any, commands: OscCommands, rate: float = 50.0, duration: float | None = None,
             should_stop: Callable[[], bool] | None = None,
             on_frame: Callable[[Any, dict[str, float]], None] | None = None) -> Any:
    """Stream the OSC targets to ``live`` at ``rate`` [Hz] through the safety layer until
    ``/puppet/quit``, ``should_stop()`` or ``duration`` [s]; returns the ``StreamStats``.

    ``/puppet/stop`` freezes the targets at the goals last sent. ``on_frame(report, positions)`` is
    passed to ``LiveRig.stream``. The compiled IK kernel is loaded first (``OscCommands.warm_up``), so an
    effector message does not load (or compile) it while frames stream.
    """
    commands.warm_up()

    def source(t: float) -> dict[str, float] | None:
        if commands.quit.is_set() or (duration is not None and t > duration + 1e-9):
            return None
        if should_stop is not None and should_stop():
            return None
        if commands.stop_requested:
            commands.hold(live.safety.last_goals())
            commands.stop_requested = False
        return commands.targets()

    return live.stream(source, rate, read_back=True, on_frame=on_frame)


def send(host: str, port: int, address: str, *args: Any) -> None:
    """Send one OSC message over UDP (a tiny client, for tests and scripts)."""
    osc = _pythonosc()
    client = osc.udp_client.SimpleUDPClient(host, port)
    client.send_message(address, list(args))
