"""Empty space first: where a scene's fractal can be hit at all, so the ray marcher skips the rest.

The 3D and 4D render kernels march each ray only through the part of it that lies inside the bound
(``BOUND_X``: the cube |P|_inf <= X of the fractal's space, ``BOUND_R``: the ball |P| <= R; 0 = none;
in 4D both are taken in the 4D space, through the slice): a ray starts where it enters and stops where it
leaves, instead of marching from the eye to render.max_distance. The bound is a proof, not a guess,
that no hit is lost: every point P outside it has a distance estimate the march can never take for
a surface, DE(P) * fudge >= detail / (1 - detail) * t for every ray distance t <= max_distance at which
a ray of this camera can reach P (t <= |eye| + aperture + |P|, + eye_separation / 2 in stereo). See
docs/performance.md, "Empty space first and cone marching", for the argument and measurements.

    from clbox.engine.program import scene_bound
    scene_bound(scene)               # Bound(box=6.367..., ball=0.0, reason='') for Fig. 1a
    with disabled():                 # no bound and no cone marching: the march as it was before them
        ...

This module also owns the switch of the kernels' cone marching (the CONE slot, ``cone_slot``).

How the bound is proved (all in float64 on the host, once per frame's values, cached):

* The shapes: conservative extents rho_inf <= |I| <= rho_sup of the inversion shape and kappa_sup >=
  |K| of the min shape over every direction (``shape_extent``): exact for the shapes whose radial
  function has a closed-form range (ball, cube, cross, pnorm, box, ellipsoid, the Platonic solids,
  the 24-cell, and through union / intersect / blend / scale / rotate); the Gielis supershape from
  its two 1D radius functions sampled densely; a ``gauge`` formula (or a shape this module does not
  know) MEASURED: sampled on many directions, refined around the extremes, widened by 10%.
* The orbit of a far point, symbolically. Let u = |x_0| be the largest coordinate of the start point
  (component method; not with a per-iteration rotation) or u = |P_0| (norm method). Per iteration,
  a lower bound on that coordinate's (or the norm's) magnitude is kept as an affine function
  a*u + b, with its sign, valid for every u >= X: the box fold is x -> +-2F - x, which flips the sign
  and takes 2F off a magnitude above 2F (the norm: |fold P| >= |P| - 2F sqrt(dim)); the shape fold
  either is the identity (the point is too far from the shapes' centres to be inside them, by
  rho_sup and kappa_sup) or scales q = P - centre by some R >= 1 (the inversion always does; the
  min branch only if its factor is >= 1, else the point must be out of its reach) with an upper
  bound on R; then x -> S x + c with c = x_0 (Mandelbox; the affine form carries u exactly) or the
  Julia constant (its largest coordinate taken against the growth). The running upper bound on dr
  (dr -> dr |S| R + 1) and the guaranteed bailout give DE >= (min(bailout, |P_N|) - |S - 1|) / dr_max -
  |S|^(1 - N). A step that cannot be shown (a magnitude that may reach the fold or a shape centre, a
  slope that may turn negative) fails the candidate X.
* The smallest X on a geometric grid whose proof holds for all u >= X with the DE large enough for
  every t the camera can reach there (the grid's next point bounds |P| on each piece; past t =
  max_distance a constant suffices), times (1 + 1e-3) against the kernel's float rounding.

No bound (0, the old march from the eye to max_distance) where none can be proved (|S| <= 1, a
rotation with |S| <= 2, a min branch that shrinks points a far orbit can reach, detail >= 1), for
2D scenes (nothing to march), and where glow is on (glow counts every march step of a miss, so
skipping steps would change its look).
"""
from __future__ import annotations

import contextlib
import functools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .. import ir
from ..ir.evaluate import evaluate
from .fudge import fudge_value, stretch_de

#: Global switches (tests and the benchmark compare renders with and without them): see disabled().
ENABLED = True  # the bound
CONE = True  # cone marching of 8x4 pixel tiles (kernels/clbox_cone.h, the CONE slot)

# Relative slack against rounding: the kernels compute in float32 what is proved here in float64.
_SLACK = 1e-4
# The kernels' bound is the proved one enlarged by this factor: where they compute a ray's entry or exit
# a little inside it (float rounding, ~1e-7 of the coordinates), the points skipped are still proved.
_PAD = 1e-3
# The candidate grid: X = _X0 * _RATIO**k, up to _X_MAX (beyond that, no bound).
_X0, _RATIO, _X_MAX = 0.05, 1.01, 1e6
# A measured extent (gauge, unknown shapes) is widened by this factor.
MEASURED_MARGIN = 1.10


@contextlib.contextmanager
def disabled(bound: bool = True, cone: bool = True) -> Iterator[None]:
    """Within the block, every scene gets no bound (``bound``: the kernels march from the eye to
    max_distance) and no cone marching (``cone``: every ray marches by itself from its start). With
    both, the march is exactly the one before either existed: the reference the tests and the
    benchmark compare with."""
    global ENABLED, CONE
    was = ENABLED, CONE
    ENABLED, CONE = ENABLED and not bound, CONE and not cone
    try:
        yield
    finally:
        ENABLED, CONE = was


@dataclass(frozen=True)
class Bound:
    """The kernel's bound in the fractal's space: the cube |P|_inf <= box and the ball |P| <= ball
    (0: none of that kind); ``reason`` says why there is none."""

    box: float = 0.0
    ball: float = 0.0
    reason: str = ""

    @property
    def any(self) -> bool:
        return self.box > 0 or self.ball > 0


# ---- shape extents ------------------------------------------------------------------------------

_SQRT3 = math.sqrt(3.0)
# circumradius / inradius of the dodecahedron and of the icosahedron (the same: they are dual)
_R_OVER_H_ICOSA = (_SQRT3 * (1 + math.sqrt(5)) / 4) / (math.sqrt((25 + 11 * math.sqrt(5)) / 10) / 2)


def shape_extent(shape: ir.Shape, dim: int, params: dict[str, float] | None = None) -> tuple[float, float]:
    """(inf, sup) of the radial function over every direction, conservative: inf may be lower and
    sup higher than the true extremes, never the other way (exact for the closed forms, measured with
    a margin for a gauge). inf 0 / sup inf where nothing can be said."""
    params = params or {}
    lo, hi = _extent(shape, dim, params)
    if not (math.isfinite(hi) and hi > 0):
        return 0.0, math.inf
    return max(0.0, lo), hi


def _vals(node: ir.Shape, params) -> tuple[float, ...]:
    return tuple(float(evaluate(a, params)) for a in node.args)


def _extent(node: ir.Shape, dim: int, params) -> tuple[float, float]:
    k = node.kind
    if k == "gauge":
        return _measured(node, dim, params)
    v = _vals(node, params)
    kids = [_extent(c, dim, params) for c in node.children]
    if k == "ball":
        return v[0], v[0]
    if k == "cube":  # h|q|/|q|_inf: h on the axes, h sqrt(dim) on the diagonals
        return v[0], v[0] * math.sqrt(dim)
    if k == "cross":  # h|q|/|q|_1: h on the axes, h / sqrt(dim) on the diagonals
        return v[0] / math.sqrt(dim), v[0]
    if k == "pnorm":  # r|q|/|q|_p, and |q|_2/|q|_p lies between 1 and dim^(1/2 - 1/p)
        r, p = v
        e = dim ** (0.5 - 1.0 / p)
        return r * min(1.0, e), r * max(1.0, e)
    if k == "union":
        return max(a for a, _ in kids), max(b for _, b in kids)
    if k == "intersect":
        return min(a for a, _ in kids), min(b for _, b in kids)
    if k == "blend":
        t = v[0]
        (a0, a1), (b0, b1) = kids
        if 0.0 <= t <= 1.0:
            return (1 - t) * a0 + t * b0, (1 - t) * a1 + t * b1
        return 0.0, math.inf
    if k == "scale":
        return v[0] * kids[0][0], v[0] * kids[0][1]
    if k == "rotate":
        return kids[0]
    if k == "box":
        return min(v), math.sqrt(sum(x * x for x in v))
    if k == "ellipsoid":
        return min(v), max(v)
    if k == "octahedron":
        return v[0], _SQRT3 * v[0]
    if k == "tetrahedron":
        return v[0], 3.0 * v[0]
    if k in ("dodecahedron", "icosahedron"):
        return v[0], _R_OVER_H_ICOSA * v[0]
    if k == "cell24":
        return v[0], math.sqrt(2.0) * v[0]
    if k == "supershape3":
        return _supershape3_extent(v)
    return _measured(node, dim, params)


@functools.lru_cache(maxsize=64)
def _gielis_range(m: float, n1: float, n2: float, n3: float) -> tuple[float, float]:
    """min and max of the clamped Gielis radius r(m t / 4) over every angle t: its argument takes any
    value when m != 0 (a function of period pi in it, sampled at 2^18 points including the axes, where
    its kinks are), only 0 when m = 0; widened by 1%."""
    from ..shapes.planar import gielis_ref

    x = np.linspace(0.0, 2.0 * math.pi, 1 << 18) if m != 0 else np.zeros(1)
    r = gielis_ref(x, n1, n2, n3)
    return float(np.min(r)) / 1.01, float(np.max(r)) * 1.01


def _supershape3_extent(v) -> tuple[float, float]:
    # |I|^2 = s^2 r2^2 (r1^2 cos^2 mu + sin^2 mu), between s^2 r2^2 min(r1^2, 1) and s^2 r2^2 max(r1^2, 1)
    s, m1, n1, n2, n3, m2, n4, n5, n6 = v[:9]
    r1, r2 = _gielis_range(m1, n1, n2, n3), _gielis_range(m2, n4, n5, n6)
    return s * r2[0] * min(r1[0], 1.0), s * r2[1] * max(r1[1], 1.0)


def _directions(dim: int, n: int) -> np.ndarray:
    if dim == 3:  # a Fibonacci sphere
        k = np.arange(n) + 0.5
        z = 1 - 2 * k / n
        phi = math.pi * (1 + math.sqrt(5)) * k
        r = np.sqrt(1 - z * z)
        return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])
    g = np.random.default_rng(1234).standard_normal((n, dim))
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def _measured(node: ir.Shape, dim: int, params) -> tuple[float, float]:
    """The radial function's range MEASURED: 40000 directions (4D: 80000) plus the axes and
    diagonals, a local search around the extremes, widened by MEASURED_MARGIN. A radius the kernels
    would not use as it is (not finite and positive) reads as the kernels' fallback, 1."""
    from ..shapes.reference import rho_reference

    def rho(u):
        r = np.asarray(rho_reference(node, dim, u, params), dtype=np.float64)
        return np.where(np.isfinite(r) & (r > 0), r, 1.0)

    n = 40000 if dim <= 3 else 80000
    signs = np.array(np.meshgrid(*[[-1.0, 0.0, 1.0]] * dim)).reshape(dim, -1).T
    signs = signs[np.any(signs != 0, axis=1)]
    u = np.vstack([_directions(dim, n), signs / np.linalg.norm(signs, axis=1, keepdims=True)])
    r = rho(u)
    rng = np.random.default_rng(99)
    lo, hi = float(r.min()), float(r.max())
    for pick, better in ((np.argsort(r)[:16], np.minimum), (np.argsort(r)[-16:], np.maximum)):
        for i in pick:
            best = u[i]
            for step in (0.05, 0.02, 0.005, 0.001):
                cand = best + step * rng.standard_normal((64, dim))
                cand /= np.linalg.norm(cand, axis=1, keepdims=True)
                rc = rho(cand)
                j = int(np.argmin(rc) if better is np.minimum else np.argmax(rc))
                lo, hi = min(lo, float(rc[j])), max(hi, float(rc[j]))
                best = cand[j]
    return lo / MEASURED_MARGIN, hi * MEASURED_MARGIN


# ---- the orbit of a far point -------------------------------------------------------------------

@dataclass(frozen=True)
class _Fractal:
    dim: int
    julia: bool
    S: float
    F: float
    N: int
    bail: float
    c_inf: float  # the Julia constant's largest coordinate (0 for a Mandelbox)
    c_two: float  # its length
    rho_inf: float  # inversion shape: inf and sup of |I|
    rho_sup: float
    kappa_sup: float  # min shape: sup of |K|
    sc_inf: float  # the shapes' centres: largest coordinate and length
    sc_two: float
    mc_inf: float
    mc_two: float
    min_lo: float  # the min branch's factor R: its range (ratio: hi is per step, min_hi_ratio * |I|^2 / |q_m|^2)
    min_hi: float
    ratio: bool
    min_factor: float
    stretch_inv: float = 1.0  # render.de = "stretch": dr's extra factor in the inversion branch, at most
    stretch_min: float = 1.0  # and in the min branch (ratio mode; the constant min scale is conformal)


def _prove(fr: _Fractal, X: np.ndarray, norm: bool) -> np.ndarray:
    """For each candidate X, a lower bound on DE(P) valid for every start point with u >= X (u the
    largest coordinate, or with ``norm`` the length, of P), or -inf where the argument fails."""
    S, aS, F, bail = fr.S, abs(fr.S), fr.F, fr.bail * (1 + _SLACK)
    n = len(X)
    sign = np.ones(n)  # the tracked coordinate's sign (the component method)
    a, b = np.ones(n), np.zeros(n)  # its magnitude is at least a*u + b for all u >= X
    dr = np.ones(n)
    dr_max = np.ones(n)
    ok = np.ones(n, dtype=bool)
    done = np.zeros(n, dtype=bool)  # bailout guaranteed
    fold_loss = 2 * F * (math.sqrt(fr.dim) if norm else 1.0)
    sc = fr.sc_two if norm else fr.sc_inf
    mc = fr.mc_two if norm else fr.mc_inf
    c_abs = fr.c_two if norm else fr.c_inf
    with np.errstate(all="ignore"):
        for _ in range(fr.N):
            live = ok & ~done
            if not live.any():
                break
            # box fold: the magnitude must stay above 2F (then the sign flips and 2F comes off)
            m = a * X + b
            if norm:
                b = np.where(live, b - fold_loss, b)
            else:
                ok &= ~live | (m > 2 * F * (1 + _SLACK))
                b = np.where(live, b - 2 * F, b)
                sign = np.where(live, -sign, sign)
            m = a * X + b
            ok &= ~live | (m > 0)
            # shape fold: which branches can this magnitude still reach?
            dist_s = m * (1 - _SLACK) - sc  # a lower bound on |P - shape centre|
            dist_m = m * (1 - _SLACK) - mc
            inv = dist_s < fr.rho_sup * (1 + _SLACK)
            mn = dist_m < fr.kappa_sup * (1 + _SLACK)
            acts = live & (inv | mn)
            # a scaling about the shape centre by R >= 1 keeps the coordinate's sign and magnitude
            # once it is beyond the centre's own coordinate (norm: costs 2|centre|)
            ok &= ~acts | (dist_s > 0)
            R = np.ones(n)
            R = np.where(live & inv, np.maximum(R, (fr.rho_sup * (1 + _SLACK) / dist_s) ** 2), R)
            Rd = np.where(live & inv, R * fr.stretch_inv, R)  # dr's factor: the true stretch under "stretch"
            if fr.min_lo < 1.0:
                ok &= ~(live & mn)  # a min branch that may shrink the point must be out of reach
            else:
                ok &= ~(live & mn) | (dist_m > 0)
                hi_min = (fr.min_factor * (fr.rho_sup * (1 + _SLACK) / dist_m) ** 2) if fr.ratio else fr.min_hi
                R = np.where(live & mn, np.maximum(R, hi_min), R)
                Rd = np.where(live & mn, np.maximum(Rd, hi_min * (fr.stretch_min if fr.ratio else 1.0)), Rd)
            if norm:
                b = np.where(acts, b - 2 * fr.sc_two, b)
            # x -> S x + c
            if fr.julia or norm:
                # c = the Julia constant, or (norm, Mandelbox) c = P_0 with |c| = u, against the growth
                a = np.where(live, aS * a - (1.0 if (norm and not fr.julia) else 0.0), a)
                b = np.where(live, aS * b - (c_abs if fr.julia else 0.0), b)
                sign = np.where(live, sign * math.copysign(1.0, S), sign)
            else:
                # c = x_0 = +u exactly: S x adds to it when the signs agree and works against it else
                same = np.sign(S) * sign > 0
                a = np.where(live, aS * a + np.where(same, 1.0, -1.0), a)
                b = np.where(live, aS * b, b)
                sign = np.where(live, np.where(same, 1.0, -1.0), sign)
            ok &= ~live | ((a >= 0) & (a * X + b > 0))
            dr = np.where(live, dr * aS * Rd + 1, dr)
            dr_max = np.maximum(dr_max, dr)
            done |= live & ok & (a * X + b > bail)
    m = np.where(done, fr.bail, np.minimum(fr.bail, a * X + b))
    tail = aS ** (1 - fr.N) if S != 0 else 0.0
    de = (m - abs(S - 1)) / dr_max * (1 - _SLACK) - tail
    return np.where(ok & np.isfinite(de) & (de > 0), de, -np.inf)


def _stretch_bounds(shape: ir.Shape, min_shape: ir.Shape, dim: int, params) -> tuple[float, float]:
    """Upper bounds on the true-stretch dr factors beyond the point's own (render.de = "stretch"): the
    inversion shape's largest stretch s_I = k + sqrt(1 + k^2) (MEASURED: sampled and refined, widened by
    10% as the measured extents are), and the ratio branch's (k_h + sqrt(k_h^2 + 4)) / 2 with
    k_h <= 2 (k_I + k_K), k = (s - 1/s) / 2."""
    from ..shapes.stretch import largest_stretch

    s_i = largest_stretch(shape, dim, params)[0] * 1.1
    s_k = largest_stretch(min_shape, dim, params)[0] * 1.1
    kh = (s_i - 1 / s_i) + (s_k - 1 / s_k)
    return s_i, (kh + math.sqrt(kh * kh + 4)) / 2


def _smallest(fr: _Fractal, norm: bool, need, reach: float) -> float:
    """The smallest grid X whose proof covers every u >= X: on [X_k, X_(k+1)] the DE bound proved at
    X_k must be at least need(t) for the longest ray distance t = reach + |P| (|P| <= dim^(1/2) X_(k+1)
    for the component method, X_(k+1) for the norm); once that passes max_distance one X_k covers
    all beyond. 0 where no grid X works."""
    X = _X0 * _RATIO ** np.arange(int(math.log(_X_MAX / _X0) / math.log(_RATIO)) + 2)
    de = _prove(fr, X, norm)
    span = 1.0 if norm else math.sqrt(fr.dim)
    t_next = reach + span * np.append(X[1:], np.inf)
    good = de >= need(t_next)  # piece [X_k, X_(k+1)] is covered
    final = de >= need(np.full(len(X), np.inf))  # everything beyond X_k is covered
    # candidate k: pieces k..j-1 good and X_j final for some j >= k
    ok_from = np.zeros(len(X), dtype=bool)
    tail_ok = False
    for k in range(len(X) - 1, -1, -1):
        tail_ok = final[k] or (good[k] and tail_ok)
        ok_from[k] = tail_ok
    idx = np.nonzero(ok_from)[0]
    return float(X[idx[0]]) * (1 + _PAD) if len(idx) else 0.0


def scene_bound(scene, shapes: tuple[ir.Shape, ir.Shape], min_scale: float | None) -> Bound:
    """The scene's bound (see the module docstring); Bound() with a reason where there is none.
    shapes: the checked inversion and min shapes; min_scale: its value, None for "ratio" (what
    clbox.engine.program computes for the scene; its ``scene_bound(scene)`` passes them)."""
    if not ENABLED:
        return Bound(reason="disabled")
    f = scene.fractal
    if f.dim < 3:
        return Bound(reason="2D")
    if scene.shading.glow[3] > 0:
        return Bound(reason="glow counts every march step")
    key = {
        "dim": f.dim, "kind": f.kind, "julia": list(f.julia), "N": f.iterations, "bail": f.bailout, "F": f.fold,
        "S": f.scale, "min_scale": min_scale, "min_factor": f.min_factor, "sc": list(f.shape_center),
        "mc": list(f.min_center), "rotate": f.dim == 3 and f.rotation_angle % 360.0 != 0.0,
        "params": sorted(scene.params.items()), "detail": scene.render.detail, "fudge": fudge_value(scene),
        "stretch": stretch_de(scene),
        "max_dist": scene.render.max_distance,
        "reach": float(np.linalg.norm(np.asarray(scene.camera.eye, dtype=np.float64))) + scene.camera.aperture
        + (scene.camera.eye_separation / 2 if scene.camera.stereo != "off" else 0.0),  # stereo eyes' origins
    }
    return _bound(json.dumps(key, sort_keys=True), shapes[0], shapes[1])


@functools.lru_cache(maxsize=512)
def _bound(key_text: str, shape: ir.Shape, min_shape: ir.Shape) -> Bound:
    k = json.loads(key_text)
    dim = k["dim"]
    detail = k["detail"]
    if detail >= 1:
        return Bound(reason="detail >= 1: every step is a hit")
    S = float(k["S"])
    if abs(S) <= 1:
        return Bound(reason="|scale| <= 1: far orbits need not escape")
    params = dict(k["params"])
    if (ir.shape_params(shape) | ir.shape_params(min_shape)) - set(params):
        return Bound(reason="a $param has no value")  # the parameter buffer's own check reports it
    try:
        rho_inf, rho_sup = shape_extent(shape, dim, params)
        _, kappa_sup = shape_extent(min_shape, dim, params)
    except (ArithmeticError, ValueError):  # values the parameter buffer's checks reject
        return Bound(reason="a shape's values are out of range")
    if not (math.isfinite(rho_sup) and math.isfinite(kappa_sup)):
        return Bound(reason="a shape's extent is unbounded")
    mf = float(k["min_factor"])
    ratio = k["min_scale"] is None
    if ratio:
        min_lo = mf * rho_inf ** 2 / kappa_sup ** 2 if kappa_sup > 0 else -math.inf
        min_hi = math.inf
    else:
        min_lo = min_hi = float(k["min_scale"]) * mf
    julia = k["kind"] == "juliabox"
    c = np.array(k["julia"], dtype=np.float64) if julia else np.zeros(1)
    sc, mc = np.array(k["sc"], dtype=np.float64), np.array(k["mc"], dtype=np.float64)

    stretch = _stretch_bounds(shape, min_shape, dim, params) if k["stretch"] else (1.0, 1.0)

    def fr_for() -> _Fractal:
        return _Fractal(dim, julia, S, float(k["F"]), int(k["N"]), float(k["bail"]),
                        float(np.max(np.abs(c))), float(np.linalg.norm(c)), rho_inf, rho_sup, kappa_sup,
                        float(np.max(np.abs(sc))), float(np.linalg.norm(sc)), float(np.max(np.abs(mc))),
                        float(np.linalg.norm(mc)), min_lo, min_hi, ratio, mf, *stretch)

    fr = fr_for()
    delta = detail / (1.0 - detail)
    fudge, max_dist, reach = float(k["fudge"]), float(k["max_dist"]), float(k["reach"])

    def need(t):  # the DE a point must have so that no ray distance t' <= min(t, max_distance) hits it
        return delta * np.minimum(t, max_dist) / fudge

    box = 0.0 if k["rotate"] else _smallest(fr, False, need, reach)
    ball = _smallest(fr, True, need, reach)
    if box and ball and ball >= box * math.sqrt(dim):
        ball = 0.0  # the cube lies inside the ball: the ball adds nothing
    if not (box or ball):
        return Bound(reason="no bound could be proved for these values")
    return Bound(box, ball)


def cone_slot(scene) -> float | None:
    """The CONE slot: 1 where the kernels march 8x4 pixel tiles as cones (3D/4D scenes), else None (0):
    not with glow (it counts a miss's own march steps, which the cone takes off), nor for |scale| <= 1,
    whose DE need not bound the distance to anything (a ray trusts it along itself only; the cone
    trusts it around its axis)."""
    f = scene.fractal
    if not CONE or f.dim < 3 or scene.shading.glow[3] > 0 or abs(float(f.scale)) <= 1:
        return None
    return 1.0


def bound_slots(b: Bound) -> tuple[float | None, float | None]:
    """(BOUND_X, BOUND_R) for the parameter buffer: None (the slot stays 0) where there is no bound."""
    return (b.box or None), (b.ball or None)
