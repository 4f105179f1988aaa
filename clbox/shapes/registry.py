"""One registry entry per shape: its parameters, dimensions, OpenCL C emitter and float64 reference.

Adding a shape means adding one ``register(Primitive(...))`` call; the parser, checker, codegen,
Python API, documentation and tests all read from here.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence, Set
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

ALL_DIMS = frozenset({2, 3, 4})


@dataclass(frozen=True)
class ParamSpec:
    """One argument of a shape call.

    kind: 'scalar' (a number or $param expression), 'shape' (one shape), 'shapes' (one or more shapes,
    variadic), or 'formula' (a scalar expression in the coordinates x, y, z, w: gauge only).
    Bounds are checked on the value of every frame, not only on literals.
    """

    name: str
    kind: str = "scalar"
    default: float | None = None  # None: required
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False
    doc: str = ""

    def problem(self, value: float, limit: float = math.inf) -> str | None:
        """Why value is not allowed, or None. limit: the largest magnitude the build's real holds
        (FLT_MAX in a float build), beyond which the value would reach the kernel as inf."""
        if not math.isfinite(value):
            return f"{self.name} must be a finite number, got {value}"
        if abs(value) > limit:
            return overflow_problem(self.name, value, limit)
        if self.integer and value != math.floor(value):
            return f"{self.name} must be a whole number, got {_fmt(value)}"
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            return f"{self.name} must be {'>' if self.lo_open else '>='} {_fmt(self.lo)}, got {_fmt(value)}"
        if self.hi is not None and (value > self.hi or (self.hi_open and value == self.hi)):
            return f"{self.name} must be {'<' if self.hi_open else '<='} {_fmt(self.hi)}, got {_fmt(value)}"
        return None

    def describe(self) -> str:
        rng = ""
        if self.lo is not None or self.hi is not None:
            lo = "-inf" if self.lo is None else _fmt(self.lo)
            hi = "inf" if self.hi is None else _fmt(self.hi)
            opening = "(" if self.lo_open or self.lo is None else "["
            closing = ")" if self.hi_open or self.hi is None else "]"
            rng = f" in {opening}{lo}, {hi}{closing}"
        dflt = "" if self.default is None else f" = {_fmt(self.default)}"
        return f"{self.name}{dflt}{rng}"


def _fmt(v: float) -> str:
    return f"{v:g}"


def overflow_problem(name: str, value: float, limit: float) -> str:
    """Why value cannot go into a build whose largest real is limit (it would become inf there)."""
    if limit < np.finfo(np.float64).max:
        return (f"{name} is {_fmt(value)}, too large for a float build (at most {_fmt(limit)} in "
                f"magnitude); render in double precision for larger values")
    return f"{name} is {_fmt(value)}, too large for a double build"


class EmitContext(Protocol):
    """What an emitter may use: never user text, only slots, children and helper calls.

    Emitted code is lane-wise (kernels/clbox_common.h): the point ``q`` is a ``vec_t`` (a struct of
    ``lane_t`` components .x .y ...), results are ``lane_t``; slots are ``real`` scalars. Use the
    ``v_*`` point helpers and ``L_*`` lane helpers (L_MAX, L_SQRT, L_SEL, ...), not OpenCL builtins,
    so the same text builds the scalar and the packet kernels."""

    dim: int
    vec: str  # the C type of a point: "vec_t"

    def slot(self, i: int) -> str: ...  # C expression reading packed slot i of this node (a real)
    def lane(self, expr: str) -> str: ...  # a real C expression widened to lane_t
    def child(self, j: int, q: str = "q") -> str: ...  # C expression: radius of child j at point q
    # (in a gauge2 emitter: the squared gauge of child j at point q)
    def children(self) -> int: ...
    def formula(self, q: str = "q") -> str: ...  # gauge: C expression of the formula at point q
    # gradient emitters only: a call returning child j's radius at point q and setting the vec_t
    # variable g (declared by the caller) to its gradient there
    def dchild(self, j: int, q: str, g: str) -> str: ...
    def formula_grad(self, q: str = "q") -> tuple[str, str, str]: ...  # gauge: (statements, value, gradient)


@dataclass(frozen=True)
class Primitive:
    """A shape. ``emit`` returns C statements over ``q`` (this node's point, never zero) that
    ``return`` the radial distance rho(q/|q|). ``reference`` computes the same in float64 NumPy from
    the user-facing values (not the packed slots), so the two are independent implementations.

    ``gauge2`` (optional) returns the same shape as its squared gauge g(q)^2, g = |q| / rho(q), for any
    point q (not made unit): the fold needs only I^2/|q|^2 = 1/g^2 and the test |q| < I, i.e. g^2 < 1,
    and for the norm shapes (cube: g = max|q_i|/h) that is a few min/max and one multiply where the
    radius form needs |q| (a square root) and a division, both on the fold loop's critical path.

    ``grad`` (the derivative rule) returns C statements that ``return`` rho(q), as ``emit`` does, and
    set ``*g`` to the gradient of rho at q (a ``vec_t``): rho is 0-homogeneous, so the gradient is
    tangent to the sphere. Combinators take their active branch's gradient (``ctx.dchild``). The
    renderer's ``de = "stretch"`` folds dr by the true stretch this gradient gives
    (docs/distance-estimate.md); tests/test_shape_gradient.py holds every rule to finite differences
    of ``reference``."""

    name: str
    params: Callable[[int], Sequence[ParamSpec]] | Sequence[ParamSpec]
    emit: Callable[[EmitContext], str]
    reference: Callable[..., np.ndarray]  # (q (N,dim), values tuple, kids list[callable], dim) -> (N,)
    dims: frozenset[int] = ALL_DIMS
    pack: Callable[[int, tuple[float, ...]], Sequence[float]] | None = None  # values -> slot values
    nslots: Callable[[int], int] | None = None
    doc: str = ""
    category: str = "primitive"  # primitive | combinator | transform
    aliases: dict[str, Set[int]] = field(default_factory=dict)  # name -> dims it is valid in
    gauge2: Callable[[EmitContext], str] | None = None  # C statements returning g(q)^2 (see above)
    grad: Callable[[EmitContext], str] | None = None  # C statements returning rho, setting *g (see above)

    def params_for(self, dim: int) -> tuple[ParamSpec, ...]:
        return tuple(self.params(dim) if callable(self.params) else self.params)

    def scalar_params(self, dim: int) -> tuple[ParamSpec, ...]:
        return tuple(p for p in self.params_for(dim) if p.kind == "scalar")

    def slot_count(self, dim: int) -> int:
        if self.nslots is not None:
            return self.nslots(dim)
        return len(self.scalar_params(dim))

    def packed(self, dim: int, values: tuple[float, ...]) -> list[float]:
        return list(self.pack(dim, values)) if self.pack else list(values)

    def signature(self, dim: int) -> str:
        parts = []
        for p in self.params_for(dim):
            parts.append({"shape": p.name, "shapes": "a, b, ...", "formula": "g(x, y, ...)"}.get(p.kind)
                         or p.describe())
        return f"{self.name}({', '.join(parts)})"


REGISTRY: dict[str, Primitive] = {}
ALIASES: dict[str, tuple[str, frozenset[int]]] = {}


def register(prim: Primitive) -> Primitive:
    if prim.name in REGISTRY or prim.name in ALIASES:
        raise ValueError(f"shape {prim.name} registered twice")
    REGISTRY[prim.name] = prim
    for alias, dims in prim.aliases.items():
        ALIASES[alias] = (prim.name, frozenset(dims))
    return prim


def lookup(name: str) -> tuple[Primitive, frozenset[int]] | None:
    """The primitive a name denotes and the dimensions the name is valid in."""
    if name in REGISTRY:
        p = REGISTRY[name]
        return p, p.dims
    if name in ALIASES:
        kind, dims = ALIASES[name]
        return REGISTRY[kind], dims
    return None


def inv(slot: str) -> str:
    """1/slot as a lane (loop-invariant: the compiler hoists it out of the fold loop)."""
    return f"L((real)1 / {slot})"


def inv2(slot: str) -> str:
    """1/slot^2 as a lane (loop-invariant)."""
    return f"L((real)1 / ({slot} * {slot}))"


def squared(expr: str) -> str:
    """C statements returning the square of a gauge expression."""
    return f"lane_t g = {expr}; return g * g;"


def argmax_terms(terms: Sequence[tuple[str, str]], out: str = "d", grad: str = "gd") -> str:
    """C statements declaring ``lane_t out`` = the largest of the terms' values and ``vec_t grad`` = the
    gradient of the first term that attains it: the derivative rule of a max (an edge or corner of a
    polytope is a kink; either face's gradient is a one-sided one). terms: (value, gradient) C texts."""
    body = f"lane_t {out} = {terms[0][0]}; vec_t {grad} = {terms[0][1]}; "
    for value, gradient in terms[1:]:
        body += (f"{{ const lane_t t_ = {value}; const mask_t m_ = t_ > {out}; "
                 f"{out} = L_SEL(m_, t_, {out}); {grad} = v_sel(m_, {gradient}, {grad}); }} ")
    return body


def axis_vec(dim: int, i: int, expr: str) -> str:
    """The vec_t with ``expr`` in component i and zeros elsewhere."""
    return "v_make(" + ", ".join(expr if j == i else "L(0)" for j in range(dim)) + ")"


def linf_terms(dim: int, scales: Sequence[str] | None = None) -> list[tuple[str, str]]:
    """(|q_i| / a_i, its gradient) per axis for ``argmax_terms``: the cube's and the box's gauge.
    scales: C texts of the lanes 1 / a_i (None: 1)."""
    comps = "xyzw"[:dim]
    out = []
    for i, ax in enumerate(comps):
        k = f" * {scales[i]}" if scales else ""
        out.append((f"L_ABS(q.{ax}){k}", axis_vec(dim, i, f"clbox_sgn(q.{ax}){k}")))
    return out


def radial_grad(k: str, gauge: str, gauge_grad: str) -> str:
    """C statements of the derivative rule for rho = k |q| / G (G = ``gauge``, its gradient
    ``gauge_grad``, both already declared): the form of every norm shape."""
    return f"lane_t rho_ = {k} * v_len(q) / {gauge}; *g = clbox_rgrad(q, rho_, {gauge}, {gauge_grad}); return rho_;"


def all_names() -> list[str]:
    return sorted(set(REGISTRY) | set(ALIASES))


# ---------------------------------------------------------------------------------------------
# helpers shared by the reference implementations (float64, q of shape (N, dim))

def norm(q: np.ndarray) -> np.ndarray:
    return np.sqrt(np.sum(q * q, axis=1))


def linf(q: np.ndarray) -> np.ndarray:
    return np.max(np.abs(q), axis=1)


def l1(q: np.ndarray) -> np.ndarray:
    return np.sum(np.abs(q), axis=1)
