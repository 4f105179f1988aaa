"""Image quality against render time: fixed aa x aa grids and adaptive sampling side by side.

For Fig. 1a (exterior, much background), Fig. 3d (interior, detail everywhere) and Fig. 5a (4D), with
the scenes' own shading, at each of --sizes (640x360 and 1280x720 by default), every row is rendered
in this one process (kernels built first, rows interleaved repeat by repeat, so a load that comes and
goes falls on all rows alike) and compared with a reference of ``--ref-aa`` squared samples per pixel
(cached in --cache by the scene's hash; its own convergence is stated: the RMSE of a reference with a
quarter of its samples against it). Columns: seconds (median of --repeats, wall clock of
``Renderer.render``), mean samples per pixel, RMSE and PSNR of the display image (sRGB values in
[0, 1]) against the reference. Then issue 24's targets: the time adaptive sampling needs to reach the
RMSE of fixed 3x3 and of fixed 4x4 (interpolated on log RMSE / log time between the noise levels that
bracket it) as a fraction of that grid's time: <= 0.7 on Fig. 3d and Fig. 5a, <= 1.0 on Fig. 1a.
Optionally (--flicker) temporal flicker on cube_rotation at equal RMSE, (--effects) the cost of motion
blur and depth of field at the same samples, (--denoise-scenes) denoising on depth-of-field frames.
The result goes to --json (default docs/performance/quality-DATE.json).

    python scripts/quality.py                                   # 640x360 and 1280x720 (tens of minutes)
    python scripts/quality.py --sizes 640x360 --scenes fig1a,fig3d --repeats 5
    python scripts/quality.py --sizes 320x180 --scenes "" --flicker   # flicker only
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from clbox.engine import Renderer  # noqa: E402
from clbox.output.colour import srgb_encode  # noqa: E402
from clbox.scene.loader import load_scene  # noqa: E402
from clbox.scene.model import scene_hash  # noqa: E402

SCENES = ("fig1a", "fig3d", "fig5a")
NOISE = (0.12, 0.08, 0.06, 0.04, 0.03, 0.02, 0.014, 0.01)
TARGETS = {"fig1a": 1.0, "fig3d": 0.7, "fig5a": 0.7}  # issue 24: adaptive time at the grid's RMSE / the grid's


def display(frame) -> np.ndarray:
    return srgb_encode(np.clip(frame.passes["RGBA"][..., :3], 0, None)).astype(np.float64)


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def psnr(e: float) -> float:
    return 20 * math.log10(1.0 / e) if e > 0 else float("inf")


def timed(r: Renderer, scene, repeats: int, passes=("RGBA",), **kw):
    times, frame = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        frame = r.render(scene, passes=passes, **kw)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), frame


def reference(r: Renderer, scene, ref_aa: int, cache: Path) -> np.ndarray:
    s = scene.replace(**{"render.aa": ref_aa, "render.noise": 0.0})
    path = cache / f"{scene_hash(s)[:20]}.npy"
    if path.exists():
        return np.load(path)
    img = display(r.render(s, passes=("RGBA",)))
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path, img)
    return img


def quality_rows(r: Renderer, name: str, size, ref_aa: int, repeats: int, cache: Path,
                 min_samples: tuple[int, ...] = (4,), noise_levels=NOISE) -> dict:
    base = load_scene(REPO / "animations" / "paper" / f"{name}.toml").replace(
        **{"render.width": size[0], "render.height": size[1]})
    ref = reference(r, base, ref_aa, cache)
    # the reference's own convergence: a reference of half the samples per axis against it
    half = reference(r, base, ref_aa // 2, cache)
    cases = [({"mode": f"aa {aa}", "spp": aa * aa}, base.replace(**{"render.aa": aa})) for aa in (1, 2, 3, 4)]
    for lo in min_samples:
        for noise in noise_levels:
            s = base.replace(**{"render.noise": noise, "render.min_samples": lo, "render.max_samples": 64})
            cases.append(({"mode": f"noise {noise:g}" + ("" if lo == 4 else f" min {lo}"), "min_samples": lo}, s))
    for _, s in cases:  # build outside the timing
        r.render(s.replace(**{"render.width": 8, "render.height": 8}))
    # every repeat renders every row once, in turn: a load that comes and goes on a shared machine then
    # falls on all rows alike, and the ratios between rows (adaptive against the grid) survive it
    times: list[list[float]] = [[] for _ in cases]
    frames: list = [None] * len(cases)
    for _ in range(repeats):
        for k, (_, s) in enumerate(cases):
            t0 = time.perf_counter()
            frames[k] = r.render(s, passes=("RGBA",))
            times[k].append(time.perf_counter() - t0)
    rows = []
    for (row, _), ts, f in zip(cases, times, frames):
        e = rmse(display(f), ref)
        rows.append(row | {"seconds": statistics.median(ts), "spp": row.get("spp", f.meta.get("mean_samples")),
                           "rmse": e, "psnr": psnr(e)})
    out = {"scene": name, "size": f"{size[0]}x{size[1]}", "rows": rows,
           "reference": {"samples": ref_aa ** 2, "rmse_of_quarter_samples": rmse(half, ref)}}
    for grid in ("aa 3", "aa 4"):
        matches = {lo: match([row for row in rows if row.get("min_samples") in (None, lo)], grid)
                   for lo in min_samples}
        best = min(matches, key=lambda lo: matches[lo]["fraction"] or math.inf)
        out[f"adaptive_vs_{grid.replace(' ', '')}"] = matches[best] | {"min_samples": best}
    return out


def _bracket(rows: list[dict], rmse: float, log: bool):
    """The adaptive rows (noisiest first) and, for the first two that bracket ``rmse``, them and where
    ``rmse`` lies between them (0..1, on log RMSE if ``log``), or None."""
    f = math.log if log else float
    ad = sorted((r for r in rows if r["mode"].startswith("noise")), key=lambda r: r["rmse"], reverse=True)
    for a, b in zip(ad, ad[1:]):
        if a["rmse"] >= rmse >= b["rmse"]:
            return ad, (a, b, (f(a["rmse"]) - f(rmse)) / max(f(a["rmse"]) - f(b["rmse"]), 1e-12))
    return ad, None


def match(rows: list[dict], grid: str = "aa 3") -> dict:
    """The adaptive time at the RMSE of the fixed grid ``grid`` (log-log interpolation between the two
    noise levels that bracket it) over the grid's time."""
    g = next(r for r in rows if r["mode"] == grid)
    ad, found = _bracket(rows, g["rmse"], log=True)
    if found:
        a, b, u = found
        t = math.exp(math.log(a["seconds"]) + u * (math.log(b["seconds"]) - math.log(a["seconds"])))
        spp = a["spp"] + u * (b["spp"] - a["spp"])
        return {"seconds": t, "fraction": t / g["seconds"], "grid_seconds": g["seconds"], "spp": spp}
    if ad and ad[0]["rmse"] <= g["rmse"]:  # even the loosest level beats the grid: a bound
        return {"seconds": ad[0]["seconds"], "fraction": ad[0]["seconds"] / g["seconds"],
                "grid_seconds": g["seconds"], "spp": ad[0]["spp"],
                "note": "every level measured is below the grid's RMSE (an upper bound)"}
    return {"seconds": None, "fraction": None, "grid_seconds": g["seconds"],
            "note": "no level measured reaches the grid's RMSE"}


def effect_costs(r: Renderer, size, repeats: int) -> dict:
    """Motion blur (a sideways camera move, shutter 0.5) and depth of field against the same samples
    without them (Fig. 3c, aa 3)."""
    from clbox.engine.program import camera_frame

    s = load_scene(REPO / "animations" / "paper" / "fig3c.toml").replace(
        **{"render.width": size[0], "render.height": size[1], "render.aa": 3})
    _, _, right, _ = camera_frame(s.camera)
    times = [s.replace(**{"camera.eye": tuple(np.add(s.camera.eye, right * 0.01 * (k + 0.5) / 9)),
                          "camera.target": tuple(np.add(s.camera.target, right * 0.01 * (k + 0.5) / 9))})
             for k in range(9)]
    dof_s = s.replace(**{"camera.aperture": 0.01})
    r.render(s)
    r.render(dof_s)
    ts: dict[str, list[float]] = {"plain": [], "blur": [], "dof": []}
    for _ in range(repeats):  # interleaved, as the quality rows are
        for key, scene, kw in (("plain", s, {}), ("blur", s, {"times": times}), ("dof", dof_s, {})):
            ts[key].append(timed(r, scene, 1, **kw)[0])
    plain, blur, dof = (statistics.median(ts[k]) for k in ("plain", "blur", "dof"))
    return {"plain_s": plain, "motion_blur_s": blur, "motion_blur_ratio": blur / plain, "dof_s": dof,
            "dof_ratio": dof / plain}


def dof_scene(r: Renderer, name: str, size):
    """The paper scene with a depth of field: focused on the median depth of the frame's centre, the
    lens radius 3% of that distance."""
    base = load_scene(REPO / "animations" / "paper" / f"{name}.toml").replace(
        **{"render.width": size[0], "render.height": size[1]})
    z = r.render(base.replace(**{"render.width": 64, "render.height": 36}), passes=("Z",)).passes["Z"]
    centre = z[12:24, 21:43]
    focus = float(np.median(centre[np.isfinite(centre)])) if np.isfinite(centre).any() else 2.0
    return base.replace(**{"camera.focus_distance": focus, "camera.aperture": 0.03 * focus})


def denoise_rows(r: Renderer, name: str, size, ref_aa: int, repeats: int, cache: Path) -> dict:
    """PSNR against the reference of plain and denoised renders of a depth-of-field frame at low
    samples, and where denoising pays: the PSNR a plain render would reach in the denoised render's
    time (log-time interpolation between the plain rows), against the denoised PSNR."""
    base = dof_scene(r, name, size)
    ref = reference(r, base, ref_aa, cache)
    rows = []
    for aa in (1, 2, 3, 4, 6):
        for dn in (False, True):
            s = base.replace(**{"render.aa": aa, "render.denoise": dn})
            r.render(s.replace(**{"render.width": 8, "render.height": 8}))
            sec, f = timed(r, s, repeats)
            e = rmse(display(f), ref)
            rows.append({"mode": f"aa {aa}{' +denoise' if dn else ''}", "aa": aa, "denoise": dn, "seconds": sec,
                         "rmse": e, "psnr": psnr(e)})
    plain = [row for row in rows if not row["denoise"]]
    for row in rows:
        if row["denoise"]:
            row["plain_psnr_at_equal_time"] = _interp_psnr(plain, row["seconds"])
            eq = row["plain_psnr_at_equal_time"]
            row["pays"] = eq is not None and row["psnr"] > eq
    return {"scene": name, "focus": base.camera.focus_distance, "aperture": base.camera.aperture, "rows": rows}


def _interp_psnr(plain: list[dict], seconds: float) -> float | None:
    pts = sorted((row["seconds"], row["psnr"]) for row in plain)
    for (t0, p0), (t1, p1) in zip(pts, pts[1:]):
        if t0 <= seconds <= t1:
            u = (math.log(seconds) - math.log(t0)) / max(math.log(t1) - math.log(t0), 1e-12)
            return p0 + u * (p1 - p0)
    return None  # outside the plain rows' times


def flicker(r: Renderer, frames: int, size, ref_aa: int, noise_levels=(0.08, 0.04, 0.02)) -> dict:
    """RMS of frame-to-frame differences of cube_rotation's display images minus the reference
    sequence's (its own motion: what sampling adds as flicker), with each sequence's RMSE against the
    reference frames, for the grids aa 2-4 and adaptive levels; then adaptive's flicker at the RMSE of
    aa 3 and aa 4 (interpolated on RMSE) beside the grid's."""
    from clbox.anim.animation import load_animation

    anim = load_animation(REPO / "animations" / "cube_rotation.toml")
    extra = {"render.width": size[0], "render.height": size[1]}

    def sequence(overrides) -> list[np.ndarray]:
        return [display(r.render(anim.scene_at(i, {**extra, **overrides}), passes=("RGBA",))) for i in range(frames)]

    def motion(imgs) -> float:
        return float(np.sqrt(np.mean([np.mean((a - b) ** 2) for a, b in zip(imgs, imgs[1:])])))

    ref = sequence({"render.aa": ref_aa})
    ref_motion = motion(ref)
    rows = []
    for mode, over in ([(f"aa {aa}", {"render.aa": aa}) for aa in (2, 3, 4)]
                       + [(f"noise {n:g}", {"render.noise": n, "render.max_samples": 64}) for n in noise_levels]):
        imgs = sequence(over)
        e = float(np.sqrt(np.mean([np.mean((a - b) ** 2) for a, b in zip(imgs, ref)])))
        rows.append({"mode": mode, "flicker": motion(imgs) - ref_motion, "rmse": e})
    out = {"size": f"{size[0]}x{size[1]}", "frames": frames, "reference_samples": ref_aa ** 2,
           "reference_motion": ref_motion, "rows": rows}
    for grid in ("aa 3", "aa 4"):
        g = next(x for x in rows if x["mode"] == grid)
        _, found = _bracket(rows, g["rmse"], log=False)
        at = None if found is None else found[0]["flicker"] + found[2] * (found[1]["flicker"] - found[0]["flicker"])
        out[f"at_{grid.replace(' ', '')}"] = {"grid": g["flicker"], "adaptive": at}
    return out


def _print_quality(q: dict, ref_aa: int) -> None:
    ref = q["reference"]
    print(f"\n{q['scene']} ({q['size']}, reference {ref_aa}x{ref_aa}; a quarter of its samples reads RMSE "
          f"{ref['rmse_of_quarter_samples']:.4f} against it)")
    print(f"  {'mode':<12} {'seconds':>8} {'spp':>6} {'RMSE':>8} {'PSNR':>6}")
    for row in q["rows"]:
        print(f"  {row['mode']:<12} {row['seconds']:8.3f} {row['spp']:6.2f} {row['rmse']:8.4f} {row['psnr']:6.1f}")
    target = TARGETS.get(q["scene"])
    for grid in ("aa3", "aa4"):
        m = q[f"adaptive_vs_{grid}"]
        f = m["fraction"]
        verdict = "" if f is None or target is None else ("  MET" if f <= target else "  NOT MET")
        spp = "" if f is None else f" ({m['spp']:.1f} spp)"
        print(f"  adaptive at {grid[2]}x{grid[2]}'s RMSE: {'n/a' if f is None else f'{f:.2f} of its time'}"
              f"{spp} (target <= {target}){verdict} {m.get('note', '')}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="640x360,1280x720")
    ap.add_argument("--ref-aa", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenes", default=",".join(SCENES), help="quality rows of these scenes ('' for none)")
    ap.add_argument("--noise", default=",".join(f"{n:g}" for n in NOISE), help="adaptive levels measured")
    ap.add_argument("--min-samples", default="4", help="adaptive rows for each of these render.min_samples "
                    "(comma-separated); the target lines report the best")
    ap.add_argument("--flicker", action="store_true", help="flicker on cube_rotation at equal RMSE")
    ap.add_argument("--flicker-frames", type=int, default=12)
    ap.add_argument("--flicker-size", default="320x180")
    ap.add_argument("--effects", action="store_true", help="the cost of motion blur and depth of field")
    ap.add_argument("--denoise-scenes", default="", help="depth-of-field frames to measure denoising on")
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "clbox-quality"))
    ap.add_argument("--json", default=None, metavar="FILE",
                    help="default docs/performance/quality-DATE.json")
    a = ap.parse_args(argv)
    sizes = [tuple(int(v) for v in sz.lower().split("x")) for sz in filter(None, a.sizes.split(","))]
    noise_levels = tuple(float(v) for v in a.noise.split(","))
    r = Renderer()
    result: dict = {"device": r.describe(), "sizes": a.sizes, "ref_samples": a.ref_aa ** 2,
                    "command": " ".join(["python scripts/quality.py", *(argv if argv is not None else sys.argv[1:])]),
                    "scenes": []}
    for size in sizes:
        for name in filter(None, a.scenes.split(",")):
            q = quality_rows(r, name, size, a.ref_aa, a.repeats, Path(a.cache),
                             tuple(int(v) for v in a.min_samples.split(",")), noise_levels)
            result["scenes"].append(q)
            _print_quality(q, a.ref_aa)
    for name in filter(None, a.denoise_scenes.split(",")):
        size = sizes[0]
        d = denoise_rows(r, name, size, a.ref_aa, a.repeats, Path(a.cache))
        result.setdefault("denoise", []).append(d)
        print(f"\n{name} with depth of field (focus {d['focus']:.3f}, lens radius {d['aperture']:.4f}), "
              f"denoised with Open Image Denoise")
        print(f"  {'mode':<16} {'seconds':>8} {'PSNR':>6} {'plain PSNR at that time':>24}")
        for row in d["rows"]:
            eq = row.get("plain_psnr_at_equal_time")
            extra = "" if not row["denoise"] else ("   (beyond the plain rows)" if eq is None else
                                                  f"{eq:24.1f}{'  pays' if row['pays'] else ''}")
            print(f"  {row['mode']:<16} {row['seconds']:8.3f} {row['psnr']:6.1f}{extra}")
    if a.effects:
        costs = effect_costs(r, sizes[0], a.repeats)
        result["effects"] = costs
        print(f"\nmotion blur {costs['motion_blur_ratio']:.3f}x, depth of field {costs['dof_ratio']:.3f}x "
              f"(Fig. 3c, aa 3, {sizes[0][0]}x{sizes[0][1]}; the same samples without them = 1)")
    if a.flicker:
        fsize = tuple(int(v) for v in a.flicker_size.lower().split("x"))
        fl = flicker(r, a.flicker_frames, fsize, min(a.ref_aa, 8))
        result["flicker"] = fl
        print(f"\nflicker on cube_rotation ({fl['size']}, {fl['frames']} frames; frame-to-frame RMS above the "
              f"{fl['reference_samples']}-sample reference's {fl['reference_motion']:.4f})")
        for row in fl["rows"]:
            print(f"  {row['mode']:<12} flicker {row['flicker']:+.4f}  RMSE {row['rmse']:.4f}")
        for grid in ("aa3", "aa4"):
            m = fl[f"at_{grid}"]
            at = "n/a (no adaptive levels bracket it)" if m["adaptive"] is None else f"{m['adaptive']:+.4f}"
            print(f"  at {grid[2]}x{grid[2]}'s RMSE: grid {m['grid']:+.4f}, adaptive {at}")
    out = Path(a.json) if a.json else REPO / "docs" / "performance" / f"quality-{time.strftime('%Y-%m-%d')}.json"
    out.write_text(json.dumps(result, indent=2))
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
