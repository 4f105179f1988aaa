"""A first look at a shape structure that has no compiled program yet: a small picture marched on the host.

A new structure (a shape expression the kernels have not been built for) costs seconds of OpenCL
compilation, cold. While it compiles (on its own thread), the studio shows this sketch: the scene's own
fractal, by clbox's independent float64 NumPy reference (``clbox.engine.reference``: the fold, the
escape time and the DE, with the shapes' NumPy radial functions), sphere-traced from the scene's camera at
a few thousand pixels, lit by its normal and ambient-occluded by its step count. It is not the kernel's
shading: the page labels it "sketch", and the compiled program's picture replaces it as soon as it is built.
"""
from __future__ import annotations

import math

import numpy as np

from ..engine.fudge import fudge_value
from ..engine.program import camera_frame
from ..engine.reference import iterations_2d, lift, scene_de
from ..scene.model import Scene

SKETCH_PIXELS = 2600  # ~68x38 at 16:9: the march's NumPy arrays stay small enough for ~0.3-0.6 s
SKETCH_STEPS = 140


def sketch_size(width: int, height: int, pixels: int = SKETCH_PIXELS) -> tuple[int, int]:
    scale = min(1.0, math.sqrt(pixels / max(width * height, 1)))
    return max(1, round(width * scale)), max(1, round(height * scale))


def rays(scene: Scene, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The eye and the unit perspective ray of every pixel centre (H*W, 3), as the kernel's camera maps
    them (fx = 1/2 + x / (2 a F z), fy = 1/2 - y / (2 F z); clbox.engine.camera_space)."""
    eye, fwd, right, up = camera_frame(scene.camera)
    a, f = width / height, math.tan(math.radians(scene.camera.fov) / 2)
    fx = (np.arange(width) + 0.5) / width
    fy = (np.arange(height) + 0.5) / height
    X, Y = np.meshgrid((2 * fx - 1) * a * f, (1 - 2 * fy) * f)
    d = fwd[None, :] + X.reshape(-1, 1) * right[None, :] + Y.reshape(-1, 1) * up[None, :]
    return eye, d / np.linalg.norm(d, axis=1, keepdims=True)


def _de(fold, scene: Scene, points: np.ndarray) -> np.ndarray:
    return fold(lift(scene, points))


def sketch_3d(scene: Scene, width: int, height: int, max_steps: int = SKETCH_STEPS) -> np.ndarray:
    """Linear RGBA (height, width, 4) of a 3D or 4D scene, sphere-traced on the host."""
    fold = scene_de(scene)
    eye, d = rays(scene, width, height)
    n = len(d)
    r = scene.render
    fudge, detail, far = fudge_value(scene), float(r.detail), float(r.max_distance)  # "auto": its surface
    t = np.zeros(n)
    steps = np.zeros(n)
    hit = np.zeros(n, bool)
    live = np.arange(n)
    with np.errstate(all="ignore"):
        for _ in range(max_steps):
            if not len(live):
                break
            p = eye + t[live, None] * d[live]
            de = _de(fold, scene, p) * fudge
            de = np.where(np.isfinite(de), de, far)
            near = de < detail * np.maximum(t[live], 1e-3)
            hit[live[near]] = True
            t[live] += np.maximum(de, 0)
            steps[live] += 1
            live = live[~near & (t[live] < far)]
        rgb = np.zeros((n, 3))
        h = np.nonzero(hit)[0]
        if len(h):
            p = eye + t[h, None] * d[h]
            eps = np.maximum(detail * t[h], 1e-6)[:, None]
            grad = np.stack([_de(fold, scene, p + eps * e) - _de(fold, scene, p - eps * e) for e in np.eye(3)], 1)
            normal = grad / np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-30)
            light = np.abs(np.sum(normal * d[h], 1))
            occlusion = 1.0 - steps[h] / max_steps
            shade = (0.15 + 0.85 * light) * (0.35 + 0.65 * occlusion)
            base = np.asarray(scene.shading.base_color, float)[None, :]
            rgb[h] = np.clip(shade[:, None] * base, 0.0, 1.0) ** 2.2  # a display value, to linear light
    out = np.ones((n, 4), np.float32)
    out[:, :3] = rgb
    return out.reshape(height, width, 4)


def sketch_2d(scene: Scene, width: int, height: int) -> np.ndarray:
    """Linear RGBA of a 2D scene: its escape iterations, as grey (the reference's escape-time count)."""
    small = scene.replace(**{"render.width": width, "render.height": height, "render.aa": 1})
    it = iterations_2d(small).astype(np.float64)
    n = max(float(small.fractal.iterations), 1.0)
    grey = np.clip(it / n, 0.0, 1.0) ** 2.2
    out = np.ones((height, width, 4), np.float32)
    out[..., :3] = grey[..., None]
    return out


def sketch(scene: Scene, width: int, height: int) -> np.ndarray:
    return sketch_2d(scene, width, height) if scene.fractal.dim == 2 else sketch_3d(scene, width, height)
