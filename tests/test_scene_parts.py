"""The scene loader's parts on their own: overrides read and applied one way, the shared position
scanner's answers for animation files, the writer (tomli-w), the DSL's one min_scale compiler and the
engine's structure signature (from clbox.ir.structure). No OpenCL needed."""
from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest

from clbox.dsl import NotAScalarError, compile_scalar
from clbox.errors import DslError
from clbox.scene import Fractal, scene_hash
from clbox.scene.loader import dump_scene_toml, load_scene, scene_from_text, scene_layout
from clbox.scene.overrides import merge_overrides, override_path, replace_scene
from clbox.scene.positions import Positions
from clbox.span import Span

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "animations" / "paper"


@pytest.fixture(scope="module")
def fig3d():
    return load_scene(PAPER / "fig3d.toml")


# ---------------------------------------------------------------------------------------------
# overrides

def test_override_path_reads_keys_as_set_does():
    lay = scene_layout()
    assert override_path("fractal.scale", lay) == ("fractal", "scale")
    assert override_path(" camera . eye ", lay) == ("camera", "eye")
    assert override_path("spin", lay) == ("params", "spin")
    assert override_path("name", lay) == ("name",)
    assert override_path("fractal", lay) == ("fractal",)
    assert override_path("params.spin", lay) == ("params", "spin")


def test_merge_overrides_sets_nested_values_in_order():
    lay = scene_layout()
    data = {"fractal": {"scale": 2.0}, "name": "x"}
    out = merge_overrides(data, {"fractal.scale": 3.0, "spin": 1.0, ("params", "tilt"): 2.0, "name": "y",
                                 "camera.eye": (1.0, 2.0, 3.0), "fractal.iterations": 9}, lay)
    assert out is data
    assert data == {"fractal": {"scale": 3.0, "iterations": 9}, "name": "y", "params": {"spin": 1.0, "tilt": 2.0},
                    "camera": {"eye": (1.0, 2.0, 3.0)}}


CHANGES = [
    {"fractal.scale": 2.1},
    {"spin": 30},
    {"params.spin": 12, "tilt": "3.5"},
    {"camera.eye": (1, 2, 3), "camera.target": [4, 5, 6]},
    {"name": "other", "render.width": 64, "render.height": 36},
    {"fractal.min_scale": "2^2", "fractal.shape": "sphere($r)", "r": 2},
    {"fractal": Fractal(dim=2, shape="circle(1)", min_shape="circle(0.5)"), "fractal.scale": 1.5},
    {"params": {"a": 1.0}},
    {"params": {"a": 1.0}, "b": 2},
    {"shading.cycle_colors": False, "shading.trap_x": (0.1, 0.2, 0.3, 0.4)},
]


@pytest.mark.parametrize("changes", CHANGES, ids=lambda c: ",".join(c))
def test_replace_scene_is_scene_replace(fig3d, changes):
    """replace_scene is Scene.replace's work through the shared key reading (for the model to call)."""
    mine, theirs = replace_scene(fig3d, changes), fig3d.replace(**changes)
    assert mine == theirs
    assert scene_hash(mine) == scene_hash(theirs)


@pytest.mark.parametrize("key", ["bogus.x", "fractal.bogus", "name.x"])
def test_replace_scene_refuses_unknown_keys_as_scene_replace_does(fig3d, key):
    with pytest.raises(KeyError) as theirs:
        fig3d.replace(**{key: 1})
    with pytest.raises(KeyError) as mine:
        replace_scene(fig3d, {key: 1})
    assert str(mine.value) == str(theirs.value)


# ---------------------------------------------------------------------------------------------
# positions: the one scanner, as animation files ask it

TEXT = '''name = "a"
  fps = 0
"frames" = 3
[set]
fps = 9
[camera_path]
keys = []
  [[track]]   # first
key = "$r"
[[ track ]]
key = "$s"
'''


def test_key_span_is_where_the_top_level_key_is_assigned():
    spans = Positions.of(TEXT)
    assert spans.key_span("name") == Span(1, 1, 1, 5)
    assert spans.key_span("fps") == Span(2, 3, 2, 6)  # the top-level one, not [set]'s
    assert spans.key_span("frames") == Span(3, 1, 3, 7)  # a quoted key too
    assert spans.key_span("camera_path") == Span(1, 1, 1, 2)  # a [header] is not an assignment
    assert spans.key_span("output") == Span(1, 1, 1, 2)


def test_header_span_is_the_whole_line_of_the_nth_array_header():
    spans = Positions.of(TEXT)
    assert spans.header_span("track", 0) == Span(8, 1, 8, len("  [[track]]   # first") + 1)
    assert spans.header_span("track", 1) == Span(10, 1, 10, 12)
    assert spans.header_span("track", 2) == Span(1, 1, 1, 2)


def test_positions_of_unscannable_text_is_empty():
    spans = Positions.of('a = """unterminated')
    assert spans.keys == {} and spans.key_span("a") == Span(1, 1, 1, 2)


# ---------------------------------------------------------------------------------------------
# the writer

def test_writer_keeps_one_line_per_key_and_escapes_what_toml_needs(fig3d):
    odd = dataclasses.replace(fig3d, name="a\x7fb\tc\"d")
    text = dump_scene_toml(odd)
    assert text.startswith("# clbox scene, fully resolved (every key written out)\n\n")
    assert 'eye = [2.828954, 2.325113, -3.060299]' in text
    assert 'name = "a\\u007fb\tc\\"d"' in text  # DEL escaped (TOML forbids it raw), a tab may stay
    assert scene_from_text(text, "x.toml") == odd
    lines = text.splitlines()
    headers = [line[1:-1] for line in lines if line.startswith("[")]
    assert "slice" not in headers  # a 3D scene's [slice] is left out at its defaults
    written = 1 + sum(len(odd.params) if h == "params" else len(dataclasses.fields(getattr(odd, h))) for h in headers)
    assert sum(" = " in line for line in lines) == written  # one line per key: vectors stay inline


# ---------------------------------------------------------------------------------------------
# min_scale: one compiler

def test_compile_scalar():
    c = compile_scalar("let r = 2.528 ^ 2; r / $m ^ 2", 3)
    assert c.params == {"m"}
    with pytest.raises(NotAScalarError):
        compile_scalar("cube(1)", 3)
    with pytest.raises(DslError) as err:
        compile_scalar("2 +", 3)
    assert not isinstance(err.value, NotAScalarError)
    with pytest.raises(DslError, match="built-in name"):  # lets are bound as in a shape expression
        compile_scalar("let pi = 3; pi", 3)


def test_min_scale_may_use_let(fig3d):
    """A let inside min_scale was a KeyError (a traceback) before the two compilers became one."""
    from clbox.engine.program import min_scale_value

    s = load_scene(PAPER / "fig3d.toml", ['fractal.min_scale="let r = 2.528 / 1.502137; r ^ 2"'])
    assert min_scale_value(s) == pytest.approx((2.528 / 1.502137) ** 2)


def test_min_scale_is_compiled_through_the_dsl_only():
    """Neither the loader's checks nor the engine reach into the DSL's parser or resolver."""
    for path in (ROOT / "clbox" / "scene").glob("*.py"), [ROOT / "clbox" / "engine" / "program.py"]:
        for p in path:
            tree = ast.parse(p.read_text())
            imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
            assert not imported & {"dsl.parser", "dsl.resolve"}, p


# ---------------------------------------------------------------------------------------------
# the engine's structure signature comes from clbox.ir.structure

def test_shape_signature_erases_values_and_keeps_kinds():
    from clbox.dsl import compile_shape
    from clbox.engine.program import _shape_signature

    def sig(text):
        return _shape_signature(compile_shape(text, 3).shape)

    assert sig("cube(1)") == sig("cube($a)") != sig("sphere(1)")
    assert "pnorm[" in sig("pnorm(2.528, 6)")  # render.py's pow-bound choice reads it
    assert sig("gauge(abs(x) + abs(y) + abs(z))") != sig("gauge(max(abs(x), abs(y), abs(z)))")


def test_every_scene_module_is_small_and_says_why_it_exists():
    for p in sorted((ROOT / "clbox" / "scene").glob("*.py")):
        text = p.read_text()
        assert ast.get_docstring(ast.parse(text)), p
        assert len(text.splitlines()) <= 400, p
