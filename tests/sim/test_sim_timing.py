"""Timing: realistic mode never answers faster than the wire allows; instant mode answers at once."""
from __future__ import annotations

import time

import dynamixel_sdk as dx
import pytest
import serial

from firmware_sim import codec

pytestmark = pytest.mark.timeout(30)


def _round_trip(port, request: bytes, expect: int) -> tuple[float, bytes]:
    port.reset_input_buffer()
    t0 = time.perf_counter()
    port.write(request)
    got = b""
    while len(got) < expect and time.perf_counter() - t0 < 1.0:
        got += port.read(expect - len(got))
    return time.perf_counter() - t0, got


@pytest.mark.parametrize("baud", [1_000_000, 57_600])
def test_realistic_round_trip_never_shorter_than_wire_time(make_bus, baud):
    bus = make_bus([("XL430-W250", 1)], baud=baud, timing="realistic")
    port = serial.serial_for_url(bus.url, baudrate=baud, timeout=0)
    req = codec.p2_packet(1, 0x02, bytes([132, 0, 4, 0]))        # 14 bytes, reply 15 bytes
    wire = (len(req) + 15) * 10 / baud + 250 * 2e-6               # + Return Delay Time 500 us
    for _ in range(5):
        elapsed, got = _round_trip(port, req, 15)
        assert got == codec.p2_status(1, 0, (2048).to_bytes(4, "little"))
        assert elapsed >= wire
    port.close()


def test_realistic_bytes_arrive_one_by_one_on_a_virtual_clock(make_bus, vclock):
    bus = make_bus([("XL430-W250", 1, {"return_delay_time": 0})], timing="realistic", clock=vclock)
    port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
    port.write(codec.p2_packet(1, 0x01))                          # 10 bytes -> 14-byte status
    assert port.in_waiting == 0
    vclock.advance(10e-6 * 10 + 10e-6 * 5 + 1e-9)                 # instruction + 5 status bytes
    assert port.in_waiting == 5
    vclock.advance(1.0)
    assert port.read(100) == codec.p2_status(1, 0, bytes([0x24, 0x04, 48]))
    port.close()


def test_sync_read_replies_follow_each_other(make_bus, vclock):
    bus = make_bus([("XL430-W250", i, {"return_delay_time": 0}) for i in (1, 2, 3)],
                   timing="realistic", clock=vclock)
    port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
    port.write(codec.p2_packet(0xFE, 0x82, bytes([132, 0, 4, 0, 1, 2, 3])))   # 17 bytes
    vclock.advance(17e-5 + 2 * 15e-5 + 1e-9)                      # two full replies on the wire
    assert port.in_waiting == 30
    vclock.advance(1.0)
    assert port.in_waiting == 45
    port.close()


def test_instant_reply_is_there_right_after_the_write(make_bus):
    bus = make_bus([("XL430-W250", 1)])
    port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
    port.write(codec.p2_packet(1, 0x01))
    assert port.in_waiting == 14
    port.close()


def test_latency_timer_adds_its_delay(make_bus, sdk_port):
    bus = make_bus([("XL430-W250", 1)], timing="realistic", latency_timer=0.016)
    ph = sdk_port(dx, bus)
    pk = dx.PacketHandler(2.0)
    t0 = time.perf_counter()
    assert pk.read4ByteTxRx(ph, 1, 132) == (2048, 0, 0)           # within the SDK's 34 ms budget
    assert time.perf_counter() - t0 >= 0.016


def test_realistic_over_pty_with_the_sdk(make_bus, sdk_port):
    bus = make_bus([("XL430-W250", i) for i in (1, 2, 3, 4)], timing="realistic")
    ph = sdk_port(dx, bus, pty=True)
    pk = dx.PacketHandler(2.0)
    r = dx.GroupSyncRead(ph, pk, 132, 4)
    for i in (1, 2, 3, 4):
        r.addParam(i)
    t0 = time.perf_counter()
    assert r.txRxPacket() == dx.COMM_SUCCESS
    assert time.perf_counter() - t0 >= 4 * (15e-5 + 5e-4) + 18e-5
