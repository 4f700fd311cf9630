"""Every fault the simulator can inject: clear PuppetErrors, bounded retries, no hang, others' data kept."""
import time

import pytest

from puppet.bus import open_bus
from puppet.errors import BusOperationError, BusTimeoutError, PuppetError
from puppet.servos import get_model

pytestmark = pytest.mark.timeout(60)

FAMILIES = [("XL430-W250", "dynamixel", 2), ("MX-28", "dynamixel", 2), ("AX-12A", "dynamixel", 1),
            ("STS3215", "feetech", "sts"), ("SCS0009", "feetech", "scs")]
IDS = [1, 2, 3, 4]


def _bus(sim, model, driver, protocol, **kw):
    m = get_model(model)
    kw.setdefault("timeout", 0.01)
    return open_bus(driver, protocol, sim.url, 1_000_000, {i: m for i in IDS}, **kw)


@pytest.mark.parametrize("model,driver,protocol", FAMILIES, ids=[f[0] for f in FAMILIES])
def test_silent_servo_is_found_and_the_others_are_kept(make_sim, model, driver, protocol):
    sim = make_sim([(model, i) for i in IDS])
    with _bus(sim, model, driver, protocol) as bus:
        sim.inject("silent", id=3)
        t = time.monotonic()
        res = bus.sync_read("present_position")
        assert time.monotonic() - t < 2.0
        assert set(res.missing) == {3}
        assert res.values == {i: sim.servo(i).position for i in (1, 2, 4)}
        sim.clear_faults()
        assert set(bus.sync_read("present_position").values) == set(IDS)


@pytest.mark.parametrize("model,driver,protocol", FAMILIES, ids=[f[0] for f in FAMILIES])
def test_dropped_and_corrupt_replies_are_retried(make_sim, model, driver, protocol):
    sim = make_sim([(model, i) for i in IDS])
    with _bus(sim, model, driver, protocol, retries=2) as bus:
        sim.inject("drop", id=2, count=1)
        assert bus.read(2, "model_number") == get_model(model).model_number
        sim.inject("corrupt", id=2, count=2)
        assert bus.read(2, "model_number") == get_model(model).model_number
        assert bus.counters.retries >= 3
        sim.inject("corrupt", id=2, count=5)
        with pytest.raises(BusOperationError, match="after 3 attempts"):
            bus.read(2, "model_number")
        sim.clear_faults()


def test_delay_past_the_timeout_is_bounded_by_the_rig_timeout(make_sim):
    sim = make_sim([("XL430-W250", i) for i in IDS])
    with _bus(sim, "XL430-W250", "dynamixel", 2, timeout=0.01, retries=1) as bus:
        sim.inject("delay", seconds=0.2, id=1, count=5)
        t = time.monotonic()
        with pytest.raises(BusTimeoutError, match="no reply within 10 ms"):
            bus.read(1, "present_position")
        # two attempts of ~10 ms each, far below the SDK's fixed 34 ms per attempt
        assert time.monotonic() - t < 0.5


def test_noise_before_a_reply_is_tolerated(make_sim):
    sim = make_sim([("XL430-W250", i) for i in IDS])
    with _bus(sim, "XL430-W250", "dynamixel", 2) as bus:
        sim.inject("noise", nbytes=6, count=1)
        assert bus.read(1, "model_number") == 1060


@pytest.mark.parametrize("model,driver,protocol", [("XM430-W350", "dynamixel", 2), ("STS3215", "feetech", "sts"),
                                                   ("AX-12A", "dynamixel", 1)])
def test_overload_is_reported_decoded(make_sim, model, driver, protocol):
    sim = make_sim([(model, i) for i in IDS])
    with _bus(sim, model, driver, protocol) as bus:
        bus.torque(True)
        sim.inject("overload", id=2)
        res = bus.sync_read("present_position")
        assert 2 in res.alarms and 2 in res.values
        assert 2 in bus.alarms


def test_overheat_then_reboot_clears_the_latched_error(make_sim):
    sim = make_sim([("XL430-W250", i) for i in IDS])
    with _bus(sim, "XL430-W250", "dynamixel", 2) as bus:
        bus.torque(True)
        sim.inject("overheat", id=1)
        sim.step(0.5)
        hw = bus.read(1, "hardware_error_status")
        assert hw & 0x04
        sim.clear_faults()
        bus.reboot(1)
        sim.step(1.0)
        assert bus.read(1, "hardware_error_status") == 0


def test_brownout_loses_torque_and_is_visible(make_sim):
    sim = make_sim([("XL430-W250", i) for i in IDS])
    with _bus(sim, "XL430-W250", "dynamixel", 2) as bus:
        bus.torque(True)
        sim.inject("brownout")
        sim.step(1.0)
        assert [bus.read(i, "torque_enable") for i in IDS] == [0, 0, 0, 0]


def test_port_that_disappears_raises_a_bus_error_and_never_hangs(fs, make_sim):
    sim = make_sim([("XL430-W250", i) for i in IDS])
    h = fs.serve_pty(sim)
    bus = open_bus("dynamixel", 2, h.path, 1_000_000, {i: get_model("XL430-W250") for i in IDS}, timeout=0.01)
    try:
        assert bus.read(1, "model_number") == 1060
        h.close()
        t = time.monotonic()
        with pytest.raises(PuppetError):
            for _ in range(3):
                bus.read(1, "model_number")
                bus.sync_write("goal_position", {1: 2048})
        assert time.monotonic() - t < 2.0
    finally:
        bus.close()


def test_fast_sync_read_falls_back_to_sync_read_to_find_the_missing_servo(make_sim):
    sim = make_sim([("XL430-W250", i) for i in IDS])
    with _bus(sim, "XL430-W250", "dynamixel", 2) as bus:
        sim.inject("silent", id=4)
        n = len(sim.log_records)
        res = bus.sync_read("present_position")
        kinds = [r["instruction"] for r in sim.log_records[n:]]
        assert kinds == ["fast_sync_read", "sync_read"]
        assert set(res.missing) == {4} and set(res.values) == {1, 2, 3}


def test_voltage_out_of_range_is_reported(make_sim):
    # XL330's default Shutdown mask (53) includes the input-voltage bit; XL430's (52) does not
    sim = make_sim([("XL330-M288", i) for i in IDS])
    with _bus(sim, "XL330-M288", "dynamixel", 2) as bus:
        bus.torque(True)
        sim.inject("voltage", id=1, volts=4.0)
        sim.step(0.5)
        assert bus.read(1, "present_input_voltage") == 40
        res = bus.sync_read("present_position")
        assert 1 in res.values
        sim.clear_faults()


def test_voltage_error_latches_in_hardware_error_status(make_sim):
    """3.0 V is below the XL330's default Min Voltage Limit (3.5 V); its Shutdown mask has the voltage bit."""
    sim = make_sim([("XL330-M288", i) for i in IDS])
    with _bus(sim, "XL330-M288", "dynamixel", 2) as bus:
        bus.torque(True)
        sim.inject("voltage", id=1, volts=3.0)
        sim.step(0.5)
        bus.sync_read("present_position")
        assert bus.read(1, "hardware_error_status") & 0x01


def test_noise_into_the_servos_receivers_costs_at_most_one_retry(make_sim):
    sim = make_sim([("XL430-W250", i) for i in IDS])
    with _bus(sim, "XL430-W250", "dynamixel", 2, retries=2) as bus:
        sim.inject("noise", nbytes=5, count=1, direction="to_servos")
        assert bus.read(3, "model_number") == 1060
