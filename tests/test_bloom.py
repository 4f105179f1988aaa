"""Bloom (shading.bloom, bloom_radius, bloom_threshold): light above the threshold spread by a Gaussian
of bloom_radius x the image height into the picture, the beauty left raw; tiled renders and packed
stereo frames equal whole and single-eye ones (no seams), and bad keys are located errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine import Renderer
from clbox.engine.bloom import bloom_light, bright_part, gaussian_blur
from clbox.engine.view import scene_look
from clbox.errors import SceneError
from clbox.output import read_image, read_metadata
from clbox.output.colour import srgb_encode
from clbox.output.view import reference_look
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
FIG3C = ROOT / "animations" / "paper" / "fig3c.toml"
BLOOM = {"shading.bloom": 0.8, "shading.bloom_threshold": 0.5, "shading.bloom_radius": 0.05}


@pytest.fixture(scope="module")
def small():
    return load_scene(FIG3C).replace(**{"render.width": 64, "render.height": 36})


def test_the_blur_is_a_normalised_gaussian_of_the_stated_width():
    """One bright pixel in a large dark image: its light is kept (sum 1) and spread with standard
    deviation sigma along each axis; the edges reflect instead of losing light."""
    image = np.zeros((201, 161, 3))
    image[100, 80] = 1.0
    out = gaussian_blur(image, 6.0)
    assert abs(out.sum() / 3 - 1.0) < 1e-9
    ys, xs = np.mgrid[:201, :161]
    w = out[..., 0]
    taps = np.arange(-18, 19)  # the same Gaussian truncated at 3 sigma, written out independently
    g = np.exp(-taps ** 2 / 72.0)
    expected = np.sqrt((g * taps ** 2).sum() / g.sum())  # 5.936: the truncation takes 1.1% off sigma
    for coords, centre in ((ys, 100), (xs, 80)):
        var = float((w * (coords - centre) ** 2).sum())
        assert abs(np.sqrt(var) - expected) < 1e-6 and abs(expected - 6.0) < 0.07
    corner = np.zeros((20, 20, 3))
    corner[0, 0] = 1.0
    assert abs(gaussian_blur(corner, 3.0).sum() / 3 - 1.0) < 1e-9  # reflected back in, not lost


def test_the_column_pass_in_blocks_is_the_same_blur(monkeypatch):
    """The columns blurred block by block (each from its rows and the reach either side, reflected at the
    edges as numpy's symmetric padding does) give the one-block blur to rounding; a frame of up to 2048
    rows is one block, and a block's column groups are its bits."""
    from clbox.engine import bloom

    for lo, hi, n in ((-30, 40, 25), (-3, 13, 10), (0, 9, 9), (-70, 80, 7)):
        padded = np.pad(np.arange(n), (max(0, -lo), max(0, hi - n)), mode="symmetric")
        assert np.array_equal(bloom.reflected_rows(lo, hi, n), padded[lo + max(0, -lo):hi + max(0, -lo)])
    assert bloom.column_blocks(2048, 100, 64) == [(0, 2048)] and bloom.column_blocks(2400, 600, 64) == [(0, 2400)]
    assert bloom.column_blocks(2100, 100, 64) == [(0, 1024), (1024, 2048), (2048, 2100)]
    assert bloom.column_blocks(12000, 288, 20000)[0] == (0, 576)  # a wide poster: 2 reaches, not 1024 rows
    assert bloom.column_blocks(12000, 100, 20000)[0] == (0, 279)  # 128 MiB of float64 RGB rows
    image = np.random.default_rng(5).random((150, 37, 3))
    one = gaussian_blur(image, 4.0)
    monkeypatch.setattr(bloom, "COLUMN_WHOLE", 8)
    monkeypatch.setattr(bloom, "COLUMN_BLOCK", 8)
    assert len(bloom.column_blocks(150, 12, 37)) == 7
    blocks = gaussian_blur(image, 4.0)
    assert np.abs(blocks - one).max() < 1e-14 and not np.array_equal(blocks, one)
    rows = bloom.blur_rows(image, 4.0)
    index = bloom.reflected_rows(24 - 12, 48 + 12, 150)
    block = bloom.blur_column_block(rows[index], 4.0)
    assert np.array_equal(block, blocks[24:48])
    assert np.array_equal(bloom.blur_column_block(rows[index][:, 5:12], 4.0), block[:, 5:12])  # a column group
    assert np.array_equal(bloom.blur_rows(image[30:41], 4.0), rows[30:41])  # a strip of rows


def test_only_light_above_the_threshold_blooms_with_its_hue():
    light = np.array([[[0.2, 0.4, 0.3], [2.0, 1.0, 0.5], [0.5, 0.5, 0.5]]])
    b = bright_part(light, 0.5)
    assert np.all(b[0, 0] == 0) and np.all(b[0, 2] == 0)  # at or below the threshold: nothing
    np.testing.assert_allclose(b[0, 1], light[0, 1] * (2.0 - 0.5) / 2.0)  # the hue kept, a smooth start


def test_bloom_brightens_around_bright_light_and_leaves_the_beauty_raw(renderer: Renderer, small):
    plain = renderer.render(small)
    bloomed = renderer.render(small.replace(**BLOOM))
    assert np.array_equal(plain.passes["beauty"], bloomed.passes["beauty"])  # the compositor's light
    light = plain.passes["beauty"][..., :3] + plain.passes["background"]
    glow = bloom_light(light, small.replace(**BLOOM))
    assert glow.min() >= 0 and glow.max() > 0.05
    # the picture is the look of the light plus its bloom
    look = reference_look(light + glow, scene_look(small))
    got = srgb_encode(bloomed.passes["RGBA"][..., :3]).astype(np.float64)
    assert np.abs(look - got).max() < 1e-5
    assert got.mean() > srgb_encode(plain.passes["RGBA"][..., :3]).mean() + 0.005
    # a threshold above every pixel's light blooms nothing: the picture is the plain one's look
    none = renderer.render(small.replace(**{**BLOOM, "shading.bloom_threshold": float(light.max()) + 1}))
    assert np.abs(srgb_encode(none.passes["RGBA"][..., :3]) - srgb_encode(plain.passes["RGBA"][..., :3])).max() < 2e-3


def test_the_radius_is_a_fraction_of_the_image_height(small):
    """The same light at twice the size blooms twice as wide in pixels (a preview looks like the final)."""
    light = np.zeros((36, 64, 3), np.float32)
    light[18, 32] = 10.0
    big = np.kron(light, np.ones((2, 2, 1), np.float32)) / 4  # the same light on 4x the pixels
    s = small.replace(**BLOOM)
    a, b = bloom_light(light, s), bloom_light(big, s.replace(**{"render.width": 128, "render.height": 72}))

    def width(img):
        w = img[..., 0].sum(axis=1)
        y = np.arange(len(w))
        m = (w * y).sum() / w.sum()
        return np.sqrt((w * (y - m) ** 2).sum() / w.sum())

    assert abs(width(b) / width(a) - 2.0) < 0.05


def test_tiles_bloom_the_stitched_frame(tmp_path):
    """A blur sees the whole image: a tiled render blooms once stitched, the same bits as a whole one."""
    paths = {}
    sets = [x for k, v in BLOOM.items() for x in ("--set", f"{k}={v}")]
    for name, extra in (("whole", []), ("tiled", ["--tiles", "3x2"])):
        paths[name] = tmp_path / f"{name}.exr"
        r = CliRunner().invoke(cli, ["render", str(FIG3C), "-o", str(paths[name]), "--size", "64x36", "-q",
                                     *sets, *extra])
        assert r.exit_code == 0, r.output
    whole, tiled = read_image(paths["whole"]), read_image(paths["tiled"])
    assert set(whole) == set(tiled)
    for name in whole:
        assert np.array_equal(whole[name], tiled[name]), name


def test_a_packed_stereo_frame_blooms_eye_by_eye(renderer: Renderer, small):
    s = small.replace(**{**BLOOM, "render.width": 48, "render.height": 36, "camera.stereo": "over-under",
                         "camera.eye_separation": 0.05})
    frame = renderer.render(s)
    for name, rows in (("left", slice(0, 18)), ("right", slice(18, 36))):
        eye = renderer.render(s.replace(**{"camera.stereo": name, "render.height": 18}))
        assert np.array_equal(frame.passes["RGBA"][rows], eye.passes["RGBA"]), name


@pytest.mark.parametrize("key,value,words", [("bloom", "-0.5", "shading.bloom"),
                                             ("bloom_radius", "0", "shading.bloom_radius"),
                                             ("bloom_threshold", "-1", "shading.bloom_threshold")])
def test_bad_bloom_keys_are_located_errors(tmp_path, key, value, words):
    path = tmp_path / "scene.toml"
    path.write_text(f'[fractal]\ndim = 3\n\n[shading]\n{key} = {value}\n')
    out = tmp_path / "never.png"
    r = CliRunner().invoke(cli, ["render", str(path), "-o", str(out), "-q"])
    assert r.exit_code != 0 and f"{path}:5:" in r.output and words in r.output, r.output
    assert not out.exists()


def test_a_2d_scene_refuses_bloom(tmp_path):
    path = tmp_path / "flat.toml"
    path.write_text("[fractal]\ndim = 2\n\n[shading]\nbloom = 0.5\n")
    r = CliRunner().invoke(cli, ["render", str(path), "-o", str(tmp_path / "f.png"), "-q"])
    assert r.exit_code != 0 and f"{path}:5:1:" in r.output and "3D and 4D" in r.output, r.output
    with pytest.raises(SceneError):
        load_scene(path)


def test_set_turns_bloom_on_from_the_command_line(tmp_path):
    out = tmp_path / "b.png"
    r = CliRunner().invoke(cli, ["render", str(FIG3C), "-o", str(out), "--size", "32x18", "-q",
                                 "--set", "shading.bloom=1.5"])
    assert r.exit_code == 0, r.output
    assert read_metadata(out)["scene"]["shading"]["bloom"] == 1.5  # the frame's provenance has it


def test_bloom_follows_the_denoiser_on_the_whole_frame(tmp_path):
    """Both finishing steps: the picture is the look of the denoised light plus its bloom, tiled = whole."""
    pytest.importorskip("pyoidn")
    paths = {}
    sets = [x for k, v in BLOOM.items() for x in ("--set", f"{k}={v}")]
    for name, extra in (("whole", []), ("tiled", ["--tiles", "2x2"])):
        paths[name] = tmp_path / f"{name}.exr"
        r = CliRunner().invoke(cli, ["render", str(FIG3C), "-o", str(paths[name]), "--size", "48x27", "-q",
                                     "--aa", "2", "--denoise", *sets, *extra])
        assert r.exit_code == 0, r.output
    whole, tiled = read_image(paths["whole"]), read_image(paths["tiled"])
    assert "noisy" in whole and set(whole) == set(tiled)
    for name in whole:
        assert np.array_equal(whole[name], tiled[name]), name
    scene = load_scene(FIG3C, [f"{k}={v}" for k, v in BLOOM.items()])
    light = whole["beauty"][..., :3].astype(np.float32) + whole["background"].astype(np.float32)
    look = reference_look(light + bloom_light(light, scene.replace(**{"render.height": 27})), scene_look(scene))
    # the EXR's display layer (read back as RGBA, linear) is half floats: compare at their precision
    assert np.abs(look - srgb_encode(whole["RGBA"][..., :3])).max() < 2e-3
