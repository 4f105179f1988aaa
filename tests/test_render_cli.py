"""`clbox render`: provenance round trip, formats, and bad input that leaves nothing behind."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from clbox.cli import cli
from clbox.output import read_image, read_metadata

PAPER = Path(__file__).resolve().parents[1] / "animations" / "paper"
SMALL = ["--size", "40x24"]


def _render(*args):
    return CliRunner().invoke(cli, ["render", *args])


@pytest.mark.parametrize("scene", ["fig3b.toml", "fig3d.toml", "fig5a.toml"])
def test_metadata_round_trip(tmp_path, scene):
    first = tmp_path / "a.exr"
    res = _render(str(PAPER / scene), "-o", str(first), *SMALL, "--set", "render.max_steps=200", "-q")
    assert res.exit_code == 0, res.output
    meta = read_metadata(first)
    assert meta["scene"]["render"]["width"] == 40 and meta["scene"]["render"]["max_steps"] == 200
    assert len(meta["kernel_hash"]) == 64 and meta["clbox_version"]
    again = tmp_path / "b.exr"
    res = _render("--from", str(first), "-o", str(again), "-q")
    assert res.exit_code == 0, res.output
    a, b = read_image(first), read_image(again)
    assert set(a) == set(b)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert read_metadata(again)["scene"] == meta["scene"]


def test_from_with_override_changes_the_frame(tmp_path):
    first = tmp_path / "a.png"
    assert _render(str(PAPER / "fig3a.toml"), "-o", str(first), *SMALL, "-q").exit_code == 0
    second = tmp_path / "b.png"
    res = _render("--from", str(first), "-o", str(second), "--set", "fractal.scale=-1.6", "-q")
    assert res.exit_code == 0, res.output
    assert read_metadata(second)["scene"]["fractal"]["scale"] == -1.6
    assert not np.array_equal(read_image(first)["RGBA"], read_image(second)["RGBA"])


@pytest.mark.parametrize("ext", [".png", ".tif", ".jpg", ".exr"])
def test_formats(tmp_path, ext):
    out = tmp_path / f"f{ext}"
    res = _render(str(PAPER / "fig3b.toml"), "-o", str(out), *SMALL, "-q")
    assert res.exit_code == 0, res.output
    img = read_image(out)["RGBA"]
    assert img.shape == (24, 40, 4) and np.isfinite(img).all()
    assert read_metadata(out)["scene"]["name"] == "fig3b"


def test_exr_has_all_passes(tmp_path):
    out = tmp_path / "f.exr"
    assert _render(str(PAPER / "fig3c.toml"), "-o", str(out), *SMALL, "-q").exit_code == 0
    p = read_image(out)
    assert set(p) >= {"RGBA", "Z", "N", "steps", "trap"}
    hit = np.isfinite(p["Z"])
    assert hit.any() and np.allclose(np.linalg.norm(p["N"][hit], axis=-1), 1, atol=1e-3)


BAD = [
    (["missing.toml"], "missing.toml"),
    (["{paper}/fig3b.toml", "--size", "0x10"], "--size"),
    (["{paper}/fig3b.toml", "--set", "render.widht=10"], "did you mean render.width?"),
    (["{paper}/fig3b.toml", "--set", "fractal.iterations=nan"], "fractal.iterations"),
    (["{paper}/fig3b.toml", "-o", "{tmp}/no/such/folder/x.gif"], ".gif"),
    (["{paper}/fig3b.toml", "--set", "fractal.shape=cube(-1)"], "h must be > 0"),
    (["--from", "{tmp}/nothing.exr"], "nothing.exr"),
]


@pytest.mark.parametrize("args,needle", BAD)
def test_bad_input_is_a_message_and_leaves_nothing(tmp_path, args, needle):
    out = tmp_path / "out"
    out.mkdir()
    args = [a.format(paper=PAPER, tmp=tmp_path) for a in args]
    if "-o" not in args:
        args += ["-o", str(out / "x.png")]
    res = _render(*args, "-q")
    assert res.exit_code != 0
    assert needle in res.output
    assert "Traceback" not in res.output
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("cmd", [
    ["render", "animations/paper/fig3c.toml", "--size", "16x9", "-o", "{out}/a/b.gif"],
    ["render", "animations/paper/fig3c.toml", "--size", "16x9", "-o", "{out}/a/b.jpg", "--bits", "16"],
    ["animate", "animations/cube_rotation.toml", "--size", "16x9", "-o", "{out}/a/f.%04d.gif", "-q"],
])
def test_an_unwritable_format_fails_before_any_folder_or_render(tmp_path, cmd):
    root = Path(__file__).resolve().parents[1]
    args = [a.format(out=tmp_path / "o") if "{out}" in a else (str(root / a) if a.startswith("animations/") else a)
            for a in cmd]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 1 and "error:" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists()


def test_unusable_output_names_are_usage_errors(tmp_path):
    """A NUL in a path or a billion-digit frame number: a clear error, no traceback (found by the file
    fuzzer)."""
    from click.testing import CliRunner

    from clbox.cli import cli

    r = CliRunner().invoke(cli, ["render", str(PAPER / "fig3a.toml"), "-o", "x\x00.png"])
    assert r.exit_code == 2 and "a file name cannot contain a NUL character" in r.output
    r = CliRunner().invoke(cli, ["animate", str(PAPER.parent / "square_rotation_2d.toml"), "--frames", "0",
                                 "-o", str(tmp_path / "f.%0999999999d.png")])
    assert r.exit_code == 1 and "a frame number at most 99 digits wide" in r.output
    assert not list(tmp_path.iterdir())
