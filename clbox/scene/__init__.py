"""Scenes: the model (frozen dataclasses mirroring docs/scenes.md) and TOML files: loader.py reads
them (composing schema, toml_syntax, positions, layering, overrides, convert, resolve and checks) and
writer.py writes them."""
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
