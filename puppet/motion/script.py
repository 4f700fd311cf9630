"""Motion script files (YAML) -> validated, rig-independent specs.

The format is documented in ``docs/motion.md``. Values stay in the file's human units here (degrees,
metres, seconds); :mod:`puppet.motion.compile` checks names against a rig and converts to SI.
Every problem raises :class:`puppet.errors.ScriptError` naming the file, the key path (``tracks[1].steps[2]
.duration``) and, where known, the line.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

from puppet import limits
from puppet.errors import ScriptError
from puppet.motion.guide_specs import GUIDE_KINDS, GuideSpec, is_guide_track, parse_guide_track
from puppet.motion.interp import EASINGS, METHODS, Segment
from puppet.motion.samples import SamplesSpec, parse_samples
from puppet.rig.fields import Fields, item_line
from puppet.rig.yaml_io import load_yaml

#: interpolation a step may use (two keys only: no splines)
STEP_METHODS = (*EASINGS, "bezier")
MODES = ("set", "add")
SCRIPT_KEYS = ("name", "rig", "rate", "duration", "description", "tracks", "steps")
TRACK_KEYS = ("name", "mode", "start", "loop", "repeat", "interp", "handles", "ik_lock", "steps", "keyframes",
              "samples")
INCLUDE_TRACK_KEYS = ("include", "start", "name")
STEP_KINDS = ("pose", "joints", "ik", "hold", "repeat", "include")
STEP_KEYS = {
    "pose": ("pose", "duration", "interp", "handles"),
    "joints": ("joints", "relative", "duration", "interp", "handles"),
    "ik": ("ik", "duration", "interp", "handles"),
    "hold": ("hold",),
    "repeat": ("repeat", "steps"),
    "include": ("include",),
}
TARGET_KEYS = ("position", "offset", "rpy", "rpy_offset")
KEY_KEYS = ("at", "joints", "effectors", "interp", "handles")


@dataclass(frozen=True)
class Where:
    """Where a spec came from: file, key path and line, for error messages."""

    file: str
    key: str
    line: int | None = None

    def error(self, problem: str, choices: Any = None, key: str | None = None) -> ScriptError:
        """A ScriptError at this place (or at ``key`` under it)."""
        return ScriptError(self.file, self.key if key is None else f"{self.key}.{key}", problem, choices,
                           line=self.line)


@dataclass(frozen=True)
class TargetSpec:
    """An effector target: ``position`` (world [m]) or ``offset`` (from where it is [m]); optionally an
    orientation, ``rpy`` (absolute, world) or ``rpy_offset`` (a world-frame turn from where it is) [deg]."""

    position: tuple[float, float, float] | None
    offset: tuple[float, float, float] | None
    rpy: tuple[float, float, float] | None
    where: Where
    rpy_offset: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class PoseStep:
    """Move to a named pose of the rig in ``duration`` [s] (``segment``: the easing)."""

    kind: ClassVar[str] = "pose"
    duration: float
    segment: Segment
    where: Where
    pose: str


@dataclass(frozen=True)
class JointsStep:
    """Move DoFs to values [deg or m] (``relative``: by those amounts) in ``duration`` [s]."""

    kind: ClassVar[str] = "joints"
    duration: float
    segment: Segment
    where: Where
    joints: dict[str, float]
    joint_where: dict[str, Where]
    relative: bool = False


@dataclass(frozen=True)
class IkStep:
    """Move effectors to targets by IK in ``duration`` [s]."""

    kind: ClassVar[str] = "ik"
    duration: float
    segment: Segment
    where: Where
    targets: dict[str, TargetSpec]


@dataclass(frozen=True)
class HoldStep:
    """Stay where the track is for ``duration`` [s]."""

    kind: ClassVar[str] = "hold"
    duration: float
    segment: Segment
    where: Where


#: one step of a step track: the tagged union of the step kinds (``kind`` is the tag, the YAML key).
#: A new kind is one class here, its parser in ``_Parser.step`` and its branch in ``compile._step``
#: (``assert_never`` there makes a type checker flag a missing branch). ``repeat`` and ``include`` are
#: expanded while parsing and have no class.
StepSpec = PoseStep | JointsStep | IkStep | HoldStep


@dataclass(frozen=True)
class KeySpec:
    """One keyframe: time ``at`` [s], joint values [deg or m], effector targets; segment arriving here."""

    at: float
    joints: dict[str, float]
    joint_where: dict[str, Where]
    targets: dict[str, TargetSpec]
    segment: Segment
    where: Where


@dataclass(frozen=True)
class TrackSpec:
    """A track: ``steps``, ``keyframes`` or a ``samples`` table (dense keyframes, ``puppet.motion.samples``);
    layered in file order (later tracks on top)."""

    name: str
    mode: str
    start: float
    loop: bool
    repeat: int
    steps: tuple[StepSpec, ...] | None
    keyframes: tuple[KeySpec, ...] | None
    where: Where
    ik_lock: tuple[str, ...] = ()
    guide: GuideSpec | None = None                   # a guiding track (look_at, blink, ...): no steps/keys
    guide_duration: float | None = None              # its `duration` [s] (None: until the script ends)
    samples: SamplesSpec | None = None               # a dense keyframe table (then steps/keyframes are None)


@dataclass(frozen=True)
class Script:
    """A parsed motion script (includes resolved).

    Attributes:
        path: the file.
        name: script name (default: file stem).
        rig: path of the rig it names (resolved relative to the script), or None.
        rate: control rate [Hz].
        duration: total length [s] if given (else from the tracks).
        tracks: the tracks, bottom layer first.
    """

    path: Path
    name: str
    rig: Path | None
    rate: float
    duration: float | None
    tracks: tuple[TrackSpec, ...]
    description: str = ""


def load_script(path: str | Path) -> Script:
    """Read and validate a script file; raises ``ScriptError`` (file, key path, line, valid choices)."""
    return _Parser(Path(path), (), _Budget()).script()


_line = item_line


@dataclass
class _Budget:
    """What one script (with its includes) has expanded to so far, against :mod:`puppet.limits`."""

    steps: int = 0
    keyframes: int = 0
    includes: int = 0


class _Parser:
    def __init__(self, path: Path, stack: tuple[Path, ...], budget: _Budget) -> None:
        self.path = path
        self.budget = budget
        self.file = str(path)
        self.stack = (*stack, path.resolve())
        self.f = Fields(self.file, ScriptError)

    # -- helpers -----------------------------------------------------------------------------------
    def fail(self, key: str, problem: str, choices: Any = None, container: Any = None,
             item: Any = None) -> ScriptError:
        return ScriptError(self.file, key, problem, choices, line=_line(container, item))

    def where(self, key: str, container: Any = None, item: Any = None) -> Where:
        return Where(self.file, key, _line(container, item))

    def _include(self, value: Any, key: str, container: Any, item: Any) -> Script:
        name = self.f.string(value, key, container, item)
        target = (self.path.parent / name)
        if not target.is_file():
            raise self.fail(key, f"included file {str(target)!r} does not exist", container=container,
                              item=item)
        if target.resolve() in self.stack:
            chain = " -> ".join(p.name for p in (*self.stack, target.resolve()))
            raise self.fail(key, f"include cycle: {chain}", container=container, item=item)
        self.budget.includes += 1
        if self.budget.includes > limits.MAX_INCLUDES:
            raise self.fail(key, f"more than {limits.MAX_INCLUDES:,} includes (each use counted)",
                            container=container, item=item)
        return _Parser(target, self.stack, self.budget).script()

    def count_steps(self, n: int, key: str, container: Any, item: Any) -> None:
        """Add ``n`` steps to the script's total (checked before they are built)."""
        if self.budget.steps + n > limits.MAX_STEPS:
            raise self.fail(key, f"the script would expand to more than {limits.MAX_STEPS:,} steps "
                            f"({self.budget.steps:,} so far, this adds {n:,})", container=container, item=item)
        self.budget.steps += n

    def segment(self, d: dict, key: str, default: Segment, methods: tuple[str, ...]) -> Segment:
        if "interp" not in d and "handles" not in d:
            return default
        method = self.f.string(d.get("interp", default.method), f"{key}.interp", d, "interp", methods)
        handles = d.get("handles", default.handles if method == default.method else None)
        if method == "bezier":
            if handles is None:
                raise self.fail(f"{key}.handles", "interp bezier needs handles [x1, y1, x2, y2]",
                                  container=d, item="interp")
            h = self.f.vector(handles, f"{key}.handles", 4, d, "handles")
            for i in (0, 2):
                if not 0.0 <= h[i] <= 1.0:
                    raise self.fail(f"{key}.handles[{i}]", f"x handle must lie in [0, 1], got {h[i]:g}",
                                      container=d, item="handles")
            return Segment("bezier", tuple(float(x) for x in h))  # type: ignore[arg-type]
        if "handles" in d:
            raise self.fail(f"{key}.handles", f"handles only apply to interp bezier, not {method!r}",
                              container=d, item="handles")
        return Segment(method)

    def boolean(self, value: Any, key: str, container: Any, item: Any) -> bool:
        return self.f.boolean(value, key, container, item)

    def seq(self, value: Any, key: str, container: Any, item: Any, nonempty: bool = True) -> list:
        return self.f.seq(value, key, container, item, nonempty)

    # -- document ----------------------------------------------------------------------------------
    def script(self) -> Script:
        doc = load_yaml(self.path, ScriptError)
        if not isinstance(doc, dict):
            raise ScriptError(self.file, "", "a script is a mapping with 'tracks' (or 'steps')",
                              SCRIPT_KEYS)
        self.f.mapping(doc, "", SCRIPT_KEYS)
        name = self.f.string(doc.get("name", self.path.stem), "name", doc, "name")
        rig = None
        if doc.get("rig") is not None:
            rig = (self.path.parent / self.f.string(doc["rig"], "rig", doc, "rig"))
        rate = self.f.number(doc.get("rate", 50), "rate", doc, "rate", minimum=1, maximum=1000)
        duration = None
        if doc.get("duration") is not None:
            duration = self.f.number(doc["duration"], "duration", doc, "duration", minimum=0.0)
        if "tracks" in doc and "steps" in doc:
            raise self.fail("steps", "give either 'tracks' or a single track's 'steps', not both",
                              container=doc, item="steps")
        tracks: list[TrackSpec] = []
        if "steps" in doc:
            steps = self.steps(doc["steps"], "steps", doc, "steps", Segment("ease-in-out"), "set")
            tracks.append(TrackSpec("main", "set", 0.0, False, 1, tuple(steps), None,
                                    self.where("steps", doc, "steps")))
        elif "tracks" in doc:
            for i, t in enumerate(self.seq(doc["tracks"], "tracks", doc, "tracks")):
                tracks.extend(self.track(t, f"tracks[{i}]", doc["tracks"], i))
        else:
            raise self.fail("tracks", "missing: a script needs 'tracks' (or a single track's 'steps')",
                              container=doc)
        seen: set[str] = set()
        for t in tracks:
            if t.name in seen:
                raise t.where.error(f"duplicate track name {t.name!r}; give tracks distinct 'name's")
            seen.add(t.name)
        description = doc.get("description", "")
        return Script(self.path, name, rig, rate, duration, tuple(tracks), str(description or ""))

    def track(self, t: Any, key: str, container: Any, item: Any) -> list[TrackSpec]:
        if not isinstance(t, dict):
            raise self.fail(key, "expected a mapping (a track)", TRACK_KEYS, container, item)
        if "include" in t:
            self.f.mapping(t, key, INCLUDE_TRACK_KEYS)
            other = self._include(t["include"], f"{key}.include", t, "include")
            shift = self.f.number(t.get("start", 0.0), f"{key}.start", t, "start", minimum=0.0)
            prefix = self.f.string(t.get("name", other.name), f"{key}.name", t, "name")
            return [replace(o, name=f"{prefix}.{o.name}", start=o.start + shift) for o in other.tracks]
        if is_guide_track(t):
            name, mode, start, duration, guide = parse_guide_track(self, t, key, container, item)
            return [TrackSpec(name, mode, start, False, 1, None, None, self.where(key, container, item),
                              guide=guide, guide_duration=duration)]
        self.f.mapping(t, key, TRACK_KEYS)
        where = self.where(key, container, item)
        name = self.f.string(t.get("name", f"track{item}"), f"{key}.name", t, "name")
        mode = self.f.string(t.get("mode", "set"), f"{key}.mode", t, "mode", MODES)
        start = self.f.number(t.get("start", 0.0), f"{key}.start", t, "start", minimum=0.0)
        loop = self.boolean(t.get("loop", False), f"{key}.loop", t, "loop")
        repeat = self.f.integer(t.get("repeat", 1), f"{key}.repeat", t, "repeat", minimum=1,
                                maximum=limits.MAX_REPEAT)
        if loop and "repeat" in t:
            raise self.fail(f"{key}.repeat", "give either loop or repeat, not both", container=t,
                              item="repeat")
        lock: tuple[str, ...] = ()
        if "ik_lock" in t:
            items = self.seq(t["ik_lock"], f"{key}.ik_lock", t, "ik_lock")
            lock = tuple(self.f.string(x, f"{key}.ik_lock[{i}]", t, "ik_lock") for i, x in enumerate(items))
        kinds = [k for k in ("steps", "keyframes", "samples") if k in t]
        if len(kinds) != 1:
            raise self.fail(key, "a track has exactly one of 'steps', 'keyframes' or 'samples', or is a guiding "
                            f"track ({', '.join(GUIDE_KINDS)})", container=container,
                            item=item)
        has_steps = kinds == ["steps"]
        if kinds == ["samples"]:
            self.segment(t, key, Segment("linear"), ("linear",))     # a table is linear between its rows
            table = parse_samples(self, t["samples"], f"{key}.samples", t, "samples", self.budget)
            if loop and table.times[-1] <= 0:
                raise self.fail(f"{key}.samples", "a looping table needs its last row after 0 s (the period)",
                                container=t, item="samples")
            return [TrackSpec(name, mode, start, loop, repeat, None, None, where, lock, samples=table)]
        if has_steps:
            default = self.segment(t, key, Segment("ease-in-out"), STEP_METHODS)
            steps = self.steps(t["steps"], f"{key}.steps", t, "steps", default, mode)
            if sum(s.duration for s in steps) <= 0 and (loop or repeat > 1):
                raise where.error("a looping or repeated track needs a positive total duration")
            return [TrackSpec(name, mode, start, loop, repeat, tuple(steps), None, where, lock)]
        default = self.segment(t, key, Segment("catmull-rom"), METHODS)
        keys = self.keyframes(t["keyframes"], f"{key}.keyframes", t, "keyframes", default, mode, loop)
        return [TrackSpec(name, mode, start, loop, repeat, None, tuple(keys), where, lock)]

    # -- steps -------------------------------------------------------------------------------------
    def steps(self, value: Any, key: str, container: Any, item: Any, default: Segment,
              mode: str) -> list[StepSpec]:
        out: list[StepSpec] = []
        for i, s in enumerate(self.seq(value, key, container, item)):
            out.extend(self.step(s, f"{key}[{i}]", value, i, default, mode))
        return out

    def step(self, s: Any, key: str, container: Any, item: Any, default: Segment,
             mode: str) -> list[StepSpec]:
        if not isinstance(s, dict):
            raise self.fail(key, "expected a mapping with one of the step kinds", STEP_KINDS,
                              container, item)
        kinds = [k for k in STEP_KINDS if k in s]
        if len(kinds) != 1:
            problem = "a step has exactly one kind" + (f", got {kinds}" if kinds else "")
            raise self.fail(key, problem, STEP_KINDS, container, item)
        kind = kinds[0]
        self.f.mapping(s, key, STEP_KEYS[kind])
        where = self.where(key, container, item)
        if kind == "repeat":
            n = self.f.integer(s["repeat"], f"{key}.repeat", s, "repeat", minimum=1, maximum=limits.MAX_REPEAT)
            if "steps" not in s:
                raise self.fail(f"{key}.steps", "missing: repeat needs the steps to repeat",
                                  container=s, item="repeat")
            inner = self.steps(s["steps"], f"{key}.steps", s, "steps", default, mode)
            self.count_steps(len(inner) * (n - 1), f"{key}.repeat", s, "repeat")
            return inner * n
        if kind == "include":
            other = self._include(s["include"], f"{key}.include", s, "include")
            step_tracks = [t for t in other.tracks if t.steps is not None]
            if len(other.tracks) != 1 or not step_tracks:
                raise self.fail(f"{key}.include", f"a step include needs a script with exactly one step "
                                  f"track; {other.path.name} has {len(other.tracks)} track(s) (include it "
                                  "as a track instead)", container=s, item="include")
            if step_tracks[0].mode != mode:
                raise self.fail(f"{key}.include", f"included track has mode {step_tracks[0].mode!r}, this "
                                  f"track has mode {mode!r}", MODES, container=s, item="include")
            return list(step_tracks[0].steps or ())
        self.count_steps(1, key, container, item)
        if kind == "hold":
            d = self.f.number(s["hold"], f"{key}.hold", s, "hold", minimum=0.0)
            return [HoldStep(d, Segment("linear"), where)]
        duration = self.f.number(s.get("duration", 1.0), f"{key}.duration", s, "duration", minimum=0.0)
        segment = self.segment(s, key, default, STEP_METHODS)
        if kind == "pose":
            if mode == "add":
                raise self.fail(f"{key}.pose", "a pose step sets absolute values; not allowed in a track "
                                  "with mode add", MODES, container=s, item="pose")
            pose = self.f.name(s["pose"], f"{key}.pose", s, "pose")
            return [PoseStep(duration, segment, where, pose)]
        if kind == "joints":
            joints, jw = self.joint_values(s["joints"], f"{key}.joints", s, "joints")
            relative = self.boolean(s.get("relative", False), f"{key}.relative", s, "relative")
            return [JointsStep(duration, segment, where, joints, jw, relative)]
        if mode == "add":
            raise self.fail(f"{key}.ik", "IK targets are not allowed in a track with mode add", MODES,
                              container=s, item="ik")
        targets = self.targets(s["ik"], f"{key}.ik", s, "ik")
        return [IkStep(duration, segment, where, targets)]

    def joint_values(self, value: Any, key: str, container: Any, item: Any
                     ) -> tuple[dict[str, float], dict[str, Where]]:
        d = self.f.mapping(value, key, container=container, item=item)
        if not d:
            raise self.fail(key, "must name at least one DoF", container=container, item=item)
        out, where = {}, {}
        for dof, v in d.items():
            out[str(dof)] = self.f.number(v, f"{key}.{dof}", d, dof)
            where[str(dof)] = self.where(f"{key}.{dof}", d, dof)
        return out, where

    def targets(self, value: Any, key: str, container: Any, item: Any) -> dict[str, TargetSpec]:
        d = self.f.mapping(value, key, container=container, item=item)
        if not d:
            raise self.fail(key, "must name at least one effector", container=container, item=item)
        out = {}
        for eff, spec in d.items():
            k = f"{key}.{eff}"
            if isinstance(spec, list):                      # shorthand: a bare position
                spec = {"position": spec}
            t = self.f.mapping(spec, k, TARGET_KEYS, d, eff)
            if ("position" in t) == ("offset" in t):
                raise self.fail(k, "give exactly one of position (world frame) or offset (from where "
                                  "the effector is)", TARGET_KEYS, container=d, item=eff)
            if "rpy" in t and "rpy_offset" in t:
                raise self.fail(f"{k}.rpy_offset", "give at most one of rpy (absolute) or rpy_offset (a turn "
                                "from where the effector is)", TARGET_KEYS, container=t, item="rpy_offset")
            vec: dict[str, tuple[float, float, float]] = {}
            for n in TARGET_KEYS:
                if n in t:
                    x, y, z = (float(c) for c in self.f.vector(t[n], f"{k}.{n}", 3, t, n))
                    vec[n] = (x, y, z)
            out[str(eff)] = TargetSpec(vec.get("position"), vec.get("offset"), vec.get("rpy"),
                                       self.where(k, d, eff), vec.get("rpy_offset"))
        return out

    # -- keyframes ---------------------------------------------------------------------------------
    def keyframes(self, value: Any, key: str, container: Any, item: Any, default: Segment, mode: str,
                  loop: bool) -> list[KeySpec]:
        out: list[KeySpec] = []
        for i, k in enumerate(self.seq(value, key, container, item)):
            kk = f"{key}[{i}]"
            self.budget.keyframes += 1
            if self.budget.keyframes > limits.MAX_KEYFRAMES:
                raise self.fail(kk, f"the script has more than {limits.MAX_KEYFRAMES:,} keyframes (all tracks "
                                "and includes)", container=value, item=i)
            d = self.f.mapping(k, kk, KEY_KEYS, value, i)
            if "at" not in d:
                raise self.fail(f"{kk}.at", "missing: every keyframe needs its time 'at' [s]",
                                  container=value, item=i)
            at = self.f.number(d["at"], f"{kk}.at", d, "at", minimum=0.0)
            if out and at <= out[-1].at:
                raise self.fail(f"{kk}.at", f"keyframe times must increase ({at:g} after "
                                  f"{out[-1].at:g})", container=d, item="at")
            joints: dict[str, float] = {}
            jw: dict[str, Where] = {}
            if "joints" in d:
                joints, jw = self.joint_values(d["joints"], f"{kk}.joints", d, "joints")
            targets = {}
            if "effectors" in d:
                if mode == "add":
                    raise self.fail(f"{kk}.effectors", "effector keyframes are not allowed in a track "
                                      "with mode add", MODES, container=d, item="effectors")
                targets = self.targets(d["effectors"], f"{kk}.effectors", d, "effectors")
            if not joints and not targets:
                raise self.fail(kk, "a keyframe needs joints or effectors", KEY_KEYS, container=value,
                                  item=i)
            segment = self.segment(d, kk, default, METHODS)
            out.append(KeySpec(at, joints, jw, targets, segment, self.where(kk, value, i)))
        if loop and out[-1].at <= 0:
            raise self.fail(key, "a looping keyframe track needs its last key after 0 s (the period)",
                              container=container, item=item)
        return out
