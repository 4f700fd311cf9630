"""Feetech buses over ``scservo_sdk``: STS/SMS (little-endian) and SCS (big-endian).

``scservo_sdk.PacketHandler(end)`` sets a module-global byte order, so two buses of different endianness in
one process would silently corrupt each other. This backend never calls that factory nor the SDK's word
helpers: it instantiates the byte-order-free ``protocol_packet_handler`` directly and encodes/decodes every
multi-byte value itself (``puppet.servos.tables``), so STS and SCS buses coexist. The SDK's port only
flushes output before a transmission; ours also discards stale input (a late reply would otherwise be
parsed as the answer to the next instruction).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import scservo_sdk as scs

from puppet.bus.base import RawReply
from puppet.bus.onebyte import OneByteBus
from puppet.bus.sdk import SCSERVO_CODES
from puppet.bus.wire import sync_read_bytes
from puppet.errors import BusError
from puppet.servos.models import ServoModel


class FeetechBus(OneByteBus):
    """Feetech bus; ``protocol`` is ``sts`` (little-endian) or ``scs`` (big-endian). See ``Bus`` for the
    other arguments."""

    family = "feetech"
    model_address = 3
    firmware_address = 0

    def __init__(self, port: str, baud: int, models: Mapping[int, ServoModel] | None = None,
                 timeout: float = 0.02, retries: int = 2, name: str = "bus", protocol: str = "sts") -> None:
        if protocol not in ("sts", "scs"):
            raise BusError(f"bus {name!r}: unknown Feetech protocol {protocol!r} (valid choices: sts, scs)")
        self.protocol = protocol
        self.model_byte_order = "little" if protocol == "sts" else "big"
        super().__init__(port, baud, models, timeout, retries, name)
        # not scs.PacketHandler(end): that flips a global byte order
        self._open(scs.PortHandler, scs.protocol_packet_handler(), SCSERVO_CODES)

    def _sync_read(self, address: int, size: int, ids: Sequence[int],
                   fast: bool) -> tuple[dict[int, RawReply], dict[int, str]]:
        ids = list(ids)
        if self.frame_wire:
            self._wire_send("sync read", self._packet_cache().sync_read(address, size, ids, False))
            deadline = self._deadline((6 + size) * len(ids))        # the SDK's syncReadTx timeout
        else:
            result = self._call("sync read", self._ph.syncReadTx, self._port, address, size, ids, len(ids))
            self._call.check("sync read", result)
        self.counters.bytes_tx += sync_read_bytes(self.protocol, len(ids), size)[0]
        if not self.frame_wire:
            return self._collect("sync read", {sid: size for sid in ids})
        receive, expired = self._wire_receiver("sync read", deadline)
        return self._collect("sync read", {sid: size for sid in ids}, receive, expired)

    def _reboot(self, sid: int) -> None:
        self._restart(sid)

    def _factory_reset(self, sid: int, option: int) -> int:
        return self._recovery(sid)
