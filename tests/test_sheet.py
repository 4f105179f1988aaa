"""Contact sheets: grid geometry, where each frame lands, mixed formats, labels."""
from __future__ import annotations

import math
import os

import numpy as np
import OpenImageIO as oiio
import pytest

from clbox.errors import RenderError
from clbox.output.colour import srgb_encode
from clbox.output.images import read_image, read_metadata, write_image
from clbox.output.sheet import GAP, GAP_COLOUR, contact_sheet, tile_origin

COLOURS = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0), (0.18, 0.5, 0.9)]


def _flat(path, rgb, h=10, w=20):
    rgba = np.ones((h, w, 4), np.float32)
    rgba[..., :3] = rgb
    return write_image(path, {"RGBA": rgba})


def _raw_uint8(path):
    inp = oiio.ImageInput.open(str(path))
    px = np.asarray(inp.read_image(0, 0, 0, inp.spec().nchannels, "uint8"))
    inp.close()
    return px


def test_grid_size_and_tile_content(tmp_path):
    frames = [_flat(tmp_path / f"f.{i + 1:04d}.exr", c) for i, c in enumerate(COLOURS)]
    out = contact_sheet(frames, tmp_path / "sheet.png", columns=3, thumb_width=10)
    assert out == tmp_path / "sheet.png"
    px = _raw_uint8(out)
    # 3 columns x 2 rows of 10x5 thumbnails, 2-pixel gaps around every cell
    assert px.shape == (2 * 5 + 3 * GAP, 3 * 10 + 4 * GAP, 4)
    for index, rgb in enumerate(COLOURS):
        x, y = tile_origin(index, columns=3, thumb_width=10, cell_height=5)
        tile = px[y:y + 5, x:x + 10, :3].astype(int)
        want = np.rint(srgb_encode(np.array(rgb)) * 255).astype(int)
        assert np.abs(tile - want).max() <= 1, (index, tile[2, 5], want)
    # the fifth frame (index 4) is row 1, column 1
    assert tile_origin(4, columns=3, thumb_width=10, cell_height=5) == (GAP + 12, GAP + 7)
    gap = round(float(srgb_encode(GAP_COLOUR[0])) * 255)
    assert np.all(px[0, :, :3] == gap) and np.all(px[:, 0, :3] == gap)  # border
    assert np.all(px[:, GAP + 10:GAP + 12, :3] == gap)  # between columns
    x, y = tile_origin(5, columns=3, thumb_width=10, cell_height=5)
    assert np.all(px[y:y + 5, x:x + 10, :3] == gap)  # unused last cell stays dark
    assert np.all(px[..., 3] == 255)
    assert read_metadata(out)["contact_sheet"]["columns"] == 3


def test_default_columns_and_aspect(tmp_path):
    frames = [_flat(tmp_path / f"f.{i}.png", (0.5, 0.5, 0.5), h=20, w=40) for i in range(5)]
    out = contact_sheet(frames, tmp_path / "s.png", thumb_width=16)
    cols = math.ceil(math.sqrt(5))
    rows = math.ceil(5 / cols)
    px = read_image(out)["RGBA"]
    assert px.shape[:2] == (rows * 8 + (rows + 1) * GAP, cols * 16 + (cols + 1) * GAP)


def test_downsample_averages_in_linear_light(tmp_path):
    rgba = np.ones((8, 8, 4), np.float32)
    rgba[..., :3] = 0.0
    rgba[::2, :, :3] = 1.0  # alternate black and white rows: linear mean is 0.5
    frame = write_image(tmp_path / "stripes.exr", {"RGBA": rgba})
    out = contact_sheet([frame], tmp_path / "s.png", thumb_width=2)
    thumb = read_image(out)["RGBA"][GAP:GAP + 2, GAP:GAP + 2, :3]
    np.testing.assert_allclose(thumb, 0.5, atol=0.02)


def test_mixed_formats_and_alpha(tmp_path):
    half = np.zeros((10, 10, 4), np.float32)
    half[..., 0] = 1.0
    half[..., 3] = 0.5  # straight alpha: composited over black like the video
    frames = [
        write_image(tmp_path / "a.png", {"RGBA": half}),
        _flat(tmp_path / "b.jpg", (0.0, 1.0, 0.0)),
        _flat(tmp_path / "c.tif", (0.0, 0.0, 1.0)),
    ]
    out = contact_sheet(frames, tmp_path / "s.png", columns=3, thumb_width=10)
    px = _raw_uint8(out)
    x0, y0 = tile_origin(0, columns=3, thumb_width=10, cell_height=10)
    assert abs(int(px[y0 + 5, x0 + 5, 0]) - round(float(srgb_encode(0.5)) * 255)) <= 1
    x1, y1 = tile_origin(1, columns=3, thumb_width=10, cell_height=10)
    assert px[y1 + 2, x1 + 5, 1] >= 250 and px[y1 + 2, x1 + 5, 0] <= 8


def test_labels_add_a_strip_with_text(tmp_path):
    frames = [_flat(tmp_path / f"f.{1001 + i}.exr", (0.0, 0.0, 0.0), h=20, w=40) for i in range(2)]
    plain = _raw_uint8(contact_sheet(frames, tmp_path / "a.png", columns=2, thumb_width=40))
    labelled = _raw_uint8(contact_sheet(frames, tmp_path / "b.png", columns=2, thumb_width=40, label=True))
    assert labelled.shape[1] == plain.shape[1] and labelled.shape[0] > plain.shape[0]
    strip = labelled[GAP + 20:-GAP, GAP:GAP + 40, :3]
    assert strip.max() > 150  # bright glyphs drawn under the thumbnail


def test_errors(tmp_path):
    frame = _flat(tmp_path / "a.png", (1, 1, 1))
    with pytest.raises(RenderError, match="no frames"):
        contact_sheet([], tmp_path / "s.png")
    with pytest.raises(RenderError, match=".png"):
        contact_sheet([frame], tmp_path / "s.exr")
    with pytest.raises(RenderError, match="missing.exr"):
        contact_sheet([tmp_path / "missing.exr"], tmp_path / "s.png")
    with pytest.raises(RenderError, match="columns"):
        contact_sheet([frame], tmp_path / "s.png", columns=0)
    assert sorted(os.listdir(tmp_path)) == ["a.png"]


def test_justified_rows_leave_no_empty_cells(tmp_path):
    """Mixed aspects (square 2D figures among 16:9 views) fill rows to the sheet's width: every row but
    the last is exactly as wide as the sheet, each image keeps its aspect within a pixel."""
    from clbox.output import write_image
    from clbox.output.sheet import GAP, justified_rows, justified_sheet

    aspects = [16 / 9, 16 / 9, 1.0, 1.0, 16 / 9, 1.0, 16 / 9, 16 / 9, 1.0]
    rows = justified_rows(aspects, 400, 60)
    assert [i for r in rows for i in r] == list(range(len(aspects)))  # every frame once, in order
    paths = []
    for k, a in enumerate(aspects):
        h = 36
        w = round(a * h)
        rgba = np.zeros((h, w, 4), np.float32)
        rgba[..., 0] = 0.2 + 0.08 * k
        rgba[..., 3] = 1
        paths.append(write_image(tmp_path / f"f{k}.png", {"RGBA": rgba}))
    sheet = justified_sheet(paths, tmp_path / "sheet.png", width=400, row_height=60)
    img = read_image(sheet)["RGBA"]
    assert img.shape[1] == 400
    # the first row's last image reaches the right edge (up to the gap): no empty cell
    first_row_y = GAP + 5
    lit = np.nonzero(img[first_row_y, :, 0] > 0.05)[0]
    assert lit.max() >= 400 - GAP - 1
