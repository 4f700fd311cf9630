"""Helpers that drive ``puppet sim RIG --factory --unplugged`` and a wizard in subprocesses (imported by name;
not fixtures): read prompts that end without a newline, send simulator commands on its stdin."""
from __future__ import annotations

import functools
import json
import os
import re
import select
import shlex
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


@functools.cache
def factory_sim_available() -> bool:
    """Whether ``puppet sim`` has ``--factory`` (the sim helper's branch)."""
    out = subprocess.run([sys.executable, "-m", "puppet", "sim", "--help"], capture_output=True, text=True)
    return "--factory" in out.stdout and "--unplugged" in out.stdout


class Proc:
    """A subprocess with unbuffered pipes and ``expect``. Its stderr is drained by a thread all along (a
    child that writes more than a pipe holds would otherwise block), so ``err`` shows it while it runs."""

    def __init__(self, argv: list[str], cwd: Path = ROOT) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.p = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  cwd=cwd, env=env, bufsize=0)
        assert self.p.stdin and self.p.stdout and self.p.stderr
        self.stdin, self.stdout, self.stderr = self.p.stdin, self.p.stdout, self.p.stderr
        self.out = b""           # read but not yet consumed by ``expect``
        self.transcript = b""    # everything read from stdout
        self._err_chunks: list[bytes] = []
        self._err_thread = threading.Thread(target=self._drain_stderr, daemon=True)
        self._err_thread.start()

    def _drain_stderr(self) -> None:
        fd = self.stderr.fileno()
        for chunk in iter(lambda: os.read(fd, 65536), b""):
            self._err_chunks.append(chunk)

    def err(self) -> str:
        """Everything the process wrote to stderr so far."""
        return b"".join(self._err_chunks).decode(errors="replace")

    def _read_some(self, timeout: float) -> bool:
        """Read what stdout has within ``timeout`` [s]; False at end of file."""
        r, _, _ = select.select([self.stdout], [], [], timeout)
        if not r:
            return True
        chunk = os.read(self.stdout.fileno(), 65536)
        self.out += chunk
        self.transcript += chunk
        return bool(chunk)

    def expect(self, text: str, timeout: float = 60.0) -> str:
        """Read stdout until ``text`` appears; returns everything read up to and including it."""
        end = time.monotonic() + timeout
        want = text.encode()
        while want not in self.out:
            left = end - time.monotonic()
            if left <= 0 or not self._read_some(min(left, 0.5)):
                raise AssertionError(f"did not see {text!r} ({'timed out' if left <= 0 else 'it exited'}); "
                                     f"got:\n{self.out.decode(errors='replace')}\nstderr:\n{self.err()}")
        i = self.out.index(want) + len(want)
        seen, self.out = self.out[:i], self.out[i:]
        return seen.decode(errors="replace")

    def send(self, line: str) -> None:
        self.stdin.write((line + "\n").encode())
        self.stdin.flush()

    def wait(self, timeout: float = 60.0) -> tuple[int, str, str]:
        """Wait for the exit; returns (exit status, the whole stdout, stderr). Raises
        ``subprocess.TimeoutExpired`` when it has not ended within ``timeout`` [s]."""
        end = time.monotonic() + timeout
        try:
            self.stdin.close()          # as communicate() does: a question now reads end of input
        except OSError:
            pass
        while self._read_some(max(0.0, min(end - time.monotonic(), 0.5))):
            if time.monotonic() >= end:
                raise subprocess.TimeoutExpired(self.p.args, timeout)
        self.p.wait(timeout=max(0.1, end - time.monotonic()))
        self._err_thread.join(timeout=5)
        return self.p.returncode, self.transcript.decode(errors="replace"), self.err()

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()


class FactorySim(Proc):
    """``puppet sim RIG --factory --unplugged``: ``port`` is its pty; ``command`` sends one stdin command
    and waits for its ``ok:`` answer."""

    def __init__(self, rig: Path, log: Path | None = None) -> None:
        super().__init__([sys.executable, "-m", "puppet", "sim", str(rig), "--factory", "--unplugged"]
                         + (["--log", str(log)] if log else []))
        self.log = log
        line = self.expect("\n", timeout=60)
        assert line.startswith("port: "), line
        self.port = line.split(":", 1)[1].strip()

    def command(self, text: str) -> str:
        self.send(text)
        reply = self.expect("\n", timeout=30)
        assert reply.startswith("ok"), f"{text!r} -> {reply!r}"
        return reply

    def wait_booted(self, slots: list[str], timeout: float = 30.0) -> None:
        """Wait until none of ``slots`` is still booting after a plug (as a person connects a servo, then
        presses Enter); polls the ``slots`` command."""
        end = time.monotonic() + timeout
        while True:
            states = dict(re.findall(r"(\S+)=id \d+ \d+ (\w+)", self.command("slots")))
            if not any(states.get(s) == "booting" for s in slots):
                return
            assert time.monotonic() < end, f"still booting after {timeout} s: {states}"
            time.sleep(0.05)

    def log_lines(self) -> int:
        """How many records the traffic log holds now."""
        assert self.log is not None, "started without a log"
        with open(self.log, "rb") as f:
            return sum(1 for _ in f)

    def wait_reads(self, ids: list[int], after: int, register: str = "present_position", times: int = 2,
                   timeout: float = 60.0) -> None:
        """Wait until the traffic log shows ``register`` read ``times`` times from each of ``ids`` in the
        records after the first ``after``: a program sampling the servos has seen what the simulator holds
        now (event-driven, so it holds under any load, where a fixed sleep may end before the next sample)."""
        assert self.log is not None, "started without a log"
        end = time.monotonic() + timeout
        while True:
            with open(self.log, encoding="utf-8") as f:
                recs = [json.loads(x) for x in f.read().splitlines()[after:] if x.endswith("}")]
            seen = {i: 0 for i in ids}
            for r in recs:
                if r.get("register") == register and r.get("instruction") in ("read", "sync_read",
                                                                                "fast_sync_read"):
                    for i in r.get("ids") or []:
                        if i in seen:
                            seen[i] += 1
            if all(n >= times for n in seen.values()):
                return
            assert time.monotonic() < end, f"no {times} reads of {register} from each of {ids} in {timeout} s: {seen}"
            time.sleep(0.05)


def patient_buses(rig: Path, timeout_ms: int = 500) -> None:
    """Give every bus of the rig file ``rig`` a reply timeout of ``timeout_ms`` (a test budget: the
    simulator is another process on a loaded 2-core machine; a 20 ms timeout there reads as every servo
    dropping out at once, and so did 100 ms for ``puppet run`` over the pty at load 8). A budget costs
    nothing while the replies come; the product's own timeouts are unchanged. The rig files' buses are one
    flow mapping per line."""
    lines = rig.read_text().splitlines(keepends=True)
    for i, line in enumerate(lines):
        if re.match(r"\s+[\w-]+: \{driver: ", line):
            line = re.sub(r",\s*timeout_ms: *\d+", "", line)
            lines[i] = re.sub(r"\}\s*(#.*)?$", lambda m: f", timeout_ms: {timeout_ms}}}" + (
                f"  {m.group(1)}" if m.group(1) else "") + "\n", line, count=1)
    rig.write_text("".join(lines))


# ---------------------------------------------------------------------------------------------- docs/hardware.md
DOC = ROOT / "docs" / "hardware.md"
#: the doc's device paths -> the rig whose factory simulator stands in for them
DOC_PORTS = {"/dev/ttyACM0": "so101_arm", "/dev/ttyUSB0": "animatronic_head"}
#: where the "hand" turns every joint during calibrate's range step (ticks), in order
RANGE_TICKS = (2248, 1848, 2048)


def doc_blocks(kind: str) -> list[str]:
    """The bodies of the doc's ```KIND blocks."""
    return re.findall(rf"```{re.escape(kind)}\n(.*?)```", DOC.read_text(), flags=re.S)


def doc_commands() -> list[str]:
    """Every command line of the doc's ```bash blocks, in order."""
    return [ln.strip() for b in doc_blocks("bash") for ln in b.splitlines() if ln.strip()]


@dataclass
class DocStep:
    """One command of the doc as it ran: exit status, stdout, stderr, wall time [s]."""

    cmd: str
    rc: int
    out: str
    err: str
    seconds: float


@dataclass
class DocRun:
    """Every command of docs/hardware.md, run in order in ``root`` (a copy of the repo's configs)."""

    root: Path
    steps: list[DocStep] = field(default_factory=list)

    def step(self, prefix: str) -> DocStep:
        """The first step whose command starts with ``prefix``."""
        hits = [s for s in self.steps if s.cmd.startswith(prefix)]
        assert hits, f"no doc command starts with {prefix!r}: {[s.cmd for s in self.steps]}"
        return hits[0]


def run_hardware_doc(root: Path) -> DocRun:
    """Run every ```bash command of docs/hardware.md in ``root`` against ``puppet sim RIG --factory
    --unplugged`` (one per device path of the doc), answering the wizard's and calibrate's prompts as a
    person would: each servo plugged alone when the wizard names it (the first one of a rig just before
    Enter, so the wizard meets a booting servo; the others once booted), the zero pose held, every joint
    moved through ``RANGE_TICKS`` (each position held until calibrate has sampled it: the traffic log says
    so). Raises ``AssertionError`` at the first command that fails, with its output."""
    import puppet
    shutil.copytree(ROOT / "configs", root / "configs")
    for rig in set(DOC_PORTS.values()):
        patient_buses(root / "configs" / "rigs" / f"{rig}.yaml")
    sims: dict[str, FactorySim] = {}
    run = DocRun(root)
    try:
        for dev, rig in DOC_PORTS.items():
            sims[dev] = FactorySim(root / "configs" / "rigs" / f"{rig}.yaml", log=root / f"{rig}.traffic.jsonl")
        for cmd in doc_commands():
            dev = next((d for d in DOC_PORTS if d in cmd), "")
            argv = [sys.executable, "-m"] + shlex.split(cmd.replace(dev, sims[dev].port) if dev else cmd)
            sub = argv[3]
            t0 = time.monotonic()
            proc = Proc(argv, cwd=root)
            try:
                if sub == "setup":
                    sim = sims[dev]
                    dofs = list(puppet.load_rig(root / argv[4], calibration=False).servos)
                    previous = None
                    for dof in dofs:
                        proc.expect(f"connect only the servo for {dof} ")
                        proc.expect("(s: skip, q: quit) ")
                        if previous:
                            sim.command(f"unplug {previous}")
                        sim.command(f"plug {dof}")
                        if previous:
                            sim.wait_booted([dof])
                        proc.send("")
                        proc.expect("verified")
                        previous = dof
                elif sub == "calibrate":
                    sim = sims[dev]
                    rig_now = puppet.load_rig(root / argv[4], calibration=False)
                    ids = [s.id for s in rig_now.servos.values()]
                    proc.expect("press Enter to switch torque off")
                    proc.send("")
                    proc.expect("press Enter when ready ")
                    for dof in rig_now.servos:
                        sim.command(f"move {dof} 2048")
                    proc.send("")
                    proc.expect("press Enter when every joint has been through its travel ")
                    for ticks in RANGE_TICKS:
                        for dof in rig_now.servos:
                            sim.command(f"move {dof} {ticks}")
                        sim.wait_reads(ids, after=sim.log_lines())
                    proc.send("")
                rc, out, err = proc.wait(timeout=300)
            finally:
                proc.stop()
            run.steps.append(DocStep(cmd, rc, out, err, time.monotonic() - t0))
            assert rc == 0, f"{cmd}\n{out}\n{err}"
            if sub == "setup":                      # "now connect all servos in a chain"
                dofs = list(puppet.load_rig(root / argv[4], calibration=False).servos)
                for dof in dofs:
                    sims[dev].command(f"plug {dof}")
                sims[dev].wait_booted(dofs)
    finally:
        for s in sims.values():
            s.stop()
    return run


def check_wizard_setup(line, out: str, prompts: list) -> None:
    """What ``puppet setup`` must have done to a factory line (every servo ID 1 at the factory baud): one
    prompt per servo, each at its rig ID and baud with Return Delay 0, the summary line, and once all are
    plugged together every servo answers at its own ID (nothing at ID 1 twice)."""
    from puppet.bus.ops import scan_port
    from puppet.servos.protocols import family_of
    assert len(prompts) == len(line.servos)
    baud = line.rig.buses[line.servos[0].bus].baud
    for s in line.servos:
        sid, code, rdt = line.state(s.dof)
        assert (sid, family_of(s.model).baud_of(code), rdt) == (s.id, baud, 0), s.dof
        assert f"{s.dof}: {s.model.name} found as ID 1 at {line.factory_baud} bit/s -> ID {s.id}" in out
    assert f"setup: {len(line.servos)} set up, 0 skipped, 0 failed" in out
    line.plug_all()
    found = scan_port(line.url, [line.rig.buses[line.servos[0].bus].protocol], [baud])
    assert sorted(r.id for r in found) == sorted(s.id for s in line.servos)
