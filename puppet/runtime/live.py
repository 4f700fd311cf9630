"""The live rig: ``LiveRig`` commands frames through the safety layer, reads back, streams at a rate, and
runs the start-up and exit sequences. Several buses run in parallel (one thread each).

Every goal position any path sends leaves through one method, ``LiveRig._send_goals``: it never sends to a
servo that is absent from the bus or not yet re-armed after returning, and it is the only caller of the
bus's goal write in the runtime.

Units: joint values [rad or m], time [s] on the runtime's clock (``now()``: wall time since connect, or the
simulator's virtual time).
"""
from __future__ import annotations

import functools
import logging
import math
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from puppet.bus import Bus, ReadResult
from puppet.bus.wire import bus_frame_time, sync_read_bytes, unicast_read_bytes
from puppet.errors import BusError, BusTimeoutError, ConfigError, PuppetError, SafetyError, UnknownNameError
from puppet.runtime.bringup import check_servo, raise_mismatches
from puppet.runtime.presence import PROBE_INTERVAL, Presence
from puppet.runtime.reports import CommandReport, SessionFaults, StreamStats, _count
from puppet.safety import SafetyLayer, check_finite, limits_from_rig, make_limit, ramp_duration, smoothstep
from puppet.servos.tables import describe_hardware_error, describe_status_error

if TYPE_CHECKING:
    from puppet.rig.model import Rig, ServoSpec

log = logging.getLogger("puppet.runtime")

#: default frame rate [Hz] of move_to and exit ramps (bounded by what the buses can carry)
DEFAULT_RATE = 100.0
#: how often a stream checks torque and the Bus Watchdog of every servo [s]
TORQUE_CHECK_PERIOD = 1.0
#: what a tripped Bus Watchdog reads (-1 as an unsigned byte)
WATCHDOG_TRIPPED = (255, -1)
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


def goal_write_enables_torque(model: Any) -> bool:
    """Whether a Goal Position write switches the servo's torque on (model data: Dynamixel 1.0, Feetech)."""
    return bool(model.goal_enables_torque)


@dataclass
class BusRead:
    """One bus's part of a position read: DoF -> value [rad or m], DoF -> why missing, DoF -> alarm text."""

    positions: dict[str, float] = field(default_factory=dict)
    missing: dict[str, str] = field(default_factory=dict)
    alarms: dict[str, str] = field(default_factory=dict)


class LiveRig:
    """A connected rig (make one with ``connect``). Use it as a context manager: entering runs the start-up
    sequence (unless already started), leaving — normally, on Ctrl-C, SIGTERM or an exception — the exit
    sequence. ``close`` is thread-safe: whoever calls it, one exit sequence runs."""

    def __init__(self, rig: "Rig", buses: dict[str, Bus], simulator: dict[str, Any] | None = None,
                 clock: Callable[[], float] | None = None, virtual: bool = False,
                 diagnostics: list[str] | None = None, accept_servo_state: bool = False) -> None:
        self.rig = rig
        self.buses = buses
        self.simulator = simulator
        self.virtual = virtual
        self.accept_servo_state = accept_servo_state
        self.diagnostics: list[str] = list(diagnostics or [])
        self.limits = limits_from_rig(rig)
        self.safety = SafetyLayer(self.limits, rig.safety.startup_duration)
        self.faults = SessionFaults()
        self.errors: dict[str, str] = {}
        self.last_positions: dict[str, float] = {}
        self._clock = clock or time.monotonic
        self._t0 = self._clock() if not virtual else 0.0
        self._by_bus = {b: list(rig.servos_on(b)) for b in rig.buses}
        self._id_dof = {b: {s.id: s.dof for s in servos} for b, servos in self._by_bus.items()}
        self._tick_range = {b: {s.id: s.model.position for s in servos} for b, servos in self._by_bus.items()}
        self._dof_names = list(rig.skeleton.dof_names)
        self._followers = rig.followers        # servo-driven mimic DoF -> (leader, multiplier, offset)
        self._pool = ThreadPoolExecutor(max_workers=len(buses)) if len(buses) > 1 else None
        self._presence = {b: Presence() for b in rig.buses}
        self._torque_by_goal: set[tuple[str, int]] = set()
        self._closed = False
        self._started = False
        self._limp = False          # torque(False) after start: frames refused until torque(True)
        self._last_traffic = self.now()
        self._keepalive: threading.Thread | None = None
        self._stop = threading.Event()
        self._close_lock = threading.Lock()
        self._frame_lock = threading.RLock()
        self._closing_thread: int | None = None
        self._rejoin_after: dict[tuple[str, int], float] = {}   # a returning servo left limp: next look [s]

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

    def _each_bus_best_effort(self, fn: Callable[[str, Bus], Any]) -> None:
        """``_each_bus`` that records failures in ``errors`` instead of raising (clean-up paths)."""
        for name, bus in self.buses.items():
            try:
                fn(name, bus)
            except Exception as err:  # noqa: BLE001 - clean-up must reach every bus
                self.errors[f"clean-up {name}"] = str(err) or type(err).__name__

    # ------------------------------------------------------------------ the one goal writer
    def _send_goals(self, name: str, bus: Bus, goals: Mapping[int, int], rearming: Iterable[int] = ()) -> float:
        """Write goal ticks (servo ID -> tick) on bus ``name`` in one Sync Write: the only goal write of the
        runtime. Servos that are absent, or back but not yet re-armed (unless listed in ``rearming``), get
        nothing. Every tick must lie in the servo's position range. Returns the time [s] after the write."""
        presence = self._presence[name]
        skip = presence.withheld() - set(rearming)
        out = {sid: int(v) for sid, v in goals.items() if sid not in skip}
        ranges = self._tick_range[name]
        for sid, v in out.items():
            lo, hi = ranges[sid]
            if not lo <= v <= hi:          # unreachable through the safety layer: a bug, never sent
                raise SafetyError(f"bus {name!r} servo {sid}: goal tick {v} outside the servo's range {lo}..{hi}")
        if out:
            bus.sync_write("goal_position", out)
        return self.now()

    # ------------------------------------------------------------------ start-up
    def start(self) -> None:
        """The start-up sequence: check every servo answers with the configured model, is in position
        control and holds the stored state the rig expects (offset, direction bit, position limits: a
        mismatch raises ``ServoStateError`` unless ``accept_servo_state``); set Return Delay Time 0 where
        possible; read present positions; hold there (a joint outside its limits too: it is ramped in, or
        refused when ``safety.outside_limits_at_start`` is ``refuse``); set profile velocities, torque on,
        arm the Bus Watchdog. Frames then ramp from the present positions (see ``SafetyLayer``)."""
        if self._started:
            return
        checks = self._each_bus(lambda name, bus: [(s, check_servo(name, bus, s, self.limits[s.dof]))
                                                   for s in self._by_bus[name]])
        mismatches: list[str] = []
        for name, results in checks.items():
            for s, c in results:
                self.diagnostics.extend(c.diagnostics)
                mismatches.extend(c.mismatches)
                if c.torque_by_goal:
                    self._torque_by_goal.add((name, s.id))
                if c.mismatches and self.accept_servo_state:
                    self._adopt(s, c.servo_range)
        if mismatches and self.accept_servo_state:
            self.diagnostics.extend(f"adopted (--accept-servo-state): {m}" for m in mismatches)
        elif mismatches:
            raise_mismatches(mismatches, str(self.rig.path))
        present = self.read_positions()
        self._check_outside(present)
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

    def _adopt(self, s: "ServoSpec", servo_range: tuple[int, int] | None) -> None:
        """Adopt a servo's own position limits [ticks] where they are narrower than the rig's."""
        if servo_range is None:
            return
        lim = self.limits[s.dof]
        lo_t, hi_t = max(servo_range[0], lim.tick_lo), min(servo_range[1], lim.tick_hi)
        if (lo_t, hi_t) == (lim.tick_lo, lim.tick_hi) or lo_t > hi_t:
            return
        qa, qb = s.mapping.to_joint(lo_t), s.mapping.to_joint(hi_t)
        self.limits[s.dof] = make_limit(s.dof, s.mapping, min(qa, qb), max(qa, qb), lim.max_velocity,
                                        lim.max_acceleration)
        self.safety.limits[s.dof] = self.limits[s.dof]

    def _check_outside(self, present: Mapping[str, float]) -> None:
        """Joints resting outside their limits (by more than 2 ticks: a joint at its limit may read one
        tick beyond it): refuse (rig says so) or note the ramp-in."""
        def out(d: str, q: float) -> bool:
            lim = self.limits[d]
            tol = 2.0 / abs(lim.mapping.scale)
            return not lim.lower - tol <= q <= lim.upper + tol
        outside = {d: q for d, q in present.items() if d in self.limits and out(d, q)}
        if not outside:
            return
        parts = []
        for d, q in sorted(outside.items()):
            lim, k, u = self.limits[d], *self._unit(d)
            parts.append(f"{d} at {k * q:.1f} {u} (limits {k * lim.lower:.1f}..{k * lim.upper:.1f} {u})")
        if self.rig.safety.outside_limits_at_start == "refuse":
            raise SafetyError("joints rest outside their limits: " + "; ".join(parts) + " — move them inside "
                              "by hand (torque is off), or set safety.outside_limits_at_start: ramp")
        self.diagnostics.append("outside their limits at start-up, brought in at the slew limits: "
                                + "; ".join(parts))

    def _unit(self, dof: str) -> tuple[float, str]:
        kind = self.rig.dof(dof).kind
        return (180.0 / math.pi, "deg") if kind == "rotation" else (1.0, "m")

    def _arm(self, name: str, bus: Bus, hold: Mapping[str, int], watchdog: bool = True,
             only: Iterable[int] | None = None) -> None:
        """Arm servos of bus ``name`` (``only`` these IDs, default all): clear a tripped Bus Watchdog (goals are
        ignored while it is tripped), set the servo-side speed cap, hold at ``hold`` (DoF -> tick), torque on,
        arm the Bus Watchdog."""
        ids = self._ids(name)
        servos = [s for s in self._by_bus[name] if only is None or s.id in set(only)]
        if not servos:
            return
        w = self.rig.safety.watchdog if watchdog else 0.0
        for s in servos:
            if s.model.bus_watchdog:
                bus.write(s.id, "bus_watchdog", 0)        # clears a tripped (-1) watchdog
            vmax = self.limits[s.dof].max_velocity
            if math.isfinite(vmax) and bus.has_register(s.id, "profile_velocity"):
                # the servo's own speed cap, a second line behind the slew limit (must not exceed the
                # servo's Velocity Limit, or the write is refused); before the hold goal, which on AX and
                # Feetech already switches torque on
                units = min(s.mapping.velocity_to_units(vmax), bus.register(s.id, "profile_velocity").limits[1])
                if bus.has_register(s.id, "velocity_limit"):
                    cap = bus.read(s.id, "velocity_limit")
                    if cap > 0:
                        units = min(units, cap)
                bus.write(s.id, "profile_velocity", units)
        sids = [s.id for s in servos]
        self._send_goals(name, bus, {sid: hold[ids[sid]] for sid in sids}, rearming=sids)
        bus.torque(True, sids)
        for s in servos:
            if w > 0 and s.model.bus_watchdog and s.model.watchdog_unit:
                bus.write(s.id, "bus_watchdog", min(max(round(w / s.model.watchdog_unit), 1), 127))
        for sid in sids:
            self._presence[name].rejoined(sid)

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
                ask = [sid for sid in self._ids(b) if sid not in self._presence[b].absent]
                if ask:
                    self.buses[b].sync_read("present_position", ask)
            self._last_traffic = self.now()
        except PuppetError:
            pass

    # ------------------------------------------------------------------ reading
    def _read_bus(self, name: str, bus: Bus, strict: bool = False) -> BusRead:
        """Read present positions on one bus. Absent servos are probed on the next frames, then less often
        (``Presence``); ``strict`` asks every servo, and a servo missing from the group read is asked once more
        on its own (with the bus's retries) before it counts as missing."""
        out = BusRead()
        ids = self._ids(name)
        if not ids:
            return out
        presence = self._presence[name]
        now = self.now()
        ask = list(ids) if strict else presence.to_ask(ids, now)
        res = bus.sync_read("present_position", ask) if ask else ReadResult()
        if strict and res.missing:
            for sid in list(res.missing):
                try:
                    res.values[sid] = bus.read(sid, "present_position")
                    del res.missing[sid]
                except BusError as exc:
                    res.missing[sid] = str(exc)
        for sid, ticks in res.values.items():
            dof = ids[sid]
            out.positions[dof] = self.rig.servos[dof].mapping.to_joint_unwrapped(ticks)
            presence.answered(sid)          # an absent servo that answers is now returning (``_rejoin``)
        for sid, why in res.missing.items():
            out.missing[ids[sid]] = why
            self._missed(name, sid, now)
        for sid, a in presence.absent.items():
            if ids[sid] not in out.missing:
                out.missing[ids[sid]] = f"not answering since t={a.since:.2f} s (probed again, at least every " \
                                        f"{PROBE_INTERVAL:g} s)"
        out.alarms = {ids[sid]: describe_status_error(bus.protocol, e) for sid, e in res.alarms.items()}
        self.faults.alarms.update(out.alarms)
        return out

    def read_positions(self, strict: bool = True) -> dict[str, float]:
        """Present positions, DoF -> [rad or m]. With ``strict`` (default) every servo is asked, each one
        missing from the group read once more on its own, and a servo still silent raises ``BusTimeoutError``
        naming the DoFs (the others' values are on ``.partial``). Non-strict reads leave absent servos out
        (probed again on the next reads)."""
        results = self._each_bus(lambda name, bus: self._read_bus(name, bus, strict))
        self._last_traffic = self.now()
        pos: dict[str, float] = {}
        missing: dict[str, str] = {}
        for r in results.values():
            pos.update(r.positions)
            missing.update(r.missing)
        self.last_positions.update(pos)
        if missing and strict:
            err = BusTimeoutError("no position from " + "; ".join(f"{d}: {w}" for d, w in sorted(missing.items())))
            err.partial = pos  # type: ignore[attr-defined]
            raise err
        if self._started:
            self._service_returning()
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

    def _servo(self, dof: str) -> "ServoSpec":
        if dof not in self.rig.servos:
            raise UnknownNameError("servo-driven DoF", dof, self.rig.servos)
        return self.rig.servos[dof]

    # ------------------------------------------------------------------ dropouts and returns
    def _missed(self, name: str, sid: int, now: float) -> None:
        """Servo ``sid`` of bus ``name`` did not answer a read: it is absent (no goal) until it answers again;
        the first miss counts it as lost and says so."""
        if self._presence[name].missed(sid, now):
            dof = self._ids(name)[sid]
            _count(self.faults.lost, dof)
            log.warning("servo %s (bus %s, ID %d) stopped answering: no goal goes to it until it is back",
                        dof, name, sid)

    def _service_returning(self) -> None:
        """Re-arm every servo that has come back on the bus (see ``_rejoin``)."""
        if self._limp or self.safety.engaged or self._closed:
            return                      # they stay withheld; torque(True) / release() re-arm everyone
        now = self.now()
        for name, bus in self.buses.items():
            for sid in sorted(self._presence[name].returning):
                if now >= self._rejoin_after.get((name, sid), -math.inf):
                    self._rejoin(name, bus, sid)

    def _rejoin(self, name: str, bus: Bus, sid: int) -> None:
        """A servo that answers again after a dropout: read where it is and what state it is in (a latched
        hardware error leaves it limp, reported; a tripped Bus Watchdog is cleared), hold it there, torque
        on, and let its DoF ramp to the live target within the rate limits (``SafetyLayer.rejoin``)."""
        dof = self._ids(name)[sid]
        s = self.rig.servos[dof]
        try:
            if bus.has_register(sid, "hardware_error_status"):
                hw = bus.read(sid, "hardware_error_status")
                if hw:
                    why = describe_hardware_error(s.model.family, hw)
                    self.faults.alarms[dof] = why
                    self.faults.not_rearmed[dof] = f"came back with a hardware error: {why}"
                    # stays withheld (returning), reported; looked at again after a probe interval
                    self._rejoin_after[(name, sid)] = self.now() + PROBE_INTERVAL
                    return
            if s.model.bus_watchdog and bus.read(sid, "bus_watchdog") in WATCHDOG_TRIPPED:
                _count(self.faults.watchdog, dof)
            ticks = bus.read(sid, "present_position")
        except BusError:
            self._missed(name, sid, self.now())
            return
        q = s.mapping.to_joint_unwrapped(ticks)
        hold = self.safety.rejoin(dof, q)
        try:
            self._arm(name, bus, {dof: hold}, only=[sid])
        except BusError:
            self._missed(name, sid, self.now())
            return
        self.faults.not_rearmed.pop(dof, None)
        _count(self.faults.rejoined, dof)
        log.warning("servo %s (bus %s, ID %d) is back: re-armed where it is, ramping to the live target",
                    dof, name, sid)

    def _check_watchdogs(self) -> None:
        """Find servos whose Bus Watchdog tripped (the host stalled, or their line dropped without a missed
        read): they ignore every goal until it is cleared. Clear it and re-arm them as returning servos."""
        for name in self._watchdog_buses():
            bus, ids, presence = self.buses[name], self._ids(name), self._presence[name]
            ask = [sid for sid in ids if sid not in presence.withheld()
                   and self.rig.servos[ids[sid]].model.bus_watchdog]
            if not ask:
                continue
            try:
                res = bus.sync_read("bus_watchdog", ask)
            except PuppetError:
                continue
            for sid, v in res.values.items():
                if v in WATCHDOG_TRIPPED:
                    presence.returning.add(sid)
        self._service_returning()

    # ------------------------------------------------------------------ commanding
    def _require_started(self) -> None:
        if self._closed:
            raise SafetyError("the live rig is closed")
        if self._closing_thread is not None and self._closing_thread != threading.get_ident():
            raise SafetyError("the live rig is closing (its exit sequence is running in another thread)")
        if not self._started:
            self.start()
        elif self._limp:
            # the puppet may have been moved by hand: the safety layer's goals are stale, and on AX and
            # Feetech a goal write would switch torque back on and snap the servo back to them
            raise SafetyError("torque is off (torque(False)): call torque(True) first, which ramps from the "
                              "present positions")

    def _servo_targets(self, q: Mapping[str, float]) -> dict[str, float]:
        """The servo targets of ``q`` (independent DoF -> [rad or m]): a DoF with a servo takes its value, a
        mimic (follower) DoF with a servo ``multiplier * leader + offset`` from its leader's target clamped
        into the leader's limits (the safety layer then holds the follower in its own envelope); DoFs that move
        no servo are dropped. A follower named in ``q`` raises ``SafetyError`` (it is driven through its
        leader); names that are not DoFs of the rig raise ``UnknownNameError``."""
        out = {}
        for d, v in q.items():
            if d in self._followers:
                raise SafetyError(f"DoF {d!r} follows {self._followers[d][0]!r} (URDF mimic): command "
                                  f"{self._followers[d][0]!r}; its servo gets multiplier x leader + offset")
            if d in self.limits:
                out[d] = v
            elif d not in self._dof_names:
                raise UnknownNameError("DoF", d, self._dof_names)
        for d, (leader, mult, off) in self._followers.items():
            if leader in q:             # the leader's target within its own limits, then the mimic relation
                check_finite({leader: q[leader]})
                out[d] = mult * self._clamp_driven(leader, float(q[leader])) + off
        return out

    def command(self, q: Mapping[str, float]) -> CommandReport:
        """Send one frame: ``q`` DoF -> target [rad or m] (DoFs left out keep their goal; DoFs without a servo
        are ignored), through the safety layer, one Sync Write per bus (buses in parallel). Returns what was
        actually sent (``torque_lost``: DoFs whose goal was withheld)."""
        with self._frame_lock:
            self._require_started()
            targets = self._servo_targets(q)
            self._service_returning()
            lost, _ = self._torque_guard()
            t = self.now()
            frame = self.safety.step(targets, t)
            withheld = lost | self._withheld_dofs()
            sent = self._each_bus(lambda name, bus: self._send_goals(
                name, bus, {sid: frame.ticks[dof] for sid, dof in self._ids(name).items() if dof not in lost}))
            self.safety.sent(max(sent.values(), default=self.now()))
            self._last_traffic = self.now()
            return CommandReport(t, frame.goals, frame.ticks, frame.clamped, frame.slew_limited, withheld)

    def _withheld_dofs(self) -> set[str]:
        return {self._ids(name)[sid] for name, p in self._presence.items() for sid in p.withheld()}

    def _torque_guard(self) -> tuple[set[str], dict[str, str]]:
        """(DoFs whose goal is withheld this frame, alarms): see ``_torque_check``."""
        off, unanswered, alarms = self._torque_check()
        return off | unanswered, alarms

    def _torque_check(self) -> tuple[set[str], set[str], dict[str, str]]:
        """Before goals go out on a bus where a goal write switches torque on (model data, or the Dynamixel
        Drive Mode bit found at start-up): the DoFs whose servo has torque off (one Sync Read of Torque
        Enable), and the hardware alarms that read carried. Their goals are withheld, so a servo that browned
        out or unloaded stays limp instead of snapping to the goal (``stream(recover=True)`` re-arms it); a
        servo that does not answer that read is withheld too and marked absent."""
        def one(name: str, bus: Bus) -> tuple[set[str], set[str], dict[str, str]]:
            ids = self._ids(name)
            if not ids or not self._guarded(name):
                return set(), set(), {}
            withheld = self._presence[name].withheld()
            ask = [sid for sid in ids if sid not in withheld]
            if not ask:
                return set(), set(), {}
            try:
                res = bus.sync_read("torque_enable", ask)
            except PuppetError:
                return set(), {ids[sid] for sid in ask}, {}   # unknown torque state: no goal this frame
            off = {ids[sid] for sid, v in res.values.items() if v == 0}
            # a servo that did not answer may be booting: its torque state is unknown, so it gets no goal
            # (on these models the goal write would switch torque on); it is marked absent like a missed read
            now = self.now()
            for sid in res.missing:
                self._missed(name, sid, now)
            unanswered = {ids[sid] for sid in res.missing}
            alarms = {ids[sid]: describe_status_error(bus.protocol, e) for sid, e in res.alarms.items()}
            return off, unanswered, alarms

        off: set[str] = set()
        unanswered: set[str] = set()
        alarms: dict[str, str] = {}
        if not any(self._guarded(name) for name in self.buses):
            return off, unanswered, alarms       # Dynamixel 2.0 only: no read, no thread hand-off
        for o, u, al in self._each_bus(one).values():
            off |= o
            unanswered |= u
            alarms.update(al)
        self.faults.alarms.update(alarms)
        return off, unanswered, alarms

    def _guarded(self, name: str) -> bool:
        """Whether bus ``name`` has a servo whose torque a goal write switches on (the torque guard runs)."""
        return any(goal_write_enables_torque(s.model) or (name, s.id) in self._torque_by_goal
                   for s in self._by_bus[name])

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
        due is a deadline miss; the next frame then starts at once (no burst to catch up).

        A servo that stops answering gets no goal until it answers again; then it is re-armed from where it
        is and ramps back to the live target (``StreamStats.lost`` / ``rejoined``). Torque and the Bus
        Watchdog are checked every ``TORQUE_CHECK_PERIOD`` seconds (a tripped watchdog is cleared and the
        servo re-armed the same way). With ``recover``, a servo whose status reports a hardware alarm is
        rebooted and restored (``recover``) and servos that lost torque are re-armed. Returns the stats."""
        self._require_started()
        if not rate > 0:
            raise SafetyError(f"stream rate must be > 0, got {rate}")
        stats = StreamStats(requested_rate=float(rate), rate_limit=self.rate_limit(read_back))
        rate = min(float(rate), stats.rate_limit)
        period = 1.0 / rate
        t_start = sched0 = self.now()
        next_torque_check = t_start + TORQUE_CHECK_PERIOD
        rearmed: dict[str, float] = {}     # DoF -> when the torque guard last re-armed it
        rejoined0, lost0 = dict(self.faults.rejoined), dict(self.faults.lost)
        k = 0
        while True:
            due = sched0 + k * period
            if self.now() < due:
                self.sleep_until(due)
            q = source(self.now() - t_start)
            if q is None:
                break
            with self._frame_lock:
                self._require_started()
                q = self._servo_targets(q)
                self._service_returning()
                withheld = self._guard_frame(stats, recover, rearmed)
                t = self.now()                 # the frame's time: just before its goals go out
                frame = self.safety.step(q, t)
                results = self._each_bus(functools.partial(self._frame_bus, ticks=frame.ticks,
                                                            read_back=read_back, withheld=withheld))
                self.safety.sent(max((r[0] for r in results.values()), default=self.now()))
            self._last_traffic = self.now()
            positions: dict[str, float] = {}
            alarmed: list[str] = []
            for _, r in results.values():
                positions.update(r.positions)
                for d in r.missing:
                    _count(stats.servo_errors, d)
                stats.alarms.update(r.alarms)
                alarmed.extend(r.alarms)
            for d in frame.clamped:
                _count(stats.clamped, d)
            for d in frame.slew_limited:
                _count(stats.slew_limited, d)
            for d, v in q.items():          # q holds servo-driven DoFs only (_servo_targets)
                stats.max_lag = max(stats.max_lag, abs(self.limits[d].clamp(v) - frame.goals[d]))
            self.last_positions.update(positions)
            stats.frames += 1
            if on_frame is not None:
                on_frame(CommandReport(t, frame.goals, frame.ticks, frame.clamped, frame.slew_limited,
                                       set(withheld) | self._withheld_dofs()), positions)
            if recover and alarmed:
                for d in alarmed:
                    if d not in stats.recovered:      # once per DoF: a lasting condition is only reported
                        self.recover(d)
                        stats.recovered[d] = 1
            if self.now() >= next_torque_check:
                next_torque_check = self.now() + TORQUE_CHECK_PERIOD
                self._check_torque(stats, recover)
                self._check_watchdogs()
            k += 1
            if self.now() > sched0 + k * period:
                # finished after the next frame was due: count it and start the next frame at once
                # (rebase the schedule) instead of bursting to catch up
                stats.deadline_misses += 1
                sched0 = self.now() - k * period
        stats.rejoined = {d: n - rejoined0.get(d, 0) for d, n in self.faults.rejoined.items()
                          if n > rejoined0.get(d, 0)}
        stats.lost = {d: n - lost0.get(d, 0) for d, n in self.faults.lost.items() if n > lost0.get(d, 0)}
        stats.positions = dict(self.last_positions)
        stats.duration = self.now() - t_start
        stats.rate = stats.frames / stats.duration if stats.duration > 0 else 0.0
        return stats

    def _frame_bus(self, name: str, bus: Bus, ticks: Mapping[str, int], read_back: bool,
                   withheld: set[str] | frozenset[str] = frozenset()) -> tuple[float, BusRead]:
        ids = self._ids(name)
        if not ids:
            return self.now(), BusRead()
        goals = {sid: ticks[dof] for sid, dof in ids.items() if dof not in withheld}
        if not read_back:
            return self._send_goals(name, bus, goals), BusRead()
        # the goals leave in one write with the position read (``Bus.batched``); ``sent`` is when the write
        # that carried the goals returned (the slew cap counts from there), not when they were handed to the
        # bus; on the in-process simulator that write carries the goals alone (``SdkBus.batched``)
        stamp: list[float] = []
        with bus.batched(lambda: stamp.append(self.now())):
            sent = self._send_goals(name, bus, goals)
            read = self._read_bus(name, bus)
        return (stamp[0] if stamp else sent), read

    def _guard_frame(self, stats: StreamStats, recover: bool, rearmed: dict[str, float]) -> set[str]:
        """The torque guard of one stream frame (see ``_torque_guard``): count what it found; with
        ``recover``, recover alarmed servos (once per DoF) and re-arm the others that lost torque (hold where
        they are, torque on, every DoF ramps in afresh) — at most once per ``TORQUE_CHECK_PERIOD`` per DoF,
        and never one whose alarm persists after its recovery (it stays limp, reported). Returns the DoFs
        whose goals are withheld."""
        if self.safety.engaged:
            return set()                 # the frame is refused (EmergencyStop): never re-arm in an e-stop
        lost, unanswered, alarms = self._torque_check()
        stats.alarms.update(alarms)
        for d in lost:
            _count(stats.torque_lost, d)
            _count(self.faults.torque_lost, d)
        if not recover or not (lost or alarms):
            return lost | unanswered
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
            ask = [sid for sid in ids if sid not in self._presence[name].withheld()]
            if not ask:
                continue
            try:
                torque = bus.sync_read("torque_enable", ask)
            except PuppetError:
                continue
            lost = [ids[sid] for sid, v in torque.values.items() if v == 0]
            for d in lost:
                _count(stats.torque_lost, d)
                _count(self.faults.torque_lost, d)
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
            absent = set(self._presence[name].absent)
            self._arm(name, self.buses[name], hold, only=[sid for sid in self._ids(name) if sid not in absent])

    def move_to(self, q: Mapping[str, float], duration: float = 1.0, rate: float | None = None,
                settle: float = 2.0) -> StreamStats:
        """Ramp smoothly (smoothstep) from the current goals to ``q`` DoF -> [rad or m] in ``duration`` [s]
        (lengthened when the velocity/acceleration limits need more), through the safety layer, then keep
        commanding ``q`` until the goals arrive (at most ``settle`` [s] more)."""
        for what, v in (("duration", duration), ("settle", settle)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError("<move_to>", what, f"must be a finite number of seconds >= 0, got {v!r}")
        self._require_started()
        self._servo_targets(q)                       # refuses followers and names that are not DoFs
        goals = self.safety.last_goals()
        start = self._driven_start(goals)
        check_finite({d: v for d, v in q.items() if d in start})
        target = {d: self._clamp_driven(d, float(q.get(d, start[d]))) for d in start}
        aim = {d: self.limits[d].clamp(v) for d, v in self._servo_targets(target).items()}
        T = ramp_duration(goals, aim, self.limits, minimum=float(duration))
        end_by = T + settle + (self.rig.safety.startup_duration if self.safety.ramping else 0.0)
        done = {"count": 0}

        def source(t: float) -> dict[str, float] | None:
            if t <= T:
                s = smoothstep(t / T) if T > 0 else 1.0
                return {d: start[d] + s * (target[d] - start[d]) for d in target}
            now = self.safety.last_goals()
            arrived = all(abs(now[d] - aim[d]) < 1e-9 for d in aim) and not self.safety.ramping
            done["count"] = done["count"] + 1 if arrived else 0
            if done["count"] >= 2 or t > end_by:
                return None
            return target

        return self.stream(source, rate or DEFAULT_RATE)

    def _driven_start(self, goals: Mapping[str, float]) -> dict[str, float]:
        """Where each driven DoF (``rig.driven_dofs``) is now [rad or m], from the last goals: its own, or for
        a leader without a servo, inverted from a follower's goal ((goal - offset) / multiplier)."""
        out: dict[str, float] = {}
        for d, (leader, mult, off) in self._followers.items():
            if leader not in self.limits and leader not in out and mult != 0.0 and d in goals:
                out[leader] = self._clamp_driven(leader, (goals[d] - off) / mult)
        for d in self.rig.driven_dofs():
            if d in self.limits:
                out[d] = goals[d]
            elif d not in out:
                out[d] = float(self.rig.rest()[self.rig.skeleton.index(d)])
        return out

    def _clamp_driven(self, d: str, v: float) -> float:
        if d in self.limits:
            return self.limits[d].clamp(v)
        lo, hi = self.rig.dof_limits(d)
        return min(max(v, lo), hi)

    def pose(self, name: str) -> dict[str, float]:
        """The named pose of the rig as DoF -> value [rad or m] for the DoFs that move servos (``driven_dofs``:
        the leaders of servo-driven mimic DoFs included)."""
        q = self.rig.pose(name)
        index = {n: i for i, n in enumerate(self.rig.skeleton.dof_names)}
        return {d: float(q[index[d]]) for d in self.rig.driven_dofs()}

    # ------------------------------------------------------------------ torque, e-stop, faults
    def torque(self, on: bool, watchdog: bool = True) -> None:
        """Torque on/off for every servo. On: hold the present positions first (goal = present), then torque
        on; frames then ramp from there. ``watchdog=False`` leaves the Bus Watchdog off (for a torque-on that
        outlives this process, as ``puppet torque on``)."""
        with self._frame_lock:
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
        present position, as read), or go limp with ``torque_off``. ``release()`` undoes it. Safe from another
        thread: a frame already on its way finishes first, then the hold goes out after it."""
        self.safety.estop()

        def stop(name: str, bus: Bus) -> None:
            ids = self._ids(name)
            if not ids:
                return
            if torque_off:
                bus.torque(False, list(ids))
                return
            res = bus.sync_read("present_position", list(ids))
            hold = {sid: self.limits[ids[sid]].hold_ticks(self.rig.servos[ids[sid]].mapping.to_joint_unwrapped(t))
                    for sid, t in res.values.items()}
            self._send_goals(name, bus, hold)
        try:
            with self._frame_lock:
                self._each_bus(stop)
        except PuppetError as exc:
            self.errors["estop"] = str(exc)

    def release(self) -> None:
        """Release the emergency stop; frames ramp again from the present positions."""
        with self._frame_lock:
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
        """Clear the hardware error of ``dof``'s servo and restore it, as its model data says (``recovery``):
        ``reboot`` (Dynamixel 2.0: the only way to clear a latched Hardware Error Status) or ``torque_cycle``
        (no reboot instruction: torque off and, where the model has them, Torque Limit back to Max Torque).
        Then Return Delay Time, profile velocity, watchdog and torque on, holding where it is; the rig ramps
        from there. (Mode and limits live in EEPROM and survive.)"""
        s = self._servo(dof)
        bus = self.buses[s.bus]
        if s.model.recovery == "reboot":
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
        check_servo(s.bus, bus, s, self.limits[dof])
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
            out: dict[str, dict[str, Any]] = {}
            for s in self._by_bus[name]:
                v = {r: values.get((s.id, r)) for r in regs}
                if v["present_position"] is None:
                    out[s.dof] = {"error": "no reply"}
                    continue
                hw = v["hardware_error_status"] or bus.alarms.get(s.id, 0)
                volts = v["present_input_voltage"]
                out[s.dof] = {
                    "position": s.mapping.to_joint_unwrapped(v["present_position"]),
                    "ticks": v["present_position"],
                    "load": v["present_load"],
                    "temperature": v["present_temperature"],
                    "voltage": None if volts is None else volts * s.model.voltage_unit,
                    "error": describe_hardware_error(s.model.family, hw) if hw else "",
                }
            return out

        merged: dict[str, dict[str, Any]] = {}
        for part in self._each_bus(one).values():
            merged.update(part)
        return merged

    # ------------------------------------------------------------------ outcome
    def problems(self) -> list[str]:
        """Everything that went wrong over the session, one phrase each (empty: clean): servos lost, alarms,
        tripped watchdogs, torque lost, and an exit sequence that did not complete."""
        self.faults.exit.update({k: v for k, v in self.errors.items()})
        return self.faults.problems()

    # ------------------------------------------------------------------ exit
    def close(self, exc: BaseException | None = None, run_exit: bool = True) -> None:
        """The exit sequence (idempotent and thread-safe: a second caller waits for the first one's sequence
        and returns): stop any stream in another thread after its current frame, ramp to
        ``rig.safety.exit_pose`` if set (skipped after an emergency stop), disarm the watchdog, then torque off
        or hold as ``rig.safety.exit_torque`` says; close the ports and simulators. A Ctrl-C (or SIGTERM)
        during the exit ramp does not cut it short: the ramp goes on and a notice says that one more aborts it;
        the next one stops the ramp where it is, then the exit torque rule applies (reported as incomplete).
        ``run_exit=False`` only closes (servos keep their state: ``puppet torque`` and tools that never
        started the rig)."""
        with self._close_lock:
            if self._closed:
                return
            self._closing_thread = threading.get_ident()
            self._stop.set()
            if self._keepalive is not None:
                self._keepalive.join(timeout=2.0)
            try:
                with self._frame_lock:             # another thread's frame finishes first
                    if self._started and run_exit:
                        self._exit_ramp()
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

    def _exit_ramp(self) -> None:
        pose = self.rig.safety.exit_pose
        if not pose or self.safety.engaged or self._limp:
            return
        interrupts = 0
        while True:
            try:
                self.move_to(self.pose(pose), 0.0, settle=1.0)
                return
            except KeyboardInterrupt as err:
                interrupts += 1
                if interrupts >= 2:
                    self.errors["exit ramp"] = (f"aborted by a second interrupt during the ramp to {pose!r} "
                                                f"({type(err).__name__}); stopped where it was")
                    return
                log.warning("exit ramp to pose %r in progress: interrupt once more to stop it where it is "
                            "(then: torque %s)", pose, self.rig.safety.exit_torque)
            except PuppetError as err:
                self.errors["exit ramp"] = str(err) or type(err).__name__
                return

    def _disarm(self, name: str, bus: Bus) -> None:
        """The end of the exit sequence on one bus: Bus Watchdog off, then torque off unless the rig says
        hold; a servo that fails is recorded in ``errors`` and the others still get it. A Ctrl-C meanwhile
        does not cut it short: the servo is tried once more, the rest still get it, then it is re-raised."""
        interrupted: KeyboardInterrupt | None = None
        absent = set(self._presence[name].absent)
        for s in self._by_bus[name]:
            if s.id in absent:
                self.errors[f"exit {s.dof}"] = "servo absent from the bus: its torque state is unknown"
                continue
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

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(exc)
