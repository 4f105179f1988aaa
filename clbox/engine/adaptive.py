"""Adaptive sampling to a noise level (render.noise > 0): samples go where the picture is still noisy.

Every pixel starts with ``min_samples`` samples of its own low-discrepancy sequence (the kernel
``clbox_render3d_seq``); after each round the pixels whose estimated error is still above ``noise``
take ``ROUND_SAMPLES`` (or ``min_samples``, if more) more, up to ``max_samples``: a small first round
lets open sky stop at one sample, and larger later rounds keep the number of rounds (each a pass over
the still-active pixels, thinner and dearer a sample as they thin out) small, at the price of some
samples beyond the noise level (scripts/quality.py, interleaved, Fig. 3d with min_samples 1 at 3x3's
RMSE: rounds of 1 sample 111% of 3x3's time, of 4 84-89%, of 8 79% (twice), of 16 93%). The error
of a pixel is the standard error of the mean of its samples' display luminance (the sample standard
deviation over sqrt(n)), on the scale a viewer sees (display values in [0, 1]). (Two interleaved
half-means were tried first: their difference is a one-degree-of-freedom estimate, and too many noisy
pixels stopped early by chance.)
A spread estimated from a few samples still lets a noisy pixel whose first samples happened to agree
stop early; so the error also takes NEIGHBOUR_SHARE of the largest first-round spread in the pixel's
3x3 neighbourhood (a fractal's noise is local: a pixel beside a noisy one is likely noisy too):
error = max(own spread, 0.5 x neighbours' first-round spread) / sqrt(n). Measured on Fig. 3d at
320x180 this reaches fixed 3x3's RMSE with about 20% fewer samples than 3x3 itself, where the
pixel-only rule needed more samples than 3x3 (docs/performance.md).
A pixel's samples and decisions depend on nothing but the pixel and its first-round neighbours (a
region's first round also samples a one-pixel apron around it), so the result is deterministic and
a tile, region or farm task gives the whole frame's bits.
The mean pre-tone-map colour then gets the display transform on the device (``clbox_display3d``).
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import RenderError
from ..output.colour import srgb_decode
from .frame import PASS_CHANNELS, Frame

SAMPLES_PASS = "samples"  # samples taken per pixel (EXR)
SUMS = 9  # per pixel: colour sum (3), luminance sum, its squares, hit colour sum (3), hits (kernel CLBOX_SUMS)
# the data passes the kernel writes from each launch's nearest hit, in its argument order
_DATA = ("Z", "N", "steps", "trap", "distance", "P", "albedo")


# How much of the noisiest neighbour's first-round spread a pixel assumes for itself (see the module
# docstring). Measured with scripts/quality.py at 320x180 against 16x16-sample references (docs/performance.md).
NEIGHBOUR_SHARE = 0.5
ROUND_SAMPLES = 8  # the fewest samples a round after the first adds to each still-active pixel


def sample_spread(s1: np.ndarray, s2: np.ndarray, taken: np.ndarray) -> np.ndarray:
    """The sample standard deviation of each pixel's samples (0 below 2 samples)."""
    n = np.maximum(taken, 2).astype(np.float64)
    return np.where(taken >= 2, np.sqrt(np.maximum(s2 - s1 * s1 / n, 0.0) / (n - 1)), 0.0)


def error_estimate(s1: np.ndarray, s2: np.ndarray, taken: np.ndarray) -> np.ndarray:
    """The standard error of the mean from the sum and the sum of squares of n samples (inf below 2)."""
    return np.where(taken >= 2, sample_spread(s1, s2, taken) / np.sqrt(np.maximum(taken, 2)), np.inf)


def _neighbourhood(values: np.ndarray) -> np.ndarray:
    """(9, H, W): each pixel's 3x3 neighbourhood (edges repeated)."""
    h, w = values.shape
    p = np.pad(values, 1, mode="edge")
    return np.array([p[dy:dy + h, dx:dx + w] for dy in range(3) for dx in range(3)])


def neighbourhood_max(values: np.ndarray) -> np.ndarray:
    """The maximum over each pixel's 3x3 neighbourhood."""
    return _neighbourhood(values).max(axis=0)


def neighbourhood_spread(values: np.ndarray) -> np.ndarray:
    """The standard deviation of the values in each pixel's 3x3 neighbourhood: what a pixel with one
    sample assumes its own spread to be (open sky: 0; an edge: the jump across it)."""
    return _neighbourhood(values).std(axis=0, ddof=1)


def apron(region: tuple[int, int, int, int], width: int, height: int) -> tuple[int, int, int, int]:
    """``region`` grown by one pixel on every side that is inside the image: the neighbours a
    region's first-round decision reads, so a tile decides as the whole frame does."""
    rx, ry, rw, rh = region
    x0, y0 = max(rx - 1, 0), max(ry - 1, 0)
    return x0, y0, min(rx + rw + 1, width) - x0, min(ry + rh + 1, height) - y0


def packet_order(tw: int, th: int, pw: int, ph: int) -> np.ndarray:
    """A tile's pixel offsets packet by packet (pw x ph blocks, row-major inside), the order the grid
    kernel's packets take them: the still-active pixels, listed in it, fill packets with neighbours."""
    y, x = np.divmod(np.arange(tw * th), tw)
    return np.lexsort((x % pw, y % ph, x // pw, y // ph)).astype(np.int32)


def render_adaptive(renderer, scene, ep, built, wanted: tuple[str, ...], mask: int,
                    region: tuple[int, int, int, int], times: Sequence | None,
                    progress: Callable[[int, int], None] | None):
    """The Frame of an adaptive render of ``region`` (see the module docstring)."""
    import pyopencl as cl

    r = scene.render
    lo, hi, noise = int(r.min_samples), int(r.max_samples), float(r.noise)
    if lo > hi:
        raise RenderError(f"render.min_samples ({lo}) must not exceed render.max_samples ({hi})")
    t_start = time.perf_counter()
    W, H = int(r.width), int(r.height)
    # the first round also samples a one-pixel apron around the region (its neighbours), later rounds
    # only the region: every array below covers the apron and the result is cut out of it
    inner = region
    rx, ry, rw, rh = apron(region, W, H)
    cut = (slice(inner[1] - ry, inner[1] - ry + inner[3]), slice(inner[0] - rx, inner[0] - rx + inner[2]))
    in_region = np.zeros((rh, rw), bool)
    in_region[cut] = True
    dtype = renderer._dtype(scene)
    values, nt, stride = renderer._values(ep, scene, times, dtype, any_strata=True)
    rt = renderer.runtime
    ctx, queue, mf = rt.context, rt.queue, cl.mem_flags
    kernel = rt.kernel(built, "clbox_render3d_seq")
    cfg = ep.structure.config
    tw_max, th_max = min(renderer.tile_size[0], rw), min(renderer.tile_size[1], rh)
    tile_px = tw_max * th_max
    p_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=values)
    list_buf = cl.Buffer(ctx, mf.READ_ONLY, tile_px * 4)
    sum_buf = cl.Buffer(ctx, mf.WRITE_ONLY, tile_px * SUMS * 4)
    data = [p for p in _DATA if p in wanted]
    if data and "distance" not in data:  # the nearest hit across rounds is chosen by ray distance: read it
        data.insert(0, "distance")
        mask |= 128
    else:
        data.sort(key=lambda p: p != "distance")
    dummy = cl.Buffer(ctx, mf.WRITE_ONLY, 16)
    dev = {p: cl.Buffer(ctx, mf.WRITE_ONLY, tile_px * PASS_CHANNELS[p] * 4) for p in data}

    sums = np.zeros((rh, rw, SUMS), np.float64)
    taken = np.zeros((rh, rw), np.int64)
    best = {p: np.full((rh, rw, PASS_CHANNELS[p]) if PASS_CHANNELS[p] > 1 else (rh, rw),
                       np.inf if p in ("Z", "distance") else 0.0, np.float32) for p in data}
    active = np.ones((rh, rw), bool)
    tiles = [(x0, y0) for y0 in range(ry, ry + rh, th_max) for x0 in range(rx, rx + rw, tw_max)]
    seconds, rounds, j0, count = 0.0, 0, 0, lo
    host_sum = np.empty(tile_px * SUMS, np.float32)
    orders: dict[tuple[int, int], np.ndarray] = {}
    log: list[tuple[int, int, float]] = []  # per round: pixels sampled, samples each, kernel seconds
    while count > 0 and active.any():
        rounds += 1
        round_px, round_s = int(active.sum()), seconds
        for x0, y0 in tiles:
            tw, th = min(tw_max, rx + rw - x0), min(th_max, ry + rh - y0)
            ox, oy = x0 - rx, y0 - ry
            tile_active = active[oy:oy + th, ox:ox + tw]
            if not tile_active.any():
                continue
            order = orders.get((tw, th))
            if order is None:
                order = orders[(tw, th)] = packet_order(tw, th, cfg.pw, cfg.ph)
            pixels = np.ascontiguousarray(order[tile_active.ravel()[order]], dtype=np.int32)
            cl.enqueue_copy(queue, list_buf, pixels, is_blocking=True)
            t0 = time.perf_counter()
            kernel(queue, (-(-len(pixels) // cfg.lanes),), (1,), p_buf, np.int32(nt), np.int32(stride),
                   np.int32(x0), np.int32(y0), np.int32(tw), np.int32(W), np.int32(H), np.int32(mask),
                   np.int32(j0), np.int32(count), list_buf, np.int32(len(pixels)), sum_buf,
                   *(dev.get(p, dummy) for p in _DATA)).wait()
            seconds += time.perf_counter() - t0
            cl.enqueue_copy(queue, host_sum[:tw * th * SUMS], sum_buf, is_blocking=True)
            block = host_sum[:tw * th * SUMS].reshape(th, tw, SUMS)
            sums[oy:oy + th, ox:ox + tw][tile_active] += block[tile_active]
            nearer = None
            for p in data:  # distance first: it decides where this round's passes replace the earlier ones
                ch = PASS_CHANNELS[p]
                v = np.empty(tw * th * ch, np.float32)
                cl.enqueue_copy(queue, v, dev[p], is_blocking=True)
                v = v.reshape((th, tw, ch) if ch > 1 else (th, tw))
                kept = best[p][oy:oy + th, ox:ox + tw]
                if nearer is None:
                    nearer = tile_active & ((v < kept) if j0 else True)
                kept[nearer] = v[nearer]
        log.append((round_px, count, seconds - round_s))
        taken[active] += count
        err = error_estimate(sums[..., 3], sums[..., 4], taken)
        if rounds == 1:  # the first round's spread of the noisiest neighbour, or of the pixel itself
            own = sample_spread(sums[..., 3], sums[..., 4], taken)
            if lo == 1:  # one sample has no spread of its own: its 3x3 neighbourhood's serves
                own = neighbourhood_spread(sums[..., 3])
                err = own
            spread = NEIGHBOUR_SHARE * neighbourhood_max(own)
            active &= in_region
        err = np.maximum(err, spread / np.sqrt(np.maximum(taken, 1)))
        active &= (err > noise) & (taken < hi)
        j0 += count
        count = min(max(lo, ROUND_SAMPLES), hi - j0)
        if progress is not None:
            progress(rounds, rounds + int(active.any()))
    sums, taken = sums[cut], taken[cut]
    best = {p: v[cut] for p, v in best.items()}
    rh, rw = taken.shape
    n = np.maximum(taken, 1)[..., None]
    mean = (sums[..., :3] / n).astype(np.float32)
    out: dict[str, np.ndarray] = {}
    if "RGBA" in wanted:
        display = _display(rt, built, p_buf, mean.reshape(-1, 3), cfg.lanes)
        rgba = np.ones((rh, rw, 4), np.float32)
        srgb_decode(display.reshape(rh, rw, 3), out=rgba[..., :3])
        out["RGBA"] = rgba
    if "beauty" in wanted:  # scene-linear, premultiplied by the coverage (the share of samples that hit)
        out["beauty"] = (sums[..., 5:9] / n).astype(np.float32)
    if "background" in wanted:
        out["background"] = ((sums[..., :3] - sums[..., 5:8]) / n).astype(np.float32)
    out.update({p: best[p] for p in data if p in wanted})
    if SAMPLES_PASS in wanted:
        out[SAMPLES_PASS] = taken.astype(np.float32)
    meta = {"structure": ep.structure, "passes": wanted, "kernel": cfg.mode, "lanes": cfg.lanes,
            "packet": (cfg.pw, cfg.ph), "wall_seconds": time.perf_counter() - t_start, "rounds": rounds,
            "mean_samples": float(taken.mean()), "round_log": log}
    return Frame(out, ep.kernel_hash, seconds, scene, len(tiles), rt.describe(), meta)


def _display(rt, built, p_buf, mean: np.ndarray, lanes: int) -> np.ndarray:
    """The display transform of mean colours, by the kernel the grid render applies it with."""
    import pyopencl as cl

    n = len(mean)
    mf = cl.mem_flags
    src = cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(mean))
    dst = cl.Buffer(rt.context, mf.WRITE_ONLY, max(n, 1) * 3 * 4)
    rt.kernel(built, "clbox_display3d")(rt.queue, (max(-(-n // lanes), 1),), None, p_buf, src, dst, np.int32(n))
    out = np.empty(n * 3, np.float32)
    cl.enqueue_copy(rt.queue, out, dst, is_blocking=True)
    return out
