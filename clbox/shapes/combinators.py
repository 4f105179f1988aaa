"""Combinators (union, intersect, blend) and transforms (scale, rotate) of radial functions."""
from __future__ import annotations

import math

import numpy as np

from .registry import ParamSpec, Primitive, inv2, register

_SHAPES = ParamSpec("shapes", kind="shapes")


def _fold(fn: str, c) -> str:
    body = f"lane_t r = {c.child(0)};"
    for j in range(1, c.children()):
        body += f" r = {fn}(r, {c.child(j)});"
    return body + " return r;"


def _fold_grad(op: str):
    """The active branch's radius and gradient: union takes the largest radius (op ">"), intersect the
    smallest ("<"); on a tie the first child's (a kink, where either is a one-sided gradient)."""
    def emit(c) -> str:
        body = f"vec_t g0; lane_t r = {c.dchild(0, 'q', 'g0')};"
        for j in range(1, c.children()):
            body += (f" {{ vec_t gj; const lane_t rj = {c.dchild(j, 'q', 'gj')}; const mask_t m_ = rj {op} r;"
                     f" r = L_SEL(m_, rj, r); g0 = v_sel(m_, gj, g0); }}")
        return body + " *g = g0; return r;"
    return emit


def _fold_ref(np_fn):
    def ref(q, v, kids, dim, **_):
        out = kids[0](q)
        for k in kids[1:]:
            out = np_fn(out, k(q))
        return out
    return ref


register(Primitive(
    name="union", params=[_SHAPES], category="combinator",
    emit=lambda c: _fold("L_MAX", c), reference=_fold_ref(np.maximum),
    gauge2=lambda c: _fold("L_MIN", c),  # the largest radius is the smallest gauge
    grad=_fold_grad(">"),
    doc="union of star shapes: the largest radius in each direction (also written a | b)",
))

register(Primitive(
    name="intersect", params=[_SHAPES], category="combinator",
    emit=lambda c: _fold("L_MIN", c), reference=_fold_ref(np.minimum),
    gauge2=lambda c: _fold("L_MAX", c),
    grad=_fold_grad("<"),
    doc="intersection of star shapes: the smallest radius in each direction (also written a & b)",
))

register(Primitive(
    name="blend",
    params=[ParamSpec("a", kind="shape"), ParamSpec("b", kind="shape"),
            ParamSpec("t", default=0.5, lo=0.0, hi=1.0, doc="0 gives a, 1 gives b")],
    category="combinator",
    emit=lambda c: f"return L_MIX({c.child(0)}, {c.child(1)}, {c.slot(0)});",
    grad=lambda c: (f"vec_t ga, gb; const lane_t a = {c.dchild(0, 'q', 'ga')}; "
                    f"const lane_t b = {c.dchild(1, 'q', 'gb')}; "
                    f"*g = v_fmas(v_sub(gb, ga), L({c.slot(0)}), ga); return L_MIX(a, b, {c.slot(0)});"),
    reference=lambda q, v, kids, dim, **_: kids[0](q) * (1 - v[0]) + kids[1](q) * v[0],
    doc="linear blend of the radii of a and b (the paper's sphere/cube blend)",
))

register(Primitive(
    name="scale",
    params=[ParamSpec("s", kind="shape"), ParamSpec("k", default=1.0, lo=0.0, lo_open=True, doc="factor")],
    category="transform",
    emit=lambda c: f"return {c.slot(0)} * {c.child(0)};",
    gauge2=lambda c: f"return {c.child(0)} * {inv2(c.slot(0))};",
    grad=lambda c: (f"vec_t gs; const lane_t r = {c.slot(0)} * {c.dchild(0, 'q', 'gs')}; "
                    f"*g = v_muls(gs, L({c.slot(0)})); return r;"),
    reference=lambda q, v, kids, dim, **_: v[0] * kids[0](q),
    doc="the shape s enlarged by the factor k about its centre",
))

# Rotation planes per dimension, in the order they are applied to the point.
PLANES = {
    2: [("a", (0, 1))],
    3: [("x", (1, 2)), ("y", (2, 0)), ("z", (0, 1))],  # X, then Y, then Z, as in the reference
    4: [("xy", (0, 1)), ("xz", (0, 2)), ("xw", (0, 3)), ("yz", (1, 2)), ("yw", (1, 3)), ("zw", (2, 3))],
}


def _rotate_params(dim: int):
    return [ParamSpec("s", kind="shape"),
            *[ParamSpec(name, default=0.0, doc=f"degrees in the {name} plane" if dim == 4 else "degrees")
              for name, _ in PLANES[dim]]]


def rotation_matrix(dim: int, angles) -> np.ndarray:
    """Matrix M with q_shape = M q: the plane rotations applied in PLANES order (float64)."""
    m = np.eye(dim)
    for (_name, (i, j)), deg in zip(PLANES[dim], angles):
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        r = np.eye(dim)
        r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
        m = r @ m
    return m


def _rotate_emit(c) -> str:
    comps = "xyzw"[:c.dim]
    rows = []
    for i in range(c.dim):
        rows.append(" + ".join(f"{c.slot(i * c.dim + j)} * q.{comps[j]}" for j in range(c.dim)))
    return f"vec_t r = v_make({', '.join(rows)}); return {c.child(0, 'r')};"


def _rotate_grad(c) -> str:
    """rho(M q) has the gradient M^T (grad rho)(M q)."""
    comps = "xyzw"[:c.dim]
    rows = [" + ".join(f"{c.slot(i * c.dim + j)} * q.{comps[j]}" for j in range(c.dim)) for i in range(c.dim)]
    back = [" + ".join(f"{c.slot(i * c.dim + j)} * gr.{comps[i]}" for i in range(c.dim)) for j in range(c.dim)]
    return (f"vec_t r = v_make({', '.join(rows)}); vec_t gr; const lane_t v = {c.dchild(0, 'r', 'gr')}; "
            f"*g = v_make({', '.join(back)}); return v;")


def _rotate_ref(q, v, kids, dim, **_):
    # Independent of rotation_matrix: rotate the points plane by plane.
    p = q.copy()
    for (_name, (i, j)), deg in zip(PLANES[dim], v):
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        pi, pj = p[:, i].copy(), p[:, j].copy()
        p[:, i] = c * pi - s * pj
        p[:, j] = s * pi + c * pj
    return kids[0](p)


register(Primitive(
    name="rotate", params=_rotate_params, category="transform",
    emit=_rotate_emit, reference=_rotate_ref, gauge2=_rotate_emit, grad=_rotate_grad,
    pack=lambda dim, v: rotation_matrix(dim, v).reshape(-1).tolist(),
    nslots=lambda dim: dim * dim,
    doc="the shape s evaluated at the rotated point, exactly as the reference shaders do: "
        "rotate(s, a) in 2D; rotate(s, x=, y=, z=) in 3D (X, then Y, then Z, degrees); "
        "rotate(s, xy=, xz=, xw=, yz=, yw=, zw=) in 4D (the six planes in that order)",
))
