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
    t = np.linspace(-extent, extent, 4000)
    lines = []
    for c in np.linspace(-extent, extent, 17):
        lines.append(np.stack([t, np.full_like(t, c)], 1))
        lines.append(np.stack([np.full_like(t, c), t], 1))
    grid = np.concatenate(lines)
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
