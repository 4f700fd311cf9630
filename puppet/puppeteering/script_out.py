"""A retargeted trajectory as a motion script (the format of ``puppet.motion``, see docs/motion.md).

The script has one keyframe track with linear interpolation; keyframes are thinned (Ramer-Douglas-
Peucker on the whole joint vector) so that replaying them stays within ``tolerance`` of every sample.
A track of ``TABLE_MIN_KEYS`` keyframes or more is written as a ``samples:`` table (dense keyframes stored
compactly, ``puppet.motion.samples``): the joint names once, then one row of numbers per keyframe in one
block scalar (``rate:`` and no time column when every sample was kept on the script's grid).

Long clips: ``write_script`` writes the header with libyaml's C dumper where present and streams the
keyframes one flow-style line each (``- {at: 0.02, joints: {waist: 1.5, ...}}``), so a 10-minute
clip is written in seconds with little memory; the result is plain YAML that any loader reads.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from puppet.puppeteering.retarget import Trajectory


#: thinning works on windows of this many samples (their ends are kept): bounds the cost on long clips
THIN_WINDOW = 256
#: a track with at least this many keyframes is written as a ``samples:`` table
TABLE_MIN_KEYS = 100


def thin_keyframes(times: np.ndarray, q: np.ndarray, tolerance: float) -> list[int]:
    """Indices of the samples to keep so that linear interpolation between them deviates from every
    sample by at most ``tolerance`` (same unit as q) in every column; always keeps the first and last
    (Ramer-Douglas-Peucker, within windows of ``THIN_WINDOW`` samples whose ends are kept)."""
    n = len(times)
    if n <= 2:
        return list(range(n))
    keep = np.zeros(n, dtype=bool)
    bounds = list(range(0, n - 1, THIN_WINDOW)) + [n - 1]
    keep[bounds] = True
    stack = list(zip(bounds[:-1], bounds[1:]))
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        t = times[a + 1:b]
        w = ((t - times[a]) / (times[b] - times[a]))[:, None]
        line = (1 - w) * q[a] + w * q[b]
        dev = np.abs(q[a + 1:b] - line).max(axis=1)
        k = int(np.argmax(dev))
        if dev[k] > tolerance:
            mid = a + 1 + k
            keep[mid] = True
            stack.extend([(a, mid), (mid, b)])
    return [int(i) for i in np.flatnonzero(keep)]


def trajectory_script(traj: Trajectory, rotation: np.ndarray, *, name: str, rate: float,
                      rig: str | None = None, dofs: list[str] | None = None,
                      tolerance: float = math.radians(0.1), description: str = "",
                      table: bool | None = None) -> dict[str, Any]:
    """The script as a plain dict, ready for YAML.

    Args:
        traj: the (resampled, limited) trajectory [rad or m].
        rotation: bool per column: rotation DoF (written in degrees) or translation (metres).
        name: script name.
        rate: control rate of the script [Hz].
        rig: path of the rig, as the script should name it (relative to the script file), or ``None``.
        dofs: the DoFs to write (default: every column).
        tolerance: thinning tolerance [rad]; translation DoFs use 1 mm per degree of it.
        description: free text.
        table: write the keyframes as a ``samples:`` table (default: when there are ``TABLE_MIN_KEYS`` or
            more), else as a ``keyframes:`` list.
    """
    cols = [traj.dof_names.index(d) for d in (dofs or traj.dof_names)]
    q = traj.q[:, cols]
    rot = np.asarray(rotation, bool)[cols]
    human = np.where(rot, np.degrees(q), q)
    tol_human = np.where(rot, math.degrees(tolerance), tolerance * 1e-3 / math.radians(1.0))
    keep = thin_keyframes(traj.times, human / tol_human, 1.0)
    names = [traj.dof_names[c] for c in cols]
    values = np.where(rot, np.round(human[keep], 4), np.round(human[keep], 6)) + 0.0   # no -0.0
    at = np.round(traj.times[keep], 6).tolist()
    if table is None:
        table = len(keep) >= TABLE_MIN_KEYS
    track: dict[str, Any] = {"name": "mocap", "interp": "linear"}
    if table:
        grid = len(keep) == len(traj.times) and bool(np.allclose(traj.times, np.arange(len(keep)) / rate,
                                                                  rtol=0, atol=1e-9))
        rows = values.tolist()
        lines = [" ".join(map(repr, r)) for r in rows] if grid else \
            [" ".join(map(repr, [t, *r])) for t, r in zip(at, rows)]
        samples: dict[str, Any] = {"joints": names}
        if grid:
            samples["rate"] = float(rate)
        samples["values"] = "\n".join(lines) + "\n"
        track["samples"] = samples
    else:
        track["keyframes"] = [{"at": t, "joints": dict(zip(names, row))} for t, row in zip(at, values.tolist())]
    script: dict[str, Any] = {"name": name}
    if rig is not None:
        script["rig"] = rig
    script["rate"] = float(rate)
    if description:
        script["description"] = description
    script["tracks"] = [track]
    return script


def keyframe_count(track: dict[str, Any]) -> int:
    """How many keyframes a track dict of ``trajectory_script`` holds (list entries or table rows)."""
    if "samples" in track:
        return int(track["samples"]["values"].count("\n"))
    return len(track.get("keyframes") or [])


def _dumper() -> Any:
    return getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _key(name: str) -> str:
    """A DoF name as a YAML flow key (quoted when it is not a plain word)."""
    if all(c.isalnum() or c in "_.-" for c in name) and name[:1].isalpha() and \
            name.lower() not in ("y", "n", "yes", "no", "on", "off", "true", "false", "null"):
        return name
    return yaml.dump(name, Dumper=_dumper(), default_style='"').strip().removesuffix("...").strip()


def write_script(path: str | Path, script: dict[str, Any]) -> None:
    """Write a script dict as YAML: the header by the (C, where present) safe dumper, each keyframe of a
    track that has them as one flow-style line, streamed; a ``samples`` table as its joint list and one
    literal block of rows (``values: |``)."""
    path = Path(path)
    tracks = script.get("tracks") or []
    head = {k: v for k, v in script.items() if k != "tracks"}
    with path.open("w", encoding="utf-8") as out:
        out.write(yaml.dump(head, Dumper=_dumper(), sort_keys=False, default_flow_style=False, width=120))
        if not tracks:
            return
        out.write("tracks:\n")
        for track in tracks:
            rest = {k: v for k, v in track.items() if k not in ("keyframes", "samples")}
            first = True
            for line in yaml.dump(rest, Dumper=_dumper(), sort_keys=False, default_flow_style=False,
                                  width=120).splitlines():
                out.write(("  - " if first else "    ") + line + "\n")
                first = False
            if "samples" in track:
                _write_table(out, track["samples"])
                continue
            keys = track.get("keyframes")
            if keys is None:
                continue
            out.write("    keyframes:\n")
            names: dict[str, str] = {}
            lines = []
            for kf in keys:
                joints = ", ".join(f"{names.get(n) or names.setdefault(n, _key(n))}: {v!r}"
                                   for n, v in kf["joints"].items())
                lines.append(f"    - {{at: {kf['at']!r}, joints: {{{joints}}}}}\n")
                if len(lines) >= 1000:
                    out.write("".join(lines))
                    lines.clear()
            out.write("".join(lines))


def _write_table(out: Any, samples: dict[str, Any]) -> None:
    """A ``samples`` table: joints as a flow list, ``rate`` if any, the rows as a literal block."""
    out.write("    samples:\n")
    out.write("      joints: [" + ", ".join(_key(str(n)) for n in samples["joints"]) + "]\n")
    if "rate" in samples:
        out.write(f"      rate: {float(samples['rate'])!r}\n")
    text = samples["values"]
    if not text.endswith("\n") or any(ln != ln.strip() or not ln for ln in text[:-1].split("\n")):
        raise ValueError("samples values: rows of numbers, one per line, without blank lines")
    out.write("      values: |\n")
    start = 0
    while start < len(text):                     # in chunks: the block is written as it is indented
        end = text.find("\n", min(start + (1 << 20), len(text) - 1)) + 1
        out.write("        " + text[start:end - 1].replace("\n", "\n        ") + "\n")
        start = end


def relative_rig_path(rig_path: str | Path, script_path: str | Path) -> str:
    """The rig path as seen from the script's folder (scripts resolve ``rig:`` relative to themselves);
    absolute when the relative path would climb more than two folders."""
    rig, folder = Path(rig_path).resolve(), Path(script_path).resolve().parent
    try:
        rel = os.path.relpath(rig, folder)
    except ValueError:  # pragma: no cover - other drive on Windows
        return str(rig)
    return str(rig) if Path(rel).parts[:3] == ("..", "..", "..") else rel
