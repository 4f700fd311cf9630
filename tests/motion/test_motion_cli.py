"""The CLI: every shipped script runs on the simulator (--fast), stats/plot/render files, error exits."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from puppet.cli import main

ROOT = Path(__file__).resolve().parents[2]
RIGS = ROOT / "configs" / "rigs"
SCRIPTS = ROOT / "configs" / "scripts"

SHIPPED = sorted(SCRIPTS.glob("*.yaml"))


def test_there_are_shipped_scripts_for_every_shipped_rig() -> None:
    from puppet.motion import load_script
    rigs = {load_script(p).rig.resolve().name for p in SHIPPED}
    assert {"marionette.yaml", "so101_arm.yaml", "animatronic_head.yaml", "seed_planar.yaml"} <= rigs
    names = {p.stem for p in SHIPPED}
    assert {"wave", "nod", "look_around", "marionette_routine"} <= names


@pytest.mark.timeout(120)
@pytest.mark.parametrize("script", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_script_runs_on_the_simulator(script: Path, tmp_path: Path, capsys) -> None:
    stats_path = tmp_path / "stats.json"
    assert main(["run", str(script), "--fast", "--no-plot", "--quiet", "--stats", str(stats_path)]) == 0
    out = capsys.readouterr().out
    assert "frames over" in out and "deadline miss" in out
    stats = json.loads(stats_path.read_text())
    assert stats["frames"] > 10 and not stats["interrupted"]
    assert stats["deadline_misses"] == 0
    assert stats["ik_failures"] == 0
    assert stats["clamped_frames"] == 0
    assert stats["too_fast_for_servo"] == []
    assert stats["achieved_rate_hz"] == pytest.approx(stats["rate_hz"], rel=0.02)


@pytest.mark.timeout(60)
def test_run_writes_the_plot(tmp_path: Path, capsys) -> None:
    pytest.importorskip("matplotlib")
    out = tmp_path / "report.png"
    assert main(["run", str(SCRIPTS / "so101_pick.yaml"), "--fast", "--plot", str(out), "--quiet"]) == 0
    assert out.stat().st_size > 10_000
    assert f"plot: {out}" in capsys.readouterr().out


@pytest.mark.timeout(60)
def test_render_pose_and_animation(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    png, gif = tmp_path / "m.png", tmp_path / "n.gif"
    assert main(["render", str(RIGS / "marionette.yaml"), "--pose", "t_pose", "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert main(["render", str(RIGS / "animatronic_head.yaml"), str(SCRIPTS / "nod.yaml"), "--out", str(gif),
                 "--fps", "2"]) == 0
    assert gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    last = tmp_path / "square.png"                 # a script to PNG: the last frame and the target paths
    assert main(["render", str(RIGS / "seed_planar.yaml"), str(SCRIPTS / "planar_square.yaml"),
                 "--out", str(last)]) == 0
    assert last.stat().st_size > 10_000


def test_bad_script_exits_2_with_its_message(write_script, capsys) -> None:
    path = write_script("rig: {rigs}/seed_planar.yaml\nsteps:\n  - {joints: {elbow: 3}}\n")
    assert main(["run", str(path), "--fast", "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert f"error: {path}:3: steps[0].joints.elbow: unknown DoF 'elbow'" in err
    assert "(valid choices: j1, j2, j3)" in err


def test_script_without_rig_needs_one(write_script, capsys) -> None:
    path = write_script("steps:\n  - {joints: {j1: 3}}\n")
    assert main(["run", str(path), "--fast", "--no-plot"]) == 2
    assert "the script names no rig" in capsys.readouterr().err
    assert main(["run", str(path), "--rig", str(RIGS / "seed_planar.yaml"), "--fast", "--no-plot"]) == 0


@pytest.mark.timeout(60)
def test_record_then_play_from_the_cli(tmp_path: Path, capsys) -> None:
    out = tmp_path / "take.yaml"
    assert main(["record", str(RIGS / "seed_planar.yaml"), str(out), "--duration", "0.3", "--rate", "10"]) == 0
    assert out.is_file() and "keyframes" in out.read_text()
    assert main(["play", str(out), "--fast", "--no-plot"]) == 0
    assert "frames over" in capsys.readouterr().out
