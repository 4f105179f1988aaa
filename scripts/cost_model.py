#!/usr/bin/env python3
"""The cost model: how render time grows with pixels, AA samples, iterations, march steps and the
shape, measured on this machine (the packet kernel, kernel time only, median of repeats).

    python scripts/cost_model.py                  # table + docs/performance/cost_model.{json,png}
    python scripts/cost_model.py --repeats 5 --no-plot

Every curve varies one thing of the Figure 3c scene (3D, sphere fold, 320x180 unless said) or of
Figure 3b (2D). The plot needs matplotlib (pip install matplotlib); the JSON does not.
`clbox animate --dry-run` applies the model the other way round: it measures the cost per sample of
a few probe frames and scales it by pixels x AA^2.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from clbox.engine import Renderer  # noqa: E402
from clbox.scene.loader import load_scene  # noqa: E402

PAPER = REPO / "animations" / "paper"
OUT = REPO / "docs" / "performance"

SHAPES = [
    ("sphere", "sphere(2.528)"),
    ("cube", "cube(2.528)"),
    ("rotated cube", "rotate(cube(2.528), x=20, y=30)"),
    ("sphere | cube", "sphere(2.9) | cube(2.528)"),
    ("blend", "blend(sphere(2.528), cube(2.528), 0.5)"),
    ("pnorm p=6", "pnorm(2.528, 6)"),
    ("octahedron", "octahedron(2.528)"),
    ("dodecahedron", "dodecahedron(2.528)"),
    ("union of 4", "sphere(2.9) | cube(2.528) | octahedron(2.3) | rotate(cube(2.4), z=45)"),
    ("supershape3", "supershape3(2.528, 4, 5, 5, 5, 4, 5, 5, 5)"),
]


def measure(r: Renderer, scene, repeats: int) -> float:
    r.render(scene, passes=("RGBA",))  # build + warm
    return statistics.median(r.render(scene, passes=("RGBA",)).seconds for _ in range(repeats))


def curves(repeats: int) -> dict:
    r = Renderer(kernel="packet")
    base3 = load_scene(PAPER / "fig3c.toml")
    base2 = load_scene(PAPER / "fig3b.toml")
    out: dict[str, list[dict]] = {}

    def point(curve, label, x, scene, px):
        t = measure(r, scene, repeats)
        out.setdefault(curve, []).append({"label": label, "x": x, "seconds": t, "ns_per_sample": t / px * 1e9})
        print(f"{curve:<12} {label:<16} {t * 1e3:9.1f} ms  {t / px * 1e9:8.0f} ns/sample", flush=True)

    for w, h in [(160, 90), (320, 180), (640, 360), (960, 540), (1280, 720)]:
        s = base3.replace(**{"render.width": w, "render.height": h})
        point("pixels", f"{w}x{h}", w * h / 1e6, s, w * h)
    for aa in (1, 2, 3, 4):
        s = base3.replace(**{"render.aa": aa})
        point("aa", f"aa {aa}", aa * aa, s, 320 * 180 * aa * aa)
    for it in (4, 8, 12, 17, 24, 32):
        s = base3.replace(**{"fractal.iterations": it})
        point("iterations", f"{it}", it, s, 320 * 180)
    for steps in (25, 50, 100, 200, 474, 1000):
        s = base3.replace(**{"render.max_steps": steps})
        point("max_steps", f"{steps}", steps, s, 320 * 180)
    for k, (label, text) in enumerate(SHAPES):
        s = base3.replace(**{"fractal.shape": text})
        point("shape", label, k, s, 320 * 180)
    for n in (256, 512, 1024):
        s = base2.replace(**{"render.width": n, "render.height": n})
        point("pixels_2d", f"{n}x{n}", n * n / 1e6, s, n * n)
    return {"device": r.describe(), "kernel": "packet", "scene_3d": "fig3c 320x180", "scene_2d": "fig3b",
            "repeats": repeats, "curves": out}


def plot(data: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = data["curves"]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.5))
    specs = [("pixels", "megapixels (Fig. 3c)", "seconds"), ("aa", "AA samples per pixel (aa^2)", "seconds"),
             ("iterations", "fractal.iterations", "seconds"), ("max_steps", "render.max_steps", "seconds"),
             ("pixels_2d", "megapixels (Fig. 3b, 2D)", "seconds")]
    for ax, (key, xlabel, ylabel) in zip(axes.flat, specs):
        xs = [p["x"] for p in c[key]]
        ys = [p["seconds"] for p in c[key]]
        ax.plot(xs, ys, "o-")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    ax = axes.flat[5]
    shp = c["shape"]
    ax.barh([p["label"] for p in shp], [p["ns_per_sample"] for p in shp])
    ax.set_xscale("log")
    ax.set_xlabel("ns per sample at 320x180, log scale (Fig. 3c camera)")
    ax.invert_yaxis()
    fig.suptitle(f"clbox render time (packet kernel, kernel time, median of {data['repeats']}) on "
                 f"{data['device'].split('/')[-1].strip()}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-plot", action="store_true")
    ap.add_argument("--plot-only", action="store_true", help="re-plot the saved JSON, measure nothing")
    a = ap.parse_args(argv)
    if a.plot_only:
        plot(json.loads((OUT / "cost_model.json").read_text()), OUT / "cost_model.png")
        return 0
    data = curves(a.repeats)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "cost_model.json").write_text(json.dumps(data, indent=1))
    if not a.no_plot:
        try:
            plot(data, OUT / "cost_model.png")
        except ImportError:
            print("matplotlib is not installed: no plot (pip install matplotlib)", file=sys.stderr)
    print(f"wrote {OUT / 'cost_model.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
