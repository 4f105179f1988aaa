"""The overstep pass: which hits went into the surface (Mandelbulber2's "missed DE").

A march stops where DE x fudge < t x detail; a hit whose DE there, times the fudge, is far below that
threshold (< ``OVERSTEP`` of it) was not approached from outside but stepped over: the ray went into the
surface, and its depth and normal are those of an interior point. The pass is 1 there, 0 elsewhere (and
on misses); the frame's share of such hits goes in its log. It is computed from the frame's P and
distance passes by the device's own DE at the hit points (one DE a hit pixel, ~1% of a march), so a
tile, a stereo eye or an adaptive frame gets it exactly as a whole frame does.
"""
from __future__ import annotations

import numpy as np

OVERSTEP = 0.1  # a hit whose stepped DE is below this share of its threshold went into the surface
PASS = "overstep"


def overstep_plane(renderer, scene, P: np.ndarray, distance: np.ndarray) -> tuple[np.ndarray, float]:
    """(the overstep pass, float32 H x W of 0/1, and the share of hits it marks) from a frame's passes."""
    from .fudge import fudge_value

    distance = np.asarray(distance, dtype=np.float64)
    hit = np.isfinite(distance)
    out = np.zeros(distance.shape, dtype=np.float32)
    if not hit.any():
        return out, 0.0
    de = renderer.de_points(scene, np.asarray(P, dtype=np.float64)[hit])[:, 0]
    over = de * fudge_value(scene) < OVERSTEP * distance[hit] * float(scene.render.detail)
    out[hit] = over.astype(np.float32)
    return out, float(np.mean(over))
