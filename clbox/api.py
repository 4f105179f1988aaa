"""The Python API: the same jobs the CLI runs, as functions (see docs/api.md).

    import clbox
    scene = clbox.load_scene("animations/paper/fig3d.toml", {"render.width": 320, "render.height": 180})
    frame = clbox.render(scene)                  # a Frame: NumPy passes, shows itself in a notebook
    frame.save("fig3d.exr")                      # every pass, with the scene as provenance
    summary = clbox.animate("animations/cube_rotation.toml", "out/f.%04d.png", frames=[0, 1])

Settings (device, kernel, lanes, ...) are an argument, never read from the environment here:
``clbox.Settings.from_env()`` gives what the CLI would use. Overrides are ``--set`` strings
("fractal.scale=-2.1", "spin=30") or a mapping of the same keys to values; they are checked by the
scene loader with the same located errors as on the command line.
"""
from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TypeAlias

from .config import Settings
from .engine.render import Frame, Renderer
from .scene.model import Scene

Overrides: TypeAlias = Mapping[str, object] | Iterable[str] | None

__all__ = ["Frame", "Renderer", "Scene", "Settings", "animate", "explore", "load_animation", "load_scene", "render",
           "verify"]


def _sets(overrides: Overrides) -> list[str]:
    """Overrides as --set strings; a mapping's values are written as TOML values."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        return [f"{k}={v if isinstance(v, (int, float)) and not isinstance(v, bool) else json.dumps(v)}"
                for k, v in overrides.items()]
    return list(overrides)


def load_scene(path: str | Path, overrides: Overrides = None) -> Scene:
    """A scene file read, validated and resolved (a ClboxError with file:line:col if it is not valid)."""
    from .scene.loader import load_scene as _load

    return _load(path, _sets(overrides))


def load_animation(path: str | Path, overrides: Overrides = None):
    """An animation file read and validated, every frame's scene included."""
    from .anim.animation import load_animation as _load

    return _load(path, _sets(overrides))


_RENDERERS: dict[Settings, Renderer] = {}


def _renderer(settings: Settings | None) -> Renderer:
    """One warm Renderer per Settings in this process: repeated renders reuse the built kernels."""
    settings = settings or Settings()
    r = _RENDERERS.get(settings)
    if r is None:
        r = _RENDERERS[settings] = Renderer(settings=settings)
    return r


def render(scene: Scene | str | Path, overrides: Overrides = None, *, passes: tuple[str, ...] | None = None,
           settings: Settings | None = None) -> Frame:
    """Render a scene (or a scene file) into a Frame of float32 passes (all of them by default)."""
    resolved: Scene
    if not isinstance(scene, Scene):
        resolved = load_scene(scene, overrides)
    elif overrides:
        from .scene.loader import dump_scene_toml, scene_from_text

        resolved = scene_from_text(dump_scene_toml(scene), f"<{scene.name or 'scene'}>", _sets(overrides))
    else:
        resolved = scene
    return _renderer(settings).render(resolved, passes=passes)


def animate(animation, output: str | None = None, *, frames: Iterable[int] | None = None,
            overrides: Overrides = None, settings: Settings | None = None, executor=None, progress: bool = False,
            order: str = "linear"):
    """Render an animation (a file, or a loaded Animation) to a resumable frame sequence; returns the
    job's Summary. ``output`` is a pattern such as ``out/f.%04d.exr`` (default: the animation's own,
    else renders/<name>/frame.%04d.png); run it again to render only what is missing or stale."""
    from .anim.animation import Animation
    from .anim.frames import plan
    from .jobs.sequence import order_tasks, run

    anim = animation if isinstance(animation, Animation) else load_animation(animation, overrides)
    job = plan(anim, output, None if frames is None else list(frames))
    order_tasks([], order)
    return run(job, settings=settings, executor=executor, progress=progress, order=order,
               renderer=None if executor is not None else _renderer(settings))


def verify(folder: str | Path, sample: int | None = 3, *, settings: Settings | None = None):
    """Re-render ``sample`` frames of a sequence folder (None: all) and compare with its manifest."""
    from .jobs.verify import verify as _verify

    return _verify(Path(folder), sample, settings=settings, renderer=_renderer(settings))


def explore(scene: Scene | str | Path | None, vary: Iterable[str] | str, output: str | Path | None = None, *,
            overrides: Overrides = None, cell: str | tuple[int, int] | None = None, settings: Settings | None = None,
            executor=None, progress: bool = False, **options):
    """A labelled sheet of a scene's variations (docs/explore.md): ``vary`` holds one or two ``--vary``
    strings ("fractal.scale=-2.5:-1.5:5", "spin=0:90:4", "fractal.iterations=8,17"); returns the
    ExploreResult (``.sheet``, ``.cells`` with each cell's file and values, ``.summary``). ``options``
    are clbox.jobs.explore.explore's (cells=, cell_format=, from_file=, max_cells=, ...)."""
    from .jobs.explore import explore as _explore

    return _explore(scene, [vary] if isinstance(vary, str) else list(vary), output, overrides=_sets(overrides),
                    cell=cell, settings=settings, executor=executor, progress=progress,
                    renderer=None if executor is not None else _renderer(settings), **options)
