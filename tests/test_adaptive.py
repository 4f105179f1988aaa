"""Adaptive sampling to a noise level (render.noise, min_samples, max_samples; --noise, --samples):
deterministic, the same bits in every kernel, tile and region; background pixels stop at min_samples
while edges take more; a samples pass in EXR; bad values are located errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine import Renderer
from clbox.output import read_image
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "animations" / "paper"


def _scene(name, **changes):
    return load_scene(PAPER / f"{name}.toml").replace(
        **{"render.width": 40, "render.height": 24, "render.noise": 0.02, "render.max_samples": 16, **changes})


def _same(a, b):
    return set(a) == set(b) and all(np.array_equal(a[p], b[p], equal_nan=True) for p in a)


@pytest.mark.parametrize("name, changes", [("fig3c", {}), ("fig5a", {}), ("fig3d", {"camera.aperture": 0.003}),
                                           ("fig3c", {"camera.aperture": 0.02, "camera.projection": "fisheye"})])
def test_the_same_bits_in_every_kernel_tile_and_region(name, changes):
    s = _scene(name, **changes)
    whole = Renderer(kernel="packet").render(s).passes
    assert "samples" in whole
    assert _same(whole, Renderer(kernel="scalar").render(s).passes)
    assert _same(whole, Renderer(kernel="packet", tile_size=(11, 7)).render(s).passes)
    part = Renderer().render(s, region=(5, 3, 21, 15)).passes
    assert _same(part, {p: v[3:18, 5:26] for p, v in whole.items()})


def test_background_takes_min_samples_and_edges_take_more(renderer):
    s = _scene("fig1a", **{"render.width": 64, "render.height": 36, "render.max_samples": 32})
    f = renderer.render(s).passes
    samples, z = f["samples"], f["Z"]
    background = np.isinf(z)
    assert background.mean() > 0.3
    # open sky (no hit within a pixel's 3x3 neighbourhood) is not noisy; a pixel beside the set takes
    # its neighbours' spread into account, so it may go on
    p = np.pad(background, 1, mode="edge")
    open_sky = np.all([p[dy:dy + 36, dx:dx + 64] for dy in range(3) for dx in range(3)], axis=0)
    assert open_sky.mean() > 0.2
    assert (samples[open_sky] == 4).mean() > 0.95
    assert samples.max() == 32 and (samples[~background] > 4).mean() > 0.3


def test_a_lower_noise_level_takes_more_samples_and_gets_closer(renderer):
    ref = renderer.render(_scene("fig3c", **{"render.noise": 0.0, "render.aa": 8})).passes["RGBA"]
    out = {}
    for noise in (0.05, 0.01):
        f = renderer.render(_scene("fig3c", **{"render.noise": noise, "render.max_samples": 64})).passes
        out[noise] = (f["samples"].mean(), float(np.sqrt(np.mean((f["RGBA"] - ref) ** 2))))
    assert out[0.01][0] > out[0.05][0] and out[0.01][1] < out[0.05][1]


def test_cli_noise_and_samples_write_a_samples_pass(tmp_path):
    out = tmp_path / "a.exr"
    r = CliRunner().invoke(cli, ["render", str(PAPER / "fig1a.toml"), "--size", "32x18", "--noise", "0.01",
                                 "--samples", "8", "-o", str(out), "-q"])
    assert r.exit_code == 0, r.output
    samples = read_image(out)["samples"]
    assert samples.min() == 4 and samples.max() == 8


@pytest.mark.parametrize("sets, message", [
    (["render.noise=0.01", "render.min_samples=9", "render.max_samples=8"],
     "render.min_samples (9) must not exceed render.max_samples (8)"),
    (["render.noise=-1"], "render.noise must be >= 0.0, got -1"),
])
def test_bad_sampling_values_are_located_errors(tmp_path, sets, message):
    args = ["render", str(PAPER / "fig3c.toml"), "-o", str(tmp_path / "x.png")]
    for s in sets:
        args += ["--set", s]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 1 and message in r.output, r.output
    assert not (tmp_path / "x.png").exists()


def test_noise_is_for_3d_and_4d(tmp_path):
    r = CliRunner().invoke(cli, ["render", str(PAPER / "fig3a.toml"), "--noise", "0.01", "-o", str(tmp_path / "x.png")])
    assert r.exit_code == 1 and "render.noise (adaptive sampling) is for 3D and 4D scenes" in r.output


def test_a_subset_of_passes_is_that_part_of_the_whole_render(renderer):
    """Asking for N alone still takes each pixel's nearest hit over every round (chosen by depth)."""
    s = _scene("fig3c")
    whole = renderer.render(s).passes
    part = renderer.render(s, passes=("RGBA", "N")).passes
    assert sorted(part) == ["N", "RGBA"] and _same(part, {p: whole[p] for p in part})


def test_one_first_sample_uses_its_neighbourhood(renderer):
    """min_samples = 1: a pixel's first sample has no spread of its own, so its 3x3 neighbourhood's
    serves: open sky stops at one sample, the set's pixels go on; tiles still equal the whole frame."""
    s = _scene("fig1a", **{"render.width": 64, "render.height": 36, "render.min_samples": 1,
                           "render.max_samples": 16})
    f = renderer.render(s).passes
    samples, background = f["samples"], np.isinf(f["Z"])
    p = np.pad(background, 1, mode="edge")
    open_sky = np.all([p[dy:dy + 36, dx:dx + 64] for dy in range(3) for dx in range(3)], axis=0)
    assert open_sky.mean() > 0.2 and (samples[open_sky] == 1).mean() > 0.9  # 2 pixels from the set may go on
    assert (samples[~background] > 1).mean() > 0.5
    assert _same(f, Renderer(tile_size=(13, 9)).render(s).passes)
