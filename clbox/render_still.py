"""One still: scene file (or a clbox image's provenance) -> rendered passes -> an image file."""
from __future__ import annotations

import sys
import time
from pathlib import Path

from . import __version__
from .errors import ClboxError, SceneError


def scene_from_image(path: Path, overrides=()):
    """The scene a clbox image was rendered from, read from its metadata."""
    from .output import read_metadata
    from .scene.loader import dump_scene_toml, scene_from_dict, scene_from_text
    from .span import Source

    meta = read_metadata(path)
    if "scene" not in meta:
        raise SceneError(f"{path} carries no clbox scene metadata, so it cannot be re-rendered with --from")
    scene = scene_from_dict(meta["scene"], Source("", f"{path} (metadata)"))
    if overrides:
        scene = scene_from_text(dump_scene_toml(scene), f"{path} (metadata)", list(overrides))
    return scene


def still_metadata(scene, kernel_hash: str) -> dict:
    return {"scene": scene.to_dict(), "clbox_version": __version__, "kernel_hash": kernel_hash}


class _LateProgress:
    """A progress bar on stderr that appears only once a render has taken more than a second."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr is not None
        self.t0 = time.perf_counter()
        self._p = None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self._p is None:
            if time.perf_counter() - self.t0 < 1.0 or done >= total:
                return
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._p = Progress(TextColumn("[bold]render"), BarColumn(), TextColumn("{task.completed}/{task.total} tiles"),
                               TimeElapsedColumn(), TimeRemainingColumn(), console=Console(stderr=True), transient=True)
            self._p.start()
            self._task = self._p.add_task("render", total=total)
        self._p.update(self._task, completed=done)

    def close(self) -> None:
        if self._p is not None:
            self._p.stop()


def render_still(scene_path: Path | None, output: Path | None, *, overrides=(), from_file: Path | None = None,
                 device: str | None = None, bits: int | None = None, progress: bool = True, renderer=None) -> dict:
    """Render a scene file (or re-render a clbox image) and write it atomically; returns a summary."""
    from .engine import Renderer
    from .output import write_image
    from .scene.loader import load_scene

    scene = scene_from_image(from_file, overrides) if from_file else load_scene(scene_path, list(overrides))
    if output is None:
        output = Path("renders") / f"{scene.name or 'render'}.png"
    output = Path(output)
    if not output.parent.exists():
        try:
            output.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ClboxError(f"cannot create the folder {output.parent}: {err.strerror}") from None
    renderer = renderer or Renderer(device)
    bar = _LateProgress(progress)
    t0 = time.perf_counter()
    try:
        passes = None if output.suffix.lower() == ".exr" else ("RGBA",)
        frame = renderer.render(scene, passes=passes, progress=bar)
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    write_image(output, frame.passes, still_metadata(scene, frame.kernel_hash), bits=bits)
    return {"path": output, "seconds": seconds, "width": scene.render.width, "height": scene.render.height,
            "device": renderer.describe() if hasattr(renderer, "describe") else "", "kernel_hash": frame.kernel_hash}
