"""Reliability, bad files: every bad animation (and the scene cases tests/bad_scenes/ does not reach)
is answered through the CLI with a non-zero exit, a message naming the file and the key, no
traceback, and NOTHING written: the output folder (and ./renders) stays nonexistent.

The animation table (ANIMATIONS) covers unknown keys, wrong types, NaN, inf, zero and negative
frames / fps / duration, key frames out of range, unknown interpolation and extend names (with a
suggestion), tracks on non-numeric or unknown keys, a missing scene file, circular `scene =`
references through the animation, and tracks that make a frame invalid (first, middle and last
frame). Cases marked with a reason are bugs (strict xfail). The scene table (SCENES) adds what the
loader table does not reach: undecodable bytes, NUL, dates, nested tables, arrays of tables, an
empty file, a folder, and `render --from` images that are not clbox frames.

Everything runs in-process with click.testing.CliRunner; every case but the control fails before
anything renders, so the whole table takes a few seconds.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from click.testing import CliRunner

from clbox.cli import cli

SCENE = """[fractal]
dim = 2
shape = "circle($r)"
min_shape = "circle(0.5)"
[params]
r = 1.0
[render]
width = 8
height = 8
"""
HEAD = 'name = "a"\nscene = "scene.toml"\nfps = 24\nframes = 10\n'
TRACK = '[[track]]\nkey = "$r"\ninterpolation = "linear"\n'


@dataclass
class Case:
    id: str
    text: str  # the animation file ({head} is HEAD)
    expect: tuple[str, ...]  # substrings of the message (the key, the value, a suggestion)
    file: str = "anim.toml"  # the file the message must name
    files: dict = field(default_factory=dict)  # more files next to it
    args: tuple[str, ...] = ()  # more CLI arguments
    bug: str | None = None  # a reason: the case is a known bug (strict xfail)
    output: bool = True  # pass -o out/frame.%04d.png


def _h(**replace) -> str:
    text = HEAD
    for k, v in replace.items():
        lines = [ln for ln in text.splitlines() if not ln.startswith(f"{k} =")]
        text = "\n".join(lines) + "\n" + (f"{k} = {v}\n" if v is not None else "")
    return text


ANIMATIONS = [
    # unknown keys
    Case("unknown-top-key", HEAD + "fsp = 3\n", ("unknown key 'fsp'", "did you mean fps?")),
    Case("unknown-track-key", HEAD + TRACK + "keys = [[0, 1.0]]\ninterp = 2\n",
         ("track 1", "unknown key 'interp'", "did you mean interpolation?")),
    Case("unknown-scene-key-track", HEAD + '[[track]]\nkey = "fractal.scael"\nkeys = [[0, 1.0]]\n',
         ("fractal.scael", "did you mean fractal.scale?")),
    Case("unknown-param-track", HEAD + '[[track]]\nkey = "$spin"\nkeys = [[0, 1.0]]\n', ("$spin",)),
    # wrong types
    Case("fps-string", _h(fps='"fast"'), ("fps", "'fast'")),
    Case("fps-bool", _h(fps="true"), ("fps",)),
    Case("frames-float", _h(frames="2.5"), ("frames", "2.5")),
    Case("frames-string", _h(frames='"ten"'), ("frames", "'ten'")),
    Case("duration-string", _h(frames=None, duration='"1s"'), ("duration",)),
    Case("name-int", _h(name="3"), ("name",)),
    Case("name-path", _h(name='"../evil"'), ("name",)),
    Case("scene-int", _h(scene="3"), ("scene",)),
    Case("track-key-int", HEAD + "[[track]]\nkey = 3\nkeys = [[0, 1.0]]\n", ("track 1", "key")),
    Case("keys-not-list", HEAD + TRACK + "keys = 3\n", ("track 1 ($r)", "keys")),
    Case("keys-empty", HEAD + TRACK + "keys = []\n", ("track 1 ($r)", "keys")),
    Case("key-triple", HEAD + TRACK + "keys = [[0, 1, 2]]\n", ("track 1 ($r)", "[0, 1, 2]")),
    Case("value-string", HEAD + TRACK + 'keys = [[0, "big"]]\n', ("track 1 ($r)", "'big'")),
    Case("value-bool", HEAD + TRACK + "keys = [[0, true]]\n", ("track 1 ($r)", "True")),
    Case("vector-wrong-length", HEAD + '[[track]]\nkey = "view.center"\nkeys = [[0, [1.0, 2.0, 3.0]]]\n',
         ("view.center", "2")),
    Case("interpolation-int", HEAD + '[[track]]\nkey = "$r"\ninterpolation = 3\nkeys = [[0, 1.0]]\n',
         ("track 1 ($r)", "interpolation")),
    Case("extend-list", HEAD + TRACK + 'extend = ["loop"]\nkeys = [[0, 1.0]]\n', ("track 1 ($r)", "extend")),
    Case("camera-path-string", HEAD + 'camera_path = "x"\n', ("camera_path",)),
    Case("camera-path-keys-int", HEAD + "[camera_path]\nkeys = 3\n", ("camera_path",)),
    # NaN and inf
    Case("fps-nan", _h(fps="nan"), ("fps", "nan")),
    Case("fps-inf", _h(fps="inf"), ("fps", "inf")),
    Case("frames-nan", _h(frames="nan"), ("frames", "nan")),
    Case("frames-inf", _h(frames="inf"), ("frames", "inf")),
    Case("duration-nan", _h(frames=None, duration="nan"), ("duration", "nan")),
    Case("duration-inf", _h(frames=None, duration="inf"), ("duration", "inf")),
    Case("value-nan", HEAD + TRACK + "keys = [[0, nan]]\n", ("track 1 ($r)", "nan")),
    Case("value-inf", HEAD + TRACK + "keys = [[0, -inf]]\n", ("track 1 ($r)", "inf")),
    Case("key-frame-nan", HEAD + TRACK + "keys = [[nan, 1.0]]\n", ("track 1 ($r)", "key frame nan")),
    Case("key-time-inf", HEAD + TRACK + "keys = [{time = inf, value = 1.0}]\n", ("track 1 ($r)", "inf")),
    Case("vector-nan", HEAD + '[[track]]\nkey = "view.center"\nkeys = [[0, [nan, 0.0]]]\n', ("view.center", "nan")),
    Case("set-nan", HEAD + '[set]\n"view.width" = nan\n', ("view.width", "nan", "[set]")),
    # zero and negative
    Case("fps-zero", _h(fps="0"), ("fps", "got 0")),
    Case("fps-negative", _h(fps="-24"), ("fps", "-24")),
    Case("fps-too-high", _h(fps="1e6"), ("fps",)),
    Case("frames-zero", _h(frames="0"), ("frames", "got 0")),
    Case("frames-negative", _h(frames="-3"), ("frames", "-3")),
    Case("duration-zero", _h(frames=None, duration="0"), ("duration",)),
    Case("duration-negative", _h(frames=None, duration="-1.5"), ("duration", "-1.5")),
    Case("frames-and-duration", _h(duration="2"), ("frames or duration",)),
    Case("no-frames", _h(frames=None), ("frames = N or duration",)),
    Case("preview-every-zero", HEAD + "preview_every = 0\n", ("preview_every",)),
    # key frames out of range
    Case("key-frame-past-end", HEAD + TRACK + "keys = [[0, 1.0], [10, 2.0]]\n",
         ("track 1 ($r)", "key frame 10", "0-9")),
    Case("key-frame-negative", HEAD + TRACK + "keys = [[-1, 1.0], [5, 2.0]]\n", ("track 1 ($r)", "key frame -1")),
    Case("key-time-past-end", HEAD + TRACK + "keys = [{time = 1.0, value = 1.0}]\n", ("track 1 ($r)", "24")),
    Case("camera-key-past-end", HEAD + "[camera_path]\nkeys = [{frame = 99, eye = [1,2,3], target = [0,0,0]}]\n",
         ("camera_path", "99")),
    Case("key-frames-repeat", HEAD + TRACK + "keys = [[3, 1.0], [3, 2.0]]\n", ("track 1 ($r)", "increasing")),
    Case("key-frames-decrease", HEAD + TRACK + "keys = [[5, 1.0], [3, 2.0]]\n", ("track 1 ($r)", "increasing")),
    # names with suggestions
    Case("interpolation-unknown", HEAD + '[[track]]\nkey = "$r"\ninterpolation = "linaer"\nkeys = [[0, 1.0]]\n',
         ("track 1 ($r)", "unknown interpolation 'linaer'", "did you mean linear?")),
    Case("interpolation-bad-args", HEAD + '[[track]]\nkey = "$r"\ninterpolation = "cubic-bezier(1, nan)"\n'
                                          "keys = [[0, 1.0]]\n", ("track 1 ($r)", "cubic-bezier")),
    Case("extend-unknown", HEAD + TRACK + 'extend = "lop"\nkeys = [[0, 1.0]]\n',
         ("track 1 ($r)", "extend", "did you mean loop?")),
    # tracks on keys that cannot be animated
    Case("track-on-shape", HEAD + '[[track]]\nkey = "fractal.shape"\nkeys = [[0, 1.0]]\n',
         ("fractal.shape", "not numeric")),
    Case("track-on-precision", HEAD + '[[track]]\nkey = "render.precision"\nkeys = [[0, 1.0]]\n',
         ("render.precision", "not numeric")),
    Case("track-on-bool", HEAD + '[[track]]\nkey = "shading.cycle_colors"\nkeys = [[0, 1.0]]\n',
         ("shading.cycle_colors", "not numeric")),
    Case("track-on-name", HEAD + '[[track]]\nkey = "name"\nkeys = [[0, 1.0]]\n', ("name",)),
    # scene files
    Case("missing-scene", _h(scene='"nope.toml"'), ("scene", "nope.toml")),
    Case("scene-is-folder", _h(scene='"sub"'), ("scene", "sub"), files={"sub/": ""}),
    Case("circular-scenes", _h(scene='"c1.toml"'), ("circular scene reference", "c1.toml", "c2.toml"),
         file="c2.toml", files={"c1.toml": 'scene = "c2.toml"\n', "c2.toml": 'scene = "c1.toml"\n'}),
    Case("circular-through-animation", _h(scene='"back.toml"'), ("circular scene reference", "back.toml"),
         files={"back.toml": 'scene = "anim.toml"\n'}),
    Case("scene-self-reference", _h(scene='"anim.toml"'), ("circular scene reference", "anim.toml")),
    Case("scene-error-inline", HEAD.replace('scene = "scene.toml"\n', "") + "[scene.fractal]\ndim = 5\n",
         ("fractal.dim", "5")),
    Case("set-unknown-key", HEAD + '[set]\n"fractal.scael" = 2\n', ("fractal.scael", "[set]")),
    # tracks that make a frame invalid
    Case("track-invalid-last-frame", HEAD + TRACK + "keys = [[0, 1.0], [8, 1.0], [9, -1.0]]\n",
         ("frame 9", "$r", "r must be > 0")),
    Case("track-invalid-middle-frame", HEAD + TRACK + "keys = [[0, 1.0], [4, -1.0], [9, 1.0]]\n",
         ("frame 2", "$r", "r must be > 0")),
    Case("track-invalid-scene-key", HEAD + '[[track]]\nkey = "view.width"\ninterpolation = "linear"\n'
                                         "keys = [[0, 1.0], [4, -1.0], [9, 1.0]]\n", ("frame 2", "view.width")),
    Case("track-invalid-width", HEAD + '[[track]]\nkey = "render.width"\ninterpolation = "linear"\n'
                                     "keys = [[0, 8], [4, 0], [9, 8]]\n", ("frame 4", "render.width")),
    # TOML and file problems
    Case("toml-syntax", HEAD + "fps = = 3\n", ("not valid TOML", "line 5")),
    Case("toml-duplicate", HEAD + "fps = 3\n", ("fps",)),
    Case("empty-file", "", ("frames = N or duration",)),
    Case("missing-animation", None, ("cannot read animation file", "No such file")),
    # wrong shapes and types that once escaped as a Python exception (traceback)
    Case("track-not-a-table", HEAD + "track = 3\n", ("track",)),
    Case("track-list-of-numbers", HEAD + "track = [1, 2]\n", ("track",)),
    Case("set-not-a-table", HEAD + "set = 3\n", ("set",)),
    Case("preview-every-string", HEAD + 'preview_every = "x"\n', ("preview_every",)),
    Case("output-int", HEAD + "output = 3\n", ("output",), output=False),
    Case("output-without-frame-number", HEAD + 'output = "out/frame.png"\n', ("output", "%04d"), output=False),
    Case("not-utf8", b'name = "\xff"\nframes = 2\n', ("UTF-8",)),
    Case("angle-string", HEAD + TRACK + 'angle = "false"\nkeys = [[0, 1.0]]\n', ("angle",)),
    # bad command-line values: also nothing written
    Case("cli-frames-outside", HEAD, ("5-20", "0-9"), args=("--frames", "5-20"), file=""),
    Case("cli-order-unknown", HEAD, ("--order", "bogus"), args=("--order", "bogus"), file=""),
    Case("cli-set-nan", HEAD, ("--set", "view.width", "nan"), args=("--set", "view.width=nan"), file=""),
    Case("cli-set-param-invalid", HEAD, ("r must be > 0", "-1"), args=("--set", "r=-1"), file="scene.toml"),
    Case("cli-video-fps-negative", HEAD, ("fps", "-1"), args=("--video", "v.mp4", "--fps", "-1"), file=""),
]


def _write(d: Path, case: Case) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "scene.toml").write_text(SCENE)
    for name, text in case.files.items():
        if name.endswith("/"):
            (d / name).mkdir()
        else:
            (d / name).write_text(text)
    anim = d / "anim.toml"
    if isinstance(case.text, bytes):
        anim.write_bytes(case.text)
    elif case.text is not None:
        anim.write_text(case.text)
    return anim


def _before(d: Path) -> set[Path]:
    """Every file, and every non-empty folder, under d (an empty folder is not 'written')."""
    return {p for p in d.rglob("*") if p.is_file() or any(p.iterdir())}


def run_cli(args: list[str], cwd: Path):
    old = os.getcwd()
    os.chdir(cwd)
    try:
        return CliRunner().invoke(cli, args, catch_exceptions=True)
    finally:
        os.chdir(old)


def assert_clean_failure(result, case_expect, file: str | None, created: set[Path], where: str):
    out = result.output
    assert result.exit_code != 0, f"{where}: exit code 0\n{out}"
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        f"{where}: {type(result.exception).__name__}: {result.exception}"
    assert "Traceback" not in out, out
    for text in case_expect:
        assert text in out, f"{where}: {text!r} is not in the message:\n{out}"
    if file:
        assert file in out, f"{where}: the message does not name {file}:\n{out}"
    assert not created, f"{where}: files were written: {sorted(map(str, created))}"


@pytest.mark.parametrize("case", [pytest.param(c, id=c.id, marks=[pytest.mark.xfail(strict=True, reason=c.bug)]
                                               if c.bug else []) for c in ANIMATIONS])
def test_bad_animation(tmp_path, case):
    d = tmp_path / "w"
    anim = _write(d, case)
    before = _before(d)
    args = ["animate", str(anim), "-q", *case.args]
    if case.output:
        args += ["-o", str(d / "out" / "frame.%04d.png")]
    result = run_cli(args, d)
    created = _before(d) - before
    file = {"anim.toml": str(anim), "": None}.get(case.file, case.file)
    assert_clean_failure(result, case.expect, file, created, case.id)
    for folder in (d / "out", d / "renders"):
        assert not folder.exists() or not any(folder.rglob("*")), f"{case.id}: {folder} is not empty"


def test_the_table_covers_the_brief():
    ids = {c.id for c in ANIMATIONS}
    assert len(ANIMATIONS) >= 60
    for want in ("unknown-top-key", "fps-string", "fps-nan", "fps-inf", "frames-zero", "fps-negative",
                 "key-frame-past-end", "interpolation-unknown", "track-on-shape", "missing-scene",
                 "circular-through-animation", "track-invalid-middle-frame"):
        assert want in ids


def test_a_good_animation_still_renders(tmp_path):
    """The control: the same files without the damage render (so the table tests the damage)."""
    d = tmp_path / "w"
    anim = _write(d, Case("good", HEAD + TRACK + "keys = [[0, 1.0], [9, 1.5]]\n", ()))
    result = run_cli(["animate", str(anim), "-q", "-o", str(d / "out" / "frame.%04d.png"), "--frames", "0,9"], d)
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (d / "out").iterdir()) == ["frame.0000.png", "frame.0009.png", "manifest.json"]


# ---------------------------------------------------------------------------------------------
# scene files: what tests/bad_scenes/ does not reach, through `clbox render`

SCENES = [
    ("not-utf8", b'[fractal]\ndim = 3\nshape = "cube(\xff)"\n', ("not UTF-8",)),
    ("binary", bytes(range(256)), ("not UTF-8",)),
    ("empty", b"", ("fractal.dim is required",)),
    ("nul", b"[fractal]\ndim = 3\x00\n", ("TOML syntax error",)),
    ("date-value", b"[fractal]\ndim = 3\nscale = 1979-05-27\n", ("fractal.scale", "date")),
    ("nested-params-table", b"[fractal]\ndim = 3\n[params.x]\ny = 1\n", ("params.x", "table")),
    ("array-of-tables", b"[[fractal]]\ndim = 3\n", ("fractal must be a table",)),
    ("bool-dimension", b"[fractal]\ndim = true\n", ("fractal.dim", "boolean")),
    ("min-scale-division-by-zero", b'[fractal]\ndim = 3\nmin_scale = "1/(1-1)"\n', ("fractal.min_scale", "inf")),
    ("dsl-crlf", b'[fractal]\r\ndim = 3\r\nshape = "cube(1) | cueb(2)"\r\n', ("fractal.shape", "cueb", ":3:20:")),
    ("dsl-control-character", b'[fractal]\ndim = 3\nshape = "cube(1)\\u001b[2J@"\n', ("fractal.shape", "\\x1b")),
    ("iterations-huge", b"[fractal]\ndim = 3\niterations = 1000000000\n", ("fractal.iterations", "100000")),
    ("unicode-key", '[fractal]\ndim = 3\n"sc\u00e4le" = 2\n'.encode(), ("fractal.sc\u00e4le", "did you mean")),
]


@pytest.mark.parametrize("name,data,expect", SCENES, ids=[s[0] for s in SCENES])
def test_bad_scene_through_render(tmp_path, name, data, expect):
    (tmp_path / "s.toml").write_bytes(data)
    before = _before(tmp_path)
    result = run_cli(["render", "s.toml", "-o", "out/x.png", "-q", "--size", "8x8"], tmp_path)
    assert_clean_failure(result, expect, "s.toml", _before(tmp_path) - before, name)


def test_scene_that_is_a_folder(tmp_path):
    (tmp_path / "s.toml").mkdir()
    result = run_cli(["render", "s.toml", "-o", "out/x.png", "-q"], tmp_path)
    assert result.exit_code != 0 and "Traceback" not in result.output and "s.toml" in result.output
    assert not (tmp_path / "out").exists()


def _png(path: Path, metadata: str | None) -> None:
    import numpy as np
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(4, 4, 3, "uint8")
    if metadata is not None:
        spec.attribute("clbox:params", metadata)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(np.zeros((4, 4, 3), np.uint8)) and out.close()


FROM_IMAGES = [
    ("not-an-image", lambda p: p.write_bytes(b"not a png"), ("cannot read image",)),
    ("truncated", lambda p: (_png(p, '{"scene": {}}'), p.write_bytes(p.read_bytes()[:60])), ("cannot read image",)),
    ("no-metadata", lambda p: _png(p, None), ("no clbox scene metadata",)),
    ("metadata-not-json", lambda p: _png(p, "{not json"), ("not valid JSON",)),
    ("metadata-bad-scene", lambda p: _png(p, '{"scene": {"fractal": {"dim": 7}}}'), ("fractal.dim", "7")),
    ("missing", lambda p: None, ("no such file",)),
]


@pytest.mark.parametrize("name,make,expect", FROM_IMAGES, ids=[f[0] for f in FROM_IMAGES])
def test_render_from_a_bad_image(tmp_path, name, make, expect):
    make(tmp_path / "in.png")
    before = _before(tmp_path)
    result = run_cli(["render", "--from", "in.png", "-o", "out/x.png", "-q", "--size", "8x8"], tmp_path)
    assert_clean_failure(result, expect, "in.png", _before(tmp_path) - before, name)
