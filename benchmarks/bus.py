"""Bus throughput: frames/s of (Sync Write goals + Sync Read positions) against the wire-time bound.

16 and 32 XL430-W250 servos at 1 Mbps and 4 Mbps on firmware_sim's realistic timing, on two transports:
``inproc`` (the simulator in this process, ``sim://`` URL; CPU figures then include the simulator's own work)
and ``pty`` (a separate ``python -m firmware_sim`` process on a pty: CPU figures are the host side only, but
every transaction pays two process wake-ups). Per case:
* wire bound: the frame's bytes (Sync Write + Sync Read instruction + status packets) x 10 bits / baud;
* puppet bus loop (``Bus.sync_write`` + ``Bus.sync_read``), with a normal Sync Read and with Fast Sync Read;
* puppet runtime ``LiveRig.stream`` at the bus's rate limit (through the safety layer, Fast Sync Read);
* a bare dynamixel_sdk loop (``GroupSyncWrite.txPacket`` + ``GroupSyncRead.txRxPacket``) on the same
  simulator in the same run.
Ratios are fps / wire-bound fps; CPU is this process's CPU time per frame; each figure is the best of 3 runs.

Run: ``python benchmarks/bus.py [--frames N] [--quick]``
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import dynamixel_sdk as dxl  # noqa: E402

from puppet.bus import open_bus  # noqa: E402
from puppet.bus.wire import frame_wire_time  # noqa: E402
from puppet.servos import get_model  # noqa: E402

MODEL = "XL430-W250"


def start_sim(n: int, baud: int) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--servo", f"{MODEL}:1-{n}", "--baud",
                             str(baud), "--timing", "realistic"], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    line = proc.stdout.readline()
    if not line.startswith("port: "):
        proc.kill()
        raise SystemExit(f"simulator did not start: {line!r}")
    path = line.split(":", 1)[1].strip()
    m = get_model(MODEL)
    with open_bus("dynamixel", 2, path, baud, {i: m for i in range(1, n + 1)}) as bus:
        for i in range(1, n + 1):          # what puppet.connect does at start-up (factory 500 us)
            bus.write(i, "return_delay_time", 0)
    return proc, path


REPEAT = 3


def timed(fn, frames: int) -> tuple[float, float]:
    """(fps, CPU ms per frame) of ``frames`` calls of ``fn`` after a short warm-up: the best of ``REPEAT``
    runs (the machine is shared; the best run is the one least disturbed)."""
    for _ in range(5):
        fn()
    best = (0.0, math.inf)
    for _ in range(REPEAT):
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(frames):
            fn()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if frames / wall > best[0]:
            best = (frames / wall, 1000.0 * cpu / frames)
    return best


def bench_puppet(path: str, n: int, baud: int, frames: int, fast: bool) -> tuple[float, float, int]:
    m = get_model(MODEL)
    ids = list(range(1, n + 1))
    with open_bus("dynamixel", 2, path, baud, {i: m for i in ids}, timeout=0.02) as bus:
        goals = {i: 2048 for i in ids}
        misses = {"n": 0}

        def frame():
            bus.sync_write("goal_position", goals)
            r = bus.sync_read("present_position", ids, fast=fast)
            misses["n"] += len(r.missing)
        fps, cpu = timed(frame, frames)
    return fps, cpu, misses["n"]


def bench_sdk(path: str, n: int, baud: int, frames: int, sim=None) -> tuple[float, float, int]:
    port = dxl.PortHandler(path)
    if sim is not None:
        import firmware_sim
        firmware_sim.attach_sdk_port(port, sim, baud=baud)
    else:
        port.openPort()
        port.setBaudRate(baud)
    ph = dxl.PacketHandler(2.0)
    sw = dxl.GroupSyncWrite(port, ph, 116, 4)
    sr = dxl.GroupSyncRead(port, ph, 132, 4)
    for i in range(1, n + 1):
        sw.addParam(i, [0x00, 0x08, 0, 0])
        sr.addParam(i)
    fails = {"n": 0}

    def frame():
        sw.txPacket()
        if sr.txRxPacket() != dxl.COMM_SUCCESS:
            fails["n"] += 1
    try:
        fps, cpu = timed(frame, frames)
    finally:
        port.closePort()
    return fps, cpu, fails["n"]


def rig_text(paths: list[str], n: int, baud: int) -> str:
    """A chain rig with ``n`` servos on each bus (one bus per port)."""
    lines = [f"name: bench{n}", "buses:"]
    lines += [f"  b{k}: {{driver: dynamixel, protocol: 2, baud: {baud}, port: {p}}}" for k, p in enumerate(paths)]
    lines += ["joints:", "  base: {type: fixed}"]
    for k in range(len(paths)):
        parent = "base"
        for i in range(1, n + 1):
            name = f"b{k}j{i}"
            lines += [f"  {name}:", f"    parent: {parent}", "    type: revolute", "    axis: [0, 0, 1]",
                      "    limits: [-90, 90]", f"    servo: {{bus: b{k}, id: {i}, model: {MODEL}, zero: 2048}}"]
            parent = name
    lines += ["safety:", "  max_velocity: 360", "  max_acceleration: 5000", "  startup_duration: 0.0",
              "  watchdog_ms: 0"]
    return "\n".join(lines) + "\n"


def bench_stream(path: str | list[str], n: int, baud: int, seconds: float) -> tuple[float, float, int, float]:
    """LiveRig.stream at the buses' rate limit; returns (fps, CPU ms/frame, deadline misses, rate limit)."""
    import puppet
    paths = [path] if isinstance(path, str) else list(path)
    with tempfile.TemporaryDirectory() as d:
        rig_path = Path(d) / "bench.yaml"
        rig_path.write_text(rig_text(paths, n, baud))
        rig = puppet.load_rig(rig_path)
        dofs = list(rig.servos)
        with puppet.connect(rig) as live:
            live.stream(lambda t: None if t > 0.1 else {}, rate=1e9)   # warm-up
            best = None
            for _ in range(REPEAT):
                c0 = time.process_time()
                stats = live.stream(lambda t: None if t >= seconds else
                                    {d: 0.3 * math.sin(2 * t + i) for i, d in enumerate(dofs)}, rate=1e9)
                cpu = 1000.0 * (time.process_time() - c0) / max(stats.frames, 1)
                if best is None or stats.rate > best[0]:
                    best = (stats.rate, cpu, stats.deadline_misses, stats.rate_limit)
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300, help="frames per measurement (default 300)")
    ap.add_argument("--quick", action="store_true", help="16 servos at 1 Mbps only, 100 frames")
    args = ap.parse_args()
    cases = [(16, 1_000_000)] if args.quick else [(16, 1_000_000), (32, 1_000_000), (16, 4_000_000),
                                                    (32, 4_000_000)]
    frames = 100 if args.quick else args.frames
    print(f"{MODEL} on firmware_sim (realistic timing, Return Delay Time 0); "
          f"{frames} frames per row; {os.cpu_count()} CPUs")
    header = (f"{'servos':>6} {'baud':>8} {'via':<6} {'loop':<26} {'bound ms':>8} {'bound fps':>9} {'fps':>7} "
              f"{'ratio':>6} {'CPU ms/frame':>12} {'errors':>6}")
    print(header)
    print("-" * len(header))
    for n, baud in cases:
        for transport in ("inproc", "pty"):
            run_case(n, baud, transport, frames)
    print("ratio = fps / (1 / bound); errors = missing servos (puppet), failed frames (SDK), deadline misses "
          "(stream)")
    if not args.quick:
        parallel_buses(frames)
    return 0


def parallel_buses(frames: int) -> None:
    """Two buses of 16 servos (two simulator processes on ptys) streamed together vs one bus."""
    print()
    print("parallel buses: LiveRig.stream, 16 servos per bus, 1 Mbps, pty, one simulator process per bus")
    procs = [start_sim(16, 1_000_000) for _ in range(2)]
    try:
        seconds = frames * frame_wire_time(2, 1_000_000, 16, 4, 4, sync_read=True, fast=True)
        one = bench_stream(procs[0][1], 16, 1_000_000, seconds)[0]
        two = bench_stream([p for _, p in procs], 16, 1_000_000, seconds)[0]
        print(f"  1 bus : {one:7.1f} fps")
        print(f"  2 buses: {two:7.1f} fps   ({two / one:.2f} of one bus; one after the other would be 0.50)")
    finally:
        for proc, _ in procs:
            proc.terminate()
            proc.wait(timeout=10)


def run_case(n: int, baud: int, transport: str, frames: int) -> None:
    sim = proc = None
    if transport == "pty":
        proc, path = start_sim(n, baud)
    else:
        import firmware_sim
        sim = firmware_sim.SimBus([(MODEL, i) for i in range(1, n + 1)], baud=baud, timing="realistic")
        for i in range(1, n + 1):
            sim.servo(i).write("return_delay_time", 0)
        path = sim.url
    if True:
        try:
            normal = frame_wire_time(2, baud, n, 4, 4, sync_read=True, fast=False)
            fast = frame_wire_time(2, baud, n, 4, 4, sync_read=True, fast=True)
            rows = [
                ("dynamixel_sdk bare (sync)", normal, *bench_sdk(path, n, baud, frames, sim)),
                ("puppet bus (sync read)", normal, *bench_puppet(path, n, baud, frames, fast=False)),
                ("puppet bus (fast sync)", fast, *bench_puppet(path, n, baud, frames, fast=True)),
            ]
            fps, cpu, misses, _ = bench_stream(path, n, baud, seconds=frames * fast * 1.0)
            rows.append(("puppet stream (fast sync)", fast, fps, cpu, misses))
            for name, bound, fps, cpu, err in rows:
                print(f"{n:>6} {baud:>8} {transport:<6} {name:<26} {1000 * bound:>8.2f} {1 / bound:>9.1f} "
                      f"{fps:>7.1f} {fps * bound:>6.3f} {cpu:>12.3f} {err:>6}", flush=True)
        finally:
            if proc is not None:
                proc.terminate()
                proc.wait(timeout=10)
            if sim is not None:
                sim.close()


if __name__ == "__main__":
    sys.exit(main())
