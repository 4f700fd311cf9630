"""Package hygiene: exports, independence from puppet, the READY marker and the API doc."""
from __future__ import annotations

import pathlib
import subprocess
import sys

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
    assert (ROOT / "READY").exists()
