"""Feetech STS (little-endian) and SCS (big-endian) with the real scservo_sdk as the client.

scservo_sdk's byte order is process-global (PacketHandler(end) sets it), so every test builds its
own PacketHandler right before use.
"""
from __future__ import annotations

import pytest
import scservo_sdk as sc

from firmware_sim import codec

pytestmark = pytest.mark.timeout(30)
MODELS = [("STS3215", 0), ("SCS0009", 1)]


@pytest.fixture(params=[(m, e, t) for m, e in MODELS for t in ("inproc", "pty")],
                ids=lambda p: f"{p[0]}-{p[2]}")
def fbus(request, make_bus, sdk_port, vclock):
    model, end, transport = request.param
    bus = make_bus([(model, 1), (model, 2), (model, 3)], clock=vclock)
    ph = sdk_port(sc, bus, pty=transport == "pty")
    return bus, ph, end, vclock, model


def _word(end: int, value: int) -> list[int]:
    return [value >> 8 & 0xFF, value & 0xFF] if end else [value & 0xFF, value >> 8 & 0xFF]


def test_ping_reads_model_in_the_right_byte_order(fbus):
    bus, ph, end, _, model = fbus
    pk = sc.PacketHandler(end)
    number = 777 if model == "STS3215" else 1284
    assert pk.ping(ph, 1) == (number, sc.COMM_SUCCESS, 0)
    assert pk.ping(ph, 9)[1] == sc.COMM_RX_TIMEOUT
    mem = bus.servo(1).read_bytes(3, 2)
    assert mem == (number.to_bytes(2, "big") if end else number.to_bytes(2, "little"))


def test_write_goal_moves_and_reads_back(fbus):
    bus, ph, end, clock, model = fbus
    pk = sc.PacketHandler(end)
    start = 2048 if model == "STS3215" else 512
    assert pk.read2ByteTxRx(ph, 1, 56) == (start, 0, 0)
    assert pk.write2ByteTxRx(ph, 1, 46, 500) == (sc.COMM_SUCCESS, 0)      # goal speed, steps/s
    assert pk.write2ByteTxRx(ph, 1, 42, start + 300) == (sc.COMM_SUCCESS, 0)
    assert pk.read1ByteTxRx(ph, 1, 40) == (1, 0, 0)                      # a goal turns torque on
    clock.advance(0.2)
    pos = pk.read2ByteTxRx(ph, 1, 56)[0]
    assert start + 50 < pos < start + 300
    assert pk.read1ByteTxRx(ph, 1, 66) == (1, 0, 0)                      # moving
    assert pk.read2ByteTxRx(ph, 1, 58)[0] == 500                         # present speed
    clock.advance(2.0)
    assert pk.read2ByteTxRx(ph, 1, 56) == (start + 300, 0, 0)
    assert pk.read1ByteTxRx(ph, 1, 66) == (0, 0, 0)


def test_negative_speed_is_sign_magnitude(fbus):
    bus, ph, end, clock, model = fbus
    pk = sc.PacketHandler(end)
    pk.write2ByteTxRx(ph, 2, 46, 400)
    start = pk.read2ByteTxRx(ph, 2, 56)[0]
    pk.write2ByteTxRx(ph, 2, 42, start - 300)
    clock.advance(0.2)
    raw = pk.read2ByteTxRx(ph, 2, 58)[0]
    assert raw == 0x8000 | 400                                           # bit 15 = negative
    assert bus.servo(2).read("present_speed") == -400


def test_reg_write_action(fbus):
    bus, ph, end, clock, model = fbus
    pk = sc.PacketHandler(end)
    start = pk.read2ByteTxRx(ph, 3, 56)[0]
    assert pk.regWriteTxRx(ph, 3, 42, 2, _word(end, start + 100)) == (0, 0)
    assert pk.read1ByteTxRx(ph, 3, 64) == (1, 0, 0)                       # async write flag
    clock.advance(1.0)
    assert pk.read2ByteTxRx(ph, 3, 56)[0] == start
    assert pk.action(ph, 3) == sc.COMM_SUCCESS
    clock.advance(1.0)
    assert pk.read2ByteTxRx(ph, 3, 56)[0] == start + 100
    assert pk.read1ByteTxRx(ph, 3, 64) == (0, 0, 0)


def test_sync_write_and_sync_read(fbus):
    bus, ph, end, clock, model = fbus
    pk = sc.PacketHandler(end)
    start = pk.read2ByteTxRx(ph, 1, 56)[0]
    w = sc.GroupSyncWrite(ph, pk, 42, 2)
    for i in (1, 2, 3):
        w.addParam(i, _word(end, start + 10 * i))
    assert w.txPacket() == sc.COMM_SUCCESS
    assert pk.ping(ph, 1)[1] == 0                                         # sync write received
    clock.advance(1.0)
    r = sc.GroupSyncRead(ph, pk, 56, 2)
    for i in (1, 2, 3):
        r.addParam(i)
    if model == "STS3215":
        assert r.txRxPacket() == sc.COMM_SUCCESS
        assert [r.getData(i, 56, 2) for i in (1, 2, 3)] == [start + 10, start + 20, start + 30]
    else:                                       # SCS servos do not implement Sync Read
        assert r.txRxPacket() == sc.COMM_RX_TIMEOUT
        assert [pk.read2ByteTxRx(ph, i, 56)[0] for i in (1, 2, 3)] == [start + 10, start + 20, start + 30]


def test_overload_sets_status_bit_and_unloads(fbus):
    bus, ph, end, clock, model = fbus
    pk = sc.PacketHandler(end)
    pk.write1ByteTxRx(ph, 1, 40, 1)
    bus.inject("overload", id=1)
    assert pk.read1ByteTxRx(ph, 1, 40) == (0, 0, sc.ERRBIT_OVERLOAD)     # torque off, bit in ERR
    assert pk.read1ByteTxRx(ph, 1, 65) == (sc.ERRBIT_OVERLOAD, 0, sc.ERRBIT_OVERLOAD)
    assert pk.write1ByteTxRx(ph, 1, 40, 1) == (0, 0)                      # re-enabling clears it
    assert pk.ping(ph, 1) == (pk.ping(ph, 1)[0], 0, 0)


def test_broadcast_ping_collides_with_several_servos(fbus):
    bus, ph, end, clock, model = fbus
    import serial
    port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
    port.write(codec.p1_packet(0xFE, 0x01))
    raw = port.read(100)
    port.close()
    # three 6-byte status packets at the same time: the wired-AND of FF FF 01.., FF FF 02.., FF FF 03..
    assert len(raw) == 6 and raw != codec.p1_packet(1, 0)
    single = [s for s in bus.servos]
    for s in single[1:]:
        s.silent = True
    port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
    port.write(codec.p1_packet(0xFE, 0x01))
    assert port.read(100) == codec.p1_packet(1, 0)                        # one servo: a clean answer
    port.close()


def test_recovery_restart_and_reset_instructions(fbus):
    bus, ph, end, clock, model = fbus
    import serial
    s = bus.servo(2)
    s.write("p_coefficient", 99)
    s.write("lock", 0)
    s.write("max_temperature_limit", 60)            # persisted (Lock = 0)
    port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
    port.write(codec.p1_packet(2, 0x06))                                   # parameter recovery
    assert port.read(100) == codec.p1_packet(2, 0)
    assert s.read("p_coefficient") != 99 and s.id == 2
    port.write(codec.p1_packet(2, 0x08))                                   # restart: no status
    assert port.read(100) == b""
    port.close()
    assert s.read("torque_enable") == 0


def test_voltage_and_overheat_status_bits(fbus):
    bus, ph, end, clock, model = fbus
    pk = sc.PacketHandler(end)
    bus.inject("voltage", id=2, volts=3.0)                            # below Min Input Voltage 4.0 V
    assert pk.read1ByteTxRx(ph, 2, 62) == (30, 0, sc.ERRBIT_VOLTAGE)
    bus.inject("overheat", id=3)
    assert pk.ping(ph, 3)[2] == sc.ERRBIT_OVERHEAT
    bus.clear_faults()
    assert pk.ping(ph, 2)[2] == 0 and pk.ping(ph, 3)[2] == 0


@pytest.mark.parametrize("torque", [0, 1])
def test_reset_clears_the_multi_turn_count(make_bus, vclock, torque):
    import serial
    bus = make_bus([("STS3215", 1, {"min_angle_limit": 0, "max_angle_limit": 0})], clock=vclock)
    s = bus.servo(1)
    s.write("torque_enable", 1)
    s.write("goal_position", 6000)                                   # multi-turn mode: past one turn
    vclock.advance(5.0)
    assert s.position == 6000
    s.write("torque_enable", torque)
    port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
    port.write(codec.p1_packet(1, 0x0A))                              # reset (FTP example FF FF 01 02 0A F2)
    assert port.read(100) == codec.p1_packet(1, 0)
    vclock.advance(0.5)
    assert s.position == 6000 % 4096                                  # stays there, also when torqued
    assert s.torque_enabled == bool(torque)
    port.close()
