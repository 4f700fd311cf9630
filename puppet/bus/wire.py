"""Wire-time bounds computed from the packets' byte counts (10 bits per byte on an 8N1 line)."""
from __future__ import annotations

from collections.abc import Sequence


def sync_write_bytes(protocol: int | str, n: int, size: int) -> int:
    """Bytes of one Sync Write of ``size``-byte data to ``n`` servos."""
    if protocol == 2:
        return 14 + n * (size + 1)          # FF FF FD 00 FE LEN2 INST ADDR2 LEN2 [ID DATA]xn CRC2
    return 8 + n * (size + 1)               # FF FF FE LEN INST ADDR L [ID DATA]xn CHK


def sync_read_bytes(protocol: int | str, n: int, size: int, fast: bool = False) -> tuple[int, int]:
    """(instruction bytes, reply bytes) of one (Fast) Sync Read of ``size`` bytes from ``n`` servos."""
    if protocol == 2:
        tx = 14 + n
        rx = 8 + n * (size + 4) if fast else n * (11 + size)   # fast: one status, ERR ID DATA CRC per servo
        return tx, rx
    return 8 + n, n * (6 + size)


def unicast_read_bytes(protocol: int | str, size: int) -> tuple[int, int]:
    """(instruction bytes, reply bytes) of one Read."""
    if protocol == 2:
        return 14, 11 + size
    return 8, 6 + size


def frame_wire_time(protocol: int | str, baud: int, n: int, write_size: int, read_size: int,
                    sync_read: bool, fast: bool = False, read_back: bool = True) -> float:
    """Wire time [s] of one frame on one bus: a Sync Write of the goals plus (when ``read_back``) a read of
    every servo's present position (Sync Read when the models have it, else one Read per servo)."""
    total = sync_write_bytes(protocol, n, write_size)
    if read_back:
        if sync_read and n > 1:
            tx, rx = sync_read_bytes(protocol, n, read_size, fast)
            total += tx + rx
        else:
            tx, rx = unicast_read_bytes(protocol, read_size)
            total += n * (tx + rx)
    return total * 10.0 / baud


def bus_frame_time(protocol: int | str, baud: int, models: Sequence, read_back: bool = True) -> float:
    """``frame_wire_time`` for the servo models of one bus (goal/present position sizes from the tables)."""
    from puppet.servos.tables import control_table
    if not models:
        return 0.0
    t = control_table(models[0])
    return frame_wire_time(protocol, baud, len(models), t["goal_position"].size, t["present_position"].size,
                           all(m.sync_read for m in models), all(m.fast_sync_read for m in models), read_back)
