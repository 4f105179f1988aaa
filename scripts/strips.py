"""A frame strip of every shipped animation (animations/*.toml) for the README.

    python scripts/strips.py            # docs/strips/<animation>.png, 6 frames each at 160x90
    python scripts/strips.py --count 8 --width 240
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clbox.anim.animation import load_animation  # noqa: E402
from clbox.anim.frames import plan  # noqa: E402
from clbox.engine import Renderer  # noqa: E402
from clbox.jobs.sequence import run  # noqa: E402
from clbox.output import contact_sheet  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "strips")
    ap.add_argument("--count", type=int, default=6)
    ap.add_argument("--width", type=int, default=160, help="frame width (height keeps the scene's aspect)")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    renderer = Renderer()
    for path in sorted((ROOT / "animations").glob("*.toml")):
        anim = load_animation(path)
        base = anim.scene_at(0).render
        height = max(2, round(args.width * base.height / base.width))
        frames = sorted({round(i * (anim.frames - 1) / (args.count - 1)) for i in range(args.count)})
        with tempfile.TemporaryDirectory() as tmp:
            job = plan(anim, str(Path(tmp) / "f.%04d.png"), frames,
                       {"render.width": args.width, "render.height": height})
            t0 = time.perf_counter()
            summary = run(job, progress=False, renderer=renderer)
            strip = contact_sheet([t.path for t in job.tasks], args.out / f"{anim.name}.png",
                                  columns=len(frames), thumb_width=args.width)
        print(f"{anim.name:22s} {len(frames)} frames {args.width}x{height}: "
              f"{summary.per_frame:.2f} s/frame, {time.perf_counter() - t0:.1f} s -> {strip}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
