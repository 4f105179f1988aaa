#!/usr/bin/env python3
"""Posters in bounded memory: a still streamed in strips against the same still rendered whole.

    python scripts/poster.py                    # 4000x2400 whole vs streamed (PNG, TIFF, EXR) + 20000x12000 PNG
    python scripts/poster.py --big 8000x4800    # a smaller poster, for a quick run
    python scripts/poster.py --no-big           # the comparison alone
    python scripts/poster.py --finish-big 20000x12000   # also a bloomed poster under the limit
    python scripts/poster.py --only-big --no-big --finish-big 20000x12000 --denoise-big 8000x4800

Every run is a `clbox render` process of Fig. 1a (the issue's scene), timed whole (wall), with its peak
RSS from the kernel (wait4's ru_maxrss) and the render time it reports ("WxH in S s"). The comparison:
the same 4000x2400 still written whole and with --stream-rows (strips of 240 rows), the files compared
byte for byte, for PNG, TIFF and EXR (every pass), plain, with bloom (shading.bloom = 0.5 at the
scene's radius 0.02: at 2400 rows, three column blocks of the bloom) and denoised (--aa 2 --denoise:
the denoiser's windows). The poster: --big as PNG in a process whose address
space is limited to --limit GiB (RLIMIT_AS, as `ulimit -v` sets it); its file is read back to the last
row. Seconds per megapixel of the poster against the 4000x2400 PNG's (the issue: within 10%).
JSON to docs/performance/poster-YYYY-MM-DD.json.
"""
from __future__ import annotations

import argparse
import datetime
import filecmp
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "animations" / "paper" / "fig1a.toml"


def run(args: list[str], limit_gib: float | None = None) -> dict:
    def limit():
        if limit_gib:
            n = int(limit_gib * (1 << 30))
            resource.setrlimit(resource.RLIMIT_AS, (n, n))

    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "clbox", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=limit)
    _, status, usage = os.wait4(proc.pid, 0)
    code = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - t0
    out, err = proc.stdout.read(), proc.stderr.read()
    m = re.search(r"(\d+)x(\d+) in ([0-9.]+) s", err)
    return {"args": args, "wall_s": round(wall, 3), "render_s": float(m.group(3)) if m else None,
            "peak_rss_mib": round(usage.ru_maxrss / 1024, 1), "stderr": err.strip().splitlines()[-3:],
            "ok": code == 0, "exit": code, "stdout": out.strip()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="4000x2400", help="the comparison's size")
    ap.add_argument("--big", default="20000x12000", help="the poster's size (PNG)")
    ap.add_argument("--limit", type=float, default=3.0, help="the poster's address-space limit, GiB")
    ap.add_argument("--no-big", action="store_true")
    ap.add_argument("--finish-big", default=None, help="also a bloomed PNG poster of this size under --limit")
    ap.add_argument("--finish-radius", type=float, default=0.01, help="its shading.bloom_radius")
    ap.add_argument("--denoise-big", default=None, help="also a denoised (--aa 2) PNG poster of this size")
    ap.add_argument("--only-big", action="store_true", help="skip the comparison (the posters alone)")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="clbox-poster-"))
    result: dict = {"date": datetime.date.today().isoformat(), "scene": str(SCENE.relative_to(ROOT)), "compare": []}
    print(f"Fig. 1a, {a.size}: whole vs streamed in strips of 240 rows")
    steps = {"plain": [], "bloom": ["--set", "shading.bloom=0.5"], "denoise": ["--aa", "2", "--denoise"]}
    for step, ext in ((step, ext) for step in ([] if a.only_big else steps) for ext in ("png", "tif", "exr")):
        extra = steps[step]
        whole = run(["render", str(SCENE), "--size", a.size, "-o", str(folder / f"whole.{ext}"), "-q", *extra])
        strips = run(["render", str(SCENE), "--size", a.size, "-o", str(folder / f"strips.{ext}"), "-q",
                      "--stream-rows", "240", *extra])
        same = whole["ok"] and strips["ok"] and filecmp.cmp(folder / f"whole.{ext}", folder / f"strips.{ext}",
                                                            shallow=False)
        result["compare"].append({"format": ext, "step": step, "identical": same, "whole": whole,
                                  "streamed": strips})
        print(f"  {step:7} {ext:4} identical: {same}; whole {whole['wall_s']:.2f} s, peak RSS "
              f"{whole['peak_rss_mib']} MiB; streamed {strips['wall_s']:.2f} s, peak RSS {strips['peak_rss_mib']} MiB")
        for name in (f"whole.{ext}", f"strips.{ext}"):
            (folder / name).unlink(missing_ok=True)
    if not a.no_big:
        big = run(["render", str(SCENE), "--size", a.big, "-o", str(folder / "poster.png"), "-q"], a.limit)
        w, h = (int(v) for v in a.big.split("x"))
        import OpenImageIO as oiio

        inp = oiio.ImageInput.open(str(folder / "poster.png"))
        complete = inp is not None and inp.spec().height == h and inp.read_scanline(h - 1, 0, "uint8") is not None
        if inp is not None:
            inp.close()
        small_w, small_h = (int(v) for v in a.size.split("x"))
        small = result["compare"][0]["whole"]["wall_s"] if result["compare"] else float("nan")
        per_mpx_small = small / (small_w * small_h / 1e6)
        per_mpx_big = big["wall_s"] / (w * h / 1e6)
        big.update(complete=complete, file_mib=round((folder / "poster.png").stat().st_size / (1 << 20), 1),
                   limit_gib=a.limit, s_per_mpx=round(per_mpx_big, 4), small_s_per_mpx=round(per_mpx_small, 4),
                   ratio=round(per_mpx_big / per_mpx_small, 3))
        result["poster"] = big
        (folder / "poster.png").unlink(missing_ok=True)
        print(f"poster {a.big} PNG under a {a.limit:g} GiB address-space limit: ok {big['ok']}, complete {complete}, "
              f"{big['wall_s']:.1f} s, peak RSS {big['peak_rss_mib']} MiB, file {big['file_mib']} MiB; "
              f"{per_mpx_big:.4f} s/Mpx against {per_mpx_small:.4f} at {a.size} ({per_mpx_big / per_mpx_small:.2f}x)")
    for key, size, extra in (("bloomed_poster", a.finish_big, ["--set", "shading.bloom=0.5", "--set",
                                                               f"shading.bloom_radius={a.finish_radius}"]),
                             ("denoised_poster", a.denoise_big, ["--aa", "2", "--denoise"])):
        if not size:
            continue
        fw, fh = (int(v) for v in size.split("x"))
        big = run(["render", str(SCENE), "--size", size, "-o", str(folder / f"{key}.png"), "-q", *extra], a.limit)
        import OpenImageIO as oiio

        inp = oiio.ImageInput.open(str(folder / f"{key}.png")) if big["ok"] else None
        complete = inp is not None and inp.spec().height == fh and inp.read_scanline(fh - 1, 0, "uint8") is not None
        if inp is not None:
            inp.close()
        big.update(complete=complete, limit_gib=a.limit, s_per_mpx=round(big["wall_s"] / (fw * fh / 1e6), 4))
        result[key] = big
        (folder / f"{key}.png").unlink(missing_ok=True)
        print(f"{key.replace('_', ' ')} {size} PNG ({' '.join(extra)}) under {a.limit:g} GiB: ok {big['ok']}, "
              f"complete {complete}, {big['wall_s']:.1f} s, peak RSS {big['peak_rss_mib']} MiB "
              f"{'' if big['ok'] else big['stderr']}")
    out = a.out or ROOT / "docs" / "performance" / f"poster-{result['date']}{'-finish' if a.only_big else ''}.json"
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
