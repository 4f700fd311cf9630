"""Benchmark of the guiding tracks on the simulated animatronic head (virtual time, in-process simulator).

    python benchmarks/guiding.py [--repeats 3]

* jaw: on generated syllable-like bursts (``puppet.guiding.testsignal``, a new seed each repeat), the lag
  of the jaw's present position (read back from the simulator) behind the voice's loudness, from the peak
  of their cross-correlation, in frames: without look-ahead (``lookahead_ms: 0``) and with the automatic
  look-ahead; and the share of syllables on which the jaw opened past a quarter of ``open``.
* gaze: the largest line-of-sight error of the three eyes (cyclopean, left, right) at rest targets, from
  the goals the servos received; the eye and neck peak speeds after a 45-degree target jump.
* cost: frame evaluation of the greeting script (look-at + idle + jaw) against the joint-keyframe
  ``look_around`` script in the same run (ms per frame and ratio).
Every figure is printed per repeat and as a range, with the load (``os.getloadavg``, as ``uptime``).
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import puppet
from puppet.guiding.audio import delay
from puppet.guiding.gaze import GazeSolver
from puppet.guiding.testsignal import syllables, voice, write_wav
from puppet.motion import Player, compile_script, load_script, load_timeline
from puppet.motion.runner import run_timeline

ROOT = Path(__file__).resolve().parents[1]
RIGS, SCRIPTS = ROOT / "configs" / "rigs", ROOT / "configs" / "scripts"
RATE = 50
TARGETS = [(0.8, 0.2, 0.3), (0.5, -0.3, 0.0), (0.3, 0.05, 0.2), (1.5, 0.0, 0.16), (0.6, 0.45, 0.5),
           (0.4, -0.5, 0.35)]


def jaw(rig, folder: Path, seed: int, lookahead: str) -> tuple[float, float]:
    """(lag in frames, share of syllables opened) for one generated line."""
    bursts = syllables(seed=seed, words=6)
    write_wav(folder / "line.wav", voice(bursts, 8000, seed=seed), 8000)
    (folder / "s.yaml").write_text(f"rig: {RIGS / 'animatronic_head.yaml'}\nrate: {RATE}\ntracks:\n"
                                   f"  - {{name: v, jaw_from_audio: {{file: line.wav, open: 22{lookahead}}}}}\n")
    tl = compile_script(load_script(folder / "s.yaml"), rig)
    with puppet.connect(rig, virtual_time=True) as live:
        log = run_timeline(tl, rig, live)
    env = tl.tracks[0].envelope
    t = np.array(log.t)
    present = log.array("present")[:, log.dofs.index("jaw")]
    loud = np.interp(t, np.arange(len(env.loudness)) * env.hop, env.loudness)
    lag = delay(loud, present, hop=1 / RATE) * RATE
    opened = [np.degrees(present[(t >= a) & (t <= b + 0.04)]).max() >= 0.25 * 22 for a, b in bursts]
    return lag, float(np.mean(opened))


def gaze(rig, folder: Path) -> tuple[float, float, float]:
    """(max error over the rest targets and eyes [deg], eye and neck peak speed after a jump [deg/s])."""
    keys, t, hold = [], 0.0, 1.6
    for p in TARGETS:
        keys += [f"{{at: {t:g}, point: {list(p)}, interp: linear}}", f"{{at: {t + hold:g}, point: {list(p)}, "
                 "interp: linear}"]
        t += hold + 0.02
    (folder / "g.yaml").write_text(f"rig: {RIGS / 'animatronic_head.yaml'}\nrate: {RATE}\nduration: {t:g}\n"
                                   f"tracks:\n  - {{name: look, look_at: {{path: [{', '.join(keys)}]}}}}\n")
    tl = compile_script(load_script(folder / "g.yaml"), rig)
    solver = GazeSolver(rig.skeleton, rig.guiding.gaze)
    with puppet.connect(rig, virtual_time=True) as live:
        log = run_timeline(tl, rig, live)
    goals = log.array("goals")
    worst = 0.0
    for n, p in enumerate(TARGETS):
        k = int(np.searchsorted(log.t, (n + 1) * (hold + 0.02) - 0.05)) - 1
        q = rig.rest().copy()
        for d, v in zip(log.dofs, goals[k]):
            q[rig.skeleton.index(d)] = v
        worst = max(worst, *(math.degrees(solver.angle_error(q, np.array(p), f))
                             for f in ("eyes", "left_eye", "right_eye")))
    (folder / "j.yaml").write_text(f"rig: {RIGS / 'animatronic_head.yaml'}\nrate: {RATE}\nduration: 3\ntracks:\n"
                                   "  - {name: look, look_at: {path: [{at: 0, point: [1, 0.5, 0.16]}, {at: 1, point: "
                                   "[1, 0.5, 0.16], interp: linear}, {at: 1.02, point: [1, -0.5, 0.16], interp: "
                                   "linear}]}}\n")
    tl = compile_script(load_script(folder / "j.yaml"), rig)
    with puppet.connect(rig, virtual_time=True) as live:
        log = run_timeline(tl, rig, live)
    g = log.array("goals")
    v = np.degrees(np.abs(np.diff(g, axis=0))) * RATE
    return worst, float(v[:, log.dofs.index("eyes.pan")].max()), float(v[:, log.dofs.index("neck.pan")].max())


def cost(name: str) -> float:
    """Frame evaluation [ms per frame] of a shipped script (no bus)."""
    tl, rig = load_timeline(SCRIPTS / f"{name}.yaml")
    player = Player(tl, rig.skeleton, rig.rest())
    times = tl.times()
    t0 = time.perf_counter()
    for t in times:
        player.frame(float(t))
    return 1e3 * (time.perf_counter() - t0) / len(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rig = puppet.load_rig(RIGS / "animatronic_head.yaml")
    rows = []
    print("load at start:", " ".join(f"{x:.2f}" for x in os.getloadavg()), "(1/5/15 min, as uptime)")
    print(f"{'run':>3} {'jaw lag fr (no LA)':>18} {'jaw lag fr (auto LA)':>20} {'opened':>7} {'gaze err deg':>12} "
          f"{'eye deg/s':>9} {'neck deg/s':>10} {'greet ms/fr':>11} {'base ms/fr':>10} {'ratio':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for r in range(args.repeats):
            seed = 100 + r
            raw, _ = jaw(rig, folder, seed, ", lookahead_ms: 0")
            auto, opened = jaw(rig, folder, seed, "")
            err, eye, neck = gaze(rig, folder)
            greet, base = cost("greeting"), cost("look_around")
            rows.append((raw, auto, opened, err, eye, neck, greet, base, greet / base))
            print(f"{r:>3} {raw:>18.1f} {auto:>20.1f} {opened:>7.0%} {err:>12.3f} {eye:>9.0f} {neck:>10.0f} "
                  f"{greet:>11.3f} {base:>10.3f} {greet / base:>6.1f}")
    a = np.array(rows)
    names = ["jaw lag without look-ahead [frames]", "jaw lag with auto look-ahead [frames]", "syllables opened",
             "gaze error at rest targets [deg]", "eye peak speed [deg/s]", "neck peak speed [deg/s]",
             "greeting frame [ms]", "look_around frame [ms]", "greeting / look_around"]
    print("ranges over", args.repeats, "runs:")
    for k, n in enumerate(names):
        print(f"  {n}: {a[:, k].min():.3g} .. {a[:, k].max():.3g}")
    print("load at end:", " ".join(f"{x:.2f}" for x in os.getloadavg()), "(1/5/15 min, as uptime)")


if __name__ == "__main__":
    main()
