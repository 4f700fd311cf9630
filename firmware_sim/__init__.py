"""firmware_sim: a byte-exact simulated servo bus for Dynamixel (Protocol 1.0 and 2.0) and Feetech
(SCS/STS). The unmodified vendor SDKs and any serial client talk to it over a pty, TCP or the
in-process ``sim://`` pyserial URL. Never imports ``puppet``. API: firmware_sim/API.md.
"""
from __future__ import annotations

import serial as _serial

from firmware_sim.bus import SimBus
from firmware_sim.errors import SimClosedError, SimConfigError, SimError
from firmware_sim.sdk import attach_sdk_port
from firmware_sim.servo import SimServo
from firmware_sim.tables import FAMILIES, MODELS, get_model

if "firmware_sim.urlhandler" not in _serial.protocol_handler_packages:
    _serial.protocol_handler_packages.append("firmware_sim.urlhandler")


def serve_pty(bus: SimBus, check_baud: bool = True):
    """Serve ``bus`` on a new pseudo-terminal; returns a handle with ``.path`` and ``.close()``."""
    from firmware_sim.transport_pty import PtyServer

    return PtyServer(bus, check_baud=check_baud)


def serve_tcp(bus: SimBus, host: str = "127.0.0.1", port: int = 0):
    """Serve ``bus`` as raw bytes over TCP (like ser2net); handle with ``.address``, ``.url``, ``.close()``."""
    from firmware_sim.transport_tcp import TcpServer

    return TcpServer(bus, host, port)


__all__ = ["SimBus", "SimServo", "SimError", "SimConfigError", "SimClosedError", "MODELS", "FAMILIES",
           "get_model", "attach_sdk_port", "serve_pty", "serve_tcp"]
