"""The render engine: scene -> generated OpenCL program -> float32 passes (2D, 3D, 4D slices).

    from clbox.engine import Renderer, render_scene
    r = Renderer()                     # one runtime; programs memoised per kernel structure
    frame = r.render(scene)            # frame.passes["RGBA"] (H, W, 4) linear float32, ...
"""
from .program import PASSES_2D, PASSES_3D, Structure, build_source, fill_values
from .render import Frame, Renderer, render_scene, validate_scene

__all__ = ["PASSES_2D", "PASSES_3D", "Frame", "Renderer", "Structure", "build_source", "fill_values",
           "render_scene", "validate_scene"]
