"""`clbox check-de`: does the scene's march step through its surface? Measured against a careful march.

The ray marcher steps by the distance estimate times ``render.step`` (0: ``render.fudge``) and stops where
DE x fudge < distance x detail. A step that is too large marches through thin structure (holes) or stops
too deep. No setting shows it; this does: the scene is rendered small at its own settings and with a
careful march to the same surface (the step divided by 8, 8x the steps: clbox.engine.fudge.stepped; a
smaller fudge would also thicken the surface, and every bolder march would read "deeper"), and the two hit masks and
depths compared (Mandelbulber2 optimises its DE factor against a share of "missed DE" pixels the same way).
The largest step factor whose frame differs from the careful one in at most ``target`` of its pixels is
found by bisection on the same small renders. A scene with ``render.fudge = "auto"`` is checked at the
step it measures.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..engine.fudge import (
    AUTO_SIZE,
    CAREFUL,
    NOMINAL,
    Comparison,
    Measured,
    compare,
    resolve,
    small,
    step_value,
    stepped,
)
from ..engine.fudge import depth as _depth
from ..engine.overstep import OVERSTEP
from ..errors import ClboxError

REFERENCE_STEP = 0.05
STEP_FACTOR = CAREFUL  # the careful march: the step / 8 (at most REFERENCE_STEP) and 8x the steps, the same surface


@dataclass
class DeCheck:
    scene: str
    size: tuple[int, int]
    reference: tuple[float, int]  # (step, max_steps) of the careful march to the same surface
    at_scene: Comparison
    best: float | None  # the largest step factor that meets the target (None: none of those tried did)
    target: float
    renders: int
    closest: Comparison | None = None  # without a best: the smallest factor tried
    floor: Comparison | None = None  # the careful march against one 25% bolder: its own noise
    fold: list[str] | None = None  # what the fold's shapes say of the DE (fold_report)
    overstep: tuple[float, float] | None = None  # (at the scene's settings, the careful march's): shares of hits
    auto: Measured | None = None  # render.fudge = "auto": what it measured (the settings checked)

    @property
    def ok(self) -> bool:
        return self.at_scene.differ <= self.target

    def lines(self) -> list[str]:
        w, h = self.size
        out = [f"{self.scene} at {w}x{h}, against a march to the same surface in smaller steps (render.step "
               f"{self.reference[0]:.6g}, max_steps {self.reference[1]}):"]
        if self.auto is not None:
            a = self.auto
            out.append(f"  render.fudge = \"auto\" chose render.step = {a.step:.4g} (the surface of fudge {NOMINAL:g}; "
                       f"{a.renders} renders at {AUTO_SIZE[0]}x{AUTO_SIZE[1]}, {a.seconds:.2f} s)")
        out.append(f"  at its settings, {self.at_scene.line()}")
        if self.best is not None:
            out.append(f"  the largest step within {100 * self.target:g}%: {self.best:.4g} (bisection, "
                       f"{self.renders} renders)")
        elif self.closest is not None:
            out.append(f"  no step tried down to {self.closest.fudge:.4g} meets it ({self.renders} renders); there, "
                       f"{self.closest.line()}")
        if self.floor is not None:
            below = self.floor.differ > self.target
            out.append(f"  the careful march's own floor: {100 * self.floor.differ:.2f}% of pixels differ at "
                       f"step {self.floor.fudge:.4g}"
                       + (" (the target is below it: no factor can be shown to meet it at this size)" if below else ""))
        if self.overstep is not None:
            here, careful = self.overstep
            out.append(f"  overstep (the stepped DE at the hit below {OVERSTEP:g} x its threshold, Mandelbulber2's "
                       f"missed DE): {100 * here:.2f}% of hits at its settings, {100 * careful:.2f}% in the careful "
                       f"march")
        out.extend(f"  {line}" for line in self.fold or ())
        verdict = "meets" if self.ok else "does not meet"
        out.append(f"  {verdict} the target ({100 * self.target:g}% of pixels)"
                   + ("" if self.ok or self.best is None else
                      f": set render.step = {self.best:.4g} (the same surface and look; a smaller render.fudge "
                      f"would also thicken the surface), or render.fudge = \"auto\""))
        return out


MARCH_PASSES = ("Z", "overstep")  # what a comparison (Z) and the overstep share (the frame's log) read


def overstep_share(renderer, scene, frame=None) -> float:
    """The share of the frame's hits that went into the surface (clbox.engine.overstep, Mandelbulber2's
    "missed DE"): the overstep pass's, from ``frame`` where it is rendered already."""
    frame = frame or renderer.render(scene, passes=("overstep",))
    return float(frame.meta["overstep_share"])


def check_de(scene, renderer, *, size: tuple[int, int] = (128, 72), target: float = 0.001,
             name: str = "", bisect_steps: int = 7) -> DeCheck:
    """Compare the scene's march with a careful one to the same surface on a small frame; find the largest
    step factor that meets ``target`` (a share of pixels) by bisection between the careful step and the
    scene's (or 1)."""
    if scene.fractal.dim == 2:
        raise ClboxError("check-de is for 3D and 4D scenes: a 2D frame is escape time, not a ray march")
    if not 0 < target < 1:
        raise ClboxError(f"--target must be a share of pixels between 0 and 1 (0.001 = 0.1%), got {target!r}")
    scene, auto = resolve(scene, renderer)  # "auto": the step it measures, then checked like a number
    scene = small(scene, size)
    step = step_value(scene)
    ref_step = min(REFERENCE_STEP, step / STEP_FACTOR)
    careful = stepped(scene, ref_step)
    ref_steps = int(careful.render.max_steps)
    ref_frame = renderer.render(careful, passes=MARCH_PASSES)
    ref = ref_frame.passes["Z"].astype(np.float64)
    own = scene
    own_frame = renderer.render(own, passes=MARCH_PASSES)
    renders = 2

    def at(f: float) -> Comparison:
        nonlocal renders
        renders += 1
        return compare(_depth(renderer, stepped(scene, f)), ref, f)

    floor = at(ref_step * 1.25)  # how much a slightly bolder careful march differs: the measure's noise
    here = compare(own_frame.passes["Z"].astype(np.float64), ref, step)
    lo, hi = ref_step, max(step, 1.0) if here.differ <= target else step
    best = step if here.differ <= target else None
    if best is not None and hi > step:  # the scene is fine: how much further could it go?
        lo = step
    closest = here
    for _ in range(bisect_steps):
        mid = math.sqrt(lo * hi)  # step factors span decades: bisect their logarithm
        c = at(mid)
        if c.differ <= target:
            lo = best = mid
        else:
            hi, closest = mid, c
    overstep = (overstep_share(renderer, own, own_frame), overstep_share(renderer, careful, ref_frame))
    return DeCheck(name or scene.name, size, (ref_step, ref_steps), here, best, target, renders,
                   None if best is not None else closest, floor, fold_report(scene), overstep, auto)


def fold_report(scene, count: int = 4000) -> list[str]:
    """What the fold's shapes say of the scalar dr rule (docs/distance-estimate.md): each shape's largest
    stretch of one inversion (the factor the rule under-counts by), and whether the fold jumps at the
    min-shape boundary, where no dr rule is a bound."""
    from ..engine.reference import Fold
    from ..shapes.reference import rho_reference
    from ..shapes.stretch import largest_stretch, sphere_directions

    if scene.fractal.kind == "formula":
        return _formula_report(scene)
    fold = Fold(scene)
    dim = fold.dim
    out = []
    for key, checked in (("fractal.shape", fold.max_shape), ("fractal.min_shape", fold.min_shape)):
        most, _ = largest_stretch(checked.shape, dim, fold.params)
        out.append(f"{key}: largest stretch of one inversion {most:.3f}"
                   + (" (a sphere: the scalar rule is exact)" if most < 1 + 1e-6 else
                      f" (the scalar dr rule under-counts a fold by up to that: 1/{most:.3f} = {1 / most:.3f})"))
    u = sphere_directions(dim, count)
    with np.errstate(all="ignore"):
        K = rho_reference(fold.min_shape.shape, dim, u, fold.params)
        x = fold.cm + K[:, None] * u  # on the min shape's boundary
        q = x - fold.c
        r2 = np.sum(q * q, axis=1)
        I2 = rho_reference(fold.max_shape.shape, dim, q, fold.params) ** 2
        outside = np.where(r2 < I2, I2 / r2, 1.0)
        inside = (I2 / (K * K) if fold.min_scale is None else fold.min_scale) * fold.min_factor
        jump = np.abs(np.log(inside / outside))
    worst = float(np.nanmax(jump)) if np.isfinite(jump).any() else 0.0
    mode = ("min_scale = \"ratio\"" if fold.min_scale is None else f"min_scale = {fold.min_scale:g}") + (
        f", min_factor = {fold.min_factor:g}" if fold.min_factor != 1 else "")
    if worst < 1e-9:
        out.append(f"the fold is continuous at the min-shape boundary ({mode})")
    else:
        out.append(f"the fold jumps at the min-shape boundary ({mode}): the scale factor changes by up to "
                   f"{math.exp(worst):.3g}x across it, where no dr rule bounds the DE")
    return out


def _formula_report(scene) -> list[str]:
    """A formula's shapes of inversion and their largest stretch, and its transforms whose dr rule is not a
    bound (clbox formula check)."""
    from ..engine.program import scene_formula_of
    from ..shapes.stretch import largest_stretch

    formula = scene_formula_of(scene)
    out = []
    for st in formula.stages:
        for t in st.transforms:
            for s in t.shapes:
                most, _ = largest_stretch(s.shape, formula.dim, scene.params)
                out.append(f"{t.transform.name}: largest stretch of one inversion {most:.3f}"
                           + (" (a sphere: the scalar rule is exact)" if most < 1 + 1e-6 else
                              f" (the scalar dr rule under-counts by up to that: 1/{most:.3f} = {1 / most:.3f})"))
    return out + [line for line in formula.describe() if line.startswith("warning")]
