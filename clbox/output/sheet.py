"""Contact sheets: every frame of a sequence as a thumbnail in one PNG, to eyeball an animation.

Thumbnails are resized in linear light (averaging sRGB values darkens fine detail such as fractal
filaments) and the sheet is written through :func:`clbox.output.images.write_image`, so it gets the
same sRGB encoding, metadata and atomic write as any render. Labels (one or more lines under each
thumbnail) and a title are drawn with OpenImageIO's bundled font, shrunk and then cut to fit; a
missing frame (``None``) leaves a marked placeholder cell (``clbox explore``'s failed cells).
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RenderError
from .images import _require_oiio, read_image, write_image

__all__ = ["contact_sheet", "justified_sheet", "justified_rows", "tile_origin", "GAP", "GAP_COLOUR", "LABEL_HEIGHT",
           "TITLE_HEIGHT", "MISSING_COLOUR"]

GAP = 2  # pixels between and around thumbnails
GAP_COLOUR = (0.01, 0.01, 0.01)  # linear; dark so it does not read as part of any frame
MISSING_COLOUR = (0.06, 0.0, 0.0)  # linear; a cell whose frame is missing (None)
LABEL_HEIGHT = 14  # pixels per label line
TITLE_HEIGHT = 18
_LABEL_HEIGHT = LABEL_HEIGHT
_MIN_FONT = 7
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


def _text_width(text: str, size: int) -> int | None:
    oiio = _require_oiio()
    roi = oiio.ImageBufAlgo.text_size(text, size, "")
    if not roi.defined:
        oiio.geterror()
        return None
    return int(roi.xend)


def _fit(text: str, size: int, width: int) -> tuple[str, int]:
    """``text`` and a font size that fit ``width`` pixels: the font shrinks to 7 px, then the text is
    cut with '...'."""
    for s in range(size, _MIN_FONT - 1, -1):
        w = _text_width(text, s)
        if w is None or w <= width:
            return text, s
    cut = text
    while len(cut) > 1 and (_text_width(cut + "...", _MIN_FONT) or 0) > width:
        cut = cut[:-1]
    return cut + "...", _MIN_FONT


def _draw_text(canvas: np.ndarray, x: int, y: int, width: int, height: int, text: str,
               colour=(0.8, 0.8, 0.8), size: int | None = None) -> None:
    """Render ``text`` into the ``width`` x ``height`` box of ``canvas`` at (x, y) with OIIO's bundled
    font (at most ``size`` pixels, made to fit); skip it where OIIO cannot draw text."""
    width = min(width, canvas.shape[1] - x)
    if width <= 1 or height <= 3 or not text:
        return
    text, size = _fit(text, min(size or height - 3, height - 3), width - 2)
    oiio = _require_oiio()
    buf = oiio.ImageBuf(oiio.ImageSpec(width, height, 3, "float"))
    if not oiio.ImageBufAlgo.render_text(buf, 1, height - 3, text, size, "", tuple(colour)):
        oiio.geterror()  # clear the pending error; a sheet without labels is still useful
        return
    glyphs = np.asarray(buf.get_pixels("float"), dtype=np.float32).reshape(height, width, 3)
    region = canvas[y:y + height, x:x + width, :3]
    np.maximum(region, glyphs[: region.shape[0], : region.shape[1]], out=region)


def _draw_label(canvas: np.ndarray, x: int, y: int, text: str) -> None:
    """Render ``text`` into ``canvas`` at (x, y) top-left with OIIO's bundled font; skip if unavailable."""
    _draw_text(canvas, x, y, canvas.shape[1] - x, LABEL_HEIGHT, text)


def _label_lines(labels: Sequence[str | Sequence[str]] | None, n: int, output: Path) -> list[list[str]] | None:
    if labels is None:
        return None
    if len(labels) != n:
        raise RenderError(f"{output}: {len(labels)} labels for {n} frames")
    return [entry.split("\n") if isinstance(entry, str) else [str(x) for x in entry] for entry in labels]


def contact_sheet(
    frames,
    output,
    *,
    columns: int | None = None,
    thumb_width: int = 160,
    label: bool = False,
    labels: Sequence[str | Sequence[str]] | None = None,
    title: str | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Tile ``frames`` (any supported format) into one PNG at ``output`` and return its path.

    Each thumbnail is ``thumb_width`` wide, keeping its frame's aspect; cells are as tall as the
    tallest thumbnail, left-to-right then top-to-bottom, ``columns`` across (default
    ceil(sqrt(n))), with a 2-pixel dark gap around every cell. ``label`` writes the frame number
    (from ``name.<number>.ext``, else the index) in a strip under each thumbnail; ``labels`` gives
    each thumbnail its own text instead (a string, lines split at newlines, or a list of lines; the
    strip is as tall as the most lines). ``title`` is a line across the top. A ``None`` frame is a
    placeholder cell (MISSING_COLOUR) that keeps the grid's layout. ``metadata`` is stored with the
    sheet's own record (``contact_sheet``: frames, columns, rows, labels, title).
    """
    output = Path(output)
    paths = [None if p is None else Path(p) for p in frames]
    if not any(p is not None for p in paths):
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
    lines = _label_lines(labels, n, output)

    thumbs: list[np.ndarray | None] = []
    for path in paths:
        if path is None:
            thumbs.append(None)
            continue
        rgb = _linear_rgb(path)
        h, w = rgb.shape[:2]
        th = max(1, round(h * thumb_width / w))
        thumbs.append(_resize(rgb, thumb_width, th))
    cell_h = max(t.shape[0] for t in thumbs if t is not None)
    strip = LABEL_HEIGHT * max(len(x) for x in lines) if lines is not None else LABEL_HEIGHT if label else 0
    top = TITLE_HEIGHT if title else 0
    sheet_w = columns * thumb_width + (columns + 1) * GAP
    sheet_h = top + rows * (cell_h + strip) + (rows + 1) * GAP

    canvas = np.empty((sheet_h, sheet_w, 4), np.float32)
    canvas[..., :3] = np.asarray(GAP_COLOUR, np.float32)
    canvas[..., 3] = 1.0
    if title:
        _draw_text(canvas, GAP, GAP + 1, sheet_w - 2 * GAP, TITLE_HEIGHT - 1, title, (0.9, 0.9, 0.9), size=12)
    if lines is not None:  # one font size for every label, so that the sheet reads evenly
        size = min((_fit(t, LABEL_HEIGHT - 3, thumb_width - 2)[1] for x in lines for t in x if t),
                   default=LABEL_HEIGHT - 3)
    for index, thumb in enumerate(thumbs):
        x, y = tile_origin(index, columns=columns, thumb_width=thumb_width, cell_height=cell_h, strip=strip, top=top)
        if thumb is None:
            canvas[y:y + cell_h, x:x + thumb_width, :3] = np.asarray(MISSING_COLOUR, np.float32)
        else:
            canvas[y:y + thumb.shape[0], x:x + thumb_width, :3] = thumb
        if lines is not None:
            for k, text in enumerate(lines[index]):
                _draw_text(canvas, x, y + cell_h + k * LABEL_HEIGHT, thumb_width, LABEL_HEIGHT, text, size=size)
        elif label:
            _draw_label(canvas[:, : x + thumb_width], x, y + cell_h, _label_text(paths[index] or Path(""), index))
    record: dict[str, Any] = {"frames": [None if p is None else str(p) for p in paths], "columns": columns,
                              "rows": rows, "thumb_width": thumb_width}
    if lines is not None:
        record["labels"] = ["\n".join(x) for x in lines]
    if title:
        record["title"] = title
    return write_image(output, {"RGBA": canvas}, {"contact_sheet": record, **(metadata or {})})


def tile_origin(index: int, *, columns: int, thumb_width: int, cell_height: int,
                label: bool = False, strip: int | None = None, top: int = 0) -> tuple[int, int]:
    """(x, y) of thumbnail ``index``'s top-left corner: the layout rule, for callers and tests.
    ``strip`` is the label strip's height under each thumbnail (default: one line with ``label``),
    ``top`` the title's height."""
    row, col = divmod(index, columns)
    strip = (LABEL_HEIGHT if label else 0) if strip is None else strip
    return GAP + col * (thumb_width + GAP), top + GAP + row * (cell_height + strip + GAP)


def justified_rows(aspects: Sequence[float], width: int, row_height: int) -> list[list[int]]:
    """Frames (by their width/height ``aspects``, in order) grouped into rows that are filled to
    ``width`` pixels at about ``row_height``: a row closes once its images at that height would reach
    the width, so no cell is left empty whatever the mix of aspects (the last row may be short)."""
    rows: list[list[int]] = [[]]
    used = 0.0
    for i, a in enumerate(aspects):
        rows[-1].append(i)
        used += a * row_height + GAP
        if used + GAP >= width:
            rows.append([])
            used = 0.0
    return [r for r in rows if r]


def justified_sheet(frames, output, *, width: int = 1000, row_height: int = 150,
                    labels: Sequence[str] | None = None, title: str | None = None,
                    metadata: Mapping[str, Any] | None = None) -> Path:
    """A contact sheet of frames of mixed aspect ratios (square 2D figures beside 16:9 views) laid out
    in justified rows: every row is scaled to exactly ``width`` pixels, each image keeps its aspect,
    and there are no empty cells. One label line under each image (``labels``; default its file name)."""
    output = Path(output)
    paths = [Path(p) for p in frames]
    if not paths:
        raise RenderError(f"{output}: no frames for the contact sheet")
    if output.suffix.lower() != ".png":
        raise RenderError(f"{output}: a contact sheet is written as .png")
    texts = [p.stem for p in paths] if labels is None else [str(t) for t in labels]
    if len(texts) != len(paths):
        raise RenderError(f"{output}: {len(texts)} labels for {len(paths)} frames")
    images = [_linear_rgb(p) for p in paths]
    aspects = [im.shape[1] / im.shape[0] for im in images]
    layout = []  # (index, x, width, height) per row
    for row in justified_rows(aspects, width, row_height):
        free = width - GAP * (len(row) + 1)
        total = sum(aspects[i] for i in row)
        # a full row is scaled to fill the width; a short last row keeps the nominal height
        h = max(1, round(free / total)) if total * row_height >= 0.75 * free else row_height
        x, cells = GAP, []
        for k, i in enumerate(row):
            w = free - (x - GAP - GAP * k) if k == len(row) - 1 and h != row_height else max(1, round(aspects[i] * h))
            cells.append((i, x, w, h))
            x += w + GAP
        layout.append(cells)
    top = TITLE_HEIGHT if title else 0
    height = top + GAP + sum(cells[0][3] + LABEL_HEIGHT + GAP for cells in layout)
    canvas = np.empty((height, width, 4), np.float32)
    canvas[..., :3] = np.asarray(GAP_COLOUR, np.float32)
    canvas[..., 3] = 1.0
    if title:
        _draw_text(canvas, GAP, GAP + 1, width - 2 * GAP, TITLE_HEIGHT - 1, title, (0.9, 0.9, 0.9), size=12)
    y = top + GAP
    for cells in layout:
        h = cells[0][3]
        for i, x, w, _ in cells:
            canvas[y:y + h, x:x + w, :3] = _resize(images[i], w, h)
            _draw_text(canvas, x, y + h, w, LABEL_HEIGHT, texts[i], size=LABEL_HEIGHT - 3)
        y += h + LABEL_HEIGHT + GAP
    record = {"frames": [str(p) for p in paths], "layout": "justified", "width": width, "labels": texts}
    return write_image(output, {"RGBA": canvas}, {"contact_sheet": record, **(metadata or {})})
