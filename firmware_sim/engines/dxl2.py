"""Dynamixel Protocol 2.0, servo side: every instruction of the e-manual, status errors, alert bit,
Status Return Level, broadcast rules, Fast Sync/Bulk Read chains."""
from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

from firmware_sim.codec import BROADCAST, crc16, crc_table16, p2_fast_status, p2_status, unstuff
from firmware_sim.engines.base import Emission, Engine, P2Framer, Txn, p2_crc_ok, record
from firmware_sim.servo import ACCESS, LENGTH, LIMIT, RANGE

if TYPE_CHECKING:
    from firmware_sim.servo_dxl2 import DxlServo

RESULT_FAIL, INSTRUCTION, CRC, DATA_RANGE, DATA_LENGTH, DATA_LIMIT, ACCESS_ERR = 1, 2, 3, 4, 5, 6, 7
_ERR = {None: 0, LENGTH: DATA_LENGTH, ACCESS: ACCESS_ERR, RANGE: DATA_RANGE, LIMIT: DATA_LIMIT}

NAMES = {0x01: "ping", 0x02: "read", 0x03: "write", 0x04: "reg_write", 0x05: "action",
         0x06: "factory_reset", 0x08: "reboot", 0x10: "clear", 0x20: "backup", 0x82: "sync_read",
         0x83: "sync_write", 0x8A: "fast_sync_read", 0x92: "bulk_read", 0x93: "bulk_write",
         0x9A: "fast_bulk_read"}
_CLEAR_KEY = bytes([0x01, 0x44, 0x58, 0x4C, 0x22])
_BACKUP_KEY = bytes([0x43, 0x54, 0x52, 0x4C])
READ_LIKE = (0x02, 0x82, 0x8A, 0x92, 0x9A)
PROTOCOL = "dynamixel2"
_LINK4 = struct.Struct("<BB4sH")          # a Fast Sync Read link of 4 data bytes: ERR ID DATA CRC
_CRC = struct.Struct("<H")


class Dxl2Engine(Engine):
    """Parses the host byte stream and executes instructions on the bus's servos."""

    framer_type = P2Framer

    def __init__(self, bus, byte_timeout: float | None) -> None:
        super().__init__(bus, byte_timeout)
        self._handlers = {inst: getattr(self, f"_{name}") for inst, name in NAMES.items()}

    # ------------------------------------------------------------------ dispatch
    def process(self, pkt: bytes, t: float, host_baud: int | None) -> Txn:
        dev_id = pkt[4]
        self._t = t
        roster = self._roster = self.bus.roster(host_baud, t)
        listeners: list["DxlServo"] = roster.listeners  # type: ignore[assignment]
        if not p2_crc_ok(pkt):
            inst = pkt[7] if len(pkt) > 9 else -1
            txn = Txn(t, record(t, PROTOCOL, NAMES.get(inst, f"0x{inst & 0xFF:02X}"), [dev_id], ok=False))
            if dev_id != BROADCAST:
                addressed = self._sync(roster.by_id.get(dev_id, []), t)  # type: ignore[arg-type]
                txn.slots = self._unicast(addressed, inst, lambda s: (CRC, b""))
            return txn
        body = unstuff(pkt[7:-2])
        inst, params = body[0], bytes(body[1:])
        name = NAMES.get(inst, f"0x{inst:02X}")
        txn = Txn(t, record(t, PROTOCOL, name, [dev_id]))
        targets: Sequence["DxlServo"] = listeners if dev_id == BROADCAST else \
            roster.by_id.get(dev_id, [])  # type: ignore[assignment]
        for s in targets:               # note_rx(t), inlined: physics advances lazily, each handler syncs the
            if (s._cache.get("@hot") or s._hot())[0] > 0:    # servos it touches; an armed Bus Watchdog now
                s.sync(t)
            s._last_rx = t
        handler = self._handlers.get(inst) if inst in NAMES else None
        if handler is None:
            if dev_id != BROADCAST:
                txn.slots = self._unicast(targets, inst, lambda s: (INSTRUCTION, b""))
            return txn
        handler(txn, dev_id, targets, params, t)
        return txn

    def _sync(self, servos: Sequence["DxlServo"], t: float) -> Sequence["DxlServo"]:
        for s in servos:
            s.sync(t)
        return servos

    def _should_reply(self, s: "DxlServo", inst: int) -> bool:
        if inst == 0x01:
            return True
        srl = (s._cache.get("@hot") or s._hot())[5]
        return srl >= 1 if inst in READ_LIKE else srl >= 2

    def _unicast(self, targets: Sequence["DxlServo"], inst: int,
                 fn: Callable[["DxlServo"], tuple[int, bytes] | None]) -> list[list[Emission]]:
        slot = []
        for s in targets:
            s.sync(self._t)
            sid, reply = s.id, self._should_reply(s, inst)    # decided on reception, before executing
            result = fn(s)
            if result is None or not reply:
                continue
            err, params = result
            slot.append(Emission(s, p2_status(sid, err | s.status_error(), params)))
        return [slot] if slot else []

    def _read_one(self, s: "DxlServo", addr: int, length: int) -> tuple[int, bytes]:
        if addr + length > s.table.end:
            return ACCESS_ERR, b""
        return 0, s.mem_read(addr, length)

    # ------------------------------------------------------------------ instructions
    def _ping(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        def pong(s):
            m = s.spec["model_number"]
            return 0, bytes([m & 0xFF, m >> 8, s.spec["firmware"]])
        if dev_id != BROADCAST:
            txn.slots = self._unicast(targets, 0x01, pong)
            return
        for sid in sorted({s.id for s in targets}):
            txn.slots += self._unicast([s for s in targets if s.id == sid], 0x01, pong)

    def _read(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        if len(params) != 4:
            fn = lambda s: (DATA_LENGTH, b"")  # noqa: E731
        else:
            addr, length = params[0] | params[1] << 8, params[2] | params[3] << 8
            self._describe(txn, addr, length)
            fn = lambda s: self._read_one(s, addr, length)  # noqa: E731
        if dev_id != BROADCAST:
            txn.slots = self._unicast(targets, 0x02, fn)

    def _write(self, txn: Txn, dev_id: int, targets, params: bytes, t: float, inst: int = 0x03) -> None:
        if len(params) < 3:
            if dev_id != BROADCAST:
                txn.slots = self._unicast(targets, inst, lambda s: (DATA_LENGTH, b""))
            return
        addr, data = params[0] | params[1] << 8, params[2:]
        self._describe(txn, addr, len(data), {dev_id: data})

        def do(s):
            if inst == 0x04:
                err = s.check_write(addr, data)
                if err is None:
                    s.pending_write = (addr, data)
                    s._set("registered_instruction", 1)
            else:
                err = s.protocol_write(addr, data, t)
            return _ERR[err], b""
        slots = self._unicast(targets, inst, do)
        if dev_id != BROADCAST:
            txn.slots = slots

    def _reg_write(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        self._write(txn, dev_id, targets, params, t, inst=0x04)

    def _action(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        def do(s):
            if s.pending_write is None:
                return INSTRUCTION, b""
            addr, data = s.pending_write
            s.pending_write = None
            s._set("registered_instruction", 0)
            return _ERR[s.protocol_write(addr, data, t)], b""
        slots = self._unicast(targets, 0x05, do)
        if dev_id != BROADCAST:
            txn.slots = slots

    def _factory_reset(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        option = params[0] if params else 0xFF
        keep = {0xFF: (), 0x01: ("id",), 0x02: ("id", "baud_rate")}.get(option)
        if dev_id == BROADCAST and option == 0xFF:
            return                                       # ignored by MX(2.0)/X firmware
        if keep is None:
            if dev_id != BROADCAST:
                txn.slots = self._unicast(targets, 0x06, lambda s: (DATA_RANGE, b""))
            return
        slots = self._unicast(targets, 0x06, lambda s: (0, b""))
        if dev_id != BROADCAST:
            txn.slots = slots
        txn.after += [lambda s=s: s.factory_reset(t, keep) for s in targets]  # type: ignore[misc]

    def _reboot(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        slots = self._unicast(targets, 0x08, lambda s: (0, b""))
        if dev_id != BROADCAST:
            txn.slots = slots
        txn.after += [lambda s=s: s.reboot(t) for s in targets]  # type: ignore[misc]

    def _clear(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        def do(s):
            if params != _CLEAR_KEY:
                return DATA_RANGE, b""
            if s._get("moving"):
                return RESULT_FAIL, b""
            s.clear_multi_turn(t)
            return 0, b""
        slots = self._unicast(targets, 0x10, do)
        if dev_id != BROADCAST:
            txn.slots = slots

    def _backup(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        def do(s):
            if not s.spec["backup"]:
                return INSTRUCTION, b""
            if len(params) != 5 or params[1:] != _BACKUP_KEY or params[0] not in (1, 2):
                return DATA_RANGE, b""
            if s._get("torque_enable"):
                return RESULT_FAIL, b""
            if params[0] == 1:
                s.backup = bytes(s.mem)
                s._set("backup_ready", 1)
            else:
                if s.backup is None:
                    return RESULT_FAIL, b""
                txn.after.append(lambda: s.restore_backup(t))
            return 0, b""
        slots = self._unicast(targets, 0x20, do)
        if dev_id != BROADCAST:
            txn.slots = slots

    def _group_read(self, txn: Txn, targets, items: list[tuple[int, int, int]], inst: int, fast: bool) -> None:
        """Sync/Bulk Read (normal: one status per ID in request order; fast: one chained packet)."""
        if fast and self._roster.unique and not self.bus.faults_pending() and self.bus.latency_timer == 0:
            self._fast_chain(txn, items, inst)
            return
        by_id: dict[int, list["DxlServo"]] = {}
        for s in targets:
            by_id.setdefault(s.id, []).append(s)
        if not fast:
            for sid, addr, length in items:
                group = by_id.get(sid, [])
                txn.slots += self._unicast(group, inst,
                                           lambda s, a=addr, n=length: self._read_one(s, a, n))  # type: ignore[misc]
            return
        announced = 1 + sum(n + 4 for _, _, n in items)
        segments: list[tuple[int, int, bytes]] = []
        owners: list[list["DxlServo"]] = []
        groups: list[list[tuple[int, bytes]]] = []       # per link: (error, data) of each servo with that ID
        for sid, addr, length in items:
            group = [s for s in by_id.get(sid, ()) if s.spec["fast_read"] and self._should_reply(s, inst)]
            if not group:
                break                                     # the chain stops at a missing device
            link = []
            for s in group:
                s.sync(txn.t)
                err, data = self._read_one(s, addr, length)
                link.append((err | s.status_error(), data if not err else bytes(length)))
            segments.append((link[0][0], sid, link[0][1]))
            groups.append(link)
            owners.append(group)
        if not segments:
            return
        pkt = p2_fast_status(segments, announced)
        pos = 0
        for k, group in enumerate(owners):
            seg_len = len(segments[k][2]) + 4 + (8 if k == 0 else 0)
            slot = [Emission(group[0], pkt[pos:pos + seg_len], chain=True)]
            for s, (err, data) in zip(group[1:], groups[k][1:]):
                # a second servo with this ID sends its own link at the same moment: they collide
                alt = p2_fast_status(segments[:k] + [(err, segments[k][1], data)] + segments[k + 1:], announced)
                slot.append(Emission(s, alt[pos:pos + seg_len], chain=True))
            txn.slots.append(slot)
            pos += seg_len

    def _fast_chain(self, txn: Txn, items: list[tuple[int, int, int]], inst: int) -> None:
        """Fast Sync/Bulk Read when no two listeners share an ID and no reply fault is pending: the chain
        built in one pass, as one emission (the links follow each other without a gap: the same bytes at the
        same times as one emission per link)."""
        by_id = self._roster.by_id
        t = txn.t
        announced = 1
        for item in items:
            announced += item[2] + 4
        out = bytearray(b"\xff\xff\xfd\x00\xfe")
        out += bytes((announced & 0xFF, announced >> 8, 0x55))
        crc = crc16(out)
        first = None
        read_one, t16 = self._read_one, crc_table16()
        for sid, addr, length in items:
            group = by_id.get(sid)
            if group is None:
                break                                     # the chain stops at a missing device
            s = group[0]
            if not s.fast_read or (s._cache.get("@hot") or s._hot())[5] < 1:    # Status Return Level 0
                break
            s.sync(t)
            err, data = read_one(s, addr, length)
            e = err | (0x80 if (s._cache.get("@hot") or s._hot())[4] else 0)    # status_error()
            if err:
                data = bytes(length)
            if length == 4:                               # the frame loop's read: three CRC lookups
                w = int.from_bytes(data, "big")
                crc = t16[t16[t16[crc ^ (e << 8 | sid)] ^ (w >> 16)] ^ (w & 0xFFFF)]
                out += _LINK4.pack(e, sid, data, crc)
            else:
                crc = crc16(bytes((e, sid)) + data, crc)
                out += bytes((e, sid))
                out += data
                out += _CRC.pack(crc)
            crc = t16[crc ^ ((crc & 0xFF) << 8 | crc >> 8)]      # the CRC bytes enter the next CRC
            if first is None:
                first = s
        if first is not None:
            txn.slots.append([Emission(first, bytes(out), chain=True)])

    def _sync_read(self, txn: Txn, dev_id: int, targets, params: bytes, t: float, fast: bool = False) -> None:
        if dev_id != BROADCAST or len(params) < 5:
            return
        addr, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        ids = list(params[4:])
        txn.record.update(ids=ids)
        self._describe(txn, addr, length)
        items = []
        for i in ids:
            items.append((i, addr, length))
        self._group_read(txn, targets, items, 0x8A if fast else 0x82, fast)

    def _fast_sync_read(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        self._sync_read(txn, dev_id, targets, params, t, fast=True)

    def _bulk_read(self, txn: Txn, dev_id: int, targets, params: bytes, t: float, fast: bool = False) -> None:
        if dev_id != BROADCAST or len(params) < 5 or len(params) % 5:
            return
        items, seen = [], set()
        for k in range(0, len(params), 5):
            sid = params[k]
            if sid in seen:
                continue
            seen.add(sid)
            items.append((sid, params[k + 1] | params[k + 2] << 8, params[k + 3] | params[k + 4] << 8))
        txn.record.update(ids=[i for i, _, _ in items],
                          values={str(i): {"address": a, "length": n} for i, a, n in items})
        self._group_read(txn, targets, items, 0x9A if fast else 0x92, fast)

    def _fast_bulk_read(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        self._bulk_read(txn, dev_id, targets, params, t, fast=True)

    def _sync_write(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        if dev_id != BROADCAST or len(params) < 4:
            return
        addr, length = params[0] | params[1] << 8, params[2] | params[3] << 8
        body = params[4:]
        if length == 0 or len(body) % (length + 1):
            return
        chunks = {}
        for k in range(0, len(body), length + 1):
            chunks[body[k]] = body[k + 1:k + 1 + length]
        txn.record.update(ids=list(chunks))
        self._describe(txn, addr, length, chunks)
        roster = self._roster
        if roster.unique and targets is roster.listeners:   # each ID one servo: straight to it
            by_id = roster.by_id
            for sid, data in chunks.items():
                group = by_id.get(sid)
                if group is not None:
                    group[0].protocol_write(addr, data, t)
            return
        for s in targets:
            item = chunks.get(s.id)
            if item is not None:
                s.protocol_write(addr, item, t)

    def _bulk_write(self, txn: Txn, dev_id: int, targets, params: bytes, t: float) -> None:
        if dev_id != BROADCAST:
            return
        k, items = 0, []
        while k + 5 <= len(params):
            sid, addr, length = params[k], params[k + 1] | params[k + 2] << 8, params[k + 3] | params[k + 4] << 8
            data = params[k + 5:k + 5 + length]
            if len(data) != length:
                break
            items.append((sid, addr, data))
            k += 5 + length
        txn.record.update(ids=[i for i, _, _ in items], values={
            str(i): {"address": a, "length": len(d), "value": self.bus.decode_value(i, a, d)} for i, a, d in items})
        for sid, addr, data in items:
            for s in targets:
                if s.id == sid:
                    s.protocol_write(addr, data, t)
