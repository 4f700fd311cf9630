"""Port opening helpers: the Linux USB latency-timer warning."""
from pathlib import Path

from puppet.bus.port import latency_timer_path, latency_warning


def test_latency_timer_warning_with_the_fix(tmp_path):
    f = tmp_path / "latency_timer"
    f.write_text("16\n")
    w = latency_warning("/dev/ttyUSB0", f)
    assert "16 ms" in w and f"echo 1 | sudo tee {f}" in w
    f.write_text("1\n")
    assert latency_warning("/dev/ttyUSB0", f) is None


def test_latency_timer_path_only_for_usb_serial_devices(tmp_path):
    assert latency_timer_path("/dev/ttyUSB3") == Path("/sys/bus/usb-serial/devices/ttyUSB3/latency_timer")
    link = tmp_path / "by-id-adapter"
    link.symlink_to("/dev/ttyUSB7")
    assert latency_timer_path(str(link)) == Path("/sys/bus/usb-serial/devices/ttyUSB7/latency_timer")
    assert latency_timer_path("socket://localhost:4000") is None
    assert latency_timer_path("/dev/pts/3") is None
    assert latency_warning("sim://bus-1") is None


def test_an_unsupported_baud_is_its_own_init_error_listing_the_valid_rates():
    import pytest

    from puppet.bus import open_bus
    from puppet.bus.port import UnsupportedBaudError
    from puppet.errors import BusInitError

    with pytest.raises(UnsupportedBaudError, match=r"baud 12345 is not supported .*valid choices: .*1000000"):
        open_bus("dynamixel", 2, "/dev/nonexistent-puppet-port", 12345)
    assert issubclass(UnsupportedBaudError, BusInitError)
    with pytest.raises(BusInitError) as info:     # a missing port is not mistaken for a bad baud
        open_bus("dynamixel", 2, "/dev/nonexistent-puppet-port", 1000000)
    assert not isinstance(info.value, UnsupportedBaudError)
