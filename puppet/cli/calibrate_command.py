"""``puppet calibrate``: zero, range of motion and direction per joint, with the person moving the limp puppet.

What "zero" means is said first (a sentence per joint, and a picture of the zero pose where the rig has
effectors and matplotlib is installed); the torque-off warning comes before torque goes off; a live table of
present positions runs while the joints are moved through their travel; the range of motion is recorded and
limits are proposed from it; nothing is written unless something moved; offset registers are written only
with consent; every register written is recorded in the calibration file.
"""
from __future__ import annotations

import argparse
import math
import sys
import threading
from typing import Any

from puppet.errors import PuppetError

#: live table refresh period while the joints are moved [s]
SAMPLE_PERIOD = 0.1


def _ask(prompt: str) -> str | None:
    try:
        return input(prompt)
    except EOFError:
        return None


def _unit(rig: Any, dof: str) -> tuple[str, float]:
    kinds = {d.name: d.kind for d in rig.skeleton.all_dofs}       # a mimic follower's servo too
    return ("m", 1.0) if kinds[dof] == "translation" else ("deg", 180.0 / math.pi)


def zero_sentences(rig: Any, dofs: list[str]) -> list[str]:
    """What the zero pose is, in words: every joint at 0 and where the effectors then are."""
    import numpy as np
    lines = ["zero pose = the rig's neutral pose: every joint at 0 (" + ", ".join(
        f"{d} 0 {_unit(rig, d)[0]}" for d in dofs) + ")"]
    for d in dofs:
        dof = next(x for x in rig.skeleton.all_dofs if x.name == d)
        axis = np.asarray(getattr(dof, "axis", (0, 0, 0)), dtype=float)
        lo, hi = float(dof.lower), float(dof.upper)
        u, k = _unit(rig, d)
        travel = f"travel {lo * k:+.0f}..{hi * k:+.0f} {u}" if math.isfinite(lo) and math.isfinite(hi) else ""
        mid = "within its travel" if lo <= 0 <= hi else "OUTSIDE its travel (check the rig)"
        lines.append(f"  {d}: {'turns' if u == 'deg' else 'slides'} about/along axis "
                     f"[{', '.join(f'{a:g}' for a in axis)}] of its parent; 0 is {mid}" + (f" ({travel})" if travel
                                                                                           else ""))
    if rig.skeleton.effectors:
        pos = rig.skeleton.positions(np.zeros(rig.skeleton.n))
        lines.append("  at zero the effectors are at: " + ", ".join(
            f"{e.name} ({', '.join(f'{v:.3f}' for v in pos[e.name])}) m" for e in rig.skeleton.effectors))
    return lines


def _picture(rig: Any, args: argparse.Namespace) -> str | None:
    if args.no_picture or not rig.skeleton.effectors:
        return None
    from puppet.cli import plots
    if not plots.available():
        return None
    import numpy as np
    from pathlib import Path
    path = Path(args.picture) if args.picture else Path(args.rig).with_name(f"{Path(args.rig).stem}.zero-pose.png")
    try:
        plots.render_pose(rig, np.zeros(rig.skeleton.n), path, title=f"{rig.name}: zero pose (every joint at 0)")
    except OSError as exc:
        print(f"warning: cannot write the zero-pose picture {path}: {exc}", file=sys.stderr)
        return None
    return str(path)


def _table(rig: Any, rec: Any, dofs: list[str]) -> str:
    rows = [f"{'dof':<16} {'min':>6} {'present':>7} {'max':>6}  {'range':>14}"]
    for d in dofs:
        if d not in rec.zero:
            continue
        u, k = _unit(rig, d)
        lo, hi = rec.joint_range(d, rig.servos[d].mapping.direction)
        rows.append(f"{d:<16} {rec.low[d]:>6} {rec.present[d]:>7} {rec.high[d]:>6}  "
                    f"{lo * k:+6.0f}..{hi * k:+.0f} {u}")
    return "\n".join(rows)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from puppet.calibration import OFFSET_REGISTERS, calibrate, write_calibration
    from puppet.cli.common import port_arg
    from puppet.rig.loader import load_rig
    from puppet.runtime import connect
    rig = load_rig(args.rig, calibration=False)
    if args.direction is None:
        args.direction = "keep" if args.yes else "detect"
    dofs = args.dof or list(rig.servos)
    for d in dofs:
        if d not in rig.servos:
            from puppet.errors import ConfigError
            raise ConfigError(args.rig, "--dof", f"no servo-driven DoF {d!r}", list(rig.servos))
    use_range = args.range if args.range is not None else not args.yes
    # before anything changes on the servos: the calibration file can be written, and an existing one (it is
    # merged into) can be read
    from puppet.calibration import read_existing
    from puppet.cli.common import check_output
    from puppet.rig.loader import calibration_path
    cal_path = calibration_path(args.rig)
    check_output(cal_path, "calibration file")
    if cal_path.is_file():
        read_existing(cal_path)

    for line in zero_sentences(rig, dofs):
        print(line)
    pic = _picture(rig, args)
    if pic:
        print(f"  picture of the zero pose: {pic}")
    print(f"warning: torque goes OFF on {len(rig.servos)} servos now: the puppet will go limp; support it so "
          "nothing falls", flush=True)
    if not args.yes and _ask("press Enter to switch torque off (Ctrl-C to stop) ") is None:
        raise PuppetError("calibrate: input ended before torque was switched off; nothing was changed")

    live = connect(rig, port_arg(args.port))
    lock = threading.Lock()
    try:
        for d in live.diagnostics:
            print(f"warning: {d}", file=sys.stderr)
        live.torque(False)
        print("torque is off", flush=True)

        def read_ticks() -> dict[str, int]:
            with lock:
                return {d: live.buses[s.bus].read(s.id, "present_position") for d, s in rig.servos.items()}

        def step(name: str, text: str) -> None:
            print(f"[{name}] {text}", flush=True)
            if name == "range":
                return                     # record_range asks while the live table runs
            if not args.yes and _ask("press Enter when ready ") is None:
                raise PuppetError(f"calibrate: input ended at the {name} step; nothing was written")

        def record_range(rec: Any) -> None:
            stop = threading.Event()
            tty = sys.stdout.isatty()

            def sample() -> None:
                while not stop.is_set():
                    rec.add(read_ticks())
                    if tty:
                        print("\x1b[s" + _table(rig, rec, dofs) + "\x1b[u", end="", flush=True)
                    stop.wait(SAMPLE_PERIOD)

            rec.add(read_ticks())
            worker = threading.Thread(target=sample, name="calibrate-range", daemon=True)
            worker.start()
            try:
                if not args.yes and _ask("moving... press Enter when every joint has been through its travel ") \
                        is None:
                    raise PuppetError("calibrate: input ended during the range step; nothing was written")
            finally:
                stop.set()
                worker.join(timeout=2.0)
            rec.add(read_ticks())
            print(_table(rig, rec, dofs), flush=True)

        def read_offset(dof: str) -> int:
            s = rig.servos[dof]
            with lock:
                return live.buses[s.bus].read(s.id, OFFSET_REGISTERS[s.model.protocol][0])

        originals: dict[str, int] = {}

        def write_offset(dof: str, value: int) -> None:
            s = rig.servos[dof]
            bus = live.buses[s.bus]
            from puppet.bus.ops import write_register
            with lock:
                if dof not in originals:       # the value before calibration (not re-read when restoring)
                    originals[dof] = bus.read(s.id, OFFSET_REGISTERS[s.model.protocol][0])
                # EEPROM: torque off on Dynamixel 2.0 (it is: calibrate switched it off); Feetech: Lock opened
                # for the write and closed again, or the offset is lost at the next power-up
                write_register(bus, s.id, OFFSET_REGISTERS[s.model.protocol][0], value, torque_off=True)

        def consent(dof: str, question: str) -> bool:
            if args.yes:
                return True
            reply = _ask(question + " [y/N] ")
            return reply is not None and reply.strip().lower() in ("y", "yes")

        has_offset = {d for d, s in rig.servos.items() if s.model.protocol in OFFSET_REGISTERS}
        offsets = has_offset and not args.no_offset
        result = calibrate(rig, read_ticks, step, detect_direction=args.direction == "detect", dofs=dofs,
                           read_offset=read_offset if offsets else None,
                           write_offset=write_offset if offsets else None,
                           record_range=record_range if use_range else None, consent=consent)
        path = None
        ranges: dict[str, dict[str, Any]] = {}
        if result.entries:
            for d, (lo, hi) in result.ranges.items():
                u, k = _unit(rig, d)
                plo, phi = result.proposed[d]
                ranges[d] = {"min_ticks": result.ticks[d][0], "max_ticks": result.ticks[d][1],
                             "min": round(lo * k, 2), "max": round(hi * k, 2),
                             "proposed_limits": [round(plo * k, 1), round(phi * k, 1)], "unit": u}
            try:
                path = write_calibration(args.rig, result.entries, ranges=ranges)
            except (OSError, PuppetError) as exc:
                # the offsets only make sense with the zeros that go with them: put them back
                for dof, value in originals.items():
                    write_offset(dof, value)
                raise PuppetError(f"cannot write the calibration beside {args.rig}: {exc}; the offset "
                                  f"registers were restored ({', '.join(originals) or 'none changed'})") from None
    finally:
        live.close(run_exit=False)
    for dof, why in result.problems.items():
        print(f"{'warning' if dof in result.entries else 'error'}: {dof}: {why}", file=sys.stderr)
    failed = [d for d in result.problems if d not in result.entries]
    if args.json:
        import json
        print(json.dumps({"file": None if path is None else str(path), "calibration": result.entries,
                          "offsets_written": result.offsets, "range_of_motion": ranges if result.entries else {},
                          "problems": result.problems}, indent=2))
        return 2 if failed else 0
    for dof, value in result.offsets.items():
        print(f"{dof}: offset register set to {value} so the travel does not cross the seam")
    if result.entries:
        for dof, e in result.entries.items():
            regs = ", ".join(f"{k} {v}" for k, v in e.get("registers", {}).items())
            print(f"  {dof:<16} zero {e['zero']:>5}  direction {e['direction']:+d}" + (f"  ({regs})" if regs else ""))
        for dof, (plo, phi) in result.proposed.items():
            u, k = _unit(rig, dof)
            lo, hi = rig.dof_limits(dof)
            print(f"  {dof:<16} proposed limits [{plo * k:.1f}, {phi * k:.1f}] {u} (rig: "
                  f"[{lo * k:.1f}, {hi * k:.1f}])")
        print(f"wrote {path}")
    else:
        print("nothing was written", file=sys.stderr)
    return 2 if failed else 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add calibrate."""
    p = subparsers.add_parser("calibrate", help="zero, range of motion and direction per joint, written beside "
                              "the rig")
    p.add_argument("rig")
    p.add_argument("--port", required=True, help="device/URL, or bus=port,...")
    p.add_argument("--yes", action="store_true", help="do not wait for Enter between steps and consent to offset "
                   "writes (scripted use; implies --no-range unless --range is given)")
    p.add_argument("--direction", choices=["detect", "keep"], default=None,
                   help="detect direction by a hand move (default), or keep the rig's (default with --yes)")
    p.add_argument("--range", dest="range", action="store_true", default=None,
                   help="record the range of motion (default unless --yes)")
    p.add_argument("--no-range", dest="range", action="store_false", help="skip the range-of-motion step")
    p.add_argument("--dof", action="append", help="calibrate only this DoF (repeatable)")
    p.add_argument("--no-offset", action="store_true",
                   help="never write the servo's offset register to move the travel off the seam")
    p.add_argument("--picture", help="where to draw the zero pose (default: <rig>.zero-pose.png beside the rig)")
    p.add_argument("--no-picture", action="store_true", help="do not draw the zero pose")
    p.add_argument("--json", action="store_true", help="print the result as JSON at the end")
    p.set_defaults(func=cmd_calibrate, direction=None)
