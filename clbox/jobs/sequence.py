"""The sequence job: an animation's frames rendered into a folder that survives interruption.

run() renders what clbox.anim.frames.plan() lists and is missing or stale, writing frame N while
frame N+1 renders, and records each finished frame in the manifest. Ctrl-C or a kill leaves only
complete files.
"""
from __future__ import annotations

import contextlib
import hashlib
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..anim.frames import FrameTask, Job
from ..config import Settings
from ..errors import ClboxError, RenderError
from ..version import __version__
from .lock import OutputLock
from .manifest import TEMPORARY as MANIFEST_TEMPORARY
from .manifest import Manifest


@dataclass
class Summary:
    rendered: int = 0
    skipped: int = 0
    failed: dict[int, str] = field(default_factory=dict)
    seconds: float = 0.0
    render_seconds: list[float] = field(default_factory=list)
    attempts: dict[int, int] = field(default_factory=dict)          # frames that needed more than one
    errors: dict[int, list[str]] = field(default_factory=dict)      # every failure's message, per frame
    blocked_workers: dict[str, int] = field(default_factory=dict)   # worker -> tasks it failed
    executor: str = "serial"
    where: str = ""                                                 # the executor, described
    took_over: str | None = None                                    # the crashed job whose lock was taken

    @property
    def per_frame(self) -> float:
        return sum(self.render_seconds) / len(self.render_seconds) if self.render_seconds else 0.0

    def line(self) -> str:
        s = f"{self.rendered} rendered, {self.skipped} skipped (up to date), {len(self.failed)} failed"
        if self.render_seconds:
            s += f"; {self.per_frame:.2f} s per frame, {self.seconds:.1f} s in all"
        return s

    def details(self) -> list[str]:
        """Lines for the end of a job: each failed frame with its reasons, retried frames, workers
        taken out of the job."""
        out = []
        for index, message in sorted(self.failed.items()):
            n = self.attempts.get(index, 1)
            out.append(f"frame {index} failed{f' after {n} attempts' if n > 1 else ''}: {message}")
            earlier = self.errors.get(index, [])[:-1]
            out += [f"    {e}" for e in _distinct(earlier)]
        retried = sorted(i for i, n in self.attempts.items() if n > 1 and i not in self.failed)
        if retried:
            out.append(f"retried and then rendered: frame{'s' if len(retried) > 1 else ''} "
                       f"{', '.join(map(str, retried))}")
            for i in retried:
                out += [f"    frame {i} {e}" for e in _distinct(self.errors.get(i, []))]
        for worker, n in sorted(self.blocked_workers.items()):
            out.append(f"worker {worker} failed {n} tasks and got no more tasks of this job")
        return out


def _distinct(lines: list[str], limit: int = 6) -> list[str]:
    out = lines[:limit]
    if len(lines) > limit:
        out.append(f"... {len(lines) - limit} more")
    return out


def _clean_stale_temporaries(folder: Path) -> None:
    """Temporary files of an earlier run killed mid-write are never valid frames or manifests:
    frame temporaries (.frame.0003.tmp-XXXX.png) and Manifest.save's (.manifest.XXXX.tmp)."""
    prefix, suffix = MANIFEST_TEMPORARY
    for p in [*folder.glob(".*.tmp-*"), *folder.glob(f"{prefix}*{suffix}")]:
        try:
            p.unlink()
        except OSError:
            pass


def pending(job: Job, manifest: Manifest) -> tuple[list[FrameTask], list[FrameTask]]:
    """(to render, up to date) by the manifest and the files' checksums."""
    todo: list[FrameTask] = []
    done: list[FrameTask] = []
    for t in job.tasks:
        (done if manifest.is_current(t.index, t.hash, t.path) else todo).append(t)
    return todo, done


def job_id(job: Job) -> str:
    """A short name of what the job renders (its frames' hashes), recorded in the folder's lock."""
    h = hashlib.sha256()
    for t in sorted(job.tasks, key=lambda t: t.index):
        h.update(f"{t.index}:{t.hash};".encode())
    return h.hexdigest()[:12]


def job_lock(job: Job, command: str | None = None) -> OutputLock:
    """The (not yet taken) lock on the job's output folder."""
    return OutputLock(job.folder, kind="folder", job=job_id(job), command=command or " ".join(sys.argv))


def check_job_fits(job: Job, todo: list[FrameTask], *, video: bool = False, force: bool = False,
                   renderer=None, settings: Settings | None = None) -> None:
    """Before a sequence starts: refuse (NotEnoughMemory / NotEnoughSpace, with the numbers) a frame
    this process cannot hold, or frames (and the video) that the output filesystem cannot hold, so a
    job never fails hours later at frame 900. The uncompressed size bounds a frame's file; only when
    that bound does not fit is a probe frame rendered (at half width and height, scaled by 4) and
    written to a temporary folder to measure it."""
    from .preflight import check_memory, check_space, frame_bytes, free_space, render_memory, video_bytes

    if not todo:
        return
    scene = todo[0].scene
    w, h, dim = int(scene.render.width), int(scene.render.height), int(scene.fractal.dim)
    suffix = todo[0].path.suffix.lower()
    mem = render_memory(w, h, dim, todo[0].passes, suffix, None, in_flight=2, adaptive=scene.render.noise > 0)
    check_memory(mem, what=str(job.folder / Path(job.pattern).name))
    movie = video_bytes(len(job.tasks), w, h) if video else 0
    shown = f"{w}x{h} {suffix.lstrip('.').upper()}"
    bound = check_space(job.folder, len(todo), mem.file, movie, force=True, describe=shown)
    if bound.fits or force:
        return
    from ..engine import Renderer

    probe = scene.replace(**{"render.width": max(1, w // 2), "render.height": max(1, h // 2)})
    frame = (renderer or Renderer(settings=settings)).render(probe, passes=todo[0].passes)
    per_frame = frame_bytes(frame.passes, suffix) * (w * h) // max(1, (w // 2) * (h // 2))
    check_space(job.folder, len(todo), per_frame, movie, describe=f"{shown} ({_mib(per_frame)} each, measured on a "
                f"probe frame)", free_bytes=free_space(job.folder))


def _mib(n: int) -> str:
    from .preflight import human

    return human(n)


def run(job: Job, *, settings: Settings | None = None, progress: bool = True, renderer=None,
        order: str = "linear", executor=None, chunk: int = 1, retries: int | None = None,
        max_worker_failures: int | None = None, lock: OutputLock | bool = True, wait: bool = False,
        on_wait=None, video: bool = False, force: bool = False) -> Summary:
    """Render the job's missing or stale frames on an executor (default: this process, serially).

    The output folder's lock is taken first (``lock=True``; a second job on the folder gets
    OutputLocked naming the holder, or waits with ``wait``) and held to the end; a caller that holds
    it already (the CLI, across a preview and the video) passes its OutputLock. Workers write frames
    atomically into the output folder; this process alone writes the manifest, after every frame
    (serial) or at most every half second (farm) and at the end. Failed frames are retried
    (``retries``, default 3); a farm worker that fails ``max_worker_failures`` tasks (default 3) gets
    no more of this job's tasks. Ctrl-C leaves only complete files. Before anything renders, the job
    is checked to fit in memory and on the output's filesystem (with ``video``: its video too;
    ``force`` starts it anyway)."""
    own_lock = job_lock(job) if lock is True else None
    if own_lock is not None:
        own_lock.acquire(wait=wait, on_wait=on_wait)
    try:
        summary = _run(job, settings=settings, progress=progress, renderer=renderer, order=order,
                       executor=executor, chunk=chunk, retries=retries, max_worker_failures=max_worker_failures,
                       lock=own_lock or (lock if isinstance(lock, OutputLock) else None), video=video, force=force)
        if own_lock is not None:
            summary.took_over = own_lock.took_over
        return summary
    finally:
        if own_lock is not None:
            own_lock.release()


def _run(job: Job, *, settings, progress, renderer, order, executor, chunk, retries, max_worker_failures,
         lock: OutputLock | None, video: bool, force: bool) -> Summary:
    from ..farm.driver import DEFAULT_MAX_WORKER_FAILURES, DEFAULT_RETRIES, Dispatcher, Policy
    from ..farm.executors import SchedulerLost, SerialExecutor
    from ..farm.tasks import run_frames

    t_start = time.perf_counter()
    policy = Policy(retries=DEFAULT_RETRIES if retries is None else retries,
                    max_worker_failures=DEFAULT_MAX_WORKER_FAILURES if max_worker_failures is None
                    else max_worker_failures, chunk=chunk)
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
    check_job_fits(job, todo, video=video, force=force, renderer=renderer, settings=settings)
    summary = Summary(skipped=len(done))
    own = executor is None
    settings = settings or getattr(executor, "settings", None) or Settings()
    executor = executor or SerialExecutor(settings, renderer=renderer)
    summary.executor = executor.name
    if not todo and executor.name != "serial":  # nothing to do: no cluster to start
        summary.seconds = time.perf_counter() - t_start
        return summary
    try:
        executor.start()
        summary.where = executor.describe()
    except BaseException:
        if own:
            executor.close()
        raise
    by_index = {t.index: t for t in todo}
    bar = _Progress(len(job.tasks), len(done), enabled=progress)
    last_save = [0.0]
    dirty = [False]

    def save(force: bool = False) -> None:
        if dirty[0] and (force or time.monotonic() - last_save[0] >= executor.save_interval):
            with _sigint_deferred():  # a Ctrl-C mid-save would leave the manifest's temporary behind
                manifest.save()
            last_save[0], dirty[0] = time.monotonic(), False

    def payload(indices: list[int], attempts: dict) -> dict:
        frames = []
        for i in indices:
            t = by_index[i]
            frames.append({"index": i, "scene": t.scene, "path": str(t.path.resolve()), "hash": t.hash,
                           "passes": t.passes, "times": t.times, "following": t.following,
                           "attempt": attempts[i]})
        return {"frames": frames, "animation": job.animation.name, "fps": job.animation.fps,
                "settings": settings, "pocl_per_host": pocl_per_host}

    def on_done(index: int, result: dict, outcome: dict) -> None:
        t = by_index[index]
        if executor.verifies_files:
            _check_visible(t.path, result, outcome.get("worker"))
        entry = {"file": t.path.name, "hash": t.hash, "sha256": result["sha256"],
                 "seconds": round(result["seconds"], 4), "kernel_hash": result["kernel_hash"]}
        if result.get("march"):  # render.fudge = "auto"'s step and the overstep share (Frame.march)
            entry["march"] = result["march"]
        n = disp.report.attempts.get(index, 1)
        if n > 1:
            entry["attempts"] = n
            entry["errors"] = disp.report.errors.get(index, [])
        if executor.name != "serial":
            entry["worker"] = outcome.get("worker")
        manifest.record(index, entry)
        dirty[0] = True
        save()
        summary.rendered += 1
        summary.render_seconds.append(result["seconds"])
        bar.advance(index, result["seconds"])

    def on_failed(index: int, message: str) -> None:
        summary.failed[index] = message
        bar.fail(index)

    def on_tick(d) -> None:
        save()
        if lock is not None:
            lock.check()  # another job took the folder over (this one stalled past its lease): stop
        if executor.name == "serial":
            nxt = [i for items in d.in_flight.values() for i in items]
            if nxt:
                bar.current(nxt[-1])
        else:
            bar.status(f"{d.running()} running on {len(executor.workers())} workers")

    pocl_per_host = executor.pocl_per_host() if todo else None
    disp = Dispatcher(executor, run_frames, [t.index for t in todo], payload, policy=policy, on_done=on_done,
                      on_failed=on_failed, on_tick=on_tick, label="frame")
    try:
        report = disp.run()
    except SchedulerLost as err:  # the frames that finished are recorded (below); say how many
        err.with_progress(summary.skipped + summary.rendered, len(job.tasks), "frame",
                          hint="the manifest records the finished frames; " +
                          ("" if err.local else "start a scheduler and ") +
                          "run the same command again to render the rest")
        raise
    finally:
        # On Ctrl-C the frame being written completes (or its temporary file is removed); the
        # manifest records what finished. Nothing partial is ever left under a final name.
        try:
            save(force=True)
        finally:
            if own:
                executor.close()
            bar.close()
            if executor.name != "serial":
                _clean_stale_temporaries(job.folder)  # of workers killed mid-write
    summary.attempts = {i: n for i, n in report.attempts.items() if n > 1}
    summary.errors = report.errors
    summary.blocked_workers = dict(report.blocked)
    summary.seconds = time.perf_counter() - t_start
    return summary


@contextlib.contextmanager
def _sigint_deferred():
    """Ctrl-C during the block takes effect when it ends (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit = []
    try:
        old = signal.signal(signal.SIGINT, lambda *a: hit.append(1))
    except (ValueError, OSError):  # pragma: no cover - no signals here
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if hit:
            signal.raise_signal(signal.SIGINT)


def _check_visible(path: Path, result: dict, worker: str | None, wait: float = 3.0) -> None:
    """The frame a worker wrote must be visible here, as written: else the output folder is not
    shared (or not at the same path), and recording it would make a manifest that lies. A network
    file system may show a new file with a delay, so a missing one is looked for a little while."""
    from ..farm.driver import Rejected

    deadline = time.monotonic() + wait
    while True:
        try:
            size = path.stat().st_size
        except OSError:
            size = None
        if size == result.get("size", size) and size is not None:
            return
        if time.monotonic() >= deadline:
            break
        time.sleep(0.1)
    if size is None:
        raise Rejected(f"{worker} wrote {path}, but this machine cannot see it: is the output folder shared, "
                       f"at the same path, by every machine?")
    raise Rejected(f"{path} here has {size} bytes, {worker} wrote {result.get('size')} (another writer?)")


def order_tasks(tasks: list[FrameTask], order: str) -> list[FrameTask]:
    """linear; bisect (ends, middle, quarters...: the whole motion early); every:N (each Nth first)."""
    k = 0
    if order.startswith("every:"):
        try:
            k = int(order.split(":", 1)[1])
        except ValueError:
            k = 0
        if k < 1:
            raise ClboxError(f"--order {order!r}: every:N needs a whole number N >= 1")
    elif order not in ("linear", "bisect"):
        raise ClboxError(f"--order {order!r}: use linear, bisect or every:N")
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
    first = tasks[::k]
    rest = [t for i, t in enumerate(tasks) if i % k]
    return first + rest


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

    def status(self, text: str) -> None:
        if self._p:
            self._p.update(self._task, status=text)

    def fail(self, index: int) -> None:
        if self._p:
            self._p.update(self._task, status=f"frame {index} FAILED")

    def close(self) -> None:
        if self._p:
            self._p.stop()
