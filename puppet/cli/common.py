"""Argument helpers shared by the CLI sub-commands."""
from __future__ import annotations

import argparse
from typing import Any

#: help text of every ``--port`` option that can drive a whole rig
PORT_HELP = ("serial device or URL (socket://host:port); bus=port,bus=port for several buses; 'rig' for the "
             "ports written in the rig file. Default: the in-process simulator")


def port_arg(text: str | None) -> Any:
    """``--port`` value -> what ``puppet.connect`` takes: None (simulator), ``"rig"``, a device/URL, or a
    mapping bus name -> port (``bus=port,bus=port``)."""
    if text is None:
        return None
    if "=" in text and "://" not in text.split("=", 1)[0]:
        items = [item.split("=", 1) for item in text.split(",")]
        if any(len(i) != 2 or not i[0] or not i[1] for i in items):
            raise argparse.ArgumentTypeError(f"--port {text!r}: expected bus=port,bus=port")
        return dict(items)
    return text
