"""Denoising (render.denoise, Open Image Denoise through pyoidn): it brings a noisy depth-of-field
frame closer to a many-sample reference, keeps the raw beauty, and tiled renders equal whole ones."""
from __future__ import annotations

import builtins
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine import Renderer
from clbox.engine.view import scene_look
from clbox.errors import RenderError, SceneError
from clbox.output import read_image
from clbox.output.colour import srgb_encode
from clbox.output.view import reference_look
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
FIG3D = ROOT / "animations" / "paper" / "fig3d.toml"


@pytest.fixture(scope="module")
def dof():
    """Fig. 3d, 96x54, a wide lens focused near the middle of the view: noisy at 2x2 samples."""
    return load_scene(FIG3D).replace(**{"render.width": 96, "render.height": 54, "camera.aperture": 0.06,
                                        "camera.focus_distance": 2.0})


def _display(frame) -> np.ndarray:
    return srgb_encode(frame.passes["RGBA"][..., :3]).astype(np.float64)


def test_denoising_brings_a_noisy_frame_closer_to_the_reference(renderer: Renderer, dof):
    ref = _display(renderer.render(dof.replace(**{"render.aa": 8}), passes=("RGBA",)))
    noisy = renderer.render(dof.replace(**{"render.aa": 2}))
    clean = renderer.render(dof.replace(**{"render.aa": 2, "render.denoise": True}))
    e_noisy = np.sqrt(np.mean((_display(noisy) - ref) ** 2))
    e_clean = np.sqrt(np.mean((_display(clean) - ref) ** 2))
    assert e_clean < 0.75 * e_noisy  # measured 22.5 against 12.9 dB PSNR on 160x90 (docs/pipeline.md)
    # the raw beauty is kept; the denoised one stays premultiplied with the same coverage
    assert np.array_equal(clean.passes["noisy"], noisy.passes["beauty"])
    b = clean.passes["beauty"]
    assert np.array_equal(b[..., 3], noisy.passes["beauty"][..., 3]) and np.all(b[..., :3][b[..., 3] == 0] == 0)
    # the picture is the look of the denoised light plus the background
    look = reference_look(b[..., :3] + clean.passes["background"], scene_look(dof))
    assert np.abs(look - _display(clean)).max() < 1e-5


def test_a_window_of_rows_on_the_alignment_with_the_apron_denoises_to_the_whole_images_bits():
    """What a streamed poster's denoising stands on: OIDN at the fixed exposure, given rows that start on
    its tile alignment and reach its overlap past the rows wanted (or the image's edge), gives those rows
    the whole image's bits; a window that starts off the alignment does not."""
    from clbox.engine import denoise

    align, apron = denoise.tiling()
    assert align >= 1 and apron >= 0 and apron % align == 0
    rng = np.random.default_rng(2)
    h, w = 6 * align + apron * 3, 40
    colour, albedo = rng.random((h, w, 3)) * 2, rng.random((h, w, 3))
    normal = rng.random((h, w, 3)) * 2 - 1
    whole = denoise.denoise_rgb(colour, albedo, normal)
    for b0, b1 in ((0, 2 * align), (4 * align, 5 * align), (5 * align, h)):
        lo, hi = max(0, b0 - apron), min(h, b1 + apron)
        part = denoise.denoise_rgb(colour[lo:hi], albedo[lo:hi], normal[lo:hi])
        assert np.array_equal(part[b0 - lo:b1 - lo], whole[b0:b1]), (b0, b1)
    assert align > 1  # OIDN's CPU device tiles on 16 rows: the negative case below needs an alignment
    b0 = apron + 2 * align  # a block with its whole apron above it, and a window off the alignment
    off = b0 - apron - align // 2
    part = denoise.denoise_rgb(colour[off:], albedo[off:], normal[off:])
    assert not np.array_equal(part[b0 - off:b0 + align - off], whole[b0:b0 + align])


def test_tiles_denoise_the_stitched_frame(tmp_path, dof):
    """A denoiser sees the whole image: a tiled render denoises once stitched, equal to a whole render."""
    paths = {}
    for name, extra in (("whole", []), ("tiled", ["--tiles", "2x2"])):
        paths[name] = tmp_path / f"{name}.exr"
        r = CliRunner().invoke(cli, ["render", str(FIG3D), "-o", str(paths[name]), "--size", "96x54", "--aa", "2",
                                     "--denoise", "--set", "camera.aperture=0.06",
                                     "--set", "camera.focus_distance=2.0", "-q", *extra])
        assert r.exit_code == 0, r.output
    whole, tiled = read_image(paths["whole"]), read_image(paths["tiled"])
    assert "noisy" in whole and set(whole) == set(tiled)
    for name in whole:
        assert np.array_equal(whole[name], tiled[name]), name


def test_png_frames_of_an_animation_are_denoised(tmp_path):
    anim = tmp_path / "a.toml"
    anim.write_text(f'''name = "a"
scene = "{FIG3D.as_posix()}"
fps = 24
frames = 2
[set]
"render.width" = 48
"render.height" = 27
[[track]]
key = "fractal.scale"
keys = [[0, 1.9], [1, 1.95]]
''')
    out = tmp_path / "seq"
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.%04d.png"), "--frames", "0",
                                 "--denoise", "-q", "--no-video"])
    assert r.exit_code == 0, r.output
    from clbox.output import read_metadata

    assert read_metadata(out / "f.0000.png")["scene"]["render"]["denoise"] is True


def test_without_pyoidn_the_message_says_what_to_install(renderer, dof, monkeypatch):
    real = builtins.__import__

    def no_oidn(name, *a, **kw):
        if name == "pyoidn":
            raise ImportError("no pyoidn")
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_oidn)
    with pytest.raises(RenderError, match=r"clbox\[denoise\]"):
        renderer.render(dof.replace(**{"render.denoise": True}), passes=("RGBA",))


def test_a_2d_scene_refuses_denoise(tmp_path):
    path = tmp_path / "flat.toml"
    path.write_text("[fractal]\ndim = 2\n\n[render]\ndenoise = true\n")
    r = CliRunner().invoke(cli, ["render", str(path), "-o", str(tmp_path / "f.png"), "-q"])
    assert r.exit_code != 0 and f"{path}:5:1:" in r.output and "3D and 4D" in r.output
    with pytest.raises(SceneError):
        load_scene(path)
