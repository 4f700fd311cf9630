"""`puppet render` evaluates an IK script ahead (``plan_frames``, as `puppet run` does): the same frames as
the per-frame ``Player`` at the render's frame times."""
from __future__ import annotations

import numpy as np
import pytest

from puppet.cli import main
from puppet.cli.motion_commands import render_frames
from puppet.motion import load_timeline
from puppet.motion.player import Player

from motion_helpers import RIGS, SCRIPTS, assert_same_frames


@pytest.mark.parametrize("script, fps", [("so101_pick", 15.0), ("planar_square", 15.0),
                                         ("marionette_routine", 7.0)])
def test_render_frames_are_the_per_frame_players(script, fps) -> None:
    timeline, rig = load_timeline(SCRIPTS / f"{script}.yaml", None)
    assert timeline.effectors                                   # an IK script
    q = rig.rest()
    got = render_frames(timeline, rig, q, fps)
    times = np.append(np.arange(0.0, timeline.duration, 1.0 / fps), timeline.duration)
    want = Player(load_timeline(SCRIPTS / f"{script}.yaml", None)[0], rig.skeleton, q).frames(times)
    assert len(got) == len(want) == len(times)
    assert_same_frames(want, got, rig.skeleton)


def test_render_of_a_script_without_ik_is_the_players() -> None:
    timeline, rig = load_timeline(SCRIPTS / "wave.yaml", None)
    assert not timeline.effectors
    got = render_frames(timeline, rig, rig.rest(), 10.0)
    want = Player(timeline, rig.skeleton, rig.rest()).frames(
        np.append(np.arange(0.0, timeline.duration, 0.1), timeline.duration))
    assert [f.t for f in got] == [f.t for f in want]
    assert all(np.array_equal(a.q, b.q) for a, b in zip(got, want))


def test_render_cli_draws_an_ik_script(tmp_path, capsys) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "pick.png"
    rc = main(["render", str(RIGS / "so101_arm.yaml"), str(SCRIPTS / "so101_pick.yaml"), "--out", str(out)])
    printed = capsys.readouterr().out
    assert rc == 0, printed
    assert out.stat().st_size > 1000 and "frames over" in printed
