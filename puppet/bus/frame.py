"""The frame's hot path on the wire: Sync Write and (Fast) Sync Read packets built and parsed here, written
and read with one system call each on the open port, without the vendor SDK's per-byte Python.

Every packet is byte-identical to the one the SDK's packet handler sends (``tests/bus/test_frame_wire.py``
compares them), with one deliberate difference: a Protocol 2.0 instruction whose parameters contain
``FF FF FD`` is byte-stuffed as the Protocol 2.0 e-Manual requires (dynamixel_sdk 4.1.0's ``txPacket``
computes the stuffed packet and then sends the unstuffed one). Replies are parsed exactly as the SDK's
``rxPacket`` does (header search, the same validity checks, the same timeout per transaction), so a
timeout, a CRC error, a partial reply or a missing servo ends the same way as through the SDK.

Used by the backends' ``_sync_write``/``_sync_read`` (``DynamixelBus``, ``FeetechBus``); everything else on a
bus (ping, read, write, bulk read, reboot, scan...) still goes through the vendor SDK.
"""
from __future__ import annotations

import errno
import math
import os
import select
import struct
import termios
import time
from collections.abc import Sequence
from typing import Any

import serial

#: outcome of a parse step / a receive
OK, BAD, MORE = 0, 1, 2
SUCCESS, TIMEOUT, CORRUPT = "success", "timeout", "corrupt"

P2_MAX_LEN = 1024           # dynamixel_sdk TXPACKET_MAX_LEN / RXPACKET_MAX_LEN (Protocol 2.0)
ONEBYTE_MAX_LEN = 250       # Protocol 1.0 / scservo_sdk
P2_MAX_ID = 0xFC            # highest ID the SDK accepts in a status; 0xFE for the combined Fast Sync Read one


# ---------------------------------------------------------------------------------------------- CRC-16
def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        table.append(crc)
    return table


CRC_TABLE = _crc_table()            # the SDK's crc_table (CRC-16/BUYPASS, poly 0x8005, MSB first)
_T16: list[int] = []                # state after feeding two bytes from state 0: T16[(b0 << 8) | b1]


def _t16() -> list[int]:
    if not _T16:
        t = CRC_TABLE
        out = [0] * 65536
        for x in range(65536):
            c = t[x >> 8]
            out[x] = ((c << 8) & 0xFFFF) ^ t[((c >> 8) ^ x) & 0xFF]
        _T16[:] = out
    return _T16


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16 of ``data`` continuing from ``crc`` (the SDK's ``updateCRC``), two bytes per table lookup:
    for a 16-bit CRC fed MSB first, the state after two bytes is ``T16[state ^ word]``."""
    n = len(data)
    t = _T16 or _t16()
    if n >= 2:
        for w in struct.unpack_from(f">{n >> 1}H", data):
            crc = t[crc ^ w]
    if n & 1:
        crc = ((crc << 8) & 0xFFFF) ^ CRC_TABLE[((crc >> 8) ^ data[n - 1]) & 0xFF]
    return crc


def fast_segments(raw: bytes, size: int) -> list[tuple[int, int, bytes, bool]]:
    """The segments of a combined Fast Sync Read status ``raw`` (``size`` data bytes each, from index 8):
    ``(error, id, data, crc_ok)``. Each segment's CRC covers every byte of the packet before it (earlier
    CRCs included), so a segment garbled on the wire fails its own check even when a later servo's CRC,
    computed over what it saw, makes the packet's final CRC good."""
    stride = size + 4
    count = (len(raw) - 8) // stride
    if count <= 0:
        return []
    segs = list(struct.iter_unpack(f"<BB{size}sH", memoryview(raw)[8:8 + count * stride]))
    crcs: list[int] = []
    if size & 1:
        crc, done = 0, 0
        for k in range(count):
            crc_at = 8 + k * stride + 2 + size
            crc = crc16(memoryview(raw)[done:crc_at], crc)
            crcs.append(crc)
            done = crc_at
    else:
        t = _T16 or _t16()
        words = struct.unpack_from(f">{(8 + count * stride) >> 1}H", raw)
        crc, w, end = 0, 0, (10 + size) >> 1
        per = stride >> 1
        for _ in range(count):
            for x in words[w:end]:
                crc = t[crc ^ x]
            crcs.append(crc)
            w, end = end, end + per
    return [(e, sid, data, c == crc) for (e, sid, data, c), crc in zip(segs, crcs)]


# ---------------------------------------------------------------------------------------------- packets
def stuff(body: bytes) -> bytes:
    """Protocol 2.0 byte stuffing of INST..last parameter: an ``FD`` after every ``FF FF FD``."""
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-2] == 0xFF and out[-3] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(packet: bytes) -> bytes:
    """A received Protocol 2.0 status packet with the stuffing removed and LEN corrected (the SDK's
    ``removeStuffing``: the first ``FD`` of every ``FF FF FD FD`` in INST..last parameter goes)."""
    p = list(packet)
    n_in = p[5] | (p[6] << 8)
    n_out = n_in
    out = p[:7]
    for i in range(7, 7 + n_in - 2):
        if p[i] == 0xFD and p[i + 1] == 0xFD and p[i - 1] == 0xFF and p[i - 2] == 0xFF:
            n_out -= 1
        else:
            out.append(p[i])
    out += p[7 + n_in - 2:7 + n_in]
    out[5], out[6] = n_out & 0xFF, n_out >> 8
    return bytes(out)


def p2_packet(sid: int, body: bytes) -> bytes:
    """A Protocol 2.0 instruction: header, ``sid``, LEN, ``body`` (INST + parameters, stuffed here), CRC."""
    if b"\xff\xff\xfd" in body:
        body = stuff(body)
    n = len(body) + 2
    head = b"\xff\xff\xfd\x00" + bytes((sid, n & 0xFF, n >> 8))
    crc = crc16(body, crc16(head))
    return head + body + bytes((crc & 0xFF, crc >> 8))


def onebyte_packet(sid: int, body: bytes) -> bytes:
    """A Protocol 1.0 / Feetech instruction: ``FF FF ID LEN body CHK`` (``body`` = INST + parameters)."""
    n = len(body) + 1
    chk = ~(sid + n + sum(body)) & 0xFF
    return b"\xff\xff" + bytes((sid, n)) + body + bytes((chk,))


class PacketCache:
    """Instruction packets of one protocol: Sync Read packets whole (they depend only on the ID list),
    Sync Write headers with their CRC state."""

    def __init__(self, protocol: int | str) -> None:
        self.p2 = protocol == 2
        self._reads: dict[tuple[int, int, tuple[int, ...], bool], bytes] = {}
        self._heads: dict[tuple[int, int, int], tuple[bytes, int]] = {}

    def sync_read(self, address: int, size: int, ids: Sequence[int], fast: bool) -> bytes:
        """The Sync Read (or Fast Sync Read, 0x8A) instruction for ``ids``."""
        key = (address, size, tuple(ids), fast)
        pkt = self._reads.get(key)
        if pkt is None:
            if len(self._reads) > 256:
                self._reads.clear()
            if self.p2:
                body = bytes((0x8A if fast else 0x82, address & 0xFF, address >> 8, size & 0xFF, size >> 8, *ids))
                pkt = p2_packet(0xFE, body)
            else:
                pkt = onebyte_packet(0xFE, bytes((0x82, address, size, *ids)))
            self._reads[key] = pkt
        return pkt

    def sync_write(self, address: int, size: int, param: bytes) -> bytes:
        """The Sync Write instruction with ``param`` (``ID DATA`` per servo, ``size`` data bytes each)."""
        n = len(param)
        if not self.p2:
            length = n + 4
            head = b"\xff\xff\xfe" + bytes((length, 0x83, address, size))
            return head + param + bytes((~(0xFE + length + 0x83 + address + size + sum(param)) & 0xFF,))
        if b"\xff\xff\xfd" in param:
            # stuffing (rare: only values with FF FF FD in their bytes; SZ_H, the byte before, is never FF)
            return p2_packet(0xFE, bytes((0x83, address & 0xFF, address >> 8, size & 0xFF, size >> 8)) + param)
        key = (address, size, n)
        cached = self._heads.get(key)
        if cached is None:
            length = n + 7
            head = b"\xff\xff\xfd\x00\xfe" + bytes((length & 0xFF, length >> 8, 0x83, address & 0xFF, address >> 8,
                                                    size & 0xFF, size >> 8))
            cached = self._heads[key] = (head, crc16(head))
        head, state = cached
        crc = crc16(param, state)
        return head + param + bytes((crc & 0xFF, crc >> 8))


# ---------------------------------------------------------------------------------------------- parsing
def parse_p2(buf: bytearray, pos: int, max_id: int) -> tuple[int, int, int]:
    """One step of dynamixel_sdk's Protocol 2.0 ``rxPacket`` over ``buf[pos:]``: ``(OK, start, end)`` for a
    packet with a good CRC, ``(BAD, start, end)`` for one with a bad CRC (consumed, as the SDK does), or
    ``(MORE, start, need)``: wait for ``need`` bytes from ``start`` (garbage before ``start`` dropped).
    ``buf[start:end]`` is what the SDK's ``rxPacket`` returns: the packet, plus what it had read beyond a
    packet shorter than its 11-byte minimum."""
    end = len(buf)
    while True:
        if end - pos < 11:
            return MORE, pos, 11
        i = pos
        while True:
            i = buf.find(b"\xff\xff\xfd", i, end - 1)       # the byte after the header must exist
            if i < 0 or buf[i + 3] != 0xFD:
                break
            i += 1
        if i != pos:
            # the SDK drops what precedes a header; without one it keeps the last 4 bytes
            pos = i if i >= 0 else end - 4
            continue
        length = buf[pos + 5] | (buf[pos + 6] << 8)
        if buf[pos + 3] != 0 or buf[pos + 4] > max_id or length > P2_MAX_LEN or buf[pos + 7] != 0x55:
            pos += 1
            continue
        wait = length + 7
        if end - pos < wait:
            return MORE, pos, wait
        crc_at = pos + wait - 2
        good = crc16(memoryview(buf)[pos:crc_at]) == buf[crc_at] | (buf[crc_at + 1] << 8)
        # the SDK has read at least 11 bytes by now and keeps (or drops) all of them with this packet
        return (OK if good else BAD), pos, pos + max(wait, 11)


def parse_onebyte(buf: bytearray, pos: int, max_id: int = 0xFD) -> tuple[int, int, int]:
    """One step of the Protocol 1.0 / scservo_sdk ``rxPacket`` over ``buf[pos:]`` (see ``parse_p2``)."""
    end = len(buf)
    while True:
        if end - pos < 6:
            return MORE, pos, 6
        i = buf.find(b"\xff\xff", pos, end)
        if i != pos:
            pos = i if i >= 0 else end - 2
            continue
        length = buf[pos + 3]
        if buf[pos + 2] > max_id or length > ONEBYTE_MAX_LEN or buf[pos + 4] > 0x7F:
            pos += 1
            continue
        wait = length + 4
        if end - pos < wait:
            return MORE, pos, wait
        good = (~sum(memoryview(buf)[pos + 2:pos + wait - 1])) & 0xFF == buf[pos + wait - 1]
        return (OK if good else BAD), pos, pos + max(wait, 6)     # at least 6 bytes read (see parse_p2)


# ---------------------------------------------------------------------------------------------- port I/O
class Wire:
    """Raw I/O on an open pyserial port (``ser``): writes and reads with one system call each where the port
    has a file descriptor (device paths, ptys), through pyserial's ``read``/``write`` otherwise (``sim://``,
    ``socket://``). Received bytes wait in ``buf`` from ``pos`` on.

    ``synchronous``: the port hands written bytes to the bus inside ``write`` (the in-process simulator,
    ``sim://``): when ``send`` returns, the bus has taken and acted on them. On every other port ``send``
    returns once the bytes are queued (kernel buffer, socket) and they reach the servos afterwards."""

    def __init__(self, ser: Any) -> None:
        self.ser = ser
        self.synchronous = str(getattr(ser, "port", "") or "").startswith("sim://")
        fd = getattr(ser, "fd", None)
        self.fd: int | None = fd if isinstance(fd, int) and type(ser).__module__.startswith("serial.serialposix") \
            else None
        self._poll: Any = None
        if self.fd is not None:
            self._poll = select.poll()
            self._poll.register(self.fd, select.POLLIN | select.POLLPRI)
        self.buf = bytearray()
        self.pos = 0

    def send(self, packet: bytes) -> None:
        """Discard unread input (a late reply is never taken for the next one) and write ``packet``."""
        self.buf.clear()
        self.pos = 0
        fd = self.fd
        if fd is None:
            self.ser.reset_input_buffer()
            if self.ser.write(packet) != len(packet):
                raise serial.SerialException("write returned short")
            return
        termios.tcflush(fd, termios.TCIFLUSH)
        view = memoryview(packet)
        while view:
            try:
                n = os.write(fd, view)
            except BlockingIOError:
                select.select([], [fd], [], None)
                continue
            view = view[n:]

    def fill(self, deadline: float, want: int) -> bool:
        """Wait until bytes arrive (at most until ``deadline``, ``time.perf_counter`` seconds) and append
        them to ``buf``; ``want``: how many more bytes the parser needs. False when nothing arrived in time."""
        left = deadline - time.perf_counter()
        if self.fd is None:
            ser = self.ser
            saved = ser.timeout
            ser.timeout = left if left > 0 else 0
            try:
                data = ser.read(max(want, 1))
            finally:
                ser.timeout = saved
            if not data:
                return False
            self.buf += data
            return True
        try:
            if not self._poll.poll(math.ceil(left * 1000.0) if left > 0 else 0):
                return False
            data = os.read(self.fd, 4096)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EALREADY, errno.EWOULDBLOCK, errno.EINPROGRESS, errno.EINTR):
                return True
            raise serial.SerialException(f"read failed: {exc}") from None
        if not data:
            raise serial.SerialException("device reports readiness to read but returned no data (device "
                                         "disconnected or multiple access on port?)")
        self.buf += data
        return True

    def receive(self, parse: Any, max_id: int, deadline: float) -> tuple[str, bytes]:
        """The next status packet (the SDK's ``rxPacket`` over ``parse``): ``(SUCCESS, packet)``, or
        ``(CORRUPT, b"")`` for a bad CRC/checksum or a partial packet at the deadline, ``(TIMEOUT, b"")`` when
        nothing arrived. Bytes already received are parsed even after the deadline, as the SDK does."""
        buf = self.buf
        while True:
            state, start, end = parse(buf, self.pos, max_id)
            if state != MORE:
                packet = bytes(buf[start:end]) if state == OK else b""
                self.pos = end
                if end > 4096:          # a long stream of packets: drop what was taken
                    del buf[:end]
                    self.pos = 0
                return (SUCCESS, packet) if state == OK else (CORRUPT, b"")
            self.pos = start
            had = len(buf)
            got = self.fill(deadline, start + end - had) and len(buf) > had
            if not got and time.perf_counter() >= deadline:
                partial = len(buf) > start
                self.pos = len(buf)         # the SDK drops a partial packet with its timeout
                return (CORRUPT if partial else TIMEOUT), b""
