"""The safety layer's cost per frame, and its share of a ``LiveRig.stream`` frame, against the previous
implementation (``tests/safety/safety_reference.py``, the scalar algorithm before the rewrite) in the same run.

Two measurements, each repeated ``--repeats`` times with the two implementations interleaved (A, B, A, B, ...)
so a change of machine load hits both alike; every figure is min–max over the repeats, CPU time of this
process (``time.process_time``):
* ``step``: ``SafetyLayer.step`` + ``sent`` alone, 6 / 16 / 32 XL430 DoFs, a sine target on every DoF
  (360 deg/s, 5000 deg/s^2 limits), and the marionette rig's 24 DoFs with 6 moving, µs per frame, and the
  ratio new / previous;
* ``stream``: ``LiveRig.stream`` at the bus's rate limit on 16 XL430 at 1 Mbps, the simulator in its own
  process on a pty (``python -m firmware_sim``, realistic timing), ms of CPU per frame, and the share of it
  spent in the safety layer's ``step`` (timed around each call), with the live rig's layer and with the
  previous one swapped in (started from the same goals).

Run: ``python benchmarks/stream.py [--repeats N] [--frames N]``. Prints ``uptime`` before and after.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "safety"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bus import rig_text, span, start_sim, uptime  # noqa: E402
from safety_reference import ReferenceSafetyLayer  # noqa: E402

import puppet  # noqa: E402
from puppet.safety import SafetyLayer, limits_from_rig, make_limit  # noqa: E402
from puppet.servos import JointMapping, get_model  # noqa: E402

IMPLS: dict[str, Any] = {"previous": ReferenceSafetyLayer, "now": SafetyLayer}


def step_cost(n: int, frames: int, repeats: int, moving: int | None = None) -> dict[str, list[float]]:
    """µs of CPU per ``step`` + ``sent`` with ``n`` XL430 DoFs (or, with ``moving``, the marionette rig's
    DoFs of which the first ``moving`` follow a sine and the others hold), per implementation, one value per
    repeat."""
    m = get_model("XL430-W250")
    r = math.radians
    if moving is None:
        lims = {f"j{i}": make_limit(f"j{i}", JointMapping(m, 2048.0), r(-90), r(90), r(360), r(5000))
                for i in range(n)}
        moving = n
    else:
        lims = limits_from_rig(puppet.load_rig(ROOT / "configs" / "rigs" / "marionette.yaml"))
    targets = [{d: 0.3 * math.sin(2 * k * 0.004 + i) if i < moving else 0.1 for i, d in enumerate(lims)}
               for k in range(frames)]
    out: dict[str, list[float]] = {name: [] for name in IMPLS}
    for _ in range(repeats):
        for name, cls in IMPLS.items():
            layer = cls(lims, 0.0)
            layer.start({d: 0.0 for d in lims})
            c0 = time.process_time()
            for k, tgt in enumerate(targets):
                layer.step(tgt, k * 0.004)
                layer.sent(k * 0.004 + 0.001)
            out[name].append(1e6 * (time.process_time() - c0) / frames)
    return out


class Timed:
    """A safety layer whose ``step`` is timed (CPU seconds accumulated in ``spent``)."""

    def __init__(self, layer: Any) -> None:
        self.layer, self.spent = layer, 0.0

    def step(self, target: Any, t: float) -> Any:
        c0 = time.process_time()
        try:
            return self.layer.step(target, t)
        finally:
            self.spent += time.process_time() - c0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.layer, name)


def stream_cost(frames: int, repeats: int) -> dict[str, list[tuple[float, float]]]:
    """(CPU ms per stream frame, step share) per implementation, one pair per repeat."""
    proc, path = start_sim("XL430-W250", 16, 1_000_000)
    out: dict[str, list[tuple[float, float]]] = {name: [] for name in IMPLS}
    try:
        with tempfile.TemporaryDirectory() as d:
            rig_path = Path(d) / "bench.yaml"
            rig_path.write_text(rig_text("XL430-W250", [path], 16, 1_000_000))
            rig = puppet.load_rig(rig_path)
            dofs = list(rig.servos)
            with puppet.connect(rig, port="rig") as live:
                own = live.safety
                seconds = frames / live.rate_limit()
                live.stream(lambda t: None if t > 0.05 else {}, rate=1e9)   # warm-up, ramp done
                for _ in range(repeats):
                    for name, cls in IMPLS.items():
                        goals = own.last_goals()
                        layer = own if name == "now" else cls(live.limits, 0.0)
                        if layer is not own:
                            layer.start(goals)
                            layer.step(goals, live.now())
                        timed = Timed(layer)
                        live.safety = timed
                        try:
                            c0 = time.process_time()
                            stats = live.stream(lambda t: None if t >= seconds else
                                                {d: 0.3 * math.sin(2 * t + i) for i, d in enumerate(dofs)},
                                                rate=1e9)
                            cpu = time.process_time() - c0
                        finally:
                            live.safety = own
                        own.start(layer.last_goals())
                        own.step(layer.last_goals(), live.now())
                        out[name].append((1000.0 * cpu / max(stats.frames, 1), timed.spent / cpu))
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--frames", type=int, default=2000, help="frames per step loop and per stream (default 2000)")
    args = ap.parse_args()
    print(f"uptime before: {uptime()}")
    print(f"SafetyLayer.step + sent, CPU µs per frame, min–max over {args.repeats} interleaved repeats")
    print(f"{'DoFs':>5} {'previous':>14} {'now':>14} {'now / previous':>16}")
    for n, moving in ((6, None), (16, None), (32, None), (24, 6)):
        res = step_cost(n, args.frames, args.repeats, moving)
        ratios = [a / b for a, b in zip(res["now"], res["previous"])]
        label = f"{n}" if moving is None else f"{n}*"
        print(f"{label:>5} {span(res['previous'], '.1f'):>14} {span(res['now'], '.1f'):>14} "
              f"{span(ratios, '.2f'):>16}")
    print("  * the marionette rig's 24 DoFs, 6 of them moving, the others holding (the quickstart's shape)")
    print(f"LiveRig.stream, 16 XL430, 1 Mbps, pty simulator, {args.frames} frames at the rate limit, "
          f"min–max over {args.repeats} interleaved repeats")
    res2 = stream_cost(args.frames, args.repeats)
    print(f"{'layer':>9} {'CPU ms/frame':>14} {'step share':>12}")
    for name in IMPLS:
        ms = [a for a, _ in res2[name]]
        share = [100 * b for _, b in res2[name]]
        print(f"{name:>9} {span(ms, '.3f'):>14} {span(share, '.0f') + ' %':>12}")
    ratios = [a[0] / b[0] for a, b in zip(res2["now"], res2["previous"])]
    print(f"stream CPU per frame now / previous: {span(ratios, '.2f')}")
    print(f"uptime after: {uptime()}")


if __name__ == "__main__":
    main()
