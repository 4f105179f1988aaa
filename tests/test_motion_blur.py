"""Motion blur: render.shutter opens the shutter for a fraction of the frame interval and every
animated value moves within it (the frame's aa x aa samples share T time strata, no extra samples).
A closed shutter is the old bits; a static scene with an open shutter is the same image; a sideways
camera move blurs along the motion and not across it; packet = scalar; verify and --from reproduce
a blurred frame from its file; bad values are errors before anything is written."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _support import camera_move, tiny_animation
from click.testing import CliRunner

from clbox.anim.animation import load_animation
from clbox.anim.frames import plan, shutter_times
from clbox.cli import cli
from clbox.engine import Renderer
from clbox.engine.program import camera_frame
from clbox.output import read_image
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
FIG3C = ROOT / "animations" / "paper" / "fig3c.toml"


def _sideways(tmp_path: Path, shutter: float, frames: int = 3) -> Path:
    """Fig. 3c's camera sliding along its right vector, 0.01 scene units a frame."""
    s = load_scene(FIG3C)
    _, _, right, _ = camera_frame(s.camera)
    eye0, tgt0 = np.array(s.camera.eye), np.array(s.camera.target)
    eye1, tgt1 = eye0 + 0.01 * (frames - 1) * right, tgt0 + 0.01 * (frames - 1) * right
    return camera_move(tmp_path / f"slide{shutter}.toml", FIG3C, (eye0, eye1), (tgt0, tgt1), frames,
                       {"render.width": 72, "render.height": 40, "render.aa": 3, "render.shutter": shutter})


def _render(task, kernel="packet"):
    return Renderer(kernel=kernel).render(task.scene, times=task.times).passes


def test_shutter_times_cover_the_open_interval():
    s = load_scene(FIG3C).replace(**{"render.aa": 2, "render.shutter": 0.5})
    assert shutter_times(s, 10) == pytest.approx([9.8125, 9.9375, 10.0625, 10.1875])
    start = s.replace(**{"render.shutter_offset": "start", "render.time_samples": 2})
    assert shutter_times(start, 10) == pytest.approx([10.125, 10.375])
    assert shutter_times(s.replace(**{"render.shutter": 0.0}), 10) == []


def test_a_closed_shutter_is_no_blur_and_a_static_scene_does_not_blur(tmp_path):
    closed = plan(load_animation(_sideways(tmp_path, 0.0)), str(tmp_path / "a" / "f.%04d.png"), [1])
    assert closed.tasks[0].times is None
    blurred = '[set]\n"render.aa" = 2\n"render.shutter" = 1.0\n'
    held = tiny_animation(tmp_path, frames=3, extra=blurred).read_text().replace(
        "keys = [[0, 0.0], [2, 40.0]]", "keys = [[0, 15.0], [2, 15.0]]")
    (tmp_path / "held.toml").write_text(held)
    (task,) = plan(load_animation(tmp_path / "held.toml"), str(tmp_path / "s" / "f.%04d.png"), [1]).tasks
    assert task.times is not None and len(task.times) == 4  # one time stratum per sample
    assert np.array_equal(_render(task)["RGBA"], Renderer().render(task.scene).passes["RGBA"])
    moving = plan(load_animation(tiny_animation(tmp_path, frames=3, extra=blurred)),
                  str(tmp_path / "m" / "f.%04d.png"), [1]).tasks[0]
    assert not np.array_equal(_render(moving)["RGBA"], Renderer().render(moving.scene).passes["RGBA"])


def test_a_sideways_move_blurs_along_the_motion_not_across_it(tmp_path):
    sharp = plan(load_animation(_sideways(tmp_path, 0.0)), str(tmp_path / "a" / "f.%04d.png"), [1]).tasks[0]
    blur = plan(load_animation(_sideways(tmp_path, 1.0)), str(tmp_path / "b" / "f.%04d.png"), [1]).tasks[0]
    a = _render(sharp)["RGBA"][..., :3].mean(-1)
    b = _render(blur)["RGBA"][..., :3].mean(-1)
    along = np.abs(np.diff(b, axis=1)).mean() / np.abs(np.diff(a, axis=1)).mean()
    across = np.abs(np.diff(b, axis=0)).mean() / np.abs(np.diff(a, axis=0)).mean()
    assert along < 0.93 and along < across - 0.04, (along, across)
    assert _same(_render(blur), _render(blur, "scalar"))


def _same(a, b):
    return all(np.array_equal(a[p], b[p], equal_nan=True) for p in a)


def test_verify_and_from_reproduce_a_blurred_frame(tmp_path):
    anim = _sideways(tmp_path, 0.5)
    out = tmp_path / "seq"
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.%04d.exr"), "--frames", "0-1", "-q"])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["verify", str(out), "--all"])
    assert r.exit_code == 0 and r.output.count(": identical") == 2, r.output
    again = tmp_path / "again.exr"
    r = CliRunner().invoke(cli, ["render", "--from", str(out / "f.0001.exr"), "-o", str(again), "-q"])
    assert r.exit_code == 0 and "no effect on a still" not in r.output, r.output
    assert np.array_equal(read_image(again)["RGBA"], read_image(out / "f.0001.exr")["RGBA"])


def test_a_still_says_once_that_the_shutter_does_nothing(tmp_path):
    r = CliRunner().invoke(cli, ["render", str(FIG3C), "--size", "16x9", "--set", "render.shutter=0.5",
                                 "-o", str(tmp_path / "x.png"), "-q"])
    assert r.exit_code == 0 and r.output.count("render.shutter has no effect on a still") == 1, r.output


@pytest.mark.parametrize("sets, message", [
    (["render.shutter=1.5"], "render.shutter must be <= 1.0, got 1.5"),
    (["render.shutter_offset=middle"], 'render.shutter_offset must be one of "centered", "start", "end"'),
    (["render.shutter=0.5", "render.time_samples=9"], "render.time_samples = 9 needs as many samples per pixel"),
    (["render.shutter=0.5", "render.noise=0.05", "render.min_samples=1"],
     "render.min_samples = 1 with render.shutter > 0"),
    (["render.shutter=0.5", "render.noise=0.05", "render.min_samples=2", "render.time_samples=4"],
     "would see only part of the shutter"),
])
def test_bad_shutter_values_are_errors_before_anything_is_written(tmp_path, sets, message):
    out = tmp_path / "out"
    args = ["animate", str(_sideways(tmp_path, 0.0)), "-o", str(out / "f.%04d.png"), "-q", "--set", "render.aa=2"]
    for s in sets:
        args += ["--set", s]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 1 and message in r.output, r.output
    assert not list(out.glob("f.*"))
