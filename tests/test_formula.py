"""Formulas (clbox.formula): the iteration as a pipeline of transforms in the DSL's call syntax. The
paper's kinds as presets iterate to the Mandelbox reference's bits; every transform's float64 reference
does what its doc says and its dr rule bounds its Jacobian (equal where it is conformal); stages follow
Mandelbulber2's hybrid walk; every mistake is a located error."""
from __future__ import annotations

import glob
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.engine import reference as ref
from clbox.errors import DslError
from clbox.formula import TRANSFORMS, compile_formula, compile_pipeline, compile_stage
from clbox.formula.presets import scene_formula
from clbox.formula.reference import _Bound, iterate
from clbox.formula.transforms import State
from clbox.scene.loader import load_scene
from clbox.shapes import stretch as st

ROOT = Path(__file__).resolve().parents[1]
PAPER = sorted(p for p in glob.glob(str(ROOT / "animations" / "paper" / "*.toml")))


@pytest.mark.parametrize("path", [p for p in PAPER if load_scene(p).fractal.dim >= 3], ids=lambda p: Path(p).stem)
def test_the_paper_kinds_as_formulas_iterate_to_the_references_bits(path):
    scene = load_scene(path)
    formula, julia = scene_formula(scene)
    rng = np.random.default_rng(7)
    pts = np.concatenate([np.asarray(scene.camera.eye) + rng.normal(scale=0.4, size=(800, 3)),
                          rng.uniform(-3.5, 3.5, size=(800, 3))])
    lifted = ref.lift(scene, pts)
    de0, it0, _ = ref.Fold(scene).de(lifted)
    de1, it1, _, _ = iterate(formula, lifted, int(scene.fractal.iterations), float(scene.fractal.bailout),
                             dict(scene.params), julia)
    assert np.array_equal(it0, it1) and len(np.unique(it0)) > 2
    assert np.array_equal(de0, de1)


@pytest.mark.parametrize("path", [p for p in PAPER if load_scene(p).fractal.dim == 2], ids=lambda p: Path(p).stem)
def test_the_2d_paper_kinds_as_formulas_escape_as_the_reference_does(path):
    """Without the z terms (which only the Mandelbox kind's 2D fold has), a 2D paper scene is its pipeline:
    the same escape iteration at every point, with the picture's pre-iterations; a rotated fold too."""
    for changes in ({}, {"fractal.rotation_angle": 17.0}):
        scene = load_scene(path).replace(**{"fractal.z1": 0.0, "fractal.z2": 0.0, **changes})
        formula, julia = scene_formula(scene)
        rng = np.random.default_rng(7)
        pts = rng.uniform(-2.5, 2.5, size=(3000, 2))
        pre = int(scene.shading2d.pre_iterations)
        want = ref.Fold(scene).escape_2d(pts, pre)
        _, got, _, _ = iterate(formula, pts, int(scene.fractal.iterations), float(scene.fractal.bailout),
                               dict(scene.params), julia, test_after=pre)
        assert len(np.unique(want)) > 2 and np.array_equal(got, want), (changes, np.mean(got == want))
    with pytest.raises(ValueError, match="z1 or z2"):
        scene_formula(load_scene(path).replace(**{"fractal.z1": 0.3}))


def _one(text: str, dim: int, z: np.ndarray, c: np.ndarray | None = None):
    (t,) = compile_stage(text, dim)
    s = State(np.array(z, float), np.ones(len(z)), np.zeros_like(z) if c is None else np.array(c, float))
    t.transform.apply(s, t.values({}), tuple(_Bound(x.shape, {}) for x in t.shapes), dim)
    return s


def test_each_transform_does_what_its_doc_says():
    z = np.array([[1.5, -0.5, -2.5], [0.2, 0.9, -0.1]])
    np.testing.assert_allclose(_one("boxfold(1)", 3, z).z, [[0.5, -0.5, 0.5], [0.2, 0.9, -0.1]])
    np.testing.assert_allclose(_one("boxfold(1, z=3)", 3, z).z, [[0.5, -0.5, -2.5], [0.2, 0.9, -0.1]])
    np.testing.assert_allclose(_one("absfold", 3, z).z, np.abs(z))
    np.testing.assert_allclose(_one("sortfold()", 3, z).z, [[1.5, -0.5, -2.5], [0.9, 0.2, -0.1]])
    np.testing.assert_allclose(_one("planefold(x=1)", 3, z).z, [[1.5, -0.5, -2.5], [0.2, 0.9, -0.1]])
    np.testing.assert_allclose(_one("planefold(x=-1)", 3, z).z, [[-1.5, -0.5, -2.5], [-0.2, 0.9, -0.1]])
    np.testing.assert_allclose(_one("rotate(z=90)", 3, np.array([[1.0, 0, 0]])).z, [[0, 1, 0]], atol=1e-15)
    np.testing.assert_allclose(_one("turn(120)", 3, np.array([[1.0, 0, 0]])).z, [[0, 1, 0]], atol=1e-15)
    np.testing.assert_allclose(_one("translate(x=1, z=-1)", 3, z).z, z + [1, 0, -1])
    s = _one("scale(3, x=1)", 3, z)
    np.testing.assert_allclose(s.z, 3 * (z - [1, 0, 0]) + [1, 0, 0])
    assert np.all(s.dr == 3)
    s = _one("addc(2)", 3, z, c=np.full_like(z, 0.5))
    np.testing.assert_allclose(s.z, z + 1.0)
    assert np.all(s.dr == 2)
    c = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    np.testing.assert_allclose(_one("addc(swap=1)", 3, z, c=c).z, z + c[:, [1, 0, 2]])
    np.testing.assert_allclose(_one("wrap(2)", 3, z).z, [[-0.5, -0.5, -0.5], [0.2, 0.9, -0.1]])
    np.testing.assert_allclose(_one("tile(x=2, y=1.9, oy=0)", 3, z).z, [[-0.5, 1.4, -2.5], [0.2, 0.9, -0.1]])
    above = np.array([[0.0, 1.8, 0.3], [0.0, 0.1, 0.3]])  # the line is near y = a / 2 = 0.95 at x = 0
    fold = _one("mandalayfold(1, 0.3, -0.2)", 3, np.array([[0.5, 0.2, 0.1], [3.5, 0.2, 0.1], [2.4, 0.3, 0.1]]))
    np.testing.assert_allclose(fold.z, [[0.5, 0.2, -0.1],  # inside: fo - |x - fo| = x, z + zT
                                        [1.0 - 2.5 + 0.3, 1.0 - abs(0.2 + 0.3 - 1.0), -0.1],  # the top
                                        [-0.3, 1.0 - abs(2.4 - 3.0), -0.1]])  # the edge
    np.testing.assert_allclose(_one("kleinturn(1.9, 0.073043)", 3, above).z, [[-0.073043, 0.1, -0.3],
                                                                                  [0.0, 0.1, 0.3]], atol=1e-12)
    s = _one("spherefold(0.5, 1)", 3, np.array([[0.1, 0, 0], [0.8, 0, 0], [2.0, 0, 0]]))
    np.testing.assert_allclose(s.z[:, 0], [0.4, 1 / 0.8, 2.0])
    np.testing.assert_allclose(s.dr, [4.0, 1 / 0.64, 1.0])
    s = _one("shapeinvert(cube(1))", 3, np.array([[0.5, 0.5, 0.0]]))  # rho along the diagonal: sqrt 2
    np.testing.assert_allclose(s.z, [[2.0, 2.0, 0.0]])
    s = _one("shapeinvert(sphere(1), inside=1)", 3, np.array([[2.0, 0, 0], [0.5, 0, 0]]))
    np.testing.assert_allclose(s.z[:, 0], [2.0, 2.0])


CASES = [("boxfold(1)", 3), ("absfold", 3), ("sortfold", 3), ("planefold(x=1, y=-1, d=0.2)", 3), ("rotate(x=20, y=-35)", 3),
         ("turn(40, x=1, y=2, z=0.5)", 3), ("translate(x=1)", 3), ("scale(-1.7)", 3), ("addc(1)", 3),
         ("wrap(2)", 3), ("spherefold(0.5, 1)", 3), ("shapefold(sphere(1.2), sphere(0.4))", 3),
         ("shapefold(cube(1), sphere(0.4), inner=4)", 3), ("shapeinvert(sphere(1.1))", 3),
         ("shapeinvert(cube(1))", 3), ("boxfold(1)", 4), ("rotate(xw=30)", 4), ("shapefold(hypercube(1), hypersphere(0.3))", 4),
         ("turn(30)", 2), ("boxfold(0.7)", 2), ("tile(x=2, y=1.9, z=2, oy=0)", 3), ("kleinturn(1.9, 0.073043)", 3),
         ("mandalayfold(1, 0.3, -0.2)", 3), ("mirror(x=1, y=-2, z=0.5)", 3), ("mirror(y=1)", 2),
         ("kleinturn(1.9, 0.073043)", 2), ("tile(x=2, y=1.9, oy=0)", 2)]


@pytest.mark.parametrize("text, dim", CASES)
def test_each_transforms_dr_rule_bounds_its_jacobian(text, dim):
    """dr rule vs the largest singular value of a central-difference Jacobian at random points (away from
    the folds' kinks): equal for the conformal ones, at least it for the bounds; shape inversion's scalar
    rule is the norm over sec a + tan a (clbox.shapes.stretch)."""
    (t,) = compile_stage(text, dim)
    rng = np.random.default_rng(11)
    z = rng.normal(size=(60, dim)) * 0.8

    def f(p):
        return _one(text, dim, p, c=p).z

    factor = _one(text, dim, z, c=z).dr - (1.0 if t.transform.name == "addc" else 0.0)
    sigma = st.numeric_jacobian_norm(f, z, h=1e-7)
    if t.transform.name == "addc":  # z + c with c the point: the Jacobian is 2I, the rule adds 1 to dr = 1
        np.testing.assert_allclose(sigma, 2.0, rtol=1e-6)
        return
    if t.transform.bound == "exact":
        np.testing.assert_allclose(sigma, factor, rtol=1e-5)
    elif all(x.shape.kind == "ball" for x in t.shapes):  # inversion in spheres is conformal
        np.testing.assert_allclose(sigma, factor, rtol=1e-5)
    else:  # a shape other than a sphere: the scalar factor under-counts, by the stretch where it inverts
        assert np.all(sigma >= factor * (1 - 1e-6)) and np.any(sigma > 1.05 * factor)


def test_stages_follow_the_hybrid_walk():
    f = compile_formula([("boxfold(1)", {"iterations": 2}), "scale(2)"], 3)
    assert f.sequence(7) == [0, 0, 1, 0, 0, 1, 0]
    prelude = compile_formula(["absfold", "boxfold(1)", "scale(2)"], 3, repeat_from=1)
    assert prelude.sequence(6) == [0, 1, 2, 1, 2, 1]
    ranged = compile_formula([("boxfold(1)", {"start": 2}), ("scale(2)", {"stop": 3})], 3)
    assert ranged.sequence(6) == [1, 1, 0, 0, 0, 0]  # stage 1 from iteration 2, stage 2 before 3
    ended = compile_formula([("boxfold(1)", {"stop": 2}), ("scale(2)", {"stop": 3})], 3)
    assert ended.sequence(10) == [0, 1, 1]  # stage 1 ends at 2, stage 2 at 3: then none is in range


@pytest.mark.parametrize("text, dim, message, col", [
    ("boxfold(1); scael(2)", 3, "unknown transform 'scael' (did you mean scale?)", 13),
    ("boxfold(1); shapefold(cueb(2), sphere(1))", 3, "unknown shape or function 'cueb' (did you mean cube?)", 23),
    ("shapefold(1, sphere(1))", 3, "shapefold needs a shape here (e.g. cube(1)), but this is a number", 11),
    ("scale(cube(1))", 3, "scale needs a number here, but this is a shape", 7),
    ("boxfold(1, 2)", 3, "boxfold takes at most 1 number after its shapes", 12),
    ("shapeinvert()", 3, "shapeinvert takes 1 shape first (I), got 0", 1),
    ("boxfold(q=1)", 3, "boxfold has no keyword 'q'", 9),
    ("rotate(w=10)", 3, "rotate has no keyword 'w'", 8),
    ("turn(10)", 4, "turn is not a transform of 4D formulas", 1),
    ("spherefold(min=-1)", 3, "spherefold: min must be > 0, got -1", 1),
    ("planefold(d=1)", 3, "planefold needs the plane's normal", 1),
    ("tile(ox=1)", 3, "tile needs a period on at least one axis", 1),
    ("tile(x=0)", 3, "tile: the x period must be > 0", 1),
    ("addc(swap=$s)", 3, "addc's swap must be a number, not an expression of $params", 1),
    ("let a = 1; scale(a)", 3, "a formula's transforms take no let bindings", 1),
    ("1 + 2", 3, "a formula is a list of transforms", 1),
    (" ; ", 3, "an empty formula", 1),
])
def test_every_mistake_is_a_located_error(text, dim, message, col):
    with pytest.raises(DslError) as info:
        compile_stage(text, dim)
    assert message in info.value.message and info.value.span.col == col, (info.value.message, info.value.span)
    assert text.strip(" ;") in str(info.value) or text == " ; "  # the whole text quoted, not the piece alone


def test_stage_and_final_errors():
    with pytest.raises(DslError, match="iterations must be at least 1"):
        compile_formula([("boxfold(1)", {"iterations": 0})], 3)
    with pytest.raises(DslError, match=r"the iteration range \[3, 2\) is empty or out of order"):
        compile_formula([("boxfold(1)", {"start": 3, "stop": 2})], 3)
    with pytest.raises(DslError, match="unknown final DE 'linaer' \\(did you mean linear\\?\\)"):
        compile_formula(["boxfold(1)"], 3, final="linaer")
    with pytest.raises(DslError, match="repeat_from must name a stage, 1 to 1"):
        compile_formula(["boxfold(1)"], 3, repeat_from=1)
    with pytest.raises(DslError, match="a formula needs at least one stage"):
        compile_formula([], 3)
    f = compile_formula(["scale($s)"], 3)
    assert f.params() == {"s"}
    with pytest.raises(DslError, match="spherefold: fixed must be > 0, got -2"):
        compile_stage("spherefold(0.5, $f)", 3)[0].values({"f": -2.0})


@pytest.mark.parametrize("formula, final, needs", [
    ("boxfold(1); scale(2); addc()", "mandelbox", "shapefold or spherefold"),
    ("boxfold(1); spherefold(0.5, 1); addc()", "mandelbox", "scale"),
    ("wrap(2); scale(2)", "apollonian", "shapefold or shapeinvert or spherefold"),
    ("boxfold(1); translate(x=1)", "plane", "shapefold or shapeinvert or spherefold"),
    ("tile(x=2, y=2, z=2); shapeinvert(sphere(1))", "kleinian", "kleinturn"),
])
def test_a_final_de_the_family_cannot_use_is_refused(formula, final, needs):
    with pytest.raises(DslError, match=f"the final DE {final} needs {needs} in the formula"):
        compile_pipeline(formula, 3, final=final)
    compile_pipeline(formula, 3, final="linear")  # the linear estimate asks nothing of the family


def test_a_scene_with_a_final_de_its_family_cannot_use_points_at_formula_de(tmp_path):
    from clbox.errors import SceneError
    from clbox.scene.loader import load_scene

    p = tmp_path / "f.toml"
    p.write_text('[fractal]\ndim = 3\nkind = "formula"\nformula = "boxfold(1); scale(2); addc()"\n'
                 'formula_de = "mandelbox(S=2)"\n')
    with pytest.raises(SceneError) as err:
        load_scene(p)
    assert "f.toml:5:1: fractal.formula_de: the final DE mandelbox needs shapefold or spherefold" in str(err.value)


def test_formula_check_and_list_on_the_command_line():
    r = CliRunner().invoke(cli, ["formula", "check", "boxfold(1); shapefold(cube(2.5), sphere(1)); scale(2); addc()",
                                 "--final", "mandelbox"])
    assert r.exit_code == 0, r.output
    assert "stage 1: 1 iteration at a time" in r.output and "dr: dr <- |S| dr" in r.output
    assert "final DE: mandelbox" in r.output and "warning: shapefold with a shape other than a sphere" in r.output
    r = CliRunner().invoke(cli, ["formula", "check", "absfold; sortfold", "wrap(2)", "--iterations", "2,1",
                                 "--repeat-from", "2", "--sequence", "6"])
    assert r.exit_code == 0 and "sequence: 1 1 2 2 2 2" in r.output and "warning" not in r.output
    bad = CliRunner().invoke(cli, ["formula", "check", "boxfold(1); scael(2)"])
    assert bad.exit_code == 1 and "<formula>:1:13: unknown transform 'scael'" in bad.output
    listed = CliRunner().invoke(cli, ["formula", "list"])
    assert listed.exit_code == 0 and all(name + "(" in listed.output for name in TRANSFORMS if name != "turn")
    assert "final DE rules" in listed.output and "apollonian" in listed.output


def test_docs_list_every_transform_as_the_registry_does():
    doc = (ROOT / "docs" / "formulas.md").read_text()
    listed = CliRunner().invoke(cli, ["formula", "list", "--dim", "3"]).output
    assert listed.strip() in doc  # regenerate with: clbox formula list --dim 3



def test_one_text_lays_out_its_stages_with_stage_and_repeat():
    from clbox.formula import compile_pipeline

    f = compile_pipeline("boxfold(1); scale(2); addc(); stage(2, start=1); absfold; sortfold; scale(2); repeat(1)", 3)
    assert [len(st.transforms) for st in f.stages] == [3, 3] and f.stages[1].iterations == 2
    assert f.sequence(8) == [0, 1, 1, 0, 1, 1, 0, 1]
    lead = compile_pipeline("stage(3); boxfold(1); stage(1); scale(2)", 3)
    assert lead.sequence(5) == [0, 0, 0, 1, 0]
    for text, message, col in [("boxfold(1); stage(2); repeat(3)", "an empty stage at the end", 23),
                               ("boxfold(1); stage(2, top=1); scale(2)", "stage has no keyword 'top' (did you mean stop?)", 22),
                               ("boxfold(1); stage(0); scale(2)", "stage 2: iterations must be at least 1", 13),
                               ("boxfold(1); stage($k); scale(2)", "stage's iterations must be a whole number", 19),
                               ("boxfold(1); scale(2); repeat(2)", "repeat(2): the formula has 1 stage", 23),
                               ("boxfold(1); stage(2); stage(3); scale(2)", "an empty stage", 23)]:
        with pytest.raises(DslError) as info:
            compile_pipeline(text, 3)
        assert message in info.value.message and info.value.span.col == col, (text, str(info.value))
    weighted = compile_pipeline("boxfold(1); stage(1, weight=0.25); scale(2)", 3)
    assert weighted.stages[1].weight == 0.25 and any("weight 0.25 < 1" in x for x in weighted.describe())
    z = np.array([[0.3, 0.2, 0.1]])
    _, _, zz, dr = iterate(weighted, z, 2, 1e9)  # stage 1 leaves z alone, stage 2: z + (2z - z) / 4
    np.testing.assert_allclose(zz, 1.25 * z)
    np.testing.assert_allclose(dr, [0.25 * 2 + 0.75])
    cyc = compile_pipeline("wrap(2); shapeinvert(sphere(1)); cycle(1e-5)", 3)
    assert cyc.cycle == 1e-5 and any("2-cycle" in x for x in cyc.describe())
    _, it, _, _ = iterate(cyc, np.array([[0.5, 0.0, 0.0]]), 10, 1e9)  # inverted to 2, wrapped to 0, ... a cycle
    assert it[0] < 10
    with pytest.raises(DslError, match=r"cycle's eps must be a number in \(0, 1\)"):
        compile_pipeline("boxfold(1); cycle(2)", 3)
    with pytest.raises(DslError, match=r"stage's weight must be a number in \(0, 1\]"):
        compile_pipeline("boxfold(1); stage(1, weight=1.5); scale(2)", 3)
    with pytest.raises(DslError, match="lays out a formula's stages"):
        compile_stage("boxfold(1); stage(2); scale(2)", 3)
