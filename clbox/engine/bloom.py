"""Bloom: the brightest scene-linear light spread into its surroundings, as a lens and film spread it
(``[shading] bloom``, ``bloom_radius``, ``bloom_threshold``; 3D and 4D scenes).

What blooms is the light above ``bloom_threshold``: a pixel whose brightest channel m exceeds it gives
its colour scaled by (m - threshold) / m (the hue kept, a smooth start at the threshold), blurred by a
Gaussian whose standard deviation is ``bloom_radius`` x the image height (so a preview and the final
frame bloom alike), times ``bloom`` and added to the light (beauty + background) before the view makes
the picture. The beauty itself stays as rendered: a compositor has the raw light, the picture (PNG,
the EXR's display layer, video) has the bloom.

A blur sees the whole image, so, like the denoiser, it runs once a frame is whole: a tile of a tiled
render or a farm task carries the light and the job blooms the stitched frame (``jobs.still``), and a
packed stereo frame blooms eye by eye (no light crosses the seam between the eyes). The image's edges
reflect (a bright edge does not darken). Float64 throughout: the same frame gives the same bits
however it was split.
"""
from __future__ import annotations

import math

import numpy as np

from ..scene.model import Scene

INPUTS = ("beauty", "background")  # the light the bloom and the picture are made from


def wanted(scene: Scene) -> bool:
    return scene.fractal.dim >= 3 and scene.shading.bloom > 0


def bright_part(light: np.ndarray, threshold: float) -> np.ndarray:
    """The light that blooms: each pixel's colour times max(m - threshold, 0) / m, m its brightest channel."""
    light = np.asarray(light, dtype=np.float64)
    m = np.max(light, axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(m > threshold, (m - threshold) / m, 0.0)
    return light * w


def gaussian_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """A separable Gaussian of standard deviation ``sigma`` pixels over the first two axes, truncated at
    3 sigma, the edges reflected; float64, by FFT along each axis (the same bits for the same image)."""
    a = np.asarray(image, dtype=np.float64)
    if sigma <= 0:
        return a.copy()
    r = max(1, int(math.ceil(3.0 * sigma)))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    g /= g.sum()
    # each pass along the last, contiguous axis (rows, then columns of the transposed image): 3-4x
    # faster than strided transforms
    planes = np.moveaxis(a, (0, 1), (-2, -1)) if a.ndim > 2 else a
    rows = _convolve_last(np.ascontiguousarray(planes), g, r)
    cols = _convolve_last(np.ascontiguousarray(np.swapaxes(rows, -1, -2)), g, r)
    out = np.swapaxes(cols, -1, -2)
    return np.ascontiguousarray(np.moveaxis(out, (-2, -1), (0, 1)) if a.ndim > 2 else out)


def _convolve_last(a: np.ndarray, g: np.ndarray, r: int) -> np.ndarray:
    """out[..., j] = sum_k g[k] a[..., j + r - k], a reflected beyond its ends (numpy's "symmetric"
    padding repeats the reflection where r exceeds the length)."""
    n = a.shape[-1]
    padded = np.pad(a, [(0, 0)] * (a.ndim - 1) + [(r, r)], mode="symmetric")  # padded[p] = a[p - r]
    size = _fast_length(n + 4 * r)  # room for the whole linear convolution, no wrap-around
    full = np.fft.irfft(np.fft.rfft(padded, size) * np.fft.rfft(g, size), size)  # sum_k g[k] padded[i - k]
    return full[..., 2 * r:2 * r + n]


def _fast_length(n: int) -> int:
    """The least 2^a 3^b 5^c >= n: a length numpy's FFT does fastest (a power of two can be 2x larger)."""
    best = 1 << max(0, (n - 1).bit_length())
    f5 = 1
    while f5 < best:
        f35 = f5
        while f35 < best:
            f = f35
            while f < n:
                f *= 2
            best = min(best, f)
            f35 *= 3
        f5 *= 5
    return best


def bloom_light(light: np.ndarray, scene: Scene) -> np.ndarray:
    """The bloom of a whole frame's (or one eye's) scene-linear light (H, W, 3), float32, to be added to it."""
    s = scene.shading
    sigma = float(s.bloom_radius) * light.shape[0]
    blurred = gaussian_blur(bright_part(light, float(s.bloom_threshold)), sigma)
    np.maximum(blurred, 0.0, out=blurred)  # the transforms' rounding (~1e-17) below the dark pixels
    return (float(s.bloom) * blurred).astype(np.float32)

