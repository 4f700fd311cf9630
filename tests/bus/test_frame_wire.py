"""The frame's lean path (``puppet/bus/frame.py``) against the references it stands in for: the vendor SDKs'
packet bytes, the SDKs' parse of any byte stream, the same outcome of every fault, and the simulator's traffic
log as the record of what reached the servos."""
from __future__ import annotations

import random
import re
import time

import dynamixel_sdk as dxl
import pytest
import scservo_sdk as scs
from hypothesis import example, given, settings
from hypothesis import strategies as st

from puppet.bus import open_bus
from puppet.bus.frame import (CORRUPT, SUCCESS, TIMEOUT, PacketCache, Wire, crc16, fast_segments, parse_onebyte,
                              parse_p2, unstuff)
from puppet.servos import get_model

pytestmark = pytest.mark.timeout(120)


class CapturePort:
    """A stand-in for an SDK PortHandler that records what the packet handler writes."""

    is_using = False
    sent = b""

    def clearPort(self):  # noqa: N802 - SDK hook
        pass

    def writePort(self, packet):  # noqa: N802 - SDK hook
        self.sent = bytes(packet)
        return len(packet)

    def setPacketTimeout(self, n):  # noqa: N802 - SDK hook
        pass


def sdk_sync_write(protocol, address, size, param):
    ph = {2: dxl.PacketHandler(2.0), 1: dxl.PacketHandler(1.0), "sts": scs.protocol_packet_handler()}[protocol]
    port = CapturePort()
    ph.syncWriteTxOnly(port, address, size, list(param), len(param))
    return port.sent


def sdk_sync_read(protocol, address, size, ids, fast=False):
    port = CapturePort()
    if protocol == 2:
        dxl.PacketHandler(2.0).syncReadTx(port, address, size, list(ids), len(ids), fast)
    else:
        scs.protocol_packet_handler().syncReadTx(port, address, size, list(ids), len(ids))
    return port.sent


# ---------------------------------------------------------------------------------------------- bytes out
def test_crc16_is_the_sdks_update_crc():
    ph = dxl.PacketHandler(2.0)
    rng = random.Random(1)
    for n in list(range(0, 20)) + [93, 136, 264]:
        data = bytes(rng.randrange(256) for _ in range(n))
        start = rng.randrange(65536)
        assert crc16(data, start) == ph.updateCRC(start, list(data), n)


def test_emanual_and_feetech_examples():
    cache = PacketCache(2)
    # e-Manual 2.0: Fast Sync Read of Present Position from IDs 3, 7, 4; Sync Write of Goal Position 150 / 170
    assert cache.sync_read(132, 4, [3, 7, 4], True) == bytes.fromhex(
        "FF FF FD 00 FE 0A 00 8A 84 00 04 00 03 07 04 20 F2")
    param = bytes.fromhex("01 96 00 00 00 02 AA 00 00 00")
    assert cache.sync_write(116, 4, param) == bytes.fromhex(
        "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87")
    # Feetech protocol: Sync Read of 8 bytes at 0x38 from IDs 1, 2
    assert PacketCache("sts").sync_read(0x38, 8, [1, 2], False) == bytes.fromhex("FF FF FE 06 82 38 08 01 02 36")


@pytest.mark.parametrize("protocol", [2, 1, "sts"])
def test_sync_write_packets_are_the_sdks(protocol):
    rng = random.Random(7)
    cache = PacketCache(protocol)
    for _ in range(300):
        n, size = rng.randrange(1, 33), rng.choice([1, 2, 4])
        ids = rng.sample(range(0, 253), n)
        param = b"".join(bytes((i,)) + bytes(rng.randrange(256) for _ in range(size)) for i in ids)
        if protocol == 2 and b"\xff\xff\xfd" in param:
            continue                                      # stuffing: see the next test
        address = rng.randrange(0, 250 if protocol != 2 else 700)
        assert cache.sync_write(address, size, param) == sdk_sync_write(protocol, address, size, param)


def test_stuffed_sync_write_follows_the_emanual_where_the_sdk_does_not(make_sim):
    """``FF FF FD`` in the parameters is stuffed (``FF FF FD FD``, LEN counts the extra byte): dynamixel_sdk
    4.1.0 computes that packet and then sends the unstuffed one. The simulator decodes ours to the value."""
    value = -131073                                       # 0xFFFDFFFF: bytes FF FF FD FF
    param = bytes((1,)) + value.to_bytes(4, "little", signed=True) + bytes((2, 5, 0, 0, 0))
    ours = PacketCache(2).sync_write(104, 4, param)
    body = bytes((0x83, 104, 0, 4, 0, 1, 0xFF, 0xFF, 0xFD, 0xFD, 0xFF, 2, 5, 0, 0, 0))
    head = bytes((0xFF, 0xFF, 0xFD, 0x00, 0xFE, len(body) + 2, 0))
    crc = crc16(head + body)
    assert ours == head + body + bytes((crc & 0xFF, crc >> 8))
    assert sdk_sync_write(2, 104, 4, param) != ours and len(sdk_sync_write(2, 104, 4, param)) == len(ours) - 1
    sim = make_sim([("XL430-W250", 1), ("XL430-W250", 2)])
    m = get_model("XL430-W250")
    with open_bus("dynamixel", 2, sim.url, 1_000_000, {1: m, 2: m}) as bus:
        bus.sync_write("goal_velocity", {1: value, 2: 5})
    rec = sim.log_records[-1]
    assert rec["instruction"] == "sync_write" and rec["ok"] and rec["values"] == {"1": value, "2": 5}


@pytest.mark.parametrize("protocol,fast", [(2, False), (2, True), ("sts", False)])
def test_sync_read_packets_are_the_sdks(protocol, fast):
    rng = random.Random(3)
    cache = PacketCache(protocol)
    for _ in range(200):
        ids = rng.sample(range(0, 253), rng.randrange(1, 33))
        address, size = rng.randrange(0, 250), rng.randrange(1, 9)
        assert cache.sync_read(address, size, ids, fast) == sdk_sync_read(protocol, address, size, ids, fast)


# ---------------------------------------------------------------------------------------------- bytes in
class StreamPort:
    """Serves a fixed byte stream: to the SDK as a PortHandler (``readPort``; timed out once it is
    exhausted), to ``Wire`` as a pyserial port."""

    def __init__(self, data: bytes) -> None:
        self.data, self.at = data, 0
        self.is_using = False
        self.timeout = 0

    def readPort(self, n):  # noqa: N802 - SDK hook
        return list(self.read(n))

    def read(self, n=1):
        out = self.data[self.at:self.at + max(n, 0)]
        self.at += len(out)
        return out

    def isPacketTimeout(self):  # noqa: N802 - SDK hook
        return self.at >= len(self.data)

    def reset_input_buffer(self):
        pass


def p2_status(sid, params, error=0, stuffed=True):
    body = bytes((0x55, error)) + bytes(params)
    if stuffed:
        from puppet.bus.frame import stuff
        body = stuff(body)
    head = bytes((0xFF, 0xFF, 0xFD, 0x00, sid, (len(body) + 2) & 0xFF, (len(body) + 2) >> 8))
    crc = crc16(head + body)
    return head + body + bytes((crc & 0xFF, crc >> 8))


def onebyte_status(sid, params, error=0):
    body = bytes((sid, len(params) + 2, error)) + bytes(params)
    return b"\xff\xff" + body + bytes((~sum(body) & 0xFF,))


def _pieces(draw_status):
    """A byte stream of status packets, garbage, corrupted and truncated packets."""
    piece = st.one_of(
        st.builds(draw_status, st.integers(0, 0xFE), st.binary(max_size=12), st.integers(0, 0x90)),
        st.binary(max_size=6),
        st.sampled_from([b"\xff", b"\xff\xff", b"\xff\xff\xfd", b"\xff\xff\xfd\xfd", b"\xff\xff\xfd\x00"]),
        st.builds(lambda p, k: p[:-1] + bytes(((p[-1] + k) & 0xFF,)),
                  st.builds(draw_status, st.integers(0, 0xFC), st.binary(max_size=8), st.just(0)),
                  st.integers(1, 255)),
        st.builds(lambda p, k: p[:k], st.builds(draw_status, st.integers(0, 0xFC), st.binary(max_size=8),
                                                 st.just(0)), st.integers(1, 10)),
    )
    return st.lists(piece, max_size=8).map(b"".join)


def _compare(data, sdk_rx, parse, max_id, fix=lambda rx: rx):
    sdk_port, ours_port = StreamPort(data), StreamPort(data)
    wire = Wire(ours_port)
    codes = {0: SUCCESS}
    for _ in range(40):
        rx, result = sdk_rx(sdk_port)
        got, packet = wire.receive(parse, max_id, time.perf_counter() - 1.0)
        expected = codes.get(result, TIMEOUT if result in (-3001, -6) else CORRUPT)
        assert got == expected, (data.hex(" "), got, expected)
        if got == SUCCESS:
            assert fix(packet) == bytes(rx[:len(fix(packet))])
        if got == TIMEOUT:
            return


@settings(max_examples=300, deadline=None)
@given(_pieces(lambda sid, params, err: p2_status(sid, params, err, stuffed=bool(err & 1))), st.booleans())
@example(bytes.fromhex("FF FF FD 00 01 02 00 55 00 00 00 FF FF FD 00 02 04 00 55 00 DB 39"), False)  # LEN < 4
def test_p2_receive_parses_any_stream_as_the_sdk_does(data, fast):
    ph = dxl.PacketHandler(2.0)
    _compare(data, lambda port: ph.rxPacket(port, fast), parse_p2, 0xFE if fast else 0xFC,
             (lambda rx: rx) if fast else unstuff)


@settings(max_examples=300, deadline=None)
@given(_pieces(onebyte_status))
@example(bytes.fromhex("FF FF 00 00 00 FF FF 00 02 00 FD FF FF 00 03 00 00 FC"))   # LEN 0: the SDK has read 6
@example(bytes.fromhex("FF FF 00 00 00 00"))
def test_onebyte_receive_parses_any_stream_as_the_sdk_does(data):
    ph = scs.protocol_packet_handler()
    _compare(data, ph.rxPacket, parse_onebyte, 0xFD)


def test_fast_segments_check_each_running_crc():
    # e-Manual 2.0 Fast Sync Read status: IDs 3, 7, 4 at 166, 2079, 1023
    raw = bytes.fromhex("FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00"
                        " D1 9E")
    segs = fast_segments(raw, 4)
    assert [(s[1], int.from_bytes(s[2], "little"), s[3]) for s in segs] == [(3, 166, True), (7, 2079, True),
                                                                             (4, 1023, True)]
    bad = bytearray(raw)
    bad[11] ^= 0x01                           # first segment's data garbled; later CRCs computed over it
    assert [s[3] for s in fast_segments(bytes(bad), 4)] == [False, False, False]
    # odd data size: the byte-wise running CRC
    head = bytes.fromhex("FF FF FD 00 FE") + bytes((1 + 2 * 5, 0, 0x55))
    seg1 = bytes((0, 1, 9))
    c1 = crc16(head + seg1)
    seg2 = bytes((c1 & 0xFF, c1 >> 8, 0, 2, 8))
    c2 = crc16(seg2, c1)
    raw = head + seg1 + seg2 + bytes((c2 & 0xFF, c2 >> 8))
    assert [(s[1], s[2], s[3]) for s in fast_segments(raw, 1)] == [(1, b"\x09", True), (2, b"\x08", True)]


# ---------------------------------------------------------------------------------------------- whole bus
FAMILIES = [("XL430-W250", "dynamixel", 2), ("STS3215", "feetech", "sts")]


def _open(sim_or_path, model, driver, protocol, ids, lean, **kw):
    m = get_model(model)
    url = sim_or_path if isinstance(sim_or_path, str) else sim_or_path.url
    bus = open_bus(driver, protocol, url, 1_000_000, {i: m for i in ids}, timeout=kw.pop("timeout", 0.01), **kw)
    bus.frame_wire = lean
    return bus


def _faulted_frame(sim, bus, fault):
    ids = sorted(bus.models)
    if fault:
        sim.inject(*fault[0], **fault[1])
    bus.sync_write("goal_position", {i: 2048 for i in ids})          # where they rest: no motion
    res = bus.sync_read("present_position", ids)
    sim.clear_faults()
    return res


FAULTS = [None, (("silent",), {"id": 3}), (("corrupt",), {"id": 2}), (("drop",), {"id": 4}),
          (("noise",), {"nbytes": 5}), (("delay",), {"seconds": 0.05, "id": 1})]


@pytest.mark.parametrize("model,driver,protocol", FAMILIES, ids=[f[0] for f in FAMILIES])
@pytest.mark.parametrize("fault", FAULTS, ids=["none", "silent", "corrupt", "drop", "noise", "delay"])
def test_faults_end_as_through_the_sdk(make_sim, model, driver, protocol, fault):
    """The same fault on the lean path and through the SDK: the same values, the same missing servos with the
    same reasons, the same counters, the same packets in the simulator's log."""
    outcomes = []
    for lean in (False, True):
        sim = make_sim([(model, i) for i in range(1, 6)], log=None)
        with _open(sim, model, driver, protocol, range(1, 6), lean) as bus:
            res = _faulted_frame(sim, bus, fault)
            time.sleep(0.06)                               # let a delayed reply arrive (and be discarded)
            after = bus.sync_read("present_position")      # the next frame is clean
            counters = bus.counters
        log = [(r["instruction"], r["ids"], r["values"]) for r in sim.log_records]
        outcomes.append((res.values, res.missing, res.alarms, after.values, after.missing,
                         (counters.transactions, counters.retries, counters.timeouts, counters.corrupt,
                          counters.bytes_tx), log))
    assert outcomes[0] == outcomes[1]


@pytest.mark.parametrize("model,driver,protocol", FAMILIES, ids=[f[0] for f in FAMILIES])
def test_frame_over_a_pty_reaches_the_servos(fs, make_sim, model, driver, protocol):
    """Over a pty (the file-descriptor path): the goals in the traffic log are the ones sent, the positions
    read are the servos' own."""
    sim = make_sim([(model, i) for i in range(1, 5)], timing="realistic")
    server = fs.serve_pty(sim)
    try:
        with _open(server.path, model, driver, protocol, range(1, 5), True, timeout=0.05) as bus:
            assert bus._wire().fd is not None
            res = bus.sync_read("present_position")          # at rest: torque off, mid-range
            assert not res.missing and res.values == {i: sim.servo(i).position for i in range(1, 5)}
            goals = {i: 1500 + 100 * i for i in range(1, 5)}
            bus.sync_write("goal_position", goals)
            assert not bus.sync_read("present_position").missing     # answered: the write before it arrived
            writes = [r for r in sim.log_records if r["instruction"] == "sync_write"]
            assert writes[-1]["values"] == {str(i): v for i, v in goals.items()}
            reads = [r for r in sim.log_records if r["instruction"] in ("sync_read", "fast_sync_read")]
            assert reads[-1]["ids"] == [1, 2, 3, 4]
            assert reads[-1]["instruction"] == ("fast_sync_read" if protocol == 2 else "sync_read")
    finally:
        server.close()


# ---------------------------------------------------------------------------------------------- values
def _registers():
    from puppet.servos.tables import _tables
    return [(t.byte_order, r) for t in _tables().values() for r in t.registers.values()]


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(_registers()), st.data())
def test_group_plans_encode_and_decode_as_the_tables_do(reg_order, data):
    """``GroupPlan.pack``/``unpack_all`` (one ``struct`` call per group) against ``encode_value``/``decode_value``
    on every register of every table: the same bytes, the same values, the same error for a value that does
    not fit."""
    from puppet.bus.plan import GroupPlan
    from puppet.servos.tables import RegisterValueError, decode_value, encode_value
    order, reg = reg_order
    ids = data.draw(st.lists(st.integers(0, 252), min_size=1, max_size=8, unique=True))
    lo, hi = reg.limits
    values = data.draw(st.lists(st.integers(lo - 2, hi + 2), min_size=len(ids), max_size=len(ids)))
    plan = GroupPlan(reg.address, reg.size, tuple(ids), reg, order)
    try:
        expected = b"".join(bytes((i,)) + encode_value(reg, order, v) for i, v in zip(ids, values))
    except RegisterValueError as exc:
        with pytest.raises(RegisterValueError, match=re.escape(str(exc))):
            plan.pack(values)
        return
    assert plan.pack(values) == expected
    chunks = [expected[k * (reg.size + 1) + 1:(k + 1) * (reg.size + 1)] for k in range(len(ids))]
    assert plan.unpack_all(chunks) == [decode_value(reg, order, c) for c in chunks]
    assert plan.unpack_all([chunks[0][:-1]]) == [None]


# ---------------------------------------------------------------------------------------------- batching
def test_batched_goals_leave_in_one_write_with_the_read(fs, make_sim):
    """In ``Bus.batched`` the Sync Write is held and goes out in the same write as the Sync Read: one system
    call per frame; the simulator still sees (and logs) the two packets in order, the goals applied."""
    sim = make_sim([("XL430-W250", i) for i in range(1, 5)], timing="realistic")
    server = fs.serve_pty(sim)
    try:
        with _open(server.path, "XL430-W250", "dynamixel", 2, range(1, 5), True, timeout=0.05) as bus:
            bus.torque(True)
            wire = bus._wire()
            sends, real = [], wire.send
            wire.send = lambda packet: (sends.append(packet), real(packet))[1]
            stamps = []
            goals = {i: 2048 + 10 * i for i in range(1, 5)}
            with bus.batched(lambda: stamps.append(len(sends))):
                bus.sync_write("goal_position", goals)
                assert sends == [] and stamps == []             # held
                res = bus.sync_read("present_position")
            assert not res.missing and len(sends) == 1 and stamps == [1]
            assert sends[0] == (PacketCache(2).sync_write(116, 4, b"".join(bytes((i,)) + v.to_bytes(4, "little")
                                                                           for i, v in goals.items()))
                                + PacketCache(2).sync_read(132, 4, [1, 2, 3, 4], True))
            log = [(r["instruction"], r["values"]) for r in sim.log_records[-2:]]
            assert log == [("sync_write", {str(i): v for i, v in goals.items()}), ("fast_sync_read", None)]
            assert {i: sim.servo(i).read("goal_position") for i in goals} == goals
            bus.torque(False)
    finally:
        server.close()


def test_held_goals_leave_before_any_other_transaction_and_at_the_end(make_sim):
    sim = make_sim([("STS3215", i) for i in (1, 2)])
    with _open(sim, "STS3215", "feetech", "sts", (1, 2), True) as bus:
        with bus.batched():
            bus.sync_write("goal_position", {1: 2000, 2: 2100})
            assert bus.read(1, "goal_position") == 2000         # a single read (SDK): the goals went first
        assert [r["instruction"] for r in sim.log_records[-2:]] == ["sync_write", "read"]
        sent = []
        with bus.batched(lambda: sent.append(True)):
            bus.sync_write("goal_position", {1: 2050, 2: 2150})
        assert sent == [True] and sim.log_records[-1]["instruction"] == "sync_write"
        assert bus.read(2, "goal_position") == 2150
        bus.frame_wire = False                                   # the SDK path holds nothing
        with bus.batched(lambda: sent.append(False)):
            bus.sync_write("goal_position", {1: 2048, 2: 2048})
            assert sim.servo(1).read("goal_position") == 2048
        assert sent == [True]


def test_a_vanished_port_fails_the_batched_goal_write_not_the_read(fs, make_sim):
    """The write that carries held goals fails when the port is gone: that is raised (as the SDK path raised it
    from ``sync_write``), not reported as servos missing from the read."""
    from puppet.errors import BusOperationError
    sim = make_sim([("XL430-W250", i) for i in (1, 2)])
    server = fs.serve_pty(sim)
    with _open(server.path, "XL430-W250", "dynamixel", 2, (1, 2), True, timeout=0.05) as bus:
        assert not bus.sync_read("present_position").missing
        server.close()
        with pytest.raises(BusOperationError, match="sync write"):
            with bus.batched():
                bus.sync_write("goal_position", {1: 2048, 2: 2048})
                bus.sync_read("present_position")
