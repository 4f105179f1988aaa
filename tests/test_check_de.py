"""clbox check-de: the scene's march against a careful one on a small frame, and the step factor bisection."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.errors import ClboxError
from clbox.jobs.check_de import check_de, compare
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
FIG1A = ROOT / "animations" / "paper" / "fig1a.toml"
FIG3D = ROOT / "animations" / "paper" / "fig3d.toml"


def test_compare_counts_holes_spurious_hits_and_deeper_hits():
    inf = np.inf
    ref = np.array([[1.0, 1.0, inf, 2.0]])
    z = np.array([[inf, 1.2, 3.0, 2.01]])
    c = compare(z, ref, 0.5)
    assert (c.holes, c.spurious, c.deeper, c.pixels) == (1, 1, 1, 4) and c.differ == 0.75


def test_a_reckless_step_factor_goes_deeper_than_the_careful_march_and_a_smaller_one_less(renderer):
    """Fig. 3d's interior with a thin box (largest stretch 11.4) oversteps at its 0.373: ~1.9% of the pixels
    land > 5% deeper than a march to the same surface in 8x smaller steps; a reckless step more, and the
    bisection's smaller steps less. (Against a careful march with a smaller factor alone, whose surface is
    thicker, every bolder march read "deeper": 20-50% of pixels, the first version of this comparison.)"""
    scene = load_scene(FIG3D, ["fractal.shape=box(2.528, 0.632, 2.528)"])
    at_own = check_de(scene, renderer, size=(64, 36), target=0.005, bisect_steps=4)
    assert not at_own.ok and at_own.at_scene.deeper > 0.01 * at_own.at_scene.pixels
    assert at_own.best is not None and at_own.best < 0.3
    reckless = check_de(scene.replace(**{"render.step": 2.0}), renderer, size=(64, 36), target=0.005,
                        bisect_steps=1)
    assert reckless.at_scene.differ > 2 * at_own.at_scene.differ
    assert at_own.floor is not None and at_own.floor.differ < at_own.at_scene.differ / 4  # the measure's own noise
    lines = "\n".join(at_own.lines())
    assert "does not meet the target" in lines and f"set render.step = {at_own.best:.4g}" in lines


def test_auto_measures_a_factor_that_meets_its_targets_where_the_fixed_one_does_not(renderer):
    """render.fudge = "auto" keeps the NOMINAL surface and steps by the largest factor its own small
    frame shows safe: the thin box's interior within issue 22's targets at a size it did not measure at."""
    from clbox.engine.fudge import AUTO_DEEPER, AUTO_MASK, NOMINAL, resolve

    scene = load_scene(FIG3D, ["fractal.shape=box(2.528, 0.632, 2.528)", "render.fudge=auto"])
    resolved, measured = resolve(scene, renderer)
    assert measured is not None and measured.step < 0.3
    assert measured.at_choice.mask <= AUTO_MASK and measured.at_choice.deeper_of_hits <= AUTO_DEEPER
    assert (resolved.render.fudge, resolved.render.step) == (NOMINAL, measured.step)  # the surface kept
    assert resolved.render.detail == scene.render.detail
    assert resolve(scene, renderer)[1] is measured  # once per scene and process
    checked = check_de(scene, renderer, size=(80, 45), target=0.01, bisect_steps=1)
    assert checked.auto is measured and checked.at_scene.fudge == measured.step
    assert checked.at_scene.mask <= 0.005 and checked.at_scene.deeper_of_hits < 0.01  # the targets
    assert "render.fudge = \"auto\" chose" in "\n".join(checked.lines())
    frame = renderer.render(scene.replace(**{"render.width": 32, "render.height": 18}), passes=("Z",))
    assert frame.meta["fudge_auto"]["step"] == pytest.approx(measured.step, rel=1e-5)  # the size is not the key


def test_check_de_refuses_2d_and_bad_targets(renderer):
    with pytest.raises(ClboxError, match="for 3D and 4D scenes"):
        check_de(load_scene(ROOT / "animations" / "paper" / "fig3a.toml"), renderer)
    with pytest.raises(ClboxError, match="share of pixels between 0 and 1"):
        check_de(load_scene(FIG1A), renderer, target=5)


def test_the_cli_exits_1_when_the_scene_does_not_meet_its_target():
    r = CliRunner().invoke(cli, ["check-de", str(FIG1A), "--size", "48x27", "--target", "90%"])
    assert r.exit_code == 0, r.output
    assert "meets the target (90% of pixels)" in r.output and "the largest step within 90%" in r.output
    r = CliRunner().invoke(cli, ["check-de", str(FIG3D), "--size", "48x27", "--target", "0.0001%",
                                 "--set", "fractal.shape=supershape3(8, 0.3, 0.3, 0.3, 1, 1)"])
    assert r.exit_code == 1 and "does not meet the target" in r.output
    assert "overstep (the stepped DE at the hit below 0.1 x its threshold" in r.output
    assert "fractal.shape: largest stretch of one inversion 1.680" in r.output
    r = CliRunner().invoke(cli, ["check-de", str(FIG1A), "--target", "lots"])
    assert r.exit_code == 2 and "a share such as 0.1%" in r.output


@pytest.mark.parametrize("sets, jumps, shape_stretch", [
    ([], False, 1.0),  # Fig. 1a: a sphere in a sphere, the constant H^2/L^2 = 4 is the inversion's value there
    (["fractal.shape=cube(1)"], True, 3.146),  # the same constant against a cube: it jumps
    (["fractal.shape=cube(1)", 'fractal.min_scale="ratio"'], False, 3.146),  # ratio mode: continuous
    (["fractal.shape=cube(1)", 'fractal.min_scale="ratio"', "fractal.min_center=[0.1, 0, 0]"], True, 3.146),
])
def test_the_fold_report_names_each_shapes_stretch_and_a_jump_at_the_min_boundary(sets, jumps, shape_stretch):
    from clbox.jobs.check_de import fold_report

    lines = fold_report(load_scene(FIG1A, sets))
    assert lines[0].startswith(f"fractal.shape: largest stretch of one inversion {shape_stretch:.3f}")
    assert lines[1].startswith("fractal.min_shape: largest stretch of one inversion 1.000 (a sphere")
    assert ("jumps at the min-shape boundary" in lines[2]) is jumps
    assert ("continuous" in lines[2]) is not jumps


def test_the_overstep_share_grows_with_a_reckless_step_factor(renderer):
    """Mandelbulber2's missed DE: hits whose stepped DE is far below the threshold went into the surface.
    Fig. 3d's interior at 64x36 (measured 0.1% careful, 0.7% at its 0.373, 16% at 2.0)."""
    from clbox.engine.fudge import small, stepped
    from clbox.jobs.check_de import overstep_share

    scene = small(load_scene(FIG3D), (64, 36))
    careful, own, reckless = (overstep_share(renderer, stepped(scene, f)) for f in (0.05, 0.373102, 2.0))
    assert careful < 0.005 < own < 0.05 < reckless
