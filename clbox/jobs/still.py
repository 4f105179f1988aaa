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
                 wait: bool = False, on_wait=None, command: str | None = None, stream_rows: int | None = None,
                 passes: tuple[str, ...] | None = None) -> dict:
    """Render a scene file (or re-render a clbox image) and write it atomically; returns a summary.

    The output file is locked first (``out/.pic.png.clbox-lock``; OutputLocked names the holder, or
    ``wait`` for it) and released once written. With ``tiles`` (columns, rows) or an ``executor``,
    the image is split into tiles rendered as tasks (on the executor; default: this process) and
    stitched: the result is the untiled render's bytes. A still whose whole frame does not fit in the memory
    this process may use is streamed: rendered in strips of rows written to the file as they finish (EXR,
    PNG, TIFF: the same bytes as the whole frame's); ``stream_rows`` (--stream-rows) streams in strips of that
    many rows whatever the memory. ``passes`` (--passes): an EXR's passes (default: every one); other
    formats hold the picture only."""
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
    passes = _still_passes(output, fmt, passes, scene)
    tiled = tiles is not None or executor is not None
    stream = _memory_plan(scene, fmt, bits, tiled, stream_rows, str(output), passes, tiles)
    if stream is not None:
        _check_space(stream, output, tiled)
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
        if stream is not None and tiled:
            result = _render_poster(scene, output, stream, passes, tiles, bits=bits, settings=settings,
                                    progress=progress, renderer=renderer, executor=executor, chunk=chunk,
                                    retries=retries, max_worker_failures=max_worker_failures, times=times)
        elif stream is not None:
            result = _render_streamed(scene, output, stream, passes, bits=bits, settings=settings,
                                      progress=progress, renderer=renderer, times=times)
        else:
            result = _render(scene, output, passes, bits=bits, settings=settings, progress=progress,
                             renderer=renderer, tiles=tiles, executor=executor, chunk=chunk, retries=retries,
                             max_worker_failures=max_worker_failures, times=times)
    finally:
        if held is not None:
            held.release()
    result["took_over"] = held.took_over if held is not None else None
    if "notes_streamed" in result:
        notes.append(result.pop("notes_streamed"))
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


def _still_passes(output: Path, fmt: str, passes, scene) -> tuple[str, ...] | None:
    """The passes a still renders: an EXR's (None: every one the render has; or those asked for, the
    picture always), the picture alone for the other formats. Unknown names are an error naming the
    valid ones."""
    from ..engine.adaptive import SAMPLES_PASS
    from ..engine.program import PASSES_2D, PASSES_3D

    dim = int(scene.fractal.dim)
    known = PASSES_2D if dim == 2 else PASSES_3D + ((SAMPLES_PASS,) if scene.render.noise > 0 else ())
    if passes is None:
        return None if fmt == "exr" else ("RGBA",)
    asked = tuple(dict.fromkeys(p.strip() for p in passes if p.strip()))
    unknown = [p for p in asked if p not in known]
    if unknown:
        raise ClboxError(f"--passes: unknown pass {unknown[0]!r} for a {dim}D scene; passes are {', '.join(known)}")
    if fmt != "exr" and set(asked) - {"RGBA"}:
        raise ClboxError(f"--passes: {output.suffix} holds the picture only (RGBA); passes go into an EXR")
    return tuple(dict.fromkeys(("RGBA", *asked)))


def _memory_plan(scene, fmt: str, bits, tiled: bool, stream_rows: int | None, what: str,
                 passes: tuple[str, ...] | None = None, tiles: tuple[int, int] | None = None):
    """None (render the whole frame) or the streamed estimate to render by, checked against the memory
    this process may use before anything renders; a whole frame that does not fit streams where it can
    (tiled: as a poster of tile tasks written band by band, a band the tiles' height), and the refusal
    says why where it cannot (JPEG; finishing steps whose aprons do not fit, named)."""
    from ..engine.finish import held_bytes
    from .preflight import ApronsDoNotFit, NotEnoughMemory, check_memory, render_memory

    W, H, dim = int(scene.render.width), int(scene.render.height), int(scene.fractal.dim)
    if stream_rows is None:
        _, inputs = _finish_inputs(scene, fmt, bits, passes)
        whole = render_memory(W, H, dim, passes, fmt, bits, tiled=tiled, inputs=inputs, finish=held_bytes(scene),
                              adaptive=scene.render.noise > 0)
        try:
            check_memory(whole, what=what)
            return None
        except NotEnoughMemory as refusal:
            if fmt == "jpeg":
                raise
            try:
                return _streamed_plan(scene, fmt, bits, passes, -(-H // tiles[1]) if tiles else None, what, whole)
            except ApronsDoNotFit:
                raise
            except NotEnoughMemory:
                raise refusal from None
    if tiles is not None:
        raise ClboxError(f"{what}: --stream-rows and --tiles both say how to split the still: give one (a tiled "
                         f"poster is written a row of tiles at a time)")
    if fmt == "jpeg":
        raise ClboxError(f"{what}: a streamed still is written as EXR, PNG or TIFF, not JPEG")
    return _streamed_plan(scene, fmt, bits, passes, stream_rows, what, None)


def _streamed_plan(scene, fmt: str, bits, passes, rows: int | None, what: str, whole):
    """The streamed estimate (with the finishing steps' aprons), checked; where the aprons are what does
    not fit, the refusal names the step and what to change."""
    from .preflight import ApronsDoNotFit, NotEnoughMemory, check_memory, human, streamed_memory

    W, H, dim = int(scene.render.width), int(scene.render.height), int(scene.fractal.dim)
    names, inputs = _finish_inputs(scene, fmt, bits, passes)
    adaptive = scene.render.noise > 0
    strip = streamed_memory(W, H, dim, passes, fmt, bits, rows, 0, inputs, adaptive).rows

    def estimate(scn):
        held = _finish_bytes(scn, names, inputs, strip) if inputs else 0
        return streamed_memory(W, H, dim, passes, fmt, bits, strip, held, inputs, adaptive)

    plan = estimate(scene)
    try:
        check_memory(plan, what=what)
    except NotEnoughMemory:
        if not plan.finish:
            raise
        bare = streamed_memory(W, H, dim, passes, fmt, bits, rows, adaptive=adaptive)
        check_memory(bare, what=what)  # too big even without the aprons: that refusal
        steps = [k for k, on in (("render.denoise", scene.render.denoise), ("shading.bloom", scene.shading.bloom > 0))
                 if on]
        hold, aprons, them = ("hold", "their aprons", "them") if len(steps) > 1 else ("holds", "its apron", "it")
        start = (f"{what}: the whole {W}x{H} frame does not fit ({human(whole.peak)}), and streamed"
                 if whole is not None else f"{what}: streamed")
        raise ApronsDoNotFit(
            f"{start} in strips it needs {human(plan.peak)}, of which {' and '.join(steps)} {hold} "
            f"{human(plan.finish)} of rows for {aprons} (without {them} {human(bare.peak)}), more than this "
            f"process may use: {_apron_advice(scene, estimate)}, or render a smaller size") from None
    return plan


def _finish_inputs(scene, fmt: str, bits, passes) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(the passes the file takes, those and what the finishing steps read; () without finishing)."""
    from ..engine.finish import wanted as finish_wanted
    from ..engine.finish import with_inputs
    from .preflight import render_memory

    names = render_memory(int(scene.render.width), int(scene.render.height), int(scene.fractal.dim), passes, fmt,
                          bits).passes
    return names, (with_inputs(names, scene) if finish_wanted(scene) else ())


def _finish_bytes(scene, names: tuple[str, ...], inputs: tuple[str, ...], strip: int) -> int:
    from ..engine.finish_stream import StripFinisher
    from .preflight import PASS_CHANNELS

    return StripFinisher(scene, names).held_bytes(sum(PASS_CHANNELS.get(p, 1) for p in inputs),
                                                  sum(PASS_CHANNELS.get(p, 1) for p in names if p != "RGBA"), strip)


def _apron_advice(scene, estimate) -> str:
    """What to change so the aprons fit: the largest bloom_radius that does (by bisection), or the step off."""
    from .preflight import available_memory

    room = available_memory()

    def fits(scn) -> bool:
        return estimate(scn).required <= room
    if scene.shading.bloom > 0:
        without = scene.replace(**{"shading.bloom": 0.0})
        if not without.render.denoise or fits(without):
            lo, hi = 0.0, float(scene.shading.bloom_radius)
            for _ in range(24):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if fits(scene.replace(**{"shading.bloom_radius": mid})) else (lo, mid)
            rows = 3 * float(scene.shading.bloom_radius) * int(scene.render.height)
            radius = f"shading.bloom_radius = {lo:.3g} fits" if lo > 0 else "no shading.bloom_radius fits"
            return (f"{radius} (the bloom reaches 3 x bloom_radius x the height: {rows:.0f} rows at "
                    f"{scene.shading.bloom_radius:g}), or turn shading.bloom off")
        return "turn shading.bloom and render.denoise off"
    return "turn render.denoise off (its windows are a few hundred rows of every pass it reads)"


def _check_space(plan, output: Path, tiled: bool = False) -> None:
    """A streamed poster's file goes to disk as it is encoded, for as long as the render takes (a tiled
    one's finished tiles too, as float32): refuse at once when even its bound (uncompressed) could exceed
    the free space, rather than fill the disk."""
    from .preflight import NotEnoughMemory, free_space, human, render_memory

    whole = render_memory(plan.width, plan.height, plan.dim, plan.passes, plan.fmt, plan.bits)
    bound = whole.file + (whole.engine if tiled else 0)
    free = free_space(output.parent)
    if bound > free:
        advice = ("write a PNG or TIFF (the picture only)" if plan.fmt == "exr" else "render a smaller size")
        raise NotEnoughMemory(
            f"{output}: a {plan.width}x{plan.height} {plan.fmt.upper()} with {', '.join(plan.passes)} may need up to "
            f"{human(bound)} on disk (uncompressed bound) and {output.parent} has {human(free)} free: {advice}, "
            f"or free space")


def _render_poster(scene, output: Path, plan, passes, tiles, *, bits, settings, progress, renderer, executor,
                   chunk, retries, max_worker_failures, times=None) -> dict:
    """A poster of tile tasks (--tiles, or bands of ``plan.rows`` rows on a farm), kept on disk as they
    finish and written into the one file band by band (jobs.poster)."""
    from ..engine.camera_space import exr_header
    from ..farm.tiles import tile_grid
    from .poster import render_poster
    from .preflight import human

    W, H = int(scene.render.width), int(scene.render.height)
    grid = tile_grid(W, H, *(tiles or (1, -(-H // int(plan.rows)))))
    bar = _LateProgress(progress)
    try:
        result = render_poster(scene, output, passes, grid, executor=executor, settings=settings, bits=bits,
                               renderer=renderer, chunk=chunk, retries=retries,
                               max_worker_failures=max_worker_failures, times=times,
                               metadata=lambda kernel_hash: still_metadata(scene, kernel_hash, times),
                               header=exr_header(scene), bar=bar)
    finally:
        bar.close()
    result["notes_streamed"] = (f"a poster of {len(grid)} tiles ({result['rendered']} rendered, {result['kept']} "
                                f"kept from an earlier run), written a row of tiles at a time (estimated peak "
                                f"{human(plan.peak)})")
    return result


def _render_streamed(scene, output: Path, plan, passes, *, bits, settings, progress, renderer, times=None) -> dict:
    """The still in strips of rows, each written to the file as it finishes (regions render the whole
    frame's bits; the display view is per pixel; denoise and bloom finish the strips with their aprons,
    engine.finish_stream): memory is a strip's and the aprons', not the frame's."""
    import resource

    from ..engine import Renderer
    from ..engine.camera_space import exr_header
    from ..engine.finish import wanted as finish_wanted
    from ..engine.finish_stream import StripFinisher
    from ..output.images import StreamedImage
    from .preflight import human

    renderer = renderer or Renderer(settings=settings)
    W, H, rows = int(scene.render.width), int(scene.render.height), int(plan.rows)
    ep, _ = renderer.program(scene)
    bar = _LateProgress(progress)
    regions = [(0, y0, W, min(rows, H - y0)) for y0 in range(0, H, rows)]
    # a strip comes unfinished (with what its steps read); a single strip is the whole frame, finished
    finisher = StripFinisher(scene, passes) if finish_wanted(scene) and len(regions) > 1 else None
    t0 = time.perf_counter()
    try:
        with StreamedImage(output, W, H, still_metadata(scene, ep.kernel_hash, times), bits=bits,
                           header=exr_header(scene)) as image:
            for k, region in enumerate(regions):
                frame = renderer.render(scene, passes=passes, region=region, times=times)
                if finisher is None:
                    image.write(region[1], frame.passes)
                else:
                    for y0, rows_done in finisher.feed(region[1], frame.passes):
                        image.write(y0, rows_done)
                bar(k + 1, len(regions))
            if finisher is not None:
                finisher.close()
    finally:
        bar.close()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {"path": output, "seconds": time.perf_counter() - t0, "width": W, "height": H,
            "device": renderer.describe() if hasattr(renderer, "describe") else "", "kernel_hash": ep.kernel_hash,
            "streamed": {"rows": rows, "strips": len(regions), "estimate": plan.peak, "peak_rss": peak},
            "notes_streamed": f"streamed in {len(regions)} strips of {rows} rows (estimated peak "
                              f"{human(plan.peak)}; this process's peak RSS {human(peak)})"}


def _render(scene, output: Path, passes, *, bits, settings, progress, renderer, tiles, executor, chunk, retries,
            max_worker_failures, times=None) -> dict:
    from ..engine import Renderer
    from ..engine.camera_space import exr_header
    from ..output import write_image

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
            "device": renderer.describe() if hasattr(renderer, "describe") else "", "kernel_hash": frame.kernel_hash,
            "march": frame.march()}  # the log's: "auto"'s step, the overstep share (not the file's: strips have none)


def _render_tiled(scene, output: Path, passes, tiles: tuple[int, int], *, executor, settings, bits, progress,
                  renderer, chunk, retries, max_worker_failures, times=None) -> dict:
    """The still as tile tasks on an executor, stitched here and written once."""
    from ..engine.camera_space import exr_header
    from ..engine.finish import finish_passes
    from ..engine.finish import wanted as finish_wanted
    from ..errors import RenderError
    from ..farm.tiles import stitch, tile_grid
    from ..output import write_image
    from .poster import dispatch_tiles, failed_tiles

    W, H = int(scene.render.width), int(scene.render.height)
    grid = tile_grid(W, H, *tiles)
    t0 = time.perf_counter()
    results: dict[int, dict] = {}
    bar = _LateProgress(progress)

    def on_done(tid, result):
        results[tid] = result
        bar(len(results), len(grid))

    try:
        report, where = dispatch_tiles(scene, passes, grid, range(len(grid)), on_done, executor=executor,
                                       settings=settings, renderer=renderer, chunk=chunk, retries=retries,
                                       max_worker_failures=max_worker_failures, times=times)
    finally:
        bar.close()
    if report.failed:
        raise RenderError(f"{len(report.failed)} of {len(grid)} tiles failed; nothing was written\n  "
                          + "\n  ".join(failed_tiles(report, grid)))
    seconds = time.perf_counter() - t0
    kernel_hash = results[0]["kernel_hash"]
    image = stitch(W, H, [(grid[i], results[i]["passes"]) for i in range(len(grid))])
    if len(grid) > 1 and finish_wanted(scene):  # tiles bring the inputs: denoise and bloom the whole frame once
        image = finish_passes(scene, image, passes)
    write_image(output, image, still_metadata(scene, kernel_hash, times), bits=bits, header=exr_header(scene))
    return {"path": output, "seconds": seconds, "width": W, "height": H, "kernel_hash": kernel_hash,
            "device": f"{where}, {len(grid)} tiles", "tiles": len(grid),
            "attempts": {i: n for i, n in report.attempts.items() if n > 1}}
