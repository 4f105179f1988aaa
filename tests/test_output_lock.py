"""One job per output folder (the folder's lease lock wired into `clbox animate` and `clbox render`):
a second job on a locked folder exits at once naming the holder and writes nothing; --wait waits and
then resumes; a killed holder's lock is taken over with a note. The lock itself: tests/test_lock.py."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _support import tiny_animation
from click.testing import CliRunner

from clbox.cli import cli

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _start(anim: Path, out: Path, *extra: str, sleep: str = "sleep:1:6") -> subprocess.Popen:
    """A `clbox animate` in its own process whose frame 1 takes 6 s (the farm's fault hook), so it
    holds the folder's lock for a while."""
    env = {**os.environ, "CLBOX_FARM_FAULT": sleep, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "clbox", "animate", str(anim), "-o", str(out / "f.%04d.png"),
                             "-q", *extra], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _await_lock(out: Path, proc: subprocess.Popen, timeout: float = 60) -> None:
    deadline = time.time() + timeout
    while not (out / ".clbox.lock").exists():
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline, "the first job never took the lock"
        time.sleep(0.05)


def _hashes(out: Path) -> dict:
    return {k: v["hash"] for k, v in json.loads((out / "manifest.json").read_text())["frames"].items()}


@pytest.mark.parametrize("other", [["--set", "fractal.scale=-2.2"], []], ids=["different", "same"])
def test_a_second_job_on_a_locked_folder_exits_naming_the_holder(tmp_path, other):
    anim = tiny_animation(tmp_path, frames=4)
    out = tmp_path / "out"
    first = _start(anim, out)
    try:
        _await_lock(out, first)
        r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.%04d.png"), "-q", *other])
        assert r.exit_code == 4, r.output
        assert f"{out}/ is being rendered by host " in r.output and f"pid {first.pid}" in r.output
        assert "--wait to wait for it" in r.output and "Traceback" not in r.output
    finally:
        stdout, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stderr
    # the folder holds the first job's frames only
    solo = tmp_path / "solo"
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(solo / "f.%04d.png"), "-q"])
    assert r.exit_code == 0, r.output
    assert _hashes(out) == _hashes(solo) and len(_hashes(out)) == 4
    assert not (out / ".clbox.lock").exists()


def test_wait_then_resume_renders_only_what_is_missing(tmp_path):
    anim = tiny_animation(tmp_path, frames=4)
    out = tmp_path / "out"
    first = _start(anim, out, "--frames", "0-1")
    try:
        _await_lock(out, first)
        r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.%04d.png"), "-q", "--wait"])
    finally:
        first.communicate(timeout=120)
    assert first.returncode == 0
    assert r.exit_code == 0, r.output
    assert "waiting for the lock (host " in r.output
    assert "2 rendered, 2 skipped" in r.output  # frames 0-1 were the first job's
    assert len(_hashes(out)) == 4


def test_a_killed_holders_lock_is_taken_over(tmp_path):
    anim = tiny_animation(tmp_path, frames=3)
    out = tmp_path / "out"
    first = _start(anim, out, sleep="sleep:1:60")
    _await_lock(out, first)
    os.kill(first.pid, signal.SIGKILL)
    first.wait(timeout=30)
    assert (out / ".clbox.lock").exists()  # left behind by kill -9
    t0 = time.monotonic()
    r = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(out / "f.%04d.png"), "-q"])
    assert r.exit_code == 0, r.output
    assert time.monotonic() - t0 < 25  # a dead pid on this host is seen at once, not after the lease
    assert "note: took over the lock of host" in r.output and f"pid {first.pid}" in r.output
    assert len(_hashes(out)) == 3


def test_a_still_locks_its_own_file(tmp_path):
    scene = ROOT / "animations" / "paper" / "fig3a.toml"
    out = tmp_path / "pic.png"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from pathlib import Path; from clbox.jobs.lock import OutputLock\n"
        "l = OutputLock(Path(sys.argv[1]), kind='file', job='j', command='holder').acquire()\n"
        "print('held', flush=True); time.sleep(30)"), str(out)], env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        r = CliRunner().invoke(cli, ["render", str(scene), "--size", "16x16", "-o", str(out), "-q"])
        assert r.exit_code == 4 and f"{out} is being rendered by host" in r.output, r.output
        assert not out.exists()
        other = tmp_path / "other.png"  # another file in the same folder is not locked
        r = CliRunner().invoke(cli, ["render", str(scene), "--size", "16x16", "-o", str(other), "-q"])
        assert r.exit_code == 0 and other.exists(), r.output
    finally:
        holder.kill()
        holder.wait()
