"""Bus sub-commands: scan, torque, pose, monitor, sim (calibrate: ``calibrate_command``)."""
from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from puppet.errors import ConfigError
from puppet.cli.common import PORT_HELP, Terminated, add_drive_args, finish, port_arg

#: scan protocol names -> (driver, protocol)
SCAN_PROTOCOLS: dict[str, tuple[str, int | str]] = {"dxl2": ("dynamixel", 2), "dxl1": ("dynamixel", 1),
                                                     "sts": ("feetech", "sts"), "scs": ("feetech", "scs")}
DEFAULT_BAUDS = [1000000, 57600, 115200, 2000000, 3000000, 4000000, 500000]


def _ids(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                a, b = part.split("-", 1)
                out.extend(range(int(a), int(b) + 1))
            elif part:
                out.append(int(part))
        except ValueError:
            raise argparse.ArgumentTypeError(f"bad ID list {text!r} (e.g. 1-6,10)") from None
    if any(not 0 <= i <= 253 for i in out):
        raise argparse.ArgumentTypeError(f"IDs must be in 0..253, got {text!r}")
    return out


def _load(path: str):
    from puppet.rig.loader import load_rig
    return load_rig(path)


def _print_diagnostics(live) -> None:
    for d in live.diagnostics:
        print(f"warning: {d}", file=sys.stderr)


# ---------------------------------------------------------------------------------------------- scan
def cmd_scan(args: argparse.Namespace) -> int:
    import json

    from puppet.bus.ops import ScanStep, scan_port
    from puppet.bus.port import latency_warning
    warning = latency_warning(args.port)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    protocols = [SCAN_PROTOCOLS[p][1] for p in (args.protocol or list(SCAN_PROTOCOLS))]

    def progress(step: ScanStep) -> None:
        what = f"skipped ({step.skipped})" if step.skipped else f"{step.found} found in {step.seconds:.2f} s"
        print(f"[{step.index}/{step.total}] {step.label:<12} {step.baud:>8} bit/s: {what}", file=sys.stderr,
              flush=True)

    found = scan_port(args.port, protocols, args.baud or DEFAULT_BAUDS, args.ids, timeout=args.timeout,
                      progress=None if args.quiet else progress)
    if args.json:
        print(json.dumps([{"protocol": r.protocol, "baud": r.baud, "id": r.id, "model": r.model,
                           "model_number": r.model_number, "firmware": r.firmware} for r in found], indent=2))
        return 0 if found else 1
    if not found:
        print(f"no servos found on {args.port}")
        return 1
    print(f"{'protocol':<9} {'baud':>8} {'id':>4}  {'model':<12} {'number':>6} {'firmware':>8}")
    for r in found:
        print(f"{str(r.protocol):<9} {r.baud:>8} {r.id:>4}  {r.model or '?':<12} {r.model_number:>6} "
              f"{'' if r.firmware is None else r.firmware:>8}")
    return 0


# ---------------------------------------------------------------------------------------------- torque
def cmd_torque(args: argparse.Namespace) -> int:
    from puppet.runtime import connect
    rig = _load(args.rig)
    live = connect(rig, port_arg(args.port))
    try:
        _print_diagnostics(live)
        if args.state == "on":
            live.torque(True, watchdog=False)   # holds where it is: goal = present position first
        else:
            live.torque(False)
    finally:
        live.close(run_exit=False)
    print(f"torque {args.state}: {', '.join(rig.servos)}")
    return 0


# ---------------------------------------------------------------------------------------------- pose
def cmd_pose(args: argparse.Namespace) -> int:
    from puppet.runtime import connect
    rig = _load(args.rig)
    if args.name not in rig.poses:
        from puppet.errors import UnknownNameError
        raise UnknownNameError("pose", args.name, rig.poses)
    interrupted: bool | BaseException = False
    with connect(rig, port_arg(args.port), timing=args.timing, accept_servo_state=args.accept_servo_state) as live:
        _print_diagnostics(live)
        stats = live.move_to(live.pose(args.name), args.duration)
        print(f"pose {args.name}: {stats.frames} frames in {stats.duration:.2f} s "
              f"({stats.rate:.0f} Hz), deadline misses {stats.deadline_misses}")
        for dof, v in sorted(stats.positions.items()):
            print(f"  {dof:<16} {v:+.4f}")
        if stats.servo_errors:
            print(f"servo errors: {stats.servo_errors}", file=sys.stderr)
        if args.hold:
            print(f"holding pose {args.name}" + (" until Ctrl-C" if args.hold < 0 else f" for {args.hold} s"),
                  flush=True)
            end = None if args.hold < 0 else live.now() + args.hold
            try:
                while end is None or live.now() < end:
                    live.read_positions(strict=False)
                    time.sleep(0.05)
            except KeyboardInterrupt as exc:
                # Ctrl-C is how a -1 hold ends; a signal (SIGTERM/SIGHUP) always counts
                interrupted = exc if (args.hold >= 0 or isinstance(exc, Terminated)) else False
    return finish(live, "pose", [], [], interrupted)


# ---------------------------------------------------------------------------------------------- monitor
def _fmt(v: Any, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def cmd_monitor(args: argparse.Namespace) -> int:
    import math

    from puppet.runtime import connect
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise ConfigError("--rate", "", f"must be a refresh rate > 0 Hz, got {args.rate:g}")
    rig = _load(args.rig)
    live = connect(rig, port_arg(args.port))
    interactive = sys.stdout.isatty() and not args.count
    kinds = {d.name: d.kind for d in rig.skeleton.all_dofs}       # a mimic follower's servo too
    n = 0
    try:
        _print_diagnostics(live)
        while True:
            rows = live.status()
            if interactive:
                print("\x1b[H\x1b[2J", end="")
            print(f"{'dof':<16} {'bus':<6} {'id':>3} {'pos [deg|m]':>11} {'ticks':>6} {'load':>6} {'temp':>5} "
                  f"{'volt':>5}  error")
            for dof, s in rig.servos.items():
                r = rows.get(dof, {})
                pos = r.get("position")
                if pos is not None and kinds[dof] == "rotation":
                    pos = math.degrees(pos)
                print(f"{dof:<16} {s.bus:<6} {s.id:>3} {_fmt(pos, '11.2f')} {_fmt(r.get('ticks'), '6d')} "
                      f"{_fmt(r.get('load'), '6d')} {_fmt(r.get('temperature'), '5d')} "
                      f"{_fmt(r.get('voltage'), '5.1f')}  {r.get('error', '')}", flush=True)
            n += 1
            if args.count and n >= args.count:
                break
            time.sleep(1.0 / args.rate)
    except KeyboardInterrupt:
        pass
    finally:
        live.close(run_exit=False)
    return 0


# ---------------------------------------------------------------------------------------------- sim
def cmd_sim(args: argparse.Namespace) -> int:
    from puppet.simulator import serve_bus
    rig = _load(args.rig)
    bus = args.bus
    if bus is None:
        if len(rig.buses) != 1:
            raise ConfigError(args.rig, "buses", "the rig has several buses: choose one with --bus",
                              list(rig.buses))
        bus = next(iter(rig.buses))
    return serve_bus(rig, bus, timing=args.timing, log=args.log, factory=args.factory,
                     plugged=not args.unplugged, commands=sys.stdin)


# ---------------------------------------------------------------------------------------------- register
def register(subparsers: argparse._SubParsersAction) -> None:
    """Add scan, torque, pose, monitor and sim."""
    p = subparsers.add_parser("scan", help="find servos on a port across baud rates and protocols")
    p.add_argument("--port", required=True, help="device path or URL (socket://host:port)")
    p.add_argument("--baud", type=int, action="append", help=f"baud rate (repeatable; default {DEFAULT_BAUDS})")
    p.add_argument("--protocol", action="append", choices=list(SCAN_PROTOCOLS),
                   help="protocol (repeatable; default all)")
    p.add_argument("--ids", type=_ids, default=None,
                   help="IDs to ping, e.g. 1-20 (default: broadcast ping on Dynamixel 2.0, else every ID)")
    p.add_argument("--timeout", type=float, default=None,
                   help="reply budget per ping [s] (default: wire time + the longest return delay + 3 ms)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=cmd_scan)

    p = subparsers.add_parser("torque", help="switch torque on (holding the present position) or off")
    p.add_argument("rig")
    p.add_argument("state", choices=["on", "off"])
    p.add_argument("--port", help=PORT_HELP)
    p.set_defaults(func=cmd_torque)

    p = subparsers.add_parser("pose", help="ramp smoothly to a named pose (no --port: the simulator)")
    p.add_argument("rig")
    p.add_argument("name")
    p.add_argument("--port", help=PORT_HELP)
    p.add_argument("--duration", type=float, default=2.0, help="ramp time [s] (lengthened to respect limits)")
    p.add_argument("--hold", type=float, default=0.0, help="hold the pose this long [s] before the exit "
                   "sequence (-1: until Ctrl-C)")
    p.add_argument("--timing", choices=["instant", "realistic"], default="instant", help="simulator timing")
    add_drive_args(p)
    p.set_defaults(func=cmd_pose)

    p = subparsers.add_parser("monitor", help="live table of positions, loads, temperatures and errors")
    p.add_argument("rig")
    p.add_argument("--port", help=PORT_HELP)
    p.add_argument("--rate", type=float, default=5.0, help="refresh rate [Hz]")
    p.add_argument("--count", type=int, default=0, help="print this many tables, then exit (0: until Ctrl-C)")
    p.set_defaults(func=cmd_monitor)

    p = subparsers.add_parser("sim", help="serve a rig bus's simulated servos on a pty")
    p.add_argument("rig")
    p.add_argument("--bus", help="which bus (needed when the rig has several)")
    p.add_argument("--timing", choices=["instant", "realistic"], default="instant")
    p.add_argument("--log", help="JSON-lines traffic log")
    p.add_argument("--factory", action="store_true",
                   help="servos start in factory state: ID 1 at the family's factory baud (Dynamixel X 57600, "
                        "AX-12A and Feetech 1000000)")
    p.add_argument("--unplugged", action="store_true", help="start with no servo plugged in")
    p.epilog = ("stdin commands, one a line, each answered 'ok: ...' or 'error: ...': unplug DOF|ID, "
                "plug DOF|ID, move DOF|ID TICKS, silent DOF|ID, clear, drop/corrupt/delay/noise [ID], "
                "overload/overheat ID, voltage ID volts=V, brownout, slots, help")
    p.set_defaults(func=cmd_sim)
