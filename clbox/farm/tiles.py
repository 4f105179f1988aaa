"""Huge stills as tiles: a grid of rectangles rendered as separate tasks and stitched, seam-free.

Every pixel of a clbox render is a function of its own coordinates in the whole image (x, y, W, H)
and of the scene only, so a tile rendered on its own has exactly the pixels the whole render has
there: stitching needs no overlap or blending, and the stitched image is bitwise the untiled one.
"""
from __future__ import annotations

import inspect

import numpy as np

from ..errors import ClboxError


def parse_tiles(text: str | None) -> tuple[int, int] | None:
    """'4x4' -> (columns, rows); None -> None. A clear ClboxError for anything else."""
    if text is None:
        return None
    cols, x, rows = str(text).lower().strip().partition("x")
    if not x or not cols.strip().isdigit() or not rows.strip().isdigit() or int(cols) < 1 or int(rows) < 1:
        raise ClboxError(f"--tiles {text!r}: write COLUMNSxROWS with whole numbers >= 1, e.g. --tiles 4x4")
    return int(cols), int(rows)


def tile_grid(width: int, height: int, cols: int, rows: int) -> list[tuple[int, int, int, int]]:
    """(x0, y0, w, h) of each tile, row by row; the last column/row takes the remainder."""
    if cols > width or rows > height:
        raise ClboxError(f"--tiles {cols}x{rows}: more tiles than pixels in a {width}x{height} image "
                         f"(at most {width}x{height})")
    tw, th = -(-width // cols), -(-height // rows)
    xs = [min(i * tw, width) for i in range(cols)] + [width]
    ys = [min(j * th, height) for j in range(rows)] + [height]
    out = []
    for j in range(rows):
        for i in range(cols):
            w, h = xs[i + 1] - xs[i], ys[j + 1] - ys[j]
            if w > 0 and h > 0:
                out.append((xs[i], ys[j], w, h))
    return out


def stitch(width: int, height: int, tiles: list[tuple[tuple[int, int, int, int], dict]]) -> dict[str, np.ndarray]:
    """The whole image's passes from [((x0, y0, w, h), passes), ...] covering it."""
    out: dict[str, np.ndarray] = {}
    for (x0, y0, w, h), passes in tiles:
        for name, arr in passes.items():
            if name not in out:
                out[name] = np.zeros((height, width) + arr.shape[2:], dtype=arr.dtype)
            out[name][y0:y0 + h, x0:x0 + w] = arr
    return out


def _engine_has_region(renderer) -> bool:
    try:
        return "region" in inspect.signature(renderer.render).parameters
    except (TypeError, ValueError):  # pragma: no cover
        return False


def render_region(renderer, scene, passes, region: tuple[int, int, int, int], grid_tile: tuple[int, int]):
    """(passes of region = (x0, y0, w, h) of the scene's image, kernel hash). ``grid_tile`` is the
    grid's full tile size (w, h); region is one cell of that grid."""
    if _engine_has_region(renderer):
        frame = renderer.render(scene, passes=passes, region=region)
        return frame.passes, frame.kernel_hash
    return _render_one_engine_tile(renderer, scene, passes, region, grid_tile)


class _NoEvent:
    def wait(self):
        return None


class _OneCall:
    """A kernel that runs only on its n-th call: the other calls enqueue nothing."""

    def __init__(self, kernel, n: int):
        self.kernel, self.n, self.calls = kernel, n, 0

    def __call__(self, *args, **kw):
        self.calls += 1
        if self.calls - 1 == self.n:
            return self.kernel(*args, **kw)
        return _NoEvent()

    def __getattr__(self, name):
        return getattr(self.kernel, name)


def _render_one_engine_tile(renderer, scene, passes, region, grid_tile) -> tuple[dict, str]:
    """Until the engine renders a region itself: run its own tile loop with its tile size set to the
    grid's, the kernel enqueued only for the tile wanted (the engine's tiles are row-major in steps
    of its tile size, exactly the grid's cells), and cut the tile out of the frame. The same kernel
    with the same whole-image coordinates computes each pixel, whatever the engine's kernel or
    buffers are; the price is a frame-sized host array per task."""
    from ..errors import RenderError

    x0, y0, w, h = region
    tw, th = grid_tile
    W = int(scene.render.width)
    n = (y0 // th) * (-(-W // tw)) + x0 // tw
    rt = renderer.runtime
    saved_tile = renderer.tile_size
    counter = {}

    def kernel(program, name, _get=type(rt).kernel.__get__(rt)):
        k = counter["k"] = _OneCall(_get(program, name), n)
        return k

    renderer.tile_size = (tw, th)
    rt.kernel = kernel
    try:
        frame = renderer.render(scene, passes=passes)
    finally:
        del rt.kernel
        renderer.tile_size = saved_tile
    k = counter.get("k")
    expected = (-(-W // tw)) * (-(-int(scene.render.height) // th))
    if k is None or k.calls != expected:
        raise RenderError(f"the engine's tile loop made {getattr(k, 'calls', 0)} kernel calls for "
                          f"{expected} tiles: tiled rendering needs Renderer.render(region=...)")
    return {p: np.ascontiguousarray(a[y0:y0 + h, x0:x0 + w]) for p, a in frame.passes.items()}, frame.kernel_hash
