"""A live rig: ``connect(rig, port)`` -> ``LiveRig`` that commands frames through the safety layer, reads back,
streams at a rate and runs the start-up and exit sequences. Several buses run in parallel (one thread each).

Units: joint values [rad or m], time [s] on the runtime's clock (``now()``: wall time since connect, or the
simulator's virtual time).
"""
from __future__ import annotations

import math
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from puppet.bus import Bus, ReadResult, open_bus
from puppet.bus.port import latency_warning
from puppet.bus.wire import bus_frame_time, sync_read_bytes, unicast_read_bytes
from puppet.errors import (BusError, BusInitError, BusTimeoutError, ConfigError, PuppetError, SafetyError,
                           UnknownNameError)
from puppet.safety import DofLimit, SafetyLayer, check_finite, limits_from_rig, ramp_duration, smoothstep
from puppet.servos.tables import describe_hardware_error, describe_status_error

if TYPE_CHECKING:
    from puppet.rig.model import Rig

#: default frame rate [Hz] of move_to and exit ramps (bounded by what the buses can carry)
DEFAULT_RATE = 100.0
#: Dynamixel Drive Mode bit 3: "torque on by goal update"
DRIVE_MODE_TORQUE_ON_GOAL = 0x08
#: Dynamixel Bus Watchdog unit [s]
WATCHDOG_UNIT = 0.02
#: how often a servo that stopped answering is probed again by the group reads [s]
PROBE_INTERVAL = 1.0
#: registers ``LiveRig.write`` refuses (besides every ``goal_*``), with the reason: writing them would let
#: a goal bypass the safety layer or change what a tick means (so the configured limits would move)
PROTECTED_REGISTERS = {
    "min_position_limit": "position limits come from the rig (the safety layer enforces them)",
    "max_position_limit": "position limits come from the rig (the safety layer enforces them)",
    "torque_enable": "use torque(on), which re-arms from the present positions",
    "homing_offset": "it shifts every position: recalibrate with `puppet calibrate`",
    "drive_mode": "it can reverse the direction: set `direction` in the rig",
    "operating_mode": "the runtime keeps the servos in position control",
    "secondary_id": "a shared ID would make a servo execute another servo's goals",
    "id": "the rig names the servos by ID",
    "profile_velocity": "the runtime sets it from the DoF's max_velocity (the servo-side slew cap)",
    "profile_acceleration": "the runtime owns the servo-side motion profile",
    "lock": "EEPROM locking is handled by the tools that write EEPROM",
}


@dataclass
class CommandReport:
    """One frame sent. Attributes: t [s]; goals DoF -> [rad or m]; ticks DoF -> goal tick; clamped /
    slew_limited: DoFs the safety layer changed; torque_lost: DoFs whose goal was withheld because their
    servo had torque off (see ``LiveRig._torque_guard``)."""

    t: float
    goals: dict[str, float]
    ticks: dict[str, int]
    clamped: set[str] = field(default_factory=set)
    slew_limited: set[str] = field(default_factory=set)
    torque_lost: set[str] = field(default_factory=set)


def goal_write_enables_torque(model: Any) -> bool:
    """Whether a Goal Position write switches the servo's torque on (Dynamixel 1.0 and Feetech): a servo
    that lost torque (brown-out, overload unloading) would then drive to the goal with its RAM defaults
    (no speed cap) and without a ramp from where it sagged to."""
    return model.family == "feetech" or model.protocol == 1


@dataclass
class StreamStats:
    """What a streaming loop achieved.

    Attributes:
        frames: frames sent.
        duration: wall/virtual time the loop took [s].
        requested_rate, rate: asked for / achieved [Hz] (``frames / duration``).
        rate_limit: the highest rate the buses can carry [Hz] (wire-time bound of one frame).
        deadline_misses: frames that finished after the next frame was due.
        servo_errors: DoF -> frames in which its position could not be read (missing from the sync read).
        alarms: DoF -> hardware alarm text last reported by that servo.
        clamped, slew_limited: DoF -> frames in which the safety layer clamped / slowed its goal.
        max_lag: largest |target - goal| seen [rad or m] (how far the slew limit held a DoF back).
        positions: the last positions read back, DoF -> [rad or m].
        recovered: DoF -> times its servo was rebooted and restored (``stream(recover=True)``).
        torque_lost: DoF -> times its servo was found with torque off mid-stream (a brown-out or a reboot
            behind the host's back); checked every ``TORQUE_CHECK_PERIOD`` seconds.
    """

    frames: int = 0
    duration: float = 0.0
    requested_rate: float = 0.0
    rate: float = 0.0
    rate_limit: float = math.inf
    deadline_misses: int = 0
    servo_errors: dict[str, int] = field(default_factory=dict)
    alarms: dict[str, str] = field(default_factory=dict)
    clamped: dict[str, int] = field(default_factory=dict)
    slew_limited: dict[str, int] = field(default_factory=dict)
    max_lag: float = 0.0
    positions: dict[str, float] = field(default_factory=dict)
    recovered: dict[str, int] = field(default_factory=dict)
    torque_lost: dict[str, int] = field(default_factory=dict)


#: how often a stream checks that every servo still has torque [s]
TORQUE_CHECK_PERIOD = 1.0


class LiveRig:
    """A connected rig (make one with ``connect``). Use it as a context manager: entering runs the start-up
    sequence (unless already started), leaving — normally, on Ctrl-C or an exception — the exit sequence."""

    def __init__(self, rig: "Rig", buses: dict[str, Bus], simulator: dict[str, Any] | None = None,
                 clock: Callable[[], float] | None = None, virtual: bool = False,
                 diagnostics: list[str] | None = None) -> None:
        self.rig = rig
        self.buses = buses
        self.simulator = simulator
        self.virtual = virtual
        self.diagnostics: list[str] = list(diagnostics or [])
        self.limits: dict[str, DofLimit] = limits_from_rig(rig)
        self.safety = SafetyLayer(self.limits, rig.safety.startup_duration)
        self._clock = clock or time.monotonic
        self._t0 = self._clock() if not virtual else 0.0
        self._by_bus = {b: list(rig.servos_on(b)) for b in rig.buses}
        self._id_dof = {b: {s.id: s.dof for s in servos} for b, servos in self._by_bus.items()}
        self._dof_names = list(rig.skeleton.dof_names)
        self._pool = ThreadPoolExecutor(max_workers=len(buses)) if len(buses) > 1 else None
        self._closed = False
        self._started = False
        self._limp = False          # torque(False) after start: frames refused until torque(True)
        self._last_traffic = self.now()
        self._keepalive: threading.Thread | None = None
        self._stop = threading.Event()
        self.last_positions: dict[str, float] = {}
        self.errors: dict[str, str] = {}
        self._absent: dict[str, dict[int, float]] = {}
        self._torque_by_goal: set[tuple[str, int]] = set()   # Dynamixel Drive Mode bit 3 found at start-up

    # ------------------------------------------------------------------ clock
    def now(self) -> float:
        """The runtime's clock [s]: virtual simulator time, or wall time since connect."""
        return self._clock() - self._t0

    def sleep_until(self, t: float) -> None:
        """Wait until ``now() >= t`` [s] (virtual time: advance the simulators' clock to ``t``)."""
        if self.virtual:
            # advance in chunks shorter than the Bus Watchdog, with a keep-alive read in between, so a long
            # virtual sleep does not look like a dead host to the simulated servos
            chunk = self.rig.safety.watchdog / 3.0 if self._started and self._watchdog_buses() else math.inf
            while True:
                step_to = min(t, self.now() + chunk)
                self._clock.advance_to(step_to + self._t0)  # type: ignore[attr-defined]
                for sim in (self.simulator or {}).values():
                    sim.step()
                if step_to >= t:
                    return
                self._keepalive_read()
        while True:
            left = t - self.now()
            if left <= 0:
                return
            time.sleep(left if left < 0.002 else left - 0.0005)

    # ------------------------------------------------------------------ per-bus work
    def _each_bus(self, fn: Callable[[str, Bus], Any]) -> dict[str, Any]:
        """Run ``fn(name, bus)`` for every bus, in parallel threads when there are several."""
        if self._pool is None:
            return {name: fn(name, bus) for name, bus in self.buses.items()}
        futures = {name: self._pool.submit(fn, name, bus) for name, bus in self.buses.items()}
        out, first_error = {}, None
        for name, fut in futures.items():
            try:
                out[name] = fut.result()
            except BaseException as exc:  # noqa: BLE001 - re-raised below after every bus finished
                first_error = first_error or exc
        if first_error is not None:
            raise first_error
        return out

    def _ids(self, bus: str) -> dict[int, str]:
        """Servo ID -> DoF on ``bus`` (built once; callers must not mutate it)."""
        return self._id_dof[bus]

    # ------------------------------------------------------------------ start-up
    def start(self) -> None:
        """The start-up sequence: check every servo answers with the configured model, set Return Delay
        Time 0 where possible, read present positions, hold there, set profile velocities, torque on, arm the
        Bus Watchdog. Frames then ramp from the present positions (see ``SafetyLayer``)."""
        if self._started:
            return
        self._each_bus(self._check_bus)
        present = self.read_positions()
        hold = self.safety.start(present)
        try:
            self._each_bus(lambda name, bus: self._arm(name, bus, hold))
        except BaseException:
            # some servos may already hold with torque on and the watchdog armed: apply the exit rule
            # (watchdog off; torque off unless the rig says hold), best effort, then report the failure
            self._each_bus_best_effort(self._disarm)
            raise
        self._started = True
        self._limp = False
        self._last_traffic = self.now()
        if not self.virtual and self._watchdog_buses():
            self._keepalive = threading.Thread(target=self._keepalive_loop, name="puppet-keepalive",
                                               daemon=True)
            self._keepalive.start()

    def _check_bus(self, name: str, bus: Bus) -> None:
        for s in self._by_bus[name]:
            try:
                number = bus.read(s.id, "model_number")
            except BusTimeoutError:
                raise BusInitError(f"bus {name!r} ({bus.port}): servo {s.id} (DoF {s.dof}, {s.model.name}) does "
                                   f"not answer at {bus.baud} bit/s") from None
            if number != s.model.model_number:
                raise BusInitError(f"bus {name!r}: servo {s.id} (DoF {s.dof}) reports model number {number}, "
                                   f"the rig says {s.model.name} ({s.model.model_number})")
            self._check_mode(name, bus, s)
            if bus.has_register(s.id, "drive_mode") and bus.read(s.id, "drive_mode") & DRIVE_MODE_TORQUE_ON_GOAL:
                self._torque_by_goal.add((name, s.id))    # a goal write switches its torque on, as on AX
            if bus.has_register(s.id, "return_delay_time"):
                rdt = bus.read(s.id, "return_delay_time")
                if rdt != 0:
                    torque = bus.read(s.id, "torque_enable") if s.model.family == "dynamixel" else 0
                    if torque:
                        self.diagnostics.append(
                            f"bus {name!r} servo {s.id}: Return Delay Time is {2 * rdt} us (stalls every sync "
                            f"read) and cannot be set to 0 while torque is on; run `puppet torque RIG off` first")
                    else:
                        bus.write(s.id, "return_delay_time", 0)

    def _check_mode(self, name: str, bus: Bus, s: Any) -> None:
        """The servo must be in (single-turn) position control; set it when torque is off, else refuse."""
        mode = s.model.position_mode
        if mode is not None and bus.has_register(s.id, "operating_mode"):
            current = bus.read(s.id, "operating_mode")
            if current != mode:
                if bus.read(s.id, "torque_enable"):
                    raise BusInitError(f"bus {name!r} servo {s.id} (DoF {s.dof}): Operating Mode is {current}, "
                                       f"position control is {mode}; cannot change it while torque is on "
                                       f"(run `puppet torque RIG off` first)")
                bus.write(s.id, "operating_mode", mode)
                self.diagnostics.append(f"bus {name!r} servo {s.id}: Operating Mode {current} -> {mode} "
                                        f"(position control)")
        elif s.model.name == "AX-12A":
            cw, ccw = bus.read(s.id, "min_position_limit"), bus.read(s.id, "max_position_limit")
            if cw == 0 and ccw == 0:
                raise BusInitError(f"bus {name!r} servo {s.id} (DoF {s.dof}): AX-12A is in wheel mode (CW and "
                                   f"CCW angle limits both 0); set the angle limits for joint mode")

    def _arm(self, name: str, bus: Bus, hold: Mapping[str, int], watchdog: bool = True) -> None:
        ids = self._ids(name)
        if not ids:
            return
        # the speed cap first: on AX and Feetech the hold goal below already switches torque on
        for s in self._by_bus[name]:
            vmax = self.limits[s.dof].max_velocity
            if math.isfinite(vmax) and bus.has_register(s.id, "profile_velocity"):
                # the servo's own speed cap, a second line behind the slew limit (must not exceed the
                # servo's Velocity Limit, or the write is refused)
                units = min(s.mapping.velocity_to_units(vmax), bus.register(s.id, "profile_velocity").limits[1])
                if bus.has_register(s.id, "velocity_limit"):
                    cap = bus.read(s.id, "velocity_limit")
                    if cap > 0:
                        units = min(units, cap)
                bus.write(s.id, "profile_velocity", units)
        bus.sync_write("goal_position", {sid: hold[dof] for sid, dof in ids.items()})
        bus.torque(True, list(ids))
        w = self.rig.safety.watchdog if watchdog else 0.0
        for s in self._by_bus[name]:
            if w > 0 and s.model.bus_watchdog:
                bus.write(s.id, "bus_watchdog", 0)        # clears a latched (-1) watchdog error
                bus.write(s.id, "bus_watchdog", min(max(round(w / WATCHDOG_UNIT), 1), 127))

    def _watchdog_buses(self) -> list[str]:
        return [b for b, servos in self._by_bus.items()
                if self.rig.safety.watchdog > 0 and any(s.model.bus_watchdog for s in servos)]

    def _keepalive_loop(self) -> None:
        """While idle, read positions often enough that the Bus Watchdog does not trip (it still does when
        this process dies, which is the point)."""
        period = self.rig.safety.watchdog / 3.0
        while not self._stop.wait(period / 2):
            if self.now() - self._last_traffic > period:
                self._keepalive_read()

    def _keepalive_read(self) -> None:
        try:
            for b in self._watchdog_buses():
                self.buses[b].sync_read("present_position", list(self._ids(b)))
            self._last_traffic = self.now()
        except PuppetError:
            pass

    # ------------------------------------------------------------------ reading
    def _read_bus(self, name: str, bus: Bus) -> tuple[dict[str, float], dict[str, str], dict[str, str]]:
        ids = self._ids(name)
        if not ids:
            return {}, {}, {}
        # a servo that stopped answering is left out of the group read and probed once per PROBE_INTERVAL,
        # so a dead servo costs one timeout per interval instead of one per frame
        absent = self._absent.setdefault(name, {})
        now = self.now()
        ask = [sid for sid in ids if sid not in absent or now >= absent[sid]]
        res = bus.sync_read("present_position", ask) if ask else ReadResult()
        for sid in res.missing:
            absent[sid] = now + PROBE_INTERVAL
        for sid in res.values:
            absent.pop(sid, None)
        pos = {}
        for sid, ticks in res.values.items():
            pos[ids[sid]] = self.rig.servos[ids[sid]].mapping.to_joint_unwrapped(ticks)
        missing = {ids[sid]: why for sid, why in res.missing.items()}
        for sid in absent:
            if sid not in res.missing and sid in ids:
                missing[ids[sid]] = f"not answering (probed every {PROBE_INTERVAL:g} s)"
        alarms = {ids[sid]: describe_status_error(bus.protocol, e) for sid, e in res.alarms.items()}
        return pos, missing, alarms

    def read_positions(self, strict: bool = True) -> dict[str, float]:
        """Present positions, DoF -> [rad or m]. A servo that does not answer is left out; with ``strict``
        (default) that raises ``BusTimeoutError`` naming the DoFs (the others' values are on ``.partial``)."""
        results = self._each_bus(self._read_bus)
        self._last_traffic = self.now()
        pos: dict[str, float] = {}
        missing: dict[str, str] = {}
        for p, m, _ in results.values():
            pos.update(p)
            missing.update(m)
        self.last_positions.update(pos)
        if missing and strict:
            err = BusTimeoutError("no position from " + "; ".join(f"{d}: {w}" for d, w in sorted(missing.items())))
            err.partial = pos  # type: ignore[attr-defined]
            raise err
        return pos

    def read(self, dof: str, register: str) -> int:
        """Read a register by name from the servo of ``dof`` [register units]."""
        s = self._servo(dof)
        return self.buses[s.bus].read(s.id, register)

    def write(self, dof: str, register: str, value: int) -> None:
        """Write a register by name on the servo of ``dof`` [register units]. Registers that would bypass
        the safety layer are refused (``PROTECTED_REGISTERS``: goals, position limits, torque, and what a
        tick means — offset, direction, mode); goals go through ``command``, torque through ``torque``."""
        if register.startswith("goal_") or register in PROTECTED_REGISTERS:
            why = PROTECTED_REGISTERS.get(register, "goals go through the safety layer (command/move_to)")
            raise SafetyError(f"register {register} is not written through write(): {why}")
        s = self._servo(dof)
        self.buses[s.bus].write(s.id, register, value)

    def _servo(self, dof: str):
        if dof not in self.rig.servos:
            raise UnknownNameError("servo-driven DoF", dof, self.rig.servos)
        return self.rig.servos[dof]

    # ------------------------------------------------------------------ commanding
    def _require_started(self) -> None:
        if self._closed:
            raise SafetyError("the live rig is closed")
        if not self._started:
            self.start()
        elif self._limp:
            # the puppet may have been moved by hand: the safety layer's goals are stale, and on AX and
            # Feetech a goal write would switch torque back on and snap the servo back to them
            raise SafetyError("torque is off (torque(False)): call torque(True) first, which ramps from the "
                              "present positions")

    def _servo_targets(self, q: Mapping[str, float]) -> dict[str, float]:
        """The servo-driven part of ``q``: DoFs of the skeleton without a servo are dropped; names that are
        not DoFs of the rig raise ``UnknownNameError``."""
        out = {}
        for d, v in q.items():
            if d in self.limits:
                out[d] = v
            elif d not in self._dof_names:
                raise UnknownNameError("DoF", d, self._dof_names)
        return out

    def command(self, q: Mapping[str, float]) -> CommandReport:
        """Send one frame: ``q`` DoF -> target [rad or m] (DoFs left out keep their goal; DoFs without a servo
        are ignored), through the safety layer, one Sync Write per bus (buses in parallel). Returns what was
        actually sent."""
        self._require_started()
        t = self.now()
        targets = self._servo_targets(q)
        lost, _ = self._torque_guard()
        frame = self.safety.step(targets, t)
        self._write_goals(frame.ticks, lost)
        return CommandReport(t, frame.goals, frame.ticks, frame.clamped, frame.slew_limited, lost)

    def _torque_guard(self) -> tuple[set[str], dict[str, str]]:
        """Before goals go out on a bus where a goal write switches torque on (``goal_write_enables_torque``):
        the DoFs whose servo has torque off (one Sync Read of Torque Enable), and the hardware alarms that
        read carried. Their goals are withheld, so a servo that browned out or unloaded stays limp instead of
        snapping to the goal (``stream(recover=True)`` re-arms it: hold, torque on, ramp)."""
        def one(name: str, bus: Bus) -> tuple[set[str], dict[str, str]]:
            ids = self._ids(name)
            if not ids or not self._guarded(name):
                return set(), {}
            absent, now = self._absent.get(name, {}), self.now()
            ask = [sid for sid in ids if sid not in absent or now >= absent[sid]]
            if not ask:
                return set(), {}
            try:
                res = bus.sync_read("torque_enable", ask)
            except PuppetError:
                return set(), {}
            off = {ids[sid] for sid, v in res.values.items() if v == 0}
            alarms = {ids[sid]: describe_status_error(bus.protocol, e) for sid, e in res.alarms.items()}
            return off, alarms

        lost: set[str] = set()
        alarms: dict[str, str] = {}
        if not any(self._guarded(name) for name in self.buses):
            return lost, alarms                  # Dynamixel 2.0 only: no read, no thread hand-off
        for off, al in self._each_bus(one).values():
            lost |= off
            alarms.update(al)
        return lost, alarms

    def _guarded(self, name: str) -> bool:
        """Whether bus ``name`` has a servo whose torque a goal write switches on (the torque guard runs)."""
        return any(goal_write_enables_torque(s.model) or (name, s.id) in self._torque_by_goal
                   for s in self._by_bus[name])

    def _write_goals(self, ticks: Mapping[str, int], withheld: set[str] | frozenset[str] = frozenset()) -> None:
        def write(name: str, bus: Bus) -> None:
            ids = {sid: dof for sid, dof in self._ids(name).items() if dof not in withheld}
            if ids:
                bus.sync_write("goal_position", {sid: ticks[dof] for sid, dof in ids.items()})
        self._each_bus(write)
        self._last_traffic = self.now()

    def rate_limit(self, read_back: bool = True) -> float:
        """The highest frame rate [Hz] the buses can carry (slowest bus's wire time per frame)."""
        worst = 0.0
        for name, bus in self.buses.items():
            models = [s.model for s in self._by_bus[name]]
            frame = bus_frame_time(bus.protocol, bus.baud, models, read_back)
            if self._guarded(name):                                  # the torque guard's read
                if len(models) > 1 and all(m.sync_read for m in models):
                    frame += sum(sync_read_bytes(bus.protocol, len(models), 1)) * 10.0 / bus.baud
                else:
                    frame += len(models) * sum(unicast_read_bytes(bus.protocol, 1)) * 10.0 / bus.baud
            worst = max(worst, frame)
        return 1.0 / worst if worst > 0 else math.inf

    def stream(self, source: Callable[[float], Mapping[str, float] | None], rate: float,
               read_back: bool = True, on_frame: Callable[[CommandReport, dict[str, float]], None] | None = None,
               recover: bool = False) -> StreamStats:
        """Stream frames at ``rate`` [Hz] (capped at ``rate_limit``): each frame calls ``source(t)`` with the
        time ``t`` [s] since the stream started on the runtime's clock (``None`` stops), commands the result
        through the safety layer and (``read_back``) reads the present positions in the same bus cycle.
        ``on_frame(report, positions)`` is called after each frame. A frame that ends after the next one was
        due is a deadline miss; the next frame then starts at once (no burst to catch up). With ``recover``,
        a servo whose status reports a hardware alarm (overload, overheating, voltage) is rebooted and
        restored (``recover``) and the stream goes on, ramping from the present positions; its DoF is listed
        in ``StreamStats.recovered``. Returns the ``StreamStats``."""
        self._require_started()
        if not rate > 0:
            raise SafetyError(f"stream rate must be > 0, got {rate}")
        stats = StreamStats(requested_rate=float(rate), rate_limit=self.rate_limit(read_back))
        rate = min(float(rate), stats.rate_limit)
        period = 1.0 / rate
        t_start = sched0 = self.now()
        next_torque_check = t_start + TORQUE_CHECK_PERIOD
        rearmed: dict[str, float] = {}     # DoF -> when the torque guard last re-armed it
        k = 0
        while True:
            due = sched0 + k * period
            if self.now() < due:
                self.sleep_until(due)
            t = self.now()
            q = source(t - t_start)
            if q is None:
                break
            q = self._servo_targets(q)
            withheld = self._guard_frame(stats, recover, rearmed)
            frame = self.safety.step(q, t)
            results = self._each_bus(lambda name, bus: self._frame_bus(name, bus, frame.ticks, read_back,
                                                                       withheld))
            self._last_traffic = self.now()
            positions: dict[str, float] = {}
            alarmed: list[str] = []
            for pos, missing, alarms in results.values():
                positions.update(pos)
                for d in missing:
                    stats.servo_errors[d] = stats.servo_errors.get(d, 0) + 1
                stats.alarms.update(alarms)
                alarmed.extend(alarms)
            for d in frame.clamped:
                stats.clamped[d] = stats.clamped.get(d, 0) + 1
            for d in frame.slew_limited:
                stats.slew_limited[d] = stats.slew_limited.get(d, 0) + 1
            for d, v in q.items():          # q holds servo-driven DoFs only (_servo_targets)
                stats.max_lag = max(stats.max_lag, abs(self.limits[d].clamp(v) - frame.goals[d]))
            self.last_positions.update(positions)
            stats.frames += 1
            if on_frame is not None:
                on_frame(CommandReport(t, frame.goals, frame.ticks, frame.clamped, frame.slew_limited,
                                       set(withheld)), positions)
            if recover and alarmed:
                for d in alarmed:
                    if d not in stats.recovered:      # once per DoF: a lasting condition is only reported
                        self.recover(d)
                        stats.recovered[d] = 1
            if self.now() >= next_torque_check:
                next_torque_check = self.now() + TORQUE_CHECK_PERIOD
                self._check_torque(stats, recover)
            k += 1
            if self.now() > sched0 + k * period:
                # finished after the next frame was due: count it and start the next frame at once
                # (rebase the schedule) instead of bursting to catch up
                stats.deadline_misses += 1
                sched0 = self.now() - k * period
        stats.positions = dict(self.last_positions)
        stats.duration = self.now() - t_start
        stats.rate = stats.frames / stats.duration if stats.duration > 0 else 0.0
        return stats

    def _guard_frame(self, stats: StreamStats, recover: bool, rearmed: dict[str, float]) -> set[str]:
        """The torque guard of one stream frame (see ``_torque_guard``): count what it found; with
        ``recover``, recover alarmed servos (once per DoF) and re-arm the others that lost torque (hold where
        they are, torque on, every DoF ramps in afresh) — at most once per ``TORQUE_CHECK_PERIOD`` per DoF,
        and never one whose alarm persists after its recovery (it stays limp, reported). Returns the DoFs
        whose goals are withheld."""
        if self.safety.engaged:
            return set()                 # the frame is refused (EmergencyStop): never re-arm in an e-stop
        lost, alarms = self._torque_guard()
        stats.alarms.update(alarms)
        for d in lost:
            stats.torque_lost[d] = stats.torque_lost.get(d, 0) + 1
        if not recover or not (lost or alarms):
            return lost
        for d in alarms:
            if d not in stats.recovered:
                self.recover(d)
                stats.recovered[d] = 1
        lost, alarms = self._torque_guard()
        now = self.now()
        due = {d for d in lost if d not in alarms and now >= rearmed.get(d, -math.inf) + TORQUE_CHECK_PERIOD}
        if due:
            for d in due:
                rearmed[d] = now
            self._rearm({self.rig.servos[d].bus for d in due})
            lost, _ = self._torque_guard()
        return lost

    def _check_torque(self, stats: StreamStats, recover: bool) -> None:
        """Find servos that lost torque behind our back (brown-out, reboot); with ``recover``, hold them where
        they are, torque them on again and ramp every DoF in afresh from the present positions."""
        lost_buses = []
        for name, bus in self.buses.items():
            ids = self._ids(name)
            if not ids or self._guarded(name):
                continue                                  # checked before every frame (_guard_frame)
            try:
                torque = bus.sync_read("torque_enable", list(ids))
            except PuppetError:
                continue
            lost = [ids[sid] for sid, v in torque.values.items() if v == 0]
            for d in lost:
                stats.torque_lost[d] = stats.torque_lost.get(d, 0) + 1
            if lost:
                lost_buses.append(name)
        if recover and lost_buses:
            self._rearm(lost_buses)

    def _rearm(self, bus_names: Iterable[str]) -> None:
        """Re-arm the servos of ``bus_names`` that lost torque: every DoF restarts its ramp from the present
        positions (the last goals where a servo does not answer), the servos hold there, torque on."""
        present = {**self.safety.last_goals(), **self.read_positions(strict=False)}
        hold = self.safety.start(present)
        for name in bus_names:
            self._arm(name, self.buses[name], hold)

    def _frame_bus(self, name: str, bus: Bus, ticks: Mapping[str, int], read_back: bool,
                   withheld: set[str] | frozenset[str] = frozenset()):
        ids = self._ids(name)
        if not ids:
            return {}, {}, {}
        goals = {sid: ticks[dof] for sid, dof in ids.items() if dof not in withheld}
        if goals:
            bus.sync_write("goal_position", goals)
        if not read_back:
            return {}, {}, {}
        return self._read_bus(name, bus)

    def move_to(self, q: Mapping[str, float], duration: float = 1.0, rate: float | None = None,
                settle: float = 2.0) -> StreamStats:
        """Ramp smoothly (smoothstep) from the current goals to ``q`` DoF -> [rad or m] in ``duration`` [s]
        (lengthened when the velocity/acceleration limits need more), through the safety layer, then keep
        commanding ``q`` until the goals arrive (at most ``settle`` [s] more)."""
        for what, v in (("duration", duration), ("settle", settle)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError("<move_to>", what, f"must be a finite number of seconds >= 0, got {v!r}")
        self._require_started()
        q = self._servo_targets(q)
        check_finite(q)
        start = self.safety.last_goals()
        target = {d: self.limits[d].clamp(float(q.get(d, start[d]))) for d in start}
        T = ramp_duration(start, target, self.limits, minimum=float(duration))
        end_by = T + settle + (self.rig.safety.startup_duration if self.safety.ramping else 0.0)
        done = {"count": 0}

        def source(t: float):
            if t <= T:
                s = smoothstep(t / T) if T > 0 else 1.0
                return {d: start[d] + s * (target[d] - start[d]) for d in target}
            goals = self.safety.last_goals()
            arrived = all(abs(goals[d] - target[d]) < 1e-9 for d in target) and not self.safety.ramping
            done["count"] = done["count"] + 1 if arrived else 0
            if done["count"] >= 2 or t > end_by:
                return None
            return target

        return self.stream(source, rate or DEFAULT_RATE)

    def pose(self, name: str) -> dict[str, float]:
        """The named pose of the rig as DoF -> value [rad or m] for the servo-driven DoFs."""
        q = self.rig.pose(name)
        index = {n: i for i, n in enumerate(self.rig.skeleton.dof_names)}
        return {d: float(q[index[d]]) for d in self.rig.servos}

    # ------------------------------------------------------------------ torque, e-stop, faults
    def torque(self, on: bool, watchdog: bool = True) -> None:
        """Torque on/off for every servo. On: hold the present positions first (goal = present), then torque
        on; frames then ramp from there. ``watchdog=False`` leaves the Bus Watchdog off (for a torque-on that
        outlives this process, as ``puppet torque on``)."""
        if on:
            present = self.read_positions()
            hold = self.safety.start(present)
            self._each_bus(lambda name, bus: self._arm(name, bus, hold, watchdog))
            self._started = True
            self._limp = False
        else:
            self._limp = True
            self._each_bus(lambda name, bus: bus.torque(False, list(self._ids(name))))

    def estop(self, torque_off: bool = False) -> None:
        """Emergency stop: refuse every further frame and make the servos hold where they are now (goal =
        present position, clamped into limits), or go limp with ``torque_off``. ``release()`` undoes it."""
        self.safety.estop()

        def stop(name: str, bus: Bus) -> None:
            ids = self._ids(name)
            if not ids:
                return
            if torque_off:
                bus.torque(False, list(ids))
                return
            res = bus.sync_read("present_position", list(ids))
            hold = {sid: self.limits[ids[sid]].to_ticks(self.rig.servos[ids[sid]].mapping.to_joint_unwrapped(t))
                    for sid, t in res.values.items()}
            if hold:
                bus.sync_write("goal_position", hold)
        try:
            self._each_bus(stop)
        except PuppetError as exc:
            self.errors["estop"] = str(exc)

    def release(self) -> None:
        """Release the emergency stop; frames ramp again from the present positions."""
        present = self.read_positions()
        hold = self.safety.release(present)
        self._each_bus(lambda name, bus: self._arm(name, bus, hold))
        self._limp = False

    def hardware_errors(self) -> dict[str, str]:
        """DoF -> decoded hardware error for every servo reporting one (reads the error register)."""
        out = {}
        for dof, s in self.rig.servos.items():
            bus = self.buses[s.bus]
            if bus.has_register(s.id, "hardware_error_status"):
                try:
                    v = bus.read(s.id, "hardware_error_status")
                except BusError as exc:
                    out[dof] = str(exc)
                    continue
                if v:
                    out[dof] = describe_hardware_error(s.model.family, v)
        return out

    def recover(self, dof: str) -> None:
        """Clear the hardware error of ``dof``'s servo and restore it: Dynamixel 2.0 reboots (the only way to
        clear a latched Hardware Error Status); Dynamixel 1.0 and Feetech (no reboot instruction) get torque off
        and, on AX, Torque Limit back to Max Torque. Then Return Delay Time, profile velocity, watchdog and
        torque on, holding where it is; the rig ramps from there. (Mode and limits live in EEPROM and survive.)"""
        s = self._servo(dof)
        bus = self.buses[s.bus]
        if bus.protocol == 2:
            bus.reboot(s.id)
            wall_deadline, deadline = time.monotonic() + 3.0, self.now() + 3.0
            while bus.ping(s.id) is None:
                if time.monotonic() > wall_deadline or self.now() > deadline:
                    raise BusTimeoutError(f"bus {s.bus!r}: servo {s.id} (DoF {dof}) did not come back after "
                                          f"reboot")
                if self.virtual:
                    self.sleep_until(self.now() + 0.05)
                else:
                    time.sleep(0.05)
        else:
            bus.write(s.id, "torque_enable", 0)
            if bus.has_register(s.id, "torque_limit") and bus.has_register(s.id, "max_torque"):
                bus.write(s.id, "torque_limit", bus.read(s.id, "max_torque"))
        self._check_bus(s.bus, bus)
        present = self.read_positions()
        hold = self.safety.start(present)
        self._arm(s.bus, bus, hold)

    def status(self) -> dict[str, dict[str, Any]]:
        """Per DoF: position [rad or m], load [register units, signed], temperature [degC], voltage [V],
        error (decoded hardware error or the failure) — one Bulk Read per bus where the models have it."""
        regs = ("present_position", "present_load", "present_temperature", "present_input_voltage",
                "hardware_error_status")

        def one(name: str, bus: Bus) -> dict[str, dict[str, Any]]:
            items = [(s.id, r) for s in self._by_bus[name] for r in regs if bus.has_register(s.id, r)]
            try:
                values = bus.bulk_read(items)
            except BusError as exc:
                return {s.dof: {"error": str(exc)} for s in self._by_bus[name]}
            out = {}
            for s in self._by_bus[name]:
                v = {r: values.get((s.id, r)) for r in regs}
                if v["present_position"] is None:
                    out[s.dof] = {"error": "no reply"}
                    continue
                hw = v["hardware_error_status"] or bus.alarms.get(s.id, 0)
                out[s.dof] = {
                    "position": s.mapping.to_joint_unwrapped(v["present_position"]),
                    "ticks": v["present_position"],
                    "load": v["present_load"],
                    "temperature": v["present_temperature"],
                    "voltage": None if v["present_input_voltage"] is None else v["present_input_voltage"] / 10.0,
                    "error": describe_hardware_error(s.model.family, hw) if hw else "",
                }
            return out

        merged: dict[str, dict[str, Any]] = {}
        for part in self._each_bus(one).values():
            merged.update(part)
        return merged

    # ------------------------------------------------------------------ exit
    def close(self, exc: BaseException | None = None, run_exit: bool = True) -> None:
        """The exit sequence (idempotent): ramp to ``rig.safety.exit_pose`` if set (skipped after an
        emergency stop), disarm the watchdog, then torque off or hold as ``rig.safety.exit_torque`` says;
        close the ports and simulators. ``run_exit=False`` only closes (servos keep their state: used by
        ``puppet torque`` and tools that never started the rig)."""
        if self._closed:
            return
        self._stop.set()
        if self._keepalive is not None:
            self._keepalive.join(timeout=2.0)
        try:
            if self._started and run_exit:
                if self.rig.safety.exit_pose and not self.safety.engaged and not self._limp:
                    try:
                        self.move_to(self.pose(self.rig.safety.exit_pose), 0.0, settle=1.0)
                    except (PuppetError, KeyboardInterrupt) as err:
                        self.errors["exit ramp"] = str(err) or type(err).__name__
                self._closed = True
                self._each_bus(self._disarm)
        finally:
            self._closed = True
            if self._pool is not None:        # let every bus finish its exit sequence before closing
                self._pool.shutdown(wait=True)
            for bus in self.buses.values():
                bus.close()
            for sim in (self.simulator or {}).values():
                sim.close()

    def _disarm(self, name: str, bus: Bus) -> None:
        """The end of the exit sequence on one bus: Bus Watchdog off, then torque off unless the rig says
        hold; a servo that fails is recorded in ``errors`` and the others still get it. A Ctrl-C meanwhile
        does not cut it short: the servo is tried once more, the rest still get it, then it is re-raised."""
        interrupted: KeyboardInterrupt | None = None
        for s in self._by_bus[name]:
            for _attempt in range(2):
                try:
                    if s.model.bus_watchdog and self.rig.safety.watchdog > 0:
                        bus.write(s.id, "bus_watchdog", 0)
                    if self.rig.safety.exit_torque == "off":
                        bus.write(s.id, "torque_enable", 0)
                    break
                except PuppetError as err:
                    self.errors[f"exit {s.dof}"] = str(err)
                    break
                except KeyboardInterrupt as err:
                    interrupted = err
                    self.errors[f"exit {s.dof}"] = "interrupted (Ctrl-C)"
        if interrupted is not None:
            raise interrupted

    def _each_bus_best_effort(self, fn: Callable[[str, Bus], Any]) -> None:
        """``_each_bus`` that records failures in ``errors`` instead of raising (clean-up paths)."""
        for name, bus in self.buses.items():
            try:
                fn(name, bus)
            except Exception as err:  # noqa: BLE001 - clean-up must reach every bus
                self.errors[f"clean-up {name}"] = str(err) or type(err).__name__

    @property
    def closed(self) -> bool:
        """Whether the exit sequence has run."""
        return self._closed

    def __enter__(self) -> "LiveRig":
        try:
            self._require_started()
        except BaseException:
            self.close(run_exit=False)   # __exit__ will not run: release the ports and simulators here
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(exc)


#: ``connect(rig, port=RIG_PORTS)`` (CLI ``--port rig``) uses the ports written in the rig file
RIG_PORTS = "rig"


def connect(rig: "Rig", port: str | Mapping[str, str] | None = None, *, timing: str = "instant",
            virtual_time: bool = False, log: str | None = None, start: bool = False) -> LiveRig:
    """Connect to a rig's buses and return a ``LiveRig`` (a context manager).

    Args:
        rig: a loaded ``Rig``.
        port: ``None`` -> the in-process simulator with the rig's servos on every bus (the embedded default:
            nothing touches hardware unless asked); ``"rig"`` -> each bus's ``port`` from the rig file (the
            simulator for a bus that has none); a device path or pyserial URL (one-bus rig); or a mapping bus
            name -> port (buses not in it: the simulator).
        timing: simulator timing, ``instant`` or ``realistic`` (simulator only).
        virtual_time: simulator only: the simulators run on a virtual clock the runtime advances
            (``sleep_until`` returns at once), so scripts run faster than real time. Needs ``instant`` timing.
        log: simulator traffic log (JSON lines) path.
        start: run the start-up sequence now (otherwise on ``with`` or on the first frame).

    Raises ``BusInitError`` (port, servo missing, wrong model), ``ConfigError`` (bad arguments).
    """
    if isinstance(port, Mapping):
        for b in port:
            if b not in rig.buses:
                raise UnknownNameError("bus", b, rig.buses)
        ports = {b: port.get(b) for b in rig.buses}
    elif port == RIG_PORTS:
        ports = {b: spec.port for b, spec in rig.buses.items()}
    elif port is not None:
        if len(rig.buses) != 1:
            raise ConfigError(str(rig.path), "buses", f"the rig has {len(rig.buses)} buses: give a mapping "
                              "bus name -> port", list(rig.buses))
        ports = {next(iter(rig.buses)): str(port)}
    else:
        ports = {b: None for b in rig.buses}
    sim_names = [b for b, p in ports.items() if p is None]
    if virtual_time and (len(sim_names) != len(ports)):
        raise ConfigError("<connect>", "virtual_time", "virtual time needs every bus on the simulator")
    if virtual_time and timing != "instant":
        raise ConfigError("<connect>", "virtual_time", f"virtual time needs timing 'instant', got {timing!r}",
                          ["instant"])
    clock = None
    if virtual_time:
        from puppet.simulator import VirtualClock
        clock = VirtualClock()
    simulator = None
    diagnostics: list[str] = []
    buses: dict[str, Bus] = {}
    try:
        if sim_names:
            from puppet.simulator import start_buses
            simulator = start_buses(rig, sim_names, timing=timing, log=log, clock=clock)
            for b in sim_names:
                ports[b] = simulator[b].url
        for b, spec in rig.buses.items():
            p = ports[b]
            warning = latency_warning(p)
            if warning:
                diagnostics.append(warning)
                warnings.warn(warning, stacklevel=2)
            models = {s.id: s.model for s in rig.servos_on(b)}
            buses[b] = open_bus(spec.driver, spec.protocol, p, spec.baud, models, timeout=spec.timeout,
                                retries=spec.retries, name=b)
    except BaseException:
        for bus in buses.values():
            bus.close()
        for sim in (simulator or {}).values():
            sim.close()
        raise
    live = LiveRig(rig, buses, simulator, clock=clock, virtual=virtual_time, diagnostics=diagnostics)
    if start:
        try:
            live.start()
        except BaseException:
            live.close()
            raise
    return live
