"""The ``puppet`` command line. Each sub-command lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func(args) -> int``.

Errors: any ``PuppetError`` is printed as ``error: <message>`` on stderr, without a traceback, and the
exit status is 2 (bad input) or 1 (a failure at run time, e.g. a bus fault).
"""
from __future__ import annotations

import argparse
import importlib
import logging
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType

from puppet.cli.common import Terminated
from puppet.errors import BusError, PuppetError, SafetyError

#: sub-command modules, in the order they are listed by ``puppet --help``
COMMAND_MODULES = [
    "puppet.cli.rig_commands",      # check, fk, ik
    "puppet.cli.bus_commands",      # scan, torque, pose, monitor, sim
    "puppet.cli.calibrate_command",  # calibrate
    "puppet.cli.motion_commands",   # run, play, record, render
    "puppet.cli.puppeteering_commands",  # follow, mocap, live
    "puppet.cli.bringup_commands",  # find-port, setup, servo
    "puppet.cli.studio_command",    # studio
    "puppet.cli.remote_commands",   # serve, show
]


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every sub-command registered."""
    parser = argparse.ArgumentParser(prog="puppet", description="Drive servo puppets: rigs, kinematics, "
                                     "Dynamixel/Feetech buses and a simulated bus.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _terminate(signum: int, frame: FrameType | None) -> None:
    raise Terminated(signum)


def install_signal_handlers() -> dict[int, object]:
    """SIGTERM and SIGHUP raise ``Terminated`` (a ``KeyboardInterrupt``) in the main thread, so they run the
    same exit sequence as Ctrl-C instead of leaving the rig torqued and stiff. Returns the previous handlers
    (signal number -> handler); nothing is installed outside the main thread."""
    old: dict[int, object] = {}
    if threading.current_thread() is not threading.main_thread():
        return old
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            num = getattr(signal, name)
            old[num] = signal.signal(num, _terminate)
    return old


def _show_runtime_notices() -> None:
    """The runtime's notices (a servo dropped out or came back, the exit ramp goes on) on stderr."""
    logger = logging.getLogger("puppet")
    if not logger.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"))
        logger.addHandler(handler)
        logger.setLevel(logging.INFO)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``puppet`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = install_signal_handlers()
    _show_runtime_notices()
    try:
        return _run(args)
    finally:
        for num, handler in previous.items():
            signal.signal(num, handler)  # type: ignore[arg-type]


def _run(args: argparse.Namespace) -> int:
    try:
        return int(args.func(args) or 0)
    except Terminated as exc:
        print(str(exc), file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (BusError, SafetyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except PuppetError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
