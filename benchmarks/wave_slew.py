"""The quickstart's slew-limited frames, sorted on the traffic log: the wave script on the marionette
(in-process simulator, real time, as ``puppet run configs/scripts/wave.yaml``), with the goals in their own
write on the in-process port (``new``) and, interleaved, in one write with the read as before (``old``:
``Wire.synchronous`` forced off).

    python benchmarks/wave_slew.py [--repeats 4]

Per run: slew-limited frames, the trims by kind (the helpers of
``tests/safety/test_safety_send_time_inprocess.py``: ``limit`` the limits without the cap, ``held up`` the
goals really arrived closer, ``stamp`` the stamp alone, ``own work`` the frame's work before its write),
how late the stamp came after the goals in the ``stamp`` trims (fraction of the frame), how many stamps
came after the read, traffic-log violations, and the load (``os.getloadavg``, as ``uptime``).
"""
from __future__ import annotations

import argparse
import collections
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "safety")]

import puppet  # noqa: E402
from puppet.bus import frame as wire_module  # noqa: E402

import test_safety_send_time_inprocess as judged  # noqa: E402


def run(new: bool) -> str:
    original = wire_module.Wire.__init__

    def init(self, ser):
        original(self, ser)
        self.synchronous = self.synchronous and new
    wire_module.Wire.__init__ = init
    try:
        rig = puppet.load_rig(ROOT / "configs" / "rigs" / "marionette.yaml")
        with puppet.connect(rig) as live:
            sim, log, trims, since, stamps = judged.run_wave(live)
            bad = judged.log_violations(live, sim, since)
    finally:
        wire_module.Wire.__init__ = original
    kinds = dict(collections.Counter(k for _, _, k, _ in trims))
    late = [round(f, 3) for _, _, k, f in trims if k == "stamp"]
    after_read = sum(1 for _, s, r in stamps if s > r + 2e-6)
    return (f"load {os.getloadavg()[0]:.2f} {'new' if new else 'old'}: "
            f"{sum(1 for f in log.slew_limited if f)} slew-limited frames, trims {kinds}, stamp lateness {late}, "
            f"stamps after the read {after_read} of {len(stamps)}, log violations {len(bad)}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=4)
    args = parser.parse_args()
    for _ in range(args.repeats):
        for new in (False, True):
            print(run(new), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
