"""Studio frame cost on a remote rig: the control loop's own work per frame on ``zenoh:NAME``, reading the
rig's state by query (before) or from the daemon's published state (after).

A ``puppet serve`` process (its own simulator, instant timing, loopback TCP) serves the rig; this process
runs the studio's ``ControlLoop`` on ``zenoh:NAME`` at ``--rate`` for ``--seconds``, holding its targets,
once per mode, modes interleaved, ``--repeats`` times:

* ``query`` (the baseline, what the studio did before): ``LocalReadings`` — e-stop, ramp and alarms read
  through ``RemoteLiveRig.safety`` / ``.faults`` (one Zenoh query each), status by a ``status`` query;
* ``published`` (now): ``PublishedReadings`` — the same readings from the newest state message, no query.

Per frame it times the loop's frame path (``ControlLoop._source`` + ``_frame_done``, ``time.perf_counter``
in the loop's thread) and counts the queries sent. Printed per run: median / p95 frame path [ms], queries
per frame, frame rate; then the range over repeats, the ratio published / query of the medians measured in
the same repeat, and ``uptime``'s load.

Run: ``python benchmarks/studio_remote.py [--rig configs/rigs/marionette.yaml] [--seconds 5] [--repeats 3]``
"""
from __future__ import annotations

import argparse
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import puppet  # noqa: E402
from puppet.studio.control import ControlLoop  # noqa: E402
from puppet.studio.readings import LocalReadings, PublishedReadings  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip().split("load average:")[-1]


def serve(rig_file: str, name: str, endpoint: str, out: Path) -> subprocess.Popen[bytes]:
    """Start ``puppet serve`` and wait for its serving line."""
    with open(out, "w") as fh:                 # the child keeps its own copy of the descriptor
        proc = subprocess.Popen([sys.executable, "-m", "puppet", "serve", rig_file, "--name", name, "--listen",
                                 endpoint], stdout=fh, stderr=subprocess.STDOUT, cwd=ROOT,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})
    end = time.monotonic() + 120
    while "serving rig" not in out.read_text():
        if proc.poll() is not None or time.monotonic() > end:
            raise SystemExit(f"puppet serve did not start: {out.read_text()}")
        time.sleep(0.05)
    return proc


def run(live: Any, rig: Any, mode: str, seconds: float, rate: float, tmp: str) -> dict[str, float]:
    """One run of the control loop in ``mode``; returns median/p95 frame path [ms], queries/frame, rate."""
    readings = LocalReadings(live, rig) if mode == "query" else PublishedReadings(live)
    loop = ControlLoop(live, rig, rate=rate, record_dir=tmp, readings=readings)
    spent: list[float] = []
    src, done = loop._source, loop._frame_done
    pending = [0.0]

    def timed_source(t: float) -> Any:
        t0 = time.perf_counter()
        try:
            return src(t)
        finally:
            pending[0] = time.perf_counter() - t0

    def timed_done(report: Any, positions: dict[str, float]) -> None:
        t0 = time.perf_counter()
        done(report, positions)
        spent.append(pending[0] + time.perf_counter() - t0)
    loop._source, loop._frame_done = timed_source, timed_done  # type: ignore[method-assign]
    sent: list[str] = []
    send = live.remote.send

    def counting(op: str, *a: Any, **kw: Any) -> Any:
        sent.append(op)
        return send(op, *a, **kw)
    loop.start()
    end = time.monotonic() + 30
    while loop.snapshot().state != "streaming" or loop.snapshot().frames < 10:
        if time.monotonic() > end:
            raise SystemExit(f"the studio did not stream: {loop.snapshot()}")
        time.sleep(0.02)
    spent.clear()
    live.remote.send = counting
    f0, t0 = loop.snapshot().frames, time.monotonic()
    time.sleep(seconds)
    frames, dt = loop.snapshot().frames - f0, time.monotonic() - t0
    live.remote.send = send
    loop.stop_loop()
    ms = sorted(x * 1e3 for x in spent)
    return {"median": statistics.median(ms), "p95": ms[int(0.95 * (len(ms) - 1))],
            "queries": len([op for op in sent if op not in ("stream", "stream_end")]) / max(frames, 1),
            "rate": frames / dt}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rig", default=str(ROOT / "configs" / "rigs" / "marionette.yaml"))
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rate", type=float, default=50.0)
    args = ap.parse_args()
    rig = puppet.load_rig(args.rig)
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    loads = [_load()]
    with tempfile.TemporaryDirectory() as tmp:
        proc = serve(args.rig, "bench", endpoint, Path(tmp) / "serve.out")
        try:
            live = puppet.connect(rig, f"zenoh:bench@{endpoint}")
            results: dict[str, list[dict[str, float]]] = {"query": [], "published": []}
            try:
                for k in range(args.repeats):
                    for mode in ("query", "published"):
                        r = run(live, rig, mode, args.seconds, args.rate, tmp)
                        results[mode].append(r)
                        print(f"repeat {k + 1} {mode:9s}: frame path median {r['median']:.3f} ms, p95 "
                              f"{r['p95']:.3f} ms, {r['queries']:.2f} queries/frame, {r['rate']:.1f} Hz", flush=True)
                    loads.append(_load())
            finally:
                live.close()
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=60)
    print(f"\n{rig.name} ({len(rig.servos)} servos), {args.rate:g} Hz, {args.seconds:g} s x {args.repeats}:")
    for mode, rs in results.items():
        med, p95 = [r["median"] for r in rs], [r["p95"] for r in rs]
        q = [r["queries"] for r in rs]
        print(f"  {mode:9s}: median {min(med):.3f}-{max(med):.3f} ms, p95 {min(p95):.3f}-{max(p95):.3f} ms, "
              f"{min(q):.2f}-{max(q):.2f} queries/frame")
    ratios = [p["median"] / q["median"] for p, q in zip(results["published"], results["query"])]
    print(f"  published / query (medians, same repeat): {min(ratios):.3f}-{max(ratios):.3f}")
    print(f"  load (uptime, 1/5/15 min): {' | '.join(loads)}")


if __name__ == "__main__":
    main()
