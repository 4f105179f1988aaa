#!/usr/bin/env python
"""Frames per second of one fixed small animation: serial vs local executors, in one run.

    python scripts/bench_farm.py                # cube_rotation, 24 frames at 128x72, local 1 and 2 workers
    python scripts/bench_farm.py --frames 48 --size 192x108 --workers 1,2,4

For each executor: the cluster start-up time (none for serial), the job's wall time and frames per
second (start-up excluded; the first frame of each worker includes its program build), and the
speed-up over serial. Then the farm path's overhead per frame, measured two ways:

* same cores: ``local`` with 1 worker gets all the machine's PoCL threads, exactly like serial, so
  (local-1 time - serial time) / frames is what the farm path adds to each frame of this animation
  (Dask scheduling, pickling the task, fetching the result, the client's file check, and no
  render/write overlap inside a worker);
* empty frames: the same job at 8x8 pixels, where rendering costs almost nothing, per frame.

Every executor's frames are checked to be byte-identical to serial's.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clbox.anim.animation import load_animation  # noqa: E402
from clbox.anim.frames import plan  # noqa: E402
from clbox.farm import LocalExecutor, SerialExecutor  # noqa: E402
from clbox.farm.tasks import machine_cores  # noqa: E402
from clbox.jobs.sequence import run  # noqa: E402


def _job(anim, out: Path, frames: int, size: tuple[int, int]):
    return plan(anim, str(out / "f.%04d.png"), list(range(frames)),
                {"render.width": size[0], "render.height": size[1]})


def _bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("f.*.png"))}


def _measure(anim, executor, out: Path, frames: int, size, chunk: int = 1) -> dict:
    t0 = time.perf_counter()
    executor.start()
    startup = time.perf_counter() - t0
    try:
        t1 = time.perf_counter()
        s = run(_job(anim, out, frames, size), progress=False, executor=executor, chunk=chunk)
        wall = time.perf_counter() - t1
    finally:
        executor.close()
    if s.failed or s.rendered != frames:
        raise SystemExit(f"{executor.name}: {s.line()} {s.failed}")
    return {"startup": startup, "wall": wall, "fps": frames / wall, "render": sum(s.render_seconds) / frames}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--animation", default=str(ROOT / "animations" / "cube_rotation.toml"))
    ap.add_argument("--frames", type=int, default=24)
    ap.add_argument("--size", default="128x72")
    ap.add_argument("--workers", default="1,2", help="comma-separated local worker counts")
    ap.add_argument("--chunk", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=2, help="runs of each executor (the best is shown)")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    counts = [int(c) for c in args.workers.split(",")]
    anim = load_animation(args.animation)
    tmp = Path(tempfile.mkdtemp(prefix="clbox-bench-farm-"))
    cores = machine_cores()
    try:
        serial = SerialExecutor()
        serial.start()
        print(f"clbox farm benchmark: {anim.name}, {args.frames} frames at {w}x{h}, chunk {args.chunk}; "
              f"{cores} cores; {serial.renderer.describe()}")
        serial.close()
        # warm the on-disk PoCL kernel cache so no executor pays a cold compile the others do not
        run(_job(anim, tmp / "warm", 1, (w, h)), progress=False)

        configs = [("serial", lambda: SerialExecutor())]
        for n in counts:
            threads = LocalExecutor(n).pocl_threads
            configs.append((f"local x{n} ({threads} PoCL thr each)", lambda n=n: LocalExecutor(n)))
        best: dict[str, dict] = {}
        reference = None
        for rep in range(args.repeat):  # interleaved, best of each: this machine may be shared
            for name, make in configs:
                out = tmp / f"{name.split()[0]}{name.split()[1] if ' x' in name else ''}-{rep}"
                r = _measure(anim, make(), out, args.frames, (w, h), 1 if name == "serial" else args.chunk)
                frames = _bytes(out)
                reference = reference or frames
                if frames != reference:
                    raise SystemExit(f"{name}: frames differ from serial")
                shutil.rmtree(out, ignore_errors=True)
                if name not in best or r["wall"] < best[name]["wall"]:
                    best[name] = r
        rows = [(name, best[name]) for name, _ in configs]

        base = rows[0][1]["fps"]
        print(f"\n{'executor':<32}{'start-up s':>11}{'job s':>8}{'frames/s':>10}{'speed-up':>10}{'kernel s/fr':>12}")
        for name, r in rows:
            print(f"{name:<32}{r['startup']:>11.2f}{r['wall']:>8.2f}{r['fps']:>10.2f}{r['fps'] / base:>9.2f}x"
                  f"{r['render']:>12.3f}")
        print(f"(best of {args.repeat} interleaved runs; job s excludes start-up; every run's frames are "
              f"byte-identical to serial's)")

        # overhead of the farm path per frame
        if 1 in counts:
            local1 = dict(rows)[[n for n, _ in rows if n.startswith("local x1 ")][0]]
            same = (local1["wall"] - rows[0][1]["wall"]) / args.frames
            print(f"\nfarm overhead per frame, same cores (local x1 - serial): {same * 1000:+.1f} ms")
        tiny = (8, 8)
        s = min((_measure(anim, SerialExecutor(), tmp / f"tiny-serial{i}", args.frames, tiny)
                 for i in range(args.repeat)), key=lambda r: r["wall"])
        l1 = min((_measure(anim, LocalExecutor(1), tmp / f"tiny-local1{i}", args.frames, tiny, args.chunk)
                  for i in range(args.repeat)), key=lambda r: r["wall"])
        print(f"per-frame wall time of {tiny[0]}x{tiny[1]} frames: serial {s['wall'] / args.frames * 1000:.1f} ms, "
              f"local x1 {l1['wall'] / args.frames * 1000:.1f} ms -> farm path adds "
              f"{(l1['wall'] - s['wall']) / args.frames * 1000:+.1f} ms per frame")
        print("(serial saves the manifest after every frame, the farm at most every 0.5 s)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
