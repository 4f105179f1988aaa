"""Checks made before a job starts: will its output fit on disk, will its frame fit in memory?

Why: a sequence job that fills the disk fails hours in, and a frame larger than memory dies at once
with numpy's "Unable to allocate ..." traceback. Both are known before the first pixel is computed,
so a job refuses in its first second, with the numbers and what to do (a ClboxError, no traceback).

Space: frames still to render x the measured size of one probe frame (:func:`frame_bytes`), plus a
video bound (:func:`video_bytes`), against the free space of the output filesystem
(:func:`check_space`, margin 5% + 1 MiB).

Memory (:func:`render_memory`, :func:`check_memory`, margin peak x 1.1 + 384 MiB). A still holds at
once: the engine's full-frame float32 passes (``Renderer.render``: 4 bytes x channels x pixels), its
device buffers and host tiles (1024x512 pixels x channels x 4 bytes each, kept for the next frame),
and the writer's buffers: EXR concatenates every pass into one (H, W, C) float32 array; PNG/TIFF
build the integer (H, W, 4) image plus float64 temporaries of one 2^20-pixel row strip (84 bytes per
strip pixel, tracemalloc); JPEG's ``to_display`` makes float64 copies of the whole frame (116 bytes per
pixel, tracemalloc); the encoded file lives in a memfd until copied out (counted at its uncompressed
size: it is memory, though RSS does not show it); OpenImageIO converts in chunks (64 MiB allowed).
Tiled stills (``--tiles``, local or on a farm) stitch every tile into full-frame passes in this
process while the tiles' own arrays are still held: the passes twice, so tiles raise the peak here.
Adaptive sampling (render.noise > 0) holds its rounds' state for the frame or strip it renders
(:func:`adaptive_bytes`: 124 bytes a pixel for the picture alone, 244 and 64 MiB for an EXR of every pass),
released before the writer starts.

Calibration (fig3c, PoCL on a 2-core Xeon, ru_maxrss of the child from ``os.wait4``;
``python -m clbox.jobs.preflight`` reruns the first three; the baseline is Python + OpenCL + a 16x16 render):

    clbox render animations/paper/fig3c.toml --size 16x16     -o /tmp/b.exr   peak RSS 214.2 MiB (baseline)
    clbox render animations/paper/fig3c.toml --size 2560x1440 -o /tmp/x.exr   peak RSS 671.8 MiB: 457.6 MiB
        over the baseline (+ the 114.6 MiB file in a memfd); estimate 636.3 MiB (1.39x)
    clbox render animations/paper/fig3c.toml --size 2560x1440 -o /tmp/x.png   peak RSS 386.9 MiB: 172.7 MiB
        over the baseline (+ the 4.0 MiB file); estimate 248.3 MiB (1.44x)
    ... -o /tmp/x.jpg: 751.2 MiB, 537.6 MiB over the baseline; estimate 554.6 MiB (1.03x)
    ... --tiles 2x2 -o /tmp/t.exr: 855.7 MiB, 184 MiB (one frame of passes, 182.8 MiB) more than untiled

Per-stage VmHWM at 1280x720, 2560x1440 and 5120x2880 (EXR, PNG, JPEG) matched these terms within
the 64 MiB allowance (EXR writer 26-55 MiB beyond its array, JPEG ~30 MiB beyond 116 B/px).
"""
from __future__ import annotations

import math
import os
import resource
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import ClboxError

__all__ = [
    "NotEnoughMemory", "NotEnoughSpace", "MemoryEstimate", "SpaceReport", "available_memory", "check_memory",
    "adaptive_bytes", "check_space", "frame_bytes", "free_space", "human", "memory_limits", "render_memory",
    "video_bytes",
]

MiB, GiB = 1 << 20, 1 << 30

# Copies of the engine's and writer's layout (tests check they still match the code they describe).
TILE = (1024, 512)  # engine.render.DEFAULT_TILE
PASS_CHANNELS = {"RGBA": 4, "iterations": 1, "Z": 1, "N": 3, "steps": 1, "trap": 4, "beauty": 4, "background": 3,
                 "distance": 1, "P": 3, "albedo": 3, "overstep": 1}
ALL_PASSES = {2: ("RGBA", "iterations"),
              3: ("RGBA", "Z", "N", "steps", "trap", "beauty", "background", "distance", "P", "albedo")}
ALL_PASSES[4] = ALL_PASSES[3]  # a 4D slice renders like 3D
STRIP_PIXELS = 1 << 20  # output.images._STRIP_PIXELS
STRIP_BYTES = 84  # float64 temporaries per strip pixel of _encode_integer (tracemalloc peak)
JPEG_BYTES = 116  # to_display per pixel, its uint8 result included (tracemalloc, 0.15-14.7 Mpx)
OIIO_ALLOWANCE = 64 * MiB  # OIIO's conversion chunk and allocator slack (measured 26-55 MiB)
# Adaptive sampling (engine.adaptive) holds its rounds' state for the whole region it renders (a still's
# frame, a streamed still's strip), on the device (host memory with PoCL): per pixel ADAPTIVE_WORDS float or
# int words (SUMS running sums, MAX_BLOCKS block sums, the error, spread, keep and taken words, two lists);
# the display of the mean (on the device and its host copy, 3 floats each) where RGBA is asked; the host's
# copy of the sums (SUMS floats) for beauty or background; the nearest sample's data passes (on the device,
# and one pass at a time on the host); and one launch's samples of those passes (ADAPTIVE_CHUNK samples).
# It is released before the frame is written and uses no grid tiles: the peak holds the larger of it and
# the writer's. Measured (fig3c 2560x1440, ``--noise 0.05 --samples 4`` against ``render.aa=1``, ru_maxrss):
# EXR 1243 MiB over the baseline, estimate 1317 MiB (1.06x; the grid's render 907 MiB); PNG 462 MiB, estimate
# 493 MiB (1.07x; the grid's 88 MiB).
ADAPTIVE_SUMS, ADAPTIVE_WORDS = 10, 10 + 8 + 4 + 2  # engine.adaptive.SUMS, + MAX_BLOCKS + 4 words + 2 lists
ADAPTIVE_CHUNK = 1 << 20  # engine.adaptive.CHUNK_SAMPLES
ADAPTIVE_DATA = ("Z", "N", "steps", "trap", "distance", "P", "albedo")  # engine.adaptive._DATA
# required = peak x 1.1 + 384 MiB: the slack covers the OpenCL runtime when the check runs before the
# Renderer exists (measured: +103 MiB RSS, +314 MiB VmSize, which RLIMIT_AS counts, on 2 cores).
MEMORY_FACTOR, MEMORY_SLACK = 1.1, 384 * MiB
SPACE_FACTOR, SPACE_SLACK = 1.05, 1 * MiB  # required = need x 1.05 + 1 MiB (compression varies per frame;
# the manifest, lock and a temporary frame are small: a larger slack would refuse jobs on small disks)
# Video bytes per pixel per frame, upper bounds measured on uniform noise (the worst case) at 640x360:
# h264 crf 18 0.61, ProRes 422 HQ 0.78, ffv1 3.35 (8-bit sources) / 7.04 (16-bit). Content that
# compresses at all (any render) is far smaller. Lower crf than 18 can exceed the h264 bound.
VIDEO_BYTES = {"h264": 0.75, "prores": 1.0, "ffv1": 4.0}
VIDEO_BYTES_DEEP = {"h264": 0.75, "prores": 1.0, "ffv1": 7.5}

_FORMATS = {"exr": "exr", "png": "png", "tif": "tiff", "tiff": "tiff", "jpg": "jpeg", "jpeg": "jpeg"}
_DEFAULT_BITS = {"exr": 16, "png": 8, "tiff": 16, "jpeg": 8}

# Where the memory probes read (module-level so tests can point them at fake files).
PROC_MEMINFO, PROC_STATUS, PROC_CGROUP = "/proc/meminfo", "/proc/self/status", "/proc/self/cgroup"
CGROUP_ROOT = "/sys/fs/cgroup"


class NotEnoughSpace(ClboxError):
    """The job's output will not fit on its filesystem."""


class NotEnoughMemory(ClboxError):
    """The render will not fit in the memory this process may use."""


class ApronsDoNotFit(NotEnoughMemory):
    """A streamed still fits, but not with the rows its finishing steps (denoise, bloom) hold."""


def human(n: float) -> str:
    """Bytes as 'x.y GiB', 'x.y MiB' (or KiB below one MiB, where MiB would print 0.0)."""
    if n >= GiB:
        return f"{n / GiB:.1f} GiB"
    if n >= MiB or n == 0:
        return f"{n / MiB:.1f} MiB"
    return f"{n / 1024:.1f} KiB"


def _margin(factor: float, slack: int) -> str:
    return f"{round((factor - 1) * 100)}% + {slack // MiB} MiB"


# ------------------------------------------------------------------------------------------ space

def frame_bytes(passes, path_suffix: str, bits: int | None = None, metadata: dict | None = None) -> int:
    """The size of these passes written as one file of this format: the real writer, into a
    temporary folder (never the output folder, which the estimate is about)."""
    from ..output import write_image

    suffix = path_suffix if path_suffix.startswith(".") else f".{path_suffix}"
    with tempfile.TemporaryDirectory(prefix="clbox-probe-") as tmp:
        path = write_image(Path(tmp) / f"probe{suffix}", passes, metadata, bits=bits)
        return path.stat().st_size


def video_bytes(frames: int, width: int, height: int, codec: str = "h264", deep: bool = False) -> int:
    """A generous bound on a video's size (see VIDEO_BYTES); ``deep``: 16-bit sources (EXR, 16-bit
    PNG/TIFF) for prores/ffv1, which keep the depth."""
    per_pixel = (VIDEO_BYTES_DEEP if deep else VIDEO_BYTES)[codec]
    return math.ceil(frames * width * height * per_pixel) + (1 * MiB if frames else 0)  # + container


def free_space(path) -> int:
    """Free bytes (for this user) on the filesystem of ``path``'s nearest existing ancestor."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return shutil.disk_usage(p).free


@dataclass(frozen=True)
class SpaceReport:
    folder: Path
    frames: int
    bytes_per_frame: int
    video_bytes: int
    free: int
    what: str = ""  # what a frame is, e.g. '1920x1080 EXR'
    forced: bool = False

    @property
    def needed(self) -> int:
        return self.frames * self.bytes_per_frame + self.video_bytes

    @property
    def required(self) -> int:
        """``needed`` with the margin (nothing when nothing will be written)."""
        return math.ceil(self.needed * SPACE_FACTOR + SPACE_SLACK) if self.needed else 0

    @property
    def fits(self) -> bool:
        return self.required <= self.free

    def describe(self) -> str:
        name = str(self.folder).rstrip("/") + "/"
        what = f" of {self.what}" if self.what else ""
        video = f" plus about {human(self.video_bytes)} of video" if self.video_bytes else ""
        return (f"{name} needs about {human(self.needed)} for {self.frames} frame{'s' * (self.frames != 1)}{what} "
                f"({human(self.bytes_per_frame)} each, measured on a probe frame){video}, "
                f"{human(self.required)} with a {_margin(SPACE_FACTOR, SPACE_SLACK)} margin; "
                f"the filesystem has {human(self.free)} free")


def check_space(folder: Path, frames: int, bytes_per_frame: int, video_bytes: int = 0, *, force: bool = False,
                describe: str = "", free_bytes: int | None = None) -> SpaceReport:
    """Refuse (NotEnoughSpace) unless frames x bytes_per_frame + video_bytes, plus a 5% + 1 MiB
    margin, fits in the free space of ``folder``'s filesystem; ``force`` only reports.
    ``describe``: what a frame is, e.g. '1920x1080 EXR'; ``free_bytes``: instead of probing."""
    free = free_space(folder) if free_bytes is None else int(free_bytes)
    report = SpaceReport(Path(folder), int(frames), int(bytes_per_frame), int(video_bytes), free, describe, force)
    if not report.fits and not force:
        raise NotEnoughSpace(f"{report.describe()}. Free space, render fewer frames (--frames), another format, "
                             f"or --force to start anyway.")
    return report


# ----------------------------------------------------------------------------------------- memory

@dataclass(frozen=True)
class MemoryEstimate:
    """Bytes a render holds at its peak (all terms are held at once, so the peak is their sum)."""

    width: int
    height: int
    dim: int
    fmt: str
    bits: int
    passes: tuple[str, ...]
    tiled: bool
    in_flight: int
    engine: int  # full-frame float32 passes (twice when tiled: the tiles' arrays and the stitched frame)
    tiles: int  # device buffers + host tiles
    writer: int  # the writer's arrays, the encoded file in memory, OIIO's allowance
    file: int  # of which the encoded file (uncompressed bound)
    rows: int | None = None  # streamed: the rows of one strip (the passes and the writer hold one strip)
    finish: int = 0  # what the finishing steps hold (engine.finish; streamed: their aprons, engine.finish_stream)
    inputs: tuple[str, ...] = ()  # passes rendered beside ``passes`` for the finishing steps
    finish_rule: tuple[float, int] = (0.0, 0)  # ``finish`` as bytes a pixel and fixed bytes, for other sizes
    adaptive: int = 0  # adaptive sampling's state (adaptive_bytes; 0: the fixed grid)

    @property
    def peak(self) -> int:
        # adaptive sampling's state is gone (its buffers released) before the writer starts; it has no tiles
        return self.engine + self.finish + max(self.tiles + self.writer, self.adaptive)

    @property
    def required(self) -> int:
        """The peak with the safety margin: x 1.1 + 384 MiB."""
        return math.ceil(self.peak * MEMORY_FACTOR + MEMORY_SLACK)

    @property
    def label(self) -> str:
        how = " tiled" if self.tiled else f" streamed in strips of {self.rows} rows" if self.rows else ""
        return f"{self.width}x{self.height} {self.fmt.upper()}{how}"

    def parts(self) -> str:
        apron = f", the finishing's aprons {human(self.finish)}" if self.finish else ""
        rounds = f", adaptive sampling's state {human(self.adaptive)}" if self.adaptive else ""
        return (f"passes {human(self.engine)}, tile buffers {human(self.tiles)}, writer {human(self.writer)}"
                f"{apron}{rounds}")

    def describe(self) -> str:
        return (f"{self.label} ({', '.join(self.passes)}): {self.parts()} (file up to {human(self.file)}); "
                f"peak about {human(self.peak)}, {human(self.required)} with the margin")


def adaptive_bytes(width: int, height: int, rendered: tuple[str, ...]) -> int:
    """What adaptive sampling holds while it renders a ``width`` x ``height`` region with the passes
    ``rendered`` (the constants above; the region grows by a one-pixel apron on every side)."""
    data = [p for p in ADAPTIVE_DATA if p in rendered]
    if data and "distance" not in data:  # the nearest hit is chosen by ray distance
        data.append("distance")
    words = ADAPTIVE_WORDS + 1  # + the host's sample counts
    if "RGBA" in rendered:
        words += 2 * 3
    if "beauty" in rendered or "background" in rendered:
        words += ADAPTIVE_SUMS
    channels = sum(PASS_CHANNELS[p] for p in data)
    largest = max((PASS_CHANNELS[p] for p in data), default=0)
    return ((width + 2) * (height + 2) * (words + channels + largest) + ADAPTIVE_CHUNK * channels) * 4


def render_memory(width: int, height: int, dim: int, passes: tuple[str, ...] | None = None, fmt: str = "exr",
                  bits: int | None = None, tiled: bool = False, *, in_flight: int = 1, inputs: tuple[str, ...] = (),
                  finish: tuple[float, int] = (0.0, 0), adaptive: bool = False) -> MemoryEstimate:
    """The memory one render and write of a ``width`` x ``height`` frame needs (module docstring).

    ``fmt``: exr, png, tif(f), jp(e)g, with or without a dot; ``passes`` None: what a still renders
    for the format (EXR every pass of ``dim``, the others the beauty only); ``tiled``: a ``--tiles``
    still; ``in_flight``: frames whose passes are held at once (a sequence on the serial executor
    writes one frame while rendering the next: 2); ``inputs``: passes the engine renders beside them for
    the finishing steps (``engine.finish.with_inputs``), ``finish``: what those steps hold, as (bytes a
    pixel, fixed bytes) (``engine.finish.held_bytes``); ``adaptive``: a 3D/4D scene with render.noise > 0
    (its state for the whole frame, tiled or not: a bound, since tiles hold only theirs; an EXR also takes
    the samples pass)."""
    family = _FORMATS.get(fmt.lower().lstrip("."))
    if family is None:
        raise ValueError(f"unknown image format {fmt!r}; one of {', '.join(_FORMATS)}")
    fmt = family
    bits = bits or _DEFAULT_BITS[fmt]
    adaptive = adaptive and dim >= 3
    every = ALL_PASSES[dim] + (("samples",) if adaptive else ())
    passes = tuple(dict.fromkeys(passes if passes is not None else every if fmt == "exr" else ("RGBA",)))
    width, height = int(width), int(height)
    px, ch = width * height, sum(PASS_CHANNELS.get(p, 1) for p in passes)  # "samples" (adaptive EXR): 1
    names = tuple(dict.fromkeys(passes + tuple(inputs)))  # what the engine renders
    rendered = sum(PASS_CHANNELS.get(p, 1) for p in names)
    engine = px * rendered * 4 * (in_flight + (1 if tiled else 0))
    tiles = 0 if adaptive else 2 * min(TILE[0], width) * min(TILE[1], height) * rendered * 4
    if fmt == "exr":  # one float32 array of every channel; the file: RGBA half (or float) + float data
        pixels, file = px * ch * 4, px * (4 * bits // 8 + (ch - 4) * 4)
    elif fmt == "jpeg":
        pixels, file = px * JPEG_BYTES, px * 3
    else:  # the integer image + one row strip's float64 temporaries
        strip = min(height, max(1, STRIP_PIXELS // max(width, 1))) * width
        pixels, file = px * 4 * bits // 8 + strip * STRIP_BYTES, px * 4 * bits // 8
    rounds = adaptive_bytes(width, height, names) if adaptive else 0
    return MemoryEstimate(width, height, dim, fmt, bits, passes, tiled, in_flight, engine, tiles,
                          pixels + file + OIIO_ALLOWANCE, file, finish=int(finish[0] * px + finish[1]),
                          inputs=tuple(inputs), finish_rule=finish, adaptive=rounds)


STREAM_STRIP_BYTES = 256 * MiB  # a streamed still's passes a strip: launches stay long, memory stays small


def streamed_memory(width: int, height: int, dim: int, passes: tuple[str, ...] | None = None, fmt: str = "exr",
                    bits: int | None = None, rows: int | None = None, finish: int = 0,
                    inputs: tuple[str, ...] = (), adaptive: bool = False) -> MemoryEstimate:
    """The memory of a still rendered and written in strips of ``rows`` rows (default: as many as
    STREAM_STRIP_BYTES of passes hold): a strip's passes (and ``inputs``, what its finishing reads), its tile
    buffers, the writer's strip (the file goes to disk as it is encoded), and ``finish``, the rows its
    finishing steps hold; ``adaptive``: adaptive sampling's state for a strip. EXR, PNG and TIFF stream;
    JPEG does not (render_memory)."""
    whole = render_memory(width, height, dim, passes, fmt, bits, adaptive=adaptive)
    if whole.fmt == "jpeg":
        raise ValueError("a JPEG is not written in strips")
    width, height = int(width), int(height)
    names = tuple(dict.fromkeys(whole.passes + tuple(inputs)))
    ch = sum(PASS_CHANNELS.get(p, 1) for p in names)
    if rows is None:
        rows = STREAM_STRIP_BYTES // max(1, width * ch * 4)
    rows = max(1, min(int(rows), height))
    px = width * rows
    engine = px * ch * 4
    tiles = 0 if whole.adaptive else 2 * min(TILE[0], width) * min(TILE[1], rows) * ch * 4
    if whole.fmt == "exr":
        pixels = px * ch * 4
    else:
        strip = min(rows, max(1, STRIP_PIXELS // max(width, 1))) * width
        pixels = px * 4 * whole.bits // 8 + strip * STRIP_BYTES
    rounds = adaptive_bytes(width, rows, names) if whole.adaptive else 0
    return MemoryEstimate(width, height, dim, whole.fmt, whole.bits, whole.passes, False, 1, engine, tiles,
                          pixels + OIIO_ALLOWANCE, 0, rows, int(finish), adaptive=rounds)


def _read(path) -> str | None:
    try:
        with open(path) as handle:
            return handle.read()
    except OSError:
        return None


def _field_kib(text: str | None, name: str) -> int | None:
    """A 'Name:   123 kB' field of /proc/meminfo or /proc/self/status, in bytes."""
    for line in (text or "").splitlines():
        key, _, value = line.partition(":")
        if key == name and value.split():
            return int(value.split()[0]) * 1024
    return None


def _number(path) -> int | None:
    text = (_read(path) or "").strip()
    return int(text) if text.isdigit() else None  # 'max' (v2) and missing files: no limit


def memory_limits() -> dict[str, int]:
    """What each probe lets this process use, in bytes, for the probes this system has."""
    out = {}
    available = _field_kib(_read(PROC_MEMINFO), "MemAvailable")
    if available is not None:
        out["MemAvailable"] = available
    root = Path(CGROUP_ROOT)
    for line in (_read(PROC_CGROUP) or "").splitlines():  # v2: '0::/path'; every ancestor's limit counts
        if line.startswith("0::"):
            folder = root / line[3:].strip().lstrip("/")
            for level in (folder, *folder.parents):
                limit, used = _number(level / "memory.max"), _number(level / "memory.current")
                if limit is not None:
                    out["cgroup memory.max"] = min(out.get("cgroup memory.max", limit), limit - (used or 0))
                if level == root:
                    break
    limit = _number(root / "memory" / "memory.limit_in_bytes")  # v1; ~2^63 means unlimited
    if limit is not None and limit < 1 << 60:
        out["cgroup memory.limit_in_bytes"] = limit - (_number(root / "memory" / "memory.usage_in_bytes") or 0)
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        out["RLIMIT_AS"] = soft - (_field_kib(_read(PROC_STATUS), "VmSize") or 0)
    return {k: max(v, 0) for k, v in out.items()}


def available_memory() -> int:
    """The bytes this process may still use: the smallest of MemAvailable, the cgroup's limit less
    its usage, and the address-space rlimit less the current VmSize (missing probes are skipped)."""
    limits = memory_limits()
    if limits:
        return min(limits.values())
    try:  # not Linux: the free physical pages
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover
        return 1 << 62


def _largest_fitting(e: MemoryEstimate, available: int) -> tuple[int, int] | None:
    """The largest size of the same aspect ratio whose render fits, or None."""
    def at(s):
        return max(1, int(e.width * s)), max(1, int(e.height * s))

    def fits(s):
        other = render_memory(*at(s), e.dim, e.passes, e.fmt, e.bits, e.tiled, in_flight=e.in_flight,
                              inputs=e.inputs, finish=e.finish_rule, adaptive=e.adaptive > 0)
        return other.required <= available

    lo, hi = 0.0, 1.0
    if not fits(1e-9):
        return None
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return at(lo)


def check_memory(estimate: MemoryEstimate, *, available: int | None = None, what: str) -> None:
    """Refuse (NotEnoughMemory) when the estimate's peak x 1.1 + 384 MiB exceeds what this process
    may use (``available``, else :func:`available_memory`); ``what`` names the output in the message.
    The advice names only what lowers the peak in today's code."""
    available = available_memory() if available is None else int(available)
    e = estimate
    if e.required <= available:
        return
    size = _largest_fitting(e, available)
    if size is None:
        advice = ["Even a tiny frame does not fit: free memory or raise the limit"]
    else:
        advice = [f"Render a smaller size (about --size {size[0]}x{size[1]} fits)"]
    if (e.fmt == "exr" and len(e.passes) > 1) or e.fmt == "jpeg":
        png = render_memory(e.width, e.height, e.dim, ("RGBA",), "png", 8, e.tiled, adaptive=e.adaptive > 0)
        why = "they hold only the beauty" if e.fmt == "exr" else "they convert in strips, JPEG the whole frame"
        verdict = "fits" if png.required <= available else "still too much"
        advice.append(f"write a PNG or TIFF instead ({why}; a PNG needs {human(png.peak)}, {verdict})")
    if size is not None:
        advice.append("or free memory / raise the limit")
    if e.tiled:
        untiled = render_memory(e.width, e.height, e.dim, e.passes, e.fmt, e.bits, False, adaptive=e.adaptive > 0)
        tiles = (f"Drop --tiles: this process stitches the tiles into full-frame passes while still holding the "
                 f"tiles, with a farm too, so it holds the passes twice (untiled: {human(untiled.peak)}).")
    else:
        tiled = render_memory(e.width, e.height, e.dim, e.passes, e.fmt, e.bits, True, adaptive=e.adaptive > 0)
        tiles = (f"--tiles does not help, even with a farm: this process stitches the tiles into full-frame passes "
                 f"before writing, which raises its peak to {human(tiled.peak)}.")
    raise NotEnoughMemory(
        f"{what}: a {e.label} render needs about {human(e.peak)} ({e.parts()}), {human(e.required)} with the "
        f"{_margin(MEMORY_FACTOR, MEMORY_SLACK)} margin, and this process can use about {human(available)}. "
        f"{', '.join(advice)}. {tiles}")


# ------------------------------------------------------------------------------------ calibration

def calibrate(scene: str = "animations/paper/fig3c.toml", size: str = "2560x1440") -> None:
    """Measure the peak RSS of real renders (each a child: os.wait4 gives its own ru_maxrss) and
    print them beside the estimates (the module docstring quotes a run)."""
    import subprocess
    import sys

    def peak(out: str, at: str) -> float:
        cmd = [sys.executable, "-m", "clbox", "render", scene, "--size", at, "-o", out]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode:
            raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode})")
        return usage.ru_maxrss * 1024.0

    with tempfile.TemporaryDirectory() as tmp:
        base = peak(f"{tmp}/b.exr", "16x16")
        print(f"{size}: baseline (16x16 render) {human(base)}")
        w, h = (int(v) for v in size.split("x"))
        for name in ("x.exr", "x.png"):
            rss = peak(f"{tmp}/{name}", size)
            e = render_memory(w, h, 3, None, name[2:])
            file = os.path.getsize(f"{tmp}/{name}")
            print(f"{name}: peak RSS {human(rss)}, {human(rss - base)} over the baseline (+ the {human(file)} "
                  f"file in a memfd); estimate {human(e.peak)} ({e.peak / (rss - base):.2f}x)")


if __name__ == "__main__":
    calibrate()
