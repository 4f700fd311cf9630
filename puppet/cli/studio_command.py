"""``puppet studio RIG``: see and steer the puppet live in a browser (needs the ``studio`` extra)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from puppet.cli.common import PORT_HELP, add_drive_args, finish, port_arg
from puppet.errors import ConfigError

if TYPE_CHECKING:
    from puppet.rig.model import Rig


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``studio``."""
    p = sub.add_parser("studio", help="serve a live 3D view and controls of the rig in a browser")
    p.add_argument("rig", help="rig file")
    p.add_argument("--port", help=PORT_HELP)
    p.add_argument("--script", help="script to load in the script panel (default: the rig's shortest script); "
                   "its folder's scripts are offered too")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine "
                   "only; another address lets anyone on that network move the puppet)")
    p.add_argument("--http-port", type=int, default=8080, help="port of the page (default 8080)")
    p.add_argument("--token", help="require ?token=TOKEN in the page's URL")
    p.add_argument("--rate", type=float, default=50.0, help="control rate [Hz] (default 50)")
    p.add_argument("--timing", choices=("instant", "realistic"), default="instant",
                   help="simulator bus timing (default instant)")
    p.add_argument("--record-dir", default=".", help="folder for keyframe scripts (default: here)")
    p.add_argument("--log", help="simulator traffic log (JSON lines)")
    add_drive_args(p)
    p.set_defaults(func=cmd_studio)


def _scripts_for(rig_path: Path, script: Path | None) -> list[Path]:
    """Scripts offered in the panel: ``script``, then the scripts of its folder and of ``../scripts`` next to
    the rig that name this rig."""
    from puppet.errors import PuppetError
    from puppet.motion.script import load_script
    folders = [f for f in ((script.parent if script else None), rig_path.resolve().parent.parent / "scripts")
               if f is not None and f.is_dir()]
    found: list[Path] = [script] if script else []
    for folder in folders:
        for f in sorted(folder.glob("*.yaml")):
            if f.resolve() in {x.resolve() for x in found}:
                continue
            try:
                s = load_script(f)
            except PuppetError:
                continue
            if s.rig is not None and Path(s.rig).resolve() == rig_path.resolve():
                found.append(f)
    return found


def _quickest(scripts: list[Path], rig: "Rig") -> Path | None:
    """The shortest of ``scripts`` (the quickest demo: wave for the marionette), loaded when no --script
    is given; None when the rig has none."""
    from puppet.errors import PuppetError
    from puppet.motion import load_timeline
    durations: list[tuple[float, str, Path]] = []
    for f in scripts:
        try:
            durations.append((load_timeline(f, rig)[0].duration, f.name, f))
        except PuppetError:
            continue
    return min(durations)[2] if durations else None


def cmd_studio(args: argparse.Namespace) -> int:
    try:
        import viser  # noqa: F401
    except ImportError:
        raise ConfigError("studio", "viser", "the studio needs the 'studio' extra: pip install 'puppet[studio]' "
                          "(or pip install viser)") from None
    from puppet.motion import load_timeline
    from puppet.rig.loader import load_rig
    from puppet.runtime import connect
    from puppet.studio.app import Studio, host_warning

    if not 0 <= args.http_port <= 65535:
        raise ConfigError("--http-port", str(args.http_port), "must be a TCP port in 0..65535")
    if args.token is not None and (not args.token or any(c in args.token for c in " ;,&#?=\"'")):
        raise ConfigError("--token", args.token, "must be non-empty, without spaces or any of ;,&#?=\"'")
    if not Path(args.record_dir).is_dir():
        raise ConfigError("--record-dir", args.record_dir, "is not a folder")
    rig = load_rig(args.rig)
    script = Path(args.script) if args.script else None
    if script is not None:
        load_timeline(script, rig)              # a bad script is refused before anything connects
    offered = _scripts_for(Path(args.rig), script)
    if script is None:
        script = _quickest(offered, rig)
    warning = host_warning(args.host)
    if warning:
        print(warning, file=sys.stderr, flush=True)
    port = port_arg(args.port)
    interrupted: bool | BaseException = False
    studio = None
    with connect(rig, port, timing=args.timing, log=args.log, accept_servo_state=args.accept_servo_state) as live:
        for d in live.diagnostics:
            print(f"warning: {d}", file=sys.stderr)
        studio = Studio(live, rig, host=args.host, http_port=args.http_port, token=args.token, rate=args.rate,
                        scripts=offered, script=script, record_dir=args.record_dir)
        try:
            try:
                studio.start()
            except OSError as exc:
                raise ConfigError("--http-port", str(args.http_port), f"cannot listen on {args.host}: "
                                  f"{exc.strerror or exc}") from None
            where = "simulator" if port is None else f"port {args.port}"
            print(f"puppet studio: rig {rig.name!r} on the {where}: open {studio.url}  (Ctrl-C stops; the "
                  "rig's exit sequence runs)", flush=True)
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt as exc:
            interrupted = exc
            print("\nstopping: the rig's exit sequence runs", file=sys.stderr, flush=True)
        finally:
            studio.stop()
    problems = [f"studio: {studio.control.snapshot().error}"] if studio and studio.control.snapshot().error else []
    return finish(live, "studio", problems, None, interrupted)
