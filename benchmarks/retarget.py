"""Retargeting speed: a 1000-frame BVH clip onto the marionette, by joint angles and by IK.

    python benchmarks/retarget.py [--frames 1000] [--repeat 5]

Prints a table: best wall time of ``--repeat`` runs for each stage, frames per second, and the ratio
to a baseline measured in the same run (1000 forward-kinematics evaluations of the marionette), so
figures from machines of different speed can be compared.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout without installing

from puppet.puppeteering.bvh import dump_bvh, parse_bvh  # noqa: E402
from puppet.puppeteering.clipgen import wave_clip  # noqa: E402
from puppet.puppeteering.mapping import load_mocap_map  # noqa: E402
from puppet.puppeteering.retarget import retarget_angles, retarget_clip  # noqa: E402
from puppet.rig.loader import load_rig  # noqa: E402


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    rig = load_rig(ROOT / "configs/rigs/marionette.yaml")
    sk = rig.skeleton
    clip = wave_clip(args.frames)
    text = dump_bvh(clip, digits=4)
    angles_map = load_mocap_map(ROOT / "configs/mocap/wave.map.yaml")
    ik_map = load_mocap_map(ROOT / "configs/mocap/wave.ik.yaml")
    q0 = sk.neutral()

    rows = []
    base = best(lambda: [sk.fk(q0) for _ in range(1000)], args.repeat)
    rows.append(("baseline: 1000 x Skeleton.fk (marionette)", 1000, base))
    rows.append(("parse BVH text", clip.n_frames, best(lambda: parse_bvh(text), args.repeat)))
    rows.append(("BVH forward kinematics (all joints)", clip.n_frames,
                 best(clip.world_transforms, args.repeat)))
    rows.append(("retarget by joint angles", clip.n_frames,
                 best(lambda: retarget_angles(clip, angles_map, sk), args.repeat)))
    rows.append(("  + resample 50 Hz, limits, slew", clip.n_frames,
                 best(lambda: retarget_clip(clip, angles_map, rig, 50.0), args.repeat)))
    ik_result = retarget_clip(clip, ik_map, rig, 50.0)
    rows.append(("retarget by IK (5 effectors) + resample, limits", clip.n_frames,
                 best(lambda: retarget_clip(clip, ik_map, rig, 50.0), max(1, args.repeat // 2))))

    print(f"clip: {clip.n_frames} frames at {1 / clip.frame_time:g} Hz, {len(clip.joints)} joints; "
          f"rig: {rig.name}, {sk.n} DoFs; best of {args.repeat}")
    print(f"{'stage':50s} {'frames':>7s} {'time [ms]':>10s} {'frames/s':>10s} {'x baseline':>11s}")
    for name, n, t in rows:
        print(f"{name:50s} {n:7d} {t * 1000:10.1f} {n / t:10.0f} {t / base:11.2f}")
    err = ik_result.ik_error
    print(f"IK position error over the clip: mean {err.mean() * 1000:.2f} mm, max {err.max() * 1000:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
