"""Fixtures of the remote tests: rig daemons on loopback, each with its own simulated bus and its own Zenoh
endpoint on a free port (multicast scouting is off in every session, so parallel tests do not see each
other): in this process (``served``) or as ``puppet serve`` processes (``daemon_proc``)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("zenoh")

from remote_helpers import REPO, free_port

#: a process daemon must print its "serving" line within this time (a loaded 2-core machine: patient)
START_BUDGET = 60.0


@pytest.fixture
def served():
    """served(rig, name=None, **daemon_kw) -> (daemon, endpoint): a ``RigDaemon`` in this process, on its own
    simulator (``daemon.live.simulator``) and Zenoh endpoint; closed at teardown (its exit sequence)."""
    import puppet
    from puppet.remote import wire
    from puppet.remote.daemon import RigDaemon

    made = []

    def serve(rig, name=None, **kw):
        port = free_port()
        ep = f"tcp/127.0.0.1:{port}"
        session = wire.open_session([ep], [])
        live = puppet.connect(rig)
        d = RigDaemon(live, name or f"d{port}", session, **kw)
        d.start()
        made.append((d, session))
        return d, ep

    yield serve
    for d, session in made:
        d.close()
        session.close()


class Proc:
    """A ``puppet serve`` process: name, endpoint, traffic log path, the Popen."""

    def __init__(self, name, endpoint, log, proc, out):
        self.name, self.endpoint, self.log, self.proc, self.out = name, endpoint, log, proc, out

    def records(self):
        """How many records the traffic log holds now (a mark for ``goals(since=...)``)."""
        return len(Path(self.log).read_text().splitlines())

    def goals(self, since=0):
        """(t [s, simulator clock], servo id, tick) of every goal in the traffic log (after record ``since``)."""
        out = []
        for line in Path(self.log).read_text().splitlines()[since:]:
            try:
                r = json.loads(line)
            except ValueError:                # the line the daemon is writing right now
                continue
            if r.get("register") == "goal_position" and r.get("values"):
                out.extend((r["t"], int(sid), v) for sid, v in r["values"].items() if isinstance(v, int))
        return out

    def output(self):
        return Path(self.out).read_text()


@pytest.fixture
def daemon_proc(tmp_path):
    """daemon_proc(rig_file, name, *extra_args) -> Proc: ``puppet serve`` in its own process with a traffic log;
    SIGTERM at teardown (its exit sequence runs)."""
    procs = []

    def start(rig_file, name, *extra, port=None):
        port = port or free_port()
        ep = f"tcp/127.0.0.1:{port}"
        log = tmp_path / f"{name}.traffic.jsonl"
        out = tmp_path / f"{name}.out"
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        with open(out, "w") as fh:
            p = subprocess.Popen([sys.executable, "-m", "puppet", "serve", str(rig_file), "--name", name, "--listen",
                                  ep, "--log", str(log), *extra], stdout=fh, stderr=subprocess.STDOUT, env=env,
                                 cwd=REPO)
        procs.append(p)
        deadline = time.monotonic() + START_BUDGET
        while "serving rig" not in out.read_text():
            if p.poll() is not None:
                raise AssertionError(f"puppet serve exited ({p.returncode}): {out.read_text()}")
            if time.monotonic() > deadline:
                raise AssertionError(f"puppet serve did not start in {START_BUDGET:g} s: {out.read_text()}")
            time.sleep(0.05)
        return Proc(name, ep, log, p, out)

    yield start
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
