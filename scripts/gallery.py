"""Render every paper figure scene (animations/paper/) and a contact sheet of them.

    python scripts/gallery.py                 # docs/gallery/*.png and docs/gallery/sheet.png
    python scripts/gallery.py --size 640x360  # bigger frames
    python scripts/gallery.py --aa 2 --out /tmp/gallery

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
from clbox.output import contact_sheet, srgb_decode, write_image  # noqa: E402
from clbox.plotting import inversion_diagram  # noqa: E402
from clbox.scene.loader import load_scene  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "gallery")
    ap.add_argument("--size", default=None, help="WxH for the 3D/4D figures (2D figures stay square)")
    ap.add_argument("--aa", type=int, default=1)
    ap.add_argument("--thumb", type=int, default=200, help="contact sheet thumbnail width")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    renderer = Renderer()
    frames = []
    print(f"{'figure':28s} {'size':>9s} {'seconds':>8s}")
    for path in sorted((ROOT / "animations" / "paper").glob("*.toml")):
        overrides = [f"render.aa={args.aa}"]
        scene = load_scene(path, overrides)
        if args.size and scene.fractal.dim != 2:
            w, h = args.size.lower().split("x")
            scene = load_scene(path, overrides + [f"render.width={w}", f"render.height={h}"])
        t0 = time.perf_counter()
        frame = renderer.render(scene, passes=("RGBA",))
        dt = time.perf_counter() - t0
        out = args.out / f"{path.stem}.png"
        write_image(out, frame.passes, still_metadata(scene, frame.kernel_hash))
        frames.append(out)
        print(f"{path.stem:28s} {scene.render.width:>4d}x{scene.render.height:<4d} {dt:8.2f}", flush=True)
    for name, expr in (("fig2b_diagram", "circle(1)"), ("fig2c_diagram", "square(1)")):
        rgb = inversion_diagram(compile_shape(expr, 2), {}, 256, extent=2.5).astype(np.float32)
        rgba = np.concatenate([srgb_decode(rgb), np.ones(rgb.shape[:2] + (1,), np.float32)], -1)
        out = args.out / f"{name}.png"
        write_image(out, {"RGBA": np.ascontiguousarray(rgba)}, {"shape": expr, "dim": 2})
        frames.append(out)
    sheet = contact_sheet(frames, args.out / "sheet.png", columns=5, thumb_width=args.thumb, label=True)
    print(f"contact sheet: {sheet}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
