#!/usr/bin/env python3
"""Start-up and write-path benchmark: whole-process times of short clbox commands and of a still.

    python scripts/startup.py                       # medians of 7, the commands alternating
    python scripts/startup.py --repeats 9 --phases  # + where one still's overhead goes
    python scripts/startup.py --repo /tmp/old --repo .   # two checkouts side by side, alternating

Each round runs every command once, in turn, in a fresh process (so a noisy moment of a shared machine
spreads over all of them), after one untimed warm-up round (the PoCL kernel cache, the DSL parser
cache, the page cache). With --repo, every command runs from each checkout in turn (`python -m clbox`
with the checkout first on PYTHONPATH), so a before/after comparison shares the machine's state.

The still is Fig. 3c at 1280x720 with diffuse shading and Mandelbulber2's surface threshold (the
benchmark's "simple" row), written as PNG. Its renderer time is the one `clbox render` reports on
stderr ("WxH in S s on DEVICE": the kernel launches with their parameter upload and read-back), and
overhead = whole process - S, per run: interpreter start, imports, scene loading, the DSL parser, the
device choice, the PNG conversion and encode, the atomic write and exit. "cpu s" is the process's
user + system time (every thread, the kernel's included): steadier than wall time on a busy machine.
"""
from __future__ import annotations

import argparse
import json
import os
import pstats
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "animations" / "paper" / "fig3c.toml"
STILL_SETS = ("shading.ao=0", "shading.specular=0", "shading.shadows=0", "shading.fog=0", "render.detail=2.22e-3")
_REPORT = re.compile(r"^(\d+)x(\d+) in ([0-9.]+) s on (.+)$", re.M)

# Functions whose cumulative time --phases reports: label -> (file suffix, function name); None: imports.
_PHASES: dict[str, tuple[str, str] | None] = {
    "imports (-X importtime, own run)": None,
    "scene load (parse + check)": ("scene/loader.py", "load_scene"),
    "  of which DSL parser set-up": ("dsl/parser.py", "_lark"),
    "device choice": ("runtime/device.py", "choose_device"),
    "engine render (kernel + host)": ("engine/render.py", "render"),
    "write_image": ("output/images.py", "write_image"),
    "  OIIO encode (+ overlapped convert)": ("output/images.py", "_encode"),
}


class Variant:
    """How to start clbox: the console script beside this interpreter (what a user runs), or
    `python -m clbox` from a given checkout."""

    def __init__(self, repo: Path | None):
        self.repo = repo
        self.label = repo.name if repo is not None else "installed"
        script = Path(sys.executable).with_name("clbox")
        self.launcher = [str(script)] if repo is None and script.is_file() else [sys.executable, "-m", "clbox"]
        self.env = dict(os.environ)
        if repo is not None:
            self.env["PYTHONPATH"] = os.pathsep.join([str(repo), *filter(None, [os.environ.get("PYTHONPATH")])])

    def python(self, *flags: str) -> list[str]:
        return [sys.executable, *flags, "-m", "clbox"]


def commands(tmp: Path, size: str) -> dict[str, list[str]]:
    """name -> clbox arguments."""
    sets = [a for s in STILL_SETS for a in ("--set", s)]
    return {
        "clbox --help": ["--help"],
        "clbox shape check 'cube(2)'": ["shape", "check", "cube(2)"],
        "clbox devices": ["devices"],
        f"clbox render fig3c {size} png": ["render", str(SCENE), "-o", str(tmp / "still.png"), "--size", size,
                                           *sets, "-q"],
    }


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run_once(cmd: list[str], cwd: Path, env: dict) -> tuple[float, float | None, float, str]:
    """(whole-process seconds, the renderer's own seconds if it reported them, the process's CPU
    seconds (user + system, all its threads: steadier than wall time on a busy machine), stderr)."""
    c0, t0 = _children_cpu(), time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    dt, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}):\n{p.stderr}")
    m = _REPORT.search(p.stderr)
    return dt, (float(m.group(3)) if m else None), cpu, p.stderr


def import_seconds(variant: Variant, args: list[str], cwd: Path) -> float:
    """Seconds spent importing in one run: the sum of `-X importtime`'s top-level entries (an import
    done inside a function at run time is top-level too). importtime's own bookkeeping inflates it."""
    p = subprocess.run([*variant.python("-X", "importtime"), *args], cwd=cwd, env=variant.env,
                       capture_output=True, text=True, check=True, timeout=900)
    total = 0
    for line in p.stderr.splitlines():
        if line.startswith("import time:") and line.count("|") == 2:
            _, cumulative, name = line.split("|")
            if cumulative.strip().isdigit() and not name[1:].startswith(" "):
                total += int(cumulative)
    return total / 1e6


def phases(variant: Variant, args: list[str], cwd: Path) -> dict[str, float | None]:
    """One cProfile'd run: cumulative seconds of the functions in _PHASES (cProfile slows Python code,
    not the kernel or the encoder), and one -X importtime run for the imports."""
    with tempfile.TemporaryDirectory(prefix="clbox-startup-prof-") as d:
        out = Path(d) / "prof"
        cmd = [sys.executable, "-m", "cProfile", "-o", str(out), "-m", "clbox", *args]
        subprocess.run(cmd, cwd=cwd, env=variant.env, capture_output=True, check=True, timeout=900)
        stats = pstats.Stats(str(out)).stats  # type: ignore[attr-defined]
    result: dict[str, float | None] = {}
    for label, where in _PHASES.items():
        if where is None:
            result[label] = import_seconds(variant, args, cwd)
            continue
        suffix, name = where
        hits = [ct for (f, _, fn), (_, _, _, ct, _) in stats.items() if fn == name and f.endswith(suffix)]
        result[label] = max(hits) if hits else None
    return result


def measure(variants: list[Variant], cmds: dict[str, list[str]], repeats: int, cwd: Path) -> tuple[list[dict], str]:
    runs: dict[tuple[str, str], list[tuple[float, float | None, float]]] = {}
    device = ""
    for r in range(repeats + 1):  # round 0 warms up and is not counted
        for name, args in cmds.items():
            for v in variants:
                dt, k, cpu, err = run_once([*v.launcher, *args], cwd, v.env)
                if r == 0:
                    m = _REPORT.search(err)
                    device = m.group(4) if m else device
                    continue
                runs.setdefault((v.label, name), []).append((dt, k, cpu))
    rows = []
    for name in cmds:
        for v in variants:
            got = runs[(v.label, name)]
            whole = [dt for dt, _, _ in got]
            kern = [k for _, k, _ in got if k is not None]
            over = [dt - k for dt, k, _ in got if k is not None] or whole
            cpu = [c for _, _, c in got]
            rows.append({"variant": v.label, "command": name, "whole_s": statistics.median(whole),
                         "renderer_s": statistics.median(kern) if kern else None,
                         "overhead_s": statistics.median(over), "min_overhead_s": min(over),
                         "cpu_s": statistics.median(cpu), "runs": whole, "renderer_runs": kern, "cpu_runs": cpu})
    return rows, device


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=7, help="timed rounds (median; at least 5 recommended)")
    ap.add_argument("--size", default="1280x720", help="size of the still")
    ap.add_argument("--only", default=None, help="comma-separated pieces of command names to run")
    ap.add_argument("--repo", action="append", type=Path, default=None,
                    help="run clbox from this checkout (repeat to compare checkouts side by side)")
    ap.add_argument("--phases", action="store_true", help="also cProfile one still and print its phases")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    args = ap.parse_args(argv)

    variants = [Variant(r.resolve()) for r in args.repo] if args.repo else [Variant(None)]
    tmp = Path(tempfile.mkdtemp(prefix="clbox-startup-"))
    try:
        cmds = commands(tmp, args.size)
        if args.only:
            keep = [k.strip() for k in args.only.split(",")]
            cmds = {n: c for n, c in cmds.items() if any(k in n for k in keep)}
        rows, device = measure(variants, cmds, args.repeats, tmp)
        prof = {}
        if args.phases:
            still = [c for n, c in cmds.items() if n.startswith("clbox render")]
            for v in variants if still else []:
                prof[v.label] = phases(v, still[0], tmp)
        info = {"python": sys.version.split()[0], "cpus": os.cpu_count(), "device": device,
                "repeats": args.repeats, "load": os.getloadavg()[0], "bytecode": not sys.flags.dont_write_bytecode}
        if args.json:
            print(json.dumps({"info": info, "rows": rows, "phases": prof}, indent=2))
            return 0
        print(f"clbox start-up: medians of {args.repeats} alternating rounds, {info['cpus']} CPUs, "
              f"load {info['load']:.2f}; still on {device or '?'}")
        if not info["bytecode"]:  # every run then compiles clbox's ~60 modules from source: part of "overhead"
            print("note: PYTHONDONTWRITEBYTECODE is set, so no run reuses compiled bytecode (an installed clbox "
                  "would); PYTHONPYCACHEPREFIX=DIR without it measures that")
        many = len(variants) > 1
        head = f"{'variant':24} " if many else ""
        print(f"{head}{'command':34} {'whole s':>8} {'render s':>9} {'overhead s':>11} {'(min)':>6} "
              f"{'cpu s':>6}   runs")
        for row in rows:
            ks = f"{row['renderer_s']:.3f}" if row["renderer_s"] is not None else "-"
            runs = " ".join(f"{t:.2f}" for t in row["runs"])
            lead = f"{row['variant'][:24]:24} " if many else ""
            print(f"{lead}{row['command']:34} {row['whole_s']:8.3f} {ks:>9} {row['overhead_s']:11.3f} "
                  f"{row['min_overhead_s']:6.3f} {row['cpu_s']:6.3f}   {runs}")
        for label, ph in prof.items():
            print(f"phases of one cProfile'd still ({label}; cumulative s):")
            for name, v in ph.items():
                print(f"  {name:38} {'-' if v is None else f'{v:.3f}'}")
        return 0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(main())
