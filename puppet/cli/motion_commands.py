"""``puppet run``, ``puppet play``, ``puppet record``, ``puppet render``: motion scripts on a rig."""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from puppet.errors import ConfigError, PuppetError
from puppet.cli.common import PORT_HELP, add_drive_args, check_output, finish, port_arg, write_output

#: scripts shorter than this [s] get no progress bar
PROGRESS_MIN_DURATION = 3.0


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("script", help="motion script (.yaml)")
    p.add_argument("--rig", help="rig file (default: the rig the script names)")
    p.add_argument("--port", help=PORT_HELP)
    p.add_argument("--fast", action="store_true", help="simulator only: virtual time, as fast as possible")
    p.add_argument("--timing", choices=("instant", "realistic"), default="instant",
                   help="simulator bus timing (default instant; --fast needs instant)")
    p.add_argument("--rate", type=float, help="control rate [Hz] (default: the script's rate)")
    p.add_argument("--stats", metavar="FILE", help="write the run statistics as JSON")
    p.add_argument("--plot", metavar="FILE", nargs="?", const="", default=None,
                   help="write the dry-run plot (PNG/PDF/SVG); default FILE: <script>-run.png. Without "
                   "--plot the plot is written when matplotlib is installed")
    p.add_argument("--no-plot", action="store_true", help="never write a plot")
    p.add_argument("--no-read-back", action="store_true", help="do not read positions back each frame")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--allow-ik-failures", action="store_true",
                   help="do not fail the run when IK missed its tolerance on some frames")
    add_drive_args(p)


def register(sub: argparse._SubParsersAction) -> None:
    """Add run, play, record and render."""
    p = sub.add_parser("run", help="run a motion script (no --port: on the in-process simulator)")
    _add_run_args(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("play", help="replay a recording (or any script) through the safety layer")
    _add_run_args(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("record", help="torque off and record positions while you pose the puppet by hand")
    p.add_argument("rig", help="rig file")
    p.add_argument("out", help="script file to write (.yaml)")
    p.add_argument("--port", help="device or URL (default: the in-process simulator)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds to record (default 10; Ctrl-C stops "
                   "early and keeps the samples)")
    p.add_argument("--rate", type=float, default=20.0, help="samples per second (default 20)")
    p.set_defaults(func=cmd_record)

    p = sub.add_parser("render", help="draw the skeleton in 3D at a pose, or animated over a script")
    p.add_argument("rig", help="rig file")
    p.add_argument("script", nargs="?", help="script to animate (needs --out FILE.gif)")
    p.add_argument("--out", required=True, help="FILE.png (a pose) or FILE.gif (animation)")
    p.add_argument("--pose", help="named pose to draw (default: the rest pose)")
    p.add_argument("--q", action="append", default=[], metavar="NAME=DEG",
                   help="a DoF value in degrees (metres for a translation DoF); repeatable")
    p.add_argument("--fps", type=float, default=15.0, help="animation frames per second (default 15)")
    p.set_defaults(func=cmd_render)


# ---------------------------------------------------------------------------------------------- run
def _want_plot(args: argparse.Namespace) -> str | None:
    """The plot path to write, or None. Raises when --plot is asked without matplotlib."""
    if args.no_plot:
        return None
    from puppet.cli import plots
    explicit = args.plot is not None
    if not plots.available():
        if explicit:
            raise ConfigError("--plot", "", "matplotlib is not installed: pip install 'puppet[plot]' "
                              "(or pip install matplotlib)")
        return None
    if explicit and args.plot:
        return args.plot
    return f"{Path(args.script).stem}-run.png"


def _check_image_type(path: str, option: str) -> None:
    """Refuse (before the run) an image type matplotlib cannot write; no suffix means PNG."""
    from matplotlib.backend_bases import FigureCanvasBase
    types = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix and suffix not in types:
        raise ConfigError(option, path, "unknown image type", sorted(f".{t}" for t in types))


def cmd_run(args: argparse.Namespace) -> int:
    from puppet.motion import load_timeline
    from puppet.motion.runner import run_timeline
    from puppet.motion.stats import summarize
    from puppet.rig.loader import load_rig
    from puppet.runtime import connect

    rig = load_rig(args.rig) if args.rig else None
    timeline, rig = load_timeline(args.script, rig)
    if args.rate is not None:
        if not 1 <= args.rate <= 1000:
            raise ConfigError("--rate", "", f"must be in 1..1000 Hz, got {args.rate:g}")
        timeline.rate = float(args.rate)
    plot_path = _want_plot(args)
    check_output(args.stats, "--stats")
    check_output(plot_path, "--plot")
    if plot_path:
        _check_image_type(plot_path, "--plot")
    port = port_arg(args.port)
    from puppet.motion.compile import check_frames
    check_frames(timeline.duration, timeline.rate, args.script, "--rate" if args.rate is not None else "duration")
    if args.fast and port is not None:
        raise ConfigError("--fast", "", "virtual time (--fast) runs on the simulator only: drop --port")
    if args.fast and args.timing != "instant":
        raise ConfigError("--timing", "", "--fast needs --timing instant", ["instant"])
    where = "simulator" if port is None else f"port {args.port}"
    mode = "fast (virtual time)" if args.fast else "real time"
    print(f"script {timeline.name!r} ({args.script}) on rig {rig.name!r}: {where}, {mode}, "
          f"{timeline.duration:.2f} s at {timeline.rate:g} Hz")
    bar = _progress(timeline.duration, args.quiet)
    interrupted: bool | BaseException = False
    try:
        with connect(rig, port, timing=args.timing, virtual_time=args.fast,
                     accept_servo_state=args.accept_servo_state) as live:
            for d in live.diagnostics:
                print(f"warning: {d}", file=sys.stderr)
            from puppet.guiding.playback import audio_for_run, report   # jaw_from_audio voices, if any
            driven, voices, audio_notes = audio_for_run(timeline, live, args.fast)
            log = run_timeline(timeline, rig, driven, read_back=not args.no_read_back,
                               progress=bar.update if bar else None)
            interrupted = log.interrupt or log.interrupted
            if interrupted:
                print("\ninterrupted: bringing the rig down through its exit sequence", file=sys.stderr)
    finally:
        if bar:
            bar.close()
    stats = summarize(log, timeline, rig)
    print_summary(stats, rig)
    if log.plan is not None:
        p = log.plan
        print(f"  IK ahead: {p.frames} frames evaluated before the start in {1000 * p.seconds:.0f} ms, "
              f"{p.batched} of {p.ik_frames} IK frames in {p.batches} batch(es)")
    for line in audio_notes + report(voices):
        print(f"  {line}")
    if args.stats:
        write_output(args.stats, json.dumps(stats.to_dict(), indent=2) + "\n", "--stats")
        print(f"stats: {args.stats}")
    if plot_path and log.t:
        from puppet.cli import plots
        plots.plot_run(log, stats, timeline, rig, plot_path)
        print(f"plot: {plot_path}")
    problems = []
    if stats.ik_failures and not args.allow_ik_failures:
        problems.append(f"IK missed its tolerance on {stats.ik_failures} of {stats.ik_frames} frame(s) "
                        f"(--allow-ik-failures accepts that)")
    warnings = []
    if stats.clamped_frames:
        warnings.append(f"{stats.clamped_frames} frame(s) clamped to the limits")
    if stats.slew_limited_frames:
        warnings.append(f"{stats.slew_limited_frames} frame(s) slew-limited")
    return finish(live, args.command, problems, warnings, interrupted)


class _Bar:
    """A one-line progress bar on stderr (only on a terminal; no dependency)."""

    WIDTH = 30

    def __init__(self, duration: float) -> None:
        self.duration = max(duration, 1e-9)
        self.shown = -1.0
        self.start = time.monotonic()

    def update(self, t: float, duration: float) -> None:
        if t - self.shown < 0.1 and t < duration:
            return
        self.shown = t
        f = min(max(t / self.duration, 0.0), 1.0)
        filled = int(round(f * self.WIDTH))
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        print(f"\r  [{bar}] {t:6.1f}/{self.duration:.1f} s  ({time.monotonic() - self.start:.1f} s wall)",
              end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        print("\r" + " " * (self.WIDTH + 48) + "\r", end="", file=sys.stderr, flush=True)


class _FrameBar(_Bar):
    """The progress bar over frames drawn (render, preview)."""

    def update(self, t: float, duration: float) -> None:   # (frames done, frames in all)
        f = min(max(t / max(duration, 1), 0.0), 1.0)
        filled = int(round(f * self.WIDTH))
        print(f"\r  [{'#' * filled}{'-' * (self.WIDTH - filled)}] {int(t)}/{int(duration)} frames  "
              f"({time.monotonic() - self.start:.1f} s)", end="", file=sys.stderr, flush=True)


def _progress(duration: float, quiet: bool) -> _Bar | None:
    if quiet or duration < PROGRESS_MIN_DURATION or not sys.stderr.isatty():
        return None
    return _Bar(duration)


def _deg(rig: Any, dof: str) -> tuple[float, str]:
    kind = rig.dof(dof).kind                                   # a mimic follower's servo too
    return (180.0 / math.pi, "deg") if kind == "rotation" else (1.0, "m")


def print_summary(stats: Any, rig: Any) -> None:
    """The terminal summary of a run (angles in degrees)."""
    s = stats
    load = f", bus load {100 * s.bus_load:.0f}% of what the baud allows" if s.bus_load else ""
    limit = f" (bus limit {s.rate_limit_hz:.0f} Hz{load})" if math.isfinite(s.rate_limit_hz or math.inf) else ""
    span = (f"{s.played_s:.2f} s of {s.script_duration_s:.2f} s" if s.interrupted
            else f"{s.script_duration_s:.2f} s")
    print(f"  {s.frames} frames over {span}: achieved {s.achieved_rate_hz:.1f} Hz of "
          f"{s.rate_hz:g}{limit}, {s.deadline_misses} deadline miss(es)")
    print(f"  wall time {s.wall_time_s:.2f} s ({s.realtime_factor:.1f}x real time)"
          + ("  [INTERRUPTED]" if s.interrupted else ""))
    if s.ik_frames:
        aim = (f"; aim ({s.ik_aim_frames} frames): max {math.degrees(s.max_ik_aim_error_rad):.2f} deg"
               if s.ik_aim_frames else "")
        print(f"  IK: {s.ik_frames} frames, {s.ik_failures} failure(s), max error {1000 * s.max_ik_error_m:.2f} mm"
              f"{aim}")
    if s.tracking_error_rad:
        worst = max(s.tracking_error_rad, key=s.tracking_error_rad.get)
        k, u = _deg(rig, worst)
        print(f"  tracking: max {k * s.max_tracking_error_rad:.2f} {u} ({worst}; present vs the previous goal)")
    if s.lag_rad:
        worst = max(s.lag_rad, key=s.lag_rad.get)
        k, u = _deg(rig, worst)
        print(f"  safety lag: max {k * s.max_lag_rad:.2f} {u} ({worst}; script value vs goal sent)")
    clamp = ", ".join(f"{d} {n}" for d, n in sorted(s.clamped.items(), key=lambda x: -x[1])[:5])
    slew = ", ".join(f"{d} {n}" for d, n in sorted(s.slew_limited.items(), key=lambda x: -x[1])[:5])
    print(f"  limit clamps: {s.clamped_frames} frame(s){f' ({clamp})' if clamp else ''}; "
          f"slew-limited: {s.slew_limited_frames} frame(s){f' ({slew})' if slew else ''}")
    top = sorted(s.requested_peak_velocity_rad_s.items(), key=lambda x: -x[1])[:5]
    if top:
        parts = []
        for d, v in top:
            k, u = _deg(rig, d)
            parts.append(f"{d} {k * v:.0f} {u}/s (servo {k * s.servo_max_speed_rad_s[d]:.0f})")
        print(f"  peak speeds asked: {', '.join(parts)}")
    if s.too_fast_for_servo:
        print(f"  WARNING: faster than the servo can go: {', '.join(s.too_fast_for_servo)}")
    if s.servo_errors:
        print(f"  WARNING: positions not read (frames): "
              f"{', '.join(f'{d} {n}' for d, n in sorted(s.servo_errors.items()))}")
    for d, text in sorted(s.alarms.items()):
        print(f"  WARNING: {d}: hardware alarm: {text}")
    if s.torque_lost:
        print(f"  WARNING: torque found off mid-run (brown-out or reboot?): {', '.join(sorted(s.torque_lost))}")


# ---------------------------------------------------------------------------------------------- record
def cmd_record(args: argparse.Namespace) -> int:
    from puppet.motion.record import record, save_recording
    from puppet.rig.loader import load_rig
    from puppet.runtime import connect

    rig = load_rig(args.rig)
    if not args.rate > 0 or not args.duration >= 0:
        raise ConfigError("--rate/--duration", "", "rate must be > 0 and duration >= 0")
    check_output(args.out, "out")
    from puppet.motion.compile import check_frames
    check_frames(args.duration, args.rate, "puppet record", "--duration", "the recording")
    port = port_arg(args.port)
    live = connect(rig, port)
    try:
        for d in live.diagnostics:
            print(f"warning: {d}", file=sys.stderr)
        if live.simulator is not None:
            print("note: on the simulator nobody moves the servos; from Python, push them with "
                  "live.simulator[bus].servo(id).push(ticks)", file=sys.stderr)
        print(f"torque off: pose the puppet by hand; recording {args.duration:g} s at {args.rate:g} Hz "
              "(Ctrl-C stops)")
        rec = record(live, rig, args.duration, args.rate)
    finally:
        live.close(run_exit=False)            # leave it limp: torque stays off
    if not rec.times:
        raise PuppetError("nothing was recorded")
    out = save_recording(rec, rig, args.out)
    print(f"recorded {len(rec.times)} samples over {rec.times[-1]:.2f} s -> {out}  (replay: puppet play {out})")
    return 0


# ---------------------------------------------------------------------------------------------- render
def _parse_q(rig: Any, items: list[str], q: Any) -> Any:
    q = q.copy()
    for item in items:
        if "=" not in item:
            raise ConfigError("--q", item, "expected NAME=DEG")
        name, value = item.split("=", 1)
        try:
            v = float(value)
        except ValueError:
            raise ConfigError("--q", name, f"not a number: {value!r}") from None
        i = rig.skeleton.index(name.strip())
        k, _ = _deg(rig, name.strip())
        q[i] = v / k
    return q


def render_frames(timeline: Any, rig: Any, q: Any, fps: float) -> list[Any]:
    """The frames ``puppet render`` draws: ``timeline`` from whole-body ``q`` [rad or m] at ``fps`` [Hz]
    and at its end. A script with IK targets is evaluated ahead as ``puppet run`` does (``plan_frames``:
    stretches of absolute targets in ``solve_ik_batch`` calls, the same frames as frame by frame)."""
    import numpy as np

    from puppet.motion.ahead import plan_frames
    from puppet.motion.player import Player
    times = np.append(np.arange(0.0, timeline.duration, 1.0 / fps), timeline.duration)
    player = Player(timeline, rig.skeleton, q)
    if timeline.effectors:
        return plan_frames(player, times, float(fps)).frames
    return player.frames(times)


def cmd_render(args: argparse.Namespace) -> int:
    from puppet.cli import plots
    from puppet.rig.loader import load_rig

    if not plots.available():
        raise ConfigError("render", "", "matplotlib is not installed: pip install 'puppet[plot]'")
    rig = load_rig(args.rig)
    out = Path(args.out)
    if out.suffix.lower() not in (".png", ".gif", ".pdf", ".svg"):
        raise ConfigError("--out", str(out), "unknown image type", [".png", ".gif", ".pdf", ".svg"])
    check_output(out, "--out")
    q = rig.pose(args.pose) if args.pose else rig.rest()
    q = _parse_q(rig, args.q, q)
    if args.script is None:
        if out.suffix.lower() == ".gif":
            raise ConfigError("--out", str(out), "a GIF animates a script: give SCRIPT too (or write .png)")
        plots.render_pose(rig, q, out, title=f"{rig.name}: {args.pose or 'rest'}")
        print(f"render: {out}")
        return 0
    from puppet.motion import load_timeline
    import numpy as np
    if not args.fps > 0:
        raise ConfigError("--fps", "", "must be > 0")
    timeline, _ = load_timeline(args.script, rig)
    frames = render_frames(timeline, rig, q, args.fps)
    if out.suffix.lower() == ".gif":
        bar = _FrameBar(len(frames)) if sys.stderr.isatty() else None
        plots.render_animation(rig, frames, out, fps=args.fps, title=timeline.name,
                               progress=bar.update if bar else None)
        if bar:
            bar.close()
    else:
        plots.render_pose(rig, rig.skeleton.clip(frames[-1].q), out, title=f"{timeline.name}: last frame",
                          paths={n: np.array([f.targets[n].position for f in frames if n in f.targets])
                                 for n in timeline.effectors})
    print(f"render: {out} ({len(frames)} frames over {timeline.duration:.2f} s)")
    return 0
