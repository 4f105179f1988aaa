"""How much one shape inversion stretches space: the true norm of the fold's Jacobian, against the
scalar ``rho^2 / r^2`` the running derivative multiplies by (docs/distance-estimate.md).

For F(P) = P rho(u)^2 / r^2 (u = P / r) the Jacobian is (rho^2 / r^2)(I - 2 u u^T + 2 u a^T), with
a = grad_S ln rho the tangential gradient of ln rho; its largest singular value is
(rho^2 / r^2)(k + sqrt(1 + k^2)), k = |a| = tan alpha, alpha the angle between the ray and the shape's
normal. The scalar rule is exact for a sphere (k = 0) and under-counts every other shape by
``stretch(k) = sec alpha + tan alpha``. The inner branch P -> P h (h = rho_I^2 / rho_K^2, the
``min_scale = "ratio"`` mode) has the norm h (k_h + sqrt(k_h^2 + 4)) / 2 with k_h = |grad_S ln h| where
both shapes share a centre.

Here everything is float64 NumPy on the shapes' own references (``shapes.reference``): the gradient of
ln rho by central differences along a tangent basis. At an edge or a corner rho has a kink and no
gradient; the largest stretch is the supremum over the faces around it, which the search approaches from
inside them (directions just off the diagonals, refined). It is the oracle a compiled gradient will be
checked against, and what ``clbox shape check`` reports.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from .. import ir
from .reference import rho_reference

STEP = 1e-6  # the differences' step on the unit sphere: rho's references are float64 to ~1e-15


def stretch(k: np.ndarray | float) -> np.ndarray:
    """sec alpha + tan alpha for tan alpha = k: one inversion's stretch beyond the scalar rule."""
    k = np.asarray(k, dtype=np.float64)
    return k + np.sqrt(1.0 + k * k)


def _tangent_basis(u: np.ndarray) -> np.ndarray:
    """(N, dim - 1, dim): an orthonormal basis of each direction's tangent space."""
    n, dim = u.shape
    # QR of [u, e_1 .. e_dim], every direction at once: the first column spans u, the next dim - 1 the
    # tangent space
    q, _ = np.linalg.qr(np.concatenate([u[:, :, None], np.broadcast_to(np.eye(dim), (n, dim, dim))], axis=2))
    return np.ascontiguousarray(np.swapaxes(q[:, :, 1:dim], 1, 2))


def log_gradient(shape: ir.Shape, dim: int, directions: np.ndarray, params: Mapping[str, float] | None = None,
                 h: float = STEP) -> np.ndarray:
    """grad_S ln rho at unit directions (N, dim), as vectors in R^dim tangent to the sphere, by central
    differences (rho is 0-homogeneous: a step off the sphere needs no renormalising)."""
    u = np.asarray(directions, dtype=np.float64).reshape(-1, dim)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    basis = _tangent_basis(u)
    grad = np.zeros_like(u)
    for j in range(dim - 1):
        t = basis[:, j]
        ahead = np.log(rho_reference(shape, dim, u + h * t, params))
        behind = np.log(rho_reference(shape, dim, u - h * t, params))
        grad += ((ahead - behind) / (2 * h))[:, None] * t
    return grad


def inversion_norm(shape: ir.Shape, dim: int, points: np.ndarray, params: Mapping[str, float] | None = None):
    """(scalar factor rho^2 / r^2, the Jacobian's true norm) of the inversion P -> P rho^2 / r^2 at
    points (N, dim) measured from the shape's centre."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, dim)
    r = np.linalg.norm(p, axis=1)
    u = p / r[:, None]
    scalar = rho_reference(shape, dim, u, params) ** 2 / r ** 2
    k = np.linalg.norm(log_gradient(shape, dim, u, params), axis=1)
    return scalar, scalar * stretch(k)


def ratio_norm(inner: ir.Shape, outer: ir.Shape, dim: int, points: np.ndarray,
               params: Mapping[str, float] | None = None):
    """(h, the true norm) of the inner branch P -> P h(u), h = rho_outer^2 / rho_inner^2 (both shapes
    centred at the origin): h (k_h + sqrt(k_h^2 + 4)) / 2 with k_h = |grad_S ln h|."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, dim)
    u = p / np.linalg.norm(p, axis=1, keepdims=True)
    h = (rho_reference(outer, dim, u, params) / rho_reference(inner, dim, u, params)) ** 2
    a = 2.0 * log_gradient(outer, dim, u, params) - 2.0 * log_gradient(inner, dim, u, params)
    k = np.linalg.norm(a, axis=1)
    return h, h * (k + np.sqrt(k * k + 4.0)) / 2.0


def numeric_jacobian_norm(fn: Callable[[np.ndarray], np.ndarray], points: np.ndarray, h: float = 1e-6):
    """The largest singular value of fn's Jacobian at each point, by central differences (fn maps
    (N, dim) to (N, dim)): the independent check of the closed forms above."""
    p = np.asarray(points, dtype=np.float64)
    n, dim = p.shape
    jac = np.empty((n, dim, dim))
    for j in range(dim):
        e = np.zeros(dim)
        e[j] = h
        jac[:, :, j] = (fn(p + e) - fn(p - e)) / (2 * h)
    return np.linalg.svd(jac, compute_uv=False)[:, 0]


def sphere_directions(dim: int, count: int, seed: int = 0) -> np.ndarray:
    """``count`` random unit directions and, just off them (1e-4: inside a face, not on its kink), the
    axes and the diagonals of every orthant and face, where polytopes put their corners and edges."""
    rng = np.random.default_rng(seed)
    grid = np.array(np.meshgrid(*[[-1.0, 0.0, 1.0]] * dim)).reshape(dim, -1).T
    grid = grid[np.any(grid != 0, axis=1)]
    grid = grid / np.linalg.norm(grid, axis=1, keepdims=True)
    near = np.repeat(grid, 4, axis=0) + 1e-4 * rng.normal(size=(4 * len(grid), dim))
    rand = rng.normal(size=(max(0, count), dim))
    u = np.concatenate([near, rand])
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def largest_stretch(shape: ir.Shape, dim: int, params: Mapping[str, float] | None = None, count: int = 4000,
                    seed: int = 0, refine: int = 32) -> tuple[float, np.ndarray]:
    """(the largest sec alpha + tan alpha over the sphere, its direction): sampled directions, then the
    best few refined by shrinking random steps (a kink's maximum sits on a corner or an edge, which the
    sample's diagonals hold for the axis-aligned polytopes)."""
    u = sphere_directions(dim, count, seed)
    with np.errstate(all="ignore"):
        s = stretch(np.linalg.norm(log_gradient(shape, dim, u, params), axis=1))
    s = np.where(np.isfinite(s), s, -np.inf)
    rng = np.random.default_rng(seed + 1)
    best = u[np.argsort(s)[-refine:]]
    best_s = np.sort(s)[-refine:]
    step = 0.05
    for _ in range(100):
        trial = best + step * rng.normal(size=best.shape)
        trial /= np.linalg.norm(trial, axis=1, keepdims=True)
        with np.errstate(all="ignore"):
            ts = stretch(np.linalg.norm(log_gradient(shape, dim, trial, params), axis=1))
        better = np.isfinite(ts) & (ts > best_s)
        best[better], best_s[better] = trial[better], ts[better]
        step *= 0.92
    i = int(np.argmax(best_s))
    return float(best_s[i]), best[i]
