"""Which port ``connect`` opens: the simulator unless asked (port=None), the rig file's ports with 'rig'."""
import yaml

import puppet
from puppet.errors import BusInitError

from pathlib import Path

import pytest

RIGS = Path(__file__).parent / "rigs"


def _rig_with_port(tmp_path, port):
    doc = yaml.safe_load((RIGS / "arm3.yaml").read_text())
    doc["buses"][next(iter(doc["buses"]))]["port"] = port
    path = tmp_path / "arm3.yaml"
    path.write_text(yaml.safe_dump(doc))
    return puppet.load_rig(path)


def test_default_is_the_simulator_even_when_the_rig_names_a_port(tmp_path):
    rig = _rig_with_port(tmp_path, "/dev/nonexistent-puppet-port")
    with puppet.connect(rig) as live:
        assert live.simulator is not None and set(live.simulator) == set(rig.buses)
        assert set(live.read_positions()) == set(rig.servos)


def test_port_rig_opens_the_port_written_in_the_rig(tmp_path, make_sim):
    rig = _rig_with_port(tmp_path, "/dev/nonexistent-puppet-port")
    with pytest.raises(BusInitError, match="nonexistent-puppet-port"):
        puppet.connect(rig, port="rig")
    sim = make_sim([("XL430-W250", 1), ("XM430-W350", 2), ("XL330-M288", 3)])
    rig = _rig_with_port(tmp_path, sim.url)
    with puppet.connect(rig, port="rig") as live:
        assert not live.simulator
        assert set(live.read_positions()) == set(rig.servos)
