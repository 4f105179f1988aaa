"""The shape IR: immutable, resolved, dimension-checked nodes that carry their source spans.

Scalar expressions stay symbolic (a ``$param`` is a Param node) because their values arrive per frame;
codegen turns each shape argument into a slot of the parameter buffer, never into source text.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import TypeAlias

from ..span import Span


@dataclass(frozen=True)
class Const:
    value: float
    span: Span | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Param:
    name: str
    span: Span | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Coord:
    """A coordinate of the direction (x, y, z, w) inside a gauge formula."""

    index: int
    span: Span | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Unary:
    op: str  # 'neg'
    arg: "Scalar"
    span: Span | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Binary:
    op: str  # + - * / ^
    left: "Scalar"
    right: "Scalar"
    span: Span | None = field(default=None, compare=False)


@dataclass(frozen=True)
class Func:
    name: str  # a math function from clbox.ir.funcs
    args: tuple["Scalar", ...]
    span: Span | None = field(default=None, compare=False)


Scalar: TypeAlias = Const | Param | Coord | Unary | Binary | Func


@dataclass(frozen=True)
class Shape:
    """One primitive, combinator or transform, with its arguments in the registry's parameter order."""

    kind: str
    args: tuple[Scalar, ...]
    children: tuple["Shape", ...] = ()
    span: Span | None = field(default=None, compare=False)

    # Python-API sugar so library users can write cube(1) | ball(1.2)
    def __or__(self, other: "Shape") -> "Shape":
        return Shape("union", (), (self, other))

    def __and__(self, other: "Shape") -> "Shape":
        return Shape("intersect", (), (self, other))


def scalar_params(expr: Scalar) -> set[str]:
    """Every $name an expression reads."""
    if isinstance(expr, Param):
        return {expr.name}
    if isinstance(expr, Unary):
        return scalar_params(expr.arg)
    if isinstance(expr, Binary):
        return scalar_params(expr.left) | scalar_params(expr.right)
    if isinstance(expr, Func):
        return set().union(*(scalar_params(a) for a in expr.args)) if expr.args else set()
    return set()


def shape_params(shape: Shape) -> set[str]:
    """Every $name a shape tree reads."""
    names: set[str] = set()
    for a in shape.args:
        names |= scalar_params(a)
    for c in shape.children:
        names |= shape_params(c)
    return names


def structure(shape: Shape) -> object:
    """The part of a shape that determines kernel source: kinds and tree shape, no values."""
    return [shape.kind, [_scalar_structure(a) for a in shape.args], [structure(c) for c in shape.children]]


def _scalar_structure(expr: Scalar) -> object:
    # Values are not structure, but coordinate formulas (gauge) are.
    if isinstance(expr, (Const, Param)):
        return "v"
    if isinstance(expr, Coord):
        return ["c", expr.index]
    if isinstance(expr, Unary):
        return [expr.op, _scalar_structure(expr.arg)]
    if isinstance(expr, Binary):
        return [expr.op, _scalar_structure(expr.left), _scalar_structure(expr.right)]
    return [expr.name, [_scalar_structure(a) for a in expr.args]]


def structure_hash(*shapes: Shape) -> str:
    return hashlib.sha256(json.dumps([structure(s) for s in shapes]).encode()).hexdigest()
