"""Calibration: zero and direction per servo-driven DoF, seam-aware, written beside the rig.

The procedure is a list of steps the caller drives (the CLI prompts a person; tests move simulated shafts):
1. ``zero``: with torque off, the puppet is put in its zero pose (every DoF at 0); the present ticks become
   each DoF's ``zero``.
2. ``direction`` (optional): every DoF is moved by hand in its positive direction; the sign of the tick change
   gives ``direction``.
Seam: a full-turn servo whose travel around the new zero would cross the 4095/0 seam is re-centred with the
servo's own offset register where the model has one (Dynamixel Homing Offset within +-1024, Feetech STS
Position Offset within +-2047): the offset shifts the present-position scale so the travel fits, and the zero
is moved with it. Otherwise the DoF is reported as a problem (remount the horn) and not written.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from puppet.errors import PuppetError
from puppet.servos.units import JointMapping

if TYPE_CHECKING:
    from puppet.rig.model import Rig

#: smallest tick change that counts as a deliberate move in the direction step
MIN_MOVE_TICKS = 20


@dataclass
class CalibrationResult:
    """``entries``: DoF -> {zero: ticks, direction: +-1}; ``offsets``: DoF -> offset register value written
    to re-centre the travel; ``problems``: DoF -> why it was not calibrated."""

    entries: dict[str, dict[str, int]] = field(default_factory=dict)
    offsets: dict[str, int] = field(default_factory=dict)
    problems: dict[str, str] = field(default_factory=dict)


def _travel(rig: "Rig", dof: str) -> tuple[float, float]:
    i = list(rig.skeleton.dof_names).index(dof)
    return float(rig.skeleton.lower[i]), float(rig.skeleton.upper[i])


def recentre(mapping: JointMapping, lower: float, upper: float, offset_range: int | None) -> int | None:
    """The tick shift (added to present readings by an offset register) that makes the travel [lower, upper]
    [rad or m] fit the servo's range, 0 when it already fits, ``None`` when no allowed shift does."""
    if mapping.seam_problem(lower, upper) is None:
        return 0
    if offset_range is None or not mapping.model.full_turn:
        return None
    lo_t, hi_t = mapping.model.position
    ends = [mapping.zero + mapping.scale * q for q in (lower, upper) if math.isfinite(q)]
    if len(ends) < 2:
        return None
    centre = (ends[0] + ends[1]) / 2.0
    shift = int(round((lo_t + hi_t) / 2.0 - centre))
    shift = max(-offset_range, min(offset_range, shift))
    moved = JointMapping(mapping.model, mapping.zero + shift, mapping.direction, mapping.ratio)
    return shift if moved.seam_problem(lower, upper) is None else None


#: per servo family/protocol: (offset register, allowed range, sign of the effect on present position)
OFFSET_REGISTERS: dict[int | str, tuple[str, int, int]] = {2: ("homing_offset", 1024, +1),
                                                           "sts": ("homing_offset", 2047, -1)}


def calibrate(rig: "Rig", read_ticks: Callable[[], Mapping[str, int]], step: Callable[[str, str], None],
              detect_direction: bool = True, dofs: list[str] | None = None,
              read_offset: Callable[[str], int] | None = None,
              write_offset: Callable[[str, int], None] | None = None) -> CalibrationResult:
    """Run the calibration steps.

    Args:
        rig: the loaded rig (its current zero/direction are the starting point).
        read_ticks: returns DoF -> present tick (raw, as the servo reports it).
        step: ``step(name, instruction)`` is called before each reading (``zero``, ``direction``); it returns
            when the puppet is in place (the CLI waits for Enter; tests move simulated shafts).
        detect_direction: run the direction step; otherwise keep each DoF's direction.
        dofs: the DoFs to calibrate (default all servo-driven).
        read_offset / write_offset: access to the servo's offset register (DoF -> value); when given, a
            travel that would cross the seam is re-centred with it.
    """
    dofs = list(rig.servos) if dofs is None else dofs
    result = CalibrationResult()
    step("zero", "put every joint at its zero position (torque is off), then continue")
    zero_ticks = dict(read_ticks())
    direction = {d: rig.servos[d].mapping.direction for d in dofs}
    if detect_direction:
        step("direction", "move every joint a little (about 20 degrees) in its positive direction, then continue")
        moved = dict(read_ticks())
        for d in dofs:
            if d in zero_ticks and d in moved:
                delta = moved[d] - zero_ticks[d]
                n = rig.servos[d].model.resolution
                if rig.servos[d].model.full_turn:
                    delta = (delta + n // 2) % n - n // 2
                if abs(delta) >= MIN_MOVE_TICKS:
                    direction[d] = 1 if delta * (1 if rig.servos[d].mapping.ratio > 0 else -1) > 0 else -1
                else:
                    result.problems[d] = (f"moved only {delta} ticks in the direction step (need "
                                          f">= {MIN_MOVE_TICKS}); direction kept")
    for d in dofs:
        if d not in zero_ticks:
            result.problems[d] = "no reading"
            continue
        s = rig.servos[d]
        m = JointMapping(s.model, zero_ticks[d], direction[d], s.mapping.ratio)
        lower, upper = _travel(rig, d)
        reg = OFFSET_REGISTERS.get(s.model.protocol)
        shift = recentre(m, lower, upper, reg[1] if reg and write_offset and read_offset else None)
        if shift is None:
            result.problems[d] = (f"zero at tick {zero_ticks[d]}: {m.seam_problem(lower, upper)}; remount the "
                                  f"horn so the zero pose is near tick {s.model.center}")
            continue
        if shift:
            name, limit, sign = reg  # type: ignore[misc]
            value = read_offset(d) + sign * shift  # type: ignore[misc]
            if abs(value) > limit:
                result.problems[d] = f"the offset needed ({value}) exceeds +-{limit}"
                continue
            write_offset(d, value)  # type: ignore[misc]
            result.offsets[d] = value
        result.entries[d] = {"zero": int(zero_ticks[d] + shift), "direction": int(direction[d])}
    return result


def write_calibration(rig_path: str | Path, entries: Mapping[str, Mapping[str, int]],
                      merge: bool = True) -> Path:
    """Write ``<rig stem>.calibration.yaml`` beside the rig: ``{calibration: {DOF: {zero, direction}}}``.
    With ``merge``, DoFs already in the file and not in ``entries`` are kept."""
    from puppet.rig.loader import calibration_path
    path = calibration_path(rig_path)
    data: dict[str, dict[str, int]] = {}
    if merge and path.is_file():
        try:
            old = yaml.safe_load(path.read_text()) or {}
            data.update({str(k): dict(v) for k, v in (old.get("calibration") or {}).items()})
        except (yaml.YAMLError, AttributeError, TypeError, ValueError) as exc:
            raise PuppetError(f"{path}: cannot merge into the existing calibration: {exc}") from None
    for d, e in entries.items():
        data[d] = {"zero": int(e["zero"]), "direction": int(e["direction"])}
    doc = {"rig": Path(rig_path).name, "written": datetime.now(timezone.utc).isoformat(timespec="seconds"),
           "calibration": data}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path
