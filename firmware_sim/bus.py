"""SimBus: many simulated servos on one half-duplex line, with timing, faults and a traffic log."""
from __future__ import annotations

import itertools
import json
import math
import random
import threading
import time
import weakref
from collections.abc import Callable, Sequence
from typing import Any

from firmware_sim.engines.base import Txn
from firmware_sim.engines.dxl1 import Dxl1Engine
from firmware_sim.engines.dxl2 import Dxl2Engine
from firmware_sim.engines.feetech import FeetechEngine
from firmware_sim.errors import SimClosedError, SimConfigError, SimError
from firmware_sim.memory import decode
from firmware_sim.servo import ROSTER_EPOCH, SimServo
from firmware_sim.servo_ax import AxServo
from firmware_sim.servo_dxl2 import DxlServo
from firmware_sim.servo_feetech import FeetechServo
from firmware_sim.tables import MODELS, get_model
from firmware_sim.wire import RxQueue, latency_chunks, merge_collisions

TIMINGS = ("instant", "realistic")
FAULT_KINDS = ("drop", "corrupt", "delay", "silent", "overload", "overheat", "voltage", "brownout", "noise")
_SERVO_CLASS = {"dynamixel2": DxlServo, "dynamixel1": AxServo, "feetech": FeetechServo}
_ENGINE = {"dynamixel2": Dxl2Engine, "dynamixel1": Dxl1Engine, "feetech": FeetechEngine}
_NOISE_DIRECTIONS = ("to_host", "to_servos")
_MAX_ID = {"dynamixel2": 252, "dynamixel1": 253, "feetech": 253}

_ID_TEXT = tuple(str(i) for i in range(256))

_REGISTRY: "weakref.WeakValueDictionary[str, SimBus]" = weakref.WeakValueDictionary()
_COUNTER = itertools.count(1)


def lookup(url: str) -> "SimBus":
    """The open bus behind ``sim://bus-N``; SimError lists the open ones."""
    name = url.split("://", 1)[-1].split("?", 1)[0].strip("/")
    bus = _REGISTRY.get(name)
    if bus is None or bus.closed:
        raise SimError(f"no open simulated bus {url!r}; open buses: "
                       f"{', '.join('sim://' + k for k in _REGISTRY) or 'none'}")
    return bus


def _baud_matches(a: float, b: float) -> bool:
    return abs(a - b) <= 0.03 * b


class Roster:
    """Who hears the host at one baud, cached while no servo's presence changes (``ROSTER_EPOCH``) and bus
    time stays in ``[t_lo, t_hi)`` (``t_hi``: the next end of a boot time)."""

    __slots__ = ("epoch", "t_lo", "t_hi", "listeners", "by_id", "unique")

    def __init__(self, epoch: int, t_lo: float, t_hi: float, listeners: list[SimServo]) -> None:
        self.epoch, self.t_lo, self.t_hi, self.listeners = epoch, t_lo, t_hi, listeners
        self.by_id: dict[int, list[SimServo]] = {}       # ID -> its listeners, in bus order
        for s in listeners:
            self.by_id.setdefault(s.id, []).append(s)
        self.unique = all(len(group) == 1 for group in self.by_id.values())   # no two listeners share an ID


class Endpoint:
    """One host connection (in-process port, pty or TCP client) on the bus."""

    def __init__(self, bus: "SimBus", notify: Callable[[], None] | None, batch: bool = False) -> None:
        self.bus = bus
        self.rx = RxQueue(notify)
        self.batch = batch        # hand over a transaction's replies together, once its last byte is out


class SimBus:
    """A simulated servo bus. See firmware_sim/API.md for the full contract.

    Args:
        servos: ``(model, id)`` or ``(model, id, {register: raw value})`` entries, one family.
        baud: line baud rate [bit/s], written into every servo's baud_rate register.
        timing: "instant" (replies readable as soon as the instruction is written) or "realistic"
            (Return Delay Time plus 10 bits a byte on the wire).
        latency_timer: USB adapter latency timer [s] (realistic timing only).
        log: path of a JSON-lines traffic log (one record per instruction packet received).
        clock: monotonic clock [s]; default ``time.monotonic``.
        byte_timeout: inter-byte gap [s] after which a partial packet is dropped (None: never).
        seed: seed of the noise generator.
        keep_records: keep at most about this many of the newest records in ``log_records`` (None: all;
            a long session at 100 Hz adds some 200 records a second). The ``log`` file keeps everything.
        factory: every servo starts in factory state: factory EEPROM (ID 1, the family's factory baud
            code), the configured ID only naming its slot. ``baud`` stays the host's default baud.
        plugged: False starts every servo unplugged (``plug(slot)`` powers it on).
        slots: one label per servo entry naming its place on the bus (default: the configured ID as
            text); ``plug``/``unplug``/``silence``/``move`` take a slot or an ID.
    """

    def __init__(self, servos: Sequence[tuple], baud: int = 1_000_000, timing: str = "instant",
                 latency_timer: float = 0.0, log: str | None = None,
                 clock: Callable[[], float] | None = None, byte_timeout: float | None = 0.0015,
                 seed: int = 0, keep_records: int | None = None, factory: bool = False,
                 plugged: bool = True, slots: Sequence[str] | None = None) -> None:
        if keep_records is not None and (isinstance(keep_records, bool) or not isinstance(keep_records, int)
                                         or keep_records < 1):
            raise SimConfigError(f"keep_records must be a positive integer or None, got {keep_records!r}")
        self._keep_records = keep_records
        if timing not in TIMINGS:
            raise SimConfigError(f"timing {timing!r} is not one of: {', '.join(TIMINGS)}")
        if latency_timer < 0:
            raise SimConfigError(f"latency_timer must be >= 0 s, got {latency_timer}")
        if not servos:
            raise SimConfigError("a bus needs at least one servo, e.g. [('XL430-W250', 1)]")
        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        self._clock = clock or time.monotonic
        self._real_clock = clock is None
        self._warp = 0.0
        self.timing = timing
        self.latency_timer = float(latency_timer)
        try:
            self.baud = int(baud)
        except (TypeError, ValueError):
            raise SimConfigError(f"baud must be an integer [bit/s], e.g. 1000000, got {baud!r}") from None
        self.closed = False
        self._rng = random.Random(seed)
        self._t_start = self.now()
        self._line_free = self._t_start
        specs = []
        for entry in servos:
            shape = f"servo entry {entry!r} must be (model, id) or (model, id, {{register: raw value}})"
            if not isinstance(entry, (tuple, list)) or len(entry) not in (2, 3):
                raise SimConfigError(shape)
            try:
                sid, overrides = int(entry[1]), dict(entry[2]) if len(entry) == 3 else {}
            except (TypeError, ValueError):
                raise SimConfigError(shape) from None
            specs.append((get_model(str(entry[0])), sid, overrides))
        families = {spec.family for spec, _, _ in specs}
        if len(families) > 1:
            raise SimConfigError(f"one protocol family per bus, got {', '.join(sorted(families))}: "
                                 + "; ".join(f"{n}: {m.family}" for n, m in MODELS.items()))
        self.family = families.pop()
        if slots is None:                                # the configured ID; a repeated one: "1#2", ...
            labels: list[str] = []
            for _, sid, _ in specs:
                n = sum(x == str(sid) or x.startswith(f"{sid}#") for x in labels) + 1
                labels.append(str(sid) if n == 1 else f"{sid}#{n}")
        else:
            labels = [str(x).strip() for x in slots]
            if len(labels) != len(specs):
                raise SimConfigError(f"slots: {len(labels)} labels for {len(specs)} servos; give one per servo")
        dup = sorted({x for x in labels if labels.count(x) > 1})
        if dup or not all(labels):
            raise SimConfigError(f"slot labels must be unique and non-empty; repeated: {', '.join(dup) or '(empty)'}")
        self.factory = bool(factory)
        self.servos: list[SimServo] = []
        for (spec, sid, overrides), label in zip(specs, labels):
            entry_id = sid
            if not 0 <= sid <= _MAX_ID[self.family]:
                raise SimConfigError(f"servo id {sid} out of range 0..{_MAX_ID[self.family]} for {spec.name}")
            if factory:
                sid = spec.table.by_name["id"].default        # factory EEPROM: ID 1, factory baud
            else:
                overrides = {"baud_rate": self._baud_code(spec, self.baud), **overrides}
            cls = _SERVO_CLASS[self.family]
            servo = cls(spec, sid, self._lock, self.now, overrides)
            servo.slot = label
            servo.configured_id = int(entry_id)
            servo.plugged = bool(plugged)
            self.servos.append(servo)
        self._by_id: dict[int, SimServo] = {}
        self._rosters: dict[int | None, Roster] = {}
        self._one_table = len({(id(s.table), s.big_endian) for s in self.servos}) == 1
        self._engine = _ENGINE[self.family](self, byte_timeout)
        self._endpoints: list[Endpoint] = []
        self._faults: list[dict[str, Any]] = []
        self._servo_noise: list[int] = []
        self.log_records: list[dict[str, Any]] = []
        # open for the bus's life, closed by close()
        self._log_file = open(log, "w", encoding="utf-8", buffering=1) if log else None  # noqa: SIM115
        self.name = f"bus-{next(_COUNTER)}"
        self.url = f"sim://{self.name}"
        _REGISTRY[self.name] = self

    @staticmethod
    def _baud_code(spec, baud: int) -> int:
        if spec.family == "dynamixel1":
            code = int(round(2_000_000 / baud - 1))
            if 0 <= code <= 254 and _baud_matches(2_000_000 / (code + 1), baud):
                return code
            raise SimConfigError(f"{spec.name} cannot run at {baud} baud (bps = 2000000/(value+1), "
                                 "e.g. 1000000, 500000, 57600)")
        for code, rate in spec["baud_table"].items():
            if rate == baud:
                return code
        raise SimConfigError(f"{spec.name} cannot run at {baud} baud; choose one of: "
                             f"{', '.join(str(r) for r in spec['baud_table'].values())}")

    # ------------------------------------------------------------------ time
    def now(self) -> float:
        """Bus time [s]: the clock plus any warp from ``step(dt)``."""
        return self._clock() + self._warp

    def step(self, dt: float | None = None) -> None:
        """Advance physics to bus time now; with ``dt`` [s], first warp the bus clock forward by dt."""
        with self._lock:
            if dt is not None:
                if dt < 0:
                    raise SimError("step(dt): dt must be >= 0 s")
                self._warp += dt
            t = self.now()
            for s in self.servos:
                s.sync(t)
            self._cond.notify_all()

    # ------------------------------------------------------------------ servos
    def servo(self, servo_id: int) -> SimServo:
        """The (first) servo whose ID register is ``servo_id``."""
        for s in self.servos:
            if s.id == servo_id:
                return s
        raise SimError(f"no servo with id {servo_id} on {self.url}; ids: "
                       f"{', '.join(str(s.id) for s in self.servos)}")

    def listeners(self, host_baud: int | None, t: float | None = None) -> list[SimServo]:
        """Servos that hear the host at bus time ``t`` [s] (default now): plugged, booted, not silenced,
        and at the host's baud rate (None: any). A servo at another baud hears garbage, i.e. nothing."""
        t = self.now() if t is None else t
        if host_baud is None:
            return [s for s in self.servos if s.plugged and not s.silent and t >= s.boot_until]
        tol = 0.03 * host_baud
        return [s for s in self.servos if s.plugged and not s.silent and t >= s.boot_until
                and abs(s.host_baud() - host_baud) <= tol]

    def roster(self, host_baud: int | None, t: float) -> Roster:
        """The servos that hear the host at ``host_baud`` at bus time ``t`` [s] (``listeners``), with their
        ID map; rebuilt only when a servo's presence changed since, or at the end of a boot time."""
        r = self._rosters.get(host_baud)
        epoch = ROSTER_EPOCH[0]
        if r is not None and r.epoch == epoch and r.t_lo <= t < r.t_hi:
            return r
        t_hi = min((s.boot_until for s in self.servos if s.boot_until > t), default=math.inf)
        r = self._rosters[host_baud] = Roster(epoch, t, t_hi, self.listeners(host_baud, t))
        return r

    # ------------------------------------------------------------------ hands and cables
    @property
    def slots(self) -> list[str]:
        """Slot labels in construction order."""
        return [s.slot for s in self.servos]

    def servo_at(self, handle: str | int) -> SimServo:
        """The servo named by ``handle``: its slot label, else its configured ID (the ID given at
        construction, e.g. the rig's ID, also in factory state), else the one servo whose present ID it is.

        SimError (naming the slots and IDs) if nothing matches or a present ID is shared (name a slot)."""
        with self._lock:
            text = str(handle).strip()
            for s in self.servos:
                if s.slot == text:
                    return s
            try:
                sid = int(text)
            except ValueError:
                sid = None
            for attr in ("configured_id", "id"):
                found = [s for s in self.servos if sid is not None and getattr(s, attr) == sid]
                if len(found) == 1:
                    return found[0]
                if found:
                    break
            where = ", ".join(f"{s.slot} (id {s.id})" for s in self.servos)
            if found:
                raise SimError(f"id {sid} is shared by slots {', '.join(s.slot for s in found)}: name a slot; "
                               f"slots: {where}")
            raise SimError(f"no slot or servo id {text!r} on {self.url}; slots: {where}")

    def silence(self, handle: str | int, on: bool = True) -> SimServo:
        """Make a servo deaf and mute (``on``) or answer again; its state is kept (unlike ``unplug``)."""
        with self._lock:
            s = self.servo_at(handle)
            s.silent = bool(on)
            return s

    def unplug(self, handle: str | int) -> SimServo:
        """Take a servo off the bus: powered off, it neither hears nor answers, goes limp (torque off)
        and loses its RAM; the shaft stays where it is. Idempotent."""
        with self._lock:
            s = self.servo_at(handle)
            t = self.now()
            s.sync(t)
            if s.plugged:
                s.power_off(t)
                s.plugged = False
            return s

    def plug(self, handle: str | int) -> SimServo:
        """Put a servo on the bus: it powers on (RAM defaults, torque off, EEPROM kept) and stays silent
        for its boot time (``servo.boot_time()``, bus time). Plugging a plugged servo does nothing."""
        with self._lock:
            s = self.servo_at(handle)
            if not s.plugged:
                s.plugged = True
                s.reboot(self.now())
            return s

    def move(self, handle: str | int, ticks: float) -> SimServo:
        """A hand turns a limp servo's shaft to present position ``ticks`` (raw register value).
        SimError if its torque is on (a holding servo resists a hand: use ``servo.push``)."""
        with self._lock:
            s = self.servo_at(handle)
            if s.plugged and s.torque_enabled:
                raise SimError(f"slot {s.slot} (id {s.id}): torque is on, a hand cannot turn it; "
                               "switch torque off first (or push it: servo.push)")
            s.move_to(ticks)
            return s

    def register_name(self, servo_id: int | None, addr: int) -> str | None:
        """Name of the register starting at ``addr`` for the servo ``servo_id`` (log helper)."""
        s = self._first(servo_id)
        reg = s.table.by_addr.get(addr) if s is not None else None
        return reg.name if reg is not None else None

    def decode_value(self, servo_id: int, addr: int, data: bytes) -> int | str:
        """Decoded value when ``data`` is exactly one register, else hex (log helper)."""
        s = self._first(servo_id)
        if s is not None:
            reg = s.table.by_addr.get(addr)
            if reg is not None and reg.size == len(data):
                return decode(reg, bytes(data), s.big_endian)
        return bytes(data).hex()

    def decode_values(self, addr: int, data: dict[int, bytes]) -> dict[str, int | str]:
        """``decode_value`` of each ``{id: bytes}`` item, keyed by the ID as text (log helper)."""
        out: dict[str, int | str] = {}
        ids = _ID_TEXT
        if self._one_table and data:                 # one decoder for all (a Sync Write: one length)
            size = len(next(iter(data.values())))
            reader = self.servos[0].value_reader(addr, size)
            if reader is not None:
                unpack = reader.unpack
                for i, d in data.items():
                    out[ids[i] if 0 <= i < 256 else str(i)] = unpack(d)[0] if len(d) == size else bytes(d).hex()
                return out
        decoders: dict[int, Callable[[bytes], int | str]] = {}      # per control table
        first = self._first
        for i, d in data.items():
            s = first(i)
            if s is None:
                out[str(i)] = bytes(d).hex()
                continue
            key = id(s.table) * 2 + s.big_endian
            dec = decoders.get(key)
            if dec is None:
                dec = decoders[key] = s.value_decoder(addr, len(d))
            out[_ID_TEXT[i] if 0 <= i < 256 else str(i)] = dec(d)
        return out

    def _first(self, servo_id: int | None) -> SimServo | None:
        s = self._by_id.get(servo_id)               # type: ignore[arg-type]
        if s is not None and s.id == servo_id:
            return s
        self._by_id = {}
        for s in reversed(self.servos):             # the first servo with an ID wins
            self._by_id[s.id] = s
        return self._by_id.get(servo_id, self.servos[0])   # type: ignore[arg-type]

    # ------------------------------------------------------------------ host side
    def attach(self, notify: Callable[[], None] | None = None, batch: bool = False) -> Endpoint:
        """A new host endpoint; ``notify`` is called (under the bus lock) when bytes are scheduled.

        ``batch``: deliver all replies to one instruction at once, when the last of their bytes has
        left the wire (servers forwarding to a pty or socket do this, like a USB adapter handing
        over packets); the round trip is never shorter than the wire time either way.
        """
        with self._lock:
            self._check_open()
            ep = Endpoint(self, notify, batch)
            self._endpoints.append(ep)
            return ep

    def detach(self, ep: Endpoint) -> None:
        """Remove a host endpoint (idempotent)."""
        with self._lock:
            if ep in self._endpoints:
                self._endpoints.remove(ep)

    def host_write(self, ep: Endpoint | None, data: bytes, host_baud: int | None = None) -> None:
        """Bytes the host puts on the line (their reception starts now)."""
        with self._lock:
            self._check_open()
            data = bytes(data)
            if self._servo_noise:
                data = bytes(self._rng.randrange(256) for _ in range(self._servo_noise.pop(0))) + data
            t = self.now()
            baud = host_baud or self.baud
            if self.timing == "realistic":
                tb = 10.0 / baud
                start = max(t, self._line_free)
                self._line_free = start + len(data) * tb
                t_first = start + tb
            else:
                tb, t_first = 0.0, t
            for txn in self._engine.feed(data, t_first, tb, host_baud):
                self._finish(txn, baud)
            self._cond.notify_all()

    def next_delivery(self, ep: Endpoint) -> float | None:
        """Bus time [s] when ``ep``'s next bytes become readable (None: nothing scheduled)."""
        with self._lock:
            return ep.rx.next_time()

    def line_free_at(self) -> float:
        """Bus time [s] when the host's last byte has left (realistic timing)."""
        return self._line_free

    def available(self, ep: Endpoint) -> int:
        """Bytes ``ep`` can read now."""
        with self._lock:
            return ep.rx.available(self.now())

    def read(self, ep: Endpoint, size: int) -> bytes:
        """Take up to ``size`` readable bytes for ``ep`` (never blocks)."""
        with self._lock:
            return ep.rx.read(size, self.now())

    def reset_input(self, ep: Endpoint) -> None:
        """Discard what ``ep`` has received so far (bytes still on the wire keep coming)."""
        with self._lock:
            ep.rx.discard_visible(self.now())

    def wait(self, ep: Endpoint, deadline: float | None) -> None:
        """Block until ``ep`` has a byte, the real-time ``deadline`` (time.monotonic) passes, or close."""
        with self._cond:
            while not self.closed and ep.rx.available(self.now()) == 0:
                wall = time.monotonic()
                if deadline is not None and wall >= deadline:
                    return
                nxt = ep.rx.next_time()
                limit = None if deadline is None else deadline - wall
                if nxt is not None and self._real_clock:
                    gap = max(0.0, nxt - self.now()) + 1e-5
                    limit = gap if limit is None else min(limit, gap)
                elif nxt is not None:
                    limit = 0.001 if limit is None else min(limit, 0.001)   # virtual clock: poll
                self._cond.wait(limit)

    # ------------------------------------------------------------------ replies
    def _finish(self, txn: Txn, baud: int) -> None:
        self._log(txn.record)
        tb = 10.0 / baud
        cursor = txn.t
        emissions: list[tuple[float, bytes]] = []
        extras: list[float] = []
        chain_broken = False
        for slot in txn.slots:
            slot_end = cursor
            chain_started = bool(emissions)              # a chain link after the first: no Return Delay
            for em in slot:
                if em.chain and chain_broken:
                    continue
                sid = em.servo.id
                if self._take("drop", sid):
                    chain_broken = chain_broken or em.chain
                    continue
                data = em.data
                if self._take("corrupt", sid):
                    data = data[:-1] + bytes([data[-1] ^ 0x5A])
                delay = self._take("delay", sid)
                extra = float(delay["seconds"]) if delay else 0.0
                noise = self._take("noise", sid)
                if noise:
                    data = bytes(self._rng.randrange(256) for _ in range(int(noise["nbytes"]))) + data
                first_of_chain = not em.chain or not chain_started
                start = cursor + (em.servo.rdt() if first_of_chain else 0.0) + extra
                emissions.append((start, data))
                extras.append(extra)
                slot_end = max(slot_end, start + len(data) * tb)
            cursor = slot_end
        for fn in txn.after:
            fn()
        if not emissions:
            return
        segments = merge_collisions(emissions, tb) if len(emissions) > 1 else emissions
        extra_at = dict(zip([start for start, _ in emissions], extras)) if self.timing == "instant" else {}
        last_start, last_data = segments[-1]
        batch_time = last_start + len(last_data) * tb
        if self.timing == "realistic" and self.latency_timer > 0:
            batch_time = latency_chunks(last_start + tb, tb, len(last_data), self.latency_timer)[-1][0]
        for ep in self._endpoints:
            ep.rx.trim()                                 # an unread endpoint's buffer overflows
            if ep.batch:
                t_vis = txn.t + max(extras) if self.timing == "instant" else batch_time
                ep.rx.push(t_vis, 0.0, bytes(segments[0][1]) if len(segments) == 1
                           else b"".join([bytes(d) for _, d in segments]))
                continue
            for start, chunk in segments:
                data = bytes(chunk)
                if self.timing == "instant":
                    ep.rx.push(txn.t + extra_at.get(start, 0.0), 0.0, bytes(data))
                elif self.latency_timer > 0:
                    for t_vis, j, n in latency_chunks(start + tb, tb, len(data), self.latency_timer):
                        ep.rx.push(t_vis, 0.0, bytes(data[j:j + n]))
                else:
                    ep.rx.push(start + tb, tb, bytes(data))

    # ------------------------------------------------------------------ faults
    def inject(self, kind: str, id: int | None = None, **params: Any) -> None:  # noqa: A002
        """Inject a fault (see API.md): drop, corrupt, delay, silent, overload, overheat, voltage,
        brownout, noise."""
        with self._lock:
            self._check_open()
            t = self.now()
            if kind not in FAULT_KINDS:
                raise SimConfigError(f"unknown fault {kind!r}; choose one of: {', '.join(FAULT_KINDS)}")
            if kind in ("drop", "corrupt", "delay", "noise"):
                count = int(params.pop("count", 1))
                if kind == "delay" and "seconds" not in params:
                    raise SimConfigError("inject('delay') needs seconds=...")
                if kind == "noise":
                    params.setdefault("nbytes", 4)
                    direction = params.pop("direction", "to_host")
                    if direction not in _NOISE_DIRECTIONS:
                        raise SimConfigError(f"inject('noise'): direction {direction!r} is not one of: "
                                             f"{', '.join(_NOISE_DIRECTIONS)}")
                    if direction == "to_servos":
                        self._servo_noise += [int(params["nbytes"])] * count
                        return
                self._faults.append({"kind": kind, "id": id, "count": count, **params})
                return
            if kind == "brownout":
                for s in self.servos:
                    s.reboot(t)
                for ep in self._endpoints:
                    ep.rx.clear()
                self._engine.framer.clear()
                return
            if id is None:
                raise SimConfigError(f"inject({kind!r}) needs id=...")
            targets = [s for s in self.servos if s.id == id]
            if not targets:
                raise SimError(f"no servo with id {id} on {self.url}")
            for s in targets:
                if kind == "silent":
                    s.silent = True
                elif kind == "overload":
                    s.force_overload(t)
                elif kind == "overheat":
                    s.force_overheat(True, t)
                elif kind == "voltage":
                    if "volts" not in params:
                        raise SimConfigError("inject('voltage') needs volts=...")
                    s.force_voltage(float(params["volts"]), t)

    def faults_pending(self) -> bool:
        """True while a one-shot reply fault (drop, corrupt, delay, noise) waits for its reply."""
        return bool(self._faults)

    def _take(self, kind: str, sid: int) -> dict[str, Any] | None:
        if not self._faults:
            return None
        for f in self._faults:
            if f["kind"] == kind and (f["id"] is None or f["id"] == sid):
                f["count"] -= 1
                if f["count"] <= 0:
                    self._faults.remove(f)
                return f
        return None

    def clear_faults(self) -> None:
        """Cancel pending one-shot faults, un-silence servos, remove forced temperature/voltage."""
        with self._lock:
            t = self.now()
            self._faults.clear()
            self._servo_noise.clear()
            for s in self.servos:
                s.silent = False
                s.force_overheat(False, t)
                s.force_voltage(None, t)

    # ------------------------------------------------------------------ log / close
    def _log(self, rec: dict[str, Any]) -> None:
        rec["t"] = round(rec["t"] - self._t_start, 6)
        self.log_records.append(rec)
        keep = self._keep_records
        if keep is not None and len(self.log_records) > keep + keep // 2 + 1:
            del self.log_records[:len(self.log_records) - keep]   # amortised: trims once per keep/2 records
        if self._log_file is not None:
            self._log_file.write(json.dumps(rec) + "\n")

    def _check_open(self) -> None:
        if self.closed:
            raise SimClosedError(f"{self.url} is closed")

    def close(self) -> None:
        """Close the bus (idempotent): flush the log, wake blocked readers."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            if self._log_file is not None:
                self._log_file.close()
                self._log_file = None
            self._cond.notify_all()
            _REGISTRY.pop(self.name, None)

    def __enter__(self) -> "SimBus":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<SimBus {self.url} {self.family} {len(self.servos)} servos, {self.timing}>"
