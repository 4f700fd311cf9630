"""Easing functions and keyframe curves (pure numpy; no rig, no time source).

Easings map normalised time u in [0, 1] to progress in [0, 1], with exact endpoints (0 -> 0, 1 -> 1).
A :class:`Curve` passes through keyframes ``(t_i, v_i)`` (t in [s], v a vector in any unit) and is
evaluated segment by segment, each segment with its own method:

========================  ======================================================================
``linear``                straight line; position continuous (C0), velocity jumps at keys
``ease-in``               ``u**2`` between the two keys (starts at rest)
``ease-out``              ``1-(1-u)**2`` (ends at rest)
``ease-in-out``           smoothstep ``3u**2-2u**3``: zero velocity at both keys, so a chain of such
                          segments is C1 (velocity continuous, zero at every key)
``min-jerk``              ``10u**3-15u**4+6u**5``: zero velocity and acceleration at both keys (C2)
``bezier``                CSS-style timing function ``cubic-bezier(x1, y1, x2, y2)`` (``handles``)
``catmull-rom``           Hermite with tangents ``(v[i+1]-v[i-1]) / (t[i+1]-t[i-1])``: C1 through keys
``cubic``                 C2 cubic spline through all keys (velocity and acceleration continuous)
========================  ======================================================================

Spline ends: the curve starts and ends at rest (zero velocity) unless it is ``periodic`` (a loop whose
last key equals its first), in which case tangents wrap around so the loop seam is as smooth as the rest.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from puppet.errors import MotionError

Easing = Callable[[float], float]


def _linear(u: float) -> float:
    return u


def _ease_in(u: float) -> float:
    return u * u


def _ease_out(u: float) -> float:
    return 1.0 - (1.0 - u) * (1.0 - u)


def _ease_in_out(u: float) -> float:
    return u * u * (3.0 - 2.0 * u)


def _min_jerk(u: float) -> float:
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


#: easing name -> function of u in [0, 1]
EASINGS: dict[str, Easing] = {
    "linear": _linear,
    "ease-in": _ease_in,
    "ease-out": _ease_out,
    "ease-in-out": _ease_in_out,
    "min-jerk": _min_jerk,
}

#: methods computed from neighbouring keys (tangents), not from an easing of u
SPLINES = ("catmull-rom", "cubic")

#: every interpolation method a keyframe segment may use
METHODS = (*EASINGS, "bezier", *SPLINES)


def cubic_bezier(x1: float, y1: float, x2: float, y2: float) -> Easing:
    """The CSS timing function ``cubic-bezier(x1, y1, x2, y2)`` as an easing of u in [0, 1].

    The curve runs from (0, 0) to (1, 1) with control points (x1, y1) and (x2, y2); x1 and x2 must lie
    in [0, 1] so that x(s) is monotonic. y1, y2 may overshoot (anticipation and follow-through).
    """
    if not (0.0 <= x1 <= 1.0 and 0.0 <= x2 <= 1.0):
        raise MotionError("bezier handle x values must lie in [0, 1]")

    def coord(s: float, a: float, b: float) -> float:
        return 3.0 * a * s * (1 - s) ** 2 + 3.0 * b * s * s * (1 - s) + s ** 3

    def dcoord(s: float, a: float, b: float) -> float:
        return 3.0 * a * (1 - s) ** 2 + 6.0 * (b - a) * s * (1 - s) + 3.0 * (1 - b) * s * s

    def ease(u: float) -> float:
        if u <= 0.0:
            return 0.0
        if u >= 1.0:
            return 1.0
        lo, hi, s = 0.0, 1.0, u
        for _ in range(60):                     # Newton steps guarded by bisection
            x = coord(s, x1, x2) - u
            if abs(x) < 1e-12:
                break
            if x > 0:
                hi = s
            else:
                lo = s
            d = dcoord(s, x1, x2)
            s_new = s - x / d if d > 1e-9 else 0.5 * (lo + hi)
            s = s_new if lo < s_new < hi else 0.5 * (lo + hi)
        return coord(s, y1, y2)

    return ease


def easing(name: str, handles: Sequence[float] | None = None) -> Easing:
    """The easing called ``name`` (one of ``EASINGS`` or ``bezier`` with 4 ``handles``)."""
    if name == "bezier":
        if handles is None or len(handles) != 4:
            raise MotionError("bezier needs handles [x1, y1, x2, y2]")
        return cubic_bezier(*map(float, handles))
    return EASINGS[name]


@dataclass(frozen=True)
class Segment:
    """How a curve moves from one key to the next: a method and, for ``bezier``, its handles."""

    method: str = "linear"
    handles: tuple[float, float, float, float] | None = None


def _catmull_rom_tangents(t: np.ndarray, v: np.ndarray, periodic: bool) -> np.ndarray:
    m = np.zeros_like(v)
    n = len(t)
    if n > 2:
        m[1:-1] = (v[2:] - v[:-2]) / (t[2:] - t[:-2])[:, None]
    if periodic and n > 2:
        m[0] = m[-1] = (v[1] - v[-2]) / ((t[1] - t[0]) + (t[-1] - t[-2]))
    return m


def _cubic_tangents(t: np.ndarray, v: np.ndarray, periodic: bool) -> np.ndarray:
    """Slopes of the C2 cubic spline through the keys: clamped (zero end slopes) or periodic."""
    n = len(t)
    if n < 3:
        return np.zeros_like(v)
    h = np.diff(t)
    d = np.diff(v, axis=0) / h[:, None]                      # secant slopes, (n-1, dim)
    if not periodic:
        a = np.zeros((n, n))
        b = np.zeros_like(v)
        a[0, 0] = a[-1, -1] = 1.0                             # m_0 = m_{n-1} = 0
        for i in range(1, n - 1):
            a[i, i - 1] = 1.0 / h[i - 1]
            a[i, i] = 2.0 * (1.0 / h[i - 1] + 1.0 / h[i])
            a[i, i + 1] = 1.0 / h[i]
            b[i] = 3.0 * (d[i - 1] / h[i - 1] + d[i] / h[i])
        return np.linalg.solve(a, b)
    k = n - 1                                                 # unknowns m_0..m_{n-2}; m_{n-1} = m_0
    a = np.zeros((k, k))
    b = np.zeros((k, v.shape[1]))
    for i in range(k):
        hp, hn = h[i - 1], h[i]                               # h[-1] wraps to the last interval
        dp, dn = d[i - 1], d[i]
        a[i, (i - 1) % k] += 1.0 / hp
        a[i, i] += 2.0 * (1.0 / hp + 1.0 / hn)
        a[i, (i + 1) % k] += 1.0 / hn
        b[i] = 3.0 * (dp / hp + dn / hn)
    m = np.linalg.solve(a, b)
    return np.vstack([m, m[:1]])


class Curve:
    """A vector-valued curve through keyframes, with one :class:`Segment` per interval.

    Args:
        times: key times [s], strictly increasing, at least one.
        values: key values, shape (n,) or (n, dim), any unit.
        segments: n-1 segments (method of the interval ending at key i+1); default all ``linear``.
        periodic: wrap spline tangents around (use when the curve loops and ``values[-1] == values[0]``).

    Before the first key the curve holds the first value, after the last key the last value.
    """

    def __init__(self, times: Sequence[float], values: Sequence | np.ndarray,
                 segments: Sequence[Segment] | None = None, periodic: bool = False) -> None:
        t = np.asarray(times, dtype=float)
        v = np.asarray(values, dtype=float)
        self.scalar = v.ndim == 1
        v = v.reshape(len(t), -1)
        if len(t) < 1 or np.any(np.diff(t) <= 0):
            raise MotionError("key times must be strictly increasing")
        segs = list(segments) if segments is not None else [Segment()] * (len(t) - 1)
        if len(segs) != len(t) - 1:
            raise MotionError("need one segment per interval between keys")
        self.t, self.v, self.segments = t, v, segs
        self._ease = [easing(s.method, s.handles) if s.method not in SPLINES else None for s in segs]
        periodic = periodic and len(t) > 2 and bool(np.allclose(v[0], v[-1]))
        methods = {s.method for s in segs}
        self._m_cr = _catmull_rom_tangents(t, v, periodic) if "catmull-rom" in methods else None
        self._m_c2 = _cubic_tangents(t, v, periodic) if "cubic" in methods else None

    @property
    def duration(self) -> float:
        """Time of the last key [s]."""
        return float(self.t[-1])

    def _locate(self, time: float) -> tuple[int, float]:
        i = int(np.searchsorted(self.t, time, side="right")) - 1
        i = min(max(i, 0), len(self.t) - 2)
        h = self.t[i + 1] - self.t[i]
        return i, (time - self.t[i]) / h

    def __call__(self, time: float) -> np.ndarray | float:
        """Value at ``time`` [s] (held constant outside the key range)."""
        out = self._eval(time, derivative=False)
        return float(out[0]) if self.scalar else out

    def velocity(self, time: float) -> np.ndarray | float:
        """First derivative at ``time`` [value unit / s] (exact for splines, numeric for easings)."""
        out = self._eval(time, derivative=True)
        return float(out[0]) if self.scalar else out

    def _eval(self, time: float, derivative: bool) -> np.ndarray:
        t, v = self.t, self.v
        if len(t) == 1 or time <= t[0]:
            return np.zeros(v.shape[1]) if derivative else v[0].copy()
        if time >= t[-1]:
            return np.zeros(v.shape[1]) if derivative else v[-1].copy()
        i, u = self._locate(time)
        h = t[i + 1] - t[i]
        seg = self.segments[i]
        if seg.method in SPLINES:
            m = self._m_cr if seg.method == "catmull-rom" else self._m_c2
            assert m is not None
            p0, p1, m0, m1 = v[i], v[i + 1], m[i] * h, m[i + 1] * h
            if derivative:
                d00, d10 = 6 * u * u - 6 * u, 3 * u * u - 4 * u + 1
                d01, d11 = -6 * u * u + 6 * u, 3 * u * u - 2 * u
                return (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / h
            h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
            h01, h11 = -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
            return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
        ease = self._ease[i]
        assert ease is not None
        if derivative:
            du = 1e-6
            lo, hi = max(u - du, 0.0), min(u + du, 1.0)
            return (v[i + 1] - v[i]) * (ease(hi) - ease(lo)) / ((hi - lo) * h)
        if u >= 1.0:
            return v[i + 1].copy()
        return v[i] + (v[i + 1] - v[i]) * ease(u)
