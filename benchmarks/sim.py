"""Benchmark: the simulator under a client streaming Sync Write + Sync Read.

The simulator runs as its own process (``python -m firmware_sim``, pty, realistic timing, 1 Mbps);
this process is the client (dynamixel_sdk over the pty). For each bus size it reports

* cycle time and its ratio to the wire-time baseline of the same cycle (bytes x 10 bits / baud plus
  the Return Delay Times): ~1.0x and no failed reads means the simulator keeps real time;
* the simulator's CPU use (utime + stime of its process over the streaming window) in percent of one
  core, in total and per simulated servo.

    python benchmarks/sim.py [--seconds 5] [--servos 1,8,32] [--model XL430-W250]
"""
from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

import dynamixel_sdk as dx

CLK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK


def wire_time_per_cycle(n: int, baud: int, rdt_s: float) -> float:
    """Seconds one Sync Write (4-byte goal) + Sync Read (4-byte position) cycle needs on the line."""
    sync_write = 14 + 5 * n            # header..LEN(7) + INST + ADDR(2) + LEN(2) + [ID + 4]*n + CRC(2)
    sync_read = 14 + n                 # ... + IDs + CRC
    replies = 15 * n                   # one 15-byte status per servo
    return (sync_write + sync_read + replies) * 10 / baud + n * rdt_s


def run(n: int, seconds: float, model: str, baud: int) -> dict:
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--servo", f"{model}:1-{n}",
                             "--timing", "realistic", "--baud", str(baud)],
                            stdout=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().split(": ", 1)[1].strip()
        ph = dx.PortHandler(path)
        ph.baudrate = baud
        assert ph.openPort()
        pk = dx.PacketHandler(2.0)
        ids = list(range(1, n + 1))
        for i in ids:
            pk.write1ByteTxRx(ph, i, 64, 1)
        rdt = 250 * 2e-6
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
            result = r.txRxPacket()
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
    base = wire_time_per_cycle(n, baud, rdt)
    return {"servos": n, "cycles": cycles, "failed": failures, "cycle_ms": cycle * 1e3,
            "wire_ms": base * 1e3, "ratio": cycle / base, "cpu_pct": 100 * cpu / wall,
            "cpu_pct_per_servo": 100 * cpu / wall / n, "codes": codes}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--servos", default="1,8,32")
    ap.add_argument("--model", default="XL430-W250")
    ap.add_argument("--baud", type=int, default=1_000_000)
    args = ap.parse_args()
    rows = [run(int(n), args.seconds, args.model, args.baud) for n in args.servos.split(",")]
    print(f"firmware_sim benchmark: {args.model}, {args.baud} baud, realistic timing, pty, "
          f"{args.seconds:g} s per row (client: dynamixel_sdk Sync Write + Sync Read); "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    head = f"{'servos':>6} {'cycles':>7} {'failed':>6} {'cycle ms':>9} {'wire ms':>8} {'ratio':>6} " \
           f"{'sim CPU %':>9} {'CPU %/servo':>11}"
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['servos']:>6} {r['cycles']:>7} {r['failed']:>6} {r['cycle_ms']:>9.2f} {r['wire_ms']:>8.2f} "
              f"{r['ratio']:>6.2f} {r['cpu_pct']:>9.1f} {r['cpu_pct_per_servo']:>11.2f}"
              + (f"  failures by SDK result: {r['codes']}" if r["codes"] else ""))
    print("ratio = measured cycle / wire-time baseline (bytes x 10 / baud + Return Delay Times);"
          " CPU % of one core, simulator process only;\nfailed = Sync Reads that missed the SDK's"
          " timeout ((11+4)*N bytes + 34 ms), e.g. when the machine is loaded")
    return 0


if __name__ == "__main__":
    sys.exit(main())
