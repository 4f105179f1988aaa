"""Render every paper figure scene (animations/paper/), then the formula scenes (animations/formulas/: a
row of their own), and a contact sheet of them.

    python scripts/gallery.py                 # docs/gallery/*.jpg and docs/gallery/sheet.png
    python scripts/gallery.py --size 320x180 --noise 0 --aa 1 --out /tmp/gallery   # a quick look

3D and 4D figures render at --size (default 640x360) with adaptive sampling to --noise (default 0.01,
at most --samples 64 per pixel); 2D figures stay square with --aa x --aa samples. The images are
JPEG (quality 95, the scene in ImageDescription: `clbox render --from` works); the sheet lays them out
in justified rows by aspect ratio, labelled with the figure names.

Figures 2b/2c are inversion diagrams: they are drawn with `clbox shape plot` (the grid and its image
under circle and square inversion) beside their 2D Mandelbox scenes. Prints each render's time.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clbox.dsl import compile_shape  # noqa: E402
from clbox.engine import Renderer  # noqa: E402
from clbox.jobs.still import still_metadata  # noqa: E402
from clbox.output import srgb_decode, write_image  # noqa: E402
from clbox.output.sheet import justified_sheet  # noqa: E402
from clbox.plotting import inversion_diagram  # noqa: E402
from clbox.scene.loader import load_scene  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "gallery")
    ap.add_argument("--size", default="640x360", help="WxH for the 3D/4D figures (2D figures stay square)")
    ap.add_argument("--aa", type=int, default=3, help="samples per pixel per axis (2D, and 3D with --noise 0)")
    ap.add_argument("--noise", type=float, default=0.01, help="adaptive sampling level of the 3D/4D figures")
    ap.add_argument("--samples", type=int, default=64, help="the most samples a 3D/4D pixel takes")
    ap.add_argument("--sheet-width", type=int, default=1000, help="contact sheet width in pixels")
    ap.add_argument("--only", default=None, metavar="NAMES",
                    help="render only these scenes (comma-separated stems); the sheet reuses the others' images")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    renderer = Renderer()
    frames = []
    print(f"{'figure':28s} {'size':>9s} {'seconds':>8s}")
    formulas = [p for p in sorted((ROOT / "animations" / "formulas").glob("*.toml"))  # scenes, not animations,
                if "\nframes" not in "\n" + p.read_text() and "# not in the gallery" not in p.read_text()]
    only = set(args.only.split(",")) if args.only else None
    for path in sorted((ROOT / "animations" / "paper").glob("*.toml")) + formulas:
        if only is not None and path.stem not in only:
            if (args.out / f"{path.stem}.jpg").is_file():
                frames.append(args.out / f"{path.stem}.jpg")
            continue
        overrides = [f"render.aa={args.aa}"]
        scene = load_scene(path, overrides)
        if scene.fractal.dim != 2:
            w, h = args.size.lower().split("x")
            sampling = [f"render.noise={args.noise}", f"render.max_samples={args.samples}"] if args.noise > 0 else []
            scene = load_scene(path, overrides + [f"render.width={w}", f"render.height={h}"] + sampling)
        t0 = time.perf_counter()
        frame = renderer.render(scene, passes=("RGBA",))
        dt = time.perf_counter() - t0
        out = args.out / f"{path.stem}.jpg"
        write_image(out, frame.passes, still_metadata(scene, frame.kernel_hash), compression="jpeg:95")
        frames.append(out)
        print(f"{path.stem:28s} {scene.render.width:>4d}x{scene.render.height:<4d} {dt:8.2f}", flush=True)
    for name, expr in (("fig2b_diagram", "circle(1)"), ("fig2c_diagram", "square(1)")):
        rgb = inversion_diagram(compile_shape(expr, 2), {}, 256, extent=2.5).astype(np.float32)
        rgba = np.concatenate([srgb_decode(rgb), np.ones(rgb.shape[:2] + (1,), np.float32)], -1)
        out = args.out / f"{name}.png"
        write_image(out, {"RGBA": np.ascontiguousarray(rgba)}, {"shape": expr, "dim": 2})
        figure = args.out / f"{name.split('_')[0]}.jpg"  # beside its figure
        frames.insert(frames.index(figure) + 1 if figure in frames else len(frames), out)
    sheet = justified_sheet(frames, args.out / "sheet.png", width=args.sheet_width, row_height=150)
    print(f"contact sheet: {sheet}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
