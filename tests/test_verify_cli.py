"""`clbox verify` (re-render frames and compare with the manifest), `--kernel` / CLBOX_KERNEL, and
`clbox bench` through the CLI."""
from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.jobs.verify import sample_indices

ROOT = Path(__file__).resolve().parents[1]
CUBE = ROOT / "animations" / "cube_rotation.toml"


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    out = tmp_path_factory.mktemp("seq")
    r = CliRunner().invoke(cli, ["animate", str(CUBE), "-o", str(out / "f.%04d.png"), "--size", "40x24",
                                 "--frames", "0-4", "-q"])
    assert r.exit_code == 0, r.output
    return out


def test_verify_reproduces_every_frame(sequence):
    r = CliRunner().invoke(cli, ["verify", str(sequence), "--all"])
    assert r.exit_code == 0, r.output
    assert r.output.count(": identical") == 5 and "all reproduce the manifest" in r.output


def test_verify_with_the_other_kernel_reports_same_pixels(sequence):
    r = CliRunner().invoke(cli, ["--kernel", "scalar", "verify", str(sequence), "--sample", "2"])
    assert r.exit_code == 0, r.output
    assert "same pixels from another kernel build" in r.output


def test_verify_detects_a_changed_frame(sequence, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(sequence, copy)
    frame = copy / "f.0002.png"
    data = bytearray(frame.read_bytes())
    data[len(data) // 2] ^= 0xFF
    frame.write_bytes(bytes(data))
    (copy / "f.0004.png").unlink()
    r = CliRunner().invoke(cli, ["verify", str(copy), "--all"])
    assert r.exit_code == 1
    assert "f.0002.png: DIFFERS: the file's checksum is not the manifest's" in r.output
    assert "f.0004.png: DIFFERS: the file is missing" in r.output
    assert "2 frame(s)" in r.output and "Traceback" not in r.output


def test_verify_needs_a_manifest(tmp_path):
    r = CliRunner().invoke(cli, ["verify", str(tmp_path)])
    assert r.exit_code == 1 and "has no manifest.json" in r.output


def test_sample_keeps_the_ends_and_is_seeded():
    idx = list(range(100))
    a, b = sample_indices(idx, 5, seed=1), sample_indices(idx, 5, seed=1)
    assert a == b and len(a) == 5 and a[0] == 0 and a[-1] == 99
    assert sample_indices(idx, 5, seed=2) != a
    assert sample_indices([3, 4], 10) == [3, 4] and sample_indices(idx, 1) == [0]


def test_kernel_option_is_checked():
    r = CliRunner().invoke(cli, ["--kernel", "simd", "devices"])
    assert r.exit_code == 2 and "simd" in r.output


def test_bench_json_row(tmp_path):
    r = CliRunner().invoke(cli, ["bench", "--quick", "--rows", "3b", "--repeats", "1", "--no-checks", "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    (row,) = data["rows"]
    assert row["key"] == "3b"
    for mode in ("packet", "scalar"):
        assert row[mode]["mpix_s"] > 0 and row[mode]["seconds"] > 0
    assert data["fma_peak_gflops"] > 0


def test_bench_fold_loop_alone_keeps_every_lane_live():
    from clbox.bench import FOLD_ALONE_ITERS, FOLD_FLOPS, SCENES, fold_loop_alone
    from clbox.engine import Renderer

    b = next(s for s in SCENES if s.key == "5a")
    r = fold_loop_alone(Renderer(kernel="packet"), b, peak=300.0, points=512, repeats=1)
    assert r["live_fraction"] == 1.0  # every point ran all the iterations: the loop was never idle
    assert r["iterations"] == FOLD_ALONE_ITERS and r["seconds"] > 0
    assert r["fold_gflops"] == pytest.approx(512 * FOLD_ALONE_ITERS * FOLD_FLOPS["fig5a"] / r["seconds"] / 1e9)
    assert r["fma_peak_fraction"] == pytest.approx(r["fold_gflops"] / 300.0)


def test_bench_animation_overhead_splits_kernel_and_host_time():
    from clbox.bench import animation_overhead

    r = animation_overhead(frames=3, size=(32, 18))
    assert r["rendered"] == 3 and r["kernel_s"] > 0 and r["host_s"] > 0
    assert abs(r["kernel_s"] + r["host_s"] - r["wall_s"]) < 1e-9 and 0 < r["host_fraction"] < 1


def test_lanes_option_picks_the_packet_width(tmp_path, monkeypatch):
    from clbox.config import Settings, SettingsError
    from clbox.engine import Renderer
    from clbox.output import read_image

    monkeypatch.setenv("CLBOX_LANES", "8")
    assert Renderer(kernel="packet", settings=Settings.from_env()).config().lanes == 8
    assert Renderer(kernel="packet").config().lanes != 8  # the library reads no environment
    outs = {}
    for lanes in ("16", "32"):
        out = tmp_path / f"l{lanes}.png"
        r = CliRunner().invoke(cli, ["--lanes", lanes, "render", str(ROOT / "animations/paper/fig3d.toml"),
                                     "--size", "24x16", "-o", str(out), "-q"])
        assert r.exit_code == 0, r.output
        outs[lanes] = read_image(out)["RGBA"]
    assert (outs["16"] == outs["32"]).all()  # the same pixels at any width
    monkeypatch.setenv("CLBOX_LANES", "12")
    with pytest.raises(SettingsError, match="CLBOX_LANES='12': expected 4, 8, 16 or 32"):
        Settings.from_env()
    r = CliRunner().invoke(cli, ["render", str(ROOT / "animations/paper/fig3d.toml"), "-o", str(tmp_path / "x.png")])
    assert r.exit_code == 1 and "error: CLBOX_LANES='12': expected 4, 8, 16 or 32" in r.output


@pytest.mark.parametrize("ext", ["exr", "tif", "png"])
def test_verify_reproduces_exr_tiff_and_png_with_no_warning(tmp_path, ext):
    """The writer's clock must not decide: an EXR/TIFF header has no time stamp, so the bytes of a
    fresh render are the manifest's; the EXR's Z pass (+inf on a miss) compares without a NumPy
    warning."""
    import subprocess
    import sys

    out = tmp_path / "seq"
    r = CliRunner().invoke(cli, ["animate", str(CUBE), "-o", str(out / f"f.%04d.{ext}"), "--size", "32x18",
                                 "--frames", "0-1", "-q"])
    assert r.exit_code == 0, r.output
    # a separate process with warnings made errors: a RuntimeWarning would fail it
    proc = subprocess.run([sys.executable, "-W", "error", "-m", "clbox", "verify", str(out), "--all"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.count(": identical\n") == 2, proc.stdout
    assert "Warning" not in proc.stderr, proc.stderr


def test_compare_passes_is_exact_and_nan_inf_aware():
    import numpy as np

    from clbox.jobs.verify import compare_passes

    z = np.array([[1.0, np.inf], [np.nan, 2.0]], np.float32)
    assert compare_passes({"Z": z}, {"Z": z.copy()}) == (True, 0.0)
    moved = z.copy()
    moved[0, 0] = 1.5
    assert compare_passes({"Z": z}, {"Z": moved}) == (False, 0.5)
    lost = z.copy()
    lost[0, 1] = 3.0  # a miss became a hit
    assert compare_passes({"Z": z}, {"Z": lost}) == (False, float("inf"))
    assert compare_passes({"Z": z}, {"Z": z, "N": z})[0] is False


def test_verify_of_a_file_with_an_old_time_stamp_is_a_reproduction(tmp_path):
    """A frame written before the header lost its DateTime has other bytes but the same pixels and
    provenance: reproduced, and said so."""
    import OpenImageIO as oiio

    from clbox.output import file_checksum

    out = tmp_path / "seq"
    r = CliRunner().invoke(cli, ["animate", str(CUBE), "-o", str(out / "f.%04d.tif"), "--size", "32x18",
                                 "--frames", "1", "-q"])
    assert r.exit_code == 0, r.output
    tif = out / "f.0001.tif"
    buf = oiio.ImageBuf(str(tif))  # stamped as OIIO does by default
    buf.specmod().attribute("DateTime", "2026:01:01 00:00:00")
    assert buf.write(str(tmp_path / "stamped.tif"))
    (tmp_path / "stamped.tif").replace(tif)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["frames"]["1"]["sha256"] = file_checksum(tif)
    (out / "manifest.json").write_text(json.dumps(manifest))
    r = CliRunner().invoke(cli, ["verify", str(out), "--all"])
    assert r.exit_code == 0, r.output
    assert "identical (same pixels and provenance; the file's bytes differ" in r.output
