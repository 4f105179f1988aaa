"""View transforms: scene-linear light -> the display-referred picture a PNG, TIFF, JPEG or video shows.

Why a module of its own: an EXR holds scene-linear light (what a compositor grades); every display
output is that light through a view. clbox's default view is the reference look (the paper's tone map,
contrast/saturation/brightness and 1/gamma), which the kernels apply on the device; any other view
comes from OpenColorIO (the ``opencolorio`` package: its built-in configs include ACES 2.0, and a
studio config is a path), applied here on the host to ``beauty.rgb + background``.

``reference_look`` is a float64 NumPy copy of the kernels' look (``kernels/clbox_post.h``), kept so a
test can check the kernels' split of a pixel into beauty and background against today's pictures, and
so ``clbox encode`` can apply the look to an EXR that carries no display layer.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..errors import RenderError

__all__ = ["REFERENCE_VIEW", "DEFAULT_CONFIG", "LINEAR_REC709", "Look", "OcioView", "reference_look",
           "resolve_view", "list_views"]

REFERENCE_VIEW = "clbox"  # the reference look, applied by the kernels
DEFAULT_CONFIG = "ocio://default"  # OCIO's built-in CG config (ACES 2.x views)
# names a config may give linear Rec.709 (sRGB primaries, D65): clbox's scene-linear colour space,
# tried in this order (the CG and studio configs' name and alias, then older configs' names)
LINEAR_REC709 = ("lin_rec709_scene", "Linear Rec.709 (sRGB)", "lin_rec709", "Utility - Linear - sRGB",
                 "lin_srgb", "linear")

TONES = {"linear": 0, "reinhard": 1, "filmic": 2, "exponential": 3}


@dataclass(frozen=True)
class Look:
    """The reference look's parameters (the scene's [shading] tone, exposure, CSB and gamma)."""

    tone: str = "reinhard"
    exposure: float = 1.0
    brightness: float = 1.0
    saturation: float = 1.0
    contrast: float = 1.0
    gamma: float = 1.0


def _tone(c: np.ndarray, tone: str, exposure: float) -> np.ndarray:
    c = c * exposure
    if tone == "reinhard":
        return c / (1.0 + c)
    if tone == "filmic":
        x = np.maximum(0.0, c - 0.004)
        return (x * (6.2 * x + 0.5)) / (x * (6.2 * x + 1.7) + 0.06)
    if tone == "exponential":
        return 1.0 - np.exp(-c)
    return c


def reference_look(rgb, look: Look) -> np.ndarray:
    """Display values in [0, 1] (what a PNG stores, divided by its maximum) of scene-linear ``rgb``
    (..., 3), by the reference's post-processing: tone map, brightness, saturation, contrast, clamp,
    then the 1/gamma power. float64 throughout."""
    if look.tone not in TONES:
        raise RenderError(f"unknown tone {look.tone!r}; tones are {', '.join(TONES)}")
    c = _tone(np.asarray(rgb, dtype=np.float64), look.tone, look.exposure) * look.brightness
    lum = c[..., 0:1] * 0.2125 + c[..., 1:2] * 0.7154 + c[..., 2:3] * 0.0721
    s = lum + (c - lum) * look.saturation
    c = 0.5 + (s - 0.5) * look.contrast
    return np.power(np.clip(c, 0.0, 1.0), 1.0 / look.gamma)


def _ocio():
    try:
        import PyOpenColorIO as OCIO
    except ImportError:  # pragma: no cover - a broken install
        raise RenderError("OpenColorIO views need the opencolorio package: pip install opencolorio") from None
    return OCIO


@functools.lru_cache(maxsize=8)
def _config(path: str):
    OCIO = _ocio()
    try:
        return OCIO.Config.CreateFromFile(path)
    except Exception as err:  # OCIO raises its own Exception type with a readable text
        raise RenderError(f"cannot read the OpenColorIO config {path}: {err}") from None


def _linear_space(config, path: str) -> str:
    for name in LINEAR_REC709:
        space = config.getColorSpace(name)
        if space is not None:
            return space.getName()
    spaces = ", ".join(s.getName() for s in config.getColorSpaces())
    raise RenderError(f"the OpenColorIO config {path} has no colour space for linear Rec.709 (tried "
                      f"{', '.join(LINEAR_REC709)}), which is what clbox renders; its colour spaces: {spaces}")


def list_views(config: str = DEFAULT_CONFIG) -> dict[str, list[str]]:
    """{display: [views]} of an OCIO config, its default display first and each display's default view first."""
    cfg = _config(config)
    displays = list(cfg.getDisplays())
    first = cfg.getDefaultDisplay()
    displays.sort(key=lambda d: d != first)
    out = {}
    for d in displays:
        views = list(cfg.getViews(d))
        default = cfg.getDefaultView(d)
        views.sort(key=lambda v: v != default)
        out[d] = views
    return out


@dataclass(frozen=True)
class OcioView:
    """A display/view pair of an OCIO config, with the processor from linear Rec.709 to it."""

    config: str
    display: str
    view: str
    source: str

    def apply(self, rgb: np.ndarray) -> np.ndarray:
        """Display code values (float32, (..., 3), as the display's encoding gives them) of scene-linear
        ``rgb``; OCIO's CPU processor, on a contiguous copy."""
        out = np.ascontiguousarray(rgb, dtype=np.float32).copy()
        _processor(self.config, self.source, self.display, self.view).applyRGB(out.reshape(-1))
        return out


@functools.lru_cache(maxsize=16)
def _processor(config: str, source: str, display: str, view: str):
    OCIO = _ocio()
    proc = _config(config).getProcessor(source, display, view, OCIO.TRANSFORM_DIR_FORWARD)
    return proc.getDefaultCPUProcessor()


def resolve_view(view: str, display: str = "", config: str = "") -> OcioView | None:
    """None for the reference look; else the OcioView, checked now: an unknown display or view is an
    error that lists what the config has (``clbox views`` prints the same)."""
    if view in ("", REFERENCE_VIEW):
        return None
    path = config or DEFAULT_CONFIG
    cfg = _config(path)
    displays = list(cfg.getDisplays())
    display = display or cfg.getDefaultDisplay()
    if display not in displays:
        raise RenderError(f"{path} has no display {display!r}; its displays: {', '.join(displays)}")
    views = list(cfg.getViews(display))
    if view not in views:
        raise RenderError(f"display {display!r} of {path} has no view {view!r}; its views: "
                          f"{', '.join(views)} (or {REFERENCE_VIEW!r}, the reference look)")
    return OcioView(path, display, view, _linear_space(cfg, path))
