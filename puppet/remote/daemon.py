"""``puppet serve``: a rig daemon. It owns a ``LiveRig`` (its buses and its safety layer: safety never leaves
the host that owns the servos) and serves it over Zenoh:

* ``puppet/NAME/state`` — published every frame: the frame's goals/ticks, present positions, what the safety
  layer changed, e-stop/torque/deadman flags, the measured frame rate and (refreshed every
  ``STATUS_PERIOD``) temperatures, voltages, hardware errors and each servo's torque; a client reads its
  safety state, alarms and torque from it without a query (``RemoteLiveRig.published``);
* ``puppet/NAME/target`` — streamed targets (joints and effectors; IK runs here), followed while fresh;
* ``puppet/NAME/cmd`` — queries (pose, move_to, torque, estop, release, status, run/stop a script, ...);
* ``puppet/NAME/alive`` — a liveliness token.

One worker thread does every bus operation, one motion at a time. When nothing else runs it streams the
latest fresh target (or holds: the *deadman* — a target older than the rig's ``network.timeout_ms`` is
dropped and the goals stay where they are, or ramp to ``network.on_timeout``'s pose; nothing is ever
extrapolated). Quick queries (status, read, command, ...) run between two frames of whatever streams.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import queue
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import ConfigError, EmergencyStop, PuppetError, RemoteError, SafetyError
from puppet.remote import wire
from puppet.runtime.live import DEFAULT_RATE, LiveRig
from puppet.runtime.reports import CommandReport

log = logging.getLogger("puppet.remote")

#: how often temperatures/voltages/errors are read for the state message [s]
STATUS_PERIOD = 1.0
#: operations run between two frames of the current stream
INLINE_OPS = {"status", "read", "write", "read_positions", "command", "hardware_errors", "recover", "rate_limit",
              "problems", "hello"}
#: operations that are motions of their own: they end an open-ended stream (the idle hold, a client stream)
EXCLUSIVE_OPS = {"move_to", "torque", "release", "stream", "prepare", "run"}
#: operations answered at once in the query's thread
DIRECT_OPS = {"estop", "stream_end", "start", "stop", "result", "ping", "check_script", "safety", "halt"}


@dataclass
class Job:
    """A query waiting for the worker."""

    op: str
    args: dict[str, Any]
    done: threading.Event = field(default_factory=threading.Event)
    result: Any = None
    error: BaseException | None = None
    expires: float = math.inf          # the caller gives up then (daemon monotonic clock [s]): not run after it
    cid: str | None = None             # the caller's id for it: ``halt`` {id} ends it (queued: dropped)


@dataclass
class Target:
    """The latest streamed target: joint targets [rad or m], effector targets [m], when it arrived
    (daemon monotonic clock [s]), the client's send time [s, wall] and sequence number."""

    joints: dict[str, float]
    effectors: dict[str, Any]
    arrived: float
    sent: float | None
    seq: int
    stream: str | None
    solved: dict[str, float] | None = None


@dataclass
class Run:
    """A script run: prepared (lead-in done), waiting for its start instant, playing, finished."""

    id: str
    timeline: Any
    at: float | None = None
    started: threading.Event = field(default_factory=threading.Event)
    finished: threading.Event = field(default_factory=threading.Event)
    stop: threading.Event = field(default_factory=threading.Event)
    first_frame_wall: float | None = None
    result: dict[str, Any] = field(default_factory=dict)
    player: Any = None
    plan: Any = None                   # the frames planned ahead (``FramePlan``) of a script with IK targets


class RigDaemon:
    """Serve ``live`` (a connected ``LiveRig``) under ``puppet/NAME/...`` on the Zenoh ``session``.

    Args:
        live: the rig, connected (``puppet.connect``); the daemon starts it and runs its exit sequence on
            ``close``.
        name: the daemon's name (one key segment).
        session: an open Zenoh session (``wire.open_session``).
        rate: frame rate of the idle hold and of state publication [Hz].
        scripts: a folder whose scripts ``run``/``prepare`` may name by path (``None``: scripts are sent).
    """

    def __init__(self, live: LiveRig, name: str, session: Any, rate: float = DEFAULT_RATE,
                 scripts: str | Path | None = None) -> None:
        self.live = live
        self.name = wire.check_name(name)
        self.session = session
        self.rate = float(rate)
        self.scripts = Path(scripts).resolve() if scripts else None
        self.timeout = live.rig.network.timeout
        self.on_timeout = live.rig.network.on_timeout
        self._jobs: queue.Queue[Job] = queue.Queue()
        self._target: Target | None = None
        self._target_lock = threading.Lock()
        self._new_target = threading.Condition(self._target_lock)
        self._stopping = threading.Event()
        self._end_stream: set[str] = set()
        self._halted: set[str] = set()
        self._current: Job | None = None
        self._stream_id: str | None = None
        self._mode = "idle"
        self._runs: dict[str, Run] = {}
        self._run: Run | None = None
        self._seq = 0
        self._target_seq_used: int | None = None
        self._target_sent_used: float | None = None
        self._deadman = False
        self.deadman_trips = 0
        self._status: dict[str, Any] = {}
        self._next_status = 0.0
        self._last_frame_wall: float | None = None
        self._frame_rate = 0.0
        self._worker: threading.Thread | None = None
        self._decls: list[Any] = []
        self._pub: Any = None
        self._orig_stream = live.stream
        live.stream = self._tapped_stream  # type: ignore[method-assign]

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start the rig (its start-up sequence), declare the keys and the liveliness token, start the worker."""
        self.live.start()
        s, n = self.session, self.name
        self._pub = s.declare_publisher(wire.key(n, "state"))
        self._decls = [self._pub,
                       s.declare_subscriber(wire.key(n, "target"), self._on_target),
                       s.declare_queryable(wire.key(n, "cmd"), self._on_query),
                       s.liveliness().declare_token(wire.key(n, "alive"))]
        self._worker = threading.Thread(target=self._work, name=f"puppet-serve-{n}", daemon=True)
        self._worker.start()

    def close(self) -> None:
        """Stop serving (the worker ends its stream after the current frame), withdraw the keys, then run the
        rig's exit sequence."""
        self._stopping.set()
        with self._target_lock:
            self._new_target.notify_all()
        if self._run is not None:
            self._run.stop.set()
        if self._worker is not None:
            self._worker.join(timeout=10.0)
        for d in reversed(self._decls):
            try:
                d.undeclare()
            except Exception:  # noqa: BLE001 - the session may be gone already
                pass
        self._decls = []
        self.live.stream = self._orig_stream  # type: ignore[method-assign]
        self.live.close()

    def wait(self) -> None:
        """Block until the worker ends (``close`` from another thread, or a fatal rig error)."""
        while self._worker is not None and self._worker.is_alive():
            self._worker.join(timeout=0.2)

    # ------------------------------------------------------------------ network input
    def _on_target(self, sample: Any) -> None:
        try:
            msg = wire.decode(sample.payload.to_bytes(), "target")
            joints = {str(k): float(v) for k, v in dict(msg.get("joints") or {}).items()}
            effectors = dict(msg.get("effectors") or {})
            sent = msg.get("sent")
            tgt = Target(joints, effectors, time.monotonic(), float(sent) if sent is not None else None,
                         int(msg.get("seq", 0)), msg.get("stream"))
        except (PuppetError, TypeError, ValueError) as exc:
            log.warning("daemon %s: target refused: %s", self.name, exc)
            return
        with self._target_lock:
            self._target = tgt
            self._new_target.notify_all()

    def _on_query(self, query: Any) -> None:
        threading.Thread(target=self._answer, args=(query,), daemon=True, name="puppet-query").start()

    def _answer(self, query: Any) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            msg = wire.decode(payload, "query")
            op = str(msg.get("op", ""))
            args = dict(msg.get("args") or {})
            if op in DIRECT_OPS:
                result = self._direct(op, args)
            elif op in INLINE_OPS or op in EXCLUSIVE_OPS:
                if op in ("prepare", "run"):      # compile here: the worker keeps the frames going meanwhile
                    args["_timeline"] = self._timeline(args)
                cid = args.pop("_id", None)
                job = Job(op, args, cid=None if cid is None else str(cid))
                if isinstance(msg.get("timeout"), (int, float)):
                    job.expires = time.monotonic() + float(msg["timeout"])
                self._jobs.put(job)
                with self._target_lock:
                    self._new_target.notify_all()        # a stream waiting for a target looks at the queue
                while not job.done.wait(0.2):
                    if self._stopping.is_set() and not (self._worker and self._worker.is_alive()):
                        raise RemoteError(f"daemon {self.name!r} is shutting down")
                if job.error is not None:
                    raise job.error
                result = job.result
            else:
                raise ConfigError("<query>", "op", f"unknown operation {op!r}",
                                  sorted(INLINE_OPS | EXCLUSIVE_OPS | DIRECT_OPS))
            reply = {"ok": True, "result": result}
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the caller
            reply = {"ok": False, "error": wire.error_to_wire(exc)}
        try:
            query.reply(query.key_expr, wire.encode(reply))
        except Exception as exc:  # noqa: BLE001 - the caller may have given up
            log.warning("daemon %s: reply not sent: %s", self.name, exc)
        finally:
            # finalise the query now: a query is otherwise finalised when the object is freed, and an error
            # re-raised here ties it into a reference cycle (exception -> traceback -> this frame) that only
            # the cyclic garbage collector frees — the caller then waits out its whole timeout
            try:
                query.drop()
            except Exception:  # noqa: BLE001 - already finalised
                pass

    # ------------------------------------------------------------------ direct operations
    def _direct(self, op: str, args: dict[str, Any]) -> Any:
        if op == "ping":
            return {"name": self.name, "wall": time.time(), "mode": self._mode}
        if op == "safety":                     # the safety layer's state (reads only): e-stop, ramp, last goals
            safety = self.live.safety
            return {"engaged": safety.engaged, "ramping": safety.ramping, "goals": safety.last_goals(),
                    "alarms": dict(self.live.faults.alarms)}
        if op == "check_script":
            timeline = self._timeline(args)
            return {"name": timeline.name, "duration": timeline.duration, "rate": timeline.rate}
        if op == "estop":
            self.live.estop(torque_off=bool(args.get("torque_off", False)))
            return None
        if op == "halt":                       # the caller of a motion gave up (Ctrl-C, SIGTERM, an exception)
            self._halted.add(str(args["id"]))
            with self._target_lock:
                self._new_target.notify_all()
            return None
        if op == "stream_end":
            self._end_stream.add(str(args["stream"]))
            with self._target_lock:
                self._new_target.notify_all()
            return None
        if op == "start":
            run = self._get_run(args)
            run.at = float(args["at"])
            run.started.set()
            return None
        if op == "stop":
            for run in list(self._runs.values()):
                run.stop.set()
                run.started.set()
            return {"stopped": [r.id for r in self._runs.values() if not r.finished.is_set()]}
        if op == "result":
            run = self._get_run(args)
            wait = float(args.get("wait", 60.0))
            if not run.finished.wait(wait):
                raise RemoteError(f"daemon {self.name!r}: run {run.id!r} not finished after {wait:g} s")
            return run.result
        raise AssertionError(op)

    def _get_run(self, args: Mapping[str, Any]) -> Run:
        rid = str(args.get("run", ""))
        if rid not in self._runs:
            raise ConfigError("<query>", "run", f"no run {rid!r} on daemon {self.name!r}", sorted(self._runs))
        return self._runs[rid]

    # ------------------------------------------------------------------ the worker
    def _work(self) -> None:
        while not self._stopping.is_set():
            try:
                job = self._jobs.get_nowait()
            except queue.Empty:
                job = None
            if job is not None:
                self._do(job)
                continue
            try:
                if self._can_stream():
                    self._mode = "idle"
                    self.live.stream(self._idle_source, self.rate)
                else:
                    self._paused()
            except EmergencyStop:
                continue
            except SafetyError as exc:
                if self.live.closed:
                    return
                log.warning("daemon %s: %s", self.name, exc)
                time.sleep(1.0 / self.rate)
            except PuppetError as exc:
                log.warning("daemon %s: stream stopped: %s", self.name, exc)
                time.sleep(1.0 / self.rate)

    def _can_stream(self) -> bool:
        live = self.live
        return not (live.safety.engaged or live._limp or live.closed)

    def _paused(self) -> None:
        """E-stop engaged or torque off: no goal goes out; state (positions, status, torque) is still published
        at the daemon's rate, and a query is taken up as soon as it arrives (not at the next tick)."""
        self._mode = "estop" if self.live.safety.engaged else "limp"
        period = 1.0 / self.rate
        due = time.monotonic()
        while not self._stopping.is_set() and self._jobs.empty() and not self._can_stream():
            now = time.monotonic()
            if now >= due:
                due = max(due + period, now)
                self._refresh_status()
                try:
                    positions = self.live.read_positions(strict=False)
                except PuppetError:
                    positions = {}
                self._publish(None, positions)
            with self._target_lock:               # a new job notifies it (as it does a waiting stream)
                if self._jobs.empty() and not self._stopping.is_set():
                    self._new_target.wait(max(0.0, due - time.monotonic()))

    def _do(self, job: Job) -> None:
        outer, self._current = self._current, job
        try:
            if time.monotonic() > job.expires:    # its caller has given up: running it now would surprise
                raise RemoteError(f"daemon {self.name!r}: {job.op} not run: it waited behind another motion "
                                  "longer than the caller's timeout")
            if job.cid is not None and job.cid in self._halted:
                raise RemoteError(f"daemon {self.name!r}: {job.op} not run: its caller halted it")
            job.result = self._execute(job.op, job.args)
        except BaseException as exc:  # noqa: BLE001 - handed back to the query's thread
            job.error = exc
        finally:
            self._current = outer
            if job.cid is not None:
                self._halted.discard(job.cid)
            job.done.set()

    def _halting(self) -> bool:
        """The motion running now was halted by its caller: end it after this frame (the rig holds)."""
        job = self._current
        return job is not None and job.cid is not None and job.cid in self._halted

    def _run_inline(self) -> None:
        """Quick jobs between two frames; stops at the first job that is a motion of its own."""
        while True:
            try:
                job = self._jobs.queue[0]
            except IndexError:
                return
            if job.op not in INLINE_OPS:
                return
            self._jobs.get_nowait()
            self._do(job)

    def _exclusive_waiting(self) -> bool:
        return any(j.op not in INLINE_OPS for j in list(self._jobs.queue))

    # ------------------------------------------------------------------ every stream passes here
    def _tapped_stream(self, source: Callable[[float], Mapping[str, float] | None], rate: float,
                       read_back: bool = True, on_frame: Callable[[CommandReport, dict[str, float]], None] | None
                       = None, recover: bool = False) -> Any:
        """``LiveRig.stream`` with the daemon around each frame: quick queries between frames, the state
        published after each frame, and the stream ended when the daemon stops."""
        def src(t: float) -> Mapping[str, float] | None:
            if self._stopping.is_set() or self._halting():
                return None
            self._run_inline()
            self._refresh_status()
            return source(t)

        def of(report: CommandReport, positions: dict[str, float]) -> None:
            self._publish(report, positions)
            if on_frame is not None:
                on_frame(report, positions)

        return self._orig_stream(src, rate, read_back=read_back, on_frame=of, recover=recover)

    def _refresh_status(self) -> None:
        now = time.monotonic()
        if now < self._next_status:
            return
        self._next_status = now + STATUS_PERIOD
        try:
            st = self.live.status()
        except PuppetError as exc:
            self._status = {"error": str(exc)}
            return
        torque = self._read_torque()
        self._status = {d: {**{k: v.get(k) for k in ("temperature", "voltage", "load", "error")},
                            "torque": torque.get(d)} for d, v in st.items()}

    def _read_torque(self) -> dict[str, bool]:
        """DoF -> Torque Enable as the servo reports it: one group read per bus (a read: no goal, no state
        change). A bus whose read fails is left out (its DoFs: unknown)."""
        out: dict[str, bool] = {}
        for bus_name, bus in self.live.buses.items():
            ids = {s.id: s.dof for s in self.live.rig.servos_on(bus_name)}
            try:
                res = bus.sync_read("torque_enable", list(ids))
            except PuppetError:
                continue
            out.update({ids[sid]: bool(v) for sid, v in res.values.items() if sid in ids})
        return out

    def _publish(self, report: CommandReport | None, positions: Mapping[str, float]) -> None:
        wall = time.time()
        if self._last_frame_wall is not None and wall > self._last_frame_wall:
            inst = 1.0 / (wall - self._last_frame_wall)
            self._frame_rate = inst if self._frame_rate == 0 else 0.9 * self._frame_rate + 0.1 * inst
        self._last_frame_wall = wall
        self._seq += 1
        frame_wall = wall if report is None else wall - (self.live.now() - report.t)
        msg: dict[str, Any] = {
            "name": self.name, "seq": self._seq, "wall": wall, "frame_wall": frame_wall, "mode": self._mode,
            "stream": self._stream_id, "run": self._run.id if self._run else None,
            "report": None if report is None else wire.report_to_wire(report),
            "positions": dict(positions), "estop": self.live.safety.engaged, "torque": not self.live._limp,
            "ramping": self.live.safety.ramping, "alarms": dict(self.live.faults.alarms),
            "deadman": self._deadman, "deadman_trips": self.deadman_trips,
            "target_seq": self._target_seq_used, "target_sent": self._target_sent_used,
            "rate": round(self._frame_rate, 2), "status": self._status,
        }
        self._target_seq_used = self._target_sent_used = None
        try:
            self._pub.put(wire.encode(msg))
        except Exception as exc:  # noqa: BLE001 - a network hiccup must not stop the rig
            log.debug("state not published: %s", exc)

    # ------------------------------------------------------------------ streamed targets and the deadman
    def _idle_source(self, t: float) -> Mapping[str, float] | None:
        if self._jobs.qsize() and self._exclusive_waiting():
            return None
        return self._target_or_hold(None)

    def _target_or_hold(self, stream: str | None) -> Mapping[str, float]:
        """The latest fresh target (of ``stream``, or any target outside a client stream), else the deadman:
        hold (no target: DoFs keep their goals) or ramp to the rig's ``network.on_timeout`` pose."""
        with self._target_lock:
            tgt = self._target
        if tgt is not None and tgt.stream != stream:
            tgt = None                      # the idle hold follows targets sent outside a client stream only
        fresh = tgt is not None and time.monotonic() - tgt.arrived <= self.timeout
        if not fresh:
            if tgt is not None and not self._deadman:
                self._deadman = True
                self.deadman_trips += 1
                log.warning("daemon %s: no target for %.0f ms: deadman (%s)", self.name, self.timeout * 1e3,
                            self.on_timeout)
            if self._deadman and self.on_timeout != "hold":
                return self.live.pose(self.on_timeout)
            return {}
        assert tgt is not None
        self._deadman = False
        if tgt.seq != self._target_seq_used:
            self._target_seq_used, self._target_sent_used = tgt.seq, tgt.sent
        if tgt.solved is None:
            tgt.solved = self._solve(tgt)
        return tgt.solved

    def _solve(self, tgt: Target) -> dict[str, float]:
        """Joint targets, plus IK for the effector targets (from the current goals, joint targets fixed)."""
        q = dict(tgt.joints)
        if not tgt.effectors:
            return q
        from puppet.kinematics.ik import solve_ik
        rig = self.live.rig
        sk = rig.skeleton
        q0 = rig.rest().copy()
        for d, v in {**self.live.safety.last_goals(), **q}.items():
            q0[sk.index(d)] = v
        targets = {}
        for name, spec in tgt.effectors.items():
            pos = spec.get("position") if isinstance(spec, dict) else spec
            targets[str(name)] = np.asarray(pos, dtype=float)
        res = solve_ik(sk, targets, q0, locked=tuple(d for d in q if d in sk.dof_names))
        out = {d: float(res.q[sk.index(d)]) for d in rig.servos}
        out.update(q)
        return out

    def _client_stream(self, sid: str, rate: float, read_back: bool, recover: bool) -> Any:
        """Follow a client's stream: each frame goes out as soon as that client's next target arrives (at
        most ``2 * rate``; the deadman applies when they stop)."""
        period = 1.0 / rate
        last_seq: list[int | None] = [None]
        late = [0]

        def source(t: float) -> Mapping[str, float] | None:
            deadline = time.monotonic() + 1.5 * period
            with self._target_lock:
                while True:
                    if sid in self._end_stream or self._stopping.is_set() or self._exclusive_waiting():
                        return None
                    tgt = self._target
                    if tgt is not None and tgt.stream == sid and tgt.seq != last_seq[0]:
                        break
                    left = deadline - time.monotonic()
                    if left <= 0:
                        late[0] += last_seq[0] is not None      # a target overdue (not before the first)
                        break
                    self._new_target.wait(left)
            out = self._target_or_hold(sid)
            if tgt is not None and tgt.stream == sid:
                last_seq[0] = tgt.seq
            return out

        self._stream_id, self._mode = sid, "stream"
        try:
            stats = self.live.stream(source, 2.0 * rate, read_back=read_back, recover=recover)
        finally:
            self._stream_id, self._mode = None, "idle"
            self._end_stream.discard(sid)
        stats.requested_rate = rate
        stats.deadline_misses = late[0]     # frames are paced by the client's targets: a miss is a late target
        return stats

    # ------------------------------------------------------------------ operations
    def _execute(self, op: str, a: dict[str, Any]) -> Any:
        live = self.live
        if op == "hello":
            rig = live.rig
            return {"name": self.name, "rig": rig.name, "servos": list(rig.servos), "dofs": rig.skeleton.dof_names,
                    "diagnostics": live.diagnostics, "rate": self.rate, "timeout": self.timeout,
                    "on_timeout": self.on_timeout, "wall": time.time(), "schema": wire.SCHEMA_VERSION}
        if op == "status":
            return live.status()
        if op == "read_positions":
            return live.read_positions(strict=bool(a.get("strict", True)))
        if op == "read":
            return live.read(str(a["dof"]), str(a["register"]))
        if op == "write":
            live.write(str(a["dof"]), str(a["register"]), int(a["value"]))
            return None
        if op == "command":
            return wire.report_to_wire(live.command(_joints(a.get("q"))))
        if op == "hardware_errors":
            return live.hardware_errors()
        if op == "recover":
            live.recover(str(a["dof"]))
            return None
        if op == "rate_limit":
            return wire.finite(live.rate_limit(bool(a.get("read_back", True))))
        if op == "problems":
            return live.problems()
        if op == "torque":
            live.torque(bool(a["on"]), bool(a.get("watchdog", True)))
            return None
        if op == "release":
            live.release()
            return None
        if op == "move_to":
            self._mode = "move_to"
            rate = a.get("rate")
            stats = live.move_to(_joints(a.get("q")), float(a.get("duration", 1.0)),
                                 None if rate is None else float(rate), float(a.get("settle", 2.0)))
            return wire.stats_to_wire(stats)
        if op == "stream":
            rate = float(a.get("rate", DEFAULT_RATE))
            if not (math.isfinite(rate) and rate > 0):
                raise SafetyError(f"stream rate must be > 0, got {rate}")
            stats = self._client_stream(str(a["stream"]), rate, bool(a.get("read_back", True)),
                                        bool(a.get("recover", False)))
            return wire.stats_to_wire(stats)
        if op == "prepare":
            return self._prepare(a)
        if op == "run":                        # prepare, then start as soon as the lead-in is done
            return self._prepare({**a, "at": None, "start_now": True})
        if op == "_play":
            self._play_now(a["run"], a["read_back"], a["arm_timeout"])
            return None
        raise AssertionError(op)

    def _timeline(self, a: Mapping[str, Any]) -> Any:
        """Compile the script of a run/prepare: sent as YAML text (``script``) or named by ``path`` inside the
        daemon's ``--scripts`` folder."""
        from puppet.motion import load_timeline
        if a.get("path") is not None:
            if self.scripts is None:
                raise ConfigError("<query>", "path", f"daemon {self.name!r} serves no script folder (--scripts): "
                                  "send the script's text")
            p = (self.scripts / str(a["path"])).resolve()
            if self.scripts not in p.parents:
                raise ConfigError("<query>", "path", f"{a['path']!r} is outside the daemon's script folder")
            timeline, _ = load_timeline(p, self.live.rig)
            return timeline
        text = a.get("script")
        if not isinstance(text, str):
            raise ConfigError("<query>", "script", "expected the script's YAML text (or path)")
        shown = str(a.get("file") or "script.yaml")      # the client's name for it, in error messages
        with tempfile.TemporaryDirectory(prefix="puppet-serve-") as tmp:
            p = Path(tmp) / (Path(shown).name or "script.yaml")
            p.write_text(text, encoding="utf-8")
            try:
                timeline, _ = load_timeline(p, self.live.rig)
            except PuppetError as exc:
                exc.args = tuple(str(x).replace(str(p), shown) for x in exc.args)
                if isinstance(exc, ConfigError):
                    exc.file = shown
                raise
        return timeline

    def _prepare(self, a: Mapping[str, Any]) -> Any:
        """Compile the script and ramp to its first frame, then hold until ``start`` (its instant) or ``stop``;
        the reply goes back once the rig holds at the first frame, the run itself goes on in the worker."""
        from puppet.motion.ahead import run_times
        from puppet.motion.player import Player
        from puppet.motion.runner import start_q

        timeline = a["_timeline"]
        rid = str(a.get("run") or f"run{len(self._runs) + 1}")
        run = Run(rid, timeline)
        self._runs[rid] = run
        live, rig = self.live, self.live.rig
        # what `puppet run` streams (runner.run_timeline): the driven DoFs (a leader without a servo too; the
        # runtime derives its followers' goals), from a player started at the present positions
        dofs = rig.driven_dofs()
        player = Player(timeline, rig.skeleton, start_q(rig, live.read_positions()), None)
        plan = None
        self._mode = "prepare"
        if timeline.effectors:            # IK ahead, as `puppet run`: no IK runs inside a live frame
            rate = min(float(timeline.rate), float(live.rate_limit(bool(a.get("read_back", True)))))
            plan = self._plan_holding(player, run_times(timeline.duration, rate), rate)
            run.plan = plan
        first = plan.frames[0] if plan is not None else player.frame(0.0)
        cols = [rig.skeleton.index(d) for d in dofs]
        run.player = (player, dofs, cols, timeline.duration)
        live.move_to({d: float(first.q[c]) for d, c in zip(dofs, cols)}, 0.0)
        if a.get("at") is not None or a.get("start_now"):
            run.at = float(a["at"]) if a.get("at") is not None else time.time()
            run.started.set()
        self._run = run
        play = Job("_play", {"run": run, "read_back": bool(a.get("read_back", True)),
                             "arm_timeout": float(a.get("arm_timeout", 120.0))})
        with self._jobs.mutex:                     # the worker plays it next, before any other motion
            self._jobs.queue.appendleft(play)
        return {"run": rid, "duration": timeline.duration, "rate": timeline.rate, "wall": time.time()}

    def _plan_holding(self, player: Any, times: np.ndarray, rate: float) -> Any:
        """``plan_frames(player, times, rate)`` (``puppet.motion.ahead``) in a helper thread while the worker
        holds the rig (frames still going: the state is published, quick queries are answered, the safety
        layer brakes a DoF still moving). Raises what planning raised, or ``RemoteError`` when the daemon
        stops or the caller halts the run meanwhile."""
        from puppet.motion.ahead import plan_frames
        out: dict[str, Any] = {}

        def plan() -> None:
            try:
                out["plan"] = plan_frames(player, times, rate)
            except BaseException as exc:  # noqa: BLE001 - handed back to the worker
                out["error"] = exc
        helper = threading.Thread(target=plan, name=f"puppet-plan-{self.name}", daemon=True)
        helper.start()
        while helper.is_alive() and not (self._stopping.is_set() or self._halting()):
            self.live.stream(lambda _t: None if not helper.is_alive() else {}, self.rate)
        helper.join()
        if "error" in out:
            raise out["error"]
        if "plan" not in out or self._stopping.is_set() or self._halting():
            raise RemoteError(f"daemon {self.name!r}: the run was stopped while its frames were planned")
        return out["plan"]

    def _play_now(self, run: Run, read_back: bool, arm_timeout: float) -> None:
        """Hold at the first frame until the run's start instant (busy-waiting its last 2 ms on the wall
        clock), then stream the prepared script; the result says when its first frame went out."""
        live = self.live
        self._mode = "armed"
        deadline = time.monotonic() + arm_timeout

        def hold(_t: float) -> Mapping[str, float] | None:
            if run.stop.is_set() or self._stopping.is_set() or time.monotonic() > deadline:
                return None
            if run.at is not None and run.started.is_set() and time.time() >= run.at - 0.05:
                return None
            return {}
        try:
            while not run.stop.is_set() and not (run.started.is_set() and run.at is not None):
                live.stream(hold, self.rate)
                if time.monotonic() > deadline or self._stopping.is_set():
                    break
            if run.stop.is_set() or run.at is None:
                why = "stopped before its start" if run.stop.is_set() else f"not started within {arm_timeout:g} s"
                run.result = {"played": False, "why": why, "problems": live.problems()}
                return
            while time.time() < run.at - 0.002:
                time.sleep(0.0005)
            while time.time() < run.at:           # the last 2 ms busy (longer spins starve the other daemons
                pass                              # of a small host: measured worse skew at 20 ms)
            self._mode = "run"
            player, dofs, cols, duration = run.player
            done = [False]

            plan = run.plan

            def source(t: float) -> Mapping[str, float] | None:
                if done[0] or run.stop.is_set():
                    return None
                if t >= duration - 1e-9:
                    t, done[0] = duration, True
                q = (plan.at(t) if plan is not None else player.frame(t)).q   # planned: the frame of t's slot
                return {d: float(q[c]) for d, c in zip(dofs, cols)}

            def first(report: CommandReport, positions: dict[str, float]) -> None:
                if run.first_frame_wall is None:
                    run.first_frame_wall = time.time() - (live.now() - report.t)
            st = live.stream(source, run.timeline.rate, read_back=read_back, on_frame=first)
            run.result = {
                "played": True, "stopped": run.stop.is_set(), "at": run.at, "first_frame_wall": run.first_frame_wall,
                "skew": None if run.first_frame_wall is None else run.first_frame_wall - run.at,
                "frames": st.frames, "duration": duration, "deadline_misses": st.deadline_misses, "rate": st.rate,
                "clamped": st.clamped, "slew_limited": st.slew_limited, "problems": live.problems(),
                "plan": None if plan is None else dataclasses.asdict(plan.stats),
            }
        except BaseException as exc:  # noqa: BLE001 - the show client gets the failure
            run.result = {"played": False, "error": wire.error_to_wire(exc), "problems": live.problems()}
            if not isinstance(exc, Exception):
                raise
        finally:
            self._mode = "idle"
            self._run = None
            run.finished.set()


def _joints(q: Any) -> dict[str, float]:
    if not isinstance(q, dict):
        raise ConfigError("<query>", "q", "expected a mapping DoF -> value [rad or m]")
    return {str(k): float(v) for k, v in q.items()}

