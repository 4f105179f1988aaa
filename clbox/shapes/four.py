"""4D shapes: the 24-cell (the tesseract, 16-cell and hypersphere are aliases of the generic shapes)."""
from __future__ import annotations

import itertools

import numpy as np

from .planar import SIZE
from .registry import ParamSpec, Primitive, argmax_terms, inv, linf_terms, norm, radial_grad, register, squared

FOUR_D = frozenset({4})


def _cell24_normals() -> np.ndarray:
    """The 24 unit facet normals: +-e_i (the tesseract's 8 facets) and (+-1, +-1, +-1, +-1)/2 (the
    16-cell's 16 facets); every facet lies at distance h."""
    axes = [s * e for e in np.eye(4) for s in (1.0, -1.0)]
    halves = [np.array(s) / 2.0 for s in itertools.product((1.0, -1.0), repeat=4)]
    return np.array(axes + halves)


_CELL24 = _cell24_normals()


def _cell24_ref(q, v, kids, dim, **_):
    u = q / norm(q)[:, None]
    return v[0] / np.max(u @ _CELL24.T, axis=1)


register(Primitive(
    name="cell24", dims=FOUR_D,
    params=[ParamSpec("h", default=1.0, **SIZE, doc="inradius (centre to facet)")],
    # The tesseract |x_i| <= h intersected with the 16-cell L1 <= 2h.
    emit=lambda c: f"return {c.slot(0)} * v_len(q) / L_MAX(clbox_linf(q), (real)0.5 * clbox_l1(q));",
    gauge2=lambda c: squared(f"L_MAX(clbox_linf(q), (real)0.5 * clbox_l1(q)) * {inv(c.slot(0))}"),
    grad=lambda c: (argmax_terms([*linf_terms(4), ("(real)0.5 * clbox_l1(q)", "v_muls(v_sgn(q), L(0.5))")])
                    + radial_grad(c.slot(0), "d", "gd")),
    reference=_cell24_ref,
    doc="the 24-cell with inradius h: the tesseract of half-side h cut by the 16-cell L1 <= 2h, with its "
        "24 vertices at the permutations of (+-h, +-h, 0, 0) (circumradius h*sqrt(2))",
))
