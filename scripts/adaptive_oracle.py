"""How far adaptive sampling's allocation is from the best one, and how much of its time is not samples.

Issue 24's Fig. 1a target (adaptive at the grid's RMSE in <= the grid's time) is hard; this script says
where the time goes. For a scene at a size, against quality.py's converged reference:

* every pixel's first 64 nested samples, traced once (clbox.engine.adaptive.nested_samples: colour,
  linear luminance, hit, march steps), and the display error of the nested pattern at n = 1, 2, 4, ..., 64
  (min_samples = max_samples = n renders: a pixel stopped at n is exactly that image's pixel);
* a **cost model measured here**: a sample costs a x its march steps + b if it hits (the shading), a and b
  by least squares over fixed-grid renders of --tiles image strips; so a pixel's n samples cost what their
  own steps and hits cost, and the grid's cost is its aa^2 samples of the same;
* in that model, at the grid's RMSE, over the grid's cost:
  - **realised optimum**: each pixel's n chosen knowing its actual error at every n (argmin of
    lambda err^2 + cost): a bound no rule reaches (it knows each pixel's luck);
  - **expected optimum**: the n chosen from each pixel's *expected* error at n (the spread of the display
    values of the means of its 64 / n disjoint aligned blocks), scored by the actual errors: what a stop
    rule with a perfect error estimate would pay;
  - **the shipped rule** at each --noise level (its samples pass): its cost in the model and its measured
    time (medians of --repeats), both over the grid's; their difference is what the adaptive path spends
    beyond its samples.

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
from clbox.engine.adaptive import nested_samples  # noqa: E402
from clbox.engine.view import scene_look  # noqa: E402
from clbox.output.view import reference_look  # noqa: E402
from clbox.scene.loader import load_scene  # noqa: E402

LEVELS = (1, 2, 4, 8, 16, 32, 64)
SAMPLES = 64


def warm_timed(r: Renderer, scene, repeats: int, passes=("RGBA",)):
    """quality.timed after one render outside the timing (the program built)."""
    r.render(scene, passes=passes)
    return timed(r, scene, repeats, passes)


def calibrate(r: Renderer, base, samples: np.ndarray, strips: int, repeats: int) -> tuple[float, float]:
    """(seconds a march step, seconds a hit's shading) fitted to 4x4-grid renders of ``strips`` bands of
    rows, each against its pixels' steps and hits over their first 16 nested samples."""
    h = samples.shape[0]
    grid = base.replace(**{"render.aa": 4})
    r.render(grid, passes=("RGBA",))
    rows, times = [], []
    for y0 in np.linspace(0, h, strips + 1).astype(int)[:-1]:
        band = (0, int(y0), samples.shape[1], int(h // strips))
        t = np.median([r.render(grid, passes=("RGBA",), region=band).seconds for _ in range(repeats)])
        s = samples[band[1]:band[1] + band[3], :, :16]
        rows.append((s[..., 5].sum(dtype=np.float64), s[..., 4].sum(dtype=np.float64)))
        times.append(t)
    (a, b), *_ = np.linalg.lstsq(np.array(rows), np.array(times), rcond=None)
    return float(a), float(b)


def best_counts(errors: np.ndarray, costs: np.ndarray, lam: float) -> np.ndarray:
    """Each pixel's level index minimising lam x err^2 + cost (errors, costs: levels x pixels)."""
    return np.argmin(lam * errors + costs, axis=0)


def at_target(choose_from: np.ndarray, actual: np.ndarray, costs: np.ndarray, target: float) -> float:
    """The model cost of the allocation chosen from ``choose_from`` whose actual mean squared error
    (``actual``) is ``target`` (bisection on the multiplier)."""
    lo, hi = 1e-6, 1e12
    cols = np.arange(actual.shape[1])
    for _ in range(100):
        lam = np.sqrt(lo * hi)
        k = best_counts(choose_from, costs, lam)
        if actual[k, cols].mean() > target:
            lo = lam
        else:
            hi = lam
    k = best_counts(choose_from, costs, hi)
    return float(costs[k, cols].sum())


def expected_errors(lum: np.ndarray, actual_mse: np.ndarray, look) -> np.ndarray:
    """Each pixel's expected squared error at every level from its 64 samples' linear luminances (pixels x
    64): the variance of the display values (``look``, of a grey) of the means of its 64 / n disjoint
    aligned blocks of n (at 64 itself, half the 32's), the display being of the mean as the picture's is;
    scaled per level so their mean is the actual mean squared error at that level (``actual_mse``: the
    estimate is of the luminance, the error is of the display colour)."""
    out = []
    for n in LEVELS:
        m = min(n, SAMPLES // 2)
        means = lum.reshape(len(lum), SAMPLES // m, m).mean(axis=2)
        shown = reference_look(np.repeat(means[..., None], 3, axis=-1), look)[..., 0]
        out.append(shown.var(axis=1, ddof=1) * (m / n))
    e = np.array(out)
    return e * (actual_mse / np.maximum(e.mean(axis=1), 1e-30))[:, None]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="fig1a,fig3d")
    ap.add_argument("--size", default="640x360")
    ap.add_argument("--noise", default="0.08,0.06,0.04,0.03", help="the shipped rule's levels measured")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tiles", type=int, default=12, help="bands of rows the cost model is fitted to")
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "clbox-quality"))
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    r = Renderer()
    for name in [s for s in args.scenes.split(",") if s]:
        base = load_scene(REPO / "animations" / "paper" / f"{name}.toml").replace(
            **{"render.width": w, "render.height": h})
        ref = reference(r, base, 16, Path(args.cache))
        samples = nested_samples(r, base, SAMPLES)
        a, b = calibrate(r, base, samples, args.tiles, args.repeats)
        cost = (a * samples[..., 5] + b * samples[..., 4]).reshape(w * h, SAMPLES).astype(np.float64)
        cum = np.concatenate([np.zeros((w * h, 1)), np.cumsum(cost, axis=1)], axis=1)
        costs = np.stack([cum[:, n] for n in LEVELS])
        errors = np.stack([np.mean((display(r.render(base.replace(**{
            "render.noise": 0.001, "render.min_samples": n, "render.max_samples": n}), passes=("RGBA",))) - ref) ** 2,
            axis=-1).ravel() for n in LEVELS])
        expected = expected_errors(samples[..., 3].reshape(w * h, SAMPLES).astype(np.float64), errors.mean(axis=1),
                                   scene_look(base))
        grids = {}
        for aa in (3, 4):
            t, f = warm_timed(r, base.replace(**{"render.aa": aa}), args.repeats)
            grids[aa] = (float(np.mean((display(f) - ref) ** 2)), t, aa * aa * cum[:, 16].sum() / 16)
        print(f"\n{name} {args.size}: cost model {a * 1e9:.2f} ns a march step, {b * 1e9:.1f} ns a hit's shading "
              f"(the 3x3 grid: model {grids[3][2]:.3f} s, measured {grids[3][1]:.3f} s)")
        print("  nested pattern RMSE at n = " + ", ".join(map(str, LEVELS)) + ": "
              + ", ".join(f"{np.sqrt(e.mean()):.4f}" for e in errors))
        for aa, (mse, t, c) in grids.items():
            print(f"  grid {aa}x{aa}: RMSE {np.sqrt(mse):.4f} in {t:.3f} s; at its RMSE over its model cost: realised "
                  f"optimum {at_target(errors, errors, costs, mse) / c:.2f}, expected optimum "
                  f"{at_target(expected, errors, costs, mse) / c:.2f}")
        print("  shipped rule:  noise   RMSE    spp   model cost / 3x3   time / 3x3")
        for noise in (float(v) for v in args.noise.split(",")):
            t, f = warm_timed(r, base.replace(**{"render.noise": noise}), args.repeats, ("RGBA", "samples"))
            n = f.passes["samples"].astype(int).ravel()
            rmse = float(np.sqrt(np.mean((display(f) - ref) ** 2)))
            model = cum[np.arange(w * h), n].sum() / grids[3][2]
            print(f"               {noise:6.3f}  {rmse:.4f}  {n.mean():5.2f}   {model:16.2f}   {t / grids[3][1]:10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
