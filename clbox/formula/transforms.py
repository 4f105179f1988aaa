"""One registry entry per transform of a formula's iteration: its parameters, shapes, dimensions, dr rule
and float64 NumPy reference (docs/formulas.md).

A formula is a pipeline of transforms applied to the iterate z each iteration (``clbox.formula``);
the running derivative dr follows each transform's rule, its Lipschitz factor where it has one. The
reference here is the oracle generated kernels will be tested against, written from the maps (shared
reference, formulas-and-de.md, sections 1 and 5), vectorised over points.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .. import ir
from ..shapes.combinators import PLANES
from ..shapes.reference import rho_reference
from ..shapes.registry import ALL_DIMS, ParamSpec

AXES = "xyzw"


@dataclass
class State:
    """The iterate of N points: z (N, dim), dr (N,), c (N, dim) (the point, or a Julia constant)."""

    z: np.ndarray
    dr: np.ndarray
    c: np.ndarray


@dataclass(frozen=True)
class Transform:
    """One transform: ``apply(state, values, shapes, dim)`` updates the state in place (values: the
    scalar parameters by name, shapes: the shape arguments' checked IR)."""

    name: str
    doc: str
    dr: str  # the dr rule, in words (printed by ``clbox formula check``)
    bound: str  # "exact" (conformal), "bound" (a Lipschitz bound), "scalar" (a bound for spheres only)
    apply: Callable[..., None]
    params: tuple[ParamSpec, ...] = ()
    shapes: tuple[str, ...] = ()  # the shape arguments, positional before the numbers
    dims: frozenset[int] = ALL_DIMS
    axis_params: bool = False  # takes per-axis keywords x, y, z, w (a vector; the first number fills them)
    choices: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # keyword -> allowed names
    planes: bool = False  # takes an angle keyword per rotation plane of the dimension (shapes.combinators.PLANES)
    structural: tuple[str, ...] = ()  # parameters that change the code, not a value: literals only
    optional: tuple[str, ...] = ()  # keywords without a default (read where given), e.g. tile's ox=
    check: Callable[[Mapping, int], str | None] | None = None  # (its scalar IR by name, dim) -> what is wrong

    def keywords(self, dim: int) -> set[str]:
        """The keywords a call may give: its parameters', and the axes' or the planes' where it takes them."""
        out = {p.name for p in self.params}
        if self.axis_params:
            out |= set(AXES[:dim]) | ({f"m{a}" for a in AXES[:dim]} if self.shapes else set())
        if self.planes:
            out |= {name for name, _ in PLANES[dim]}
        return out | {k for k in self.optional if k[-1] in AXES[:dim]}

    def signature(self, dim: int) -> str:
        parts = list(self.shapes) + [p.describe() if p.default is not None or p.name not in self.choices
                                     else f"{p.name} = {' | '.join(self.choices[p.name])} | a number"
                                     for p in self.params]
        if self.axis_params:
            parts.append(", ".join(f"{a}=" for a in AXES[:dim]) + (
                ", " + ", ".join(f"m{a}=" for a in AXES[:dim]) if self.shapes else ""))
        if self.planes:
            parts.append(", ".join(f"{name}=" for name, _ in PLANES[dim]))
        if self.optional:
            parts.append(", ".join(f"{k}=" for k in self.optional if k[-1] in AXES[:dim]))
        return f"{self.name}({', '.join(parts)})"


TRANSFORMS: dict[str, Transform] = {}


def register(t: Transform) -> Transform:
    if t.name in TRANSFORMS:
        raise ValueError(f"transform {t.name!r} registered twice")
    TRANSFORMS[t.name] = t
    return t


def axis_vector(values: Mapping[str, float], dim: int, fill: float) -> np.ndarray:
    """The per-axis keywords x, y, z, w of a transform, ``fill`` where not given."""
    return np.array([values.get(a, fill) for a in AXES[:dim]], dtype=np.float64)


def unit_normal(values: Mapping[str, float], dim: int) -> np.ndarray:
    """A plane's normal from the axis keywords, normalised (planefold, mirror; their packing in P too)."""
    n = axis_vector(values, dim, 0.0)
    return n / np.linalg.norm(n)


def _rho(shape, dim: int, q: np.ndarray) -> np.ndarray:
    r = rho_reference(shape.shape, dim, q, shape.params_values)
    return np.where(np.isfinite(r) & (r > 0), r, 1.0)


# -- the transforms -----------------------------------------------------------------------------------
def _boxfold(s: State, v, shapes, dim):
    F = axis_vector(v, dim, v["F"])
    s.z = np.where(s.z > F, 2 * F - s.z, np.where(s.z < -F, -2 * F - s.z, s.z))


register(Transform(
    "boxfold", "the box fold: each coordinate beyond +-F reflected back (per axis with x=, y=, ...)",
    "dr unchanged (a reflection: 1)", "exact", _boxfold,
    params=(ParamSpec("F", default=1.0, lo=0.0, doc="the folding limit"),), axis_params=True))


def _absfold(s: State, v, shapes, dim):
    s.z = np.abs(s.z)


register(Transform("absfold", "z_i <- |z_i| on every axis (the mirror of every coordinate plane)",
                   "dr unchanged (1)", "exact", _absfold))


def _sortfold(s: State, v, shapes, dim):
    s.z = -np.sort(-s.z, axis=1)


register(Transform("sortfold", "the coordinates sorted, largest first (x >= y >= z: the octahedral fold)",
                   "dr unchanged (1)", "exact", _sortfold))


def _planefold(s: State, v, shapes, dim):
    n = unit_normal(v, dim)
    t = s.z @ n - v["d"]
    s.z = np.where((t < 0)[:, None], s.z - 2 * t[:, None] * n, s.z)


def _needs_axes(what: str, example: str):
    def check(scalars, dim):
        if not any(a in scalars for a in AXES[:dim]):
            return f"{what}: x=, y=, ... (e.g. {example})"
        return None
    return check


def _normal_check(name: str, example: str):
    """A plane's normal: at least one axis keyword, and not a constant zero vector (it is normalised)."""
    needs = _needs_axes(f"{name} needs the plane's normal", example)

    def check(scalars, dim):
        given = [scalars[a] for a in AXES[:dim] if a in scalars]
        if given and all(isinstance(e, ir.Const) and e.value == 0 for e in given):
            return f"{name}: the plane's normal is zero (give a direction, e.g. {example})"
        return needs(scalars, dim)
    return check


register(Transform(
    "planefold", "if z . n < d, z reflected in the plane z . n = d (n the axis keywords, normalised)",
    "dr unchanged (1)", "exact", _planefold, params=(ParamSpec("d", default=0.0, doc="the plane's offset"),),
    axis_params=True, check=_normal_check("planefold", "planefold(x=1, y=-1)")))


def _mirror(s: State, v, shapes, dim):
    n = unit_normal(v, dim)
    s.z = s.z - 2 * (s.z @ n)[:, None] * n


register(Transform(
    "mirror", "z reflected in the plane through the origin normal to n (n the axis keywords, normalised), "
              "unconditionally: mirror(y=1) is (x, y) <- (x, -y), the 2D Kleinian's conjugation",
    "dr unchanged (a reflection: 1)", "exact", _mirror, axis_params=True,
    check=_normal_check("mirror", "mirror(y=1)")))


def _rotate(s: State, v, shapes, dim):
    z = s.z.copy()
    for name, (i, j) in PLANES[dim]:
        a = math.radians(v.get(name, 0.0))
        c, sn = math.cos(a), math.sin(a)
        zi, zj = z[:, i].copy(), z[:, j].copy()
        z[:, i], z[:, j] = c * zi - sn * zj, sn * zi + c * zj
    s.z = z


register(Transform(
    "rotate", "a rotation, plane by plane in degrees (2D a=; 3D x=, y=, z= about those axes; 4D xy= ... zw=)",
    "dr unchanged (1)", "exact", _rotate, planes=True))


def _turn(s: State, v, shapes, dim):
    a = math.radians(v["angle"])
    if dim == 2:
        m = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    else:
        k = axis_vector(v, 3, 1.0)
        k = k / np.linalg.norm(k)
        # Rodrigues: v cos a + (k x v) sin a + k (k . v)(1 - cos a), as a matrix
        cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        m = math.cos(a) * np.eye(3) + math.sin(a) * cross + (1 - math.cos(a)) * np.outer(k, k)
    s.z = s.z @ m.T


register(Transform(
    "turn", "a rotation by angle degrees about the axis (x=, y=, z=; default (1, 1, 1)) in 3D, in the plane "
            "in 2D (the paper's fold rotation, fractal.rotation_angle and rotation_axis)",
    "dr unchanged (1)", "exact", _turn, params=(ParamSpec("angle", default=0.0, doc="degrees"),),
    dims=frozenset({2, 3}), axis_params=True))


def _translate(s: State, v, shapes, dim):
    s.z = s.z + axis_vector(v, dim, 0.0)


register(Transform("translate", "z <- z + t (t the axis keywords)", "dr unchanged (1)", "exact", _translate,
                   axis_params=True))


def _scale(s: State, v, shapes, dim):
    C = axis_vector(v, dim, 0.0)
    s.z = v["S"] * (s.z - C) + C
    s.dr = s.dr * abs(v["S"])


register(Transform("scale", "z <- S (z - C) + C (C the axis keywords, default the origin)", "dr <- |S| dr",
                   "exact", _scale, params=(ParamSpec("S", default=2.0, doc="the scale"),), axis_params=True))


def _addc(s: State, v, shapes, dim):
    c = s.c[:, [1, 0, *range(2, dim)]] if v["swap"] else s.c
    s.z = s.z + v["k"] * c
    s.dr = s.dr + v["dr"]


register(Transform(
    "addc", "z <- z + k c: c the point (Mandelbrot type) or the scene's Julia constant (swap=1: with c_x and c_y "
            "swapped, as Amazing Surf adds it)",
    "dr <- dr + dr= (1 for c the point: d(kc)/dp = k, so |k| is the bound; the paper's kernels add 1 "
    "for a Julia constant too)", "bound", _addc,
    params=(ParamSpec("k", default=1.0, doc="the factor of c"),
            ParamSpec("dr", default=1.0, lo=0.0, doc="added to dr (1: c the point)"),
            ParamSpec("swap", default=0.0, lo=0.0, hi=1.0, integer=True, doc="1: c_x and c_y swapped")),
    structural=("swap",)))


def _spherefold(s: State, v, shapes, dim):
    m2, f2 = v["min"] ** 2, v["fixed"] ** 2
    r2 = np.sum(s.z * s.z, axis=1)
    k = np.where(r2 < m2, f2 / m2, np.where(r2 < f2, f2 / np.maximum(r2, 1e-280), 1.0))
    s.z = s.z * k[:, None]
    s.dr = s.dr * k


register(Transform(
    "spherefold", "the Mandelbox sphere fold: inside min scaled by fixed^2/min^2, inside fixed inverted",
    "dr <- dr x the same factor (conformal: exact)", "exact", _spherefold,
    params=(ParamSpec("min", default=0.5, lo=0.0, lo_open=True, doc="the inner radius"),
            ParamSpec("fixed", default=1.0, lo=0.0, lo_open=True, doc="the inversion radius"))))


def _shapefold(s: State, v, shapes, dim):
    big, small = shapes
    q = s.z - axis_vector(v, dim, 0.0)
    qm = s.z - np.array([v.get(f"m{a}", 0.0) for a in AXES[:dim]])
    r2, m2 = np.sum(q * q, axis=1), np.sum(qm * qm, axis=1)
    I2, K2 = _rho(big, dim, q) ** 2, _rho(small, dim, qm) ** 2
    inside_min = m2 < K2
    inv = ~inside_min & (r2 < I2)
    inner = v.get("inner")
    k_min = (I2 / K2 if inner is None else inner) * v["factor"]
    k = np.where(inside_min, k_min, np.where(inv, I2 / np.maximum(r2, 1e-280), 1.0))
    s.z = q * k[:, None] + axis_vector(v, dim, 0.0)
    s.dr = s.dr * k


register(Transform(
    "shapefold", "the paper's spherefold with shape inversion: inside the min shape K scaled by inner (or "
                 "|I|^2/|K|^2, inner=ratio), inside I inverted in it (z |I|^2 / r^2); I's centre the axis "
                 "keywords, K's mx=, my=, ...",
    "dr <- dr x the same scalar (a bound for spheres only: clbox shape check gives a shape's stretch)",
    "scalar", _shapefold, shapes=("I", "K"),
    params=(ParamSpec("inner", default=None, doc="the inner factor, or ratio (|I|^2/|K|^2)"),
            ParamSpec("factor", default=1.0, doc="the inner factor's multiplier (min_factor)")),
    axis_params=True, choices={"inner": ("ratio",)}))


def _shapeinvert(s: State, v, shapes, dim):
    (shape,) = shapes
    r2 = np.sum(s.z * s.z, axis=1)
    k = _rho(shape, dim, s.z) ** 2 / np.maximum(r2, 1e-280)
    if v["inside"]:
        k = np.maximum(k, 1.0)
    s.z = s.z * k[:, None]
    s.dr = s.dr * k


register(Transform(
    "shapeinvert", "inversion in the shape I, unconditional (z |I|^2 / r^2), or inside I only (inside=1: "
                   "the pseudo-Kleinian's and the Apollonian's max(|I|^2/r^2, 1))",
    "dr <- dr x |I|^2/r^2 (a bound for spheres only)", "scalar", _shapeinvert, shapes=("I",),
    params=(ParamSpec("inside", default=0.0, lo=0.0, hi=1.0, integer=True, doc="1: only inside I"),)))


def _wrap(s: State, v, shapes, dim):
    a = v["period"]
    s.z = s.z - a * np.floor(s.z / a + 0.5)


register(Transform("wrap", "z_i wrapped into [-period/2, period/2) (a tiling: Apollonian, Kleinian)",
                   "dr unchanged (1)", "exact", _wrap,
                   params=(ParamSpec("period", default=2.0, lo=0.0, lo_open=True, doc="the tile's size"),)))


def _tile(s: State, v, shapes, dim):
    z = s.z.copy()
    for i, a in enumerate(AXES[:dim]):
        if a in v:  # the axes given a period
            period = v[a]
            o = v.get(f"o{a}", -0.5 * period)
            z[:, i] = o + ((z[:, i] - o) - period * np.floor((z[:, i] - o) / period))
    s.z = z


def _tile_check(scalars, dim):
    missing = _needs_axes("tile needs a period on at least one axis", "tile(x=2, z=2)")(scalars, dim)
    bad = [a for a in AXES[:dim] if isinstance(e := scalars.get(a), ir.Const) and e.value <= 0]
    return missing or (f"tile: the {bad[0]} period must be > 0" if bad else None)


register(Transform(
    "tile", "each axis given a period (x=, y=, ...; the others not tiled) wrapped into [o, o + period) (ox=, oy=, "
            "...; default -period/2): a box tiling with its own sizes and origin (the Kleinian's)",
    "dr unchanged (1)", "exact", _tile, axis_params=True, optional=tuple(f"o{a}" for a in AXES), check=_tile_check))


def _kleinturn(s: State, v, shapes, dim):
    a, b, sx = v["a"], v["b"], v["s"]
    x, y = s.z[:, 0], s.z[:, 1]
    line = a * (0.5 + 0.2 * np.sin(math.copysign(math.pi, b) * (0.5 * b + x) / sx))
    turned = np.column_stack([-b - x, a - y, *([-s.z[:, 2]] if dim == 3 else [])])
    s.z = np.where((y >= line)[:, None], turned, s.z)


register(Transform(
    "kleinturn", "Jos Leys' Kleinian step: above the line y = a (0.5 + 0.2 sin(pi sign(b) (b/2 + x) / s)) the half "
                 "turn about (-b/2, a/2) (x, y, z) <- (-b - x, a - y, -z); in 2D (x, y) <- (-b - x, a - y), the "
                 "3D map's plane z = 0",
    "dr unchanged (an isometry: 1)", "exact", _kleinturn, dims=frozenset({2, 3}),
    params=(ParamSpec("a", default=1.9, doc="the Kleinian's a (folding value)"),
            ParamSpec("b", default=0.073043, doc="its b (offset)"),
            ParamSpec("s", default=1.0, lo=0.0, lo_open=True, doc="the x box size"))))


def _mandalayfold(s: State, v, shapes, dim):
    fo, g, zt = v["fo"], v["g"], v["zT"]
    x, y, z = s.z[:, 0], s.z[:, 1], s.z[:, 2]
    fx = x - 2 * fo
    px, py, pz = fo - np.abs(x - fo), fo - np.abs(y - fo), zt + z
    corner = (fx > 0) & (fx > y)
    top = corner & (fx > g + y)
    edge = corner & ~top
    px = np.where(top, px + g, np.where(edge, -y, px))
    py = np.where(top, fo - np.abs(y + g - fo), np.where(edge, fo - np.abs(x - 3 * fo), py))
    s.z = np.column_stack([px, py, pz])


register(Transform(
    "mandalayfold", "DarkBeam's Mandalay fold in its KIFS form (after absfold and sortfold): x, y <- fo - |x, y - fo|, "
                    "z <- zT + z; where x - 2 fo > max(0, y), the top (x + g, fo - |y + g - fo|) or, nearer the "
                    "diagonal, the edge (-y, fo - |x - 3 fo|)",
    "dr unchanged (piecewise an isometry: 1)", "exact", _mandalayfold, dims=frozenset({3}),
    params=(ParamSpec("fo", default=1.0, doc="the fold's offset"), ParamSpec("g", default=1.0, doc="the top's offset"),
            ParamSpec("zT", default=0.0, doc="added to z"))))


# -- the final distance estimates ---------------------------------------------------------------------
@dataclass(frozen=True)
class Final:
    name: str
    doc: str
    de: Callable[[np.ndarray, np.ndarray, Mapping[str, float], int], np.ndarray]  # (z, dr, values, N)
    params: tuple[ParamSpec, ...] = ()
    # what the family must do for this estimate to mean anything: sets of transform names, one of each
    # set present (e.g. Rrrola's Mandelbox DE needs a scale and a sphere or shape fold), and why
    needs: tuple[tuple[frozenset[str], str], ...] = ()

    def problem(self, names: set[str]) -> str | None:
        """Why a formula made of these transforms cannot use this final DE, or None."""
        for one_of, why in self.needs:
            if not names & one_of:
                return (f"the final DE {self.name} needs {' or '.join(sorted(one_of))} in the formula: {why}")
        return None


FINALS: dict[str, Final] = {}


def _final(f: Final) -> Final:
    FINALS[f.name] = f
    return f


def _norm(z):
    return np.sqrt(np.sum(z * z, axis=1))


_final(Final("linear", "(r - C) / |dr|", lambda z, dr, v, n: (_norm(z) - v["C"]) / np.abs(dr),
             (ParamSpec("C", default=0.0, doc="subtracted from r (|S - 1|, or a bounding radius)"),)))
_INVERTS = frozenset({"spherefold", "shapefold", "shapeinvert"})
_final(Final("mandelbox", "(r - |S - 1|) / |dr| - |S|^(1 - N) (Rrrola's, the paper's)",
             lambda z, dr, v, n: (_norm(z) - abs(v["S"] - 1)) / np.abs(dr) - abs(v["S"]) ** (1 - n),
             (ParamSpec("S", default=2.0, doc="the formula's scale"),),
             ((frozenset({"scale"}), "its |S - 1| and |S|^(1 - N) are a Mandelbox's scale's"),
              (frozenset({"spherefold", "shapefold"}), "it is the estimate of a Mandelbox's fold"))))
_final(Final("log", "0.5 r ln r / |dr| (0 where r <= 1)",
             lambda z, dr, v, n: np.where(_norm(z) > 1, 0.5 * _norm(z) * np.log(np.maximum(_norm(z), 1.0)), 0.0)
             / np.abs(dr)))
_final(Final("apollonian", "0.25 |z_y| / |dr| (iq's)", lambda z, dr, v, n: 0.25 * np.abs(z[:, 1]) / np.abs(dr),
             needs=((_INVERTS, "the gasket is what its inversions leave of a plane's distance"),)))
_final(Final("plane", "0.5 |z_z - offset| / |dr| (Knighty's pseudo-Kleinian plane)",
             lambda z, dr, v, n: 0.5 * np.abs(z[:, 2] - v["offset"]) / np.abs(dr),
             (ParamSpec("offset", default=0.0, doc="the plane's height"),),
             ((_INVERTS, "the pseudo-Kleinian's plane is measured through its inversions"),)))
_final(Final("kleinian", "min(y, a - y, cap) / max(|dr|, 2) (Jos Leys' and Knighty's)",
             lambda z, dr, v, n: np.minimum(np.minimum(z[:, 1], v["a"] - z[:, 1]), v["cap"])
             / np.maximum(np.abs(dr), 2.0),
             (ParamSpec("a", default=1.9, doc="the Kleinian's a"), ParamSpec("cap", default=0.3, doc="the cap")),
             ((frozenset({"kleinturn"}), "it measures the slab 0 <= y <= a of Jos Leys' tiling, which kleinturn "
                                         "keeps"),)))
