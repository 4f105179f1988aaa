"""Cone marching (kernels/clbox_cone.h): the rays of one sample of each 8x4 pixel tile of
the image are marched as one cone, speculatively (32 axis points a round), until the cone is as wide as
the distance estimate; then each ray marches on by itself. Packet kernels only: the scalar kernel marches
every ray by itself (the chain, evaluated point by point for each pixel, cost it 30-50% on interior views).

What is held here:

* every packet build marches the same cones: the cone belongs to the image's tiles, not to the packet,
  so every packet shape and lane count, every render tile and region (cutting tiles), AA, depth of
  field, fisheye and equirect, 4D, Julia, motion blur and double precision give the same bits, and the
  work counters the same fold iterations; and the scalar kernel, built with CLBOX_CONE_SCALAR, marches
  them bit for bit too (so the packet's cone code is the scalar arithmetic);
* with the cone off, packet and scalar kernels stay bit-identical; with it on, the scalar kernel's
  pixels (no cones) are within the tolerance below of the packet kernel's;
* it pays: interior views take far fewer march steps (the benchmark's steps row has the numbers);
* against the march without cones (today's), interior views stay within the stated tolerance: at most
  0.1% of pixels lose their hit, new hits only where today's ray ran out of render.max_steps, >= 97% of
  the pixels both hit have |distance - today's| <= detail * distance, display RMSE <= 0.1 (Fig. 5c/5d,
  whose thin grass is chaotic under any change of the march, have their own, looser numbers: moving
  5d's eye by 1e-5 moves 28% of its depths by more than that);
* where it is not marched: exterior views (tests/test_empty_space.py), glow, |scale| <= 1, a render
  whose pixels are too large (tiny images), the adaptive kernel.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clbox.engine import Renderer, bound
from clbox.engine.bound import cone_slot
from clbox.output.colour import srgb_encode
from clbox.scene.loader import load_scene

PAPER = Path(__file__).resolve().parents[1] / "animations" / "paper"


def paper(name: str, **changes):
    return load_scene(PAPER / f"{name}.toml").replace(**changes)


def _same(a, b, what=""):
    for name in a.passes:
        x, y = a.passes[name], b.passes[name]
        assert np.array_equal(x.view(np.uint32), y.view(np.uint32)), \
            f"{what} {name}: {np.sum(x.view(np.uint32) != y.view(np.uint32))} values differ"


class _ConingScalar(Renderer):
    """The scalar kernel built with CLBOX_CONE_SCALAR: it marches the packet kernels' cones."""

    def program(self, scene):
        import dataclasses

        from clbox.engine import program as prog_mod

        ep = prog_mod.build_source(scene, config=self.config(scene.render.precision, scene))
        ep = dataclasses.replace(ep, options=ep.options + ("-DCLBOX_CONE_SCALAR",),
                                 kernel_hash=ep.kernel_hash + "+cone")
        return ep, self.runtime.build(ep.source, ep.options, save_as="render_cone_scalar")


@pytest.fixture(scope="module")
def coning_scalar():
    return _ConingScalar(kernel="scalar")


# small images whose pixels are small enough to be coned (a narrow field of view: the cone of a tile of
# large pixels is not marched), interior views
SMALL = {"render.width": 24, "render.height": 14, "camera.fov": 4.0}
IDENTITY = {
    "fig3c": paper("fig3c", **SMALL),
    "fig3d-rotating": paper("fig3d", **SMALL, **{"fractal.rotation_angle": 12.0, "fractal.scale": 2.4}),
    "fig5a-4d": paper("fig5a", **SMALL, **{"render.max_steps": 200}),
    "fig5d-4d-ratio": paper("fig5d", **{**SMALL, "render.max_steps": 200, "camera.fov": 2.0}),
    "aa3": paper("fig3c", **SMALL, **{"render.aa": 3}),
    "dof": paper("fig3c", **SMALL, **{"camera.aperture": 0.002, "render.aa": 2}),
    "fisheye": paper("fig3c", **SMALL, **{"camera.projection": "fisheye", "camera.fisheye_angle": 6.0}),
    "julia": paper("fig1c", **SMALL, **{"camera.eye": (1.0, 0.5, -2.0)}),
    # not coned (every tile too wide), the same either way
    "equirect": paper("fig3c", **{"render.width": 24, "render.height": 12, "camera.projection": "equirect"}),
    "wide": paper("fig3c", **{"render.width": 19, "render.height": 11}),
}
NOT_CONED = ("equirect", "wide")


def _steps(scene, **disable):
    counter = Renderer(kernel="packet", count=True)
    if disable:
        with bound.disabled(**disable):
            return counter.render(scene).meta["counts"]["march_steps"]
    return counter.render(scene).meta["counts"]["march_steps"]


def test_the_identity_scenes_are_coned():
    for key, s in IDENTITY.items():
        coned, plain = _steps(s), _steps(s, bound=False)
        assert (coned == plain) if key in NOT_CONED else (coned < plain), key


@pytest.mark.parametrize("key", list(IDENTITY))
def test_the_packet_cone_is_the_scalar_arithmetic(packet, coning_scalar, key):
    s = IDENTITY[key]
    assert cone_slot(s) == 1.0
    _same(coning_scalar.render(s), packet.render(s), key)


@pytest.mark.parametrize("key", list(IDENTITY))
def test_without_the_cone_packet_and_scalar_are_bit_identical(packet, scalar, key):
    s = IDENTITY[key]
    with bound.disabled(bound=False):
        _same(scalar.render(s), packet.render(s), key)


@pytest.mark.parametrize("lanes,shape", [(16, None), (8, None), (4, None), (32, (4, 8)), (32, (32, 1)),
                                         (16, (16, 1)), (8, (2, 4))])
def test_every_packet_shape_marches_the_same_cones(packet, lanes, shape):
    r = Renderer(kernel="packet", lanes=lanes, packet=shape)
    for key in ("fig3c", "fig5a-4d", "dof"):
        _same(packet.render(IDENTITY[key]), r.render(IDENTITY[key]), f"{key} {lanes} {shape}")


@pytest.mark.parametrize("coning", [False, True])
def test_tiles_and_regions_that_cut_cone_tiles(coning):
    """A cone tile is 8x4 pixels of the image: renderer tiles and farm regions that cut it still give
    the whole frame's pixels."""
    s = IDENTITY["fig3c"]
    make = (lambda **kw: _ConingScalar(kernel="scalar", **kw)) if coning else \
        (lambda **kw: Renderer(kernel="packet", **kw))
    whole = make().render(s)
    tiled = make(tile_size=(5, 3)).render(s)
    _same(whole, tiled, "tiles")
    r = make()
    for x0, y0, w, h in [(3, 2, 7, 5), (9, 1, 10, 9), (23, 13, 1, 1)]:
        part = r.render(s, region=(x0, y0, w, h))
        for name, arr in part.passes.items():
            ref = whole.passes[name][y0:y0 + h, x0:x0 + w]
            assert np.array_equal(arr.view(np.uint32), ref.view(np.uint32)), (name, (x0, y0, w, h))


def test_motion_blur_and_double_precision(packet, coning_scalar):
    s = paper("fig3c", **{**SMALL, "render.aa": 2})
    times = [s.replace(**{"camera.eye": (2.828954 + 0.05 * k, 2.325113, -3.060299)}) for k in range(4)]
    _same(coning_scalar.render(s, times=times), packet.render(s, times=times), "motion blur")
    if coning_scalar.runtime.has_fp64:
        d = s.replace(**{"render.precision": "double"})
        _same(coning_scalar.render(d), packet.render(d), "double")


def test_counters_count_each_cone_once():
    """The cone's DEs count once per tile (on its first pixel) in every build; the speculation that did
    not pay shows as idle lanes (trips), not as fold iterations."""
    s = IDENTITY["fig3c"]
    counts = [_ConingScalar(kernel="scalar", count=True).render(s).meta["counts"]]
    for lanes, shape in ((32, None), (16, None), (32, (4, 8))):
        counts.append(Renderer(kernel="packet", lanes=lanes, packet=shape, count=True).render(s).meta["counts"])
    for c in counts[1:]:
        for key in ("fold_iterations", "de_evaluations", "march_steps"):
            assert c[key] == counts[0][key] > 0, key


@pytest.mark.parametrize("key", ["fig3c", "fig3d", "fig5a"])
def test_it_takes_fewer_steps(packet, key):
    """(The narrower a tile's cone, the further it goes: the share saved grows with the resolution; at
    320x180 with the scene's own surface threshold about 17-22% of the steps, at 640x360 with
    Mandelbulber2's threshold 50-60%.)"""
    s = paper(key, **{"render.width": 320, "render.height": 180})
    counter = Renderer(kernel="packet", count=True)
    cone = counter.render(s).meta["counts"]
    with bound.disabled():
        old = counter.render(s).meta["counts"]
    assert cone["march_steps"] < 0.9 * old["march_steps"]
    assert cone["fold_iterations"] < old["fold_iterations"]


def _display(rgba):
    return srgb_encode(np.clip(rgba[..., :3], 0.0, 1.0))


def _within(on, off, s, lost_max, depth_min, rmse_max):
    h1, h0 = np.isfinite(on["Z"]), np.isfinite(off["Z"])
    assert np.mean(h0 & ~h1) <= lost_max, f"{np.mean(h0 & ~h1):.3%} of pixels lost their hit"
    new = h1 & ~h0
    ran_out = off["steps"] >= s.render.max_steps
    assert np.mean(new & ~ran_out) <= lost_max, "new hits where the other ray did not run out of steps"
    both = h1 & h0
    dist = off["distance"][both]
    within = np.abs(on["distance"][both] - dist) <= s.render.detail * dist
    assert within.mean() >= depth_min, f"only {within.mean():.2%} of depths within detail * t"
    rmse = float(np.sqrt(np.mean((_display(on["RGBA"]) - _display(off["RGBA"])) ** 2)))
    assert rmse <= rmse_max, f"display RMSE {rmse:.4f}"


# (scene, the largest share of pixels that may lose their hit, the least share of depths within
# detail * t, the largest display RMSE)
TOLERANCE = [("fig3c", 0.001, 0.97, 0.1), ("fig3d", 0.001, 0.97, 0.1), ("fig4c", 0.001, 0.97, 0.1),
             ("fig5a", 0.001, 0.97, 0.1), ("fig1b", 0.001, 0.97, 0.1),
             ("fig5c", 0.01, 0.95, 0.2), ("fig5d", 0.01, 0.9, 0.25)]


@pytest.mark.parametrize("key,lost_max,depth_min,rmse_max", TOLERANCE)
def test_within_tolerance_of_the_march_without_cones(packet, key, lost_max, depth_min, rmse_max):
    s = paper(key, **{"render.width": 320, "render.height": 180})  # small enough pixels to be coned
    on = packet.render(s).passes
    with bound.disabled():
        off = packet.render(s).passes
    assert on["steps"].mean() < off["steps"].mean()
    _within(on, off, s, lost_max, depth_min, rmse_max)


def test_the_scalar_kernel_is_the_march_without_cones(packet, scalar):
    """What `clbox verify` sees when a frame is re-rendered by the other kernel: the scalar kernel does
    not march cones, so it gives the packet kernel's march without them, bit for bit (and so, where the
    packet kernel cones, pixels within the tolerance above of the packet kernel's, not the same bits:
    verify says the frame differs and names the two kernel builds)."""
    s = paper("fig3c", **{"render.width": 320, "render.height": 180})
    with bound.disabled(bound=False):
        plain = packet.render(s)
    a = scalar.render(s)
    _same(a, plain, "scalar = packet without cones")
    assert not np.array_equal(packet.render(s).passes["distance"], a.passes["distance"])  # coned there


def test_not_marched_with_glow_or_for_small_scales(packet):
    s = paper("fig3c", **SMALL)
    assert cone_slot(s.replace(**{"shading.glow": (1.0, 0.5, 0.2, 0.5)})) is None
    assert cone_slot(s.replace(**{"fractal.scale": -1.0})) is None
    assert cone_slot(paper("fig3b")) is None
    # where the march takes every point for the surface (detail >= 1), the cone goes nowhere
    coarse = s.replace(**{"render.detail": 1.5})
    assert _steps(coarse) == _steps(coarse, bound=False)


@pytest.mark.parametrize("key,lost_max,depth_min,rmse_max", TOLERANCE[:4])
def test_the_adaptive_kernel_marches_its_tiles_footprint_cones(packet, scalar, key, lost_max, depth_min, rmse_max):
    """Adaptive renders march one cone per image tile, over the tile's whole footprint (any sample position
    of its pixels): fewer steps, the picture within the grid's cone tolerance of the march without cones,
    and the scalar kernel marches the same cones (its chain is the same bits in every build)."""
    # the nested grid of 8 samples (every pixel the same samples either way: only the cone differs)
    s = paper(key, **{"render.width": 160, "render.height": 90, "camera.fov": 30.0, "render.noise": 0.05,
                      "render.min_samples": 8, "render.max_samples": 8})
    on = packet.render(s).passes
    with bound.disabled(bound=False):
        off = packet.render(s).passes
    assert on["steps"].mean() < off["steps"].mean()
    _within(on, off, s, lost_max, depth_min, rmse_max)
    adaptive = s.replace(**{"render.min_samples": 4, "render.max_samples": 16})
    assert np.array_equal(packet.render(adaptive).passes["RGBA"], scalar.render(adaptive).passes["RGBA"])
    # a lens, motion blur or another projection: not coned (the footprint cone is a pinhole's)
    lens = s.replace(**{"camera.aperture": 0.002})
    a = packet.render(lens)
    with bound.disabled(bound=False):
        _same(a, packet.render(lens), "adaptive with a lens")
