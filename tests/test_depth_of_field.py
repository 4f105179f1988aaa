"""Depth of field: a thin lens (camera.aperture, camera.focus_distance). Aperture 0 is the pinhole's
bits; the packet and scalar kernels, tiles and regions give the same bits with a lens; the plane at
the focus distance stays sharp while planes far from it blur; bad values are located errors."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine import Renderer
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "animations" / "paper"


def _scene(name: str, **changes):
    return load_scene(PAPER / f"{name}.toml").replace(**{"render.width": 48, "render.height": 27, **changes})


def _same(a: dict, b: dict) -> bool:
    return set(a) == set(b) and all(np.array_equal(a[p], b[p], equal_nan=True) for p in a)


def test_aperture_zero_is_the_pinhole(renderer):
    s = _scene("fig3d", **{"render.aa": 2})
    lensless = s.replace(**{"camera.aperture": 0.0, "camera.focus_distance": 3.0})
    assert _same(renderer.render(s).passes, renderer.render(lensless).passes)


@pytest.mark.parametrize("name", ["fig3c", "fig5a"])
def test_a_lens_gives_the_same_bits_in_every_kernel_and_tile(name):
    s = _scene(name, **{"render.aa": 2, "camera.aperture": 0.05})
    whole = Renderer(kernel="packet").render(s).passes
    assert _same(whole, Renderer(kernel="scalar").render(s).passes)
    assert _same(whole, Renderer(kernel="packet", lanes=8).render(s).passes)
    assert _same(whole, Renderer(kernel="packet", tile_size=(13, 7)).render(s).passes)
    part = Renderer().render(s, region=(9, 5, 20, 11)).passes
    assert _same(part, {p: v[5:16, 9:29] for p, v in whole.items()})


def test_refill_over_several_chunks_and_time_strata_gives_the_same_bits():
    """With a lens the packet kernels march a pixel's samples CLBOX_REFILL (16) at a time, each lane at its
    own pace: 25 samples are two chunks, and with motion blur each time stratum is a chunk of its own."""
    s = _scene("fig3c", **{"render.aa": 5, "camera.aperture": 0.03})
    whole = Renderer(kernel="packet").render(s).passes
    assert _same(whole, Renderer(kernel="scalar").render(s).passes)
    assert _same(whole, Renderer(kernel="packet", lanes=32).render(s).passes)
    moving = s.replace(**{"render.aa": 3})
    eye, target = np.asarray(moving.camera.eye), np.asarray(moving.camera.target)
    times = [moving.replace(**{"camera.eye": tuple(eye + [0.002 * k, 0, 0]),
                               "camera.target": tuple(target + [0.002 * k, 0, 0])}) for k in range(3)]
    blurred = Renderer(kernel="packet").render(moving, times=times).passes
    assert _same(blurred, Renderer(kernel="scalar").render(moving, times=times).passes)
    assert not _same(blurred, Renderer(kernel="packet").render(moving).passes)


def test_lens_rays_refill_their_packet():
    """Counting builds: with a lens, a packet's DE calls have more live lanes than a pinhole's (the lanes
    whose rays end move on to their pixel's next sample; before refill a lens had fewer), and the lanes'
    own work is the same at any packet width."""
    counts = {}
    for lanes in (8, 16):
        r = Renderer(kernel="packet", lanes=lanes, count=True)
        for aperture in (0.0, 0.05):
            frame = r.render(_scene("fig3c", **{"render.aa": 3, "camera.aperture": aperture}), passes=("RGBA",))
            c = frame.meta["counts"]
            counts[lanes, aperture] = (c["de_evaluations"] / (c["de_calls"] * lanes), c["fold_iterations"])
    for lanes in (8, 16):
        assert counts[lanes, 0.05][0] > counts[lanes, 0.0][0] + 0.1
    assert counts[8, 0.05][1] == counts[16, 0.05][1]


@pytest.mark.parametrize("name", ["fig1a", "fig3c"])
def test_the_focus_plane_stays_sharp_and_other_planes_blur(renderer, name):
    """Pixels whose surface lies at the focus distance look like the pinhole render; the same pixels
    with the focus 4x farther or nearer differ from it clearly more."""
    s = _scene(name, **{"render.width": 96, "render.height": 54, "render.aa": 3})
    pin = renderer.render(s).passes
    z = pin["Z"]
    hit = np.isfinite(z)
    focus = float(np.median(z[hit]))
    near = hit & (np.abs(z - focus) / focus < 0.05)
    assert near.sum() > 30

    def error(focus_distance: float) -> float:
        lens = s.replace(**{"camera.aperture": 0.03 * focus, "camera.focus_distance": focus_distance})
        d = renderer.render(lens).passes["RGBA"][..., :3] - pin["RGBA"][..., :3]
        return float(np.abs(d).mean(-1)[near].mean())

    at = error(focus)
    assert at < 0.75 * error(4 * focus) and at < 0.75 * error(0.25 * focus)


def test_a_bad_lens_is_a_located_error(tmp_path):
    r = CliRunner().invoke(cli, ["render", str(PAPER / "fig3d.toml"), "--set", "camera.aperture=-0.5",
                                 "-o", str(tmp_path / "x.png")])
    assert r.exit_code == 1 and "camera.aperture must be >= 0.0, got -0.5" in r.output
    assert not (tmp_path / "x.png").exists()


def test_a_polygonal_lens_gives_the_same_bits_everywhere_and_another_picture():
    s = _scene("fig3c", **{"render.aa": 2, "camera.aperture": 0.05})
    hexagon = s.replace(**{"camera.aperture_blades": 6, "camera.aperture_rotation": 15.0})
    a = Renderer(kernel="packet").render(hexagon).passes
    assert _same(a, Renderer(kernel="scalar").render(hexagon).passes)
    assert _same(a, Renderer(kernel="packet", tile_size=(13, 7)).render(hexagon).passes)
    disc = Renderer().render(s).passes
    turned = Renderer().render(hexagon.replace(**{"camera.aperture_rotation": 45.0})).passes
    assert not np.array_equal(a["RGBA"], disc["RGBA"]) and not np.array_equal(a["RGBA"], turned["RGBA"])


def test_focus_point_focuses_at_its_depth(renderer):
    """camera.focus_point: the lens focuses at the point's depth along the view axis, the same as
    focus_distance at that depth (perspective); fisheye and equirect at its distance from the eye."""
    from clbox.engine.program import DERIVED_SLOTS, camera_frame

    s = _scene("fig3d", **{"render.aa": 2, "camera.aperture": 0.02})
    eye, fwd, right, up = camera_frame(s.camera)
    point = eye + 0.3 * fwd + 0.1 * right - 0.05 * up  # off the axis: only its depth counts
    by_point = s.replace(**{"camera.focus_point": tuple(point)})
    by_distance = s.replace(**{"camera.focus_distance": 0.3})
    a, b = renderer.render(by_point).passes, renderer.render(by_distance).passes
    assert max(float(np.abs(a[p] - b[p]).max()) for p in ("RGBA", "beauty")) < 1e-5
    focus = DERIVED_SLOTS["FOCUS"][1]  # what the kernel's FOCUS slot gets
    assert focus(by_point) == pytest.approx(0.3, rel=1e-12)
    fish = by_point.replace(**{"camera.projection": "fisheye"})
    assert focus(fish) == pytest.approx(float(np.linalg.norm(point - eye)), rel=1e-12)
    assert renderer.render(fish, passes=("RGBA",)).passes["RGBA"].std() > 0


@pytest.mark.parametrize("text, where, message", [
    ("[camera]\naperture = 0.02\nfocus_distance = 2.0\nfocus_point = [1.0, 2.0, 3.0]\n", "5:1",
     "set one of them"),
    ("[camera]\nfocus_point = [2.828954, 2.325113, -30.0]\n", "3:1", "behind the camera"),
    ("[camera]\nfocus_point = [1.0, 2.0]\n", "3:", "3 numbers"),
])
def test_bad_focus_points_are_located(tmp_scene, text, where, message):
    path = tmp_scene(text)
    r = CliRunner().invoke(cli, ["render", str(path), "-o", str(path.with_suffix(".png")), "-q"])
    assert r.exit_code != 0 and f"{path}:{where}" in r.output and message in r.output, r.output
    assert not path.with_suffix(".png").exists()
