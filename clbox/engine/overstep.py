"""The overstep pass: which hits went into the surface (Mandelbulber2's "missed DE").

A march stops where DE x fudge < t x detail; a hit whose DE there, times the fudge, is far below that
threshold (< ``OVERSTEP`` of it) was not approached from outside but stepped over: the ray went into the
surface, and its depth and normal are those of an interior point. The pass is 1 there, 0 elsewhere (and
on misses); the frame's share of such hits goes in its log. It is computed from the frame's P and
distance passes by the device's own DE at the hit points (the pass: one DE a hit pixel; the log's share
without the pass: at most LOG_SAMPLE hits, evenly spread, measured to cost 7% of a 4D EXR render's CPU
otherwise), so a tile, a stereo eye or an adaptive frame gets it as a whole frame does.
"""
from __future__ import annotations

import numpy as np

OVERSTEP = 0.1  # a hit whose stepped DE is below this share of its threshold went into the surface
PASS = "overstep"
LOG_SAMPLE = 4096  # the log's share without the pass: from this many hits at most, evenly spread (+-0.8% at 2 sigma)


def _overstepped(renderer, scene, P: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """Which of these hits (points P, ray distances) went into the surface."""
    from .fudge import fudge_value

    de = renderer.de_points(scene, P)[:, 0]
    return de * fudge_value(scene) < OVERSTEP * distance * float(scene.render.detail)


def overstep_plane(renderer, scene, P: np.ndarray, distance: np.ndarray) -> tuple[np.ndarray, float]:
    """(the overstep pass, float32 H x W of 0/1, and the share of hits it marks) from a frame's passes."""
    distance = np.asarray(distance, dtype=np.float64)
    hit = np.isfinite(distance)
    out = np.zeros(distance.shape, dtype=np.float32)
    if not hit.any():
        return out, 0.0
    over = _overstepped(renderer, scene, np.asarray(P, dtype=np.float64)[hit], distance[hit])
    out[hit] = over.astype(np.float32)
    return out, float(np.mean(over))


def overstep_share(renderer, scene, P: np.ndarray, distance: np.ndarray, sample: int = LOG_SAMPLE) -> float:
    """The share of a frame's hits that overstepped, from at most ``sample`` of them evenly spread (the
    frame's log, where the pass was not asked for: ~1/100 of a march's DEs for the whole frame otherwise)."""
    distance = np.asarray(distance, dtype=np.float64).ravel()
    idx = np.nonzero(np.isfinite(distance))[0]
    if not len(idx):
        return 0.0
    idx = idx[np.linspace(0, len(idx) - 1, min(sample, len(idx))).astype(np.int64)]
    pts = np.asarray(P, dtype=np.float64).reshape(-1, 3)[idx]
    return float(np.mean(_overstepped(renderer, scene, pts, distance[idx])))
