"""The clbox benchmark: fixed scenes at fixed sizes, packet and scalar kernels side by side.

    from clbox.bench import run_bench
    result = run_bench()              # prints the table, returns a JSON-ready dict
    run_bench(json=True)              # prints JSON instead
    run_bench(quick=True)             # a quarter of the pixels, fewer repeats, no subprocess checks

``scripts/bench.py`` and ``clbox bench`` call this. Every scene is one row; its packet and scalar
renders are interleaved (packet, scalar, packet, ...) in one process and each is the MEDIAN of its
repeats, so the ratio survives a noisy machine. Alongside wall-clock Mpix/s the table shows the
Mpix/s the process would get from its CPU time on the device's cores (``cpu Mpix/s``): when another
program is using the cores, wall-clock numbers fall and the CPU-time ones do not, and ``util`` (the
CPU time over wall time times cores) says how much of the machine the render got.

Per scene: Mpix/s (packet, scalar, ratio); for the 3D/4D rows (MARCH_ROWS) also the packet kernel with
the march as it was before the empty-space bound and cone marching (``old``: both turned off by
``clbox.engine.bound.disabled()``, bit for bit the earlier kernel's march) and with the bound alone,
interleaved with the others: ``gain`` (old time over the packet time), ``bound`` (old time over the
bound-alone time) and march steps per pixel old -> bound alone -> both (``steps``, from counting
builds); fold iterations per second (from a counting build of the
same kernel: every fold iteration of every live lane), the fraction of the machine's fp32 FMA peak
that the fold loop's arithmetic reaches (flops per fold iteration counted by hand for the loop's general
form, ``FOLD_FLOPS``, and for what its specialised loops execute, ``FOLD_FLOPS_EXECUTED``; the peak
measured here by a vector FMA micro-kernel on the same device), host
overhead per frame (render() wall time minus kernel time) and peak memory (the process's peak RSS
while the scene rendered). Once per run: cold and warm build times (a fresh process with an empty,
then the same, PoCL cache), a small `clbox render` from process start to file written, and a
7680x4320 still's peak memory.
"""
from __future__ import annotations

import json as _json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "animations" / "paper"

# Fold-loop floating-point operations per lane-iteration, counted by hand for the loop's general form
# (both centres subtracted and added back, every shape as its radius |I| = rho(q)): an FMA counts 2,
# every add, multiply, divide, square root, min, max and compare counts 1; loop-invariant work (a
# ball's constant radius, squared once) is hoisted and not counted.
#  3D base (box fold 12, q and q_min 6, |q|^2 and |q_min|^2 10, region tests 2, max 1, divide 1,
#  scale q and dr 4, add centre 3, S*q + C 6, dr*|S| + 1 2, |P|^2 5, bailout 1)      = 53
#  4D base (the same over four axes)                                                   = 69
#  ball: 0; cube/hypercube |I| with the unit scaling: linf 2D+1.. -> 3D 25, 4D 31; squircle ~20,
#  hexagon (atan2, floor, cos: library calls, counted as 40 flops)                      ~55
# These are the units in which every earlier %FMA was reported, so FOLD_FLOPS stays the work of the
# definition: since issue 12 the loop does the same work in fewer operations (centres at the origin
# skip their subtractions, norm shapes fold by their squared gauge: no square root, one division) and
# FOLD_FLOPS_EXECUTED counts what the loop now executes, the fraction of peak it really uses:
#  3c (centred, balls): 53 - q, q_min 6 - |q_min|^2 5 - max 1 - add centre 3 + the tiny in |q|^2 1 = 39
#  3d (centred, cube gauge, ball min): 39 + linf 2, x 1/h 1, g^2 1, max(g^2, tiny) 1            = 44
#  5a (centres apart; gauges: union of ball and cube, cube min; |q|^2 and |q_min|^2 unused):
#     69 - |q|^2 7 - |q_min|^2 7 - max 1 + ball gauge 8, cube gauges 5 + 5, min 1, max 1        = 74
FOLD_FLOPS = {"fig3c": 53, "fig3d": 53 + 25, "fig5a": 69 + 31 + 31, "fig3b": 36 + 20 + 55, "fig1a": 53}
FOLD_FLOPS_EXECUTED = {"fig3c": 39, "fig3d": 44, "fig5a": 74, "fig1a": 39}
FOLD_ROWS = ("3c", "3d", "5a")  # the simple 3D/4D rows: where the fold loop's fraction of peak is read
# rows also timed with the march as it was before issue 12 ("old": no empty-space bound, no cone marching)
# and with the bound alone
MARCH_ROWS = ("1a", "3c", "3d", "5a", "1a-full", "3c-full", "3d-full", "5a-full")


@dataclass(frozen=True)
class BenchScene:
    key: str
    title: str
    file: str
    size: tuple[int, int]
    full: bool = False          # the scene's full shading and 2x2 AA
    peer_threshold: bool = True  # simple rows march to Mandelbulber2's default 2.22e-3 x distance
    fold: str = ""              # FOLD_FLOPS key


SCENES = (
    BenchScene("1a", "3D Fig 1a exterior", "fig1a.toml", (640, 360), fold="fig1a"),
    BenchScene("3c", "3D Fig 3c sphere", "fig3c.toml", (640, 360), fold="fig3c"),
    BenchScene("3d", "3D Fig 3d cube", "fig3d.toml", (640, 360), fold="fig3d"),
    BenchScene("5a", "4D Fig 5a slice", "fig5a.toml", (640, 360), fold="fig5a"),
    BenchScene("3b", "2D Fig 3b", "fig3b.toml", (1024, 1024), fold="fig3b"),
    BenchScene("3c-fine", "3D Fig 3c, scene threshold", "fig3c.toml", (640, 360), peer_threshold=False, fold="fig3c"),
    BenchScene("1a-full", "3D Fig 1a full, 2x2 AA", "fig1a.toml", (640, 360), full=True, fold="fig1a"),
    BenchScene("3c-full", "3D Fig 3c full, 2x2 AA", "fig3c.toml", (640, 360), full=True, fold="fig3c"),
    BenchScene("3d-full", "3D Fig 3d full, 2x2 AA", "fig3d.toml", (640, 360), full=True, fold="fig3d"),
    BenchScene("5a-full", "4D Fig 5a full, 2x2 AA", "fig5a.toml", (640, 360), full=True, fold="fig5a"),
    BenchScene("3b-full", "2D Fig 3b, 2x2 AA", "fig3b.toml", (1024, 1024), full=True, fold="fig3b"),
    # formulas (kind = "formula", the generated fold loop): each family of animations/formulas/, and 2D
    BenchScene("pk", "3D pseudo-Kleinian formula", "../formulas/pseudo_kleinian.toml", (640, 360)),
    BenchScene("apo", "3D Apollonian formula", "../formulas/apollonian.toml", (640, 360)),
    BenchScene("surf", "3D Amazing Surf formula", "../formulas/amazing_surf.toml", (640, 360)),
    BenchScene("kifs", "3D Mandalay KIFS formula", "../formulas/mandalay_kifs.toml", (640, 360)),
    BenchScene("klein", "3D Kleinian formula", "../formulas/kleinian.toml", (640, 360)),
    BenchScene("klein2d", "2D Kleinian formula", "../formulas/kleinian_2d.toml", (1024, 512)),
)

PEER_DETAIL = 2.22e-3  # Mandelbulber2's default surface threshold (x distance), performance notes


def bench_scene(b: BenchScene, scale: float = 1.0):
    """The Scene a benchmark row renders."""
    from .scene.loader import load_scene

    path = PAPER / b.file
    if not path.is_file():
        raise FileNotFoundError(f"the benchmark scene {path} is missing")
    scene = load_scene(path)
    w, h = max(1, int(b.size[0] * scale)), max(1, int(b.size[1] * scale))
    changes: dict[str, float] = {"render.width": w, "render.height": h, "render.aa": 2 if b.full else 1}
    if scene.fractal.dim >= 3 and not b.full:
        # simple diffuse shading: lambert + headlight, orbit colour; no AO, specular, shadows or fog
        changes.update({"shading.ao": 0.0, "shading.specular": 0.0, "shading.shadows": 0.0, "shading.fog": 0.0})
        if b.peer_threshold:
            changes["render.detail"] = PEER_DETAIL
    return scene.replace(**changes)


# ---- measurements -------------------------------------------------------------------------------

def _peak_rss_reset() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # resets VmHWM (the peak resident set) to the current RSS
        return True
    except OSError:
        return False


def _peak_rss_mib() -> float:
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_fma_peak(runtime, seconds: float = 0.4) -> dict:
    """fp32 FMA GFLOP/s of the device: float16 lanes, 12 independent FMA chains per work-item."""
    import numpy as np
    import pyopencl as cl

    src = """
__kernel void fma_peak(__global float *out, const int n, const float a, const float b) {
    float16 x0 = (float16)(get_global_id(0) * 1e-9f), x1 = x0 + 1e-9f, x2 = x0 + 2e-9f, x3 = x0 + 3e-9f;
    float16 x4 = x0 + 4e-9f, x5 = x0 + 5e-9f, x6 = x0 + 6e-9f, x7 = x0 + 7e-9f;
    float16 x8 = x0 + 8e-9f, x9 = x0 + 9e-9f, xa = x0 + 1e-8f, xb = x0 + 1.1e-8f;
    for (int i = 0; i < n; i++) {
        x0 = x0 * a + b; x1 = x1 * a + b; x2 = x2 * a + b; x3 = x3 * a + b;
        x4 = x4 * a + b; x5 = x5 * a + b; x6 = x6 * a + b; x7 = x7 * a + b;
        x8 = x8 * a + b; x9 = x9 * a + b; xa = xa * a + b; xb = xb * a + b;
    }
    float16 s = ((x0 + x1) + (x2 + x3)) + ((x4 + x5) + (x6 + x7)) + ((x8 + x9) + (xa + xb));
    out[get_global_id(0)] = s.s0 + s.s7 + s.sf;
}
"""
    dev = runtime.device
    prg = runtime.build(src, (), save_as="fma_peak")
    k = runtime.kernel(prg, "fma_peak")
    cores = int(dev.max_compute_units)
    n_items = cores * 64
    buf = cl.Buffer(runtime.context, cl.mem_flags.WRITE_ONLY, n_items * 4)
    n = 20000
    k(runtime.queue, (n_items,), (1,), buf, np.int32(10), np.float32(0.999999), np.float32(1e-7)).wait()
    best = 0.0
    t_end = time.perf_counter() + seconds
    while True:
        t0 = time.perf_counter()
        k(runtime.queue, (n_items,), (1,), buf, np.int32(n), np.float32(0.999999), np.float32(1e-7)).wait()
        dt = time.perf_counter() - t0
        if dt < 0.05:
            n *= 2
            continue
        best = max(best, n_items * n * 12 * 16 * 2 / dt / 1e9)
        if time.perf_counter() > t_end:
            break
    return {"gflops": best, "cores": cores, "kernel": "float16 x 12 independent FMA chains, 1 work-item per group"}


def _median(xs):
    return statistics.median(xs) if xs else float("nan")


def march_mode(mode: str):
    """A context for a march mode: "new" (as configured), "old" (no empty-space bound, no cone marching:
    the march before issue 12) or "bound" (the bound alone)."""
    import contextlib

    from .engine import bound

    if mode == "old":
        return bound.disabled()
    if mode == "bound":
        return bound.disabled(bound=False)
    return contextlib.nullcontext()


def _timed_render(renderer, scene, mode: str = "new"):
    c0 = time.process_time()
    t0 = time.perf_counter()
    with march_mode(mode):
        f = renderer.render(scene, passes=("RGBA",))
    wall = time.perf_counter() - t0
    return f, wall, time.process_time() - c0


def bench_row(b: BenchScene, packet, scalar, counter, *, repeats: int, scale: float, peak: float,
              cores: int) -> dict:
    scene = bench_scene(b, scale)
    W, H, aa = scene.render.width, scene.render.height, scene.render.aa
    px = W * H
    warm = scene.replace(**{"render.width": min(W, 32), "render.height": min(H, 18)})
    for r in (packet, scalar):
        r.render(warm, passes=("RGBA",))  # build + the work-group compile, outside the timing
    _peak_rss_reset()
    rss0 = _peak_rss_mib()
    march = b.key in MARCH_ROWS
    modes = (("packet", packet, "new"), ("old", packet, "old"), ("bound", packet, "bound"), ("scalar", scalar, "new"))
    runs: dict[str, list[tuple[float, float, float]]] = {m: [] for m, _, mode in modes if march or mode == "new"}
    for i in range(repeats):
        for name, r, mode in modes:
            if name not in runs:
                continue
            if name == "scalar" and i >= 3 and _median([s for s, _, _ in runs["scalar"]]) > 4.0:
                continue  # a slow scalar row stops at 3 repeats (the median of those)
            f, wall, cpu = _timed_render(r, scene, mode)
            runs[name].append((f.seconds, wall, cpu))
    peak_rss = _peak_rss_mib()
    counted = counter.render(scene, passes=("RGBA",)).meta["counts"]
    counted_by: dict[str, dict] = {}
    if march:
        for mode in ("old", "bound"):
            with march_mode(mode):
                counted_by[mode] = counter.render(scene, passes=("RGBA",)).meta["counts"]
    res = {"key": b.key, "title": b.title, "width": W, "height": H, "aa": aa, "scene": str(PAPER / b.file),
           "detail": scene.render.detail if scene.fractal.dim >= 3 else None}
    for name, rs in runs.items():
        k = _median([s for s, _, _ in rs])
        wall = _median([w for _, w, _ in rs])
        cpu = _median([c for _, _, c in rs])
        res[name] = {"seconds": k, "mpix_s": px / k / 1e6, "cpu_mpix_s": px * cores / cpu / 1e6 if cpu > 0 else None,
                     "util": cpu / (k * cores) if k > 0 else None, "host_overhead_ms": (wall - k) * 1e3,
                     "repeats": len(rs), "all_seconds": [s for s, _, _ in rs]}
    res["ratio"] = res["scalar"]["seconds"] / res["packet"]["seconds"]
    res["march_gain"] = res["old"]["seconds"] / res["packet"]["seconds"] if march else None
    res["bound_gain"] = res["old"]["seconds"] / res["bound"]["seconds"] if march else None
    res["steps_per_pixel"] = counted["march_steps"] / px
    res["fold_per_pixel"] = counted["fold_iterations"] / px
    for mode, c in counted_by.items():
        res[f"steps_per_pixel_{mode}"] = c["march_steps"] / px
        res[f"fold_per_pixel_{mode}"] = c["fold_iterations"] / px
    res["cpu_ratio"] = (res["packet"]["cpu_mpix_s"] / res["scalar"]["cpu_mpix_s"]
                        if res["packet"]["cpu_mpix_s"] and res["scalar"]["cpu_mpix_s"] else None)
    iters = counted["fold_iterations"]
    trips = counted["fold_trips"]
    res["counts"] = {**counted, "per_pixel": {k: v / px for k, v in counted.items()},
                     "simd_efficiency": (iters / (trips * counter.config(scene.render.precision, scene).lanes)
                                         if trips else None)}
    res["fold_iterations_per_s"] = iters / res["packet"]["seconds"]
    flops = FOLD_FLOPS.get(b.fold)
    res["fold_flops_per_iteration"] = flops
    res["fold_gflops"] = iters * flops / res["packet"]["seconds"] / 1e9 if flops else None
    res["fma_peak_fraction"] = res["fold_gflops"] / peak if flops and peak else None
    res["peak_rss_mib"] = peak_rss
    res["rss_before_mib"] = rss0
    return res


FOLD_ALONE_ITERS = 400


def fold_loop_alone(renderer, b: BenchScene, peak: float, *, points: int = 1 << 17, repeats: int = 5) -> dict:
    """The fold loop's own throughput: the scene's DE (``clbox_de_points``, one packet of points per
    work-item) at points whose orbits stay bounded for FOLD_ALONE_ITERS iterations, so every lane is
    live in every iteration and the loop is nearly all of the time. Scale 1 and bailout 1e4 keep the
    orbits bounded (the paper's scales escape within ~20 iterations); the loop executes the same
    instructions for any values (the packet fold selects, it does not branch, except where no lane
    needs the shape function), so its flops per second are the loop's, without the march, normals
    and shading that dilute the rows' %FMA."""
    import numpy as np

    scene = bench_scene(b).replace(**{"fractal.iterations": FOLD_ALONE_ITERS, "fractal.scale": 1.0,
                                      "fractal.bailout": 1e4, "shading.color_iterations": 0})
    rng = np.random.default_rng(20261216)
    cand = rng.uniform(-0.3, 0.3, size=(4096, 3))
    bounded = cand[renderer.de_points(scene, cand)[:, 1] >= FOLD_ALONE_ITERS]
    if len(bounded) < 16:
        return {"key": b.key, "title": b.title, "error": f"only {len(bounded)} of 4096 points stay bounded"}
    pts = bounded[rng.integers(0, len(bounded), points)]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = renderer.de_points(scene, pts)
        times.append(time.perf_counter() - t0)
    live = float(np.mean(out[:, 1] >= FOLD_ALONE_ITERS))
    seconds = _median(times)
    flops = FOLD_FLOPS[b.fold]
    gflops = points * FOLD_ALONE_ITERS * flops / seconds / 1e9
    executed = FOLD_FLOPS_EXECUTED.get(b.fold)
    return {"key": b.key, "title": b.title, "points": points, "iterations": FOLD_ALONE_ITERS, "seconds": seconds,
            "all_seconds": times, "live_fraction": live, "fold_gflops": gflops, "fma_peak_fraction": gflops / peak,
            "executed_fma_peak_fraction": gflops * executed / flops / peak if executed else None}


def _subprocess_checks(device: str | None, quick: bool) -> dict:
    """Cold/warm builds in fresh processes, a small `clbox render`, and (not quick) the 7680x4320 still."""
    out: dict = {}
    env = dict(os.environ)
    if device:
        env["CLBOX_DEVICE"] = device
    probe = (
        "import sys, time, json; t0 = time.perf_counter()\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "from clbox.bench import bench_scene, SCENES\n"
        "from clbox.engine import Renderer\n"
        "t1 = time.perf_counter()\n"
        "r = Renderer(kernel=sys.argv[2]); s = bench_scene(next(b for b in SCENES if b.key == '3c'), 0.05)\n"
        "t2 = time.perf_counter(); ep, built = r.program(s); t3 = time.perf_counter()\n"
        "r.render(s); t4 = time.perf_counter()\n"
        "print(json.dumps({'import_s': t1 - t0, 'build_s': t3 - t2, 'first_launch_s': t4 - t3, 'builds': r.builds}))\n"
    )
    with tempfile.TemporaryDirectory(prefix="clbox-bench-pocl-") as cache:
        env_c = {**env, "POCL_CACHE_DIR": cache}
        for kernel in ("packet", "scalar"):
            rows: list[dict[str, Any]] = []
            for _ in range(2):  # cold (empty PoCL cache), then warm (the same cache, a new process)
                t0 = time.perf_counter()
                p = subprocess.run([sys.executable, "-c", probe, str(REPO), kernel], env=env_c, capture_output=True,
                                   text=True, timeout=600)
                if p.returncode != 0:
                    rows.append({"error": p.stderr.strip().splitlines()[-1:]})
                    continue
                rows.append({**_json.loads(p.stdout.strip().splitlines()[-1]), "process_s": time.perf_counter() - t0})
            out[f"build_{kernel}"] = {"cold": rows[0], "warm": rows[1] if len(rows) > 1 else None}
    # a small frame through the CLI, from process start to file written (warm PoCL cache)
    with tempfile.TemporaryDirectory(prefix="clbox-bench-") as tmp:
        png = Path(tmp) / "small.png"
        cmd = [sys.executable, "-m", "clbox", "render", str(PAPER / "fig3c.toml"), "--size", "160x90",
               "-o", str(png), "-q"]
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=str(REPO), timeout=600)
            times.append(time.perf_counter() - t0 if p.returncode == 0 and png.exists() else None)
        ok = [t for t in times if t is not None]
        out["cli_small_render"] = {"command": "clbox render fig3c.toml --size 160x90 -o small.png -q",
                                   "seconds": ok, "warm_s": min(ok) if ok else None,
                                   "error": None if ok else (p.stderr.strip().splitlines() or [""])[-1]}
        if not quick:
            out["still_8k"] = _still_8k(env, Path(tmp))
    out["animation"] = animation_overhead(device, frames=24 if quick else 240)
    return out


class _KernelClock:
    """A Renderer that adds up its frames' kernel time (everything else is host overhead)."""

    def __init__(self, renderer):
        self.renderer, self.kernel_seconds = renderer, 0.0

    def render(self, *args, **kw):
        frame = self.renderer.render(*args, **kw)
        self.kernel_seconds += frame.seconds
        return frame

    def __getattr__(self, name):
        return getattr(self.renderer, name)


def animation_overhead(device: str | None = None, frames: int = 240, size: tuple[int, int] = (640, 360)) -> dict:
    """A `frames`-frame animation of the Fig. 3d cube turning, 640x360 PNG, serial executor, warm kernel:
    the job's wall time and its host overhead (the job's wall time minus the kernels' time: parameters,
    read-back, decode, PNG encoding and writing where not overlapped, the manifest)."""
    from .anim.animation import load_animation
    from .anim.frames import plan
    from .engine import Renderer
    from .jobs.sequence import run

    with tempfile.TemporaryDirectory(prefix="clbox-bench-anim-") as tmp:
        anim_file = Path(tmp) / "turn.toml"
        anim_file.write_text(
            f'name = "turn"\nscene = "{(PAPER / "fig3d.toml").as_posix()}"\nfps = 24\nframes = {frames}\n'
            '[set]\n"fractal.shape" = "rotate(cube(2.528), z = $spin)"\nspin = 0.0\n'
            f'[[track]]\nkey = "$spin"\ninterpolation = "linear"\nkeys = [[0, 0.0], [{frames - 1}, 89.0]]\n')
        anim = load_animation(anim_file)
        extra = {"render.width": size[0], "render.height": size[1]}
        clock = _KernelClock(Renderer(device))
        clock.renderer.render(anim.scene_at(0, extra), passes=("RGBA",))  # build outside the job
        job = plan(anim, str(Path(tmp) / "out" / "f.%04d.png"), None, extra)
        t0 = time.perf_counter()
        summary = run(job, renderer=clock, progress=False)
        wall = time.perf_counter() - t0
    host = wall - clock.kernel_seconds
    return {"frames": frames, "size": f"{size[0]}x{size[1]}", "rendered": summary.rendered,
            "wall_s": wall, "kernel_s": clock.kernel_seconds, "host_s": host,
            "host_fraction": host / wall if wall > 0 else None}


def _still_8k(env, tmp: Path) -> dict:
    """Peak memory of the 7680x4320 Fig 3c still: the engine alone, and `clbox render` to a PNG."""
    engine = (
        "import sys, time, json, resource; sys.path.insert(0, sys.argv[1])\n"
        "from clbox.bench import bench_scene, SCENES\n"
        "from clbox.engine import Renderer\n"
        "s = bench_scene(next(b for b in SCENES if b.key == '3c'))\n"
        "s = s.replace(**{'render.width': 7680, 'render.height': 4320})\n"
        "t0 = time.perf_counter(); f = Renderer().render(s, passes=('RGBA',)); t = time.perf_counter() - t0\n"
        "print(json.dumps({'seconds': t, 'peak_rss_mib': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))\n"
    )
    res: dict = {"size": "7680x4320", "scene": "Fig 3c simple (the 3c row)"}
    p = subprocess.run([sys.executable, "-c", engine, str(REPO)], env=env, capture_output=True, text=True, timeout=1200)
    res["engine"] = _json.loads(p.stdout.strip().splitlines()[-1]) if p.returncode == 0 else {"error": p.stderr[-400:]}
    png = tmp / "still8k.png"
    wrapper = ("import resource, subprocess, sys, time; t0 = time.perf_counter()\n"
               "p = subprocess.run(sys.argv[1:], capture_output=True)\n"
               "print(p.returncode, time.perf_counter() - t0, "
               "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n")
    cmd = [sys.executable, "-m", "clbox", "render", str(PAPER / "fig3c.toml"), "--size", "7680x4320",
           "--set", "shading.ao=0", "--set", "shading.specular=0", "--set", "shading.fog=0",
           "--set", f"render.detail={PEER_DETAIL}", "-o", str(png), "-q"]
    p = subprocess.run([sys.executable, "-c", wrapper, *cmd], env=env, capture_output=True, text=True,
                       cwd=str(REPO), timeout=1200)
    try:
        rc, secs, rss = p.stdout.split()
        res["cli_png"] = {"returncode": int(rc), "seconds": float(secs), "peak_rss_mib": float(rss),
                          "written": png.exists()}
    except ValueError:
        res["cli_png"] = {"error": p.stderr[-400:]}
    return res


def run_bench(json: bool = False, quick: bool = False, *, device: str | None = None, repeats: int | None = None,
              rows: tuple[str, ...] | None = None, checks: bool = True, out=None) -> dict:
    """Run the benchmark, print it (a table, or JSON with ``json=True``) and return the results.

    quick: a quarter of the pixels, 3 repeats, no 7680x4320 still. rows: a subset of SCENES keys.
    checks: the subprocess measurements (build times, CLI start-to-file, 8K memory)."""
    from .engine import Renderer
    from .engine.program import DEFAULT_PACKET

    out = out or sys.stdout
    scale = 0.5 if quick else 1.0
    repeats = repeats or (3 if quick else 5)
    # the default tiles, as `clbox render` uses them
    packet = Renderer(device, kernel="packet")
    scalar = Renderer(device, kernel="scalar")
    counter = Renderer(device, kernel="packet", count=True)
    rt = packet.runtime
    # the best of three windows: one window can lose a core to another process (209 against 410
    # GFLOP/s seen once), which would double every row's %FMA
    peaks = []
    for _ in range(3):
        peaks.append(measure_fma_peak(rt))
        time.sleep(0.2)
    peak = max(peaks, key=lambda p: p["gflops"])
    cfg = packet.config()
    result = {
        "device": rt.describe(), "cores": peak["cores"], "fma_peak_gflops": peak["gflops"],
        "fma_peak_kernel": peak["kernel"],
        "packet": {"lanes": cfg.lanes, "shape": [cfg.pw, cfg.ph],
                   "default_shapes": {str(k): list(v) for k, v in DEFAULT_PACKET.items()}},
        "repeats": repeats, "quick": quick, "python": sys.version.split()[0],
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None, "rows": [],
    }
    for b in SCENES:
        if rows and b.key not in rows:
            continue
        row = bench_row(b, packet, scalar, counter, repeats=repeats, scale=scale, peak=peak["gflops"],
                        cores=peak["cores"])
        result["rows"].append(row)
        if not json:
            print(_format_row(row), file=out, flush=True) if len(result["rows"]) > 1 else \
                print(_header(result) + "\n" + _format_row(row), file=out, flush=True)
    result["fold_alone"] = []
    for b in SCENES:
        if b.key in FOLD_ROWS and (not rows or b.key in rows):
            fa = fold_loop_alone(packet, b, peak["gflops"], points=(1 << 15) if quick else (1 << 17), repeats=repeats)
            result["fold_alone"].append(fa)
            if not json:
                print(_format_fold_alone(fa), file=out, flush=True)
    if checks:
        result["checks"] = _subprocess_checks(device, quick)
    result["load_average_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    result["targets"] = targets(result)
    if json:
        print(_json.dumps(result, indent=2, default=str), file=out)
    else:
        print(_footer(result), file=out)
    return result


# ---- the table ----------------------------------------------------------------------------------

_COLS = ("scene", "size", "packet", "scalar", "ratio", "cpu pkt", "cpu scl", "util", "Giter/s", "%FMA",
         "simd", "host ms", "RSS MiB", "old", "gain", "bound", "steps")


def _header(result) -> str:
    return (f"clbox bench on {result['device']} ({result['cores']} compute units), packet "
            f"{result['packet']['lanes']} lanes {result['packet']['shape'][0]}x{result['packet']['shape'][1]}; "
            f"fp32 FMA peak {result['fma_peak_gflops']:.0f} GFLOP/s; medians of {result['repeats']}; "
            f"load {result['load_average'][0]:.2f}\n"
            "Mpix/s: wall clock (packet, scalar, ratio) and from CPU time (cpu pkt, cpu scl); util = CPU time / "
            "(wall x cores);\nold: packet Mpix/s of the march before the empty-space bound and cone marching, "
            "gain: packet over old, bound: the bound alone over old; steps: march steps per pixel, old -> bound -> "
            "both\n"
            f"{'scene':28s} {'size':>12s} {'packet':>7s} {'scalar':>7s} {'ratio':>6s} {'cpu pkt':>7s} "
            f"{'cpu scl':>7s} {'util':>5s} {'Giter/s':>7s} {'%FMA':>5s} {'simd':>5s} {'host ms':>7s} {'RSS MiB':>7s} "
            f"{'old':>7s} {'gain':>5s} {'bound':>5s} {'steps':>19s}")


def _format_row(r) -> str:
    size = f"{r['width']}x{r['height']}" + (f"x{r['aa']}aa" if r["aa"] > 1 else "")
    p, s = r["packet"], r["scalar"]
    pct = f"{100 * r['fma_peak_fraction']:.1f}" if r["fma_peak_fraction"] else "-"
    eff = r["counts"]["simd_efficiency"]
    return (f"{r['title']:28s} {size:>12s} {p['mpix_s']:7.3f} {s['mpix_s']:7.3f} {r['ratio']:6.2f} "
            f"{p['cpu_mpix_s'] or 0:7.3f} {s['cpu_mpix_s'] or 0:7.3f} {p['util'] or 0:5.2f} "
            f"{r['fold_iterations_per_s'] / 1e9:7.3f} {pct:>5s} {eff or 0:5.2f} {p['host_overhead_ms']:7.1f} "
            f"{r['peak_rss_mib']:7.0f}" + (
                f" {r['old']['mpix_s']:7.3f} {r['march_gain']:5.2f} {r['bound_gain']:5.2f} "
                f"{r['steps_per_pixel_old']:5.1f}->{r['steps_per_pixel_bound']:5.1f}->{r['steps_per_pixel']:5.1f}"
                if r.get("march_gain") else ""))


def _format_fold_alone(fa) -> str:
    if "error" in fa:
        return f"fold loop alone, {fa['title']}: {fa['error']}"
    return (f"fold loop alone, {fa['title']:18s}: {fa['points']} points x {fa['iterations']} iterations "
            f"in {fa['seconds'] * 1e3:.1f} ms, {fa['fold_gflops']:.1f} GFLOP/s = {100 * fa['fma_peak_fraction']:.1f} "
            f"% of peak (lanes live {100 * fa['live_fraction']:.0f} %)"
            + (f"; executed flops {100 * fa['executed_fma_peak_fraction']:.1f} %"
               if fa.get("executed_fma_peak_fraction") else ""))


def _footer(result) -> str:
    lines = []
    c = result.get("checks") or {}
    for kernel in ("packet", "scalar"):
        b = c.get(f"build_{kernel}")
        if b and "build_s" in (b.get("cold") or {}):
            cold, warm = b["cold"], b["warm"] or {}
            lines.append(f"build ({kernel}): cold {cold['build_s']:.2f} s + "
                         f"first launch {cold['first_launch_s']:.2f} s; "
                         f"warm (PoCL cache, new process) {warm.get('build_s', float('nan')):.3f} s + "
                         f"{warm.get('first_launch_s', float('nan')):.3f} s; in-process: 0 (memoised)")
    cli = c.get("cli_small_render")
    if cli:
        lines.append("clbox render 160x90, process start to file written: "
                     + (f"{cli['warm_s']:.2f} s (warm; runs {', '.join(f'{t:.2f}' for t in cli['seconds'])})"
                        if cli.get("warm_s") else f"failed: {cli.get('error')}"))
    an = c.get("animation")
    if an:
        lines.append(f"{an['frames']}-frame {an['size']} animation (Fig. 3d cube turning, PNG, serial): "
                     f"{an['wall_s']:.1f} s, kernels {an['kernel_s']:.1f} s, host overhead {an['host_s']:.1f} s "
                     f"= {100 * an['host_fraction']:.1f} %")
    s8 = c.get("still_8k")
    if s8:
        e, p = s8.get("engine", {}), s8.get("cli_png", {})
        lines.append(f"7680x4320 still: engine {e.get('seconds', float('nan')):.1f} s, peak RSS "
                     f"{e.get('peak_rss_mib', float('nan')):.0f} MiB; clbox render to PNG peak RSS "
                     f"{p.get('peak_rss_mib', float('nan')):.0f} MiB in {p.get('seconds', float('nan')):.1f} s")
    for name, t in result["targets"].items():
        lines.append(f"target {name}: {t['value']} (want {t['want']}): {'MET' if t['met'] else 'not met'}"
                     if t.get("met") is not None else f"target {name}: not measured")
    return "\n".join(lines)


def targets(result) -> dict:
    """The issue's targets against this run."""
    rows = {r["key"]: r for r in result["rows"]}
    t: dict = {}

    def add(name, value, want, met, fmt="{:.2f}"):
        t[name] = {"value": None if value is None else fmt.format(value), "want": want, "met": met}

    ratios = [rows[k]["ratio"] for k in ("3c", "3d", "5a", "3c-full", "3d-full", "5a-full") if k in rows]
    add("packet >= 4x scalar on 3D and 4D (min ratio)", min(ratios) if ratios else None, ">= 4",
        min(ratios) >= 4 if ratios else None)
    r3c = rows.get("3c")
    add("Fig 3c 640x360 1 spp diffuse, Mpix/s", r3c["packet"]["mpix_s"] if r3c else None, ">= 2.5",
        r3c["packet"]["mpix_s"] >= 2.5 if r3c else None, "{:.3f}")
    fr = [rows[k]["fma_peak_fraction"] for k in FOLD_ROWS if k in rows and rows[k]["fma_peak_fraction"]]
    add("fold loop fraction of FMA peak, in whole renders (best 3D/4D row)", max(fr) * 100 if fr else None,
        ">= 25 %", max(fr) >= 0.25 if fr else None, "{:.1f} %")
    fa = [f for f in result.get("fold_alone", []) if "fma_peak_fraction" in f]
    if fa:
        lo, hi = min(fa, key=lambda f: f["fma_peak_fraction"]), max(fa, key=lambda f: f["fma_peak_fraction"])
        add(f"fold loop fraction of FMA peak, loop alone (worst {lo['key']} .. best {hi['key']})",
            100 * lo["fma_peak_fraction"], ">= 25 %", lo["fma_peak_fraction"] >= 0.25,
            "{:.1f} %% .. %.1f %%" % (100 * hi["fma_peak_fraction"]))
    g1a = rows.get("1a", {}).get("march_gain")
    add("cone marching + empty space first: Fig 1a exterior against the old march", g1a, ">= 1.3",
        g1a >= 1.3 if g1a else None)
    gin = [rows[k]["march_gain"] for k in ("3c", "3d", "5a") if rows.get(k, {}).get("march_gain")]
    add("cone marching + empty space first: interior views 3c/3d/5a, worst against the old march",
        min(gin) if gin else None, ">= 0.95 (no loss beyond noise)", min(gin) >= 0.95 if gin else None)
    cli = (result.get("checks") or {}).get("cli_small_render") or {}
    add("warm clbox render small frame, start to file", cli.get("warm_s"), "< 1 s",
        cli["warm_s"] < 1.0 if cli.get("warm_s") else None, "{:.2f} s")
    an = (result.get("checks") or {}).get("animation") or {}
    frac = an.get("host_fraction")
    add(f"{an.get('frames', 240)}-frame 640x360 animation, host overhead", None if frac is None else 100 * frac,
        "< 5 %", frac < 0.05 if frac is not None else None, "{:.1f} %")
    s8 = (result.get("checks") or {}).get("still_8k") or {}
    rss = (s8.get("cli_png") or {}).get("peak_rss_mib")
    add("7680x4320 still peak memory (clbox render to PNG)", rss, "<= 1024 MiB", rss <= 1024 if rss else None,
        "{:.0f} MiB")
    return t


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="clbox benchmark: packet vs scalar kernels on fixed scenes")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    ap.add_argument("--quick", action="store_true", help="a quarter of the pixels, 3 repeats, no 8K still")
    ap.add_argument("--device", default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--rows", default=None,
                    help="comma-separated row keys (1a,3c,3d,5a,3b,3c-fine,1a-full,3c-full,...)")
    ap.add_argument("--no-checks", action="store_true", help="skip the subprocess checks (builds, CLI, 8K)")
    ap.add_argument("--save", default=None, metavar="FILE", help="also write the results as JSON to FILE")
    a = ap.parse_args(argv)
    result = run_bench(json=a.json, quick=a.quick, device=a.device, repeats=a.repeats,
                       rows=tuple(a.rows.split(",")) if a.rows else None, checks=not a.no_checks)
    if a.save:
        Path(a.save).write_text(_json.dumps(result, indent=2, default=str))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
