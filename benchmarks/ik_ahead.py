"""IK ahead: a script's frames evaluated before the run, stretches of IK frames in ``solve_ik_batch`` calls,
against the per-frame player (the path before; ``run_timeline(ahead=False)``), in the same process.

    python benchmarks/ik_ahead.py [--repeats 5] [--scripts so101_pick,planar_square,marionette_routine,reach]
                                  [--realtime so101_pick] [--no-fast] [--cli-baseline REV [--cli-script S]]

Per script and repeat (the two paths interleaved): the frame evaluation alone (``Player.frame`` at every
frame time vs ``plan_frames``), the time inside the IK calls of it, and the whole run as ``puppet run
--fast`` does it (in-process simulator, virtual time, ``run_timeline``), with the plan's start-up cost.
``reach`` is a generated 20 s script of absolute hand keyframes on the SO-101 arm (one long stretch).
``--realtime`` runs one script in real time on the instant simulator both ways: the process CPU time of the
run, the plan's start-up cost and the deadline misses. Prints min-max ranges over the repeats, the
ratios, and ``uptime`` before and after (figures depend on the machine's load).

``--cli-baseline REV`` instead times the command itself, ``puppet run SCRIPT --fast --no-plot --quiet`` and
the real-time ``puppet run SCRIPT --no-plot --quiet``, in child processes (wall and CPU, interleaved) from
this checkout and from git revision REV (``puppet/`` and ``configs/`` exported to a temporary folder that is
kept, so numba's disk cache of REV's kernel survives between runs; the first run compiles it).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout without installing

import puppet  # noqa: E402
from puppet.kinematics import solve_ik  # noqa: E402
from puppet.motion import ahead as ahead_mod  # noqa: E402
from puppet.motion import load_timeline  # noqa: E402
from puppet.motion.player import Player  # noqa: E402
from puppet.motion.runner import run_timeline  # noqa: E402

SCRIPTS = ROOT / "configs" / "scripts"
REACH = """name: reach
rig: {rig}
rate: 50
tracks:
  - name: reach
    loop: false
    keyframes:
""" + "".join(f"      - {{at: {2 * k}, effectors: {{tool: {{position: [{0.22 + 0.03 * (k % 2)}, "
              f"{0.12 * (-1) ** k}, {0.10 + 0.02 * (k % 3)}]}}}}}}\n" for k in range(11))


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def rng(values: list[float], scale: float = 1.0, fmt: str = ".1f") -> str:
    return f"{min(values) * scale:{fmt}}-{max(values) * scale:{fmt}}"


def med(values: list[float], scale: float = 1.0, fmt: str = ".2f") -> str:
    v = sorted(values)
    return f"{v[len(v) // 2] * scale:{fmt}}"


class _Timed:
    """Wraps an IK call and adds up the CPU time spent in it (process time: less noisy than the wall clock
    on a loaded machine)."""

    def __init__(self, f):
        self.f, self.total = f, 0.0

    def __call__(self, *a, **k):
        t0 = time.process_time()
        try:
            return self.f(*a, **k)
        finally:
            self.total += time.process_time() - t0


def evaluate(tl, rig, ahead: bool) -> tuple[float, float, int]:
    """(evaluation CPU [s], CPU in IK calls [s], IK frames)."""
    times = ahead_mod.run_times(tl.duration, tl.rate)
    player = Player(tl, rig.skeleton, rig.rest())
    if ahead:
        timed = _Timed(ahead_mod._Ahead.solve)
        ahead_mod._Ahead.solve = lambda self, *a, **k: timed(self, *a, **k)   # type: ignore[method-assign]
        try:
            t0 = time.process_time()
            plan = ahead_mod.plan_frames(player, times, tl.rate)
            wall = time.process_time() - t0
        finally:
            ahead_mod._Ahead.solve = timed.f                                   # type: ignore[method-assign]
        return wall, timed.total, plan.stats.ik_frames
    timed = _Timed(solve_ik)
    player.ik_solver = timed
    t0 = time.process_time()
    frames = player.frames(times)
    return time.process_time() - t0, timed.total, sum(1 for f in frames if f.ik is not None)


def run(tl, rig, ahead: bool, virtual: bool) -> tuple[float, float, float, int]:
    """(run wall [s], process CPU [s], plan start-up [s], deadline misses) of run_timeline."""
    t0, c0 = time.perf_counter(), time.process_time()
    with puppet.connect(rig, virtual_time=virtual) as live:
        log = run_timeline(tl, rig, live, ahead=ahead)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return wall, cpu, log.plan.seconds if log.plan else 0.0, int(log.stream.deadline_misses)


def export_revision(rev: str) -> Path:
    """``puppet/`` and ``configs/`` of git revision ``rev`` in a kept temporary folder."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev], check=True, capture_output=True,
                         text=True).stdout.strip()
    into = Path(tempfile.gettempdir()) / f"puppet-baseline-{sha}"
    if not (into / "puppet").is_dir():
        into.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "puppet", "configs"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def cli_run(tree: Path, script: str, fast: bool) -> tuple[float, float, int]:
    """(wall [s], CPU [s], exit status) of ``puppet run`` from the source tree ``tree``."""
    import os
    import resource
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-m", "puppet", "run", str(tree / "configs" / "scripts" / f"{script}.yaml"),
           "--no-plot", "--quiet"] + (["--fast"] if fast else [])
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=tempfile.gettempdir(), env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), done.returncode


def cli_main(rev: str, script: str, repeats: int) -> None:
    print(f"before: {uptime()}")
    trees = {f"baseline {rev}": export_revision(rev), "this checkout": ROOT}
    for tree in trees.values():                      # first runs: numba's cache, imports
        cli_run(tree, script, fast=True)
    for fast, n in ((True, repeats), (False, max(2, repeats // 2))):
        rows: dict[str, list[tuple[float, float, int]]] = {k: [] for k in trees}
        for _ in range(n):
            for name, tree in trees.items():
                rows[name].append(cli_run(tree, script, fast))
        what = "--fast" if fast else "real time"
        print(f"\npuppet run {script} {what} --no-plot --quiet ({n} runs each, interleaved):")
        for name, r in rows.items():
            print(f"  {name:<16} wall {rng([x[0] for x in r], fmt='.2f')} s, "
                  f"CPU {rng([x[1] for x in r], fmt='.2f')} s, exit {sorted({x[2] for x in r})}")
    print(f"\nafter: {uptime()}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scripts", default="so101_pick,planar_square,marionette_routine,reach")
    ap.add_argument("--realtime", default="so101_pick", help="script run in real time both ways ('' skips)")
    ap.add_argument("--no-fast", action="store_true", help="skip the --fast runs")
    ap.add_argument("--cli-baseline", metavar="REV", help="time `puppet run` itself against git revision REV")
    ap.add_argument("--cli-script", default="so101_pick", help="the script --cli-baseline runs")
    args = ap.parse_args()
    if args.cli_baseline:
        cli_main(args.cli_baseline, args.cli_script, args.repeats)
        return
    print(f"before: {uptime()}")
    with tempfile.TemporaryDirectory() as tmp:
        reach = Path(tmp) / "reach.yaml"
        reach.write_text(REACH.replace("{rig}", str(ROOT / "configs" / "rigs" / "so101_arm.yaml")))
        paths = {n: (reach if n == "reach" else SCRIPTS / f"{n}.yaml") for n in args.scripts.split(",") if n}
        loaded = {n: load_timeline(p) for n, p in paths.items()}
        for tl, rig in loaded.values():          # warm up: kernel loads, caches, first-call costs
            evaluate(tl, rig, True)
            evaluate(tl, rig, False)
        print(f"\n{'script':<20}{'frames':>7}{'IK fr':>6} | {'eval CPU ms per-frame':>21}{'ahead':>12} | "
              f"{'IK CPU ms per-frame':>19}{'batched':>12}{'ratio (med)':>17} | {'--fast run s per-frame':>22}"
              f"{'ahead':>12}{'ratio (med)':>17}{'plan ms':>10}")
        for name, (tl, rig) in loaded.items():
            ev = {False: [], True: []}
            ik = {False: [], True: []}
            fast = {False: [], True: []}
            plan_ms: list[float] = []
            nik = 0
            for _ in range(args.repeats):
                for ahead in (False, True):
                    w, k, nik = evaluate(tl, rig, ahead)
                    ev[ahead].append(w)
                    ik[ahead].append(k)
                    if not args.no_fast:
                        rw, _, ps, _ = run(tl, rig, ahead, virtual=True)
                        fast[ahead].append(rw)
                        if ahead:
                            plan_ms.append(ps)
            ratio_ik = [b / a for a, b in zip(ik[False], ik[True])]
            frames = len(ahead_mod.run_times(tl.duration, tl.rate))
            ratio_ik_s = f"{rng(ratio_ik, fmt='.2f')} ({med(ratio_ik)})"
            line = (f"{name:<20}{frames:>7}{nik:>6} | {rng(ev[False], 1e3):>21}{rng(ev[True], 1e3):>12} | "
                    f"{rng(ik[False], 1e3):>19}{rng(ik[True], 1e3):>12}{ratio_ik_s:>17} | ")
            if not args.no_fast:
                ratio_fast = [b / a for a, b in zip(fast[False], fast[True])]
                ratio_fast_s = f"{rng(ratio_fast, fmt='.2f')} ({med(ratio_fast)})"
                line += (f"{rng(fast[False], fmt='.2f'):>22}{rng(fast[True], fmt='.2f'):>12}"
                         f"{ratio_fast_s:>17}{rng(plan_ms, 1e3, '.0f'):>10}")
            print(line, flush=True)
        if args.realtime:
            tl, rig = loaded.get(args.realtime) or load_timeline(SCRIPTS / f"{args.realtime}.yaml")
            print(f"\nreal time, {args.realtime} ({tl.duration:.1f} s script), instant simulator:")
            rows = {False: [], True: []}
            for _ in range(max(2, args.repeats // 2)):
                for ahead in (False, True):
                    rows[ahead].append(run(tl, rig, ahead, virtual=False))
            for ahead in (False, True):
                r = rows[ahead]
                print(f"  {'ahead    ' if ahead else 'per-frame'}: wall {rng([x[0] for x in r], fmt='.2f')} s, "
                      f"CPU {rng([x[1] for x in r], fmt='.2f')} s, plan before the start "
                      f"{rng([x[2] for x in r], 1e3, '.0f')} ms, deadline misses "
                      f"{min(x[3] for x in r)}-{max(x[3] for x in r)}")
    print(f"\nafter: {uptime()}")
    print("eval: CPU of the frames alone (layering + IK); IK: CPU inside the IK calls of it; --fast run: connect +\n"
          "run_timeline on the in-process simulator with virtual time (ahead includes the plan); plan ms: its\n"
          "start-up cost (wall). Ratios: ahead / per-frame of the same repeat, range (median).")


if __name__ == "__main__":
    main()
