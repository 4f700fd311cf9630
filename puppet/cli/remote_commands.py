"""``puppet serve`` (a rig daemon over Zenoh) and ``puppet show`` (one show across daemons): docs/remote.md."""
from __future__ import annotations

import argparse
import sys

from puppet.cli.common import PORT_HELP, add_drive_args, finish, port_arg
from puppet.errors import ConfigError


def cmd_serve(args: argparse.Namespace) -> int:
    from puppet.remote import wire
    from puppet.remote.daemon import RigDaemon
    from puppet.rig.loader import load_rig
    from puppet.runtime import connect

    rig = load_rig(args.rig)
    name = wire.check_name(args.name or rig.name)
    if not 1 <= args.rate <= 1000:
        raise ConfigError("--rate", "", f"must be in 1..1000 Hz, got {args.rate:g}")
    port = port_arg(args.port)
    if isinstance(port, str) and port.startswith("zenoh:"):
        raise ConfigError("--port", port, "a daemon drives its own buses: give a serial port (or none: simulator)")
    listen = args.listen or [wire.DEFAULT_ENDPOINT]
    session = wire.open_session(listen, args.connect or [], args.zenoh_config)
    interrupted: bool | BaseException = False
    try:
        live = connect(rig, port, timing=args.timing, log=args.log, accept_servo_state=args.accept_servo_state)
        daemon = RigDaemon(live, name, session, rate=args.rate, scripts=args.scripts)
        try:
            daemon.start()
            for d in live.diagnostics:
                print(f"warning: {d}", file=sys.stderr)
            where = "the simulator" if port is None else f"port {args.port}"
            print(f"serving rig {rig.name!r} ({where}) as {name!r} on {', '.join(listen)}: "
                  f"puppet/{name}/state|target|cmd, deadman {rig.network.timeout * 1e3:.0f} ms "
                  f"({rig.network.on_timeout}); Ctrl-C stops", flush=True)
            daemon.wait()
        except KeyboardInterrupt as exc:
            interrupted = exc
        finally:
            daemon.close()
    finally:
        session.close()
    return finish(live, "serve", interrupted=interrupted)


def cmd_show(args: argparse.Namespace) -> int:
    from puppet.remote.show import load_show, run_show, stop_show

    show = load_show(args.show)
    endpoints = args.connect or show.connect
    def say(line: str, error: bool) -> None:
        print(line, file=sys.stderr if error else sys.stdout, flush=True)
    if args.stop:
        return stop_show(show, endpoints, say)
    return run_show(show, endpoints, say, lead=args.lead, find_timeout=args.find_timeout)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="serve a rig over Zenoh (a daemon owning its buses and safety layer)")
    p.add_argument("rig", help="rig file")
    p.add_argument("--port", help=PORT_HELP)
    p.add_argument("--name", help="daemon name: keys puppet/NAME/... (default: the rig's name)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on (repeatable; default tcp/127.0.0.1:7447, localhost only: "
                   "a LAN needs an explicit address here)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="Zenoh endpoint to connect to (repeatable)")
    p.add_argument("--zenoh-config", help="a Zenoh JSON5 config file (TLS, user/password: docs/remote.md)")
    p.add_argument("--rate", type=float, default=50.0,
                   help="frame rate of the idle hold and its state messages [Hz] (streams and scripts: their own)")
    p.add_argument("--scripts", help="folder of scripts a client may run by path")
    p.add_argument("--timing", choices=["instant", "realistic"], default="instant",
                   help="simulator timing (simulated buses only)")
    p.add_argument("--log", help="simulator traffic log (JSON lines; {bus} is replaced by the bus name)")
    add_drive_args(p)
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("show", help="play one show across rig daemons, started at one instant")
    p.add_argument("show", help="show file (docs/remote.md)")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="Zenoh endpoint of a daemon (repeatable; default: the show's `connect`, else "
                   "tcp/127.0.0.1:7447)")
    p.add_argument("--stop", action="store_true", help="stop the show on every daemon of the show file")
    p.add_argument("--lead", type=float, default=0.5,
                   help="seconds between the last daemon being ready and the scheduled start")
    p.add_argument("--find-timeout", type=float, default=3.0, help="seconds to wait for every daemon to answer")
    p.set_defaults(func=cmd_show)
