"""Frame evaluation of ``puppet render`` on the shipped IK scripts: frame by frame (``Player.frames``, the
render path before) against ahead (``render_frames``: ``plan_frames``, as ``puppet run``), interleaved in one
process after a warm-up (the compiled IK kernel loaded), at the render's default 15 fps.

    python benchmarks/render_ik.py [--repeat 3] [--fps 15]

Prints each script's time per path as a range over the repeats, the ratio ahead / frame by frame, and the
load (``os.getloadavg``, as ``uptime``).
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from puppet.cli.motion_commands import render_frames
from puppet.motion import load_timeline
from puppet.motion.ahead import plan_frames
from puppet.motion.player import Player

SCRIPTS = Path(__file__).resolve().parents[1] / "configs" / "scripts"
IK_SCRIPTS = ["so101_pick", "planar_square", "marionette_routine"]


def per_frame(script: str, fps: float) -> float:
    timeline, rig = load_timeline(SCRIPTS / f"{script}.yaml", None)
    times = np.append(np.arange(0.0, timeline.duration, 1.0 / fps), timeline.duration)
    t0 = time.perf_counter()
    Player(timeline, rig.skeleton, rig.rest()).frames(times)
    return time.perf_counter() - t0


def ahead(script: str, fps: float) -> float:
    timeline, rig = load_timeline(SCRIPTS / f"{script}.yaml", None)
    t0 = time.perf_counter()
    render_frames(timeline, rig, rig.rest(), fps)
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--fps", type=float, default=15.0)
    args = parser.parse_args()
    for s in IK_SCRIPTS:                       # warm-up: kernel compile / cache load, imports
        per_frame(s, args.fps)
        ahead(s, args.fps)
    print(f"load before {os.getloadavg()}")
    for s in IK_SCRIPTS:
        a, b = [], []
        for _ in range(args.repeat):
            a.append(per_frame(s, args.fps))
            b.append(ahead(s, args.fps))
        ratio = [y / x for x, y in zip(a, b)]
        timeline, rig = load_timeline(SCRIPTS / f"{s}.yaml", None)
        st = plan_frames(Player(timeline, rig.skeleton, rig.rest()),
                         np.append(np.arange(0.0, timeline.duration, 1.0 / args.fps), timeline.duration),
                         args.fps).stats
        print(f"{s}: {st.frames} frames, {st.batched} of {st.ik_frames} IK frames in {st.batches} batch(es)")
        print(f"{s:20s} frame by frame {1e3 * min(a):7.1f} .. {1e3 * max(a):7.1f} ms   ahead "
              f"{1e3 * min(b):7.1f} .. {1e3 * max(b):7.1f} ms   ratio {min(ratio):.2f} .. {max(ratio):.2f}")
    print(f"load after {os.getloadavg()} (uptime); {args.repeat} interleaved repeats at {args.fps:g} fps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
