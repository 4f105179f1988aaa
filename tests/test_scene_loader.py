"""The scene loader: located errors for bad files (a table in tests/bad_scenes/), overrides, `scene =`
inheritance, the paper's scenes, and dump_scene_toml round trips. No OpenCL needed."""
from __future__ import annotations

import dataclasses
import math
import re
import types
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from clbox.errors import SceneError
from clbox.scene import loader
from clbox.scene.loader import dump_scene_toml, load_scene, parse_override, scene_from_dict, scene_from_text
from clbox.scene.model import Scene

HERE = Path(__file__).parent
BAD = HERE / "bad_scenes"
PAPER = HERE.parent / "animations" / "paper"
BAD_CASES = sorted(p for p in BAD.glob("*.toml"))
PAPER_SCENES = sorted(PAPER.glob("*.toml"))


def _expected(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), f"{path.name}: the first line must be '# expect: MESSAGE'"
    return first[len("# expect: "):].replace("{file}", str(path)).replace("{dir}", str(BAD))


def _error(fn, *args, **kw) -> SceneError:
    with pytest.raises(SceneError) as info:
        fn(*args, **kw)
    return info.value


# ---------------------------------------------------------------------------------------------
# the table of bad files


def test_the_table_is_not_empty():
    assert len(BAD_CASES) >= 40


@pytest.mark.parametrize("path", BAD_CASES, ids=[p.stem for p in BAD_CASES])
def test_bad_scene(path):
    err = _error(load_scene, str(path))
    assert str(err).splitlines()[0] == _expected(path)


@pytest.mark.parametrize("path", [p for p in BAD_CASES if p.stem.startswith("dsl_") or "unbound" in p.stem],
                         ids=lambda p: p.stem)
def test_dsl_errors_point_into_the_scene_file(path):
    """The reported line:col is where the offending token is in the scene file itself."""
    err = _error(load_scene, str(path))
    m = re.match(r"(.+):(\d+):(\d+): ", str(err))
    assert m and m.group(1) == str(path)
    line, col = int(m.group(2)), int(m.group(3))
    file_line = path.read_text().splitlines()[line - 1]
    token = {"dsl_unknown_shape": "cueb", "dsl_syntax": ")", "dsl_wrong_dimension": "octahedron",
             "dsl_multiline": "spher(", "dsl_literal_string": "-1", "unbound_param": "$spin",
             "unbound_param_min_scale": "$k"}[path.stem]
    assert file_line[col - 1:].startswith(token), (file_line, col)
    # and the rendered caret sits under that token
    shown, caret = str(err).splitlines()[1:3]
    at = caret.index("^")
    assert shown[at:].startswith(token)


def test_rendering_has_the_line_and_a_caret():
    path = BAD / "unknown_key.toml"
    text = str(_error(load_scene, str(path)))
    assert text.splitlines()[1:] == ["  scael = 2.0", "  ^~~~~~~~~~~"]


def test_missing_file():
    path = BAD / "no_such_file.toml"
    assert str(_error(load_scene, str(path))) == f"scene file not found: {path}"


def test_inline_tables_and_dotted_keys_are_located():
    err = _error(scene_from_text, "# c\nfractal = { dim = 3, scael = 2 }\n", "inline.toml")
    assert str(err).splitlines()[0] == "inline.toml:2:22: unknown key fractal.scael (did you mean fractal.scale?)"
    err = _error(scene_from_text, "fractal.dim = 3\nfractal.scale = nan\n", "dotted.toml")
    assert str(err).splitlines()[0] == "dotted.toml:2:1: fractal.scale must be a finite number, got nan"


def test_multiline_arrays_do_not_confuse_positions():
    text = "[fractal]\ndim = 3\n[camera]\neye = [\n  1.0, # x\n  2.0,\n]\nfov = -1\n"
    err = _error(scene_from_text, text, "arr.toml")
    assert str(err).splitlines()[0] == "arr.toml:4:1: camera.eye must be an array of 3 numbers, got 2 values"
    text = '[fractal]\ndim = 3\nshape = """\ncube(1)\n[camera]\nfov = 3\n"""\n[camera]\nfov = -1\n'
    err = _error(scene_from_text, text, "str.toml")
    assert str(err).splitlines()[0] == "str.toml:9:1: camera.fov must be >= 0.01, got -1.0"


# ---------------------------------------------------------------------------------------------
# overrides

GOOD = """
[fractal]
dim = 3
scale = 2.0
shape = "rotate(cube(2.5), y = $spin)"
[params]
spin = 10.0
"""


@pytest.mark.parametrize("override, message", [
    ("fractal.scael=2", "--set fractal.scael=2: unknown key (did you mean fractal.scale?)"),
    ("render.fov=2", "--set render.fov=2: unknown key (did you mean camera.fov?)"),
    ("fractl.scale=2", "--set fractl.scale=2: unknown section fractl (did you mean fractal?)"),
    ("a.b.c=1", "--set a.b.c=1: unknown key"),
    ("fractal=3", "--set fractal=3: fractal is a section: write --set fractal.KEY=VALUE"),
    ("camera.eye=[1,2]", "--set camera.eye=[1,2]: camera.eye must be an array of 3 numbers, got 2 values"),
    ("render.width=0", "--set render.width=0: render.width must be >= 1, got 0"),
    ("fractal.scale=nan", "--set fractal.scale=nan: fractal.scale must be a finite number, got nan"),
    ("fractal.scale=abc", '--set fractal.scale=abc: fractal.scale must be a number, got a string ("abc")'),
    ("shading.tone=reinhart", '--set shading.tone=reinhart: shading.tone must be one of "linear", "reinhard", '
                              '"filmic", "exponential", got "reinhart" (did you mean "reinhard"?)'),
    ("spin=fast", '--set spin=fast: params.spin must be a number, got a string ("fast")'),
    ("slice.w=1", "--set slice.w=1: [slice] is only for 4D scenes (fractal.dim is 3): remove slice.w"),
    ("fractal.dim=5", "--set fractal.dim=5: fractal.dim must be one of 2, 3, 4, got 5"),
    ("bad", "--set bad: expected KEY=VALUE, e.g. --set fractal.scale=2.1 or --set spin=30"),
    ("=3", "--set =3: expected KEY=VALUE, e.g. --set fractal.scale=2.1 or --set spin=30"),
])
def test_bad_override(override, message):
    err = _error(scene_from_text, GOOD, "good.toml", [override])
    assert str(err) == message


def test_bad_override_dsl_error_is_located_in_the_value():
    err = _error(scene_from_text, GOOD, "good.toml", ["fractal.shape=cube(2) | cueb(1)"])
    assert str(err).splitlines()[0] == ("--set fractal.shape:1:11: fractal.shape: unknown shape or function 'cueb' "
                                        "(did you mean cube?)")


def test_overrides_apply_and_convert():
    s = scene_from_text(GOOD, "good.toml", [
        "fractal.scale=2.1", "camera.eye=[1,2,3]", "render.precision=double", "spin=30", "params.extra=1",
        "fractal.min_scale=ratio", "shading.cycle_colors=false", "render.width=64", "name=renamed"])
    assert s.fractal.scale == 2.1
    assert s.camera.eye == (1.0, 2.0, 3.0)
    assert s.render.precision == "double"
    assert s.params == {"spin": 30.0, "extra": 1.0}
    assert s.fractal.min_scale == "ratio"
    assert s.shading.cycle_colors is False
    assert s.render.width == 64 and isinstance(s.render.width, int)
    assert s.name == "renamed"
    # a shape: bare, or quoted as TOML; a later override wins
    s = scene_from_text(GOOD, "good.toml", ["fractal.shape=cube(1)", 'fractal.shape="sphere(1) | cube(1)"'])
    assert s.fractal.shape == "sphere(1) | cube(1)"
    s = scene_from_text(GOOD, "good.toml", ["fractal.min_scale=2.5", "fractal.iterations=20.0"])
    assert s.fractal.min_scale == 2.5 and s.fractal.iterations == 20 and isinstance(s.fractal.iterations, int)


def test_override_conveniences():
    # a string key given a word TOML reads as a number stays a string; one override may be a plain str
    assert scene_from_text(GOOD, "good.toml", ["name=2021"]).name == "2021"
    assert scene_from_text(GOOD, "good.toml", "fractal.scale=3").fractal.scale == 3.0
    err = _error(scene_from_text, GOOD, "good.toml", ["scene=other.toml"])
    assert str(err).startswith("--set scene=other.toml: scene (the file a scene inherits from) cannot be set")
    assert scene_from_text(GOOD, "good.toml", ["params.scene=2"]).params["scene"] == 2.0


def test_an_override_can_bind_a_param():
    text = '[fractal]\ndim = 3\nshape = "rotate(cube(2.5), y = $spin)"\n'
    err = _error(scene_from_text, text, "p.toml")
    assert "unbound $spin" in str(err)
    assert scene_from_text(text, "p.toml", ["spin=45"]).params == {"spin": 45.0}


def test_parse_override():
    assert parse_override("fractal.scale=2.1") == (("fractal", "scale"), 2.1)
    assert parse_override("spin = 30") == (("params", "spin"), 30)
    assert parse_override("name=x") == (("name",), "x")
    assert parse_override("camera.eye=[1, 2, 3]") == (("camera", "eye"), [1, 2, 3])
    assert parse_override("render.precision=double") == (("render", "precision"), "double")
    assert parse_override("fractal.shape=a=b") == (("fractal", "shape"), "a=b")


def test_load_scene_with_overrides(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(GOOD)
    s = load_scene(p, ["fractal.scale=1.5"])
    assert s.fractal.scale == 1.5 and s.name == "s"  # named after the file when it has no name


# ---------------------------------------------------------------------------------------------
# inheritance and base


def test_inheritance(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "base.toml").write_text(
        'name = "base"\n[fractal]\ndim = 3\nscale = 1.5\nshape = "cube($h)"\n[params]\nh = 2.0\n[render]\nwidth = 64\n')
    child = tmp_path / "sub" / "child.toml"
    child.write_text('scene = "../base.toml"\n[fractal]\nscale = 2.5\n[params]\nh = 3.0\n')
    s = load_scene(child, ["render.height=32"])
    assert s.fractal.scale == 2.5  # the child's key wins
    assert s.fractal.shape == "cube($h)" and s.render.width == 64  # inherited
    assert s.params == {"h": 3.0}
    assert s.render.height == 32
    assert s.name == "child"  # names are never inherited
    grandchild = tmp_path / "grandchild.toml"
    grandchild.write_text('scene = "sub/child.toml"\nname = "gc"\n')
    g = load_scene(grandchild)
    assert g.fractal.scale == 2.5 and g.params == {"h": 3.0} and g.name == "gc"


def test_base_dict_is_lowest(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[fractal]\nscale = 2.5\n')
    s = load_scene(p, base={"fractal": {"dim": 2, "scale": 9.0, "shape": "circle(1)", "min_shape": "circle(0.5)"},
                            "render": {"width": 99}})
    assert s.fractal.dim == 2 and s.fractal.scale == 2.5 and s.render.width == 99
    assert s.fractal.julia == (0.0, 0.0)  # "dim"-length defaults follow the scene's dimension
    err = _error(load_scene, p, base={"fractal": {"dim": 3, "scael": 1}})
    assert str(err) == "<base>: unknown key fractal.scael (did you mean fractal.scale?)"


def test_scene_from_dict_accepts_python_values():
    import numpy as np

    s = scene_from_text(GOOD, "good.toml")
    d = s.to_dict()
    d["camera"]["eye"] = (np.float64(1.0), 2, np.float32(3.0))
    d["render"]["width"] = np.int64(64)
    d["params"]["spin"] = np.float64(12.5)
    t = scene_from_dict(d)
    assert t.camera.eye == (1.0, 2.0, 3.0) and t.render.width == 64 and type(t.render.width) is int
    assert t.params == {"spin": 12.5} and type(t.params["spin"]) is float
    d["fractal"]["scale"] = float("nan")
    from clbox.span import Source
    assert str(_error(scene_from_dict, d, Source("", "frame 3"))) == "frame 3: fractal.scale must be a finite number, got nan"


def test_scene_from_text_resolves_references_relative_to_its_name(tmp_path):
    (tmp_path / "base.toml").write_text('[fractal]\ndim = 3\nscale = 1.25\n')
    s = scene_from_text('scene = "base.toml"\n', str(tmp_path / "virtual.toml"))
    assert s.fractal.scale == 1.25 and s.name == "virtual"


# ---------------------------------------------------------------------------------------------
# the paper's scenes


def test_every_paper_figure_has_a_scene():
    names = {p.stem for p in PAPER_SCENES}
    want = {"fig1a", "fig1b", "fig1c", "fig2b", "fig2c", "fig3a", "fig3b", "fig3c", "fig3d", "fig4a", "fig4b",
            "fig4c", "fig4d", "fig5a", "fig5b", "fig5c", "fig5d", "fig5c_true_intersection"}
    assert want <= names


@pytest.mark.parametrize("path", PAPER_SCENES, ids=[p.stem for p in PAPER_SCENES])
def test_paper_scene_loads_and_round_trips(path):
    s = load_scene(path)
    assert s.name == path.stem
    assert path.read_text().startswith("# "), "each paper scene starts with a comment naming its figure"
    dim = s.fractal.dim
    assert (s.render.width, s.render.height) == ((256, 256) if dim == 2 else (320, 180))
    text = dump_scene_toml(s)
    assert scene_from_text(text, "dumped.toml") == s
    assert scene_from_dict(s.to_dict()) == s  # what render --from and the animation frames use


def test_paper_presets_are_converted():
    c = load_scene(PAPER / "fig3c.toml")
    assert c.fractal.bailout == pytest.approx(math.sqrt(1000), rel=1e-8)
    assert c.camera.fov == pytest.approx(math.degrees(2 * math.atan(0.4)), abs=1e-6)
    assert c.render.detail == pytest.approx(10 ** -3.612903, rel=1e-6)
    assert c.shading.ao_detail == pytest.approx(10 ** -0.5, rel=1e-6)
    assert load_scene(PAPER / "fig3d.toml").fractal.shape == "cube(2.528)"
    assert "octahedron(2.528), x=45, y=-19.07834, z=45" in load_scene(PAPER / "fig4a.toml").fractal.shape
    a = load_scene(PAPER / "fig3a.toml")
    assert a.view.width == pytest.approx(2 / 0.4446214, rel=1e-6)
    assert a.fractal.bailout == pytest.approx(10 ** 0.68, rel=1e-6)
    five = load_scene(PAPER / "fig5c.toml")
    assert five.fractal.shape_center == (0.0, 0.0, 0.1154684, 0.0980392) and five.slice.w == -1.722512
    assert five.camera.fov == pytest.approx(math.degrees(2 * math.atan(0.2156863)), abs=1e-5)
    true = load_scene(PAPER / "fig5c_true_intersection.toml")
    a_true = float(re.match(r"hypersphere\(([\d.]+) \*", true.fractal.shape).group(1))
    assert 1 < a_true < 2
    assert dataclasses.replace(true, name="fig5c", fractal=five.fractal) == five  # otherwise identical to 5c


# ---------------------------------------------------------------------------------------------
# dump_scene_toml


def test_dump_round_trips_awkward_values():
    s = Scene()
    s = s.replace(**{"fractal.shape": 'let h = 2.5 # half "side" \\ \n rotate(cube(h), y = $spin)',
                     "fractal.min_scale": 2.0, "fractal.rotation_angle": 1e-300, "camera.fov": 0.1 + 0.2,
                     "spin": 1.0 / 3.0, "name": 'odd "name"'})
    s = dataclasses.replace(s, params={"spin": 1.0 / 3.0, "weird_name2": -0.0})
    text = dump_scene_toml(s)
    back = scene_from_text(text, "dump.toml")
    assert back == s
    assert dump_scene_toml(back) == text


def test_dump_of_2d_and_4d_scenes():
    two = scene_from_text('[fractal]\ndim = 2\nshape = "circle(1)"\nmin_shape = "circle(0.5)"\n', "two.toml")
    assert two.fractal.shape_center == (0.0, 0.0)
    assert "[slice]" not in dump_scene_toml(two)
    assert scene_from_text(dump_scene_toml(two), "x.toml") == two
    four = scene_from_text('[fractal]\ndim = 4\nshape = "hypercube(2)"\nmin_shape = "hypersphere(1)"\n'
                           '[slice]\nw = 0.5\n', "four.toml")
    assert four.fractal.julia == (0.0, 0.0, 0.0, 0.0) and four.slice.w == 0.5
    assert scene_from_text(dump_scene_toml(four), "x.toml") == four


@settings(max_examples=40, deadline=None)
@given(scale=st.floats(-5, 5, allow_nan=False), eye=st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3),
       iters=st.integers(1, 300), spin=st.floats(-1e9, 1e9))
def test_dump_round_trip_property(scale, eye, iters, spin):
    s = scene_from_text(GOOD, "good.toml", [f"fractal.scale={scale!r}", f"camera.eye={list(map(repr, eye))}".replace("'", ""),
                                            f"fractal.iterations={iters}", f"spin={spin!r}"])
    if s.camera.eye == s.camera.target:
        return
    assert scene_from_text(dump_scene_toml(s), "d.toml") == s


# ---------------------------------------------------------------------------------------------
# the loader is generic over the model's dataclasses


@dataclass(frozen=True)
class _Knobs:
    count: int = field(default=2, metadata={"min": 1, "max": 10})
    ratio: float = field(default=0.5, metadata={"min": 0.0, "max": 1.0})
    size: tuple[float, ...] = field(default=(1.0, 2.0), metadata={"len": 2})
    mode: str = field(default="a", metadata={"choices": ("a", "b")})
    on: bool = True


@dataclass(frozen=True)
class _TinyScene:
    name: str = "tiny"
    knobs: _Knobs = field(default_factory=_Knobs)
    params: dict[str, float] = field(default_factory=dict)


def test_generic_over_any_dataclass_model(monkeypatch):
    monkeypatch.setattr(loader, "model", types.SimpleNamespace(Scene=_TinyScene))
    s = scene_from_text("[knobs]\ncount = 3\nsize = [3, 4]\n[params]\nx = 1\n", "tiny.toml")
    assert s == _TinyScene(name="tiny", knobs=_Knobs(count=3, size=(3.0, 4.0)), params={"x": 1.0})
    cases = {
        "[knobs]\ncount = 11\n": "tiny.toml:2:1: knobs.count must be <= 10, got 11",
        "[knobs]\nratio = -0.5\n": "tiny.toml:2:1: knobs.ratio must be >= 0.0, got -0.5",
        "[knobs]\nsize = [1]\n": "tiny.toml:2:1: knobs.size must be an array of 2 numbers, got 1 value",
        '[knobs]\nmode = "c"\n': 'tiny.toml:2:1: knobs.mode must be one of "a", "b", got "c"',
        "[knobs]\non = 1\n": "tiny.toml:2:1: knobs.on must be true or false, got an integer (1)",
        "[knbos]\n": "tiny.toml:1:1: unknown section [knbos] (did you mean [knobs]?)",
        "[knobs]\ncuont = 1\n": "tiny.toml:2:1: unknown key knobs.cuont (did you mean knobs.count?)",
    }
    for text, message in cases.items():
        assert str(_error(scene_from_text, text, "tiny.toml")).splitlines()[0] == message
    assert dump_scene_toml(s).count("[knobs]") == 1
    assert scene_from_text(dump_scene_toml(s), "t.toml") == s
