"""Forward-mode differentiation of a gauge formula: the formula as straight-line lane statements, each
value beside its partial derivatives in the coordinates (dual numbers, unrolled by the compiler).

The value statements read the formula's numbers from the same slots, in the same order, as
``codegen.shapes._Ctx.formula`` (``codegen.shapes._leaves``), so the gradient build needs no layout of its
own. A partial that is known to be zero (a subtree without coordinates) is not emitted: constants stay
constants. The rules are the usual ones; min/max/clamp take the active argument's derivative (the first
on a tie), abs the sign's, and the trigonometry is in degrees (the DSL's), so its chain factor is pi/180.
"""
from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from .. import ir
from ..ir.funcs import R as _RAD

Partials = list[str | None]  # one C lane expression per coordinate; None: identically zero
#: the DSL functions ``_Gen.call`` has a rule for (tests/test_shape_gradient.py: every one of clbox.ir.funcs)
DIFFERENTIABLE = frozenset({"min", "max", "clamp", "mix", "pow", "sin", "cos", "tan", "sqrt", "abs", "exp", "log"})


@dataclass
class _Gen:
    dim: int
    slot: Callable[[int], str]  # the C text of the formula's i-th number (a lane)
    q: str
    lines: list[str] = field(default_factory=list)
    count: int = 0
    leaves: Iterator[int] = field(default_factory=itertools.count)  # the formula's numbers, in slot order

    def let(self, text: str) -> str:
        name = f"f{self.count}_"
        self.count += 1
        self.lines.append(f"const lane_t {name} = {text};")
        return name

    def scale(self, d: Partials, factor: str) -> Partials:
        return [None if x is None else self.let(f"{x} * {factor}") for x in d]

    def combine(self, a: Partials, fa: str, b: Partials, fb: str) -> Partials:
        """fa * a + fb * b, term by term."""
        out: Partials = []
        for x, y in zip(a, b):
            terms = [t for t in ((x and f"{x} * {fa}"), (y and f"{y} * {fb}")) if t]
            out.append(self.let(" + ".join(terms)) if terms else None)
        return out

    def select(self, mask: str, a: Partials, b: Partials) -> Partials:
        return [None if x is None and y is None else self.let(f"L_SEL({mask}, {x or 'L(0)'}, {y or 'L(0)'})")
                for x, y in zip(a, b)]

    def node(self, e: ir.Scalar) -> tuple[str, Partials]:
        zero: Partials = [None] * self.dim
        if isinstance(e, (ir.Const, ir.Param)):
            return self.let(f"L({self.slot(next(self.leaves))})"), zero
        if isinstance(e, ir.Coord):
            d = list(zero)
            d[e.index] = "L(1)"
            return self.let(f"({self.q}).{'xyzw'[e.index]}"), d
        if isinstance(e, ir.Unary):
            v, d = self.node(e.arg)
            return self.let(f"-{v}"), self.scale(d, "L(-1)")
        if isinstance(e, ir.Binary):
            return self.binary(e)
        return self.call(e)

    def binary(self, e: ir.Binary) -> tuple[str, Partials]:
        (a, da), (b, db) = self.node(e.left), self.node(e.right)
        if e.op == "+":
            return self.let(f"{a} + {b}"), self.combine(da, "L(1)", db, "L(1)")
        if e.op == "-":
            return self.let(f"{a} - {b}"), self.combine(da, "L(1)", db, "L(-1)")
        if e.op == "*":
            return self.let(f"{a} * {b}"), self.combine(da, b, db, a)
        if e.op == "/":
            v = self.let(f"{a} / {b}")
            return v, self.combine(da, f"((real)1 / {b})", db, f"(-{v} / {b})")
        return self.power(a, da, b, db)

    def power(self, a: str, da: Partials, b: str, db: Partials) -> tuple[str, Partials]:
        v = self.let(f"L_POW({a}, {b})")  # a ^ b: b a^(b - 1) a' + a^b ln(a) b'
        da_f = self.let(f"{b} * L_POW({a}, {b} - (real)1)") if any(x is not None for x in da) else "L(0)"
        db_f = self.let(f"{v} * L_LOG({a})") if any(x is not None for x in db) else "L(0)"
        return v, self.combine(da, da_f, db, db_f)

    def call(self, e: ir.Func) -> tuple[str, Partials]:
        args = [self.node(a) for a in e.args]
        name = e.name
        if name in ("min", "max"):
            v, d = args[0]
            op = "<" if name == "min" else ">"
            for w, dw in args[1:]:
                m = f"({w} {op} {v})"
                d = self.select(m, dw, d)
                v = self.let(f"L_SEL({m}, {w}, {v})")
            return v, d
        if name == "clamp":
            (x, dx), (lo, dlo), (hi, dhi) = args
            low, high = f"({x} < {lo})", f"({x} > {hi})"
            v = self.let(f"L_CLAMP({x}, {lo}, {hi})")
            return v, self.select(high, dhi, self.select(low, dlo, dx))
        if name == "mix":  # a + (b - a) t
            (a, da), (b, db), (t, dt) = args
            v = self.let(f"L_MIX({a}, {b}, {t})")
            inner = self.combine(da, f"((real)1 - {t})", db, t)
            return v, self.combine(inner, "L(1)", dt, f"({b} - {a})")
        if name == "pow":
            (a, da), (b, db) = args
            return self.power(a, da, b, db)
        (a, da), = args
        value, factor = {
            "sin": (f"L_SIN({a} * {_RAD})", f"L_COS({a} * {_RAD}) * {_RAD}"),
            "cos": (f"L_COS({a} * {_RAD})", f"-L_SIN({a} * {_RAD}) * {_RAD}"),
            "tan": (f"L_TAN({a} * {_RAD})", None),
            "sqrt": (f"L_SQRT({a})", None),
            "abs": (f"L_ABS({a})", f"clbox_sgn({a})"),
            "exp": (f"L_EXP({a})", None),
            "log": (f"L_LOG({a})", f"((real)1 / {a})"),
        }[name]
        v = self.let(value)
        if factor is None:  # derivatives in terms of the value itself
            factor = {"tan": f"((real)1 + {v} * {v}) * {_RAD}", "sqrt": f"((real)0.5 / {v})", "exp": v}[name]
        if all(x is None for x in da):
            return v, da
        return v, self.scale(da, self.let(factor))


def formula_gradient(expr: ir.Scalar, dim: int, slot: Callable[[int], str], q: str = "q") -> tuple[str, str, str]:
    """(C statements, the value's lane variable, a ``vec_t`` expression of its gradient) for a formula in
    the coordinates of point ``q``; slot(i) is the C text of the formula's i-th number."""
    missing = sorted(set(_names(expr)) - DIFFERENTIABLE)
    if missing:
        raise ValueError(f"no derivative rule for {', '.join(missing)}")
    gen = _Gen(dim, slot, q)
    value, partials = gen.node(expr)
    grad = "v_make(" + ", ".join(p or "L(0)" for p in partials) + ")"
    return " ".join(gen.lines), value, grad


def _names(e: ir.Scalar) -> list[str]:
    if isinstance(e, ir.Func):
        return [e.name] + [n for a in e.args for n in _names(a)]
    if isinstance(e, ir.Unary):
        return _names(e.arg)
    if isinstance(e, ir.Binary):
        return _names(e.left) + _names(e.right)
    return []
