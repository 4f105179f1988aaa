"""Denoising a whole frame with Intel Open Image Denoise (``render.denoise``; the ``pyoidn`` package,
``pip install 'clbox[denoise]'``).

What is denoised is the scene-linear beauty (premultiplied light), with the albedo (premultiplied by the
coverage like the colour) and the world normal as the guides OIDN's "RT" filter takes; the picture is
then the scene's view of the denoised beauty plus the background, and an EXR keeps the raw beauty as its
``noisy`` layer. A denoiser sees the whole image: a tile of a tiled render carries the denoiser's inputs
and the job denoises once the tiles are stitched (``finish.finish_passes``), so tiled and whole renders
agree.

The denoiser's exposure is fixed (``INPUT_SCALE``), not OIDN's automatic one, which averages the whole
image: so that a poster denoises strip by strip, each with an apron of ``apron()`` rows and starting on
OIDN's tile alignment, to the same bits as the whole frame (OIDN's own tiling is exact that way;
``engine.finish_stream``), and so that the frames of an animation are denoised at one exposure, not at
each frame's average. Measured at 320x180, 2x2 samples against 12x12 (Fig. 1a, 3d, 5a): RMSE 0.0845,
0.0918, 0.1405 at the fixed scale against 0.0841, 0.0920, 0.1400 automatic.
"""
from __future__ import annotations

import threading

import numpy as np

from ..errors import RenderError
from ..scene.model import Scene

INPUTS = ("beauty", "background", "albedo", "N")  # what the denoiser reads
NOISY = "noisy"  # the raw beauty, beside the denoised one
INPUT_SCALE = 1.0  # scene-linear light is the network's HDR units as it is: the picture's white is 1

_LOCK = threading.Lock()  # one OIDN device for the process; its filters run one at a time
_DEVICE = None
_TILING: tuple[int, int] | None = None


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


def _device(oidn):
    global _DEVICE
    if _DEVICE is None:
        device = oidn.Device()
        device.commit()
        _DEVICE = device
    return _DEVICE


def _run(oidn, images: dict[str, np.ndarray], out: np.ndarray, execute: bool = True,
         max_memory_mb: int | None = None) -> tuple[int, int]:
    """OIDN's RT filter (HDR, high quality, the fixed input scale) on ``images`` into ``out``; returns its
    tile alignment and overlap. ``max_memory_mb``: OIDN's scratch limit (it tiles within it, exactly)."""
    device = _device(oidn)
    with oidn.Filter(device, oidn.OIDN_FILTER_TYPE_RT) as filt:
        for name, image in images.items():
            filt.set_image(name, image, oidn.OIDN_FORMAT_FLOAT3)
        filt.set_image(oidn.OIDN_IMAGE_OUTPUT, out, oidn.OIDN_FORMAT_FLOAT3)
        filt.set_bool("hdr", True)
        filt.set_float("inputScale", INPUT_SCALE)
        filt.set_quality(oidn.OIDN_QUALITY_HIGH)
        if max_memory_mb is not None:
            filt.set_int("maxMemoryMB", int(max_memory_mb))
        filt.commit()
        tiling = filt.get_int("tileAlignment"), filt.get_int("tileOverlap")
        if execute:
            filt.execute()
    error = device.get_error()
    if error is not None:
        raise RenderError(f"denoising failed: {error}")
    return tiling


def tiling() -> tuple[int, int]:
    """(alignment, apron) in rows: a window of rows that starts on a multiple of the alignment and reaches
    ``apron`` rows past the rows it is for (or the image's edge) denoises those rows to the whole image's bits."""
    global _TILING
    with _LOCK:
        if _TILING is None:
            oidn = _oidn()
            probe = np.zeros((16, 16, 3), np.float32)
            align, overlap = _run(oidn, {oidn.OIDN_IMAGE_COLOR: probe, oidn.OIDN_IMAGE_ALBEDO: probe,
                                         oidn.OIDN_IMAGE_NORMAL: probe}, probe.copy(), execute=False)
            align = max(1, int(align))
            _TILING = align, -(-max(0, int(overlap)) // align) * align
        return _TILING


def denoise_rgb(colour: np.ndarray, albedo: np.ndarray | None = None, normal: np.ndarray | None = None,
                max_memory_mb: int | None = None) -> np.ndarray:
    """OIDN's RT filter on linear HDR colour (H, W, 3), with optional guides of the same shape; OIDN's own
    scratch memory limit where given (its default lets a 1920x1080 frame take 1.2 GiB)."""
    oidn = _oidn()
    images = {oidn.OIDN_IMAGE_COLOR: np.ascontiguousarray(colour, dtype=np.float32)}
    if albedo is not None:
        images[oidn.OIDN_IMAGE_ALBEDO] = np.ascontiguousarray(np.clip(albedo, 0.0, 1.0), dtype=np.float32)
    if normal is not None:
        images[oidn.OIDN_IMAGE_NORMAL] = np.ascontiguousarray(normal, dtype=np.float32)
    out = np.zeros_like(images[oidn.OIDN_IMAGE_COLOR])
    with _LOCK:
        try:
            _run(oidn, images, out, max_memory_mb=max_memory_mb)
        except RenderError:
            raise
        except Exception as err:  # pyoidn raises RuntimeError/ValueError with OIDN's message
            raise RenderError(f"denoising failed: {err}") from None
    return np.maximum(out, 0.0)


def denoised_beauty(passes: dict[str, np.ndarray], max_memory_mb: int | None = None) -> np.ndarray:
    """A whole frame's (or one stereo eye's: finish.finish_passes splits a packed frame) beauty, denoised:
    premultiplied as before, with the same coverage (alpha), no light where no sample hit."""
    beauty = passes["beauty"]
    alpha = beauty[..., 3:4]
    clean = np.empty_like(beauty)
    clean[..., :3] = denoise_rgb(beauty[..., :3], passes["albedo"] * alpha, passes["N"], max_memory_mb)
    clean[..., :3] *= alpha > 0  # no light where no sample hit: the colour stays premultiplied
    clean[..., 3] = beauty[..., 3]
    return clean
