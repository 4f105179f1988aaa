"""The shape-expression language: parse -> resolve -> IR (then clbox.codegen emits OpenCL C)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from .. import ir
from ..errors import DslError
from ..span import Source, Span
from . import ast, syntax_cache
from .resolve import MAX_DEPTH, Resolver


def parse(source: Source | str) -> ast.Program:
    """Text -> syntax tree (clbox.dsl.parser, lark's LALR parser), or the tree this text gave before
    (clbox.dsl.syntax_cache: no lark at all). Raises DslError with the location of a syntax error."""
    text = source.text if isinstance(source, Source) else source
    tree = syntax_cache.load(text)
    if tree is None:
        from .parser import parse as parse_text

        tree = parse_text(source)
        syntax_cache.save(text, tree)
    return tree


@dataclass(frozen=True)
class CheckedShape:
    """A resolved shape with the text it came from (for located errors when a frame binds values)."""

    shape: ir.Shape
    source: Source
    dim: int

    @property
    def params(self) -> set[str]:
        return ir.shape_params(self.shape)


def compile_shape(text, dim: int) -> CheckedShape:
    """Check a shape expression for a dimension: DSL text, a Source, or a clbox.shapes expression."""
    if dim not in (2, 3, 4):
        raise DslError(f"dimension must be 2, 3 or 4, got {dim}")
    if hasattr(text, "dsl"):  # built with the Python API (clbox.shapes): it renders canonical DSL text
        text = Source(text.dsl, "<python>")
    source = text if isinstance(text, Source) else Source(text)
    try:
        prog = parse(source)
        return CheckedShape(Resolver(source, dim).program(prog), source, dim)
    except RecursionError:  # a backstop: the resolver's MAX_DEPTH should stop deep input first
        raise _too_deep(source) from None


@dataclass(frozen=True)
class CheckedScalar:
    """A resolved number expression (``fractal.min_scale``): scalar IR, symbolic in its $params."""

    expr: ir.Scalar
    source: Source
    span: Span  # the whole expression's

    @property
    def params(self) -> set[str]:
        return ir.scalar_params(self.expr)


class NotAScalarError(DslError):
    """``compile_scalar`` was given a shape expression: callers word this one themselves (its span
    is the expression's)."""


def compile_scalar(text: str | Source, dim: int) -> CheckedScalar:
    """Check a number expression (lets allowed: ``let r = 2.528 ^ 2; r / 1.502137 ^ 2``) for a dimension.
    Raises DslError for its syntax and names, NotAScalarError if it is a shape. The one compiler of
    ``fractal.min_scale`` (the scene loader checks it, the engine evaluates it per frame)."""
    source = text if isinstance(text, Source) else Source(text)
    prog = parse(source)
    res = Resolver(source, dim)
    res.bind_lets(prog)
    val = res.node(prog.body)
    if val.scalar is None:
        raise NotAScalarError("a number expression must not be a shape", source, val.span)
    return CheckedScalar(val.scalar, source, val.span)


def _too_deep(source: Source | None = None) -> DslError:
    """The message for a RecursionError that got past MAX_DEPTH: no traceback, whatever recursed."""
    return DslError(f"expression nested too deeply (the limit is {MAX_DEPTH} levels)", source,
                    Span(1, 1, 1, 1) if source is not None else None)


def load_shape_file(path: str | Path, dim: int) -> CheckedShape:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise DslError(f"cannot read shape file {path}: {err.strerror}") from None
    return compile_shape(Source(text, str(path)), dim)


def shape_to_text(shape: ir.Shape, dim: int) -> str:
    """Canonical DSL text of an IR shape (the parsed form `clbox shape check` prints)."""
    try:
        return _shape_text(shape, dim)
    except RecursionError:  # only an IR built deeper than MAX_DEPTH by hand (the Python API) gets here
        raise _too_deep() from None


def _shape_text(shape: ir.Shape, dim: int) -> str:
    from ..shapes import registry

    prim = registry.REGISTRY[shape.kind]
    if shape.kind in ("union", "intersect") and not shape.args:
        op = " | " if shape.kind == "union" else " & "
        return "(" + op.join(_shape_text(c, dim) for c in shape.children) + ")"
    parts = [_shape_text(c, dim) for c in shape.children]
    scalars = [p for p in prim.params_for(dim) if p.kind in ("scalar", "formula")]
    for spec, arg in zip(scalars, shape.args):
        parts.append(f"{spec.name}={scalar_to_text(arg)}")
    return f"{shape.kind}({', '.join(parts)})"


def scalar_to_text(e: ir.Scalar) -> str:
    """DSL text that parses back to the same value: every operation parenthesised, and a negative
    number too where a bare '-' would bind looser than the operator (-1 ^ $a reads as -(1 ^ $a))."""
    from ..ir.funcs import COORDS

    if isinstance(e, ir.Const):
        v = e.value
        if v == 0:
            return "-0" if math.copysign(1.0, v) < 0 else "0"
        return repr(v) if v != int(v) or abs(v) > 1e15 else f"{int(v)}"  # repr: the shortest that reads back exactly
    if isinstance(e, ir.Param):
        return f"${e.name}"
    if isinstance(e, ir.Coord):
        return COORDS[e.index]
    if isinstance(e, ir.Unary):
        return f"(-{scalar_to_text(e.arg)})"
    if isinstance(e, ir.Binary):
        left = scalar_to_text(e.left)
        if e.op == "^" and left.startswith("-"):  # the base of ^ is an atom in the grammar
            left = f"({left})"
        return f"({left} {e.op} {scalar_to_text(e.right)})"
    return f"{e.name}({', '.join(scalar_to_text(a) for a in e.args)})"


__all__ = ["CheckedScalar", "CheckedShape", "NotAScalarError", "compile_scalar", "compile_shape", "load_shape_file",
           "parse", "shape_to_text"]
