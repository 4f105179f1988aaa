"""Colour transforms between clbox's linear scene-referred renders and display-referred pixels.

Renders are linear Rec.709; 8/16-bit files, videos and contact sheets are display-referred sRGB.
OIIO does not apply a transfer function when it writes float data to an integer format, so every
encode/decode goes through here (one curve, one clamp, one alpha rule) so PNGs, videos and sheets
of the same frame agree.
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

__all__ = ["srgb_encode", "srgb_decode", "to_display", "to_display_uint8", "quantise", "quantise_rgba",
           "dequantise"]

# IEC 61966-2-1 constants.
_A = 0.055
_GAMMA = 2.4
_LINEAR_CUT = 0.0031308  # linear value where the curve changes
_ENCODED_CUT = 0.04045  # the same point, encoded


# Element-wise curves run in blocks of this many values: a megapixel frame's float64 temporaries then
# stay in cache (4x faster than one whole-array pass on this machine) and the blocks are shared by a
# thread per core (NumPy releases the GIL), so a 1024x1024 decode takes ~30 ms instead of ~120 ms.
_BLOCK = 1 << 16
_POOL: ThreadPoolExecutor | None = None
THREAD_NAME = "clbox-colour"


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max(1, min(os.cpu_count() or 1, 8)), thread_name_prefix=THREAD_NAME)
    return _POOL


def _forget_pool() -> None:  # a forked child has the pool object but none of its threads
    global _POOL
    _POOL = None


os.register_at_fork(after_in_child=_forget_pool)


def _blockwise(curve, values, out) -> np.ndarray:
    """``out[...] = curve(values)`` (float32) in row blocks; every element gets exactly the arithmetic
    of one whole-array call, so the result does not depend on the blocking."""
    values = np.asarray(values)
    if out is None:
        out = np.empty(values.shape, dtype=np.float32)
    if out.shape != values.shape:
        raise ValueError(f"out has shape {out.shape}, values {values.shape}")
    if values.ndim == 0 or values.size <= _BLOCK:
        out[...] = curve(values)
        return out[()] if out.ndim == 0 else out
    rows = max(1, _BLOCK // max(1, values[0].size))
    blocks = [slice(i, i + rows) for i in range(0, len(values), rows)]

    def run(b):
        out[b] = curve(values[b])

    for _ in _pool().map(run, blocks):
        pass
    return out


def _encode_curve(linear) -> np.ndarray:
    """The float64 sRGB encode of linear values (NaN -> 0, clamped to [0, 1]), computed in place in one
    float64 temporary and a mask: the arithmetic of
    ``np.where(x <= cut, x * 12.92, (1 + a) * x ** (1 / 2.4) - a)`` without its other whole-array copies."""
    x = np.array(linear, dtype=np.float64)  # a copy: the input is never written
    if x.ndim == 0:
        return _encode_in_place(x.reshape(1)).reshape(())
    return _encode_in_place(x)


def _encode_in_place(x: np.ndarray) -> np.ndarray:
    np.nan_to_num(x, copy=False, nan=0.0, posinf=1.0, neginf=0.0)
    np.clip(x, 0.0, 1.0, out=x)
    low = x <= _LINEAR_CUT
    linear_part = x[low] * 12.92
    np.power(x, 1.0 / _GAMMA, out=x)
    x *= 1.0 + _A
    x -= _A
    x[low] = linear_part
    return x


def _decode_curve(encoded) -> np.ndarray:
    x = np.clip(np.nan_to_num(np.asarray(encoded, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.where(x <= _ENCODED_CUT, x / 12.92, np.power((x + _A) / (1.0 + _A), _GAMMA))


def srgb_encode(linear, out: np.ndarray | None = None) -> np.ndarray:
    """Linear -> sRGB-encoded float32, exact piecewise curve (float64 arithmetic); input is clamped to
    [0, 1], NaN becomes 0. ``out``: a float32 array (or view) of the same shape to write into.

    Clamping is the display tone-map: scene values above 1 clip rather than wrap when quantised.
    """
    return _blockwise(_encode_curve, linear, out)


def srgb_decode(encoded, out: np.ndarray | None = None) -> np.ndarray:
    """sRGB-encoded -> linear float32, exact inverse of :func:`srgb_encode` on [0, 1]. ``out``: a float32
    array (or view) of the same shape to write into."""
    return _blockwise(_decode_curve, encoded, out)


def quantise(values01, dtype) -> np.ndarray:
    """[0, 1] floats -> uint8/uint16 with round-to-nearest (OIIO's own conversion would truncate
    differently per plugin; doing it here keeps files bit-identical across formats)."""
    dtype = np.dtype(dtype)
    x = np.array(values01, dtype=np.float64)
    out = np.empty(x.shape, dtype=dtype)
    _quantise_into(x, out)
    return out[()] if out.ndim == 0 else out


def _quantise_into(x: np.ndarray, out: np.ndarray) -> None:
    """``out[...] = rint(clip(nan_to_num(x), 0, 1) * top)`` for an integer ``out``, overwriting the float64
    temporary ``x`` instead of allocating more (infinities become 0 or top, as nan_to_num's extremes do)."""
    top = float(np.iinfo(out.dtype).max)
    np.nan_to_num(x, copy=False, nan=0.0)
    np.clip(x, 0.0, 1.0, out=x)
    x *= top
    np.rint(x, out=x)
    out[...] = x  # exact: whole numbers in [0, top]


def quantise_rgba(rgba: np.ndarray, out: np.ndarray, start: int = 0, stop: int | None = None) -> None:
    """Rows ``start:stop`` of linear straight RGBA (H, W, 4) -> integer RGBA in ``out`` (the same shape,
    uint8 or uint16): ``quantise(srgb_encode(rgb))`` and ``quantise(alpha)`` (coverage, never
    gamma-encoded), the same bits, computed on the calling thread in cache-sized row blocks with no
    whole-frame temporaries (so callers can run strips of one frame on several threads)."""
    stop = len(rgba) if stop is None else stop
    width = rgba.shape[1] if rgba.ndim > 1 else 1
    rows = max(1, _BLOCK // max(1, 3 * width))
    for y0 in range(start, stop, rows):
        y1 = min(stop, y0 + rows)
        encoded = _encode_in_place(np.array(rgba[y0:y1, :, :3], dtype=np.float64))
        # srgb_encode returns float32: the same rounding, then quantise's float64 arithmetic
        _quantise_into(encoded.astype(np.float32).astype(np.float64), out[y0:y1, :, :3])
        _quantise_into(np.array(rgba[y0:y1, :, 3], dtype=np.float64), out[y0:y1, :, 3])


def pool() -> ThreadPoolExecutor:
    """The colour transforms' thread pool (one thread per core, at most 8), for work split in strips."""
    return _pool()


def dequantise(values) -> np.ndarray:
    """uint8/uint16 -> float32 in [0, 1] (floats pass through)."""
    values = np.asarray(values)
    if np.issubdtype(values.dtype, np.integer):
        return (values.astype(np.float64) / float(np.iinfo(values.dtype).max)).astype(np.float32)
    return values.astype(np.float32)


def to_display(rgba_linear, *, dtype=np.uint8, background=(0.0, 0.0, 0.0), exposure: float = 0.0) -> np.ndarray:
    """Linear RGB(A) (H, W, 3|4) -> display-referred sRGB RGB (H, W, 3) of ``dtype``.

    Straight alpha is composited over ``background`` (linear RGB, black by default) in linear light,
    because videos and sheets have no alpha; ``background=None`` ignores alpha instead.
    ``exposure`` scales by 2**exposure before the clamp.
    """
    arr = np.asarray(rgba_linear, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise ValueError(f"expected an (H, W, 3|4) array, got shape {arr.shape}")
    rgb = arr[..., :3].astype(np.float64)
    if exposure:
        rgb = rgb * (2.0 ** exposure)
    if arr.shape[2] == 4 and background is not None:
        alpha = np.clip(np.nan_to_num(arr[..., 3:4].astype(np.float64), nan=0.0), 0.0, 1.0)
        bg = np.asarray(background, dtype=np.float64).reshape(1, 1, 3)
        rgb = np.nan_to_num(rgb, nan=0.0) * alpha + bg * (1.0 - alpha)
    encoded = srgb_encode(rgb)
    dtype = np.dtype(dtype)
    if np.issubdtype(dtype, np.integer):
        return np.ascontiguousarray(quantise(encoded, dtype))
    return np.ascontiguousarray(encoded.astype(dtype))


def to_display_uint8(rgba_linear, *, background=(0.0, 0.0, 0.0), exposure: float = 0.0) -> np.ndarray:
    """Linear RGB(A) -> uint8 sRGB RGB (H, W, 3): what videos and contact sheets show."""
    return to_display(rgba_linear, dtype=np.uint8, background=background, exposure=exposure)
