"""3D shapes: box, ellipsoid, the face-normal Platonic solids and the paper's Gielis supershape.

The Platonic solids are given by their inradius h (the distance from the centre to every face):
rho(u) = h / max_n (u . n) over the unit face normals n, the "platonic" method of the reference
implementation (math note 2.2). The normals are fixed structure, emitted as C literals with 17
significant digits so float64 builds carry them exactly; the references rebuild the full normal sets
independently (sign patterns and cyclic permutations) and use max (u . n) rather than max |u . n|.
"""
from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from .planar import EXPONENT, SIZE, axes_grad, gielis_dlog_c, gielis_log_c, gielis_ref, lit
from .registry import ParamSpec, Primitive, argmax_terms, inv, linf_terms, norm, radial_grad, register, squared

THREE_D = frozenset({3})
PHI = (1.0 + math.sqrt(5.0)) / 2.0
SQRT3 = math.sqrt(3.0)


def _unit(v):
    n = math.sqrt(sum(x * x for x in v))
    return tuple(x / n for x in v)


def _cyclic(v):
    return [v, (v[2], v[0], v[1]), (v[1], v[2], v[0])]


# Normals for the C code. Tetrahedron: all four (they are not +- pairs). The others: one of each
# +- pair, used as max |q . n|.
C_NORMALS = {
    "tetrahedron": [_unit(v) for v in [(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)]],
    "dodecahedron": [_unit(v) for v in _cyclic((0.0, 1.0, PHI)) + _cyclic((0.0, 1.0, -PHI))],
    "icosahedron": [_unit(v) for v in [(1, 1, 1), (1, 1, -1), (1, -1, 1), (-1, 1, 1)]
                    + _cyclic((0.0, 1.0 / PHI, PHI)) + _cyclic((0.0, 1.0 / PHI, -PHI))],
}


def _normals_emit(normals, paired: bool):
    def term(n):
        # q . n with the literal components; exact zeros contribute nothing and are left out
        d = " + ".join(f"q.{axis} * {lit(x)}" for axis, x in zip("xyz", n) if x != 0.0)
        return f"L_ABS({d})" if paired else f"({d})"

    def emit(c) -> str:
        body = f"lane_t d = {term(normals[0])}; "
        for n in normals[1:]:
            body += f"d = L_MAX(d, {term(n)}); "
        return body + f"return {c.slot(0)} * v_len(q) / d;"
    return emit


def _normals_gauge2(normals, paired: bool):
    """g = max_n (q . n) / h, squared."""
    radius = _normals_emit(normals, paired)

    def emit(c) -> str:
        body = radius(c)
        return body[:body.rindex("return")] + squared(f"d * {inv(c.slot(0))}")
    return emit


def _normals_grad(normals, paired: bool):
    """The face with the largest q . n gives the gradient n / d of the gauge's max (sgn(q . n) n paired)."""
    def emit(c) -> str:
        terms = []
        for n in normals:
            dot = " + ".join(f"q.{axis} * {lit(x)}" for axis, x in zip("xyz", n) if x != 0.0)
            vec = f"v_make({', '.join(f'L({lit(x)})' for x in n)})"
            terms.append((f"L_ABS({dot})", f"v_muls({vec}, clbox_sgn({dot}))") if paired else (f"({dot})", vec))
        return argmax_terms(terms) + radial_grad(c.slot(0), "d", "gd")
    return emit


# ---- independent float64 normal sets for the references ---------------------------------------

def _signs(v):
    """Every sign pattern of v (zeros stay zero), deduplicated."""
    out = set()
    for s in itertools.product((1.0, -1.0), repeat=len(v)):
        out.add(tuple(a * b for a, b in zip(s, v)))
    return sorted(out)


def _ref_normals(kind: str) -> np.ndarray:
    if kind == "tetrahedron":  # (+-1, +-1, +-1) with an even number of minus signs
        vs = [s for s in _signs((1.0, 1.0, 1.0)) if sum(x < 0 for x in s) % 2 == 0]
    elif kind == "octahedron":
        vs = _signs((1.0, 1.0, 1.0))
    elif kind == "dodecahedron":  # face normals = the icosahedron's vertices
        vs = [p for s in _signs((0.0, 1.0, PHI)) for p in _cyclic(s)]
    elif kind == "icosahedron":  # face normals = the dodecahedron's vertices
        vs = _signs((1.0, 1.0, 1.0)) + [p for s in _signs((0.0, PHI - 1.0, PHI)) for p in _cyclic(s)]
    else:
        raise KeyError(kind)
    a = np.array(sorted(set(vs)), dtype=np.float64)
    return a / np.linalg.norm(a, axis=1, keepdims=True)


REF_NORMALS = {k: _ref_normals(k) for k in ("tetrahedron", "octahedron", "dodecahedron", "icosahedron")}
assert [len(REF_NORMALS[k]) for k in REF_NORMALS] == [4, 8, 12, 20]


def _polytope_ref(kind):
    def ref(q, v, kids, dim, **_):
        u = q / norm(q)[:, None]
        return v[0] / np.max(u @ REF_NORMALS[kind].T, axis=1)
    return ref


# ---------------------------------------------------------------------------------------------
# box and ellipsoid

def _box_ref(q, v, kids, dim, **_):
    # Ray / slab intersection: the ray s*u leaves the slab |x_i| <= a_i at s = a_i / |u_i|.
    u = q / norm(q)[:, None]
    half = np.array(v, dtype=np.float64)
    with np.errstate(divide="ignore"):
        exits = np.where(u != 0, half / np.abs(u), np.inf)
    return np.min(exits, axis=1)


_ABC = [ParamSpec("a", default=1.0, **SIZE, doc="half-extent along x"),
        ParamSpec("b", default=1.0, **SIZE, doc="half-extent along y"),
        ParamSpec("c", default=1.0, **SIZE, doc="half-extent along z")]

register(Primitive(
    name="box", dims=THREE_D, params=_ABC,
    emit=lambda c: (f"vec_t d = v_div(v_abs(q), "
                    f"v_make({c.lane(c.slot(0))}, {c.lane(c.slot(1))}, {c.lane(c.slot(2))})); "
                    f"return v_len(q) / v_hmax(d);"),
    gauge2=lambda c: squared(f"v_hmax(v_mul(v_abs(q), v_make({inv(c.slot(0))}, {inv(c.slot(1))}, "
                             f"{inv(c.slot(2))})))"),
    grad=lambda c: (argmax_terms(linf_terms(3, [inv(c.slot(i)) for i in range(3)]))
                    + radial_grad("L(1)", "d", "gd")),
    reference=_box_ref,
    doc="axis-aligned box with half-extents a, b, c along x, y, z (box(h, h, h) is cube(h))",
))


def _ellipsoid_ref(q, v, kids, dim, **_):
    # Substitute rho*u into (x/a)^2 + (y/b)^2 + (z/c)^2 = 1 and solve for rho.
    u = q / norm(q)[:, None]
    return 1.0 / np.sqrt(np.sum((u / np.array(v)) ** 2, axis=1))


register(Primitive(
    name="ellipsoid", dims=THREE_D,
    params=[ParamSpec("a", default=1.0, **SIZE, doc="semi-axis along x"),
            ParamSpec("b", default=1.0, **SIZE, doc="semi-axis along y"),
            ParamSpec("c", default=1.0, **SIZE, doc="semi-axis along z")],
    emit=lambda c: (f"vec_t w = v_div(q, v_make({c.lane(c.slot(0))}, {c.lane(c.slot(1))}, {c.lane(c.slot(2))})); "
                    f"return v_len(q) / v_len(w);"),
    gauge2=lambda c: (f"vec_t w = v_mul(q, v_make({inv(c.slot(0))}, {inv(c.slot(1))}, {inv(c.slot(2))})); "
                      f"return v_dot(w, w);"),
    grad=lambda c: axes_grad(c, 3),
    reference=_ellipsoid_ref,
    doc="ellipsoid (x/a)^2 + (y/b)^2 + (z/c)^2 = 1 with semi-axes a, b, c along x, y, z",
))


# ---------------------------------------------------------------------------------------------
# Platonic solids by inradius

_H = [ParamSpec("h", default=1.0, **SIZE, doc="inradius (centre to face)")]

register(Primitive(
    name="octahedron", dims=THREE_D, params=_H,
    # max |q . (+-1, +-1, +-1)/sqrt3| = L1(q)/sqrt3: the reference's octahedron, L1 <= sqrt3 h.
    emit=lambda c: f"return {lit(SQRT3)} * {c.slot(0)} * v_len(q) / clbox_l1(q);",
    gauge2=lambda c: squared(f"clbox_l1(q) * L((real)1 / ({lit(SQRT3)} * {c.slot(0)}))"),
    grad=lambda c: ("lane_t d = clbox_l1(q); vec_t gd = v_sgn(q); "
                    + radial_grad(f"{lit(SQRT3)} * {c.slot(0)}", "d", "gd")),
    reference=_polytope_ref("octahedron"),
    doc="regular octahedron with inradius h (the reference's platonic octahedron): vertices on the axes "
        "at sqrt(3)*h, i.e. |x| + |y| + |z| <= sqrt(3)*h",
))

register(Primitive(
    name="tetrahedron", dims=THREE_D, params=_H,
    emit=_normals_emit(C_NORMALS["tetrahedron"], paired=False),
    gauge2=_normals_gauge2(C_NORMALS["tetrahedron"], paired=False),
    grad=_normals_grad(C_NORMALS["tetrahedron"], paired=False),
    reference=_polytope_ref("tetrahedron"),
    doc="regular tetrahedron with inradius h: face normals (1,1,1), (1,-1,-1), (-1,1,-1), (-1,-1,1) "
        "over sqrt(3); vertices at 3h opposite them",
))

register(Primitive(
    name="dodecahedron", dims=THREE_D, params=_H,
    emit=_normals_emit(C_NORMALS["dodecahedron"], paired=True),
    gauge2=_normals_gauge2(C_NORMALS["dodecahedron"], paired=True),
    grad=_normals_grad(C_NORMALS["dodecahedron"], paired=True),
    reference=_polytope_ref("dodecahedron"),
    doc="regular dodecahedron with inradius h: 12 faces with normals along (0, +-1, +-phi) and its "
        "cyclic permutations (phi the golden ratio)",
))

register(Primitive(
    name="icosahedron", dims=THREE_D, params=_H,
    emit=_normals_emit(C_NORMALS["icosahedron"], paired=True),
    gauge2=_normals_gauge2(C_NORMALS["icosahedron"], paired=True),
    grad=_normals_grad(C_NORMALS["icosahedron"], paired=True),
    reference=_polytope_ref("icosahedron"),
    doc="regular icosahedron with inradius h: 20 faces with normals along (+-1, +-1, +-1) and "
        "(0, +-1/phi, +-phi) with its cyclic permutations",
))


# ---------------------------------------------------------------------------------------------
# the paper's 3D Gielis supershape (math note 2.3)

_SS3_NAMES = ("s", "m1", "n1", "n2", "n3", "m2", "n4", "n5", "n6", "theta", "phi")


def _ss3_pack(dim, v):
    # The angle offsets are degrees for the user and radians in the kernel (the reference's units).
    return [*v[:9], math.radians(v[9]), math.radians(v[10])]


def _ss3_emit(c) -> str:
    s, m1, n1, n2, n3, m2, n4, n5, n6, th, ph = (c.slot(i) for i in range(11))
    return (
        # The direction, so the reference's atan2(qy, 1e-5) substitution for qx = 0 is scale-free;
        # -0 in y is read as +0 so the negative x axis always has phi0 = +pi.
        "vec_t u = v_divs(q, v_len(q)); "
        "lane_t ux = L_SEL(u.x == (real)0, L(1e-5), u.x); "
        "lane_t uy = L_SEL(u.y == (real)0, L(0), u.y); "
        # theta0 - pi/2 with theta0 = arccos(uz): -atan2(uz, sqrt(ux^2 + uy^2)) is the same angle,
        # exact at and near the poles, with no arccos domain to clamp.
        f"lane_t mu = -L_ATAN2(u.z, L_SQRT(u.x * u.x + u.y * u.y)) + {th}; "
        f"lane_t lam = L_ATAN2(uy, ux) + {ph}; "
        f"lane_t x1 = {m1} * lam * (real)0.25; lane_t x2 = {m2} * mu * (real)0.25; "
        + gielis_log_c("x1", n1, n2, n3, "(real)1", "(real)1", "r1") + " "
        + gielis_log_c("x2", n4, n5, n6, "(real)1", "(real)1", "r2") + " "
        + "lane_t cm = r1 * L_COS(mu); lane_t sm = L_SIN(mu); "
        f"return {s} * r2 * L_SQRT(cm * cm + sm * sm);"
    )


def _ss3_grad(c) -> str:
    """ln rho = ln s + ln r2(mu) + ln(r1(lam)^2 cos^2 mu + sin^2 mu) / 2, by the chain rule through the
    two angles: grad lam = (-y, x, 0) / (x^2 + y^2), grad mu = (z x / rxy, z y / rxy, -rxy) / |q|^2
    (0 at the poles, where the longitude has no gradient)."""
    s, m1, n1, n2, n3, m2, n4, n5, n6, th, ph = (c.slot(i) for i in range(11))
    radius = _ss3_emit(c)
    head = radius[:radius.rindex("return")]
    return (head
            + gielis_dlog_c("x1", n1, n2, n3, "r1") + " " + gielis_dlog_c("x2", n4, n5, n6, "r2") + " "
            + "lane_t cmu = L_COS(mu); lane_t Q = cm * cm + sm * sm; "
            f"lane_t dlam = r1_d * {m1} * (real)0.25 * cm * cm / Q; "
            f"lane_t dmu = r2_d * {m2} * (real)0.25 + cmu * sm * ((real)1 - r1 * r1) / Q; "
            "lane_t n2 = v_dot(q, q); lane_t p2 = q.x * q.x + q.y * q.y; lane_t pr = L_SQRT(p2); "
            "mask_t off_ = p2 > (real)REAL_TINY * n2; lane_t ip2 = L_SEL(off_, (real)1 / p2, L(0)); "
            "lane_t zr = L_SEL(off_, q.z / pr, L(0)); "
            "vec_t gl = v_make(-q.y * ip2, q.x * ip2, L(0)); "
            "vec_t gm = v_divs(v_make(zr * q.x, zr * q.y, -pr), n2); "
            f"lane_t rho_ = {s} * r2 * L_SQRT(Q); "
            "*g = v_muls(v_add(v_muls(gl, dlam), v_muls(gm, dmu)), rho_); return rho_;")


def _ss3_ref(q, v, kids, dim, **_):
    s, m1, n1, n2, n3, m2, n4, n5, n6, th_deg, ph_deg = v
    u = q / norm(q)[:, None]
    ux = np.where(u[:, 0] == 0, 1e-5, u[:, 0])
    uy = np.where(u[:, 1] == 0, 0.0, u[:, 1])
    uz = u[:, 2]
    # theta0 = arccos(uz), by the chord to the nearer pole (arccos itself loses digits near +-1).
    up = 2.0 * np.arcsin(np.clip(norm(u - np.array([0.0, 0.0, 1.0])) / 2.0, 0.0, 1.0))
    down = np.pi - 2.0 * np.arcsin(np.clip(norm(u + np.array([0.0, 0.0, 1.0])) / 2.0, 0.0, 1.0))
    theta0 = np.where(uz >= 0, up, down)
    phi0 = np.arctan2(uy, ux)
    theta = theta0 - np.pi / 2 + np.deg2rad(th_deg)
    phi = phi0 + np.deg2rad(ph_deg)
    lam, mu = phi, theta
    r1 = gielis_ref(m1 * lam / 4.0, n1, n2, n3)
    r2 = gielis_ref(m2 * mu / 4.0, n4, n5, n6)
    i2 = s * s * r2 * r2 * (r1 * r1 * np.cos(mu) ** 2 + np.sin(mu) ** 2)
    return np.sqrt(i2)


_M: dict[str, Any] = dict(lo=-20.0, hi=20.0)
_ANGLE: dict[str, Any] = dict(lo=-360.0, hi=360.0)

register(Primitive(
    name="supershape3", dims=THREE_D,
    params=[ParamSpec("s", default=1.0, **SIZE, doc="overall size"),
            ParamSpec("m1", default=0.0, **_M, doc="longitude symmetry"),
            ParamSpec("n1", default=1.0, **EXPONENT, doc="longitude overall exponent"),
            ParamSpec("n2", default=1.0, **EXPONENT, doc="longitude cos exponent"),
            ParamSpec("n3", default=1.0, **EXPONENT, doc="longitude sin exponent"),
            ParamSpec("m2", default=0.0, **_M, doc="latitude symmetry"),
            ParamSpec("n4", default=1.0, **EXPONENT, doc="latitude overall exponent"),
            ParamSpec("n5", default=1.0, **EXPONENT, doc="latitude cos exponent"),
            ParamSpec("n6", default=1.0, **EXPONENT, doc="latitude sin exponent"),
            ParamSpec("theta", default=0.0, **_ANGLE, doc="latitude offset, degrees (ThetaPiOffset)"),
            ParamSpec("phi", default=0.0, **_ANGLE, doc="longitude offset, degrees (PhiPiOffset)")],
    emit=_ss3_emit, reference=_ss3_ref, pack=_ss3_pack, nslots=lambda dim: 11, grad=_ss3_grad,
    doc="the paper's 3D Gielis supershape, exactly as its reference shader computes |I| (the spherical "
        "product of two supercircles r1(longitude; m1, n1..n3) and r2(latitude; m2, n4..n6), size s, at "
        "the parametric angles, not the true ray hit); theta/phi offsets in degrees (0 matches the "
        "reference), radii clamped to [1e-6, 1e6]; Fig. 4c is supershape3(2.528, 4, 5, 5, 5, 4, 5, 5, 5)",
))
