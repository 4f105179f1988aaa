"""Packet execution (SIMD lanes of neighbouring pixels) against the one-pixel scalar kernel.

The two kernels are one source (kernels/clbox_common.h): every lane performs the scalar kernel's
arithmetic for its pixel, and the transcendental functions of the scalar build go through PoCL's 4-wide
versions, which agree bit for bit with the 8- and 16-wide ones. So every pass of every pixel is
bit-identical, which these tests hold on tiny renders (all three dimensions, odd sizes, AA, tiles, both
precisions, shapes with transcendental functions). No timing assertions here: see scripts/bench.py.
"""
from __future__ import annotations

import numpy as np
import pytest

from clbox.engine import Renderer
from clbox.errors import RenderError
from clbox.scene import Camera, Fractal, RenderSettings, Scene, Shading, Slice, View

S2 = Scene(fractal=Fractal(dim=2, scale=-1.666667, fold=0.8550186, iterations=7, bailout=4.786,
                           shape="blend(circle(0.4883721), square(0.4883721), 0.6)", min_shape="diamond(0.45)",
                           min_scale="ratio", z1=-0.3556485, z2=0.5439331, rotation_angle=12.0),
           view=View(center=(0.0, -0.0041119), width=3.99), render=RenderSettings(width=13, height=11))
S3 = Scene(fractal=Fractal(dim=3, shape="sphere(2.528)"), render=RenderSettings(width=13, height=7))
S3D = S3.replace(**{"fractal.shape": "cube(2.528)", "fractal.rotation_angle": 17.0,
                    "fractal.rotation_axis": (1.0, 0.3, 0.2), "shading.fog": 0.3})
S4 = Scene(fractal=Fractal(dim=4, iterations=20, scale=1.948454, shape="hypercube(2.528)",
                           shape_center=(0, 0, 0, 0.1895425), min_shape="hypercube(1.709459)",
                           min_scale="2.528^2/1.709459^2"),
           camera=Camera(eye=(3.322239, -2.738474, 2.510036), target=(3.008111, -2.882487, 12.50404),
                         up=(0.9994209, -0.0133151, 0.0312216), fov=50.76),
           slice=Slice(w=0.6182213), render=RenderSettings(width=11, height=9, detail=2.36e-4, max_steps=200),
           shading=Shading(exposure=0.58125, brightness=1.207627, contrast=1.590909, ao=0.600823, specular=0.3581781,
                           spot_light=(1, 1, 1, 1), spot_dir=(-1, 0), fog=2.0, cycle_colors=False))
SCENES = {"2d": S2, "3d-sphere": S3, "3d-cube": S3D, "4d": S4}


def _same(a, b, what=""):
    assert set(a.passes) == set(b.passes)
    for name in a.passes:
        x, y = a.passes[name], b.passes[name]
        assert x.shape == y.shape, (what, name)
        # bit-identical, NaN-aware (no pass should hold NaN anyway)
        assert np.array_equal(x.view(np.uint32), y.view(np.uint32)), \
            f"{what} {name}: {np.sum(x != y)} values differ, max {np.nanmax(np.abs(x - y))}"


@pytest.mark.parametrize("key", list(SCENES))
def test_packet_matches_scalar_bit_for_bit(scalar, packet, key):
    a, b = scalar.render(SCENES[key]), packet.render(SCENES[key])
    assert a.meta["kernel"] == "scalar" and b.meta["kernel"] == "packet" and b.meta["lanes"] >= 8
    assert a.kernel_hash != b.kernel_hash
    _same(a, b, key)
    assert b.passes["RGBA"][..., :3].std() > 0.01  # a picture, not a blank


@pytest.mark.parametrize("size", [(1, 1), (5, 3), (17, 6), (4, 4)])
def test_sizes_that_are_not_whole_packets(scalar, packet, size):
    s = S3.replace(**{"render.width": size[0], "render.height": size[1]})
    _same(scalar.render(s), packet.render(s), f"{size}")


def test_aa_shading_options_and_tiles(scalar, packet):
    s = S3.replace(**{"render.aa": 2, "render.width": 9, "render.height": 5, "shading.shadows": 0.7,
                      "shading.gradient_background": 0.5, "shading.background": (0.2, 0.3, 0.4),
                      "shading.tone": "filmic", "fractal.kind": "juliabox", "fractal.julia": (0.5, 0.2, -0.1),
                      "camera.eye": (0.0, 0.0, -6.0), "camera.target": (0.0, 0.0, 0.0),
                      "camera.up": (0.0, 1.0, 0.0), "shading.fog": 0.2})
    a = scalar.render(s)
    _same(a, packet.render(s), "aa+shadows")
    # tiles that cut packets: every tile edge is inside a packet
    tiled = Renderer(kernel="packet", tile_size=(5, 3))
    f = tiled.render(s)
    assert f.tiles == 4
    _same(a, f, "tiled")
    s2 = S2.replace(**{"render.aa": 2, "shading2d.coloring": 0})
    _same(scalar.render(s2), packet.render(s2), "2d aa")


@pytest.mark.parametrize("lanes,shape", [(8, (4, 2)), (8, (8, 1)), (16, (4, 4)), (16, (16, 1)), (16, (2, 8)),
                                         (4, (2, 2)), (32, (4, 8)), (32, (32, 1))])
def test_every_packet_shape_gives_the_same_image(scalar, lanes, shape):
    r = Renderer(kernel="packet", lanes=lanes, packet=shape)
    for key in ("2d", "3d-cube"):
        _same(scalar.render(SCENES[key]), r.render(SCENES[key]), f"{key} {lanes} {shape}")


@pytest.mark.parametrize("dim,shape", [
    (2, "supershape(5, 0.7, 1.3, 1.1)"), (2, "polygon(7, 0.6) | squircle(0.5, 0.7)"),
    (2, "superellipse(0.6, 0.4, 3.5)"), (2, "gauge(sqrt(x^2 + y^2) * (1 + 0.2 * abs(sin(3 * x / sqrt(x^2 + y^2) * 57))))"),
    (3, "supershape3(2.528, 4, 5, 5, 5, 4, 5, 5, 5)"), (3, "rotate(dodecahedron(2.3), x=20) & pnorm(2.6, 3.5)"),
    (3, "blend(ellipsoid(2.6, 2.2, 2.4), icosahedron(2.2), 0.4)"), (3, "gauge(exp(log(abs(x) + abs(y) + abs(z))))"),
    (4, "cell24(2.2) | hypersphere(2.0)"),
])
def test_transcendental_shapes_match(scalar, packet, dim, shape):
    base = {2: S2, 3: S3, 4: S4}[dim]
    s = base.replace(**{"fractal.shape": shape, "render.width": 9, "render.height": 7})
    _same(scalar.render(s), packet.render(s), shape)


def test_double_precision_packets(scalar, packet):
    if not scalar.runtime.has_fp64:
        pytest.skip("no fp64")
    for key in ("2d", "3d-sphere", "4d"):
        s = SCENES[key].replace(**{"render.precision": "double"})
        a, b = scalar.render(s), packet.render(s)
        assert b.meta["lanes"] == 8  # doubles: 8 lanes on an AVX-512 device
        _same(a, b, f"double {key}")


def test_no_rebuild_across_frames(packet):
    base = S3.replace(**{"fractal.shape": "sphere($h)", "h": 2.528})
    packet.render(base)
    builds = packet.builds
    hashes = set()
    for k, changes in enumerate(({"h": 2.4}, {"fractal.scale": 2.1}, {"camera.fov": 50.0, "render.width": 21},
                                 {"fractal.iterations": 12, "render.aa": 2}, {"shading.ao": 0.0, "shading.shadows": 0.4})):
        f = packet.render(base.replace(**changes), passes=("RGBA",))
        hashes.add(f.kernel_hash)
    assert packet.builds == builds, "a value change rebuilt the packet kernel"
    assert len(hashes) == 1
    # per structure, once: a new shape structure builds one program, and only once
    new = "scale(cross($h), 1.0625) | ball(1.375)"  # a structure no other test builds
    packet.render(base.replace(**{"fractal.shape": new}), passes=("RGBA",))
    packet.render(base.replace(**{"fractal.shape": new, "h": 2.3}), passes=("RGBA",))
    assert packet.builds == builds + 1


def test_buffers_are_reused():
    # a Renderer of its own: the session's packet renderer holds other tests' buffers, and past 8 of them
    # it starts again from none (a bounded cache), which would move the count; a fixed step: fudge = "auto"
    # measures it on a frame of its own once per scene in the process, whether here or in an earlier test
    packet = Renderer(kernel="packet")
    s = S3.replace(**{"render.width": 10, "render.height": 6, "render.fudge": 0.373102})
    packet.render(s)
    n = len(packet._bufs)
    for _ in range(3):
        packet.render(s.replace(**{"fractal.scale": 2.0}))
    assert len(packet._bufs) == n


def test_de_points_and_counts_agree(scalar, packet):
    pts = np.random.default_rng(3).normal(scale=1.5, size=(37, 3))
    for s in (S3D, S4):
        assert np.array_equal(scalar.de_points(s, pts), packet.de_points(s, pts))
    counts = []
    for kernel in ("scalar", "packet"):
        f = Renderer(kernel=kernel, count=True).render(S3D)
        counts.append(f.meta["counts"])
    (a, b) = counts
    for key in ("fold_iterations", "de_evaluations", "march_steps"):
        assert a[key] == b[key] > 0, key
    assert b["fold_trips"] < a["fold_trips"]  # one trip serves a whole packet


def test_options_are_checked():
    with pytest.raises(RenderError, match="kernel"):
        Renderer(kernel="simd")
    with pytest.raises(RenderError, match="lanes"):
        Renderer(kernel="packet", lanes=12)
    with pytest.raises(RenderError, match="cannot be"):
        Renderer(kernel="packet", lanes=16, packet=(4, 2))


@pytest.mark.parametrize("kernel", ["packet", "scalar"])
@pytest.mark.parametrize("key", ["2d", "3d-cube", "4d"])
def test_a_region_is_exactly_that_part_of_the_frame(kernel, key):
    """render(region=...) (the farm's tiles): the same pixels as the whole frame there, for regions
    that start inside a packet and cross the renderer's own tiles."""
    r = Renderer(kernel=kernel, tile_size=(4, 3))
    whole = r.render(SCENES[key])
    W, H = SCENES[key].render.width, SCENES[key].render.height
    for x0, y0, w, h in [(0, 0, W, H), (3, 2, 5, 4), (W - 2, H - 3, 2, 3), (1, 0, 1, 1)]:
        part = r.render(SCENES[key], region=(x0, y0, w, h))
        for name, arr in part.passes.items():
            assert arr.shape[:2] == (h, w)
            ref = whole.passes[name][y0:y0 + h, x0:x0 + w]
            assert np.array_equal(arr.view(np.uint32), ref.view(np.uint32)), (kernel, key, name, (x0, y0, w, h))


def test_a_region_outside_the_image_is_an_error():
    with pytest.raises(RenderError, match="not inside"):
        Renderer().render(S3, region=(10, 0, 5, 5))


def test_pow_bound_shapes_get_16_lanes_where_32_is_the_default(packet):
    """pnorm's fold is pow-bound and faster at 16 lanes (docs/performance.md); other shapes keep the
    device's default; an explicit lane count is always kept."""
    default = packet.config().lanes
    pn = S3.replace(**{"fractal.shape": "pnorm(2.528, 6)"})
    ep, _ = packet.program(pn)
    assert ep.structure.config.lanes == (16 if default == 32 else default)
    assert packet.program(S3D)[0].structure.config.lanes == default
    assert Renderer(kernel="packet", lanes=32).program(pn)[0].structure.config.lanes == 32
