"""YAML reading for config files: safe, rejects duplicate keys, remembers line numbers.

Mappings come back as ``LineDict`` (``.line`` of the mapping, ``.key_lines[key]``), sequences as
``LineList`` (``.line``), so validators can point at the line of a bad key.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from puppet.errors import ConfigError


class LineDict(dict):
    """A dict that knows the 1-based line of itself and of each key."""

    line: int | None = None
    key_lines: dict


class LineList(list):
    """A list that knows its 1-based line."""

    line: int | None = None


class _Loader(yaml.SafeLoader):
    pass


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> LineDict:
    loader.flatten_mapping(node)
    out = LineDict()
    out.line = node.start_mark.line + 1
    out.key_lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in out:
            raise _Duplicate(key, key_node.start_mark.line + 1, out.key_lines[key])
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_lines[key] = key_node.start_mark.line + 1
    return out


def _construct_sequence(loader: _Loader, node: yaml.SequenceNode) -> LineList:
    out = LineList(loader.construct_object(child, deep=True) for child in node.value)
    out.line = node.start_mark.line + 1
    return out


class _Duplicate(Exception):
    def __init__(self, key: Any, line: int, first: int) -> None:
        self.key, self.line, self.first = key, line, first


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


def load_yaml(path: str | Path, error: type[ConfigError] = ConfigError) -> Any:
    """Read a YAML file; syntax errors and duplicate keys raise ``error`` naming file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(str(path), "", f"cannot read file: {exc.strerror or exc}") from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - SafeLoader subclass
    except _Duplicate as dup:
        raise error(str(path), str(dup.key), f"duplicate key (first defined on line {dup.first})",
                    line=dup.line) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise error(str(path), "", f"YAML syntax error: {problem}", line=line) from None


def line_of(container: Any, key: Any = None) -> int | None:
    """The line of ``container[key]`` (or of the container itself) when known."""
    if key is not None and isinstance(container, LineDict):
        return container.key_lines.get(key, container.line)
    return getattr(container, "line", None)
