"""``render.fudge``: the ray march's DE step factor, a number or "auto" (and ``render.de``, dr's rule).

The march stops where DE x fudge < t x detail: ``fudge`` and ``detail`` make a scene's *surface* (and its
look: the shading's AO and shadows step by fudge too). The march steps by DE x ``render.step`` (0: the
fudge, the reference shaders' single factor). A march to the same surface in smaller steps is the scene
with a smaller step (``stepped``); against it, a frame's step error is what differs: holes, spurious hits,
hits that land deeper (``compare``, clbox check-de).

"auto" keeps the surface of the paper presets' factor (``NOMINAL``, the model's old default number) and
steps by the largest step up to it whose small frame (``AUTO_SIZE``) differs from the careful march by less
than the targets (``AUTO_MASK`` of the pixels in the hit mask, ``AUTO_DEEPER`` of the hits > 5% deeper),
found by bisection on log(step), as Mandelbulber2's DE-factor optimiser does; a scene that meets them at
NOMINAL renders exactly as it did with that number. The measurement is a function of the frame's scene
alone (camera included), memoised per process, so a frame renders the same in any order, process or tile.
The renderer resolves it (``resolve``) before anything reads the factor; the frame's log (the sequence
manifest, ``clbox render``'s report) records the step and what its measurement found.

``render.de = "stretch"`` multiplies dr by the shape fold's true stretch (the largest singular value of
its Jacobian, from the shapes' compiled gradients: kernels/mandelbox.h CLBOX_DE_STRETCH), so the estimate
is a bound where the theory of docs/distance-estimate.md says it is. Measured, it does not pay: at equal
time the scalar rule with a smaller factor has the smaller step error (docs/distance-estimate.md).
"""
from __future__ import annotations

import json
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..scene.overrides import ONE_SAMPLE

NOMINAL = 0.373102  # the surface "auto" keeps: the paper presets' factor, the model's default number
AUTO_SIZE = (96, 54)
AUTO_MAX = NOMINAL  # the boldest step "auto" takes: never bolder than the presets (there, their pixels exactly)
CAREFUL = 8  # the careful march: the step / 8 with 8x the steps (the same surface)
AUTO_MASK = 0.0025  # "auto"'s targets, half issue 22's (>= 99.5% of hit masks agree, < 1% of hits deeper)
AUTO_DEEPER = 0.005
BISECT = 5  # log-bisection steps between the careful factor and AUTO_MAX: to within 1.1x
DEEPER = 0.05  # a hit this much deeper (relative) than the careful march's counts as a wrong depth


def fudge_auto(scene) -> bool:
    """Whether the scene's step factor is measured (``render.fudge = "auto"``)."""
    f = scene.render.fudge
    return isinstance(f, str) and f.strip() == "auto"


def stretch_de(scene) -> bool:
    """Whether dr takes the shape fold's true stretch (``render.de = "stretch"``)."""
    return scene.render.de == "stretch"


def fudge_value(scene) -> float:
    """The DE step factor: the scene's number; for "auto" not yet resolved, the surface's NOMINAL."""
    f = scene.render.fudge
    if isinstance(f, str):
        if f.strip() != "auto":
            raise SceneError(f"render.fudge must be a number or \"auto\", got {f!r}")
        return NOMINAL
    return float(f)


def step_value(scene) -> float:
    """The march's step factor: render.step, or the fudge where it is 0."""
    return float(scene.render.step) if scene.render.step > 0 else fudge_value(scene)


def stepped(scene, step: float):
    """The scene marched to its own surface with step factor ``step``, with as many more steps as the smaller
    factor needs (never fewer than the scene's)."""
    own = step_value(scene)
    steps = int(scene.render.max_steps)
    return scene.replace(**{"render.step": float(step),
                            "render.max_steps": int(min(1_000_000, max(steps, math.ceil(steps * own / step))))})


def small(scene, size: tuple[int, int]):
    """The scene's small frame: one sample, no lens, mono (an equirect one 2:1, its projection's shape)."""
    w, h = size
    if scene.camera.projection == "equirect":
        w = 2 * h
    return scene.replace(**{**ONE_SAMPLE, "render.width": w, "render.height": h, "camera.aperture": 0.0,
                            "camera.stereo": "off"})


@dataclass
class Comparison:
    fudge: float  # the step factor the frame marched with (its surface is the careful march's)
    pixels: int
    holes: int  # the careful march hits, this one does not
    spurious: int  # this one hits, the careful one does not
    deeper: int  # both hit, this one more than DEEPER deeper
    hits: int = 0  # this one's hits

    @property
    def differ(self) -> float:
        return (self.holes + self.spurious + self.deeper) / max(self.pixels, 1)

    @property
    def mask(self) -> float:
        """The share of pixels whose hit masks differ."""
        return (self.holes + self.spurious) / max(self.pixels, 1)

    @property
    def deeper_of_hits(self) -> float:
        return self.deeper / max(self.hits, 1)

    def meets_auto(self) -> bool:
        return self.mask <= AUTO_MASK and self.deeper_of_hits <= AUTO_DEEPER

    def line(self) -> str:
        def pct(n: int) -> str:
            return f"{100 * n / max(self.pixels, 1):.2f}%"

        return (f"step {self.fudge:.6g}: {100 * self.differ:.2f}% of pixels differ (holes {pct(self.holes)}, "
                f"spurious hits {pct(self.spurious)}, > {DEEPER:.0%} deeper {pct(self.deeper)})")


def compare(z: np.ndarray, ref: np.ndarray, fudge: float) -> Comparison:
    """A frame's Z pass against the careful march's."""
    hit, ref_hit = np.isfinite(z), np.isfinite(ref)
    both = hit & ref_hit
    with np.errstate(invalid="ignore"):  # misses are inf: only pixels that both hit are compared
        deeper = both & (np.where(both, z - ref, 0.0) > DEEPER * np.maximum(np.where(both, ref, 0.0), 1e-12))
    return Comparison(fudge, int(z.size), int((ref_hit & ~hit).sum()), int((hit & ~ref_hit).sum()),
                      int(deeper.sum()), int(hit.sum()))


def depth(renderer, scene) -> np.ndarray:
    return renderer.render(scene, passes=("Z",)).passes["Z"].astype(np.float64)


@dataclass(frozen=True)
class Measured:
    """What "auto" chose for a scene and what it cost."""

    step: float
    max_steps: int
    at_choice: Comparison
    renders: int
    seconds: float

    def log(self) -> dict:
        return {"fudge": NOMINAL, "step": round(self.step, 6), "max_steps": self.max_steps,
                "mask_differ": round(self.at_choice.mask, 5), "deeper_of_hits": round(self.at_choice.deeper_of_hits, 5),
                "renders": self.renders, "seconds": round(self.seconds, 3)}


def measure(scene, renderer, size: tuple[int, int] = AUTO_SIZE) -> Measured:
    """The largest step factor in [careful, AUTO_MAX] whose small frame reaches the NOMINAL surface within
    the targets, by bisection on log(step) (the careful factor meets them by construction)."""
    t0 = time.perf_counter()
    base = small(scene.replace(**{"render.fudge": NOMINAL, "render.step": 0.0}), size)
    careful = NOMINAL / CAREFUL
    ref = depth(renderer, stepped(base, careful))
    renders = 1

    def at(f: float) -> Comparison:
        nonlocal renders
        renders += 1
        return compare(depth(renderer, stepped(base, f)), ref, f)

    lo, best = careful, compare(ref, ref, careful)
    hi_c = at(AUTO_MAX)
    if hi_c.meets_auto():
        lo, best = AUTO_MAX, hi_c
    else:
        hi = AUTO_MAX
        for _ in range(BISECT):
            mid = math.sqrt(lo * hi)
            c = at(mid)
            if c.meets_auto():
                lo, best = mid, c
            else:
                hi = mid
    return Measured(lo, stepped(base, lo).render.max_steps, best, renders, time.perf_counter() - t0)


_MEMO: OrderedDict[str, Measured] = OrderedDict()
_MEMO_SIZE = 64
_MEMO_LOCK = threading.Lock()  # the studio's render thread and its caller resolve at once


def _key(scene, camera: bool = True) -> str:
    """What the measurement depends on: the scene less its look, size and sampling (the small frame's);
    camera=False: less its camera too (an interactive view measures once per fractal, not per move)."""
    data = scene.to_dict()
    for section in ("shading", "shading2d", "output") + (() if camera else ("camera",)):
        data.pop(section, None)
    render = dict(data.get("render", {}))
    for k in ("width", "height", "aa", "noise", "min_samples", "max_samples", "time_samples", "shutter",
              "shutter_offset", "denoise"):
        render.pop(k, None)
    data["render"] = render
    data.pop("name", None)
    return json.dumps(data, sort_keys=True, default=str)


def _device(renderer) -> str:
    """The device a measurement ran on (packet and scalar kernels give the same bits; devices need not)."""
    describe = getattr(renderer, "describe", None)
    return describe() if callable(describe) else ""


def resolve(scene, renderer):
    """(the scene with "auto" replaced by the NOMINAL surface, its measured step and the steps that needs,
    what was measured or None): scenes with a number pass through; a 2D scene (no march) or one that sets
    render.step takes the NOMINAL surface unmeasured."""
    if not fudge_auto(scene):
        return scene, None
    if scene.fractal.dim < 3 or scene.render.step > 0:  # no march, or a step given: nothing to measure
        return scene.replace(**{"render.fudge": NOMINAL}), None
    key = _key(scene, getattr(renderer, "auto_camera", True)) + "\0" + _device(renderer)
    with _MEMO_LOCK:
        found = _MEMO.get(key)
        if found is not None:
            _MEMO.move_to_end(key)
    if found is None:  # measured outside the lock (renders); two threads may both measure: the same result
        found = measure(scene, renderer)
        with _MEMO_LOCK:
            _MEMO[key] = found
            while len(_MEMO) > _MEMO_SIZE:
                _MEMO.popitem(last=False)
    return scene.replace(**{"render.fudge": NOMINAL, "render.step": found.step,
                            "render.max_steps": found.max_steps}), found


def resolved_like(scene, resolved):
    """``scene`` (another time of the same frame) marched with ``resolved``'s measured settings."""
    if not fudge_auto(scene):
        return scene
    r = resolved.render
    return scene.replace(**{"render.fudge": r.fudge, "render.step": r.step, "render.max_steps": r.max_steps})
