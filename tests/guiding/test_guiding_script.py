"""Guiding tracks in scripts and the rig's guiding: section: clear errors (file, key, line, choices), the
tagged union, point_at / reach by IK on the simulator, and the shipped greeting through `puppet run`."""
from __future__ import annotations

import json
import math
import typing

import numpy as np
import pytest

import puppet
from puppet.cli import main
from puppet.errors import RigError, ScriptError
from puppet.motion import compile_script, load_script, Player
from puppet.motion import guide_specs
from puppet.motion.runner import run_timeline

from guiding_helpers import RIGS, SCRIPTS

HEAD = "rig: {rigs}/animatronic_head.yaml\n"


@pytest.mark.parametrize("track,message", [
    ("{look_at: {point: [1, 0, 0]}, blink: {}}", r"tracks\[0\]: a guiding track has exactly one kind"),
    ("{look_at: {point: [1, 0, 0], effector: nose}}", r"tracks\[0\]\.look_at: give exactly one of point, effector"),
    ("{look_at: {pont: [1, 0, 0]}}", r"tracks\[0\]\.look_at\.pont: unknown key \(valid choices: point, effector"),
    ("{look_at: {point: [1, 0]}}", r"look_at\.point: expected a list of 3 numbers"),
    ("{look_at: {path: [{at: 1, point: [1, 0, 0]}, {at: 0.5, point: [1, 0, 0]}]}}", r"path\[1\]\.at: path times"),
    ("{blink: {interval: [3, 1]}}", r"blink\.interval: expected \[shortest, longest\]"),
    ("{mode: set, blink: {}}", r"tracks\[0\]\.mode: unknown value 'set' \(valid choices: add\)"),
    ("{noise: {frequency: 1}}", r"noise\.joints: missing"),
    ("{saccades: {amplitude: 500}}", r"saccades\.amplitude: must be <= 90"),
    ("{jaw_from_audio: {file: greeting.wav, follower: peak}}",
     r"follower: unknown value 'peak' \(valid choices: rms, onset\)"),
])
def test_bad_guiding_tracks_are_refused_with_key_and_line(write_script, track, message) -> None:
    path = write_script(HEAD + f"tracks:\n  - {track}\n".replace("greeting.wav", str(SCRIPTS / "greeting.wav")))
    with pytest.raises(ScriptError, match=message) as info:
        load_script(path)
    assert str(path) in str(info.value) and ":3:" in str(info.value)


@pytest.mark.parametrize("track,message", [
    ("{look_at: {effector: tail}}",
     r"unknown effector 'tail' of rig 'animatronic_head' \(valid choices: chin, gaze, nose"),
    ("{noise: {joints: {nek.pan: 2}}}", r"noise\.joints\.nek\.pan: unknown DoF 'nek.pan'"),
    ("{reach: {effector: chin, point: [0.1, 0, 0.1], posture: slouch}}", r"unknown pose 'slouch'"),
    ("{saccades: {dofs: [eyes.pan, nope]}}", r"saccades\.dofs: unknown DoF 'nope'"),
])
def test_names_are_checked_against_the_rig(write_script, head, track, message) -> None:
    with pytest.raises(ScriptError, match=message):
        compile_script(load_script(write_script(HEAD + f"tracks:\n  - {track}\n")), head)


def test_look_at_on_a_rig_without_a_gaze_section_says_what_to_add(write_script) -> None:
    rig = puppet.load_rig(RIGS / "so101_arm.yaml")
    path = write_script("tracks:\n  - {look_at: {point: [1, 0, 0]}}\n")
    with pytest.raises(ScriptError, match=r"look_at: rig 'so101_arm' has no guiding\.gaze section"):
        compile_script(load_script(path), rig)


@pytest.mark.parametrize("edit,message", [
    (("weight: 0.6}", "weight: 0}"), None),
    (("weight: 0.6}", "weight: 0}", "weight: 0.4,", "weight: 0,"), r"guiding\.gaze\.chain: the stage weights sum to 0"),
    (("{pan: neck.pan, tilt: neck.tilt,", "{pan: eyes.pan, tilt: neck.tilt,"),
     r"chain\[1\]\.pan: DoF 'eyes.pan' is in two stages"),
    (("eye: eyes ", "eye: eyez "), r"guiding\.gaze\.eye: unknown value 'eyez'"),
    (("{eye: left_eye, pan: left_eye}", "{eye: left_eye, pan: neck.pan}"),
     r"vergence\[0\]\.pan: DoF 'neck.pan' is already"),
    (("blink: {upper_lid: 15,", "blink: {upper_lid: 45,"), r"guiding\.blink\.upper_lid: closed value 45 is outside"),
    (("  jaw: jaw\n", "  jaw: jawz\n"), r"guiding\.jaw: unknown value 'jawz' \(valid choices: neck.pan"),
    (("  jaw: jaw\n", "  jaw: jaw\n  mouth: 1\n"), r"guiding\.mouth: unknown key \(valid choices: gaze, blink, jaw\)"),
])
def test_the_rig_guiding_section_is_validated(tmp_path, edit, message) -> None:
    text = (RIGS / "animatronic_head.yaml").read_text()
    for old, new in zip(edit[::2], edit[1::2]):
        assert old in text
        text = text.replace(old, new, 1)
    p = tmp_path / "head.yaml"
    p.write_text(text)
    if message is None:                               # one stage with weight 0 is fine: the neck takes it all
        rig = puppet.load_rig(p)
        assert rig.guiding.gaze.stages[0].weight == 0 and rig.guiding.gaze.stages[1].weight == 1
        return
    with pytest.raises(RigError, match=message) as info:
        puppet.load_rig(p)
    assert str(p) in str(info.value)


def test_every_guiding_kind_is_one_class_of_the_union() -> None:
    classes = typing.get_args(guide_specs.GuideSpec)
    assert sorted(c.kind for c in classes) == sorted(guide_specs.GUIDE_KINDS)


def test_point_at_aims_the_nose_by_ik(write_script, head) -> None:
    path = write_script(HEAD + "duration: 3\ntracks:\n"
                        "  - {name: p, point_at: {effector: nose, point: [0.6, 0.3, 0.4]}}\n")
    tl = compile_script(load_script(path), head)
    frames = Player(tl, head.skeleton, head.rest()).frames()
    T = head.skeleton.frame(frames[-1].q, "nose")
    d = np.array([0.6, 0.3, 0.4]) - T[:3, 3]
    assert math.degrees(math.acos(T[:3, 0] @ d / np.linalg.norm(d))) < 0.5
    assert all(f.ik is not None and f.ik.converged for f in frames)      # every frame, the turn included
    # it turned no faster than its speed (90 deg/s by default)
    R = [head.skeleton.frame(f.q, "nose")[:3, 0] for f in frames]
    step = [math.degrees(math.acos(min(1.0, float(a @ b)))) for a, b in zip(R, R[1:])]
    assert max(step) <= 90 / 50 * 1.1


@pytest.mark.timeout(60)
def test_reach_moves_the_tool_with_a_posture_preference(write_script) -> None:
    rig = puppet.load_rig(RIGS / "so101_arm.yaml")
    target = [0.22, 0.08, 0.12]
    path = write_script("rig: {rigs}/so101_arm.yaml\nduration: 2.5\ntracks:\n"
                        f"  - {{name: r, reach: {{effector: tool, point: {target}, posture: ready, move: 1.5}}}}\n")
    tl = compile_script(load_script(path), rig)
    with puppet.connect(rig, virtual_time=True) as live:
        log = run_timeline(tl, rig, live)
        q = rig.rest().copy()
        for d, v in live.read_positions().items():
            q[rig.skeleton.index(d)] = v
    assert np.linalg.norm(rig.skeleton.frame(q, "tool")[:3, 3] - target) < 0.004
    assert all(c is not False for c in log.ik_converged)


@pytest.mark.timeout(120)
def test_the_greeting_runs_clean_through_puppet_run(tmp_path, capsys) -> None:
    stats = tmp_path / "g.json"
    rc = main(["run", str(SCRIPTS / "greeting.yaml"), "--fast", "--no-plot", "--stats", str(stats), "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0, out
    s = json.loads(stats.read_text())
    assert s["deadline_misses"] == 0 and s["clamped_frames"] == 0 and s["slew_limited_frames"] == 0
    assert not s["too_fast_for_servo"]
    assert "audio: not played in virtual time (--fast)" in out


def test_a_bad_guiding_track_exits_2_without_a_traceback(write_script, capsys) -> None:
    path = write_script(HEAD + "tracks:\n  - {blink: {interval: [3, 1]}}\n")
    assert main(["run", str(path), "--fast", "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "blink.interval" in err and "Traceback" not in err
