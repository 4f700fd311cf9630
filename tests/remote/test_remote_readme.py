"""The README's "many puppets" commands, run exactly as written (``puppet`` is this interpreter's ``-m puppet``;
the ``pip install`` line is the test environment itself): three simulated puppets on three daemons play one
show in sync from one command, then a script runs on one of them through ``--port zenoh:alice``."""
from __future__ import annotations

import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from remote_helpers import REPO

pytestmark = pytest.mark.timeout(240)


def readme_block() -> list[str]:
    text = (REPO / "README.md").read_text()
    section = text.split("## Many puppets", 1)[1]
    block = section.split("```bash\n", 1)[1].split("```", 1)[0]
    return [line for line in block.splitlines() if line.strip()]


def _argv(line: str) -> list[str]:
    words = shlex.split(line)
    assert words[0] == "puppet", line
    return [sys.executable, "-m", "puppet", *words[1:]]


def test_the_readme_show_commands_run_as_written(tmp_path):
    lines = readme_block()
    assert lines[0].startswith("pip install") and lines[-1].startswith("kill %1 %2 %3")
    background: list[tuple[subprocess.Popen, Path]] = []
    try:
        for line in lines[1:-1]:
            if line.endswith("&"):
                out = tmp_path / f"serve{len(background)}.out"
                with open(out, "w") as fh:
                    p = subprocess.Popen(_argv(line[:-1]), stdout=fh, stderr=subprocess.STDOUT, cwd=REPO)
                background.append((p, out))
                continue
            for p, out in background:                 # a shell user waits for the "serving" lines too
                deadline = time.monotonic() + 60
                while "serving rig" not in out.read_text():
                    assert p.poll() is None, out.read_text()
                    assert time.monotonic() < deadline, out.read_text()
                    time.sleep(0.05)
            res = subprocess.run(_argv(line), capture_output=True, text=True, timeout=120, cwd=REPO)
            assert res.returncode == 0, (line, res.stdout, res.stderr)
            if " show " in line:
                assert re.search(r"puppet show: OK \(3 rigs, start skew spread [\d.]+ ms\)", res.stdout), res.stdout
                assert len(re.findall(r"start skew [-+][\d.]+ ms", res.stdout)) == 3
            else:
                assert "puppet run: OK" in res.stdout + res.stderr
    finally:
        for p, _ in background:                        # kill %1 %2 %3: SIGTERM
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        codes = []
        for p, _ in background:
            try:
                codes.append(p.wait(timeout=30))
            except subprocess.TimeoutExpired:
                p.kill()
                codes.append(p.wait())
    assert codes == [128 + signal.SIGTERM] * 3, [o.read_text()[-500:] for _, o in background]
    for _, out in background:
        assert "puppet serve: TERMINATED BY SIGTERM (the exit sequence completed)" in out.read_text()
