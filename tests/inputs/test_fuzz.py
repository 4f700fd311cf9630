"""Fuzz tests, one per input format (rig, script, follow map, mocap map, BVH): whatever a file holds,
loading it either works or raises a ``PuppetError`` (never another exception, never a hang).

Each format is mutated two ways: structurally (a value anywhere in a valid document replaced by any YAML
value, a key dropped or added) and as text (bytes flipped, inserted or cut). Time is bounded:
``max_examples`` is small and ``deadline=None`` (a loaded machine must not fail a test).
"""
from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import puppet
from puppet.errors import PuppetError
from puppet.motion import compile_script, load_script
from puppet.puppeteering.bvh import dump_bvh, parse_bvh
from puppet.puppeteering.clipgen import wave_clip
from puppet.puppeteering.mapping import load_follow_map, load_mocap_map
from puppet.puppeteering.retarget import retarget_clip

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"
#: examples per test; a longer session: PUPPET_FUZZ_EXAMPLES=5000 pytest --timeout 0 tests/inputs/test_fuzz.py
EXAMPLES = int(os.environ.get("PUPPET_FUZZ_EXAMPLES", "120"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                           HealthCheck.function_scoped_fixture])

# any value YAML can hold (safe_dump writes it; huge ints, NaN, inf, dates-as-strings, nesting)
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(), st.integers(min_value=10**300, max_value=10**320),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                    st.sampled_from(["", "base", "rest", "x", "-z", "auto", "ease-in", "bezier", "main", "1e999",
                                     "2001-13-45", "Hips", "LeftArm", "waist", "neck.yaw", "XL430-W250"]))
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                        st.dictionaries(st.text(max_size=6), inner, max_size=4)),
                      max_leaves=12)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (tuple of keys / indices) into a document."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def mutated(draw: Any, base: Any) -> Any:
    """``base`` with one to three mutations: replace a value, drop a key/item, add a key."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = _paths(doc)
        path = draw(st.sampled_from(paths))
        value = draw(VALUES)
        if not path:
            doc = value if draw(st.booleans()) else doc
            continue
        parent = doc
        for p in path[:-1]:
            parent = parent[p]
        action = draw(st.sampled_from(["replace", "replace", "drop", "add"]))
        if action == "replace":
            parent[path[-1]] = value
        elif action == "drop":
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[draw(st.text(max_size=6))] = value
        else:
            parent.append(value)
    return doc


@st.composite
def text_mutated(draw: Any, text: str) -> bytes:
    """``text`` (UTF-8) with a few bytes flipped, inserted or cut."""
    data = bytearray(text.encode())
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, max(len(data) - 1, 0)))
        action = draw(st.sampled_from(["flip", "insert", "cut"]))
        if action == "flip" and data:
            data[i] = draw(st.integers(0, 255))
        elif action == "insert":
            data[i:i] = draw(st.sampled_from([b"[", b"{", b"&a ", b"*a", b": ", b"- ", b"\t", b"\xe9", b"\xff",
                                              b"? [a, b]\n", b"!!python/object:os.system", b"\n  ", b"9" * 400]))
        else:
            del data[i:i + draw(st.integers(1, 20))]
    return bytes(data)


def _dump(doc: Any) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


OUTCOMES: dict[str, int] = {}


def _expect_puppet_error(fn: Any) -> None:
    try:
        fn()
        OUTCOMES["ok"] = OUTCOMES.get("ok", 0) + 1
    except PuppetError as exc:
        OUTCOMES[type(exc).__name__] = OUTCOMES.get(type(exc).__name__, 0) + 1


# ------------------------------------------------------------------------------------------------ rig
RIG_DOC = {
    "name": "t",
    "buses": {"main": {"driver": "dynamixel", "protocol": 2, "baud": 1000000}},
    "joints": {
        "base": {"type": "fixed"},
        "a": {"parent": "base", "type": "revolute", "axis": [0, 0, 1], "limits": [-90, 90],
              "servo": {"bus": "main", "id": 1, "model": "XL430-W250", "zero_deg": 180, "ratio": 1.0}},
        "b": {"parent": "a", "type": "ball", "offset": [0.1, 0, 0], "orientation": {"rpy": [0, 0, 90]},
              "dofs": [{"name": "x", "axis": [1, 0, 0], "limits": {"min": -45, "max": 45},
                        "servo": {"bus": "main", "id": 2, "model": "XL330-M288", "direction": -1}},
                       {"name": "y", "axis": [0, 1, 0]}, {"name": "z", "axis": [0, 0, 1]}]},
    },
    "effectors": {"tip": {"joint": "b", "offset": [0.05, 0, 0], "orientation": {"quaternion": [1, 0, 0, 0]}}},
    "poses": {"rest": {"a": 10}},
    "ik": {"rest_pose": "rest"},
    "safety": {"max_velocity": 90, "on_exit": {"pose": "rest", "torque": "hold"}, "watchdog_ms": 500},
}


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def test_the_rig_seed_is_valid(folder: Path) -> None:
    (folder / "rig.yaml").write_text(_dump(RIG_DOC))
    assert puppet.load_rig(folder / "rig.yaml").skeleton.dof_names == ["a", "b.x", "b.y", "b.z"]


@FUZZ
@given(doc=mutated(RIG_DOC))
def test_fuzzed_rig_documents_fail_only_with_puppet_errors(folder: Path, doc: Any) -> None:
    path = folder / "rig.yaml"
    path.write_text(_dump(doc))
    _expect_puppet_error(lambda: puppet.load_rig(path))


@FUZZ
@given(data=text_mutated(_dump(RIG_DOC)))
def test_fuzzed_rig_text_fails_only_with_puppet_errors(folder: Path, data: bytes) -> None:
    path = folder / "rig.yaml"
    path.write_bytes(data)
    _expect_puppet_error(lambda: puppet.load_rig(path))


CALIBRATION_DOC = {"calibration": {"a": {"zero": 2100, "direction": -1}, "b.x": {"zero": 2000}}, "rig": "t"}


@FUZZ
@given(doc=mutated(CALIBRATION_DOC))
def test_fuzzed_calibration_files_fail_only_with_puppet_errors(folder: Path, doc: Any) -> None:
    path = folder / "cal" / "rig.yaml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(_dump(RIG_DOC))
    (folder / "cal" / "rig.calibration.yaml").write_text(_dump(doc))
    _expect_puppet_error(lambda: puppet.load_rig(path))


# --------------------------------------------------------------------------------------------- script
SCRIPT_DOC = {
    "name": "fuzz", "rate": 50, "description": "seed",
    "tracks": [
        {"name": "body", "interp": "ease-in-out", "steps": [
            {"pose": "rest", "duration": 0.2},
            {"joints": {"j1": 10, "j2": -5}, "duration": 0.2, "relative": True},
            {"ik": {"tip": {"offset": [0.0, 0.01, 0], "rpy_offset": [0, 0, 5]}}, "duration": 0.2,
             "interp": "bezier", "handles": [0.2, 0, 0.8, 1]},
            {"repeat": 2, "steps": [{"hold": 0.1}]},
        ]},
        {"name": "layer", "mode": "add", "start": 0.1, "repeat": 2, "keyframes": [
            {"at": 0, "joints": {"j3": 0}}, {"at": 0.2, "joints": {"j3": 5}, "interp": "linear"}]},
        {"name": "dense", "mode": "add", "samples": {"joints": ["j2", "j3"], "values": "0 0 0\n0.1 1 2\n"}},
        {"name": "rated", "samples": {"joints": ["j1"], "rate": 10, "values": "0\n1.5\n3\n"}},
    ],
}


@pytest.fixture(scope="module")
def planar_rig() -> Any:
    return puppet.load_rig(CONFIGS / "rigs" / "seed_planar.yaml")


def _load_and_compile(path: Path, rig: Any) -> None:
    compile_script(load_script(path), rig)


def test_the_script_seed_is_valid(folder: Path, planar_rig: Any) -> None:
    (folder / "s.yaml").write_text(_dump(SCRIPT_DOC))
    timeline = compile_script(load_script(folder / "s.yaml"), planar_rig)
    assert timeline.duration == pytest.approx(0.8)


@FUZZ
@given(doc=mutated(SCRIPT_DOC))
def test_fuzzed_scripts_fail_only_with_puppet_errors(folder: Path, planar_rig: Any, doc: Any) -> None:
    path = folder / "s.yaml"
    path.write_text(_dump(doc))
    _expect_puppet_error(lambda: _load_and_compile(path, planar_rig))


@FUZZ
@given(data=text_mutated(_dump(SCRIPT_DOC)))
def test_fuzzed_script_text_fails_only_with_puppet_errors(folder: Path, planar_rig: Any, data: bytes) -> None:
    path = folder / "s.yaml"
    path.write_bytes(data)
    _expect_puppet_error(lambda: _load_and_compile(path, planar_rig))


# ----------------------------------------------------------------------------------------- follow map
@pytest.fixture(scope="module")
def follow_rigs() -> tuple[Any, Any]:
    return (puppet.load_rig(CONFIGS / "follow" / "armature.yaml"),
            puppet.load_rig(CONFIGS / "rigs" / "marionette.yaml"))


FOLLOW_DOC = yaml.safe_load((CONFIGS / "follow" / "armature-marionette.yaml").read_text())


@FUZZ
@given(doc=mutated(FOLLOW_DOC))
def test_fuzzed_follow_maps_fail_only_with_puppet_errors(folder: Path, follow_rigs: Any, doc: Any) -> None:
    leader, follower = follow_rigs
    path = folder / "f.yaml"
    path.write_text(_dump(doc))
    _expect_puppet_error(lambda: load_follow_map(path, leader.skeleton, follower.skeleton, leader.name,
                                                 follower.name))


@FUZZ
@given(data=text_mutated(_dump(FOLLOW_DOC)))
def test_fuzzed_follow_map_text_fails_only_with_puppet_errors(folder: Path, follow_rigs: Any, data: bytes) -> None:
    leader, follower = follow_rigs
    path = folder / "f.yaml"
    path.write_bytes(data)
    _expect_puppet_error(lambda: load_follow_map(path, leader.skeleton, follower.skeleton))


# ------------------------------------------------------------------------------------------ mocap map
MOCAP_DOCS = [yaml.safe_load((CONFIGS / "mocap" / name).read_text()) for name in ("wave.map.yaml", "wave.ik.yaml")]
CLIP = wave_clip(4)


@pytest.fixture(scope="module")
def marionette() -> Any:
    return puppet.load_rig(CONFIGS / "rigs" / "marionette.yaml")


@FUZZ
@given(doc=st.sampled_from(MOCAP_DOCS).flatmap(mutated))
def test_fuzzed_mocap_maps_fail_only_with_puppet_errors(folder: Path, marionette: Any, doc: Any) -> None:
    path = folder / "m.yaml"
    path.write_text(_dump(doc))
    _expect_puppet_error(lambda: retarget_clip(CLIP, load_mocap_map(path), marionette, 20.0))


@FUZZ
@given(data=st.sampled_from([_dump(d) for d in MOCAP_DOCS]).flatmap(text_mutated))
def test_fuzzed_mocap_map_text_fails_only_with_puppet_errors(folder: Path, data: bytes) -> None:
    path = folder / "m.yaml"
    path.write_bytes(data)
    _expect_puppet_error(lambda: load_mocap_map(path))


# ------------------------------------------------------------------------------------------------ BVH
BVH_TEXT = dump_bvh(wave_clip(3), digits=2)


@st.composite
def bvh_mutated(draw: Any) -> str:
    """The BVH text with tokens replaced by hostile ones, or lines dropped."""
    lines = BVH_TEXT.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["token", "drop", "dup"]))
        if action == "token":
            words = lines[i].split() or [""]
            j = draw(st.integers(0, len(words) - 1))
            words[j] = draw(st.sampled_from(["nan", "inf", "-1", "0", "1e308", "99999999999", "100000", "{", "}",
                                             "JOINT", "End", "Site", "ROOT", "CHANNELS", "7", "Frames:",
                                             "Frame", "Time:", "Wrotation", "", "x" * 50]))
            lines[i] = " ".join(words)
        elif action == "drop":
            del lines[i]
        else:
            lines.insert(i, lines[i])
    return "\n".join(lines) + "\n"


@FUZZ
@given(text=bvh_mutated())
def test_fuzzed_bvh_fails_only_with_puppet_errors(marionette: Any, text: str) -> None:
    from puppet.puppeteering.mapping import parse_mocap_map

    def run() -> None:
        clip = parse_bvh(text, "f.bvh")
        retarget_clip(clip, parse_mocap_map(MOCAP_DOCS[0]["mocap"], "m.yaml"), marionette, 20.0)
    _expect_puppet_error(run)


def test_the_fuzzers_reached_both_outcomes() -> None:
    """The mutations are not vacuous: some fuzzed files still load, many are refused (after the tests above)."""
    print(OUTCOMES)
    if not OUTCOMES:
        pytest.skip("run with the fuzz tests above")
    refused = sum(n for k, n in OUTCOMES.items() if k != "ok")
    assert OUTCOMES.get("ok", 0) > 0 and refused > 0, OUTCOMES
    assert {"RigError", "ScriptError", "MapError", "BvhError"} <= set(OUTCOMES), OUTCOMES
