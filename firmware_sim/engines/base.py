"""Shared pieces of the protocol engines: reply emissions, transactions, stream framers."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from firmware_sim.codec import checksum, crc16

if TYPE_CHECKING:
    from firmware_sim.bus import SimBus
    from firmware_sim.servo import SimServo


@dataclass
class Emission:
    """Bytes one servo puts on the line. ``chain``: part of a Fast Sync/Bulk Read chain (a dropped
    link cuts the rest of the chain)."""

    servo: "SimServo"
    data: bytes
    chain: bool = False


@dataclass
class Txn:
    """The outcome of one received instruction packet.

    ``slots`` are sent one after the other; the emissions of one slot leave at the same time
    (several servos with one ID: they collide). ``after`` runs once the replies are built
    (reboot, factory reset).
    """

    t: float
    record: dict[str, Any]
    slots: list[list[Emission]] = field(default_factory=list)
    after: list[Callable[[], None]] = field(default_factory=list)


class Framer:
    """Accumulates received bytes with their arrival times and cuts packets out of the stream.

    A gap longer than ``byte_timeout`` [s] between two bytes discards a partial packet, as the
    firmware's byte-to-byte timer does.
    """

    def __init__(self, byte_timeout: float | None) -> None:
        self.buf = bytearray()
        self.chunks: list[tuple[int, float, float]] = []   # (offset in buf, arrival of its first byte, tb)
        self.byte_timeout = byte_timeout
        self._last = -1e300

    def clear(self) -> None:
        """Drop every byte received so far."""
        self.buf.clear()
        self.chunks.clear()

    def feed(self, data: bytes, t_first: float, tb: float) -> list[tuple[bytes, float]]:
        """Append ``data`` (byte k arrives at ``t_first + k*tb``); return ``(packet, t_end)`` list."""
        if not data:
            return []
        if self.buf and self.byte_timeout is not None and t_first - self._last > self.byte_timeout:
            self.clear()
        self.chunks.append((len(self.buf), t_first, tb))
        self.buf += data
        self._last = t_first + (len(data) - 1) * tb
        out: list[tuple[bytes, float]] = []
        while True:
            got = self._cut()
            if got is None:
                break
            out.append(got)
        return out

    def _time_of(self, i: int) -> float:
        """Arrival time [s] of byte ``i`` of the buffer."""
        for off, t0, tb in reversed(self.chunks):
            if off <= i:
                return t0 + (i - off) * tb
        raise IndexError(i)

    def _drop(self, n: int) -> None:
        if n <= 0:
            return
        del self.buf[:n]
        if not self.buf:
            self.chunks = []
            return
        chunks = []
        start = 0                                   # keep only the last chunk that starts at 0 and those after
        for off, t0, tb in self.chunks:
            if off >= n:
                chunks.append((off - n, t0, tb))
                if off == n:
                    start = len(chunks) - 1
            else:                                   # the chunk's head is dropped: its first kept byte is n
                chunks.append((0, t0 + (n - off) * tb, tb))
                start = len(chunks) - 1
        self.chunks = chunks[start:]

    def _take(self, n: int) -> tuple[bytes, float]:
        pkt = bytes(self.buf[:n])
        t_end = self._time_of(n - 1)
        self._drop(n)
        return pkt, t_end

    def _cut(self) -> tuple[bytes, float] | None:
        raise NotImplementedError


class P2Framer(Framer):
    """Protocol 2.0: header ``FF FF FD 00``, LEN (2 bytes), CRC-16."""

    MAX_LEN = 1024

    def _cut(self) -> tuple[bytes, float] | None:
        buf = self.buf
        while True:
            i = buf.find(b"\xff\xff\xfd")
            if i < 0:
                keep = 2 if buf.endswith(b"\xff\xff") else 1 if buf.endswith(b"\xff") else 0
                self._drop(len(buf) - keep)
                return None
            if i:
                self._drop(i)
            if len(buf) < 4:
                return None
            if buf[3] != 0x00:                  # FF FF FD FD is stuffed data; anything else: garbage
                self._drop(1)
                continue
            if len(buf) < 7:
                return None
            length = buf[5] | buf[6] << 8
            if length < 3 or length > self.MAX_LEN:
                self._drop(1)
                continue
            if len(buf) < 7 + length:
                return None
            return self._take(7 + length)


class P1Framer(Framer):
    """Protocol 1.0 / Feetech: header ``FF FF``, ID, LEN (1 byte), checksum."""

    MAX_LEN = 250

    def _cut(self) -> tuple[bytes, float] | None:
        buf = self.buf
        while True:
            i = buf.find(b"\xff\xff")
            if i < 0:
                keep = 1 if buf.endswith(b"\xff") else 0
                self._drop(len(buf) - keep)
                return None
            if i:
                self._drop(i)
            if len(buf) < 4:
                return None
            if buf[2] == 0xFF:                  # an extra leading FF
                self._drop(1)
                continue
            length = buf[3]
            if length < 2 or length > self.MAX_LEN:
                self._drop(1)
                continue
            if len(buf) < 4 + length:
                return None
            return self._take(4 + length)


def p2_crc_ok(pkt: bytes) -> bool:
    """True when the packet's CRC matches (computed over the stuffed bytes)."""
    return crc16(pkt[:-2]) == (pkt[-2] | pkt[-1] << 8)


def p1_checksum_ok(pkt: bytes) -> bool:
    """True when the Protocol 1.0 / Feetech checksum matches."""
    return checksum(pkt[2:-1]) == pkt[-1]


def record(t: float, protocol: str, instruction: str, ids: list[int], address: int | None = None,
           length: int | None = None, register: str | None = None, values: Any = None,
           ok: bool = True) -> dict[str, Any]:
    """A log record (see API.md, Log)."""
    return {"t": t, "protocol": protocol, "instruction": instruction, "ids": ids, "address": address,
            "length": length, "register": register, "values": values, "ok": ok}


class Engine:
    """A servo-side protocol engine: frames the host's byte stream (``framer_type``) and executes each
    packet on the bus's servos (``process``, one per protocol family)."""

    framer_type: type[Framer]

    def __init__(self, bus: "SimBus", byte_timeout: float | None) -> None:
        self.bus = bus
        self.framer = self.framer_type(byte_timeout)
        self._received: dict[int, tuple[int, int]] = {}
        self._roster: Any = None         # the bus's roster for the packet being executed
        self._t = 0.0                    # reception time [s] of the packet being executed

    def feed(self, data: bytes, t_first: float, tb: float, host_baud: int | None) -> list[Txn]:
        """Bytes from the host (byte k arrives at ``t_first + k*tb``) -> executed transactions."""
        return [self.process(pkt, t, host_baud) for pkt, t in self.framer.feed(data, t_first, tb)]

    def process(self, pkt: bytes, t: float, host_baud: int | None) -> Txn:
        """Execute one framed instruction packet received at ``t`` [s]."""
        raise NotImplementedError

    def _padded_read(self, s: "SimServo", addr: int, length: int) -> bytes:
        """``length`` bytes of ``s``'s memory from ``addr`` at the packet's time; past the table: zeros."""
        s.sync(self._t)
        data = s.mem_read(addr, length)
        return data + bytes(length - len(data))

    def _sync_write_p1(self, txn: Txn, targets, params: bytes, t: float) -> None:
        """Execute a one-byte-framing Sync Write (Dynamixel 1.0, Feetech): ``ADDR L [ID D1..DL]xN``; a
        malformed body is ignored, as the firmware does."""
        if len(params) < 2:
            return
        addr, length, body = params[0], params[1], params[2:]
        if length == 0 or len(body) % (length + 1):
            return
        chunks = {body[k]: body[k + 1:k + 1 + length] for k in range(0, len(body), length + 1)}
        txn.record["ids"] = list(chunks)
        self._describe(txn, addr, length, chunks)
        for s in targets:
            if s.id in chunks:
                s.protocol_write(addr, chunks[s.id], t)

    def _describe(self, txn: Txn, addr: int, length: int, data: dict[int, bytes] | None = None) -> None:
        """Fill the log record's address, length, register name and (decoded) written values."""
        rec = txn.record
        rec["address"], rec["length"] = addr, length
        rec["register"] = self.bus.register_name(rec["ids"][0] if rec["ids"] else None, addr)
        if data is not None:
            rec["values"] = self.bus.decode_values(addr, data)
