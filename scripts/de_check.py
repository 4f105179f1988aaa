#!/usr/bin/env python3
"""How far the scalar-dr march is from a careful one, shape by shape (issue 22's table): for an exterior
view (Fig. 1a, its fudge 0.7) and an interior one (Fig. 3d, 0.373), each shape of inversion put in place of
the scene's, the scene's own small frame against a march with fudge/8 and 8x the steps (clbox check-de's
comparison): holes, spurious hits, hits > 5% deeper, the overstep share, and the shape's largest stretch
of one inversion. JSON to docs/performance/de-check-DATE.json.

    python scripts/de_check.py                 # 128x72
    python scripts/de_check.py --size 96x54    # quicker
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SHAPES = ["sphere({r})", "cube({r})", "box({r}, {q}, {r})", "ellipsoid({r}, {q}, {r})", "octahedron({r})",
          "rotate(octahedron({r}), y=20)", "cube({r}) | sphere({u})", "cube({r}) & sphere({u})",
          "supershape3(8, 0.3, 0.3, 0.3, 1, 1)"]
VIEWS = {"fig1a (exterior)": ("fig1a.toml", 1.0), "fig3d (interior)": ("fig3d.toml", 2.528)}


def main() -> int:
    from clbox.dsl import compile_shape
    from clbox.engine import Renderer
    from clbox.jobs.check_de import MARCH_PASSES, REFERENCE_FUDGE, STEP_FACTOR, _depth, _small, compare, overstep_share
    from clbox.scene.loader import load_scene
    from clbox.shapes.stretch import largest_stretch

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="128x72")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    renderer = Renderer()
    rows = []
    print(f"{'view':18s} {'shape':40s} {'stretch':>7s} {'differ':>7s} {'holes':>6s} {'deeper':>6s} {'overstep':>8s}")
    for view, (file, r) in VIEWS.items():
        for template in SHAPES:
            shape = template.format(r=r, q=round(0.25 * r, 6), u=round(1.2 * r, 6))
            scene = load_scene(ROOT / "animations" / "paper" / file, [f"fractal.shape={shape}"])
            t0 = time.perf_counter()
            fudge, steps = float(scene.render.fudge), int(scene.render.max_steps)
            ref_fudge = min(REFERENCE_FUDGE, fudge / STEP_FACTOR)
            ref_steps = int(math.ceil(steps * fudge / ref_fudge))
            ref = _depth(renderer, _small(scene, size, ref_fudge, ref_steps))
            own = _small(scene, size, fudge, steps)
            passes = renderer.render(own, passes=MARCH_PASSES).passes
            c = compare(passes["Z"].astype(float), ref, fudge)
            over = overstep_share(renderer, own, passes)
            stretch = largest_stretch(compile_shape(shape, 3).shape, 3)[0]
            row = {"view": view, "shape": shape, "fudge": fudge, "largest_stretch": round(stretch, 4),
                   "pixels": c.pixels, "differ": round(c.differ, 5), "holes": round(c.holes / c.pixels, 5),
                   "spurious": round(c.spurious / c.pixels, 5), "deeper": round(c.deeper / c.pixels, 5),
                   "overstep_of_hits": round(over, 5), "seconds": round(time.perf_counter() - t0, 2)}
            rows.append(row)
            print(f"{view:18s} {shape:40s} {stretch:7.3f} {100 * c.differ:6.2f}% {100 * row['holes']:5.2f}% "
                  f"{100 * row['deeper']:5.2f}% {100 * over:7.2f}%", flush=True)
    out = a.out or ROOT / "docs" / "performance" / f"de-check-{datetime.date.today().isoformat()}.json"
    out.write_text(json.dumps({"date": datetime.date.today().isoformat(), "size": list(size),
                               "device": renderer.describe(), "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
