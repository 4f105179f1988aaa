"""Colour transforms between clbox's linear scene-referred renders and display-referred pixels.

Renders are linear Rec.709; 8/16-bit files, videos and contact sheets are display-referred sRGB.
OIIO does not apply a transfer function when it writes float data to an integer format, so every
encode/decode goes through here (one curve, one clamp, one alpha rule) so PNGs, videos and sheets
of the same frame agree.
"""
from __future__ import annotations

import numpy as np

__all__ = ["srgb_encode", "srgb_decode", "to_display", "to_display_uint8", "quantise", "dequantise"]

# IEC 61966-2-1 constants.
_A = 0.055
_GAMMA = 2.4
_LINEAR_CUT = 0.0031308  # linear value where the curve changes
_ENCODED_CUT = 0.04045  # the same point, encoded


def srgb_encode(linear) -> np.ndarray:
    """Linear -> sRGB-encoded, exact piecewise curve; input is clamped to [0, 1], NaN becomes 0.

    Clamping is the display tone-map: scene values above 1 clip rather than wrap when quantised.
    """
    x = np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0, posinf=1.0, neginf=0.0)
    x = np.clip(x, 0.0, 1.0)
    out = np.where(x <= _LINEAR_CUT, x * 12.92, (1.0 + _A) * np.power(x, 1.0 / _GAMMA) - _A)
    return out.astype(np.float32)


def srgb_decode(encoded) -> np.ndarray:
    """sRGB-encoded -> linear, exact inverse of :func:`srgb_encode` on [0, 1]."""
    x = np.clip(np.nan_to_num(np.asarray(encoded, dtype=np.float64), nan=0.0), 0.0, 1.0)
    out = np.where(x <= _ENCODED_CUT, x / 12.92, np.power((x + _A) / (1.0 + _A), _GAMMA))
    return out.astype(np.float32)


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
