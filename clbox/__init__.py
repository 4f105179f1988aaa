"""clbox: render and animate shape-inversion Mandelboxes with OpenCL on the CPU.

Pipeline: clbox.dsl (parse -> IR) -> clbox.codegen (OpenCL C) -> clbox.runtime (PoCL device)
-> clbox.engine (2D/3D/4D frames) -> clbox.output (EXR/PNG/TIFF, video); clbox.anim says what an
animation's frames are, clbox.farm executes frame tasks, clbox.jobs runs whole commands.

The public API (docs/api.md) is loaded on first use, so ``import clbox`` and ``clbox --help`` stay fast:

    import clbox
    frame = clbox.render("animations/paper/fig3d.toml", {"render.width": 320, "render.height": 180})
"""
from .version import __version__

_API = ("Frame", "Renderer", "Scene", "Settings", "animate", "explore", "load_animation", "load_scene", "render",
        "verify")
__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'clbox' has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_API])
