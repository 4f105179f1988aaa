"""The fractal kinds of today as formulas: ``kind = "mandelbox"`` and ``"juliabox"`` are the pipeline
turn (the fold rotation, if any) -> boxfold -> shapefold -> scale -> addc with the Rrrola final DE, the
operations of the paper's kernels in their order (tests/test_formula.py checks the float64 iteration
against clbox.engine.reference at every paper scene)."""
from __future__ import annotations

import numpy as np

from . import Formula, compile_formula


def _num(x: float) -> str:
    return repr(float(x))


def scene_formula(scene) -> tuple[Formula, np.ndarray | None]:
    """The scene's fractal (a clbox.scene.model.Scene) as a formula, and its Julia constant (None: c is the
    point). 2D: the escape-time fold without the reference's z1, z2 terms (a shapefold has none)."""
    f = scene.fractal
    dim = int(f.dim)
    if dim == 2 and (f.z1 != 0 or f.z2 != 0):
        raise ValueError("a 2D scene with z1 or z2 (the reference's figure_3b terms) is not a formula: a "
                         "shapefold has no z terms")
    parts = []
    if dim == 3 and f.rotation_angle % 360 != 0:
        ax, ay, az = (float(v) for v in f.rotation_axis)
        parts.append(f"turn({_num(f.rotation_angle)}, x={_num(ax)}, y={_num(ay)}, z={_num(az)})")
    elif dim == 2 and f.rotation_angle % 360 != 0:
        parts.append(f"turn({_num(f.rotation_angle)})")
    parts.append(f"boxfold({_num(f.fold)})")
    ms = f.min_scale
    inner = "ratio" if str(ms).strip() == "ratio" else f"({ms})"
    centres = [f"{a}={_num(v)}" for a, v in zip("xyzw", list(f.shape_center)[:dim])]
    centres += [f"m{a}={_num(v)}" for a, v in zip("xyzw", list(f.min_center)[:dim])]
    parts.append(f"shapefold(({f.shape}), ({f.min_shape}), inner={inner}, factor={_num(f.min_factor)}, "
                 f"{', '.join(centres)})")
    parts.append(f"scale({_num(f.scale)})")
    parts.append("addc()")
    formula = compile_formula(["; ".join(parts)], dim, final="mandelbox", final_values={"S": float(f.scale)})
    julia = None
    if f.kind == "juliabox":
        julia = np.array((list(map(float, f.julia)) + [0.0] * dim)[:dim])
    return formula, julia
