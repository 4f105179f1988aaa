"""Host-side evaluation of scalar IR in float64: shape arguments per frame, gauge formulas for checks."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .. import ir
from .funcs import FUNCS


def evaluate(expr: ir.Scalar, params: Mapping[str, float], coords: np.ndarray | None = None):
    """Value of expr; with coords (N, dim) a Coord reads column i, giving an (N,) array."""
    if isinstance(expr, ir.Const):
        return expr.value
    if isinstance(expr, ir.Param):
        return float(params[expr.name])
    if isinstance(expr, ir.Coord):
        if coords is None:
            raise ValueError("a coordinate outside a gauge formula")
        return coords[:, expr.index]
    if isinstance(expr, ir.Unary):
        return -evaluate(expr.arg, params, coords)
    with np.errstate(all="ignore"):
        if isinstance(expr, ir.Binary):
            a = np.float64(evaluate(expr.left, params, coords))
            b = np.float64(evaluate(expr.right, params, coords))
            if expr.op == "+":
                return a + b
            if expr.op == "-":
                return a - b
            if expr.op == "*":
                return a * b
            if expr.op == "/":
                return a / b
            return np.power(a, b)
        args = [np.float64(evaluate(a, params, coords)) for a in expr.args]
        return FUNCS[expr.name].host(*args)
