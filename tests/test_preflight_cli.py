"""Space before time and frames larger than memory, through the commands: a poster that cannot be
held is refused with the numbers before anything renders (under a real address-space limit), and a
sequence that will not fit on its filesystem is refused before its first frame (--force starts it)."""
from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

from _support import tiny_animation
from click.testing import CliRunner

from clbox.cli import cli

ROOT = Path(__file__).resolve().parents[1]
GiB = 1 << 30


def _limit_address_space():
    resource.setrlimit(resource.RLIMIT_AS, (6 * GiB, 6 * GiB))


def test_a_poster_larger_than_memory_is_refused_with_numbers(tmp_path):
    # EXR, PNG and TIFF posters stream in strips (tests/test_streamed_still.py); a JPEG is encoded whole
    out = tmp_path / "huge.jpg"
    proc = subprocess.run([sys.executable, "-m", "clbox", "render", str(ROOT / "animations/paper/fig3d.toml"),
                           "-o", str(out), "--size", "40000x40000", "-q"], capture_output=True, text=True,
                          timeout=300, preexec_fn=_limit_address_space, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr and "Unable to allocate" not in proc.stderr
    assert f"error: {out}: a 40000x40000 JPEG render needs about " in proc.stderr
    assert "this process can use about" in proc.stderr and "--size" in proc.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_a_sequence_that_will_not_fit_is_refused_before_rendering(tmp_path, monkeypatch):
    from clbox.jobs import preflight

    monkeypatch.setattr(preflight, "free_space", lambda path: 3 << 20)  # a 3 MiB filesystem
    anim = tiny_animation(tmp_path, frames=40, size=(400, 300))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.%04d.exr"), "-q"])
    assert r.exit_code == 1, r.output
    assert f"error: {out}" in r.output and "needs about" in r.output and "for 40 frames of 400x300 EXR" in r.output
    assert "measured on a probe frame" in r.output and "--force to start anyway" in r.output
    assert not list(out.glob("f.*"))  # refused before the first frame
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.%04d.exr"), "-q", "--force",
                                 "--frames", "0-1"])
    assert r.exit_code == 0, r.output
    assert len(list(out.glob("f.*.exr"))) == 2


def test_running_out_of_memory_past_the_estimate_is_a_message_not_a_traceback(tmp_path, monkeypatch):
    import clbox.jobs.still as still

    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(still, "render_still", exhausted)
    r = CliRunner().invoke(cli, ["render", str(ROOT / "animations/paper/fig3d.toml"), "-o", str(tmp_path / "x.png"),
                                 "--size", "32x18", "-q"])
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert "error: out of memory" in r.output and "more than the memory preflight estimated" in r.output
    assert list(tmp_path.iterdir()) == []
