"""Typed field readers for config validation: each names the file, the key path and the problem."""
from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np

from puppet.errors import ConfigError, RigError
from puppet.rig.yaml_io import line_of


class Fields:
    """Reads values out of a parsed YAML document, raising ``error_type`` with file, key and line."""

    def __init__(self, file: str, error_type: type[ConfigError] = RigError) -> None:
        self.file = file
        self.error_type = error_type

    def fail(self, key: str, problem: str, choices: Iterable[object] | None = None,
             container: Any = None, item: Any = None) -> ConfigError:
        """Build (not raise) the error for ``key``; ``container[item]`` gives the line when known."""
        line = line_of(container, item) if container is not None else None
        return self.error_type(self.file, key, problem, choices, line=line)

    def mapping(self, value: Any, key: str, allowed: Iterable[str] | None = None,
                container: Any = None, item: Any = None) -> dict:
        """A mapping whose keys are all in ``allowed`` (when given)."""
        if value is None:
            value = {}
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a mapping, got {_kind(value)}", container=container, item=item)
        if allowed is not None:
            allowed = list(allowed)
            for k in value:
                if k not in allowed:
                    raise self.fail(_join(key, str(k)), "unknown key", allowed, container=value, item=k)
        return value

    def number(self, value: Any, key: str, container: Any = None, item: Any = None,
               minimum: float | None = None, maximum: float | None = None) -> float:
        """A finite real number within [minimum, maximum]."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {_kind(value)}", container=container, item=item)
        if not math.isfinite(value):
            raise self.fail(key, f"expected a finite number, got {value}", container=container, item=item)
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be >= {minimum}, got {value}", container=container, item=item)
        if maximum is not None and value > maximum:
            raise self.fail(key, f"must be <= {maximum}, got {value}", container=container, item=item)
        return float(value)

    def integer(self, value: Any, key: str, container: Any = None, item: Any = None,
                minimum: int | None = None, maximum: int | None = None) -> int:
        """An integer within [minimum, maximum]."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {_kind(value)}", container=container, item=item)
        if (minimum is not None and value < minimum) or (maximum is not None and value > maximum):
            raise self.fail(key, f"must be in {minimum}..{maximum}, got {value}", container=container,
                            item=item)
        return value

    def string(self, value: Any, key: str, container: Any = None, item: Any = None,
               choices: Iterable[str] | None = None) -> str:
        """A non-empty string, one of ``choices`` when given."""
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"expected a non-empty string, got {_kind(value)}", choices,
                            container=container, item=item)
        if choices is not None and value not in list(choices):
            raise self.fail(key, f"unknown value {value!r}", choices, container=container, item=item)
        return value

    def vector(self, value: Any, key: str, n: int, container: Any = None, item: Any = None) -> np.ndarray:
        """A list of ``n`` finite numbers."""
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise self.fail(key, f"expected a list of {n} numbers, got {_kind(value)}",
                            container=container, item=item)
        return np.array([self.number(v, f"{key}[{i}]", container, item) for i, v in enumerate(value)])

    def unit_axis(self, value: Any, key: str, container: Any = None, item: Any = None) -> np.ndarray:
        """A non-zero 3-vector, returned normalised."""
        v = self.vector(value, key, 3, container, item)
        norm = float(np.linalg.norm(v))
        if norm < 1e-9:
            raise self.fail(key, "axis is the zero vector", container=container, item=item)
        return v / norm


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"{type(value).__name__} {value!r}"
