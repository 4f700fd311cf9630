"""Package hygiene: exports, independence from puppet, the API doc."""
from __future__ import annotations

import pathlib
import subprocess
import sys

import pytest

import firmware_sim

ROOT = pathlib.Path(firmware_sim.__file__).parent


def test_star_import_exports_exist():
    namespace: dict = {}
    exec("from firmware_sim import *", namespace)
    for name in firmware_sim.__all__:
        assert name in namespace


def test_never_imports_puppet():
    code = ("import sys, firmware_sim, firmware_sim.cli, firmware_sim.transport_pty, firmware_sim.transport_tcp;"
            "print(any(m == 'puppet' or m.startswith('puppet.') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert out.stdout.strip() == "False"
    for path in ROOT.rglob("*.py"):
        text = path.read_text()
        assert "import puppet" not in text and "from puppet" not in text, path


def test_api_doc_names_every_model_and_fault():
    api = (ROOT / "API.md").read_text()
    for name in firmware_sim.MODELS:
        assert f"`{name}`" in api
    from firmware_sim.bus import FAULT_KINDS
    for kind in FAULT_KINDS:
        assert f'`"{kind}"`' in api


def test_keep_records_bounds_the_in_memory_log_but_not_the_file(tmp_path):
    import serial

    from firmware_sim import codec

    log = tmp_path / "t.jsonl"
    bus = firmware_sim.SimBus([("XL430-W250", 1)], keep_records=10, log=str(log))
    port = serial.serial_for_url(bus.url, baudrate=1_000_000, timeout=0)
    for _ in range(40):
        port.write(codec.p2_packet(1, 0x01))
        port.read(64)
    assert 10 <= len(bus.log_records) <= 16
    assert all(r["instruction"] == "ping" for r in bus.log_records)
    port.close()
    bus.close()
    assert len(log.read_text().splitlines()) == 40
    with pytest.raises(firmware_sim.SimConfigError, match="keep_records"):
        firmware_sim.SimBus([("XL430-W250", 1)], keep_records=0)
