"""The public names of puppet.motion import and are what the docs say."""
from __future__ import annotations


def test_star_import() -> None:
    ns: dict = {}
    exec("from puppet.motion import *", ns)
    for name in ("load_script", "compile_script", "load_timeline", "Player", "Timeline", "Curve", "EASINGS"):
        assert name in ns


def test_the_format_example_in_the_docs_is_valid(tmp_path) -> None:
    from pathlib import Path

    from puppet.motion import load_timeline
    from puppet.motion.player import Player

    root = Path(__file__).resolve().parents[2]
    doc = (root / "docs" / "motion.md").read_text()
    block = "name: wave" + doc.split("```yaml\nname: wave", 1)[1].split("```", 1)[0]
    block = block.replace("../rigs/marionette.yaml", str(root / "configs/rigs/marionette.yaml"))
    block = block.replace("include: breathing.yaml", f"include: {root / 'configs/scripts/breathing.yaml'}")
    (tmp_path / "gesture.yaml").write_text("steps:\n  - {joints: {left_elbow: -50}, duration: 0.5}\n")
    (tmp_path / "example.yaml").write_text(block)
    tl, rig = load_timeline(tmp_path / "example.yaml")
    frames = Player(tl, rig.skeleton, rig.rest()).frames()
    assert tl.duration == 12 and len(tl.tracks) == 4
    assert all(f.ik.converged for f in frames if f.ik is not None)
