#!/usr/bin/env python3
"""Every shipped 3D/4D scene and animation (its first frame) through clbox check-de at its own settings
(issue 22: "every shipped animation passes check-de at its settings or says what factor it needs"): the
step "auto" chose where the file leaves render.fudge unset, the share of pixels that differ from a march
to the same surface in 8x smaller steps (holes, spurious hits, hits > 5% deeper), whether that is within
the target, and otherwise the largest step that is. JSON to docs/performance/de-shipped-DATE.json.

    python scripts/de_shipped.py                # 96x54, target 0.5%
    python scripts/de_shipped.py --size 128x72 --target 0.25
    python scripts/de_shipped.py --match formulas --set render.de=stretch   # the stretch rule, formulas only
"""
from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def first_scene(path: Path, sets=()):
    """The file's scene, or an animation's first frame, with ``sets`` (KEY=VALUE) applied."""
    from clbox.api import load_animation, load_scene
    from clbox.errors import ClboxError

    try:
        anim = load_animation(path)
    except ClboxError:
        return load_scene(path, list(sets)), False
    scene = anim.scene_at(0)
    for item in sets:  # an animation's frame: the values set on it as --set would (TOML, else a string)
        key, _, text = item.partition("=")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        scene = scene.replace(**{key.strip(): value})
    return scene, True


def main() -> int:
    from clbox.engine import Renderer
    from clbox.errors import ClboxError
    from clbox.jobs.check_de import check_de

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="96x54")
    ap.add_argument("--target", type=float, default=0.5, help="percent of pixels")
    ap.add_argument("--match", default="", help="only the files whose path contains this")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    size = tuple(int(v) for v in a.size.split("x"))
    renderer = Renderer()
    rows = []
    for path in sorted((ROOT / "animations").rglob("*.toml")):
        rel = path.relative_to(ROOT).as_posix()
        if a.match not in rel:
            continue
        try:
            scene, is_animation = first_scene(path, a.sets)
        except ClboxError as err:  # a partial file another one inherits from
            print(f"{rel}: skipped ({str(err).splitlines()[0]})")
            continue
        if scene.fractal.dim == 2:
            continue
        t0 = time.perf_counter()
        c = check_de(scene, renderer, size=size, target=a.target / 100, bisect_steps=4)
        row = {"file": rel, "animation": is_animation, "fudge": scene.render.fudge,
               "step": c.at_scene.fudge, "auto": c.auto is not None, "differ": round(c.at_scene.differ, 5),
               "mask": round(c.at_scene.mask, 5), "deeper_of_hits": round(c.at_scene.deeper_of_hits, 5),
               "ok": c.ok, "best_step": None if c.best is None else round(c.best, 4),
               "overstep_of_hits": round(c.overstep[0], 5) if c.overstep else None,
               "seconds": round(time.perf_counter() - t0, 2)}
        rows.append(row)
        verdict = "meets" if c.ok else (f"needs render.step <= {c.best:.3g}" if c.best else "no step tried meets")
        print(f"{rel:48s} fudge {str(row['fudge']):>8s} step {row['step']:.3f} differ {100 * row['differ']:5.2f}% "
              f"{verdict}", flush=True)
    ok = sum(r["ok"] for r in rows)
    print(f"{ok} of {len(rows)} meet {a.target:g}% at their settings")
    out = a.out or ROOT / "docs" / "performance" / f"de-shipped-{datetime.date.today().isoformat()}.json"
    out.write_text(json.dumps({"date": datetime.date.today().isoformat(), "size": list(size), "target": a.target,
                               "sets": a.sets, "match": a.match,
                               "device": renderer.describe(), "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
