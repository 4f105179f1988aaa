"""Huge stills as tiles: a grid of rectangles rendered as separate tasks and stitched, seam-free.

Every pixel of a clbox render is a function of its own coordinates in the whole image (x, y, W, H)
and of the scene only, so a tile rendered on its own has exactly the pixels the whole render has
there: stitching needs no overlap or blending, and the stitched image is bitwise the untiled one.
"""
from __future__ import annotations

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


def render_region(renderer, scene, passes, region: tuple[int, int, int, int], times=None):
    """(passes of region = (x0, y0, w, h) of the scene's image, kernel hash); ``times``: motion blur."""
    frame = renderer.render(scene, passes=passes, region=tuple(region), times=times)
    return frame.passes, frame.kernel_hash
