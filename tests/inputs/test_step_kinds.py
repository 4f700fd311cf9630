"""Script step kinds are one tagged union dispatched in one place (``compile._step``)."""
from __future__ import annotations

import shutil
import typing
from pathlib import Path

import numpy as np
import pytest

import puppet
from puppet.motion import compile_script, load_script
from puppet.motion.script import STEP_KINDS, HoldStep, IkStep, JointsStep, PoseStep, StepSpec

ROOT = Path(__file__).resolve().parents[2]
PLANAR = ROOT / "configs" / "rigs" / "seed_planar.yaml"


def test_the_union_has_one_class_per_kind_tagged_by_its_yaml_key():
    classes = typing.get_args(StepSpec)
    assert classes == (PoseStep, JointsStep, IkStep, HoldStep)
    assert [c.kind for c in classes] == ["pose", "joints", "ik", "hold"]
    assert set(STEP_KINDS) == {c.kind for c in classes} | {"repeat", "include"}


def test_each_kind_parses_to_its_class_and_compiles(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("steps:\n  - {pose: seed, duration: 0.5}\n  - {joints: {j1: 10}, relative: true}\n"
                    "  - {ik: {tip: {offset: [0, 0.01, 0]}}}\n  - hold: 0.25\n")
    script = load_script(path)
    steps = script.tracks[0].steps
    assert [type(s) for s in steps] == [PoseStep, JointsStep, IkStep, HoldStep]
    rig = puppet.load_rig(PLANAR)
    compiled = compile_script(script, rig).tracks[0].steps
    pose = rig.pose("seed")
    assert compiled[0].joints == {i: pytest.approx(float(v)) for i, v in enumerate(pose)}    # a pose: every DoF
    assert compiled[0].releases == frozenset(e.name for e in rig.skeleton.effectors)
    assert compiled[1].joints == {0: pytest.approx(np.radians(10))} and compiled[1].relative
    assert set(compiled[2].targets) == {"tip"} and compiled[2].chain
    assert not compiled[3].joints and not compiled[3].targets and compiled[3].duration == 0.25


def test_a_type_checker_flags_a_kind_without_a_branch(tmp_path):
    """Drop the HoldStep branch from a copy of compile.py: mypy reports the assert_never call."""
    api = pytest.importorskip("mypy.api")
    source = (ROOT / "puppet" / "motion" / "compile.py").read_text()
    branch = "        case HoldStep():\n            return Step(s.duration, s.segment)\n"
    assert branch in source
    pkg = tmp_path / "puppet"
    shutil.copytree(ROOT / "puppet", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    # the unchanged copy first: clean; its cache (numpy and the rest of puppet, in tmp) makes the second
    # run re-check only compile.py, whose text changed
    args = ["--follow-imports=silent", "--ignore-missing-imports", "--cache-dir", str(tmp_path / "mypy-cache"),
            "--python-version", "3.11", str(pkg / "motion" / "compile.py")]
    out, _, status = api.run(args)
    assert status == 0, out
    (pkg / "motion" / "compile.py").write_text(source.replace(branch, ""))
    out, _, status = api.run(args)
    assert status == 1 and 'Argument 1 to "assert_never" has incompatible type "HoldStep"' in out, out
