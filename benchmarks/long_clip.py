"""Long clips: a 10-minute 120 fps BVH parsed, retargeted by joint angles and written as a script.

    python benchmarks/long_clip.py [--minutes 10] [--fps 120] [--convention cmu] [--repeat 3] [--run]

Writes the clip once (``conventions.studio_clip``, 31 joints / 96 channels for CMU), then, in a fresh
child process per run (this process stays small, so that peak memory is that run's own: Linux keeps a
process's peak RSS across fork and exec), times ``puppet mocap RIG CLIP --map MAP
--out SCRIPT`` end to end through the CLI entry point and reads the child's peak resident memory.
Prints every run, the range, ``uptime``'s load, and the baseline of the same machine: the time to read
the file's bytes and split them into numbers with ``str.split`` (what any parser must at least do).

With ``--run``, the script written by the last run (a ``samples:`` table) and the same keyframes written as a
``keyframes:`` list (the form before tables) are read and compiled with ``load_script`` (libyaml's parser and
the pure-Python one, same process), and the table is played with ``puppet run SCRIPT --fast --quiet --no-plot``
in a child process (time and peak RSS), ``--repeat`` times.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout without installing

MAKE = """
import sys
from puppet.puppeteering.automap import propose_map
from puppet.puppeteering.bvh import save_bvh
from puppet.puppeteering.conventions import studio_clip
from puppet.rig.loader import load_rig
name, seconds, fps, bvh, mmap, rig = sys.argv[1:]
clip = studio_clip(name, seconds=float(seconds), fps=float(fps))
save_bvh(clip, bvh, digits=4)
open(mmap, "w").write(propose_map(clip, load_rig(rig)).yaml())
"""

LOAD = """
import sys, time
from pathlib import Path
from puppet.motion import compile_script, load_script
from puppet.puppeteering.script_out import write_script
from puppet.rig import yaml_io
from puppet.rig.loader import load_rig
table, rig = Path(sys.argv[1]), load_rig(sys.argv[2])
# the same keyframes as a keyframes: list (the form written before samples: tables), same process
spec = load_script(table).tracks[0].samples
doc = yaml_io.load_yaml(table)
track = dict(doc["tracks"][0])
track.pop("samples")
track["keyframes"] = [{"at": float(t), "joints": dict(zip(spec.joints, map(float, row)))}
                      for t, row in zip(spec.times, spec.values)]
listed = table.with_name(table.stem + ".list.yaml")
write_script(listed, {**{k: v for k, v in doc.items() if k != "tracks"}, "tracks": [track]})
for path, form in ((table, "samples table"), (listed, "keyframes list")):
    print(f"{form}: {path.stat().st_size / 1e6:.1f} MB, {len(spec.times)} keyframes x {len(spec.joints)} joints")
    for name, loader in (("libyaml", yaml_io._Loader), ("pure-Python", yaml_io._PureLoader)):
        if form == "keyframes list" and name == "pure-Python":
            continue                                   # ~1 min: the libyaml figure is the one that matters
        yaml_io._Loader = loader
        t0 = time.perf_counter()
        script = load_script(path)
        t1 = time.perf_counter()
        compile_script(script, rig)
        t2 = time.perf_counter()
        print(f"  load_script, {name} parser: {t1 - t0:.2f} s, compile {t2 - t1:.2f} s", flush=True)
"""

BASELINE = """
import sys, time
t0 = time.perf_counter()
words = open(sys.argv[1]).read().split()
print(time.perf_counter() - t0, len(words))
"""

CHILD = """
import resource, sys, time
sys.argv = ["puppet"] + sys.argv[1:]
t0 = time.perf_counter()
from puppet.cli import main
code = main(sys.argv[1:])
print(f"CHILD {time.perf_counter() - t0:.3f} {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}", flush=True)
sys.exit(code)
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--fps", type=float, default=120.0)
    parser.add_argument("--convention", default="cmu")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--run", action="store_true", help="then load and play the script (puppet run --fast)")
    args = parser.parse_args()

    rig_path = ROOT / "configs/rigs/marionette.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        bvh = Path(tmp) / "long.bvh"
        mmap = Path(tmp) / "long.map.yaml"
        # written by a child process: this one stays small, so the runs' peak memory is their own
        # (Linux keeps a process's peak RSS across fork + exec)
        subprocess.run([sys.executable, "-c", MAKE, args.convention, str(args.minutes * 60), str(args.fps),
                        str(bvh), str(mmap), str(rig_path)], check=True, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
        size = bvh.stat().st_size
        print(f"clip: {args.minutes:g} min at {args.fps:g} fps ({args.convention}), {size / 1e6:.0f} MB of text")
        proc = subprocess.run([sys.executable, "-c", BASELINE, str(bvh)], capture_output=True, text=True,
                              check=True)
        base, n_words = float(proc.stdout.split()[0]), int(proc.stdout.split()[1])
        print(f"baseline: read + str.split of the file: {base:.2f} s ({n_words / 1e6:.1f} M words)")
        runs = []
        for k in range(args.repeat):
            out = Path(tmp) / f"long{k}.yaml"
            proc = subprocess.run([sys.executable, "-c", CHILD, "mocap", str(rig_path), str(bvh), "--map",
                                   str(mmap), "--out", str(out)], capture_output=True, text=True,
                                  cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
            if proc.returncode != 0:
                print(proc.stdout, proc.stderr, file=sys.stderr)
                return 1
            line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("CHILD"))
            seconds, rss_kb = float(line.split()[1]), int(line.split()[2])
            runs.append((seconds, rss_kb / 1024))
            print(f"run {k + 1}: {seconds:.2f} s, peak RSS {rss_kb / 1024:.0f} MB "
                  f"({seconds / base:.1f} x baseline), script {out.stat().st_size / 1e6:.1f} MB")
        times = [r[0] for r in runs]
        mems = [r[1] for r in runs]
        print(f"parse + retarget by angles + write: {min(times):.2f} .. {max(times):.2f} s, "
              f"peak RSS {min(mems):.0f} .. {max(mems):.0f} MB over {len(runs)} runs", flush=True)
        if args.run:
            env = {**os.environ, "PYTHONPATH": str(ROOT)}
            subprocess.run([sys.executable, "-c", LOAD, str(out), str(rig_path)], check=True, cwd=ROOT, env=env)
            played = []
            for k in range(args.repeat):
                proc = subprocess.run([sys.executable, "-c", CHILD, "run", str(out), "--rig", str(rig_path),
                                       "--fast", "--quiet", "--no-plot"], capture_output=True, text=True,
                                      cwd=ROOT, env=env)
                if proc.returncode != 0:
                    print(proc.stdout, proc.stderr, file=sys.stderr)
                    return 1
                line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("CHILD"))
                seconds, rss_kb = float(line.split()[1]), int(line.split()[2])
                played.append((seconds, rss_kb / 1024))
                print(f"puppet run --fast {k + 1}: {seconds:.2f} s, peak RSS {rss_kb / 1024:.0f} MB", flush=True)
            print(f"puppet run --fast of the script: {min(p[0] for p in played):.2f} .. "
                  f"{max(p[0] for p in played):.2f} s, peak RSS {min(p[1] for p in played):.0f} .. "
                  f"{max(p[1] for p in played):.0f} MB over {len(played)} runs")
    print("load:", os.getloadavg(), "(uptime)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
