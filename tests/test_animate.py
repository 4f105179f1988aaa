"""Animations end to end: dry runs, tiny renders, resume, staleness, build counts, video."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _support import tiny_animation as _tiny_anim
from click.testing import CliRunner

from clbox.anim.animation import load_animation
from clbox.anim.frames import frame_hash, plan
from clbox.cli import cli
from clbox.engine import Renderer
from clbox.jobs.sequence import run
from clbox.output import read_image, read_metadata

ANIMS = Path(__file__).resolve().parents[1] / "animations"
SHIPPED = sorted(p for p in ANIMS.glob("*.toml"))


def test_every_shipped_animation_loads_and_has_motion():
    assert {p.stem for p in SHIPPED} >= {"cube_rotation", "sphere_to_cube", "slice_sweep_4d", "slice_turn_4d",
                                         "square_rotation_2d", "squircle_morph_2d", "flythrough_3d"}
    for p in SHIPPED:
        anim = load_animation(p)
        first, last = anim.values_at(0), anim.values_at(anim.frames // 2)
        assert first != last, f"{p.name} does not move"


def test_dry_run_table_and_json(tmp_path):
    path = _tiny_anim(tmp_path, frames=5)
    res = CliRunner().invoke(cli, ["animate", str(path), "--dry-run"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0].split() == ["frame", "time", "$a"]
    assert [float(x.split()[2]) for x in lines[1:]] == [0.0, 10.0, 20.0, 30.0, 40.0]
    res = CliRunner().invoke(cli, ["animate", str(path), "--dry-run", "--json", "--frames", "1,3"])
    rows = [json.loads(x) for x in res.stdout.strip().splitlines()]
    assert [(r["frame"], r["$a"]) for r in rows] == [(1, 10.0), (3, 30.0)]


def test_tiny_animation_end_to_end_and_resume(tmp_path):
    path = _tiny_anim(tmp_path)
    out = tmp_path / "out"
    args = ["animate", str(path), "-o", str(out / "f.%04d.exr"), "-q"]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    files = sorted(out.glob("f.*.exr"))
    assert [f.name for f in files] == ["f.0000.exr", "f.0001.exr", "f.0002.exr"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(manifest["frames"]) == ["0", "1", "2"]
    meta = read_metadata(files[1])
    assert meta["frame"] == 1 and meta["scene"]["params"]["a"] == 20.0
    passes = read_image(files[0])
    assert set(passes) >= {"RGBA", "iterations"}
    mtimes = [f.stat().st_mtime_ns for f in files]
    # a second run renders nothing
    res = CliRunner().invoke(cli, args)
    assert "0 rendered, 3 skipped" in res.stderr
    assert [f.stat().st_mtime_ns for f in files] == mtimes
    # a deleted frame and a changed parameter: only the affected frames render again
    files[2].unlink()
    res = CliRunner().invoke(cli, args + ["--set", "render.width=26"])
    assert "3 rendered" in res.stderr
    res = CliRunner().invoke(cli, args + ["--set", "render.width=26"])
    assert "0 rendered, 3 skipped" in res.stderr


def test_stale_frame_is_rerendered(tmp_path):
    path = _tiny_anim(tmp_path)
    anim = load_animation(path)
    job = plan(anim, str(tmp_path / "o" / "f.%04d.png"))
    r = Renderer()
    assert run(job, progress=False, renderer=r).rendered == 3
    # change the track's last key: frames 1 and 2 change, frame 0 does not
    text = path.read_text().replace("[2, 40.0]", "[2, 50.0]")
    path.write_text(text)
    job2 = plan(load_animation(path), str(tmp_path / "o" / "f.%04d.png"))
    assert [t.hash == u.hash for t, u in zip(job.tasks, job2.tasks)] == [True, False, False]
    s = run(job2, progress=False, renderer=r)
    assert (s.rendered, s.skipped) == (2, 1)


def test_kernel_built_once_per_animation(tmp_path):
    anim = load_animation(_tiny_anim(tmp_path, frames=6))
    job = plan(anim, str(tmp_path / "o" / "f.%04d.png"))
    r = Renderer()
    before = r.builds
    run(job, progress=False, renderer=r)
    assert r.builds - before <= 1


def test_frame_hash_changes_with_precision(tmp_path):
    anim = load_animation(_tiny_anim(tmp_path))
    a = anim.scene_at(0)
    b = anim.scene_at(0, {"render.precision": "double"})
    p = tmp_path / "f.0000.png"
    assert frame_hash(a, p) != frame_hash(b, p)
    assert frame_hash(a, p) != frame_hash(a, p.with_suffix(".exr"))


def test_animation_errors_name_file_and_key(tmp_path):
    path = _tiny_anim(tmp_path, extra='[[track]]\nkey = "fractal.shape"\nkeys = [[0, 1.0]]\n')
    res = CliRunner().invoke(cli, ["animate", str(path), "-o", str(tmp_path / "o" / "f.%04d.png")])
    assert res.exit_code == 1
    assert "tiny.toml:" in res.stderr and "fractal.shape is not numeric" in res.stderr
    assert not (tmp_path / "o").exists()
    path = _tiny_anim(tmp_path, extra='[[track]]\nkey = "$a"\ninterpolation = "cubic-bezeir(0,0,1,1)"\nkeys = [[0, 1.0], [1, 2.0]]\n')
    res = CliRunner().invoke(cli, ["animate", str(path), "--dry-run"])
    assert res.exit_code == 1 and "did you mean cubic-bezier" in res.stderr


def test_encode_and_sheet(tmp_path):
    from imageio_ffmpeg import count_frames_and_secs

    path = _tiny_anim(tmp_path, frames=4)
    out = tmp_path / "seq"
    video = tmp_path / "movie.mp4"
    res = CliRunner().invoke(cli, ["animate", str(path), "-o", str(out / "f.%04d.png"), "-q", "--video", str(video)])
    assert res.exit_code == 0, res.output
    assert count_frames_and_secs(str(video))[0] == 4
    res = CliRunner().invoke(cli, ["encode", str(out), "-o", str(tmp_path / "m.mkv"), "--codec", "ffv1"])
    assert res.exit_code == 0, res.output
    assert count_frames_and_secs(str(tmp_path / "m.mkv"))[0] == 4
    res = CliRunner().invoke(cli, ["sheet", str(out), "-o", str(tmp_path / "sheet.png")])
    assert res.exit_code == 0 and (tmp_path / "sheet.png").is_file()


def test_ctrl_c_leaves_only_complete_frames(tmp_path):
    path = _tiny_anim(tmp_path, frames=400)
    out = tmp_path / "o"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen([sys.executable, "-m", "clbox", "animate", str(path), "-o", str(out / "f.%04d.png"),
                             "-q", "--size", "64x48"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline and len(list(out.glob("f.*.png"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert b"Traceback" not in err
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.startswith(".")], names  # no temporary left behind
    manifest = json.loads((out / "manifest.json").read_text())
    for k, entry in manifest["frames"].items():
        img = read_image(out / entry["file"])["RGBA"]
        assert img.shape == (48, 64, 4) and np.isfinite(img).all()


def test_no_output_given_writes_the_default_folder_and_video(tmp_path, monkeypatch):
    """The README's main job: `clbox animate animations/cube_rotation.toml` with no -o gives
    renders/<name>/frame.%04d.png and the video beside them."""
    from clbox.output.video import _count_frames as probe_frame_count

    monkeypatch.chdir(tmp_path)
    anim = Path(__file__).resolve().parents[1] / "animations" / "cube_rotation.toml"
    res = CliRunner().invoke(cli, ["animate", str(anim), "--size", "32x18", "-q"])
    assert res.exit_code == 0, res.output
    folder = tmp_path / "renders" / "cube_rotation"
    frames = sorted(folder.glob("frame.*.png"))
    assert len(frames) == 48 and (folder / "manifest.json").is_file()
    video = folder / "cube_rotation.mp4"
    assert video.is_file() and probe_frame_count(video) == 48
    res = CliRunner().invoke(cli, ["animate", str(anim), "--size", "32x18", "-q", "--no-video", "--frames", "0-1"])
    assert res.exit_code == 0, res.output
