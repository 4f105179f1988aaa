"""The kernels' fold iteration, escape time and DE against the float64 NumPy oracle
(clbox.engine.reference), which is written independently from the math."""
from __future__ import annotations

import numpy as np
import pytest
from _support import assert_2d_iterations_match

from clbox.engine import reference as ref
from clbox.scene import Fractal, RenderSettings, Scene, Slice, View


def _need_fp64(renderer):
    if not renderer.runtime.has_fp64:
        pytest.skip("the OpenCL device has no fp64")


FIG3A = Scene(fractal=Fractal(dim=2, scale=-1.446541, fold=0.9479554, iterations=7, bailout=4.786,
                              shape="square(0.7818)", min_shape="circle(0.3127)",
                              min_scale="0.7818182^2/0.3127413^2", z1=-0.3583618, z2=0.1535836),
              view=View(center=(0.0476488, -0.01421), width=4.4982),
              render=RenderSettings(width=64, height=64, precision="double"))
# 3b-like: a blended inversion shape, a diamond min shape scaled by the ratio, z factors, a rotation,
# a Juliabox variant and an off-centre shape.
FIG3B = FIG3A.replace(**{"fractal.shape": "blend(circle(0.4883721), square(0.4883721), 0.6)",
                         "fractal.min_shape": "diamond(0.45)", "fractal.min_scale": "ratio",
                         "fractal.scale": -1.666667, "fractal.fold": 0.8550186, "fractal.z1": -0.3556485,
                         "fractal.z2": 0.5439331, "fractal.rotation_angle": 12.0, "fractal.min_center": (0.03, -0.02),
                         "view.center": (0.0, -0.0041119), "view.width": 3.99})
JULIA2D = FIG3A.replace(**{"fractal.kind": "juliabox", "fractal.julia": (0.31, -0.12),
                           "fractal.shape_center": (0.05, 0.0), "shading2d.pre_iterations": 0})


@pytest.mark.parametrize("scene", [FIG3A, FIG3B, JULIA2D], ids=["fig3a", "fig3b", "julia"])
def test_2d_iterations_match_numpy(renderer, scene):
    _need_fp64(renderer)
    assert_2d_iterations_match(renderer, scene)


def test_2d_float_mostly_matches(renderer):
    scene = FIG3A.replace(**{"render.precision": "float"})
    got = renderer.render(scene, passes=("iterations",)).passes["iterations"]
    assert np.mean(got == ref.iterations_2d(scene)) >= 0.97


SPHERE = Scene(fractal=Fractal(dim=3, shape="sphere(2.528)"), render=RenderSettings(precision="double"))
CUBE = Scene(fractal=Fractal(dim=3, shape="cube(2.528)", rotation_angle=17.0, rotation_axis=(1.0, 0.3, 0.2)),
             render=RenderSettings(precision="double"))
CUBE_CONST = CUBE.replace(**{"fractal.min_scale": "2.528^2/1.502137^2", "fractal.rotation_angle": 0.0,
                             "fractal.shape_center": (0.1, 0.0, -0.05)})
HYPERCUBE = Scene(fractal=Fractal(dim=4, iterations=20, scale=1.948454, shape="hypercube(2.528)",
                                  shape_center=(0, 0, 0, 0.1895425), min_shape="hypercube(1.709459)",
                                  min_scale=2.187),
                  slice=Slice(w=0.6182213, xw=12.0, zw=-7.0), render=RenderSettings(precision="double"))
JULIA4 = HYPERCUBE.replace(**{"fractal.kind": "juliabox", "fractal.julia": (0.3, 0.1, -0.2, 0.05),
                              "fractal.min_scale": "ratio", "fractal.min_factor": 0.9})


def _points(scene, n=3000, seed=7):
    """Points near the camera (the interior the presets look at) and across the whole box."""
    rng = np.random.default_rng(seed)
    eye = np.asarray(scene.camera.eye)
    near = eye + rng.normal(scale=0.4, size=(n // 2, 3))
    wide = rng.uniform(-3.5, 3.5, size=(n - n // 2, 3))
    return np.concatenate([near, wide])


@pytest.mark.parametrize("scene", [SPHERE, CUBE, CUBE_CONST, HYPERCUBE, JULIA4],
                         ids=["sphere", "cube-rotated", "cube-const", "hypercube4d", "julia4d"])
def test_de_matches_numpy(renderer, scene):
    _need_fp64(renderer)
    pts = _points(scene)
    got = renderer.de_points(scene, pts)
    de, iters, trap = ref.Fold(scene).de(ref.lift(scene, pts))
    same = got[:, 1] == iters
    assert same.mean() >= 0.99, f"escape iterations agree on only {same.mean():.4f}"
    assert len(np.unique(iters)) > 3
    err = np.abs(got[same, 0] - de[same]) / (1 + np.abs(de[same]))
    assert np.quantile(err, 0.99) < 1e-9 and np.isfinite(got).all()
    assert np.allclose(got[:, 2:], trap, rtol=1e-9, atol=1e-12)
    # float: the same numbers to single precision on all but a few chaotic points
    fl = renderer.de_points(scene.replace(**{"render.precision": "float"}), pts)
    ok = fl[:, 1] == iters
    assert ok.mean() >= 0.95
    rel = np.abs(fl[ok, 0] - de[ok]) / (1e-3 + np.abs(de[ok]))
    assert np.median(rel) < 1e-4


def test_de_guards_zero(renderer):
    # q = 0 at the centre: inside the min shape here, but also with the min shape elsewhere
    s = CUBE.replace(**{"fractal.min_center": (2.0, 2.0, 2.0), "fractal.min_shape": "sphere(0.1)",
                        "render.precision": "float"})
    got = renderer.de_points(s, np.zeros((1, 3)))
    assert np.isfinite(got).all()
