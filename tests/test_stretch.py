"""One shape inversion's true stretch (docs/distance-estimate.md): the closed form of its Jacobian's norm,
(rho^2 / r^2)(k + sqrt(1 + k^2)) with k = |grad_S ln rho|, and the inner ratio branch's, against the
largest singular value of a central-difference Jacobian of the float64 map itself, in 2D, 3D and 4D;
and the largest stretch of the shapes the derivation names (a cube 3.146, a square 2.414, a tesseract
3.732, an ellipse a/b)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.dsl import compile_shape
from clbox.shapes import stretch as st
from clbox.shapes.reference import rho_reference

SHAPES = [("cube(1)", 2), ("ellipse(3, 1)", 2), ("polygon(5, 1)", 2), ("superellipse(1, 1, 3)", 2),
          ("sphere(1.3)", 3), ("cube(1)", 3), ("box(1, 0.25, 1)", 3), ("ellipsoid(3, 2, 1)", 3), ("octahedron(1)", 3),
          ("rotate(octahedron(1), y=20)", 3), ("supershape3(8, 0.3, 0.3, 0.3, 1, 1)", 3), ("cube(1) | sphere(1.2)", 3),
          ("cube(1) & sphere(1.2)", 3), ("blend(sphere(1), cube(1), 0.5)", 3), ("pnorm(1, 4)", 3),
          ("cube(1)", 4), ("pnorm(1, 3)", 4), ("cell24(1)", 4)]


def _inversion(shape, dim):
    def f(p):
        r2 = np.sum(p * p, axis=1)
        return p * (rho_reference(shape, dim, p) ** 2 / r2)[:, None]
    return f


@pytest.mark.parametrize("expr, dim", SHAPES)
def test_the_closed_form_is_the_norm_of_the_inversions_jacobian(expr, dim):
    shape = compile_shape(expr, dim).shape
    rng = np.random.default_rng(7)
    p = rng.normal(size=(40, dim)) * rng.uniform(0.3, 1.5, size=(40, 1))
    scalar, true = st.inversion_norm(shape, dim, p)
    numeric = st.numeric_jacobian_norm(_inversion(shape, dim), p)
    np.testing.assert_allclose(true, numeric, rtol=2e-4)
    assert np.all(true >= scalar * (1 - 1e-9))  # the scalar rule never over-counts
    if expr.startswith("sphere"):
        np.testing.assert_allclose(true, scalar, rtol=1e-6)  # ... and is exact for a sphere
    else:
        assert (true / scalar).max() > 1.05  # ... and under-counts every other shape somewhere


@pytest.mark.parametrize("inner, outer, dim", [("cube(0.5)", "sphere(1)", 3), ("sphere(0.4)", "cube(1)", 3),
                                               ("octahedron(0.3)", "ellipsoid(2, 1, 1)", 3),
                                               ("cube(0.5)", "ellipse(2, 1)", 2)])
def test_the_inner_ratio_branch_has_its_own_closed_form(inner, outer, dim):
    i, o = compile_shape(inner, dim).shape, compile_shape(outer, dim).shape
    rng = np.random.default_rng(3)
    p = rng.normal(size=(30, dim)) * 0.2

    def g(x):
        return x * ((rho_reference(o, dim, x) / rho_reference(i, dim, x)) ** 2)[:, None]

    h, true = st.ratio_norm(i, o, dim, p)
    np.testing.assert_allclose(true, st.numeric_jacobian_norm(g, p), rtol=2e-4)
    assert np.all(true >= h * (1 - 1e-9))


@pytest.mark.parametrize("expr, dim, expected", [
    ("sphere(1)", 3, 1.0), ("cube(1)", 2, 1 + math.sqrt(2)), ("cube(1)", 3, math.sqrt(3) + math.sqrt(2)),
    ("cube(1)", 4, 2 + math.sqrt(3)), ("octahedron(1)", 3, math.sqrt(3) + math.sqrt(2)), ("ellipse(3, 1)", 2, 3.0),
    ("ellipse(1, 2)", 2, 2.0), ("ellipsoid(3, 2, 1)", 3, 3.0), ("rotate(cube(1), y=30, x=10)", 3,
                                                                   math.sqrt(3) + math.sqrt(2))])
def test_the_largest_stretch_of_the_derivations_shapes(expr, dim, expected):
    s, u = st.largest_stretch(compile_shape(expr, dim).shape, dim)
    assert abs(s - expected) < 2e-3 * expected and abs(np.linalg.norm(u) - 1) < 1e-12


def test_shape_check_prints_the_largest_stretch():
    r = CliRunner().invoke(cli, ["shape", "check", "cube(2.5)"])
    assert r.exit_code == 0, r.output
    assert "cube(h=2.5)" in r.output
    line = next(x for x in r.output.splitlines() if "largest stretch" in x)
    assert "3.146" in line and "0.318" in line  # sqrt 3 + sqrt 2, and its inverse
    sphere = CliRunner().invoke(cli, ["shape", "check", "circle(1)", "--dim", "2"])
    assert "largest stretch of one inversion: 1.000" in sphere.output and "a sphere's scalar rule is exact" in sphere.output
    missing = CliRunner().invoke(cli, ["shape", "check", "rotate(cube(1), y=$spin)"])
    assert missing.exit_code == 0 and "largest stretch" not in missing.output  # needs the parameter's value
    given = CliRunner().invoke(cli, ["shape", "check", "rotate(cube(1), y=$spin)", "--set", "spin=30"])
    assert "3.146" in given.output
