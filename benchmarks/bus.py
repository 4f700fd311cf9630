"""Bus frame loops side by side: puppet, the bare vendor SDK and rustypot, against the wire-time bound.

A frame is one Sync Write of goal positions plus one (Fast) Sync Read of present positions. Per case (servo
model, servo count, baud, transport) and in the same run:
* ``wire bound``: the frame's bytes (instruction and status packets) x 10 bits / baud;
* ``puppet bus``: ``Bus.sync_write`` + ``Bus.sync_read`` in ``Bus.batched`` on puppet's lean frame path
  (``puppet/bus/frame.py``: both packets in one write), with Fast Sync Read where the model has it and with a
  normal Sync Read;
* ``puppet bus, SDK path``: the same calls with ``bus.frame_wire = False`` (packets through the vendor SDK:
  what puppet did before the lean path);
* ``puppet stream``: ``LiveRig.stream`` at the runtime's rate limit (safety layer, presence, torque guard —
  on Feetech one more Sync Read of Torque Enable per frame; its bound is the runtime's ``rate_limit``);
* ``SDK bare``: dynamixel_sdk / scservo_sdk ``GroupSyncWrite.txPacket`` + ``GroupSyncRead.txRxPacket``;
* ``rustypot``: ``sync_write_raw_data`` + ``sync_read_raw_data`` of rustypot (Rust, the ``bench`` extra;
  normal Sync Read; pty only: it opens device paths).
Transports: ``pty`` (``python -m firmware_sim`` in its own process, realistic timing; CPU is this process
only) and ``inproc`` (``sim://``, the simulator in this process: CPU includes the simulator's work).
Return Delay Time 0 on every servo. Each loop runs ``--repeats`` times (default 3), the repeats interleaved
(loop A, B, C, A, B, C, ...) so a change of machine load hits every loop alike: ratio = fps / bound fps and
CPU ms per frame are printed as min–max over the repeats.

Run: ``python benchmarks/bus.py [--quick] [--frames N] [--repeats N]`` (``--quick``: 16 servos at 1 Mbps,
pty, both models). Prints ``uptime`` before and after.
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import dynamixel_sdk as dxl  # noqa: E402
import scservo_sdk as scs  # noqa: E402

from puppet.bus import open_bus  # noqa: E402
from puppet.bus.wire import frame_wire_time  # noqa: E402
from puppet.servos import get_model  # noqa: E402

rustypot: Any
try:
    import rustypot
except ImportError:                 # the bench extra is not installed: rows say so
    rustypot = None

#: model -> (driver, protocol, goal address, position address, register size, rustypot controller name)
MODELS: dict[str, tuple[str, int | str, int, int, int, str]] = {
    "XL430-W250": ("dynamixel", 2, 116, 132, 4, "Xl430PyController"),
    "STS3215": ("feetech", "sts", 42, 56, 2, "Sts3215PyController")}
TIMEOUT = 0.02


def start_sim(model: str, n: int, baud: int) -> tuple[subprocess.Popen, str]:
    """``python -m firmware_sim`` serving ``n`` servos on a pty; Return Delay Time set to 0."""
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--servo", f"{model}:1-{n}", "--baud",
                             str(baud), "--timing", "realistic"], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line.startswith("port: "):
        proc.kill()
        raise SystemExit(f"simulator did not start: {line!r}")
    path = line.split(":", 1)[1].strip()
    set_rdt0(model, path, n, baud)
    return proc, path


def set_rdt0(model: str, url: str, n: int, baud: int) -> None:
    driver, protocol = MODELS[model][:2]
    m = get_model(model)
    with open_bus(driver, protocol, url, baud, {i: m for i in range(1, n + 1)}) as bus:
        for i in range(1, n + 1):          # what puppet.connect does at start-up
            if bus.read(i, "return_delay_time"):
                if bus.has_register(i, "lock"):
                    bus.write(i, "lock", 0)
                bus.write(i, "return_delay_time", 0)
                if bus.has_register(i, "lock"):
                    bus.write(i, "lock", 1)


def timed(frame: Callable[[], None], frames: int, repeats: int) -> list[tuple[float, float]]:
    """(fps, CPU ms per frame) of ``frames`` calls of ``frame``, ``repeats`` times, after a warm-up."""
    for _ in range(10):
        frame()
    out = []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(frames):
            frame()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        out.append((frames / wall, 1000.0 * cpu / frames))
    return out


def loop_puppet(model: str, url: str, n: int, baud: int, frames: int, repeats: int, fast: bool,
                lean: bool = True) -> tuple[list[tuple[float, float]], int]:
    driver, protocol = MODELS[model][:2]
    m = get_model(model)
    ids = list(range(1, n + 1))
    with open_bus(driver, protocol, url, baud, {i: m for i in ids}, timeout=TIMEOUT) as bus:
        bus.frame_wire = lean  # type: ignore[attr-defined]
        goals = {i: 2048 for i in ids}
        misses = [0]

        def frame() -> None:
            with bus.batched():           # the goals leave in one write with the read (lean path only)
                bus.sync_write("goal_position", goals)
                misses[0] += len(bus.sync_read("present_position", ids, fast=fast).missing)
        return timed(frame, frames, repeats), misses[0]


def loop_sdk(model: str, url: str, n: int, baud: int, frames: int, repeats: int,
             sim=None) -> tuple[list[tuple[float, float]], int]:
    driver, _, goal, present, size, _ = MODELS[model]
    sdk = dxl if driver == "dynamixel" else scs
    port = sdk.PortHandler(url)
    if sim is not None:
        import firmware_sim
        firmware_sim.attach_sdk_port(port, sim, baud=baud)
    else:
        port.openPort()
        port.setBaudRate(baud)
    ph = dxl.PacketHandler(2.0) if driver == "dynamixel" else scs.PacketHandler(0)
    sw = sdk.GroupSyncWrite(port, ph, goal, size)
    sr = sdk.GroupSyncRead(port, ph, present, size)
    for i in range(1, n + 1):
        sw.addParam(i, [0x00, 0x08, 0, 0][:size])
        sr.addParam(i)
    fails = [0]
    ok = sdk.COMM_SUCCESS

    def frame() -> None:
        sw.txPacket()
        if sr.txRxPacket() != ok:
            fails[0] += 1
    try:
        return timed(frame, frames, repeats), fails[0]
    finally:
        port.closePort()


def loop_rustypot(model: str, url: str, n: int, baud: int, frames: int,
                  repeats: int) -> tuple[list[tuple[float, float]], int]:
    _, _, goal, present, size, ctrl = MODELS[model]
    c = getattr(rustypot, ctrl)(url, baud, TIMEOUT)
    ids = list(range(1, n + 1))
    data = [[0x00, 0x08, 0, 0][:size]] * n
    fails = [0]

    def frame() -> None:
        c.sync_write_raw_data(ids, goal, data)
        try:
            c.sync_read_raw_data(ids, present, size)
        except Exception:  # noqa: BLE001 - rustypot raises on a timeout or a bad reply: count it
            fails[0] += 1
    try:
        return timed(frame, frames, repeats), fails[0]
    finally:
        if hasattr(c, "close"):
            c.close()


def rig_text(model: str, paths: list[str], n: int, baud: int) -> str:
    """A chain rig with ``n`` servos of ``model`` on each bus (one bus per port)."""
    driver, protocol = MODELS[model][:2]
    lines = [f"name: bench{n}", "buses:"]
    lines += [f"  b{k}: {{driver: {driver}, protocol: {protocol}, baud: {baud}, port: {p}}}"
              for k, p in enumerate(paths)]
    lines += ["joints:", "  base: {type: fixed}"]
    for k in range(len(paths)):
        parent = "base"
        for i in range(1, n + 1):
            name = f"b{k}j{i}"
            lines += [f"  {name}:", f"    parent: {parent}", "    type: revolute", "    axis: [0, 0, 1]",
                      "    limits: [-90, 90]", f"    servo: {{bus: b{k}, id: {i}, model: {model}, zero: 2048}}"]
            parent = name
    lines += ["safety:", "  max_velocity: 360", "  max_acceleration: 5000", "  startup_duration: 0.0",
              "  watchdog_ms: 0"]
    return "\n".join(lines) + "\n"


def loop_stream(model: str, path: str | list[str], n: int, baud: int, frames: int,
                repeats: int) -> tuple[list[tuple[float, float]], int, float]:
    """LiveRig.stream at the buses' rate limit: ([(fps, CPU ms/frame)], deadline misses, rate limit)."""
    import puppet
    paths = [path] if isinstance(path, str) else list(path)
    with tempfile.TemporaryDirectory() as d:
        rig_path = Path(d) / "bench.yaml"
        rig_path.write_text(rig_text(model, paths, n, baud))
        rig = puppet.load_rig(rig_path)
        dofs = list(rig.servos)
        with puppet.connect(rig, port="rig") as live:
            limit = live.rate_limit()
            seconds = frames / limit
            live.stream(lambda t: None if t > 0.05 else {}, rate=1e9)   # warm-up
            out, misses = [], 0
            for _ in range(repeats):
                c0 = time.process_time()
                stats = live.stream(lambda t: None if t >= seconds else
                                    {d: 0.3 * math.sin(2 * t + i) for i, d in enumerate(dofs)}, rate=1e9)
                out.append((stats.rate, 1000.0 * (time.process_time() - c0) / max(stats.frames, 1)))
                misses += sum(stats.servo_errors.values())
    return out, misses, limit


def span(values: list[float], fmt: str) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}}–{hi:{fmt}}" if f"{lo:{fmt}}" != f"{hi:{fmt}}" else f"{lo:{fmt}}"


def run_case(model: str, n: int, baud: int, transport: str, frames: int, repeats: int) -> None:
    driver, protocol, _, _, size, _ = MODELS[model]
    sim = proc = None
    if transport == "pty":
        proc, url = start_sim(model, n, baud)
    else:
        import firmware_sim
        sim = firmware_sim.SimBus([(model, i) for i in range(1, n + 1)], baud=baud, timing="realistic")
        url = sim.url
        set_rdt0(model, url, n, baud)
    has_fast = get_model(model).fast_sync_read
    normal = frame_wire_time(protocol, baud, n, size, size, sync_read=True, fast=False)
    fast = frame_wire_time(protocol, baud, n, size, size, sync_read=True, fast=True) if has_fast else normal
    loops: list[tuple[str, float, Callable[[], tuple[list[tuple[float, float]], int]]]] = [
        ("puppet bus (fast sync)" if has_fast else "puppet bus (sync read)", fast,
         lambda: loop_puppet(model, url, n, baud, frames, 1, fast=True))]
    if has_fast:
        loops.append(("puppet bus (sync read)", normal, lambda: loop_puppet(model, url, n, baud, frames, 1,
                                                                             fast=False)))
    loops.append(("puppet bus, SDK path", fast, lambda: loop_puppet(model, url, n, baud, frames, 1, fast=True,
                                                                     lean=False)))
    limit = [0.0]

    def stream() -> tuple[list[tuple[float, float]], int]:
        res, misses, limit[0] = loop_stream(model, url, n, baud, frames, 1)
        return res, misses
    loops.append(("puppet stream", math.nan, stream))
    loops.append(("SDK bare (sync read)", normal, lambda: loop_sdk(model, url, n, baud, frames, 1, sim)))
    if transport == "pty" and rustypot is not None:
        loops.append(("rustypot (sync read)", normal, lambda: loop_rustypot(model, url, n, baud, frames, 1)))
    elif transport == "pty":
        print(f"{'':>47} rustypot: not installed (pip install -e '.[bench]')")
    results: dict[str, tuple[list[tuple[float, float]], int]] = {name: ([], 0) for name, _, _ in loops}
    try:
        for _ in range(repeats):            # repeats interleaved: a load change hits every loop alike
            for name, _, fn in loops:
                res, err = fn()
                results[name] = (results[name][0] + res, results[name][1] + err)
        rows = [(name, 1.0 / limit[0] if name == "puppet stream" else bound, *results[name])
                for name, bound, _ in loops]
        for name, bound, res, err in rows:
            ratios = [fps * bound for fps, _ in res]
            print(f"{model:<11} {n:>3} {baud // 1000:>5}k {transport:<6} {name:<24} {1000 * bound:>6.2f} "
                  f"{span([fps for fps, _ in res], '.0f'):>9} {span(ratios, '.3f'):>11} "
                  f"{span([c for _, c in res], '.3f'):>11} {err:>4}", flush=True)
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(timeout=10)
        if sim is not None:
            sim.close()


def parallel_buses(frames: int, repeats: int) -> None:
    """Two buses of 16 servos (two simulator processes on ptys) streamed together vs one bus."""
    print()
    print("parallel buses: LiveRig.stream, 16 XL430 per bus, 1 Mbps, pty, one simulator process per bus")
    procs = [start_sim("XL430-W250", 16, 1_000_000) for _ in range(2)]
    try:
        one = loop_stream("XL430-W250", procs[0][1], 16, 1_000_000, frames, repeats)[0]
        two = loop_stream("XL430-W250", [p for _, p in procs], 16, 1_000_000, frames, repeats)[0]
        print(f"  1 bus : {span([f for f, _ in one], '.0f')} fps")
        print(f"  2 buses: {span([f for f, _ in two], '.0f')} fps (one after the other would be half of one bus)")
    finally:
        for proc, _ in procs:
            proc.terminate()
            proc.wait(timeout=10)


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "uptime unavailable"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300, help="frames per measurement (default 300)")
    ap.add_argument("--repeats", type=int, default=3, help="measurements per loop (default 3)")
    ap.add_argument("--quick", action="store_true", help="16 servos at 1 Mbps over a pty, 150 frames")
    args = ap.parse_args()
    if args.quick:
        cases = [(m, 16, 1_000_000, "pty") for m in MODELS]
    else:
        cases = [(m, n, b, t) for m in MODELS for b in (1_000_000, 4_000_000) for n in (16, 32)
                 for t in ("pty", "inproc") if not (m == "STS3215" and b > 1_000_000)]   # STS3215: 1 Mbps max
    frames = 150 if args.quick and args.frames == 300 else args.frames
    print(f"load before: {uptime()}")
    print(f"firmware_sim, realistic timing, Return Delay Time 0; {frames} frames x {args.repeats} repeats per loop; "
          f"{os.cpu_count()} CPUs; ranges are min–max over the repeats")
    header = (f"{'model':<11} {'n':>3} {'baud':>6} {'via':<6} {'loop':<24} {'bound':>6} {'fps':>9} "
              f"{'ratio':>11} {'CPU ms/fr':>11} {'err':>4}")
    print(header)
    print("-" * len(header))
    for model, n, baud, transport in cases:
        run_case(model, n, baud, transport, frames, args.repeats)
    print("bound = wire time of the loop's frame [ms]; ratio = fps x bound; err = missing servos (puppet), failed "
          "frames (SDK, rustypot), servo errors (stream)")
    if not args.quick:
        parallel_buses(frames, args.repeats)
    print(f"load after: {uptime()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
