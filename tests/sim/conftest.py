"""Fixtures for the firmware_sim tests: buses, vendor-SDK ports in-process and over a pty."""
from __future__ import annotations

import pytest

import firmware_sim


class VirtualClock:
    """A clock the test advances by hand [s]."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


@pytest.fixture(autouse=True)
def patient_sdk_clients(monkeypatch):
    """The SDKs' fixed 34 ms reply budget (2 x LATENCY_TIMER 16 ms + 2) is tight on a loaded 2-core test
    machine, where a pty served in this same process competes for the GIL with the SDK's busy poll. The
    firmware is what is under test, not the client's patience: give the clients 2 x 100 + 2 ms. Faults that
    must time out delay replies by 500 ms."""
    import dynamixel_sdk.port_handler as dxl_port
    import scservo_sdk.port_handler as scs_port

    monkeypatch.setattr(dxl_port, "LATENCY_TIMER", 100)
    monkeypatch.setattr(scs_port, "LATENCY_TIMER", 100)


@pytest.fixture
def vclock() -> VirtualClock:
    return VirtualClock()


@pytest.fixture
def make_bus():
    """Factory ``make_bus(servos, **kwargs)``; every bus is closed after the test."""
    buses = []

    def make(servos, **kwargs):
        bus = firmware_sim.SimBus(servos, **kwargs)
        buses.append(bus)
        return bus

    yield make
    for bus in buses:
        bus.close()


@pytest.fixture
def sdk_port():
    """Factory ``sdk_port(sdk_module, bus, baud=1_000_000, pty=False)`` -> an opened PortHandler,
    in-process (``sim://``) or through a pty served for the test."""
    opened = []

    def make(sdk, bus, baud=1_000_000, pty=False):
        if pty:
            server = firmware_sim.serve_pty(bus)
            ph = sdk.PortHandler(server.path)
            ph.baudrate = baud
            assert ph.openPort()
            opened.append((ph, server))
        else:
            ph = firmware_sim.attach_sdk_port(sdk.PortHandler("sim"), bus, baud)
            opened.append((ph, None))
        return ph

    yield make
    for ph, server in opened:
        try:
            ph.closePort()
        except Exception:  # noqa: BLE001
            pass
        if server is not None:
            server.close()
