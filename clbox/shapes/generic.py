"""Shapes defined in every dimension: ball, cube, cross (L1 ball), p-norm ball and the gauge escape hatch."""
from __future__ import annotations

from typing import Any

import numpy as np

from .registry import (
    ParamSpec,
    Primitive,
    argmax_terms,
    inv,
    inv2,
    l1,
    linf,
    linf_terms,
    norm,
    radial_grad,
    register,
    squared,
)

_POS: dict[str, Any] = dict(lo=0.0, lo_open=True)

register(Primitive(
    name="ball", params=[ParamSpec("r", default=1.0, **_POS, doc="radius")],
    emit=lambda c: f"return {c.lane(c.slot(0))};",
    gauge2=lambda c: f"return v_dot(q, q) * {inv2(c.slot(0))};",
    grad=lambda c: f"*g = v_splat(L(0)); return {c.lane(c.slot(0))};",
    reference=lambda q, v, kids, dim, **_: np.full(len(q), v[0]),
    doc="circle / sphere / hypersphere of radius r: plain sphere inversion",
    aliases={"circle": {2}, "sphere": {3}, "hypersphere": {4}},
))

register(Primitive(
    name="cube", params=[ParamSpec("h", default=1.0, **_POS, doc="half-side")],
    emit=lambda c: f"return {c.slot(0)} * v_len(q) / clbox_linf(q);",
    gauge2=lambda c: squared(f"clbox_linf(q) * {inv(c.slot(0))}"),
    grad=lambda c: argmax_terms(linf_terms(c.dim)) + radial_grad(c.slot(0), "d", "gd"),
    reference=lambda q, v, kids, dim, **_: v[0] * norm(q) / linf(q),
    doc="square / cube / tesseract of half-side h (the paper's cube inversion: |I| = h|q|/max|q_i|)",
    aliases={"square": {2}, "hypercube": {4}},
))

register(Primitive(
    name="cross",
    params=[ParamSpec("h", default=1.0, **_POS, doc="vertex radius (vertices at distance h on the axes)")],
    emit=lambda c: f"return {c.slot(0)} * v_len(q) / clbox_l1(q);",
    gauge2=lambda c: squared(f"clbox_l1(q) * {inv(c.slot(0))}"),
    grad=lambda c: "lane_t d = clbox_l1(q); vec_t gd = v_sgn(q); " + radial_grad(c.slot(0), "d", "gd"),
    reference=lambda q, v, kids, dim, **_: v[0] * norm(q) / l1(q),
    doc="L1 ball |x|_1 <= h: diamond / octahedron / 16-cell with vertices on the axes at distance h "
        "(h is the vertex radius; octahedron(h) is the same solid given by its inradius)",
    aliases={"diamond": {2}, "cell16": {4}},
))


def _pnorm_ref(q, v, kids, dim, **_):
    r, p = v
    a = np.abs(q)
    m = a.max(axis=1, keepdims=True)
    s = np.sum((a / m) ** p, axis=1) ** (1.0 / p)
    return r * norm(q) / (m[:, 0] * s)


register(Primitive(
    name="pnorm",
    params=[ParamSpec("r", default=1.0, **_POS, doc="radius on the axes"),
            ParamSpec("p", default=2.0, lo=0.05, hi=1e4, doc="exponent: 2 ball, 1 cross, large -> cube")],
    emit=lambda c: (f"vec_t a = v_abs(q); lane_t m = clbox_linf(q); "
                    f"vec_t t = v_pow(v_divs(a, m), {c.lane(c.slot(1))}); "
                    f"return {c.slot(0)} * v_len(q) / (m * L_POW(v_hsum(t), L((real)1 / {c.slot(1)})));"),
    # |q|_p = m S^(1/p) has the gradient sgn(q_i) (|q_i| / |q|_p)^(p - 1) (infinite on an axis plane for
    # p < 1: a cusp)
    grad=lambda c: (f"vec_t a = v_abs(q); lane_t m = clbox_linf(q); "
                    f"vec_t t = v_pow(v_divs(a, m), {c.lane(c.slot(1))}); "
                    f"lane_t d = m * L_POW(v_hsum(t), L((real)1 / {c.slot(1)})); "
                    f"vec_t gd = v_mul(v_sgn(q), v_pow(v_divs(a, d), L({c.slot(1)} - (real)1))); "
                    + radial_grad(c.slot(0), "d", "gd")),
    reference=_pnorm_ref,
    doc="p-norm ball |x|_p <= r: p = 2 is the ball, p -> infinity the cube (the sphere-to-cube morph)",
))


def _gauge_grad(c) -> str:
    body, value, gradient = c.formula_grad("u")
    return (f"lane_t n_ = v_len(q); vec_t u = v_divs(q, n_); {body} lane_t rho_ = clbox_guard((real)1 / {value}); "
            f"*g = v_muls(v_sub(u, v_divs({gradient}, {value})), rho_ / n_); return rho_;")


def _gauge_ref(q, v, kids, dim, node=None, params=None, **_):
    from ..ir.evaluate import evaluate

    u = q / norm(q)[:, None]
    with np.errstate(all="ignore"):
        g = np.broadcast_to(np.asarray(evaluate(node.args[0], params or {}, u), dtype=np.float64), (len(q),))
    return 1.0 / g


register(Primitive(
    name="gauge", params=[ParamSpec("g", kind="formula", doc="g(x, y, z, w), homogeneous of degree 1")],
    emit=lambda c: f"vec_t u = v_divs(q, v_len(q)); lane_t g = {c.formula('u')}; return clbox_guard((real)1 / g);",
    # rho(q) = |q| / g(q) for g homogeneous of degree 1: grad rho = rho (u - grad g(u) / g(u)) / |q|
    grad=lambda c: _gauge_grad(c),
    reference=_gauge_ref, nslots=lambda dim: 0,
    doc="the shape whose boundary is g = 1 for a user formula g, positively homogeneous of degree 1: "
        "rho(u) = 1/g(u). The escape hatch for shapes clbox does not ship",
))
