"""Teach by demonstration: sample present positions with torque off, save them as a keyframe script.

On the simulator the "hand" is ``live.simulator[bus].servo(id).push(ticks)``; pass ``on_sample`` to move
it between samples. The saved file is an ordinary script (one keyframe track, linear interpolation, so
it passes exactly through every sample) that ``puppet play`` / ``puppet run`` replay through the safety
layer.
"""
from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from puppet.errors import ConfigError
from puppet.rig.model import Rig


@dataclass
class Recording:
    """Sampled positions: ``times`` [s] from the first sample, ``samples`` DoF -> [rad or m] per sample."""

    dofs: list[str]
    rate: float
    times: list[float] = field(default_factory=list)
    samples: list[dict[str, float]] = field(default_factory=list)
    interrupted: bool = False


def record(live: Any, rig: Rig, duration: float, rate: float = 50.0, *,
           on_sample: Callable[[float, dict[str, float]], None] | None = None) -> Recording:
    """Torque off, then read present positions at ``rate`` [Hz] for ``duration`` [s] (Ctrl-C stops early
    and keeps what was sampled). ``on_sample(t, positions)`` runs after each sample. Torque stays off."""
    if not rate > 0 or not duration >= 0:
        raise ConfigError("record", "rate/duration", f"rate must be > 0 Hz and duration >= 0 s, got rate "
                          f"{rate:g}, duration {duration:g}")
    dofs = [d for d in rig.skeleton.dof_names if d in rig.servos]
    rec = Recording(dofs, float(rate))
    live.torque(False)
    t0 = live.now()
    n = int(math.floor(duration * rate + 1e-9)) + 1
    try:
        for k in range(n):
            live.sleep_until(t0 + k / rate)
            pos = live.read_positions()
            t = round(live.now() - t0, 4)
            if rec.times and t <= rec.times[-1]:
                t = round(rec.times[-1] + 1e-4, 4)
            rec.times.append(t)
            rec.samples.append({d: float(pos[d]) for d in dofs})
            if on_sample is not None:
                on_sample(t, pos)
    except KeyboardInterrupt:
        rec.interrupted = True
    return rec


def recording_yaml(rec: Recording, rig: Rig, rig_ref: str, name: str = "recording") -> str:
    """The recording as script text: degrees (4 decimals) for rotation DoFs, metres (6) for translations."""
    kinds = {d.name: d.kind for d in rig.skeleton.dofs}
    lines = [f"# recorded by `puppet record` from rig {rig.name!r}: {len(rec.times)} samples at {rec.rate:g} Hz",
             f"name: {name}", f"rig: {rig_ref}", f"rate: {rec.rate:g}", "tracks:", "  - name: recording",
             "    interp: linear", "    keyframes:"]
    for t, sample in zip(rec.times, rec.samples):
        vals = ", ".join(f"{d}: {math.degrees(v):.4f}" if kinds[d] == "rotation" else f"{d}: {v:.6f}"
                         for d, v in sample.items())
        lines.append(f"      - {{at: {t:.4f}, joints: {{{vals}}}}}")
    return "\n".join(lines) + "\n"


def save_recording(rec: Recording, rig: Rig, out: str | Path) -> Path:
    """Write the recording as a script at ``out``, naming the rig by a path relative to it."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ref = os.path.relpath(Path(rig.path).resolve(), out.parent.resolve())
    out.write_text(recording_yaml(rec, rig, ref, out.stem))
    return out
