"""The steps that read beyond a pixel: denoising (``render.denoise``), then bloom (``shading.bloom``).

Both read far around a pixel, so a tile or a farm task carries their inputs (``with_inputs``) and the job
finishes the stitched frame once (``jobs.still``), or a poster's strips as they come, each step with its
apron (``finish_stream``, to the same bits); a whole render finishes itself (``Renderer.render``).
A packed stereo frame is finished eye by eye: neither the denoiser nor the bloom sees across the seam.
The picture (RGBA) is then made from the finished light by the scene's view.
"""
from __future__ import annotations

import numpy as np

from ..scene.model import Scene
from ..scene.stereo import STEREO_PACKED, eye_scene, stereo_eyes
from . import bloom as bloomer
from . import denoise as denoiser
from .view import picture, scene_view


def wanted(scene: Scene) -> bool:
    return denoiser.wanted(scene) or bloomer.wanted(scene)


def with_inputs(passes: tuple[str, ...], scene: Scene) -> tuple[str, ...]:
    """``passes`` and what the scene's finishing steps read."""
    extra = (denoiser.INPUTS if denoiser.wanted(scene) else ()) + (bloomer.INPUTS if bloomer.wanted(scene) else ())
    return tuple(dict.fromkeys(passes + extra))


WHOLE_DENOISE_MEMORY_MB = 1024  # OIDN's scratch on a whole frame (measured: 1920x1080 as fast as unlimited, 1.2 GiB)


def held_bytes(scene: Scene) -> tuple[float, int]:
    """What finishing a whole frame holds beyond its passes at its peak, as (bytes a pixel, fixed bytes):
    the denoiser's float32 copies and OIDN's scratch limit; the bloom's float64 planes and transforms; the
    picture made from the finished light. The memory preflight's term."""
    per_px, fixed = 0.0, 0
    if denoiser.wanted(scene):
        per_px, fixed = per_px + 4 * 16, fixed + (WHOLE_DENOISE_MEMORY_MB + 64) * (1 << 20)
    if bloomer.wanted(scene):
        per_px += 3 * 8 * 6 + 4 * 3 * 2
    if per_px:
        per_px += 4 * 4 + 3 * 8 * 2
    return per_px, fixed


def finish_passes(scene: Scene, passes: dict[str, np.ndarray], keep: tuple[str, ...] | None) -> dict[str, np.ndarray]:
    """A whole frame's passes denoised and bloomed as the scene asks, the picture made from the result;
    ``keep``: the passes to return (None: all; a denoised beauty brings the raw one as ``noisy``)."""
    if scene.fractal.dim >= 3 and scene.camera.stereo in STEREO_PACKED:
        out: dict[str, np.ndarray] = {}
        size = passes["beauty"].shape[:2]
        for name, (x0, y0, w, h) in stereo_eyes(scene):
            part = finish_passes(eye_scene(scene, name), {p: v[y0:y0 + h, x0:x0 + w] for p, v in passes.items()},
                                 keep)
            for p, v in part.items():
                out.setdefault(p, np.zeros(size + v.shape[2:], v.dtype))[y0:y0 + h, x0:x0 + w] = v
        return out
    done = dict(passes)
    if denoiser.wanted(scene):
        done[denoiser.NOISY] = passes["beauty"]
        done["beauty"] = denoiser.denoised_beauty(passes, WHOLE_DENOISE_MEMORY_MB)
    light = done["beauty"][..., :3] + done["background"]
    if bloomer.wanted(scene):
        light = light + bloomer.bloom_light(light, scene)
    done["RGBA"] = picture(light, scene, scene_view(scene))  # once, from the finished light
    if keep is None:
        return done
    names = keep + ((denoiser.NOISY,) if "beauty" in keep and denoiser.NOISY in done else ())
    return {p: done[p] for p in names}
