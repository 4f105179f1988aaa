"""Every registered shape, compiled to OpenCL C and run on PoCL, against its float64 NumPy reference.

* For every name in ``clbox.shapes.all_names()`` (aliases included, new shapes picked up
  automatically) and every dimension it supports, with non-default values, in float32 and float64:
  the device radius agrees with ``rho_reference`` to 1e-5 / 1e-12 relative on 10,000 random
  directions plus the degenerate ones (axes, diagonals, zero and negative-zero components, near-axis
  directions, polygon vertices and edge midpoints, polytope vertices and face normals), and every
  result is finite and positive. The float32 kernel reads float32 directions, so its reference is
  evaluated at exactly those (rounded) directions: the tolerance measures the kernel's arithmetic,
  not the rounding of its input.
* Hand-computed values, the geometry claims made in the docs, out-of-range errors, and extreme
  parameters evaluated without the root guard (so a NaN or infinity in an emitter cannot hide).

``max_errors()`` returns the table of largest relative errors per shape; ``pytest -s`` prints it.
"""
from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import pytest

from clbox.dsl import compile_shape
from clbox.errors import DslError
from clbox.sampling import device_rho, random_directions, shape_source
from clbox.shapes import all_names, lookup
from clbox.shapes.reference import rho_reference

TOL = {"f32": 1e-5, "f64": 1e-12}
N_RANDOM = 10_000
PHI = (1 + math.sqrt(5)) / 2

# ---- the cases ------------------------------------------------------------------------------------
# Non-default arguments per primitive (aliases reuse their primitive's list); several sets where the
# code has distinct regimes (small / large exponents, squareness 0 and 1, many polygon sides).
LEAF_ARGS = {
    "ball": ["1.7"],
    "cube": ["0.8"],
    "cross": ["1.4"],
    "pnorm": ["1.3, 3.5", "0.9, 0.7"],
    "ellipse": ["1.3, 0.7"],
    "polygon": ["5, 1.2", "3, 0.8", "8, 1.3", "1000, 1.1"],
    "superellipse": ["1.2, 0.8, 3.5", "1.2, 0.8, 0.4", "0.9, 1.4, 40"],
    "squircle": ["1.1, 0.7", "1.3, 1", "0.9, 0", "1.2, 0.999"],
    "supershape": ["5, 0.8, 1.7, 2.3, 1.1, 0.9", "7, 2, 3, 4", "3.5, 1.5, 1, 1.2"],
    "box": ["0.7, 1.2, 1.9"],
    "ellipsoid": ["0.7, 1.2, 1.9"],
    "octahedron": ["1.3"],
    "tetrahedron": ["1.3"],
    "dodecahedron": ["1.3"],
    "icosahedron": ["1.3"],
    "supershape3": ["2.528, 4, 5, 5, 5, 4, 5, 5, 5",
                    "1.3, 3, 2, 3, 4, 5, 3, 2, 6, theta=20, phi=-35",
                    "0.8, -7, 0.7, 1.5, 2.5, 2.5, 1.2, 1, 3, theta=-100, phi=170"],
    "cell24": ["1.3"],
}

# Representative children for combinators and transforms: one of them rotated, so the child sees a
# point that is not scaled to max |component| = 1.
CHILDREN = {
    2: ["polygon(5, 1.2)", "rotate(squircle(1.1, 0.8), 17)", "supershape(5, 2, 3, 4, 1.1, 0.9)"],
    3: ["rotate(icosahedron(0.9), x=10, y=20, z=30)", "rotate(supershape3(1.1, 3, 2, 3, 4, 5, 3, 2, 6), x=25, z=-40)",
        "box(0.7, 1.2, 1.9)"],
    4: ["cell24(0.9)", "rotate(hypercube(0.8), xy=20, zw=-35)", "pnorm(1.1, 3)"],
}
GAUGE = {
    2: "sqrt(x^2 + 4*y^2) / 1.3",
    3: "max(abs(x), sqrt(y^2 + z^2)) / 0.9",
    4: "(abs(x) + abs(y) + sqrt(z^2 + w^2)) / 1.2",
}
ROTATE = {
    2: "rotate({a}, 33)",
    3: "rotate({a}, x=10, y=-70, z=125)",
    4: "rotate({a}, xy=10, xz=20, xw=-30, yz=40, yw=50, zw=-60)",
}


def _composite(kind: str, dim: int) -> list[str] | None:
    a, b, c = CHILDREN[dim]
    return {
        "union": [f"union({a}, {b})", f"({a} | {b} | {c})"],
        "intersect": [f"intersect({a}, {b})", f"({a} & {c} & {b})"],
        "blend": [f"blend({a}, {b}, 0.3)"],
        "scale": [f"scale({b}, 1.7)"],
        "rotate": [ROTATE[dim].format(a=a), ROTATE[dim].format(a=b)],
        "gauge": [f"gauge({GAUGE[dim]})"],
    }.get(kind)


def _nondefault(spec) -> str:
    """A valid value other than the default, for shapes this file has no hand-picked arguments for."""
    lo = spec.lo if spec.lo is not None else -10.0
    hi = spec.hi if spec.hi is not None else 10.0
    d = spec.default if spec.default is not None else (lo + hi) / 2
    tries = [d + 1, d - 1] if spec.integer else [d * 1.2 + 0.15, d * 0.8 - 0.15, (lo + hi) / 2]
    for v in tries:
        if spec.problem(v) is None and v != d:
            return f"{v:.6g}"
    return f"{d:.6g}"


def _auto(name: str, dim: int) -> str:
    prim, _ = lookup(name)
    shapes, scalars = [], []
    for spec in prim.params_for(dim):
        if spec.kind == "shape":
            shapes.append(CHILDREN[dim][len(shapes) % 3])
        elif spec.kind == "shapes":
            shapes.extend(CHILDREN[dim][:2])
        elif spec.kind == "formula":
            shapes.append(GAUGE[dim])
        else:
            scalars.append(f"{spec.name}={_nondefault(spec)}")
    return f"{name}({', '.join(shapes + scalars)})"


def expressions(name: str, dim: int) -> list[str]:
    prim, _ = lookup(name)
    if prim.name in LEAF_ARGS:
        return [f"{name}({args})" for args in LEAF_ARGS[prim.name]]
    return _composite(prim.name, dim) or [_auto(name, dim)]


CASES = [(name, dim, text) for name in all_names() for dim in sorted(lookup(name)[1])
         for text in expressions(name, dim)]


# ---- directions ---------------------------------------------------------------------------------

def _normalise(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@functools.cache
def special_directions(dim: int) -> np.ndarray:
    """Axes, diagonals and every {-1, 0, 1}^dim direction (also with -0.0), near-axis directions,
    directions with one zero component, and per dimension the shapes' own special directions."""
    grid = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=dim)))
    grid = _normalise(grid[np.any(grid != 0, axis=1)])
    out = [grid, -grid]  # -grid turns every zero into -0.0
    eye = np.eye(dim)
    near = []
    for i, j in itertools.permutations(range(dim), 2):
        for s, e in itertools.product((1.0, -1.0), (1e-3, -1e-6, 1e-9)):
            near.append(s * eye[i] + e * eye[j])
    out.append(_normalise(near))
    rng = np.random.default_rng(99)
    for i in range(dim):
        z = rng.normal(size=(200, dim))
        z[:, i] = 0.0
        out.append(_normalise(z))
    if dim == 2:  # vertices (k even) and edge midpoints (k odd) of n-gons with the first vertex at 0
        ang = [k * np.pi / n for n in (*range(3, 13), 1000) for k in range(2 * n)]
        out.append(np.stack([np.cos(ang), np.sin(ang)], axis=1))
    if dim == 3:  # face normals and vertices of the Platonic solids, the poles, the plane x = 0
        from clbox.shapes.solid import REF_NORMALS
        for n in REF_NORMALS.values():
            out += [n, -n]
        # icosahedron vertices: (0, +-phi, +-1) cyclic; dodecahedron: (+-1, +-1, +-1), (0, +-phi, +-1/phi) cyclic
        for a, b in ((PHI, 1.0), (PHI, 1 / PHI)):
            out.append(_normalise([p for s in itertools.product((1.0, -1.0), repeat=2)
                                   for p in ((0, s[0] * a, s[1] * b), (s[1] * b, 0, s[0] * a), (s[0] * a, s[1] * b, 0))]))
        out.append(_normalise([(0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (0.0, 1e-7, 1.0), (1e-7, 0.0, -1.0),
                               (-1.0, 0.0, 0.0), (-1.0, -0.0, 0.0), (0.0, -1.0, 1e-8)]))
    # 4D: the 24-cell's vertices (+-1, +-1, 0, 0) and facet normals (axes, diagonals) are in the grid.
    return np.concatenate(out)


@functools.cache
def directions(dim: int) -> np.ndarray:
    return np.concatenate([random_directions(N_RANDOM, dim, seed=dim), special_directions(dim)])


# ---- measurement ----------------------------------------------------------------------------------

@functools.cache
def measure(text: str, dim: int) -> dict:
    """Device vs reference for one expression: per precision the max relative error, whether all
    device values are finite and positive, and the worst direction."""
    c = compile_shape(text, dim)
    u64 = directions(dim)
    u32 = u64.astype(np.float32).astype(np.float64)
    out = {}
    for prec, u, double in (("f32", u32, False), ("f64", u64, True)):
        got = device_rho(c, u, double=double).astype(np.float64)
        ref = rho_reference(c.shape, dim, u)
        assert np.all(np.isfinite(ref) & (ref > 0)), f"reference of {text} is not finite and positive"
        ok = bool(np.all(np.isfinite(got) & (got > 0)))
        err = np.abs(got - ref) / ref
        worst = int(np.nanargmax(err)) if ok else int(np.argmax(~np.isfinite(got) | (got <= 0)))
        out[prec] = dict(err=float(np.max(err)) if ok else math.inf, ok=ok, at=u[worst], got=got[worst],
                         ref=ref[worst])
    return out


def max_errors() -> list[tuple[str, int, float, float]]:
    """(shape name, dimension, max relative error in float32, in float64) over every case."""
    rows: dict[tuple[str, int], list[float]] = {}
    for name, dim, text in CASES:
        m = measure(text, dim)
        r = rows.setdefault((name, dim), [0.0, 0.0])
        r[0] = max(r[0], m["f32"]["err"])
        r[1] = max(r[1], m["f64"]["err"])
    return [(n, d, e32, e64) for (n, d), (e32, e64) in sorted(rows.items())]


def format_table(rows) -> str:
    lines = [f"{'shape':<14} {'dim':>3} {'max rel err f32':>16} {'max rel err f64':>16}"]
    lines += [f"{n:<14} {d:>3} {e32:>16.3e} {e64:>16.3e}" for n, d, e32, e64 in rows]
    return "\n".join(lines)


@pytest.mark.parametrize("name,dim,text", CASES, ids=[f"{d}d-{t}" for _, d, t in CASES])
def test_device_matches_reference(name, dim, text):
    m = measure(text, dim)
    for prec in ("f32", "f64"):
        r = m[prec]
        where = f"{text} ({dim}D, {prec}) at direction {np.array2string(r['at'], precision=9)}: " \
                f"device {r['got']!r}, reference {r['ref']!r}"
        assert r["ok"], f"non-finite or non-positive radius: {where}"
        assert r["err"] < TOL[prec], f"relative error {r['err']:.3g} >= {TOL[prec]}: {where}"


def test_every_name_and_dimension_is_covered():
    covered = {(n, d) for n, d, _ in CASES}
    for name in all_names():
        for dim in lookup(name)[1]:
            assert (name, dim) in covered


def test_error_table():
    rows = max_errors()
    table = format_table(rows)
    print("\n" + table)  # shown with pytest -s
    assert all(e32 < TOL["f32"] and e64 < TOL["f64"] for _, _, e32, e64 in rows), table


# ---- hand-computed values -------------------------------------------------------------------------

def rho(text: str, dim: int, dirs, double: bool = True) -> np.ndarray:
    c = compile_shape(text, dim)
    return device_rho(c, _normalise(np.atleast_2d(dirs)), double=double).astype(np.float64)


def _angles(deg):
    t = np.radians(np.atleast_1d(deg))
    return np.stack([np.cos(t), np.sin(t)], axis=1)


@pytest.mark.parametrize("double", [False, True])
def test_known_values(double):
    tol = 1e-6 if not double else 1e-13
    near = functools.partial(np.testing.assert_allclose, rtol=tol)
    near(rho("polygon(4, 1)", 2, _angles([0, 90, 180, 270]), double), 1.0)
    near(rho("polygon(4, 1)", 2, _angles([45, 135, -45]), double), math.cos(math.radians(45)))
    near(rho("polygon(6, 2)", 2, _angles([30, 90, -150]), double), 2 * math.cos(math.pi / 6))
    near(rho("octahedron(1)", 3, np.vstack([np.eye(3), -np.eye(3)]), double), math.sqrt(3))
    near(rho("octahedron(1)", 3, [[1, 1, 1], [-1, 1, -1]], double), 1.0)  # inradius along a face normal
    near(rho("cube(2)", 3, [[1, 1, 1], [-1, 1, -1]], double), 2 * math.sqrt(3))
    u = random_directions(500, 2, 5)
    near(rho("squircle(1.7, 0)", 2, u, double), 1.7)
    near(rho("squircle(1.7, 0.6)", 2, np.vstack([np.eye(2), -np.eye(2)]), double), 1.7)
    # icosahedron(1): inradius 1 along a face normal. Its vertices lie along (0, +-phi, +-1) and cyclic
    # permutations (each touches the 5 faces with normals (1,1,1), (0, 1/phi, phi), ...), at the
    # circumradius sqrt(3) sqrt(1 + phi^2) / phi^2 = 1.2584..., which the dodecahedron shares.
    near(rho("icosahedron(1)", 3, [[1, 1, 1], [0, 1 / PHI, PHI], [-PHI, 0, 1 / PHI]], double), 1.0)
    r_over_h = math.sqrt(3) * math.sqrt(1 + PHI ** 2) / PHI ** 2
    near(rho("icosahedron(1)", 3, [[0, PHI, 1], [1, 0, -PHI], [-PHI, 1, 0]], double), r_over_h)
    near(rho("dodecahedron(2)", 3, [[0, 1, PHI], [-1, PHI, 0]], double), 2.0)
    near(rho("dodecahedron(2)", 3, [[1, 1, 1], [0, PHI, -1 / PHI], [1 / PHI, 0, PHI]], double), 2 * r_over_h)
    near(rho("tetrahedron(1)", 3, [[1, 1, 1], [1, -1, -1]], double), 1.0)
    near(rho("tetrahedron(1)", 3, [[-1, -1, -1], [-1, 1, 1]], double), 3.0)  # vertices at 3h
    near(rho("box(1, 2, 3)", 3, np.eye(3), double), [1, 2, 3])
    near(rho("box(1, 2, 3)", 3, [[1, 2, 3]], double), math.sqrt(14))
    near(rho("ellipsoid(1, 2, 3)", 3, np.eye(3), double), [1, 2, 3])
    near(rho("ellipse(2, 0.5)", 2, np.eye(2), double), [2, 0.5])
    near(rho("superellipse(2, 3, 1)", 2, [[2, 3]], double), math.sqrt(13) / 2)  # on |x|/2 + |y|/3 = 1
    near(rho("superellipse(1, 1, 2)", 2, u, double), 1.0)
    # Gielis with m = 4, n2 = n3 = 2, a = b = 1 is the unit circle for every n1
    near(rho("supershape(4, 3.7, 2, 2)", 2, u, double), 1.0)
    near(rho("supershape(4, 1, 1, 1)", 2, _angles([45]), double), 1 / math.sqrt(2))  # |x| + |y| = 1


@pytest.mark.parametrize("double", [False, True])
def test_cell24(double):
    """The 24-cell: vertices (+-h, +-h, 0, 0) at h*sqrt(2), facets at h; and the radial function is
    exactly the boundary of the convex hull of those 24 vertices, with facets found by brute force."""
    h = 1.3
    verts = {p for base in itertools.product((h, -h), repeat=2) for p in
             set(itertools.permutations((*base, 0.0, 0.0)))}
    verts = np.array(sorted(verts))
    assert len(verts) == 24
    tol = 1e-6 if not double else 1e-13
    np.testing.assert_allclose(rho("cell24(1.3)", 4, verts, double), h * math.sqrt(2), rtol=tol)
    np.testing.assert_allclose(rho("cell24(1.3)", 4, np.vstack([np.eye(4), -np.eye(4)]), double), h, rtol=tol)
    diag = np.array(list(itertools.product((1.0, -1.0), repeat=4)))
    np.testing.assert_allclose(rho("cell24(1.3)", 4, diag, double), h, rtol=tol)
    # Facet hyperplanes n . x = 1 through 4 vertices with every vertex on one side.
    facets = {}
    for idx in itertools.combinations(range(24), 4):
        m = verts[list(idx)]
        if abs(np.linalg.det(m)) < 1e-9:
            continue
        n = np.linalg.solve(m, np.ones(4))
        if np.all(verts @ n <= 1 + 1e-9):
            facets.setdefault(tuple(np.round(n, 9)), n)
    facets = np.array(list(facets.values()))
    assert len(facets) == 24
    np.testing.assert_allclose(1 / np.linalg.norm(facets, axis=1), h)  # inradius h
    u = random_directions(3000, 4, 11)
    p = rho("cell24(1.3)", 4, u, double)[:, None] * u
    np.testing.assert_allclose(np.max(p @ facets.T, axis=1), 1.0, rtol=tol)


def test_squircle_geometry():
    """Boundary points satisfy x^2 + y^2 - (s/r)^2 x^2 y^2 = r^2; away from the axes the paper's own
    closed form agrees; s = 1 is the square of half-side r (corner radius r*sqrt(2))."""
    u = np.concatenate([random_directions(5000, 2, 3), special_directions(2)])
    for r, s in [(1.3, 0.2), (0.7, 0.75), (2.0, 1.0)]:
        rr = rho(f"squircle({r}, {s})", 2, u)
        x, y = rr * u[:, 0], rr * u[:, 1]
        np.testing.assert_allclose(x * x + y * y - (s / r) ** 2 * x * x * y * y, r * r, rtol=1e-12)
        t = np.arctan2(u[:, 1], u[:, 0])
        k = np.abs(np.sin(2 * t))
        far = k > 0.1
        paper = r * math.sqrt(2) / (s * k[far]) * np.sqrt(1 - np.sqrt(1 - s * s * k[far] ** 2))
        np.testing.assert_allclose(rr[far], paper, rtol=1e-9)
    np.testing.assert_allclose(rho("squircle(1.3, 1)", 2, u), rho("square(1.3)", 2, u), rtol=1e-13)
    np.testing.assert_allclose(rho("squircle(1.3, 1)", 2, [[1, 1], [-1, 1]]), 1.3 * math.sqrt(2), rtol=1e-13)


def test_superellipse_and_polygon_geometry():
    u = np.concatenate([random_directions(5000, 2, 4), special_directions(2)])
    for a, b, p in [(1.2, 0.8, 3.5), (0.9, 1.4, 0.3), (1.0, 2.0, 60.0)]:
        rr = rho(f"superellipse({a}, {b}, {p})", 2, u)
        np.testing.assert_allclose(np.abs(rr * u[:, 0] / a) ** p + np.abs(rr * u[:, 1] / b) ** p, 1.0, rtol=1e-11)
    for n in (3, 5, 7, 1000):
        r = 1.1
        v = _angles(np.arange(n) * 360.0 / n)
        mid = _angles((np.arange(n) + 0.5) * 360.0 / n)
        for double, tol in ((False, 1e-6), (True, 1e-13)):
            np.testing.assert_allclose(rho(f"polygon({n}, {r})", 2, v, double), r, rtol=tol)
            np.testing.assert_allclose(rho(f"polygon({n}, {r})", 2, mid, double), r * math.cos(math.pi / n), rtol=tol)


@pytest.mark.parametrize("double", [False, True])
def test_supershape3_values(double):
    tol = 1e-6 if not double else 1e-13
    u = np.concatenate([random_directions(2000, 3, 6), special_directions(3)])
    # m1 = m2 = 0: r1 = r2 = 1, so |I| = s in every direction (any exponents, any offsets)
    np.testing.assert_allclose(rho("supershape3(1.7, 0, 0.3, 7, 2, 0, 5, 0.5, 3, theta=40, phi=-70)", 3, u, double),
                               1.7, rtol=tol)
    # m = 4 with n2 = n3 = 2 (and n5 = n6 = 2) is the unit supercircle, i.e. the sphere
    np.testing.assert_allclose(rho("supershape3(0.6, 4, 3, 2, 2, 4, 0.7, 2, 2)", 3, u, double), 0.6, rtol=tol)
    # Fig. 4c: s on the +x axis and at the poles; s * 2^0.3 on the xy diagonal (r1 = (2 * 2^-2.5)^-0.2)
    fig = "supershape3(2.528, 4, 5, 5, 5, 4, 5, 5, 5)"
    np.testing.assert_allclose(rho(fig, 3, [[1, 0, 0], [0, 0, 1], [0, 0, -1]], double), 2.528, rtol=tol)
    np.testing.assert_allclose(rho(fig, 3, [[1, 1, 0]], double), 2.528 * 2 ** 0.3, rtol=tol)
    # the reference's atan2(qy, 1e-5) on the plane x = 0: m1 = 1, n = 1 gives r1 = 1/(cos(l/4) + sin(l/4))
    l = math.atan2(1.0, 1e-5)
    got = rho("supershape3(1, 1, 1, 1, 1)", 3, [[0, 1, 0]], double)[0]
    assert got == pytest.approx(1 / (math.cos(l / 4) + math.sin(l / 4)), rel=tol)
    if double:
        assert abs(got - 1 / (math.cos(math.pi / 8) + math.sin(math.pi / 8))) > 1e-7  # the substitution shows
    # the offsets are degrees: phi = 90 at u is phi = 0 at u turned by +90 degrees about z (for u whose
    # turned longitude does not wrap past +-180: r1 is not 360-periodic for m1 = 3)
    lon = np.degrees(np.arctan2(u[:, 1], u[:, 0]))
    w = u[(lon > -179) & (lon < 89) & (np.abs(u[:, 0]) > 1e-3) & (np.abs(u[:, 1]) > 1e-3)]  # no x = 0 either
    turned = np.stack([-w[:, 1], w[:, 0], w[:, 2]], axis=1)
    shape = "supershape3(1.2, 3, 2, 3, 4, 5, 3, 2, 6, theta=15, phi={})"
    np.testing.assert_allclose(rho(shape.format(90), 3, w, double), rho(shape.format(0), 3, turned, double),
                               rtol=1e-5 if not double else 1e-12)


# ---- values out of range --------------------------------------------------------------------------

@pytest.mark.parametrize("text,dim,message", [
    ("polygon(2, 1)", 2, "polygon: n must be >= 3, got 2"),
    ("polygon(4.5, 1)", 2, "polygon: n must be a whole number, got 4.5"),
    ("polygon(1001, 1)", 2, "polygon: n must be <= 1000, got 1001"),
    ("polygon(6, 0)", 2, "polygon: r must be >= 1e-06, got 0"),
    ("cube(-1)", 3, "cube: h must be > 0, got -1"),
    ("squircle(1, 1.5)", 2, "squircle: s must be <= 1, got 1.5"),
    ("squircle(1, -0.1)", 2, "squircle: s must be >= 0, got -0.1"),
    ("ellipse(0, 1)", 2, "ellipse: a must be >= 1e-06, got 0"),
    ("ellipse(1, 2e6)", 2, "ellipse: b must be <= 1e+06, got 2e+06"),
    ("superellipse(1, 1, 0.01)", 2, "superellipse: p must be >= 0.05, got 0.01"),
    ("supershape(65)", 2, "supershape: m must be <= 64, got 65"),
    ("supershape(4, 0)", 2, "supershape: n1 must be >= 1e-06, got 0"),
    ("supershape(4, 1, 1, -2)", 2, "supershape: n3 must be >= 1e-06, got -2"),
    ("box(1, -2, 1)", 3, "box: b must be >= 1e-06, got -2"),
    ("ellipsoid(c=0)", 3, "ellipsoid: c must be >= 1e-06, got 0"),
    ("tetrahedron(0)", 3, "tetrahedron: h must be >= 1e-06, got 0"),
    ("dodecahedron(-3)", 3, "dodecahedron: h must be >= 1e-06, got -3"),
    ("icosahedron(0)", 3, "icosahedron: h must be >= 1e-06, got 0"),
    ("octahedron(0)", 3, "octahedron: h must be >= 1e-06, got 0"),
    ("supershape3(1, 25)", 3, "supershape3: m1 must be <= 20, got 25"),
    ("supershape3(1, n4=0)", 3, "supershape3: n4 must be >= 1e-06, got 0"),
    ("supershape3(theta=400)", 3, "supershape3: theta must be <= 360, got 400"),
    ("cell24(0)", 4, "cell24: h must be >= 1e-06, got 0"),
])
def test_out_of_range_values_name_the_parameter(text, dim, message):
    with pytest.raises(DslError) as info:
        compile_shape(text, dim)
    assert message in str(info.value).splitlines()[0]


def test_out_of_range_param_at_bind_time():
    from clbox.codegen import emit_shapes

    c = compile_shape("polygon($n, 1) | squircle(1, $s)", 2)
    layout = emit_shapes({"m": c}, 2).layout
    with pytest.raises(DslError, match=r"polygon: n must be a whole number, got 2.5 \(from \$n = 2.5\)"):
        layout.values({"n": 2.5, "s": 0.5})
    with pytest.raises(DslError, match=r"squircle: s must be <= 1, got 2"):
        layout.values({"n": 5, "s": 2})


# ---- extreme values, without the root guard -------------------------------------------------------

def raw_rho(text: str, dim: int, dirs: np.ndarray, double: bool) -> np.ndarray:
    """device_rho with clbox_guard removed from the entry point, so the emitter's own output shows."""
    import pyopencl as cl

    from clbox.runtime import get_runtime

    c = compile_shape(text, dim)
    source, prog = shape_source(c)
    assert "return clbox_guard(" in source
    source = source.replace("return clbox_guard(", "return (")
    rt = get_runtime()
    dtype = np.float64 if double else np.float32
    kernel = rt.kernel(rt.build(source, ("-DCLBOX_DOUBLE",) if double else (), save_as="raw"), "clbox_sample_rho")
    d = np.ascontiguousarray(dirs, dtype=dtype)
    slots = prog.layout.values({}, dtype)
    mf = cl.mem_flags
    out = np.empty(len(d), dtype=dtype)
    bufs = [cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=d),
            cl.Buffer(rt.context, mf.WRITE_ONLY, out.nbytes),
            cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=slots)]
    kernel(rt.queue, (len(d),), None, *bufs, np.int32(len(d)))
    cl.enqueue_copy(rt.queue, out, bufs[1])
    return out


EXTREMES = [
    (2, "ellipse(1e-6, 1e6)"), (2, "polygon(3, 1e-6)"), (2, "polygon(1000, 1e6)"),
    (2, "superellipse(1e-6, 1e6, 1e4)"), (2, "superellipse(1e6, 1e-6, 0.05)"), (2, "superellipse(1, 1, 1e4)"),
    (2, "squircle(1e6, 1)"), (2, "squircle(1e-6, 1)"), (2, "squircle(1, 0.9999999)"),
    (2, "supershape(64, 1e-6, 1000, 1000, 1e-6, 1e6)"), (2, "supershape(64, 1000, 1e-6, 1000, 1e6, 1e-6)"),
    (2, "supershape(0, 1e-6, 1e-6, 1e-6, 1e6, 1e6)"), (2, "supershape(33.3, 0.001, 1000, 0.5)"),
    (2, "rotate(polygon(7, 1), 1e-5)"),
    (3, "box(1e-6, 1e6, 1)"), (3, "ellipsoid(1e-6, 1e6, 1)"), (3, "tetrahedron(1e-6)"),
    (3, "dodecahedron(1e6)"), (3, "icosahedron(1e6)"), (3, "octahedron(1e-6)"),
    (3, "supershape3(1e6, 20, 1e-6, 1000, 1e-6, -20, 1000, 1e-6, 1000, theta=360, phi=-360)"),
    (3, "supershape3(1e-6, 13.7, 1000, 1e-6, 1000, 20, 1e-6, 1000, 1e-6, theta=-77, phi=200)"),
    (3, "rotate(supershape3(1, 4, 5, 5, 5, 4, 5, 5, 5), x=90)"),
    (4, "cell24(1e-6)"), (4, "cell24(1e6)"),
]


@pytest.mark.parametrize("dim,text", EXTREMES)
def test_extreme_values_stay_finite_and_positive(dim, text):
    u = np.concatenate([random_directions(2000, dim, 8), special_directions(dim)])
    for double in (False, True):
        got = raw_rho(text, dim, u, double)
        bad = ~(np.isfinite(got) & (got > 0))
        assert not bad.any(), f"{text} ({'f64' if double else 'f32'}): {got[bad][:3]} at {u[bad][:3]}"
