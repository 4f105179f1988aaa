"""The render engine: goldens, determinism, passes, no rebuilds on value changes, AA, precision, tiles.

Goldens live in tests/golden/*.npy; regenerate them with CLBOX_UPDATE_GOLDENS=1 after an intended
change to the look (and look at the images before committing them).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from clbox.engine import Renderer, render_scene
from clbox.errors import DslError, RenderError, SceneError
from clbox.scene import Camera, Fractal, RenderSettings, Scene, Shading, Slice, View, scene_hash

GOLDEN = Path(__file__).parent / "golden"
UPDATE = os.environ.get("CLBOX_UPDATE_GOLDENS") == "1"

# Figure 3a-like 2D scene (square inversion, constant min scale, z factors).
SCENE_2D = Scene(
    name="golden2d",
    fractal=Fractal(dim=2, scale=-1.446541, fold=0.9479554, iterations=7, bailout=4.786, shape="square(0.7818)",
                    min_shape="circle(0.3127)", min_scale="0.7818182^2/0.3127413^2", z1=-0.3583618, z2=0.1535836),
    view=View(center=(0.0476488, -0.01421), width=4.4982), render=RenderSettings(width=64, height=64))
# Figure 3c: the docs' default preset with the sphere.
SCENE_3D = Scene(name="golden3d", fractal=Fractal(dim=3, shape="sphere(2.528)"),
                 render=RenderSettings(width=64, height=64))
# Figure 5a-like 4D slice (hypercube inversion and min shape), cheaper march.
SCENE_4D = Scene(
    name="golden4d",
    fractal=Fractal(dim=4, iterations=20, scale=1.948454, shape="hypercube(2.528)", shape_center=(0, 0, 0, 0.1895425),
                    min_shape="hypercube(1.709459)", min_scale="2.528^2/1.709459^2"),
    camera=Camera(eye=(3.322239, -2.738474, 2.510036), target=(3.008111, -2.882487, 12.50404),
                  up=(0.9994209, -0.0133151, 0.0312216), fov=50.76),
    slice=Slice(w=0.6182213),
    render=RenderSettings(width=64, height=64, detail=2.36e-4, fudge=0.3928571, max_steps=200),
    shading=Shading(exposure=0.58125, brightness=1.207627, contrast=1.590909, ao=0.600823, specular=0.3581781,
                    spot_light=(1, 1, 1, 1), spot_dir=(-1, 0), fog=2.0, cycle_colors=False))
SCENES = {"2d": SCENE_2D, "3d": SCENE_3D, "4d": SCENE_4D}


@pytest.fixture(scope="module")
def frames(renderer):
    return {k: renderer.render(s) for k, s in SCENES.items()}


@pytest.mark.parametrize("key", list(SCENES))
def test_golden(frames, key):
    rgba = frames[key].passes["RGBA"]
    path = GOLDEN / f"{key}.npy"
    if not UPDATE and not path.exists():
        pytest.fail(f"no golden {path.name}; run with CLBOX_UPDATE_GOLDENS=1 to create it")
    if UPDATE:
        GOLDEN.mkdir(exist_ok=True)
        np.save(path, rgba.astype(np.float16))
    want = np.load(path).astype(np.float32)
    assert rgba.shape == want.shape == (64, 64, 4)
    diff = np.abs(rgba - want)
    # Tolerant of compiler/libm differences: a few chaotic pixels may flip, the picture may not.
    assert diff.mean() < 0.01, f"mean difference {diff.mean():.4f}"
    assert np.mean(diff.max(axis=-1) > 0.1) < 0.03, "more than 3% of pixels changed visibly"
    # the picture is not blank
    assert rgba[..., :3].std() > 0.02


def test_pass_contents(frames):
    f2 = frames["2d"]
    assert set(f2.passes) == {"RGBA", "iterations"}
    assert f2.passes["iterations"].shape == (64, 64)
    assert f2.passes["iterations"].min() >= 0 and f2.passes["iterations"].max() <= 7
    for key in ("3d", "4d"):
        p = frames[key].passes
        assert set(p) == {"RGBA", "Z", "N", "steps", "trap", "beauty", "background", "distance", "P", "albedo"}
        assert p["RGBA"].shape == (64, 64, 4) and p["N"].shape == (64, 64, 3) and p["trap"].shape == (64, 64, 4)
        assert p["beauty"].shape == (64, 64, 4) and p["P"].shape == p["albedo"].shape == p["background"].shape
        assert all(v.dtype == np.float32 for v in p.values())
        miss = np.isinf(p["Z"])
        assert not np.isnan(p["Z"]).any() and (p["Z"][~miss] > 0).all()
        assert np.all(p["Z"][miss] > 0)  # +inf, never -inf
        assert (~miss).mean() > 0.5, "the golden views look at the fractal"
        # a miss has no normal or trap; a hit has a unit normal
        assert np.all(p["N"][miss] == 0) and np.all(p["trap"][miss] == 0)
        assert np.all(p["P"][miss] == 0) and np.all(p["albedo"][miss] == 0)
        # one sample per pixel: the beauty is the hit's light (alpha 1) or nothing (alpha 0, no colour),
        # the background the miss's; Z (view-axis depth) never exceeds the ray distance
        alpha = p["beauty"][..., 3]
        assert np.array_equal(alpha, (~miss).astype(np.float32))
        assert np.all(p["beauty"][miss][:, :3] == 0) and np.all(p["background"][~miss] == 0)
        assert np.array_equal(np.isinf(p["distance"]), miss)
        assert np.all(p["Z"][~miss] <= p["distance"][~miss] * (1 + 1e-6))
        assert np.allclose(np.linalg.norm(p["N"][~miss], axis=-1), 1, atol=1e-4)
        assert (p["steps"] >= 1).all() and (p["steps"] <= SCENES[key].render.max_steps).all()
    for f in frames.values():
        for name, v in f.passes.items():
            finite = np.isfinite(v) if name not in ("Z", "distance") else ~np.isnan(v)
            assert finite.all(), f"{name} has non-finite values"
        rgba = f.passes["RGBA"]
        assert rgba.min() >= 0 and rgba.max() <= 1 and np.all(rgba[..., 3] == 1)
        assert len(f.kernel_hash) == 64 and f.seconds > 0


def test_deterministic(renderer, frames):
    again = renderer.render(SCENE_3D)
    for name, v in frames["3d"].passes.items():
        assert np.array_equal(v, again.passes[name]), name
    assert again.kernel_hash == frames["3d"].kernel_hash


def test_tiles_match_one_tile(frames):
    tiled = Renderer(tile_size=(24, 16))
    seen = []
    for key in ("2d", "3d"):
        f = tiled.render(SCENES[key], progress=lambda done, total: seen.append((done, total)))
        assert f.tiles == 12
        for name, v in frames[key].passes.items():
            assert np.array_equal(v, f.passes[name]), (key, name)
    assert seen[:12] == [(k, 12) for k in range(1, 13)]


def test_values_never_rebuild(renderer, frames):
    base = SCENE_3D.replace(**{"fractal.shape": "sphere($h)", "render.width": 16, "render.height": 16, "h": 2.528})
    renderer.render(base)
    builds = renderer.builds
    hashes = set()
    images = []
    for changes in ({"h": 2.4}, {"fractal.scale": 2.1}, {"camera.eye": (2.8, 2.3, -3.0), "camera.fov": 50.0},
                    {"fractal.iterations": 12, "fractal.bailout": 10.0, "shading.tone": "filmic"},
                    {"fractal.rotation_angle": 15.0, "shading.shadows": 0.5, "render.aa": 1},
                    {"fractal.shape": "sphere(2.3)", "fractal.min_shape": "sphere(1.2)"}):
        f = renderer.render(base.replace(**changes), passes=("RGBA", "Z"))
        hashes.add(f.kernel_hash)
        images.append(f.passes["Z"])
        assert set(f.passes) == {"RGBA", "Z"}
    assert renderer.builds == builds, "a value change rebuilt the kernel"
    assert len(hashes) == 1
    assert not np.array_equal(images[0], images[1])
    # a structural change does build (a structure no other test renders: the runtime's memo is per process)
    renderer.render(base.replace(**{"fractal.kind": "juliabox", "fractal.julia": (0.2, 0.1, 0.0),
                                    "fractal.shape": "rotate(pnorm($h, 3), x=1) & octahedron(3) | cube(9)"}),
                    passes=("RGBA",))
    assert renderer.builds == builds + 1


def test_aa2(renderer):
    s = SCENE_3D.replace(**{"render.width": 24, "render.height": 16, "render.aa": 2})
    a, b = renderer.render(s), renderer.render(s)
    assert np.array_equal(a.passes["RGBA"], b.passes["RGBA"])
    one = renderer.render(s.replace(**{"render.aa": 1}))
    assert a.passes["RGBA"].shape == one.passes["RGBA"].shape == (16, 24, 4)
    assert not np.array_equal(a.passes["RGBA"], one.passes["RGBA"])
    assert np.isfinite(a.passes["RGBA"]).all()
    s2 = SCENE_2D.replace(**{"render.width": 32, "render.height": 32, "render.aa": 2})
    f2 = renderer.render(s2)
    # 2x2 supersampling is a smoothing: close to the 1x image on average
    f1 = renderer.render(s2.replace(**{"render.aa": 1}))
    assert np.abs(f2.passes["RGBA"] - f1.passes["RGBA"]).mean() < 0.15


def test_double_precision(renderer, frames):
    if not renderer.runtime.has_fp64:
        with pytest.raises(RenderError, match="fp64"):
            renderer.render(SCENE_2D.replace(**{"render.precision": "double"}))
        return
    f = renderer.render(SCENE_2D.replace(**{"render.precision": "double"}))
    assert f.kernel_hash != frames["2d"].kernel_hash
    agree = np.mean(f.passes["iterations"] == frames["2d"].passes["iterations"])
    assert agree > 0.97
    s3 = SCENE_3D.replace(**{"render.precision": "double", "render.width": 24, "render.height": 16})
    f3 = renderer.render(s3)
    f3f = renderer.render(s3.replace(**{"render.precision": "float"}))
    assert np.isfinite(f3.passes["RGBA"]).all()
    assert np.abs(f3.passes["RGBA"] - f3f.passes["RGBA"]).mean() < 0.05


def test_pass_selection_and_errors(renderer):
    s = SCENE_3D.replace(**{"render.width": 8, "render.height": 8})
    f = renderer.render(s, passes=("Z", "N"))
    assert set(f.passes) == {"Z", "N"}
    with pytest.raises(RenderError, match="unknown pass"):
        renderer.render(s, passes=("iterations",))
    with pytest.raises(DslError):
        renderer.render(s.replace(**{"fractal.shape": "cube(2.5"}))
    with pytest.raises(DslError, match=r"\$h"):
        renderer.render(s.replace(**{"fractal.shape": "cube($h)"}))
    with pytest.raises(SceneError):
        renderer.render(s.replace(**{"render.precision": "half"}))
    with pytest.raises(SceneError, match="camera"):
        renderer.render(s.replace(**{"camera.target": s.camera.eye}))


def test_render_scene_and_model():
    f = render_scene(SCENE_2D.replace(**{"render.width": 8, "render.height": 4}), passes=("RGBA",))
    assert f.passes["RGBA"].shape == (4, 8, 4)
    d = SCENE_3D.to_dict()
    assert d["fractal"]["shape"] == "sphere(2.528)" and d["camera"]["eye"] == list(SCENE_3D.camera.eye)
    assert scene_hash(SCENE_3D) == scene_hash(SCENE_3D.replace()) != scene_hash(SCENE_3D.replace(**{"spin": 1}))


def test_shading_options_stay_finite(renderer):
    s = SCENE_3D.replace(**{"render.width": 16, "render.height": 12, "shading.shadows": 0.8,
                            "shading.gradient_background": 0.5, "shading.background": (0.2, 0.3, 0.4),
                            "shading.cycle_colors": False})
    images = []
    for tone in ("linear", "reinhard", "filmic", "exponential"):
        f = renderer.render(s.replace(**{"shading.tone": tone}))
        for name, v in f.passes.items():
            assert not np.isnan(v).any(), (tone, name)
        assert np.isfinite(f.passes["RGBA"]).all()
        images.append(f.passes["RGBA"])
    assert not np.array_equal(images[0], images[1])
    julia = s.replace(**{"fractal.kind": "juliabox", "fractal.julia": (0.5, 0.2, -0.1), "camera.eye": (0.0, 0.0, -6.0),
                         "camera.target": (0.0, 0.0, 0.0), "camera.up": (0.0, 1.0, 0.0), "shading.fog": 0.2})
    f = renderer.render(julia)
    assert np.isfinite(f.passes["RGBA"]).all() and (~np.isinf(f.passes["Z"])).any()


def test_source_holds_no_values():
    from clbox.engine import build_source

    src = build_source(SCENE_3D.replace(**{"fractal.scale": 1.913828, "fractal.shape": "sphere(2.528)"})).source
    for number in ("2.528", "1.913828", "1.502137", "43.6028", "31.62"):
        assert number not in src
    other = build_source(SCENE_3D.replace(**{"fractal.scale": 2.2, "fractal.shape": "sphere(3.1)",
                                             "camera.fov": 30.0})).source
    assert other == src
