"""`clbox explore`: --vary axes (ranges, log ranges, lists; located errors), the N x M cells rendered
through the sequence job, each kept with its scene as provenance, and the labelled sheet."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.anim.vary import VaryError, cell_scenes, check_params, resolve_axes, value_label
from clbox.cli import cli
from clbox.output.images import read_image, read_metadata
from clbox.output.sheet import GAP, GAP_COLOUR, LABEL_HEIGHT, TITLE_HEIGHT, contact_sheet, tile_origin

ROOT = Path(__file__).resolve().parents[1]
FIG3D = ROOT / "animations" / "paper" / "fig3d.toml"
FIG3A = ROOT / "animations" / "paper" / "fig3a.toml"


# ------------------------------------------------------------------------------------ --vary syntax

def _axis(spec: str):
    (axis,) = resolve_axes([spec])
    return axis


def test_linear_range_log_range_and_list():
    a = _axis("fractal.scale=-2.5:-1.5:5")
    assert a.values == (-2.5, -2.25, -2.0, -1.75, -1.5) and a.form == "linear" and a.kind == "float"
    assert [a.label(i) for i in range(5)] == ["fractal.scale=-2.5", "fractal.scale=-2.25", "fractal.scale=-2",
                                              "fractal.scale=-1.75", "fractal.scale=-1.5"]
    b = _axis("render.detail=1e-4:1e-2:3:log")
    assert b.form == "log" and b.values == (1e-4, 1e-3, 1e-2) and b.labels == ("0.0001", "0.001", "0.01")
    neg = _axis("spin=-1:-100:3:log")
    assert neg.values == (-1.0, -10.0, -100.0) and neg.path == ("params", "spin") and neg.kind == "param"
    c = _axis("fractal.shape=cube(2.528), sphere(2.9),rotate(cube(2.5), y=30)")
    assert c.values == ("cube(2.528)", "sphere(2.9)", "rotate(cube(2.5), y=30)")  # commas inside calls kept
    assert _axis("camera.eye=[1,2,3],[1,2,4]").values == ([1, 2, 3], [1, 2, 4])
    assert _axis("$spin=0,45").path == ("params", "spin")
    assert _axis("fractal.scale=2:3:1").values == (2.0,)
    assert _axis("fractal.scale=0:0.3:4").values == (0.0, 0.1, 0.2, 0.3)  # not 0.30000000000000004


def test_whole_number_keys_are_rounded_or_refused():
    assert _axis("fractal.iterations=5:50:4:log").values == (5, 11, 23, 50)
    assert _axis("render.aa=1,2,3").values == (1, 2, 3)
    with pytest.raises(VaryError, match=r"whole number, and these 5 steps round to repeated values \(5, 6, 6, 6, 7\)"):
        _axis("fractal.iterations=5:7:5")
    with pytest.raises(VaryError, match="render.aa is a whole number, got 2.5"):
        _axis("render.aa=1,2.5")


def test_labels_are_short_but_distinct():
    assert value_label(1.913828) == "1.914" and value_label(-0.0) == "0"
    assert _axis("fractal.scale=1.9:1.9001:3").labels == ("1.9", "1.90005", "1.9001")
    assert _axis("fractal.bailout=1000:3000:3").labels == ("1000", "2000", "3000")


ERRORS = [
    # argument, message piece, caret: (start column in the argument, width)
    ("fractal.scale", "no '='", (13, 1)),
    ("=2:3:4", "no KEY before '='", (0, 1)),
    ("fractal.scale=", "no values after '='", (14, 1)),
    ("fractal.scale=1:2", "a range needs a COUNT", (17, 1)),
    ("fractal.scale=1:x:3", "STOP 'x' is not a number", (16, 1)),
    ("fractal.scale=a:2:3", "START 'a' is not a number", (14, 1)),
    ("fractal.scale=1:2:0", "COUNT must be at least 1, got 0", (18, 1)),
    ("fractal.scale=1:2:2.5", "COUNT '2.5' is not a whole number", (18, 3)),
    ("fractal.scale=1:2:3:cubic", "the 4th part of a range is log", (20, 5)),
    ("fractal.scale=1:2:3:log:x", "too many ':' parts", (23, 2)),
    ("fractal.scale=0:2:3:log", "a log range cannot reach 0: START", (14, 1)),
    ("fractal.scale=-1:2:3:log", "same sign", (14, 4)),
    ("fractal.scale=1,,2", "an empty value", (15, 2)),
    ("fractal.scale=1,2:3", "not both", (14, 5)),
    ("fractal.scale=1,abc", "'abc' is not a number", (16, 3)),
    ("fractal.scalee=1:2:3", "unknown key fractal.scalee (did you mean fractal.scale?)", (0, 14)),
    ("fractal=1,2", "fractal is a section", (0, 7)),
    ("fractal.shape=1:2:3", "fractal.shape is a string: a range needs a number key", (14, 5)),
    ("camera.eye=0:1:3", "camera.eye is an array of numbers", (11, 5)),
]


@pytest.mark.parametrize("spec, message, caret", ERRORS, ids=[e[0] for e in ERRORS])
def test_bad_vary_is_a_located_usage_error(spec, message, caret):
    with pytest.raises(VaryError) as info:
        resolve_axes([spec])
    err = info.value
    assert err.exit_code == 2 and message in err.message
    text = str(err).split("\n")
    assert text[0].startswith(f"--vary {spec}: ")
    assert text[1] == f"  --vary {spec}"
    start, width = caret
    assert text[2] == "  " + " " * (len("--vary ") + start) + "^" + "~" * (width - 1), text


def test_axis_count_cell_limit_and_repeated_key():
    with pytest.raises(VaryError, match="at most 2 --vary axes") as info:
        resolve_axes(["a=1:2:2", "b=1,2", "c=1:2:3"])
    assert info.value.spec == "c=1:2:3"
    with pytest.raises(VaryError, match="30 x 20 = 600 cells, more than 400") as info:
        resolve_axes(["fractal.scale=1:2:30", "spin=0:1:20"])
    assert info.value.spec == "spin=0:1:20" and info.value.start == len("spin=0:1:")
    assert len(resolve_axes(["fractal.scale=1:2:30", "spin=0:1:20"], max_cells=600)) == 2
    with pytest.raises(VaryError, match="already varied"):
        resolve_axes(["spin=1,2", "$spin=3,4"])


def test_values_are_checked_by_the_scene_loader_at_their_place():
    from clbox.scene.loader import load_scene

    base = load_scene(FIG3D)
    with pytest.raises(VaryError, match=r"fractal.fold=-1: fractal.fold must be >= 0") as info:
        cell_scenes(base, resolve_axes(["fractal.fold=-1:1:3"]))
    assert (info.value.start, info.value.end) == (len("fractal.fold="), len("fractal.fold=-1"))
    spec = "fractal.shape=cube(2.5),cueb(2.9)"
    with pytest.raises(VaryError, match=r"unknown shape or function 'cueb' \(did you mean cube\?\)") as info:
        cell_scenes(base, resolve_axes([spec]))
    assert (info.value.start, info.value.end) == (spec.index("cueb"), spec.index("cueb") + 4)  # inside the shape
    with pytest.raises(VaryError, match=r"\$spn is not used by the scene's fractal.shape") as info:
        check_params(resolve_axes(["fractal.scale=1,2", "spn=0:90:4"]), base)
    assert info.value.spec == "spn=0:90:4"
    with pytest.raises(VaryError, match=r"did you mean fractal.scale\?"):
        check_params(resolve_axes(["scale=1:2:3"]), base)
    # a $param used by a shape that the other axis lists is fine
    axes = resolve_axes(["fractal.shape=rotate(cube(2.5), y=$t),cube(2.5)", "t=0,45"])
    check_params(axes, base.replace(params={"t": 0.0}))


# ------------------------------------------------------------------------------------------- sheets

def _flat(path, rgb, h=8, w=16):
    from clbox.output.images import write_image

    rgba = np.ones((h, w, 4), np.float32)
    rgba[..., :3] = rgb
    return write_image(path, {"RGBA": rgba})


def test_sheet_labels_title_and_placeholder(tmp_path):
    frames = [_flat(tmp_path / "a.png", (0, 0, 0)), None, _flat(tmp_path / "c.png", (0, 0, 0))]
    out = contact_sheet(frames, tmp_path / "s.png", columns=3, thumb_width=16, labels=["a=1\nb=2", "x", ["c=3"]],
                        title="the title", metadata={"extra": {"k": 1}})
    px = read_image(out)["RGBA"]
    strip = 2 * LABEL_HEIGHT
    assert px.shape[:2] == (TITLE_HEIGHT + 8 + strip + 2 * GAP, 3 * 16 + 4 * GAP)
    x1, y1 = tile_origin(1, columns=3, thumb_width=16, cell_height=8, strip=strip, top=TITLE_HEIGHT)
    assert (x1, y1) == (GAP + 18, TITLE_HEIGHT + GAP)
    assert np.all(px[y1:y1 + 8, x1:x1 + 16, 0] > px[y1:y1 + 8, x1:x1 + 16, 1])  # the placeholder: dark red
    x0, y0 = tile_origin(0, columns=3, thumb_width=16, cell_height=8, strip=strip, top=TITLE_HEIGHT)
    for k in range(2):  # both label lines of cell 0 are drawn
        line = px[y0 + 8 + k * LABEL_HEIGHT:y0 + 8 + (k + 1) * LABEL_HEIGHT, x0:x0 + 16, :3]
        assert line.max() > 0.3
    assert px[:TITLE_HEIGHT, :, :3].max() > 0.3  # the title
    meta = read_metadata(out)
    assert meta["contact_sheet"]["labels"] == ["a=1\nb=2", "x", "c=3"] and meta["contact_sheet"]["frames"][1] is None
    assert meta["extra"] == {"k": 1} and meta["contact_sheet"]["title"] == "the title"


# ------------------------------------------------------------------------------------- the command

def _run(args, **kw):
    return CliRunner().invoke(cli, [str(a) for a in args], **kw)


def test_explore_renders_n_by_m_cells_and_labels_them(tmp_path):
    """The issue's test: 3 x 2 cells of Fig. 3d, each labelled and kept with its scene; render --from
    one of them at another size; a second run renders nothing."""
    sheet = tmp_path / "out" / "sheet.png"
    args = ["explore", FIG3D, "--vary", "fractal.scale=1.7:2.1:3", "--vary", "fractal.iterations=8,17",
            "--cell", "32x18", "-o", sheet, "-q"]
    res = _run(args)
    assert res.exit_code == 0, res.output
    assert res.stdout.strip() == str(sheet)
    assert "6 cells, 6 rendered, 0 skipped" in res.stderr
    folder = tmp_path / "out" / "sheet_cells"
    cells = sorted(p.name for p in folder.glob("cell_*.png"))
    assert cells == [f"cell_{c}_{r}.png" for c in range(3) for r in range(2)]
    for c, scale in enumerate((1.7, 1.9, 2.1)):  # every cell's provenance has its values
        for r, iterations in enumerate((8, 17)):
            scene = read_metadata(folder / f"cell_{c}_{r}.png")["scene"]
            assert scene["fractal"]["scale"] == pytest.approx(scale) and scene["fractal"]["iterations"] == iterations
            assert (scene["render"]["width"], scene["render"]["height"]) == (32, 18)
    meta = read_metadata(sheet)
    assert meta["explore"]["columns"] == 3 and meta["explore"]["rows"] == 2
    assert meta["contact_sheet"]["labels"][4] == "fractal.scale=1.9\nfractal.iterations=17"
    assert meta["explore"]["cells"][4] == {"file": "cell_1_1.png", "position": [1, 1],
                                           "values": {"fractal.scale": 1.9, "fractal.iterations": 17}}
    px = read_image(sheet)["RGBA"]
    strip = 2 * LABEL_HEIGHT
    assert px.shape[:2] == (TITLE_HEIGHT + 2 * (18 + strip) + 3 * GAP, 3 * 32 + 4 * GAP)
    for index in range(6):  # each label strip has text: pixels brighter than the background
        x, y = tile_origin(index, columns=3, thumb_width=32, cell_height=18, strip=strip, top=TITLE_HEIGHT)
        label = px[y + 18:y + 18 + strip, x:x + 32, :3]
        assert label.max() > 0.2 > GAP_COLOUR[0], index
    again = _run(args)
    assert again.exit_code == 0 and "0 rendered, 6 skipped" in again.stderr
    pick = tmp_path / "pick.png"
    res = _run(["render", "--from", folder / "cell_2_1.png", "--size", "48x27", "-o", pick, "-q"])
    assert res.exit_code == 0, res.output
    scene = read_metadata(pick)["scene"]
    assert scene["fractal"]["scale"] == pytest.approx(2.1) and scene["fractal"]["iterations"] == 17
    assert read_image(pick)["RGBA"].shape == (27, 48, 4)


def test_one_param_axis_dry_run_and_default_cell(tmp_path):
    shape = "fractal.shape=rotate(square(0.8), $turn)"
    res = _run(["explore", FIG3A, "--set", shape, "--vary", "turn=0,15,30", "-o", tmp_path / "t.png", "--dry-run"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert [line.split()[-1] for line in lines] == ["turn=0", "turn=15", "turn=30"]
    assert lines[0].split()[0] == str(tmp_path / "t_cells" / "cell_0.png")
    assert "3 cells (3 x 1) of 160x160" in res.stderr  # fig3a is square: 160 wide, its aspect
    assert not (tmp_path / "t_cells").exists()


def test_bad_vary_on_the_command_line_exits_2_and_writes_nothing(tmp_path):
    out = tmp_path / "o" / "s.png"
    for vary, piece in [("fractal.scale=1:2:x", "COUNT 'x' is not a whole number"),
                        ("fractal.scalee=1:2:3", "did you mean fractal.scale?"),
                        ("spn=0:90:4", "$spn is not used by the scene")]:
        res = _run(["explore", FIG3D, "--vary", vary, "--cell", "32x18", "-o", out])
        assert res.exit_code == 2, res.output
        assert f"error: --vary {vary}: " in res.stderr and piece in res.stderr and "^" in res.stderr
    res = _run(["explore", FIG3D, "--vary", "fractal.scale=1,2", "--cell", "32y18", "-o", out])
    assert res.exit_code == 2 and "error: --cell 32y18: write WIDTHxHEIGHT" in res.stderr
    res = _run(["explore", FIG3D, "-o", out])
    assert res.exit_code == 2 and "Missing option '--vary'" in res.stderr
    res = _run(["explore", FIG3D, "--set", "fractal.shape=rotate(cube(2.5), y=$spin)", "--vary", "spn=0:90:4",
                "-o", out])  # the scene's $spin is unbound because of the typo: said at the --vary
    assert res.exit_code == 2 and "--vary spn=0:90:4: $spn is not used by the scene, which needs $spin" in res.stderr
    res = _run(["explore", FIG3D, "--vary", "fractal.scale=1,2", "-o", tmp_path / "o" / "s.jpg"])
    assert res.exit_code == 1 and "a sheet is written as .png" in res.stderr
    assert not (tmp_path / "o").exists()


def test_a_failed_cell_is_marked_and_retried(tmp_path, monkeypatch):
    sheet = tmp_path / "s.png"
    args = ["explore", FIG3A, "--vary", "fractal.scale=-1.6,-1.4", "--cell", "24x24", "-o", sheet, "-q",
            "--retries", "0"]
    monkeypatch.setenv("CLBOX_FARM_FAULT", "raise:1")
    res = _run(args)
    assert res.exit_code == 3, res.output
    assert "1 cell(s) failed" in res.stderr
    assert read_metadata(sheet)["contact_sheet"]["labels"] == ["fractal.scale=-1.6", "fractal.scale=-1.4\nFAILED"]
    monkeypatch.delenv("CLBOX_FARM_FAULT")
    res = _run(args)
    assert res.exit_code == 0 and "1 rendered, 1 skipped" in res.stderr
    assert read_metadata(sheet)["contact_sheet"]["frames"][1].endswith("cell_1.png")


def test_library_function(tmp_path, renderer):
    from clbox.api import explore
    from clbox.scene.loader import load_scene

    scene = load_scene(FIG3A)
    result = explore(scene, ["fractal.iterations=3,5"], tmp_path / "lib.png", cell=(16, 16), cells=tmp_path / "c",
                     cell_format="exr", overrides={"fractal.fold": 0.9})
    assert result.sheet == tmp_path / "lib.png" and not result.failed
    assert result.labels == ["fractal.iterations=3", "fractal.iterations=5"]
    assert [c.path.name for c in result.cells] == ["cell_0.exr", "cell_1.exr"]
    assert all(c.scene.fractal.fold == 0.9 for c in result.cells)
    assert [read_metadata(c.path)["scene"]["fractal"]["iterations"] for c in result.cells] == [3, 5]
