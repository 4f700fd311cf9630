"""Benchmark of motion scripts: frame evaluation (layering + IK), warm vs cold IK, and whole runs on the
in-process simulator with virtual time.   python benchmarks/motion_run.py

Figures are machine-dependent; the ratios (cold/warm IK, real-time factor) are what to compare.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import puppet
from puppet.kinematics import solve_ik
from puppet.kinematics.transforms import make_transform
from puppet.motion import load_timeline
from puppet.motion.player import Player
from puppet.motion.runner import run_timeline
from puppet.motion.stats import summarize

SCRIPTS = Path(__file__).resolve().parents[1] / "configs" / "scripts"
NAMES = ["wave", "nod", "so101_pick", "planar_square", "marionette_routine"]


def bench(name: str) -> dict:
    tl, rig = load_timeline(SCRIPTS / f"{name}.yaml")
    sk = rig.skeleton
    player = Player(tl, sk, rig.rest())
    frames, took = [], []
    for t in tl.times():
        t0 = time.perf_counter()
        frames.append(player.frame(float(t)))
        took.append(time.perf_counter() - t0)
    player_s = sum(took)
    ik = [f for f in frames if f.ik is not None]
    warm_ms = 1e3 * float(np.mean([d for d, f in zip(took, frames) if f.ik is not None])) if ik else None
    cold_s = 0.0
    if ik:                               # the same targets solved cold (from rest, default options)
        t0 = time.perf_counter()
        for f in ik:
            goals = {n: (tg.position if tg.rotation is None else make_transform(tg.rotation, tg.position))
                     for n, tg in f.targets.items()}
            solve_ik(sk, goals)
        cold_s = time.perf_counter() - t0
    with puppet.connect(rig, virtual_time=True) as live:
        log = run_timeline(tl, rig, live)
    st = summarize(log, tl, rig)
    return {"script": name, "duration": tl.duration, "frames": len(frames), "player_ms": 1e3 * player_s / len(frames),
            "ik_frames": len(ik), "warm_ik_ms": warm_ms, "cold_ik_ms": 1e3 * cold_s / len(ik) if ik else None,
            "run_wall": st.wall_time_s, "rt_factor": st.realtime_factor, "rate": st.achieved_rate_hz,
            "bus_load": st.bus_load, "ik_iters": float(np.mean([f.ik.iterations for f in ik])) if ik else None}


def main() -> None:
    rows = [bench(n) for n in NAMES]
    head = (f"{'script':<20}{'dur s':>7}{'frames':>8}{'eval ms/fr':>12}{'IK fr':>7}{'IK iters':>9}"
            f"{'IK fr ms':>11}{'cold IK ms':>11}{'cold/warm':>10}{'run wall s':>11}{'x real':>8}{'Hz':>7}{'bus':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        ratio = f"{r['cold_ik_ms'] / r['warm_ik_ms']:.1f}" if r["cold_ik_ms"] else "-"
        warm = f"{r['warm_ik_ms']:.3f}" if r["warm_ik_ms"] else "-"
        iters = f"{r['ik_iters']:.1f}" if r["ik_iters"] else "-"
        cold = f"{r['cold_ik_ms']:.3f}" if r["cold_ik_ms"] else "-"
        print(f"{r['script']:<20}{r['duration']:>7.2f}{r['frames']:>8}{r['player_ms']:>12.3f}{r['ik_frames']:>7}"
              f"{iters:>9}{warm:>11}{cold:>11}{ratio:>10}"
              f"{r['run_wall']:>11.2f}{r['rt_factor']:>8.1f}{r['rate']:>7.1f}{100 * r['bus_load']:>5.0f}%")
    print("\neval ms/fr: one frame (layering + IK where needed, no bus), all frames; IK fr ms: frames with IK "
          "(warm-started from the last frame);\ncold IK ms: the same targets solved from the rest pose with the "
          "default options; cold/warm: what the warm start saves.\n"
          "run wall s / x real: the whole run on the in-process simulator with virtual time (--fast).")


if __name__ == "__main__":
    main()
