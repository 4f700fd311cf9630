"""Argument helpers shared by the CLI sub-commands."""
from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path
from typing import Any

from puppet.errors import ConfigError

#: help text of every ``--port`` option that can drive a whole rig
PORT_HELP = ("serial device or URL (socket://host:port); bus=port,bus=port for several buses; 'rig' for the "
             "ports written in the rig file. Default: the in-process simulator")


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP: handled exactly like Ctrl-C (the rig's exit sequence runs); exit status 128 + N."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"terminated by {signal.Signals(signum).name}")
        self.signum = signum


def add_drive_args(p: argparse.ArgumentParser) -> None:
    """Options of every command that drives a rig."""
    p.add_argument("--accept-servo-state", action="store_true",
                   help="adopt servos whose stored state (offset, direction bit, position limits) differs "
                   "from what the rig and its calibration expect, instead of refusing to start")


def finish(live: Any, what: str, problems: list[str] | None = None, warnings: list[str] | None = None,
           interrupted: bool | BaseException = False) -> int:
    """Print the one-line verdict of a command that drove ``live`` (after its exit sequence) and return the
    exit status: 1 when anything failed (servo lost, alarm, watchdog, torque lost, exit incomplete, or the
    caller's ``problems``); when interrupted, 130 (Ctrl-C) or 128 + N (signal N: ``Terminated``); else 0."""
    from puppet.runtime import verdict
    found = list(problems or []) + live.problems()
    line, status = verdict(found, warnings, what)
    if interrupted and not found:
        how = str(interrupted) if isinstance(interrupted, Terminated) else "interrupted"
        note = getattr(live, "exit_note", "the exit sequence completed")     # a remote rig: the daemon holds it
        line = f"puppet {what}: {how.upper()} ({note})"
        status = 128 + interrupted.signum if isinstance(interrupted, Terminated) else 130
    print(line, file=sys.stderr if status else sys.stdout, flush=True)
    return status


def port_arg(text: str | None) -> Any:
    """``--port`` value -> what ``puppet.connect`` takes: None (simulator), ``"rig"``, a device/URL, or a
    mapping bus name -> port (``bus=port,bus=port``)."""
    if text is None:
        return None
    if "=" in text and "://" not in text.split("=", 1)[0]:
        items = [item.split("=", 1) for item in text.split(",")]
        bad = [",".join(i) if len(i) == 1 else "=".join(i) for i in items if len(i) != 2 or not i[0].strip()
               or not i[1].strip()]
        if bad:
            raise ConfigError("--port", text, f"{bad[0]!r} is not bus=port: expected bus=port,bus=port "
                              "(e.g. arms=/dev/ttyUSB0,legs=/dev/ttyUSB1)")
        names = [i[0].strip() for i in items]
        if len(set(names)) != len(names):
            raise ConfigError("--port", text, "a bus is named twice")
        return {i[0].strip(): i[1].strip() for i in items}
    return text


def check_output(path: str | Path | None, option: str) -> Path | None:
    """Check before a run that ``path`` can be written: its folder exists and is writable and it is not a
    folder itself (so a run does not end, after all its work, in a write error). ``ConfigError`` naming the
    option otherwise; ``None`` passes through."""
    if path is None or str(path) == "":
        return None
    out = Path(path)
    folder = out.parent if str(out.parent) else Path(".")
    if out.is_dir():
        raise ConfigError(option, str(out), "is a folder: give a file name")
    if not folder.is_dir():
        raise ConfigError(option, str(out), f"folder {str(folder)!r} does not exist (create it first)")
    if not os.access(folder, os.W_OK):
        raise ConfigError(option, str(out), f"folder {str(folder)!r} is not writable")
    if out.exists() and not os.access(out, os.W_OK):
        raise ConfigError(option, str(out), "the file exists and is not writable")
    return out


def write_output(path: str | Path, text: str, option: str) -> None:
    """Write a text output; an OS error (disk full, permissions) becomes a ``ConfigError`` naming the option."""
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ConfigError(option, str(path), f"cannot write: {exc.strerror or exc}") from None
