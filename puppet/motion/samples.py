"""Dense keyframes stored compactly: a track's ``samples:`` table (format: docs/motion.md#dense-keyframes).

```yaml
tracks:
  - name: mocap
    samples:
      joints: [waist, neck.yaw]        # the columns [deg or m]
      rate: 120                        # optional: row k is at k / rate [s]; without it a row starts with `at`
      values: |
        0.0 2.64 2.04
        0.5 2.70 1.98
```

The table is one YAML block scalar, so a loader reads it as one string (no node per number) and numpy
splits it; 10 minutes of a 24-joint clip load in a fraction of a second. Values are linear between rows.
Rows count against the script's keyframe budget (``limits.MAX_KEYFRAMES``) before any number is
converted; every bad row is a ``ScriptError`` at its own line. ``SampleTrack`` plays a table
(vectorised: one index search and one row interpolation per frame).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from puppet import limits
from puppet.errors import ScriptError
from puppet.motion.timeline import State, Track, TrackSample

SAMPLE_KEYS = ("joints", "rate", "values")


@dataclass(frozen=True, eq=False)
class SamplesSpec:
    """A parsed ``samples:`` table, in the file's units.

    Attributes:
        joints: the DoF names of the columns.
        times: (k,) row times [s], strictly increasing, from 0 when ``rate`` is given.
        values: (k, len(joints)) [deg or m].
        joint_lines: the line of ``joints`` (for name errors); ``line``: the line of ``values``.
    """

    joints: tuple[str, ...]
    times: np.ndarray
    values: np.ndarray
    file: str
    key: str
    line: int | None = None
    joint_lines: int | None = None
    rate: float | None = field(default=None)

    def error(self, problem: str, choices: Any = None, key: str = "joints") -> ScriptError:
        """A ScriptError at ``key`` of the table."""
        return ScriptError(self.file, f"{self.key}.{key}", problem, choices,
                           line=self.joint_lines if key == "joints" else self.line)


def parse_samples(p: Any, value: Any, key: str, container: Any, item: Any, budget: Any) -> SamplesSpec:
    """Validate a ``samples:`` mapping (``p``: the script parser with its ``Fields`` and file)."""
    f = p.f
    d = f.mapping(value, key, SAMPLE_KEYS, container, item)
    for need in ("joints", "values"):
        if need not in d:
            raise p.fail(f"{key}.{need}", "missing: a samples table needs 'joints' (the columns) and "
                         "'values' (a block of rows)", SAMPLE_KEYS, container=container, item=item)
    names = f.seq(d["joints"], f"{key}.joints", d, "joints")
    joints = tuple(f.name(n, f"{key}.joints[{i}]", d, "joints") for i, n in enumerate(names))
    if len(set(joints)) != len(joints):
        dup = sorted({n for n in joints if joints.count(n) > 1})
        raise p.fail(f"{key}.joints", f"duplicate DoF names {dup}", container=d, item="joints")
    rate = None
    if "rate" in d:
        rate = f.number(d["rate"], f"{key}.rate", d, "rate", minimum=1e-3, maximum=100_000)
    text = d["values"]
    vline = p.where(f"{key}.values", d, "values").line
    if not isinstance(text, str):
        raise p.fail(f"{key}.values", "expected a block of rows (`values: |`, then one row per line: "
                     + ("the joint values" if rate else "the time [s], then the joint values") + ")",
                     container=d, item="values")
    width = len(joints) + (0 if rate else 1)
    n = text.count("\n") + 1
    if budget.keyframes + n > limits.MAX_KEYFRAMES + 1:      # quick bound before anything is split
        rows = sum(1 for ln in text.splitlines() if ln.strip())
        if budget.keyframes + rows > limits.MAX_KEYFRAMES:
            raise p.fail(f"{key}.values", f"the script has more than {limits.MAX_KEYFRAMES:,} keyframes (all "
                         f"tracks and includes): this table adds {rows:,} rows", container=d, item="values")
    flat = text.split()
    rows_n = len(flat) // width if width else 0
    table: np.ndarray | None = None
    if flat and len(flat) == rows_n * width:
        try:
            table = np.array(flat, dtype=float).reshape(rows_n, width)
        except ValueError:
            table = None
        if table is not None and table.shape[0] != sum(1 for ln in text.splitlines() if ln.strip()):
            table = None                                   # the right count, but not row by row
    if table is None:
        raise _bad_row(p, text, width, f"{key}.values", vline, rate)
    if not np.all(np.isfinite(table)):
        r = int(np.flatnonzero(~np.all(np.isfinite(table), axis=1))[0])
        raise _at_row(p, text, r, f"{key}.values", vline, "NaN or inf in this row")
    budget.keyframes += rows_n
    if budget.keyframes > limits.MAX_KEYFRAMES:
        raise p.fail(f"{key}.values", f"the script has more than {limits.MAX_KEYFRAMES:,} keyframes (all tracks "
                     "and includes)", container=d, item="values")
    if rate:
        times = np.arange(rows_n, dtype=float) / rate
        values = table
    else:
        times, values = table[:, 0].copy(), table[:, 1:].copy()
        if times[0] < 0:
            raise _at_row(p, text, 0, f"{key}.values", vline, f"time {times[0]:g} s is negative")
        bad = np.flatnonzero(np.diff(times) <= 0)
        if len(bad):
            r = int(bad[0]) + 1
            raise _at_row(p, text, r, f"{key}.values", vline, f"row times must increase ({times[r]:g} s "
                          f"after {times[r - 1]:g} s)")
    values.flags.writeable = False
    times.flags.writeable = False
    return SamplesSpec(joints, times, values, p.file, key, vline, p.where(f"{key}.joints", d, "joints").line,
                       rate)


def _rows(text: str) -> list[tuple[int, str]]:
    """(offset of the line within the block, text) of every non-blank row."""
    return [(i, ln) for i, ln in enumerate(text.splitlines()) if ln.strip()]


def _line(base: int | None, offset: int) -> int | None:
    return None if base is None else base + 1 + offset       # a block scalar's rows start below its key


def _at_row(p: Any, text: str, r: int, key: str, base: int | None, problem: str) -> ScriptError:
    offset, _ = _rows(text)[r]
    return ScriptError(p.file, f"{key}[{r}]", problem, line=_line(base, offset))


def _bad_row(p: Any, text: str, width: int, key: str, base: int | None, rate: float | None) -> ScriptError:
    """The error for the first row with the wrong count of numbers or one that is not a number."""
    rows = _rows(text)
    if not rows:
        return ScriptError(p.file, key, "empty: a samples table needs at least one row", line=base)
    what = "the joint values" if rate else "the time [s], then the joint values"
    for r, (offset, ln) in enumerate(rows):
        words = ln.split()
        if len(words) != width:
            return ScriptError(p.file, f"{key}[{r}]", f"row has {len(words)} numbers, expected {width} "
                               f"({what})", line=_line(base, offset))
        for c, w in enumerate(words):
            try:
                float(w)
            except ValueError:
                return ScriptError(p.file, f"{key}[{r}]", f"column {c + 1}: {w[:40]!r} is not a number",
                                   line=_line(base, offset))
    return ScriptError(p.file, key, "unreadable table", line=base)   # pragma: no cover - unreachable


class SampleTrack(Track):
    """A compiled ``samples:`` table: rows at ``times`` [s], ``values`` (k, m) [rad or m] for the DoF
    indices ``dofs``; linear between rows. A table whose first row is after 0 s starts from where the
    puppet is (``mode: set``) or from 0 (``mode: add``), as a keyframe track does."""

    def __init__(self, name: str, mode: str, start: float, loop: bool, repeat: int, times: np.ndarray,
                 values: np.ndarray, dofs: list[int]) -> None:
        super().__init__(name, mode, start, loop, repeat, float(times[-1]))
        self.times, self.values, self.dofs = times, values, list(dofs)
        self.active_dofs.update(self.dofs)
        self.reset()

    def reset(self) -> None:
        """Forget the captured start so the track can be played again."""
        self._t: np.ndarray | None = None
        self._v: np.ndarray | None = None
        self._j = -1                               # the row the last sample fell after

    def _build(self, state: State) -> None:
        if self.times[0] > 0:
            first = np.array([0.0 if self.mode == "add" else state.joint_value(i) for i in self.dofs])
            self._t = np.concatenate([[0.0], self.times])
            self._v = np.vstack([first, self.values])
        else:
            self._t, self._v = self.times, self.values

    def sample(self, t: float, state: State) -> TrackSample | None:
        loc = self._local(t)
        if loc is None:
            return None
        if self._t is None:
            self._build(state)
        assert self._t is not None and self._v is not None
        tl = loc[1]
        times, values = self._t, self._v
        j = self._j                                # frames go forward: step the cursor, search on a jump
        if not (0 <= j < len(times) - 1 and times[j] <= tl < times[j + 1]):
            j = j + 1 if 0 <= j + 1 < len(times) - 1 and times[j + 1] <= tl < times[j + 2] else \
                int(np.searchsorted(times, tl, side="right")) - 1
            self._j = j
        if j < 0:
            row = values[0]
        elif j >= len(times) - 1:
            row = values[-1]
        else:
            u = (tl - times[j]) / (times[j + 1] - times[j])
            row = values[j] + (values[j + 1] - values[j]) * u
        return TrackSample(dict(zip(self.dofs, row.tolist())), {})
