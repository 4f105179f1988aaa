"""The live view: one render thread on the studio's device, pictures refined in stages, input first.

Stages of a picture (shared/reference/studio-anchors.md, targets 1-5):

    sketch  a structure with no program yet (a new shape): the NumPy reference's picture (``sketch``) while
            a child process compiles the program (``compiler``), JPEG
    coarse  while input goes on: the view's aspect at a size whose kernel time fits the frame budget
            (measured throughput; the long side at least 64 pixels), one sample, JPEG
    full    once input has stopped for SETTLE_SECONDS: the view's size, one sample (skipped where the
            scene's own sampling is one sample)
    final   the view's size with the scene's own sampling (grid or adaptive, motion blur, denoise,
            bloom): what ``clbox render`` (or ``clbox animate``, at a frame) writes at that size, lossless:
            its 8-bit RGBA unencoded on a local connection (no encode, no decode: 2 MB at 960x540 over
            loopback against 30-50 ms of PNG encoding), PNG to another host

While the page decodes and draws a coarse picture, the next one is rendered ahead and held until the page
acknowledges, so a drag's pictures overlap the render with the transfer (one still in flight).
Input interrupts: every render's progress callback (a tile of 64 rows at a time) checks the session's
version and abandons the render when the state moved on; the latest state is always what is rendered
next. A client has at most one picture in flight: the next is sent only after the page acknowledges the
last. Everything on the OpenCL device (renders, DE at the eye, picks, the render jobs' frames) runs on this
one thread, and a request waiting for it interrupts a refining render too (the render starts again after).
"""
from __future__ import annotations

import concurrent.futures
import json
import logging
import math
import queue
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ClboxError

log = logging.getLogger(__name__)

SETTLE_SECONDS = 0.12  # input quiet this long: refine (Blender's preview timeout is 0.1 s)
FRAME_BUDGET = 0.035  # kernel seconds for a coarse picture: with the host's share, >= 15 a second on 2 cores
MIN_LONG_SIDE = 64
TILE = (1024, 64)  # rows a launch: how soon a render notices it is stale (tile size keeps the bits)
STRIP_ROWS = 64  # a refining final's rows a render call
REFINE_SECONDS = 0.25  # how often a refining final shows its finished rows
STAGES = ("coarse", "full", "final")


class Interrupted(Exception):
    """A render abandoned because the state it renders is no longer the latest."""


@dataclass
class Client:
    """One page's view: its size, the picture in flight, what it was last sent."""

    send: Callable[[bytes], None]  # called on the render thread; queues bytes for the page
    width: int = 960
    height: int = 540
    inflight: int = 0
    max_inflight: int = 0
    seq: int = 0
    shown: tuple[int, int] = (-1, -1)  # (session version, stage index) of the last picture sent
    last_input: float = 0.0
    paused: bool = False
    held: bytes | None = None  # a coarse picture rendered ahead, sent when the page acknowledges the last
    sketched: int = -1  # the session version a sketch was sent for
    base: tuple[int, Any] | None = None  # (version, RGBA) of the last one-sample picture at the view's size
    lossless: str = "rgba8"  # the settled picture's format: raw 8-bit RGBA on a local connection, else "png"


@dataclass
class Throughput:
    """Pixels a second of one-sample pictures, smoothed: the coarse size follows the scene's cost."""

    rate: float = 2.0e6
    samples: int = 0

    def add(self, pixels: int, seconds: float) -> None:
        if seconds <= 0:
            return
        r = pixels / seconds
        self.rate = r if self.samples == 0 else 0.6 * self.rate + 0.4 * r
        self.samples += 1

    def coarse_size(self, width: int, height: int, budget: float = FRAME_BUDGET) -> tuple[int, int]:
        """The view's aspect at the pixel count the budget buys, long side >= 64, at most the view."""
        px = max(self.rate * budget, 1.0)
        scale = min(1.0, math.sqrt(px / max(width * height, 1)))
        long_side = max(width, height)
        scale = max(scale, min(1.0, MIN_LONG_SIDE / long_side))
        return max(1, round(width * scale)), max(1, round(height * scale))


@dataclass
class Picture:
    header: dict[str, Any]
    data: bytes

    def message(self) -> bytes:
        """One binary WebSocket message: 4-byte big-endian header length, JSON header, image bytes."""
        head = json.dumps(self.header).encode()
        return struct.pack(">I", len(head)) + head + self.data


@dataclass
class LiveView:
    """The render thread. ``studio`` supplies scenes (``scene_for(stage, width, height)``) and a version."""

    studio: Any
    renderer: Any
    clients: list[Client] = field(default_factory=list)
    throughput: Throughput = field(default_factory=Throughput)
    status: Callable[[dict], None] | None = None
    _cv: threading.Condition = field(default_factory=threading.Condition)
    _tasks: queue.SimpleQueue = field(default_factory=queue.SimpleQueue)
    _thread: threading.Thread | None = None
    _stop: bool = False
    _built: set = field(default_factory=set)
    _compiles: dict = field(default_factory=dict)  # structure -> its child build process (or None)

    # -- the page's side (event loop thread) ---------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="clbox-studio-render", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=30)
        for proc in list(self._compiles.values()):  # builds nobody will use: don't leave them running
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)

    def add(self, client: Client) -> None:
        with self._cv:
            self.clients = [*self.clients, client]  # a new list: the render thread may be reading the old
            self._cv.notify_all()

    def remove(self, client: Client) -> None:
        with self._cv:
            self.clients = [c for c in self.clients if c is not client]

    def poke(self, client: Client | None = None, input_event: bool = False) -> None:
        """Something changed (or a page acknowledged a picture): look for work."""
        with self._cv:
            if client is not None and input_event:
                client.last_input = time.monotonic()
            self._cv.notify_all()

    def ack(self, client: Client) -> None:
        """The page drew its picture: send the one rendered ahead, if any (still one in flight)."""
        with self._cv:
            held, client.held = client.held, None
            if held is None:
                client.inflight = max(0, client.inflight - 1)
            self._cv.notify_all()
        if held is not None:
            client.send(held)

    def submit(self, fn: Callable[[], Any]) -> concurrent.futures.Future:
        """Run ``fn`` on the render thread (everything that touches the device), before the next render."""
        fut: concurrent.futures.Future = concurrent.futures.Future()
        self._tasks.put((fn, fut))
        self.poke()
        return fut

    # -- the render thread ---------------------------------------------------------------------------
    def _next(self) -> tuple[Client, int] | None:
        """The client and stage to render next, or None (and how long to wait is the caller's)."""
        now = time.monotonic()
        version = self.studio.version
        for c in self.clients:
            if c.paused:
                continue
            shown_version, shown_stage = c.shown
            quiet = now - c.last_input
            settled = quiet >= SETTLE_SECONDS
            # a coarse picture started this late would hold up the refinement: input has about stopped
            fresh = quiet < SETTLE_SECONDS - FRAME_BUDGET
            if c.inflight:  # while the page draws the last picture, render the next coarse one ahead
                if c.held is None and shown_version != version and fresh:
                    return c, 0
                continue
            if shown_version != version:
                if settled or fresh:
                    return c, (1 if settled else 0)
                continue
            if shown_stage < len(STAGES) - 1 and settled:
                return c, shown_stage + 1
        return None

    def _wait_time(self) -> float:
        now = time.monotonic()
        waits = [SETTLE_SECONDS - (now - c.last_input) for c in self.clients if not c.inflight]
        waits = [w for w in waits if w > 0]
        return min(waits) if waits else 0.5

    def _run(self) -> None:
        while True:
            with self._cv:
                while not self._stop and self._tasks.empty() and self._next() is None:
                    self._cv.wait(timeout=self._wait_time())
                if self._stop:
                    return
            while not self._tasks.empty():
                fn, fut = self._tasks.get()
                if fut.set_running_or_notify_cancel():
                    try:
                        fut.set_result(fn())
                    except BaseException as err:  # delivered to the awaiting handler
                        fut.set_exception(err)
            with self._cv:
                job = self._next()
            if job is not None:
                try:
                    self._render(*job)
                except Exception as err:  # a bug must not stop the live view: say it, keep going
                    log.exception("studio render failed")
                    job[0].shown = (self.studio.version, len(STAGES) - 1)
                    self._status({"type": "error", "message": f"the live view failed: {type(err).__name__}: {err}"})

    def _render(self, client: Client, stage: int) -> None:
        version = self.studio.version
        w, h = client.width, client.height
        name = STAGES[stage]
        if name == "coarse":
            w, h = self.throughput.coarse_size(w, h)
        try:
            scene, times, skip = self.studio.scene_for(name, w, h)
        except ClboxError as err:  # a state the loader refuses was never applied; say why, keep the picture
            client.shown = (version, len(STAGES) - 1)
            self._status({"type": "error", "message": str(err)})
            return
        if skip:  # the final picture is this stage's: go straight on
            client.shown = (version, stage)
            return
        w, h = int(scene.render.width), int(scene.render.height)  # the scene's rules may have fitted the view
        structure = self.studio.structure_key(scene)
        new = structure not in self._built  # this picture is the first of its program here
        compiling = new and not self.studio.program_ready(scene)
        if compiling and not self._compiled_elsewhere(client, structure, scene, version):
            return  # still compiling: the sketch is shown; look again soon

        def progress(done: int, total: int) -> None:
            # a newer state, or a request waiting for the device (a key step's DE, a pick): give way
            if self.studio.version != version or self._stop or not self._tasks.empty():
                raise Interrupted

        t0 = time.perf_counter()
        base = client.base if name == "final" and client.base is not None and client.base[0] == version else None
        try:
            if base is not None:  # the full picture is there: show the final's rows as they come
                frame = self._render_in_strips(client, scene, times, version, base[1], progress)
            else:
                frame = self.renderer.render(scene, passes=("RGBA",),
                                             progress=None if name == "coarse" else progress, times=times)
        except Interrupted:
            return
        except ClboxError as err:
            client.shown = (version, len(STAGES) - 1)
            self._status({"type": "error", "message": str(err)})
            return
        finally:
            if compiling:
                self._status({"type": "status", "compiling": ""})
                self._compiles.pop(structure, None)
        self._built.add(structure)
        wall = time.perf_counter() - t0
        if name == "full":
            client.base = (version, frame.passes["RGBA"])
        if name != "final" and not new:  # a first launch includes PoCL's work-group compile
            self.throughput.add(w * h, frame.seconds)
        if name != "coarse" and self.studio.version != version:
            return  # superseded while it rendered: dropped (a coarse picture is still the newest there is)
        from ..output.images import encode_picture, picture_rgba8

        t1 = time.perf_counter()
        fmt = client.lossless if name == "final" else "jpeg"
        data = (picture_rgba8(frame.passes["RGBA"]) if fmt == "rgba8"
                else encode_picture(frame.passes["RGBA"], fmt, 40 if name == "coarse" else 70))
        encode = time.perf_counter() - t1
        r = scene.render
        samples = (f"adaptive {r.min_samples}-{r.max_samples}, noise {r.noise:g}" if r.noise > 0 and name == "final"
                   else f"{r.aa}x{r.aa}")
        client.shown = (version, stage)
        self._deliver(client, data, hold=True, stage=name, version=version, width=w, height=h, fmt=fmt,
                      kernel_s=frame.seconds, render_s=wall, encode_s=encode, samples=samples, compiled=new)

    def _deliver(self, client: Client, data: bytes, *, hold: bool = False, stage: str, version: int, width: int,
                 height: int, fmt: str, kernel_s: float = 0.0, render_s: float = 0.0, encode_s: float = 0.0,
                 samples: str, compiled: bool = False) -> None:
        """One picture to a page under the one-in-flight rule: sent at once where the page has none in
        flight; otherwise held until it acknowledges the one it has (``hold``: a coarse picture rendered
        ahead; a later one replaces it) or dropped (a refining final's rows, a sketch)."""
        with self._cv:
            if client.inflight and not hold:
                return
            client.seq += 1
            header = {"type": "frame", "seq": client.seq, "version": version, "stage": stage, "width": width,
                      "height": height, "format": fmt, "kernel_ms": round(kernel_s * 1000, 1),
                      "render_ms": round(render_s * 1000, 1), "encode_ms": round(encode_s * 1000, 1),
                      "samples": samples, "frame": self.studio.session.frame, "compiled": compiled}
            if client.inflight:
                header["inflight"] = client.inflight
                client.held = Picture(header, data).message()
                return
            client.inflight += 1
            client.max_inflight = max(client.max_inflight, client.inflight)
            header["inflight"] = client.inflight
        client.send(Picture(header, data).message())

    def _render_in_strips(self, client: Client, scene, times, version: int, base, progress):
        """The final picture as rows of STRIP_ROWS rendered one after another (regions render the whole
        frame's bits, and denoising and bloom run once on the stitched frame, as a tiled still's job does),
        each finished row shown over the one-sample picture every REFINE_SECONDS: a final that takes
        seconds (many samples, adaptive) shows its progress."""
        from types import SimpleNamespace

        from ..engine.finish import finish_passes
        from ..engine.finish import wanted as finish_wanted
        from ..farm.tiles import stitch
        from ..output.images import encode_picture

        W, H = int(scene.render.width), int(scene.render.height)
        regions = [(0, y0, W, min(STRIP_ROWS, H - y0)) for y0 in range(0, H, STRIP_ROWS)]
        parts, seconds, shown_at = [], 0.0, time.perf_counter()
        preview = np.array(base, dtype=np.float32, copy=True)
        for k, region in enumerate(regions):
            progress(k, len(regions))
            f = self.renderer.render(scene, passes=("RGBA",), progress=progress, region=region, times=times)
            parts.append((region, f.passes))
            seconds += f.seconds
            _, y0, _, h = region
            preview[y0:y0 + h] = f.passes["RGBA"]
            if time.perf_counter() - shown_at >= REFINE_SECONDS and k + 1 < len(regions) and not client.inflight:
                shown_at = time.perf_counter()
                self._deliver(client, encode_picture(preview, "jpeg", 70), stage="refining", version=version,
                              width=W, height=H, fmt="jpeg", kernel_s=f.seconds,
                              samples=f"{scene.render.aa}x{scene.render.aa}, rows {y0 + h}/{H}")
        image = stitch(W, H, parts)
        if len(regions) > 1 and finish_wanted(scene):
            image = finish_passes(scene, image, ("RGBA",))
        return SimpleNamespace(passes=image, seconds=seconds)

    def _compiled_elsewhere(self, client: Client, structure, scene, version: int) -> bool:
        """Whether a new structure's program is ready to be built from the cache: its build runs in a
        child process (``compiler``); until it ends the page gets a sketch of the new shape (once per
        state) and the render thread waits a little (input and acknowledgements wake it)."""
        proc = self._compiles.get(structure, False)
        if proc is False:
            self._status({"type": "status", "compiling": self.studio.describe_structure(scene)})
            from . import compiler

            proc = self._compiles[structure] = compiler.start(scene, self.renderer.settings, TILE)
        if proc is None or proc.poll() is not None:
            return True
        if client.sketched != version and not client.inflight:
            self._send_sketch(client, scene, version)
        with self._cv:
            self._cv.wait(timeout=0.03)
        return False

    def _send_sketch(self, client: Client, scene, version: int) -> None:
        from ..output.images import encode_picture
        from .sketch import sketch, sketch_size

        w, h = sketch_size(client.width, client.height)
        t0 = time.perf_counter()
        try:
            rgba = sketch(scene, w, h)
        except Exception as err:  # a sketch is a courtesy: the compiled picture follows regardless
            log.debug("no sketch: %s", err)
            client.sketched = version
            return
        seconds = time.perf_counter() - t0
        client.sketched = version
        self._deliver(client, encode_picture(rgba, "jpeg", 70), stage="sketch", version=version, width=w, height=h,
                      fmt="jpeg", render_s=seconds, samples="NumPy sketch while the program compiles")

    def _status(self, message: dict) -> None:
        if self.status is not None:
            self.status(message)
