"""The rig's ``guiding:`` section: who shares the gaze, vergence, blink and jaw defaults.

```yaml
guiding:
  gaze:
    eye: eyes                 # frame (joint or effector) whose `axis` is the line of sight
    axis: [1, 0, 0]           # in that frame (default x)
    chain:                    # fastest stage first; weights are shares of the gaze angle (normalised)
      - {pan: eyes.pan, tilt: eyes.tilt, weight: 0.6}
      - {pan: neck.pan, tilt: neck.tilt, weight: 0.4, follow_ms: 250}
    vergence:                 # optional: one pan DoF per eye, converging on near points
      - {eye: left_eye, pan: left_eye}
      - {eye: right_eye, pan: right_eye}
    saccade_deg: 3            # a target jump larger than this is a saccade
  blink: {upper_lid: 15, lower_lid: -15}      # closed values [deg] (the default of a blink track)
  jaw: jaw                    # default DoF of jaw_from_audio
```
Validated with the rig's field toolkit; every problem is a ``RigError`` naming the file, key and line.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from puppet.kinematics.skeleton import Skeleton
from puppet.rig.fields import Fields

GUIDING_KEYS = ("gaze", "blink", "jaw")
GAZE_KEYS = ("eye", "axis", "chain", "vergence", "saccade_deg")
STAGE_KEYS = ("pan", "tilt", "weight", "follow_ms")
EYE_KEYS = ("eye", "pan")


@dataclass(frozen=True)
class Stage:
    """One stage of the gaze chain: DoF indices turning the gaze sideways (``pan``) and up/down
    (``tilt``) (None: the stage has no such DoF), its ``weight`` (share of the gaze angle, the weights
    summing to 1) and ``follow`` [s], the time constant with which it follows its share (0: at once)."""

    pan: int | None
    tilt: int | None
    weight: float
    follow: float
    names: tuple[str, ...]


@dataclass(frozen=True)
class Eye:
    """One eye for vergence: its frame (line of sight along the gaze ``axis``) and its own pan DoF."""

    frame: str
    pan: int


@dataclass(frozen=True)
class GazeSpec:
    """The gaze chain of a rig: ``frame``/``axis`` is the line of sight (between the eyes), ``root`` the
    frame the angles are measured in (the parent of the slowest stage), ``stages`` fastest first."""

    frame: str
    axis: np.ndarray
    root: str | None
    stages: tuple[Stage, ...]
    eyes: tuple[Eye, ...]
    saccade: float                         # [rad]

    @property
    def dofs(self) -> list[int]:
        """Every DoF index the gaze moves (stages and vergence)."""
        out = [i for s in self.stages for i in (s.pan, s.tilt) if i is not None]
        return out + [e.pan for e in self.eyes]


@dataclass(frozen=True)
class GuidingSpec:
    """A rig's ``guiding:`` section (SI units): gaze chain, blink closed values {DoF index: rad or m},
    the jaw DoF name."""

    gaze: GazeSpec | None
    blink: dict[int, float]
    jaw: str | None


def _joint_of(sk: Skeleton, dof: str) -> str:
    for j in sk.joints:
        if any(d.name == dof for d in j.dofs):
            return j.name
    raise KeyError(dof)


def parse_guiding(f: Fields, doc: Any, sk: Skeleton, top: dict) -> GuidingSpec | None:
    """Validate the ``guiding:`` section of a rig document against its skeleton (None when absent)."""
    if doc is None:
        return None
    doc = f.mapping(doc, "guiding", GUIDING_KEYS, container=top, item="guiding")
    dofs = list(sk.dof_names)

    def dof(value: Any, key: str, container: Any, item: Any) -> int:
        return sk.index(f.name(value, key, container, item, dofs))

    gaze = None
    if "gaze" in doc:
        g = f.mapping(doc["gaze"], "guiding.gaze", GAZE_KEYS, doc, "gaze")
        frames = list(sk.frame_names)
        if "eye" not in g:
            raise f.fail("guiding.gaze.eye", "missing: the frame whose axis is the line of sight", frames,
                         container=doc, item="gaze")
        eye = f.name(g["eye"], "guiding.gaze.eye", g, "eye", frames)
        axis = f.unit_axis(g.get("axis", [1, 0, 0]), "guiding.gaze.axis", g, "axis")
        if "chain" not in g:
            raise f.fail("guiding.gaze.chain", "missing: the stages sharing the gaze (fastest first)",
                         container=doc, item="gaze")
        stages = []
        for i, s in enumerate(f.seq(g["chain"], "guiding.gaze.chain", g, "chain")):
            k = f"guiding.gaze.chain[{i}]"
            s = f.mapping(s, k, STAGE_KEYS, g["chain"], i)
            if "pan" not in s and "tilt" not in s:
                raise f.fail(k, "a stage needs a pan and/or a tilt DoF", STAGE_KEYS, g["chain"], i)
            pan = dof(s["pan"], f"{k}.pan", s, "pan") if "pan" in s else None
            tilt = dof(s["tilt"], f"{k}.tilt", s, "tilt") if "tilt" in s else None
            if pan is not None and pan == tilt:
                raise f.fail(f"{k}.tilt", "pan and tilt must be different DoFs", container=s, item="tilt")
            w = f.number(s.get("weight", 1.0), f"{k}.weight", s, "weight", minimum=0.0)
            follow = f.number(s.get("follow_ms", 0.0 if i == 0 else 250.0), f"{k}.follow_ms", s, "follow_ms",
                              minimum=0.0, maximum=10000.0) / 1000.0
            names = tuple(dofs[x] for x in (pan, tilt) if x is not None)
            stages.append((pan, tilt, w, follow, names, k, s))
        total = sum(x[2] for x in stages)
        if total <= 0:
            raise f.fail("guiding.gaze.chain", "the stage weights sum to 0: give at least one a weight > 0",
                         container=g, item="chain")
        seen: set[int] = set()
        for pan, tilt, _, _, _, k, s in stages:
            for which, x in (("pan", pan), ("tilt", tilt)):
                if x is not None and x in seen:
                    raise f.fail(f"{k}.{which}", f"DoF {dofs[x]!r} is in two stages", container=s, item=which)
                if x is not None:
                    seen.add(x)
        eyes = []
        for i, e in enumerate(f.seq(g.get("vergence", []), "guiding.gaze.vergence", g, "vergence",
                                    nonempty=False)):
            k = f"guiding.gaze.vergence[{i}]"
            e = f.mapping(e, k, EYE_KEYS, g["vergence"], i)
            for need in EYE_KEYS:
                if need not in e:
                    raise f.fail(f"{k}.{need}", "missing", EYE_KEYS, g["vergence"], i)
            frame = f.name(e["eye"], f"{k}.eye", e, "eye", frames)
            pan = dof(e["pan"], f"{k}.pan", e, "pan")
            if pan in seen:
                raise f.fail(f"{k}.pan", f"DoF {dofs[pan]!r} is already in the gaze chain", container=e,
                             item="pan")
            seen.add(pan)
            eyes.append(Eye(frame, pan))
        saccade = math.radians(f.number(g.get("saccade_deg", 3.0), "guiding.gaze.saccade_deg", g,
                                        "saccade_deg", minimum=0.0, maximum=180.0))
        last = stages[-1]
        parent = {j.name: j.parent for j in sk.joints}
        root = parent[_joint_of(sk, dofs[last[0] if last[0] is not None else last[1]])]  # type: ignore[index]
        gaze = GazeSpec(eye, axis, root,
                        tuple(Stage(p, t, w / total, fo, n) for p, t, w, fo, n, _, _ in stages),
                        tuple(eyes), saccade)
    blink: dict[int, float] = {}
    if "blink" in doc:
        b = f.mapping(doc["blink"], "guiding.blink", container=doc, item="blink")
        for name, v in b.items():
            j = dof(name, f"guiding.blink.{name}", b, name)
            val = f.number(v, f"guiding.blink.{name}", b, name)
            blink[j] = math.radians(val) if sk.rotational[j] else val
            if not sk.lower[j] - 1e-9 <= blink[j] <= sk.upper[j] + 1e-9:
                raise f.fail(f"guiding.blink.{name}", f"closed value {val:g} is outside the DoF's limits",
                             container=b, item=name)
    jaw = None
    if "jaw" in doc:
        jaw = f.name(doc["jaw"], "guiding.jaw", doc, "jaw", dofs)
    return GuidingSpec(gaze, blink, jaw)
