"""Rendering a Scene into float32 passes, tile by tile, on the OpenCL device.

RGBA: the kernel computes the reference's DISPLAY colour (after tone map, contrast/saturation/brightness
and 1/gamma) in [0, 1]; it is returned decoded to LINEAR light with the exact sRGB curve, so an image
writer that re-encodes sRGB shows exactly the reference's display values. Alpha is 1 everywhere: the
background (including ray misses) is part of the picture.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import RenderError, SceneError
from ..scene.model import Scene
from . import program as prog_mod
from .program import PASSES_2D, PASSES_3D, EngineProgram

try:  # another module owns the colour transforms; fall back to the same exact curve
    from ..output.colour import srgb_decode as _srgb_decode_impl
except ImportError:  # pragma: no cover
    _srgb_decode_impl = None

DEFAULT_TILE = 256
_PASS_BITS_2D = {"RGBA": 1, "iterations": 2}
_PASS_BITS_3D = {"RGBA": 1, "Z": 2, "N": 4, "steps": 8, "trap": 16}
_PASS_CHANNELS = {"RGBA": 4, "iterations": 1, "Z": 1, "N": 3, "steps": 1, "trap": 4}


def _srgb_decode(x: np.ndarray) -> np.ndarray:
    """sRGB-encoded [0, 1] -> linear (IEC 61966-2-1), float32."""
    if _srgb_decode_impl is not None:
        return _srgb_decode_impl(x)
    x = np.clip(np.nan_to_num(np.asarray(x, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4).astype(np.float32)


@dataclass
class Frame:
    """One rendered frame: float32 passes, the program's sha256 and the kernels' wall time."""

    passes: dict[str, np.ndarray]
    kernel_hash: str
    seconds: float
    scene: Scene | None = None
    tiles: int = 1
    device: str = ""
    meta: dict = field(default_factory=dict)


def validate_scene(scene: Scene) -> None:
    """Checks the engine relies on (the loader checks files more thoroughly)."""
    f, r = scene.fractal, scene.render
    if f.dim not in (2, 3, 4):
        raise SceneError(f"fractal.dim must be 2, 3 or 4, got {f.dim!r}")
    if f.kind not in ("mandelbox", "juliabox"):
        raise SceneError(f"fractal.kind must be \"mandelbox\" or \"juliabox\", got {f.kind!r}")
    for name in ("julia", "shape_center", "min_center"):
        v = getattr(f, name)
        if len(v) not in (f.dim, 3):
            raise SceneError(f"fractal.{name} needs {f.dim} components for a {f.dim}D scene, got {len(v)}")
    if r.precision not in ("float", "double"):
        raise SceneError(f"render.precision must be \"float\" or \"double\", got {r.precision!r}")
    if scene.shading.tone not in prog_mod.TONES:
        raise SceneError(f"shading.tone must be one of {', '.join(prog_mod.TONES)}, got {scene.shading.tone!r}")
    for name, lo in (("width", 1), ("height", 1), ("aa", 1), ("max_steps", 1)):
        if int(getattr(r, name)) < lo:
            raise SceneError(f"render.{name} must be at least {lo}, got {getattr(r, name)}")
    if f.iterations < 1:
        raise SceneError(f"fractal.iterations must be at least 1, got {f.iterations}")
    if f.bailout <= 0:
        raise SceneError(f"fractal.bailout must be positive, got {f.bailout}")
    if scene.shading2d.coloring not in (0, 1, 2):
        raise SceneError(f"shading2d.coloring must be 0, 1 or 2, got {scene.shading2d.coloring}")


class Renderer:
    """Holds one OpenCL runtime; programs are built once per structure (``builds`` counts them)."""

    def __init__(self, device: str | None = None, *, tile_size: int | tuple[int, int] = DEFAULT_TILE):
        from ..runtime import get_runtime

        self.runtime = get_runtime(device)
        self.tile_size = (tile_size, tile_size) if isinstance(tile_size, int) else tuple(tile_size)
        if min(self.tile_size) < 1:
            raise RenderError(f"tile size must be positive, got {tile_size}")

    @property
    def builds(self) -> int:
        return self.runtime.builds

    def describe(self) -> str:
        """The OpenCL platform and device, for logs and image metadata."""
        return self.runtime.describe()

    # -- programs -------------------------------------------------------------------------------
    def program(self, scene: Scene) -> tuple[EngineProgram, object]:
        """The EngineProgram (with this scene's slot layout) and the built OpenCL program."""
        validate_scene(scene)
        if scene.render.precision == "double" and not self.runtime.has_fp64:
            raise RenderError(f"render.precision = \"double\" needs a device with fp64 (cl_khr_fp64); "
                              f"{self.runtime.describe()} has none: use precision = \"float\"")
        ep = prog_mod.build_source(scene)
        built = self.runtime.build(ep.source, ep.options, save_as=f"render{ep.structure.dim}d")
        return ep, built

    def parameters(self, scene: Scene) -> np.ndarray:
        ep, _ = self.program(scene)
        return prog_mod.fill_values(ep, scene, self._dtype(scene))

    @staticmethod
    def _dtype(scene: Scene):
        return np.float64 if scene.render.precision == "double" else np.float32

    # -- rendering ------------------------------------------------------------------------------
    def render(self, scene: Scene, passes: tuple[str, ...] | None = None,
               progress: Callable[[int, int], None] | None = None) -> Frame:
        import pyopencl as cl

        ep, built = self.program(scene)
        dim = scene.fractal.dim
        known = PASSES_2D if dim == 2 else PASSES_3D
        bits = _PASS_BITS_2D if dim == 2 else _PASS_BITS_3D
        wanted = tuple(known) if passes is None else tuple(dict.fromkeys(passes))
        unknown = [p for p in wanted if p not in known]
        if unknown or not wanted:
            raise RenderError(f"unknown pass {unknown[0]!r} for a {dim}D scene; passes are {', '.join(known)}"
                              if unknown else "no passes requested")
        mask = 0
        for p in wanted:
            mask |= bits[p]
        W, H = int(scene.render.width), int(scene.render.height)
        values = prog_mod.fill_values(ep, scene, self._dtype(scene))
        rt = self.runtime
        kernel = rt.kernel(built, ep.kernel_name)
        ctx, queue = rt.context, rt.queue
        mf = cl.mem_flags
        p_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=values)
        tw_max, th_max = min(self.tile_size[0], W), min(self.tile_size[1], H)
        tile_px = tw_max * th_max
        order = PASSES_2D if dim == 2 else PASSES_3D
        dev_bufs, host_tiles, out = [], {}, {}
        dummy = cl.Buffer(ctx, mf.WRITE_ONLY, 16)
        for p in order:
            ch = _PASS_CHANNELS[p]
            if p in wanted:
                dev_bufs.append(cl.Buffer(ctx, mf.WRITE_ONLY, tile_px * ch * 4))
                host_tiles[p] = np.empty(tile_px * ch, dtype=np.float32)
                out[p] = np.empty((H, W, ch) if ch > 1 else (H, W), dtype=np.float32)
            else:
                dev_bufs.append(dummy)
        tiles = [(x0, y0) for y0 in range(0, H, th_max) for x0 in range(0, W, tw_max)]
        seconds = 0.0
        for k, (x0, y0) in enumerate(tiles):
            tw, th = min(tw_max, W - x0), min(th_max, H - y0)
            t0 = time.perf_counter()
            kernel(queue, (tw, th), None, p_buf, np.int32(x0), np.int32(y0), np.int32(tw), np.int32(th),
                   np.int32(W), np.int32(H), np.int32(mask), *dev_bufs).wait()
            seconds += time.perf_counter() - t0
            for p, buf in zip(order, dev_bufs):
                if p not in wanted:
                    continue
                ch = _PASS_CHANNELS[p]
                host = host_tiles[p][:tw * th * ch]
                cl.enqueue_copy(queue, host, buf, wait_for=None, is_blocking=True)
                block = host.reshape((th, tw, ch) if ch > 1 else (th, tw))
                if p == "RGBA":
                    out[p][y0:y0 + th, x0:x0 + tw, :3] = _srgb_decode(block[..., :3])
                    out[p][y0:y0 + th, x0:x0 + tw, 3] = block[..., 3]
                else:
                    out[p][y0:y0 + th, x0:x0 + tw] = block
            if progress is not None:
                progress(k + 1, len(tiles))
        queue.finish()
        return Frame(out, ep.kernel_hash, seconds, scene, len(tiles), rt.describe(),
                     {"structure": ep.structure, "passes": wanted})

    def de_points(self, scene: Scene, points: np.ndarray) -> np.ndarray:
        """Raw DE (no fudge), escape iteration and trap at (N, 3) points of the 3D view space (4D: lifted
        through the slice): an (N, 6) array (de, iterations, trap x, y, z, |P|^2). For tests/debugging."""
        import pyopencl as cl

        if scene.fractal.dim == 2:
            raise RenderError("de_points is for 3D and 4D scenes")
        ep, built = self.program(scene)
        dtype = self._dtype(scene)
        values = prog_mod.fill_values(ep, scene, dtype)
        pts = np.ascontiguousarray(points, dtype=dtype).reshape(-1, 3)
        n = len(pts)
        rt = self.runtime
        kernel = rt.kernel(built, "clbox_de_points")
        mf = cl.mem_flags
        pts_buf = cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=pts if n else np.zeros(3, dtype))
        p_buf = cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=values)
        out = np.empty(max(n, 1) * 6, dtype=dtype)
        o_buf = cl.Buffer(rt.context, mf.WRITE_ONLY, out.nbytes)
        kernel(rt.queue, (max(n, 1),), None, pts_buf, o_buf, p_buf, np.int32(n))
        cl.enqueue_copy(rt.queue, out, o_buf)
        return out.reshape(-1, 6)[:n].astype(np.float64)


def render_scene(scene: Scene, **kw) -> Frame:
    """Render with a fresh Renderer on the default (or ``device=``) device."""
    device = kw.pop("device", None)
    return Renderer(device).render(scene, **kw)
