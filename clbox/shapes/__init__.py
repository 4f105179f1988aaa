"""Shape registry and the Python API that mirrors the DSL.

    from clbox.shapes import cube, ball, rotate
    s = rotate(cube(1), y="$spin") | ball(1.2)
    compile_shape(s, dim=3)

Each function renders canonical DSL text, so a shape built in Python is checked, compiled and
reported exactly like one written in a scene file.
"""
from __future__ import annotations

from dataclasses import dataclass

# Importing these modules registers their shapes, in this order (the order of REGISTRY).
# isort: off
from . import generic, combinators  # noqa: F401  (registration)
from . import planar, solid, four  # noqa: F401  (registration)
# isort: on
from .registry import REGISTRY, all_names, lookup


@dataclass(frozen=True)
class ShapeExpr:
    """A shape built from Python; ``dsl`` is its text in the shape language."""

    dsl: str

    def __or__(self, other: "ShapeExpr") -> "ShapeExpr":
        return ShapeExpr(f"({self.dsl} | {_arg(other)})")

    def __and__(self, other: "ShapeExpr") -> "ShapeExpr":
        return ShapeExpr(f"({self.dsl} & {_arg(other)})")

    def __str__(self) -> str:
        return self.dsl


def _arg(v) -> str:
    if isinstance(v, ShapeExpr):
        return v.dsl
    if isinstance(v, str):  # "$spin" or a DSL scalar expression
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"expected a shape, a number or a '$param' string, got {v!r}")
    return repr(float(v))


def _maker(name: str):
    def make(*args, **kwargs) -> ShapeExpr:
        parts = [_arg(a) for a in args] + [f"{k}={_arg(v)}" for k, v in kwargs.items()]
        return ShapeExpr(f"{name}({', '.join(parts)})")
    make.__name__ = name
    found = lookup(name)
    if found is None:
        raise AttributeError(name)
    prim, _ = found
    make.__doc__ = prim.doc
    return make


def __getattr__(name: str):
    if lookup(name) is not None:
        return _maker(name)
    raise AttributeError(name)


__all__ = ["ShapeExpr", "REGISTRY", "all_names", "lookup", *all_names()]
