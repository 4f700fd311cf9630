"""Fuzz: a script of every guiding kind with one value replaced by anything YAML can hold loads, compiles
and plays a few frames, or fails with a PuppetError (never another exception)."""
from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from puppet.errors import PuppetError
from puppet.motion import Player, compile_script, load_script

from guiding_helpers import SCRIPTS

DOC: dict[str, Any] = {
    "rate": 50, "duration": 1.0,
    "tracks": [
        {"name": "look", "look_at": {"path": [{"at": 0, "point": [0.8, 0.2, 0.3]},
                                              {"at": 0.5, "point": [0.6, -0.2, 0.1], "interp": "linear"}]}},
        {"name": "watch", "start": 0.5, "duration": 0.3, "look_at": {"effector": "chin", "vergence": False}},
        {"name": "point", "start": 0.8, "point_at": {"effector": "nose", "point": [1, 0, 0.2], "speed": 60}},
        {"name": "blink", "blink": {"interval": [0.2, 0.5], "close_ms": 50, "seed": 1}},
        {"name": "sac", "saccades": {"interval": [0.1, 0.3], "amplitude": 2, "dofs": ["eyes.pan", "eyes.tilt"]}},
        {"name": "br", "breathe": {"period": 1.0, "joints": {"neck.tilt": 2}}},
        {"name": "nz", "noise": {"joints": {"neck.pan": 1}, "octaves": 3, "fade": 0.2}},
        {"name": "jaw", "jaw_from_audio": {"file": str(SCRIPTS / "greeting.wav"), "open": 20, "gain": 2}},
    ],
}
VALUES = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                   st.text(max_size=8), st.lists(st.floats(-10, 10), max_size=4),
                   st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


PATHS = _paths(DOC)


def test_the_seed_plays(head, tmp_path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(DOC))
    tl = compile_script(load_script(p), head)
    frames = Player(tl, head.skeleton, head.rest()).frames()
    assert all(np.all(np.isfinite(f.q)) for f in frames)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(where=st.sampled_from(PATHS), value=VALUES)
def test_one_bad_value_is_a_puppet_error_or_plays(head, tmp_path, where, value) -> None:
    doc = copy.deepcopy(DOC)
    node = doc
    for k in where[:-1]:
        node = node[k]
    node[where[-1]] = value
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(doc))
    try:
        tl = compile_script(load_script(p), head)
        frames = Player(tl, head.skeleton, head.rest()).frames()
    except PuppetError:
        return
    assert all(np.all(np.isfinite(f.q)) for f in frames)
    assert all(head.skeleton.within_limits(head.skeleton.clip(f.q)) for f in frames)


@pytest.mark.parametrize("bad", ["nan", "inf", "-inf"])
def test_non_finite_numbers_are_refused(head, tmp_path, bad) -> None:
    p = tmp_path / "s.yaml"
    p.write_text(f"tracks:\n  - {{look_at: {{point: [{bad}, 0, 0]}}}}\n".replace("nan", ".nan").replace("inf", ".inf"))
    with pytest.raises(PuppetError, match="finite"):
        load_script(p)
