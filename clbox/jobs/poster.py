"""Posters on the farm: a still too large for memory rendered as tile tasks into one file, resumably.

Each finished tile is kept on disk beside the output (``.NAME.tiles/``, one ``.npy`` file a pass and tile,
written whole and renamed into place) with a key of everything that determines its pixels (the scene, the
passes, the grid, clbox's version and kernels): a poster killed part way and run again renders only the
tiles it has not kept. When every tile is there the file is written band by band (a row of tiles at a
time, ``output.images.StreamedImage``): memory is one band's passes, never the frame's. Tiles are
regions of the whole image, so the file is the untiled still's, byte for byte (tested).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from ..errors import RenderError

KEY_FILE = "job.json"


def store_folder(output: Path) -> Path:
    return output.parent / f".{output.name}.tiles"


def job_key(scene, passes, grid, times) -> str:
    """What determines every tile's pixels: a kept tile of another key is never used."""
    from ..runtime.device import kernel_digest
    from ..scene.model import scene_hash
    from ..version import __version__

    ident = {"scene": scene_hash(scene), "passes": list(passes or ()), "grid": [list(g) for g in grid],
             "times": [scene_hash(t) for t in times] if times else None, "clbox": __version__,
             "kernels": kernel_digest()}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


class TileStore:
    """The finished tiles of one poster, on disk: ``done()`` after a kill is what a rerun skips."""

    def __init__(self, output: Path, key: str):
        self.folder = store_folder(output)
        self.key = key
        key_file = self.folder / KEY_FILE
        try:
            kept = json.loads(key_file.read_text())["key"] if key_file.is_file() else None
        except (OSError, ValueError, KeyError, TypeError):
            kept = None
        if kept != key:  # another poster's (or a damaged) store: start again
            shutil.rmtree(self.folder, ignore_errors=True)
        self.folder.mkdir(parents=True, exist_ok=True)
        if kept != key:
            key_file.write_text(json.dumps({"key": key}))

    def _file(self, tid: int, name: str) -> Path:
        return self.folder / f"tile{tid:06d}.{name}.npy"

    def _done_file(self, tid: int) -> Path:
        return self.folder / f"tile{tid:06d}.done"

    def done(self) -> set[int]:
        return {int(p.name[4:10]) for p in self.folder.glob("tile*.done")}

    def save(self, tid: int, passes: dict[str, np.ndarray]) -> None:
        for name, arr in passes.items():
            tmp = self._file(tid, name).with_suffix(".tmp")
            with open(tmp, "wb") as fh:
                np.save(fh, np.ascontiguousarray(arr))
            os.replace(tmp, self._file(tid, name))
        self._done_file(tid).write_text(json.dumps(sorted(passes)))  # last: the tile counts once whole

    def load(self, tid: int) -> dict[str, np.ndarray]:
        names = json.loads(self._done_file(tid).read_text())
        return {name: np.load(self._file(tid, name)) for name in names}

    def set_kernel(self, kernel_hash: str) -> None:
        (self.folder / "kernel").write_text(kernel_hash)

    def kernel(self) -> str | None:
        try:
            return (self.folder / "kernel").read_text().strip() or None
        except OSError:
            return None

    def clear(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


def dispatch_tiles(scene, passes, grid, ids, on_done, *, executor, settings, renderer, chunk, retries,
                   max_worker_failures, times):
    """Render the tiles ``ids`` of ``grid`` as tasks on the executor (default: this process, serially),
    calling ``on_done(tid, result)`` as each arrives; returns the dispatcher's report and where it ran.
    The one tile loop of tiled stills and posters."""
    from ..config import Settings
    from ..farm.driver import DEFAULT_MAX_WORKER_FAILURES, DEFAULT_RETRIES, Dispatcher, Policy
    from ..farm.executors import SerialExecutor
    from ..farm.tasks import run_tiles

    policy = Policy(retries=DEFAULT_RETRIES if retries is None else retries,
                    max_worker_failures=DEFAULT_MAX_WORKER_FAILURES if max_worker_failures is None
                    else max_worker_failures, chunk=chunk)
    own = executor is None
    settings = settings or getattr(executor, "settings", None) or Settings()
    executor = executor or SerialExecutor(settings, renderer=renderer)
    try:
        executor.start()
        pocl_per_host = executor.pocl_per_host()
        where = executor.describe()

        def payload(tids, attempts):
            return {"scene": scene, "passes": passes, "settings": settings, "times": times,
                    "pocl_per_host": pocl_per_host,
                    "tiles": [{"id": i, "region": grid[i], "attempt": attempts[i]} for i in tids]}

        report = Dispatcher(executor, run_tiles, list(ids), payload, policy=policy,
                            on_done=lambda tid, result, outcome: on_done(tid, result), label="tile").run()
    finally:
        if own:
            executor.close()
    return report, where


def failed_tiles(report, grid) -> list[str]:
    """One line per failed tile: where it is, its attempts, its last message."""
    lines = []
    for tid, message in sorted(report.failed.items()):
        x0, y0, w, h = grid[tid]
        n = report.attempts.get(tid, 1)
        lines.append(f"tile {tid} ({w}x{h} at {x0},{y0}) failed{f' after {n} attempts' if n > 1 else ''}: {message}")
    return lines


def render_poster(scene, output: Path, passes, grid: list[tuple[int, int, int, int]], *, executor, settings,
                  bits, renderer, chunk, retries, max_worker_failures, times, metadata, header, bar) -> dict:
    """Render the grid's missing tiles on the executor (kept on disk as they finish), then write the file
    band by band from the kept tiles; returns the still's summary."""
    from ..engine.finish import wanted as finish_wanted
    from ..engine.finish_stream import StripFinisher
    from ..farm.tiles import stitch
    from ..output.images import StreamedImage

    W, H = int(scene.render.width), int(scene.render.height)
    store = TileStore(output, job_key(scene, passes, grid, times))
    kept = store.done()
    missing = [i for i in range(len(grid)) if i not in kept]
    t0 = time.perf_counter()
    kernel_hash = None
    finished = len(kept)

    def on_done(tid, result):
        nonlocal kernel_hash, finished
        if kernel_hash is None:
            kernel_hash = result["kernel_hash"]
            store.set_kernel(kernel_hash)
        store.save(tid, result["passes"])  # on disk at once: the driver holds no finished tile
        result["passes"] = None
        finished += 1
        bar(finished, len(grid))

    report, where = None, ""
    if missing:
        report, where = dispatch_tiles(scene, passes, grid, missing, on_done, executor=executor, settings=settings,
                                       renderer=renderer, chunk=chunk, retries=retries,
                                       max_worker_failures=max_worker_failures, times=times)
    if report is not None and report.failed:
        raise RenderError(f"{len(report.failed)} of {len(grid)} tiles failed; the {len(grid) - len(report.failed)} "
                          f"finished are kept in {store.folder} and the same command renders only the rest\n  "
                          + "\n  ".join(failed_tiles(report, grid)))
    seconds = time.perf_counter() - t0
    kernel_hash = kernel_hash or store.kernel()  # every tile kept from an earlier run: the kernel it noted
    if kernel_hash is None:
        raise RenderError(f"{store.folder}: the kept tiles do not say which kernel rendered them: delete the "
                          f"folder and render again")
    bands: dict[int, list[int]] = {}
    for i, (_, y0, _, _) in enumerate(grid):
        bands.setdefault(y0, []).append(i)
    # tiles come unfinished (with what denoise and bloom read): finished band by band, with their aprons;
    # a single tile is the whole frame, finished
    finisher = StripFinisher(scene, passes) if finish_wanted(scene) and len(grid) > 1 else None
    with StreamedImage(output, W, H, metadata(kernel_hash), bits=bits, header=header) as image:
        for y0, ids in sorted(bands.items()):
            band = stitch(W, grid[ids[0]][3], [((grid[i][0], 0, grid[i][2], grid[i][3]), store.load(i)) for i in ids])
            if finisher is None:
                image.write(y0, band)
            else:
                for y, rows in finisher.feed(y0, band):
                    image.write(y, rows)
        if finisher is not None:
            finisher.close()
    store.clear()
    return {"path": output, "seconds": seconds, "width": W, "height": H, "kernel_hash": kernel_hash,
            "device": f"{where}, {len(grid)} tiles", "tiles": len(grid), "rendered": len(missing),
            "kept": len(kept), "attempts": {i: n for i, n in report.attempts.items() if n > 1} if report else {}}
