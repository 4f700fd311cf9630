"""Every backend and model against firmware_sim: in-process, over a pty and over TCP (socket://).

The simulator's own register view (``SimServo.read``, which bypasses the protocol) is the independent
reference for what the driver wrote and read.
"""
import pytest

from puppet.bus import open_bus
from puppet.errors import BusError, ServoStatusError, UnknownNameError
from puppet.servos import get_model

from drv_helpers import wait_for

pytestmark = pytest.mark.timeout(60)

# (model, driver, protocol, family-specific register names in the simulator)
CASES = [
    ("XL330-M288", "dynamixel", 2), ("XL430-W250", "dynamixel", 2), ("XM430-W350", "dynamixel", 2),
    ("MX-28", "dynamixel", 2), ("AX-12A", "dynamixel", 1), ("STS3215", "feetech", "sts"),
    ("SCS0009", "feetech", "scs"),
]
IDS = [1, 2, 5]


def _open(sim, driver, protocol, model, url=None, **kw):
    m = get_model(model)
    return open_bus(driver, protocol, url or sim.url, 1_000_000, {i: m for i in IDS}, **kw)


@pytest.fixture(params=["inprocess", "pty", "tcp"])
def transport(request, fs):
    return request.param


def _url(fs, sim, transport, closers):
    if transport == "inprocess":
        return sim.url
    if transport == "pty":
        h = fs.serve_pty(sim)
        closers.append(h)
        return h.path
    h = fs.serve_tcp(sim, "127.0.0.1", 0)
    closers.append(h)
    return h.url


@pytest.mark.parametrize("model,driver,protocol", CASES, ids=[c[0] for c in CASES])
def test_model_over_transport(fs, make_sim, transport, model, driver, protocol):
    sim = make_sim([(model, i) for i in IDS])
    closers = []
    try:
        url = _url(fs, sim, transport, closers)
        # a pty/TCP server thread shares this process's GIL: a patient reply budget on a loaded machine
        with _open(sim, driver, protocol, model, url, timeout=0.02 if transport == "inprocess" else 0.1) as bus:
            m = get_model(model)
            # ping / scan
            p = bus.ping(2)
            assert p is not None and p.model == model and p.model_number == m.model_number
            assert bus.ping(9) is None
            assert [r.id for r in bus.scan(range(0, 8))] == IDS
            # read/write a register by name
            bus.write(5, "return_delay_time", 0)
            assert sim.servo(5).read("return_delay_time") == 0
            assert bus.read(5, "model_number") == m.model_number
            # torque
            bus.torque(True)
            assert all(sim.servo(i).torque_enabled for i in IDS)
            # sync write of goals, one packet
            goals = {1: m.center - 100, 2: m.center, 5: m.center + 77}
            n_before = len(sim.log_records)
            bus.sync_write("goal_position", goals)
            # no reply to a sync write: over a pty/TCP the simulator may still be reading it
            wait_for(lambda: len(sim.log_records) > n_before)
            new = sim.log_records[n_before:]
            assert [r["instruction"] for r in new] == ["sync_write"]
            for i, g in goals.items():
                assert sim.servo(i).read("goal_position") == g
            # sync read of present positions equals the simulator's own view
            for _ in range(3):
                sim.step(0.5)
            res = bus.sync_read("present_position")
            assert not res.missing
            assert res.values == {i: sim.servo(i).position for i in IDS}
            bus.torque(False)
            assert not any(sim.servo(i).torque_enabled for i in IDS)
    finally:
        for h in closers:
            h.close()


def test_sync_read_uses_fast_sync_read_where_the_model_has_it(make_sim):
    sim = make_sim([("XL430-W250", i) for i in IDS])
    with _open(sim, "dynamixel", 2, "XL430-W250") as bus:
        n = len(sim.log_records)
        bus.sync_read("present_position")
        assert [r["instruction"] for r in sim.log_records[n:]] == ["fast_sync_read"]
    sim2 = make_sim([("MX-28", i) for i in IDS])
    with _open(sim2, "dynamixel", 2, "MX-28") as bus:
        n = len(sim2.log_records)
        bus.sync_read("present_position")
        assert [r["instruction"] for r in sim2.log_records[n:]] == ["sync_read"]


def test_bulk_read_mixed_models(make_sim):
    sim = make_sim([("XL430-W250", 1), ("MX-28", 2), ("XM430-W350", 3)])
    models = {1: get_model("XL430-W250"), 2: get_model("MX-28"), 3: get_model("XM430-W350")}
    with open_bus("dynamixel", 2, sim.url, 1_000_000, models) as bus:
        n = len(sim.log_records)
        out = bus.bulk_read([(1, "present_position"), (2, "present_temperature"), (3, "model_number"),
                             (1, "model_number")])
        assert out[(1, "present_position")] == sim.servo(1).position
        assert out[(2, "present_temperature")] == sim.servo(2).read("present_temperature")
        assert out[(3, "model_number")] == 1020 and out[(1, "model_number")] == 1060
        # one packet per round (each ID at most once per Bulk Read); the left-over single item is a Read
        assert [r["instruction"] for r in sim.log_records[n:]] == ["bulk_read", "read"]


def test_protocol1_bulk_read_does_not_hit_the_sdk_typeerror(make_sim):
    sim = make_sim([("AX-12A", 1), ("AX-12A", 2)])
    models = {1: get_model("AX-12A"), 2: get_model("AX-12A")}
    with open_bus("dynamixel", 1, sim.url, 1_000_000, models) as bus:
        out = bus.bulk_read([(1, "present_position"), (2, "present_temperature")])
        assert out[(1, "present_position")] == sim.servo(1).position
        assert out[(2, "present_temperature")] == sim.servo(2).read("present_temperature")


def test_reboot_dynamixel(make_sim):
    sim = make_sim([("XM430-W350", 1)])
    with open_bus("dynamixel", 2, sim.url, 1_000_000, {1: get_model("XM430-W350")}) as bus:
        bus.write(1, "led", 1)
        bus.reboot(1)
        sim.step(1.0)
        assert bus.ping(1) is not None
        assert bus.read(1, "led") == 0        # RAM back to defaults


def test_error_status_without_parameters_is_a_clear_error_not_indexerror(make_sim):
    sim = make_sim([("XL430-W250", 1)])
    with open_bus("dynamixel", 2, sim.url, 1_000_000, {1: get_model("XL430-W250")}) as bus:
        with pytest.raises(ServoStatusError, match="access error"):
            bus.read_raw(1, 700, 4)      # beyond the table: Access Error status with no parameters
        # the bus is still usable (the SDK's is_using flag was reset)
        assert bus.read(1, "model_number") == 1060


def test_eeprom_write_with_torque_on_is_reported(make_sim):
    sim = make_sim([("XL430-W250", 1)])
    with open_bus("dynamixel", 2, sim.url, 1_000_000, {1: get_model("XL430-W250")}) as bus:
        bus.torque(True)
        with pytest.raises(ServoStatusError, match="access error"):
            bus.write(1, "return_delay_time", 0)


def test_unknown_register_and_wrong_protocol(make_sim):
    sim = make_sim([("XL430-W250", 1)])
    with open_bus("dynamixel", 2, sim.url, 1_000_000, {1: get_model("XL430-W250")}) as bus:
        with pytest.raises(UnknownNameError, match="valid choices"):
            bus.read(1, "goal_positon")
    with pytest.raises(BusError, match="protocol"):
        open_bus("dynamixel", 2, sim.url, 1_000_000, {1: get_model("AX-12A")})


def test_sts_and_scs_buses_coexist_in_one_process(make_sim):
    """scservo_sdk's PacketHandler(end) flips a module-global byte order; our backend never uses it."""
    import scservo_sdk
    sts = make_sim([("STS3215", 1)])
    scs = make_sim([("SCS0009", 1)])
    before = scservo_sdk.scservo_def.SCS_END if hasattr(scservo_sdk, "scservo_def") else None
    with open_bus("feetech", "sts", sts.url, 1_000_000, {1: get_model("STS3215")}) as a, \
            open_bus("feetech", "scs", scs.url, 1_000_000, {1: get_model("SCS0009")}) as b:
        for _ in range(2):
            assert a.ping(1).model == "STS3215" and b.ping(1).model == "SCS0009"
            a.torque(True), b.torque(True)
            a.sync_write("goal_position", {1: 3000})
            b.sync_write("goal_position", {1: 700})
            assert sts.servo(1).read("goal_position") == 3000
            assert scs.servo(1).read("goal_position") == 700
    if before is not None:
        assert before == scservo_sdk.scservo_def.SCS_END


@pytest.mark.parametrize("model,driver,protocol,tx", [
    # Sync Write of Goal Position to IDs 1, 2, 5 + Sync Read instruction, counted by hand from the frames:
    # P2.0: FF FF FD 00 FE LEN2 INST ADDR2 SIZE2 [ID D4]x3 CRC2 = 14 + 15; FF FF FD 00 FE LEN2 INST ADDR2
    # SIZE2 ID x3 CRC2 = 14 + 3.  STS: FF FF FE LEN INST ADDR SIZE [ID D2]x3 CHK = 8 + 9; sync read 8 + 3.
    ("XM430-W350", "dynamixel", 2, (29, 17)), ("STS3215", "feetech", "sts", (17, 11)),
])
def test_counted_bytes_match_hand_counted_frames(make_sim, model, driver, protocol, tx):
    sim = make_sim([(model, i) for i in IDS])
    with _open(sim, driver, protocol, model) as bus:
        before = bus.counters.bytes_tx
        bus.sync_write("goal_position", {i: 2048 for i in IDS})
        assert bus.counters.bytes_tx - before == tx[0]
        before = bus.counters.bytes_tx
        assert set(bus.sync_read("present_position", fast=False).values) == set(IDS)
        assert bus.counters.bytes_tx - before == tx[1]
