"""An independent float64 NumPy implementation of the fold iteration, escape time and DE.

The oracle the kernels are tested against (tests/test_fold_reference.py). It shares only the shape
radial functions' own oracle (clbox.shapes.reference) with the rest of clbox, and is written from the
math (docs/scenes.md, math note 2.0 and 4), vectorised over points, not from the kernels.
"""
from __future__ import annotations

import math

import numpy as np

from ..dsl import compile_shape
from ..ir.evaluate import evaluate
from ..shapes.reference import rho_reference
from ..span import Source


def _vec(v, dim):
    v = [float(x) for x in v]
    return np.array((v + [0.0] * dim)[:dim])


def _rho(checked, q, params):
    r = rho_reference(checked.shape, checked.dim, q, params)
    return np.where(np.isfinite(r) & (r > 0), r, 1.0)


def _min_scale(scene):
    ms = scene.fractal.min_scale
    if isinstance(ms, (int, float)) and not isinstance(ms, bool):
        return float(ms)
    if str(ms).strip() == "ratio":
        return None
    from ..dsl import compile_scalar

    return float(evaluate(compile_scalar(Source(str(ms), "min_scale"), scene.fractal.dim).expr, scene.params))


class Fold:
    """The scene's fractal, ready to iterate arrays of points (N, dim)."""

    def __init__(self, scene):
        f = scene.fractal
        self.scene, self.dim = scene, f.dim
        self.params = dict(scene.params)
        self.max_shape = compile_shape(f.shape, f.dim)
        self.min_shape = compile_shape(f.min_shape, f.dim)
        self.F, self.S, self.N = float(f.fold), float(f.scale), int(f.iterations)
        self.bailout = float(f.bailout)
        self.c = _vec(f.shape_center, f.dim)
        self.cm = _vec(f.min_center, f.dim)
        self.julia = _vec(f.julia, f.dim) if f.kind == "juliabox" else None
        self.min_scale = _min_scale(scene)
        self.min_factor = float(f.min_factor)
        self.z1 = math.copysign(f.z1 ** 2, f.z1)
        self.z2 = math.copysign(f.z2 ** 2, f.z2)
        self.rot = None
        a = math.radians(f.rotation_angle)
        if f.dim == 2 and f.rotation_angle % 360 != 0:
            self.rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        elif f.dim == 3 and f.rotation_angle % 360 != 0:
            k = np.asarray(f.rotation_axis, float)
            k = k / np.linalg.norm(k)
            # Rodrigues' formula written out: v cos a + (k x v) sin a + k (k.v)(1 - cos a), as a matrix
            self.rot = np.array([[math.cos(a) * (i == j) + k[i] * k[j] * (1 - math.cos(a))
                                  - math.sin(a) * sum(_eps(i, j, m) * k[m] for m in range(3))
                                  for j in range(3)] for i in range(3)])

    def box_fold(self, p):
        F = self.F
        return np.where(p > F, 2 * F - p, np.where(p < -F, -2 * F - p, p))

    def escape_2d(self, points, pre_iterations: int):
        """The reference's i for each 2D point: the 0-based iteration whose |P| first exceeded the
        bailout (tested only when i > pre_iterations), else the iteration count."""
        p = np.array(points, dtype=np.float64).reshape(-1, 2)
        c = p.copy() if self.julia is None else np.broadcast_to(self.julia, p.shape)
        result = np.full(len(p), self.N, dtype=np.int64)
        alive = np.ones(len(p), dtype=bool)
        with np.errstate(all="ignore"):
            for i in range(self.N):
                if self.rot is not None:
                    p = p @ self.rot.T
                p = self.box_fold(p)
                q, qm = p - self.c, p - self.cm
                r2, m2 = np.sum(q * q, 1), np.sum(qm * qm, 1)
                I2 = _rho(self.max_shape, q, self.params) ** 2
                K2 = _rho(self.min_shape, qm, self.params) ** 2
                e2, d2 = I2 + self.z2, r2 + self.z1
                d2 = np.where(d2 != 0, d2, 1e-280)
                inside_min = m2 < K2
                inv = ~inside_min & (r2 < I2)
                k_min = (e2 / K2 if self.min_scale is None else self.min_scale) * self.min_factor
                factor = np.where(inside_min, k_min, np.where(inv, e2 / d2, 1.0))
                q = q * factor[:, None]
                p = self.S * (q + self.c) + c
                if i > pre_iterations:
                    out = alive & (np.sqrt(np.sum(p * p, 1)) > self.bailout)
                    result[out] = i
                    alive &= ~out
        return result

    def de(self, points):
        """(de, iterations, trap (N, 4)) at points of the fractal's space (N, dim), raw (no fudge)."""
        p = np.array(points, dtype=np.float64).reshape(-1, self.dim)
        c = p.copy() if self.julia is None else np.broadcast_to(self.julia, p.shape)
        n = len(p)
        dr = np.ones(n)
        trap = np.full((n, 4), 1e4)
        iters = np.full(n, self.N, dtype=np.int64)
        alive = np.ones(n, dtype=bool)
        color_iters = self.scene.shading.color_iterations
        S = self.S
        with np.errstate(all="ignore"):
            for i in range(self.N):
                idx = np.nonzero(alive)[0]
                if not len(idx):
                    break
                x = p[idx]
                if self.rot is not None:
                    x = x @ self.rot.T
                x = self.box_fold(x)
                if i < color_iters:
                    a = x[:, :3]
                    trap[idx] = np.minimum(trap[idx], np.column_stack([np.abs(a), np.sum(a * a, 1)]))
                q, qm = x - self.c, x - self.cm
                r2, m2 = np.sum(q * q, 1), np.sum(qm * qm, 1)
                I2 = _rho(self.max_shape, q, self.params) ** 2
                K2 = _rho(self.min_shape, qm, self.params) ** 2
                inside_min = m2 < K2
                inv = ~inside_min & (r2 < I2)
                k_min = (I2 / K2 if self.min_scale is None else self.min_scale) * self.min_factor
                factor = np.where(inside_min, k_min, np.where(inv, I2 / np.maximum(r2, 1e-280), 1.0))
                x = S * (q * factor[:, None] + self.c) + c[idx]
                p[idx] = x
                dr[idx] = dr[idx] * factor * abs(S) + 1
                out = np.sum(x * x, 1) > self.bailout ** 2
                iters[idx[out]] = i
                alive[idx[out]] = False
            r = np.sqrt(np.sum(p * p, 1))
            de = (r - abs(S - 1)) / np.abs(dr) - abs(S) ** (1 - self.N)
        return de, iters, trap


def _eps(i, j, m):
    return ((i - j) * (j - m) * (m - i)) / 2


def scene_de(scene):
    """The raw DE (no fudge) at points of the fractal's space (N, dim), for any kind: the Mandelbox fold
    here, a formula's own float64 iteration (clbox.formula.reference)."""
    if scene.fractal.kind == "formula":
        from ..formula.reference import iterate
        from .program import scene_formula_of

        formula = scene_formula_of(scene)
        n, bail, params = int(scene.fractal.iterations), float(scene.fractal.bailout), dict(scene.params)
        return lambda points: iterate(formula, points, n, bail, params)[0]
    fold = Fold(scene)
    return lambda points: fold.de(points)[0]


def lift(scene, points3):
    """3D view points -> the fractal's space: identity in 3D; in 4D (x, y, z, w) rotated in the xw, yw
    then zw planes."""
    pts = np.array(points3, dtype=np.float64).reshape(-1, 3)
    if scene.fractal.dim == 3:
        return pts
    sl = scene.slice
    v = np.column_stack([pts, np.full(len(pts), float(sl.w))])
    for axis, angle in ((0, sl.xw), (1, sl.yw), (2, sl.zw)):
        a = math.radians(angle)
        u, w = v[:, axis].copy(), v[:, 3].copy()
        v[:, axis] = u * math.cos(a) - w * math.sin(a)
        v[:, 3] = u * math.sin(a) + w * math.cos(a)
    return v


def pixel_centres_2d(scene) -> np.ndarray:
    """(H, W, 2) sample points of a 2D render with aa = 1."""
    W, H = scene.render.width, scene.render.height
    cx, cy = scene.view.center
    width = scene.view.width
    i = (np.arange(W) + 0.5) / W - 0.5
    j = (0.5 - (np.arange(H) + 0.5) / H) * H / W
    X, Y = np.meshgrid(cx + width * i, cy + width * j)
    return np.stack([X, Y], axis=-1)


def iterations_2d(scene) -> np.ndarray:
    """The (H, W) "iterations" pass of a 2D render with aa = 1, in float64 (a formula scene by the formula's
    own float64 iteration, clbox.formula.reference)."""
    pts = pixel_centres_2d(scene)
    if scene.fractal.kind == "formula":
        from ..formula.reference import iterate
        from .program import scene_formula_of

        _, iters, _, _ = iterate(scene_formula_of(scene), pts.reshape(-1, 2), int(scene.fractal.iterations),
                                 float(scene.fractal.bailout), dict(scene.params),
                                 test_after=int(scene.shading2d.pre_iterations))
        return iters.reshape(pts.shape[:2])
    fold = Fold(scene)
    return fold.escape_2d(pts.reshape(-1, 2), scene.shading2d.pre_iterations).reshape(pts.shape[:2])
