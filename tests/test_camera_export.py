"""Camera export (--export-camera): the .chan file read back gives every frame's camera as the
renderer builds it (eye, view direction, up, vertical fov); .jsonl holds the same with the matrix."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.anim.animation import load_animation
from clbox.cli import cli
from clbox.engine.program import camera_frame
from clbox.jobs.camera_export import euler_xyz, read_chan, rotation_xyz

ROOT = Path(__file__).resolve().parents[1]
FLY = ROOT / "animations" / "flythrough_3d.toml"


def test_euler_xyz_round_trips():
    rng = np.random.default_rng(3)
    for _ in range(50):
        angles = rng.uniform([-180, -89, -180], [180, 89, 180])
        assert np.allclose(euler_xyz(rotation_xyz(*angles)), angles, atol=1e-9)


def test_chan_read_back_is_the_rendered_camera(tmp_path):
    path = tmp_path / "cam.chan"
    r = CliRunner().invoke(cli, ["animate", str(FLY), "--dry-run", "--no-estimate", "--export-camera", str(path),
                                 "--frames", "0-47x5"])
    assert r.exit_code == 0, r.output
    rows = read_chan(path)
    anim = load_animation(FLY)
    assert [f for f, *_ in rows] == list(range(0, 48, 5))
    for frame, t, rot, fov in rows:
        scene = anim.scene_at(frame)
        eye, fwd, right, up = camera_frame(scene.camera)
        assert np.allclose(t, eye, atol=1e-8)
        assert np.allclose(-rot[:, 2], fwd, atol=1e-8) and np.allclose(rot[:, 1], up, atol=1e-8)
        assert np.allclose(rot[:, 0], right, atol=1e-8)
        assert fov == pytest.approx(scene.camera.fov)
        # the target lies on the camera's -z axis
        local = rot.T @ (np.array(scene.camera.target) - eye)
        assert abs(local[0]) < 1e-7 and abs(local[1]) < 1e-7 and local[2] < 0
    assert "\t" in path.read_text().splitlines()[0]  # the columns Blender's importer splits


def test_jsonl_has_the_matrix(tmp_path):
    path = tmp_path / "cam.jsonl"
    r = CliRunner().invoke(cli, ["animate", str(FLY), "--dry-run", "--no-estimate", "--export-camera", str(path),
                                 "--frames", "3"])
    assert r.exit_code == 0, r.output
    (row,) = [json.loads(line) for line in path.read_text().splitlines()]
    m = np.array(row["matrix"])
    assert row["frame"] == 3 and np.allclose(m[:3, 3], row["eye"]) and np.allclose(m[3], [0, 0, 0, 1])


def test_a_2d_animation_has_no_camera_and_a_bad_extension_is_named(tmp_path):
    r = CliRunner().invoke(cli, ["animate", str(ROOT / "animations" / "square_rotation_2d.toml"), "--dry-run",
                                 "--no-estimate", "--export-camera", str(tmp_path / "c.chan")])
    assert r.exit_code == 1 and "is a 2D animation" in r.output
    r = CliRunner().invoke(cli, ["animate", str(FLY), "--dry-run", "--no-estimate", "--export-camera",
                                 str(tmp_path / "c.fbx")])
    assert r.exit_code == 1 and "write a .chan (Nuke, Blender) or .jsonl file" in r.output
    assert not list(tmp_path.iterdir())
