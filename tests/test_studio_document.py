"""clbox.studio.document: the studio's file edits keep the user's text and write exact values.

Each edit is checked three ways: the result reads back with tomllib to the expected data, every comment
of the input is still in the output (except those on a line the edit removed), and the edited file
still loads with the real loaders (load_scene, load_animation) with the values written, floats exact.
"""
from __future__ import annotations

import json
import math
import shutil
import tomllib
from pathlib import Path

import pytest

from clbox.anim.animation import load_animation
from clbox.errors import SceneError
from clbox.scene.loader import load_scene
from clbox.studio import document as doc

ROOT = Path(__file__).resolve().parents[1]
ANIMATIONS = ROOT / "animations"
FIG3D = (ANIMATIONS / "paper" / "fig3d.toml").read_text()
CUBE = (ANIMATIONS / "cube_rotation.toml").read_text()
FLY = (ANIMATIONS / "flythrough_3d.toml").read_text()
MORPH = (ANIMATIONS / "sphere_to_cube.toml").read_text()

EXACT_FLOATS = [0.1 + 0.2, 1e-7, -2.528, 1 / 3, 2.0000000000000004, 1e16, 123456.789e-300, 2.0]

# An animation written the ways people write them by hand: comments everywhere, table-form keys,
# time = seconds keys, a comment inside an array, comments that head the next table.
HAND = '''# A hand-written animation.
name = "hand"
scene = "paper/fig3d.toml"   # the figure
fps = 24
frames = 48

[set]
"fractal.shape" = "rotate(cube(2.528), z = $spin)"  # the turn
spin = 0.0
"render.aa" = 1          # aligned
"render.shutter" = 0.5   # comments

# the turn
[[track]]
key = "$spin"   # a $param
interpolation = "linear"
keys = [
  # the first half
  [0, 0.0],     # rest
  [12, 10.0],   # a quarter
  [24, 45.0],
]
# heads the scale track

[[track]]
key = "fractal.scale"
keys = [{ frame = 0, value = 1.913828 }, { time = 1.5, value = 2.0 }]  # seconds too
# heads the camera

[camera_path]  # the camera
keys = [
  { frame = 0,  eye = [2.828954, 2.325113, -3.060299], target = [2.902178, 7.246194, 5.644637] },  # start
  { time = 1.0, eye = [2.86, 2.55, -2.70], target = [3.30, 7.10, 5.70], up = [0.0126848, -0.8704981, 0.4920039] },
]
# the end
'''


def comments(text: str) -> list[str]:
    """Every comment of a TOML text (own-line and trailing), in order: a '#' outside a one-line string."""
    found = []
    for line in text.splitlines():
        quote, i = None, 0
        while i < len(line):
            c = line[i]
            if quote == '"' and c == "\\":
                i += 2
                continue
            if quote is None and c in "\"'":
                quote = c
            elif quote is not None and c == quote:
                quote = None
            elif quote is None and c == "#":
                found.append(line[i:].strip())
                break
            i += 1
    return found


def assert_comments_kept(before: str, after: str, dropped: tuple[str, ...] = ()) -> None:
    """The comments of ``before`` less ``dropped`` (those on removed lines) appear in ``after``, in order."""
    want = [c for c in comments(before) if c not in dropped]
    have = comments(after)
    it = iter(have)
    assert all(c in it for c in want), (want, have)
    assert len(have) >= len(want)


def changed_lines(before: str, after: str) -> tuple[list[str], list[str]]:
    """(lines only in before, lines only in after): what an edit touched."""
    a, b = before.splitlines(), after.splitlines()
    return [x for x in a if x not in b], [x for x in b if x not in a]


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    """A folder with animations/paper copied in, so `scene = "paper/fig3d.toml"` resolves as shipped."""
    shutil.copytree(ANIMATIONS / "paper", tmp_path / "paper")
    return tmp_path


def load(folder: Path, text: str, name: str = "edited.toml"):
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return load_animation(path)


# --------------------------------------------------------------------------------------------------
# Values


@pytest.mark.parametrize("value", EXACT_FLOATS)
def test_floats_read_back_exactly(value):
    out = doc.set_scene_value(FIG3D, "fractal.bailout", value)
    got = tomllib.loads(out)["fractal"]["bailout"]
    assert isinstance(got, float) and got == value
    assert f"bailout        = {value!r}  # sqrt of the reference's" in out


def test_value_kinds_are_written_as_toml():
    out = doc.set_scene_value(FIG3D, "fractal.iterations", 12)
    assert tomllib.loads(out)["fractal"]["iterations"] == 12 and "iterations     = 12\n" in out
    out = doc.set_scene_value(out, "shading.cycle_colors", False)
    out = doc.set_scene_value(out, "render.precision", "double")
    out = doc.set_scene_value(out, "camera.eye", (1.0, -2.528, 0.1 + 0.2))
    out = doc.set_scene_value(out, "fractal.shape", 'pnorm(2.528, $p) # "quoted" \\ \t\x7f')
    data = tomllib.loads(out)
    assert data["shading"]["cycle_colors"] is False
    assert data["render"]["precision"] == "double"
    assert data["camera"]["eye"] == [1.0, -2.528, 0.30000000000000004]
    assert data["fractal"]["shape"] == 'pnorm(2.528, $p) # "quoted" \\ \t\x7f'
    assert_comments_kept(FIG3D, out)


def test_numpy_values_are_plain_numbers():
    np = pytest.importorskip("numpy")
    out = doc.set_scene_value(FIG3D, "camera.eye", np.array([0.1 + 0.2, 1e-7, -2.528]))
    assert tomllib.loads(out)["camera"]["eye"] == [0.1 + 0.2, 1e-7, -2.528]
    out = doc.set_scene_value(FIG3D, "fractal.scale", np.float64(2.5))
    assert "scale          = 2.5  # Scale S" in out


@pytest.mark.parametrize("value", [math.nan, math.inf, None, {"a": 1}, [1.0, "x"], [True, 1.0], object()])
def test_unwritable_values_are_scene_errors(value):
    with pytest.raises(SceneError, match="fractal.scale"):
        doc.set_scene_value(FIG3D, "fractal.scale", value)


# --------------------------------------------------------------------------------------------------
# Scene files


def test_set_scene_value_changes_only_that_value(tmp_path):
    out = doc.set_scene_value(FIG3D, "fractal.scale", 0.1 + 0.2)
    assert changed_lines(FIG3D, out) == (["scale          = 1.913828  # Scale S"],
                                         ["scale          = 0.30000000000000004  # Scale S"])
    expected = tomllib.loads(FIG3D)
    expected["fractal"]["scale"] = 0.1 + 0.2
    assert tomllib.loads(out) == expected
    assert_comments_kept(FIG3D, out)
    path = tmp_path / "scene.toml"
    path.write_text(out)
    assert load_scene(path).fractal.scale == 0.1 + 0.2


def test_set_scene_value_new_key_goes_at_the_end_of_its_table(tmp_path):
    out = doc.set_scene_value(FIG3D, "camera.aperture", 1e-7)
    lines = out.splitlines()
    assert lines[lines.index("fov    = 43.602819  # 2*atan(FOV 0.4) in degrees") + 1] == "aperture = 1e-07"
    assert lines[lines.index("aperture = 1e-07") + 2] == "[render]"  # the blank line before [render] stays
    assert_comments_kept(FIG3D, out)
    path = tmp_path / "scene.toml"
    path.write_text(out)
    assert load_scene(path).camera.aperture == 1e-7


@pytest.mark.parametrize("key", ["$spin", "spin", "params.spin"])
def test_set_scene_value_params(tmp_path, key):
    out = doc.set_scene_value(FIG3D, key, -2.528)
    assert out.startswith(FIG3D) and out.endswith("\n\n[params]\nspin = -2.528\n")
    path = tmp_path / "scene.toml"
    path.write_text(out)
    assert load_scene(path).params == {"spin": -2.528}
    again = doc.set_scene_value(out, "$spin", 0.1 + 0.2)
    assert again == out.replace("spin = -2.528", "spin = 0.30000000000000004")


def test_set_scene_value_top_level_name(tmp_path):
    out = doc.set_scene_value(FIG3D, "name", "renamed")
    assert changed_lines(FIG3D, out) == (['name = "fig3d"'], ['name = "renamed"'])
    path = tmp_path / "scene.toml"
    path.write_text(out)
    assert load_scene(path).name == "renamed"


def test_set_scene_value_new_key_before_the_comments_that_head_the_next_table():
    text = '[fractal]\n  scale = 1.0\n  fold = 1.0  # f\n\n# about render\n[render]\naa = 1\n'
    out = doc.set_scene_value(text, "fractal.iterations", 12)
    assert out == '[fractal]\n  scale = 1.0\n  fold = 1.0  # f\n  iterations = 12\n\n# about render\n[render]\naa = 1\n'


def test_set_scene_value_dotted_and_inline_sections():
    dotted = 'scene = "a.toml"\nfractal.scale = 2.0  # c\nfractal.fold = 1.0\n'
    assert doc.set_scene_value(dotted, "fractal.scale", 3.5) == dotted.replace("2.0", "3.5")
    inline = 'scene = "a.toml"\nfractal = { scale = 2.0 }  # c\n'
    assert doc.set_scene_value(inline, "fractal.scale", 3.5) == inline.replace("2.0", "3.5")
    for text in (dotted, inline):
        with pytest.raises(SceneError, match=r"fractal.iterations: \[fractal\] is written as an inline table"):
            doc.set_scene_value(text, "fractal.iterations", 3)
    with pytest.raises(SceneError, match=r"not a \[fractal\] table"):
        doc.set_scene_value('fractal = 3\n', "fractal.fold", 1.0)


@pytest.mark.parametrize(("key", "message"), [
    ("fractal.scal", "unknown key 'fractal.scal' (did you mean fractal.scale?)"),
    ("fractl.scale", "unknown section 'fractl'"),
    ("fractal", "fractal is a section"),
    ("name.x", "name is a top-level key"),
    ("a.b.c", "unknown key 'a.b.c'"),
    ("$1x", "a $param name"),
    ("", "expected a key"),
    ("scene", "scene"),
])
def test_bad_scene_keys_are_scene_errors(key, message):
    with pytest.raises(SceneError) as err:
        doc.set_scene_value(FIG3D, key, 1.0)
    assert message in str(err.value)


# --------------------------------------------------------------------------------------------------
# Animation files: [set]


def test_set_animation_value_replaces_in_place_keeping_the_comment(folder):
    out = doc.set_animation_value(CUBE, "render.aa", 3)
    assert changed_lines(CUBE, out) == (['"render.aa" = 2          # 2x2 samples, each at its own time in the shutter:'],
                                        ['"render.aa" = 3          # 2x2 samples, each at its own time in the shutter:'])
    assert_comments_kept(CUBE, out)
    assert load(folder, out).base.render.aa == 3


@pytest.mark.parametrize("key", ["$spin", "spin", "params.spin"])
def test_set_animation_value_param_is_a_bare_name(key):
    out = doc.set_animation_value(CUBE, key, 0.1 + 0.2)
    assert changed_lines(CUBE, out) == (["spin = 0.0"], ["spin = 0.30000000000000004"])


def test_set_animation_value_new_key_is_quoted_at_the_end_of_set(folder):
    out = doc.set_animation_value(CUBE, "fractal.scale", -2.528)
    lines = out.splitlines()
    assert lines[lines.index('"render.shutter" = 0.5   # a 180-degree shutter, so the turn blurs instead of strobing')
                 + 1] == '"fractal.scale" = -2.528'
    data = tomllib.loads(out)
    assert data["set"]["fractal.scale"] == -2.528
    assert {k: v for k, v in data.items() if k != "set"} == {k: v for k, v in tomllib.loads(CUBE).items() if k != "set"}
    assert_comments_kept(CUBE, out)
    assert load(folder, out).base.fractal.scale == -2.528
    # [set] after [camera_path] (flythrough_3d.toml's order): still the end of [set]
    fly = doc.set_animation_value(FLY, "camera.fov", 0.1 + 0.2 + 50)
    assert fly == FLY + '"camera.fov" = 50.3\n'
    assert load(folder, fly).base.camera.fov == 0.1 + 0.2 + 50


def test_set_animation_value_makes_set_when_missing(folder):
    text = doc.animation_for_scene("paper/fig3d.toml", "made")
    out = doc.set_animation_value(text, "fractal.scale", 0.1 + 0.2 + 2)
    out = doc.set_animation_value(out, "$spin", 1e-7)
    assert out == text + '\n[set]\n"fractal.scale" = 2.3\nspin = 1e-07\n'
    anim = load(folder, out)
    assert anim.base.fractal.scale == 0.1 + 0.2 + 2 and anim.base.params["spin"] == 1e-7


def test_set_animation_value_matches_however_the_key_is_written():
    text = 'name = "a"\nscene = "b.toml"\nframes = 4\n[set]\n"params.spin" = 1  # p\n" render.aa " = 2\n'
    out = doc.set_animation_value(text, "$spin", 3.0)
    assert out == text.replace('"params.spin" = 1  # p', '"params.spin" = 3.0  # p')
    out = doc.set_animation_value(text, "render.aa", 4)
    assert out == text.replace('" render.aa " = 2', '" render.aa " = 4')


def test_remove_animation_value(folder):
    out = doc.remove_animation_value(CUBE, "render.shutter")
    assert changed_lines(CUBE, out) == (
        ['"render.shutter" = 0.5   # a 180-degree shutter, so the turn blurs instead of strobing'], [])
    assert "render.shutter" not in tomllib.loads(out)["set"]
    assert_comments_kept(CUBE, out, dropped=("# a 180-degree shutter, so the turn blurs instead of strobing",))
    assert load(folder, out).base.render.shutter != 0.5
    assert doc.remove_animation_value(CUBE, "$spin") == CUBE.replace("spin = 0.0\n", "")
    assert doc.remove_animation_value(CUBE, "fractal.scale") == CUBE  # absent: no change
    assert doc.remove_animation_value(MORPH.replace("[set]", "[sett]"), "$p") == MORPH.replace("[set]", "[sett]")
    text = doc.animation_for_scene("paper/fig3d.toml", "made")
    assert doc.remove_animation_value(text, "render.aa") == text


# --------------------------------------------------------------------------------------------------
# A new animation


def test_animation_for_scene_loads(folder):
    text = doc.animation_for_scene("paper/fig3d.toml", "fig3d_anim", frames=12, fps=30)
    assert text.startswith("# fig3d_anim: made by the clbox studio")
    assert tomllib.loads(text) == {"name": "fig3d_anim", "scene": "paper/fig3d.toml", "fps": 30, "frames": 12}
    anim = load(folder, text)
    assert (anim.name, anim.frames, anim.fps) == ("fig3d_anim", 12, 30.0)
    assert anim.base.fractal.scale == tomllib.loads(FIG3D)["fractal"]["scale"]
    assert tomllib.loads(doc.animation_for_scene("a b/c\"d.toml", "x", fps=23.976))["scene"] == 'a b/c"d.toml'


@pytest.mark.parametrize(("args", "message"), [
    (("", "x"), "file name"), (("a.toml", "two words"), "simple word"), (("a.toml", "x", 0), "frames"),
    (("a.toml", "x", 1.5), "frames"), (("a.toml", "x", 4, 0), "fps"), (("a.toml", "x", 4, True), "fps"),
])
def test_animation_for_scene_bad_arguments(args, message):
    with pytest.raises(SceneError, match=message):
        doc.animation_for_scene(*args)


# --------------------------------------------------------------------------------------------------
# Tracks


def test_upsert_track_key_inserts_in_frame_order(folder):
    out = CUBE
    for frame, value in [(24, 0.1 + 0.2), (12, 1e-7), (36, -2.528), (6, 1 / 3)]:
        out = doc.upsert_track_key(out, "$spin", frame, value)
    keys = tomllib.loads(out)["track"][0]["keys"]
    assert keys == [[0, 0.0], [6, 1 / 3], [12, 1e-7], [24, 0.1 + 0.2], [36, -2.528], [47, 88.125]]
    assert_comments_kept(CUBE, out)
    assert changed_lines(CUBE, out)[1] == [
        "keys = [[0, 0.0], [6, 0.3333333333333333], [12, 1e-07], [24, 0.30000000000000004], [36, -2.528], "
        "[47, 88.125]]   # 90 * 47/48: the loop closes on the frame after the last"]
    anim = load(folder, out)
    for frame, value in [(6, 1 / 3), (12, 1e-7), (24, 0.1 + 0.2), (36, -2.528), (47, 88.125)]:
        assert anim.values_at(frame)["$spin"] == value


def test_upsert_track_key_replaces_the_value_at_a_frame(folder):
    out = doc.upsert_track_key(CUBE, "$spin", 47, 0.1 + 0.2)
    assert changed_lines(CUBE, out)[1] == [
        "keys = [[0, 0.0], [47, 0.30000000000000004]]   # 90 * 47/48: the loop closes on the frame after the last"]
    assert load(folder, out).values_at(47)["$spin"] == 0.1 + 0.2
    same = doc.upsert_track_key(CUBE, "spin", 47.0, 88.125, interpolation="linear")
    assert same == CUBE


def test_upsert_track_key_makes_a_track(folder):
    out = doc.upsert_track_key(CUBE, "fractal.scale", 10, 0.1 + 0.2 + 2)
    assert out == CUBE + '\n[[track]]\nkey = "fractal.scale"\ninterpolation = "linear"\nkeys = [[10, 2.3]]\n'
    out = doc.upsert_track_key(out, "fractal.scale", 30, -2.528 + 5)
    out = doc.upsert_track_key(out, "camera.eye", 5, (0.1 + 0.2, 1e-7, -2.528), interpolation="ease-in-out")
    data = tomllib.loads(out)
    assert data["track"][1] == {"key": "fractal.scale", "interpolation": "linear", "keys": [[10, 2.3], [30, 2.472]]}
    assert data["track"][2] == {"key": "camera.eye", "interpolation": "ease-in-out",
                                "keys": [[5, [0.1 + 0.2, 1e-7, -2.528]]]}
    assert_comments_kept(CUBE, out)
    anim = load(folder, out)
    assert anim.values_at(10)["fractal.scale"] == 0.1 + 0.2 + 2
    assert anim.values_at(30)["fractal.scale"] == -2.528 + 5
    assert anim.values_at(5)["camera.eye"] == (0.1 + 0.2, 1e-7, -2.528)
    # a file with no track at all, its last table [set]: the new [[track]] after a blank line
    fly = doc.upsert_track_key(FLY, "camera.fov", 0, 50.0)
    assert fly == FLY + '\n[[track]]\nkey = "camera.fov"\ninterpolation = "linear"\nkeys = [[0, 50.0]]\n'
    assert load(folder, fly).values_at(0)["camera.fov"] == 50.0


def test_track_keys_in_table_and_time_form(folder):
    out = doc.upsert_track_key(HAND, "fractal.scale", 12, 0.1 + 0.2 + 2)
    assert "keys = [{ frame = 0, value = 1.913828 }, { frame = 12, value = 2.3 }, { time = 1.5, value = 2.0 }]" in out
    out = doc.upsert_track_key(out, "fractal.scale", 36, 2.125)  # time = 1.5 at 24 fps is frame 36
    assert "{ time = 1.5, value = 2.125 }" in out
    out = doc.move_track_key(out, "fractal.scale", 36, 40)
    assert "{ frame = 40, value = 2.125 }]  # seconds too" in out
    assert_comments_kept(HAND, out)
    anim = load(folder, out)
    assert [anim.values_at(f)["fractal.scale"] for f in (0, 12, 40)] == [1.913828, 2.3, 2.125]


def test_delete_track_key(folder):
    out = doc.delete_track_key(MORPH, "$p", 24)
    assert tomllib.loads(out)["track"][0]["keys"] == [[0, 2.0], [47, 2.0]]
    assert changed_lines(MORPH, out) == (["keys = [[0, 2.0], [24, 64.0], [47, 2.0]]"], ["keys = [[0, 2.0], [47, 2.0]]"])
    assert load(folder, out).values_at(24)["$p"] == 2.0
    out = doc.delete_track_key(HAND, "$spin", 12)
    assert_comments_kept(HAND, out, dropped=("# a quarter",))
    assert tomllib.loads(out)["track"][0]["keys"] == [[0, 0.0], [24, 45.0]]


def test_deleting_the_last_key_removes_the_track(folder):
    out = doc.delete_track_key(doc.delete_track_key(CUBE, "$spin", 0), "$spin", 47)
    assert out == CUBE[:CUBE.index("\n[[track]]")]  # and the blank line that led to it
    assert "track" not in tomllib.loads(out)
    assert load(folder, out).tracks == []
    # the track's own comments go; the comments that head what follows stay where they were
    out = HAND
    for frame in (0, 12, 24):
        out = doc.delete_track_key(out, "$spin", frame)
    assert_comments_kept(HAND, out, dropped=("# a $param", "# the first half", "# rest", "# a quarter"))
    assert out.index("# heads the scale track") < out.index("[[track]]") < out.index("# heads the camera")
    data = tomllib.loads(out)
    assert [t["key"] for t in data["track"]] == ["fractal.scale"]
    assert {k: v for k, v in data.items() if k != "track"} == {k: v for k, v in tomllib.loads(HAND).items()
                                                             if k != "track"}
    assert [t.key for t in load(folder, out).tracks] == ["fractal.scale"]
    out = doc.delete_track_key(doc.delete_track_key(out, "fractal.scale", 0), "fractal.scale", 36)
    assert "track" not in tomllib.loads(out)
    assert_comments_kept(HAND, out, dropped=("# a $param", "# the first half", "# rest", "# a quarter",
                                             "# seconds too"))
    assert out.index("# heads the camera") < out.index("[camera_path]")


def test_move_track_key(folder):
    out = doc.move_track_key(MORPH, "$p", 24, 30)
    assert tomllib.loads(out)["track"][0]["keys"] == [[0, 2.0], [30, 64.0], [47, 2.0]]
    assert load(folder, out).values_at(30)["$p"] == 64.0
    out = doc.move_track_key(MORPH, "$p", 0, 40)  # past another key: the keys stay in frame order
    assert tomllib.loads(out)["track"][0]["keys"] == [[24, 64.0], [40, 2.0], [47, 2.0]]
    assert load(folder, out).values_at(40)["$p"] == 2.0
    assert doc.move_track_key(MORPH, "$p", 24, 24) == MORPH
    # a key's line comment moves with it
    out = doc.move_track_key(HAND, "$spin", 0, 30)
    assert "  [24, 45.0],\n  [30, 0.0],     # rest\n]" in out
    assert_comments_kept(HAND, out, dropped=("# rest",))
    assert comments(out).count("# rest") == 1
    assert tomllib.loads(out)["track"][0]["keys"] == [[12, 10.0], [24, 45.0], [30, 0.0]]


def test_set_track_interpolation(folder):
    out = doc.set_track_interpolation(CUBE, "$spin", "cubic-bezier(0.25, 0.1, 0.25, 1)")
    assert changed_lines(CUBE, out) == (['interpolation = "linear"'],
                                        ['interpolation = "cubic-bezier(0.25, 0.1, 0.25, 1)"'])
    assert load(folder, out).tracks[0].track.interpolation.spec == "cubic-bezier(0.25, 0.1, 0.25, 1)"
    out = doc.set_track_interpolation(HAND, "fractal.scale", "ease-in-out-sine")
    table = tomllib.loads(out)["track"][1]
    assert table["interpolation"] == "ease-in-out-sine" and list(table) == ["key", "keys", "interpolation"]
    assert_comments_kept(HAND, out)
    assert out.index('interpolation = "ease-in-out-sine"') < out.index("# heads the camera")


# --------------------------------------------------------------------------------------------------
# Camera keys


EYE, TARGET, UP = (0.1 + 0.2, 2.528, -3.0000000000000004), (1e-7, 7.25, 5.5), (0.0, -0.8704981, 0.4920039)


def test_upsert_camera_key_inserts_one_a_line(folder):
    out = doc.upsert_camera_key(FLY, 8, EYE, TARGET, UP)
    line = ("  { frame = 8, eye = [0.30000000000000004, 2.528, -3.0000000000000004], target = [1e-07, 7.25, 5.5], "
            "up = [0.0, -0.8704981, 0.4920039] },")
    lines = out.splitlines()
    assert lines[lines.index(line) - 1].startswith("  { frame = 0,  eye")
    assert lines[lines.index(line) + 1].startswith("  { frame = 16, eye")
    assert [k["frame"] for k in tomllib.loads(out)["camera_path"]["keys"]] == [0, 8, 16, 32, 47]
    assert_comments_kept(FLY, out)
    values = load(folder, out).values_at(8)
    assert values["camera.eye"] == EYE and values["camera.target"] == TARGET


def test_upsert_camera_key_replaces_a_key(folder):
    out = doc.upsert_camera_key(FLY, 16, EYE, TARGET, None)  # no up: the scene's camera.up
    assert changed_lines(FLY, out)[1] == [
        "  { frame = 16, eye = [0.30000000000000004, 2.528, -3.0000000000000004], target = [1e-07, 7.25, 5.5] },"]
    values = load(folder, out).values_at(16)
    assert values["camera.eye"] == EYE and values["camera.target"] == TARGET
    out = doc.upsert_camera_key(HAND, 24, EYE, TARGET, UP)  # time = 1.0 is frame 24: kept in seconds
    assert ("  { time = 1.0, eye = [0.30000000000000004, 2.528, -3.0000000000000004], target = [1e-07, 7.25, 5.5], "
            "up = [0.0, -0.8704981, 0.4920039] },") in out
    assert_comments_kept(HAND, out)
    assert load(folder, out).values_at(24)["camera.eye"] == EYE


def test_upsert_camera_key_makes_camera_path(folder):
    out = doc.upsert_camera_key(CUBE, 12, EYE, TARGET, UP)
    assert out.startswith(CUBE)
    assert out[len(CUBE):] == ("\n[camera_path]\nkeys = [\n  { frame = 12, eye = [0.30000000000000004, 2.528, "
                               "-3.0000000000000004], target = [1e-07, 7.25, 5.5], up = [0.0, -0.8704981, 0.4920039] },"
                               "\n]\n")
    out = doc.upsert_camera_key(out, 40, TARGET, EYE, UP)
    out = doc.upsert_camera_key(out, 0, EYE, TARGET, UP)
    assert [k["frame"] for k in tomllib.loads(out)["camera_path"]["keys"]] == [0, 12, 40]
    assert out.count("\n  { frame = ") == 3
    anim = load(folder, out)
    assert anim.values_at(40)["camera.eye"] == TARGET and anim.values_at(12)["camera.eye"] == EYE


def test_delete_and_move_camera_keys(folder):
    out = doc.delete_camera_key(FLY, 16)
    assert [k["frame"] for k in tomllib.loads(out)["camera_path"]["keys"]] == [0, 32, 47]
    assert load(folder, out).camera is not None
    out = doc.move_camera_key(FLY, 16, 40)
    keys = tomllib.loads(out)["camera_path"]["keys"]
    assert [k["frame"] for k in keys] == [0, 32, 40, 47] and keys[2]["eye"] == [2.86, 2.55, -2.70]
    assert load(folder, out).values_at(40)["camera.eye"] == (2.86, 2.55, -2.70)
    out = doc.move_camera_key(HAND, 24, 30)  # a time = key becomes a frame key, its comment and values kept
    keys = tomllib.loads(out)["camera_path"]["keys"]
    assert keys[1] == {"frame": 30, "eye": [2.86, 2.55, -2.70], "target": [3.30, 7.10, 5.70],
                       "up": [0.0126848, -0.8704981, 0.4920039]}
    out = doc.move_camera_key(HAND, 0, 47)
    assert [k.get("frame", k.get("time")) for k in tomllib.loads(out)["camera_path"]["keys"]] == [1.0, 47]
    assert "0.4920039] },\n  { frame = 47, eye = [2.828954, 2.325113, -3.060299], target = [2.902178, 7.246194, " \
           "5.644637] },  # start\n]" in out
    assert_comments_kept(HAND, out, dropped=("# start",))
    assert comments(out).count("# start") == 1


def test_deleting_the_last_camera_key_removes_camera_path(folder):
    out = FLY
    for frame in (0, 16, 32, 47):
        out = doc.delete_camera_key(out, frame)
    assert "camera_path" not in tomllib.loads(out)
    assert load(folder, out).camera is None
    out = doc.delete_camera_key(doc.delete_camera_key(HAND, 0), 24)
    assert "camera_path" not in tomllib.loads(out)
    assert_comments_kept(HAND, out, dropped=("# the camera", "# start"))
    assert out.endswith("# heads the camera\n\n# the end\n")


# --------------------------------------------------------------------------------------------------
# The timeline


def test_timeline():
    assert doc.timeline(CUBE) == {"tracks": [{"key": "$spin", "interpolation": "linear", "extend": "loop",
                                              "frames": [0, 47], "values": [0.0, 88.125]}],
                                  "camera": None, "frames": 48, "fps": 24}
    fly = doc.timeline(FLY)
    assert fly["tracks"] == [] and fly["camera"] == {"frames": [0, 16, 32, 47], "interpolation": "catmull-rom",
                                                      "extend": "hold"}
    hand = doc.timeline(HAND)
    assert [(t["key"], t["interpolation"], t["frames"]) for t in hand["tracks"]] == [
        ("$spin", "linear", [0, 12, 24]), ("fractal.scale", "monotone", [0, 36])]
    assert hand["camera"]["frames"] == [0, 24]
    assert json.loads(json.dumps(hand)) == hand
    assert doc.timeline(FIG3D) == {"tracks": [], "camera": None, "frames": None, "fps": 24}
    assert doc.timeline('duration = 2.5\nfps = 30\n')["frames"] == 75


# --------------------------------------------------------------------------------------------------
# Bad requests


@pytest.mark.parametrize(("call", "message"), [
    (lambda: doc.delete_track_key(CUBE, "$nope", 0), "no track for $nope (tracks: $spin)"),
    (lambda: doc.delete_track_key(CUBE, "$spin", 3), "track $spin: no key at frame 3 (keys at 0, 47)"),
    (lambda: doc.move_track_key(CUBE, "$spin", 5, 6), "track $spin: no key at frame 5"),
    (lambda: doc.move_track_key(CUBE, "$spin", 0, 47), "track $spin: cannot move the key at frame 0 to frame 47"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", "12", 1.0), "track $spin: frame must be a number, got '12'"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", None, 1.0), "track $spin: frame must be a number"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", True, 1.0), "track $spin: frame must be a number"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", math.nan, 1.0), "track $spin: frame must be finite"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", 48, 1.0), "track $spin: frame 48 is outside the animation's frames"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", -1, 1.0), "track $spin: frame -1 is outside"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", 3, "x"), "track $spin: a key's value must be a number"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", 3, [1.0, 2.0]), "track $spin: frame 3: the track's values are numbers"),
    (lambda: doc.upsert_track_key(CUBE, "$spin", 3, 1.0, "ease-inout"), "unknown interpolation 'ease-inout'"),
    (lambda: doc.upsert_track_key(CUBE, "name", 3, 1.0), "top-level key cannot be animated"),
    (lambda: doc.move_track_key(CUBE, "$spin", 0, "x"), "track $spin: frame must be a number"),
    (lambda: doc.set_track_interpolation(CUBE, "$spin", "nope"), "track $spin: unknown interpolation 'nope'"),
    (lambda: doc.set_track_interpolation(CUBE, "$p", "linear"), "no track for $p"),
    (lambda: doc.delete_camera_key(CUBE, 0), "camera_path: the file has no camera path"),
    (lambda: doc.delete_camera_key(FLY, 5), "camera_path: no key at frame 5 (keys at 0, 16, 32, 47)"),
    (lambda: doc.move_camera_key(FLY, 0, 16), "camera_path: cannot move the key at frame 0 to frame 16"),
    (lambda: doc.move_camera_key(FLY, 0, [1]), "camera_path: frame must be a number"),
    (lambda: doc.upsert_camera_key(FLY, 3, (1.0, 2.0), TARGET, UP), "camera_path frame 3: eye must be 3 numbers"),
    (lambda: doc.upsert_camera_key(FLY, 3, EYE, EYE, UP), "camera_path frame 3: eye and target are the same point"),
    (lambda: doc.upsert_camera_key(FLY, 3, EYE, TARGET, (0, 1, math.inf)), "camera_path frame 3"),
    (lambda: doc.upsert_camera_key(FLY, 99, EYE, TARGET, UP), "camera_path: frame 99 is outside"),
    (lambda: doc.upsert_track_key(MORPH.replace("[[track]]", "[track]"), "$p", 1, 1.0), "[[track]] tables"),
])
def test_bad_requests_are_scene_errors(call, message):
    with pytest.raises(SceneError) as err:
        call()
    assert message in str(err.value)


@pytest.mark.parametrize("call", [
    lambda t: doc.set_scene_value(t, "fractal.scale", 1.0),
    lambda t: doc.set_animation_value(t, "fractal.scale", 1.0),
    lambda t: doc.remove_animation_value(t, "fractal.scale"),
    lambda t: doc.upsert_track_key(t, "$spin", 0, 1.0),
    lambda t: doc.delete_track_key(t, "$spin", 0),
    lambda t: doc.move_track_key(t, "$spin", 0, 1),
    lambda t: doc.set_track_interpolation(t, "$spin", "linear"),
    lambda t: doc.upsert_camera_key(t, 0, EYE, TARGET, UP),
    lambda t: doc.delete_camera_key(t, 0),
    lambda t: doc.move_camera_key(t, 0, 1),
    doc.timeline,
])
@pytest.mark.parametrize("text", ["frames = [", "a = 1\na = 2\n", "[set]\nx = 1\n[set]\n", b"frames = 4", None])
def test_text_that_is_not_toml_is_a_scene_error(call, text):
    with pytest.raises(SceneError, match="not valid TOML|expected the file's text"):
        call(text)
