"""Dynamixel buses over ``dynamixel_sdk``: Protocol 2.0 (X, MX(2.0)) and Protocol 1.0 (AX).

The SDK's packet handlers frame, stuff and checksum the packets; this module builds the instructions,
collects status packets by ID itself (so a missing servo in a Sync Read costs only its own data), parses
Fast Sync Read segments itself, and never uses ``GroupBulkRead`` (broken for Protocol 1.0) or the SDK's
``readNByteTxRx`` helpers (``IndexError`` on an error status without parameters).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import dynamixel_sdk as dxl

from puppet.bus.base import RawReply
from puppet.bus.frame import P2_MAX_ID, P2_MAX_LEN, SUCCESS, TIMEOUT, fast_segments, parse_p2, unstuff
from puppet.bus.onebyte import OneByteBus
from puppet.bus.sdk import DYNAMIXEL_CODES, SdkBus
from puppet.bus.wire import sync_read_bytes
from puppet.errors import BusOperationError
from puppet.servos.models import ServoModel

# Protocol 2.0 packet indices
P2_ID, P2_LEN_L, P2_LEN_H, P2_INST, P2_ERR, P2_PARAM = 4, 5, 6, 7, 8, 8


class DynamixelBus(SdkBus):
    """Dynamixel Protocol 2.0 bus (see ``Bus`` for the arguments)."""

    family = "dynamixel"
    protocol = 2
    _max_packet = P2_MAX_LEN

    def __init__(self, port: str, baud: int, models: Mapping[int, ServoModel] | None = None,
                 timeout: float = 0.02, retries: int = 2, name: str = "bus") -> None:
        super().__init__(port, baud, models, timeout, retries, name)
        self._open(dxl.PortHandler, dxl.PacketHandler(2.0), DYNAMIXEL_CODES)

    @staticmethod
    def _length(rx: list[int]) -> int:
        return rx[P2_LEN_L] | (rx[P2_LEN_H] << 8)

    def _ping(self, sid: int) -> tuple[int, int | None]:
        tx = [0] * 10
        tx[P2_ID], tx[P2_LEN_L], tx[P2_INST] = sid, 3, dxl.INST_PING
        rx, _ = self._txrx("ping", sid, tx)
        if self._length(rx) < 7:
            raise BusOperationError(f"bus {self.name!r}: ping (servo {sid}): short status")
        return rx[P2_PARAM + 1] | (rx[P2_PARAM + 2] << 8), rx[P2_PARAM + 3]

    def _read(self, sid: int, address: int, size: int) -> RawReply:
        tx = [0] * 14
        tx[P2_ID], tx[P2_LEN_L], tx[P2_INST] = sid, 7, dxl.INST_READ
        tx[P2_PARAM:P2_PARAM + 4] = [address & 0xFF, address >> 8, size & 0xFF, size >> 8]
        rx, error = self._txrx(f"read {size} bytes at {address}", sid, tx)
        n = self._length(rx) - 4
        data = bytes(rx[P2_PARAM + 1:P2_PARAM + 1 + min(n, size)])
        if len(data) < size and not error:
            raise BusOperationError(f"bus {self.name!r}: servo {sid}: short reply ({len(data)} of {size} "
                                    f"bytes)")
        return RawReply(data, error)

    def _write(self, sid: int, address: int, data: bytes) -> int:
        n = len(data)
        tx = [0] * (n + 12)
        tx[P2_ID], tx[P2_LEN_L], tx[P2_LEN_H], tx[P2_INST] = sid, (n + 5) & 0xFF, (n + 5) >> 8, dxl.INST_WRITE
        tx[P2_PARAM], tx[P2_PARAM + 1] = address & 0xFF, address >> 8
        tx[P2_PARAM + 2:P2_PARAM + 2 + n] = list(data)
        _, error = self._txrx(f"write {n} bytes at {address}", sid, tx)
        return error

    def _sync_read(self, address: int, size: int, ids: Sequence[int],
                   fast: bool) -> tuple[dict[int, RawReply], dict[int, str]]:
        ids = list(ids)
        if self.frame_wire:
            self._wire_send("sync read", self._packet_cache().sync_read(address, size, ids, fast))
            deadline = self._deadline((11 + size) * len(ids))       # the SDK's syncReadTx timeout
        else:
            result = self._call("sync read", self._ph.syncReadTx, self._port, address, size, ids, len(ids), fast)
            self._call.check("sync read", result)
        self.counters.bytes_tx += sync_read_bytes(self.protocol, len(ids), size)[0]
        if not self.frame_wire:
            if fast:
                rx, result = self._call("fast sync read", self._ph.rxPacket, self._port, True)
                ok = result == DYNAMIXEL_CODES.success
                return self._split_fast(rx if ok else None, result == DYNAMIXEL_CODES.timeout, size, ids)
            return self._collect("sync read", {sid: size for sid in ids})
        if fast:
            result, raw = self._call("fast sync read", self._wire().receive, parse_p2, 0xFE, deadline)
            return self._split_fast(raw if result == SUCCESS else None, result == TIMEOUT, size, ids)
        receive, expired = self._wire_receiver("sync read", deadline, P2_MAX_ID, parse_p2)
        return self._collect("sync read", {sid: size for sid in ids}, receive, expired)

    def _rx_status(self, what: str) -> tuple[list[int], int]:
        return self._call(what, self._ph.rxPacket, self._port, False)   # False: not a Fast Sync Read

    def _status(self, rx: list[int]) -> tuple[int, list[int], int]:
        return rx[P2_ID], rx[P2_PARAM + 1:P2_PARAM + 1 + self._length(rx) - 4], rx[P2_ERR]

    def _wire_status(self, rx: bytes) -> tuple[int, bytes, int]:
        if b"\xff\xff\xfd\xfd" in rx:
            rx = unstuff(rx)
        return rx[P2_ID], rx[P2_PARAM + 1:P2_PARAM + 1 + (rx[P2_LEN_L] | (rx[P2_LEN_H] << 8)) - 4], rx[P2_ERR]

    def _split_fast(self, rx: bytes | list[int] | None, timed_out: bool, size: int,
                    ids: list[int]) -> tuple[dict[int, RawReply], dict[int, str]]:
        """One combined Fast Sync Read status (ID 0xFE; ``None``: none arrived intact): segments ERR ID DATA
        CRC, in any order."""
        self.counters.transactions += 1
        if rx is None or rx[P2_ID] != 0xFE:
            why = "no reply" if timed_out else "corrupt combined reply"
            return {}, {sid: why for sid in ids}
        self.counters.bytes_rx += len(rx)
        replies: dict[int, RawReply] = {}
        errors: dict[int, str] = {}
        wanted = set(ids)
        for err, sid, data, crc_ok in fast_segments(bytes(rx), size):
            if crc_ok and sid in wanted and sid not in replies:
                if err & 0x7F:
                    # an error number (not the alert bit): the segment's data is padding, not a value; a
                    # normal Sync Read reports such a servo missing, and so does this
                    errors[sid] = f"status error {err & 0x7F} in its fast sync read segment"
                else:
                    replies[sid] = RawReply(data, err)
        return replies, {sid: errors.get(sid, "absent from the fast sync read reply")
                         for sid in ids if sid not in replies}

    def _bulk_read(self, items: Sequence[tuple[int, int, int]]) -> tuple[dict[int, RawReply], dict[int, str]]:
        param: list[int] = []
        for sid, address, size in items:
            param += [sid, address & 0xFF, address >> 8, size & 0xFF, size >> 8]
        result = self._call("bulk read", self._ph.bulkReadTx, self._port, param, len(param), False)
        self._call.check("bulk read", result)
        self.counters.bytes_tx += len(param) + 10
        return self._collect("bulk read", {sid: size for sid, _, size in items})

    def _reboot(self, sid: int) -> None:
        result, error = self._call("reboot", self._ph.reboot, self._port, sid)
        self._call.check(f"reboot (servo {sid})", result)
        self.counters.transactions += 1
        self._check_status(sid, error, "reboot")

    def _factory_reset(self, sid: int, option: int) -> int:
        """Factory Reset with ``option`` (0xFF all, 0x01 all but ID, 0x02 all but ID and baud); the error."""
        with self.lock:
            self._check_open()
            result, error = self._call("factory reset", self._ph.factoryReset, self._port, sid, option)
            self._call.check(f"factory reset (servo {sid})", result)
        self.counters.transactions += 1
        return int(error)

    def _broadcast_ping(self) -> dict[int, tuple[int, int | None]] | None:
        found, result = self._call("broadcast ping", self._ph.broadcastPing, self._port)
        self.counters.transactions += 1
        if result == DYNAMIXEL_CODES.corrupt and not found:
            return None  # garbled (e.g. collisions): fall back to pinging one ID at a time
        return {int(i): (int(v[0]), int(v[1])) for i, v in (found or {}).items()}


class Dynamixel1Bus(OneByteBus):
    """Dynamixel Protocol 1.0 bus (AX). No Sync Read in the protocol; Bulk Read is sent with the packet
    handler's own ``bulkReadTx`` (``GroupBulkRead`` raises ``TypeError`` on Protocol 1.0)."""

    family = "dynamixel"
    protocol = 1
    model_address = 0
    firmware_address = 2

    def __init__(self, port: str, baud: int, models: Mapping[int, ServoModel] | None = None,
                 timeout: float = 0.02, retries: int = 2, name: str = "bus") -> None:
        super().__init__(port, baud, models, timeout, retries, name)
        self._open(dxl.PortHandler, dxl.PacketHandler(1.0), DYNAMIXEL_CODES)

    def _factory_reset(self, sid: int, option: int) -> int:
        """Protocol 1.0 Factory Reset (no option: ID and baud are reset too); the status error byte."""
        with self.lock:
            self._check_open()
            result, error = self._call("factory reset", self._ph.factoryReset, self._port, sid)
            self._call.check(f"factory reset (servo {sid})", result)
        self.counters.transactions += 1
        return int(error)

    def _bulk_read(self, items: Sequence[tuple[int, int, int]]) -> tuple[dict[int, RawReply], dict[int, str]]:
        param: list[int] = []
        for sid, address, size in items:
            param += [size, sid, address]
        result = self._call("bulk read", self._ph.bulkReadTx, self._port, param, len(param))
        self._call.check("bulk read", result)
        self.counters.bytes_tx += len(param) + 7
        return self._collect("bulk read", {sid: size for sid, _, size in items})
