"""How far adaptive sampling's stop rule is from a perfect one, and how much of its time is not samples.

Issue 24's Fig. 1a target (adaptive at the grid's RMSE in <= the grid's time) is not met; this script says
where the gap is. For a scene at a size it renders, against quality.py's converged reference:

* the nested pattern at every count n = 1, 2, 4, ..., 64 for every pixel (min_samples = max_samples = n:
  a pixel stopped at n is exactly that image's pixel), and the grids 3x3 and 4x4;
* a **monotone oracle**: each pixel stops at the smallest n after which its squared error never exceeds a
  threshold, the threshold chosen so the frame's RMSE is the grid's. Its cost, in samples x march steps
  (each sample of a pixel costs its centre ray's steps + 4, the rule's cost model), over the grid's, is
  what a stop rule that knew the errors would pay (no lucky early stops: the error must stay low);
* the **stop rule as shipped** at each --noise level: its samples in the same cost model, its RMSE, and
  its measured time over the grid's (wall clock, medians of --repeats): the step-weighted cost is what its
  allocation costs, the rest of the time ratio is what the adaptive path spends beyond the samples
  (kernel per-sample work, host rounds).

    python scripts/adaptive_oracle.py                      # Fig. 1a and Fig. 3d at 640x360
    python scripts/adaptive_oracle.py --scenes fig1a --size 1280x720
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "scripts"))

from quality import display, reference, timed  # noqa: E402

from clbox.engine import Renderer  # noqa: E402
from clbox.scene.loader import load_scene  # noqa: E402

LEVELS = (1, 2, 4, 8, 16, 32, 64)
COST_STEP = 4.0  # clbox.engine.adaptive.COST_STEP: a sample's cost beyond its march steps


def warm_timed(r: Renderer, scene, repeats: int, passes=("RGBA",)):
    """quality.timed after one render outside the timing (the program built)."""
    r.render(scene, passes=passes)
    return timed(r, scene, repeats, passes)


def monotone_oracle(errors: np.ndarray, cost: np.ndarray, target: float) -> tuple[float, float]:
    """(step-weighted cost, mean samples) of stopping each pixel at the smallest level after which its
    squared error (errors: levels x pixels) stays below a threshold, that threshold giving mean error
    ``target`` (bisection on the threshold)."""
    after = np.maximum.accumulate(errors[::-1], axis=0)[::-1]  # the worst error at this level or any later
    counts = np.array(LEVELS)

    def pick(tau):
        ok = after <= tau
        k = np.argmax(ok, axis=0)
        k[~ok.any(axis=0)] = len(LEVELS) - 1
        return k

    lo, hi = 1e-10, 1.0
    for _ in range(80):
        tau = np.sqrt(lo * hi)
        k = pick(tau)
        if errors[k, np.arange(errors.shape[1])].mean() > target:
            hi = tau
        else:
            lo = tau
    k = pick(lo)
    return float((counts[k] * cost).sum()), float(counts[k].mean())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="fig1a,fig3d")
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--noise", default="0.08,0.06,0.04", help="the shipped rule's levels measured")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "clbox-quality"))
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    r = Renderer()
    for name in [s for s in args.scenes.split(",") if s]:
        base = load_scene(REPO / "animations" / "paper" / f"{name}.toml").replace(
            **{"render.width": w, "render.height": h})
        ref = reference(r, base, 16, Path(args.cache))
        steps = r.render(base, passes=("steps",)).passes["steps"].astype(np.float64)
        cost = (steps + COST_STEP).ravel()
        grids = {}
        for aa in (3, 4):
            t, f = warm_timed(r, base.replace(**{"render.aa": aa}), args.repeats)
            grids[aa] = (float(np.mean((display(f) - ref) ** 2)), t, aa * aa * cost.sum())
        errors = np.stack([np.mean((display(r.render(base.replace(**{
            "render.noise": 0.001, "render.min_samples": n, "render.max_samples": n}), passes=("RGBA",))) - ref) ** 2,
            axis=-1).ravel() for n in LEVELS])
        print(f"\n{name} {args.size}: nested pattern RMSE at n = {', '.join(map(str, LEVELS))}: "
              + ", ".join(f"{np.sqrt(e.mean()):.4f}" for e in errors))
        for aa, (mse, t, c) in grids.items():
            oc, ospp = monotone_oracle(errors, cost, mse)
            print(f"  grid {aa}x{aa}: RMSE {np.sqrt(mse):.4f} in {t:.3f} s; monotone oracle at its RMSE: "
                  f"{oc / c:.2f} of its step-weighted cost ({ospp:.2f} spp)")
        print("  shipped rule:  noise   RMSE    spp   step-weighted cost / 3x3   time / 3x3")
        for noise in (float(v) for v in args.noise.split(",")):
            t, f = warm_timed(r, base.replace(**{"render.noise": noise}), args.repeats, ("RGBA", "samples"))
            n = f.passes["samples"].ravel()
            rmse = float(np.sqrt(np.mean((display(f) - ref) ** 2)))
            print(f"               {noise:6.3f}  {rmse:.4f}  {n.mean():5.2f}   {(n * cost).sum() / grids[3][2]:22.2f}"
                  f"   {t / grids[3][1]:10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
