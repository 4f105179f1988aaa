"""The nested stratified samples of adaptive renders (kernels/clbox_nested.h, engine/adaptive.py): every
prefix of 4^k samples covers the 2^k x 2^k strata once, in the pixel and on the lens; runs of nt samples
cover the time strata; a pixel stopped early is the nested grid's pixel at that count; the coherent
rounds, lane widths and builds give the same bits."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clbox.engine import Renderer, adaptive
from clbox.engine.adaptive import block_size, nested_points, round_totals
from clbox.scene.loader import load_scene

PAPER = Path(__file__).resolve().parents[1] / "animations" / "paper"
PIXELS = np.array([[0, 0], [1, 0], [17, 5], [639, 359], [1919, 1079], [123456, 7]])


@pytest.fixture(scope="module")
def points(renderer):
    return nested_points(renderer, load_scene(PAPER / "fig3c.toml"), PIXELS, 64)


def _cells(u: np.ndarray, v: np.ndarray, nx: int, ny: int) -> np.ndarray:
    return np.floor(u * nx).astype(int) * ny + np.floor(v * ny).astype(int)


@pytest.mark.parametrize("dims", [(0, 1), (2, 3)], ids=["position", "lens"])
def test_every_prefix_of_4k_covers_the_strata_once(points, dims):
    for p in points:
        u, v = p[:, dims[0]], p[:, dims[1]]
        assert ((u >= 0) & (u < 1) & (v >= 0) & (v < 1)).all()
        for k in range(4):
            n = 4 ** k
            assert sorted(_cells(u[:n], v[:n], 2 ** k, 2 ** k)) == list(range(n)), (p[0], k)


@pytest.mark.parametrize("dims", [(0, 1), (2, 3)], ids=["position", "lens"])
def test_every_aligned_block_of_2m_is_a_net(points, dims):
    """Each aligned block of 2^m samples has one sample in each elementary interval of area 2^-m (every
    shape 2^a x 2^(m-a)): a pixel stopped at any power of two, or at 3 x one, holds stratified blocks."""
    for p in points:
        u, v = p[:, dims[0]], p[:, dims[1]]
        for m in range(1, 7):
            n = 2 ** m
            for start in range(0, 64, n):
                for a in range(m + 1):
                    got = _cells(u[start:start + n], v[start:start + n], 2 ** a, 2 ** (m - a))
                    assert sorted(got) == list(range(n)), (m, start, a)


def test_pixels_take_their_own_scrambles(points):
    first = points[:, 0, :4]
    assert len({tuple(np.round(f, 6)) for f in first}) == len(PIXELS)
    # the lens point is not the position again (its index is shuffled, its scramble its own)
    assert not np.allclose(points[..., 0], points[..., 2]) and not np.allclose(points[..., 1], points[..., 3])
    # over many pixels each sample is uniform over the pixel and the lens (every level of the scramble
    # flips: a scramble whose top digit never flipped put every first sample in one quarter)
    many = nested_points(Renderer(), load_scene(PAPER / "fig3c.toml"),
                         np.stack(np.meshgrid(np.arange(80), np.arange(50)), -1).reshape(-1, 2), 3)
    for j in range(3):
        for dims in ((0, 1), (2, 3), (0, 2)):
            hist = np.histogram2d(many[:, j, dims[0]], many[:, j, dims[1]], bins=8, range=[[0, 1], [0, 1]])[0]
            chi2 = ((hist - hist.mean()) ** 2 / hist.mean()).sum()  # 63 degrees of freedom: mean 63, sd 11
            assert chi2 < 115, (j, dims, chi2)


@pytest.mark.parametrize("nt", [2, 3, 4, 5, 7, 9, 16])
def test_each_run_of_nt_samples_sees_every_time_stratum(renderer, nt):
    t = nested_points(renderer, load_scene(PAPER / "fig3c.toml"), PIXELS[:2], 4 * nt, nt)[..., 4]
    assert (t[0] == t[1]).all()  # the same for every pixel: a packet's lanes share the parameter set
    for run in range(4):
        assert sorted(t[0, run * nt:(run + 1) * nt].astype(int)) == list(range(nt))
    assert not all((t[0, r * nt:(r + 1) * nt] == np.arange(nt)).all() for r in range(4))  # shuffled


@pytest.mark.parametrize("kw", [{"kernel": "scalar"}, {"lanes": 8}, {"lanes": 16}])
def test_the_points_are_the_same_bits_in_every_build(points, kw):
    other = nested_points(Renderer(**kw), load_scene(PAPER / "fig3c.toml"), PIXELS, 64)
    assert np.array_equal(points, other)


def test_the_doubles_build_takes_the_same_points(points):
    s = load_scene(PAPER / "fig3c.toml").replace(**{"render.precision": "double"})
    other = nested_points(Renderer(), s, PIXELS, 64)
    assert other.dtype == np.float64 and np.array_equal(points.astype(np.float64), other)


def test_round_totals_stop_at_stratified_counts():
    assert round_totals(4, 64) == [4, 8, 16, 32, 64]
    assert round_totals(1, 8) == [1, 2, 4, 8]
    assert round_totals(5, 50) == [5, 8, 16, 32, 50] and round_totals(7, 7) == [7]
    for n, b in ((4, 1), (6, 1), (8, 2), (12, 2), (16, 4), (24, 4), (32, 8), (48, 8), (64, 16), (3, 0), (9, 0)):
        assert block_size(n) == b, n


def _scene(name, **changes):
    return load_scene(PAPER / f"{name}.toml").replace(
        **{"render.width": 40, "render.height": 24, "render.noise": 0.02, "render.max_samples": 16, **changes})


def _same(a, b, mask=None):
    for p in a:
        x, y = a[p], b[p]
        if mask is not None:
            x, y = x[mask], y[mask]
        if not np.array_equal(x, y, equal_nan=True):
            return False
    return set(a) == set(b)


@pytest.mark.parametrize("name, changes", [("fig3c", {}), ("fig3d", {"camera.aperture": 0.003})])
def test_a_pixel_stopped_early_is_the_nested_grid_pixel_at_that_count(renderer, name, changes):
    s = _scene(name, **changes)
    f = renderer.render(s).passes
    taken = f["samples"]
    for n in (4, 8, 16):
        stopped = taken == n
        assert stopped.any(), n
        # the nested grid of n samples: every pixel takes them in one round
        grid = renderer.render(s.replace(**{"render.min_samples": n, "render.max_samples": n})).passes
        assert (grid["samples"] == n).all()
        assert _same({p: v for p, v in f.items() if p != "samples"},
                     {p: v for p, v in grid.items() if p != "samples"}, stopped), n


@pytest.mark.parametrize("name, changes", [("fig3d", {}), ("fig3c", {"camera.aperture": 0.02})])
def test_coherent_rounds_give_the_scattered_rounds_bits(renderer, name, changes, monkeypatch):
    """Lanes that are several samples of few pixels (the default) against one sample of each of 32
    pixels (slots 1): the same sample set, the same bits."""
    s = _scene(name, **changes)
    coherent = renderer.render(s).passes
    monkeypatch.setattr(adaptive, "SLOTS_CAP", 1)
    assert _same(coherent, renderer.render(s).passes)
    monkeypatch.setattr(adaptive, "SLOTS_CAP", 4)
    assert _same(coherent, renderer.render(s).passes)


@pytest.mark.parametrize("kw", [{"lanes": 8}, {"lanes": 16}])
def test_every_lane_width_gives_the_same_bits(renderer, kw):
    s = _scene("fig5a")
    assert _same(renderer.render(s).passes, Renderer(**kw).render(s).passes)


def test_chunked_launches_give_the_same_bits(renderer, monkeypatch):
    s = _scene("fig3c")
    whole = renderer.render(s).passes
    monkeypatch.setattr(adaptive, "CHUNK_SAMPLES", 100)
    f = renderer.render(s)
    assert f.meta["launches"] > 2 * f.meta["rounds"] and _same(whole, f.passes)
