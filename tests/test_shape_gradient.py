"""The shape's gradient from the compiler (issue 22, item 1): every derivative rule (``Primitive.grad``,
and the gauge formula's forward-mode differentiation, ``clbox.codegen.derivative``) compiled to OpenCL
and run on PoCL, against central differences of the float64 NumPy references (``rho_reference``, an
independent implementation) in 2D, 3D and 4D.

A point where rho has a kink (a polytope's edge, a union's seam: the one-sided differences disagree) has
no gradient to compare, and is left out; every case must keep most of its points.
"""
from __future__ import annotations

import functools

import numpy as np
import pytest
from test_shapes_numeric import CASES, special_directions

from clbox.dsl import compile_shape
from clbox.sampling import device_gradient, device_rho, random_directions
from clbox.shapes import REGISTRY
from clbox.shapes.reference import rho_reference
from clbox.shapes.stretch import log_gradient

H = 1e-6
SCALES = (0.37, 2.5)  # the radius is 0-homogeneous: its gradient scales as 1/|q|
N_RANDOM = 1500  # random directions first, then the special ones (axes, diagonals, zeros: many kinks)


def _fd(shape, dim: int, q: np.ndarray):
    """(central differences of rho, the points where the one-sided ones disagree: kinks)."""
    f0 = rho_reference(shape, dim, q)
    fd = np.zeros_like(q)
    kink = np.zeros(len(q), dtype=bool)
    scale = f0 / np.linalg.norm(q, axis=1)
    for j in range(dim):
        e = np.zeros(dim)
        e[j] = H
        ahead, behind = rho_reference(shape, dim, q + e), rho_reference(shape, dim, q - e)
        fd[:, j] = (ahead - behind) / (2 * H)
        kink |= np.abs((ahead - f0) - (f0 - behind)) / H > 1e-4 * (np.abs(fd[:, j]) + scale)
    return f0, fd, kink | ~np.all(np.isfinite(fd), axis=1)


@functools.cache
def _points(dim: int) -> np.ndarray:
    u = np.concatenate([random_directions(N_RANDOM, dim, seed=70 + dim), special_directions(dim)])
    return np.concatenate([s * u for s in SCALES])


def _random(dim: int) -> np.ndarray:
    """Which of _points are random directions (a kink there is a shape's seam, not a chosen edge)."""
    n = len(_points(dim)) // len(SCALES)
    return (np.arange(len(_points(dim))) % n) < N_RANDOM


@functools.cache
def _measure(text: str, dim: int):
    c = compile_shape(text, dim)
    q = _points(dim)
    rho, grad = device_gradient(c, q, double=True)
    f0, fd, kink = _fd(c.shape, dim, q)
    return c, q, rho, grad, f0, fd, kink


@pytest.mark.parametrize("name,dim,text", CASES, ids=[f"{d}d-{t}" for _, d, t in CASES])
def test_the_gradient_matches_finite_differences_of_the_reference(name, dim, text):
    c, q, rho, grad, f0, fd, kink = _measure(text, dim)
    np.testing.assert_allclose(rho, f0, rtol=1e-12, err_msg=f"{text}: the rule's radius")
    smooth = ~kink
    share = smooth[_random(dim)].mean()
    assert share > 0.95, f"{text}: only {share:.0%} of the random points are smooth"
    scale = f0 / np.linalg.norm(q, axis=1)  # |grad rho| is of the order rho / |q|
    err = np.linalg.norm(grad - fd, axis=1) / (scale + np.linalg.norm(fd, axis=1))
    worst = int(np.argmax(np.where(smooth, err, 0)))
    assert err[worst] < 2e-5, (f"{text} ({dim}D) at {q[worst]}: gradient {grad[worst]}, differences "
                               f"{fd[worst]}, relative error {err[worst]:.3g}")
    assert np.percentile(err[smooth & _random(dim)], 99) < 1e-7, text


@pytest.mark.parametrize("name,dim,text", CASES[::3], ids=[f"{d}d-{t}" for _, d, t in CASES[::3]])
def test_the_float_build_agrees_with_the_double_one(name, dim, text):
    c, q, rho, grad, f0, fd, kink = _measure(text, dim)
    q32 = q.astype(np.float32).astype(np.float64)
    _, g32 = device_gradient(c, q32, double=False)
    _, g64 = device_gradient(c, q32, double=True)
    smooth = ~kink & np.all(np.isfinite(g64), axis=1)  # p < 1: an infinite gradient on the axis planes
    scale = f0 / np.linalg.norm(q, axis=1)
    with np.errstate(invalid="ignore"):
        err = np.linalg.norm(g32 - g64, axis=1) / (scale + np.linalg.norm(g64, axis=1))
    assert np.max(err[smooth]) < 1e-4, text


def test_every_shape_has_a_derivative_rule():
    missing = sorted(name for name, prim in REGISTRY.items() if prim.grad is None)
    assert not missing, f"no derivative rule: {missing}"
    covered = {compile_shape(t, d).shape.kind for _, d, t in CASES}
    assert set(REGISTRY) <= covered | {"gauge"}


@pytest.mark.parametrize("dim", [2, 3, 4])
def test_the_gradient_is_tangent_and_scales_as_one_over_the_distance(dim):
    text = {2: "rotate(squircle(1.1, 0.8), 17) | polygon(5, 1.2)", 3: "rotate(cube(1), x=10, y=20) & sphere(1.3)",
            4: "blend(cell24(0.9), pnorm(1.1, 3), 0.4)"}[dim]
    c = compile_shape(text, dim)
    u = random_directions(200, dim, seed=5)
    _, g1 = device_gradient(c, u, double=True)
    rho, g3 = device_gradient(c, 3.0 * u, double=True)
    assert np.max(np.abs(np.sum(g1 * u, axis=1))) < 1e-12 * np.max(rho)
    np.testing.assert_allclose(g3 * 3.0, g1, rtol=1e-12, atol=1e-14)
    # the tangential gradient of ln rho the stretch oracle measures on the reference
    np.testing.assert_allclose(g1 / rho[:, None], log_gradient(c.shape, dim, u), atol=1e-7)


def test_a_sphere_has_no_gradient_and_the_zero_vector_reads_zero():
    for dim in (2, 3, 4):
        c = compile_shape("scale(ball(1.3), 2)", dim)
        rho, g = device_gradient(c, np.concatenate([random_directions(50, dim), np.zeros((1, dim))]), double=True)
        assert np.all(rho == 2.6) and np.all(g == 0.0)
    rho, g = device_gradient(compile_shape("cube(1)", 3), np.zeros((1, 3)), double=True)
    assert rho[0] > 0 and np.all(g == 0.0)


# Gauge formulas with every function and operator the DSL has (each 1-homogeneous and positive): the
# forward-mode rules, including min/max/clamp's active argument and degrees in the trigonometry.
FORMULAS = [
    (2, "sqrt(x^2 + y^2) * exp(0.2 * sin(90 * x / sqrt(x^2 + y^2)))"),
    (2, "max(abs(x), abs(y), 0.8 * sqrt(x^2 + y^2)) * (1 + 0.1 * cos(45 * y / sqrt(x^2 + y^2)))"),
    (2, "pow(abs(x)^2.5 + abs(y)^2.5, 0.4) * (1.5 - 0.3 * tan(20 * x / (abs(x) + abs(y))))"),
    (3, "sqrt(x^2 + y^2 + z^2) * (1.5 + 0.2 * log(1.5 + x / sqrt(x^2 + y^2 + z^2)))"),
    (3, "min(abs(x) + abs(y) + abs(z), 1.2 * sqrt(x^2 + y^2 + z^2)) / 1.1"),
    (3, "sqrt(x^2 + y^2 + z^2) * (1 + clamp(z / sqrt(x^2 + y^2 + z^2), -0.5, 0.5) * 0.3)"),
    (4, "mix(max(abs(x), abs(y), abs(z), abs(w)), (abs(x) + abs(y) + abs(z) + abs(w)) / 2, "
        "0.4 + 0.2 * y / sqrt(x^2 + y^2 + z^2 + w^2))"),
    (4, "-(-sqrt(x^2 + y^2 + z^2 + w^2)) / (2 - 0.5 * (z / sqrt(x^2 + y^2 + z^2 + w^2))^2)"),
]


@pytest.mark.parametrize("dim,formula", FORMULAS, ids=[f for _, f in FORMULAS])
def test_gauge_formulas_differentiate_like_the_rest(dim, formula):
    text = f"gauge({formula})"
    c, q, rho, grad, f0, fd, kink = _measure(text, dim)
    np.testing.assert_allclose(device_rho(c, q, double=True), rho, rtol=1e-13)
    smooth = ~kink
    assert smooth[_random(dim)].mean() > 0.95
    scale = f0 / np.linalg.norm(q, axis=1)
    err = np.linalg.norm(grad - fd, axis=1) / (scale + np.linalg.norm(fd, axis=1))
    assert np.max(err[smooth]) < 2e-5, f"{text}: relative error {np.max(err[smooth]):.3g}"


def test_a_formula_with_numbers_from_params_reads_them_in_order():
    c = compile_shape("gauge(max(abs(x) / $a, abs(y) / $b, abs(z) * $c))", 3)
    q = random_directions(300, 3, seed=2)
    params = {"a": 0.7, "b": 1.3, "c": 0.9}
    rho, g = device_gradient(c, q, params, double=True)
    f0 = rho_reference(c.shape, 3, q, params)
    np.testing.assert_allclose(rho, f0, rtol=1e-13)
    box = compile_shape("box(0.7, 1.3, 1.1111111111111112)", 3)
    np.testing.assert_allclose(g, device_gradient(box, q, double=True)[1], rtol=1e-10, atol=1e-13)


def test_every_function_of_the_language_has_a_derivative_rule():
    from clbox.codegen.derivative import DIFFERENTIABLE
    from clbox.ir.funcs import FUNCS

    assert set(FUNCS) == DIFFERENTIABLE  # a new function needs its rule in codegen.derivative
