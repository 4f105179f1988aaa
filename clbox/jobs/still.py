"""One still: scene file (or a clbox image's provenance) -> rendered passes -> an image file."""
from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from ..config import Settings
from ..errors import ClboxError, SceneError
from ..version import __version__
from .lock import OutputLock


def scene_from_image(path: Path, overrides=()):
    """The scene a clbox image was rendered from, read from its metadata."""
    from ..output import read_metadata
    from ..scene.loader import dump_scene_toml, scene_from_dict, scene_from_text
    from ..span import Source

    meta = read_metadata(path)
    if "scene" not in meta:
        raise SceneError(f"{path} carries no clbox scene metadata, so it cannot be re-rendered with --from")
    scene = scene_from_dict(meta["scene"], Source("", f"{path} (metadata)"))
    if overrides:
        scene = scene_from_text(dump_scene_toml(scene), f"{path} (metadata)", list(overrides))
    return scene


def times_from_metadata(meta: dict, path: Path) -> list | None:
    """The scenes of a motion-blurred frame's time strata, as its file records them (None: no blur)."""
    from ..scene.loader import scene_from_dict
    from ..span import Source

    times = meta.get("times")
    if not times:
        return None
    if not isinstance(times, list):
        raise SceneError(f"{path}: its metadata's motion-blur times are not a list")
    return [scene_from_dict(t, Source("", f"{path} (metadata, time stratum {k})")) for k, t in enumerate(times)]


def following_from_metadata(meta: dict, scene, path: Path):
    """The next frame's scene (this scene with the next frame's camera) that a frame's motion vectors
    were computed with, as its file records it (None: no motion vectors)."""
    from ..scene.loader import scene_from_dict
    from ..span import Source

    camera = meta.get("following_camera")
    if camera is None:
        return None
    if not isinstance(camera, dict):
        raise SceneError(f"{path}: its metadata's following_camera is not a table")
    return scene_from_dict({**scene.to_dict(), "camera": camera}, Source("", f"{path} (metadata, next camera)"))


def still_metadata(scene, kernel_hash: str, times=None) -> dict:
    meta = {"scene": scene.to_dict(), "clbox_version": __version__, "kernel_hash": kernel_hash}
    if times:
        meta["times"] = [t.to_dict() for t in times]
    return meta


class _LateProgress:
    """A progress bar on stderr that appears only once a render has taken more than a second."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr is not None
        self.t0 = time.perf_counter()
        self._p: Any = None  # a rich Progress, made once a render has taken a second

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        if self._p is None:
            if time.perf_counter() - self.t0 < 1.0 or done >= total:
                return
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._p = Progress(TextColumn("[bold]render"), BarColumn(),
                               TextColumn("{task.completed}/{task.total} tiles"),
                               TimeElapsedColumn(), TimeRemainingColumn(), console=Console(stderr=True), transient=True)
            self._p.start()
            self._task = self._p.add_task("render", total=total)
        self._p.update(self._task, completed=done)

    def close(self) -> None:
        if self._p is not None:
            self._p.stop()


def render_still(scene_path: Path | None, output: Path | None, *, overrides=(), from_file: Path | None = None,
                 settings: Settings | None = None, bits: int | None = None, progress: bool = True, renderer=None,
                 tiles: tuple[int, int] | str | None = None, executor=None, chunk: int = 1,
                 retries: int | None = None, max_worker_failures: int | None = None, lock: bool = True,
                 wait: bool = False, on_wait=None, command: str | None = None) -> dict:
    """Render a scene file (or re-render a clbox image) and write it atomically; returns a summary.

    The output file is locked first (``out/.pic.png.clbox-lock``; OutputLocked names the holder, or
    ``wait`` for it) and released once written. With ``tiles`` (columns, rows) or an ``executor``,
    the image is split into tiles rendered as tasks (on the executor; default: this process) and
    stitched: the result is the untiled render's bytes."""
    from ..scene.loader import load_scene
    from ..scene.model import scene_hash

    if isinstance(tiles, str):
        from ..farm.tiles import parse_tiles

        tiles = parse_tiles(tiles)
    scene = scene_from_image(from_file, overrides) if from_file else load_scene(scene_path, list(overrides))
    times = _times_of(from_file, overrides) if from_file else None
    notes = []
    if scene.render.shutter > 0 and not times:
        notes.append("render.shutter has no effect on a still: nothing moves without an animation")
    if output is None:
        output = Path("renders") / f"{scene.name or 'render'}.png"
    output = Path(output)
    from ..output import check_output

    fmt = check_output(output, bits)  # a bad extension or bit depth fails before any folder or render
    from .preflight import check_memory, render_memory

    check_memory(render_memory(int(scene.render.width), int(scene.render.height), int(scene.fractal.dim), None,
                               fmt, bits, tiled=tiles is not None), what=str(output))  # before it is too late
    if tiles is not None:
        from ..farm.tiles import tile_grid

        tile_grid(int(scene.render.width), int(scene.render.height), *tiles)  # a bad grid fails first
    if not output.parent.exists():
        try:
            output.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ClboxError(f"cannot create the folder {output.parent}: {err.strerror}") from None
    held = None
    if lock:
        held = OutputLock(output, kind="file", job=scene_hash(scene)[:12],
                          command=command or " ".join(sys.argv)).acquire(wait=wait, on_wait=on_wait)
    try:
        result = _render(scene, output, bits=bits, settings=settings, progress=progress, renderer=renderer,
                         tiles=tiles, executor=executor, chunk=chunk, retries=retries,
                         max_worker_failures=max_worker_failures, times=times)
    finally:
        if held is not None:
            held.release()
    result["took_over"] = held.took_over if held is not None else None
    result["notes"] = notes
    return result


def _times_of(path: Path, overrides) -> list | None:
    """A motion-blurred frame's time strata from its file, with the same overrides as its scene."""
    from ..output import read_metadata
    from ..scene.loader import dump_scene_toml, scene_from_text

    times = times_from_metadata(read_metadata(path), path)
    if times and overrides:
        times = [scene_from_text(dump_scene_toml(t), f"{path} (metadata)", list(overrides)) for t in times]
    return times


def _render(scene, output: Path, *, bits, settings, progress, renderer, tiles, executor, chunk, retries,
            max_worker_failures, times=None) -> dict:
    from ..engine import Renderer
    from ..engine.camera_space import exr_header
    from ..output import write_image

    passes = None if output.suffix.lower() == ".exr" else ("RGBA",)
    if tiles is not None or executor is not None:
        return _render_tiled(scene, output, passes, tiles or (1, 1), executor=executor, settings=settings, bits=bits,
                             progress=progress, renderer=renderer, chunk=chunk, retries=retries,
                             max_worker_failures=max_worker_failures, times=times)
    renderer = renderer or Renderer(settings=settings)
    bar = _LateProgress(progress)
    t0 = time.perf_counter()
    try:
        frame = renderer.render(scene, passes=passes, progress=bar, times=times)
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    write_image(output, frame.passes, still_metadata(scene, frame.kernel_hash, times), bits=bits,
                header=exr_header(scene))
    return {"path": output, "seconds": seconds, "width": scene.render.width, "height": scene.render.height,
            "device": renderer.describe() if hasattr(renderer, "describe") else "", "kernel_hash": frame.kernel_hash}


def _render_tiled(scene, output: Path, passes, tiles: tuple[int, int], *, executor, settings, bits, progress,
                  renderer, chunk, retries, max_worker_failures, times=None) -> dict:
    """The still as tile tasks on an executor, stitched here and written once."""
    from ..engine.camera_space import exr_header
    from ..engine.finish import finish_passes
    from ..engine.finish import wanted as finish_wanted
    from ..errors import RenderError
    from ..farm.driver import DEFAULT_MAX_WORKER_FAILURES, DEFAULT_RETRIES, Dispatcher, Policy
    from ..farm.executors import SerialExecutor
    from ..farm.tasks import run_tiles
    from ..farm.tiles import stitch, tile_grid
    from ..output import write_image

    W, H = int(scene.render.width), int(scene.render.height)
    grid = tile_grid(W, H, *tiles)
    policy = Policy(retries=DEFAULT_RETRIES if retries is None else retries,
                    max_worker_failures=DEFAULT_MAX_WORKER_FAILURES if max_worker_failures is None
                    else max_worker_failures, chunk=chunk)
    own = executor is None
    settings = settings or getattr(executor, "settings", None) or Settings()
    executor = executor or SerialExecutor(settings, renderer=renderer)
    t0 = time.perf_counter()
    results: dict[int, dict] = {}
    bar = _LateProgress(progress)
    try:
        executor.start()
        pocl_per_host = executor.pocl_per_host()
        where = executor.describe()

        def payload(ids, attempts):
            return {"scene": scene, "passes": passes, "settings": settings, "times": times,
                    "pocl_per_host": pocl_per_host,
                    "tiles": [{"id": i, "region": grid[i], "attempt": attempts[i]} for i in ids]}

        def on_done(tid, result, outcome):
            results[tid] = result
            bar(len(results), len(grid))

        report = Dispatcher(executor, run_tiles, list(range(len(grid))), payload, policy=policy,
                            on_done=on_done, label="tile").run()
    finally:
        bar.close()
        if own:
            executor.close()
    if report.failed:
        lines = []
        for tid, message in sorted(report.failed.items()):
            x0, y0, w, h = grid[tid]
            n = report.attempts.get(tid, 1)
            lines.append(f"tile {tid} ({w}x{h} at {x0},{y0}) failed{f' after {n} attempts' if n > 1 else ''}: "
                         f"{message}")
        raise RenderError(f"{len(report.failed)} of {len(grid)} tiles failed; nothing was written\n  "
                          + "\n  ".join(lines))
    seconds = time.perf_counter() - t0
    kernel_hash = results[0]["kernel_hash"]
    image = stitch(W, H, [(grid[i], results[i]["passes"]) for i in range(len(grid))])
    if len(grid) > 1 and finish_wanted(scene):  # tiles bring the inputs: denoise and bloom the whole frame once
        image = finish_passes(scene, image, passes)
    write_image(output, image, still_metadata(scene, kernel_hash, times), bits=bits, header=exr_header(scene))
    return {"path": output, "seconds": seconds, "width": W, "height": H, "kernel_hash": kernel_hash,
            "device": f"{where}, {len(grid)} tiles", "tiles": len(grid),
            "attempts": {i: n for i, n in report.attempts.items() if n > 1}}
