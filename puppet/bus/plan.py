"""One (address, size) group of a group read or write, with its register's encoding compiled once: values
are packed into a Sync Write's parameters and decoded from replies with ``struct``/``int.from_bytes``, with
the same range checks and sign conventions as ``puppet.servos.tables.encode_value``/``decode_value``."""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

from puppet.servos.tables import Register, encode_value

_CODES = {1: "B", 2: "H", 4: "I"}


@dataclass(frozen=True)
class GroupPlan:
    """Servos ``ids`` whose register ``reg`` sits at ``address`` with ``size`` bytes, in ``byte_order``."""

    address: int
    size: int
    ids: tuple[int, ...]
    reg: Register
    byte_order: str
    sync_read: bool = True          # every model of the group has Sync Read
    fast_sync_read: bool = False    # ... and Fast Sync Read
    _fmt: str = field(init=False, repr=False)
    _code: str = field(init=False, repr=False)

    def __post_init__(self) -> None:
        code = _CODES.get(self.size)
        order = "<" if self.byte_order == "little" else ">"
        fmt = "" if code is None else order + ("B" + code) * len(self.ids)
        object.__setattr__(self, "_fmt", fmt)
        read = "" if code is None else order + (code.lower() if self.reg.sign == "twos" else code)
        object.__setattr__(self, "_code", read)

    def pack(self, values: list[int]) -> bytes:
        """``ID DATA`` for each servo of ``ids`` with its value [register units] (``values`` in ``ids`` order);
        ``RegisterValueError`` (from ``encode_value``) for a value that does not fit."""
        reg = self.reg
        values = [int(v) for v in values]
        lo, hi = reg.limits
        if not self._fmt or min(values) < lo or max(values) > hi:
            return b"".join(bytes((sid,)) + encode_value(reg, self.byte_order, v) for sid, v in zip(self.ids, values))
        if min(values) < 0:
            if reg.sign == "twos":
                mask = (1 << (8 * self.size)) - 1
                values = [v & mask for v in values]
            elif reg.sign.startswith("b"):
                bit = 1 << int(reg.sign[1:])
                values = [(-v) | bit if v < 0 else v for v in values]
        flat = [x for pair in zip(self.ids, values) for x in pair]
        return struct.pack(self._fmt, *flat)

    def unpack_all(self, datas: list[bytes]) -> list[int | None]:
        """``unpack`` of each of ``datas``, with one ``struct`` call when every one has ``size`` bytes."""
        size, code = self.size, self._code
        if not code or any(len(d) != size for d in datas):
            return [self.unpack(d) for d in datas]
        values = list(struct.unpack(code[0] + code[1] * len(datas), b"".join(datas)))
        sign = self.reg.sign
        if sign[0] == "b":
            bit = 1 << int(sign[1:])
            if any(v & bit for v in values):
                values = [-(v & ~bit) if v & bit else v for v in values]
        return values  # type: ignore[return-value]

    def unpack(self, data: bytes) -> int | None:
        """The value [register units] in the first ``size`` bytes of ``data`` (as ``decode_value``); ``None``
        when it is shorter."""
        size = self.size
        if len(data) != size:
            if len(data) < size:
                return None
            data = data[:size]
        raw = int.from_bytes(data, self.byte_order)  # type: ignore[arg-type]
        sign = self.reg.sign
        if sign == "twos":
            if raw >= 1 << (8 * size - 1):
                raw -= 1 << (8 * size)
        elif sign[0] == "b":
            bit = 1 << int(sign[1:])
            if raw & bit:
                raw = -(raw & ~bit)
        return raw
