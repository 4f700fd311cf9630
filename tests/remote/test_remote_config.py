"""Remote configuration and schema: the rig's ``network`` key, show files, daemon names, the shipped Zenoh
TLS config, versioned messages and errors crossing the wire as their own class."""
from __future__ import annotations

import pytest

import puppet
from puppet.cli import main
from puppet.errors import ConfigError, EmergencyStop, PuppetError, RemoteError, RigError, UnknownNameError
from puppet.remote import wire
from puppet.remote.show import load_show

from remote_helpers import REPO, RIGS

HEAD = (RIGS / "animatronic_head.yaml").read_text()


def _rig(tmp_path, extra):
    p = tmp_path / "head.yaml"
    p.write_text(HEAD + extra)
    return p


def test_network_key_defaults_and_values(tmp_path):
    assert puppet.load_rig(RIGS / "animatronic_head.yaml").network.timeout == 0.25
    rig = puppet.load_rig(_rig(tmp_path, "network: {timeout_ms: 120, on_timeout: rest}\n"))
    assert rig.network.timeout == pytest.approx(0.12) and rig.network.on_timeout == "rest"


@pytest.mark.parametrize("extra,message", [
    ("network: {timeout_ms: 5}\n", "network.timeout_ms: must be >= 10"),
    ("network: {timeout_ms: fast}\n", "network.timeout_ms: expected a number"),
    ("network: {on_timeout: home}\n", "network.on_timeout"),
    ("network: {timeout: 100}\n", "network.timeout: unknown key (valid choices: timeout_ms, on_timeout)"),
])
def test_network_key_is_validated_naming_the_file_and_key(tmp_path, extra, message):
    with pytest.raises(RigError) as err:
        puppet.load_rig(_rig(tmp_path, extra))
    assert "head.yaml" in str(err.value) and message in str(err.value)
    if message == "network.on_timeout":
        assert "valid choices: hold, rest, closed_eyes, surprised" in str(err.value)


def test_show_file_loads_and_bad_ones_are_refused(tmp_path):
    show = load_show(REPO / "configs" / "shows" / "trio.yaml")
    assert [(c.daemon, c.script.name, c.at) for c in show.cues] == [
        ("alice", "nod.yaml", 0.0), ("bob", "look_around.yaml", 0.5), ("carol", "nod.yaml", 1.0)]
    assert show.connect == ["tcp/127.0.0.1:7447", "tcp/127.0.0.1:7448", "tcp/127.0.0.1:7449"]
    cases = {
        "rigs: {}\n": "rigs: a show needs at least one rig",
        "rigs: {a: {at: 1}}\n": "rigs.a.script: missing",
        "rigs: {a: {script: nope.yaml}}\n": "rigs.a.script: no such file",
        f"rigs: {{a: {{script: {REPO / 'configs/scripts/nod.yaml'}, at: -1}}}}\n": "rigs.a.at",
        f"rigs: {{a: {{script: {REPO / 'configs/scripts/nod.yaml'}, cue: 1}}}}\n": "rigs.a.cue: unknown key",
        "rigs: {a: x.yaml}\nconnect: [localhost]\n": "no such file",
    }
    for text, message in cases.items():
        p = tmp_path / "s.yaml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=message.replace(".", r"\.").replace("[", r"\[")):
            load_show(p)


def test_serve_refuses_a_bad_name_and_a_remote_port_with_status_2(capsys):
    assert main(["serve", str(RIGS / "animatronic_head.yaml"), "--name", "a/b"]) == 2
    assert "a daemon name is letters, digits" in capsys.readouterr().err
    assert main(["serve", str(RIGS / "animatronic_head.yaml"), "--port", "zenoh:x"]) == 2
    assert "a daemon drives its own buses" in capsys.readouterr().err


def test_connect_refuses_virtual_time_on_a_remote_rig():
    rig = puppet.load_rig(RIGS / "animatronic_head.yaml")
    with pytest.raises(ConfigError, match="virtual time"):
        puppet.connect(rig, "zenoh:x", virtual_time=True)


def test_a_daemon_that_is_not_there_is_a_remote_error(tmp_path):
    from remote_helpers import free_port
    rig = puppet.load_rig(RIGS / "animatronic_head.yaml")
    with pytest.raises(RemoteError, match="daemon 'ghost' is not reachable"):
        puppet.connect(rig, f"zenoh:ghost@tcp/127.0.0.1:{free_port()}")


def test_the_shipped_lan_config_is_a_valid_zenoh_config():
    import zenoh
    conf = zenoh.Config.from_file(str(REPO / "configs" / "zenoh" / "lan-tls.json5"))
    assert conf.get_json("transport/auth/usrpwd/user") == '"alice"'
    assert "tls/" in conf.get_json("listen/endpoints")
    wire.zenoh_config(["tls/192.168.1.20:7447"], [], str(REPO / "configs" / "zenoh" / "lan-tls.json5"))


def test_messages_carry_the_schema_version_and_others_are_refused():
    msg = wire.decode(wire.encode({"op": "ping"}))
    assert msg == {"v": wire.SCHEMA_VERSION, "op": "ping"}
    with pytest.raises(RemoteError, match="schema version 2, this puppet speaks 1"):
        wire.decode(b'{"v": 2, "op": "ping"}')
    with pytest.raises(RemoteError, match="bad JSON"):
        wire.decode(b"\xff")


@pytest.mark.parametrize("exc", [
    ConfigError("rig.yaml", "joints.x", "bad", ["a", "b"]),
    UnknownNameError("DoF", "wirst", ["wrist"]),
    EmergencyStop("emergency stop engaged"),
])
def test_errors_cross_the_wire_as_their_own_class_and_message(exc):
    back = wire.error_from_wire(wire.decode(wire.encode(wire.error_to_wire(exc))), "d")
    assert type(back) is type(exc) and str(back) == str(exc)
    if isinstance(exc, ConfigError):
        assert (back.file, back.key) == ("rig.yaml", "joints.x")


def test_a_foreign_error_comes_back_as_a_remote_error():
    back = wire.error_from_wire(wire.error_to_wire(ZeroDivisionError("x")), "d")
    assert isinstance(back, RemoteError) and isinstance(back, PuppetError) and "ZeroDivisionError: x" in str(back)


def test_the_clock_correction_ignores_offsets_within_their_uncertainty():
    from puppet.remote.show import correction
    assert correction(0.004, 0.010) == 0.0           # within half the round trip: clocks agree
    assert correction(-0.030, 0.010) == -0.030       # beyond it: corrected
