"""Script validation: every invalid script gives its message (file, key path, line, valid choices)."""
from __future__ import annotations

import re

import pytest

from puppet.errors import ScriptError
from puppet.motion.compile import compile_script
from puppet.motion.script import load_script

CASES = [
    # (yaml, line, message fragment)
    ("tracks:\n  - steps:\n      - pose: rest\n        duraton: 1\n", 4,
     "tracks[0].steps[0].duraton: unknown key (valid choices: pose, duration, interp, handles)"),
    ("tracks:\n  - steps:\n      - {pose: rest, interp: spline}\n", 3,
     "tracks[0].steps[0].interp: unknown value 'spline' (valid choices: linear, ease-in, ease-out, "
     "ease-in-out, min-jerk, bezier)"),
    ("tracks:\n  - steps:\n      - {pose: rest, joints: {a: 1}}\n", 3,
     "tracks[0].steps[0]: a step has exactly one kind, got ['pose', 'joints'] (valid choices: pose, joints, "
     "ik, hold, repeat, include)"),
    ("rate: 0\ntracks: [{steps: [{hold: 1}]}]\n", 1, "rate: must be >= 1, got 0"),
    ("tracks:\n  - keyframes:\n      - {at: 1, joints: {a: 1}}\n      - {at: 0.5, joints: {a: 2}}\n", 4,
     "tracks[0].keyframes[1].at: keyframe times must increase (0.5 after 1)"),
    ("tracks:\n  - steps: [{ik: {hand: {position: [1, 2]}}}]\n", 2,
     "tracks[0].steps[0].ik.hand.position: expected a list of 3 numbers, got a list of 2"),
    ("foo: 1\ntracks: []\n", 1,
     "foo: unknown key (valid choices: name, rig, rate, duration, description, tracks, steps)"),
    ("tracks: []\n", 1, "tracks: must not be empty"),
    ("tracks:\n  - steps: [{hold: 1}]\n    mode: multiply\n", 3,
     "tracks[0].mode: unknown value 'multiply' (valid choices: set, add)"),
    ("tracks:\n  - mode: add\n    steps:\n      - pose: rest\n", 4,
     "tracks[0].steps[0].pose: a pose step sets absolute values; not allowed in a track with mode add"),
    ("tracks:\n  - steps:\n      - {joints: {j1: 10}, interp: bezier}\n", 3,
     "tracks[0].steps[0].handles: interp bezier needs handles [x1, y1, x2, y2]"),
    ("tracks:\n  - steps:\n      - {joints: {j1: 10}, interp: bezier, handles: [2, 0, 0.5, 1]}\n", 3,
     "tracks[0].steps[0].handles[0]: x handle must lie in [0, 1], got 2"),
    ("tracks:\n  - steps: [{ik: {tip: {position: [1, 2, 3], offset: [0, 0, 1]}}}]\n", 2,
     "tracks[0].steps[0].ik.tip: give exactly one of position (world frame) or offset"),
    ("tracks:\n  - steps:\n      - ik:\n          tip: {offset: [0, 0, 0], rpy: [0, 0, 1], rpy_offset: [0, 0, 1]}\n", 4,
     "tracks[0].steps[0].ik.tip.rpy_offset: give at most one of rpy (absolute) or rpy_offset"),
    ("tracks:\n  - loop: true\n    repeat: 2\n    steps: [{hold: 1}]\n", 3,
     "tracks[0].repeat: give either loop or repeat, not both"),
    ("tracks:\n  - steps: [{hold: 1}]\n    keyframes: [{at: 0, joints: {j1: 0}}]\n", 2,
     "tracks[0]: a track has exactly one of 'steps', 'keyframes' or 'samples'"),
    ("tracks:\n  - keyframes:\n      - {at: 0}\n", 3, "tracks[0].keyframes[0]: a keyframe needs joints or "
     "effectors"),
    ("tracks:\n  - steps:\n      - hold: -1\n", 3, "tracks[0].steps[0].hold: must be >= 0.0, got -1"),
    ("tracks:\n  - steps:\n      - repeat: 2\n", 3, "tracks[0].steps[0].steps: missing: repeat needs the steps"),
    ("tracks: [\n", None, "YAML syntax error"),
    ("tracks:\n  - steps: [{hold: 1}]\n  - steps: [{hold: 1}]\n    name: track0\n", 3,
     "tracks[1]: duplicate track name 'track0'"),
]


@pytest.mark.parametrize("text,line,message", CASES, ids=[c[2][:40] for c in CASES])
def test_invalid_scripts_give_their_messages(write_script, text: str, line: int | None, message: str) -> None:
    path = write_script(text)
    with pytest.raises(ScriptError) as info:
        load_script(path)
    text_ = str(info.value)
    assert message in text_
    assert text_.startswith(f"{path}:{line}:" if line else f"{path}:")
    assert info.value.file == str(path)


COMPILE_CASES = [
    ("rig: {rigs}/seed_planar.yaml\ntracks:\n  - steps:\n      - joints: {j1: 10, elbow: 5}\n", 4,
     "tracks[0].steps[0].joints.elbow: unknown DoF 'elbow' of rig 'seed_planar' (valid choices: j1, j2, j3)"),
    ("rig: {rigs}/seed_planar.yaml\ntracks:\n  - steps:\n      - pose: wave\n", 4,
     "tracks[0].steps[0].pose: unknown pose 'wave' of rig 'seed_planar' (valid choices: rest, seed)"),
    ("rig: {rigs}/seed_planar.yaml\ntracks:\n  - steps:\n      - ik:\n          hand: [1, 2, 0]\n", 5,
     "tracks[0].steps[0].ik.hand: unknown effector 'hand' of rig 'seed_planar' (valid choices: tip)"),
    ("rig: {rigs}/seed_planar.yaml\ntracks:\n  - loop: true\n    steps: [{hold: 1}]\n", None,
     "duration: every track loops: give the script a duration"),
    ("rig: {rigs}/seed_planar.yaml\ntracks:\n  - loop: true\n    keyframes:\n      - {at: 1, joints: {j1: 5}}\n"
     "      - {at: 2, joints: {j1: 0}}\nduration: 3\n", 3,
     "tracks[0]: a repeating keyframe track must give every channel a key at 0 s; missing for j1"),
    ("rig: {rigs}/seed_planar.yaml\ntracks:\n  - ik_lock: [j9*]\n    steps: [{hold: 1}]\n", 3,
     "tracks[0].ik_lock: ik_lock pattern 'j9*' matches no DoF of rig 'seed_planar' (valid choices: j1, j2, j3)"),
]


@pytest.mark.parametrize("text,line,message", COMPILE_CASES, ids=[c[2][:40] for c in COMPILE_CASES])
def test_names_are_checked_against_the_rig(write_script, planar, text: str, line: int | None,
                                           message: str) -> None:
    path = write_script(text)
    script = load_script(path)
    with pytest.raises(ScriptError) as info:
        compile_script(script, planar)
    assert message in str(info.value)
    assert str(info.value).startswith(f"{path}:{line}:" if line else f"{path}:")


def test_include_cycle_is_reported(write_script) -> None:
    write_script("tracks:\n  - include: b.yaml\n", "a.yaml")
    b = write_script("tracks:\n  - include: a.yaml\n", "b.yaml")
    with pytest.raises(ScriptError, match=re.escape("include cycle: b.yaml -> a.yaml -> b.yaml")):
        load_script(b)


def test_includes_and_repeat_expand(write_script) -> None:
    write_script("steps:\n  - {joints: {j1: 10}, duration: 0.5}\n  - hold: 0.25\n", "part.yaml")
    write_script("tracks:\n  - name: idle\n    loop: true\n    keyframes:\n      - {at: 0, joints: {j2: 0}}\n"
                 "      - {at: 1, joints: {j2: 0}}\n", "layer.yaml")
    main = write_script("rig: {rigs}/seed_planar.yaml\ntracks:\n  - name: body\n    steps:\n"
                        "      - repeat: 3\n        steps:\n          - include: part.yaml\n"
                        "  - include: layer.yaml\n    start: 2\n", "main.yaml")
    s = load_script(main)
    assert [t.name for t in s.tracks] == ["body", "layer.idle"]
    assert [st.kind for st in s.tracks[0].steps] == ["joints", "hold"] * 3
    assert s.tracks[1].start == 2 and s.tracks[1].loop
    assert s.rig is not None and s.rig.name == "seed_planar.yaml"
