"""The public Python API: docs/api.md's examples run as they are written, and the package exports
exactly that surface, loaded lazily (``import clbox`` imports no NumPy, OpenCL or Dask)."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "api.md"
BLOCKS = re.findall(r"^## (.+?)\n.*?```python\n(.*?)```", DOC.read_text(), flags=re.S | re.M)


@pytest.fixture
def at_root_copy(tmp_path, monkeypatch):
    """The examples' working folder: the repository's animations/, and room for out/."""
    (tmp_path / "animations").symlink_to(ROOT / "animations")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_doc_has_examples():
    assert len(BLOCKS) >= 4


@pytest.mark.parametrize("title, code", BLOCKS, ids=[t for t, _ in BLOCKS])
def test_doc_example_runs(at_root_copy, title, code):
    exec(compile(code, f"{DOC}:{title}", "exec"), {"__name__": "doc_example"})


def test_the_exported_surface_is_lazy():
    code = ("import sys, clbox; heavy = [m for m in ('numpy', 'pyopencl', 'distributed') if m in sys.modules];"
            "assert not heavy, heavy; print(sorted(set(clbox.__all__)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    names = set(eval(out.stdout))
    assert names == {"__version__", "Frame", "Renderer", "Scene", "Settings", "animate", "explore", "load_animation",
                     "load_scene", "render", "verify"}
    import clbox

    for name in names:
        assert getattr(clbox, name) is not None
    with pytest.raises(AttributeError):
        clbox.nonexistent  # noqa: B018


def test_frame_save_is_what_clbox_render_writes(tmp_path):
    """The API's Frame.save and `clbox render` write the same bytes for the same scene."""
    from click.testing import CliRunner

    import clbox
    from clbox.cli import cli

    scene = ROOT / "animations" / "paper" / "fig3d.toml"
    frame = clbox.render(scene, {"render.width": 40, "render.height": 24})
    frame.save(tmp_path / "api.png")
    r = CliRunner().invoke(cli, ["render", str(scene), "--size", "40x24", "-o", str(tmp_path / "cli.png"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "api.png").read_bytes() == (tmp_path / "cli.png").read_bytes()


def test_a_scene_written_for_a_script(tmp_scene):
    """A scene file a script writes (on top of the shipped Fig. 3d preset) loads and renders; an error
    in it names the file, line and key."""
    import clbox
    from clbox.errors import ClboxError

    frame = clbox.render(tmp_scene("[render]\nwidth = 20\nheight = 10\n"))
    assert frame.rgba.shape == (10, 20, 4)
    bad = tmp_scene("[render]\nwidth = 20\nheight = -10\n", name="bad.toml")
    with pytest.raises(ClboxError, match=r"bad\.toml:4:1: render\.height must be >= 1, got -10"):
        clbox.load_scene(bad)
