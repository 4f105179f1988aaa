"""2D shapes: ellipse, regular polygon, superellipse, Fernandez-Guasti squircle and Gielis supershape.

Every emitter works on the point ``q`` (never zero) and returns the radial distance rho(q/|q|) using
only ``real``/``lane_t`` arithmetic and the lane helpers, so float32 and float64, scalar and packet
builds share one source. Each reference is a float64
NumPy implementation written from the user-facing values by a different route (polar angle, ray
intersection or log-domain formulas) so the two can check each other.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .registry import ParamSpec, Primitive, norm, radial_grad, register

TWO_D = frozenset({2})

# Sizes (semi-axes, radii) are kept inside [1e-6, 1e6]: every intermediate (q / a, rho^2) then stays
# well inside float32's range, and no fractal has a use for a wider span.
SIZE: dict[str, Any] = dict(lo=1e-6, hi=1e6)

# Gielis radii can overflow or underflow for large exponents (|cos|^1000, S^(-1/0.001)); they are
# clamped to [SUPER_MIN, SUPER_MAX] so every direction gets a finite positive radius. Exponents are
# kept >= 1e-6 (not merely > 0) so no float32 slot can become a denormal or zero.
EXPONENT: dict[str, Any] = dict(lo=1e-6, hi=1000.0)
SUPER_MIN, SUPER_MAX = 1e-6, 1e6
LOG_SUPER_MAX = math.log(SUPER_MAX)


def lit(x: float) -> str:
    """A C literal of type real, printed with 17 significant digits (exact in float64 builds)."""
    return f"(real){float(x):.17g}"


# ---------------------------------------------------------------------------------------------
# ellipse

def _ellipse_emit(c) -> str:
    # q / (a, b) stays within [1e-6, 1e6] per component for a, b in range: length() cannot overflow.
    return (f"vec_t w = v_div(q, v_make({c.lane(c.slot(0))}, {c.lane(c.slot(1))})); "
            f"return v_len(q) / v_len(w);")


def axes_grad(c, dim: int) -> str:
    """The derivative rule of the ellipse and the ellipsoid, rho = |q| / |w| with w = q / a:
    G = |w| has the gradient (w / a) / |w|."""
    axes = ", ".join(c.lane(c.slot(i)) for i in range(dim))
    return (f"const vec_t av = v_make({axes}); vec_t w = v_div(q, av); lane_t d = v_len(w); "
            f"vec_t gd = v_divs(v_div(w, av), d); " + radial_grad("L(1)", "d", "gd"))


def _ellipse_ref(q, v, kids, dim, **_):
    a, b = v
    t = np.arctan2(q[:, 1], q[:, 0])
    return a * b / np.sqrt((a * np.sin(t)) ** 2 + (b * np.cos(t)) ** 2)


register(Primitive(
    name="ellipse", dims=TWO_D,
    params=[ParamSpec("a", default=1.0, **SIZE, doc="semi-axis along x"),
            ParamSpec("b", default=1.0, **SIZE, doc="semi-axis along y")],
    emit=_ellipse_emit, reference=_ellipse_ref, grad=lambda c: axes_grad(c, 2),
    doc="ellipse (x/a)^2 + (y/b)^2 = 1 with semi-axes a along x and b along y",
))


# ---------------------------------------------------------------------------------------------
# regular polygon

def _polygon_pack(dim, v):
    n, r = v
    # sector, half-sector and apothem in float64; 2*(pi/n) and pi/n round consistently in float32.
    return [2.0 * math.pi / n, math.pi / n, r * math.cos(math.pi / n)]


def _polygon_emit(c) -> str:
    sector, half, apothem = c.slot(0), c.slot(1), c.slot(2)
    # t in [-pi, pi]; 2*pi is a whole number of sectors, so floor() on negative t needs no shift.
    # Rounding can put f a hair outside [0, sector] at a sector edge (a vertex): clamping there is
    # exact because rho is continuous at the vertices, and cos() of |f - half| <= pi/3 is >= 0.5.
    return (f"lane_t t = L_ATAN2(q.y, q.x); "
            f"lane_t f = t - L_FLOOR(t / {sector}) * {sector}; "
            f"f = L_CLAMP(f, L(0), L({sector})); "
            f"return {apothem} / L_COS(f - {half});")


def _polygon_grad(c) -> str:
    """d rho / dt = rho tan(f - half), times grad t (the radius's own statements first)."""
    half, apothem = c.slot(1), c.slot(2)
    radius = _polygon_emit(c)
    return (radius[:radius.rindex("return")]
            + f"lane_t cf = L_COS(f - {half}); lane_t rho_ = {apothem} / cf; "
            f"*g = v_muls(clbox_dangle(q), rho_ * L_SIN(f - {half}) / cf); return rho_;")


def _polygon_ref(q, v, kids, dim, **_):
    # Ray / polygon intersection: the ray u*s meets the line of edge k (outward unit normal at angle
    # (2k+1)pi/n, distance apothem) at s = apothem / (u . n_k); the boundary is the nearest such hit,
    # i.e. apothem / max_k (u . n_k).
    n, r = int(v[0]), v[1]
    u = q / norm(q)[:, None]
    ang = (2 * np.arange(n) + 1) * np.pi / n
    normals = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return r * np.cos(np.pi / n) / np.max(u @ normals.T, axis=1)


register(Primitive(
    name="polygon", dims=TWO_D,
    params=[ParamSpec("n", default=6.0, lo=3, hi=1000, integer=True, doc="number of sides"),
            ParamSpec("r", default=1.0, **SIZE, doc="circumradius (centre to vertex)")],
    emit=_polygon_emit, reference=_polygon_ref, pack=_polygon_pack, nslots=lambda dim: 3, grad=_polygon_grad,
    doc="regular n-gon with circumradius r and its first vertex on the +x axis (angle 0); "
        "the apothem is r*cos(pi/n)",
))


# ---------------------------------------------------------------------------------------------
# superellipse

def _superellipse_emit(c) -> str:
    a, b, p = c.slot(0), c.slot(1), c.slot(2)
    # Divide by the largest term before pow: (w/m)^p <= 1 never overflows, the sum is in [1, 2].
    return (f"vec_t w = v_div(v_abs(q), v_make(L({a}), L({b}))); lane_t m = L_MAX(w.x, w.y); "
            f"vec_t t = v_pow(v_divs(w, m), L({p})); "
            f"return v_len(q) / (m * L_POW(t.x + t.y, L((real)1 / {p})));")


def _superellipse_grad(c) -> str:
    """G = |w|_p (w = |q| / (a, b)) has the gradient sgn(q_i) / a_i (w_i / G)^(p - 1) (the radius's own
    statements first)."""
    a, b, p = c.slot(0), c.slot(1), c.slot(2)
    radius = _superellipse_emit(c)
    return (radius[:radius.rindex("return")]
            + f"lane_t d = m * L_POW(t.x + t.y, L((real)1 / {p})); "
            f"vec_t gd = v_mul(v_div(v_sgn(q), v_make(L({a}), L({b}))), v_pow(v_divs(w, d), L({p} - (real)1))); "
            + radial_grad("L(1)", "d", "gd"))


def _superellipse_ref(q, v, kids, dim, **_):
    # Polar form r = a b / (|b cos t|^p + |a sin t|^p)^(1/p), evaluated in the log domain, with
    # (cos t, sin t) the unit direction itself (sin(pi) != 0 in floating point, and |1e-16|^0.05 is
    # not small).
    a, b, p = v
    u = q / norm(q)[:, None]
    with np.errstate(divide="ignore"):
        la = p * np.log(np.abs(b * u[:, 0]))
        lb = p * np.log(np.abs(a * u[:, 1]))
    return a * b * np.exp(-np.logaddexp(la, lb) / p)


register(Primitive(
    name="superellipse", dims=TWO_D,
    params=[ParamSpec("a", default=1.0, **SIZE, doc="semi-axis along x"),
            ParamSpec("b", default=1.0, **SIZE, doc="semi-axis along y"),
            ParamSpec("p", default=2.0, lo=0.05, hi=1e4,
                      doc="exponent: 2 ellipse, 1 rhombus, < 1 astroid-like star, large -> rectangle")],
    emit=_superellipse_emit, reference=_superellipse_ref, grad=_superellipse_grad,
    doc="Lame curve |x/a|^p + |y/b|^p = 1: semi-axes a along x and b along y, exponent p",
))


# ---------------------------------------------------------------------------------------------
# Fernandez-Guasti squircle

def _squircle_emit(c) -> str:
    r, s = c.slot(0), c.slot(1)
    # rho = r sqrt(2) sqrt(1 - sqrt(1 - K)) / sqrt(K), K = s^2 sin^2 2t, rationalised with
    # 1 - sqrt(1 - K) = K / (1 + sqrt(1 - K)) into rho = r sqrt(2 / (1 + sqrt(1 - K))), and
    # 1 - K = cos^2 2t + (1 - s)(1 + s) sin^2 2t (two non-negative terms: no cancellation anywhere).
    # sin 2t and cos 2t come straight from the components.
    return (f"lane_t n2 = v_dot(q, q); "
            f"lane_t s2 = (real)2 * q.x * q.y / n2; "
            f"lane_t c2 = (q.x - q.y) * (q.x + q.y) / n2; "
            f"lane_t d = L_SQRT(c2 * c2 + ((real)1 - {s}) * ((real)1 + {s}) * s2 * s2); "
            f"return {r} * L_SQRT((real)2 / ((real)1 + d));")


def _squircle_grad(c) -> str:
    """With d^2 = 1 - s^2 sin^2 2t: d rho / dt = rho s^2 sin 2t cos 2t / (d (1 + d)); at the square's
    corners (s = 1, d = 0) a kink, read as 0."""
    r, s = c.slot(0), c.slot(1)
    return (f"lane_t n2 = v_dot(q, q); "
            f"lane_t s2 = (real)2 * q.x * q.y / n2; "
            f"lane_t c2 = (q.x - q.y) * (q.x + q.y) / n2; "
            f"lane_t d = L_SQRT(c2 * c2 + ((real)1 - {s}) * ((real)1 + {s}) * s2 * s2); "
            f"lane_t rho_ = {r} * L_SQRT((real)2 / ((real)1 + d)); "
            f"lane_t dt = L_SEL(d > (real)0, rho_ * {s} * {s} * s2 * c2 / (d * ((real)1 + d)), L(0)); "
            f"*g = v_muls(clbox_dangle(q), dt); return rho_;")


def _squircle_ref(q, v, kids, dim, **_):
    # The quadratic in rho^2 from substituting (rho cos t, rho sin t) into the implicit equation,
    # A rho^4 - rho^2 + r^2 = 0 with A = s^2 sin^2(2t) / (4 r^2), solved for the smaller root by the
    # cancellation-free form rho^2 = 2 r^2 / (1 + sqrt(1 - 4 A r^2)); the discriminant is written
    # as cos^2 2t + (1 - s^2) sin^2 2t, which equals 1 - s^2 sin^2 2t.
    r, s = v
    t = np.arctan2(q[:, 1], q[:, 0])
    disc = np.cos(2 * t) ** 2 + (1.0 - s * s) * np.sin(2 * t) ** 2
    return np.sqrt(2.0 * r * r / (1.0 + np.sqrt(disc)))


register(Primitive(
    name="squircle", dims=TWO_D,
    params=[ParamSpec("r", default=1.0, **SIZE, doc="radius on the axes"),
            ParamSpec("s", default=0.5, lo=0.0, hi=1.0,
                      doc="squareness: 0 the circle of radius r, 1 the square of half-side r")],
    emit=_squircle_emit, reference=_squircle_ref, grad=_squircle_grad,
    doc="Fernandez-Guasti squircle x^2 + y^2 - (s/r)^2 x^2 y^2 = r^2: touches the circle of radius r on "
        "the axes; squareness s morphs it from that circle (s = 0) to the square of half-side r (s = 1, "
        "corners at radius r*sqrt(2))",
))


# ---------------------------------------------------------------------------------------------
# Gielis supershape

def gielis_log_c(x: str, n1: str, n2: str, n3: str, a: str, b: str, out: str) -> str:
    """C statements setting ``lane_t out`` to the clamped Gielis radius at angle argument x (= m t/4),
    computed in the log domain: log S = log(|cos x/a|^n2 + |sin x/b|^n3) by log-sum-exp, then
    r = exp(-log S / n1) with the exponent clamped. log(0) = -inf is harmless: at most one of the two
    terms can vanish, so the larger one is always finite."""
    return (f"lane_t {out}_la = {n2} * L_LOG(L_ABS(L_COS({x})) / {a}); "
            f"lane_t {out}_lb = {n3} * L_LOG(L_ABS(L_SIN({x})) / {b}); "
            f"lane_t {out}_hi = L_MAX({out}_la, {out}_lb); "
            f"lane_t {out}_ls = {out}_hi + L_LOG1P(L_EXP(L_MIN({out}_la, {out}_lb) - {out}_hi)); "
            f"lane_t {out} = L_EXP(L_CLAMP(-{out}_ls / {n1}, L(-{lit(LOG_SUPER_MAX)}), L({lit(LOG_SUPER_MAX)})));")


def gielis_dlog_c(x: str, n1: str, n2: str, n3: str, out: str) -> str:
    """C statements setting ``lane_t out_d`` to d ln r / dx for the radius ``out`` of ``gielis_log_c``
    (after it): -(w_a la' + w_b lb') / n1 with the log-sum-exp weights w = exp(l - log S),
    la' = -n2 tan x, lb' = n3 cot x; 0 where the radius is clamped, and a term whose weight is 0 (its
    cos or sin vanishes) left out."""
    return (f"lane_t {out}_cx = L_COS({x}); lane_t {out}_sx = L_SIN({x}); "
            f"lane_t {out}_wa = L_EXP({out}_la - {out}_ls); lane_t {out}_wb = L_EXP({out}_lb - {out}_ls); "
            f"lane_t {out}_da = L_SEL({out}_wa > (real)0, -{n2} * {out}_wa * {out}_sx / {out}_cx, L(0)); "
            f"lane_t {out}_db = L_SEL({out}_wb > (real)0, {n3} * {out}_wb * {out}_cx / {out}_sx, L(0)); "
            f"lane_t {out}_d = L_SEL(L_ABS({out}_ls / {n1}) < {lit(LOG_SUPER_MAX)}, "
            f"-({out}_da + {out}_db) / {n1}, L(0));")


def gielis_ref(x, n1, n2, n3, a=1.0, b=1.0):
    """The Gielis radius (|cos x / a|^n2 + |sin x / b|^n3)^(-1/n1), straight from the formula in
    float64 (overflow gives inf or 0), clamped to [SUPER_MIN, SUPER_MAX]."""
    with np.errstate(all="ignore"):
        s = np.abs(np.cos(x) / a) ** n2 + np.abs(np.sin(x) / b) ** n3
        r = s ** (-1.0 / n1)
    return np.clip(np.nan_to_num(r, nan=SUPER_MAX, posinf=SUPER_MAX), SUPER_MIN, SUPER_MAX)


def _supershape_emit(c) -> str:
    m, n1, n2, n3, a, b = (c.slot(i) for i in range(6))
    return (f"lane_t x = {m} * L_ATAN2(q.y, q.x) * (real)0.25; "
            + gielis_log_c("x", n1, n2, n3, a, b, "r") + " return r;")


def _supershape_grad(c) -> str:
    m, n1, n2, n3, a, b = (c.slot(i) for i in range(6))
    return (f"lane_t x = {m} * L_ATAN2(q.y, q.x) * (real)0.25; "
            + gielis_log_c("x", n1, n2, n3, a, b, "r") + " " + gielis_dlog_c("x", n1, n2, n3, "r")
            + f" *g = v_muls(clbox_dangle(q), r * r_d * {m} * (real)0.25); return r;")


def _supershape_ref(q, v, kids, dim, **_):
    m, n1, n2, n3, a, b = v
    t = np.arctan2(q[:, 1], q[:, 0])
    return gielis_ref(m * t / 4.0, n1, n2, n3, a, b)


register(Primitive(
    name="supershape", dims=TWO_D,
    params=[ParamSpec("m", default=4.0, lo=0.0, hi=64.0, doc="rotational symmetry (number of lobes)"),
            ParamSpec("n1", default=1.0, **EXPONENT, doc="overall exponent"),
            ParamSpec("n2", default=1.0, **EXPONENT, doc="exponent of the cos term"),
            ParamSpec("n3", default=1.0, **EXPONENT, doc="exponent of the sin term"),
            ParamSpec("a", default=1.0, **SIZE, doc="cos-term scale"),
            ParamSpec("b", default=1.0, **SIZE, doc="sin-term scale")],
    emit=_supershape_emit, reference=_supershape_ref, grad=_supershape_grad,
    doc="Gielis superformula r(t) = (|cos(m t/4)/a|^n2 + |sin(m t/4)/b|^n3)^(-1/n1), t the polar angle "
        "in (-pi, pi]; radii clamped to [1e-6, 1e6] so extreme exponents stay finite",
))
