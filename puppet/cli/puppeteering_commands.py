"""``puppet follow``, ``puppet mocap``, ``puppet live``: leader-follower, BVH retargeting, OSC input."""
from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from pathlib import Path

import numpy as np

from puppet.cli.common import add_drive_args, check_output, finish
from puppet.errors import ConfigError
from puppet.rig.loader import load_rig

TIMINGS = ("instant", "realistic")


def register(sub: argparse._SubParsersAction) -> None:
    """Add follow, mocap and live."""
    p = sub.add_parser("follow", help="leader-follower: a limp leader rig moved by hand drives the follower",
                       description="Read the leader's present positions (torque off), map them joint to "
                       "joint and drive the follower live through its safety layer; then report the "
                       "leader-to-follower latency and the tracking error. Without ports both rigs are "
                       "simulated and a simulated hand moves the leader.")
    p.add_argument("leader", help="leader rig file (the input armature or a second puppet)")
    p.add_argument("follower", help="follower rig file")
    p.add_argument("--map", help="follow map YAML (default: identity when both rigs have the same name, "
                   "else <leader>-<follower>.yaml beside the leader rig)")
    p.add_argument("--leader-port", help="leader serial port or URL (default: simulator)")
    p.add_argument("--follower-port", help="follower serial port or URL (default: simulator)")
    p.add_argument("--rate", type=float, default=50.0, help="frame rate [Hz] (default 50)")
    p.add_argument("--duration", type=float, help="seconds to run (default: 10 with a simulated leader, "
                   "else until Ctrl-C)")
    p.add_argument("--timing", choices=TIMINGS, default="instant", help="simulator timing")
    p.add_argument("--virtual-time", action="store_true",
                   help="simulators only: run on virtual time (faster than real time)")
    add_drive_args(p)
    p.set_defaults(func=cmd_follow)

    p = sub.add_parser("mocap", help="retarget a BVH motion capture clip onto a rig; play it or write a script",
                       description="Retarget CLIP.bvh onto RIG with MAP.yaml (joint angles, IK on effectors, "
                       "or hybrid), resample to the control rate, clamp to limits and slew. --auto-map proposes "
                       "a map from the joint names; --out writes the motion as a script; --preview draws it; "
                       "--port plays it on the rig; with none of these it plays on the simulator.")
    p.add_argument("rig", help="rig file")
    p.add_argument("clip", help="BVH file")
    p.add_argument("--map", help="mocap map YAML (with --auto-map: where to write the proposal, default "
                   "CLIP.map.yaml beside the clip)")
    p.add_argument("--auto-map", action="store_true",
                   help="propose a map by naming conventions (CMU, Mixamo, Biovision, HumanIK, 3ds Max, UE), "
                   "write it for you to edit and say what could not be matched")
    p.add_argument("--port", help="play on this serial port or URL")
    p.add_argument("--out", help="write the retargeted motion as a motion script (YAML)")
    p.add_argument("--preview", metavar="FILE.gif", help="draw the capture and the puppet side by side (GIF)")
    p.add_argument("--start", type=float, help="first second of the clip to use (default 0)")
    p.add_argument("--end", type=float, help="last second of the clip to use (default: its end)")
    p.add_argument("--time-stretch", default=None, metavar="auto|FACTOR",
                   help="slow the clip: a factor >= 1, or auto (just enough to stay within the velocity and "
                   "acceleration limits)")
    p.add_argument("--rate", type=float, default=50.0, help="control rate [Hz] (default 50)")
    p.add_argument("--tolerance", type=float, default=0.2,
                   help="keyframe thinning tolerance for --out [deg] (default 0.2)")
    p.add_argument("--fps", type=float, default=15.0, help="--preview frames per second (default 15)")
    p.add_argument("--timing", choices=TIMINGS, default="instant", help="simulator timing")
    p.add_argument("--virtual-time", action="store_true",
                   help="simulator only: play on virtual time (faster than real time)")
    add_drive_args(p)
    p.set_defaults(func=cmd_mocap)

    p = sub.add_parser("live", help="OSC input: show-control software moves the puppet",
                       description="Listen for OSC over UDP: /puppet/joint/NAME deg, /puppet/effector/NAME "
                       "x y z (metres, world frame, by IK), /puppet/pose NAME, /puppet/stop (halt where it "
                       "is), /puppet/quit (end). Bad messages are reported and ignored.")
    p.add_argument("rig", help="rig file")
    p.add_argument("--port", help="serial port or URL (default: simulator)")
    p.add_argument("--osc", default="127.0.0.1:9000", help="HOST:PORT to listen on (default 127.0.0.1:9000)")
    p.add_argument("--rate", type=float, default=50.0, help="frame rate [Hz] (default 50)")
    p.add_argument("--duration", type=float, help="seconds to run (default: until /puppet/quit or Ctrl-C)")
    p.add_argument("--timing", choices=TIMINGS, default="instant", help="simulator timing")
    add_drive_args(p)
    p.set_defaults(func=cmd_live)


def _deg(rig, dof: str, value: float) -> str:
    kind = rig.skeleton.dofs[rig.skeleton.index(dof)].kind
    return f"{math.degrees(value):7.2f} deg" if kind == "rotation" else f"{value * 1000:7.2f} mm"


def _positive(value: float, option: str) -> float:
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(option, "", f"must be a positive number, got {value}")
    return value


# ------------------------------------------------------------------------------------------ follow


def _follow_map(args: argparse.Namespace, leader, follower):
    from puppet.puppeteering.mapping import FollowLink, FollowMap, load_follow_map
    if args.map:
        return load_follow_map(args.map, leader.skeleton, follower.skeleton, leader.name, follower.name)
    if leader.name == follower.name:
        common = [d for d in follower.servos if d in leader.servos and d not in follower.followers]
        return FollowMap(tuple(FollowLink(d, d) for d in common), leader.name, follower.name, "<identity>")
    guess = Path(leader.path).with_name(f"{leader.name}-{follower.name}.yaml")
    if guess.is_file():
        return load_follow_map(guess, leader.skeleton, follower.skeleton, leader.name, follower.name)
    raise ConfigError("--map", "", f"no follow map given and {guess} does not exist: pass --map MAP.yaml")


def cmd_follow(args: argparse.Namespace) -> int:
    import puppet
    from puppet.puppeteering.follow import Follower, SimulatedHand, demo_path

    _positive(args.rate, "--rate")
    leader_rig, follower_rig = load_rig(args.leader), load_rig(args.follower)
    fmap = _follow_map(args, leader_rig, follower_rig)
    simulated_leader = args.leader_port is None
    duration = args.duration if args.duration is not None else (10.0 if simulated_leader else None)
    if args.virtual_time and (args.leader_port or args.follower_port):
        raise ConfigError("--virtual-time", "", "virtual time needs both rigs on the simulator (no ports)")
    leader = puppet.connect(leader_rig, args.leader_port, timing=args.timing, virtual_time=args.virtual_time)
    try:
        follower = puppet.connect(follower_rig, args.follower_port, timing=args.timing,
                                  virtual_time=args.virtual_time, accept_servo_state=args.accept_servo_state)
    except BaseException:
        leader.close()
        raise
    # the leader is only read (never started: no torque, no goals); closing it just closes its ports
    with contextlib.closing(leader), follower:
        for line in leader.diagnostics + follower.diagnostics:
            print(f"warning: {line}", file=sys.stderr)
        runner = Follower(leader, follower, fmap)
        hand = None
        if simulated_leader:
            start = leader.read_positions()
            hand = SimulatedHand(leader, demo_path(leader_rig, fmap.leader_dofs, start))
            print(f"leader {leader_rig.name} (simulated, moved by a simulated hand) -> follower "
                  f"{follower_rig.name}: {len(fmap.links)} joint(s), {duration:g} s at {args.rate:g} Hz")
        else:
            print(f"leader {leader_rig.name} ({args.leader_port}, torque off: move it by hand) -> follower "
                  f"{follower_rig.name}: {len(fmap.links)} joint(s)"
                  + (f", {duration:g} s" if duration else ", Ctrl-C to stop"))
        interrupted: bool | BaseException = False
        try:
            report = runner.run(duration=duration, rate=args.rate, hand=hand)
        except KeyboardInterrupt as exc:          # Ctrl-C, or SIGTERM/SIGHUP (Terminated: 128 + N)
            report, interrupted = None, exc
    if report is not None:
        _print_follow(report, follower_rig)
    return finish(follower, "follow", interrupted=interrupted)


def _print_follow(report, rig) -> None:
    lat = "n/a (nothing moved)" if math.isnan(report.latency) else f"{report.latency * 1000:.0f} ms"
    print(f"{report.frames} frames in {report.duration:.2f} s ({report.rate:.1f} Hz), "
          f"{report.deadline_misses} late, {report.leader_misses} leader read miss(es)")
    print(f"leader-to-follower latency: {lat}")
    print(f"tracking error after the {report.settle:g} s start-up ramp (follower - mapped leader):")
    print(f"  {'DoF':24s} {'rms':>11s} {'max':>11s} {'rms, lag-corrected':>20s}")
    for d in report.dofs:
        print(f"  {d:24s} {_deg(rig, d, report.error_rms[d])} {_deg(rig, d, report.error_max[d])} "
              f"{_deg(rig, d, report.lagged_rms[d]):>20s}")


# ------------------------------------------------------------------------------------------- mocap


def _stretch_arg(text: str | None) -> float | str | None:
    if text is None or text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise ConfigError("--time-stretch", "", f"must be 'auto' or a factor >= 1, got {text!r}") from None
    if not (math.isfinite(value) and value >= 1.0):
        raise ConfigError("--time-stretch", "", f"must be 'auto' or a factor >= 1, got {text!r}")
    return value


def _check_output(option: str, path: str | None, suffixes: tuple[str, ...] = ()) -> None:
    """Refuse, before any work, an output path that cannot be written (``check_output``) or has a wrong
    suffix."""
    if path is None:
        return
    check_output(path, option)
    if suffixes and Path(path).suffix.lower() not in suffixes:
        raise ConfigError(option, path, "unknown file type", suffixes)


def _auto_map(args: argparse.Namespace, rig, clip) -> str:
    from puppet.puppeteering.automap import propose_map
    proposal = propose_map(clip, rig)
    path = Path(args.map) if args.map else Path(args.clip).with_suffix(".map.yaml")
    if path.exists():
        raise ConfigError("--auto-map", str(path), "exists: remove it, or pass --map NEW.yaml to write the "
                          "proposal elsewhere (an existing map is never overwritten)")
    _check_output("--map", str(path))
    path.write_text(proposal.yaml(), encoding="utf-8")
    print(f"auto-map: wrote {path}: {len(proposal.matched)} rig joint(s) matched "
          f"({', '.join(f'{r} <- {b}' for r, b in proposal.matched.items())})")
    for note in proposal.notes:
        print(f"  note: {note}")
    print("  not matched (rig joints holding the rest pose): " + (", ".join(proposal.unmatched_rig) or "none"))
    if proposal.unused_bvh:
        print(f"  BVH joints not used: {', '.join(proposal.unused_bvh)}")
    return str(path)


def check_clip_frames(clip, rate: float) -> None:
    """Refuse a clip that resamples to more than ``MAX_FRAMES`` control frames at ``rate`` [Hz]."""
    from puppet import limits
    from puppet.puppeteering.bvh import BvhError
    frames = clip.duration * rate
    if frames > limits.MAX_FRAMES:
        raise BvhError(clip.name, "MOTION", f"the clip lasts {clip.duration:.6g} s: {frames:.3g} frames at "
                       f"{rate:g} Hz, more than the {limits.MAX_FRAMES:,} allowed")


def cmd_mocap(args: argparse.Namespace) -> int:
    from puppet.puppeteering.bvh import load_bvh
    from puppet.puppeteering.mapping import load_mocap_map
    from puppet.puppeteering.retarget import retarget_clip
    from puppet.puppeteering.script_out import keyframe_count, relative_rig_path, trajectory_script, write_script

    _positive(args.rate, "--rate")
    _positive(args.tolerance, "--tolerance")
    _positive(args.fps, "--fps")
    stretch = _stretch_arg(args.time_stretch)
    _check_output("--out", args.out)
    _check_output("--preview", args.preview, (".gif",))
    if args.preview:
        from puppet.cli import plots
        if not plots.available():
            raise ConfigError("--preview", "", "matplotlib is not installed: pip install 'puppet[plot]'")
    if not args.map and not args.auto_map:
        raise ConfigError("--map", "", "give a mocap map (--map MAP.yaml), or --auto-map to propose one")
    rig = load_rig(args.rig)
    clip = load_bvh(args.clip)
    for warning in clip.warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if args.start is not None or args.end is not None:
        clip = clip.trim(args.start, args.end)
    check_clip_frames(clip, args.rate)
    map_path = _auto_map(args, rig, clip) if args.auto_map else args.map
    if args.auto_map and not (args.out or args.port or args.preview):
        return 0
    mmap = load_mocap_map(map_path)
    t0 = time.perf_counter()
    result = retarget_clip(clip, mmap, rig, args.rate, time_stretch=stretch)
    took = time.perf_counter() - t0
    traj = result.trajectory
    print(f"{clip.name}: {clip.n_frames} frames at {1 / clip.frame_time:.4g} Hz ({clip.duration:.2f} s), "
          f"{len(clip.joints)} joints -> rig {rig.name} by {mmap.mode}: {len(traj.times)} frames at "
          f"{args.rate:g} Hz in {took * 1000:.0f} ms")
    if result.stretch != 1.0:
        print(f"  time stretch: {result.stretch:.3f}x ({traj.duration:.2f} s)")
    if result.ik_error is not None:
        print(f"  IK position error: mean {np.mean(result.ik_error) * 1000:.1f} mm, "
              f"max {np.max(result.ik_error) * 1000:.1f} mm")
    _print_limits(result, rig)
    if args.out:
        driven = set(rig.driven_dofs())          # what moves a servo (a mimic follower: through its leader)
        servo_dofs = [d for d in traj.dof_names if d in driven] or list(traj.dof_names)
        script = trajectory_script(traj, rig.skeleton.rotational, name=Path(args.out).stem,
                                   rate=args.rate, rig=relative_rig_path(rig.path, args.out), dofs=servo_dofs,
                                   tolerance=math.radians(args.tolerance),
                                   description=f"retargeted from {Path(clip.name).name} with "
                                               f"{Path(mmap.file).name} by puppet mocap")
        write_script(args.out, script)
        track = script["tracks"][0]
        print(f"wrote {args.out}: {keyframe_count(track)} keyframes" + (" (a samples table)" if "samples" in track
                                                                        else "") + f", {len(servo_dofs)} joints")
    if args.preview:
        _preview(args, rig, clip, mmap, result)
    if args.port or not (args.out or args.preview):
        return _play(rig, traj, args)
    return 0


def _print_limits(result, rig) -> None:
    report = result.report
    if report.clamped:
        print("  clamped to limits: " + ", ".join(f"{d} ({n} frames)" for d, n in report.clamped.items()))
    if report.slewed:
        print("  held back by the slew limits (max_velocity):")
        for d, n in sorted(report.slewed.items(), key=lambda kv: -report.lag[kv[0]]):
            print(f"    {d:24s} up to {_deg(rig, d, report.lag[d]).strip()} behind, "
                  f"{report.held[d]:.2f} s in all (longest {report.longest[d]:.2f} s, {n} frames)")
        print("  (--time-stretch auto slows the clip just enough to stay within the limits)")


def _preview(args: argparse.Namespace, rig, clip, mmap, result) -> None:
    from puppet.cli import plots
    from puppet.cli.motion_commands import _FrameBar
    traj = result.trajectory
    times = np.append(np.arange(0.0, traj.duration, 1.0 / args.fps), traj.duration)
    q = np.array([[traj.sample(float(t))[d] for d in traj.dof_names] for t in times])
    world = clip.world_transforms()
    names = list(world)
    index = {n: i for i, n in enumerate(names)}
    bones = [(index[j.parent], index[j.name]) for j in clip.joints if j.parent is not None]
    bones += [(index[j.name], index[f"{j.name}/end"]) for j in clip.joints if j.end_site is not None]
    frame = np.clip(np.round(times / result.stretch / clip.frame_time).astype(int), 0, clip.n_frames - 1)
    pts = np.stack([world[n][1][frame] for n in names], axis=1) @ mmap.world_axes.T
    bar = _FrameBar(len(times)) if sys.stderr.isatty() else None
    t0 = time.perf_counter()
    plots.render_mocap_preview(rig, times, q, pts, bones, args.preview, fps=args.fps,
                               title=f"{Path(clip.name).name} -> {rig.name}",
                               progress=bar.update if bar else None)
    if bar:
        bar.close()
    print(f"preview: {args.preview} ({len(times)} frames, {time.perf_counter() - t0:.1f} s)")


def _play(rig, traj, args: argparse.Namespace) -> int:
    import puppet
    servo = [d for d in traj.dof_names if d in set(rig.driven_dofs())]
    if args.virtual_time and args.port:
        raise ConfigError("--virtual-time", "", "virtual time needs the simulator (no --port)")
    with puppet.connect(rig, args.port, timing=args.timing, virtual_time=args.virtual_time,
                        accept_servo_state=args.accept_servo_state) as live:
        for line in live.diagnostics:
            print(f"warning: {line}", file=sys.stderr)
        first = traj.sample(0.0)
        live.move_to({d: first[d] for d in servo}, duration=1.0)
        end = traj.duration

        def source(t: float):
            if t > end + 1e-9:
                return None
            frame = traj.sample(t)
            return {d: frame[d] for d in servo}

        where = args.port or "the simulator"
        print(f"playing {end:.2f} s on {where} ...")
        stats = live.stream(source, args.rate)
    print(f"played {stats.frames} frames at {stats.rate:.1f} Hz, {stats.deadline_misses} late; the safety "
          f"layer held goals back by at most {math.degrees(stats.max_lag):.1f} deg "
          f"(acceleration limits)")
    return finish(live, "mocap")


# -------------------------------------------------------------------------------------------- live


def cmd_live(args: argparse.Namespace) -> int:
    import puppet
    from puppet.puppeteering.osc import OscCommands, OscServer, parse_address, run_live

    _positive(args.rate, "--rate")
    host, port = parse_address(args.osc)
    rig = load_rig(args.rig)

    def report(message: str) -> None:
        print(f"ignored: {message}" if "out of reach" not in message else f"warning: {message}",
              file=sys.stderr, flush=True)

    stats = None
    interrupted: bool | BaseException = False
    with puppet.connect(rig, args.port, timing=args.timing, accept_servo_state=args.accept_servo_state) as live:
        for line in live.diagnostics:
            print(f"warning: {line}", file=sys.stderr)
        commands = OscCommands(rig, start=live.read_positions(), on_error=report)
        with OscServer(commands, host, port) as server:
            h, p = server.address
            print(f"listening for OSC on {h}:{p} (/puppet/joint/NAME deg, /puppet/effector/NAME x y z, "
                  f"/puppet/pose NAME, /puppet/stop, /puppet/quit)", flush=True)
            try:
                stats = run_live(live, commands, args.rate, duration=args.duration)
            except KeyboardInterrupt as exc:      # Ctrl-C, or SIGTERM/SIGHUP (Terminated: 128 + N)
                interrupted = exc
    if stats is not None:
        print(f"{commands.received} OSC message(s), {commands.ignored} ignored; {stats.frames} frames at "
              f"{stats.rate:.1f} Hz")
    return finish(live, "live", interrupted=interrupted)
