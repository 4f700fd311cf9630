"""Guiding tracks in a script: ``look_at``, ``point_at``, ``reach``, ``blink``, ``saccades``, ``breathe``,
``noise``, ``jaw_from_audio`` -> validated, rig-independent specs (file units: degrees, metres, seconds).

A guiding track is a track with one of these keys instead of ``steps``/``keyframes``:

```yaml
- {name: look, look_at: {point: [0.8, 0.2, 0.25]}}
- {name: idle_blink, blink: {interval: [2, 5], seed: 1}}
- {name: voice, start: 1.0, jaw_from_audio: {file: hello.wav, open: 22}}
```

The kinds are one tagged union (``GuideSpec``): a new kind is one class here, its parser in
``parse_guide_track`` and its branch in ``puppet.motion.guided.compile_guide`` (``assert_never`` there).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from puppet.motion.interp import METHODS, Segment

if TYPE_CHECKING:
    from puppet.motion.script import Where

GUIDE_KINDS = ("look_at", "point_at", "reach", "blink", "saccades", "breathe", "noise", "jaw_from_audio")
GUIDE_TRACK_KEYS = ("name", "mode", "start", "duration", *GUIDE_KINDS)
#: the layering mode each kind has (idle kinds add offsets; the others set values / IK targets)
GUIDE_MODES = {"look_at": "set", "point_at": "set", "reach": "set", "blink": "add", "saccades": "add",
               "breathe": "add", "noise": "add", "jaw_from_audio": "set"}
AIM_KEYS = ("point", "effector", "path", "vergence")
POINT_AT_KEYS = ("effector", "axis", "point", "target", "path", "speed")
REACH_KEYS = ("effector", "point", "posture", "move", "interp")
BLINK_KEYS = ("interval", "close_ms", "hold_ms", "open_ms", "closed", "seed")
SACCADE_KEYS = ("interval", "amplitude", "move_ms", "dofs", "seed")
BREATHE_KEYS = ("period", "inhale", "joints")
NOISE_KEYS = ("joints", "frequency", "octaves", "persistence", "fade", "seed")
JAW_KEYS = ("file", "dof", "open", "closed", "gain", "attack_ms", "release_ms", "follower", "threshold",
            "lookahead_ms")
PATH_KEYS = ("at", "point", "interp")
FOLLOWERS = ("rms", "onset")


@dataclass(frozen=True)
class AimTarget:
    """What to aim at: a world ``point`` [m], an ``effector``'s position, or a ``path`` of
    (time [s] from the track's start, point [m], segment arriving there)."""

    point: tuple[float, float, float] | None
    effector: str | None
    path: tuple[tuple[float, tuple[float, float, float], Segment], ...] | None
    where: Where


@dataclass(frozen=True)
class LookAtSpec:
    """Aim the rig's gaze chain (its ``guiding.gaze``) at ``target``; ``vergence``: converge the eyes."""

    kind: ClassVar[str] = "look_at"
    target: AimTarget
    vergence: bool
    where: Where


@dataclass(frozen=True)
class PointAtSpec:
    """Aim ``effector``'s ``axis`` (its own frame) at ``target`` by IK, turning at most ``speed`` [deg/s]."""

    kind: ClassVar[str] = "point_at"
    effector: str
    axis: tuple[float, float, float]
    target: AimTarget
    speed: float
    where: Where


@dataclass(frozen=True)
class ReachSpec:
    """Move ``effector`` to ``point`` [m] in ``move`` [s] by IK, the chain pulled toward pose ``posture``."""

    kind: ClassVar[str] = "reach"
    effector: str
    point: tuple[float, float, float]
    posture: str | None
    move: float
    segment: Segment
    where: Where


@dataclass(frozen=True)
class BlinkSpec:
    """Blink at random gaps in ``interval`` [s]: close in ``close_ms``, stay shut ``hold_ms``, open in
    ``open_ms``; ``closed``: DoF -> closed value [deg] (default the rig's ``guiding.blink``)."""

    kind: ClassVar[str] = "blink"
    interval: tuple[float, float]
    close_ms: float
    hold_ms: float
    open_ms: float
    closed: dict[str, float] | None
    seed: int
    where: Where


@dataclass(frozen=True)
class SaccadesSpec:
    """Small random gaze shifts every ``interval`` [s], within ``amplitude`` [deg], each taking at least
    ``move_ms``; on ``dofs`` (pan, tilt) (default the fastest stage of the rig's gaze chain)."""

    kind: ClassVar[str] = "saccades"
    interval: tuple[float, float]
    amplitude: float
    move_ms: float
    dofs: tuple[str, ...] | None
    seed: int
    where: Where


@dataclass(frozen=True)
class BreatheSpec:
    """Breathing: ``joints`` DoF -> amplitude [deg] at full breath, one breath every ``period`` [s],
    inhaling the first ``inhale`` of it."""

    kind: ClassVar[str] = "breathe"
    period: float
    inhale: float
    joints: dict[str, float]
    where: Where


@dataclass(frozen=True)
class NoiseSpec:
    """Band-limited gradient noise per DoF: ``joints`` DoF -> amplitude [deg], ``frequency`` [Hz] of the
    first of ``octaves`` octaves (each ``persistence`` x the amplitude), faded in over ``fade`` [s]."""

    kind: ClassVar[str] = "noise"
    joints: dict[str, float]
    frequency: float
    octaves: int
    persistence: float
    fade: float
    seed: int
    where: Where


@dataclass(frozen=True)
class JawFromAudioSpec:
    """Jaw from a voice: ``file`` (WAV), ``dof`` (default the rig's ``guiding.jaw``), ``closed``/``open``
    [deg] (closed default: the DoF's lower limit), ``gain``,
    ``attack_ms``/``release_ms`` of the follower, ``follower`` rms|onset, ``threshold`` (noise gate,
    0..1 of the normalised loudness), ``lookahead_ms`` (None: auto, the measured lag)."""

    kind: ClassVar[str] = "jaw_from_audio"
    file: Path
    dof: str | None
    open: float
    closed: float | None
    gain: float
    attack_ms: float
    release_ms: float
    follower: str
    threshold: float
    lookahead_ms: float | None
    where: Where


#: a guiding track's kind: the tagged union (``kind`` is the tag, the YAML key)
GuideSpec = (LookAtSpec | PointAtSpec | ReachSpec | BlinkSpec | SaccadesSpec | BreatheSpec | NoiseSpec
             | JawFromAudioSpec)


def is_guide_track(t: dict) -> bool:
    """Whether a track mapping is a guiding track."""
    return any(k in t for k in GUIDE_KINDS)


def parse_guide_track(p: Any, t: dict, key: str, container: Any, item: Any) -> tuple[str, str, float, float | None,
                                                                                        GuideSpec]:
    """(name, mode, start [s], duration [s] or None, spec) of a guiding track; ``p`` is the script parser."""
    f = p.f
    f.mapping(t, key, GUIDE_TRACK_KEYS)
    kinds = [k for k in GUIDE_KINDS if k in t]
    if len(kinds) != 1:
        raise p.fail(key, f"a guiding track has exactly one kind, got {kinds}", GUIDE_KINDS, container, item)
    kind = kinds[0]
    name = f.string(t.get("name", f"track{item}"), f"{key}.name", t, "name")
    mode = f.string(t.get("mode", GUIDE_MODES[kind]), f"{key}.mode", t, "mode", (GUIDE_MODES[kind],))
    start = f.number(t.get("start", 0.0), f"{key}.start", t, "start", minimum=0.0)
    duration = None
    if "duration" in t:
        duration = f.number(t["duration"], f"{key}.duration", t, "duration", minimum=0.0)
    k = f"{key}.{kind}"
    d = t[kind]
    where = p.where(k, t, kind)
    spec: GuideSpec
    if kind == "look_at":
        m = f.mapping(d, k, AIM_KEYS, t, kind)
        vergence = f.boolean(m.get("vergence", True), f"{k}.vergence", m, "vergence")
        spec = LookAtSpec(_aim(p, m, k, t, kind, ("point", "effector", "path")), vergence, where)
    elif kind == "point_at":
        m = f.mapping(d, k, POINT_AT_KEYS, t, kind)
        if "effector" not in m:
            raise p.fail(f"{k}.effector", "missing: the effector that points", container=t, item=kind)
        eff = f.name(m["effector"], f"{k}.effector", m, "effector")
        axis = f.unit_axis(m.get("axis", [1, 0, 0]), f"{k}.axis", m, "axis")
        speed = f.number(m.get("speed", 90.0), f"{k}.speed", m, "speed", minimum=1.0, maximum=3600.0)
        tgt = _aim(p, {("effector" if x == "target" else x): v for x, v in m.items()
                       if x in ("point", "target", "path")}, k, t, kind, ("point", "target", "path"))
        spec = PointAtSpec(eff, (float(axis[0]), float(axis[1]), float(axis[2])), tgt, speed, where)
    elif kind == "reach":
        m = f.mapping(d, k, REACH_KEYS, t, kind)
        for need in ("effector", "point"):
            if need not in m:
                raise p.fail(f"{k}.{need}", "missing", REACH_KEYS, container=t, item=kind)
        eff = f.name(m["effector"], f"{k}.effector", m, "effector")
        posture = f.name(m["posture"], f"{k}.posture", m, "posture") if "posture" in m else None
        move = f.number(m.get("move", 1.0), f"{k}.move", m, "move", minimum=0.0)
        seg = p.segment(m, k, Segment("ease-in-out"), tuple(x for x in METHODS if x not in ("catmull-rom", "cubic")))
        spec = ReachSpec(eff, _point(f, m["point"], f"{k}.point", m, "point"), posture, move, seg, where)
    elif kind == "blink":
        m = f.mapping(d, k, BLINK_KEYS, t, kind)
        closed = None
        if "closed" in m:
            closed, _ = p.joint_values(m["closed"], f"{k}.closed", m, "closed")
        spec = BlinkSpec(_interval(p, m, k, (2.0, 6.0)), _ms(f, m, k, "close_ms", 70.0),
                         _ms(f, m, k, "hold_ms", 30.0), _ms(f, m, k, "open_ms", 180.0), closed,
                         _seed(f, m, k), where)
        if spec.close_ms <= 0 or spec.open_ms <= 0:
            raise p.fail(f"{k}.close_ms", "close_ms and open_ms must be > 0", container=m, item="close_ms")
    elif kind == "saccades":
        m = f.mapping(d, k, SACCADE_KEYS, t, kind)
        dofs = None
        if "dofs" in m:
            items = f.seq(m["dofs"], f"{k}.dofs", m, "dofs")
            if len(items) > 2:
                raise p.fail(f"{k}.dofs", "give [pan] or [pan, tilt]", container=m, item="dofs")
            dofs = tuple(f.name(x, f"{k}.dofs[{i}]", m, "dofs") for i, x in enumerate(items))
        amp = f.number(m.get("amplitude", 4.0), f"{k}.amplitude", m, "amplitude", minimum=0.0, maximum=90.0)
        spec = SaccadesSpec(_interval(p, m, k, (0.5, 2.5)), amp, _ms(f, m, k, "move_ms", 40.0), dofs,
                            _seed(f, m, k), where)
    elif kind == "breathe":
        m = f.mapping(d, k, BREATHE_KEYS, t, kind)
        if "joints" not in m:
            raise p.fail(f"{k}.joints", "missing: DoF -> amplitude [deg] at full breath", BREATHE_KEYS,
                         container=t, item=kind)
        joints, _ = p.joint_values(m["joints"], f"{k}.joints", m, "joints")
        period = f.number(m.get("period", 4.0), f"{k}.period", m, "period", minimum=0.5, maximum=60.0)
        inhale = f.number(m.get("inhale", 0.4), f"{k}.inhale", m, "inhale", minimum=0.05, maximum=0.95)
        spec = BreatheSpec(period, inhale, joints, where)
    elif kind == "noise":
        m = f.mapping(d, k, NOISE_KEYS, t, kind)
        if "joints" not in m:
            raise p.fail(f"{k}.joints", "missing: DoF -> amplitude [deg]", NOISE_KEYS, container=t, item=kind)
        joints, _ = p.joint_values(m["joints"], f"{k}.joints", m, "joints")
        spec = NoiseSpec(joints, f.number(m.get("frequency", 0.3), f"{k}.frequency", m, "frequency",
                                          minimum=0.001, maximum=20.0),
                         f.integer(m.get("octaves", 2), f"{k}.octaves", m, "octaves", minimum=1, maximum=8),
                         f.number(m.get("persistence", 0.5), f"{k}.persistence", m, "persistence",
                                  minimum=0.0, maximum=1.0),
                         f.number(m.get("fade", 1.0), f"{k}.fade", m, "fade", minimum=0.0, maximum=60.0),
                         _seed(f, m, k), where)
    else:
        m = f.mapping(d, k, JAW_KEYS, t, kind)
        if "file" not in m:
            raise p.fail(f"{k}.file", "missing: the voice's WAV file (relative to the script)", JAW_KEYS,
                         container=t, item=kind)
        file = p.path.parent / f.string(m["file"], f"{k}.file", m, "file")
        if not file.is_file():
            raise p.fail(f"{k}.file", f"audio file {str(file)!r} does not exist", container=m, item="file")
        look = m.get("lookahead_ms", "auto")
        lookahead = None if look == "auto" else f.number(look, f"{k}.lookahead_ms", m, "lookahead_ms",
                                                         minimum=0.0, maximum=1000.0)
        spec = JawFromAudioSpec(
            file, f.name(m["dof"], f"{k}.dof", m, "dof") if "dof" in m else None,
            f.number(m.get("open", 20.0), f"{k}.open", m, "open"),
            f.number(m["closed"], f"{k}.closed", m, "closed") if "closed" in m else None,
            f.number(m.get("gain", 1.0), f"{k}.gain", m, "gain", minimum=0.0, maximum=100.0),
            _ms(f, m, k, "attack_ms", 10.0), _ms(f, m, k, "release_ms", 60.0),
            f.string(m.get("follower", "onset"), f"{k}.follower", m, "follower", FOLLOWERS),
            f.number(m.get("threshold", 0.05), f"{k}.threshold", m, "threshold", minimum=0.0, maximum=0.95),
            lookahead, where)
    return name, mode, start, duration, spec


def _ms(f: Any, m: dict, k: str, name: str, default: float) -> float:
    return float(f.number(m.get(name, default), f"{k}.{name}", m, name, minimum=0.0, maximum=10000.0))


def _seed(f: Any, m: dict, k: str) -> int:
    return int(f.integer(m.get("seed", 0), f"{k}.seed", m, "seed", minimum=0, maximum=2 ** 32 - 1))


def _interval(p: Any, m: dict, k: str, default: tuple[float, float]) -> tuple[float, float]:
    if "interval" not in m:
        return default
    v = p.f.vector(m["interval"], f"{k}.interval", 2, m, "interval")
    lo, hi = float(v[0]), float(v[1])
    if not 0.05 <= lo <= hi:
        raise p.fail(f"{k}.interval", f"expected [shortest, longest] gap in seconds with 0.05 <= shortest <= "
                     f"longest, got [{lo:g}, {hi:g}]", container=m, item="interval")
    return lo, hi


def _point(f: Any, value: Any, key: str, container: Any, item: Any) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in f.vector(value, key, 3, container, item))
    return x, y, z


def _aim(p: Any, m: dict, k: str, t: dict, kind: str, names: tuple[str, str, str]) -> AimTarget:
    f = p.f
    given = [n for n in ("point", "effector", "path") if n in m]
    if len(given) != 1:
        raise p.fail(k, f"give exactly one of {', '.join(names)}", names, container=t, item=kind)
    where = p.where(k, t, kind)
    if "point" in m:
        return AimTarget(_point(f, m["point"], f"{k}.point", m, "point"), None, None, where)
    if "effector" in m:
        return AimTarget(None, f.name(m["effector"], f"{k}.{names[1]}", m, "effector"), None, where)
    keys: list[tuple[float, tuple[float, float, float], Segment]] = []
    for i, e in enumerate(f.seq(m["path"], f"{k}.path", m, "path")):
        kk = f"{k}.path[{i}]"
        e = f.mapping(e, kk, PATH_KEYS, m["path"], i)
        for need in ("at", "point"):
            if need not in e:
                raise p.fail(f"{kk}.{need}", "missing", PATH_KEYS, container=m["path"], item=i)
        at = f.number(e["at"], f"{kk}.at", e, "at", minimum=0.0)
        if keys and at <= keys[-1][0]:
            raise p.fail(f"{kk}.at", f"path times must increase ({at:g} after {keys[-1][0]:g})", container=e,
                         item="at")
        seg = p.segment(e, kk, Segment("catmull-rom"), METHODS)
        keys.append((at, _point(f, e["point"], f"{kk}.point", e, "point"), seg))
    return AimTarget(None, None, tuple(keys), where)
