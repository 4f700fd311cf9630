"""The daemon's published state as a client sees it (``RemoteLiveRig.published``): the latest message on
``puppet/NAME/state``, kept by one subscriber, read without a query.

A reading is honest about its age: ``latest()`` returns ``None`` when no state arrived within ``max_age``
(the daemon stopped, the network went away, it has not published yet), never an old value passed off as
the present one. Fields a daemon does not publish come back as ``None`` (unknown).

Units: joint values [rad or m]; ``age`` [s] on this client's monotonic clock.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from puppet.errors import RemoteError
from puppet.remote import wire

#: a state message older than this is stale [s] (a daemon publishes every frame: 50 Hz by default, and at
#: its ``--rate`` while the e-stop is engaged or torque is off)
STATE_MAX_AGE = 0.5


@dataclass(frozen=True)
class DaemonState:
    """One state message of the daemon, decoded.

    Attributes:
        seq: the daemon's message number; arrived: when it arrived here [s, this client's monotonic clock].
        mode: idle, stream, move_to, prepare, armed, run, estop or limp.
        engaged: the e-stop is latched; ramping: the start-up / re-arm ramp is running (None: not published).
        torque: the daemon's torque is on (False: limp by request).
        alarms: DoF -> alarm text (the daemon's ``faults.alarms``; None: not published).
        positions: DoF -> present position [rad or m] of the daemon's last read.
        goals: DoF -> the frame's goals [rad or m] (None while paused: no frame).
        status: DoF -> {temperature, voltage, load, error, torque} (refreshed every second on the daemon;
            ``torque`` is the servo's Torque Enable, None where it could not be read).
        deadman: the deadman holds (no fresh target).
    """

    seq: int
    arrived: float
    mode: str
    engaged: bool
    ramping: bool | None
    torque: bool
    alarms: dict[str, str] | None
    positions: dict[str, float]
    goals: dict[str, float] | None
    status: dict[str, dict[str, Any]]
    deadman: bool

    def age(self) -> float:
        """Seconds since this message arrived."""
        return time.monotonic() - self.arrived


def parse_state(msg: dict[str, Any], arrived: float) -> DaemonState:
    """A decoded state message -> ``DaemonState`` (``RemoteError`` if a field has the wrong type)."""
    try:
        report = msg.get("report")
        alarms = msg.get("alarms")
        ramping = msg.get("ramping")
        status = msg.get("status") or {}
        return DaemonState(
            int(msg.get("seq", 0)), arrived, str(msg.get("mode", "")), bool(msg.get("estop")),
            None if ramping is None else bool(ramping), bool(msg.get("torque", True)),
            None if alarms is None else {str(d): str(v) for d, v in dict(alarms).items()},
            {str(d): float(v) for d, v in dict(msg.get("positions") or {}).items()},
            None if report is None else {str(d): float(v) for d, v in dict(report["goals"]).items()},
            {str(d): dict(v) for d, v in dict(status).items() if isinstance(v, dict)},
            bool(msg.get("deadman")))
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise RemoteError(f"state: malformed message ({type(exc).__name__}: {exc})") from None


class PublishedState:
    """Subscribe to ``puppet/NAME/state`` on ``session`` and keep the newest message.

    ``listeners`` (callables taking the decoded message) are called in Zenoh's thread for every message; a
    client stream uses one to collect its frames. ``close`` undeclares the subscriber.
    """

    def __init__(self, session: Any, name: str, max_age: float = STATE_MAX_AGE) -> None:
        self.name, self.max_age = name, float(max_age)
        self.received = 0
        self._lock = threading.Lock()
        self._raw: bytes | None = None
        self._arrived = -float("inf")
        self._cached: tuple[int, DaemonState] | None = None
        self._listeners: list[Callable[[dict[str, Any]], None]] = []
        self._sub = session.declare_subscriber(wire.key(name, "state"), self._on_state)

    def _on_state(self, sample: Any) -> None:
        raw = sample.payload.to_bytes()
        with self._lock:
            self._raw, self._arrived = raw, time.monotonic()
            self.received += 1
            listeners = list(self._listeners)
        if listeners:
            try:
                msg = wire.decode(raw, f"state of daemon {self.name!r}")
            except RemoteError:
                return
            for fn in listeners:
                fn(msg)

    def add_listener(self, fn: Callable[[dict[str, Any]], None]) -> None:
        """Call ``fn(message)`` for every state message from now on."""
        with self._lock:
            self._listeners.append(fn)

    def remove_listener(self, fn: Callable[[dict[str, Any]], None]) -> None:
        with self._lock:
            if fn in self._listeners:
                self._listeners.remove(fn)

    def age(self) -> float:
        """Seconds since the newest state message arrived (inf: none yet)."""
        with self._lock:
            return time.monotonic() - self._arrived

    def latest(self, max_age: float | None = None) -> DaemonState | None:
        """The newest state if it arrived within ``max_age`` [s] (default ``self.max_age``), else None."""
        limit = self.max_age if max_age is None else float(max_age)
        with self._lock:
            raw, arrived, count, cached = self._raw, self._arrived, self.received, self._cached
        if raw is None or time.monotonic() - arrived > limit:
            return None
        if cached is not None and cached[0] == count:
            return cached[1]
        try:
            state = parse_state(wire.decode(raw, f"state of daemon {self.name!r}"), arrived)
        except RemoteError:
            return None                            # garbage on the key: no reading (not a stale one)
        with self._lock:
            if self.received == count:
                self._cached = (count, state)
        return state

    def close(self) -> None:
        """Stop listening (idempotent)."""
        sub, self._sub = self._sub, None
        if sub is not None:
            try:
                sub.undeclare()
            except Exception:  # noqa: BLE001 - the session may be closed already
                pass
