"""``python -m firmware_sim``: first line, serving, SIGINT/SIGTERM exit 0, bad arguments exit 2."""
from __future__ import annotations

import io
import json
import signal
import subprocess
import sys
import threading

import dynamixel_sdk as dx
import pytest
import scservo_sdk as sc

import firmware_sim
from firmware_sim.cli import parse_hostport, parse_ids, parse_servo_spec, serve

pytestmark = pytest.mark.timeout(30)


def _start(*args):
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    return proc, first


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_cli_serves_a_pty_until_signal(tmp_path, sig):
    log = tmp_path / "log.jsonl"
    proc, first = _start("--servo", "XL430-W250:1-3", "--servo", "XM430-W350:7", "--log", str(log))
    try:
        assert first.startswith("port: /dev/pts/") and first.endswith("\n")
        ph = dx.PortHandler(first.split(": ", 1)[1].strip())
        assert ph.openPort()
        pk = dx.PacketHandler(2.0)
        assert [pk.ping(ph, i)[0] for i in (1, 2, 3, 7)] == [1060, 1060, 1060, 1020]
        ph.closePort()
    finally:
        proc.send_signal(sig)
        assert proc.wait(10) == 0
    records = [json.loads(x) for x in log.read_text().splitlines()]
    assert [r["instruction"] for r in records] == ["ping", "ping", "ping", "ping"]
    assert [r["ids"] for r in records] == [[1], [2], [3], [7]]


def test_cli_feetech_and_tcp():
    proc, first = _start("--servo", "STS3215:1,3", "--timing", "instant", "--tcp", "127.0.0.1:0")
    try:
        tcp = proc.stdout.readline().strip()
        assert first.startswith("port: ") and tcp.startswith("tcp: 127.0.0.1:")
        ph = sc.PortHandler(first.split(": ", 1)[1].strip())
        assert ph.openPort()
        pk = sc.PacketHandler(0)
        assert pk.ping(ph, 3) == (777, 0, 0) and pk.ping(ph, 2)[1] == sc.COMM_RX_TIMEOUT
        ph.closePort()
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0


@pytest.mark.parametrize("args, message", [
    (["--servo", "XL999:1"], "unknown servo model"),
    (["--servo", "XL430-W250:1-x"], "bad servo ids"),
    (["--servo", "XL430-W250"], "expected MODEL:IDS"),
    (["--servo", "XL430-W250:1", "--servo", "STS3215:2"], "one protocol family"),
    (["--servo", "XL430-W250:1", "--baud", "12345"], "cannot run at 12345"),
    (["--servo", "XL430-W250:1", "--timing", "fast"], "invalid choice"),
    (["--servo", "XL430-W250:1", "--tcp", "nowhere"], "HOST:PORT"),
    ([], "--servo"),
])
def test_cli_bad_arguments_exit_2(args, message):
    proc = subprocess.run([sys.executable, "-m", "firmware_sim", *args], capture_output=True, text=True,
                          timeout=20)
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stdout == ""


def test_parsers():
    assert parse_ids("1-3,7") == [1, 2, 3, 7]
    assert parse_servo_spec("xl430-w250:2,4") == [("XL430-W250", 2), ("XL430-W250", 4)]
    assert parse_hostport(":7000") == ("127.0.0.1", 7000)
    with pytest.raises(firmware_sim.SimConfigError):
        parse_ids("5-1")


def test_serve_function_for_puppet_sim():
    bus = firmware_sim.SimBus(parse_servo_spec("XL330-M288:1-2"))
    out, stop = io.StringIO(), threading.Event()
    rc = []
    # a daemon thread, stopped in any case: a failed step must not leave pytest waiting for it at exit
    thread = threading.Thread(target=lambda: rc.append(serve(bus, out=out, stop=stop)), daemon=True)
    thread.start()
    try:
        for _ in range(500):                     # patient: the machine may be loaded
            if out.getvalue():
                break
            threading.Event().wait(0.02)
        path = out.getvalue().split(": ", 1)[1].strip()
        ph = dx.PortHandler(path)
        assert ph.openPort()
        assert dx.PacketHandler(2.0).ping(ph, 2)[0] == 1200
        ph.closePort()
    finally:
        stop.set()
        thread.join(5)
    assert rc == [0] and bus.closed


def test_cli_fault_commands_on_stdin_and_at_start():
    proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--servo", "XL430-W250:1-2",
                             "--timing", "instant", "--fault", "silent:2"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        ph = dx.PortHandler(first.split(": ", 1)[1].strip())
        assert ph.openPort()
        pk = dx.PacketHandler(2.0)
        assert pk.ping(ph, 2)[1] == dx.COMM_RX_TIMEOUT            # --fault silent:2
        proc.stdin.write("drop 1\n")
        proc.stdin.flush()
        assert proc.stdout.readline().strip() == "ok: drop 1"
        assert pk.ping(ph, 1)[1] == dx.COMM_RX_TIMEOUT
        assert pk.ping(ph, 1)[0] == 1060
        proc.stdin.write("clear\nlightning 3\n")
        proc.stdin.flush()
        assert proc.stdout.readline().strip() == "ok: clear"
        assert proc.stdout.readline().startswith("error: unknown command 'lightning'; commands: drop")
        assert pk.ping(ph, 2)[0] == 1060
        ph.closePort()
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0


def test_parse_fault():
    from firmware_sim.cli import parse_fault
    assert parse_fault("delay:1,seconds=0.1,count=3") == ("delay", {"id": 1, "seconds": 0.1, "count": 3})
    assert parse_fault("noise nbytes=8 direction=to_servos") == ("noise", {"nbytes": 8, "direction": "to_servos"})
    with pytest.raises(firmware_sim.SimConfigError, match="brownout"):
        parse_fault("zap 1")
