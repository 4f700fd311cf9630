"""Helpers that drive ``puppet sim RIG --factory --unplugged`` and a wizard in subprocesses (imported by name;
not fixtures): read prompts that end without a newline, send simulator commands on its stdin."""
from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def factory_sim_available() -> bool:
    """Whether ``puppet sim`` has ``--factory`` (the sim helper's branch)."""
    out = subprocess.run([sys.executable, "-m", "puppet", "sim", "--help"], capture_output=True, text=True)
    return "--factory" in out.stdout and "--unplugged" in out.stdout


class Proc:
    """A subprocess with unbuffered text pipes and ``expect``."""

    def __init__(self, argv: list[str], cwd: Path = ROOT) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.p = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  cwd=cwd, env=env, bufsize=0)
        self.out = b""

    def expect(self, text: str, timeout: float = 30.0) -> str:
        """Read stdout until ``text`` appears; returns everything read up to and including it."""
        end = time.monotonic() + timeout
        want = text.encode()
        while want not in self.out:
            left = end - time.monotonic()
            if left <= 0 or self.p.poll() is not None and not select.select([self.p.stdout], [], [], 0)[0]:
                raise AssertionError(f"did not see {text!r}; got:\n{self.out.decode(errors='replace')}\n"
                                     f"stderr:\n{self._err()}")
            r, _, _ = select.select([self.p.stdout], [], [], min(left, 0.5))
            if r:
                chunk = os.read(self.p.stdout.fileno(), 65536)
                if not chunk and self.p.poll() is not None:
                    continue
                self.out += chunk
        i = self.out.index(want) + len(want)
        seen, self.out = self.out[:i], self.out[i:]
        return seen.decode(errors="replace")

    def send(self, line: str) -> None:
        self.p.stdin.write((line + "\n").encode())
        self.p.stdin.flush()

    def _err(self) -> str:
        if self.p.poll() is None:
            return "(running)"
        return self.p.stderr.read().decode(errors="replace")

    def wait(self, timeout: float = 60.0) -> tuple[int, str, str]:
        out, err = self.p.communicate(timeout=timeout)
        return self.p.returncode, self.out.decode(errors="replace") + out.decode(errors="replace"), \
            err.decode(errors="replace")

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

    def __init__(self, rig: Path) -> None:
        super().__init__([sys.executable, "-m", "puppet", "sim", str(rig), "--factory", "--unplugged"])
        line = self.expect("\n", timeout=30)
        assert line.startswith("port: "), line
        self.port = line.split(":", 1)[1].strip()

    def command(self, text: str) -> str:
        self.send(text)
        reply = self.expect("\n", timeout=15)
        assert reply.startswith("ok"), f"{text!r} -> {reply!r}"
        return reply


def patient_buses(rig: Path, timeout_ms: int = 100) -> None:
    """Give every bus of the rig file ``rig`` a reply timeout of ``timeout_ms`` (a test budget: the
    simulator is another process on a loaded 2-core machine, and a 20 ms timeout there reads as every servo
    dropping out at once). The rig files' buses are one flow mapping per line."""
    import re
    lines = rig.read_text().splitlines(keepends=True)
    for i, line in enumerate(lines):
        if re.match(r"\s+[\w-]+: \{driver: ", line):
            line = re.sub(r",\s*timeout_ms: *\d+", "", line)
            lines[i] = re.sub(r"\}\s*(#.*)?$", lambda m: f", timeout_ms: {timeout_ms}}}" + (
                f"  {m.group(1)}" if m.group(1) else "") + "\n", line, count=1)
    rig.write_text("".join(lines))
