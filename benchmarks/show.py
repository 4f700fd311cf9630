"""Remote rigs over Zenoh on loopback, against a local LiveRig in the same run.

* target-to-wire latency: from the client publishing a streamed target to the start of the daemon's goal
  write of the frame that carries it (both stamps on this host's wall clock; the daemon's state message
  says which target each frame used). Baseline: a local ``LiveRig.stream``, from the source returning the
  target to the start of the goal write.
* state jitter: how far the intervals between state messages (received by a client) stray from the frame
  period, daemon idle at 100 Hz; baseline: the intervals between a local stream's frames.
* start skew: ``puppet show`` across three daemons: each daemon's first frame vs the scheduled instant, and
  the spread (latest - earliest) per show.

Daemons are ``puppet serve`` processes (instant simulator timing), as in a real show. Usage:
    python benchmarks/show.py [--repeats 3] [--seconds 3] [--shows 3]
"""
from __future__ import annotations

import argparse
import math
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import puppet
from puppet.remote import wire

REPO = Path(__file__).resolve().parents[1]
RIG = REPO / "configs" / "rigs" / "animatronic_head.yaml"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def serve(name: str, tmp: Path) -> tuple[subprocess.Popen, str]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    out = tmp / f"{name}.out"
    with open(out, "w") as fh:
        p = subprocess.Popen([sys.executable, "-m", "puppet", "serve", str(RIG), "--name", name, "--listen", ep,
                              "--rate", "100"],
                             stdout=fh, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    deadline = time.monotonic() + 60
    while "serving rig" not in out.read_text():
        if p.poll() is not None or time.monotonic() > deadline:
            raise SystemExit(f"puppet serve failed: {out.read_text()}")
        time.sleep(0.05)
    return p, ep


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else math.nan


def source(seconds: float):
    return lambda t: None if t > seconds else {"neck.pan": 0.4 * math.sin(2 * t), "jaw": 0.1 + 0.1 * math.sin(5 * t)}


def local_run(rig, seconds: float) -> tuple[list[float], list[float]]:
    """(latencies [s], frame intervals [s]) of a local stream at 100 Hz."""
    lat, walls = [], []
    returned = [0.0]
    src = source(seconds)

    def s(t: float):
        q = src(t)
        returned[0] = time.time()
        return q
    with puppet.connect(rig) as live:
        def on_frame(report, _pos):
            w = time.time() - (live.now() - report.t)
            lat.append(w - returned[0])
            walls.append(w)
        live.stream(s, 100.0, on_frame=on_frame)
    return lat, [b - a for a, b in zip(walls, walls[1:])]


def remote_run(rig, name: str, ep: str, seconds: float) -> tuple[list[float], list[float]]:
    """(latencies [s], state intervals [s] while idle) against a daemon."""
    session = wire.open_session((), [ep])
    lat: list[float] = []
    recv: list[float] = []
    mode = {"idle": False}

    def on_state(sample):
        msg = wire.decode(sample.payload.to_bytes())
        now = time.time()
        if msg.get("target_sent") is not None and msg.get("report") is not None:
            lat.append(msg["frame_wall"] - msg["target_sent"])
        if mode["idle"] and msg.get("mode") == "idle":
            recv.append(now)
    sub = session.declare_subscriber(wire.key(name, "state"), on_state)
    try:
        live = puppet.connect(rig, f"zenoh:{name}@{ep}")
        with live:
            live.stream(source(seconds), 100.0)
            mode["idle"] = True
            time.sleep(seconds)
            mode["idle"] = False
    finally:
        sub.undeclare()
        session.close()
    return lat, [b - a for a, b in zip(recv, recv[1:])]


def show_skews(eps: dict[str, str], tmp: Path, shows: int) -> list[tuple[list[float], float]]:
    from puppet.remote.show import load_show
    from puppet.remote.show import run_show
    p = tmp / "bench-show.yaml"
    p.write_text("name: bench\nrigs:\n" + "".join(f"  {n}: {{script: {REPO / 'configs/scripts/nod.yaml'}}}\n"
                                                   for n in eps))
    out = []
    for _ in range(shows):
        lines: list[str] = []
        status = run_show(load_show(p), list(eps.values()), lambda line, _err, keep=lines: keep.append(line))
        text = "\n".join(lines)
        skews = [float(x) for x in re.findall(r"start skew ([-+\d.]+) ms", text)]
        if status != 0 or len(skews) != len(eps):
            print(f"       a show FAILED (reported, not counted): {text.strip().splitlines()[-3:]}")
            continue
        out.append((skews, max(skews) - min(skews)))
    return out


def jitter(intervals: list[float], period: float) -> tuple[float, float]:
    dev = [abs(x - period) * 1e3 for x in intervals]
    return statistics.median(dev) if dev else math.nan, pct(dev, 0.99)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--shows", type=int, default=3, help="shows per repeat (start skew)")
    args = ap.parse_args()
    rig = puppet.load_rig(RIG)
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} (1/5/15 min)")
    with tempfile.TemporaryDirectory() as t:
        tmp = Path(t)
        procs = {n: serve(n, tmp) for n in ("b1", "b2", "b3")}
        eps = {n: ep for n, (_, ep) in procs.items()}
        try:
            for r in range(args.repeats):
                ll, li = local_run(rig, args.seconds)
                rl, ri = remote_run(rig, "b1", eps["b1"], args.seconds)
                sk = show_skews(eps, tmp, args.shows)
                print(f"run {r + 1}: latency median/p99 [ms] local {statistics.median(ll) * 1e3:.3f}/"
                      f"{pct(ll, 0.99) * 1e3:.3f}, remote {statistics.median(rl) * 1e3:.3f}/{pct(rl, 0.99) * 1e3:.3f} "
                      f"({len(rl)} targets)")
                (jl, jl99), (jr, jr99) = jitter(li, 0.01), jitter(ri, 0.01)
                print(f"       state/frame jitter |interval - 10 ms| median/p99 [ms]: local frames {jl:.3f}/{jl99:.3f},"
                      f" remote state {jr:.3f}/{jr99:.3f} ({len(ri)} intervals)")
                print("       start skew [ms] per show (b1, b2, b3 -> spread): " + "; ".join(
                    f"{', '.join(f'{s:+.2f}' for s in skews)} -> {spread:.2f}" for skews, spread in sk))
        finally:
            for p, _ in procs.values():
                p.send_signal(signal.SIGTERM)
            for p, _ in procs.values():
                p.wait(timeout=30)
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} (1/5/15 min)")


if __name__ == "__main__":
    main()
