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

__all__ = ["srgb_encode", "srgb_decode", "to_display", "to_display_uint8", "quantise", "dequantise"]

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


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max(1, min(os.cpu_count() or 1, 8)), thread_name_prefix="clbox-colour")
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
    x = np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= _LINEAR_CUT, x * 12.92, (1.0 + _A) * np.power(x, 1.0 / _GAMMA) - _A)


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
    top = float(np.iinfo(dtype).max)
    x = np.clip(np.nan_to_num(np.asarray(values01, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.rint(x * top).astype(dtype)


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
