"""Containment of vendor-SDK failures: integer result codes and stray exceptions become ``PuppetError``s.

Both SDKs raise builtin exceptions on some replies (``IndexError`` on an error status without parameters,
``TypeError`` in Protocol 1.0 bulk read) and leave ``port.is_using`` stuck at True when an exception
escapes, which makes every later call fail with "port busy". ``SdkCall`` clears that flag after every call
and turns any exception into a ``BusOperationError`` naming the bus and the operation.
"""
from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import serial

from puppet.bus.base import OPEN_BUSES, Bus, RawReply, WriteFailedError
from puppet.bus.frame import CORRUPT, ONEBYTE_MAX_LEN, TIMEOUT, PacketCache, Wire, parse_onebyte
from puppet.bus.port import make_port_handler
from puppet.bus.wire import sync_write_bytes
from puppet.errors import BusError, BusOperationError, BusTimeoutError, PuppetError


@dataclass(frozen=True)
class ResultCodes:
    """The integer result codes of one SDK."""

    success: int
    timeout: int
    corrupt: int
    busy: int
    tx_error: int


DYNAMIXEL_CODES = ResultCodes(success=0, timeout=-3001, corrupt=-3002, busy=-1000, tx_error=-2000)
SCSERVO_CODES = ResultCodes(success=0, timeout=-6, corrupt=-7, busy=-1, tx_error=-4)


class SdkCall:
    """Runs SDK calls for one bus: guards exceptions and translates result codes."""

    def __init__(self, bus_name: str, port_name: str, port_handler: Any, codes: ResultCodes,
                 timeout: float) -> None:
        self.bus_name, self.port_name = bus_name, port_name
        self.port = port_handler
        self.codes = codes
        self.timeout = timeout
        self.before: Callable[[], None] | None = None     # runs first (the bus sends what it holds)

    def __call__(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)``; any exception becomes ``BusOperationError``; ``port.is_using`` is always reset."""
        try:
            if self.before is not None:
                self.before()
            return fn(*args)
        except PuppetError:
            raise
        except (serial.SerialException, OSError) as exc:
            raise BusOperationError(f"bus {self.bus_name!r}: {what}: port {self.port_name} failed: "
                                    f"{exc}") from None
        except Exception as exc:  # the SDKs' own bugs (IndexError, TypeError, ...)
            raise BusOperationError(f"bus {self.bus_name!r}: {what}: vendor SDK failed "
                                    f"({type(exc).__name__}: {exc})") from None
        finally:
            self.port.is_using = False

    def check(self, what: str, result: int) -> None:
        """Raise for a non-success result code."""
        if result == self.codes.success:
            return
        if result == self.codes.timeout:
            raise BusTimeoutError(f"bus {self.bus_name!r}: {what}: no reply within "
                                  f"{1000 * self.timeout:.0f} ms")
        if result == self.codes.corrupt:
            raise BusOperationError(f"bus {self.bus_name!r}: {what}: corrupt reply (bad CRC/checksum or "
                                    f"truncated)")
        raise BusOperationError(f"bus {self.bus_name!r}: {what}: SDK result {result}")


class SdkBus(Bus):
    """A ``Bus`` whose transactions go through a vendor SDK packet handler: subclasses call ``_open`` from
    their ``__init__``, which sets ``self._ph`` (packet handler), ``self._port`` (port handler) and
    ``self._call`` (``SdkCall``).

    The frame's packets — Sync Write and (Fast) Sync Read — take the lean path of ``puppet.bus.frame`` (the
    same bytes, one system call each) unless ``frame_wire`` is False, which sends them through the SDK."""

    _ph: Any
    _port: Any
    _call: SdkCall
    #: Sync Write / (Fast) Sync Read through ``puppet.bus.frame`` (False: through the vendor SDK)
    frame_wire: bool = True
    _max_packet: int = ONEBYTE_MAX_LEN
    _wire_obj: Wire | None = None
    _packets: PacketCache | None = None
    _holding = False
    _held = b""
    _on_sent: Callable[[], None] | None = None

    @contextlib.contextmanager
    def batched(self, on_sent: Callable[[], None] | None = None) -> Iterator[None]:
        """Within the block, a Sync Write on the frame path is held and leaves in one write together with
        the next instruction (the frame's Sync Read): one system call and one wake-up of the other end
        instead of two. Whatever is still held leaves when the block ends, and before any other transaction.
        ``on_sent()`` is called right after the write that carried the held packets returned.

        On a port that delivers synchronously (``Wire.synchronous``: the in-process simulator, whose ``write``
        returns only after the bus has taken and executed the bytes) the held packets leave in a write of
        their own just before the next instruction, so ``on_sent()`` comes once the bus has the goals, not
        after it has also answered the read (in-process there is no system call or wake-up to save).

        Why that stamp is a safe bound for the send-time slew cap (``SafetyLayer.sent``): the cap lets frame
        k step ``max_velocity * (t_k - s)``, ``t_k`` its time (taken before its goals exist, so they arrive at
        ``a_k >= t_k``) and ``s`` this callback's time for frame k-1. The bus takes frame k-1's goals inside
        the write (on the runtime's own clock), so their arrival ``a`` is before it returns: ``s >= a``, and
        ``t_k - s <= a_k - a`` — no step exceeds ``max_velocity`` times the time between the two frames'
        arrivals, however long the write is held up (pre-empted) before or after the bus took the bytes.
        With simulated wire time both arrivals lag their writes by the same packet time, which cancels. On
        every other port the bytes reach the servos after ``write`` returns and ``s`` stays the return of
        the one write that carries goals and read together."""
        with self.lock:
            if not self.frame_wire or self._holding:
                yield
                return
            self._holding, self._on_sent = True, on_sent
            try:
                yield
            finally:
                self._holding = False
                try:
                    self._call("sync write", lambda: None)      # sends what is held (``before``)
                finally:
                    self._held, self._on_sent = b"", None

    def _flush_held(self) -> None:
        """Send held packets now (before any other transaction)."""
        if self._held:
            packet, self._held = self._held, b""
            try:
                self._wire().send(packet)
            except (serial.SerialException, OSError) as exc:
                raise WriteFailedError(f"bus {self.name!r}: sync write: port {self.port} failed: {exc}") from None
            self._sent_held()

    def _sent_held(self) -> None:
        callback, self._on_sent = self._on_sent, None
        if callback is not None:
            callback()

    def _wire(self) -> Wire:
        """The raw I/O of the open port (rebuilt when the SDK reopened its serial object)."""
        w = self._wire_obj
        if w is None or w.ser is not self._port.ser:
            w = self._wire_obj = Wire(self._port.ser)
        return w

    def _packet_cache(self) -> PacketCache:
        if self._packets is None:
            self._packets = PacketCache(self.protocol)
        return self._packets

    def _wire_send(self, what: str, packet: bytes) -> None:
        """Send one instruction on the lean path (the SDK's length check, its error containment)."""
        if len(packet) > self._max_packet:
            self._call.check(what, self._call.codes.tx_error)
        if self._held:
            wire = self._wire()
            if wire.synchronous:                         # in-process: the held goals leave on their own
                held, self._held = self._held, b""
                self._send_held(wire, held)
            else:                                        # the held Sync Write leaves with this packet
                packet, self._held = self._held + packet, b""
                self._send_held(wire, packet)
                return
        self._call(what, self._wire().send, packet)

    def _send_held(self, wire: Wire, packet: bytes) -> None:
        """One write carrying the held goals (``packet`` may end with the next instruction), then
        ``on_sent``."""
        try:
            self._call("sync write", wire.send, packet)
        except BusError as exc:         # the goals' write failed: never reported as a read's missing servos
            raise WriteFailedError(str(exc)) from None
        self._sent_held()

    def _deadline(self, packet_length: int) -> float:
        """When a reply of ``packet_length`` bytes times out (the SDK port's ``setPacketTimeout``, armed now):
        its wire time plus the bus timeout, on ``time.perf_counter``."""
        port = self._port
        return time.perf_counter() + (port.tx_time_per_byte * packet_length + port.timeout_ms) / 1000.0

    def _wire_status(self, rx: bytes) -> tuple[int, bytes, int]:
        """A received status packet's (ID, parameter bytes, error byte) (one-byte-length framing here)."""
        return rx[2], rx[5:5 + rx[3] - 2], rx[4]

    def _wire_receiver(self, what: str, deadline: float, max_id: int = 0xFD, parse: Any = parse_onebyte):
        """``(receive, expired)`` for ``_collect`` on the lean path."""
        wire = self._wire()

        def receive(_what: str) -> tuple[bytes, str]:
            result, rx = self._call(what, wire.receive, parse, max_id, deadline)
            return rx, result

        return receive, lambda: time.perf_counter() > deadline

    def _open(self, sdk_port_handler: type, packet_handler: Any, codes: ResultCodes) -> None:
        """Open the port (``make_port_handler``) and set ``_port``, ``_ph`` and ``_call``. A bus whose port
        cannot be opened is marked closed, so it is not left registered as an open bus."""
        try:
            self._port = make_port_handler(sdk_port_handler, self.port, self.baud, self.timeout)
        except BaseException:
            self._closed = True
            OPEN_BUSES.discard(self)
            raise
        self._ph = packet_handler
        self._call = SdkCall(self.name, self.port, self._port, codes, self.timeout)
        self._call.before = self._flush_held

    def _close_port(self) -> None:
        self._call("close", self._port.closePort)

    def set_line_baud(self, baud: int) -> None:
        """Re-time the open port to ``baud`` [bit/s] without reopening it (bring-up: follow a servo whose
        baud was just changed, or scan several rates on one open port)."""
        with self.lock:
            self._check_open()
            self._call("set baud", setattr, self._port.ser, "baudrate", int(baud))
            self._port.baudrate = int(baud)
            self._port.tx_time_per_byte = (1000.0 / int(baud)) * 10.0
            self.baud = int(baud)

    def stray_bytes(self, wait: float) -> int:
        """Bytes that arrive within ``wait`` [s] after the last reply was taken (a second servo answering
        to the same ID with another return delay shows up here)."""
        time.sleep(wait)
        with self.lock:
            self._check_open()
            return int(self._call("in waiting", self._port.getBytesAvailable))

    def _tx_only(self, what: str, txpacket: list[int]) -> None:
        """Send one instruction that gets no status (broadcast, restart)."""
        result = self._call(what, self._ph.txPacket, self._port, txpacket)
        self._call.check(what, result)
        self.counters.transactions += 1
        self.counters.bytes_tx += len(txpacket)

    def _txrx(self, what: str, sid: int, txpacket: list[int]) -> tuple[list[int], int]:
        """One instruction/status exchange: the status packet (list of bytes) and its error byte."""
        rx, result, error = self._call(what, self._ph.txRxPacket, self._port, txpacket)
        self._call.check(f"{what} (servo {sid})", result)
        self.counters.transactions += 1
        self.counters.bytes_tx += len(txpacket)
        if rx is None:
            raise BusOperationError(f"bus {self.name!r}: {what} (servo {sid}): no status returned")
        self.counters.bytes_rx += len(rx)
        return rx, error

    def _rx_status(self, what: str) -> tuple[list[int], int]:
        """Receive one status packet: (its bytes, the SDK result code)."""
        return self._call(what, self._ph.rxPacket, self._port)

    def _status(self, rx: list[int]) -> tuple[int, list[int], int]:
        """A status packet's (ID, parameter bytes, error byte) (framing-specific)."""
        raise NotImplementedError

    def _collect(self, what: str, sizes: Mapping[int, int], receive: Any = None,
                 expired: Any = None) -> tuple[dict[int, RawReply], dict[int, str]]:
        """Read status packets until every ID in ``sizes`` (ID -> data size) answered or the timeout armed at
        the instruction expires; packets are attributed by their ID, so one missing servo does not cost the
        others' data. ``receive``/``expired``: the lean path's (``_wire_receiver``), else the SDK's. Returns
        (replies by ID, missing ID -> reason)."""
        replies: dict[int, RawReply] = {}
        pending = dict(sizes)
        last = "no reply"
        lean = receive is not None
        while pending:
            if lean:
                rx, result = receive(what)
                timeout, ok = result == TIMEOUT, result != CORRUPT
            else:
                rx, result = self._rx_status(what)
                timeout, ok = result == self._call.codes.timeout, result == self._call.codes.success
            if timeout:
                last = f"no reply within {1000 * self.timeout:.0f} ms"
                break
            if not ok:
                self.counters.corrupt += 1
                last = "corrupt reply"
                if (expired() if lean else self._port.isPacketTimeout()):
                    break
                continue
            self.counters.bytes_rx += len(rx)
            sid, params, error = self._wire_status(rx) if lean else self._status(rx)
            if sid in pending:
                replies[sid] = RawReply(bytes(params[:pending.pop(sid)]), error)
        self.counters.transactions += 1
        if pending:
            self.counters.timeouts += 1
        return replies, {sid: last for sid in pending}

    def _sync_write(self, address: int, size: int, data: Mapping[int, bytes]) -> None:
        """One broadcast Sync Write of ``size`` bytes at ``address``: servo ID -> its data bytes."""
        self._sync_write_packed(address, size, list(data), b"".join(bytes((sid,)) + bytes(b)
                                                                   for sid, b in data.items()))

    def _sync_write_packed(self, address: int, size: int, ids: Sequence[int], param: bytes) -> None:
        """One broadcast Sync Write of ``param`` (``ID DATA`` per servo, ``size`` data bytes each)."""
        if self.frame_wire:
            packet = self._packet_cache().sync_write(address, size, param)
            if self._holding and len(packet) <= self._max_packet:
                self._held += packet
            else:
                self._wire_send("sync write", packet)
        else:
            result = self._call("sync write", self._ph.syncWriteTxOnly, self._port, address, size, list(param),
                                len(param))
            self._call.check("sync write", result)
        self.counters.transactions += 1
        self.counters.bytes_tx += sync_write_bytes(self.protocol, len(ids), size)
