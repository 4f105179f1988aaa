"""The scene's view on a rendered frame: which transform turns its scene-linear light into the picture.

The reference look is applied by the kernels (RGBA comes back as the look); an OpenColorIO view
(``[output] view``) is applied here to ``beauty.rgb + background`` (the mean light of every sample, what
the look is applied to), so tiles, farm tasks and whole frames get the same picture.
"""
from __future__ import annotations

import numpy as np

from ..errors import RenderError, SceneError
from ..output.colour import srgb_decode
from ..output.view import Look, OcioView, reference_look, resolve_view
from ..scene.model import Scene


def scene_view(scene: Scene) -> OcioView | None:
    """The scene's OCIO view, checked (None for the reference look); a bad name is a SceneError."""
    out = scene.output
    try:
        return resolve_view(out.view, out.display, out.ocio)
    except RenderError as err:
        raise SceneError(f"output.view: {err}") from None


def scene_look(scene: Scene) -> Look:
    """The reference look's parameters of a 3D/4D scene."""
    s = scene.shading
    return Look(s.tone, s.exposure, s.brightness, s.saturation, s.contrast, s.gamma)


def picture(light: np.ndarray, scene: Scene, view: OcioView | None) -> np.ndarray:
    """The RGBA pass of scene-linear ``light`` (H, W, 3) through ``view`` (None: the reference look of the
    scene's [shading], in float64 on the host): the view's code values decoded with the sRGB curve that
    the image writers encode with, so a PNG holds exactly them; alpha 1."""
    code = reference_look(light, scene_look(scene)) if view is None else np.clip(view.apply(light), 0.0, 1.0)
    rgba = np.ones(light.shape[:2] + (4,), np.float32)
    srgb_decode(code, out=rgba[..., :3])
    return rgba


def apply_view(passes: dict[str, np.ndarray], scene: Scene, view: OcioView,
               wanted: tuple[str, ...]) -> dict[str, np.ndarray]:
    """``wanted`` passes, RGBA computed by ``view`` from beauty and background."""
    rgba = picture(passes["beauty"][..., :3] + passes["background"], scene, view)
    return {p: rgba if p == "RGBA" else passes[p] for p in wanted}
