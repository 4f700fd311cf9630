"""Dense keyframes stored compactly: the ``samples:`` table (puppet.motion.samples) plays exactly like the
same keyframes written as a ``keyframes:`` list with linear interpolation, its errors name the row's own
line, it counts against the keyframe budget, and ``puppet mocap --out`` writes it for long clips."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from puppet import limits
from puppet.errors import PuppetError, ScriptError
from puppet.motion import compile_script, load_script
from puppet.motion.player import Player
from puppet.puppeteering.retarget import Trajectory
from puppet.puppeteering.script_out import keyframe_count, trajectory_script, write_script as write_out

TABLE = """rig: {rigs}/seed_planar.yaml
rate: 20
tracks:
  - name: t
    samples:
      joints: [j1, j2]
      values: |
        0.0 0 0
        0.3 12 -6
        1.0 40 0
"""
KEYS = """rig: {rigs}/seed_planar.yaml
rate: 20
tracks:
  - name: t
    interp: linear
    keyframes:
      - {at: 0.0, joints: {j1: 0, j2: 0}}
      - {at: 0.3, joints: {j1: 12, j2: -6}}
      - {at: 1.0, joints: {j1: 40, j2: 0}}
"""


def _frames(path: Path, rig) -> np.ndarray:
    tl = compile_script(load_script(path), rig)
    player = Player(tl, rig.skeleton, rig.skeleton.neutral())
    return np.array([player.frame(float(t)).q for t in tl.times()])


def test_a_table_plays_exactly_as_its_linear_keyframes(write_script, planar) -> None:
    table = _frames(write_script(TABLE, "a.yaml"), planar)
    keys = _frames(write_script(KEYS, "b.yaml"), planar)
    assert table.shape == keys.shape == (21, planar.skeleton.n)
    np.testing.assert_allclose(table, keys, atol=1e-12)
    # by hand: at 0.15 s half-way to the second row; at 0.65 s half-way between rows 2 and 3
    j1, j2 = planar.skeleton.index("j1"), planar.skeleton.index("j2")
    assert math.degrees(table[3, j1]) == pytest.approx(6.0) and math.degrees(table[3, j2]) == pytest.approx(-3.0)
    assert math.degrees(table[13, j1]) == pytest.approx(26.0)


def test_a_table_at_a_rate_an_additive_layer_a_late_start_and_a_loop(write_script, planar) -> None:
    text = ("rig: {rigs}/seed_planar.yaml\nrate: 10\nduration: 2\ntracks:\n"
            "  - name: base\n    samples:\n      joints: [j1]\n      values: |\n        0.5 10\n        1.0 20\n"
            "  - name: wobble\n    mode: add\n    loop: true\n    samples:\n      joints: [j1]\n      rate: 4\n"
            "      values: |\n        0\n        2\n        0\n")
    q = np.degrees(_frames(write_script(text), planar)[:, planar.skeleton.index("j1")])
    t = np.arange(21) / 10
    base = 20 * np.minimum(t, 1.0)                 # from where the puppet is (0) to 10 at 0.5 s, 20 at 1 s, held
    wobble = 2 * (1 - np.abs(t % 0.5 - 0.25) / 0.25)   # rows 0, 2, 0 at 0, 0.25, 0.5 s, looping
    np.testing.assert_allclose(q, base + wobble, atol=1e-9)


def test_a_table_track_can_be_included(write_script, planar) -> None:
    write_script(TABLE.replace("rig: {rigs}/seed_planar.yaml\n", ""), "inner.yaml")
    path = write_script("rig: {rigs}/seed_planar.yaml\nrate: 20\ntracks:\n  - include: inner.yaml\n    start: 1\n")
    tl = compile_script(load_script(path), planar)
    assert tl.duration == pytest.approx(2.0) and tl.tracks[0].name == "inner.t"


BAD = [   # (the table's rows start at line 7, below `values: |` on line 6)
    ("      values: |\n        0.0 0 0\n        0.5 1\n", 8, "tracks[0].samples.values[1]: row has 2 numbers, "
     "expected 3 (the time [s], then the joint values)"),
    ("      values: |\n        0.0 0 0\n\n        0.5 1 x2\n", 9, "values[1]: column 3: 'x2' is not a number"),
    ("      values: |\n        0.0 0 nan\n", 7, "values[0]: NaN or inf in this row"),
    ("      values: |\n        0.0 0 0\n        0.5 1 1\n        0.5 2 2\n", 9,
     "values[2]: row times must increase (0.5 s after 0.5 s)"),
    ("      values: |\n        -1 0 0\n", 7, "values[0]: time -1 s is negative"),
    ("      values: [[0, 1, 2]]\n", 6, "values: expected a block of rows (`values: |`"),
    ("      values: |\n\n", 6, "values: empty: a samples table needs at least one row"),
    ("      rate: 0\n      values: |\n        0 0\n", 6, "rate: must be >= 0.001"),
    ("      rate: 10\n      values: |\n        0 0\n        1\n", 9, "values[1]: row has 1 numbers, expected 2 "
     "(the joint values)"),
]


@pytest.mark.parametrize("tail,line,message", BAD, ids=[b[2][:30] for b in BAD])
def test_bad_tables_name_the_row_and_its_line(write_script, tail: str, line: int, message: str) -> None:
    head = "rate: 20\ntracks:\n  - name: t\n    samples:\n      joints: [j1, j2]\n"
    path = write_script(head + tail)
    with pytest.raises(ScriptError) as info:
        load_script(path)
    assert message in str(info.value)
    assert f"s.yaml:{line}:" in str(info.value)


def test_table_names_checked_against_the_rig_and_interp_is_linear(write_script, planar) -> None:
    path = write_script(TABLE.replace("[j1, j2]", "[j1, elbow]"))
    with pytest.raises(ScriptError, match=r"s.yaml:6: tracks\[0\]\.samples\.joints: unknown DoF 'elbow'.*j1, j2"):
        compile_script(load_script(path), planar)
    path = write_script(TABLE.replace("  - name: t\n", "  - name: t\n    interp: catmull-rom\n"))
    with pytest.raises(ScriptError, match=r"interp: unknown value 'catmull-rom' \(valid choices: linear\)"):
        load_script(path)
    path = write_script(TABLE.replace("[j1, j2]", "[j1, j1]"))
    with pytest.raises(ScriptError, match=r"duplicate DoF names \['j1'\]"):
        load_script(path)
    path = write_script(TABLE + "    steps: [{hold: 1}]\n")
    with pytest.raises(ScriptError, match="exactly one of 'steps', 'keyframes' or 'samples'"):
        load_script(path)


def test_rows_count_against_the_keyframe_budget_before_they_are_read(write_script, monkeypatch) -> None:
    monkeypatch.setattr(limits, "MAX_KEYFRAMES", 5)
    rows = "".join(f"        {k / 10} 0 0\n" for k in range(6))
    path = write_script("rate: 20\ntracks:\n  - name: t\n    samples:\n      joints: [j1, j2]\n"
                        "      values: |\n" + rows)
    with pytest.raises(ScriptError, match=r"s.yaml:6: tracks\[0\]\.samples\.values: the script has more than 5 "
                                          r"keyframes .*this table adds 6 rows"):
        load_script(path)
    monkeypatch.setattr(limits, "MAX_KEYFRAMES", 6)
    assert load_script(path).tracks[0].samples.values.shape == (6, 2)


def _trajectory(n: int, rate: float) -> Trajectory:
    t = np.arange(n) / rate
    q = np.stack([np.sin(t * 3.1) * 0.8, np.cos(t * 1.7) * 0.4, 0.01 * t], axis=1)
    return Trajectory(("j1", "j2", "j3"), t, q)


@pytest.mark.parametrize("tolerance,rate_form", [(math.radians(0.1), False), (1e-9, True)])
def test_mocap_output_as_a_table_reads_back_exactly(tmp_path: Path, planar, tolerance: float,
                                                    rate_form: bool) -> None:
    traj = _trajectory(400, 50.0)
    rot = planar.skeleton.rotational
    rig = str(Path(planar.path).resolve())
    listed = trajectory_script(traj, rot, name="a", rate=50.0, rig=rig, tolerance=tolerance, table=False)
    table = trajectory_script(traj, rot, name="b", rate=50.0, rig=rig, tolerance=tolerance)
    assert "samples" in table["tracks"][0] and "keyframes" in listed["tracks"][0]
    assert ("rate" in table["tracks"][0]["samples"]) is rate_form               # every sample kept: no time column
    assert keyframe_count(table["tracks"][0]) == keyframe_count(listed["tracks"][0]) >= 100
    for name, script in (("a.yaml", listed), ("b.yaml", table)):
        write_out(tmp_path / name, script)
    assert yaml.safe_load((tmp_path / "b.yaml").read_text()) == table          # plain YAML, any loader
    assert (tmp_path / "b.yaml").stat().st_size < 0.6 * (tmp_path / "a.yaml").stat().st_size   # (names 2 chars)
    np.testing.assert_allclose(_frames(tmp_path / "b.yaml", planar), _frames(tmp_path / "a.yaml", planar),
                               atol=1e-12)


FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
CELLS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10**30, 10**30).map(str),
                  st.sampled_from(["", "x", "-", "1e999", "0x10", "1_0", "#", ":", "- 1", "[1]", "~", "\t"]))


@FUZZ
@given(rows=st.lists(st.lists(CELLS, max_size=5), max_size=6), rate=st.sampled_from(["", "      rate: 50\n"]))
def test_fuzzed_tables_fail_only_with_puppet_errors(tmp_path: Path, planar, rows, rate) -> None:
    body = "".join("        " + " ".join(r) + "\n" for r in rows)
    path = tmp_path / "f.yaml"
    path.write_text("rate: 20\ntracks:\n  - name: t\n    samples:\n      joints: [j1, j2]\n" + rate
                    + "      values: |\n" + body)
    try:
        compile_script(load_script(path), planar)
    except PuppetError:
        pass
