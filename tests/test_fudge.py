"""render.fudge (a number or "auto") and render.de ("scalar" or "stretch"), issue 22: located errors, the
stretch rule against the scalar one where they must agree, and what "auto" records."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from clbox.engine import Renderer
from clbox.engine.fudge import NOMINAL, fudge_value, resolve, step_value, stepped
from clbox.engine.program import build_source
from clbox.errors import SceneError
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "animations" / "paper"


@pytest.mark.parametrize("value, message", [
    ("-1", "render.fudge must be > 0, got -1.0"),
    ("0", "render.fudge must be > 0, got 0.0"),
    ('"fast"', 'render.fudge must be a number or "auto", got "fast"'),
    ("true", 'render.fudge must be a number or "auto", got a boolean (true)'),
    ("11", "render.fudge must be <= 10.0, got 11.0"),
])
def test_a_bad_fudge_is_a_located_error(tmp_path, value, message):
    p = tmp_path / "s.toml"
    p.write_text(f"[fractal]\ndim = 3\n\n[render]\nwidth = 8\nfudge = {value}\n")
    with pytest.raises(SceneError) as err:
        load_scene(p)
    assert f"s.toml:6:1: {message}" in str(err.value)


def test_a_bad_fudge_or_de_on_the_command_line_names_the_override():
    with pytest.raises(SceneError, match=r'--set render.fudge=fast: render.fudge must be a number or "auto"'):
        load_scene(PAPER / "fig3d.toml", ["render.fudge=fast"])
    with pytest.raises(SceneError, match=r'render.de must be one of "scalar", "stretch"'):
        load_scene(PAPER / "fig3d.toml", ["render.de=exact"])
    assert load_scene(PAPER / "fig3d.toml", ["render.fudge=auto"]).render.fudge == "auto"


def test_a_smaller_step_keeps_the_surface_and_takes_more_steps():
    scene = load_scene(PAPER / "fig3d.toml")
    careful = stepped(scene, scene.render.fudge / 8)
    assert step_value(scene) == scene.render.fudge and step_value(careful) == scene.render.fudge / 8
    assert (careful.render.fudge, careful.render.detail) == (scene.render.fudge, scene.render.detail)
    assert careful.render.max_steps == 8 * scene.render.max_steps
    assert stepped(scene, 2 * scene.render.fudge).render.max_steps == scene.render.max_steps  # never fewer


def test_a_step_equal_to_the_fudge_is_the_march_as_it_was(renderer):
    """render.step = fudge (or 0) marches the reference's single factor bit for bit."""
    scene = load_scene(PAPER / "fig3d.toml", ["render.width=48", "render.height=27"])
    a = renderer.render(scene, passes=("Z", "steps", "RGBA")).passes
    b = renderer.render(scene.replace(**{"render.step": scene.render.fudge}), passes=("Z", "steps", "RGBA")).passes
    assert all(np.array_equal(a[k], b[k]) for k in a)
    c = renderer.render(stepped(scene, scene.render.fudge / 4), passes=("Z", "steps")).passes
    assert c["steps"].mean() > 2 * a["steps"].mean()
    hit = np.isfinite(a["Z"]) & np.isfinite(c["Z"])
    assert hit.mean() > 0.9 and np.median(np.abs(c["Z"][hit] - a["Z"][hit]) / a["Z"][hit]) < 1e-3  # same surface


def test_the_stretch_rule_leaves_a_spheres_dr_as_it_is(renderer):
    """A sphere's fold is conformal: its gradient is 0, the stretch 1, and the frame the scalar rule's."""
    sets = ["render.width=48", "render.height=27"]
    scalar = load_scene(PAPER / "fig1a.toml", sets)
    stretch = load_scene(PAPER / "fig1a.toml", [*sets, "render.de=stretch"])
    assert build_source(stretch).structure.stretch and "CLBOX_DE_STRETCH" in build_source(stretch).source
    a = renderer.render(scalar, passes=("Z", "steps")).passes
    b = renderer.render(stretch, passes=("Z", "steps")).passes
    assert np.array_equal(a["Z"], b["Z"]) and np.array_equal(a["steps"], b["steps"])


def test_the_stretch_rule_marches_more_steps_for_a_cube_and_packet_equals_scalar():
    scene = load_scene(PAPER / "fig3d.toml", ["render.width=32", "render.height=18", "render.de=stretch"])
    packet, scalar = Renderer(kernel="packet"), Renderer(kernel="scalar")
    a = packet.render(scene, passes=("Z", "steps")).passes
    b = scalar.render(scene, passes=("Z", "steps")).passes
    assert np.array_equal(a["Z"], b["Z"]) and np.array_equal(a["steps"], b["steps"])
    plain = packet.render(scene.replace(**{"render.de": "scalar"}), passes=("steps",)).passes
    assert a["steps"].mean() > 1.2 * plain["steps"].mean()  # the true stretch: a smaller DE, more steps


def test_auto_is_resolved_before_the_march_and_a_number_passes_through(renderer):
    scene = load_scene(PAPER / "fig3d.toml", ["render.width=32", "render.height=18"])
    assert resolve(scene, renderer) == (scene, None)
    assert fudge_value(scene.replace(**{"render.fudge": "auto"})) == NOMINAL
    two_d = load_scene(PAPER / "fig3a.toml", ["render.fudge=auto"])
    assert resolve(two_d, renderer) == (two_d.replace(**{"render.fudge": NOMINAL}), None)


def test_the_overstep_pass_marks_hits_that_went_into_the_surface(renderer):
    """Mandelbulber2's missed DE as a pass: 1 where the DE at the hit x fudge is below 0.1 x the threshold;
    its share of the hits is the frame's log entry, and a reckless step makes more of them."""
    from clbox.engine.fudge import small

    scene = small(load_scene(PAPER / "fig3d.toml"), (64, 36))
    frame = renderer.render(scene, passes=("Z", "overstep"))
    over, z = frame.passes["overstep"], frame.passes["Z"]
    assert set(frame.passes) == {"Z", "overstep"} and over.shape == z.shape
    assert set(np.unique(over)) <= {0.0, 1.0} and not over[~np.isfinite(z)].any()
    assert frame.meta["overstep_share"] == pytest.approx(over.sum() / np.isfinite(z).sum())
    reckless = renderer.render(stepped(scene, 2.0), passes=("overstep",))
    assert reckless.meta["overstep_share"] > 3 * frame.meta["overstep_share"] > 0
    assert frame.march() == {"overstep_share": round(frame.meta["overstep_share"], 6)}


def test_a_still_logs_the_step_auto_chose_and_its_overstep_share(tmp_path, renderer):
    from click.testing import CliRunner

    from clbox.cli import cli
    from clbox.jobs.still import render_still

    sets = ["fractal.shape=box(2.528, 0.632, 2.528)", "render.fudge=auto", "render.width=64", "render.height=36"]
    march = render_still(PAPER / "fig3d.toml", tmp_path / "box.exr", overrides=sets, progress=False,
                         renderer=renderer)["march"]
    assert march["fudge"] == NOMINAL and 0.04 < march["step"] < 0.3 and 0 <= march["overstep_share"] < 1
    assert march["mask_differ"] <= 0.0025 and march["deeper_of_hits"] <= 0.005
    r = CliRunner().invoke(cli, ["render", str(PAPER / "fig3d.toml"), "-o", str(tmp_path / "cli.exr"),
                                 *[x for s in sets for x in ("--set", s)]])
    assert r.exit_code == 0, r.output
    assert f"render.step {march['step']:.4g}" in r.output and "overstep" in r.output


def test_auto_is_measured_per_view_except_in_an_interactive_one():
    r = Renderer()
    a = load_scene(PAPER / "fig3d.toml", ["render.fudge=auto", "fractal.shape=box(2.528, 0.632, 2.528)"])
    b = a.replace(**{"camera.fov": 40.0})
    assert resolve(a, r)[1] is not resolve(b, r)[1]  # each frame's own camera: any order gives the same pixels
    r.auto_camera = False  # the studio: once per fractal
    c = a.replace(**{"fractal.scale": 1.9})
    assert resolve(c, r)[1] is resolve(c.replace(**{"camera.fov": 40.0}), r)[1]


def test_auto_with_a_step_given_is_not_measured(renderer):
    scene = load_scene(PAPER / "fig3d.toml", ["render.fudge=auto", "render.step=0.2"])
    resolved, measured = resolve(scene, renderer)
    assert measured is None and (resolved.render.fudge, resolved.render.step) == (NOMINAL, 0.2)


def test_the_studios_host_sketch_takes_autos_surface():
    from clbox.studio.sketch import sketch_3d

    scene = load_scene(PAPER / "fig3d.toml", ["render.fudge=auto"])
    img = sketch_3d(scene, 16, 9, max_steps=40)
    assert img.shape == (9, 16, 4) and np.isfinite(img).all()


def test_a_formulas_shape_folds_take_the_stretch_rule_too():
    """render.de = "stretch" in the generated loop (shapefold, shapeinvert): a sphere's frame is the scalar
    rule's bit for bit, a cube's marches more steps; packet = scalar."""
    from clbox.engine.preset import generated

    base = load_scene(ROOT / "animations" / "formulas" / "amazing_surf_cube.toml",
                      ["render.width=32", "render.height=18", "render.noise=0", "render.aa=1"])
    packet, scalar = Renderer(kernel="packet"), Renderer(kernel="scalar")
    with generated():
        a = packet.render(base.replace(**{"render.de": "stretch"}), passes=("Z", "steps")).passes
        b = scalar.render(base.replace(**{"render.de": "stretch"}), passes=("Z", "steps")).passes
        plain = packet.render(base, passes=("steps",)).passes
    assert np.array_equal(a["Z"], b["Z"]) and np.array_equal(a["steps"], b["steps"])
    assert a["steps"].mean() > 1.1 * plain["steps"].mean()
    for family in ("apollonian", "pseudo_kleinian"):  # shapeinvert of a sphere, plain and inside=1
        sphere = load_scene(ROOT / "animations" / "formulas" / f"{family}.toml",
                            ["render.width=32", "render.height=18", "render.noise=0", "render.aa=1"])
        c = packet.render(sphere, passes=("Z", "steps")).passes
        d = packet.render(sphere.replace(**{"render.de": "stretch"}), passes=("Z", "steps")).passes
        assert np.array_equal(c["Z"], d["Z"]) and np.array_equal(c["steps"], d["steps"]), family


def test_the_logs_overstep_share_is_estimated_from_a_sample_of_the_hits(renderer):
    from clbox.engine.fudge import small
    from clbox.engine.overstep import overstep_plane, overstep_share

    scene = stepped(small(load_scene(PAPER / "fig3d.toml"), (96, 54)), 1.5)  # a bold step: many oversteps
    p = renderer.render(scene, passes=("P", "distance")).passes
    _, full = overstep_plane(renderer, scene, p["P"], p["distance"])
    assert full > 0.02
    assert abs(overstep_share(renderer, scene, p["P"], p["distance"], sample=1000) - full) < 0.02
    assert overstep_share(renderer, scene, p["P"], p["distance"], sample=10**6) == pytest.approx(full)
