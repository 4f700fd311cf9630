"""Random and corrupted byte streams never crash or hang the simulator; it recovers afterwards."""
from __future__ import annotations

import pytest
import serial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import firmware_sim
from firmware_sim import codec

FAMILIES = {
    "dynamixel2": ([("XL430-W250", 1), ("XM430-W350", 2)], codec.p2_packet(1, 0x01), 14),
    "dynamixel1": ([("AX-12A", 1), ("AX-12A", 2)], codec.p1_packet(1, 0x01), 6),
    "feetech": ([("STS3215", 1), ("STS3215", 2)], codec.p1_packet(1, 0x01), 6),
}

VALID = [codec.p2_packet(1, 0x02, bytes([132, 0, 4, 0])), codec.p2_packet(0xFE, 0x82, bytes([132, 0, 4, 0, 1, 2])),
         codec.p2_packet(1, 0x03, bytes([64, 0, 1])), codec.p1_packet(1, 0x02, bytes([36, 2])),
         codec.p1_packet(0xFE, 0x83, bytes([30, 2, 1, 0, 2, 2, 0, 1])), codec.p1_packet(1, 0x03, bytes([42, 0, 8]))]


def _check_recovers(family: str, stream: bytes, timing: str = "instant") -> None:
    servos, _, _ = FAMILIES[family]
    t = [0.0]
    bus = firmware_sim.SimBus(servos, clock=lambda: t[0], timing=timing)
    try:
        port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
        for k in range(0, len(stream), 37):
            port.write(stream[k:k + 37])
            t[0] += 0.0001
        t[0] += 0.01                                  # > byte timeout: a partial packet is dropped
        port.reset_input_buffer()
        # a corrupted packet may have passed an 8-bit checksum and changed an ID or baud rate:
        # ask a servo that still listens at 1 Mbps, under its present ID
        live = [sv for sv in bus.servos if sv.host_baud() == 1_000_000 and sv.id != 0xFE]
        if live:
            sid = live[0].id
            same = [sv for sv in bus.servos if sv.id == sid and sv.host_baud() == 1_000_000]
            ping = codec.p2_packet(sid, 0x01) if family == "dynamixel2" else codec.p1_packet(sid, 0x01)
            port.write(ping)
            t[0] += 0.01
            got = port.read(1000)
            if len(same) == 1:
                head = bytes([0xFF, 0xFF, 0xFD, 0x00, sid]) if family == "dynamixel2" else bytes([0xFF, 0xFF, sid])
                assert got.startswith(head), got.hex(" ")
        port.close()
    finally:
        bus.close()


@pytest.mark.timeout(60)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(family=st.sampled_from(sorted(FAMILIES)), stream=st.binary(max_size=600))
def test_random_bytes_never_crash_or_hang(family, stream):
    _check_recovers(family, stream)


@pytest.mark.timeout(60)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(family=st.sampled_from(sorted(FAMILIES)), picks=st.lists(st.sampled_from(VALID), min_size=1, max_size=8),
       flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(1, 255)), max_size=6),
       timing=st.sampled_from(["instant", "realistic"]))
def test_corrupted_valid_packets_never_crash_or_hang(family, picks, flips, timing):
    stream = bytearray(b"".join(picks))
    for pos, mask in flips:
        stream[pos % len(stream)] ^= mask
    _check_recovers(family, bytes(stream), timing)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_empty_sync_write_is_ignored(family):
    """A Sync Write that names no servo (only address and length) is dropped without a reply or crash."""
    servos, ping, n_ping = FAMILIES[family]
    bus = firmware_sim.SimBus(servos)
    try:
        port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
        if family == "dynamixel2":
            port.write(codec.p2_packet(0xFE, 0x83, bytes([116, 0, 4, 0])))
        else:
            port.write(codec.p1_packet(0xFE, 0x83, bytes([30, 2])))
        assert port.read(100) == b""
        assert bus.log_records[-1]["instruction"] == "sync_write"
        assert bus.log_records[-1]["ids"] == []
        port.write(ping)
        assert len(port.read(100)) == n_ping
        port.close()
    finally:
        bus.close()
