#!/usr/bin/env python3
"""Whole-process still against the real peer: clbox beside Mandelbulber2 on the same PoCL CPU device.

Why: docs/performance.md compares clbox with Mandelbulber2 through a figure quoted from notes. This
script measures it: the same scene, the same size, one sample per pixel, each program started fresh
for every image and timed from process start until its PNG is written (what a user waits for).

What it runs (issue 12):

* clbox: `clbox render SCENE --size WxH --aa 1 --set shading.ao=0 --set shading.specular=0
  --set shading.shadows=0 --set shading.fog=0 --set render.detail=2.22e-3 -o clbox.png -q` (diffuse
  shading with Mandelbulber2's surface threshold: the still of scripts/startup.py, whose STILL_SETS it
  reuses). Its own renderer time is the "WxH in S s on DEVICE" line it prints on stderr (the kernel
  launches with their parameter upload and read-back): reported as clbox's kernel time.
* Mandelbulber2 2.20 (`mandelbulber2 -n --format png --res WxH -o mb2.png scene.fract -O ...`,
  QT_QPA_PLATFORM=offscreen), its OpenCL engine in "fast" mode on the PoCL CPU device. Its own
  "total time" (the largest of its "<stage>: 100% Done, total time: X" progress lines: rendering and
  its set-up, without the process start and the PNG write) is reported beside the wall time.

For both, the process's CPU seconds (user + system of all its threads) are reported too: steadier
than wall time where other work shares the cores.

The surface threshold: clbox stops a ray where fudge x DE < render.detail x t, Mandelbulber2 where
its raw DE < 0.95 x distThresh (distThresh = distance x fov / height / detail_level). --threshold
surface (the default) sets detail_level so both stop on the same surface (the images then show the
same level of detail); --threshold number gives Mandelbulber2 distThresh = render.detail x distance,
the same number, which is a 1 / (0.95 x fudge) = 2.8x finer surface for it (more detail, more steps).

The .fract is generated from the clbox scene as `clbox.scene.loader.load_scene` reads it (formula 8,
Mandelbulber2's standard Mandelbox: box fold limit and value, min and fixed radius, scale, iterations,
bailout; camera position, target, up, rotation and field of view; the surface threshold and step
factor; no AO, shadows, fog, glow, DOF, reflections or AA), so it stays matched to the scene file; the
scene values it cannot express, and those the generator refuses (a non-sphere shape, a rotation, ...),
are listed. It is written next to the images (default renders/peer_mandelbulber2/).

Timing: one untimed warm-up run of every program (PoCL's kernel cache, the page cache; the
Mandelbulber2 warm-up runs under POCL_DEBUG=general, and the lines proving that PoCL built and ran its
kernel on the CPU device are kept), then --runs rounds alternating clbox and Mandelbulber2, so a noisy
moment of a shared machine falls on both; medians, and the ratio Mandelbulber2 / clbox of the medians.
--reference adds other Mandelbulber2 engines (opencl-limited, opencl-full, cpu), each paired with a
clbox run at --reference-size, --reference-runs times (the CPU engine is slow: 45 s a 1280x720 still
on the 2-core machine of issue 12).

    .venv/bin/python scripts/peer_mandelbulber2.py                      # 5 alternating rounds, 1280x720
    .venv/bin/python scripts/peer_mandelbulber2.py --runs 7 --json peer.json
    .venv/bin/python scripts/peer_mandelbulber2.py --runs 5 --reference opencl-limited,opencl-full \
        --reference-runs 1
    .venv/bin/python scripts/peer_mandelbulber2.py --runs 0 --reference cpu --reference-size 640x360

Without mandelbulber2 on PATH (Debian: apt-get install mandelbulber2 pocl-opencl-icd) it says so and
exits 0.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
from startup import STILL_SETS  # noqa: E402  (the same diffuse still as the start-up benchmark)

SCENE = REPO / "animations" / "paper" / "fig3c.toml"
CLBOX_REPORT = re.compile(r"^(\d+)x(\d+) in ([0-9.]+) s on (.+)$", re.M)
# Mandelbulber2's opencl_mode values: none 0, fast 1, limited 2, full 3 (mandelbulber2 --help-opencl)
ENGINES = {
    "opencl-fast": {"opencl_enabled": "1", "opencl_mode": "1"},
    "opencl-limited": {"opencl_enabled": "1", "opencl_mode": "2"},
    "opencl-full": {"opencl_enabled": "1", "opencl_mode": "3"},
    "cpu": {"opencl_enabled": "0"},
}
# opencl_device_type values: gpu 0, default 1, all 2, cpu 3, accelerator 4
OPENCL_CPU = {"opencl_platform": "0", "opencl_device_type": "3", "opencl_precision": "0"}
_DEVICE_LINE = re.compile(r"index:\s*(\d+)\s*\|\s*hash:\s*([0-9a-fA-F]+)\s*\|\s*name:\s*(.+)")
_PLATFORM_LINE = re.compile(r"index:\s*(\d+)\s*\|\s*name:\s*(.+)")
_TOTAL = re.compile(r"([A-Za-z][^\r\n\[\]]*?):\s*100% Done, total time:\s*([0-9hms. ]+?)\s*\[")
_POCL_PROOF = re.compile(r"Created Context|Command Queue .* on device|cached WG function|Building|"
                         r"compil|device|Kernel \S+: recur", re.I)


# ------------------------------------------------------------------------------------------------
# the scene, as Mandelbulber2 settings


def _radius(shape: str, what: str) -> float:
    """The radius of a plain sphere shape ("sphere(2.528)", "ball(r)"): the only inversion shape that
    Mandelbulber2's Mandelbox (a sphere fold) has."""
    m = re.fullmatch(r"\s*(?:sphere|ball)\(\s*([0-9.eE+-]+)\s*\)\s*", shape)
    if not m:
        raise SystemExit(f"fractal.{what} = {shape!r}: Mandelbulber2's mandelbox folds by a sphere only; "
                         "this script matches sphere(r) / ball(r) scenes")
    return float(m.group(1))


def camera_rotation(eye, target, up) -> tuple[tuple[float, float, float], np.ndarray, np.ndarray]:
    """Mandelbulber2's camera_rotation (degrees: yaw, pitch, roll) for a camera at eye looking at target
    with up, and the orthonormal forward and up. Its kernels turn the camera-space ray (x right,
    y forward, z up) by Rz(yaw) Rx(pitch) Ry(roll) (fast_engine.cl), so forward = Rz Rx (0, 1, 0)
    = (-sin a cos b, cos a cos b, sin b), and the roll turns the up vector about forward."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    u = up - np.dot(up, f) * f  # as clbox's camera_frame: up orthogonalised against forward
    u /= np.linalg.norm(u)
    a = math.atan2(-f[0], f[1])
    b = math.asin(max(-1.0, min(1.0, f[2])))
    right0 = np.array([math.cos(a), math.sin(a), 0.0])  # Rz(a) Rx(b) (1, 0, 0)
    up0 = np.array([math.sin(a) * math.sin(b), -math.cos(a) * math.sin(b), math.cos(b)])  # ... (0, 0, 1)
    g = math.atan2(float(np.dot(u, right0)), float(np.dot(u, up0)))
    return (math.degrees(a), math.degrees(b), math.degrees(g)), f, u


def _num(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_num(c) for c in v)


def fract_for(scene, threshold: str = "surface") -> tuple[str, list[list], list[str]]:
    """(the .fract text, the matched parameters [clbox key, value, Mandelbulber2 key, value], what does
    not match) for a clbox scene (already sized: render.width/height are the image's).

    threshold "surface": Mandelbulber2's detail_level puts its ray-march stop on the same surface as
    clbox's (the two test different quantities, see below); "number": its distThresh is render.detail x
    distance, the same number (a surface 0.95 x fudge = 0.35x as far from the set in DE terms: finer)."""
    from clbox.engine.program import min_scale_value

    fr, cam, rs, sh = scene.fractal, scene.camera, scene.render, scene.shading
    if fr.dim != 3 or fr.kind != "mandelbox":
        raise SystemExit(f"{scene.name}: a 3D mandelbox scene is needed (dim {fr.dim}, kind {fr.kind})")
    if cam.projection != "perspective":
        raise SystemExit(f"camera.projection = {cam.projection!r}: only perspective is matched")
    H, L = _radius(fr.shape, "shape"), _radius(fr.min_shape, "min_shape")
    ms = min_scale_value(scene)  # None: "ratio" (= H^2/L^2 for two spheres: the same)
    ms_eff = (H * H / (L * L) if ms is None else ms) * fr.min_factor
    off = []
    if not math.isclose(ms_eff, H * H / (L * L), rel_tol=1e-6):
        off.append(f"fractal.min_scale x min_factor = {ms_eff:.6g}, not fixed^2/min^2 = {H * H / (L * L):.6g}: "
                   "Mandelbulber2's mandelbox scales by fR2/mR2 inside the min radius (not matched)")
    if any(fr.shape_center) or any(fr.min_center):
        if tuple(fr.shape_center) != tuple(fr.min_center):
            off.append("fractal.shape_center != min_center: Mandelbulber2 has one mandelbox_offset (shape_center used)")
    if fr.rotation_angle:
        off.append(f"fractal.rotation_angle = {fr.rotation_angle}: not written (mandelbox_main_rotation differs)")

    rot, fwd, up = camera_rotation(cam.eye, cam.target, cam.up)
    f_mb = 2.0 * math.tan(math.radians(cam.fov) / 2)  # ray = (x fov, 1, y fov), y in [-1/2, 1/2]: vertical
    dist = float(np.linalg.norm(np.subtract(cam.target, cam.eye)))
    # Mandelbulber2 stops where its raw DE < 0.95 x distThresh, distThresh = |point - camera| x fov /
    # height / detail_level (fast_engine.cl, calculate_distance.cl CalcDistThresh); clbox where
    # fudge x DE < detail x t (kernels/clbox_march.h, clbox_march_step), i.e. raw DE < detail / fudge x t.
    if threshold == "surface":  # the same stopping surface: 0.95 distThresh = detail / fudge x t
        detail_level = 0.95 * rs.fudge * f_mb / (rs.height * rs.detail)
    else:  # "number": distThresh = render.detail x distance, the number clbox is given
        detail_level = f_mb / (rs.height * rs.detail)

    main = {
        "image_width": str(rs.width), "image_height": str(rs.height),
        "formula_1": "8",  # mandelbox
        "N": str(fr.iterations),
        "bailout": _num(fr.bailout), "use_default_bailout": "false",
        "camera": _vec(cam.eye), "target": _vec(cam.target), "camera_top": _vec(up),
        "camera_rotation": _vec(rot), "camera_distance_to_target": _num(dist),
        "fov": _num(f_mb), "perspective_type": "0", "legacy_coordinate_system": "false",
        "detail_level": _num(detail_level), "constant_DE_threshold": "false",
        "DE_factor": _num(rs.fudge), "view_distance_max": _num(rs.max_distance),
        "antialiasing_enabled": "false", "ambient_occlusion_enabled": "false", "shadows_enabled": "false",
        "basic_fog_enabled": "false", "volumetric_fog_enabled": "false", "iteration_fog_enable": "false",
        "glow_enabled": "false", "DOF_enabled": "false", "raytraced_reflections": "false",
        "fake_lights_enabled": "false", "hdr": "false", "mat1_specular": "0",
        "julia_mode": "true" if fr.kind == "juliabox" else "false",
    }
    frac = {
        "mandelbox_scale": _num(fr.scale),
        "mandelbox_folding_limit": _num(fr.fold), "mandelbox_folding_value": _num(2 * fr.fold),
        "mandelbox_folding_min_radius": _num(L), "mandelbox_folding_fixed_radius": _num(H),
        "mandelbox_offset": _vec(fr.shape_center),
        "mandelbox_rotations_enabled": "false", "mandelbox_main_rotation_enabled": "false",
    }
    matched = [
        ["fractal.kind", fr.kind, "formula_1", "8 (mandelbox)"],
        ["fractal.scale", fr.scale, "[fractal_1] mandelbox_scale", frac["mandelbox_scale"]],
        ["fractal.fold", fr.fold, "mandelbox_folding_limit / _value", f"{fr.fold} / {2 * fr.fold}"],
        ["fractal.min_shape", fr.min_shape, "mandelbox_folding_min_radius", L],
        ["fractal.shape", fr.shape, "mandelbox_folding_fixed_radius", H],
        ["fractal.min_scale x min_factor", ms_eff, "(fixed^2/min^2, built in)", H * H / (L * L)],
        ["fractal.shape_center", list(fr.shape_center), "mandelbox_offset", frac["mandelbox_offset"]],
        ["fractal.iterations", fr.iterations, "N", fr.iterations],
        ["fractal.bailout", fr.bailout, "bailout (+ use_default_bailout false)", fr.bailout],
        ["camera.eye", list(cam.eye), "camera", main["camera"]],
        ["camera.target", list(cam.target), "target", main["target"]],
        ["camera.up", list(cam.up), "camera_top (orthogonalised)", main["camera_top"]],
        ["(eye, target, up)", "", "camera_rotation (yaw pitch roll, deg)", main["camera_rotation"]],
        ["camera.fov (vertical deg)", cam.fov, "fov = 2 tan(fov/2)", f_mb],
        ["render.detail", rs.detail,
         "detail_level = " + ("0.95 x fudge x fov / (height x detail)  [same stopping surface]"
                              if threshold == "surface"
                              else "fov / (height x detail)  [distThresh = detail x distance]"),
         detail_level],
        ["render.fudge", rs.fudge, "DE_factor", rs.fudge],
        ["render.max_distance", rs.max_distance, "view_distance_max", rs.max_distance],
        ["render.width x height", f"{rs.width}x{rs.height}", "image_width/height (+ --res)", f"{rs.width}x{rs.height}"],
        ["render.aa", rs.aa, "antialiasing_enabled", "false"],
        ["shading.ao/shadows/fog/specular", f"{sh.ao}/{sh.shadows}/{sh.fog}/{sh.specular}",
         "ambient_occlusion_enabled/shadows_enabled/basic_fog_enabled/mat1_specular", "false/false/false/0"],
    ]
    off += [
        f"render.max_steps = {rs.max_steps}: Mandelbulber2 has no per-ray step limit setting "
        "(MAX_RAYMARCHING, compiled in)",
        "distance estimate: clbox (|P| - |S-1|)/|dr| - |S|^(1-N) (the reference shader's); Mandelbulber2's "
        "mandelbox |P|/|dr| (analytic linear)",
        f"surface test: clbox stops where fudge x DE < detail x t, i.e. raw DE < detail/fudge x t = "
        f"{rs.detail / rs.fudge:.3g} t; Mandelbulber2 where raw DE < 0.95 x distThresh = "
        f"{0.95 * f_mb / (rs.height * detail_level):.3g} t (threshold mode {threshold!r}; its step is "
        "(DE - distThresh/2) x DE_factor, clbox's fudge x DE; its hit is refined by 5 bisection steps)",
        "shading: each engine's own. Mandelbulber2 fast: c = 0.7 x (diffuse + specular^30) under its main "
        "light, written as R = c + glow, G = c x glow x 10, B = c with glow = march steps / 500 x DE_factor "
        "(purple, green where rays took many steps); limited/full/CPU: its material, palette colouring and "
        "background; clbox: the scene's orbit-trap colouring under its spot and camera lights, diffuse only",
        "clbox's tone map, exposure, gamma, brightness, contrast: not written",
    ]
    # (Mandelbulber2 reads the three header comments and nothing else: a fourth comment line is an error)
    lines = ["# Mandelbulber settings file", "# version 2.20", "# only modified parameters", "[main_parameters]"]
    lines += [f"{k} {v};" for k, v in sorted(main.items(), key=lambda kv: kv[0].lower())]
    lines += ["[fractal_1]"] + [f"{k} {v};" for k, v in sorted(frac.items())]
    lines += ["[fractal_2]", "[fractal_3]", "[fractal_4]"]
    return "\n".join(lines) + "\n", matched, off


# ------------------------------------------------------------------------------------------------
# running the two programs


def _mb2_env() -> dict:
    env = dict(os.environ)
    env["QT_QPA_PLATFORM"] = "offscreen"
    return env


def find_cpu_device(mb2: str) -> tuple[str, str, str]:
    """(platform index, device hash, "platform / device") of the first CPU-type OpenCL device that
    Mandelbulber2 lists. `--help-opencl` lists devices only with OpenCL enabled in its preferences, so it
    runs with HOME in a scratch folder holding a preferences file that enables it (the user's own
    ~/.mandelbulber is left alone)."""
    with tempfile.TemporaryDirectory(prefix="peer-mb2-home-") as home:
        prefs = Path(home) / ".mandelbulber"
        prefs.mkdir()
        (prefs / "mandelbulber_220.ini").write_text(
            "# Mandelbulber settings file\n# version 2.20\n# only modified parameters\n[main_parameters]\n"
            "opencl_enabled true;\nopencl_device_type 3;\n")
        env = _mb2_env()
        env["HOME"] = home
        p = subprocess.run([mb2, "-n", "--help-opencl"], env=env, capture_output=True, text=True, timeout=120)
    text = p.stdout + p.stderr
    platform = next((m for m in _PLATFORM_LINE.finditer(text) if "hash" not in m.group(0)), None)
    dev = next(iter(_DEVICE_LINE.finditer(text)), None)
    if dev is None:
        raise SystemExit("mandelbulber2 --help-opencl lists no OpenCL device (is pocl-opencl-icd installed?):\n"
                         + text[-2000:])
    pname = platform.group(2).strip() if platform else "?"
    return (platform.group(1) if platform else "0"), dev.group(2), f"{pname} / {dev.group(3).strip()}"


def parse_seconds(text: str) -> float:
    """'4.1s', '1m 5.2s', '1h 2m 3s' -> seconds."""
    total = 0.0
    for value, unit in re.findall(r"([0-9.]+)\s*([hms])", text):
        total += float(value) * {"h": 3600, "m": 60, "s": 1}[unit]
    return total


def mb2_totals(log: str) -> dict[str, float]:
    """Mandelbulber2's "<stage>: 100% Done, total time: X" progress lines (last value of each stage)."""
    out: dict[str, float] = {}
    for stage, value in _TOTAL.findall(log.replace("\r", "\n")):
        out[stage.strip()] = parse_seconds(value)
    return out


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


class Runner:
    def __init__(self, args, out: Path, device: tuple[str, str, str] | None):
        self.args, self.out, self.device = args, out, device
        self.cpu_s = 0.0
        self.clbox = [str(Path(sys.executable).with_name("clbox"))]
        if not Path(self.clbox[0]).is_file():
            self.clbox = [sys.executable, "-m", "clbox"]

    def clbox_cmd(self, size: str) -> list[str]:
        sets = [a for s in STILL_SETS for a in ("--set", s)]
        return [*self.clbox, "render", str(self.args.scene), "--size", size, "--aa", "1", *sets,
                "-o", str(self.out / f"clbox_{size}.png"), "-q"]

    def mb2_cmd(self, engine: str, size: str, fract: Path) -> list[str]:
        over = dict(ENGINES[engine])
        if over["opencl_enabled"] == "1":
            assert self.device is not None
            over.update(OPENCL_CPU, opencl_platform=self.device[0], opencl_device_list=self.device[1])
        return [self.args.mandelbulber2, "-n", "--format", "png", "--res", size,
                "-o", str(self.out / f"mb2_{engine}_{size}_{self.args.threshold}.png"),
                "-O", "#".join(f"{k}={v}" for k, v in over.items()),
                str(fract)]

    def run(self, cmd: list[str], env: dict | None = None, timeout: float = 1800) -> tuple[float, str]:
        """(wall seconds, log) of one process; its CPU seconds (user + system, all its threads: steadier
        than wall time on a shared machine) in self.cpu_s."""
        c0 = _children_cpu()
        t0 = time.perf_counter()
        p = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
        dt = time.perf_counter() - t0
        self.cpu_s = _children_cpu() - c0
        log = p.stdout + p.stderr
        if p.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{log[-3000:]}")
        return dt, log


def engine_lines(log: str) -> list[str]:
    """The lines of a Mandelbulber2 log that say which engine ran and how long it took (its progress
    lines below 100% left out, each line once)."""
    seen, out = set(), []
    for line in log.replace("\r", "\n").splitlines():
        s = re.sub(r"\s*\[[# ]*\]\s*$", "", line).strip()
        if not s or s in seen or re.search(r"Done [0-9.]+%", s) and "workgroup" not in s:
            continue
        if re.search(r"opencl|rendering|error|selected|device|total time|saved", s, re.I):
            seen.add(s)
            out.append(s)
    return out


def measure(runner: Runner, engine: str, size: str, fract: Path, rounds: int) -> dict:
    """Warm-up (untimed) then `rounds` alternating clbox / Mandelbulber2 `engine` runs at `size`."""
    env = _mb2_env()
    # warm-up: clbox, then Mandelbulber2 under POCL_DEBUG (its PoCL lines are the proof of the device)
    _, clog = runner.run(runner.clbox_cmd(size))
    m = CLBOX_REPORT.search(clog)
    clbox_device = m.group(4) if m else "?"
    proof: list[str] = []
    if engine != "cpu":
        denv = dict(env, POCL_DEBUG="general")
        _, wlog = runner.run(runner.mb2_cmd(engine, size, fract), env=denv)
        for line in wlog.replace("\r", "\n").splitlines():
            if "POCL" in line or "***" in line:
                if _POCL_PROOF.search(line) and "SetArg" not in line:
                    proof.append(re.sub(r"\s+", " ", line).strip())
        proof = proof[:12]
    else:
        runner.run(runner.mb2_cmd(engine, size, fract), env=env)
    clbox_wall, clbox_kernel, mb_wall, mb_totals, mb_log = [], [], [], [], ""
    clbox_cpu, mb_cpu = [], []
    for _ in range(rounds):
        dt, log = runner.run(runner.clbox_cmd(size))
        m = CLBOX_REPORT.search(log)
        clbox_wall.append(dt)
        clbox_cpu.append(runner.cpu_s)
        if m:
            clbox_kernel.append(float(m.group(3)))
        dt, mb_log = runner.run(runner.mb2_cmd(engine, size, fract), env=env)
        mb_wall.append(dt)
        mb_cpu.append(runner.cpu_s)
        mb_totals.append(mb2_totals(mb_log))
        kernel = f"{clbox_kernel[-1]:.2f}" if clbox_kernel else "?"
        print(f"  {engine} {size}: clbox {clbox_wall[-1]:.2f} s (kernel {kernel} s), "
              f"mandelbulber2 {mb_wall[-1]:.2f} s  ({_uptime().split('load average:')[-1].strip()})",
              file=sys.stderr, flush=True)
    stages = sorted({k for t in mb_totals for k in t})
    return {
        "engine": engine, "size": size, "rounds": rounds,
        "clbox_wall_s": med(clbox_wall), "clbox_kernel_s": med(clbox_kernel), "mb2_wall_s": med(mb_wall),
        "ratio_mb2_over_clbox": statistics.median(mb_wall) / statistics.median(clbox_wall) if rounds else None,
        "mb2_total_time_s": med([max(t.values()) for t in mb_totals if t]),
        "mb2_stage_total_s": {k: med([t[k] for t in mb_totals if k in t]) for k in stages},
        "clbox_cpu_s": med(clbox_cpu), "mb2_cpu_s": med(mb_cpu),
        "ratio_cpu_mb2_over_clbox": statistics.median(mb_cpu) / statistics.median(clbox_cpu) if rounds else None,
        "clbox_cpu_runs": clbox_cpu, "mb2_cpu_runs": mb_cpu,
        "clbox_runs": clbox_wall, "clbox_kernel_runs": clbox_kernel, "mb2_runs": mb_wall,
        "mb2_total_runs": mb_totals, "clbox_device": clbox_device, "mb2_engine_lines": engine_lines(mb_log),
        "pocl_proof": proof, "clbox_cmd": runner.clbox_cmd(size),
        "mb2_cmd": runner.mb2_cmd(engine, size, fract),
    }


def med(xs: list[float]) -> float | None:
    return statistics.median(xs) if xs else None


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, timeout=10).stdout.strip()
    except OSError:
        return "load average: " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="1280x720", help="image size WxH (default 1280x720)")
    ap.add_argument("--runs", type=int, default=5, help="alternating timed rounds of clbox and Mandelbulber2's "
                    "OpenCL fast engine (medians; default 5; 0 skips them)")
    ap.add_argument("--reference", default="", help="comma-separated other Mandelbulber2 engines to time, each "
                    "paired with clbox: opencl-limited, opencl-full, cpu")
    ap.add_argument("--reference-size", default=None, help="size of the --reference runs (default --size; the CPU "
                    "engine is slow: 640x360)")
    ap.add_argument("--reference-runs", type=int, default=1, help="rounds of each --reference engine (default 1)")
    ap.add_argument("--scene", type=Path, default=SCENE, help="the clbox scene (default Fig. 3c)")
    ap.add_argument("--out", type=Path, default=REPO / "renders" / "peer_mandelbulber2",
                    help="folder for the images and the generated .fract")
    ap.add_argument("--mandelbulber2", default=shutil.which("mandelbulber2"), help="the Mandelbulber2 executable")
    ap.add_argument("--mb2-device", default=None, help="Mandelbulber2 OpenCL device hash (default: the first "
                    "device `mandelbulber2 --help-opencl` lists, platform 0)")
    ap.add_argument("--threshold", choices=("surface", "number"), default="surface",
                    help="surface (default): Mandelbulber2 stops its rays on the same surface as clbox (its "
                    "detail_level from clbox's render.detail and fudge); number: its distThresh = render.detail x "
                    "distance, the same number, which in its DE test is a 2.8x finer surface")
    ap.add_argument("--json", type=Path, default=None, help="also write the results to this JSON file")
    args = ap.parse_args(argv)

    if not args.mandelbulber2 or not Path(args.mandelbulber2).exists():
        print("skipped: mandelbulber2 is not installed (Debian: apt-get install mandelbulber2 pocl-opencl-icd)")
        return 0
    reference = [e.strip() for e in args.reference.split(",") if e.strip()]
    for e in reference:
        if e not in ENGINES:
            ap.error(f"--reference {e}: one of {', '.join(ENGINES)}")
    ref_size = args.reference_size or args.size

    from clbox.scene.loader import load_scene

    args.out.mkdir(parents=True, exist_ok=True)
    device = None
    if any(ENGINES[e]["opencl_enabled"] == "1" for e in ["opencl-fast", *reference]):
        device = find_cpu_device(args.mandelbulber2)
        if args.mb2_device:
            device = (device[0], args.mb2_device, device[2] + f" (hash given: {args.mb2_device})")
    runner = Runner(args, args.out, device)

    fracts, matched, off = {}, None, None
    for size in dict.fromkeys([args.size] + ([ref_size] if reference else [])):
        w, h = (int(v) for v in size.lower().split("x"))
        scene = load_scene(args.scene, [*STILL_SETS, f"render.width={w}", f"render.height={h}", "render.aa=1"])
        text, matched, off = fract_for(scene, args.threshold)
        fracts[size] = args.out / f"{scene.name}_{size}_{args.threshold}.fract"
        fracts[size].write_text(text)

    load0, up0 = os.getloadavg(), _uptime()
    results = []
    if args.runs > 0:
        results.append(measure(runner, "opencl-fast", args.size, fracts[args.size], args.runs))
    for e in reference:
        results.append(measure(runner, e, ref_size, fracts[ref_size], args.reference_runs))
    load1, up1 = os.getloadavg(), _uptime()

    info = {"cpus": os.cpu_count(), "threshold": args.threshold, "uptime_before": up0, "uptime_after": up1,
            "load_before": load0, "load_after": load1, "mb2_device": device and device[2],
            "mb2_device_hash": device and device[1], "fract": {k: str(v) for k, v in fracts.items()},
            "mb2_version": subprocess.run([args.mandelbulber2, "--version"], env=_mb2_env(), capture_output=True,
                                          text=True, timeout=60).stdout.strip().splitlines()[-1:]}
    print(f"clbox vs Mandelbulber2, whole process (start to PNG written), {info['cpus']} CPUs, "
          f"threshold mode {args.threshold!r}")
    print(f"load: before: {up0}\n      after:  {up1}")
    print(f"Mandelbulber2 OpenCL device: {info['mb2_device']} (hash {info['mb2_device_hash']})")
    for r in results:
        print(f"\n{r['engine']} at {r['size']}, medians of {r['rounds']} alternating rounds; "
              f"clbox on {r['clbox_device']}")
        kern = r["clbox_kernel_s"]
        print(f"  clbox         whole {r['clbox_wall_s']:7.3f} s  cpu {r['clbox_cpu_s']:7.3f} s  "
              f"kernel ('WxH in S s') {kern if kern is None else f'{kern:.3f}'} s   "
              f"runs {' '.join(f'{t:.2f}' for t in r['clbox_runs'])}")
        total = r["mb2_total_time_s"]
        print(f"  mandelbulber2 whole {r['mb2_wall_s']:7.3f} s  cpu {r['mb2_cpu_s']:7.3f} s  "
              f"its 'total time' {total if total is None else f'{total:.2f}'} s   "
              f"runs {' '.join(f'{t:.2f}' for t in r['mb2_runs'])}")
        print(f"  ratio Mandelbulber2 / clbox: whole process {r['ratio_mb2_over_clbox']:.2f}, "
              f"cpu time {r['ratio_cpu_mb2_over_clbox']:.2f}")
        print("  Mandelbulber2 log (last timed run):")
        for line in r["mb2_engine_lines"]:
            print(f"    {line}")
        if r["pocl_proof"]:
            print("  PoCL (warm-up run, POCL_DEBUG=general):")
            for line in r["pocl_proof"]:
                print(f"    {line}")
    print("\nnot matched:")
    for o in off or []:
        print(f"  - {o}")
    print(f"\n.fract: {', '.join(info['fract'].values())}; images in {args.out}")
    if args.json:
        args.json.write_text(json.dumps({"info": info, "results": results, "matched": matched, "not_matched": off},
                                        indent=2, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
