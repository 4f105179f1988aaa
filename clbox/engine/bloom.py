"""Bloom: the brightest scene-linear light spread into its surroundings, as a lens and film spread it
(``[shading] bloom``, ``bloom_radius``, ``bloom_threshold``; 3D and 4D scenes).

What blooms is the light above ``bloom_threshold``: a pixel whose brightest channel m exceeds it gives
its colour scaled by (m - threshold) / m (the hue kept, a smooth start at the threshold), blurred by a
Gaussian whose standard deviation is ``bloom_radius`` x the image height (so a preview and the final
frame bloom alike), times ``bloom`` and added to the light (beauty + background) before the view makes
the picture. The beauty itself stays as rendered: a compositor has the raw light, the picture (PNG,
the EXR's display layer, video) has the bloom.

A blur sees far: a tile of a tiled render or a farm task carries the light and the job blooms the
stitched frame (``jobs.still``), and a packed stereo frame blooms eye by eye (no light crosses the seam
between the eyes). The image's edges reflect (a bright edge does not darken). Float64 throughout. The
blur runs along each row (by FFT, a row at a time in effect), then down the columns in blocks of rows
on a grid fixed by the image's height and the kernel's reach (``column_block``), each block from its
rows and the ``reach`` rows either side: so a poster streamed in strips blooms, block by block as its
rows arrive, to the same bits as the whole frame (``engine.finish_stream``). A frame of up to 2048 rows
is one block, the whole column.
"""
from __future__ import annotations

import math

import numpy as np

from ..scene.model import Scene

INPUTS = ("beauty", "background")  # the light the bloom and the picture are made from
COLUMN_WHOLE = 2048  # rows up to which the column pass is one block (or 4 reaches)
COLUMN_BLOCK = 1024  # rows of a block beyond that (or 2 reaches)
COLUMN_BYTES = 128 << 20  # ... or fewer, so a block's float64 rows stay within this (a wide poster's)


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
    _, r = kernel(sigma)
    rows = blur_rows(a, sigma)
    out = np.empty_like(rows)
    n = a.shape[0]
    for b0, b1 in column_blocks(n, r, a.shape[1]):
        out[b0:b1] = blur_column_block(rows[reflected_rows(b0 - r, b1 + r, n)], sigma)
    return out


def kernel(sigma: float) -> tuple[np.ndarray, int]:
    """The normalised Gaussian taps and their reach r (3 sigma, at least 1)."""
    r = max(1, int(math.ceil(3.0 * sigma)))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-0.5 * (x / sigma) ** 2)
    return g / g.sum(), r


def blur_rows(image: np.ndarray, sigma: float) -> np.ndarray:
    """The blur along each row of (H, W[, C]): each row's result depends on that row alone (numpy's FFT
    gives a row the same bits in any batch), so rows may come in strips."""
    g, r = kernel(sigma)
    a = np.asarray(image, dtype=np.float64)
    # along the last, contiguous axis: 3-4x faster than strided transforms
    planes = np.ascontiguousarray(np.moveaxis(a, 1, -1)) if a.ndim > 2 else a
    out = _convolve_last(planes, g, r)
    return np.ascontiguousarray(np.moveaxis(out, -1, 1) if a.ndim > 2 else out)


def column_blocks(n: int, reach: int, width: int) -> list[tuple[int, int]]:
    """The column pass's blocks of rows [b0, b1) for an image of n rows and ``width`` columns: one block
    up to 2048 rows (or 4 reaches), else blocks of COLUMN_BLOCK rows, fewer where a block's float64 RGB
    rows would pass COLUMN_BYTES, never fewer than 2 reaches. A function of the image's size and the
    reach alone, so that a streamed image and a whole one cut the columns alike."""
    if n <= max(COLUMN_WHOLE, 4 * reach):
        size = n
    else:
        size = max(2 * reach, min(COLUMN_BLOCK, COLUMN_BYTES // max(1, width * 3 * 8)), 1)
    return [(b0, min(n, b0 + size)) for b0 in range(0, n, size)]


def reflected_rows(lo: int, hi: int, n: int) -> np.ndarray:
    """Row indices lo..hi-1 of an image of n rows reflected beyond its ends as numpy's "symmetric"
    padding does (the edge row repeated, the reflection repeated where the reach exceeds n)."""
    p = np.arange(lo, hi) % (2 * n)
    return np.where(p < n, p, 2 * n - 1 - p)


def blur_column_block(window: np.ndarray, sigma: float) -> np.ndarray:
    """The column blur of a block's rows from its window: the block's rows with ``reach`` rows (reflected
    at the image's edges) either side, (B + 2r, W[, C]); returns (B, W[, C])."""
    g, r = kernel(sigma)
    w = np.asarray(window, dtype=np.float64)
    cols = np.ascontiguousarray(np.moveaxis(w, 0, -1))  # the columns along the last axis
    return np.ascontiguousarray(np.moveaxis(_convolve_padded(cols, g, r), -1, 0))


def _convolve_last(a: np.ndarray, g: np.ndarray, r: int) -> np.ndarray:
    """out[..., j] = sum_k g[k] a[..., j + r - k], a reflected beyond its ends (numpy's "symmetric"
    padding repeats the reflection where r exceeds the length)."""
    return _convolve_padded(np.pad(a, [(0, 0)] * (a.ndim - 1) + [(r, r)], mode="symmetric"), g, r)


def _convolve_padded(padded: np.ndarray, g: np.ndarray, r: int) -> np.ndarray:
    """The convolution along the last axis of lines padded with r values either side (padded[p] =
    line[p - r]), by FFT: the n = len - 2r values out[j] = sum_k g[k] line[j + r - k]."""
    n = padded.shape[-1] - 2 * r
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

