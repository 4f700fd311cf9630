"""Benchmark: the simulator under a client streaming Sync Write + Sync Read.

The simulator runs as its own process (``python -m firmware_sim``, pty, realistic timing); this process is
the client (dynamixel_sdk over the pty): torque on, Return Delay Time 0 (``--rdt``), a moving Sync Write of
Goal Position and a Sync Read of Present Position per frame. For each row (servos x baud) it reports

* cycle time and its ratio to the wire-time baseline of the same cycle (bytes x 10 bits / baud plus
  the Return Delay Times): ~1.0x and no failed reads means the simulator keeps real time;
* the simulator process's CPU per frame (utime + stime over the streaming window / frames) [ms] and in
  percent of one core.

``--baseline REV`` runs every row a second time on the firmware_sim of git revision REV (exported to a
temporary directory) in the same run, interleaved, for a before/after ratio; ``--repeats`` gives min-max.

    python benchmarks/sim.py [--seconds 5] [--servos 1,8,32] [--bauds 1000000,4000000] [--model XL430-W250]
                             [--repeats 3] [--baseline REV] [--engine [--gap MS] | --idle-port]

``--engine``: the simulator alone (in-process, virtual clock, no pty, no client spinning beside it; ``--gap MS``
idles between frames, as a server does while the wire time passes);
``--idle-port``: Fast Sync Reads/s in-process with and without a second ``sim://`` port nobody reads.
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

import dynamixel_sdk as dx

CLK = os.sysconf("SC_CLK_TCK")
ROOT = Path(__file__).resolve().parents[1]


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK


def export_revision(rev: str, into: str) -> str:
    """``firmware_sim`` of git revision ``rev`` exported below ``into``; returns that directory."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "firmware_sim"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", into], input=archive, check=True)
    return into


def wire_time_per_cycle(n: int, baud: int, rdt_s: float, read: str = "sync") -> float:
    """Seconds one Sync Write (4-byte goal) + (Fast) Sync Read (4-byte position) cycle needs on the line."""
    sync_write = 14 + 5 * n            # header..LEN(7) + INST + ADDR(2) + LEN(2) + [ID + 4]*n + CRC(2)
    sync_read = 14 + n                 # ... + IDs + CRC
    if read == "fast":                 # one status: header..INST(8) + [ERR ID DATA(4) CRC(2)]*n, one RDT
        return (sync_write + sync_read + 8 + 8 * n) * 10 / baud + rdt_s
    replies = 15 * n                   # one 15-byte status per servo
    return (sync_write + sync_read + replies) * 10 / baud + n * rdt_s


def run(n: int, seconds: float, model: str, baud: int, rdt_units: int = 0, cwd: str | None = None,
        read: str = "sync") -> dict:
    """One row: ``n`` servos at ``baud``; ``cwd``: where ``python -m firmware_sim`` imports it from."""
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--servo", f"{model}:1-{n}",
                             "--timing", "realistic", "--baud", str(baud)],
                            stdout=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, cwd=cwd or str(ROOT))
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().split(": ", 1)[1].strip()
        ph = dx.PortHandler(path)
        ph.baudrate = baud
        assert ph.openPort()
        pk = dx.PacketHandler(2.0)
        ids = list(range(1, n + 1))
        for i in ids:
            pk.write1ByteTxRx(ph, i, 9, rdt_units)
            pk.write1ByteTxRx(ph, i, 64, 1)
        rdt = rdt_units * 2e-6
        w = dx.GroupSyncWrite(ph, pk, 116, 4)
        r = dx.GroupSyncRead(ph, pk, 132, 4)
        for i in ids:
            w.addParam(i, [0, 8, 0, 0])
            r.addParam(i)
        time.sleep(0.2)
        cpu0, t0 = cpu_seconds(proc.pid), time.perf_counter()
        cycles = failures = 0
        codes: dict[int, int] = {}
        while time.perf_counter() - t0 < seconds:
            goal = 2048 + int(400 * math.sin(2 * math.pi * 0.5 * (time.perf_counter() - t0)))
            for i in ids:
                w.changeParam(i, list(goal.to_bytes(4, "little")))
            w.txPacket()
            result = r.fastSyncRead() if read == "fast" else r.txRxPacket()
            if result != dx.COMM_SUCCESS:
                failures += 1
                codes[result] = codes.get(result, 0) + 1
            cycles += 1
        wall = time.perf_counter() - t0
        cpu = cpu_seconds(proc.pid) - cpu0
        ph.closePort()
    finally:
        proc.terminate()
        proc.wait(10)
    cycle = wall / cycles
    base = wire_time_per_cycle(n, baud, rdt, read)
    return {"servos": n, "baud": baud, "cycles": cycles, "failed": failures, "cycle_ms": cycle * 1e3,
            "wire_ms": base * 1e3, "ratio": cycle / base, "cpu_pct": 100 * cpu / wall,
            "cpu_ms": 1e3 * cpu / max(1, cycles), "codes": codes}


_IDLE_CLIENT = r"""
import sys, time, serial, dynamixel_sdk as dx, firmware_sim
seconds, idle = float(sys.argv[1]), sys.argv[2] == "1"
bus = firmware_sim.SimBus([("XL430-W250", i) for i in (1, 2, 3)])
unread = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0) if idle else None
ph = firmware_sim.attach_sdk_port(dx.PortHandler("sim"), bus)
pk = dx.PacketHandler(2.0)
r = dx.GroupSyncRead(ph, pk, 132, 4)
for i in (1, 2, 3):
    r.addParam(i)
t0, n = time.perf_counter(), 0
while time.perf_counter() - t0 < seconds:
    r.fastSyncRead()
    n += 1
print(n / seconds)
"""


_ENGINE_CLIENT = r"""
import math, sys, time
import firmware_sim
from firmware_sim import codec
n, frames, model, gap = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], float(sys.argv[4])
class Clock:
    t = 0.0
    def __call__(self):
        return self.t
clock = Clock()
bus = firmware_sim.SimBus([(model, i) for i in range(1, n + 1)], timing="realistic", clock=clock)
for s in bus.servos:
    s.write("return_delay_time", 0)
    s.write("torque_enable", 1)
ep = bus.attach(batch=True)
ids = bytes(range(1, n + 1))
t0 = time.process_time()
for k in range(frames):
    goal = 2048 + int(400 * math.sin(k * 0.05))
    body = bytes([116, 0, 4, 0]) + b"".join(bytes([i]) + goal.to_bytes(4, "little") for i in ids)
    bus.host_write(ep, codec.p2_packet(0xFE, 0x83, body), 1_000_000)
    bus.host_write(ep, codec.p2_packet(0xFE, 0x8A, bytes([132, 0, 4, 0]) + ids), 1_000_000)
    clock.t = bus.next_delivery(ep) + 1e-6
    assert len(bus.read(ep, 1 << 16)) == 8 + 8 * n
    clock.t += 0.010                                    # 100 frames/s of bus time
    if gap:
        time.sleep(gap)                                 # idle between frames, as a server waiting on its port
print(1e3 * (time.process_time() - t0) / frames)
"""


def engine(n: int, frames: int, model: str, cwd: str, gap: float = 0.0) -> float:
    """CPU [ms] per frame of the simulator alone, in-process on a virtual clock: the Sync Write of ``n`` goals
    and the Fast Sync Read of ``n`` positions, framing, execution and reply scheduling (no transport); ``gap``:
    seconds of sleep between frames (a serving process idles while the wire time passes: caches go cold)."""
    out = subprocess.run([sys.executable, "-c", _ENGINE_CLIENT, str(n), str(frames), model, str(gap)], cwd=cwd,
                         capture_output=True, text=True, check=True).stdout
    return float(out.strip())


def idle_port(seconds: float, cwd: str, idle: bool) -> float:
    """Fast Sync Reads per second on an in-process bus (3 XL430s, instant timing), with or without a second
    ``sim://`` port that is open and never read."""
    out = subprocess.run([sys.executable, "-c", _IDLE_CLIENT, str(seconds), "1" if idle else "0"], cwd=cwd,
                         capture_output=True, text=True, check=True).stdout
    return float(out.strip())


def _span(values: list[float], fmt: str) -> str:
    lo, hi = min(values), max(values)
    return format(lo, fmt) if len(values) == 1 else f"{format(lo, fmt)}-{format(hi, fmt)}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--servos", default="1,8,32")
    ap.add_argument("--bauds", default="1000000", help="comma-separated, e.g. 1000000,4000000")
    ap.add_argument("--model", default="XL430-W250")
    ap.add_argument("--rdt", type=int, default=0, help="Return Delay Time written to every servo [2 us units]")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--read", choices=["sync", "fast"], default="fast",
                    help="Sync Read (one status per servo) or Fast Sync Read (one status), as puppet uses")
    ap.add_argument("--baseline", metavar="REV", help="also run the firmware_sim of this git revision")
    ap.add_argument("--engine", action="store_true",
                    help="instead: CPU per frame of the simulator alone, in-process on a virtual clock")
    ap.add_argument("--gap", type=float, default=0.0, metavar="MS",
                    help="with --engine: sleep this many ms between frames (as a server idling on its port)")
    ap.add_argument("--idle-port", action="store_true",
                    help="instead: Fast Sync Reads/s in-process with and without an open, never-read sim:// port")
    args = ap.parse_args()
    variants = {"this tree": str(ROOT)}
    tmp = tempfile.TemporaryDirectory(prefix="firmware_sim-baseline-")
    if args.baseline:
        variants = {f"baseline {args.baseline}": export_revision(args.baseline, tmp.name), **variants}
    if args.engine:
        load0 = os.getloadavg()[0]
        frames = max(50, int(args.seconds * 100))
        res = {(name, n): [engine(n, frames, args.model, cwd, args.gap / 1e3) for _ in range(args.repeats)]
               for n in (int(x) for x in args.servos.split(",")) for name, cwd in variants.items()}
        print(f"simulator alone, in-process, virtual clock, {args.model}, torque on, {frames} frames x "
              f"{args.repeats} (min-max), {args.gap:g} ms idle between frames; load average "
              f"{min(load0, os.getloadavg()[0]):.2f}-"
              f"{max(load0, os.getloadavg()[0]):.2f} on {os.cpu_count()} CPUs")
        for (name, n), ms in res.items():
            print(f"{name:<22} {n:>3} servos {_span(ms, '.3f'):>13} ms CPU per frame")
        tmp.cleanup()
        return 0
    if args.idle_port:
        load0 = os.getloadavg()[0]
        res = {(name, idle): [idle_port(args.seconds, cwd, idle) for _ in range(args.repeats)]
               for name, cwd in variants.items() for idle in (False, True)}
        print(f"in-process, 3 XL430s, instant timing, {args.seconds:g} s x {args.repeats} (min-max); load average "
              f"{min(load0, os.getloadavg()[0]):.2f}-{max(load0, os.getloadavg()[0]):.2f} on {os.cpu_count()} CPUs")
        for (name, idle), rates in res.items():
            print(f"{name:<22} {'with an unread port' if idle else 'no other port':<20} "
                  f"{_span(rates, '.0f'):>10} Fast Sync Reads/s")
        tmp.cleanup()
        return 0
    rows: dict[tuple[str, int, int], list[dict]] = {}
    loads = [os.getloadavg()[0]]
    for _ in range(args.repeats):
        for baud in (int(b) for b in args.bauds.split(",")):
            for n in (int(x) for x in args.servos.split(",")):
                for name, cwd in variants.items():              # interleaved: same load for both
                    row = run(n, args.seconds, args.model, baud, args.rdt, cwd, args.read)
                    rows.setdefault((name, baud, n), []).append(row)
        loads.append(os.getloadavg()[0])
    tmp.cleanup()
    print(f"firmware_sim benchmark: {args.model}, realistic timing, pty, Return Delay Time {args.rdt}, torque on, "
          f"{args.seconds:g} s per row, {args.repeats} repeat(s) (min-max); client: dynamixel_sdk Sync Write + "
          f"{'Fast ' if args.read == 'fast' else ''}Sync Read; load average {min(loads):.2f}-{max(loads):.2f} "
          f"on {os.cpu_count()} CPUs")
    head = f"{'firmware_sim':<22} {'baud':>8} {'servos':>6} {'cycles':>11} {'failed':>7} {'cycle ms':>11} " \
           f"{'wire ms':>7} {'ratio':>9} {'sim CPU ms/frame':>16} {'sim CPU %':>10}"
    print(head)
    print("-" * len(head))
    for (name, baud, n), rs in rows.items():
        codes: dict[int, int] = {}
        for r in rs:
            for k, v in r["codes"].items():
                codes[k] = codes.get(k, 0) + v
        print(f"{name:<22} {baud:>8} {n:>6} {_span([r['cycles'] for r in rs], 'd'):>11} "
              f"{_span([r['failed'] for r in rs], 'd'):>7} {_span([r['cycle_ms'] for r in rs], '.2f'):>11} "
              f"{rs[0]['wire_ms']:>7.2f} {_span([r['ratio'] for r in rs], '.2f'):>9} "
              f"{_span([r['cpu_ms'] for r in rs], '.3f'):>16} {_span([r['cpu_pct'] for r in rs], '.0f'):>10}"
              + (f"  failures by SDK result: {codes}" if codes else ""))
    print("ratio = measured cycle / wire-time baseline (bytes x 10 / baud + Return Delay Times); sim CPU = the"
          " simulator process only\n(utime+stime / frames); failed = Sync Reads that missed the SDK's timeout, e.g."
          " when the machine is loaded")
    return 0


if __name__ == "__main__":
    sys.exit(main())
