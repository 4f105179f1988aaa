"""Denoising a whole frame with Intel Open Image Denoise (``render.denoise``; the ``pyoidn`` package,
``pip install 'clbox[denoise]'``).

What is denoised is the scene-linear beauty (premultiplied light), with the albedo (premultiplied by the
coverage like the colour) and the world normal as the guides OIDN's "RT" filter takes; the picture is
then the scene's view of the denoised beauty plus the background, and an EXR keeps the raw beauty as its
``noisy`` layer. A denoiser sees the whole image: a tile of a tiled render carries the denoiser's inputs
and the job denoises once the tiles are stitched (``finish.finish_passes``), so tiled and whole renders
agree.
"""
from __future__ import annotations

import numpy as np

from ..errors import RenderError
from ..scene.model import Scene

INPUTS = ("beauty", "background", "albedo", "N")  # what the denoiser reads
NOISY = "noisy"  # the raw beauty, beside the denoised one


def wanted(scene: Scene) -> bool:
    return bool(scene.render.denoise) and scene.fractal.dim >= 3


def with_inputs(passes: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(passes + INPUTS))


def _oidn():
    try:
        import pyoidn
    except ImportError:
        raise RenderError("render.denoise needs Intel Open Image Denoise: pip install 'clbox[denoise]' "
                          "(the pyoidn package)") from None
    return pyoidn


def denoise_rgb(colour: np.ndarray, albedo: np.ndarray | None = None, normal: np.ndarray | None = None) -> np.ndarray:
    """OIDN's RT filter on linear HDR colour (H, W, 3), with optional guides of the same shape."""
    oidn = _oidn()
    c = np.ascontiguousarray(colour, dtype=np.float32)
    a = None if albedo is None else np.ascontiguousarray(np.clip(albedo, 0.0, 1.0), dtype=np.float32)
    n = None if normal is None else np.ascontiguousarray(normal, dtype=np.float32)
    try:
        out = oidn.denoise(c, albedo=a, normal=n, hdr=True, quality="high")
    except Exception as err:  # pyoidn raises RuntimeError with OIDN's message
        raise RenderError(f"denoising failed: {err}") from None
    return np.maximum(np.asarray(out, dtype=np.float32), 0.0)


def denoised_beauty(passes: dict[str, np.ndarray]) -> np.ndarray:
    """A whole frame's (or one stereo eye's: finish.finish_passes splits a packed frame) beauty, denoised:
    premultiplied as before, with the same coverage (alpha), no light where no sample hit."""
    beauty = passes["beauty"]
    alpha = beauty[..., 3:4]
    clean = np.empty_like(beauty)
    clean[..., :3] = denoise_rgb(beauty[..., :3], passes["albedo"] * alpha, passes["N"])
    clean[..., :3] *= alpha > 0  # no light where no sample hit: the colour stays premultiplied
    clean[..., 3] = beauty[..., 3]
    return clean
