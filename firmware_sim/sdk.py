"""Helpers for vendor-SDK clients of the simulator (no SDK import here)."""
from __future__ import annotations

from typing import Any

import serial


def attach_sdk_port(port_handler: Any, bus: Any, baud: int = 1_000_000) -> Any:
    """Wire a ``dynamixel_sdk``/``scservo_sdk`` PortHandler to ``bus`` in-process.

    Replaces ``port_handler.ser`` with ``serial.serial_for_url(bus.url, baudrate=baud, timeout=0)``
    and sets ``is_open``, ``baudrate`` and ``tx_time_per_byte`` [ms] as ``openPort()`` would.
    Returns the port handler.
    """
    port_handler.ser = serial.serial_for_url(bus.url, baudrate=baud, timeout=0)
    port_handler.baudrate = baud
    port_handler.tx_time_per_byte = (1000.0 / baud) * 10.0
    port_handler.is_open = True
    port_handler.is_using = False
    return port_handler
