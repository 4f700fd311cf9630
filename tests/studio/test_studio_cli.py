"""``puppet studio`` as a process: it serves the page, warns when it listens beyond this machine, refuses bad
options with exit status 2, and on SIGTERM stops the server and runs the rig's exit sequence."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import urllib.request

import pytest
from studio_helpers import RIGS, ROOT, SCRIPTS, wait_until

from puppet.cli import main


def test_bad_options_are_refused_with_status_2(capsys, tmp_path):
    rig = str(RIGS / "seed_planar.yaml")
    assert main(["studio", rig, "--token", "a b"]) == 2
    assert "--token" in capsys.readouterr().err
    assert main(["studio", rig, "--script", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    assert main(["studio", rig, "--record-dir", str(tmp_path / "nowhere")]) == 2
    assert "--record-dir" in capsys.readouterr().err


def test_sigterm_runs_the_exit_sequence(tmp_path):
    log = tmp_path / "traffic.jsonl"
    cmd = [sys.executable, "-m", "puppet", "studio", str(RIGS / "seed_planar.yaml"), "--http-port", "0",
           "--host", "0.0.0.0", "--token", "tok", "--script", str(SCRIPTS / "planar_square.yaml"),
           "--log", str(log), "--record-dir", str(tmp_path)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = ""
        while "open http" not in line:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                pytest.fail(f"studio exited early: {proc.stderr.read()}")
        url = line.split("open ", 1)[1].split()[0]
        assert url.endswith("?token=tok")
        local = url.replace("0.0.0.0", "127.0.0.1")
        with urllib.request.urlopen(local, timeout=30) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        wait_until(lambda: log.exists() and log.stat().st_size > 0, timeout=30, what="traffic")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert "anyone who can reach this machine" in err
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "the exit sequence completed" in (out + err)
    records = [json.loads(x) for x in log.read_text().splitlines() if x.strip()]
    last_goal = max(i for i, r in enumerate(records) if r.get("register") == "goal_position")
    off = {int(k) for r in records[last_goal:] if r.get("register") == "torque_enable"
           for k, v in (r.get("values") or {}).items() if v == 0}
    assert off == {1, 2, 3}                      # the exit sequence: every servo limp after the last goal


def test_without_script_the_rigs_shortest_script_is_loaded():
    from puppet.cli.studio_command import _quickest, _scripts_for
    from puppet.rig.loader import load_rig
    rig_path = RIGS / "marionette.yaml"
    offered = _scripts_for(rig_path, None)
    assert {p.name for p in offered} >= {"wave.yaml", "marionette_routine.yaml"}
    assert _quickest(offered, load_rig(rig_path)).name == "wave.yaml"
    assert _quickest([], load_rig(rig_path)) is None
