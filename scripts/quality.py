"""Image quality against render time: fixed aa x aa grids and adaptive sampling side by side.

For Fig. 1a (exterior, much background), Fig. 3d (interior, detail everywhere) and Fig. 5a (4D), with
the scenes' own shading, every row is rendered in this one process (kernels built first) and
compared with a reference of ``--ref-aa`` squared samples per pixel (cached in --cache by the scene's
hash). Columns: seconds (median of --repeats), mean samples per pixel, RMSE and PSNR of the display
image (sRGB values in [0, 1]) against the reference. Then the issue's targets: the time adaptive
sampling needs to reach the RMSE of fixed 3x3 (interpolated on log noise between the levels
measured) as a fraction of 3x3's time; the cost of motion blur and depth of field at the same
samples; denoising (Open Image Denoise) on depth-of-field frames at equal time; and temporal flicker
on cube_rotation.

    python scripts/quality.py                      # 320x180, reference 12x12 (minutes)
    python scripts/quality.py --size 640x360 --ref-aa 16 --json out.json
    python scripts/quality.py --scenes "" --denoise-scenes "" --no-flicker --repeats 7   # the effects only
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
NOISE = (0.16, 0.08, 0.04, 0.02, 0.01)


def display(frame) -> np.ndarray:
    return srgb_encode(np.clip(frame.passes["RGBA"][..., :3], 0, None)).astype(np.float64)


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def psnr(e: float) -> float:
    return 20 * math.log10(1.0 / e) if e > 0 else float("inf")


def timed(r: Renderer, scene, repeats: int, **kw):
    times, frame = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        frame = r.render(scene, passes=("RGBA",), **kw)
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
                 min_samples: tuple[int, ...] = (4,)) -> dict:
    base = load_scene(REPO / "animations" / "paper" / f"{name}.toml").replace(
        **{"render.width": size[0], "render.height": size[1]})
    ref = reference(r, base, ref_aa, cache)
    cases = [({"mode": f"aa {aa}", "spp": aa * aa}, base.replace(**{"render.aa": aa})) for aa in (1, 2, 3, 4)]
    for lo in min_samples:
        for noise in NOISE:
            s = base.replace(**{"render.noise": noise, "render.min_samples": lo, "render.max_samples": 64})
            cases.append(({"mode": f"noise {noise:g}" + ("" if lo == 4 else f" min {lo}"), "min_samples": lo}, s))
    for _, s in cases:  # build outside the timing
        r.render(s.replace(**{"render.width": 8, "render.height": 8}))
    # every repeat renders every row once, in turn: a load that comes and goes on a shared machine then
    # falls on all rows alike, and the ratios between rows (adaptive against 3x3) survive it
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
    matches = {lo: _match([row for row in rows if row.get("min_samples") in (None, lo)]) for lo in min_samples}
    best = min(matches, key=lambda lo: matches[lo]["fraction_of_aa3"] or math.inf)
    return {"scene": name, "rows": rows, "adaptive_vs_aa3": matches[best] | {"min_samples": best},
            "adaptive_vs_aa3_by_min_samples": {str(lo): m for lo, m in matches.items()}}


def _match(rows: list[dict]) -> dict:
    """The adaptive time at fixed 3x3's RMSE (log-log interpolation between the two noise levels
    that bracket it) over 3x3's time."""
    aa3 = next(r for r in rows if r["mode"] == "aa 3")
    ad = sorted((r for r in rows if r["mode"].startswith("noise")), key=lambda r: r["rmse"], reverse=True)
    for a, b in zip(ad, ad[1:]):
        if a["rmse"] >= aa3["rmse"] >= b["rmse"]:
            u = (math.log(a["rmse"]) - math.log(aa3["rmse"])) / max(math.log(a["rmse"]) - math.log(b["rmse"]), 1e-12)
            t = math.exp(math.log(a["seconds"]) + u * (math.log(b["seconds"]) - math.log(a["seconds"])))
            return {"seconds": t, "fraction_of_aa3": t / aa3["seconds"], "aa3_seconds": aa3["seconds"]}
    best = ad[-1]
    if best["rmse"] <= aa3["rmse"]:  # even the loosest level beats 3x3
        return {"seconds": ad[0]["seconds"], "fraction_of_aa3": ad[0]["seconds"] / aa3["seconds"],
                "aa3_seconds": aa3["seconds"], "note": "every level measured is below 3x3's RMSE"}
    return {"seconds": None, "fraction_of_aa3": None, "aa3_seconds": aa3["seconds"],
            "note": "no level measured reaches 3x3's RMSE"}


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


def flicker(r: Renderer, frames: int, size, aa_list, ref_aa: int) -> dict:
    """RMS of frame-to-frame differences of cube_rotation's display images, minus the reference
    sequence's (its own motion): what sampling adds as flicker."""
    from clbox.anim.animation import load_animation

    anim = load_animation(REPO / "animations" / "cube_rotation.toml")
    extra = {"render.width": size[0], "render.height": size[1]}

    def motion(overrides) -> float:
        imgs = [display(r.render(anim.scene_at(i, {**extra, **overrides}), passes=("RGBA",))) for i in range(frames)]
        return float(np.sqrt(np.mean([np.mean((a - b) ** 2) for a, b in zip(imgs, imgs[1:])])))

    ref = motion({"render.aa": ref_aa})
    out = {"reference": ref}
    for aa in aa_list:
        out[f"aa {aa}"] = motion({"render.aa": aa}) - ref
    out["noise 0.01"] = motion({"render.noise": 0.01, "render.max_samples": 64}) - ref
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="320x180")
    ap.add_argument("--ref-aa", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenes", default=",".join(SCENES), help="quality rows of these scenes ('' for none: "
                    "with --denoise-scenes '' --no-flicker, only the costs of motion blur and depth of field)")
    ap.add_argument("--flicker-frames", type=int, default=24)
    ap.add_argument("--no-flicker", action="store_true")
    ap.add_argument("--denoise-scenes", default="fig3d,fig1a", help="Depth-of-field frames to measure denoising "
                    "on ('' for none).")
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "clbox-quality"))
    ap.add_argument("--json", default=None, metavar="FILE")
    ap.add_argument("--min-samples", default="4", help="adaptive rows for each of these render.min_samples "
                    "(comma-separated); the target line reports the best")
    a = ap.parse_args(argv)
    size = tuple(int(v) for v in a.size.lower().split("x"))
    r = Renderer()
    result: dict = {"device": r.describe(), "size": a.size, "ref_samples": a.ref_aa ** 2, "scenes": []}
    for name in filter(None, a.scenes.split(",")):
        q = quality_rows(r, name, size, a.ref_aa, a.repeats, Path(a.cache),
                         tuple(int(v) for v in a.min_samples.split(",")))
        result["scenes"].append(q)
        print(f"\n{name} ({a.size}, reference {a.ref_aa}x{a.ref_aa})")
        print(f"  {'mode':<12} {'seconds':>8} {'spp':>6} {'RMSE':>8} {'PSNR':>6}")
        for row in q["rows"]:
            print(f"  {row['mode']:<12} {row['seconds']:8.3f} {row['spp']:6.1f} {row['rmse']:8.4f} {row['psnr']:6.1f}")
        m = q["adaptive_vs_aa3"]
        frac = m["fraction_of_aa3"]
        for lo, mm in q["adaptive_vs_aa3_by_min_samples"].items():
            f2 = mm["fraction_of_aa3"]
            print(f"  adaptive (min_samples {lo}) at 3x3's RMSE: {'n/a' if f2 is None else f'{f2:.0%} of its time'} "
                  f"{mm.get('note', '')}")
        print(f"  best: {'n/a' if frac is None else f'{frac:.0%}'} (min_samples {m['min_samples']})")
    if a.denoise_scenes:
        result["denoise"] = []
        for name in filter(None, a.denoise_scenes.split(",")):
            d = denoise_rows(r, name, size, a.ref_aa, a.repeats, Path(a.cache))
            result["denoise"].append(d)
            print(f"\n{name} with depth of field (focus {d['focus']:.3f}, lens radius {d['aperture']:.4f}), "
                  f"denoised with Open Image Denoise")
            print(f"  {'mode':<16} {'seconds':>8} {'PSNR':>6} {'plain PSNR at that time':>24}")
            for row in d["rows"]:
                eq = row.get("plain_psnr_at_equal_time")
                extra = "" if not row["denoise"] else ("   (beyond the plain rows)" if eq is None else
                                                      f"{eq:24.1f}{'  pays' if row['pays'] else ''}")
                print(f"  {row['mode']:<16} {row['seconds']:8.3f} {row['psnr']:6.1f}{extra}")
    costs = effect_costs(r, size, a.repeats)
    result["effects"] = costs
    print(f"\nmotion blur {costs['motion_blur_ratio']:.3f}x, depth of field {costs['dof_ratio']:.3f}x "
          f"(Fig. 3c, aa 3, {a.size}; the same samples without them = 1)")
    if not a.no_flicker:
        fl = flicker(r, a.flicker_frames, (size[0] // 2, size[1] // 2), (1, 2, 3), min(a.ref_aa, 8))
        result["flicker"] = fl
        print("flicker (frame-to-frame RMS above the reference's): "
              + ", ".join(f"{k} {v:+.4f}" for k, v in fl.items() if k != "reference"))
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
