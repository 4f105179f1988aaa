"""Rendering an animation to a frame sequence that survives interruption.

plan() turns an animation into frame tasks (scene, output path, hash of everything that determines
the frame); run() renders what is missing or stale, writing frame N while frame N+1 renders, and
records each finished frame in the manifest. Ctrl-C or a kill leaves only complete files.
"""
from __future__ import annotations

import hashlib
import json
import re
import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..errors import ClboxError, FramesFailed, RenderError
from .animation import Animation
from .manifest import Manifest

_PRINTF = re.compile(r"%0?(\d*)d")


def frame_path(pattern: str, index: int) -> Path:
    """frame.%04d.png / frame.####.png -> the file of one frame."""
    if _PRINTF.search(pattern):
        return Path(_PRINTF.sub(lambda m: f"{index:0{int(m.group(1) or 1)}d}", pattern, count=1))
    if "#" in pattern:
        run = max(re.findall(r"#+", pattern), key=len)
        return Path(pattern.replace(run, f"{index:0{len(run)}d}", 1))
    raise ClboxError(f"output pattern {pattern!r} needs a frame number: write %04d or #### (frame.%04d.png)")


def default_output(anim: Animation) -> str:
    return str(Path("renders") / anim.name / "frame.%04d.png")


@dataclass
class FrameTask:
    index: int
    scene: object
    path: Path
    hash: str

    @property
    def passes(self) -> tuple[str, ...] | None:
        return None if self.path.suffix.lower() == ".exr" else ("RGBA",)


@dataclass
class Job:
    animation: Animation
    pattern: str
    folder: Path
    tasks: list[FrameTask]
    overrides: dict = field(default_factory=dict)


def frame_hash(scene, path: Path) -> str:
    """sha256 of everything that determines a frame's bytes: the resolved scene (values, size,
    precision), the clbox version, the kernel sources and the output format."""
    from ..runtime.device import _include_digest

    ident = {"scene": scene.to_dict(), "clbox": __version__, "kernels": _include_digest(),
             "format": path.suffix.lower()}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


def plan(anim: Animation, output: str | None = None, frames: list[int] | None = None,
         extra: dict | None = None) -> Job:
    """The frame tasks of a job; extra overrides (size, aa) apply to every frame."""
    pattern = output or anim.output or default_output(anim)
    if anim.path is not None and not Path(pattern).is_absolute() and output is None and anim.output:
        pattern = str(anim.path.parent / pattern)
    frame_path(pattern, 0)  # validates the pattern
    indices = list(range(anim.frames)) if frames is None else frames
    tasks = []
    for i in indices:
        scene = anim.scene_at(i, extra)
        path = frame_path(pattern, i)
        tasks.append(FrameTask(i, scene, path, frame_hash(scene, path)))
    folder = frame_path(pattern, 0).parent
    return Job(anim, pattern, folder, tasks, dict(extra or {}))


@dataclass
class Summary:
    rendered: int = 0
    skipped: int = 0
    failed: dict[int, str] = field(default_factory=dict)
    seconds: float = 0.0
    render_seconds: list[float] = field(default_factory=list)

    @property
    def per_frame(self) -> float:
        return sum(self.render_seconds) / len(self.render_seconds) if self.render_seconds else 0.0

    def line(self) -> str:
        s = f"{self.rendered} rendered, {self.skipped} skipped (up to date), {len(self.failed)} failed"
        if self.render_seconds:
            s += f"; {self.per_frame:.2f} s per frame, {self.seconds:.1f} s in all"
        return s


def _metadata(task: FrameTask, job: Job, kernel_hash: str) -> dict:
    return {"scene": task.scene.to_dict(), "clbox_version": __version__, "kernel_hash": kernel_hash,
            "frame": task.index, "animation": job.animation.name, "frame_hash": task.hash,
            "fps": job.animation.fps}


def _clean_stale_temporaries(folder: Path) -> None:
    """Temporary files of an earlier run that was killed mid-write are never valid frames."""
    for p in folder.glob(".*.tmp-*"):
        try:
            p.unlink()
        except OSError:
            pass


def pending(job: Job, manifest: Manifest) -> tuple[list[FrameTask], list[FrameTask]]:
    """(to render, up to date) by the manifest and the files' checksums."""
    todo, done = [], []
    for t in job.tasks:
        (done if manifest.is_current(t.index, t.hash, t.path) else todo).append(t)
    return todo, done


def run(job: Job, *, device: str | None = None, progress: bool = True, renderer=None,
        order: str = "linear") -> Summary:
    """Render the job's missing or stale frames in this process (the serial executor)."""
    from ..engine import Renderer
    from ..output import file_checksum, write_image

    t_start = time.perf_counter()
    try:
        job.folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise RenderError(f"cannot create the output folder {job.folder}: {err.strerror}") from None
    _clean_stale_temporaries(job.folder)
    manifest = Manifest.load(job.folder)
    manifest.info = {"animation": job.animation.name, "pattern": Path(job.pattern).name, "fps": job.animation.fps,
                     "frames": job.animation.frames, "clbox_version": __version__}
    todo, done = pending(job, manifest)
    todo = order_tasks(todo, order)
    summary = Summary(skipped=len(done))
    renderer = renderer or Renderer(device)
    bar = _Progress(len(job.tasks), len(done), enabled=progress)
    writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="clbox-writer")
    in_flight: list[tuple[FrameTask, Future, float, str]] = []

    def settle(block: bool) -> None:
        while in_flight and (block or in_flight[0][1].done()):
            task, fut, seconds, khash = in_flight.pop(0)
            try:
                fut.result()
            except ClboxError as err:
                summary.failed[task.index] = str(err)
                raise
            manifest.record(task.index, {"file": task.path.name, "hash": task.hash,
                                         "sha256": file_checksum(task.path), "seconds": round(seconds, 4),
                                         "kernel_hash": khash})
            manifest.save()
            summary.rendered += 1
            summary.render_seconds.append(seconds)
            bar.advance(task.index, seconds)

    try:
        for task in todo:
            bar.current(task.index)
            t0 = time.perf_counter()
            try:
                frame = renderer.render(task.scene, passes=task.passes)
            except ClboxError as err:
                summary.failed[task.index] = str(err)
                bar.fail(task.index)
                continue
            seconds = time.perf_counter() - t0
            settle(block=True)  # at most one write in flight: frame N writes while N+1 renders
            fut = writer.submit(write_image, task.path, frame.passes, _metadata(task, job, frame.kernel_hash))
            in_flight.append((task, fut, seconds, frame.kernel_hash))
        settle(block=True)
    finally:
        # On Ctrl-C the frame being written completes (or its temporary file is removed); the
        # manifest records what finished. Nothing partial is ever left under a final name.
        try:
            settle(block=True)
        except BaseException:
            pass
        writer.shutdown(wait=True)
        bar.close()
    summary.seconds = time.perf_counter() - t_start
    return summary


def order_tasks(tasks: list[FrameTask], order: str) -> list[FrameTask]:
    """linear; bisect (ends, middle, quarters...: the whole motion early); every:N (each Nth first)."""
    if order == "linear" or len(tasks) < 3:
        return list(tasks)
    if order == "bisect":
        n = len(tasks)
        seen, out = set(), []
        step = n
        while step >= 1:
            for i in range(0, n, step):
                if i not in seen:
                    seen.add(i)
                    out.append(tasks[i])
            step //= 2
        out += [t for i, t in enumerate(tasks) if i not in seen]
        return out
    if order.startswith("every:"):
        try:
            k = int(order.split(":", 1)[1])
        except ValueError:
            k = 0
        if k < 1:
            raise ClboxError(f"--order {order!r}: every:N needs a whole number N >= 1")
        first = tasks[::k]
        rest = [t for i, t in enumerate(tasks) if i % k]
        return first + rest
    raise ClboxError(f"--order {order!r}: use linear, bisect or every:N")


class _Progress:
    """frames done/total, current frame, elapsed and an ETA from frames actually rendered (stderr)."""

    def __init__(self, total: int, already: int, enabled: bool):
        self.total, self.done, self.enabled = total, already, enabled and total > 0
        self.rendered_seconds: list[float] = []
        self.t0 = time.perf_counter()
        self._p = None
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._p = Progress(TextColumn("[bold]frames"), BarColumn(), MofNCompleteColumn(),
                               TextColumn("{task.fields[status]}"), TimeElapsedColumn(),
                               TextColumn("ETA {task.fields[eta]}"),
                               console=Console(stderr=True), transient=False)
            self._p.start()
            self._task = self._p.add_task("frames", total=total, completed=already, status="", eta="?")

    def _eta(self) -> str:
        if not self.rendered_seconds:
            return "?"
        elapsed = time.perf_counter() - self.t0
        per = elapsed / len(self.rendered_seconds)
        return f"{per * (self.total - self.done):.0f}s"

    def current(self, index: int) -> None:
        if self._p:
            self._p.update(self._task, status=f"frame {index}")

    def advance(self, index: int, seconds: float) -> None:
        self.done += 1
        self.rendered_seconds.append(seconds)
        if self._p:
            self._p.update(self._task, completed=self.done, eta=self._eta())

    def fail(self, index: int) -> None:
        if self._p:
            self._p.update(self._task, status=f"frame {index} FAILED")

    def close(self) -> None:
        if self._p:
            self._p.stop()
