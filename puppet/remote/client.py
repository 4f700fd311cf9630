"""``RemoteLiveRig``: a rig served by ``puppet serve`` on another process or host, with the ``LiveRig`` API
(``puppet.connect(rig, "zenoh:NAME")``). Every call is a query to the daemon, which runs it on its own
``LiveRig`` through its own safety layer; errors come back as the same ``PuppetError`` classes. ``stream``
publishes the source's targets on ``puppet/NAME/target``; the daemon sends each one as it arrives.

Differences from a local rig: ``close`` ends the session, not the rig (the daemon keeps it, holding; its
exit sequence runs when the daemon stops; see ``close``); ``simulator`` is ``None``; a daemon that does not
answer raises ``RemoteError``; ``published()`` reads the daemon's state without a query. Units as
``LiveRig``: [rad or m], [s] on this client's clock (``now``).
"""
from __future__ import annotations

import math
import queue
import time
import uuid
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any

from puppet.errors import ConfigError, PuppetError, RemoteError, SafetyError
from puppet.remote import wire
from puppet.remote.state import STATE_MAX_AGE, DaemonState, PublishedState
from puppet.runtime.reports import CommandReport, SessionFaults, StreamStats
from puppet.safety import check_finite, limits_from_rig

if TYPE_CHECKING:
    from puppet.rig.model import Rig

#: how long a quick query may take before the daemon counts as unreachable [s]
QUERY_TIMEOUT = 10.0
#: a stream query that ended without a reply
_NO_REPLY = object()


def parse_port(port: str) -> tuple[str, list[str]]:
    """``zenoh:NAME`` or ``zenoh:NAME@ENDPOINT[,ENDPOINT]`` -> (name, endpoints); endpoints default to
    ``$PUPPET_ZENOH_CONNECT`` or ``tcp/127.0.0.1:7447``."""
    import os
    body = port.split(":", 1)[1]
    name, _, eps = body.partition("@")
    wire.check_name(name, "--port")
    text = eps or os.environ.get(wire.ENDPOINTS_ENV, "") or wire.DEFAULT_ENDPOINT
    return name, [e.strip() for e in text.split(",") if e.strip()]


class Remote:
    """One daemon seen from a client session: queries on ``puppet/NAME/cmd``."""

    def __init__(self, session: Any, name: str) -> None:
        self.session, self.name = session, name

    def ask(self, op: str, timeout: float = QUERY_TIMEOUT, **args: Any) -> Any:
        """Send query ``op`` and return its result; the daemon's error is raised as its own class."""
        return self.collect(self.send(op, timeout, **args), op, timeout)

    def send(self, op: str, timeout: float = QUERY_TIMEOUT, **args: Any) -> Any:
        """Send query ``op`` without waiting; ``collect`` its reply."""
        msg = {"op": op, "args": args, "timeout": timeout}
        return self.session.get(wire.key(self.name, "cmd"), payload=wire.encode(msg), timeout=timeout)

    def collect(self, handler: Any, op: str, timeout: float) -> Any:
        for reply in handler:
            return self.result(reply, op, timeout)
        raise RemoteError(f"daemon {self.name!r} is not reachable ({op}): is `puppet serve ... --name {self.name}` "
                          "running, and is this client connected to it (--connect / $PUPPET_ZENOH_CONNECT)?")


    def result(self, reply: Any, op: str, timeout: float = QUERY_TIMEOUT) -> Any:
        """One reply's result; the daemon's error raised as its own class."""
        if reply.ok is None:
            why = reply.err.payload.to_bytes().decode(errors="replace")
            raise RemoteError(f"daemon {self.name!r}: {op}: no answer ({why}, timeout {timeout:g} s)")
        msg = wire.decode(reply.ok.payload.to_bytes(), f"reply of daemon {self.name!r}")
        if msg.get("ok"):
            return msg.get("result")
        raise wire.error_from_wire(msg.get("error") or {}, self.name)


class RemoteSafety:
    """The daemon's safety layer as seen from a client (``RemoteLiveRig.safety``): each read is one query, so
    it is exact (it sees this client's own ``estop`` at once) — ~0.5-1 ms on loopback. A loop that looks at
    it every frame reads ``RemoteLiveRig.published()`` instead (no query). Reads only: the safety layer
    stays on the daemon."""

    def __init__(self, remote: Remote) -> None:
        self._remote = remote

    def _state(self) -> dict[str, Any]:
        return dict(self._remote.ask("safety"))

    @property
    def engaged(self) -> bool:
        """The e-stop is latched on the daemon."""
        return bool(self._state()["engaged"])

    @property
    def ramping(self) -> bool:
        """The daemon's start-up / re-arm ramp is still running."""
        return bool(self._state()["ramping"])

    def last_goals(self) -> dict[str, float]:
        """DoF -> the last goal the daemon sent [rad or m]."""
        return {str(d): float(v) for d, v in self._state()["goals"].items()}


class RemoteFaults(SessionFaults):
    """``SessionFaults`` whose ``alarms`` are the daemon's (DoF -> the last hardware alarm text)."""

    def __init__(self, remote: Remote) -> None:
        super().__init__()
        self._remote = remote

    @property  # type: ignore[override]
    def alarms(self) -> dict[str, str]:
        return {str(d): str(v) for d, v in self._remote.ask("safety")["alarms"].items()}

    @alarms.setter
    def alarms(self, value: dict[str, str]) -> None:     # SessionFaults' own initialiser sets it
        pass


class RemoteLiveRig:
    """A ``LiveRig`` served by a daemon (make one with ``puppet.connect(rig, "zenoh:NAME")``)."""

    def __init__(self, rig: "Rig", name: str, session: Any, own_session: bool = True) -> None:
        self.rig = rig
        self.name = name
        self.session = session
        self.remote = Remote(session, name)
        self.simulator = None
        self.buses: dict[str, Any] = {}
        self.virtual = False
        self.limits = limits_from_rig(rig)
        self.state = PublishedState(session, name)
        self.faults = RemoteFaults(self.remote)
        self.safety = RemoteSafety(self.remote)
        self.errors: dict[str, str] = {}
        self.last_positions: dict[str, float] = {}
        self._own = own_session
        self._closed = False
        self._t0 = time.monotonic()
        self._seq = 0
        self._pub = session.declare_publisher(wire.key(name, "target"))
        try:
            hello = self._hello()
        except BaseException:
            self.state.close()
            self._pub.undeclare()
            raise
        self.diagnostics: list[str] = list(hello.get("diagnostics", []))
        self.daemon = hello
        rate = hello.get("rate")                  # a slow daemon (--rate 1) publishes slowly while it holds
        if isinstance(rate, (int, float)) and rate > 0:
            self.state.max_age = max(STATE_MAX_AGE, 3.0 / float(rate))

    def _hello(self) -> dict[str, Any]:
        deadline = time.monotonic() + 3.0
        while True:                           # a just-opened session may not have found the daemon yet
            try:
                hello = self.remote.ask("hello")
                break
            except RemoteError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        if set(hello.get("servos", [])) != set(self.rig.servos):
            raise ConfigError(str(self.rig.path), "servos", f"daemon {self.name!r} serves rig {hello.get('rig')!r} "
                              f"with servo DoFs {hello.get('servos')}, not this rig's", sorted(self.rig.servos))
        return dict(hello)

    def published(self, max_age: float | None = None) -> DaemonState | None:
        """The daemon's newest published state (safety, alarms, torque, status, positions), read without a
        query; ``None`` when none arrived within ``max_age`` [s] (default ``STATE_MAX_AGE``, or three of the
        daemon's frame periods if longer): unknown, not
        an old value. A few ms behind a query (one frame): the e-stop's own state reads ``safety.engaged``.
        ``None`` once closed."""
        return None if self._closed else self.state.latest(max_age)

    # ------------------------------------------------------------------ clock
    def now(self) -> float:
        """This client's clock [s] since connect."""
        return time.monotonic() - self._t0

    def sleep_until(self, t: float) -> None:
        """Wait until ``now() >= t`` [s]."""
        while True:
            left = t - self.now()
            if left <= 0:
                return
            time.sleep(left if left < 0.002 else left - 0.0005)

    # ------------------------------------------------------------------ the LiveRig API
    def start(self) -> None:
        """The daemon started the rig when it began serving: check it is still there."""
        self._require_open()
        self.remote.ask("ping")

    def _require_open(self) -> None:
        if self._closed:
            raise SafetyError("the live rig is closed")

    def _targets(self, q: Mapping[str, float]) -> dict[str, float]:
        q = {str(d): float(v) for d, v in q.items()}
        check_finite(q)
        return q

    def read_positions(self, strict: bool = True) -> dict[str, float]:
        """Present positions, DoF -> [rad or m] (see ``LiveRig.read_positions``)."""
        self._require_open()
        pos = {k: float(v) for k, v in self.remote.ask("read_positions", strict=strict).items()}
        self.last_positions.update(pos)
        return pos

    def read(self, dof: str, register: str) -> int:
        """Read a register by name [register units]."""
        self._require_open()
        return int(self.remote.ask("read", dof=dof, register=register))

    def write(self, dof: str, register: str, value: int) -> None:
        """Write a register by name (the daemon refuses the protected ones, as ``LiveRig.write``)."""
        self._require_open()
        self.remote.ask("write", dof=dof, register=register, value=int(value))

    def command(self, q: Mapping[str, float]) -> CommandReport:
        """Send one frame through the daemon's safety layer; returns what was sent."""
        self._require_open()
        return wire.report_from_wire(self.remote.ask("command", q=self._targets(q)))

    def move_to(self, q: Mapping[str, float], duration: float = 1.0, rate: float | None = None,
                settle: float = 2.0) -> StreamStats:
        """Ramp to ``q`` on the daemon (see ``LiveRig.move_to``) and return its stream stats."""
        self._require_open()
        for what, v in (("duration", duration), ("settle", settle)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError("<move_to>", what, f"must be a finite number of seconds >= 0, got {v!r}")
        q = self._targets(q)
        wait = QUERY_TIMEOUT + 4 * (float(duration) + float(settle)) + 60.0
        cid = uuid.uuid4().hex[:12]
        try:
            return wire.stats_from_wire(self.remote.ask("move_to", timeout=wait, q=q, duration=duration, rate=rate,
                                                        settle=settle, _id=cid))
        except PuppetError as exc:                # the daemon's answer: the move is over (unless none came)
            if isinstance(exc, RemoteError):
                self._halt(cid)
            raise
        except BaseException:
            self._halt(cid)                       # Ctrl-C, SIGTERM, an error here: the move stops, the rig holds
            raise

    def _halt(self, cid: str) -> None:
        """Ask the daemon to end (or drop) this client's motion ``cid`` after its current frame."""
        try:
            self.remote.ask("halt", timeout=2.0, id=cid)
        except Exception as exc:  # noqa: BLE001 - unreachable: the motion is bounded and ends by itself
            self.errors["halt"] = f"could not halt the move on daemon {self.name!r}: {exc}"

    def pose(self, name: str) -> dict[str, float]:
        """The named pose as DoF -> value [rad or m] for the servo-driven DoFs."""
        q = self.rig.pose(name)
        index = {n: i for i, n in enumerate(self.rig.skeleton.dof_names)}
        return {d: float(q[index[d]]) for d in self.rig.servos}

    def torque(self, on: bool, watchdog: bool = True) -> None:
        """Torque on (holding where the servos are) or off, on the daemon."""
        self._require_open()
        self.remote.ask("torque", on=bool(on), watchdog=bool(watchdog))

    def estop(self, torque_off: bool = False) -> None:
        """Emergency stop on the daemon (answered at once, whatever it is doing)."""
        self._require_open()
        self.remote.ask("estop", torque_off=bool(torque_off))

    def release(self) -> None:
        """Release the emergency stop; frames ramp again from the present positions."""
        self._require_open()
        self.remote.ask("release")

    def status(self) -> dict[str, dict[str, Any]]:
        """Per DoF position, load, temperature, voltage, error (see ``LiveRig.status``)."""
        self._require_open()
        return dict(self.remote.ask("status"))

    def hardware_errors(self) -> dict[str, str]:
        """DoF -> decoded hardware error."""
        self._require_open()
        return dict(self.remote.ask("hardware_errors"))

    def recover(self, dof: str) -> None:
        """Clear ``dof``'s hardware error and restore its servo (on the daemon)."""
        self._require_open()
        self.remote.ask("recover", dof=dof)

    def rate_limit(self, read_back: bool = True) -> float:
        """The highest frame rate [Hz] the daemon's buses carry."""
        self._require_open()
        v = self.remote.ask("rate_limit", read_back=read_back)
        return math.inf if v is None else float(v)

    def problems(self) -> list[str]:
        """The daemon's session problems (see ``LiveRig.problems``), plus this client's own."""
        out = list(self.remote.ask("problems")) if not self._closed else list(self._final_problems)
        return out + [f"{k}: {v}" for k, v in sorted(self.errors.items())]

    # ------------------------------------------------------------------ streaming
    def publish_target(self, joints: Mapping[str, float] | None = None,
                       effectors: Mapping[str, Iterable[float]] | None = None, stream: str | None = None) -> int:
        """Publish one target (joints [rad or m], effector positions [m]) on ``puppet/NAME/target``; returns
        its sequence number. The daemon follows the latest one while it is fresh (``network.timeout_ms``)."""
        self._seq += 1
        eff = {k: {"position": [float(x) for x in v]} for k, v in (effectors or {}).items()}
        msg: dict[str, Any] = {"seq": self._seq, "sent": time.time(), "joints": dict(joints or {}), "effectors": eff}
        if stream is not None:
            msg["stream"] = stream
        self._pub.put(wire.encode(msg))
        return self._seq

    def stream(self, source: Callable[[float], Mapping[str, float] | None], rate: float,
               read_back: bool = True, on_frame: Callable[[CommandReport, dict[str, float]], None] | None = None,
               recover: bool = False) -> StreamStats:
        """Stream ``source(t)`` at ``rate`` [Hz] (``t``: time since the stream started [s]; ``None`` stops) to the
        daemon, which sends each target through its safety layer as it arrives; ``on_frame(report,
        positions)`` is called with the daemon's frames. Returns the daemon's stream stats."""
        self._require_open()
        if not rate > 0:
            raise SafetyError(f"stream rate must be > 0, got {rate}")
        sid = uuid.uuid4().hex[:12]
        frames: queue.Queue[dict[str, Any]] = queue.Queue()

        def on_state(msg: dict[str, Any]) -> None:
            if msg.get("stream") == sid and msg.get("report") is not None:
                frames.put(msg)

        if on_frame is not None:
            self.state.add_listener(on_state)
        pending = self.remote.send("stream", 7 * 24 * 3600.0, stream=sid, rate=float(rate), read_back=read_back,
                                   recover=recover)
        period = 1.0 / float(rate)
        stats: StreamStats | None = None
        early: Any = None          # the daemon's reply, when it ended the stream before the source did
        try:
            t_start = self.now()
            k = 0
            while True:
                due = t_start + k * period
                if self.now() < due:
                    self.sleep_until(due)
                q = source(self.now() - t_start)
                if q is None:
                    break
                self.publish_target(self._targets(q), stream=sid)
                if on_frame is not None:
                    self._drain(frames, on_frame)
                try:                              # e-stop, a fault, the daemon stopping, another client's motion
                    early = pending.try_recv()
                except Exception:  # noqa: BLE001 - zenoh: the query ended with no reply (daemon gone)
                    early = _NO_REPLY
                if early is not None:
                    break
                k += 1
                if self.now() > t_start + k * period:
                    t_start = self.now() - k * period
        finally:
            try:
                if early is _NO_REPLY:
                    raise RemoteError(f"daemon {self.name!r} is not reachable: it stopped answering this stream "
                                      "(gone, or the network went away); its deadman holds the rig")
                if early is None:
                    self.remote.ask("stream_end", stream=sid)
                    stats = wire.stats_from_wire(self.remote.collect(pending, "stream", QUERY_TIMEOUT))
                else:
                    stats = wire.stats_from_wire(self.remote.result(early, "stream"))
            finally:
                if on_frame is not None:
                    time.sleep(0.01)
                    self._drain(frames, on_frame)
                    self.state.remove_listener(on_state)
        self.last_positions.update(stats.positions)
        if early is not None:
            raise RemoteError(f"daemon {self.name!r} ended this stream after {stats.frames} frames, before its "
                              "source did: the daemon is stopping, or another client's motion took the rig")
        return stats

    def _drain(self, frames: "queue.Queue[dict[str, Any]]", on_frame: Any) -> None:
        while True:
            try:
                msg = frames.get_nowait()
            except queue.Empty:
                return
            pos = {k: float(v) for k, v in msg["positions"].items()}
            self.last_positions.update(pos)
            on_frame(wire.report_from_wire(msg["report"]), pos)

    # ------------------------------------------------------------------ outcome and exit
    _final_problems: list[str] = []
    #: what an interrupted command's verdict says happened to the rig (no exit sequence runs here)
    exit_note = "the daemon holds the rig"

    def close(self, exc: BaseException | None = None, run_exit: bool = True) -> None:
        """End this client's session (idempotent); the daemon keeps the rig, torque on.

        By then this client's motions have ended on every exit path (``stream`` ends its stream on return,
        exception, Ctrl-C or SIGTERM; an interrupted ``move_to`` is halted) and the daemon holds the last
        goals. Targets sent with ``publish_target`` outside a stream are followed until they are
        ``network.timeout_ms`` old; then the deadman applies (hold, or ramp to ``network.on_timeout``). The
        rig's exit sequence runs only when the daemon stops. A client that vanishes without closing (killed,
        network lost) is left to the deadman."""
        if self._closed:
            return
        try:
            self._final_problems = list(self.remote.ask("problems", timeout=3.0))
        except Exception:  # noqa: BLE001 - the daemon may be gone: closing must not fail
            self._final_problems = [f"daemon {self.name!r} unreachable at close"]
        self._closed = True
        try:
            self.state.close()
            self._pub.undeclare()
        finally:
            if self._own:
                self.session.close()

    @property
    def closed(self) -> bool:
        """Whether ``close`` has run."""
        return self._closed

    def __enter__(self) -> "RemoteLiveRig":
        try:
            self.start()
        except BaseException:
            self.close(run_exit=False)
            raise
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(exc)


def connect_remote(rig: "Rig", port: str, *, session: Any = None) -> RemoteLiveRig:
    """``zenoh:NAME[@ENDPOINTS]`` -> a ``RemoteLiveRig`` (a new client session unless ``session`` is given)."""
    name, endpoints = parse_port(port)
    own = session is None
    if session is None:
        session = wire.open_session((), endpoints)
    try:
        return RemoteLiveRig(rig, name, session, own_session=own)
    except BaseException:
        if own:
            session.close()
        raise

