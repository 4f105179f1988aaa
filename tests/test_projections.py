"""Dome and 360 projections (camera.projection): the same bits in every kernel and tile; a fisheye's
centre looks along the view axis as the perspective camera does, its corners beyond the circle are
black and empty; an equirect frame must be 2:1, said before anything is written."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine import Renderer
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]


def _scene(name="fig3d", **changes):
    return load_scene(ROOT / "animations" / "paper" / f"{name}.toml").replace(**changes)


def _same(a: dict, b: dict) -> bool:
    return set(a) == set(b) and all(np.array_equal(a[p], b[p], equal_nan=True) for p in a)


@pytest.mark.parametrize("name", ["fig3d", "fig5a"])
@pytest.mark.parametrize("projection, size", [("fisheye", (31, 31)), ("equirect", (48, 24))])
def test_every_kernel_and_tile_gives_the_same_bits(name, projection, size):
    s = _scene(name, **{"camera.projection": projection, "render.width": size[0], "render.height": size[1],
                        "render.aa": 2})
    whole = Renderer(kernel="packet").render(s).passes
    assert _same(whole, Renderer(kernel="scalar").render(s).passes)
    assert _same(whole, Renderer(kernel="packet", tile_size=(10, 9)).render(s).passes)


def test_the_fisheye_centre_is_the_view_axis_and_its_corners_are_empty(renderer):
    size = {"render.width": 33, "render.height": 33}
    persp = renderer.render(_scene(**size)).passes
    fish = renderer.render(_scene(**size, **{"camera.projection": "fisheye"})).passes
    assert fish["Z"][16, 16] == pytest.approx(persp["Z"][16, 16], rel=1e-4)
    for y, x in ((0, 0), (0, 32), (32, 0), (32, 32)):
        assert np.isinf(fish["Z"][y, x]) and (fish["RGBA"][y, x, :3] == 0).all()


def test_a_wider_fisheye_sees_more(renderer):
    """At 90 degrees the fisheye's circle spans about the perspective camera's 43.6-degree view;
    the rim of a 360-degree one looks backwards."""
    size = {"render.width": 33, "render.height": 33}
    narrow = renderer.render(_scene(**size, **{"camera.projection": "fisheye", "camera.fisheye_angle": 30.0}))
    wide = renderer.render(_scene(**size, **{"camera.projection": "fisheye", "camera.fisheye_angle": 360.0}))
    assert narrow.passes["Z"][16, 16] == wide.passes["Z"][16, 16]  # the centre does not move
    assert not np.array_equal(narrow.passes["Z"], wide.passes["Z"])


def test_equirect_must_be_two_to_one(tmp_path):
    out = tmp_path / "pano.png"
    r = CliRunner().invoke(cli, ["render", str(ROOT / "animations" / "stills" / "fig3d_360.toml"),
                                 "--size", "64x64", "-o", str(out)])
    assert r.exit_code == 1 and "render.width must be 2 x render.height, got 64x64 (e.g. 128x64)" in r.output
    assert not out.exists()


@pytest.mark.parametrize("still", ["fig3d_dome", "fig3d_360"])
def test_the_shipped_stills_render(tmp_path, still):
    size = "32x32" if still.endswith("dome") else "64x32"
    r = CliRunner().invoke(cli, ["render", str(ROOT / "animations" / "stills" / f"{still}.toml"), "--size", size,
                                 "-o", str(tmp_path / "x.exr"), "-q"])
    assert r.exit_code == 0, r.output
