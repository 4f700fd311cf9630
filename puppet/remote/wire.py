"""The remote schema: key expressions, versioned JSON messages, errors across the wire, Zenoh configs.

Every message is one UTF-8 JSON object with ``"v": SCHEMA_VERSION`` (docs/remote.md lists the fields). A
message with another version is refused with a ``RemoteError`` naming both versions.

Units: joint values [rad or m], positions [m], ``wall`` times [s since the Unix epoch, the host's clock],
``t`` [s on the daemon's runtime clock].
"""
from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict
from typing import Any

from puppet import errors
from puppet.errors import ConfigError, PuppetError, RemoteError
from puppet.runtime.reports import CommandReport, StreamStats

#: version of every message; bumped on any incompatible change
SCHEMA_VERSION = 1
#: where a daemon listens when ``--listen`` is not given (localhost only), and where clients look by default
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: environment variable: comma-separated Zenoh endpoints a client connects to (default ``DEFAULT_ENDPOINT``)
ENDPOINTS_ENV = "PUPPET_ZENOH_CONNECT"
#: a daemon name: what may appear in a key expression segment
NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.")


def check_name(name: str, where: str = "--name") -> str:
    """A daemon name usable as one key-expression segment (letters, digits, ``_ - .``)."""
    if not name or not set(name) <= NAME_CHARS or name.startswith("."):
        raise ConfigError(where, name, "a daemon name is letters, digits, '_', '-' or '.' (one key segment)")
    return name


def key(name: str, what: str) -> str:
    """Key expression ``puppet/NAME/what`` (what: state, target, cmd, alive)."""
    return f"puppet/{name}/{what}"


def encode(msg: Mapping[str, Any]) -> bytes:
    """One message as JSON bytes, with the schema version."""
    return json.dumps({"v": SCHEMA_VERSION, **msg}, separators=(",", ":"), allow_nan=False,
                      default=_plain).encode()


def decode(data: bytes | str, what: str = "message") -> dict[str, Any]:
    """JSON bytes -> message dict; ``RemoteError`` for garbage or another schema version."""
    try:
        msg = json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise RemoteError(f"{what}: not a puppet message (bad JSON: {exc})") from None
    if not isinstance(msg, dict):
        raise RemoteError(f"{what}: not a puppet message (expected a JSON object)")
    if msg.get("v") != SCHEMA_VERSION:
        raise RemoteError(f"{what}: schema version {msg.get('v')!r}, this puppet speaks {SCHEMA_VERSION}")
    return msg


def _plain(value: Any) -> Any:
    if isinstance(value, (set, frozenset, tuple)):
        return sorted(value) if isinstance(value, (set, frozenset)) else list(value)
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"not JSON: {type(value).__name__}")


def finite(value: float) -> float | None:
    """A float for JSON: ``None`` for inf/NaN (JSON has neither)."""
    return float(value) if math.isfinite(value) else None


# ---------------------------------------------------------------------------------------------- errors
_ERROR_ATTRS = ("file", "key", "problem", "line", "what", "name", "bus", "servo_id", "error", "meaning")


def error_to_wire(exc: BaseException) -> dict[str, Any]:
    """An exception as ``{"type", "message", "attrs"}``: its ``PuppetError`` class name (``RemoteError`` for
    anything else) and message."""
    if isinstance(exc, PuppetError):
        name = type(exc).__name__
        if not isinstance(getattr(errors, name, None), type):
            name = next(c.__name__ for c in type(exc).__mro__ if isinstance(getattr(errors, c.__name__, None), type))
        attrs = {a: getattr(exc, a) for a in _ERROR_ATTRS if isinstance(getattr(exc, a, None), (str, int))}
        return {"type": name, "message": str(exc), "attrs": attrs}
    return {"type": "RemoteError", "message": f"{type(exc).__name__}: {exc}", "attrs": {}}


def error_from_wire(err: Mapping[str, Any], daemon: str) -> PuppetError:
    """The exception a reply's error stands for: the same ``PuppetError`` class and message (unknown class
    names: ``RemoteError``)."""
    name = str(err.get("type", "RemoteError"))
    message = str(err.get("message", ""))
    cls = getattr(errors, name, None)
    if not (isinstance(cls, type) and issubclass(cls, PuppetError)):
        cls = RemoteError
        message = f"daemon {daemon!r}: {name}: {message}"
    exc = Exception.__new__(cls)
    Exception.__init__(exc, message)
    for a, v in dict(err.get("attrs") or {}).items():
        if a in _ERROR_ATTRS:
            setattr(exc, a, v)
    return exc


# ---------------------------------------------------------------------------------------------- reports
def report_to_wire(r: CommandReport) -> dict[str, Any]:
    return {"t": r.t, "goals": r.goals, "ticks": r.ticks, "clamped": sorted(r.clamped),
            "slew_limited": sorted(r.slew_limited), "torque_lost": sorted(r.torque_lost)}


def report_from_wire(m: Mapping[str, Any]) -> CommandReport:
    return CommandReport(float(m["t"]), {k: float(v) for k, v in m["goals"].items()},
                         {k: int(v) for k, v in m["ticks"].items()}, set(m.get("clamped", ())),
                         set(m.get("slew_limited", ())), set(m.get("torque_lost", ())))


def stats_to_wire(s: StreamStats) -> dict[str, Any]:
    out = asdict(s)
    out["rate_limit"] = finite(s.rate_limit)
    return out


def stats_from_wire(m: Mapping[str, Any]) -> StreamStats:
    kw = dict(m)
    kw["rate_limit"] = math.inf if kw.get("rate_limit") is None else kw["rate_limit"]
    known = StreamStats.__dataclass_fields__
    return StreamStats(**{k: v for k, v in kw.items() if k in known})


# ---------------------------------------------------------------------------------------------- zenoh
def zenoh_config(listen: Iterable[str] = (), connect: Iterable[str] = (), config_file: str | None = None) -> Any:
    """A peer-mode Zenoh config: listening on ``listen``, connecting to ``connect``, multicast scouting off
    (peers are found through the endpoints given and gossip, never by multicast on the LAN).
    ``config_file``: a Zenoh JSON5 config (TLS, user/password: docs/remote.md) loaded first; the endpoints
    given here replace its own."""
    import zenoh

    if config_file:
        try:
            conf = zenoh.Config.from_file(config_file)
        except Exception as exc:  # noqa: BLE001 - zenoh raises its own error type
            raise ConfigError(config_file, "", f"not a valid Zenoh config: {exc}") from None
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "false")
    listen, connect = list(listen), list(connect)
    for what, eps in (("listen", listen), ("connect", connect)):
        for ep in eps:
            if "/" not in ep:
                raise ConfigError(f"--{what}", ep, "expected a Zenoh endpoint such as tcp/127.0.0.1:7447")
        if eps or not config_file:
            conf.insert_json5(f"{what}/endpoints", json.dumps(eps))
    return conf


def open_session(listen: Iterable[str] = (), connect: Iterable[str] = (), config_file: str | None = None) -> Any:
    """Open a Zenoh session (``zenoh_config``); a port in use or a bad endpoint is a ``RemoteError``."""
    try:
        import zenoh
    except ImportError:
        raise ConfigError("<remote>", "zenoh", "eclipse-zenoh is not installed: pip install 'puppet[remote]'") \
            from None
    listen, connect = list(listen), list(connect)
    conf = zenoh_config(listen, connect, config_file)
    try:
        return zenoh.open(conf)
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own error type
        raise RemoteError(f"cannot open a Zenoh session (listen {list(listen)}, connect {list(connect)}): "
                          f"{exc}") from None
