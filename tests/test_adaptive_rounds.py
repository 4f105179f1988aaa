"""Adaptive sampling's rounds on the device (kernels/clbox_rounds.h): each pixel stops where a float64
replay of the stop rule, from the same traced samples, says it should (tests/_adaptive_reference.py)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from _adaptive_reference import stop_counts

from clbox.engine import Renderer
from clbox.engine.adaptive import nested_samples, round_totals
from clbox.engine.view import scene_look
from clbox.scene.loader import load_scene

PAPER = Path(__file__).resolve().parents[1] / "animations" / "paper"


@pytest.fixture(scope="module")
def renderer():
    return Renderer()


@pytest.mark.parametrize("name, lo, hi, noise", [
    ("fig3c", 4, 16, 0.02),   # the usual rounds 4, 8, 16: blocks of 1, 2, 4
    ("fig1a", 4, 64, 0.02),   # exterior: sky stops at once, edges go on
    ("fig5a", 1, 16, 0.01),   # one first sample: the neighbourhood's spread
    ("fig3d", 3, 24, 0.02),   # 3 samples (no blocks), rounds 4, 8, 16 and a last one cut short to 24
])
def test_the_device_stops_where_the_float64_rule_does(renderer, name, lo, hi, noise):
    s = load_scene(PAPER / f"{name}.toml").replace(**{
        "render.width": 48, "render.height": 27, "render.noise": noise, "render.min_samples": lo,
        "render.max_samples": hi})
    got = renderer.render(s, passes=("RGBA", "samples")).passes["samples"].astype(int)
    want = stop_counts(nested_samples(renderer, s, hi), lo, hi, noise, scene_look(s))
    totals = round_totals(lo, hi)
    assert len(np.unique(want)) >= 3  # the case exercises several rounds
    same = got == want
    # float32 on the device against float64 here: a pixel right at the threshold may stop a round apart
    assert same.mean() >= 0.99, (same.mean(), np.unique(want, return_counts=True))
    apart = np.abs(np.searchsorted(totals, got[~same]) - np.searchsorted(totals, want[~same]))
    assert (apart == 1).all()


def test_the_kernels_pass_channels_are_the_frames():
    """clbox_nested_nearest copies each data pass by the channel counts of its own table: they must be the
    host's, in adaptive._DATA's order."""
    from clbox.engine import adaptive
    from clbox.engine.frame import PASS_CHANNELS
    from clbox.runtime import kernels_dir

    text = (kernels_dir() / "clbox_rounds.h").read_text()
    table = re.search(r"clbox_data_channels\[CLBOX_DATA_PASSES\] = \{([^}]*)\}", text).group(1)
    assert [int(v) for v in table.split(",")] == [PASS_CHANNELS[p] for p in adaptive._DATA]


def test_slots_are_a_power_of_two(monkeypatch):
    """The kernel takes lane k as slot k & (slots - 1) of pixel k >> log2(slots): any other slot count is
    refused on the host, not rendered wrong."""
    from clbox.engine import adaptive

    assert adaptive._lanes(24, 1, 32)[:2] == (8, 4)  # 24 = 8 x 3: 8 slots of 4 pixels
    monkeypatch.setattr(adaptive, "SLOTS_CAP", 3)
    with pytest.raises(ValueError, match="power of two"):
        adaptive._lanes(8, 1, 32)
