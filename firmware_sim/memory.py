"""Value encodings of control-table items: byte order, two's complement, sign-magnitude."""
from __future__ import annotations

from firmware_sim.tables import Register


def decode(reg: Register, raw: bytes, big_endian: bool = False) -> int:
    """Raw item bytes -> integer value (signed per ``reg.sign``)."""
    value = int.from_bytes(raw, "big" if big_endian else "little")
    if reg.sign == "2c":
        bits = 8 * reg.size
        if value >= 1 << (bits - 1):
            value -= 1 << bits
    elif reg.sign.startswith("b"):
        bit = int(reg.sign[1:])
        if value & (1 << bit):
            value = -(value & ((1 << bit) - 1))
        else:
            value &= (1 << bit) - 1
    return value


def encode(reg: Register, value: int, big_endian: bool = False) -> bytes:
    """Integer value -> raw item bytes (sign-magnitude / two's complement per ``reg.sign``)."""
    value = int(value)
    bits = 8 * reg.size
    if reg.sign.startswith("b"):
        bit = int(reg.sign[1:])
        mag = min(abs(value), (1 << bit) - 1)
        value = mag | (1 << bit) if value < 0 else mag
    value &= (1 << bits) - 1
    return value.to_bytes(reg.size, "big" if big_endian else "little")
