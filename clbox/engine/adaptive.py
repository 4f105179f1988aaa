"""Adaptive sampling to a noise level (render.noise > 0): samples go where they buy the most.

A pixel's samples extend one nested stratified pattern (kernels/clbox_nested.h: Owen-scrambled Sobol'
points, so any aligned block of 2^m of them is stratified, the first 4^k over the 2^k x 2^k strata once
each). Every pixel starts with ``min_samples`` samples; after each round the pixels the stop rule keeps
go on to the next power of two (``round_totals``: 4, 8, 16, ..., so a pixel stops at a stratified count),
up to ``max_samples``. The nested grid (min_samples = max_samples: every pixel takes every sample) is
the special case where no pixel stops, and a pixel stopped at n samples is exactly that grid's pixel at
n: the device adds a pixel's samples to its running sums in sample order, however they came in rounds.

The error of a pixel's mean (display luminance, the scale a viewer sees) is estimated from its strata:
its n samples fall in 4 aligned blocks (``block_size``), each a stratified estimate of its own, and the
spread of the block means over sqrt(4) is the error of their mean (blocks of one scrambled net are
negatively correlated, so this overstates it a little). A spread from a few blocks lets a noisy pixel
whose blocks happened to agree stop early; so the error also takes NEIGHBOUR_SHARE of the largest
first-round error in the pixel's 3x3 neighbourhood (a fractal's noise is local), carried to n samples at
the rate a stratified pattern converges on an edge, n^-3/4 (``EDGE_RATE``). With one first sample
(min_samples = 1) the 3x3 neighbourhood's spread serves as the pixel's own.

The stop rule spends samples where they remove the most squared error per unit of time, the split that
minimises the frame's error for the time it takes: doubling a pixel's n samples removes about
err^2 of its squared error and costs n samples of c march steps each (its own mean, plus COST_STEP),
so a pixel goes on while err^2 (min_samples / n) (COST_REF / c) > noise^2. At min_samples and a cost
of COST_REF that is "its error is above noise"; a pixel that has taken 4x as many, or whose samples
cost 4x as much, may keep twice the error. (Measured with scripts/quality.py at 640x360, equal RMSE
against the grid: the error alone, the rule of the last version, took 1.66x 3x3's time on Fig. 1a and
0.77x on Fig. 3d; weighed by samples taken 1.29-1.45x and 0.72-0.73x; and by cost 1.42x and 0.72x.)

A round's samples are marched in coherent packets: lanes are several samples of few neighbouring pixels
(the kernel's ``slots``), so a round's rays stay together however scattered its pixels; every sample is
traced by itself, from its image tile's cone reach where the view is coned (``_tile_cones``: one cone
per 8x4 tile over the tile's whole footprint, so any sample position may take it; the grid marches one
per tile and sample), and written on its own. A pixel's samples and decisions depend on nothing but the
pixel and its first-round neighbours (a region's first round also samples a one-pixel apron around
it), so the result is deterministic and a tile, region, lane count, kernel or farm task gives the whole
frame's bits. The mean pre-tone-map colour then gets the display transform on the device
(``clbox_display3d``).
"""
from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import RenderError
from ..output.colour import srgb_decode
from .frame import PASS_CHANNELS, Frame

SAMPLES_PASS = "samples"  # samples taken per pixel (EXR)
SUMS = 10  # per pixel: colour sum (3), luminance sum, its squares, hit colour sum (3), hits, march steps
SAMPLE_VALUES = 6  # per sample, from the kernel: colour (3), display luminance, hit, steps (CLBOX_SAMPLE_VALUES)
# the data passes the kernel writes for each sample, in its argument order
_DATA = ("Z", "N", "steps", "trap", "distance", "P", "albedo")

# How much of the noisiest neighbour's first-round error a pixel assumes for itself (see the module
# docstring), and the rate that error is carried to more samples at (an edge under a stratified pattern).
NEIGHBOUR_SHARE = 0.5
EDGE_RATE = 0.75
# The cost of a pixel's sample in march steps: its own mean steps and COST_STEP more (the eye ray, the
# shading); COST_REF the cost at which the stop rule is the error alone (see the module docstring).
COST_STEP = 4.0
COST_REF = 40.0
MAX_BLOCKS = 8  # a pixel's block sums kept (B < 8 by block_size)
CONE_TILE = (8, 4)  # the kernels' cone tiles (CLBOX_CONE_TW, CLBOX_CONE_TH)
SLOTS_CAP = 1 << 30  # the most samples of one pixel a work-item's lanes take (tests set 1: one per lane)
CHUNK_SAMPLES = 1 << 20  # samples a launch writes at most (6 floats each, and the passes asked for)
ROUND_VALUES = 12  # planes from the sum kernel: luminance sum, its squares, steps, the nearest sample, 8 block
# sums (CLBOX_ROUND_VALUES)


def round_totals(lo: int, hi: int) -> list[int]:
    """The samples a pixel holds after each round: ``lo``, then every power of two above it (so a pixel
    stops at a stratified count: 4, 8, 16, 32, ...), up to ``hi``. (Rounds to the halfway counts as well,
    4, 6, 8, 12, 16, ..., stop pixels closer to what they need, but thinner rounds march less coherent
    packets and cost more host work: Fig. 1a 1.42 -> 1.34 and Fig. 3d 0.72 -> 0.69 of 3x3's time at its
    RMSE with these, 640x360, docs/performance.md.)"""
    out = [lo]
    while out[-1] < hi:
        out.append(min(1 << out[-1].bit_length(), hi))
    return out


def block_size(n: int) -> int:
    """The block of aligned samples the error is estimated from at n samples: the largest power of two
    that divides n and leaves at least 4 blocks (0 below 4 samples, or where that leaves MAX_BLOCKS or
    more, as 9 = 9 x 1: no estimate from strata)."""
    if n < 4:
        return 0
    b = 1
    while n % (2 * b) == 0 and n // (2 * b) >= 4:
        b *= 2
    return b if n // b < MAX_BLOCKS else 0


def sample_spread(s1: np.ndarray, s2: np.ndarray, taken: np.ndarray) -> np.ndarray:
    """The sample standard deviation of each pixel's samples (0 below 2 samples)."""
    n = np.maximum(taken, 2).astype(np.float64)
    return np.where(taken >= 2, np.sqrt(np.maximum(s2 - s1 * s1 / n, 0.0) / (n - 1)), 0.0)


def error_estimate(s1: np.ndarray, s2: np.ndarray, taken: np.ndarray) -> np.ndarray:
    """The standard error of the mean from the sum and the sum of squares of n samples (inf below 2)."""
    return np.where(taken >= 2, sample_spread(s1, s2, taken) / np.sqrt(np.maximum(taken, 2)), np.inf)


def _shifted(values: np.ndarray):
    """Each pixel's 3x3 neighbourhood, as nine views of the edge-padded image (edges repeated)."""
    h, w = values.shape
    p = np.pad(values, 1, mode="edge")
    return (p[dy:dy + h, dx:dx + w] for dy in range(3) for dx in range(3))


def neighbourhood_max(values: np.ndarray) -> np.ndarray:
    """The maximum over each pixel's 3x3 neighbourhood."""
    out = np.array(values, dtype=np.float64)
    for v in _shifted(values):
        np.maximum(out, v, out=out)
    return out


def neighbourhood_spread(values: np.ndarray) -> np.ndarray:
    """The standard deviation of the values in each pixel's 3x3 neighbourhood: what a pixel with one
    sample assumes its own spread to be (open sky: 0; an edge: the jump across it)."""
    s1 = np.zeros(values.shape)
    s2 = np.zeros(values.shape)
    for v in _shifted(np.asarray(values, dtype=np.float64)):
        s1 += v
        s2 += v * v
    return np.sqrt(np.maximum(s2 - s1 * s1 / 9, 0.0) / 8)


def apron(region: tuple[int, int, int, int], width: int, height: int) -> tuple[int, int, int, int]:
    """``region`` grown by one pixel on every side that is inside the image: the neighbours a
    region's first-round decision reads, so a tile decides as the whole frame does."""
    rx, ry, rw, rh = region
    x0, y0 = max(rx - 1, 0), max(ry - 1, 0)
    return x0, y0, min(rx + rw + 1, width) - x0, min(ry + rh + 1, height) - y0


@functools.lru_cache(maxsize=8)
def packet_order(tw: int, th: int, pw: int, ph: int) -> np.ndarray:
    """A tile's pixel offsets packet by packet (pw x ph blocks, row-major inside), the order the grid
    kernel's packets take them: the still-active pixels, listed in it, fill packets with neighbours."""
    y, x = np.divmod(np.arange(tw * th), tw)
    order = np.lexsort((x % pw, y % ph, x // pw, y // ph)).astype(np.int32)
    order.flags.writeable = False  # cached: shared by every render of that size
    return order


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
    kernel = rt.kernel(built, "clbox_render3d_nested")
    cfg = ep.structure.config
    p_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=values)
    data = [p for p in _DATA if p in wanted]
    if data and "distance" not in data:  # the nearest hit across rounds is chosen by ray distance: read it
        data.insert(0, "distance")
        mask |= 128
    else:
        data.sort(key=lambda p: p != "distance")
    mask &= ~(1 | 32 | 64)  # the colours come as samples
    dummy = cl.Buffer(ctx, mf.WRITE_ONLY, 16)

    npx = rh * rw
    taken = np.zeros(npx, np.int32)
    best = {p: np.full((npx, PASS_CHANNELS[p]), np.inf if p in ("Z", "distance") else 0.0, np.float32)
            for p in data}
    listed = packet_order(rw, rh, cfg.pw, cfg.ph)  # the pixels still going on, in packet order
    blocks = np.full((MAX_BLOCKS, len(listed)), np.nan, np.float32)  # their block sums
    spread = np.zeros(len(listed))  # and their neighbours' first-round error, times NEIGHBOUR_SHARE
    region_flat = in_region.ravel()
    seconds, rounds, launches, j0 = 0.0, 0, 0, 0
    log: list[tuple[int, int, float]] = []  # per round: pixels sampled, samples each, kernel seconds
    buffers: dict[str, tuple[int, object]] = {}

    def buffer(name: str, nbytes: int):
        held = buffers.get(name)
        if held is None or held[0] < nbytes:
            held = buffers[name] = (nbytes, cl.Buffer(ctx, mf.READ_WRITE, max(nbytes, 16)))
        return held[1]

    sum_kernel = rt.kernel(built, "clbox_nested_sums")
    acc_buf = cl.Buffer(ctx, mf.READ_WRITE, npx * SUMS * 4)  # the running sums (float: clbox_acc_t)
    cl.enqueue_fill_buffer(queue, acc_buf, np.float32(0), 0, npx * SUMS * 4)
    cones = _tile_cones(rt, built, p_buf, dtype, W, H, (rx, ry, rw, rh)) if nt == 1 else None
    cone_args = (cones[0], *(np.int32(v) for v in cones[1:])) if cones else (dummy, np.int32(0), np.int32(0),
                                                                              np.int32(0))
    for total in round_totals(lo, hi):
        count = total - j0
        if count <= 0 or not len(listed):
            break
        rounds += 1
        round_s = seconds
        # lanes: `slots` samples of each of lanes / slots pixels (one with motion blur: a work-item's
        # lanes then take the same sample, of one time stratum)
        slots = 1 if nt > 1 else min(count & -count, cfg.lanes, SLOTS_CAP)  # a power of two that divides count
        per_item = cfg.lanes // min(slots, cfg.lanes)
        step = max(per_item, (CHUNK_SAMPLES // count) // per_item * per_item)
        b = block_size(total)
        rb = b if b and count % b == 0 else 0  # this round's blocks
        got = np.empty((ROUND_VALUES, len(listed)), np.float32)  # the sum kernel's planes
        for c0 in range(0, len(listed), step):
            pixels = np.ascontiguousarray(listed[c0:c0 + step], dtype=np.int32)
            n = len(pixels)
            list_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=pixels)
            out_buf = buffer("samples", n * count * SAMPLE_VALUES * 4)
            dev = {p: buffer(p, n * count * PASS_CHANNELS[p] * 4) for p in data}
            round_buf = buffer("round", n * ROUND_VALUES * 4)
            t0 = time.perf_counter()
            kernel(queue, (-(-n // per_item),), (1,), p_buf, np.int32(nt), np.int32(stride),
                   np.int32(rx), np.int32(ry), np.int32(rw), np.int32(W), np.int32(H), np.int32(mask),
                   np.int32(j0), np.int32(count), np.int32(slots), list_buf, np.int32(n), *cone_args, out_buf,
                   *(dev.get(p, dummy) for p in _DATA))
            sum_kernel(queue, (-(-n // 64) * 64,), (64,), out_buf, list_buf, np.int32(n), np.int32(count),
                       np.int32(rb), dev.get("distance", dummy), np.int32("distance" in dev), acc_buf,
                       round_buf).wait()
            seconds += time.perf_counter() - t0
            launches += 1
            planes = np.empty((ROUND_VALUES, n), np.float32)
            cl.enqueue_copy(queue, planes, round_buf, is_blocking=True)
            got[:, c0:c0 + n] = planes
            if data:  # each pixel's nearest sample's passes (the first of the nearest), if nearer than before
                at = np.arange(n) * count + planes[3].astype(np.int64)
                nearer = None
                for p in data:  # distance first
                    v = np.empty((n * count, PASS_CHANNELS[p]), np.float32)
                    cl.enqueue_copy(queue, v, dev[p], is_blocking=True)
                    v = v[at]
                    if nearer is None:
                        nearer = (v[:, 0] < best[p][pixels, 0]) if j0 else np.ones(n, bool)
                    best[p][pixels[nearer]] = v[nearer]
        log.append((len(listed), count, seconds - round_s))
        lum, lum2 = got[0].astype(np.float64), got[1].astype(np.float64)
        err = _round_error(blocks, lum, lum2, got[4:], j0, total, rb)
        if rounds == 1:  # the first round's error of the noisiest neighbour, or of the pixel itself
            first = np.zeros(npx)
            if lo == 1:  # one sample has no spread of its own: its 3x3 neighbourhood's serves
                first[listed] = lum
                first = neighbourhood_spread(first.reshape(rh, rw)).ravel()
                err = first[listed]
            else:
                first[listed] = err
            spread = NEIGHBOUR_SHARE * neighbourhood_max(first.reshape(rh, rw)).ravel()[listed]
        # the stop rule (module docstring): the error, with the neighbours' share, weighed by what a
        # further sample of the pixel buys per unit of time
        err = np.maximum(err, spread * (lo / total) ** EDGE_RATE)
        cost = got[2] / total + COST_STEP
        err = err * np.sqrt(lo / total * COST_REF / cost)
        keep = (err > noise) & (total < hi) & region_flat[listed]
        taken[listed] = total
        listed, blocks, spread = listed[keep], blocks[:, keep], spread[keep]
        j0 = total
        if progress is not None:
            progress(rounds, rounds + int(len(listed) > 0))
    flat_sums = np.empty((npx, SUMS), np.float32)
    cl.enqueue_copy(queue, flat_sums, acc_buf, is_blocking=True)
    sums, counts = flat_sums.reshape(rh, rw, SUMS)[cut], taken.reshape(rh, rw)[cut]
    best = {p: v.reshape((rh, rw, v.shape[1]) if v.shape[1] > 1 else (rh, rw))[cut] for p, v in best.items()}
    rh, rw = counts.shape
    per = np.maximum(counts, 1)[..., None]
    mean = (sums[..., :3] / per).astype(np.float32)
    out: dict[str, np.ndarray] = {}
    if "RGBA" in wanted:
        display = _display(rt, built, p_buf, mean.reshape(-1, 3), cfg.lanes)
        rgba = np.ones((rh, rw, 4), np.float32)
        srgb_decode(display.reshape(rh, rw, 3), out=rgba[..., :3])
        out["RGBA"] = rgba
    if "beauty" in wanted:  # scene-linear, premultiplied by the coverage (the share of samples that hit)
        out["beauty"] = (sums[..., 5:9] / per).astype(np.float32)
    if "background" in wanted:
        out["background"] = ((sums[..., :3] - sums[..., 5:8]) / per).astype(np.float32)
    out.update({p: best[p] for p in data if p in wanted})
    if SAMPLES_PASS in wanted:
        out[SAMPLES_PASS] = counts.astype(np.float32)
    meta = {"structure": ep.structure, "passes": wanted, "kernel": cfg.mode, "lanes": cfg.lanes,
            "packet": (cfg.pw, cfg.ph), "wall_seconds": time.perf_counter() - t_start, "rounds": rounds,
            "launches": launches, "mean_samples": float(counts.mean()), "round_log": log}
    return Frame(out, ep.kernel_hash, seconds, scene, launches, rt.describe(), meta)


def _round_error(blocks: np.ndarray, lum: np.ndarray, lum2: np.ndarray, fresh: np.ndarray, j0: int, total: int,
                 rb: int) -> np.ndarray:
    """The pixels' estimated errors at ``total`` samples (their running luminance sums and sums of
    squares), after folding this round's block sums ``fresh`` (blocks of ``rb`` samples x pixels) into
    ``blocks`` (MAX_BLOCKS x pixels: their blocks of block_size(total) samples, the earlier ones merged to
    it): the spread of the block means where the blocks tile every sample, else the standard error of
    the samples (inf below 2). A round that does not tile (a last round cut short by max_samples) leaves
    no usable blocks (NaN)."""
    b, b0 = block_size(total), block_size(j0)
    n = len(lum)
    if not (b and rb == b and (j0 == 0 or (b0 and b % b0 == 0 and j0 % b == 0))):
        blocks[0] = np.nan
        return error_estimate(lum, lum2, np.full(n, total))
    k0, k, m = j0 // b, total // b, b // max(b0, 1)  # blocks before this round, in all, merged into one
    if j0 and m > 1:
        for i in range(k0):
            blocks[i] = blocks[i * m:(i + 1) * m].sum(axis=0)
    blocks[k0:k] = fresh[:k - k0]
    kept = blocks[:k].astype(np.float64)
    s1 = kept.sum(axis=0) / b
    s2 = np.einsum("ij,ij->j", kept, kept) / (b * b)
    err = np.sqrt(np.maximum(s2 - s1 * s1 / k, 0.0) / ((k - 1) * k))
    bad = ~np.isfinite(err)  # blocks an earlier round left unusable
    if bad.any():
        err[bad] = error_estimate(lum[bad], lum2[bad], np.full(int(bad.sum()), total))
    return err


def _tile_cones(rt, built, p_buf, dtype, W: int, H: int, region: tuple[int, int, int, int]):
    """The cone reach of every image tile (CONE_TILE pixels) the region touches, on the device, and where
    that grid starts and how wide it is (kernel ``clbox_tile_cones``: 0 where the view is not coned)."""
    import pyopencl as cl

    rx, ry, rw, rh = region
    tw, th = CONE_TILE
    tx0, ty0 = rx // tw, ry // th
    ntx, nty = -(-(rx + rw) // tw) - tx0, -(-(ry + rh) // th) - ty0
    buf = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE, ntx * nty * np.dtype(dtype).itemsize)
    rt.kernel(built, "clbox_tile_cones")(rt.queue, (ntx * nty,), (1,), p_buf, np.int32(W), np.int32(H),
                                         np.int32(tx0), np.int32(ty0), np.int32(ntx), np.int32(ntx * nty), buf)
    return buf, tx0, ty0, ntx


def nested_points(renderer, scene, pixels: np.ndarray, count: int, nt: int = 1) -> np.ndarray:
    """Samples 0 .. count - 1 of the nested pattern of each (x, y) of ``pixels``, as the adaptive kernel
    of ``scene``'s program takes them: (pixels, count, 5) = sub-pixel offset x, y, lens point u, v and
    time stratum of ``nt`` (tests and docs)."""
    import pyopencl as cl

    _, built = renderer.program(scene)
    rt = renderer.runtime
    xy = np.ascontiguousarray(pixels, dtype=np.int32).reshape(-1, 2)
    dtype = renderer._dtype(scene)
    out = np.empty((len(xy), count, 5), dtype)
    mf = cl.mem_flags
    xy_buf = cl.Buffer(rt.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=xy)
    o_buf = cl.Buffer(rt.context, mf.WRITE_ONLY, max(out.nbytes, 16))
    rt.kernel(built, "clbox_nested_points")(rt.queue, (max(len(xy), 1),), None, xy_buf, np.int32(len(xy)),
                                           np.int32(count), np.int32(nt), o_buf)
    cl.enqueue_copy(rt.queue, out, o_buf, is_blocking=True)
    return out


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
