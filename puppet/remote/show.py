"""``puppet show SHOW.yaml``: one show across rig daemons, started at one instant.

A show file names rigs by daemon name, the script each plays and its cue offset (docs/remote.md). The show
finds every daemon first (one that is missing is reported before anything moves), has each compile its
script, then ramp to its first frame (the lead-in), then schedules the start: an instant on this client's
wall clock, mapped onto each daemon's wall clock by an NTP-style offset estimate (best of ``PINGS`` round
trips: offset = daemon time - midpoint of the round trip), plus the daemon's cue offset. Each daemon waits
for that instant on its own clock and reports when its first frame went out: the start skew. Ctrl-C (or
``puppet show SHOW.yaml --stop`` from anywhere) stops every daemon.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from puppet.errors import ConfigError, PuppetError, RemoteError
from puppet.remote import wire
from puppet.remote.client import Remote
from puppet.rig.fields import Fields
from puppet.rig.yaml_io import load_yaml

#: round trips per daemon for the clock offset estimate
PINGS = 5


@dataclass
class Cue:
    """One rig of a show: daemon name, script file, cue offset [s] after the show's start."""

    daemon: str
    script: Path
    at: float = 0.0


@dataclass
class Show:
    """A loaded show file."""

    name: str
    path: Path
    cues: list[Cue]
    connect: list[str] = field(default_factory=list)


def load_show(path: str | Path) -> Show:
    """Read and validate a show file: ``rigs: {DAEMON: {script: FILE, at: SECONDS}}``, optional ``name``,
    ``connect`` (Zenoh endpoints). Script paths are relative to the show file. ``ConfigError`` names the file,
    the key and the problem."""
    p = Path(path)
    doc = load_yaml(p)
    f = Fields(str(p))
    doc = f.mapping(doc, "", ["name", "rigs", "connect", "description"])
    rigs = f.mapping(doc.get("rigs"), "rigs", container=doc, item="rigs")
    if not rigs:
        raise f.fail("rigs", "a show needs at least one rig: rigs: {DAEMON: {script: FILE}}", container=doc,
                     item="rigs")
    cues = []
    for name, spec in rigs.items():
        k = f"rigs.{name}"
        try:
            wire.check_name(str(name), k)
        except ConfigError:
            raise f.fail(k, "a daemon name is letters, digits, '_', '-' or '.'", container=rigs, item=name) from None
        if isinstance(spec, str):
            spec = {"script": spec}
        spec = f.mapping(spec, k, ["script", "at"], container=rigs, item=name)
        if "script" not in spec:
            raise f.fail(f"{k}.script", "missing: the script this rig plays", container=rigs, item=name)
        script = (p.parent / f.string(spec["script"], f"{k}.script", spec, "script")).resolve()
        if not script.is_file():
            raise f.fail(f"{k}.script", f"no such file: {script}", container=spec, item="script")
        at = f.number(spec.get("at", 0.0), f"{k}.at", spec, "at", 0.0, 3600.0)
        cues.append(Cue(str(name), script, at))
    connect = doc.get("connect", [])
    if isinstance(connect, str):
        connect = [connect]
    if not isinstance(connect, list) or not all(isinstance(e, str) and "/" in e for e in connect):
        raise f.fail("connect", "expected a list of Zenoh endpoints such as tcp/127.0.0.1:7447", container=doc,
                     item="connect")
    return Show(str(doc.get("name", p.stem)), p, cues, list(connect))


def clock_offset(remote: Remote) -> tuple[float, float]:
    """(daemon wall clock - this client's wall clock [s], round trip [s]) from the fastest of ``PINGS`` pings."""
    best: tuple[float, float] | None = None
    for _ in range(PINGS):
        t0 = time.time()
        reply = remote.ask("ping", timeout=3.0)
        t1 = time.time()
        rtt = t1 - t0
        off = float(reply["wall"]) - (t0 + t1) / 2.0
        if best is None or rtt < best[1]:
            best = (off, rtt)
    assert best is not None
    return best


def correction(offset: float, rtt: float) -> float:
    """The clock correction applied to a daemon [s]: its estimated offset, or 0 when the offset is within the
    estimate's own uncertainty (half the round trip): clocks that agree are not bent by a noisy estimate."""
    return offset if abs(offset) > rtt / 2.0 else 0.0


def _each(fn: Any, items: list[Any]) -> list[tuple[Any, BaseException | None]]:
    """``fn(item)`` for every item in parallel threads: [(result, error)] in order."""
    out: list[tuple[Any, BaseException | None]] = [(None, None)] * len(items)

    def one(i: int, item: Any) -> None:
        try:
            out[i] = (fn(item), None)
        except BaseException as exc:  # noqa: BLE001 - reported per daemon
            out[i] = (None, exc)
    threads = [threading.Thread(target=one, args=(i, it), daemon=True) for i, it in enumerate(items)]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():
            t.join(0.1)
    return out


def find_daemons(session: Any, names: list[str], timeout: float) -> dict[str, Remote]:
    """Every daemon of the show, answering; ``RemoteError`` naming the missing ones (nothing has moved)."""
    remotes = {n: Remote(session, n) for n in names}
    deadline = time.monotonic() + timeout
    missing = list(names)
    while missing:
        for n in list(missing):
            try:
                remotes[n].ask("ping", timeout=1.0)
                missing.remove(n)
            except RemoteError:
                pass
        if not missing or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    if missing:
        found = [n for n in names if n not in missing]
        raise RemoteError(f"daemon{'s' if len(missing) > 1 else ''} not found: {', '.join(missing)} (found: "
                          f"{', '.join(found) or 'none'}); nothing was moved. Start them with `puppet serve RIG "
                          "--name NAME`, and connect this client to them (--connect / the show's `connect`)")
    return remotes


#: where a show's lines go: ``say(line, is_error)`` (the CLI prints them to stdout / stderr)
Say = Callable[[str, bool], None]


def run_show(show: Show, endpoints: list[str], say: Say, lead: float = 0.5, find_timeout: float = 3.0) -> int:
    """Play ``show`` on its daemons; ``say`` each daemon's outcome and start skew and the verdict; returns the
    exit status (0 OK, 1 a failure, 130 interrupted)."""
    if not 0.05 <= lead <= 60:
        raise ConfigError("--lead", "", f"must be in 0.05..60 s, got {lead:g}")
    session = wire.open_session((), endpoints or [wire.DEFAULT_ENDPOINT])
    try:
        return _run(show, session, lead, find_timeout, say)
    finally:
        session.close()


def _run(show: Show, session: Any, lead: float, find_timeout: float, say: Say) -> int:
    remotes = find_daemons(session, [c.daemon for c in show.cues], find_timeout)
    try:
        return _play(show, remotes, lead, say)
    except KeyboardInterrupt:
        stop_all(remotes)
        say("show interrupted: stop sent to every daemon", True)
        return 130


def _play(show: Show, remotes: dict[str, Remote], lead: float, say: Say) -> int:
    cues = show.cues
    texts = {c.daemon: c.script.read_text(encoding="utf-8") for c in cues}
    runs = {c.daemon: f"{show.name}-{int(time.time() * 1000)}" for c in cues}

    def check(c: Cue) -> Any:
        return remotes[c.daemon].ask("check_script", script=texts[c.daemon], file=str(c.script))
    failed = [(c, e) for c, (_, e) in zip(cues, _each(check, cues)) if e is not None]
    if failed:
        if len(failed) == 1 and isinstance(failed[0][1], PuppetError):
            raise failed[0][1]
        raise RemoteError("; ".join(f"{c.daemon} ({c.script.name}): {e}" for c, e in failed) + "; nothing was moved")
    offsets = dict(zip([c.daemon for c in cues], [r for r, _ in _each(lambda c: clock_offset(remotes[c.daemon]),
                                                                           cues)]))
    say(f"show {show.name!r}: {len(cues)} daemons found ("
          + ", ".join(f"{d}: clock {o[0] * 1e3:+.1f} ms, round trip {o[1] * 1e3:.1f} ms" for d, o in offsets.items())
          + "); lead-in to the first frames", False)

    def prepare(c: Cue) -> Any:
        return remotes[c.daemon].ask("prepare", timeout=120.0, script=texts[c.daemon], file=str(c.script),
                                     run=runs[c.daemon], arm_timeout=60.0)
    prepared = _each(prepare, cues)
    bad = [(c, e) for c, (_, e) in zip(cues, prepared) if e is not None]
    if bad:
        stop_all(remotes)
        say("puppet show: FAILED: " + "; ".join(f"{c.daemon}: {e}" for c, e in bad), True)
        return 1
    start = time.time() + lead
    for c in cues:
        remotes[c.daemon].ask("start", run=runs[c.daemon], at=start + correction(*offsets[c.daemon]) + c.at)
    say(f"show {show.name!r} starts at {time.strftime('%H:%M:%S', time.localtime(start))}"
          f".{int(start * 1000) % 1000:03d} (in {lead:g} s)", False)
    longest = max(float(r["duration"]) + c.at for c, (r, _) in zip(cues, prepared))
    results = _each(lambda c: remotes[c.daemon].ask("result", timeout=longest + lead + 60.0,
                                                    run=runs[c.daemon], wait=longest + lead + 30.0), cues)
    return report(show, cues, results, say)


def report(show: Show, cues: list[Cue], results: list[tuple[Any, BaseException | None]], say: Say) -> int:
    """Print one line per daemon and the verdict; returns the exit status."""
    problems: list[str] = []
    skews = []
    for c, (r, err) in zip(cues, results):
        if err is not None:
            problems.append(f"{c.daemon}: {err}")
            say(f"  {c.daemon}: {err}", False)
            continue
        if not r.get("played"):
            why = r.get("why") or (r.get("error") or {}).get("message", "did not play")
            problems.append(f"{c.daemon}: {why}")
            say(f"  {c.daemon}: did not play: {why}", False)
            continue
        skew = r.get("skew")
        if skew is not None:
            skews.append(float(skew))
        stopped = " (stopped)" if r.get("stopped") else ""
        shown = "?" if skew is None else f"{skew * 1e3:+.2f} ms"
        say(f"  {c.daemon}: {c.script.name} at +{c.at:g} s: {r['frames']} frames, start skew {shown}, "
            f"{r['deadline_misses']} deadline misses{stopped}", False)
        problems.extend(f"{c.daemon}: {p}" for p in r.get("problems", []))
        if r.get("stopped"):
            problems.append(f"{c.daemon}: stopped")
    spread = (max(skews) - min(skews)) * 1e3 if skews else float("nan")
    if problems:
        say("puppet show: FAILED: " + "; ".join(problems), True)
        return 1
    say(f"puppet show: OK ({len(cues)} rigs, start skew spread {spread:.2f} ms)", False)
    return 0


def stop_all(remotes: dict[str, Remote]) -> list[str]:
    """Send ``stop`` to every daemon (in parallel); returns the daemons that could not be reached."""
    names = list(remotes)
    res = _each(lambda n: remotes[n].ask("stop", timeout=3.0), names)
    return [n for n, (_, e) in zip(names, res) if e is not None]


def stop_show(show: Show, endpoints: list[str], say: Say) -> int:
    """``puppet show --stop``: stop every daemon of ``show``; status 1 if one could not be reached."""
    session = wire.open_session((), endpoints or [wire.DEFAULT_ENDPOINT])
    try:
        remotes = {c.daemon: Remote(session, c.daemon) for c in show.cues}
        time.sleep(0.3)                     # let the session find the daemons
        missed = stop_all(remotes)
    finally:
        session.close()
    if missed:
        say(f"puppet show --stop: FAILED: not reached: {', '.join(missed)}", True)
        return 1
    say(f"puppet show --stop: OK (stop sent to {', '.join(remotes)})", False)
    return 0
