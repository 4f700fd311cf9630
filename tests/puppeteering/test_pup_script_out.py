"""`puppet mocap --out`: the retargeted motion as a motion script, replayed by the motion engine."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from puppet.cli import main
from puppet.motion.compile import compile_script
from puppet.motion.player import Player
from puppet.motion.script import load_script
from puppet.puppeteering.script_out import thin_keyframes
from puppet.rig.loader import load_rig

ROOT = Path(__file__).resolve().parents[2]
MOCAP = ROOT / "configs/mocap"


def test_thinning_keeps_linear_interpolation_within_tolerance():
    t = np.linspace(0, 2, 201)
    q = np.stack([np.sin(3 * t), np.where(t < 1, t, 2 - t), np.zeros_like(t)], axis=1)
    keep = thin_keyframes(t, q, 0.01)
    assert keep[0] == 0 and keep[-1] == 200 and len(keep) < 60
    for k in range(q.shape[1]):
        np.testing.assert_allclose(np.interp(t, t[keep], q[keep, k]), q[:, k], atol=0.01 + 1e-12)
    assert 100 in keep  # the corner of the triangle


@pytest.mark.timeout(60)
@pytest.mark.parametrize("map_name", ["wave.map.yaml", "wave.ik.yaml"])
def test_mocap_out_writes_a_script_the_motion_engine_plays_back(tmp_path, capsys, map_name):
    out = tmp_path / "wave.yaml"
    code = main(["mocap", str(ROOT / "configs/rigs/marionette.yaml"), str(MOCAP / "wave.bvh"),
                 "--map", str(MOCAP / map_name), "--out", str(out), "--tolerance", "0.2"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "wrote" in printed and "keyframes" in printed
    script = load_script(out)
    assert script.rig is not None and script.rig.resolve() == (ROOT / "configs/rigs/marionette.yaml").resolve()
    rig = load_rig(script.rig)
    timeline = compile_script(script, rig)
    assert timeline.rate == 50 and timeline.duration == pytest.approx(5.98, abs=0.02)

    # the reference: the same retargeting through the library
    from puppet.puppeteering.bvh import load_bvh
    from puppet.puppeteering.mapping import load_mocap_map
    from puppet.puppeteering.retarget import retarget_clip
    traj = retarget_clip(load_bvh(MOCAP / "wave.bvh"), load_mocap_map(MOCAP / map_name), rig, 50.0).trajectory
    player = Player(timeline, rig.skeleton, rig.rest())
    worst = 0.0
    for t in traj.times:
        frame = player.frame(float(t))
        want = traj.sample(float(t))
        worst = max(worst, max(abs(frame.q[i] - want[d]) for i, d in enumerate(rig.skeleton.dof_names)))
    assert worst <= math.radians(0.2) + 1e-5
    sk = rig.skeleton
    for t in np.linspace(0, timeline.duration, 37):
        assert sk.within_limits(player.frame(float(t)).q, tol=1e-9)


@pytest.mark.timeout(60)
def test_mocap_plays_a_clip_on_the_simulator(tmp_path, capsys):
    from puppet.puppeteering.bvh import save_bvh
    from puppet.puppeteering.clipgen import wave_clip
    clip = tmp_path / "short.bvh"
    save_bvh(wave_clip(90, 1 / 30), clip)
    code = main(["mocap", str(ROOT / "configs/rigs/marionette.yaml"), str(clip), "--map",
                 str(MOCAP / "wave.map.yaml"), "--virtual-time", "--rate", "25"])
    out = capsys.readouterr().out
    assert code == 0
    assert "75 frames at 25 Hz" in out and "played 75 frames" in out


def test_mocap_reports_a_bad_clip(tmp_path, capsys):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n")
    code = main(["mocap", str(ROOT / "configs/rigs/marionette.yaml"), str(bad), "--map",
                 str(MOCAP / "wave.map.yaml"), "--out", str(tmp_path / "x.yaml")])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {bad}:5: HIERARCHY: expected a number for OFFSET of Hips, found '}}'")
