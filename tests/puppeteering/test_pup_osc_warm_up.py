"""OSC ``live``: the compiled IK kernel is loaded before the first frame streams (an effector message
must not load or compile it while frames go out), with the solver's backend, and not for a custom solver."""
from __future__ import annotations

from pathlib import Path

import pytest

from puppet.kinematics import backend
from puppet.puppeteering.osc import OscCommands, run_live
from puppet.rig.loader import load_rig

ROOT = Path(__file__).resolve().parents[2]


class _Live:
    """The stream of a LiveRig: records when the first frame asks for its targets."""

    def __init__(self, events: list[str]) -> None:
        self.events = events

    def stream(self, source, rate, read_back=True, on_frame=None):
        self.events.append("frame")
        assert source(0.0) is not None
        return "stats"


@pytest.fixture(scope="module")
def rig():
    return load_rig(ROOT / "configs/rigs/marionette.yaml")


def test_run_live_loads_the_ik_kernel_before_the_first_frame(rig, monkeypatch) -> None:
    events: list[str] = []
    monkeypatch.setattr(backend, "warm_up", lambda choice="auto": events.append(f"warm_up {choice}") or 0.0)
    assert run_live(_Live(events), OscCommands(rig), rate=50.0) == "stats"
    assert events == ["warm_up auto", "frame"]
    events.clear()
    run_live(_Live(events), OscCommands(rig, backend="numpy"), rate=50.0)
    assert events == ["warm_up numpy", "frame"]


def test_a_custom_solver_loads_nothing(rig, monkeypatch) -> None:
    events: list[str] = []
    monkeypatch.setattr(backend, "warm_up", lambda choice="auto": events.append("warm_up") or 0.0)
    run_live(_Live(events), OscCommands(rig, solve=lambda *a, **k: None), rate=50.0)
    assert events == ["frame"]


def test_warm_up_really_loads_the_kernel(rig) -> None:
    if not backend.available():
        pytest.skip("numba is not importable: the numpy path has nothing to load")
    OscCommands(rig).warm_up()
    assert backend._state.get("warm") is backend.kernel("auto")
