"""The vendor SDKs as independent clients of the same simulated bus: what puppet writes, the SDK reads back,
and the other way round; and scservo_sdk's process-wide byte-order switch cannot disturb puppet's buses."""
import dynamixel_sdk as dxl
import pytest
import scservo_sdk as scs

from puppet.bus import open_bus
from puppet.servos import get_model

from drv_helpers import wait_for

pytestmark = pytest.mark.timeout(60)


def test_dynamixel_sdk_reads_what_puppet_wrote_and_vice_versa(fs, make_sim):
    sim = make_sim([("XM430-W350", i) for i in (1, 2, 3)])
    m = get_model("XM430-W350")
    port = fs.attach_sdk_port(dxl.PortHandler("sim"), sim)
    ph = dxl.PacketHandler(2.0)
    with open_bus("dynamixel", 2, sim.url, 1_000_000, {i: m for i in (1, 2, 3)}) as bus:
        bus.torque(True)
        bus.sync_write("goal_position", {1: 1000, 2: 3000, 3: 2048})
        for i, g in ((1, 1000), (2, 3000), (3, 2048)):
            value, result, error = ph.read4ByteTxRx(port, i, 116)
            assert (value, result, error) == (g, dxl.COMM_SUCCESS, 0)
        assert ph.write4ByteTxRx(port, 2, 116, 2500)[0] == dxl.COMM_SUCCESS
        assert bus.read(2, "goal_position") == 2500
        sim.step(2.0)
        res = bus.sync_read("present_position")
        group = dxl.GroupSyncRead(port, ph, 132, 4)
        for i in (1, 2, 3):
            group.addParam(i)
        assert group.txRxPacket() == dxl.COMM_SUCCESS
        assert res.values == {i: group.getData(i, 132, 4) for i in (1, 2, 3)}


def test_scservo_sdk_global_byte_order_switch_does_not_disturb_puppet(fs, make_sim):
    sts = make_sim([("STS3215", 1), ("STS3215", 2)])
    m = get_model("STS3215")
    with open_bus("feetech", "sts", sts.url, 1_000_000, {1: m, 2: m}) as bus:
        ph_scs = scs.PacketHandler(1)          # another user of scservo_sdk asks for big-endian (SCS) ...
        try:
            port = fs.attach_sdk_port(scs.PortHandler("sim"), sts)
            bus.torque(True)
            bus.sync_write("goal_position", {1: 3000, 2: 1000})
            wait_for(lambda: sts.servo(2).read("goal_position") == 1000)
            assert bus.read(1, "goal_position") == 3000          # ... puppet's STS bus still reads LE
            assert bus.ping(1).model == "STS3215"
            # the SDK itself, switched to big-endian, now misreads the STS word (the bug puppet avoids).
            # (Both hosts hear every reply on the shared line, and scservo_sdk never discards stale input,
            # so clear it by hand first.)
            port.ser.reset_input_buffer()
            value, result, _ = ph_scs.read2ByteTxRx(port, 1, 42)
            assert result == scs.COMM_SUCCESS and value == int.from_bytes((3000).to_bytes(2, "little"), "big")
            ph_sts = scs.PacketHandler(0)
            port.ser.reset_input_buffer()
            assert ph_sts.read2ByteTxRx(port, 1, 42)[0] == 3000  # switched back: correct again
        finally:
            scs.PacketHandler(0)               # leave the process-wide default as it was
