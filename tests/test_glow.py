"""Glow (shading.glow, glow_max; the reference DE-Raytracer's): rays that miss get glow by how many
steps they marched, hits keep their colour; strength 0 is the old image; packet = scalar."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from clbox.engine import Renderer, bound
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]


def test_glow_lights_misses_by_their_steps_only():
    s = load_scene(ROOT / "animations" / "paper" / "fig1a.toml").replace(
        **{"render.width": 64, "render.height": 36, "shading.fog": 0.0})
    # glow counts every march step of a miss, so it turns the empty-space bound off (clbox.engine.bound):
    # the image it adds to is the unbounded march's
    with bound.disabled():
        plain = Renderer().render(s).passes
    glowing = s.replace(**{"shading.glow": (1.0, 0.5, 0.2, 0.8), "shading.glow_max": 30.0})
    g = Renderer().render(glowing).passes
    miss = np.isinf(plain["Z"])
    assert miss.any() and (~miss).any()
    assert np.array_equal(g["RGBA"][~miss], plain["RGBA"][~miss])  # hits keep their colour
    lift = g["RGBA"][..., 0] - plain["RGBA"][..., 0]
    steps = plain["steps"]
    # more steps, more glow: misses that marched long (grazing the box) glow more than open sky
    long, short = miss & (steps >= np.percentile(steps[miss], 75)), miss & (steps <= np.percentile(steps[miss], 25))
    assert lift[long].mean() > lift[short].mean() > 0
    assert (g["RGBA"][..., 0] >= g["RGBA"][..., 2] - 1e-6)[miss].all()  # the glow's own colour (red > blue)
    scalar = Renderer(kernel="scalar").render(glowing).passes
    assert all(np.array_equal(g[p], scalar[p], equal_nan=True) for p in g)
