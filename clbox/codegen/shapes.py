"""Emit radial functions for shape trees, and the parameter-slot layout that feeds them values.

Each IR node becomes one always-inlined C function ``lane_t clbox_s<N>(vec_t q, P)`` preceded by a
``#line`` directive naming the DSL text it came from, so a build error points at the user's line.
Numbers and $params never appear in the source: each node reads its packed arguments from
``P[offset + i]``, filled per frame by ``SlotLayout.fill``. No user text reaches the source:
identifiers are generated, file names are sanitised.

The code is lane-wise (kernels/clbox_common.h): ``q`` is a struct of ``lane_t`` components and results
are ``lane_t``, so one text compiles both to the scalar kernel (``lane_t`` = ``real``) and to the packet
kernel (``lane_t`` = ``real16``...). Emitters use the ``v_*`` / ``L_*`` helpers instead of OpenCL
builtins (inline instructions on PoCL, where builtins are calls).
"""
from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .. import ir
from ..dsl import CheckedShape
from ..errors import DslError
from ..ir.evaluate import evaluate
from ..ir.funcs import FUNCS
from ..ir.funcs import R as _RAD  # the DSL's trigonometry takes degrees
from ..shapes import registry
from ..span import Source
from .derivative import formula_gradient

_SAFE_NAME = re.compile(r"[^A-Za-z0-9_./-]")


@dataclass
class _SlotEntry:
    offset: int
    node: ir.Shape
    prim: registry.Primitive
    source: Source
    leaves: list  # gauge: the Const/Param leaves of the formula, one slot each


@dataclass
class SlotLayout:
    """Where every value lives in the real parameter buffer P. Engines reserve their own fixed
    slots first (``reserve``); shape nodes are appended by ``emit_shapes``."""

    size: int = 0
    reserved: dict[str, tuple[int, int]] = field(default_factory=dict)
    entries: list[_SlotEntry] = field(default_factory=list)
    dim: int = 3

    def reserve(self, name: str, count: int = 1) -> int:
        off = self.size
        self.reserved[name] = (off, count)
        self.size += count
        return off

    def offset(self, name: str) -> int:
        return self.reserved[name][0]

    @property
    def params(self) -> set[str]:
        names: set[str] = set()
        for e in self.entries:
            names |= ir.shape_params(e.node)
        return names

    def fill(self, buffer: np.ndarray, params: Mapping[str, float], limit: float = math.inf) -> None:
        """Write every shape slot for these $param values, checking each value against its range.

        limit: the largest magnitude the build's real holds (FLT_MAX in a float build): a larger
        value would reach the kernel as inf, so it is an error naming the argument."""
        problem: str | None
        for e in self.entries:
            for name in sorted(ir.shape_params(e.node)):
                if name not in params:
                    span = _find_param_span(e.node, name)
                    raise DslError(f"${name} has no value: set it in the scene's [params] or with --set {name}=...",
                                   e.source, span)
            if e.prim.name == "gauge":
                _check_gauge(e, params, self.dim)
                for i, leaf in enumerate(e.leaves):
                    v = float(evaluate(leaf, params))
                    if abs(v) > limit:
                        problem = registry.overflow_problem("a number in the formula", v, limit)
                        raise DslError(f"gauge: {problem}", e.source, leaf.span or e.node.span)
                    buffer[e.offset + i] = v
                continue
            specs = e.prim.scalar_params(self.dim)
            values = []
            for spec, arg in zip(specs, e.node.args):
                v = float(evaluate(arg, params))
                problem = spec.problem(v, limit)
                if problem:
                    shown = "" if isinstance(arg, ir.Const) else f" (from {_describe(arg, params)})"
                    raise DslError(f"{e.prim.name}: {problem}{shown}", e.source, arg.span or e.node.span)
                values.append(v)
            packed = e.prim.packed(self.dim, tuple(values))
            big = max(packed, key=abs, default=0.0)
            if abs(big) > limit:  # a slot computed from the arguments
                problem = registry.overflow_problem("a value derived from its arguments", big, limit)
                raise DslError(f"{e.prim.name}: {problem}", e.source, e.node.span)
            buffer[e.offset:e.offset + len(packed)] = packed

    def values(self, params: Mapping[str, float], dtype=np.float64) -> np.ndarray:
        """The shape slots as dtype, every value checked against its range and dtype's."""
        buf = np.zeros(max(self.size, 1), dtype=np.float64)
        self.fill(buf, params, float(np.finfo(dtype).max))
        return buf.astype(dtype)


def _describe(arg: ir.Scalar, params) -> str:
    names = sorted(ir.scalar_params(arg))
    return ", ".join(f"${n} = {params[n]:g}" for n in names) or "an expression"


def _find_param_span(node: ir.Shape, name: str):
    def walk(e):
        if isinstance(e, ir.Param) and e.name == name:
            return e.span
        for sub in getattr(e, "args", ()) + ((e.arg,) if isinstance(e, ir.Unary) else ()) + (
                (e.left, e.right) if isinstance(e, ir.Binary) else ()):
            s = walk(sub)
            if s is not None:
                return s
        return None
    for a in node.args:
        s = walk(a)
        if s is not None:
            return s
    return node.span


def _check_gauge(e: _SlotEntry, params, dim: int) -> None:
    """A gauge must be positive and homogeneous of degree 1 in the direction; check on samples."""
    rng = np.random.default_rng(12345)
    u = rng.normal(size=(512, dim))
    u = np.concatenate([np.eye(dim), -np.eye(dim), u])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    formula = e.node.args[0]
    with np.errstate(all="ignore"):
        g1 = np.broadcast_to(np.asarray(evaluate(formula, params, u), dtype=np.float64), (len(u),))
        g2 = np.broadcast_to(np.asarray(evaluate(formula, params, 2.5 * u), dtype=np.float64), (len(u),))
    bad = ~(np.isfinite(g1) & (g1 > 0))
    if bad.any():
        d = u[np.argmax(bad)]
        raise DslError(f"gauge formula must be positive in every direction, but it is {g1[np.argmax(bad)]:.4g} "
                       f"at direction ({', '.join(f'{c:.3f}' for c in d)})", e.source, formula.span or e.node.span)
    rel = np.abs(g2 - 2.5 * g1) / np.maximum(2.5 * np.abs(g1), 1e-300)
    if np.nanmax(rel) > 1e-6:
        raise DslError("gauge formula must be homogeneous of degree 1 (g(k*u) = k*g(u)), e.g. "
                       "sqrt(x^2 + y^2) or max(abs(x), abs(y)); boundary is where g = 1",
                       e.source, formula.span or e.node.span)


@dataclass
class ShapeProgram:
    """Generated C for a set of named shapes, and the layout of their parameter slots."""

    source: str
    layout: SlotLayout
    entries: dict[str, str]
    gauges: dict[str, str] = field(default_factory=dict)  # name -> clbox_gauge2_<name>, where emitted
    constant: frozenset[str] = frozenset()  # the shapes whose radius is the same in every direction
    grads: dict[str, str] = field(default_factory=dict)  # name -> clbox_drho_<name>, where asked for

    @property
    def params(self) -> set[str]:
        return self.layout.params


class _Emitter:
    def __init__(self, dim: int, layout: SlotLayout, gradients: bool = False):
        self.dim = dim
        self.vec = "vec_t"
        self.layout = layout
        self.out: list[str] = []
        self.count = 0
        self.gradients = gradients

    def node(self, node: ir.Shape, source: Source) -> tuple[str, str | None, str | None]:
        """The node's radius function and, where it and every child have one, its squared gauge and
        (when gradients are asked for) its derivative rule's function."""
        kids = [self.node(c, source) for c in node.children]
        prim = registry.REGISTRY[node.kind]
        n = self.count
        self.count += 1
        leaves: list[ir.Scalar] = []
        offset = self.layout.size
        if prim.name == "gauge":
            leaves = _leaves(node.args[0])
            self.layout.size += len(leaves)
        else:
            self.layout.size += prim.slot_count(self.dim)
        self.layout.entries.append(_SlotEntry(offset, node, prim, source, leaves))
        line = node.span.line + source.line_offset if node.span else 1
        where = f"#line {line} \"{_SAFE_NAME.sub('_', source.name) or 'expr'}\"\n"
        ctx = _Ctx(self.dim, self.vec, offset, [k[0] for k in kids], node, leaves, [k[2] or "" for k in kids])
        body = prim.emit(ctx)
        self.out.append(f"{where}CLBOX_FN lane_t clbox_s{n}(vec_t q, __global const real *restrict P) {{ {body} }}\n")
        gauge = None
        if prim.gauge2 is not None and all(k[1] for k in kids):
            body = prim.gauge2(_Ctx(self.dim, self.vec, offset, [k[1] or "" for k in kids], node, leaves))
            gauge = f"clbox_g{n}"
            self.out.append(f"{where}CLBOX_FN lane_t {gauge}(vec_t q, __global const real *restrict P) {{ {body} }}\n")
        grad = None
        if self.gradients:
            if prim.grad is None or not all(k[2] for k in kids):
                raise ValueError(f"{prim.name} has no derivative rule")
            grad = f"clbox_d{n}"
            self.out.append(f"{where}CLBOX_FN lane_t {grad}(vec_t q, __global const real *restrict P, vec_t *g) "
                            f"{{ {prim.grad(ctx)} }}\n")
        return f"clbox_s{n}", gauge, grad


def _radius_varies(node: ir.Shape) -> bool:
    """Whether the radius depends on the direction: a tree of balls alone (under scale, rotate,
    union, ...) has a constant radius, whose form (I^2 / |q|^2, I hoisted) beats the gauge's."""
    if not node.children:
        return node.kind != "ball"
    return any(_radius_varies(c) for c in node.children)


def _chain(fn: str):
    def emit(*a: str) -> str:
        out = a[0]
        for x in a[1:]:
            out = f"{fn}({out}, {x})"
        return out
    return emit


# The DSL's functions in lane form: the same meaning as clbox.ir.funcs' C text (OpenCL builtins),
# through the L_* helpers (inline instructions, or library calls that give scalar and packet builds the
# same bits). A function missing here falls back to mathfuncs' text with lane_t arguments.
_LANE_FUNCS = {
    "sin": lambda a: f"L_SIN(({a})*{_RAD})",
    "cos": lambda a: f"L_COS(({a})*{_RAD})",
    "tan": lambda a: f"L_TAN(({a})*{_RAD})",
    "log": lambda a: f"L_LOG({a})",
    "pow": lambda a, b: f"L_POW({a}, {b})",
    "sqrt": lambda a: f"L_SQRT({a})",
    "abs": lambda a: f"L_ABS({a})",
    "exp": lambda a: f"L_EXP({a})",
    "min": _chain("L_MIN"),
    "max": _chain("L_MAX"),
    "clamp": lambda x, lo, hi: f"L_CLAMP({x}, {lo}, {hi})",
    "mix": lambda a, b, t: f"L_MIX({a}, {b}, {t})",
}


def _leaves(expr: ir.Scalar) -> list[ir.Scalar]:
    if isinstance(expr, (ir.Const, ir.Param)):
        return [expr]
    if isinstance(expr, ir.Coord):
        return []
    if isinstance(expr, ir.Unary):
        return _leaves(expr.arg)
    if isinstance(expr, ir.Binary):
        return _leaves(expr.left) + _leaves(expr.right)
    return [leaf for a in expr.args for leaf in _leaves(a)]


_HOIST = 12  # formula levels per temporary (a level can add ~3 brackets, a max() of many arguments more)


@dataclass
class _Ctx:
    dim: int
    vec: str
    base: int
    kids: list[str]
    node: ir.Shape
    leaves: list
    dkids: list[str] = field(default_factory=list)  # the children's derivative-rule functions

    def slot(self, i: int) -> str:
        return f"P[{self.base + int(i)}]"

    def lane(self, expr: str) -> str:
        """A real expression (a slot, a literal) widened to lane_t."""
        return f"L({expr})"

    def child(self, j: int, q: str = "q") -> str:
        return f"{self.kids[j]}({q}, P)"

    def children(self) -> int:
        return len(self.kids)

    def dchild(self, j: int, q: str, g: str) -> str:
        return f"{self.dkids[j]}({q}, P, &{g})"

    def formula_grad(self, q: str = "q") -> tuple[str, str, str]:
        """The gauge formula and its gradient by forward-mode differentiation (codegen.derivative)."""
        return formula_gradient(self.node.args[0], self.dim, lambda i: self.slot(i), q)

    def formula(self, q: str = "q") -> str:
        """The gauge formula as one lane expression. Subtrees more than ``_HOIST`` levels high become
        temporaries of a statement expression: clang refuses more than 256 nested brackets, which a
        formula near the DSL's nesting limit would otherwise reach. Shallower formulas are emitted as
        one expression, exactly as before (splitting changes where clang may contract into FMAs)."""
        counter = iter(range(len(self.leaves)))
        comps = "xyzw"
        temps: list[str] = []

        def c(e: ir.Scalar) -> tuple[str, int]:
            if isinstance(e, (ir.Const, ir.Param)):
                return self.lane(self.slot(next(counter))), 0
            if isinstance(e, ir.Coord):
                return f"({q}).{comps[e.index]}", 0
            if isinstance(e, ir.Unary):
                a, h = c(e.arg)
                return hoist(f"(-{a})", h + 1)
            if isinstance(e, ir.Binary):
                (a, ha), (b, hb) = c(e.left), c(e.right)
                text = f"L_POW({a}, {b})" if e.op == "^" else f"({a} {e.op} {b})"
                return hoist(text, max(ha, hb) + 1)
            parts = [c(a) for a in e.args]
            args = [t for t, _ in parts]
            lane_fn = _LANE_FUNCS.get(e.name)
            text = "(" + (lane_fn(*args) if lane_fn else FUNCS[e.name].c(*args)) + ")"
            return hoist(text, max((h for _, h in parts), default=0) + 1)

        def hoist(text: str, height: int) -> tuple[str, int]:
            if height < _HOIST:
                return text, height
            temps.append(f"const lane_t g{len(temps)}_ = {text};")
            return f"g{len(temps) - 1}_", 0

        text, _ = c(self.node.args[0])
        if not temps:
            return text
        return "({ " + " ".join(temps) + f" {text}; }})"


def emit_shapes(shapes: Mapping[str, CheckedShape], dim: int, layout: SlotLayout | None = None,
                gradients: bool = False) -> ShapeProgram:
    """C functions ``clbox_rho_<name>(vec_t q, P)`` for each named shape, guarded against q = 0
    and non-finite results, plus the slot layout (appended to the engine's reserved one); and
    ``clbox_gauge2_<name>(vec_t q, P)`` (the squared gauge, ``Primitive.gauge2``) for the shapes
    whose every node has one and whose radius varies with the direction. gradients: also
    ``clbox_drho_<name>(vec_t q, P, vec_t *g)``, the radius and its gradient at q (the derivative rules,
    ``Primitive.grad``; 0 at the zero vector, where no direction exists)."""
    layout = layout or SlotLayout()
    layout.dim = dim
    em = _Emitter(dim, layout, gradients)
    entries: dict[str, str] = {}
    gauges: dict[str, str] = {}
    grads: dict[str, str] = {}
    varies = {name: _radius_varies(checked.shape) for name, checked in shapes.items()}
    for name, checked in shapes.items():
        if not name.isidentifier():
            raise ValueError(f"bad entry name {name!r}")
        if checked.dim != dim:
            raise ValueError(f"shape {name} was checked for {checked.dim}D, not {dim}D")
        root, gauge, droot = em.node(checked.shape, checked.source)
        entry = f"clbox_rho_{name}"
        em.out.append(f"CLBOX_FN lane_t {entry}(vec_t q, __global const real *restrict P) "
                      f"{{ return clbox_guard({root}(clbox_unitize(q), P)); }}\n")
        entries[name] = entry
        if droot:
            grads[name] = f"clbox_drho_{name}"
            # the gradient at q from the one at the point the radius is read at (q / m where
            # clbox_unitize rescales by its largest component m)
            em.out.append(
                f"CLBOX_FN lane_t {grads[name]}(vec_t q, __global const real *restrict P, vec_t *g) {{ "
                f"vec_t u = clbox_unitize(q); vec_t gu; const lane_t r = {droot}(u, P, &gu); "
                f"const mask_t ok = (r > (real)REAL_TINY) & (r < (real)REAL_MAX) & (clbox_linf(q) > (real)REAL_TINY); "
                f"const lane_t back = L_SEL(ok, clbox_linf(u) / clbox_linf(q), L(0)); "
                f"*g = v_muls(gu, back); return clbox_guard(r); }}\n")
        if gauge and varies[name]:
            gauges[name] = f"clbox_gauge2_{name}"
            em.out.append(f"CLBOX_FN lane_t {gauges[name]}(vec_t q, __global const real *restrict P) "
                          f"{{ return {gauge}(q, P); }}\n")
    code = "".join(em.out)
    code += "#line 1 \"clbox-kernel\"\n"
    return ShapeProgram(code, layout, entries, gauges, frozenset(n for n, v in varies.items() if not v), grads)
