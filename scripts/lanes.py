#!/usr/bin/env python3
"""Packet widths side by side: the paper's scenes rendered with each lane count, interleaved.

    python scripts/lanes.py                                   # 8, 16, 32 lanes; Fig. 1a, 3c, 3d, 4b, 5a
    python scripts/lanes.py --lanes 4,8,16 --precision double --scenes fig3c,fig3d,fig1a

Why: the default packet width comes from the device (clbox.engine.render.device_lanes: two of its
preferred vectors); this is how that rule is checked on a new machine. Each round renders every scene
once with every width (so a load that comes and goes falls on all of them alike), after one untimed
render each (the build); the medians over rounds and the speed-up over the first width are printed.
The renders use the scenes' own shading at --size, one sample per pixel.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from clbox.config import Settings  # noqa: E402
from clbox.engine import Renderer  # noqa: E402
from clbox.scene.loader import load_scene  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default="fig1a,fig3c,fig3d,fig4b,fig5a", help="paper scene names")
    ap.add_argument("--lanes", default="8,16,32", help="lane counts; the first is the baseline")
    ap.add_argument("--precision", choices=("float", "double"), default="float")
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--device", default=None, help="a device spec as for clbox --device (default: clbox's choice)")
    a = ap.parse_args(argv)
    width, height = (int(v) for v in a.size.lower().split("x"))
    lanes = [int(v) for v in a.lanes.split(",")]
    renderers = {n: Renderer(settings=Settings(lanes=n, device=a.device)) for n in lanes}
    scenes = {name: load_scene(REPO / "animations" / "paper" / f"{name}.toml").replace(
        **{"render.width": width, "render.height": height, "render.aa": 1, "render.precision": a.precision})
        for name in a.scenes.split(",")}
    for scene in scenes.values():
        for r in renderers.values():
            r.render(scene)
    times: dict[tuple[str, int], list[float]] = {}
    for _ in range(a.rounds):
        for name, scene in scenes.items():
            for n, r in renderers.items():
                t0 = time.perf_counter()
                r.render(scene)
                times.setdefault((name, n), []).append(time.perf_counter() - t0)
    device = next(iter(renderers.values())).describe()
    print(f"{device}; {a.precision}, {a.size}, medians of {a.rounds} interleaved rounds (s, speed-up over "
          f"{lanes[0]} lanes)")
    for name in scenes:
        base = statistics.median(times[(name, lanes[0])])
        cells = [f"{n}: {statistics.median(times[(name, n)]):.3f} ({base / statistics.median(times[(name, n)]):.2f}x)"
                 for n in lanes]
        print(f"  {name:8s} " + "  ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
