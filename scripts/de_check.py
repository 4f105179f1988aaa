#!/usr/bin/env python3
"""Fixed step factors, render.fudge = "auto" and render.de = "stretch" against a careful march, shape by shape
(issue 22's table): for an exterior view (Fig. 1a, its fudge 0.7) and an interior one (Fig. 3d, 0.373), each
shape of inversion put in place of the scene's, the scene's small frame in each mode (MODES) against a march
to the same surface in 8x smaller steps (clbox check-de's comparison, in each frame's own dr rule): hit masks
that differ (holes, spurious hits), hits > 5% deeper, the overstep share, the shape's largest stretch of one
inversion, and the time of each frame (median of 3, side by side in this process; "auto"'s measurement
apart, once per scene). JSON to docs/performance/de-check-DATE.json.

    python scripts/de_check.py                 # 128x72
    python scripts/de_check.py --size 96x54    # quicker
    python scripts/de_check.py --sweep         # Fig. 3d's hard shapes: error and time per step, scalar and stretch
"""
from __future__ import annotations

import argparse
import datetime
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SHAPES = ["sphere({r})", "cube({r})", "box({r}, {q}, {r})", "ellipsoid({r}, {q}, {r})", "octahedron({r})",
          "rotate(octahedron({r}), y=20)", "cube({r}) | sphere({u})", "cube({r}) & sphere({u})",
          "supershape3(8, 0.3, 0.3, 0.3, 1, 1)"]
VIEWS = {"fig1a (exterior)": ("fig1a.toml", 1.0), "fig3d (interior)": ("fig3d.toml", 2.528)}
# each shape three ways: the view's own fixed factor, render.fudge = "auto" (the NOMINAL surface, a measured
# step), and render.de = "stretch" (dr by the fold's true stretch) at the view's factor
MODES = {"fixed": [], "auto": ["render.fudge=auto"], "stretch": ["render.de=stretch"]}


def _timed(renderer, scene, passes) -> tuple[dict, float]:
    times, out = [], None
    for _ in range(3):
        t0 = time.perf_counter()
        out = renderer.render(scene, passes=passes).passes
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


SWEEP_SHAPES = ["box(2.528, 0.632, 2.528)", "octahedron(2.528)", "supershape3(8, 0.3, 0.3, 0.3, 1, 1)"]


def sweep(renderer, size, time_size) -> int:
    """Step error and time per step on Fig. 3d's interior, the scalar rule against the stretch rule: which
    buys the smaller error for the time."""
    from clbox.engine.fudge import compare, depth, small, stepped
    from clbox.scene.loader import load_scene

    for shape in SWEEP_SHAPES:
        for de in ("scalar", "stretch"):
            base = small(load_scene(ROOT / "animations" / "paper" / "fig3d.toml",
                                    [f"fractal.shape={shape}", f"render.de={de}"]), size)
            ref = depth(renderer, stepped(base, 0.03))
            for f in (0.15, 0.22, 0.3, 0.373102, 0.5):
                c = compare(depth(renderer, stepped(base, f)), ref, f)
                _, seconds = _timed(renderer, stepped(small(base, time_size), f), ("Z",))
                print(f"{shape:36s} {de:7s} step {f:5.3f} mask {100 * c.mask:5.2f}% "
                      f"deeper {100 * c.deeper_of_hits:5.2f}% of hits  {seconds:.3f} s",
                      flush=True)
    return 0


def main() -> int:
    from clbox.dsl import compile_shape
    from clbox.engine import Renderer
    from clbox.engine.fudge import compare, depth, resolve, small, step_value, stepped
    from clbox.jobs.check_de import MARCH_PASSES, REFERENCE_STEP, STEP_FACTOR, overstep_share
    from clbox.scene.loader import load_scene
    from clbox.shapes.stretch import largest_stretch

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="128x72")
    ap.add_argument("--time-size", default="320x180", help="the size each mode's frame is timed at")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--sweep", action="store_true", help="steps 0.15-0.5 with the scalar and the stretch rule")
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    time_size = tuple(int(v) for v in a.time_size.split("x"))
    renderer = Renderer()
    if a.sweep:
        return sweep(renderer, size, time_size)
    rows = []
    print(f"{'view':18s} {'shape':34s} {'stretch':>7s} {'mode':>7s} {'step':>6s} {'mask':>6s} {'deeper':>7s} "
          f"{'overstep':>8s} {'time':>7s} {'ratio':>5s}")
    for view, (file, r) in VIEWS.items():
        for template in SHAPES:
            shape = template.format(r=r, q=round(0.25 * r, 6), u=round(1.2 * r, 6))
            stretch = largest_stretch(compile_shape(shape, 3).shape, 3)[0]
            base = None
            for mode, extra in MODES.items():
                scene = load_scene(ROOT / "animations" / "paper" / file, [f"fractal.shape={shape}", *extra])
                scene, measured = resolve(scene, renderer)
                fudge = step_value(scene)
                own = small(scene, size)
                ref = depth(renderer, stepped(own, min(REFERENCE_STEP, fudge / STEP_FACTOR)))
                frame = renderer.render(own, passes=MARCH_PASSES)
                _, seconds = _timed(renderer, small(scene, time_size), ("Z",))
                c = compare(frame.passes["Z"].astype(float), ref, fudge)
                over = overstep_share(renderer, own, frame)
                base = base or seconds
                row = {"view": view, "shape": shape, "mode": mode, "step": round(fudge, 6),
                       "surface_fudge": scene.render.fudge,
                       "measure_seconds": round(measured.seconds, 3) if measured else 0.0,
                       "largest_stretch": round(stretch, 4),
                       "pixels": c.pixels, "mask_differ": round((c.holes + c.spurious) / c.pixels, 5),
                       "holes": round(c.holes / c.pixels, 5), "spurious": round(c.spurious / c.pixels, 5),
                       "deeper_of_hits": round(c.deeper_of_hits, 5), "overstep_of_hits": round(over, 5),
                       "seconds": round(seconds, 4), "time_ratio": round(seconds / base, 3)}
                rows.append(row)
                print(f"{view:18s} {shape:34s} {stretch:7.3f} {mode:>7s} {fudge:6.3f} "
                      f"{100 * row['mask_differ']:5.2f}% {100 * row['deeper_of_hits']:6.2f}% {100 * over:7.2f}% "
                      f"{seconds:6.3f}s {seconds / base:5.2f}", flush=True)
    for mode in MODES:
        these = [r for r in rows if r["mode"] == mode]
        met = [r for r in these if r["mask_differ"] <= 0.005 and r["deeper_of_hits"] < 0.01]
        print(f"{mode}: meets the targets (masks >= 99.5% agree, < 1% of hits > 5% deeper) in {len(met)} of "
              f"{len(these)}; time against fixed: median {statistics.median(r['time_ratio'] for r in these):.2f}, "
              f"max {max(r['time_ratio'] for r in these):.2f}")
    out = a.out or ROOT / "docs" / "performance" / f"de-check-{datetime.date.today().isoformat()}.json"
    out.write_text(json.dumps({"date": datetime.date.today().isoformat(), "size": list(size),
                               "time_size": list(time_size),
                               "device": renderer.describe(), "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
