"""Bring-up fixtures: a factory-state line built from the ``firmware_sim`` API (every servo of a rig at ID 1
and its family's factory baud, none connected until ``plug``). When ``puppet sim RIG --factory`` lands, the
end-to-end tests in ``test_bringup_e2e_factory_sim.py`` drive that instead; this fixture stays test-only."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RIGS = ROOT / "configs" / "rigs"


class FactoryLine:
    """The servos of a rig's bus, fresh from the box: all ID 1 at the family's factory baud, shafts at
    distinct positions, none connected. ``plug(dof)`` connects one servo to the line, ``unplug(dof)`` takes
    it off (an unplugged servo neither hears nor answers)."""

    def __init__(self, fs, rig, bus: str = "") -> None:
        from puppet.servos.protocols import family_of
        bus = bus or next(iter(rig.buses))
        self.rig = rig
        self.servos = list(rig.servos_on(bus))
        fams = {family_of(s.model).factory_baud for s in self.servos}
        assert len(fams) == 1, "one factory baud per line"
        self.factory_baud = fams.pop()
        entries = []
        for i, s in enumerate(self.servos):
            lo, hi = s.model.position
            entries.append((s.model.name, 1, {"present_position": (lo + hi) // 2 - 300 + 97 * i}))
        self.sim = fs.SimBus(entries, baud=self.factory_baud)
        self.by_dof = {s.dof: self.sim.servos[i] for i, s in enumerate(self.servos)}
        for srv in self.sim.servos:
            srv.silent = True
        self.url = self.sim.url

    def plug(self, dof: str) -> None:
        self.by_dof[dof].silent = False

    def unplug(self, dof: str) -> None:
        self.by_dof[dof].silent = True

    def plug_all(self) -> None:
        for srv in self.sim.servos:
            srv.silent = False

    def state(self, dof: str) -> tuple[int, int, int]:
        """(ID, baud register, return delay register) of the servo for ``dof`` (read past the protocol)."""
        srv = self.by_dof[dof]
        return srv.read("id"), srv.read("baud_rate"), srv.read("return_delay_time")

    def close(self) -> None:
        self.sim.close()


@pytest.fixture
def factory_line(fs):
    """factory_line(rig_path, bus='') -> FactoryLine; closed at teardown."""
    from puppet.rig.loader import load_rig
    made: list[FactoryLine] = []

    def make(rig_path, bus: str = "") -> FactoryLine:
        line = FactoryLine(fs, load_rig(rig_path, calibration=False), bus)
        made.append(line)
        return line
    yield make
    for line in made:
        line.close()


@pytest.fixture
def rig_copy(tmp_path):
    """rig_copy(name) -> path of a copy of configs/rigs/<name>.yaml in tmp (so a calibration file written
    beside it stays in tmp)."""
    def make(name: str) -> Path:
        src = RIGS / f"{name}.yaml"
        dst = tmp_path / src.name
        dst.write_text(src.read_text())
        return dst
    return make


@pytest.fixture
def plug_on_prompt(monkeypatch):
    """plug_on_prompt(line, answers=None): every wizard prompt naming a DoF plugs that DoF's servo alone
    (every other one unplugged), then answers Enter (or the next of ``answers``). Returns the list of prompts."""
    def install(line: FactoryLine, answers: list[str] | None = None, keep_plugged: bool = False):
        prompts: list[str] = []
        queue = list(answers or [])
        state = {"last": None}

        def fake_input(prompt: str = "") -> str:
            prompts.append(prompt)
            for dof in line.by_dof:
                if f"the servo for {dof} " in prompt:
                    if not keep_plugged:
                        for other in line.by_dof:
                            line.unplug(other)
                    line.plug(dof)
                    state["last"] = dof
                    break
            if queue:
                answer = queue.pop(0)
                if answer is None:
                    raise EOFError
                return answer
            return ""
        monkeypatch.setattr("builtins.input", fake_input)
        return prompts
    return install


@pytest.fixture(scope="session")
def hardware_doc_run(tmp_path_factory):
    """Every command of docs/hardware.md run once per session on the factory simulators
    (``sim_driver.run_hardware_doc``): the doc test and the factory end-to-end test check the same run."""
    from sim_driver import factory_sim_available, run_hardware_doc
    if not factory_sim_available():
        pytest.skip("needs puppet sim --factory")
    return run_hardware_doc(tmp_path_factory.mktemp("hardware_doc"))
