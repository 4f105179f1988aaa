"""The task functions: what one worker process does with one task, whichever executor runs it.

A task renders a chunk of frames (writing each one atomically into the shared output folder) or a
set of tiles of a still (returning their pixels). Tasks never raise for a failed frame: they return
``{"worker", "pid", "done": {id: result}, "failed": {id: [message, retryable, kind]}}`` so that a chunk's
finished frames are kept when one of its frames fails, and the client knows which worker failed.

Each worker process keeps one Renderer per Settings (one OpenCL context and queue; every program
built once and reused for every later frame). Renders in one process are serialised by a lock (the
runtime's queue and Kernel objects are shared), so a worker started with several threads still
renders one frame at a time while another thread writes.

Frame tasks are split in two phases, ``render_phase`` (the OpenCL work) and ``write_phase`` (encode,
atomic write, checksum); the farm runs both in a row, and the serial executor writes frame N in a
background thread while frame N+1 renders.

Fault injection for tests: ``CLBOX_FARM_FAULT`` holds ``;``-separated rules, read in the worker:
``raise:ITEMS[:ATTEMPTS]`` makes those frames or tiles (``3`` or ``2,5``; ``*`` for all) raise on
attempts up to ATTEMPTS (default: every attempt); ``sleep:ITEMS:SECONDS[:ATTEMPTS]`` sleeps before
rendering them (first attempt unless ATTEMPTS is given). ``CLBOX_FARM_FAULT_DIR``, when set,
receives a ``started-<item>-<attempt>.<pid>`` file as each item starts, so a test can find and kill
the process rendering a given frame; a sleep then applies only to the first process that starts it.
"""
from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path

from ..config import Settings
from ..errors import ClboxError, DslError, SceneError

_RENDERERS: dict = {}
_RENDERERS_LOCK = threading.Lock()
_RENDER_LOCK = threading.Lock()

# Errors that are a property of the input, not of the machine: retrying them anywhere is useless.
PERMANENT = (SceneError, DslError)


class InjectedFault(RuntimeError):
    """Raised by the CLBOX_FARM_FAULT test hook."""


# --------------------------------------------------------------------------------- worker set-up

def worker_name() -> str:
    """The Dask worker's address inside a worker, else host:pid (the serial executor's worker)."""
    import sys

    if "distributed" in sys.modules:
        try:
            from distributed import get_worker

            return get_worker().address
        except (ImportError, ValueError):
            pass
    return f"{socket.gethostname()}:{os.getpid()}"


def machine_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _configure_pocl(per_host: dict | None) -> None:
    """Before this process first touches OpenCL: share the host's cores among its worker processes,
    unless the worker's environment already says how many threads PoCL may use."""
    if per_host is None or _RENDERERS:
        return
    from ..runtime import limit_pocl_threads

    host = socket.gethostname()
    procs = per_host.get(host) or per_host.get(_host_ip()) or 1
    limit_pocl_threads(machine_cores() // max(1, procs))


def _host_ip() -> str:
    try:
        from distributed import get_worker

        return get_worker().address.split("://")[-1].rsplit(":", 1)[0]
    except Exception:
        return ""


def renderer_for(settings: Settings | None = None):
    """This process's Renderer for these settings, created on first use and kept warm."""
    settings = settings or Settings()
    with _RENDERERS_LOCK:
        r = _RENDERERS.get(settings)
        if r is None:
            from ..engine import Renderer

            r = _RENDERERS[settings] = Renderer(settings=settings)
        return r


# ----------------------------------------------------------------------------------- fault hook

def _frames_match(spec: str, index: int) -> bool:
    return spec == "*" or str(index) in spec.split(",")


def _fault(index: int, attempt: int) -> None:
    rules = os.environ.get("CLBOX_FARM_FAULT", "")
    marker_dir = os.environ.get("CLBOX_FARM_FAULT_DIR")
    first_start = True
    if marker_dir:
        try:
            first_start = not any(Path(marker_dir).glob(f"started-{index}-{attempt}.*"))
            Path(marker_dir, f"started-{index}-{attempt}.{os.getpid()}").touch()
        except OSError:
            pass
    for rule in filter(None, (r.strip() for r in rules.split(";"))):
        parts = rule.split(":")
        kind = parts[0]
        if kind == "raise" and len(parts) >= 2 and _frames_match(parts[1], index):
            upto = int(parts[2]) if len(parts) > 2 else 1 << 30
            if attempt <= upto:
                raise InjectedFault(f"injected fault (CLBOX_FARM_FAULT) at {index}, attempt {attempt}")
        elif kind == "sleep" and len(parts) >= 3 and _frames_match(parts[1], index):
            upto = int(parts[3]) if len(parts) > 3 else 1
            # with a marker folder, only the first process to start this attempt sleeps: the one a
            # test kills; Dask's re-run of the same task elsewhere goes straight on
            if attempt <= upto and first_start:
                time.sleep(float(parts[2]))


def describe_error(err: BaseException) -> str:
    """A ClboxError's message; for anything else (a bug) its type, message and where it was raised."""
    text = str(err).strip()
    if isinstance(err, ClboxError):
        return text or type(err).__name__
    out = f"{type(err).__name__}: {text}" if text else type(err).__name__
    tb = err.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    if tb is not None and not isinstance(err, InjectedFault):
        out += f" (at {Path(tb.tb_frame.f_code.co_filename).name}:{tb.tb_lineno} in {tb.tb_frame.f_code.co_name})"
    return out


def _failure(err: BaseException, kind: str = "render") -> list:
    """[message, retryable, kind]: kind "input" (the scene: never retried), "render" or "output"
    (writing into the output folder: fatal where every worker shares this machine's folder)."""
    if isinstance(err, PERMANENT):
        return [describe_error(err), False, "input"]
    return [describe_error(err), True, kind]


# ----------------------------------------------------------------------------------- frame tasks

def frame_metadata(scene, index: int, animation: str, frame_hash: str, fps: float | None, kernel_hash: str,
                   times=None, following=None) -> dict:
    """The provenance stored in every frame file (key order is part of the file's bytes); with motion
    blur, the scene at each time stratum too, and with motion vectors the next frame's camera, so the
    frame can be rendered again from the file alone."""
    from ..version import __version__

    meta = {"scene": scene.to_dict(), "clbox_version": __version__, "kernel_hash": kernel_hash,
            "frame": index, "animation": animation, "frame_hash": frame_hash, "fps": fps}
    if times:
        meta["times"] = [t.to_dict() for t in times]
    if following is not None:
        meta["following_camera"] = following.to_dict()["camera"]
    return meta


def frame_file(frame: dict, passes: dict, kernel_hash: str, animation: str, fps: float | None):
    """(passes, metadata, EXR header) of a sequence frame's file: what write_phase writes and
    ``clbox verify`` writes again. ``frame``: index, scene, hash, and optional times and following."""
    from ..engine.camera_space import exr_header

    index = frame["index"]
    meta = frame_metadata(frame["scene"], index, animation, frame["hash"], fps, kernel_hash, frame.get("times"),
                          frame.get("following"))
    return frame_passes(frame, passes), meta, exr_header(frame["scene"], fps=fps, frame=index)


def _check_same_code(frame: dict) -> None:
    """The frame hash covers clbox's version and kernel sources: a worker whose installation
    differs from the client's would write frames the manifest cannot vouch for."""
    from ..anim.frames import frame_hash
    from ..version import __version__

    if frame_hash(frame["scene"], Path(frame["path"]), frame.get("times"), frame.get("following")) != frame["hash"]:
        raise ClboxError(f"this worker's clbox (version {__version__}, kernels in "
                         f"{_kernels_dir()}) differs from the client's: install the same clbox on every machine")


def _kernels_dir() -> str:
    from ..runtime.device import kernels_dir

    try:
        return str(kernels_dir())
    except ClboxError:
        return "?"


def render_phase(payload: dict, renderer=None) -> dict:
    """Render every frame of the task; returns the frames in memory and the failures."""
    _configure_pocl(payload.get("pocl_per_host"))
    worker = worker_name()
    rendered, failed = [], {}
    for frame in payload["frames"]:
        index = frame["index"]
        try:
            _fault(index, frame.get("attempt", 1))
            if payload.get("check_code", True):
                _check_same_code(frame)
            r = renderer or renderer_for(payload.get("settings"))
            t0 = time.perf_counter()
            with _RENDER_LOCK:
                out = r.render(frame["scene"], passes=frame["passes"], times=frame.get("times"))
            rendered.append((frame, out, time.perf_counter() - t0, r.builds))
        except Exception as err:  # every failure is reported with its message, none escapes
            failed[index] = _failure(err)
    return {"worker": worker, "pid": os.getpid(), "rendered": rendered, "failed": failed}


def frame_passes(frame: dict, passes: dict) -> dict:
    """The passes a frame file holds: the rendered ones, and for an EXR whose camera moves, screen-space
    motion vectors to the next frame (``motion``: pixels per frame, X right, Y up)."""
    following = frame.get("following")
    if following is None or "P" not in passes or "Z" not in passes:
        return passes
    import numpy as np

    from ..engine.camera_space import motion_vectors

    return {**passes, "motion": motion_vectors(frame["scene"], following, passes["P"], np.isfinite(passes["Z"]))}


def write_phase(payload: dict, partial: dict) -> dict:
    """Write each rendered frame atomically, checksum it and return the small per-frame results."""
    from ..output import file_checksum, write_image

    done, failed = {}, dict(partial["failed"])
    builds = 0
    for frame, out, seconds, builds in partial["rendered"]:  # noqa: B007  (the last frame's count is returned)
        index = frame["index"]
        try:
            passes, meta, header = frame_file(frame, out.passes, out.kernel_hash, payload["animation"],
                                              payload["fps"])
            path = Path(frame["path"])
            if not path.parent.is_dir():
                raise ClboxError(f"the output folder {path.parent} does not exist on {socket.gethostname()}: "
                                 f"every machine must see the output folder at the same path")
            write_image(path, passes, meta, header=header)
            done[index] = {"sha256": file_checksum(path), "size": path.stat().st_size, "seconds": seconds,
                           "kernel_hash": out.kernel_hash, "march": out.march()}  # for the manifest (the log)
        except Exception as err:
            failed[index] = _failure(err, "output")
    return {"worker": partial["worker"], "pid": partial["pid"], "done": done, "failed": failed, "builds": builds}


def run_frames(payload: dict) -> dict:
    """The farm's frame task: render and write a chunk of frames in this worker process."""
    return write_phase(payload, render_phase(payload))


# the serial executor overlaps the two. A function attribute is plain Python, but mypy does not model
# attributes set on functions (and ruff's B010 rejects setattr with a constant name).
run_frames.phases = (render_phase, write_phase)  # type: ignore[attr-defined]


# ------------------------------------------------------------------------------------ tile tasks

def run_tiles(payload: dict, renderer=None) -> dict:
    """Render tiles of one still; returns their passes (float32 arrays) for the client to stitch."""
    from .tiles import render_region

    _configure_pocl(payload.get("pocl_per_host"))
    worker = worker_name()
    done, failed = {}, {}
    scene = payload["scene"]
    for tile in payload["tiles"]:
        tid = tile["id"]
        x0, y0, w, h = tile["region"]
        try:
            _fault(tid, tile.get("attempt", 1))
            r = renderer or renderer_for(payload.get("settings"))
            t0 = time.perf_counter()
            with _RENDER_LOCK:
                passes, kernel_hash = render_region(r, scene, payload["passes"], (x0, y0, w, h),
                                                    payload.get("times"))
            done[tid] = {"passes": passes, "kernel_hash": kernel_hash, "seconds": time.perf_counter() - t0,
                         "device": r.describe()}
        except Exception as err:
            failed[tid] = _failure(err)
    return {"worker": worker, "pid": os.getpid(), "done": done, "failed": failed}


def worker_info() -> dict:
    """What a worker process runs (for `client.run` checks and the benchmark)."""
    from ..version import __version__

    return {"pid": os.getpid(), "host": socket.gethostname(), "clbox": __version__, "cores": machine_cores(),
            "pocl_threads": os.environ.get("POCL_MAX_PTHREAD_COUNT"),
            "builds": sum(r.builds for r in _RENDERERS.values())}
