"""Packet codecs as pure functions: Dynamixel 2.0 (CRC-16, byte stuffing) and the checksum framing
shared by Dynamixel 1.0 and Feetech. Independent of the vendor SDKs (tests check them against each other).
"""
from __future__ import annotations

import sys
from array import array
from collections.abc import Iterable, Sequence

P2_HEADER = b"\xff\xff\xfd\x00"
P2_STATUS = 0x55
BROADCAST = 0xFE


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        table.append(crc)
    return table


_CRC_TABLE = _crc_table()
_CRC_TABLE16: list[int] = []             # two bytes at a time, built at the first long CRC (~40 ms)
_SWAP = sys.byteorder == "little"


def _crc_table16() -> list[int]:
    """CRC of the 16-bit register XORed with two message bytes (``crc ^ (b0 << 8 | b1)``) -> new CRC: the
    register is exactly one 16-bit step wide, so one lookup advances it by two bytes."""
    t8 = _CRC_TABLE
    table = []
    for hi in range(256):
        th = t8[hi]
        base, x = (th & 0xFF) << 8, th >> 8
        table += [base ^ t8[lo ^ x] for lo in range(256)]
    return table


def crc_table16() -> list[int]:
    """The two-bytes-a-lookup CRC table: ``crc = table[crc ^ (b0 << 8 | b1)]`` advances ``crc`` over b0, b1."""
    if not _CRC_TABLE16:
        _CRC_TABLE16.extend(_crc_table16())
    return _CRC_TABLE16


def crc16(data: Iterable[int], crc: int = 0) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, no reflection) used by Dynamixel Protocol 2.0; ``crc``: the CRC of
    the bytes before ``data`` (to continue a running CRC)."""
    table = _CRC_TABLE
    if isinstance(data, (bytes, bytearray, memoryview)) and len(data) >= 8:
        t16 = crc_table16()
        n = len(data)
        words = array("H", bytes(data[:n & ~1]))
        if _SWAP:
            words.byteswap()                     # big-endian pairs: the first byte is the high one
        for w in words:
            crc = t16[crc ^ w]
        if n & 1:
            crc = ((crc << 8) ^ table[((crc >> 8) ^ data[-1]) & 0xFF]) & 0xFFFF
        return crc
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert an extra 0xFD after every ``FF FF FD`` in INST..last param (E2 byte stuffing)."""
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    out = bytearray()
    for b in body:
        out.append(b)
        if b == 0xFD and len(out) >= 3 and out[-3] == 0xFF and out[-2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Remove the stuffing byte of every ``FF FF FD FD`` sequence."""
    return bytes(body).replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def p2_packet(dxl_id: int, inst: int, params: bytes = b"", err: int | None = None) -> bytes:
    """A stuffed Protocol 2.0 packet. With ``err`` it is a status packet (INST 0x55, then ERR)."""
    body = bytes([inst]) + (bytes([err]) if err is not None else b"") + bytes(params)
    body = stuff(body)
    length = len(body) + 2
    pkt = P2_HEADER + bytes([dxl_id, length & 0xFF, length >> 8]) + body
    crc = crc16(pkt)
    return pkt + bytes([crc & 0xFF, crc >> 8])


def p2_status(dxl_id: int, err: int, params: bytes = b"") -> bytes:
    """A Protocol 2.0 status packet (stuffed)."""
    return p2_packet(dxl_id, P2_STATUS, params, err)


def p2_fast_status(segments: Sequence[tuple[int, int, bytes]], announced_len: int | None = None) -> bytes:
    """The combined Fast Sync/Bulk Read status packet (ID 0xFE, no stuffing, cumulative CRCs).

    ``segments`` are ``(err, id, data)`` in request order; every segment's CRC covers all packet
    bytes before it (including earlier CRCs). ``announced_len`` overrides LEN, for a chain truncated
    by a missing device (the first device announces the full length).
    """
    length = announced_len if announced_len is not None else 1 + sum(len(d) + 4 for _, _, d in segments)
    out = bytearray(P2_HEADER + bytes([BROADCAST, length & 0xFF, length >> 8, P2_STATUS]))
    crc = crc16(out)
    for err, dxl_id, data in segments:
        seg = bytes([err, dxl_id]) + bytes(data)
        crc = crc16(seg, crc)
        out += seg
        out += bytes([crc & 0xFF, crc >> 8])
        crc = crc16(out[-2:], crc)
    return bytes(out)


def checksum(body: Iterable[int]) -> int:
    """Dynamixel 1.0 / Feetech checksum: ``~(ID + LEN + INST/ERR + params) & 0xFF``."""
    return (~sum(body)) & 0xFF


def p1_packet(dev_id: int, inst_or_err: int, params: bytes = b"") -> bytes:
    """A Protocol 1.0 / Feetech packet ``FF FF ID LEN INST|ERR P.. CHK``."""
    body = bytes([dev_id, len(params) + 2, inst_or_err]) + bytes(params)
    return b"\xff\xff" + body + bytes([checksum(body)])
