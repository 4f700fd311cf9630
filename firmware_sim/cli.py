"""``python -m firmware_sim``: serve a simulated bus on a pty (and optionally TCP).

    python -m firmware_sim --servo MODEL:IDS [--servo MODEL:IDS ...] [--baud 1000000]
        [--timing realistic|instant] [--log FILE] [--tcp HOST:PORT] [--latency-timer S]
        [--fault KIND[:ID][,key=value] ...] [--factory] [--unplugged]

First stdout line: ``port: /dev/pts/N`` (flushed); with --tcp a second line ``tcp: HOST:PORT``.
Commands are read from stdin while serving (one per line, e.g. ``drop 1``, ``unplug 2``; grammar in
``firmware_sim.commands``), each answered with one line ``ok: ...`` or ``error: ...``. Serves until
SIGINT/SIGTERM, then exits 0. Bad arguments: a message
on stderr and exit 2.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any, TextIO

from firmware_sim.bus import TIMINGS, SimBus
from firmware_sim.errors import SimConfigError, SimError
from firmware_sim.tables import MODELS, get_model


def parse_ids(text: str) -> list[int]:
    """``"1-6"`` / ``"1,3,5"`` / ``"1-3,7"`` -> sorted-as-given list of IDs; SimConfigError if malformed."""
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
                ids.extend(range(a, b + 1))
            else:
                ids.append(int(part))
        except ValueError:
            raise SimConfigError(f"bad servo ids {text!r}: use a range like 1-6 or a list like 1,3,5") from None
    return ids


def parse_servo_spec(spec: str) -> list[tuple[str, int]]:
    """``"XL430-W250:1-6"`` -> ``[("XL430-W250", 1), ..., ("XL430-W250", 6)]``."""
    if ":" not in spec:
        raise SimConfigError(f"bad --servo {spec!r}: expected MODEL:IDS, e.g. XL430-W250:1-6; "
                             f"models: {', '.join(MODELS)}")
    model, ids = spec.rsplit(":", 1)
    name = get_model(model.strip()).name
    return [(name, i) for i in parse_ids(ids)]


def parse_hostport(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` (or ``":PORT"``) -> ``(host, port)``."""
    host, sep, port = text.rpartition(":")
    try:
        if not sep:
            raise ValueError
        return host or "127.0.0.1", int(port)
    except ValueError:
        raise SimConfigError(f"bad --tcp {text!r}: expected HOST:PORT, e.g. 127.0.0.1:7000") from None


def parse_fault(text: str) -> tuple[str, dict]:
    """A fault command -> ``(kind, kwargs)`` for :meth:`SimBus.inject`.

    Grammar: ``KIND [ID] [key=value ...]``, e.g. ``drop 1``, ``delay 2 seconds=0.1 count=3``,
    ``noise nbytes=8``, ``brownout``; ``clear`` clears all faults. Also accepted with ``:``/``,``
    separators as in ``--fault delay:2,seconds=0.1``.
    """
    from firmware_sim.bus import FAULT_KINDS

    words = text.replace(":", " ").replace(",", " ").split()
    if not words:
        raise SimConfigError("empty fault command")
    kind, kwargs = words[0].lower(), dict[str, Any]()
    if kind != "clear" and kind not in FAULT_KINDS:
        raise SimConfigError(f"unknown fault {kind!r}; choose one of: {', '.join(FAULT_KINDS)}, clear")
    for word in words[1:]:
        key, sep, value = word.partition("=")
        try:
            if not sep:
                kwargs["id"] = int(key)
            elif key in ("direction",):
                kwargs[key] = value
            else:
                try:
                    kwargs[key] = int(value)
                except ValueError:
                    kwargs[key] = float(value)
        except ValueError:
            raise SimConfigError(f"bad fault argument {word!r} in {text!r}: use ID or key=value") from None
    return kind, kwargs


def apply_fault(bus: SimBus, text: str) -> None:
    """Parse and apply one fault command (see :func:`parse_fault`)."""
    kind, kwargs = parse_fault(text)
    if kind == "clear":
        bus.clear_faults()
    else:
        bus.inject(kind, **kwargs)


def _read_commands(bus: SimBus, stream: TextIO, out: TextIO, stop: threading.Event) -> None:
    from firmware_sim.commands import run_command

    for line in stream:
        if stop.is_set() or bus.closed:
            return
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            answer = run_command(bus, line)
        except Exception as exc:  # noqa: BLE001 - a command must never stop the server
            answer = f"error: {exc}"
        print(answer, file=out, flush=True)


def serve(bus: SimBus, tcp: tuple[str, int] | None = None, out: TextIO | None = None,
          stop: threading.Event | None = None, commands: TextIO | None = None) -> int:
    """Serve ``bus`` on a pty (and TCP) until SIGINT/SIGTERM (or ``stop`` is set); returns 0.

    Prints ``port: /dev/pts/N`` (and ``tcp: HOST:PORT``) to ``out`` (default stdout), flushed.
    ``commands``: a text stream of commands, one per line (``firmware_sim.commands``: faults, ``silent``,
    ``clear``, ``unplug``, ``plug``, ``move``, ``slots``, ``help``), each answered with one line
    ``ok: ...`` / ``error: ...`` on ``out``. Signal handlers are installed only when called
    from the main thread. Closes the bus at the end.
    """
    from firmware_sim.transport_pty import PtyServer
    from firmware_sim.transport_tcp import TcpServer

    out = out or sys.stdout
    stop = stop or threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        # before the port line goes out: a client may signal as soon as it has seen it
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    servers: list[PtyServer | TcpServer] = []
    try:
        pty = PtyServer(bus)
        servers.append(pty)
        print(f"port: {pty.path}", file=out, flush=True)
        if tcp is not None:
            tcp_server = TcpServer(bus, *tcp)
            servers.append(tcp_server)
            host, port = tcp_server.address
            print(f"tcp: {host}:{port}", file=out, flush=True)
        if commands is not None:
            threading.Thread(target=_read_commands, args=(bus, commands, out, stop), daemon=True,
                             name="firmware_sim-commands").start()
        while not stop.wait(0.5):
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for server in servers:
            server.close()
        bus.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m firmware_sim",
                                     description="Simulated Dynamixel/Feetech servo bus on a pty.")
    parser.add_argument("--servo", action="append", required=True, metavar="MODEL:IDS",
                        help=f"servo model and ids, e.g. XL430-W250:1-6 or STS3215:1,3,5 "
                             f"(models: {', '.join(MODELS)})")
    parser.add_argument("--baud", type=int, default=1_000_000, help="line baud rate (default 1000000)")
    parser.add_argument("--timing", choices=TIMINGS, default="realistic",
                        help="realistic: return delay + wire time; instant: replies at once")
    parser.add_argument("--log", metavar="FILE", help="write one JSON line per instruction packet")
    parser.add_argument("--tcp", metavar="HOST:PORT", help="also serve raw bytes over TCP")
    parser.add_argument("--latency-timer", type=float, default=0.0, metavar="S",
                        help="emulated USB adapter latency timer [s], e.g. 0.016")
    parser.add_argument("--fault", action="append", default=[], metavar="KIND[:ID][,key=value]",
                        help="inject a fault at start, e.g. silent:3 or delay:1,seconds=0.1,count=5; "
                             "while serving, commands are also read from stdin, one per line "
                             "(e.g. 'drop 1', 'overload 2', 'brownout', 'clear', 'unplug 2', 'plug 2', "
                             "'move 3 2048', 'silent 1', 'slots', 'help')")
    parser.add_argument("--factory", action="store_true",
                        help="servos start in factory state (ID 1, the family's factory baud); the "
                             "configured IDs only name their slots (e.g. 'plug 3')")
    parser.add_argument("--unplugged", action="store_true",
                        help="start with no servo plugged in ('plug SLOT' on stdin)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m firmware_sim``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        servos = [entry for spec in args.servo for entry in parse_servo_spec(spec)]
        tcp = parse_hostport(args.tcp) if args.tcp else None
        for text in args.fault:
            parse_fault(text)                      # validate before opening anything
        # nobody can read this process's in-memory log: keep a bounded tail (``--log`` keeps everything)
        bus = SimBus(servos, baud=args.baud, timing=args.timing, latency_timer=args.latency_timer,
                     log=args.log, factory=args.factory, plugged=not args.unplugged, keep_records=1000)
    except (SimConfigError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        for text in args.fault:
            apply_fault(bus, text)
    except SimError as exc:
        bus.close()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return serve(bus, tcp, commands=sys.stdin)
