"""Float64 NumPy evaluation of a whole shape tree: the oracle the OpenCL code is tested against."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .. import ir
from ..ir.evaluate import evaluate
from .registry import REGISTRY


def rho_reference(shape: ir.Shape, dim: int, directions: np.ndarray, params: Mapping[str, float] | None = None):
    """rho at each direction (N, dim); the zero vector reads as +x, as in the kernels."""
    params = params or {}
    q = np.array(directions, dtype=np.float64).reshape(-1, dim)
    zero = ~np.any(q != 0, axis=1)
    q[zero] = np.eye(dim)[0]
    return _eval(shape, dim, q, params)


def _eval(node: ir.Shape, dim: int, q: np.ndarray, params) -> np.ndarray:
    prim = REGISTRY[node.kind]
    vals = tuple(float(evaluate(a, params)) for a in node.args) if prim.name != "gauge" else ()
    kids = [lambda p, c=c: _eval(c, dim, p, params) for c in node.children]
    with np.errstate(all="ignore"):
        return np.asarray(prim.reference(q, vals, kids, dim, node=node, params=params), dtype=np.float64)
