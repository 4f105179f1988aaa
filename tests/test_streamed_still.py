"""Posters in bounded memory: a still too big for memory renders in strips written as they finish
(EXR with every pass, PNG, TIFF), byte for byte the file of the whole frame, and the preflight plans it."""
from __future__ import annotations

import filecmp
from pathlib import Path

import numpy as np
import pytest

from clbox.errors import ClboxError, RenderError
from clbox.scene.loader import load_scene

ROOT = Path(__file__).resolve().parents[1]
FIG1A = ROOT / "animations" / "paper" / "fig1a.toml"
SMALL = ["render.width=120", "render.height=76"]


BLOOM = ["shading.bloom=1.5", "shading.bloom_threshold=0.3", "shading.bloom_radius=0.05"]


@pytest.fixture
def small_blocks(monkeypatch):
    """The finishing steps' block grids shrunk to a small frame's scale (whole frame and strips alike), so
    that a test frame has several bloom blocks (of 24 rows at 76 rows) in column groups of 7, and
    denoiser windows of 48 rows that start inside it."""
    from clbox.engine import bloom, finish_stream

    monkeypatch.setattr(bloom, "COLUMN_WHOLE", 8)
    monkeypatch.setattr(bloom, "COLUMN_BLOCK", 8)
    monkeypatch.setattr(finish_stream, "COLUMN_GROUP", 7)
    monkeypatch.setattr(finish_stream, "DENOISE_BLOCK_APRONS", 0.5)


@pytest.mark.parametrize("ext", [".png", ".tif", ".exr"])
@pytest.mark.parametrize("extra", [[], ["render.aa=2"], ["output.view=ACES 2.0 - SDR 100 nits (Rec.709)"],
                                   ["camera.stereo=over-under", "camera.eye_separation=0.05"], BLOOM,
                                   ["render.denoise=true", "render.aa=2"]])
def test_a_streamed_still_is_the_whole_stills_file(tmp_path, renderer, small_blocks, ext, extra):
    from clbox.jobs.still import render_still

    sets = SMALL + extra
    whole = render_still(FIG1A, tmp_path / f"whole{ext}", overrides=sets, progress=False, renderer=renderer)
    strips = render_still(FIG1A, tmp_path / f"strips{ext}", overrides=sets, progress=False, renderer=renderer,
                          stream_rows=17)
    assert filecmp.cmp(whole["path"], strips["path"], shallow=False)
    assert strips["streamed"]["strips"] == 5 and "streamed in 5 strips of 17 rows" in strips["notes"][-1]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([f"whole{ext}", f"strips{ext}"])  # no temp left


@pytest.mark.parametrize("ext", [".png", ".exr"])
@pytest.mark.parametrize("extra", [["render.denoise=true"] + BLOOM,
                                   ["render.denoise=true", "shading.bloom=1.0", "camera.eye_separation=0.05",
                                    "camera.stereo=over-under"],
                                   ["render.denoise=true", "shading.bloom=1.0", "camera.eye_separation=0.05",
                                    "camera.stereo=side-by-side"]])
def test_denoise_and_bloom_stream_with_their_aprons(tmp_path, renderer, small_blocks, ext, extra):
    """A frame tall enough for the denoiser's windows (its 96-row apron) to start inside it, in strips of
    37 rows that fall across the blocks: the whole frame's file, byte for byte (each stereo eye its own)."""
    from clbox.engine import finish_stream
    from clbox.jobs.still import render_still

    sets = ["render.width=40", "render.height=320", "render.aa=2"] + extra
    scene = load_scene(FIG1A, sets)
    eye = finish_stream.StripFinisher(scene, ("RGBA",))._eyes[0][1]
    assert len(eye._dblocks) > 2 and len(eye._bblocks) > 2  # the test crosses blocks of both steps
    whole = render_still(FIG1A, tmp_path / f"whole{ext}", overrides=sets, progress=False, renderer=renderer)
    strips = render_still(FIG1A, tmp_path / f"strips{ext}", overrides=sets, progress=False, renderer=renderer,
                          stream_rows=37)
    assert strips["streamed"]["strips"] == 9
    assert filecmp.cmp(whole["path"], strips["path"], shallow=False)


def test_the_finisher_takes_strips_in_order_and_all_of_them(renderer):
    from clbox.engine.finish_stream import StripFinisher

    scene = load_scene(FIG1A, ["render.width=16", "render.height=12"] + BLOOM)
    part = renderer.render(scene, passes=("RGBA",), region=(0, 0, 16, 6)).passes
    fin = StripFinisher(scene, ("RGBA",))
    with pytest.raises(ValueError, match="strips must come in order: rows from 0, not 6"):
        list(fin.feed(6, part))
    assert list(fin.feed(0, part)) == []  # the bloom's one block waits for the rest
    with pytest.raises(RuntimeError, match="ended at row 0 of 12"):
        fin.close()


def test_strips_must_come_in_order_and_all_of_them(tmp_path):
    from clbox.output.images import StreamedImage

    rgba = np.ones((10, 8, 4), np.float32)
    with pytest.raises(RenderError, match="top to bottom: expected row 0, got 5"):
        with StreamedImage(tmp_path / "x.png", 8, 10) as im:
            im.write(5, {"RGBA": rgba[:5]})
    with pytest.raises(RenderError, match="only 5 of 10 rows were written; nothing was kept"):
        with StreamedImage(tmp_path / "x.png", 8, 10) as im:
            im.write(0, {"RGBA": rgba[:5]})
    with pytest.raises(RenderError, match="not JPEG"):
        StreamedImage(tmp_path / "x.jpg", 8, 10)
    assert list(tmp_path.iterdir()) == []  # nothing half-written


def test_the_preflight_streams_what_does_not_fit_whole_and_says_why_it_cannot(tmp_path, monkeypatch):
    from clbox.jobs import preflight
    from clbox.jobs.still import _memory_plan

    scene = load_scene(FIG1A, ["render.width=20000", "render.height=12000"])
    whole = preflight.render_memory(20000, 12000, 3, None, "png", 8)
    streamed = preflight.streamed_memory(20000, 12000, 3, None, "png", 8)
    assert streamed.peak < whole.peak / 10 and streamed.rows and streamed.rows < 12000
    monkeypatch.setattr(preflight, "available_memory", lambda: 3 << 30)
    plan = _memory_plan(scene, "png", None, False, None, "poster.png")
    assert plan is not None and plan.rows == streamed.rows
    assert _memory_plan(load_scene(FIG1A, SMALL), "png", None, False, None, "small.png") is None  # fits whole
    # bloom streams with its apron (3 x bloom_radius x the height in rows): too wide a reach is refused
    # with the radius that fits, which then streams
    bloom = load_scene(FIG1A, ["render.width=20000", "render.height=12000", "shading.bloom=0.5"])
    with pytest.raises(preflight.ApronsDoNotFit, match=r"shading.bloom holds .* for its apron .*"
                                                       r"shading.bloom_radius = ([0-9.]+) fits .*720 rows") as refused:
        _memory_plan(bloom, "png", None, False, None, "poster.png")
    radius = float(refused.value.args[0].split("shading.bloom_radius = ")[1].split()[0])
    assert 0.001 < radius < 0.02
    plan = _memory_plan(bloom.replace(**{"shading.bloom_radius": radius * 0.99}), "png", None, False, None, "p.png")
    assert plan is not None and plan.finish > 0 and plan.required <= 3 << 30
    with pytest.raises(preflight.NotEnoughMemory):  # JPEG does not stream: the refusal of the whole frame
        _memory_plan(scene, "jpeg", None, False, None, "poster.jpg")
    denoised = _memory_plan(load_scene(FIG1A, SMALL + ["render.denoise=true"]), "png", None, False, 8, "x.png")
    assert denoised.finish > 0 and "the finishing's aprons" in denoised.describe()


def test_a_streamed_poster_that_could_fill_the_disk_is_refused_at_once(tmp_path, monkeypatch):
    from clbox.jobs import preflight
    from clbox.jobs.still import render_still

    monkeypatch.setattr(preflight, "free_space", lambda path: 50 << 20)  # 50 MiB free
    with pytest.raises(preflight.NotEnoughMemory, match=r"may need up to .* on disk .* has 50.0 MiB free: write a PNG"):
        render_still(FIG1A, tmp_path / "big.exr", overrides=["render.width=2000", "render.height=1200"],
                     progress=False, stream_rows=100)
    assert list(tmp_path.iterdir()) == []  # refused before anything was written or locked


def test_the_cli_streams_and_says_so(tmp_path):
    from click.testing import CliRunner

    from clbox.cli import cli

    out = tmp_path / "s.png"
    r = CliRunner().invoke(cli, ["render", str(FIG1A), "--size", "96x60", "--stream-rows", "16", "-o", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert "note: streamed in 4 strips of 16 rows" in r.output and out.is_file()
    r = CliRunner().invoke(cli, ["render", str(FIG1A), "--size", "96x60", "--stream-rows", "16", "--tiles", "2x2",
                                 "-o", str(out), "-q"])
    assert r.exit_code == 1 and "--stream-rows and --tiles both say how to split the still: give one" in r.output


def test_an_exr_still_writes_the_passes_asked_for(tmp_path, renderer):
    from clbox.jobs.still import render_still
    from clbox.output.images import read_image

    out = render_still(FIG1A, tmp_path / "rz.exr", overrides=SMALL, progress=False, renderer=renderer,
                       passes=("Z",))["path"]
    assert set(read_image(out)) == {"RGBA", "Z"}
    streamed = render_still(FIG1A, tmp_path / "rz_s.exr", overrides=SMALL, progress=False, renderer=renderer,
                            passes=("Z",), stream_rows=20)["path"]
    assert filecmp.cmp(out, streamed, shallow=False)
    with pytest.raises(ClboxError, match=r"unknown pass 'depth' for a 3D scene; passes are RGBA, Z"):
        render_still(FIG1A, tmp_path / "x.exr", overrides=SMALL, progress=False, passes=("depth",))
    with pytest.raises(ClboxError, match="holds the picture only"):
        render_still(FIG1A, tmp_path / "x.png", overrides=SMALL, progress=False, passes=("Z",))


def test_a_farm_poster_is_denoised_and_bloomed_band_by_band(tmp_path, renderer, small_blocks):
    """Tiles come unfinished; the driver finishes the bands with their aprons as it writes the file."""
    from clbox.farm import make_executor
    from clbox.jobs.still import render_still

    sets = ["render.width=48", "render.height=200", "render.aa=2", "render.denoise=true"] + BLOOM
    whole = render_still(FIG1A, tmp_path / "whole.exr", overrides=sets, progress=False, renderer=renderer)["path"]
    poster = render_still(FIG1A, tmp_path / "poster.exr", overrides=sets, progress=False,
                          executor=make_executor("serial"), stream_rows=30)
    assert poster["tiles"] == 7 and filecmp.cmp(whole, poster["path"], shallow=False)


def test_a_poster_on_the_farm_is_the_whole_stills_file_and_resumes_its_missing_tiles(tmp_path, monkeypatch):
    """Tile tasks kept on disk as they finish, the file written band by band: the same bytes; a run whose
    tile failed keeps the others, and the same command then renders only the missing one."""
    from clbox.farm import make_executor
    from clbox.jobs.poster import store_folder
    from clbox.jobs.still import render_still

    sets = SMALL + ["render.aa=2"]
    whole = render_still(FIG1A, tmp_path / "whole.exr", overrides=sets, progress=False)["path"]
    out = tmp_path / "poster.exr"
    monkeypatch.setenv("CLBOX_FARM_FAULT", "raise:2")  # tile 2 fails on every attempt
    with pytest.raises(RenderError, match=r"1 of 4 tiles failed; the 3 finished are kept in .* renders only the rest"):
        render_still(FIG1A, out, overrides=sets, progress=False, executor=make_executor("serial"), stream_rows=20,
                     retries=0)
    assert not out.exists() and len(list(store_folder(out).glob("*.done"))) == 3
    monkeypatch.delenv("CLBOX_FARM_FAULT")
    result = render_still(FIG1A, out, overrides=sets, progress=False, executor=make_executor("serial"),
                          stream_rows=20)
    assert (result["rendered"], result["kept"], result["tiles"]) == (1, 3, 4)
    assert "a poster of 4 tiles (1 rendered, 3 kept from an earlier run)" in result["notes"][-1]
    assert filecmp.cmp(whole, out, shallow=False)
    assert not store_folder(out).exists()  # the kept tiles go once the file is written
    # another scene's kept tiles are never used
    store_folder(out).mkdir()
    (store_folder(out) / "job.json").write_text('{"key": "another poster"}')
    (store_folder(out) / "tile000000.done").write_text('["RGBA"]')
    again = render_still(FIG1A, out, overrides=sets, progress=False, executor=make_executor("serial"), stream_rows=20)
    assert (again["rendered"], again["kept"]) == (4, 0) and filecmp.cmp(whole, out, shallow=False)


@pytest.mark.slow
@pytest.mark.farm
def test_a_farm_poster_killed_and_run_again_renders_only_its_missing_tiles(tmp_path):
    """`clbox render --workers 1 --stream-rows N`, killed (SIGKILL) while a tile sleeps, then the same command."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from clbox.jobs.poster import store_folder

    out = tmp_path / "poster.png"
    cmd = [sys.executable, "-m", "clbox", "render", str(FIG1A), "--size", "120x76", "--stream-rows", "10",
           "--workers", "1", "-o", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CLBOX_FARM_FAULT": "sleep:5:120"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 240
    while len(list(store_folder(out).glob("*.done"))) < 5 and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its local cluster, as a crash would
    proc.wait(timeout=30)
    kept = len(list(store_folder(out).glob("*.done")))
    assert kept == 5 and not out.exists()
    env.pop("CLBOX_FARM_FAULT")
    again = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"a poster of 8 tiles (3 rendered, {kept} kept from an earlier run)" in again.stderr
    whole = tmp_path / "whole.png"
    subprocess.run([sys.executable, "-m", "clbox", "render", str(FIG1A), "--size", "120x76", "-o", str(whole), "-q"],
                   env=env, check=True, timeout=300)
    assert filecmp.cmp(whole, out, shallow=False)


@pytest.mark.slow
def test_a_poster_larger_than_memory_streams_under_an_address_space_limit(tmp_path):
    """12000x8000 PNG in a process limited to 3 GiB of address space: the whole frame does not fit (the
    refusal of before), streamed it does, and the file is complete."""
    import os
    import resource
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    out = tmp_path / "poster.png"
    proc = subprocess.run([sys.executable, "-m", "clbox", "render", str(FIG1A), "--size", "12000x8000", "-o", str(out),
                           "-q"], capture_output=True, text=True, timeout=600, preexec_fn=limit,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    assert "note: streamed in" in proc.stderr and "Traceback" not in proc.stderr
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(out))
    try:
        assert (inp.spec().width, inp.spec().height) == (12000, 8000)
        assert inp.read_scanline(7999, 0, "uint8") is not None  # complete to its last row
    finally:
        inp.close()
