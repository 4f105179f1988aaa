"""Syntax tree -> IR: names, let bindings, types (number or shape), arity, keywords and dimension.

Everything a user can get wrong about an expression's *form* is caught here with a located message;
values that depend on $params are checked again when each frame binds them (codegen.slots).

Nesting is limited to MAX_DEPTH levels (a call, an operator or a unary minus is one level; a chain
a | b | c is one; a let name counts the levels of its value): this pass, the canonical printer and
codegen all recurse, and the limit keeps them well inside Python's default recursion limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .. import ir
from ..errors import DslError, did_you_mean
from ..ir.evaluate import evaluate
from ..ir.funcs import CONSTANTS, COORDS, FUNCS
from ..shapes import registry
from ..span import Source, Span
from . import ast

# A level costs the recursive passes (resolver, printer, codegen) about 5 Python frames: 100 levels
# take about half of the default recursion limit, the rest is left to the caller (pytest, click).
MAX_DEPTH = 100


@dataclass(frozen=True)
class _Val:
    """A resolved sub-expression: a scalar IR node or a shape, with where it came from."""

    scalar: ir.Scalar | None
    shape: ir.Shape | None
    span: Span


class Resolver:
    def __init__(self, source: Source, dim: int):
        self.source = source
        self.dim = dim
        self.lets: dict[str, _Val] = {}
        self.heights: dict[str, int] = {}  # levels a let's value spans (it nests wherever it is used)
        self.in_formula = 0
        self.level = 0  # nesting level of the node being resolved
        self.deepest = 0  # the deepest level reached, lets included (to measure a let's height)

    def error(self, message: str, span: Span) -> DslError:
        return DslError(message, self.source, span)

    # -- program ---------------------------------------------------------------------------------
    def program(self, prog: ast.Program) -> ir.Shape:
        self.bind_lets(prog)
        body = self.node(prog.body)
        if body.shape is None:
            raise self.error("a shape expression must end in a shape, not a number (e.g. cube(1))", body.span)
        return body.shape

    def bind_lets(self, prog: ast.Program) -> None:
        """The program's let bindings, resolved in order (a shape's, or a number expression's)."""
        for let in prog.lets:
            if let.name in FUNCS or let.name in CONSTANTS or registry.lookup(let.name) or let.name in COORDS:
                raise self.error(f"'{let.name}' is a built-in name and cannot be rebound with let", let.span)
            self.deepest = 0
            self.lets[let.name] = self.node(let.value)
            self.heights[let.name] = self.deepest

    # -- nodes -----------------------------------------------------------------------------------
    def node(self, n: ast.Node) -> _Val:
        self.level += 1
        try:
            self.nest(0, n.span)
            return getattr(self, "map_" + type(n).__name__)(n)
        finally:
            self.level -= 1

    def nest(self, extra: int, span: Span) -> None:
        """Note `extra` levels below the current one; a DslError past MAX_DEPTH, before any pass recurses
        deeper (RecursionError is no message for a user)."""
        if self.level + extra > MAX_DEPTH:
            raise self.error(f"expression nested deeper than {MAX_DEPTH} levels", span)
        self.deepest = max(self.deepest, self.level + extra)

    def map_Num(self, n: ast.Num) -> _Val:
        return _Val(ir.Const(n.value, n.span), None, n.span)

    def map_ParamRef(self, n: ast.ParamRef) -> _Val:
        return _Val(ir.Param(n.name, n.span), None, n.span)

    def map_Name(self, n: ast.Name) -> _Val:
        if n.name in self.lets:
            v = self.lets[n.name]
            self.nest(self.heights[n.name] - 1, n.span)
            return _Val(v.scalar, v.shape, n.span)
        if n.name in CONSTANTS:
            return _Val(ir.Const(CONSTANTS[n.name], n.span), None, n.span)
        if n.name in COORDS:
            i = COORDS.index(n.name)
            if not self.in_formula:
                raise self.error(f"the coordinate '{n.name}' can only be used inside gauge(...)", n.span)
            if i >= self.dim:
                raise self.error(f"'{n.name}' is not a coordinate in {self.dim}D "
                                 f"(use {', '.join(COORDS[:self.dim])})", n.span)
            return _Val(ir.Coord(i, n.span), None, n.span)
        if registry.lookup(n.name):  # a shape with all-default arguments may be written bare: sphere
            return self.map_Call(ast.Call(n.name, (), (), n.span, n.span))
        if n.name in FUNCS:
            raise self.error(f"{n.name} is a function: call it as {n.name}(...)", n.span)
        raise self.error(f"unknown name '{n.name}'{did_you_mean(n.name, self._names())}", n.span)

    def _names(self) -> list[str]:
        return [*registry.all_names(), *FUNCS, *CONSTANTS, *self.lets]

    def map_Neg(self, n: ast.Neg) -> _Val:
        v = self.scalar(n.operand, "'-'")
        if isinstance(v, ir.Const):
            return _Val(ir.Const(-v.value, n.span), None, n.span)
        return _Val(ir.Unary("neg", v, n.span), None, n.span)

    def map_BinOp(self, n: ast.BinOp) -> _Val:
        if n.op in "|&":
            kind = "union" if n.op == "|" else "intersect"
            word = "union" if n.op == "|" else "intersection"
            # a | b | c parses as ((a | b) | c): walk that left spine in a loop, one level however long
            operands: list[ast.Node] = []
            chain: ast.Node = n
            while isinstance(chain, ast.BinOp) and chain.op == n.op:
                operands.append(chain.right)
                chain = chain.left
            operands.append(chain)
            kids: list[ir.Shape] = []
            for operand in reversed(operands):
                side = self.node(operand)
                if side.shape is None:
                    raise self.error(f"'{n.op}' ({word}) combines shapes, but this is a number", side.span)
                # flatten a | (b | c) into one union(a, b, c)
                s = side.shape
                kids.extend(s.children if s.kind == kind and not s.args and s.span is None else (s,))
            return _Val(None, ir.Shape(kind, (), tuple(kids), None), n.span)
        left = self.scalar(n.left, f"'{n.op}'")
        right = self.scalar(n.right, f"'{n.op}'")
        node = ir.Binary(n.op, left, right, n.span)
        if isinstance(left, ir.Const) and isinstance(right, ir.Const):
            value = float(evaluate(node, {}))
            if not math.isfinite(value):
                raise self.error(f"this arithmetic gives {value} (division by zero or overflow)", n.span)
            return _Val(ir.Const(value, n.span), None, n.span)
        return _Val(node, None, n.span)

    def scalar(self, n: ast.Node, where: str) -> ir.Scalar:
        v = self.node(n)
        if v.scalar is None:
            raise self.error(f"{where} needs a number here, but this is a shape", v.span)
        return v.scalar

    def map_Call(self, n: ast.Call) -> _Val:
        if n.name in FUNCS:
            return self.math_call(n)
        if n.name in self.lets or n.name in CONSTANTS or n.name in COORDS:
            raise self.error(f"'{n.name}' is not a function or a shape, so it cannot be called", n.name_span)
        found = registry.lookup(n.name)
        if found is None:
            raise self.error(f"unknown shape or function '{n.name}'{did_you_mean(n.name, self._names())}", n.name_span)
        prim, dims = found
        if self.dim not in dims:
            where = ", ".join(f"{d}D" for d in sorted(dims))
            raise self.error(f"{n.name} is a {where} shape, but this scene is {self.dim}D", n.name_span)
        return _Val(None, self.bind(n, prim), n.span)

    def math_call(self, n: ast.Call) -> _Val:
        f = FUNCS[n.name]
        if n.kwargs:
            raise self.error(f"{n.name} takes no keyword arguments", n.kwargs[0].span)
        lo, hi = f.arity
        if not lo <= len(n.args) <= hi:
            want = str(lo) if lo == hi else f"{lo} to {hi}"
            raise self.error(f"{n.name} takes {want} argument{'s' if hi > 1 else ''}, got {len(n.args)}", n.span)
        args = tuple(self.scalar(a, n.name) for a in n.args)
        node = ir.Func(n.name, args, n.span)
        if all(isinstance(a, ir.Const) for a in args):
            value = float(evaluate(node, {}))
            if not math.isfinite(value):
                raise self.error(f"{n.name}(...) is not a finite number here ({value})", n.span)
            return _Val(ir.Const(value, n.span), None, n.span)
        return _Val(node, None, n.span)

    # -- binding a shape call to its registry signature -------------------------------------------
    def bind(self, n: ast.Call, prim: registry.Primitive) -> ir.Shape:
        specs = prim.params_for(self.dim)
        bound: dict[str, Any] = {}  # an ast.Node, or a list of them for a 'shapes' parameter
        spans: dict[str, Span] = {}
        positional = list(n.args)
        i = 0
        for spec in specs:
            if not positional:
                break
            if spec.kind == "shapes":
                bound[spec.name] = positional
                positional = []
            else:
                bound[spec.name] = positional.pop(0)
            i += 1
        if positional:
            raise self.error(f"{n.name} takes at most {i} positional argument{'s' if i != 1 else ''}: "
                             f"{prim.signature(self.dim)}", positional[0].span)
        names = [s.name for s in specs]
        for kw in n.kwargs:
            if kw.name not in names:
                hint = did_you_mean(kw.name, names)
                raise self.error(f"{n.name} has no argument '{kw.name}'{hint}; it takes {prim.signature(self.dim)}",
                                 kw.span)
            if kw.name in bound:
                raise self.error(f"{n.name} got '{kw.name}' twice", kw.span)
            spec = specs[names.index(kw.name)]
            bound[kw.name] = [kw.value] if spec.kind == "shapes" else kw.value
            spans[kw.name] = kw.span
        args: list[ir.Scalar] = []
        children: list[ir.Shape] = []
        for spec in specs:
            given = bound.get(spec.name)
            if given is None:
                if spec.kind in ("shape", "shapes", "formula") or spec.default is None:
                    raise self.error(f"{n.name} needs its argument '{spec.name}': {prim.signature(self.dim)}",
                                     n.span)
                args.append(ir.Const(spec.default, None))
                continue
            if spec.kind == "shape":
                children.append(self.shape_arg(given, n.name, spec.name))
            elif spec.kind == "shapes":
                children.extend(self.shape_arg(g, n.name, spec.name) for g in given)
                if len(children) < 2 and prim.category == "combinator":
                    raise self.error(f"{n.name} combines two or more shapes, got {len(children)}", n.span)
            elif spec.kind == "formula":
                self.in_formula += 1
                try:
                    args.append(self.scalar(given, f"{n.name}'s {spec.name}"))
                finally:
                    self.in_formula -= 1
            else:
                v = self.node(given)
                if v.scalar is None:
                    raise self.error(f"{n.name}'s {spec.name} is a number, but this is a shape", v.span)
                if isinstance(v.scalar, ir.Const):
                    problem = spec.problem(v.scalar.value)
                    if problem:
                        raise self.error(f"{n.name}: {problem}", v.span)
                args.append(v.scalar)
        return ir.Shape(prim.name, tuple(args), tuple(children), n.span)

    def shape_arg(self, node: ast.Node, fname: str, pname: str) -> ir.Shape:
        v = self.node(node)
        if v.shape is None:
            raise self.error(f"{fname}'s {pname} must be a shape, but this is a number", v.span)
        return v.shape
