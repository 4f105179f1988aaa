"""The fold's squared-gauge form of the norm shapes (issue 12: the fold loop in fewer operations).

A shape in gauge form folds by g(q)^2 = |q|^2 / rho(q)^2 instead of its radius rho: for the norm
shapes no square root and one division. These tests hold the generated gauge code to the float64
reference radius (``clbox.shapes.reference``, an independent implementation) at points of every
magnitude the fold meets, and the fold's DE to the float64 reference DE.
"""
from __future__ import annotations

import numpy as np
import pytest
from test_shapes_numeric import CASES, special_directions

from clbox.dsl import compile_shape
from clbox.sampling import device_gauge2, has_gauge_form, random_directions
from clbox.scene.model import Fractal, RenderSettings, Scene, Slice
from clbox.shapes import lookup
from clbox.shapes.reference import rho_reference

GAUGE_CASES = [(n, d, t) for n, d, t in CASES if has_gauge_form(compile_shape(t, d))]
# every shape whose radius is a norm over |q| (a few min/max and products), and the combinators and
# transforms that keep that form; the ball alone keeps its constant radius (hoisted out of the loop)
EXPECTED = {"cube", "square", "hypercube", "cross", "diamond", "cell16", "box", "ellipsoid", "octahedron",
            "tetrahedron", "dodecahedron", "icosahedron", "cell24", "union", "intersect", "scale", "rotate"}
TOL = {"f32": 3e-6, "f64": 1e-13}
SCALES = (1e-3, 0.37, 1.0, 2.5, 31.0)  # inside the min shape .. at the bailout


def _points(dim: int) -> np.ndarray:
    u = np.concatenate([random_directions(300, dim, seed=40 + dim), special_directions(dim)])
    return np.concatenate([s * u for s in SCALES])


def test_the_norm_shapes_have_a_gauge_form_and_the_others_do_not():
    names = {t.split("(")[0] for _, _, t in GAUGE_CASES}
    assert EXPECTED <= names, f"no gauge form: {sorted(EXPECTED - names)}"
    for _, dim, text in CASES:
        found = lookup(text.split("(")[0].strip())
        if found is None:  # an operator expression (a | b, a & b)
            continue
        prim = found[0]
        if prim.category == "primitive":  # a combinator's form is its children's
            want = prim.gauge2 is not None and prim.name != "ball"
            assert has_gauge_form(compile_shape(text, dim)) == want, text
    assert not has_gauge_form(compile_shape("blend(cube(1), cross(2), 0.5)", 3))  # a blend of radii
    assert not has_gauge_form(compile_shape("union(cube(1), pnorm(1, 3))", 3))  # a child without one
    assert not has_gauge_form(compile_shape("scale(sphere(1), 2) | sphere(2)", 3))  # constant radius


@pytest.mark.parametrize("name,dim,text", GAUGE_CASES, ids=[f"{d}d-{t}" for _, d, t in GAUGE_CASES])
def test_gauge_matches_the_reference_radius(name, dim, text):
    checked = compile_shape(text, dim)
    q = _points(dim)
    r2 = np.sum(q * q, axis=1)
    ref = r2 / rho_reference(checked.shape, dim, q / np.sqrt(r2)[:, None]) ** 2
    for prec, double in (("f32", False), ("f64", True)):
        qq = q if double else q.astype(np.float32).astype(np.float64)
        want = ref if double else np.sum(qq * qq, axis=1) / rho_reference(
            checked.shape, dim, qq / np.sqrt(np.sum(qq * qq, axis=1))[:, None]) ** 2
        got = device_gauge2(checked, qq, double=double).astype(np.float64)
        assert np.all(np.isfinite(got) & (got > 0)), text
        err = np.abs(got - want) / want
        worst = int(np.argmax(err))
        assert err[worst] < TOL[prec], (f"{text} ({dim}D, {prec}) at {qq[worst]}: gauge^2 {got[worst]!r}, "
                                        f"reference {want[worst]!r}, relative error {err[worst]:.3g}")


def test_gauge_at_the_centre_is_zero_not_nan():
    for _, dim, text in GAUGE_CASES[:6]:
        got = device_gauge2(compile_shape(text, dim), np.zeros((1, dim)))
        assert got[0] == 0.0, text


def test_shapes_without_a_gauge_form_are_refused():
    with pytest.raises(ValueError, match="no gauge form"):
        device_gauge2(compile_shape("sphere(1)", 3), np.ones((1, 3)))


# the fold's region tests and factors in every combination of forms (kernels/mandelbox.h): gauge max,
# gauge min, both, with the constant min scale and with the ratio I^2/K^2, centres together and apart
_BASE = Scene(fractal=Fractal(dim=3, shape="cube(2.528)"), render=RenderSettings(precision="double"))
FOLDS = {
    "gauge-max-ratio": _BASE,
    "gauge-both-ratio-apart": _BASE.replace(**{"fractal.min_shape": "octahedron(0.9)",
                                              "fractal.min_center": (0.05, -0.1, 0.0)}),
    "gauge-min-ratio": _BASE.replace(**{"fractal.shape": "pnorm(2.4, 5)", "fractal.min_shape": "cube(1.1)"}),
    "gauge-both-const": _BASE.replace(**{"fractal.min_shape": "rotate(cube(1.2), y=20)",
                                        "fractal.min_scale": 2.5}),
    "gauge-4d-union": Scene(fractal=Fractal(dim=4, iterations=20, scale=1.948454,
                                            shape="hypersphere(1.342) | hypercube(2.528)",
                                            shape_center=(0, 0, 0, 0.1895425), min_shape="hypercube(1.709459)",
                                            min_scale=2.187),
                            slice=Slice(w=0.6182213, xw=12.0), render=RenderSettings(precision="double")),
}


@pytest.mark.parametrize("name", list(FOLDS))
def test_the_gauge_fold_keeps_the_float64_reference_de(name):
    """The DE the kernels compute with shapes in gauge form agrees with the float64 reference DE (the
    definition: the radius form), as tests/test_fold_reference.py holds the radius form to it."""
    from clbox.engine import Renderer
    from clbox.engine import reference as ref
    from clbox.engine.program import build_source

    scene = FOLDS[name]
    assert "CLBOX_GAUGE_" in build_source(scene).source
    renderer = Renderer(kernel="packet")
    if not renderer.runtime.has_fp64:
        pytest.skip("the device has no fp64")
    rng = np.random.default_rng(7)
    pts = np.concatenate([np.asarray(scene.camera.eye) + rng.normal(scale=0.4, size=(1500, 3)),
                          rng.uniform(-3.5, 3.5, size=(1500, 3))])
    de, iters, _ = ref.Fold(scene).de(ref.lift(scene, pts))
    for kernel in ("packet", "scalar"):
        got = Renderer(kernel=kernel).de_points(scene, pts)
        same = got[:, 1] == iters
        assert same.mean() >= 0.99, f"{kernel}: escape iterations agree on only {same.mean():.4f}"
        err = np.abs(got[same, 0] - de[same]) / (1 + np.abs(de[same]))
        assert np.quantile(err, 0.99) < 1e-9 and np.isfinite(got).all(), (kernel, np.quantile(err, 0.99))
