"""Packet codecs against the e-manual examples and the vendor SDK's own implementations."""
from __future__ import annotations

import dynamixel_sdk as dx
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_sim import codec

H = bytes.fromhex


def test_crc_matches_emanual_examples():
    # ping ID1, broadcast ping, read PresPos -> CRCs printed in the e-manual (E2)
    assert codec.p2_packet(1, 0x01) == H("FF FF FD 00 01 03 00 01 19 4E")
    assert codec.p2_packet(0xFE, 0x01) == H("FF FF FD 00 FE 03 00 01 31 42")
    assert codec.p2_packet(1, 0x02, H("84 00 04 00")) == H("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15")
    assert codec.p2_status(1, 0, H("06 04 26")) == H("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D")
    assert codec.p2_status(1, 0, H("A6 00 00 00")) == H("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0")
    assert codec.p2_status(1, 0) == H("FF FF FD 00 01 04 00 55 00 A1 0C")


def test_fast_sync_read_status_is_byte_identical_to_emanual():
    seg = [(0, 3, (166).to_bytes(4, "little")), (0, 7, (2079).to_bytes(4, "little")),
           (0, 4, (1023).to_bytes(4, "little"))]
    assert codec.p2_fast_status(seg) == H(
        "FF FF FD 00 FE 19 00 55 00 03 A6 00 00 00 84 08 00 07 1F 08 00 00 16 CA 00 04 FF 03 00 00 D1 9E")


@settings(max_examples=50, deadline=None)
@given(st.binary(min_size=0, max_size=64))
def test_crc_equals_sdk_update_crc(data):
    handler = dx.Protocol2PacketHandler()
    assert codec.crc16(data) == handler.updateCRC(0, list(data), len(data))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.sampled_from([0x00, 0xFD, 0xFF, 0x12]), min_size=0, max_size=24))
def test_stuffing_equals_sdk_and_round_trips(params):
    # SDK addStuffing works on a full packet list; compare the packet it builds with ours
    pkt = [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0, 0, 0x03] + params + [0, 0]
    length = len(params) + 3
    pkt[5], pkt[6] = length & 0xFF, length >> 8
    handler = dx.Protocol2PacketHandler()
    sdk = handler.addStuffing(list(pkt))
    ours = codec.p2_packet(1, 0x03, bytes(params))
    assert bytes(sdk[:-2]) == ours[:-2]
    assert codec.unstuff(codec.stuff(bytes(params))) == bytes(params)


def test_stuffing_edge_case():
    assert codec.stuff(H("03 FF FF FD 00")) == H("03 FF FF FD FD 00")
    assert codec.unstuff(H("03 FF FF FD FD 00")) == H("03 FF FF FD 00")


def test_protocol1_checksum_examples():
    assert codec.p1_packet(1, 0x03, H("0C 64 AA")) == H("FF FF 01 05 03 0C 64 AA DC")
    # E1 sync write and bulk read examples
    assert codec.p1_packet(0xFE, 0x83, H("1E 04 00 10 00 50 01 01 20 02 60 03")) == \
        H("FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67")
    assert codec.p1_packet(0xFE, 0x92, H("00 02 01 1E 02 02 24")) == H("FF FF FE 09 92 00 02 01 1E 02 02 24 1D")
    # Feetech examples (FTP): sync read and its first reply
    assert codec.p1_packet(0xFE, 0x82, H("38 08 01 02")) == H("FF FF FE 06 82 38 08 01 02 36")
    assert codec.p1_packet(1, 0x00, H("00 08 00 00 00 00 79 1E")) == H("FF FF 01 0A 00 00 08 00 00 00 00 79 1E 55")


@settings(max_examples=50, deadline=None)
@given(st.integers(-32767, 32767))
def test_feetech_sign_magnitude_matches_scservo(value):
    import scservo_sdk as sc

    from firmware_sim.memory import decode, encode
    from firmware_sim.tables import get_model
    reg = get_model("STS3215").table.by_name["goal_position"]
    raw = encode(reg, value)
    word = int.from_bytes(raw, "little")
    assert word == (sc.SCS_TOSCS(value, 15) if value < 0 else value)
    assert sc.SCS_TOHOST(word, 15) == value == decode(reg, raw)
    big = get_model("SCS0009").table.by_name["present_speed"]
    assert decode(big, encode(big, value, True), True) == value
