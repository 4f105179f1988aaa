"""A formula that is the Mandelbox's own pipeline renders as the Mandelbox kind (issue 23).

``kind = "mandelbox"`` means the pipeline ``[turn] -> boxfold -> shapefold -> scale -> addc`` with Rrrola's
final DE (clbox.formula.presets.scene_formula writes it out). The other way round: a ``kind = "formula"``
scene whose formula is exactly that pipeline (one stage, one iteration at a time, uniform box fold, a scale
about the origin, ``addc()`` as it is, ``mandelbox(S)`` with the scale's S) is that Mandelbox, so it is
rendered as one: the hand-tuned fold of kernels/mandelbox.h (its squared-gauge forms, hoisted constants),
the empty-space bound and cone marching, and the same pixels bit for bit as the scene written with
``kind = "mandelbox"``. Anything else stays a formula (the generated loop).
"""
from __future__ import annotations

import contextlib
from collections.abc import Iterator

from ..dsl import scalar_to_text, shape_to_text
from .program import scene_formula_of

_AXES = "xyzw"
ENABLED = True


@contextlib.contextmanager
def generated() -> Iterator[None]:
    """Within it, a Mandelbox written as a formula renders through the generated loop (the tests of that
    loop, which the recognition would otherwise route around)."""
    global ENABLED
    was, ENABLED = ENABLED, False
    try:
        yield
    finally:
        ENABLED = was


def as_mandelbox(scene):
    """The ``kind = "mandelbox"`` scene a formula scene is, or None where the formula is anything else."""
    f = scene.fractal
    if not ENABLED or f.kind != "formula" or not f.formula.strip():
        return None
    formula = scene_formula_of(scene)
    if len(formula.stages) != 1 or formula.cycle or formula.repeat_from or formula.final.name != "mandelbox":
        return None
    st = formula.stages[0]
    if (st.iterations, st.start, st.stop, st.weight) != (1, 0, None, 1.0):
        return None
    ts = list(st.transforms)
    turn = ts.pop(0) if ts and ts[0].transform.name == "turn" else None
    if [t.transform.name for t in ts] != ["boxfold", "shapefold", "scale", "addc"]:
        return None
    box, fold, scale, addc = ts
    dim = int(f.dim)
    centres = set(_AXES[:dim]) | {f"m{a}" for a in _AXES[:dim]}
    if (set(box.scalars) - {"F"} or box.names or set(scale.scalars) - {"S"} or addc.scalars or addc.names
            or set(fold.scalars) - {"inner", "factor"} - centres or set(fold.names) - {"inner"}
            or (turn is not None and (dim != 3 or set(turn.scalars) - {"angle", "x", "y", "z"}))):
        return None
    params = scene.params
    S = scale.values(params)["S"]
    if formula.final_values.get("S") != S:  # the kernel's DE takes the fold's own scale
        return None
    v = fold.values(params)
    if "inner" in fold.scalars:
        min_scale: str | float = scalar_to_text(fold.scalars["inner"])
    else:
        min_scale = "ratio"  # inner=ratio, or not given: the shapefold's default
    changes = {
        "fractal.kind": "mandelbox", "fractal.formula": "", "fractal.formula_de": "linear",
        "fractal.fold": float(box.values(params)["F"]), "fractal.scale": float(S),
        "fractal.shape": shape_to_text(fold.shapes[0].shape, dim),
        "fractal.min_shape": shape_to_text(fold.shapes[1].shape, dim),
        "fractal.min_scale": min_scale, "fractal.min_factor": float(v["factor"]),
        "fractal.shape_center": tuple(float(v.get(a, 0.0)) for a in _AXES[:dim]),
        "fractal.min_center": tuple(float(v.get(f"m{a}", 0.0)) for a in _AXES[:dim]),
        "fractal.rotation_angle": 0.0,
    }
    if turn is not None:
        tv = turn.values(params)
        changes["fractal.rotation_angle"] = float(tv["angle"])
        changes["fractal.rotation_axis"] = tuple(float(tv.get(a, 1.0)) for a in "xyz")
    return scene.replace(**changes)
