"""Calibration: zero and direction per servo-driven DoF, range of motion, seam-aware, written beside the rig.

The procedure is a list of steps the caller drives (the CLI prompts a person; tests move simulated shafts):
1. ``zero``: with torque off, the puppet is put in its zero pose (every DoF at 0); the present ticks become
   each DoF's ``zero``.
2. ``range`` (optional): every joint is moved by hand through its whole travel while the caller samples
   present positions into a ``RangeRecorder`` (unwrapped across the seam); the extremes are the range of
   motion, from which limits are proposed. A DoF that did not move is not calibrated; when nothing moved,
   nothing is written.
3. ``direction`` (optional): every DoF is moved by hand in its positive direction; the sign of the tick change
   gives ``direction``.
Seam: a full-turn servo whose travel around the new zero would cross the 4095/0 seam is re-centred with the
servo's own offset register where the model has one (Dynamixel Homing Offset within +-1024, Feetech STS
Position Offset within +-2047): the offset shifts the present-position scale so the travel fits, and the zero
is moved with it, only when the caller consents (``consent``). Otherwise the DoF is reported as a problem
(remount the horn) and not written.

The calibration file records, per DoF, ``zero``, ``direction`` and ``registers``: the servo registers the
zero depends on (the offset register), as calibrate wrote or found them, so a later session can check the
servo still has them. The measured ranges and proposed limits follow as comments.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from puppet.errors import PuppetError
from puppet.servos.units import JointMapping

if TYPE_CHECKING:
    from puppet.rig.model import Rig

#: smallest tick change that counts as a deliberate move in the direction and range steps
MIN_MOVE_TICKS = 20
#: proposed limits stay this far inside the measured range of motion [rad] (translation: [m] / 1000)
LIMIT_MARGIN = math.radians(2.0)


class RangeRecorder:
    """Extremes of each DoF's present position while a person moves the limp joints (the range step).

    Readings of full-turn servos are unwrapped relative to the zero tick, so a travel across the 4095/0 seam
    is one interval. Ticks are raw servo ticks as read."""

    def __init__(self, rig: "Rig", zero_ticks: Mapping[str, int], dofs: list[str]) -> None:
        self.rig = rig
        self.zero = {d: int(zero_ticks[d]) for d in dofs if d in zero_ticks}
        self.low: dict[str, int] = dict(self.zero)
        self.high: dict[str, int] = dict(self.zero)
        self.present: dict[str, int] = dict(self.zero)

    def unwrap(self, dof: str, tick: int) -> int:
        """``tick`` as an offset-free value near the zero tick (continuous across the seam)."""
        model = self.rig.servos[dof].model
        if not model.full_turn:
            return int(tick)
        n = model.resolution
        return self.zero[dof] + (int(tick) - self.zero[dof] + n // 2) % n - n // 2

    def add(self, ticks: Mapping[str, int]) -> None:
        """One sample: DoF -> present tick."""
        for d, t in ticks.items():
            if d in self.zero:
                u = self.unwrap(d, t)
                self.present[d] = u
                self.low[d] = min(self.low[d], u)
                self.high[d] = max(self.high[d], u)

    def moved(self, dof: str) -> bool:
        """Whether ``dof`` moved at least ``MIN_MOVE_TICKS`` during the step."""
        return self.high.get(dof, 0) - self.low.get(dof, 0) >= MIN_MOVE_TICKS

    def joint_range(self, dof: str, direction: int) -> tuple[float, float]:
        """The measured range as joint values (lower, upper) [rad or m] with ``direction``."""
        s = self.rig.servos[dof]
        m = JointMapping(s.model, self.zero[dof], direction, s.mapping.ratio)
        a, b = m.to_joint(self.low[dof]), m.to_joint(self.high[dof])
        return (min(a, b), max(a, b))

    def proposed_limits(self, dof: str, direction: int) -> tuple[float, float]:
        """Limits proposed from the measured range: ``LIMIT_MARGIN`` inside it [rad or m]."""
        lo, hi = self.joint_range(dof, direction)
        kinds = {x.name: x.kind for x in self.rig.skeleton.all_dofs}
        margin = LIMIT_MARGIN if kinds.get(dof) != "translation" else LIMIT_MARGIN / 1000.0
        if hi - lo <= 2 * margin:
            return lo, hi
        return lo + margin, hi - margin


@dataclass
class CalibrationResult:
    """``entries``: DoF -> {zero: ticks, direction: +-1, registers: {name: value}} (``registers`` only where
    the model has an offset register); ``offsets``: DoF -> offset register value written to re-centre the
    travel; ``problems``: DoF -> why it was not calibrated (or a warning); ``ranges``: DoF -> measured range
    of motion (lower, upper) [rad or m]; ``proposed``: DoF -> proposed limits [rad or m]."""

    entries: dict[str, dict] = field(default_factory=dict)
    offsets: dict[str, int] = field(default_factory=dict)
    problems: dict[str, str] = field(default_factory=dict)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    proposed: dict[str, tuple[float, float]] = field(default_factory=dict)
    ticks: dict[str, tuple[int, int]] = field(default_factory=dict)


def _travel(rig: "Rig", dof: str) -> tuple[float, float]:
    """A servo DoF's travel [rad or m]: its own limits (a mimic follower's joint limits too)."""
    return rig.dof_limits(dof)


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
              write_offset: Callable[[str, int], None] | None = None,
              record_range: Callable[[RangeRecorder], None] | None = None,
              consent: Callable[[str, str], bool] | None = None) -> CalibrationResult:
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
        record_range: when given, the range step: called with a ``RangeRecorder`` (already holding the zero
            reading); it returns once the person has moved every joint through its travel. DoFs that did not
            move are not calibrated; if none moved, nothing is calibrated.
        consent: ``consent(dof, question)`` before each offset register write (default: yes).
    """
    dofs = list(rig.servos) if dofs is None else dofs
    result = CalibrationResult()
    step("zero", "put every joint at its zero position (torque is off), then continue")
    zero_ticks = dict(read_ticks())
    direction = {d: rig.servos[d].mapping.direction for d in dofs}
    recorder: RangeRecorder | None = None
    if record_range is not None:
        recorder = RangeRecorder(rig, zero_ticks, dofs)
        step("range", "move every joint slowly through its whole travel, then continue")
        record_range(recorder)
        still = [d for d in dofs if d in zero_ticks and not recorder.moved(d)]
        if len(still) == len([d for d in dofs if d in zero_ticks]):
            for d in dofs:
                result.problems[d] = ("nothing moved during the range step (are the joints limp, is this the "
                                      "right port?); nothing was written")
            return result
        for d in still:
            result.problems[d] = (f"did not move during the range step (less than {MIN_MOVE_TICKS} ticks); "
                                  "not calibrated")
        dofs = [d for d in dofs if d not in still]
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
        registers: dict[str, int] = {}
        if shift:
            name, limit, sign = reg  # type: ignore[misc]
            value = read_offset(d) + sign * shift  # type: ignore[misc]
            if abs(value) > limit:
                result.problems[d] = f"the offset needed ({value}) exceeds +-{limit}"
                continue
            question = (f"the travel of {d} crosses the encoder seam at zero tick {zero_ticks[d]}: write "
                        f"{name} = {value} to servo {s.id} (EEPROM) to move it off the seam?")
            if consent is not None and not consent(d, question):
                result.problems[d] = (f"zero at tick {zero_ticks[d]}: {m.seam_problem(lower, upper)}; the offset "
                                      "register was not written (no consent); not calibrated")
                continue
            write_offset(d, value)  # type: ignore[misc]
            result.offsets[d] = value
            registers[name] = int(value)
        elif reg and read_offset is not None:
            registers[reg[0]] = int(read_offset(d))
        entry: dict = {"zero": int(zero_ticks[d] + shift), "direction": int(direction[d])}
        if registers:
            entry["registers"] = registers
        result.entries[d] = entry
        if recorder is not None:
            # the range was read before the offset moved the scale: shift it with the zero
            rec_lo, rec_hi = recorder.low[d] + shift, recorder.high[d] + shift
            result.ticks[d] = (int(rec_lo), int(rec_hi))
            result.ranges[d] = recorder.joint_range(d, direction[d])
            result.proposed[d] = recorder.proposed_limits(d, direction[d])
    return result


def read_existing(path: Path) -> dict[str, dict]:
    """The entries of an existing calibration file, read through the bounded, validating loader (size,
    UTF-8, nesting, alias expansion, types): DoF -> {zero, direction, registers}. A file that cannot be read
    raises a ``PuppetError`` naming it (nothing is merged into a file puppet cannot read)."""
    from puppet.rig.loader import load_calibration
    try:
        old = load_calibration(path)
    except PuppetError as exc:
        raise PuppetError(f"cannot merge into the existing calibration: {exc} (fix or remove the file)") from None
    out: dict[str, dict] = {}
    for dof, e in old.items():
        out[dof] = {k: int(e[k]) for k in ("zero", "direction") if k in e}
        if e.get("registers"):
            out[dof]["registers"] = dict(e["registers"])
    return out


def write_calibration(rig_path: str | Path, entries: Mapping[str, Mapping], merge: bool = True,
                      ranges: Mapping[str, Mapping[str, Any]] | None = None) -> Path:
    """Write ``<rig stem>.calibration.yaml`` beside the rig:
    ``{calibration: {DOF: {zero: ticks, direction: +-1, registers: {name: value}}}}``. ``ranges`` (DoF ->
    ``{min_ticks, max_ticks, min, max, proposed_limits, unit}``, from the range step) are written after it as
    comments, for a person to copy limits from (the loader ignores them). With ``merge``, DoFs already in the
    file and not in ``entries`` are kept."""
    from puppet.rig.loader import calibration_path
    path = calibration_path(rig_path)
    data: dict[str, dict] = {}
    if merge and path.is_file():
        data.update(read_existing(path))
    for d, e in entries.items():
        item: dict = {"zero": int(e["zero"]), "direction": int(e["direction"])}
        if e.get("registers"):
            item["registers"] = {str(k): int(v) for k, v in e["registers"].items()}
        data[d] = item
    doc: dict = {"rig": Path(rig_path).name, "written": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                 "calibration": data}
    text = yaml.safe_dump(doc, sort_keys=False)
    if ranges:
        text += ("# range of motion reached in the range step (raw ticks; joint units) and the limits proposed "
                 "from it:\n")
        for d, r in ranges.items():
            lo, hi = r["proposed_limits"]
            text += (f"#   {d}: ticks {r['min_ticks']}..{r['max_ticks']}, {r['min']}..{r['max']} {r['unit']}, "
                     f"proposed limits [{lo}, {hi}]\n")
    path.write_text(text)
    return path
