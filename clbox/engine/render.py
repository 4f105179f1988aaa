"""Rendering a Scene into float32 passes, tile by tile, on the OpenCL device.

RGBA is the picture as display outputs show it: the kernel computes the reference's DISPLAY colour (after
tone map, contrast/saturation/brightness and 1/gamma, "the reference look") in [0, 1]; it is returned
decoded to LINEAR light with the exact sRGB curve, so an image writer that re-encodes sRGB shows exactly
the reference's display values, alpha 1 (the background is part of the picture). ``beauty`` (3D) is
the scene-linear light before any of that, premultiplied, its alpha the coverage of the set (0 where
every sample missed); ``background`` what the missing samples saw. EXR writes beauty as its RGBA.

Kernels: ``kernel="packet"`` (the default on CPU devices) renders packets of 8, 16 or 32 neighbouring
pixels per work-item in SIMD lanes; ``kernel="scalar"`` one pixel per work-item. Both run the same
arithmetic per pixel (see docs/performance.md for where the two can differ). Device buffers and host
tiles are kept between frames of the same size; programs are built once per structure (``builds``).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from ..config import Settings, SettingsError
from ..errors import RenderError
from ..output.colour import srgb_decode
from ..scene.model import Scene, check_values
from ..scene.stereo import STEREO_PACKED, eye_scene, stereo_eyes
from . import finish as finisher
from . import fudge
from . import program as prog_mod
from .adaptive import SAMPLES_PASS, render_adaptive
from .frame import PASS_CHANNELS, Frame
from .overstep import PASS as OVERSTEP_PASS
from .overstep import overstep_plane, overstep_share
from .preset import as_mandelbox
from .program import PASSES_2D, PASSES_3D, EngineProgram, KernelConfig
from .view import apply_view, scene_view

# (width, height) in pixels: a 640x360 frame in one launch. Each launch ends with a tail where one
# worker thread waits for the other's last packets; six 256x256 launches per 640x360 frame cost 2-19%
# (benchmark rows 3c/3d/5a). Device and host tile buffers: 1024*512*27 channels*4 bytes (every 3D
# pass), 54 MiB each; a PNG still asks for RGBA only (8 MiB).
DEFAULT_TILE = (1024, 512)
# Work-group sizes, in work-items (packets or pixels). Left to PoCL, large work-groups of packet
# work-items overflow its worker threads' stacks (a crash at 640x360 in one tile) and gain nothing.
LOCAL_SIZE = {"packet": (1, 1), "scalar": (8, 1)}
_PASS_BITS_2D = {"RGBA": 1, "iterations": 2}
_PASS_BITS_3D = {"RGBA": 1, "Z": 2, "N": 4, "steps": 8, "trap": 16, "beauty": 32, "background": 64, "distance": 128,
                 "P": 256, "albedo": 512}
_PASS_CHANNELS = PASS_CHANNELS


def _region(region: tuple[int, int, int, int] | None, W: int, H: int) -> tuple[int, int, int, int]:
    """The rectangle a render computes: ``region`` (x0, y0, w, h), checked to lie inside the image, or
    the whole W x H image."""
    rx, ry, rw, rh = region if region is not None else (0, 0, W, H)
    if min(rw, rh) < 1 or rx < 0 or ry < 0 or rx + rw > W or ry + rh > H:
        raise RenderError(f"region {(rx, ry, rw, rh)} is not inside the {W}x{H} image")
    return rx, ry, rw, rh


def validate_scene(scene: Scene) -> None:
    """The scene's values against the model's declared rules (a Scene built in Python has not been
    through the loader): one set of rules and messages, clbox.scene.model.check_values."""
    check_values(scene)


def device_lanes(device, precision: str = "float") -> int:
    """The packet width for a device: two of its preferred vectors of lanes, whose independent
    dependency chains the core interleaves (the fold loop is latency-bound): 32 float lanes where it
    prefers 16-wide float vectors (AVX-512), 16 where it prefers 8 (AVX2); doubles 8 where it prefers
    4 or more, else 4.
    Measured on AVX-512 (docs/performance.md): 32 lanes 8x4 against 16 lanes 4x4, +53% Fig. 3c,
    +57% Fig. 3d, +14% Fig. 5a, +20-35% with full shading. On AVX2 (2026-12-22, 640x360, the scenes'
    own shading, medians of 3 interleaved): 16 lanes against 8, Fig. 3c 1.16x, 3d 1.15x, 4b 1.18x, 5a
    1.02x, 1a 0.97x, 1b 1.27x, 2b (2D) 1.35x; 32 lanes 0.91-1.15x; doubles 8 against 4, 1.14-1.19x."""
    try:
        if precision == "double":
            return 8 if int(device.preferred_vector_width_double) >= 4 else 4
        width = int(device.preferred_vector_width_float)
        return 32 if width >= 16 else 16 if width >= 8 else 8
    except Exception:  # pragma: no cover - an exotic device without the query
        return 8


def _is_cpu(device) -> bool:
    try:
        import pyopencl as cl

        return bool(device.type & cl.device_type.CPU)
    except Exception:  # pragma: no cover
        return True


def _pow_bound(scene: Scene) -> bool:
    """Whether a radial function is dominated by pow calls (pnorm: one per axis per fold iteration).
    Library calls clobber every vector register, so 32 lanes spill twice the state around each and
    run such a fold 4-18% slower than 16 lanes (sphere_to_cube, docs/performance.md); every other
    shape measured, transcendental ones included (supershape), is faster at 32."""
    st = prog_mod.structure_of(scene)
    return "pnorm[" in st.shape_sig or "pnorm[" in st.min_shape_sig


class Renderer:
    """Holds one OpenCL runtime; programs are built once per structure (``builds`` counts them).

    kernel: "packet" (SIMD packets of neighbouring pixels; the default on CPU devices) or "scalar" (one
    pixel per work-item; the default elsewhere). lanes: 4, 8, 16 or 32 (float only; default: chosen from the device);
    packet: the packet's (width, height) in pixels (default ``program.DEFAULT_PACKET``); normal:
    "central" (6-tap, the reference) or "tetra" (4-tap)."""

    def __init__(self, device: str | None = None, *, settings: Settings | None = None,
                 tile_size: int | tuple[int, int] = DEFAULT_TILE, kernel: str | None = None,
                 lanes: int | None = None, packet: tuple[int, int] | None = None, normal: str = "central",
                 count: bool = False, local_size: tuple[int, int] | None = None):
        from ..runtime import get_runtime

        # explicit arguments beat the settings object, which the CLI builds from flags and CLBOX_*
        try:
            settings = (settings or Settings()).with_(device=device, kernel=kernel, lanes=lanes)
        except SettingsError as err:
            raise RenderError(str(err)) from None
        self.settings = settings
        self.runtime = get_runtime(settings.device)
        self.tile_size = (tile_size, tile_size) if isinstance(tile_size, int) else tuple(tile_size)
        if min(self.tile_size) < 1:
            raise RenderError(f"tile size must be positive, got {tile_size}")
        kernel = settings.kernel or ("packet" if _is_cpu(self.runtime.device) else "scalar")
        if kernel not in prog_mod.KERNELS:
            raise RenderError(f"kernel must be one of {', '.join(prog_mod.KERNELS)}, got {kernel!r}")
        self.kernel = kernel
        self._lanes, self._packet, self._normal, self._count = settings.lanes, packet, normal, count
        for precision in ("float", "double"):  # validate the options now, not at the first frame
            self.config(precision)
        self.local_size = tuple(local_size or LOCAL_SIZE[kernel])
        self._bufs: dict = {}
        self.last_counts: dict | None = None
        # render.fudge = "auto" measures each frame's scene with its camera (a frame renders the same in any
        # order or process); an interactive view sets False to measure once per fractal, not per move
        self.auto_camera = True

    def config(self, precision: str = "float", scene: Scene | None = None) -> KernelConfig:
        """The kernel configuration this renderer uses for a precision (and, given one, a scene: the
        device's 32 lanes become 16 for a pow-bound shape unless lanes were asked for)."""
        if self.kernel == "scalar":
            return KernelConfig("scalar", normal=self._normal, count=self._count)
        lanes = self._lanes or device_lanes(self.runtime.device, precision)
        packet = self._packet
        if lanes == 32 and (precision == "double"  # the 32-lane build is float only (two float16 halves)
                            or (self._lanes is None and scene is not None and _pow_bound(scene))):
            lanes, packet = 16, None
        return prog_mod.packet_config(lanes, packet, normal=self._normal, count=self._count)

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
        ep = prog_mod.build_source(scene, config=self.config(scene.render.precision, scene))
        built = self.runtime.build(ep.source, ep.options, save_as=f"render{ep.structure.dim}d")
        return ep, built

    def parameters(self, scene: Scene) -> np.ndarray:
        ep, _ = self.program(scene)
        return prog_mod.fill_values(ep, scene, self._dtype(scene))

    @staticmethod
    def _dtype(scene: Scene):
        return np.float64 if scene.render.precision == "double" else np.float32

    # -- rendering ------------------------------------------------------------------------------
    def _buffers(self, dtype, n_values: int, tile_px: int, wanted: tuple[str, ...], order, n_counts: int):
        """Device buffers and host tiles for this frame geometry, reused across frames."""
        import pyopencl as cl

        key = (np.dtype(dtype).str, n_values, tile_px, wanted, tuple(order), n_counts)
        got = self._bufs.get(key)
        if got is not None:
            return got
        ctx, mf = self.runtime.context, cl.mem_flags
        if len(self._bufs) > 8:  # a long session of varied sizes: keep the memory bounded
            self._bufs.clear()
        p_buf = cl.Buffer(ctx, mf.READ_ONLY, max(n_values, 1) * np.dtype(dtype).itemsize)
        dummy = cl.Buffer(ctx, mf.WRITE_ONLY, 16)
        dev_bufs, host_tiles = [], {}
        for p in order:
            ch = _PASS_CHANNELS[p]
            if p in wanted:
                dev_bufs.append(cl.Buffer(ctx, mf.WRITE_ONLY, tile_px * ch * 4))
                host_tiles[p] = np.empty(tile_px * ch, dtype=np.float32)
            else:
                dev_bufs.append(dummy)
        counts = (cl.Buffer(ctx, mf.WRITE_ONLY, n_counts * 4), np.empty(n_counts, np.float32)) if n_counts else None
        got = self._bufs[key] = (p_buf, dummy, dev_bufs, host_tiles, counts)
        return got

    def render(self, scene: Scene, passes: tuple[str, ...] | None = None,
               progress: Callable[[int, int], None] | None = None,
               region: tuple[int, int, int, int] | None = None,
               times: Sequence[Scene] | None = None) -> Frame:
        """The scene's passes (float32, linear RGBA). ``region`` = (x0, y0, w, h): only that rectangle of
        the image, computed by the same kernel at the same image coordinates, so tiles rendered apart
        stitch into exactly the whole frame (the farm's tiled stills). ``times``: motion blur, the
        scene at each time stratum of the shutter (same structure, other values): the frame's aa x aa
        samples are shared among them in order, so it costs no extra samples. With an OpenColorIO
        ``output.view``, RGBA is that view of beauty + background. With ``render.denoise`` or
        ``shading.bloom``, a whole frame comes finished (denoised, with the raw beauty as ``noisy`` when
        beauty is asked for; the picture bloomed); a region comes with their inputs, to be finished once
        stitched (``finish.finish_passes``)."""
        scene = as_mandelbox(scene) or scene  # a formula that is the Mandelbox's pipeline: its kernel
        if times:
            times = [as_mandelbox(t) or t for t in times]
        scene, auto = fudge.resolve(scene, self)  # render.fudge = "auto": the factor measured for this scene
        if auto is not None and times:  # motion blur: every time stratum marches as the frame's scene does
            times = [fudge.resolved_like(t, scene) for t in times]
        if scene.fractal.dim >= 3 and scene.camera.stereo in STEREO_PACKED:
            frame = self._render_stereo(scene, passes, progress, region, times)
        else:
            frame = self._render_one(scene, passes, progress, region, times)
        if auto is not None:
            frame.meta["fudge_auto"] = auto.log()
        return frame

    def _render_one(self, scene: Scene, passes: tuple[str, ...] | None,
                    progress: Callable[[int, int], None] | None, region: tuple[int, int, int, int] | None,
                    times: Sequence[Scene] | None) -> Frame:
        t_start = time.perf_counter()
        ep, built = self.program(scene)
        dim = scene.fractal.dim
        adaptive = scene.render.noise > 0
        default = PASSES_2D if dim == 2 else PASSES_3D + ((SAMPLES_PASS,) if adaptive else ())
        known = default if dim == 2 else default + (OVERSTEP_PASS,)  # the overstep pass: on request
        bits = _PASS_BITS_2D if dim == 2 else {**_PASS_BITS_3D, SAMPLES_PASS: 0, OVERSTEP_PASS: 0}
        wanted = tuple(default) if passes is None else tuple(dict.fromkeys(passes))
        unknown = [p for p in wanted if p not in known]
        if unknown or not wanted:
            raise RenderError(f"unknown pass {unknown[0]!r} for a {dim}D scene; passes are {', '.join(known)}"
                              if unknown else "no passes requested")
        W, H = int(scene.render.width), int(scene.render.height)
        rx, ry, rw, rh = _region(region, W, H)
        view = scene_view(scene) if "RGBA" in wanted else None
        # an OpenColorIO view: the kernels give the scene-linear light, the host the picture
        inner = wanted if view is None else tuple(dict.fromkeys(
            [p for p in wanted if p != "RGBA"] + ["beauty", "background"]))
        whole = (rx, ry, rw, rh) == (0, 0, W, H)
        finish = finisher.wanted(scene)  # denoise, bloom: steps that need the whole frame
        if finish:  # their inputs; a tile returns them for the job to finish the stitched frame
            inner = finisher.with_inputs(wanted, scene)
        if OVERSTEP_PASS in wanted:  # made from the hits' positions and distances
            inner = tuple(dict.fromkeys([p for p in inner if p != OVERSTEP_PASS] + ["P", "distance"]))
        mask = 0
        for p in inner:
            mask |= bits[p]
        if adaptive:
            frame = render_adaptive(self, scene, ep, built, inner, mask, (rx, ry, rw, rh), times, progress)
        else:
            frame = self._render_grid(scene, ep, built, inner, mask, (rx, ry, rw, rh), times, progress, t_start)
        over = None
        if dim >= 3 and "P" in frame.passes and "distance" in frame.passes:  # the frame's overstep share
            if OVERSTEP_PASS in wanted:
                over, frame.meta["overstep_share"] = overstep_plane(self, scene, frame.passes["P"],
                                                                    frame.passes["distance"])
            else:
                frame.meta["overstep_share"] = overstep_share(self, scene, frame.passes["P"],
                                                              frame.passes["distance"])
        if OVERSTEP_PASS in wanted:
            frame.passes = {p: v for p, v in frame.passes.items() if p in wanted or p not in ("P", "distance")}
        if finish and whole:
            t0 = time.perf_counter()
            frame.passes = finisher.finish_passes(scene, frame.passes, wanted)
            frame.meta["finish_seconds"] = time.perf_counter() - t0
        elif view is not None and not finish:
            frame.passes = apply_view(frame.passes, scene, view, wanted)
        if OVERSTEP_PASS in wanted and over is not None:
            frame.passes[OVERSTEP_PASS] = over
        frame.meta["passes"] = tuple(frame.passes)
        return frame

    def _render_stereo(self, scene: Scene, passes: tuple[str, ...] | None,
                       progress: Callable[[int, int], None] | None, region: tuple[int, int, int, int] | None,
                       times: Sequence[Scene] | None) -> Frame:
        """A packed stereo frame (camera.stereo "over-under" or "side-by-side"): each eye's part of the
        region rendered as that eye alone ("left"/"right" at the eye's size, in its own pixel coordinates:
        its sample hashes, cone tiles and adaptive neighbourhoods are the eye's, so a packed frame's half
        is the single-eye render bit for bit), placed in the frame. Denoising and bloom are per eye, once
        the whole frame is there (finish.finish_passes splits it), as a tiled render's job does it."""
        t_start = time.perf_counter()
        validate_scene(scene)
        W, H = int(scene.render.width), int(scene.render.height)
        rx, ry, rw, rh = _region(region, W, H)
        finish = finisher.wanted(scene)
        inner = passes
        if finish and passes is not None:
            inner = finisher.with_inputs(tuple(dict.fromkeys(passes)), scene)
        parts = []
        for name, (ex, ey, ew, eh) in stereo_eyes(scene):
            x0, y0 = max(rx, ex), max(ry, ey)
            x1, y1 = min(rx + rw, ex + ew), min(ry + rh, ey + eh)
            if x1 > x0 and y1 > y0:
                parts.append((name, (x0, y0, x1 - x0, y1 - y0), (x0 - ex, y0 - ey)))
        out: dict[str, np.ndarray] = {}
        frames = []
        for k, (name, (x0, y0, w, h), (lx, ly)) in enumerate(parts):
            def one(scn: Scene, _name=name) -> Scene:
                eye = eye_scene(scn, _name)
                return eye.replace(**{"render.denoise": False, "shading.bloom": 0.0}) if finish else eye

            step = None if progress is None else (lambda i, n, _k=k: progress(_k * n + i, len(parts) * n))
            sub = self.render(one(scene), passes=inner, progress=step, region=(lx, ly, w, h),
                              times=[one(t) for t in times] if times else times)
            frames.append(sub)
            for p, v in sub.passes.items():
                if p not in out:
                    out[p] = np.zeros((rh, rw) + v.shape[2:], dtype=v.dtype)
                out[p][y0 - ry:y0 - ry + h, x0 - rx:x0 - rx + w] = v
        first = frames[0]
        frame = Frame(out, first.kernel_hash, sum(f.seconds for f in frames), scene, sum(f.tiles for f in frames),
                      first.device, {**first.meta, "stereo": scene.camera.stereo,
                                     "eyes": tuple(name for name, _, _ in parts)})
        if all("counts" in f.meta for f in frames):  # the work of both eyes (the benchmark's counters)
            self.last_counts = frame.meta["counts"] = {k: sum(f.meta["counts"][k] for f in frames)
                                                       for k in first.meta["counts"]}
        if finish and (rx, ry, rw, rh) == (0, 0, W, H):
            t0 = time.perf_counter()
            frame.passes = finisher.finish_passes(scene, frame.passes, passes)
            frame.meta["finish_seconds"] = time.perf_counter() - t0
        frame.meta["passes"] = tuple(frame.passes)
        frame.meta["wall_seconds"] = time.perf_counter() - t_start
        return frame

    def _render_grid(self, scene: Scene, ep: EngineProgram, built, wanted: tuple[str, ...], mask: int,
                     region: tuple[int, int, int, int], times: Sequence[Scene] | None,
                     progress: Callable[[int, int], None] | None, t_start: float) -> Frame:
        """The Frame of a render with aa x aa samples per pixel (the kernel clbox_render{2,3}d)."""
        import pyopencl as cl

        dim = scene.fractal.dim
        W, H = int(scene.render.width), int(scene.render.height)
        rx, ry, rw, rh = region
        dtype = self._dtype(scene)
        values, nt, stride = self._values(ep, scene, times, dtype)
        rt = self.runtime
        kernel = rt.kernel(built, ep.kernel_name)
        queue = rt.queue
        cfg = ep.structure.config
        tw_max, th_max = min(self.tile_size[0], rw), min(self.tile_size[1], rh)
        tile_px = tw_max * th_max
        order = PASSES_2D if dim == 2 else PASSES_3D
        lsize = self.local_size
        n_packets = (-(-tw_max // (cfg.pw * lsize[0])) * lsize[0]) * (-(-th_max // (cfg.ph * lsize[1])) * lsize[1])
        p_buf, dummy, dev_bufs, host_tiles, counts = self._buffers(
            dtype, len(values), tile_px, wanted, order, 5 * n_packets if cfg.count else 0)
        cl.enqueue_copy(queue, p_buf, values)
        out = {p: np.empty((rh, rw, _PASS_CHANNELS[p]) if _PASS_CHANNELS[p] > 1 else (rh, rw), dtype=np.float32)
               for p in order if p in wanted}
        count_total = np.zeros(5, dtype=np.float64)
        tiles = [(x0, y0) for y0 in range(ry, ry + rh, th_max) for x0 in range(rx, rx + rw, tw_max)]
        seconds = 0.0
        for k, (x0, y0) in enumerate(tiles):
            tw, th = min(tw_max, rx + rw - x0), min(th_max, ry + rh - y0)
            ox, oy = x0 - rx, y0 - ry  # where the tile goes in the output
            gsize = (-(-tw // cfg.pw), -(-th // cfg.ph))
            gpad = (-(-gsize[0] // lsize[0]) * lsize[0], -(-gsize[1] // lsize[1]) * lsize[1])
            t0 = time.perf_counter()
            kernel(queue, gpad, lsize, p_buf, np.int32(nt), np.int32(stride), np.int32(x0), np.int32(y0),
                   np.int32(tw), np.int32(th),
                   np.int32(W), np.int32(H), np.int32(mask), *dev_bufs,
                   counts[0] if counts else dummy).wait()
            seconds += time.perf_counter() - t0
            for p, buf in zip(order, dev_bufs):
                if p not in wanted:
                    continue
                ch = _PASS_CHANNELS[p]
                host = host_tiles[p][:tw * th * ch]
                cl.enqueue_copy(queue, host, buf, wait_for=None, is_blocking=True)
                block = host.reshape((th, tw, ch) if ch > 1 else (th, tw))
                if p == "RGBA":
                    srgb_decode(block[..., :3], out=out[p][oy:oy + th, ox:ox + tw, :3])  # kernels write sRGB
                    out[p][oy:oy + th, ox:ox + tw, 3] = block[..., 3]
                else:
                    out[p][oy:oy + th, ox:ox + tw] = block
            if counts:
                n = gpad[0] * gpad[1] * 5
                cl.enqueue_copy(queue, counts[1][:n], counts[0], is_blocking=True)
                count_total += counts[1][:n].reshape(-1, 5).sum(axis=0, dtype=np.float64)
            if progress is not None:
                progress(k + 1, len(tiles))
        queue.finish()
        meta = {"structure": ep.structure, "passes": wanted, "kernel": cfg.mode, "lanes": cfg.lanes,
                "packet": (cfg.pw, cfg.ph), "wall_seconds": time.perf_counter() - t_start}
        if cfg.count:
            self.last_counts = meta["counts"] = dict(zip(
                ("fold_iterations", "de_evaluations", "march_steps", "fold_trips", "de_calls"),
                (float(v) for v in count_total)))
        return Frame(out, ep.kernel_hash, seconds, scene, len(tiles), rt.describe(), meta)

    def _values(self, ep: EngineProgram, scene: Scene, times: Sequence[Scene] | None, dtype,
                any_strata: bool = False):
        """(P, time strata, stride): one parameter set, or one per time stratum one after another
        (``any_strata``: adaptive sampling cycles through any number of them)."""
        values = prog_mod.fill_values(ep, scene, dtype)
        if not times:
            return values, 1, len(values)
        n2 = int(scene.render.aa) ** 2
        if len(times) > n2 and not any_strata:
            raise RenderError(f"{len(times)} time strata need at least as many samples per pixel; render.aa "
                              f"{scene.render.aa} gives {n2}")
        sets = []
        for t in times:
            other, _ = self.program(t)
            if other.kernel_hash != ep.kernel_hash:
                raise RenderError("the scene's structure (shapes, dimension, precision) changes within the "
                                  "shutter; motion blur moves values only")
            sets.append(prog_mod.fill_values(ep, t, dtype))
        return np.concatenate(sets), len(sets), len(values)

    def de_points(self, scene: Scene, points: np.ndarray) -> np.ndarray:
        """Raw DE (no fudge), escape iteration and trap at (N, 3) points of the 3D view space (4D: lifted
        through the slice): an (N, 6) array (de, iterations, trap x, y, z, |P|^2). For tests/debugging."""
        import pyopencl as cl

        if scene.fractal.dim == 2:
            raise RenderError("de_points is for 3D and 4D scenes")
        scene = as_mandelbox(scene) or scene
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
        lanes = ep.structure.config.lanes
        kernel(rt.queue, (max(-(-n // lanes), 1),), None, pts_buf, o_buf, p_buf, np.int32(n))
        cl.enqueue_copy(rt.queue, out, o_buf)
        return out.reshape(-1, 6)[:n].astype(np.float64)


def render_scene(scene: Scene, **kw) -> Frame:
    """Render with a fresh Renderer on the default (or ``device=``) device."""
    device = kw.pop("device", None)
    return Renderer(device).render(scene, **kw)
