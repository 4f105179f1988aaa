"""Tests for clbox.anim.interpolate: hand-computed values, key/shape properties, errors."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clbox.anim.interpolate import (
    DEFAULT_SHAPE_INTERPOLATION,
    INTERPOLATION_NAMES,
    CatmullRom,
    CubicBezier,
    Easing,
    Monotone,
    Track,
    parse_interpolation,
)
from clbox.errors import ClboxError

ALL_SPECS = [n for n in INTERPOLATION_NAMES if n != "cubic-bezier"] + [
    "catmull-rom(0.5)",
    "catmull-rom(1)",
    "cubic-bezier(0.1, 0.7, 0.9, -0.3)",
]


def hermite(y0, y1, m0, m1, h, u):
    """Cubic Hermite on a segment of length h with tangents in value-per-frame (test reference)."""
    return (
        (2 * u**3 - 3 * u**2 + 1) * y0
        + (u**3 - 2 * u**2 + u) * h * m0
        + (-2 * u**3 + 3 * u**2) * y1
        + (u**3 - u**2) * h * m1
    )


# strategies ---------------------------------------------------------------------------------------

gaps = st.floats(min_value=0.05, max_value=50.0, allow_nan=False)
vals = st.floats(min_value=-1000.0, max_value=1000.0, allow_nan=False)


@st.composite
def keysets(draw, min_keys=1, max_keys=8, values=vals):
    n = draw(st.integers(min_keys, max_keys))
    start = draw(st.floats(min_value=-100.0, max_value=100.0, allow_nan=False))
    frames = [start]
    for _ in range(n - 1):
        frames.append(frames[-1] + draw(gaps))
    # Gaps this small relative to start can collapse in float; the property needs strictly increasing.
    if any(b <= a for a, b in zip(frames, frames[1:])):
        frames = [start + i for i in range(n)]
    return [(f, draw(values)) for f in frames]


# hand-computed values -----------------------------------------------------------------------------


def test_linear_values():
    t = Track([(0, 0.0), (10, 20.0), (20, -10.0)], "linear")
    assert t.value(2.5) == pytest.approx(5.0)
    assert t.value(15) == pytest.approx(5.0)
    assert t.value(-5) == 0.0 and t.value(99) == -10.0  # hold
    assert isinstance(t.value(3), float)


def test_step_holds_left_key():
    t = Track([(0, 1.0), (10, 5.0), (20, 2.0)], "step")
    assert t.value(0) == 1.0
    assert t.value(9.999) == 1.0
    assert t.value(10) == 5.0
    assert t.value(19.5) == 5.0
    assert t.value(20) == 2.0


def test_smoothstep_and_smootherstep_values():
    t = Track([(0, 0.0), (4, 16.0)], "smoothstep")
    # 3u^2 - 2u^3 at u = 0.25 is 0.15625
    assert t.value(1) == pytest.approx(16.0 * 0.15625)
    assert t.value(2) == pytest.approx(8.0)
    s = Track([(0, 0.0), (4, 1.0)], "smootherstep")
    u = 0.25
    assert s.value(1) == pytest.approx(6 * u**5 - 15 * u**4 + 10 * u**3)


def test_catmull_rom_matches_hand_derived_hermite_non_uniform():
    keys = [(0, 0.0), (10, 10.0), (15, 0.0), (30, 5.0)]
    t = Track(keys, "catmull-rom")
    # tangents (value/frame): ends = half the end segment slope (duplicated end key),
    # interior = (y[k+1] - y[k-1]) / (x[k+1] - x[k-1])
    m = [0.5 * 10 / 10, (0 - 0) / 15, (5 - 10) / 20, 0.5 * 5 / 15]
    assert t.value(12.5) == pytest.approx(hermite(10, 0, m[1], m[2], 5, 0.5))
    assert t.value(12.5) == pytest.approx(5.15625)  # 5 + 0.125 * 5 * 0.25
    assert t.value(4) == pytest.approx(hermite(0, 10, m[0], m[1], 10, 0.4))
    assert t.value(27) == pytest.approx(hermite(0, 5, m[2], m[3], 15, 0.8))


def test_catmull_rom_uniform_grid_is_classic_catmull_rom():
    p = [1.0, 4.0, -2.0, 3.0, 0.5]
    t = Track([(i * 2.0, v) for i, v in enumerate(p)], "catmull-rom")
    # classic uniform Catmull-Rom on the middle segment P1..P2 (neighbours P0, P3)
    for u in (0.2, 0.5, 0.9):
        p0, p1, p2, p3 = p[1], p[2], p[3], p[4]
        classic = 0.5 * (
            2 * p1
            + (-p0 + p2) * u
            + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u**2
            + (-p0 + 3 * p1 - 3 * p2 + p3) * u**3
        )
        assert t.value(2.0 * (2 + u)) == pytest.approx(classic)
    # end segment with P[-1] = P[0]
    u = 0.3
    p0, p1, p2, p3 = p[0], p[0], p[1], p[2]
    classic = 0.5 * (2 * p1 + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u**2 + (-p0 + 3 * p1 - 3 * p2 + p3) * u**3)
    assert t.value(2.0 * u) == pytest.approx(classic)


def test_catmull_rom_tension():
    keys = [(0, 0.0), (10, 10.0), (20, 0.0), (30, 10.0)]
    half = Track(keys, "catmull-rom(0.5)")
    m1 = 0.5 * (0 - 0) / 20
    m2 = 0.5 * (10 - 10) / 20
    assert half.value(15) == pytest.approx(hermite(10, 0, m1, m2, 10, 0.5))
    keys = [(0, 0.0), (10, 10.0), (20, 30.0)]
    full = Track(keys, "catmull-rom(1)")  # zero tangents: per-segment smoothstep
    smooth = Track(keys, "smoothstep")
    for f in (2.0, 7.5, 13.0, 18.0):
        assert full.value(f) == pytest.approx(smooth.value(f))
    half = Track(keys, "catmull-rom(0.5)")
    std = Track(keys, "catmull-rom")
    assert half.value(5) != pytest.approx(std.value(5))


def test_cubic_bezier_css_ease():
    ease = parse_interpolation("ease")
    assert ease.ease(0.5) == pytest.approx(0.8024, abs=1e-4)
    same = parse_interpolation("cubic-bezier(0.25, 0.1, 0.25, 1.0)")
    assert same.ease(0.5) == pytest.approx(ease.ease(0.5), abs=1e-9)
    t = Track([(0, 0.0), (10, 100.0)], "ease")
    assert t.value(5) == pytest.approx(80.24, abs=0.01)
    lin = parse_interpolation("cubic-bezier(0, 0, 1, 1)")
    for u in (0.1, 0.37, 0.8):
        assert lin.ease(u) == pytest.approx(u, abs=1e-6)


def test_css_named_beziers():
    assert parse_interpolation("ease-in-out").ease(0.5) == pytest.approx(0.5, abs=1e-6)
    e = parse_interpolation("ease-in-out")
    for u in (0.1, 0.3):
        assert e.ease(u) + e.ease(1 - u) == pytest.approx(1.0, abs=1e-6)
    assert parse_interpolation("ease-in").ease(0.5) < 0.5 < parse_interpolation("ease-out").ease(0.5)


@given(
    st.floats(0, 1), st.floats(-2, 3), st.floats(0, 1), st.floats(-2, 3), st.floats(0, 1)
)
@settings(max_examples=200, deadline=None)
def test_cubic_bezier_solves_x_to_tolerance(x1, y1, x2, y2, t):
    b = CubicBezier(x1, y1, x2, y2)
    s = b.parameter(t)
    assert 0.0 <= s <= 1.0
    assert abs(b._x(s) - t) < 1e-7
    assert b.ease(0.0) == 0.0 and b.ease(1.0) == 1.0


def test_easings_net_values():
    v = lambda name, u: parse_interpolation(name).ease(u)  # noqa: E731
    assert v("ease-in-quad", 0.5) == pytest.approx(0.25)
    assert v("ease-out-cubic", 0.5) == pytest.approx(0.875)
    assert v("ease-in-out-quad", 0.25) == pytest.approx(0.125)
    assert v("ease-in-out-quint", 0.75) == pytest.approx(1 - 16 * 0.25**5)
    assert v("ease-in-quart", 0.5) == pytest.approx(0.0625)
    assert v("ease-in-sine", 0.5) == pytest.approx(1 - math.cos(math.pi / 4))
    assert v("ease-out-sine", 0.5) == pytest.approx(math.sin(math.pi / 4))
    assert v("ease-in-out-expo", 0.5) == pytest.approx(0.5)
    assert v("ease-in-expo", 0.5) == pytest.approx(2.0**-5)
    assert v("ease-out-circ", 0.5) == pytest.approx(math.sqrt(0.75))
    assert v("ease-in-back", 0.5) == pytest.approx(2.70158 * 0.125 - 1.70158 * 0.25)
    assert v("ease-in-back", 0.2) < 0.0  # back overshoots below the start


@pytest.mark.parametrize("name", [n for n in INTERPOLATION_NAMES if n.startswith("ease-")])
def test_every_easing_starts_at_0_ends_at_1_and_is_continuous(name):
    e = parse_interpolation(name)
    assert isinstance(e, Easing)
    assert e.ease(0.0) == 0.0 and e.ease(1.0) == 1.0
    assert abs(e.ease(1e-9)) < 1e-3 and abs(e.ease(1 - 1e-9) - 1.0) < 1e-3
    assert abs(e.ease(0.5 - 1e-9) - e.ease(0.5 + 1e-9)) < 1e-3  # circ is sqrt-steep here
    for prefix in ("ease-in-", "ease-out-", "ease-in-out-"):
        if name.startswith(prefix):
            family = name[len(prefix):]
            assert f"ease-in-{family}" in INTERPOLATION_NAMES


def test_required_easing_families_exist():
    for fam in ("quad", "cubic", "quart", "quint", "sine", "expo", "circ", "back"):
        for kind in ("in", "out", "in-out"):
            parse_interpolation(f"ease-{kind}-{fam}")


def test_log_is_geometric():
    t = Track([(0, 1.0), (10, 100.0)], "log")
    assert t.value(5) == pytest.approx(10.0)
    assert t.value(2.5) == pytest.approx(100.0**0.25)
    t = Track([(0, 2.0), (4, 32.0), (8, 2.0)], "log")
    assert t.value(2) == pytest.approx(8.0)
    assert t.value(6) == pytest.approx(8.0)


def test_monotone_flat_between_equal_keys_and_two_keys_linear():
    t = Track([(0, 0.0), (10, 1.0), (20, 1.0), (30, 0.0)], "monotone")
    for f in np.linspace(10, 20, 23):
        assert t.value(f) == 1.0
    two = Track([(0, 3.0), (8, 7.0)], "monotone")
    assert two.value(2) == pytest.approx(4.0)
    assert DEFAULT_SHAPE_INTERPOLATION == "monotone"
    assert isinstance(parse_interpolation(DEFAULT_SHAPE_INTERPOLATION), Monotone)


def test_monotone_matches_pchip_reference():
    # Reference numbers from scipy.interpolate.PchipInterpolator([0, 1, 3, 4], [0, 2, 3, 7])
    # (scipy 1.17, computed offline): tangents 2.5, 6/7, 36/37, 31/6; values below.
    xs, ys = [0.0, 1.0, 3.0, 4.0], [0.0, 2.0, 3.0, 7.0]
    t = Track(list(zip(xs, ys)), "monotone")
    d = [2.0, 0.5, 4.0]
    h = [1.0, 2.0, 1.0]

    def harm(i):
        w1, w2 = 2 * h[i] + h[i - 1], h[i] + 2 * h[i - 1]
        return (w1 + w2) / (w1 / d[i - 1] + w2 / d[i])

    m0 = ((2 * h[0] + h[1]) * d[0] - h[0] * d[1]) / (h[0] + h[1])
    m3 = ((2 * h[2] + h[1]) * d[2] - h[2] * d[1]) / (h[2] + h[1])
    m = [m0, harm(1), harm(2), m3]
    assert m == pytest.approx([2.5, 6 / 7, 36 / 37, 31 / 6])
    assert [t.value(0.5), t.value(2.0), t.value(3.5)] == pytest.approx(
        [1.2053571428571428, 2.471042471042471, 4.475788288288288], abs=1e-12
    )
    other = Track([(0, 1.0), (10, -2.0), (15, -2.0), (30, 5.0), (31, 0.0)], "monotone")
    assert [other.value(f) for f in (3, 12, 20, 30.5)] == pytest.approx(
        [-0.383, -2.0, -0.18518518518518545, 3.1677083333333336], abs=1e-12
    )
    assert t.value(0.5) == pytest.approx(hermite(0, 2, m[0], m[1], 1, 0.5))
    assert t.value(2.0) == pytest.approx(hermite(2, 3, m[1], m[2], 2, 0.5))
    assert t.value(3.5) == pytest.approx(hermite(3, 7, m[2], m[3], 1, 0.5))


# properties ---------------------------------------------------------------------------------------


@given(keysets(min_keys=2), st.lists(st.floats(0.0, 1.0), min_size=1, max_size=12))
@settings(max_examples=300, deadline=None)
def test_monotone_never_overshoots_and_is_monotone_per_segment(keys, us):
    t = Track(keys, "monotone")
    for (xa, a), (xb, b) in zip(keys, keys[1:]):
        lo, hi = min(a, b), max(a, b)
        tol = 1e-9 * max(1.0, abs(a), abs(b))
        samples = [t.value(xa + u * (xb - xa)) for u in sorted(us)]
        for v in samples:
            assert lo - tol <= v <= hi + tol
        diffs = np.diff(samples)
        if b >= a:
            assert np.all(diffs >= -tol)
        else:
            assert np.all(diffs <= tol)
        if a == b:
            assert all(v == a for v in samples)


@given(keysets(min_keys=1), st.sampled_from(ALL_SPECS), st.sampled_from(["hold", "loop", "ping-pong"]))
@settings(max_examples=300, deadline=None)
def test_every_interpolator_passes_exactly_through_keys(keys, spec, extend):
    if spec == "log":
        keys = [(f, abs(v) + 0.001) for f, v in keys]
    t = Track(keys, spec, extend=extend)
    for f, v in keys:
        assert t.value(f) == v


@given(keysets(min_keys=1, values=st.floats(1e-3, 1e6)))
@settings(max_examples=100, deadline=None)
def test_log_passes_through_keys_and_stays_between(keys):
    t = Track(keys, "log")
    for (xa, a), (xb, b) in zip(keys, keys[1:]):
        v = t.value(0.5 * (xa + xb))
        assert min(a, b) * (1 - 1e-12) <= v <= max(a, b) * (1 + 1e-12)
        assert v == pytest.approx(math.sqrt(a * b), rel=1e-9)


@given(keysets(min_keys=2), st.floats(0.0, 0.999))
@settings(max_examples=200, deadline=None)
def test_step_holds_left_key_property(keys, u):
    t = Track(keys, "step")
    for (xa, a), (xb, _b) in zip(keys, keys[1:]):
        f = xa + u * (xb - xa)
        if f < xb:
            assert t.value(f) == a


def test_angle_short_way():
    t = Track([(0, 350.0), (10, 10.0)], angle=True)
    mid = t.value(5)
    assert abs(((mid + 180) % 360) - 180) < 1e-9
    assert t.value(10) == 370.0  # returned unwrapped
    back = Track([(0, 10.0), (10, 350.0)], angle=True)
    assert back.value(5) == pytest.approx(0.0)
    assert back.value(10) == -10.0
    plain = Track([(0, 350.0), (10, 10.0)])
    assert plain.value(5) == pytest.approx(180.0)


@given(st.floats(0, 360, exclude_max=True), st.floats(0, 360, exclude_max=True), st.sampled_from(["linear", "catmull-rom", "monotone"]))
@settings(max_examples=200, deadline=None)
def test_angle_tracks_take_the_short_way(a, b, spec):
    t = Track([(0, a), (10, b)], spec, angle=True)
    start, end = t.value(0), t.value(10)
    assert start == a
    assert abs(end - start) <= 180.0 + 1e-9
    assert (end - b) % 360.0 == pytest.approx(0.0, abs=1e-9) or (end - b) % 360.0 == pytest.approx(360.0, abs=1e-9)
    # the midpoint lies on the short arc, halfway
    mid = t.value(5)
    assert mid == pytest.approx(0.5 * (start + end), abs=1e-9)


def test_angle_multi_key_unwrap_accumulates():
    t = Track([(0, 0.0), (10, 120.0), (20, 240.0), (30, 0.0)], angle=True)
    assert t.value(30) == 360.0
    assert t.value(25) == pytest.approx(300.0)


# extend modes -------------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", ["linear", "catmull-rom", "monotone", "smoothstep"])
def test_loop_periodicity(spec):
    keys = [(10, 0.0), (20, 5.0), (25, -3.0), (40, 0.0)]
    t = Track(keys, spec, extend="loop")
    span = 30.0
    for f in np.linspace(10, 40, 37):
        for k in (-2, -1, 1, 3):
            assert t.value(f + k * span) == pytest.approx(t.value(f), abs=1e-9)
    assert t.value(45) == pytest.approx(t.value(15))
    assert t.value(5) == pytest.approx(t.value(35))


def test_loop_catmull_rom_is_smooth_across_the_loop_point():
    keys = [(0, 0.0), (10, 5.0), (20, -5.0), (30, 0.0)]
    t = Track(keys, "catmull-rom", extend="loop")
    eps = 1e-4
    before = (t.value(30) - t.value(30 - eps)) / eps
    after = (t.value(30 + eps) - t.value(30)) / eps
    assert before == pytest.approx(after, rel=1e-3, abs=1e-3)
    assert before == pytest.approx((5.0 - (-5.0)) / 20.0, rel=1e-3)  # wrapped central difference
    held = Track(keys, "catmull-rom", extend="hold")
    assert (held.value(30) - held.value(30 - eps)) / eps == pytest.approx(0.5 * 5.0 / 10.0, rel=1e-3)


def test_ping_pong():
    keys = [(0, 0.0), (10, 10.0), (20, 4.0)]
    t = Track(keys, "catmull-rom", extend="ping-pong")
    for d in (0.5, 3.0, 7.25, 19.0):
        assert t.value(20 + d) == pytest.approx(t.value(20 - d))
        assert t.value(-d) == pytest.approx(t.value(d))
    for f in np.linspace(0, 40, 17):
        assert t.value(f + 40) == pytest.approx(t.value(f))
        assert t.value(f - 80) == pytest.approx(t.value(f))
    assert t.value(40) == pytest.approx(0.0)


def test_hold():
    t = Track([(0, 1.0), (10, 2.0)], "catmull-rom")
    assert t.value(-100) == 1.0 and t.value(1e6) == 2.0


def test_single_key_is_constant():
    for spec in ALL_SPECS:
        for extend in ("hold", "loop", "ping-pong"):
            t = Track([(5, 3.0)], spec, extend=extend)
            assert t.value(-10) == t.value(5) == t.value(77.5) == 3.0
    v = Track([(5, [1, 2])])
    np.testing.assert_array_equal(v.value(0), [1.0, 2.0])


# vectors ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", ["linear", "catmull-rom", "monotone", "ease-in-out-sine", "log"])
def test_vector_track_is_componentwise(spec):
    keys = [(0, (1.0, 2.0, 30.0)), (7, (4.0, 2.0, 3.0)), (12, (2.0, 9.0, 3.0)), (20, (5.0, 1.0, 10.0))]
    t = Track(keys, spec)
    parts = [Track([(f, v[c]) for f, v in keys], spec) for c in range(3)]
    for f in np.linspace(-2, 22, 31):
        v = t.value(f)
        assert isinstance(v, np.ndarray) and v.dtype == np.float64 and v.shape == (3,)
        np.testing.assert_allclose(v, [p.value(f) for p in parts], rtol=0, atol=1e-12)
    arr = t.values([0, 3.5, 20])
    assert arr.shape == (3, 3)
    np.testing.assert_array_equal(arr[0], [1.0, 2.0, 30.0])


def test_numpy_inputs_accepted():
    t = Track([(np.int64(0), np.array([1.0, 2.0])), (np.float32(4), np.array([3, 4]))])
    np.testing.assert_allclose(t.value(2), [2.0, 3.0])
    s = Track([(0, np.float64(1.0)), (2, np.array(3.0))])
    assert s.value(1) == pytest.approx(2.0) and isinstance(s.value(1), float)


def test_speed_50_tracks_1000_frames():
    tracks = [
        Track([(0, 1.0 + i), (100, 3.0), (300, 2.0 + i), (700, 2.5), (1000, 5.0)], spec)
        for i in range(10)
        for spec in ("monotone", "catmull-rom", "linear", "ease-in-out-cubic", "ease")
    ]
    assert len(tracks) == 50
    start = time.perf_counter()
    for t in tracks:
        for f in range(1000):
            t.value(f + 0.5)
    assert time.perf_counter() - start < 1.0


# errors -------------------------------------------------------------------------------------------


def err(fn, *args, **kw) -> str:
    with pytest.raises(ClboxError) as info:
        fn(*args, **kw)
    return str(info.value)


def test_unknown_interpolation_suggests():
    assert err(parse_interpolation, "cubic-bezeir(0.1, 0.2, 0.3, 0.4)") == (
        "unknown interpolation 'cubic-bezeir' (did you mean cubic-bezier?)"
    )
    assert err(parse_interpolation, "smoothstpe") == "unknown interpolation 'smoothstpe' (did you mean smoothstep?)"
    assert err(parse_interpolation, "ease-in-out-sin") == (
        "unknown interpolation 'ease-in-out-sin' (did you mean ease-in-out-sine?)"
    )
    assert err(parse_interpolation, "zzzz") == "unknown interpolation 'zzzz'"
    assert err(Track, [(0, 1.0)], "lienar") == "unknown interpolation 'lienar' (did you mean linear?)"


def test_bad_interpolation_arguments():
    assert err(parse_interpolation, "cubic-bezier(1.5, 0, 0.5, 1)") == "cubic-bezier x1 must be in [0, 1], got 1.5"
    assert err(parse_interpolation, "cubic-bezier(0.5, 0, -0.1, 1)") == "cubic-bezier x2 must be in [0, 1], got -0.1"
    assert err(parse_interpolation, "cubic-bezier(0.1, 0.2, 0.3)") == (
        "cubic-bezier needs 4 numbers (x1, y1, x2, y2), got 3"
    )
    assert err(parse_interpolation, "cubic-bezier(0.1, a, 0.3, 1)") == "cubic-bezier argument 'a' is not a number"
    assert err(parse_interpolation, "cubic-bezier(0.1, nan, 0.3, 1)") == "cubic-bezier argument 'nan' must be finite"
    assert "needs 4 numbers" in err(parse_interpolation, "cubic-bezier")
    assert err(parse_interpolation, "catmull-rom(1.5)") == "catmull-rom tension must be in [0, 1], got 1.5"
    assert err(parse_interpolation, "catmull-rom(0.1, 0.2)") == "catmull-rom takes 1 number (the tension), got 2"
    assert err(parse_interpolation, "linear(3)") == "interpolation 'linear' takes no arguments"
    assert err(parse_interpolation, "   ") == "empty interpolation name"
    assert err(parse_interpolation, "cubic-bezier(0,0") == "cannot read interpolation 'cubic-bezier(0,0'"


def test_parse_canonical_and_case():
    assert parse_interpolation("  Catmull-Rom ( 0.25 ) ") == CatmullRom(0.25)
    assert parse_interpolation("catmull-rom(0)").spec == "catmull-rom"
    assert parse_interpolation("LINEAR").spec == "linear"
    m = Monotone()
    assert parse_interpolation(m) is m


def test_bad_track_keys():
    assert err(Track, [(0, 1.0), (0, 2.0)]) == "key frames must be strictly increasing (frame 0 comes after frame 0)"
    assert err(Track, [(0, 1.0), (5, 2.0), (3, 0.0)]) == (
        "key frames must be strictly increasing (frame 3 comes after frame 5)"
    )
    assert err(Track, []) == "a track needs at least one key"
    assert err(Track, [(0, 1.0), (1, [1.0, 2.0])]) == "key at frame 1 mixes a scalar and a vector value"
    assert err(Track, [(0, [1.0, 2.0]), (1, [1.0, 2.0, 3.0])]) == (
        "key value at frame 1 has 3 components, the first key has 2"
    )
    assert err(Track, [(0, "x")]) == "key value at frame 0 must be a number or a list of numbers, got 'x'"
    assert err(Track, [(0, float("inf"))]) == "key value at frame 0 must be finite, got inf"
    assert err(Track, [(0, 1.0)], extend="pingpong") == "unknown extend mode 'pingpong' (did you mean ping-pong?)"
    assert err(Track, [(0, 1.0), (5, 0.0)], "log") == "log interpolation needs positive keys, got 0 at frame 5"
    assert err(Track, [(0, [1.0, -2.0])], "log") == "log interpolation needs positive keys, got -2 at frame 0"
    assert err(Track, [(0, 1.0), (5, 2.0), (9, -1.0)], "log") == (
        "log interpolation needs positive keys, got -1 at frame 9"
    )
