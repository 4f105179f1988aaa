"""The float64 NumPy iteration of a formula: escape iteration and the final DE at points, the oracle
its generated kernels are tested against (and, for the presets, checked against the Mandelbox
reference, clbox.engine.reference, which the kernels of today already match)."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from . import Formula
from .transforms import State


@dataclass(frozen=True)
class _Bound:
    """A shape argument with the frame's $params (what transforms._rho reads)."""

    shape: object
    params_values: Mapping[str, float]


def iterate(formula: Formula, points: np.ndarray, iterations: int, bailout: float,
            params: Mapping[str, float] | None = None, julia: np.ndarray | None = None,
            test_after: int = -1):
    """(de, escape iteration, z, dr) at points (N, dim): ``iterations`` iterations of the formula's
    sequence, a point stopping once |z| > bailout (its iteration: the 0-based one that escaped, else
    ``iterations``); c is the point, or ``julia``. ``test_after``: the bailout (and 2-cycle) tests start
    after this iteration (a 2D picture's pre-iterations); de is None for a 2D formula (escape time only)."""
    params = dict(params or {})
    z = np.array(points, dtype=np.float64).reshape(-1, formula.dim)
    n = len(z)
    c = z.copy() if julia is None else np.broadcast_to(np.asarray(julia, np.float64), z.shape).copy()
    dr = np.ones(n)
    iters = np.full(n, iterations, dtype=np.int64)
    alive = np.ones(n, dtype=bool)
    prepared = [[(t, t.values(params), tuple(_Bound(s.shape, params) for s in t.shapes)) for t in st.transforms]
                for st in formula.stages]
    before = [z.copy(), z.copy()] if formula.cycle else []  # z one and two iterations ago (the 2-cycle test)
    with np.errstate(all="ignore"):
        for i, k in enumerate(formula.sequence(iterations)):
            idx = np.nonzero(alive)[0]
            if not len(idx):
                break
            s = State(z[idx], dr[idx], c[idx])
            for t, values, shapes in prepared[k]:
                t.transform.apply(s, values, shapes, formula.dim)
            w = formula.stages[k].weight
            if w != 1:  # Mandelbulber2's blend: z and dr lerped from the stage's input
                s.z = z[idx] + (s.z - z[idx]) * w
                s.dr = w * s.dr + (1 - w) * dr[idx]
            z[idx], dr[idx] = s.z, s.dr
            out = np.sum(s.z * s.z, axis=1) > bailout ** 2
            if formula.cycle:
                back = s.z - before[1][idx]
                out |= np.sum(back * back, axis=1) < formula.cycle
                before = [z.copy(), before[0]]
            if i <= test_after:
                continue
            iters[idx[out]] = i
            alive[idx[out]] = False
        de = formula.final.de(z, dr, formula.final_values, iterations) if formula.dim >= 3 else None
    return de, iters, z, dr
