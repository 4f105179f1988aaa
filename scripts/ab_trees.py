#!/usr/bin/env python3
"""Two clbox trees side by side: the fold loop alone or whole renders, in alternating fresh processes.

Why: a kernel change is judged against the commit before it, on a shared 2-core machine whose load
moves absolute times by 2x. Each round runs one process per tree (the order alternating between
rounds), each builds its own kernels from its own `kernels/` and times the benchmark's scenes
(`clbox.bench`); the medians over rounds and their ratio (first tree / others) are printed. Whole
renders are timed in process CPU time (the PoCL threads' too), which another program's load barely
moves; the fold loop alone (`clbox.bench.fold_loop_alone`) in wall time, as the benchmark reports it.

    git worktree add /tmp/base HEAD~1
    python scripts/ab_trees.py /tmp/base . --mode fold --rows 3c,3d,5a
    python scripts/ab_trees.py /tmp/base . --mode render --rows 1a,3c,3d,5a,3d-full --rounds 3
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r'''
import json, sys, time
sys.path.insert(0, sys.argv[1])
from clbox.bench import SCENES, bench_scene, fold_loop_alone, measure_fma_peak
from clbox.engine import Renderer
mode, rows = sys.argv[2], sys.argv[3].split(",")
r = Renderer(None, kernel="packet")
out = {"device": r.describe()}
if mode == "fold":
    out["peak"] = max(measure_fma_peak(r.runtime)["gflops"] for _ in range(2))
for key in rows:
    b = next(s for s in SCENES if s.key == key)
    if mode == "fold":
        out[key] = fold_loop_alone(r, b, out["peak"], points=1 << 17, repeats=5)["seconds"]
    else:
        scene = bench_scene(b)
        r.render(scene)
        times = []
        for _ in range(3):
            c = time.process_time()
            r.render(scene)
            times.append(time.process_time() - c)
        out[key] = sorted(times)[1]
print(json.dumps(out))
'''


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trees", nargs="+", help="two or more checkouts of clbox (the first is the baseline)")
    ap.add_argument("--mode", choices=("fold", "render"), default="fold")
    ap.add_argument("--rows", default="3c,3d,5a", help="clbox.bench row keys")
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args(argv)
    trees = [str(Path(t).resolve()) for t in a.trees]
    if len(trees) < 2:
        ap.error("give at least two trees")
    rows = a.rows.split(",")
    res: dict[str, list[dict]] = {t: [] for t in trees}
    for i in range(a.rounds):
        for t in trees if i % 2 == 0 else trees[::-1]:
            run = subprocess.run([sys.executable, "-c", CHILD, t, a.mode, a.rows], capture_output=True, text=True)
            if run.returncode:
                print(run.stderr[-3000:], file=sys.stderr)
                return 1
            res[t].append(json.loads(run.stdout.strip().splitlines()[-1]))
    unit = "s wall" if a.mode == "fold" else "s CPU"
    med = {t: {k: statistics.median(x[k] for x in res[t]) for k in rows} for t in trees}
    print(f"device: {res[trees[0]][0]['device']}; medians of {a.rounds} rounds ({unit})")
    for t in trees:
        extra = f" (FMA peak {statistics.median(x['peak'] for x in res[t]):.0f} GFLOP/s)" if a.mode == "fold" else ""
        print(f"{t}: " + ", ".join(f"{k} {med[t][k]:.4f}" for k in rows) + extra)
    for t in trees[1:]:
        print(f"speed-up of {t} over {trees[0]}: " + ", ".join(f"{k} {med[trees[0]][k] / med[t][k]:.3f}x"
                                                            for k in rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
