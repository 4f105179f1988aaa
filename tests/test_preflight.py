"""Preflight checks: disk space and memory are refused up front, with numbers, never mid-job."""
from __future__ import annotations

import os
import resource
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from clbox.errors import ClboxError
from clbox.jobs import preflight as pf
from clbox.jobs.preflight import GiB, MiB, NotEnoughMemory, NotEnoughSpace

ROOT = Path(__file__).resolve().parents[1]


def _passes(w=24, h=16, dim=3):
    rng = np.random.default_rng(1)
    names = pf.ALL_PASSES[dim]
    return {p: rng.random((h, w, pf.PASS_CHANNELS[p]) if pf.PASS_CHANNELS[p] > 1 else (h, w), dtype=np.float32)
            for p in names}


def test_layout_constants_match_the_code_they_describe():
    from clbox.engine.program import PASSES_2D, PASSES_3D
    from clbox.engine.render import _PASS_CHANNELS, DEFAULT_TILE
    from clbox.output.images import _STRIP_PIXELS

    assert pf.TILE == DEFAULT_TILE and pf.PASS_CHANNELS == _PASS_CHANNELS and pf.STRIP_PIXELS == _STRIP_PIXELS
    assert pf.ALL_PASSES[2] == PASSES_2D and pf.ALL_PASSES[3] == PASSES_3D


def test_adaptive_constants_match_the_rounds_buffers():
    from clbox.engine import adaptive

    assert pf.ADAPTIVE_SUMS == adaptive.SUMS and pf.ADAPTIVE_CHUNK == adaptive.CHUNK_SAMPLES
    assert pf.ADAPTIVE_WORDS == adaptive.SUMS + adaptive.MAX_BLOCKS + 4 + 2  # err, spread, keep, taken; 2 lists
    assert pf.ADAPTIVE_DATA == adaptive._DATA


def test_adaptive_sampling_state_is_in_the_estimate():
    W, H = 2560, 1440
    grid = pf.render_memory(W, H, 3, None, "exr")
    exr = pf.render_memory(W, H, 3, None, "exr", adaptive=True)
    assert grid.adaptive == 0 and exr.passes == grid.passes + ("samples",)  # an adaptive EXR has its samples pass
    data = 1 + 3 + 1 + 4 + 1 + 3 + 3  # Z N steps trap distance P albedo, on the device; trap's 4 on the host
    words = 24 + 1 + 6 + 10  # the rounds' words, counts, the display twice, the host's sums (beauty)
    assert exr.adaptive == ((W + 2) * (H + 2) * (words + data + 4) + (1 << 20) * data) * 4
    # released before the writer starts, and no grid tiles: the peak holds the larger
    assert exr.tiles == 0 and exr.peak == exr.engine + max(exr.writer, exr.adaptive)
    assert "adaptive sampling's state" in exr.describe() and "adaptive" not in grid.describe()
    png = pf.render_memory(W, H, 3, None, "png", adaptive=True)  # the picture: no data passes, no sums copy
    assert png.adaptive == (W + 2) * (H + 2) * (24 + 1 + 6) * 4
    assert pf.render_memory(W, H, 2, None, "exr", adaptive=True).adaptive == 0  # 2D has no adaptive sampling
    strip = pf.streamed_memory(W, H, 3, None, "exr", adaptive=True)  # a streamed still: a strip's state
    assert strip.adaptive == pf.adaptive_bytes(W, strip.rows, strip.passes) < exr.adaptive
    # a frame the grid renders in 6 GiB that adaptive sampling's state does not leave room for
    big = pf.render_memory(8000, 6000, 3, None, "exr", adaptive=True)
    pf.check_memory(pf.render_memory(8000, 6000, 3, None, "exr"), available=big.required - 1, what="grid.exr")
    with pytest.raises(NotEnoughMemory, match="adaptive sampling's state") as info:
        pf.check_memory(big, available=big.required - 1, what="adaptive.exr")
    w, h = map(int, str(info.value).split("--size ")[1].split()[0].split("x"))  # the size it names fits adaptively
    pf.check_memory(pf.render_memory(w, h, 3, None, "exr", adaptive=True), available=big.required - 1, what="x")


@pytest.mark.parametrize("fmt", ["exr", "png", "tif", "jpg"])
def test_estimate_grows_linearly_with_pixels(fmt):
    # beyond one tile and one strip, every term is linear in the pixel count
    a, b, c = (pf.render_memory(w, 1024, 3, None, fmt) for w in (2048, 4096, 8192))
    assert c.peak - b.peak == 2 * (b.peak - a.peak) > 0
    assert b.engine == 2 * a.engine and c.tiles == a.tiles
    assert a.peak == a.engine + a.tiles + a.writer < a.required


def test_estimate_terms():
    exr = pf.render_memory(2560, 1440, 3, None, ".exr")
    assert exr.passes == pf.ALL_PASSES[3] and exr.engine == 2560 * 1440 * 27 * 4
    assert exr.tiles == 2 * 1024 * 512 * 27 * 4
    png = pf.render_memory(2560, 1440, 3, None, "png")
    assert png.passes == ("RGBA",) and png.engine == 2560 * 1440 * 16
    assert pf.render_memory(2560, 1440, 3, None, "exr", tiled=True).engine == 2 * exr.engine
    assert pf.render_memory(640, 360, 2, None, "exr").passes == ("RGBA", "iterations")
    assert "2560x1440 EXR" in exr.describe() and "MiB" in exr.describe()
    with pytest.raises(ValueError):
        pf.render_memory(64, 64, 3, None, "gif")


def test_huge_exr_is_refused_with_the_numbers(monkeypatch):
    monkeypatch.setattr(pf, "available_memory", lambda: 6 * GiB)
    e = pf.render_memory(40000, 40000, 3, None, "exr")
    with pytest.raises(NotEnoughMemory) as info:
        pf.check_memory(e, what="huge.exr")
    msg = str(info.value)
    assert isinstance(info.value, ClboxError)
    assert msg.startswith("huge.exr: a 40000x40000 EXR render needs about ")
    assert pf.human(e.peak) in msg and pf.human(e.engine) in msg and "6.0 GiB" in msg
    assert "--size" in msg and "PNG" in msg and "--tiles does not help" in msg
    size = msg.split("--size ")[1].split()[0]  # the suggested size really fits
    w, h = map(int, size.split("x"))
    pf.check_memory(pf.render_memory(w, h, 3, None, "exr"), available=6 * GiB, what="x")
    assert w > 1000 and w == h


def test_a_still_with_noise_counts_adaptive_sampling(monkeypatch):
    # the still job passes the scene's render.noise on to the estimate it checks
    from clbox.jobs import still
    from clbox.scene.loader import load_scene

    seen = []
    monkeypatch.setattr(pf, "check_memory", lambda estimate, **kw: seen.append(estimate))
    scene = load_scene(ROOT / "animations" / "paper" / "fig3d.toml").replace(
        **{"render.width": 4000, "render.height": 3000})
    assert still._memory_plan(scene, "exr", None, False, None, "x.exr") is None
    assert still._memory_plan(scene.replace(**{"render.noise": 0.05}), "exr", None, False, None, "x.exr") is None
    grid, adaptive = seen
    assert grid.adaptive == 0 and "samples" not in grid.passes
    assert adaptive.adaptive == pf.adaptive_bytes(4000, 3000, adaptive.passes) and "samples" in adaptive.passes


def test_8k_png_fits_in_24_gib(monkeypatch):
    monkeypatch.setattr(pf, "available_memory", lambda: 24 * GiB)
    pf.check_memory(pf.render_memory(7680, 4320, 3, None, "png"), what="8k.png")


def test_tiled_still_is_told_to_drop_tiles():
    with pytest.raises(NotEnoughMemory, match="Drop --tiles"):
        pf.check_memory(pf.render_memory(20000, 20000, 3, None, "exr", tiled=True), available=8 * GiB, what="t.exr")


def test_rlimit_probe_in_a_limited_process():
    # a real child under a 3 GiB address-space limit refuses a frame this machine could otherwise hold
    limit = 3 * GiB
    code = textwrap.dedent("""
        from clbox.jobs.preflight import available_memory, check_memory, render_memory, NotEnoughMemory
        print(available_memory())
        try:
            check_memory(render_memory(40000, 40000, 3, None, "exr"), what="huge.exr")
        except NotEnoughMemory as err:
            print("refused:", err)
    """)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env, cwd=ROOT,
                         preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit)))
    assert out.returncode == 0, out.stderr
    available, refusal = out.stdout.splitlines()[:2]
    assert 0 < int(available) < limit
    assert refusal.startswith("refused: huge.exr: a 40000x40000 EXR render")


def test_available_memory_reads_every_probe(tmp_path, monkeypatch):
    (tmp_path / "meminfo").write_text("MemTotal: 100 kB\nMemAvailable:   8388608 kB\n")  # 8 GiB
    (tmp_path / "cgroup").write_text("0::/job/step\n")
    step = tmp_path / "cg" / "job" / "step"
    step.mkdir(parents=True)
    (step / "memory.max").write_text("max\n")
    (tmp_path / "cg" / "job" / "memory.max").write_text(f"{4 * GiB}\n")  # an ancestor's limit counts
    (tmp_path / "cg" / "job" / "memory.current").write_text(f"{1 * GiB}\n")
    (tmp_path / "status").write_text(f"VmSize:\t{512 * 1024} kB\n")
    monkeypatch.setattr(pf, "PROC_MEMINFO", str(tmp_path / "meminfo"))
    monkeypatch.setattr(pf, "PROC_CGROUP", str(tmp_path / "cgroup"))
    monkeypatch.setattr(pf, "PROC_STATUS", str(tmp_path / "status"))
    monkeypatch.setattr(pf, "CGROUP_ROOT", str(tmp_path / "cg"))
    monkeypatch.setattr(pf.resource, "getrlimit", lambda what: (pf.resource.RLIM_INFINITY,) * 2)
    assert pf.memory_limits() == {"MemAvailable": 8 * GiB, "cgroup memory.max": 3 * GiB}
    assert pf.available_memory() == 3 * GiB
    monkeypatch.setattr(pf.resource, "getrlimit", lambda what: (2 * GiB, 2 * GiB))
    assert pf.available_memory() == 2 * GiB - 512 * MiB
    monkeypatch.setattr(pf, "PROC_MEMINFO", str(tmp_path / "missing"))  # missing probes are skipped
    monkeypatch.setattr(pf, "PROC_CGROUP", str(tmp_path / "missing"))
    assert pf.memory_limits() == {"RLIMIT_AS": 2 * GiB - 512 * MiB}


def test_check_space_refuses_and_force_starts(tmp_path, monkeypatch):
    monkeypatch.setattr(pf, "free_space", lambda path: 512 * MiB)
    out = tmp_path / "out"
    with pytest.raises(NotEnoughSpace) as info:
        pf.check_space(out, 1200, int(1.6 * MiB), 40 * MiB, describe="1920x1080 EXR")
    msg = str(info.value)
    assert msg.startswith(f"{out}/ needs about 1.9 GiB for 1200 frames of 1920x1080 EXR (1.6 MiB each")
    assert "plus about 40.0 MiB of video" in msg and "512.0 MiB free" in msg and "--force" in msg
    report = pf.check_space(out, 1200, int(1.6 * MiB), 40 * MiB, force=True)
    assert report.forced and not report.fits and report.needed == 1200 * int(1.6 * MiB) + 40 * MiB
    assert pf.check_space(out, 10, MiB, free_bytes=100 * MiB).fits  # 10 MiB x 1.05 + 1 MiB
    assert pf.check_space(out, 10, MiB, free_bytes=12 * MiB).fits  # 11.5 MiB
    with pytest.raises(NotEnoughSpace):
        pf.check_space(out, 10, MiB, free_bytes=11 * MiB)
    assert pf.check_space(out, 0, MiB, free_bytes=0).fits  # nothing left to render


def test_free_space_probes_the_nearest_existing_folder(tmp_path, monkeypatch):
    seen = []

    def disk_usage(path):
        seen.append(Path(path))
        return SimpleNamespace(total=1000, used=877, free=123)

    monkeypatch.setattr(pf.shutil, "disk_usage", disk_usage)
    assert pf.free_space(tmp_path / "not" / "yet" / "made") == 123
    assert seen == [tmp_path]


def test_frame_bytes_is_the_real_file_size(tmp_path):
    from clbox.output import write_image

    meta = {"clbox_version": "test", "scene": {"name": "probe"}}
    for suffix, passes, bits in ((".exr", _passes(), None), (".png", {"RGBA": _passes()["RGBA"]}, 8),
                                 ("tif", {"RGBA": _passes()["RGBA"]}, 16)):
        size = pf.frame_bytes(passes, suffix, bits, meta)
        real = write_image(tmp_path / f"real.{suffix.lstrip('.')}", passes, meta, bits=bits)
        assert size == real.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["real.exr", "real.png", "real.tif"]


def test_video_bound():
    assert pf.video_bytes(0, 1920, 1080) == 0
    assert pf.video_bytes(100, 1920, 1080) == int(100 * 1920 * 1080 * 0.75) + MiB
    assert pf.video_bytes(10, 64, 64, "ffv1", deep=True) > pf.video_bytes(10, 64, 64, "ffv1")


def test_human():
    assert pf.human(512 * MiB) == "512.0 MiB" and pf.human(int(1.9 * GiB)) == "1.9 GiB"
    assert pf.human(2048) == "2.0 KiB" and pf.human(0) == "0.0 MiB"
