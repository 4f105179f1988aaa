"""How long a job will take, measured rather than guessed: `clbox animate --dry-run`'s estimate.

Render time per frame is, to a good approximation (docs/performance.md, measured by
scripts/cost_model.py), the cost of one ray (or 2D orbit) times pixels times AA samples; the cost of
a ray depends on everything else (iterations, march steps, the shape, how much of the view is solid),
and that changes along an animation. So the estimate renders a few probe frames spread over the job,
each only in a quarter of the image (the diagonal cells of a 4x4 grid, at full resolution: lower
resolutions make neighbouring rays less alike, which slows the SIMD packets and would overestimate),
with one sample per pixel, after one warm-up render that builds the kernel, and scales each probe's
kernel time per sample to the whole frame; frames between probes take the linear interpolation of
their neighbours' costs. Added: the renderer's host time (a fixed part per call, the probes' median,
and the decode of the read-back, timed at the frame's size). Writing a frame (a frame-sized image in
the job's format) is measured once; as the serial executor writes frame N while N+1 renders, a frame
costs the larger of the two. Against real renders of the shipped animations: within about 15% for
jobs over a few seconds (docs/performance.md).
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Estimate:
    frames: int
    width: int
    height: int
    aa: int
    probe_pixels: tuple[int, int]       # pixels rendered per probe, pixels of a frame
    probe_frames: list[int]
    ns_per_sample: list[float]          # kernel nanoseconds per pixel sample at each probe frame
    write_seconds: float                # per full-size frame (overlapped with the next frame's render)
    build_seconds: float
    total_seconds: float
    per_frame: list[float] = field(default_factory=list)
    host_seconds: float = 0.0           # render() time outside the kernel per full frame (launch, decode)

    def line(self) -> str:
        probes = ", ".join(f"{i}: {ns:.0f}" for i, ns in zip(self.probe_frames, self.ns_per_sample))
        return (f"estimate: {self.frames} frames of {self.width}x{self.height}, aa {self.aa}: "
                f"about {_duration(self.total_seconds)} on this machine with the serial executor "
                f"({_duration(self.total_seconds / max(self.frames, 1))} a frame; measured on "
                f"{self.probe_pixels[0]} of {self.probe_pixels[1]} pixels, ns per sample at frame {probes}; "
                f"kernel build {self.build_seconds:.2f} s)")

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("frames", "width", "height", "aa", "probe_pixels", "probe_frames",
                                              "ns_per_sample", "write_seconds", "build_seconds",
                                              "total_seconds")}


def _duration(s: float) -> str:
    if s < 60:
        return f"{s:.2g} s" if s < 10 else f"{s:.0f} s"
    if s < 3600:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


def _probe_indices(indices: list[int], probes: int) -> list[int]:
    if len(indices) <= probes:
        return list(indices)
    picks = np.linspace(0, len(indices) - 1, probes).round().astype(int)
    return sorted({indices[k] for k in picks})


def _probe_cells(W: int, H: int) -> list[tuple[int, int, int, int]]:
    """The diagonal cells of a 4x4 grid: one in each row and column, two in the middle of the view
    (where the subject usually is) and two in its corners; a quarter of the pixels."""
    xs = [W * k // 4 for k in range(5)]
    ys = [H * k // 4 for k in range(5)]
    cells = []
    for row, col in enumerate((0, 1, 2, 3)):
        w, h = xs[col + 1] - xs[col], ys[row + 1] - ys[row]
        if w > 0 and h > 0:
            cells.append((xs[col], ys[row], w, h))
    return cells or [(0, 0, W, H)]


def estimate_job(anim, indices: list[int], extra: dict | None = None, *, renderer=None, settings=None,
                 suffix: str = ".png", probes: int = 3) -> Estimate:
    """Estimate the serial render time of ``indices`` of ``anim`` (see the module docstring)."""
    from ..farm.tasks import renderer_for
    from ..output import write_image

    r = renderer or renderer_for(settings)
    passes = None if suffix.lower() == ".exr" else ("RGBA",)
    first = anim.scene_at(indices[0], extra)
    W, H, aa = int(first.render.width), int(first.render.height), int(first.render.aa)
    cells = _probe_cells(W, H)
    probe_px = sum(w * h for _, _, w, h in cells)

    host: list[float] = []

    def probe_seconds(i) -> float:
        scene = anim.scene_at(i, {**(extra or {}), "render.aa": 1})
        frames = [r.render(scene, passes=passes, region=c) for c in cells]
        host.extend(f.meta["wall_seconds"] - f.seconds for f in frames)
        return sum(f.seconds for f in frames)

    t0 = time.perf_counter()
    warm = r.render(anim.scene_at(indices[0], {**(extra or {}), "render.aa": 1}), passes=passes,
                    region=cells[0])  # builds the kernel; not timed as a frame
    build = max(0.0, time.perf_counter() - t0 - warm.seconds)
    chosen = _probe_indices(indices, probes)
    costs = [probe_seconds(i) / probe_px for i in chosen]
    with tempfile.TemporaryDirectory(prefix="clbox-estimate-") as tmp:
        frame = {p: np.resize(a, (H, W) + a.shape[2:]) for p, a in warm.passes.items()}  # frame-sized
        times = []
        for k in range(2):  # the first write also loads the format's plugin
            t0 = time.perf_counter()
            write_image(Path(tmp) / f"probe{k}{suffix}", frame, {"estimate": True})
            times.append(time.perf_counter() - t0)
        write = times[-1]
    # host time of a frame: a fixed part per render() call (parameters, launches; the probes' median)
    # and the read-back's decode to linear light, timed here at the frame's size
    from ..output.colour import srgb_decode

    t0 = time.perf_counter()
    srgb_decode(np.full((H, W, 3), 0.5, np.float32))
    decode = time.perf_counter() - t0
    fixed = float(np.median(host))
    per_frame = []
    for i in indices:
        s = anim.scene_at(i, extra).render  # sizes may be animated
        px = s.width * s.height
        compute = float(np.interp(i, chosen, costs)) * px * s.aa * s.aa + fixed + decode * px / (W * H)
        # the serial executor writes frame N while frame N+1 renders: the slower of the two sets the pace
        per_frame.append(max(compute, write * px / (W * H)))
    return Estimate(len(indices), W, H, aa, (probe_px, W * H), chosen, [c * 1e9 for c in costs], write, build,
                    build + sum(per_frame), host_seconds=fixed + decode, per_frame=per_frame)
