"""Easings and keyframe curves: exact endpoints, continuity where the method promises it."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.motion.interp import EASINGS, METHODS, SPLINES, Curve, Segment, cubic_bezier, easing


@pytest.mark.parametrize("name", sorted(EASINGS))
def test_easing_endpoints_exact_and_monotonic(name: str) -> None:
    f = EASINGS[name]
    assert f(0.0) == 0.0 and f(1.0) == 1.0
    u = np.linspace(0, 1, 201)
    y = np.array([f(x) for x in u])
    assert np.all(np.diff(y) >= -1e-15)


@pytest.mark.parametrize("name,v0,v1", [("ease-in", 0, 2), ("ease-out", 2, 0), ("ease-in-out", 0, 0),
                                        ("min-jerk", 0, 0), ("linear", 1, 1)])
def test_easing_end_slopes(name: str, v0: float, v1: float) -> None:
    f, h = EASINGS[name], 1e-6
    assert (f(h) - f(0)) / h == pytest.approx(v0, abs=1e-4)
    assert (f(1) - f(1 - h)) / h == pytest.approx(v1, abs=1e-4)


def test_bezier_matches_css_reference_points() -> None:
    # CSS "ease" = cubic-bezier(0.25, 0.1, 0.25, 1); solve x(s) = u by bisection independently here
    x1, y1, x2, y2 = 0.25, 0.1, 0.25, 1.0
    f = cubic_bezier(x1, y1, x2, y2)

    def bez(s: float, a: float, b: float) -> float:
        return 3 * a * s * (1 - s) ** 2 + 3 * b * s * s * (1 - s) + s ** 3

    for u in (0.1, 0.25, 0.5, 0.8, 0.95):
        lo, hi = 0.0, 1.0
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if bez(mid, x1, x2) < u else (lo, mid)
        assert f(u) == pytest.approx(bez(lo, y1, y2), abs=1e-9)
    assert f(0.0) == 0.0 and f(1.0) == 1.0
    # linear handles give the identity
    g = cubic_bezier(1 / 3, 1 / 3, 2 / 3, 2 / 3)
    assert all(g(u) == pytest.approx(u, abs=1e-9) for u in np.linspace(0, 1, 11))


def test_bezier_rejects_non_monotonic_x() -> None:
    with pytest.raises(ValueError):
        cubic_bezier(1.5, 0, 0.5, 1)


def _keys(draw_times: list[float], values: list[float]) -> tuple[np.ndarray, np.ndarray]:
    return np.cumsum(draw_times), np.asarray(values)


times_st = st.lists(st.floats(0.2, 2.0), min_size=3, max_size=7)


@settings(max_examples=40, deadline=None)
@given(times_st, st.data(), st.sampled_from(METHODS))
def test_curve_passes_through_every_key(dts: list[float], data: st.DataObject, method: str) -> None:
    t = np.cumsum(dts)
    v = data.draw(st.lists(st.floats(-3, 3), min_size=len(t), max_size=len(t)))
    handles = (0.42, 0.0, 0.58, 1.0) if method == "bezier" else None
    c = Curve(t, v, [Segment(method, handles)] * (len(t) - 1))
    for ti, vi in zip(t, v):
        assert c(ti) == pytest.approx(vi, abs=1e-9)
    assert c(t[0] - 1) == pytest.approx(v[0]) and c(t[-1] + 1) == pytest.approx(v[-1])


def _jump(c: Curve, t: float, f, h: float = 1e-7) -> float:
    return abs(f(t + h) - f(t - h))


@settings(max_examples=30, deadline=None)
@given(times_st, st.data(), st.sampled_from(("catmull-rom", "cubic", "ease-in-out", "min-jerk")))
def test_velocity_continuous_at_keys_for_c1_methods(dts: list[float], data: st.DataObject,
                                                    method: str) -> None:
    t = np.cumsum(dts)
    v = data.draw(st.lists(st.floats(-3, 3), min_size=len(t), max_size=len(t)))
    c = Curve(t, v, [Segment(method)] * (len(t) - 1))
    for ti in t[1:-1]:
        left = (c(ti) - c(ti - 1e-6)) / 1e-6
        right = (c(ti + 1e-6) - c(ti)) / 1e-6
        assert left == pytest.approx(right, abs=1e-3 * (1 + abs(left)))
    # spline ends are at rest
    assert c.velocity(t[0] + 1e-9) == pytest.approx(0.0, abs=1e-4)


@settings(max_examples=30, deadline=None)
@given(times_st, st.data())
def test_cubic_spline_is_c2(dts: list[float], data: st.DataObject) -> None:
    t = np.cumsum(dts)
    v = data.draw(st.lists(st.floats(-3, 3), min_size=len(t), max_size=len(t)))
    c = Curve(t, v, [Segment("cubic")] * (len(t) - 1))
    h = 1e-5
    vmax = 1 + max(abs(x) for x in v)
    tol = 1e-3 * vmax / min(dts) ** 2 + 20 * h * vmax / min(dts) ** 3      # one-sided differences: O(h jerk)
    for ti in t[1:-1]:
        acc_l = (c.velocity(ti - 1e-12) - c.velocity(ti - h)) / h
        acc_r = (c.velocity(ti + h) - c.velocity(ti + 1e-12)) / h
        assert acc_l == pytest.approx(acc_r, abs=tol)


def test_linear_velocity_jumps_and_analytic_velocity_matches_numeric() -> None:
    c = Curve([0, 1, 2], [0, 1, 0])
    assert c.velocity(0.5) == pytest.approx(1.0) and c.velocity(1.5) == pytest.approx(-1.0)
    cr = Curve([0, 1, 2.5, 3], [0, 2, -1, 0.5], [Segment("catmull-rom")] * 3)
    for tt in np.linspace(0.05, 2.95, 23):
        num = (cr(tt + 1e-6) - cr(tt - 1e-6)) / 2e-6
        assert cr.velocity(tt) == pytest.approx(num, rel=1e-5, abs=1e-6)


def test_catmull_rom_tangent_is_central_difference() -> None:
    # hand-computed: keys (0,0), (1,1), (3,5): tangent at t=1 is (5-0)/(3-0) = 5/3
    c = Curve([0, 1, 3], [0, 1, 5], [Segment("catmull-rom")] * 2)
    assert c.velocity(1.0 + 1e-12) == pytest.approx(5 / 3, rel=1e-6)
    assert c.velocity(1.0 - 1e-12) == pytest.approx(5 / 3, rel=1e-6)


@pytest.mark.parametrize("method", SPLINES)
def test_periodic_loop_seam_is_smooth(method: str) -> None:
    t = [0, 1, 2.5, 4]
    v = [0, 1, -0.5, 0]
    c = Curve(t, v, [Segment(method)] * 3, periodic=True)
    start = c.velocity(1e-9)
    end = c.velocity(4 - 1e-9)
    assert abs(start) > 1e-3 and start == pytest.approx(end, rel=1e-6)


def test_vector_curve_and_mixed_segments() -> None:
    c = Curve([0, 1, 2], [[0, 0, 0], [1, 2, 3], [2, 2, 2]], [Segment("linear"), Segment("ease-in-out")])
    np.testing.assert_allclose(c(0.5), [0.5, 1, 1.5])
    np.testing.assert_allclose(c(1.5), [1.5, 2, 2.5])
    np.testing.assert_allclose(c(2.0), [2, 2, 2])


def test_curve_input_errors() -> None:
    with pytest.raises(ValueError):
        Curve([0, 0], [1, 2])
    with pytest.raises(ValueError):
        Curve([0, 1, 2], [1, 2, 3], [Segment()])
    with pytest.raises(ValueError):
        easing("bezier")
    assert math.isclose(Curve([2.0], [7.0])(5.0), 7.0)
