"""Empty space first (clbox.engine.bound): the 3D/4D march runs only inside a bound outside which no
point can be a hit.

What is held here:

* the bound is a proof: at points on and beyond it the kernels' own DE is at least what a hit needs at
  any ray distance the camera can reach there (DE * fudge >= detail/(1 - detail) * t), for the paper's
  scenes and for scales, shapes, centres, Julia constants, rotations and slices the paper does not use;
* the unbounded march (today's) never hits outside the bound;
* interior views (the eye inside the bound) give, with the bound alone, every pass bit for bit as before
  except ``steps`` (the cone marching of those views is tests/test_cone_march.py's);
* exterior views stay within the stated tolerance of today's render (the march positions change):
  hit masks agree on >= 99.9% of pixels, >= 98% of the pixels both hit have |distance - today's| <=
  detail * distance (the surface threshold), and the display colour's RMSE is <= 0.1 (sRGB values in
  [0, 1]; a 0.1% change of render.fudge alone moves Fig. 1a by 0.036, see docs/performance.md); the
  cone is not marched there (the rays start at the bound), so the bound is all that changes them;
* packet and scalar kernels stay bit-identical with the bound on (perspective, fisheye, DOF, 4D, Julia,
  the ball bound of a rotating fractal);
* the shape extents behind it bracket every radial function;
* where nothing can be proved, or glow needs every step, there is no bound (the old march exactly).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clbox.engine import bound
from clbox.engine.bound import shape_extent
from clbox.engine.program import camera_frame, compile_scene_shapes, scene_bound
from clbox.engine.reference import lift
from clbox.output.colour import srgb_encode
from clbox.scene.loader import load_scene
from clbox.shapes.reference import rho_reference

PAPER = Path(__file__).resolve().parents[1] / "animations" / "paper"
EXTERIOR = {"camera.eye": (11.0, 8.5, -16.5), "camera.target": (0.0, 0.0, 0.0), "camera.up": (0.0, 1.0, 0.0)}


def paper(name: str, **changes):
    return load_scene(PAPER / f"{name}.toml").replace(**changes)


# scenes whose bound must hold: the paper's and ones that test other branches of the proof
PROOF_SCENES = {
    "fig1a": paper("fig1a"),
    "fig1a-peer": paper("fig1a", **{"render.detail": 2.22e-3}),
    "fig1c-julia": paper("fig1c"),
    "fig3c": paper("fig3c"),
    "fig3d-cube": paper("fig3d"),
    "fig4a-octahedron": paper("fig4a"),
    "fig4c-supershape": paper("fig4c"),
    "fig4d-union": paper("fig4d"),
    "fig5a-4d": paper("fig5a"),
    "fig5c-4d-ratio": paper("fig5c"),
    "fig5d-4d-blend": paper("fig5d", **{"slice.xw": 20.0, "slice.zw": -35.0}),
    "negative-scale": paper("fig1a", **{"fractal.scale": -1.7, "fractal.fold": 1.2}),
    "scale-3": paper("fig3d", **{"fractal.scale": 3.0}),
    "rotating": paper("fig1a", **{"fractal.scale": 2.6, "fractal.rotation_angle": 25.0}),
    "julia-negative": paper("fig1c", **{"fractal.scale": -2.2, "fractal.julia": (-1.0, 2.5, 0.5)}),
    "off-centre": paper("fig3c", **{"fractal.shape_center": (0.4, -0.3, 0.2), "fractal.min_center": (-0.2, 0.1, 0.3)}),
    "ratio-cube": paper("fig3d", **{"fractal.min_scale": "ratio", "fractal.min_shape": "cube(1.3)"}),
    "weak-min": paper("fig3c", **{"fractal.min_factor": 0.15}),
    "gauge": paper("fig3c", **{"fractal.shape": "gauge(sqrt(x^2 + 0.5*y^2 + 2*z^2) + 0.1*abs(x*y)/sqrt(x^2+y^2+z^2))"}),
    "coarse-detail": paper("fig1a", **{"render.detail": 0.02, "render.max_distance": 60.0}),
    "few-iterations": paper("fig3c", **{"fractal.iterations": 5, "fractal.bailout": 6.0}),
}


def _outside_points(scene, b, n, rng):
    """Points of the 3D view at or beyond the bound the kernels see, shrunk by its padding (the part
    of the bound the proof covers), lifted through the slice in 4D."""
    box, ball = b.box / (1 + bound._PAD), b.ball / (1 + bound._PAD)
    big = 3.0 * max(box, ball)
    eye = np.asarray(scene.camera.eye, dtype=np.float64)
    pts = []
    while sum(len(p) for p in pts) < n:
        # mostly just outside (where the DE is smallest), some far, some around the eye
        u = rng.normal(size=(4 * n, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        r = np.concatenate([rng.uniform(0.0, big, 2 * n), np.linalg.norm(eye) + rng.exponential(2.0, 2 * n)])
        p = u * r[:, None]
        P = lift(scene, p)
        out = np.zeros(len(p), dtype=bool)
        if box:
            out |= np.max(np.abs(P), axis=1) >= box
        if ball:
            out |= np.linalg.norm(P, axis=1) >= ball
        pts.append(p[out])
    p = np.concatenate(pts)[:n]
    if box and scene.fractal.dim == 3:  # and points exactly on the cube's faces
        q = rng.uniform(-box, box, size=(n // 2, 3))
        axis = rng.integers(0, 3, n // 2)
        q[np.arange(len(q)), axis] = np.where(rng.random(len(q)) < 0.5, -box, box)
        p = np.concatenate([p, q])
    return p


@pytest.mark.parametrize("key", list(PROOF_SCENES))
def test_no_point_outside_the_bound_can_be_a_hit(packet, key):
    scene = PROOF_SCENES[key]
    b = scene_bound(scene)
    assert b.any, f"{key}: no bound ({b.reason})"
    pts = _outside_points(scene, b, 30000, np.random.default_rng(7))
    de = packet.de_points(scene, pts)[:, 0]
    reach = float(np.linalg.norm(camera_frame(scene.camera)[0])) + scene.camera.aperture
    t = np.minimum(reach + np.linalg.norm(pts, axis=1), scene.render.max_distance)
    d = scene.render.detail
    need = d / (1 - d) * t
    ratio = de * scene.render.fudge / need
    assert np.all(ratio >= 1.0), f"{key}: DE * fudge / need down to {ratio.min():.3f} outside the bound"


@pytest.mark.parametrize("key,changes", [
    ("fig1a", {}), ("fig1c", {}), ("fig3d", EXTERIOR), ("fig5a", {**EXTERIOR, "render.max_steps": 600}),
    ("fig1a", {"fractal.scale": 2.6, "fractal.rotation_angle": 25.0, "camera.eye": (20.0, 15.0, -30.0)}),
])
def test_the_unbounded_march_never_hits_outside(packet, key, changes):
    scene = paper(key, **{"render.width": 96, "render.height": 54, **changes})
    b = scene_bound(scene)
    with bound.disabled():
        f = packet.render(scene, passes=("Z", "P")).passes
    hit = np.isfinite(f["Z"])
    assert hit.mean() > 0.05
    P = lift(scene, f["P"][hit])
    if b.box:
        assert np.max(np.abs(P)) < b.box
    if b.ball:
        assert np.max(np.linalg.norm(P, axis=1)) < b.ball


@pytest.mark.parametrize("key", ["fig1b", "fig3c", "fig3d", "fig5a", "fig4c", "fig5d"])
def test_interior_views_are_todays_render_but_for_steps(packet, key):
    scene = paper(key, **{"render.width": 48, "render.height": 27})
    b = scene_bound(scene)
    eye = lift(scene, np.asarray(scene.camera.eye)[None])[0]
    assert b.box and np.max(np.abs(eye)) < b.box  # the eye is inside: the march starts where it did
    with bound.disabled(bound=False):  # the bound alone
        on = packet.render(scene).passes
    with bound.disabled():
        off = packet.render(scene).passes
    for name in on:
        if name != "steps":
            assert np.array_equal(on[name].view(np.uint32), off[name].view(np.uint32)), name
    assert np.all(on["steps"] <= off["steps"])


def _display(rgba):
    return srgb_encode(np.clip(rgba[..., :3], 0.0, 1.0))


@pytest.mark.parametrize("key,changes", [
    ("fig1a", {}), ("fig1a", {"render.detail": 2.22e-3}), ("fig1c", {}),
    ("fig5a", {**EXTERIOR, "shading.fog": 0.1}), ("fig3d", {**EXTERIOR, "shading.fog": 0.1}),
])
def test_exterior_views_within_tolerance_of_todays(packet, key, changes):
    scene = paper(key, **{"render.width": 160, "render.height": 90, **changes})
    on = packet.render(scene).passes
    with bound.disabled():
        off = packet.render(scene).passes
    h1, h0 = np.isfinite(on["Z"]), np.isfinite(off["Z"])
    assert np.mean(h1 == h0) >= 0.999, f"hit masks disagree on {np.mean(h1 != h0):.2%} of pixels"
    both = h1 & h0
    dist = off["distance"][both]
    within = np.abs(on["distance"][both] - dist) <= scene.render.detail * dist
    assert within.mean() >= 0.98, f"only {within.mean():.2%} of depths within detail * t"
    rmse = float(np.sqrt(np.mean((_display(on["RGBA"]) - _display(off["RGBA"])) ** 2)))
    assert rmse <= 0.1, f"display RMSE {rmse:.4f}"
    # and the point of it: fewer steps (the view starts outside the bound)
    assert on["steps"].mean() < 0.8 * off["steps"].mean()
    # the cone is not marched from outside the bound: with it off, the same render
    with bound.disabled(bound=False):
        bound_only = packet.render(scene).passes
    for name in on:
        assert np.array_equal(on[name].view(np.uint32), bound_only[name].view(np.uint32)), name


@pytest.mark.parametrize("changes", [
    {},
    {"camera.projection": "fisheye", "camera.fisheye_angle": 150.0},
    {"camera.projection": "equirect", "render.width": 26},
    {"camera.aperture": 0.4, "render.aa": 2},
    {"fractal.kind": "juliabox", "fractal.julia": (1.0, 0.5, -0.3)},
    {"fractal.scale": 2.6, "fractal.rotation_angle": 25.0, "camera.eye": (20.0, 15.0, -30.0)},
])
def test_packet_and_scalar_stay_bit_identical(packet, scalar, changes):
    scene = paper("fig1a", **{"render.width": 21, "render.height": 13, **changes})
    assert scene_bound(scene).any
    a, b = scalar.render(scene), packet.render(scene)
    for name in a.passes:
        assert np.array_equal(a.passes[name].view(np.uint32), b.passes[name].view(np.uint32)), name


def test_packet_and_scalar_stay_bit_identical_in_4d(packet, scalar):
    scene = paper("fig5a", **{**EXTERIOR, "render.width": 19, "render.height": 11, "slice.xw": 15.0,
                              "render.max_steps": 300})
    assert scene_bound(scene).box
    a, b = scalar.render(scene), packet.render(scene)
    for name in a.passes:
        assert np.array_equal(a.passes[name].view(np.uint32), b.passes[name].view(np.uint32)), name


@pytest.mark.parametrize("dim,shape", [
    (3, "sphere(2.5)"), (3, "cube(2.528)"), (3, "cross(1.7)"), (3, "pnorm(2.1, 6)"), (3, "pnorm(2.1, 1.4)"),
    (3, "box(1.0, 2.0, 0.5)"), (3, "ellipsoid(1.0, 2.0, 0.5)"), (3, "octahedron(1.3)"), (3, "tetrahedron(1.3)"),
    (3, "dodecahedron(1.3)"), (3, "icosahedron(1.3)"), (3, "supershape3(2.528, 4, 5, 5, 5, 4, 5, 5, 5)"),
    (3, "supershape3(1.5, 6, 0.7, 1.2, 3.0, 3, 2.0, 0.5, 1.5, 20, -40)"),
    (3, "rotate(cube(2.0), x=20, y=-35) | scale(sphere(1.0), 2.7)"), (3, "blend(cube(2.0), octahedron(1.5), 0.3)"),
    (3, "intersect(cube(2.5), sphere(3.1))"), (3, "gauge(sqrt(x^2 + 0.5*y^2 + 2*z^2))"),
    (4, "hypercube(2.528)"), (4, "cell24(1.7)"), (4, "blend(hypersphere(1.171011), hypercube(1.171011), 0.3)"),
    (4, "cell16(2.0) | hypersphere(1.2)"),
])
def test_shape_extents_bracket_the_radial_function(dim, shape):
    scene = paper("fig3c" if dim == 3 else "fig5a", **{"fractal.shape": shape})
    checked = compile_scene_shapes(scene)[0]
    lo, hi = shape_extent(checked.shape, dim)
    u = np.random.default_rng(11).normal(size=(200000, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    r = rho_reference(checked.shape, dim, u)
    assert lo * (1 - 1e-9) <= r.min() and r.max() <= hi * (1 + 1e-9), (lo, r.min(), r.max(), hi)
    if not any(k in shape for k in ("gauge", "supershape", "intersect", "blend")):
        assert r.max() > 0.97 * hi  # the closed forms are the extremes themselves, not just bounds


@pytest.mark.parametrize("changes,reason", [
    ({"shading.glow": (1.0, 0.5, 0.2, 0.8)}, "glow"),
    ({"fractal.scale": 0.9}, "scale"),
    ({"fractal.scale": -1.0}, "scale"),
    ({"render.detail": 1.5}, "detail"),
])
def test_no_bound_where_nothing_can_be_proved(packet, changes, reason):
    scene = paper("fig1a", **{"render.width": 12, "render.height": 7, **changes})
    b = scene_bound(scene)
    assert not b.any and reason in b.reason
    on = packet.render(scene).passes
    with bound.disabled(cone=False):  # (the cone, where it is marched, is the same either way)
        off = packet.render(scene).passes
    for name in on:  # no bound: the march from the eye to max_distance, as with the bound turned off
        assert np.array_equal(on[name].view(np.uint32), off[name].view(np.uint32)), name


def test_2d_scenes_have_none():
    assert scene_bound(paper("fig3b")).reason == "2D"


def test_the_bound_is_a_value_not_structure(packet):
    """The bound changes with the scene's values: no kernel rebuild, and an animation's frames each
    get their own (computed in milliseconds, cached)."""
    base = paper("fig1a", **{"render.width": 16, "render.height": 9})
    packet.render(base)
    builds = packet.builds
    bounds = []
    for k, scale in enumerate(np.linspace(1.8, 2.6, 25)):
        s = base.replace(**{"fractal.scale": float(scale), "camera.eye": (11.0 + 0.01 * k, 8.5, -16.5)})
        bounds.append(scene_bound(s).box)
    packet.render(base.replace(**{"fractal.scale": 2.3}))
    assert packet.builds == builds
    assert len(set(bounds)) == len(bounds) and all(b > 0 for b in bounds)
    # the classic Mandelbox (sphere fold, F = 1) lies in |x_i| <= 2 (S + 1)/(S - 1) and reaches it
    for scale, X in zip(np.linspace(1.8, 2.6, 25), bounds):
        classic = 2 * (scale + 1) / (scale - 1)
        assert classic <= X < classic * 1.25 + 0.5


def test_a_moving_camera_gets_each_strata_bound(packet, scalar):
    """Motion blur: every time stratum has its own parameter set, so its own bound (the camera's
    reach enters the proof); packet and scalar agree."""
    scene = paper("fig1a", **{"render.width": 12, "render.height": 8, "render.aa": 2})
    times = [scene.replace(**{"camera.eye": (11.0 + 2 * k, 8.5, -16.5 - 3 * k)}) for k in range(4)]
    a = scalar.render(scene, times=times)
    b = packet.render(scene, times=times)
    for name in a.passes:
        assert np.array_equal(a.passes[name].view(np.uint32), b.passes[name].view(np.uint32)), name
    assert np.isfinite(b.passes["Z"]).mean() > 0.2
