"""Scenes: the model (frozen dataclasses mirroring docs/scenes.md) and, in loader.py, TOML files."""
from .model import (
    SECTIONS,
    Camera,
    Fractal,
    RenderSettings,
    Scene,
    Shading,
    Shading2D,
    Slice,
    View,
    from_dict,
    scene_hash,
    vector_for_dim,
)

__all__ = ["SECTIONS", "Camera", "Fractal", "RenderSettings", "Scene", "Shading", "Shading2D", "Slice", "View",
           "from_dict", "scene_hash", "vector_for_dim"]
