"""Motion scripts: YAML format -> validated specs -> timelines of layered tracks -> whole-body frames.

``load_script(path)`` parses and validates a script, ``compile_script(script, rig)`` checks its names
against a rig and converts to SI, ``Player`` evaluates frames (layering, IK), ``run_timeline`` plays
them on a live rig through the safety layer and ``summarize`` builds the report. See ``docs/motion.md``.
"""
from __future__ import annotations

from pathlib import Path

from puppet.errors import ScriptError
from puppet.motion.compile import compile_script
from puppet.motion.interp import EASINGS, METHODS, Curve, Segment, cubic_bezier, easing
from puppet.motion.player import Frame, Player
from puppet.motion.script import Script, load_script
from puppet.motion.timeline import Timeline
from puppet.rig.model import Rig

__all__ = ["load_script", "compile_script", "Script", "Timeline", "Player", "Frame", "Curve", "Segment",
           "EASINGS", "METHODS", "cubic_bezier", "easing", "load_timeline"]


def load_timeline(path: str | Path, rig: Rig | None = None) -> tuple[Timeline, Rig]:
    """Load a script and compile it: ``(timeline, rig)``; the rig is loaded from the script's ``rig``
    key (relative to the script) unless given. Raises ``ScriptError`` when neither names a rig."""
    from puppet.rig.loader import load_rig

    script = load_script(path)
    if rig is None:
        if script.rig is None:
            raise ScriptError(str(path), "rig", "the script names no rig: add 'rig: PATH' (relative to the "
                              "script) or pass --rig")
        rig = load_rig(script.rig)
    return compile_script(script, rig), rig
