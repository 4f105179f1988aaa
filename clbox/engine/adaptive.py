"""Adaptive sampling to a noise level (render.noise > 0): samples go where they buy the most.

A pixel's samples extend one nested stratified pattern (kernels/clbox_nested.h: Owen-scrambled Sobol'
points, so any aligned block of 2^m of them is stratified, the first 4^k over the 2^k x 2^k strata once
each). Every pixel starts with ``min_samples`` samples; after each round the pixels the stop rule keeps
go on to the next power of two (``round_totals``: 4, 8, 16, ..., so a pixel stops at a stratified count),
up to ``max_samples``. The nested grid (min_samples = max_samples: every pixel takes every sample) is
the special case where no pixel stops, and a pixel stopped at n samples is exactly that grid's pixel at
n: the device adds a pixel's samples to its running sums in sample order, however they came in rounds.

The error of a pixel is the error of the display value of its mean (what a viewer sees, and what the
RMSE against a reference measures). The mean is taken of linear colours, so the rule estimates the error
of the mean linear luminance and carries it through the display: half the display's range over the mean
+- one standard error (kernels/clbox_rounds.h, clbox_display_error2). The linear error is estimated from
its strata: its n samples fall in 4 aligned blocks (``block_size``), each a stratified estimate of its
own, and the spread of the block means over sqrt(4) is the error of their mean (blocks of one scrambled
net are negatively correlated, so this overstates it a little). (The rule before took the spread of each
sample's display value, which overstates the error where the display compresses, a bright surface
against dark sky: an offline replay on Fig. 1a's traced samples at 640x360 priced it at 0.985 of 3x3's
cost at its RMSE and 0.926 of 4x4's; this rule 0.950 and 0.884; Fig. 3d and 5a 0.01-0.02 better.) A spread
from a few blocks lets a noisy pixel whose blocks happened to agree stop early; so the error also takes
NEIGHBOUR_SHARE of the largest first-round error in the pixel's 3x3 neighbourhood (a fractal's noise is
local), carried to n samples at the rate a stratified pattern converges on an edge, n^-3/4
(``EDGE_RATE``). With one first sample (min_samples = 1) the linear luminances of the 3x3 neighbourhood
stand for the pixel's own.

The stop rule spends samples where they remove the most squared error per unit of time, the split that
minimises the frame's error for the time it takes: doubling a pixel's n samples removes about err^2 of
its squared error and costs n samples of c march steps each (its own mean, COST_HIT for each hit's
shading, and COST_STEP), so a pixel goes on while err^2 (min_samples / n) (COST_REF / c) > noise^2. At
min_samples and a cost of COST_REF that is "its error is above noise"; a pixel that has taken 4x as many,
or whose samples cost 4x as much, may keep twice the error. (Measured with scripts/quality.py at 640x360,
equal RMSE against the grid: the error alone, the rule of the last version, took 1.66x 3x3's time on Fig.
1a and 0.77x on Fig. 3d; weighed by samples taken 1.29-1.45x and 0.72-0.73x; and by cost 1.42x and 0.72x.
With the shading in the cost, an offline replay of the rule on Fig. 1a's traced samples in a fitted step-
and-hit cost model, as scripts/adaptive_oracle.py's: 1.00 -> 0.98 of 3x3's cost at its RMSE, 0.95 -> 0.92
of 4x4's; Fig. 3d and 5a the same within 0.01.)

A round's samples are marched in coherent packets: lanes are several samples of few neighbouring pixels
(the kernel's ``slots``), so a round's rays stay together however scattered its pixels; every sample is
traced by itself, from its image tile's cone reach where the view is coned (``_cone_args``: one cone per
8x4 tile over the tile's whole footprint, so any sample position may take it; the grid marches one per
tile and sample), and added to its pixel's sums in sample order. A pixel's samples and decisions depend
on nothing but the pixel and its first-round neighbours (a region's first round also samples a one-pixel
apron around it), so the result is deterministic and a tile, region, lane count, kernel or farm task
gives the whole frame's bits.

The rounds run on the device (kernels/clbox_rounds.h): the render kernel, which holds all of a pixel's
samples of a round, adds them to its sums and blocks and finds its error; where data passes are asked
for, a second kernel keeps each pixel's nearest sample's; one kernel applies the stop rule and one lists
the pixels that go on. The host reads how many (one number a round: the next launch's size) and, at the
end, the display of the mean colours (``clbox_nested_display``) and the passes asked for. The rule in
float on the device is checked against a float64 replay from the same samples
(tests/_adaptive_reference.py). (Host work of a 640x360 Fig. 1a frame: 30-40 ms when the host made the
decisions from the kernels' planes, ~8 ms now, the grid's ~6.)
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
SUMS = 10  # per pixel: colour sum (3), linear luminance sum, its squares, hit colour sum (3), hits, march steps
SAMPLE_VALUES = 6  # per sample, from the kernel: colour (3), linear luminance, hit, steps (CLBOX_SAMPLE_VALUES)
# the data passes the kernel writes for each sample, in its argument order
_DATA = ("Z", "N", "steps", "trap", "distance", "P", "albedo")

# How much of the noisiest neighbour's first-round error a pixel assumes for itself (see the module
# docstring), and the rate that error is carried to more samples at (an edge under a stratified pattern).
NEIGHBOUR_SHARE = 0.5
EDGE_RATE = 0.75
# The cost of a pixel's sample in march steps: its own mean steps, COST_HIT for a hit's shading (the normal,
# AO and lights: scripts/adaptive_oracle.py fits a step and a hit to measured times: a hit ~41 steps on
# Fig. 1a, ~73 on Fig. 3d at 640x360) and COST_STEP more (the eye ray); COST_REF the cost at which the stop
# rule is the error alone (about a surface pixel's: 37 steps + a hit + 4 on Fig. 1a).
COST_STEP = 4.0
COST_HIT = 50.0
COST_REF = 90.0
MAX_BLOCKS = 8  # a pixel's block sums kept (B < 8 by block_size)
CONE_TILE = (8, 4)  # the kernels' cone tiles (CLBOX_CONE_TW, CLBOX_CONE_TH)
SLOTS_CAP = 1 << 30  # the most samples of one pixel a work-item's lanes take (tests set 1: one per lane)
CHUNK_SAMPLES = 1 << 20  # samples a launch takes at most (each writes the data passes asked for)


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
    # only the region: every buffer below covers the apron and the result is cut out of it
    inner = region
    rx, ry, rw, rh = apron(region, W, H)
    ix0, iy0 = inner[0] - rx, inner[1] - ry
    dtype = renderer._dtype(scene)
    values, nt, stride = renderer._values(ep, scene, times, dtype, any_strata=True)
    rt = renderer.runtime
    ctx, queue, mf = rt.context, rt.queue, cl.mem_flags
    kernel = rt.kernel(built, "clbox_render3d_nested")
    cfg = ep.structure.config
    p_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=values)
    data = [p for p in _DATA if p in wanted]
    if data and "distance" not in data:  # the nearest hit across rounds is chosen by ray distance: read it
        data.append("distance")
        mask |= 128
    mask &= ~(1 | 32 | 64)  # the colours come as samples
    dummy = cl.Buffer(ctx, mf.READ_WRITE, 16)
    passes = sum(1 << i for i, p in enumerate(_DATA) if p in data)

    npx = rh * rw
    order = packet_order(rw, rh, cfg.pw, cfg.ph)  # the first round's list: every pixel, in packet order
    lists = [cl.Buffer(ctx, mf.READ_WRITE | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(order)),
             cl.Buffer(ctx, mf.READ_WRITE, npx * 4)]  # this round's list and the next one's
    acc_buf = cl.Buffer(ctx, mf.READ_WRITE, npx * SUMS * 4)  # the running sums (float: clbox_acc_t; the first
    # round, which takes every pixel, starts them)
    blk_buf = cl.Buffer(ctx, mf.READ_WRITE, npx * MAX_BLOCKS * 4)
    err_buf, spread_buf = cl.Buffer(ctx, mf.READ_WRITE, npx * 4), cl.Buffer(ctx, mf.READ_WRITE, npx * 4)
    keep_buf, taken_buf = cl.Buffer(ctx, mf.READ_WRITE, npx * 4), cl.Buffer(ctx, mf.READ_WRITE, npx * 4)
    count_buf = cl.Buffer(ctx, mf.READ_WRITE, 4)
    best = {p: cl.Buffer(ctx, mf.READ_WRITE, npx * PASS_CHANNELS[p] * 4) for p in data}
    nearest = rt.kernel(built, "clbox_nested_nearest")
    decide = rt.kernel(built, "clbox_nested_decide")
    compact = rt.kernel(built, "clbox_nested_compact")
    cone_args = _cone_args(rt, built, p_buf, dtype, W, H, (rx, ry, rw, rh), nt, dummy)
    buffers: dict[str, tuple[int, object]] = {}

    def buffer(name: str, nbytes: int):
        held = buffers.get(name)
        if held is None or held[0] < nbytes:
            held = buffers[name] = (nbytes, cl.Buffer(ctx, mf.READ_WRITE, max(nbytes, 16)))
        return held[1]

    seconds, rounds, launches, j0, listed = 0.0, 0, 0, 0, npx
    log: list[tuple[int, int, float]] = []  # per round: pixels sampled, samples each, kernel seconds
    count_out = np.zeros(1, np.int32)
    for total in round_totals(lo, hi):
        count = total - j0
        if count <= 0 or not listed:
            break
        rounds += 1
        t0 = time.perf_counter()
        slots, per_item, step = _lanes(count, nt, cfg.lanes)
        blocking = _round_blocks(j0, total)
        cur = lists[0]
        for c0 in range(0, listed, step):
            n = min(step, listed - c0)
            dev = {p: buffer(p, n * count * PASS_CHANNELS[p] * 4) for p in data}
            kernel(queue, (-(-n // per_item),), (1,), p_buf, np.int32(nt), np.int32(stride),
                   np.int32(rx), np.int32(ry), np.int32(rw), np.int32(W), np.int32(H), np.int32(mask),
                   np.int32(j0), np.int32(count), np.int32(slots), cur, np.int32(c0), np.int32(n), *cone_args,
                   *(np.int32(v) for v in blocking), acc_buf, blk_buf, err_buf, np.int32(0), dummy,
                   *(dev.get(p, dummy) for p in _DATA))
            if data:
                nearest(queue, (-(-n // 64) * 64,), (64,), cur, np.int32(c0), np.int32(n), np.int32(j0),
                        np.int32(count), np.int32(passes), *(dev.get(p, dummy) for p in _DATA),
                        *(best.get(p, dummy) for p in _DATA))
            launches += 1
        if rounds == 1 and lo == 1:  # one sample has no spread of its own: its 3x3 neighbourhood's serves
            rt.kernel(built, "clbox_nested_neighbour_spread")(queue, (-(-npx // cfg.lanes),), None, p_buf, acc_buf,
                                                              np.int32(rw), np.int32(rh), err_buf)
        carry = (lo / total) ** EDGE_RATE
        decide(queue, (-(-listed // 64) * 64,), (64,), cur, np.int32(listed), np.int32(total),
               np.int32(rounds == 1), np.int32(rw), np.int32(rh), np.int32(ix0), np.int32(iy0),
               np.int32(inner[2]), np.int32(inner[3]), np.float32(NEIGHBOUR_SHARE ** 2), np.float32(carry * carry),
               np.float32(lo / total * COST_REF), np.float32(noise * noise), np.float32(COST_HIT),
               np.float32(COST_STEP),
               np.int32(total < hi), acc_buf, err_buf, spread_buf, keep_buf, taken_buf)
        compact(queue, (1,), (1,), cur, np.int32(listed), keep_buf, lists[1], count_buf)
        cl.enqueue_copy(queue, count_out, count_buf, is_blocking=True)
        took = time.perf_counter() - t0
        seconds += took
        log.append((listed, count, took))
        listed = int(count_out[0])
        lists.reverse()
        j0 = total
        if progress is not None:
            progress(rounds, rounds + int(listed > 0))
    cw, ch = inner[2], inner[3]
    counts = np.empty(npx, np.int32)
    cl.enqueue_copy(queue, counts, taken_buf, is_blocking=True)
    cut = (slice(iy0, iy0 + ch), slice(ix0, ix0 + cw))
    counts = counts.reshape(rh, rw)[cut]
    out: dict[str, np.ndarray] = {}
    if "RGBA" in wanted:  # the display of the mean colour, on the device
        display = np.empty(cw * ch * 3, np.float32)
        d_buf = buffer("display", display.nbytes)
        rt.kernel(built, "clbox_nested_display")(queue, (max(-(-(cw * ch) // cfg.lanes), 1),), None, p_buf,
                                                 acc_buf, taken_buf, np.int32(rw), np.int32(ix0), np.int32(iy0),
                                                 np.int32(cw), np.int32(ch), d_buf)
        cl.enqueue_copy(queue, display, d_buf, is_blocking=True)
        rgba = np.ones((ch, cw, 4), np.float32)
        srgb_decode(display.reshape(ch, cw, 3), out=rgba[..., :3])
        out["RGBA"] = rgba
    if "beauty" in wanted or "background" in wanted:  # scene-linear, premultiplied by the coverage
        flat_sums = np.empty((npx, SUMS), np.float32)
        cl.enqueue_copy(queue, flat_sums, acc_buf, is_blocking=True)
        sums = flat_sums.reshape(rh, rw, SUMS)[cut]
        per = np.maximum(counts, 1)[..., None]
        if "beauty" in wanted:
            out["beauty"] = (sums[..., 5:9] / per).astype(np.float32)
        if "background" in wanted:
            out["background"] = ((sums[..., :3] - sums[..., 5:8]) / per).astype(np.float32)
    for p in data:
        if p in wanted:
            v = np.empty((npx, PASS_CHANNELS[p]), np.float32)
            cl.enqueue_copy(queue, v, best[p], is_blocking=True)
            v = v.reshape(rh, rw, PASS_CHANNELS[p])[cut]
            out[p] = np.ascontiguousarray(v if PASS_CHANNELS[p] > 1 else v[..., 0])
    if SAMPLES_PASS in wanted:
        out[SAMPLES_PASS] = counts.astype(np.float32)
    meta = {"structure": ep.structure, "passes": wanted, "kernel": cfg.mode, "lanes": cfg.lanes,
            "packet": (cfg.pw, cfg.ph), "wall_seconds": time.perf_counter() - t_start, "rounds": rounds,
            "launches": launches, "mean_samples": float(counts.mean()), "round_log": log}
    return Frame(out, ep.kernel_hash, seconds, scene, launches, rt.describe(), meta)


def _round_blocks(j0: int, total: int) -> tuple[int, int, int, int]:
    """How a round from ``j0`` to ``total`` samples brings a pixel's blocks to block_size(total), as the
    render kernel takes it (clbox_nested_error): (block, merge, k0, k): blocks of ``block`` samples (0: this
    round's samples do not tile them, as a last round cut short by max_samples, and the pixel's blocks are
    unusable from then on), the earlier blocks merged ``merge`` at a time into the first k0, k blocks in
    all."""
    b, b0 = block_size(total), block_size(j0)
    if not (b and (total - j0) % b == 0 and (j0 == 0 or (b0 and b % b0 == 0 and j0 % b == 0))):
        return 0, 1, 0, 0
    return b, b // max(b0, 1), j0 // b, total // b


def _cone_args(rt, built, p_buf, dtype, W: int, H: int, region: tuple[int, int, int, int], nt: int, dummy):
    """The adaptive kernel's cone arguments: the cone reach of every image tile (CONE_TILE pixels) the
    region touches, on the device (kernel ``clbox_tile_cones``: 0 where the view is not coned), where that
    grid starts and how wide it is; none (width 0) with motion blur."""
    import pyopencl as cl

    if nt > 1:
        return dummy, np.int32(0), np.int32(0), np.int32(0)
    rx, ry, rw, rh = region
    tw, th = CONE_TILE
    tx0, ty0 = rx // tw, ry // th
    ntx, nty = -(-(rx + rw) // tw) - tx0, -(-(ry + rh) // th) - ty0
    buf = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE, ntx * nty * np.dtype(dtype).itemsize)
    rt.kernel(built, "clbox_tile_cones")(rt.queue, (ntx * nty,), (1,), p_buf, np.int32(W), np.int32(H),
                                         np.int32(tx0), np.int32(ty0), np.int32(ntx), np.int32(ntx * nty), buf)
    return buf, np.int32(tx0), np.int32(ty0), np.int32(ntx)


def _lanes(count: int, nt: int, lanes: int) -> tuple[int, int, int]:
    """How a round of ``count`` samples a pixel is laid on the lanes: (slots, pixels a work-item, pixels a
    launch). Lanes take ``slots`` samples of each of lanes / slots pixels, a power of two that divides
    count (one with motion blur: a work-item's lanes then take the same sample, of one time stratum); a
    launch takes at most CHUNK_SAMPLES samples."""
    slots = 1 if nt > 1 else min(count & -count, lanes, SLOTS_CAP)
    if slots & (slots - 1):  # the kernel takes lane k as slot k & (slots - 1) of pixel k >> log2(slots)
        raise ValueError(f"slots must be a power of two, not {slots} (SLOTS_CAP {SLOTS_CAP})")
    per_item = lanes // slots
    return slots, per_item, max(per_item, (CHUNK_SAMPLES // count) // per_item * per_item)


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


def nested_samples(renderer, scene, count: int) -> np.ndarray:
    """Samples 0 .. count - 1 of every pixel of ``scene`` as the adaptive kernel traces them, (height,
    width, count, SAMPLE_VALUES) float32: pre-tone-map colour (3), its linear luminance (what the stop
    rule averages), hit, march steps. For tests (a float64 replay of the stop rule) and for
    scripts/adaptive_oracle.py (the error and cost of every count without rendering each)."""
    import pyopencl as cl

    ep, built = renderer.program(scene)
    rt = renderer.runtime
    ctx, queue, mf = rt.context, rt.queue, cl.mem_flags
    W, H = int(scene.render.width), int(scene.render.height)
    dtype = renderer._dtype(scene)
    values, nt, stride = renderer._values(ep, scene, None, dtype, any_strata=True)
    cfg = ep.structure.config
    p_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=values)
    dummy = cl.Buffer(ctx, mf.READ_WRITE, 16)
    cone_args = _cone_args(rt, built, p_buf, dtype, W, H, (0, 0, W, H), nt, dummy)
    slots, per_item, step = _lanes(count, nt, cfg.lanes)
    pixels = np.arange(W * H, dtype=np.int32)
    out = np.empty((W * H, count, SAMPLE_VALUES), np.float32)
    list_buf = cl.Buffer(ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=pixels)
    acc_buf, blk_buf = (cl.Buffer(ctx, mf.READ_WRITE, W * H * v * 4) for v in (SUMS, MAX_BLOCKS))  # scratch
    err_buf = cl.Buffer(ctx, mf.READ_WRITE, W * H * 4)
    for c0 in range(0, len(pixels), step):
        n = min(step, len(pixels) - c0)
        o_buf = cl.Buffer(ctx, mf.WRITE_ONLY, n * count * SAMPLE_VALUES * 4)
        rt.kernel(built, "clbox_render3d_nested")(
            queue, (-(-n // per_item),), (1,), p_buf, np.int32(nt), np.int32(stride), np.int32(0), np.int32(0),
            np.int32(W), np.int32(W), np.int32(H), np.int32(0), np.int32(0), np.int32(count), np.int32(slots),
            list_buf, np.int32(c0), np.int32(n), *cone_args, *(np.int32(v) for v in _round_blocks(0, count)),
            acc_buf, blk_buf, err_buf, np.int32(1), o_buf, *([dummy] * len(_DATA)))
        cl.enqueue_copy(queue, out[c0:c0 + n], o_buf, is_blocking=True)
    return out.reshape(H, W, count, SAMPLE_VALUES)
