"""Contact sheets: every frame of a sequence as a thumbnail in one PNG, to eyeball an animation.

Thumbnails are resized in linear light (averaging sRGB values darkens fine detail such as fractal
filaments) and the sheet is written through :func:`clbox.output.images.write_image`, so it gets the
same sRGB encoding, metadata and atomic write as any render.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RenderError
from .images import read_image, write_image

oiio: Any  # the OpenImageIO module (untyped here, see pyproject.toml), or None where it is missing
try:
    import OpenImageIO as oiio
except ImportError:  # pragma: no cover
    oiio = None

__all__ = ["contact_sheet", "tile_origin", "GAP", "GAP_COLOUR"]

GAP = 2  # pixels between and around thumbnails
GAP_COLOUR = (0.01, 0.01, 0.01)  # linear; dark so it does not read as part of any frame
_LABEL_HEIGHT = 14
_NUMBER_RE = re.compile(r"\.(\d+)\.[A-Za-z]+$")


def _linear_rgb(path: Path) -> np.ndarray:
    """Frame as linear RGB (H, W, 3) composited over black, matching what the video shows."""
    rgba = read_image(path)["RGBA"]
    alpha = np.clip(np.nan_to_num(rgba[..., 3:4], nan=0.0), 0.0, 1.0)
    rgb = np.nan_to_num(rgba[..., :3], nan=0.0, posinf=1.0, neginf=0.0)
    return np.ascontiguousarray(np.clip(rgb, 0.0, 1.0) * alpha, dtype=np.float32)


def _area_axis(values: np.ndarray, size: int, axis: int) -> np.ndarray:
    """Exact box-filter resample of one axis: each output sample is the mean of the input area it
    covers (fractional pixels weighted by overlap), via the running integral of the samples."""
    n = values.shape[axis]
    if n == size:
        return values
    moved = np.moveaxis(values, axis, 0).astype(np.float64)
    integral = np.concatenate([np.zeros((1,) + moved.shape[1:]), np.cumsum(moved, axis=0)], axis=0)
    edges = np.linspace(0.0, n, size + 1)
    whole = np.minimum(np.floor(edges).astype(int), n - 1)
    frac = (edges - whole)[(slice(None),) + (None,) * (moved.ndim - 1)]
    at = integral[whole] + frac * moved[whole]  # integral evaluated at each fractional edge
    result = (at[1:] - at[:-1]) / (n / size)
    return np.moveaxis(result, 0, axis)


def _resize(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    """Area-average resize in linear light (exact means; no filter ringing or edge bias)."""
    out = _area_axis(_area_axis(rgb, height, 0), width, 1)
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _label_text(path: Path, index: int) -> str:
    match = _NUMBER_RE.search(path.name)
    if match is None:
        return str(index)
    return match.group(1).lstrip("0") or "0"


def _draw_label(canvas: np.ndarray, x: int, y: int, text: str) -> None:
    """Render ``text`` into ``canvas`` at (x, y) top-left with OIIO's bundled font; skip if unavailable."""
    height, width = _LABEL_HEIGHT, canvas.shape[1] - x
    if width <= 0:
        return
    buf = oiio.ImageBuf(oiio.ImageSpec(width, height, 3, "float"))
    if not oiio.ImageBufAlgo.render_text(buf, 1, height - 3, text, height - 3, "", (0.8, 0.8, 0.8)):
        oiio.geterror()  # clear the pending error; a sheet without labels is still useful
        return
    glyphs = np.asarray(buf.get_pixels("float"), dtype=np.float32).reshape(height, width, 3)
    region = canvas[y:y + height, x:x + width, :3]
    np.maximum(region, glyphs[: region.shape[0], : region.shape[1]], out=region)


def contact_sheet(
    frames,
    output,
    *,
    columns: int | None = None,
    thumb_width: int = 160,
    label: bool = False,
) -> Path:
    """Tile ``frames`` (any supported format) into one PNG at ``output`` and return its path.

    Each thumbnail is ``thumb_width`` wide, keeping its frame's aspect; cells are as tall as the
    tallest thumbnail, left-to-right then top-to-bottom, ``columns`` across (default
    ceil(sqrt(n))), with a 2-pixel dark gap around every cell. ``label`` writes the frame number
    (from ``name.<number>.ext``, else the index) in a strip under each thumbnail.
    """
    output = Path(output)
    paths = [Path(p) for p in frames]
    if not paths:
        raise RenderError(f"{output}: no frames for the contact sheet")
    if output.suffix.lower() != ".png":
        raise RenderError(f"{output}: a contact sheet is written as .png")
    thumb_width = int(thumb_width)
    if thumb_width < 1:
        raise RenderError(f"{output}: thumb_width must be at least 1, got {thumb_width}")
    n = len(paths)
    columns = int(columns) if columns is not None else math.ceil(math.sqrt(n))
    if columns < 1:
        raise RenderError(f"{output}: columns must be at least 1, got {columns}")
    columns = min(columns, n)
    rows = math.ceil(n / columns)

    thumbs = []
    for path in paths:
        rgb = _linear_rgb(path)
        h, w = rgb.shape[:2]
        th = max(1, round(h * thumb_width / w))
        thumbs.append(_resize(rgb, thumb_width, th))
    cell_h = max(t.shape[0] for t in thumbs)
    strip = _LABEL_HEIGHT if label else 0
    sheet_w = columns * thumb_width + (columns + 1) * GAP
    sheet_h = rows * (cell_h + strip) + (rows + 1) * GAP

    canvas = np.empty((sheet_h, sheet_w, 4), np.float32)
    canvas[..., :3] = np.asarray(GAP_COLOUR, np.float32)
    canvas[..., 3] = 1.0
    for index, thumb in enumerate(thumbs):
        x, y = tile_origin(index, columns=columns, thumb_width=thumb_width, cell_height=cell_h, label=label)
        canvas[y:y + thumb.shape[0], x:x + thumb_width, :3] = thumb
        if label:
            _draw_label(canvas[:, : x + thumb_width], x, y + cell_h, _label_text(paths[index], index))
    metadata = {"contact_sheet": {"frames": [str(p) for p in paths], "columns": columns, "rows": rows,
                                  "thumb_width": thumb_width}}
    return write_image(output, {"RGBA": canvas}, metadata)


def tile_origin(index: int, *, columns: int, thumb_width: int, cell_height: int,
                label: bool = False) -> tuple[int, int]:
    """(x, y) of thumbnail ``index``'s top-left corner: the layout rule, for callers and tests."""
    row, col = divmod(index, columns)
    strip = _LABEL_HEIGHT if label else 0
    return GAP + col * (thumb_width + GAP), GAP + row * (cell_height + strip + GAP)
