"""A float64 NumPy replay of adaptive sampling's stop rule (clbox/engine/adaptive.py's docstring), from the
samples the kernel traced (clbox.engine.adaptive.nested_samples): the counts every pixel of a whole frame
should stop at, written from the rule's definition and independent of the device's kernels
(kernels/clbox_rounds.h), which compute it in float. The display is the host's float64 reference look
(clbox.output.view.reference_look) of a grey."""
from __future__ import annotations

import numpy as np

from clbox.engine import adaptive as A
from clbox.output.view import Look, reference_look


def block_error2(lum: np.ndarray, b: int) -> np.ndarray:
    """The squared error of the mean of each row's samples from the spread of its aligned blocks of b:
    the variance of the block means over their number."""
    n = lum.shape[1]
    means = lum.reshape(len(lum), n // b, b).mean(axis=2)
    return means.var(axis=1, ddof=1) / (n // b)


def sample_error2(lum: np.ndarray) -> np.ndarray:
    """The squared standard error of the mean of each row's samples (inf below 2)."""
    n = lum.shape[1]
    return lum.var(axis=1, ddof=1) / n if n >= 2 else np.full(len(lum), np.inf)


def display_error2(mean: np.ndarray, err2: np.ndarray, look: Look) -> np.ndarray:
    """The squared error of the display of a mean linear luminance from its squared error: half the
    display's range over mean +- one standard error (cut at 0 below), squared; inf where err2 is."""
    finite = np.isfinite(err2)
    se = np.sqrt(np.where(finite, np.maximum(err2, 0.0), 0.0))

    def grey(y):
        return reference_look(np.repeat(y[..., None], 3, axis=-1), look)[..., 0]

    e = (grey(mean + se) - grey(np.maximum(mean - se, 0.0))) / 2
    return np.where(finite, e * e, np.inf)


def _neighbours(plane: np.ndarray):
    h, w = plane.shape
    p = np.pad(plane, 1, mode="edge")
    return np.stack([p[dy:dy + h, dx:dx + w] for dy in range(3) for dx in range(3)])


def stop_counts(samples: np.ndarray, lo: int, hi: int, noise: float, look: Look) -> np.ndarray:
    """The samples each pixel takes (height x width), from samples (height, width, >= hi, values) and the
    scene's look."""
    h, w = samples.shape[:2]
    lum = samples[..., 3].reshape(h * w, -1).astype(np.float64)
    steps = samples[..., 5].reshape(h * w, -1).astype(np.float64)
    hits = samples[..., 4].reshape(h * w, -1).astype(np.float64)
    taken = np.zeros(h * w, int)
    listed = np.arange(h * w)
    usable = np.ones(h * w, bool)  # blocks every round so far has tiled
    spread2 = np.zeros(h * w)
    j0 = 0
    for rnd, total in enumerate(A.round_totals(lo, hi)):
        if not len(listed):
            break
        x = lum[listed, :total]
        b = A.block_size(total)
        usable[listed] &= A._round_blocks(j0, total)[0] > 0
        err2 = sample_error2(x)
        ok = usable[listed]
        if b and ok.any():
            err2[ok] = block_error2(x[ok], b)
        err2 = display_error2(x.mean(axis=1), err2, look)
        if rnd == 0:
            first = np.zeros(h * w)
            first[listed] = err2
            if lo == 1:  # one sample: its 3x3 neighbourhood's luminances stand for its own
                near = _neighbours(lum[:, 0].reshape(h, w))
                first = display_error2(near.mean(axis=0), near.var(axis=0, ddof=1), look).ravel()
                err2 = first[listed]
            spread2 = A.NEIGHBOUR_SHARE ** 2 * _neighbours(first.reshape(h, w)).max(axis=0).ravel()
        e2 = np.maximum(err2, spread2[listed] * (lo / total) ** (2 * A.EDGE_RATE))
        cost = (steps[listed, :total].sum(axis=1) + A.COST_HIT * hits[listed, :total].sum(axis=1)) / total + A.COST_STEP
        keep = (e2 * (lo / total * A.COST_REF) > noise * noise * cost) & (total < hi)
        taken[listed] = total
        listed = listed[keep]
        j0 = total
    return taken.reshape(h, w)
