"""Pictures of shapes: the paper's inversion diagram (Fig. 2b/2c) in 2D, a radius map in 3D/4D."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .dsl import CheckedShape
from .sampling import device_rho


def _splat(img: np.ndarray, pts: np.ndarray, extent: float, colour) -> None:
    h, w, _ = img.shape
    px = ((pts[:, 0] / extent + 1) * 0.5 * (w - 1)).round().astype(int)
    py = ((1 - (pts[:, 1] / extent + 1) * 0.5) * (h - 1)).round().astype(int)
    ok = (px >= 0) & (px < w) & (py >= 0) & (py < h)
    img[py[ok], px[ok]] = colour


def _grid(extent: float, samples: int) -> np.ndarray:
    """Points along the 17 x 17 lines of a grid over [-extent, extent]^2, ``samples`` a line."""
    t = np.linspace(-extent, extent, samples)
    lines = []
    for c in np.linspace(-extent, extent, 17):
        lines.append(np.stack([t, np.full_like(t, c)], 1))
        lines.append(np.stack([np.full_like(t, c), t], 1))
    return np.concatenate(lines)


def inversion_diagram(checked: CheckedShape, params: Mapping[str, float] | None = None, size: int = 512,
                      extent: float | None = None) -> np.ndarray:
    """A 2D shape's boundary (white), a grid (grey) and the grid's image under the shape inversion
    P' = P |I|^2/|P|^2 (orange), as display RGB in [0, 1]."""
    theta = np.linspace(0, 2 * np.pi, 8192, endpoint=False)
    dirs = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    rho = device_rho(checked, dirs, params, double=True)
    boundary = dirs * rho[:, None]
    extent = extent or float(np.max(rho)) * 2.0
    img = np.full((size, size, 3), 0.08)
    grid = _grid(extent, 4000)
    _splat(img, grid, extent, (0.35, 0.35, 0.35))
    r2 = np.sum(grid * grid, axis=1)
    keep = r2 > 1e-12
    g = grid[keep]
    rho_g = device_rho(checked, g, params, double=True)
    inside = np.sum(g * g, axis=1) < rho_g ** 2
    image = g[inside] * (rho_g[inside] ** 2 / np.sum(g[inside] ** 2, axis=1))[:, None]
    _splat(img, image, extent, (1.0, 0.55, 0.1))
    _splat(img, boundary, extent, (1.0, 1.0, 1.0))
    return img


def radius_map(checked: CheckedShape, params: Mapping[str, float] | None = None, width: int = 512,
               w: float = 0.0) -> np.ndarray:
    """rho over the sphere of directions (equirectangular: longitude across, latitude down), for
    3D shapes; for 4D the directions (x, y, z, w) with the given w component. Display RGB."""
    h = width // 2
    lon = (np.arange(width) + 0.5) / width * 2 * np.pi - np.pi
    lat = np.pi / 2 - (np.arange(h) + 0.5) / h * np.pi
    lo, la = np.meshgrid(lon, lat)
    d = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], -1).reshape(-1, 3)
    if checked.dim == 4:
        d = np.concatenate([d, np.full((len(d), 1), w)], axis=1)
    rho = device_rho(checked, d, params, double=True).reshape(h, width)
    lo_v, hi_v = float(rho.min()), float(rho.max())
    t = (rho - lo_v) / (hi_v - lo_v) if hi_v > lo_v else np.zeros_like(rho)
    # a perceptually ordered ramp: dark blue -> teal -> yellow
    stops = np.array([[0.05, 0.05, 0.3], [0.1, 0.55, 0.6], [0.98, 0.9, 0.2]])
    idx = np.clip(t * 2, 0, 1.999)
    k = idx.astype(int)
    f = (idx - k)[..., None]
    return stops[k] * (1 - f) + stops[k + 1] * f


def solid_view(checked: CheckedShape, params: Mapping[str, float] | None = None, size: int = 192,
               w: float = 0.0, coarse: int = 160, refine: int = 30) -> np.ndarray:
    """The star solid {|p| <= rho(p/|p|)} itself, ray-cast and lit by the normals its compiled gradient
    gives (grad(|p| - rho(p)) = p/|p| - grad rho): 3D shapes, and 4D ones as their slice through
    (x, y, z, w). Each ray is sampled at ``coarse`` depths across the solid's bounding ball and the first
    crossing bisected ``refine`` times. Display RGB in [0, 1]."""
    from .sampling import device_gradient, random_directions

    dim = checked.dim

    def lift(p):
        return p if dim == 3 else np.concatenate([p, np.full((len(p), 1), w)], axis=1)

    def inside(p):
        q = lift(p)
        return np.linalg.norm(q, axis=1) < device_rho(checked, q, params, double=True)

    extent = float(np.max(device_rho(checked, lift(random_directions(4000, 3, seed=3)), params, double=True)))
    extent = max(extent, abs(w)) * 1.05
    eye = np.array([2.2, 1.5, 3.0])
    eye = eye / np.linalg.norm(eye) * 3.4 * extent
    fwd = -eye / np.linalg.norm(eye)
    right = np.cross(fwd, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    half = np.tan(np.radians(19.0))
    s = (np.arange(size) + 0.5) / size * 2 - 1
    sx, sy = np.meshgrid(s * half, -s * half)
    d = fwd + sx.reshape(-1, 1) * right + sy.reshape(-1, 1) * up
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    dist = float(np.linalg.norm(eye))
    t0, t1 = dist - extent, dist + extent
    ts = np.linspace(t0, t1, coarse)
    first = np.full(len(d), -1)
    for k, t in enumerate(ts):  # the first sample inside
        todo = first < 0
        if not todo.any():
            break
        hit = inside(eye + t * d[todo])
        idx = np.nonzero(todo)[0][hit]
        first[idx] = k
    img = np.tile(np.array([0.09, 0.10, 0.12]), (len(d), 1))
    hit = first > 0
    if hit.any():
        lo, hi = ts[first[hit] - 1], ts[first[hit]]
        dh = d[hit]
        for _ in range(refine):  # the boundary between the last outside and the first inside sample
            mid = 0.5 * (lo + hi)
            ins = inside(eye + mid[:, None] * dh)
            hi, lo = np.where(ins, mid, hi), np.where(ins, lo, mid)
        p = eye + hi[:, None] * dh
        _, g = device_gradient(checked, lift(p), params, double=True)
        n = p / np.linalg.norm(p, axis=1, keepdims=True) - g[:, :3]
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        light = np.array([0.5, 0.8, 0.6])
        light /= np.linalg.norm(light)
        lam = np.clip(n @ light, 0.0, 1.0)
        rim = np.clip(1.0 + np.sum(n * dh, axis=1), 0.0, 1.0) ** 3
        base = np.array([0.93, 0.62, 0.28])
        img[hit] = np.clip(base * (0.18 + 0.82 * lam[:, None]) + 0.25 * rim[:, None], 0.0, 1.0)
    return img.reshape(size, size, 3)


def transform_diagram(applied, dim: int, params: Mapping[str, float] | None = None, size: int = 192,
                      extent: float = 2.0) -> np.ndarray:
    """What one formula transform does to the plane z = 0 (its xy projection in 3D): a grid (grey) and its
    image under the transform's float64 reference (orange), c the point, as display RGB in [0, 1]."""
    from .formula.reference import _Bound
    from .formula.transforms import State

    grid = _grid(extent, 3000)
    img = np.full((size, size, 3), 0.08)
    _splat(img, grid, extent, (0.35, 0.35, 0.35))
    z = np.concatenate([grid, np.zeros((len(grid), dim - 2))], axis=1) if dim > 2 else grid.copy()
    state = State(z.copy(), np.ones(len(z)), z.copy())
    values = applied.values(dict(params or {}))
    shapes = tuple(_Bound(s.shape, dict(params or {})) for s in applied.shapes)
    with np.errstate(all="ignore"):
        applied.transform.apply(state, values, shapes, dim)
    image = state.z[:, :2]
    _splat(img, image[np.all(np.isfinite(image), axis=1)], extent, (0.95, 0.55, 0.2))
    return img
