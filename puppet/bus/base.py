"""The one bus interface. Backends (``dynamixel.py``, ``feetech.py``) implement a handful of raw, byte-level
primitives over their vendor SDK; everything here is typed, addresses registers by name through the
control tables (data), retries within bounds and raises ``PuppetError``s only.
"""
from __future__ import annotations

import abc
import contextlib
import threading
import weakref
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from puppet.bus.plan import GroupPlan
from puppet.errors import BusError, BusOperationError, BusTimeoutError, ServoStatusError
from puppet.servos.models import MODELS, ServoModel
from puppet.servos.tables import (ControlTable, Register, control_table, describe_status_error,
                                  encode_value, decode_value, is_hardware_alarm)


@dataclass(frozen=True)
class PingResult:
    """A servo that answered a ping.

    Attributes:
        id: servo ID.
        model_number: what it reports.
        model: catalogue name when known (``None`` for an unknown model number).
        firmware: firmware version when the protocol reports it.
        protocol: 1, 2, ``sts`` or ``scs``.
        baud: line rate it answered at [bit/s].
    """

    id: int
    model_number: int
    model: str | None
    firmware: int | None
    protocol: int | str
    baud: int


@dataclass
class ReadResult:
    """The outcome of a group read.

    Attributes:
        values: servo ID -> value [register units] for every servo that answered.
        missing: servo ID -> reason, for servos that did not answer (their data is absent, the others' kept).
        alarms: servo ID -> status error byte, for answers that carried a hardware alarm.
    """

    values: dict[int, int] = field(default_factory=dict)
    missing: dict[int, str] = field(default_factory=dict)
    alarms: dict[int, int] = field(default_factory=dict)


class RawReply(NamedTuple):
    """A raw status: data bytes and the error byte (backends -> base)."""

    data: bytes
    error: int = 0


@dataclass
class BusCounters:
    """Transaction statistics of one bus (for monitoring and benchmarks)."""

    transactions: int = 0
    retries: int = 0
    timeouts: int = 0
    corrupt: int = 0
    bytes_tx: int = 0
    bytes_rx: int = 0


class WriteFailedError(BusOperationError):
    """A write that carried goals held by ``Bus.batched`` failed (the port is gone, say): it is raised from
    whatever operation sent it, never turned into a read's missing servos."""


#: every Bus not yet closed (tests check that none leak)
OPEN_BUSES: "weakref.WeakSet[Bus]" = weakref.WeakSet()


def models_by_number(protocol: int | str) -> dict[int, ServoModel]:
    """Model number -> model, for the models that speak ``protocol``."""
    return {m.model_number: m for m in MODELS.values() if m.protocol == protocol}


class Bus(abc.ABC):
    """A serial bus of servos of one protocol.

    Args (common to the backends):
        port: device path or pyserial URL.
        baud: [bit/s].
        models: servo ID -> model, for the servos this bus drives (scan does not need it).
        timeout: reply timeout per transaction [s] (the SDK's fixed 34 ms is replaced by this).
        retries: how many times a failed unicast transaction is retried.
        name: bus name used in messages.
    """

    family: str = ""
    protocol: int | str = 0

    def __init__(self, port: str, baud: int, models: Mapping[int, ServoModel] | None = None,
                 timeout: float = 0.02, retries: int = 2, name: str = "bus") -> None:
        self.port = port
        self.baud = int(baud)
        self.models: dict[int, ServoModel] = dict(models or {})
        self.timeout = float(timeout)
        self.retries = max(0, int(retries))
        self.name = name
        self.counters = BusCounters()
        self.lock = threading.RLock()
        self.alarms: dict[int, int] = {}
        self._closed = False
        self._plans: dict[tuple[str, tuple[int, ...]], tuple[tuple[ServoModel | None, ...], list[GroupPlan]]] = {}
        for sid, model in self.models.items():
            if model.protocol != self.protocol:
                raise BusError(f"bus {name!r}: servo {sid} is a {model.name} (protocol {model.protocol}), "
                               f"this bus speaks protocol {self.protocol}")
        OPEN_BUSES.add(self)

    # ------------------------------------------------------------------ raw primitives (backends)
    @abc.abstractmethod
    def _ping(self, sid: int) -> tuple[int, int | None]:
        """One ping: (model number, firmware or None). Raises BusTimeoutError when nobody answers."""

    @abc.abstractmethod
    def _read(self, sid: int, address: int, size: int) -> RawReply:
        """One read of ``size`` bytes. Raises BusTimeoutError / BusOperationError."""

    @abc.abstractmethod
    def _write(self, sid: int, address: int, data: bytes) -> int:
        """One write, waiting for the status; returns the error byte."""

    @abc.abstractmethod
    def _sync_write(self, address: int, size: int, data: Mapping[int, bytes]) -> None:
        """One Sync Write packet (no reply)."""

    def _sync_read(self, address: int, size: int, ids: Sequence[int],
                   fast: bool) -> tuple[dict[int, RawReply], dict[int, str]]:
        """One Sync Read (or Fast Sync Read): (replies by ID, missing ID -> reason)."""
        raise NotImplementedError

    def _bulk_read(self, items: Sequence[tuple[int, int, int]]) -> tuple[dict[int, RawReply], dict[int, str]]:
        """One Bulk Read of (id, address, size) items: (replies by ID, missing ID -> reason)."""
        raise NotImplementedError

    def _reboot(self, sid: int) -> None:
        raise BusOperationError(f"bus {self.name!r}: protocol {self.protocol} has no reboot instruction")

    def _factory_reset(self, sid: int, option: int) -> int:
        raise BusOperationError(f"bus {self.name!r}: protocol {self.protocol} has no factory reset instruction")

    def _close_port(self) -> None:  # noqa: B027 - optional hook: backends without a port have nothing to close
        """Close the port (idempotent)."""

    def _broadcast_ping(self) -> dict[int, tuple[int, int | None]] | None:
        """All servos in one broadcast ping, or None where the protocol has none."""
        return None

    # ------------------------------------------------------------------ helpers
    def model_of(self, sid: int) -> ServoModel:
        """The model of servo ``sid`` on this bus."""
        try:
            return self.models[sid]
        except KeyError:
            raise BusError(f"bus {self.name!r}: no servo with ID {sid} is configured "
                           f"(configured: {', '.join(map(str, sorted(self.models))) or 'none'})") from None

    def table_of(self, sid: int) -> ControlTable:
        """The control table of servo ``sid``."""
        return control_table(self.model_of(sid))

    def register(self, sid: int, name: str) -> Register:
        """Register ``name`` of servo ``sid`` (``UnknownNameError`` listing the valid names)."""
        return self.table_of(sid)[name]

    def has_register(self, sid: int, name: str) -> bool:
        """Whether servo ``sid``'s model has register ``name``."""
        return name in self.table_of(sid)

    def _retry(self, what: str, fn, *args):
        last: BusError | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.counters.retries += 1
            try:
                return fn(*args)
            except WriteFailedError:
                raise
            except BusTimeoutError as exc:
                self.counters.timeouts += 1
                last = exc
            except BusOperationError as exc:
                self.counters.corrupt += 1
                last = exc
        assert last is not None
        raise type(last)(f"{last} (after {self.retries + 1} attempts: {what})")

    def _check_status(self, sid: int, error: int, what: str) -> None:
        """Raise for an instruction error; record hardware alarms (the data is still valid)."""
        if not error:
            self.alarms.pop(sid, None)
            return
        if is_hardware_alarm(self.protocol, error):
            self.alarms[sid] = error
        rejected = error & 0x7F if self.protocol == 2 else (error & ~(0x01 | 0x04 | 0x20)
                                                            if self.protocol == 1 else 0)
        if rejected:
            raise ServoStatusError(self.name, sid, error,
                                   f"{what}: {describe_status_error(self.protocol, error)}")

    def _check_open(self) -> None:
        if self._closed:
            raise BusOperationError(f"bus {self.name!r} ({self.port}) is closed")

    # ------------------------------------------------------------------ operations
    def ping(self, sid: int) -> PingResult | None:
        """Ping servo ``sid`` once (no retries); ``None`` when nothing answers within the timeout."""
        with self.lock:
            self._check_open()
            try:
                number, fw = self._ping(sid)
            except BusTimeoutError:
                return None
        model = models_by_number(self.protocol).get(number)
        return PingResult(sid, number, model.name if model else None, fw, self.protocol, self.baud)

    def scan(self, ids: Iterable[int] | None = None) -> list[PingResult]:
        """Every servo that answers on this bus, by ID (broadcast ping where the protocol has one and no
        ``ids`` are given, else one ping per ID; default IDs 0..252)."""
        with self.lock:
            self._check_open()
            found = self._broadcast_ping() if ids is None else None
        if found is not None:
            by_number = models_by_number(self.protocol)
            return [PingResult(i, n, by_number[n].name if n in by_number else None, fw, self.protocol,
                               self.baud) for i, (n, fw) in sorted(found.items())]
        out = []
        for sid in (range(0, 253) if ids is None else ids):
            try:
                res = self.ping(sid)
            except BusOperationError:
                continue  # a garbled reply: someone is there but we could not read it; keep scanning
            if res is not None:
                out.append(res)
        return out

    def read(self, sid: int, register: str) -> int:
        """Read register ``register`` of servo ``sid`` [register units]."""
        reg = self.register(sid, register)
        with self.lock:
            self._check_open()
            reply = self._retry(f"read {register} of servo {sid}", self._read, sid, reg.address, reg.size)
        self._check_status(sid, reply.error, f"read {register}")
        return decode_value(reg, self.table_of(sid).byte_order, reply.data)

    def read_raw(self, sid: int, address: int, size: int) -> bytes:
        """Read ``size`` bytes at ``address`` of servo ``sid`` (no table lookup; for tools and debugging)."""
        with self.lock:
            self._check_open()
            reply = self._retry(f"read {size} bytes at {address} of servo {sid}", self._read, sid, address, size)
        self._check_status(sid, reply.error, f"read {size} bytes at {address}")
        return reply.data

    def write(self, sid: int, register: str, value: int) -> None:
        """Write ``value`` [register units] to register ``register`` of servo ``sid`` and check the status."""
        reg = self.register(sid, register)
        if not reg.writable:
            raise BusError(f"bus {self.name!r}: register {register} of servo {sid} is read-only")
        data = encode_value(reg, self.table_of(sid).byte_order, value)
        with self.lock:
            self._check_open()
            error = self._retry(f"write {register} of servo {sid}", self._write, sid, reg.address, data)
        self._check_status(sid, error, f"write {register}={value}")

    def torque(self, on: bool, ids: Iterable[int] | None = None) -> None:
        """Torque on or off for ``ids`` (default: every configured servo)."""
        for sid in (sorted(self.models) if ids is None else ids):
            self.write(sid, "torque_enable", 1 if on else 0)

    def _groups(self, register: str, ids: Iterable[int]) -> dict[tuple[int, int, str], list[int]]:
        groups: dict[tuple[int, int, str], list[int]] = {}
        for sid in ids:
            reg = self.register(sid, register)
            groups.setdefault((reg.address, reg.size, reg.sign), []).append(sid)
        return groups

    def _plan(self, register: str, ids: tuple[int, ...]) -> list[GroupPlan]:
        """The (address, size) groups of ``register`` for ``ids``, built once per ID list and reused while the
        servos' models stay the same (the frame path asks for the same groups every frame)."""
        key = (register, ids)
        cached = self._plans.get(key)
        if cached is not None and tuple(map(self.models.get, ids)) == cached[0]:
            return cached[1]
        plans = []
        for (address, size, _), group in self._groups(register, ids).items():
            table = self.table_of(group[0])
            models = [self.models[sid] for sid in group]
            plans.append(GroupPlan(address, size, tuple(group), table[register], table.byte_order,
                                   all(m.sync_read for m in models), all(m.fast_sync_read for m in models)))
        if len(self._plans) > 64:
            self._plans.clear()
        self._plans[key] = (tuple(self.models.get(s) for s in ids), plans)
        return plans

    def sync_write(self, register: str, values: Mapping[int, int]) -> None:
        """Write ``values`` (servo ID -> value [register units]) to ``register`` of several servos in one
        Sync Write packet per (address, size) group; no status is returned."""
        with self.lock:
            self._check_open()
            for g in self._plan(register, tuple(values)):
                self._sync_write_packed(g.address, g.size, g.ids, g.pack([values[sid] for sid in g.ids]))

    def _sync_write_packed(self, address: int, size: int, ids: Sequence[int], param: bytes) -> None:
        """One Sync Write of ``param`` (``ID DATA`` per servo); backends with a packet path override this."""
        step = size + 1
        self._sync_write(address, size, {param[i]: param[i + 1:i + step] for i in range(0, len(param), step)})

    def batched(self, on_sent: Callable[[], None] | None = None) -> contextlib.AbstractContextManager[None]:
        """A block whose Sync Write may leave together with the next instruction (backends with a frame
        path: ``SdkBus.batched``); here: nothing is held, ``on_sent`` is not called."""
        return contextlib.nullcontext()

    def sync_read(self, register: str, ids: Iterable[int] | None = None, fast: bool | None = None) -> ReadResult:
        """Read ``register`` of several servos: Fast Sync Read where every model has it (``fast=False``:
        never), Sync Read where they have that, single reads otherwise. A servo that does not answer is listed
        in ``missing``; the others' values are kept. A Fast Sync Read that fails is redone as a normal Sync
        Read, which finds the missing servo."""
        ids = list(sorted(self.models) if ids is None else ids)
        out = ReadResult()
        with self.lock:
            self._check_open()
            for g in self._plan(register, tuple(ids)):
                group = list(g.ids)
                if g.sync_read and len(group) > 1:
                    replies: dict[int, RawReply] = {}
                    missing: dict[int, str] = {}
                    use_fast = g.fast_sync_read and fast is not False
                    try:
                        replies, missing = self._sync_read(g.address, g.size, group, use_fast)
                    except WriteFailedError:
                        raise
                    except BusError as exc:
                        missing = {s: str(exc) for s in group}
                    if use_fast and missing:
                        self.counters.retries += 1
                        try:
                            replies, missing = self._sync_read(g.address, g.size, group, False)
                        except WriteFailedError:
                            raise
                        except BusError as exc:
                            missing = {s: str(exc) for s in group}
                else:
                    replies, missing = {}, {}
                    for sid in group:
                        try:
                            replies[sid] = self._retry(f"read {register} of servo {sid}", self._read, sid,
                                                       g.address, g.size)
                        except WriteFailedError:
                            raise
                        except BusError as exc:
                            missing[sid] = str(exc)
                self._merge(g, replies, missing, out)
        return out

    def bulk_read(self, items: Sequence[tuple[int, str]]) -> dict[tuple[int, str], int | None]:
        """Read several (servo ID, register) pairs — mixed models and registers — in one Bulk Read where
        every model has it (one register per servo per packet), single reads otherwise. Returns
        (id, register) -> value [register units], ``None`` for a servo that did not answer."""
        out: dict[tuple[int, str], int | None] = {}
        pending = list(items)
        with self.lock:
            self._check_open()
            while pending:
                batch: list[tuple[int, str]] = []
                rest: list[tuple[int, str]] = []
                seen: set[int] = set()
                for sid, name in pending:
                    (rest if sid in seen else batch).append((sid, name))
                    seen.add(sid)
                pending = rest
                regs = [(sid, name, self.register(sid, name)) for sid, name in batch]
                if len(batch) > 1 and all(self.models[sid].bulk_read for sid, _ in batch):
                    try:
                        replies, _missing = self._bulk_read([(s, r.address, r.size) for s, _, r in regs])
                    except WriteFailedError:
                        raise
                    except BusError:
                        replies = {}
                else:
                    replies = {}
                    for sid, name, reg in regs:
                        try:
                            replies[sid] = self._retry(f"read {name} of servo {sid}", self._read, sid,
                                                       reg.address, reg.size)
                        except WriteFailedError:
                            raise
                        except BusError:
                            pass
                for sid, name, reg in regs:
                    r = replies.get(sid)
                    if r is None or len(r.data) < reg.size:
                        out[(sid, name)] = None
                        continue
                    if r.error and is_hardware_alarm(self.protocol, r.error):
                        self.alarms[sid] = r.error
                    out[(sid, name)] = decode_value(reg, self.table_of(sid).byte_order, r.data)
        return out

    def _merge(self, g: GroupPlan, replies: Mapping[int, RawReply], missing: Mapping[int, str],
               out: ReadResult) -> None:
        values = g.unpack_all([r.data for r in replies.values()])
        for (sid, reply), value in zip(replies.items(), values):
            if value is None:
                out.missing[sid] = f"short reply ({len(reply.data)} of {g.size} bytes)"
                continue
            if reply.error and is_hardware_alarm(self.protocol, reply.error):
                out.alarms[sid] = reply.error
                self.alarms[sid] = reply.error
            out.values[sid] = value
        for sid, why in missing.items():
            if sid not in out.values:
                out.missing[sid] = why

    def reboot(self, sid: int) -> None:
        """Reboot servo ``sid`` (clears a latched hardware error; RAM returns to defaults, torque off)."""
        with self.lock:
            self._check_open()
            self._retry(f"reboot servo {sid}", self._reboot, sid)
        self.alarms.pop(sid, None)

    def close(self) -> None:
        """Close the port (idempotent)."""
        with self.lock:
            if not self._closed:
                self._closed = True
                OPEN_BUSES.discard(self)
                self._close_port()

    @property
    def closed(self) -> bool:
        """Whether ``close`` was called."""
        return self._closed

    def __enter__(self) -> "Bus":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
