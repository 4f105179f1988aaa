"""Reliability, faults: clbox never loses a finished frame, never leaves a corrupt one, and a resumed
job gives the same bytes as an uninterrupted one.

* kill -9: `python -m clbox animate` is killed at random moments (startup, rendering, writing) several
  times, then resumed to completion. While it runs and after every kill, every file under a final
  frame name decodes and carries its frame's metadata, and the manifest, whenever it exists, is
  valid JSON whose checksums match the files. The final sequence is byte-identical to an
  uninterrupted render: PNG frames carry no timing in their metadata (the scene, version, kernel
  hash, frame hash and fps only), so comparing file bytes is right and stronger than comparing
  pixels; the manifest must match apart from each frame's "seconds".
* An output folder that cannot be written: EACCES, ENOSPC and EROFS injected in-process (tests run
  as root, where chmod does not stop writes), and for real on a read-only / tiny tmpfs mounted in a
  private mount namespace (unshare -m; skipped where the sandbox forbids it). Each time: a clear
  error (exit 1, no traceback), the frames already written stay intact, no temporary file is left,
  and re-running after the fix completes the job with the same bytes.
* A truncated, corrupted or deleted frame (and a corrupt manifest) found on resume is detected by its
  checksum and re-rendered.
* An OpenCL build failure (generated source made invalid through Runtime.build) gives a clear
  message and the source saved to a file whose path is printed.
* Stale temporaries of a killed run (frames' and the manifest's) are removed on resume.
* A disk that fills while a frame is encoded never leaves a truncated file under a final name.
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from clbox.cli import cli

ROOT = Path(__file__).resolve().parents[1]
ANIM = ROOT / "animations" / "cube_rotation.toml"  # 3D, Figure 3d's scene with a turning cube
FRAME = re.compile(r"frame\.(\d{4})\.png\Z")


def _env() -> dict:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)}
    env.pop("CLBOX_DEVICE", None)
    return env


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def frames_in(folder: Path) -> dict[int, Path]:
    if not folder.is_dir():
        return {}
    return {int(m.group(1)): p for p in folder.iterdir() if (m := FRAME.match(p.name))}


def manifest_without_timing(folder: Path) -> dict:
    data = json.loads((folder / "manifest.json").read_text())
    for entry in data["frames"].values():
        entry.pop("seconds", None)
    return data


def check_consistent(folder: Path, size: tuple[int, int]) -> int:
    """Every final-named frame decodes and is the frame it says; a manifest is valid JSON whose
    checksums match the files it lists. Returns the number of complete frames."""
    from clbox.output import read_image, read_metadata

    found = frames_in(folder)
    for index, path in found.items():
        rgba = read_image(path)["RGBA"]  # raises on a truncated or torn file
        meta = read_metadata(path)
        assert rgba.shape == (size[1], size[0], 4), f"{path.name}: {rgba.shape}"
        assert meta["frame"] == index, f"{path.name} carries frame {meta.get('frame')}"
    manifest = folder / "manifest.json"
    if manifest.exists():
        data = json.loads(manifest.read_text())  # never corrupt: raises on a torn write
        assert data["version"] == 1 and isinstance(data["frames"], dict)
        for entry in data["frames"].values():
            path = folder / entry["file"]
            if path.exists():
                assert sha(path) == entry["sha256"], f"manifest checksum of {entry['file']} does not match"
    return len(found)


def stale_temporaries(folder: Path) -> list[str]:
    return [p.name for p in folder.glob(".*") if ".tmp" in p.name]


def animate_cmd(out: Path, frames: str, size: str) -> list[str]:
    return [sys.executable, "-m", "clbox", "animate", str(ANIM), "--frames", frames, "--size", size, "-q",
            "-o", str(out / "frame.%04d.png")]


# ---------------------------------------------------------------------------------------------
# kill -9 at random moments, then resume

KILL_SIZE, KILL_FRAMES, KILL_CYCLES = (96, 54), "0-11", 8


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted render of the kill test's job in a fresh process (the first also warms the
    kernel caches), rendered twice: the second run's wall time, with warm caches, scales the kill
    delays, and its bytes must equal the first's (the same job in another process, the same bytes)."""
    base = tmp_path_factory.mktemp("reference")
    runs = []
    for name in ("seq", "again"):
        t0 = time.monotonic()
        r = subprocess.run(animate_cmd(base / name, KILL_FRAMES, "%dx%d" % KILL_SIZE), env=_env(),
                           capture_output=True, text=True, timeout=600, cwd=base)
        assert r.returncode == 0, r.stderr[-3000:]
        runs.append(time.monotonic() - t0)
    ref = base / "seq"
    assert sorted(frames_in(ref)) == list(range(12))
    assert _frames_bytes(base / "again") == _frames_bytes(ref), "two processes rendered different bytes"
    return ref, runs[1]


def _run_and_kill(cmd, out: Path, err, *, delay: float | None = None, new_frames: int | None = None) -> tuple[bool, int, int]:
    """Start the job and SIGKILL it either `delay` seconds after it starts (a kill anywhere: imports,
    the build, a frame, a write) or as soon as `new_frames` more frames than it started with are
    on disk (a kill that lands mid-sequence whatever this machine's speed: wall-clock delays alone
    land mostly in the start-up, which is most of this small job's time and varies with load).
    Consistency is checked throughout. Returns (killed while running, polls, exit status)."""
    start = len(frames_in(out))
    p = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=err, cwd=out.parent)
    deadline = time.monotonic() + (delay if delay is not None else 600)
    polls = 0
    while time.monotonic() < deadline and p.poll() is None:
        check_consistent(out, KILL_SIZE)  # nothing is ever visible half-written
        polls += 1
        if new_frames is not None and len(frames_in(out)) >= start + new_frames:
            break
        time.sleep(0.002 if new_frames is not None else 0.01)
    killed = p.poll() is None
    if killed:
        os.kill(p.pid, signal.SIGKILL)
    p.wait(timeout=60)
    return killed, polls, p.returncode


def test_kill_9_at_random_moments_then_resume(tmp_path, reference):
    ref, ref_seconds = reference
    out = tmp_path / "seq"
    rng = random.Random(20240607)
    cmd = animate_cmd(out, KILL_FRAMES, "%dx%d" % KILL_SIZE)
    progress, killed_running, polls = [], 0, 0
    for cycle in range(KILL_CYCLES):
        with open(tmp_path / f"stderr.{cycle}", "w") as err:
            if cycle % 2:  # 1-2 more frames, then kill: mid-sequence, possibly mid-write of the next
                killed, n, rc = _run_and_kill(cmd, out, err, new_frames=rng.randint(1, 2))
            else:  # a random moment, mostly in the start-up and the first frame
                killed, n, rc = _run_and_kill(cmd, out, err, delay=rng.uniform(0.1, 0.9) * ref_seconds)
        stderr = (tmp_path / f"stderr.{cycle}").read_text()
        assert rc in (0, -signal.SIGKILL) and "Traceback" not in stderr, stderr[-3000:]
        killed_running += killed
        polls += n
        progress.append(check_consistent(out, KILL_SIZE))
    assert killed_running >= 3, f"only {killed_running} kills landed while the job ran ({progress})"
    assert any(0 < n < 12 for n in progress), f"no kill landed mid-sequence: {progress}"
    # resume to completion
    r = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    assert check_consistent(out, KILL_SIZE) == 12
    got, want = frames_in(out), frames_in(ref)
    assert sorted(got) == sorted(want)
    for i in want:
        assert got[i].read_bytes() == want[i].read_bytes(), f"frame {i} differs from the uninterrupted render"
    assert manifest_without_timing(out) == manifest_without_timing(ref)
    assert stale_temporaries(out) == []
    print(f"\nkill -9: {killed_running} of {KILL_CYCLES} runs killed while running; frames complete after "
          f"each: {progress}; {polls} consistency polls")


def test_a_complete_sequence_is_not_rendered_again(tmp_path, reference):
    ref, _ = reference
    out = tmp_path / "seq"
    shutil.copytree(ref, out)
    before = {i: p.stat().st_mtime_ns for i, p in frames_in(out).items()}
    r = subprocess.run(animate_cmd(out, KILL_FRAMES, "%dx%d" % KILL_SIZE), env=_env(), capture_output=True,
                       text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0 and "0 rendered, 12 skipped" in r.stderr, r.stderr[-2000:]
    assert {i: p.stat().st_mtime_ns for i, p in frames_in(out).items()} == before


# ---------------------------------------------------------------------------------------------
# in-process jobs (CliRunner): unwritable folders, corrupt frames, build failures

SMALL = (48, 27)


def animate(out: Path, frames: str, *extra: str):
    return CliRunner().invoke(cli, ["animate", str(ANIM), "--frames", frames, "--size", "%dx%d" % SMALL, "-q",
                                    "-o", str(out / "frame.%04d.png"), *extra])


def clean_exit(result) -> str:
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        f"{type(result.exception).__name__}: {result.exception}"
    assert "Traceback" not in result.output
    return result.output


@pytest.fixture(scope="module")
def small_reference(tmp_path_factory):
    ref = tmp_path_factory.mktemp("small") / "seq"
    r = animate(ref, "0-7")
    assert r.exit_code == 0, r.output
    return ref


def _frames_bytes(folder: Path) -> dict[int, bytes]:
    return {i: p.read_bytes() for i, p in frames_in(folder).items()}


def _boom(code: int, name: str):
    return OSError(code, os.strerror(code), name)


def _fail_mkstemp(monkeypatch, code):
    import tempfile

    real = tempfile.mkstemp

    def mkstemp(*a, **kw):
        prefix = kw.get("prefix") or (a[1] if len(a) > 1 else "")
        m = re.match(r"\.frame\.(\d{4})\.tmp-", prefix or "")
        if m and int(m.group(1)) >= 4:
            raise _boom(code, kw.get("dir", "?"))
        return real(*a, **kw)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)


def _fail_midwrite(monkeypatch, code):
    """The temporary file is half written, then the disk is full."""
    from clbox.output import images

    real = images._write_pixels

    def write(tmp, spec, pixels):
        if re.match(r"\.frame\.(\d{4})", tmp.name) and int(tmp.name[7:11]) >= 4:
            real(tmp, spec, pixels)
            data = tmp.read_bytes()
            tmp.write_bytes(data[: len(data) // 2])
            raise _boom(code, str(tmp))
        return real(tmp, spec, pixels)

    monkeypatch.setattr(images, "_write_pixels", write)


def _fail_replace(monkeypatch, code):
    real = os.replace

    def replace(src, dst, *a, **kw):
        m = FRAME.search(str(dst))
        if m and int(m.group(1)) >= 4:
            raise _boom(code, str(dst))
        return real(src, dst, *a, **kw)

    monkeypatch.setattr(os, "replace", replace)


def _fail_manifest(monkeypatch, code):
    import tempfile

    real = tempfile.mkstemp
    calls = {"n": 0}

    def mkstemp(*a, **kw):
        if (kw.get("prefix") or "").startswith(".manifest."):
            calls["n"] += 1
            if calls["n"] > 1:  # the first manifest save (frame 4's) works, the next fails
                raise _boom(code, kw.get("dir", "?"))
        return real(*a, **kw)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)


FAULTS = {
    "eacces-creating-the-frame": (_fail_mkstemp, errno.EACCES, ("frame.0004.png", "Permission denied")),
    "enospc-half-written": (_fail_midwrite, errno.ENOSPC, ("frame.0004.png", "disk full")),
    "erofs-publishing-the-frame": (_fail_replace, errno.EROFS, ("frame.0004.png", "Read-only file system")),
    "enospc-writing-the-manifest": (_fail_manifest, errno.ENOSPC, ("manifest.json", "No space left")),
}


@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_unwritable_output_then_fixed(tmp_path, monkeypatch, small_reference, fault):
    inject, code, expect = FAULTS[fault]
    out = tmp_path / "seq"
    assert animate(out, "0-3").exit_code == 0
    first = _frames_bytes(out)
    with monkeypatch.context() as m:
        inject(m, code)
        r = animate(out, "0-7")
    text = clean_exit(r)
    assert r.exit_code == 1, text
    for e in expect:
        assert e in text, f"{e!r} not in {text!r}"
    now = _frames_bytes(out)
    assert {i: now[i] for i in first} == first, "a finished frame was changed or lost"
    assert stale_temporaries(out) == [], "a temporary file was left behind"
    check_consistent(out, SMALL)
    assert set(json.loads((out / "manifest.json").read_text())["frames"]) >= {"0", "1", "2", "3"}
    # the fix: the same command completes the job, with the uninterrupted bytes
    r = animate(out, "0-7")
    assert r.exit_code == 0, r.output
    assert _frames_bytes(out) == _frames_bytes(small_reference)
    assert manifest_without_timing(out)["frames"] == manifest_without_timing(small_reference)["frames"]


def test_truncated_corrupt_and_missing_frames_are_rendered_again(tmp_path, small_reference):
    out = tmp_path / "seq"
    shutil.copytree(small_reference, out)
    f = frames_in(out)
    f[2].write_bytes(f[2].read_bytes()[:500])  # truncated
    data = bytearray(f[5].read_bytes())
    data[len(data) // 2] ^= 0x55  # one flipped byte, same size
    f[5].write_bytes(bytes(data))
    f[6].unlink()  # missing
    r = CliRunner().invoke(cli, ["animate", str(ANIM), "--frames", "0-7", "--size", "%dx%d" % SMALL,
                                 "-o", str(out / "frame.%04d.png"), "-q"])
    assert r.exit_code == 0, r.output
    assert "3 rendered, 5 skipped" in r.output
    assert _frames_bytes(out) == _frames_bytes(small_reference)


def test_a_corrupt_manifest_is_kept_aside_and_every_frame_is_checked(tmp_path, small_reference):
    out = tmp_path / "seq"
    shutil.copytree(small_reference, out)
    (out / "manifest.json").write_text('{"version": 1, "frames": {"0": ')  # a torn write
    r = animate(out, "0-7")
    assert r.exit_code == 0, r.output
    assert (out / "manifest.json.corrupt").exists()
    assert _frames_bytes(out) == _frames_bytes(small_reference)
    assert manifest_without_timing(out)["frames"] == manifest_without_timing(small_reference)["frames"]


def test_stale_frame_temporaries_are_removed(tmp_path, small_reference):
    out = tmp_path / "seq"
    shutil.copytree(small_reference, out)
    (out / ".frame.0003.tmp-abc123.png").write_bytes(b"\x89PNG half")  # a kill mid-write
    assert animate(out, "0-7").exit_code == 0
    assert stale_temporaries(out) == []


def test_stale_manifest_temporaries_are_removed(tmp_path, small_reference):
    out = tmp_path / "seq"
    shutil.copytree(small_reference, out)
    (out / ".manifest.k3j2h1.tmp").write_text('{"version": 1, "fra')
    assert animate(out, "0-7").exit_code == 0
    assert stale_temporaries(out) == []


def test_frames_honour_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        out = tmp_path / "seq"
        assert animate(out, "0").exit_code == 0
    finally:
        os.umask(old)
    for p in (out / "frame.0000.png", out / "manifest.json"):
        assert p.stat().st_mode & 0o777 == 0o644, f"{p.name}: {oct(p.stat().st_mode & 0o777)}"


# ---------------------------------------------------------------------------------------------
# a real read-only / full filesystem (a tmpfs in a private mount namespace)

_NS_SCRIPT = r'''
import hashlib, json, subprocess, sys
from pathlib import Path
from click.testing import CliRunner
from clbox.cli import cli
out, anim, sizes = Path(sys.argv[1]), sys.argv[2], [int(s) for s in sys.argv[3].split(",")]

def sh(*cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    return r.returncode, r.stderr.strip()

def animate(frames, *extra):
    r = CliRunner().invoke(cli, ["animate", anim, "--frames", frames, "--size", "48x27", "-q",
                                 "-o", str(out / "frame.%04d.png"), *extra])
    exc = None if r.exception is None or isinstance(r.exception, SystemExit) else repr(r.exception)
    return {"rc": r.exit_code, "output": r.output[-3000:], "exception": exc}

def state():
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(out.iterdir()) if p.is_file()}

def skip(why):
    print(json.dumps({"skip": why})); sys.exit(0)

rc, err = sh("mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(out))
if rc:
    skip("cannot mount a tmpfs: " + err)
rep = {"first": animate("0-3")}
rep["after_first"] = state()
rc, err = sh("mount", "-o", "remount,ro", str(out))
if rc:
    skip("cannot remount the tmpfs read-only: " + err)
rep["readonly"] = animate("0-5")
rep["after_readonly"] = state()
sh("mount", "-o", "remount,rw", str(out))
rep["fixed"] = animate("0-5")
rep["after_fixed"] = state()
rep["full"] = []
for kb in sizes:  # a fresh tmpfs of kb KiB holds the first frames only
    sh("umount", str(out))
    sh("mount", "-t", "tmpfs", "-o", "size=%dk" % kb, "tmpfs", str(out))
    run = {"kb": kb, "refused": animate("0-5")}  # space before time: measured, refused with numbers
    run["after_refused"] = state()
    run["run"] = animate("0-5", "--force")  # started anyway: the disk fills mid-job
    run["after"] = state()
    sh("mount", "-o", "remount,size=4m", str(out))
    run["grown"] = animate("0-5")
    run["after_grown"] = state()
    rep["full"].append(run)
print(json.dumps(rep))
'''
FULL_SIZES_KB = (16, 20, 24, 28, 32, 36, 40)


@pytest.fixture(scope="module")
def namespace_report(tmp_path_factory):
    """Runs the read-only and full-disk scenarios on a real tmpfs inside `unshare -m` (one process)."""
    if shutil.which("unshare") is None or shutil.which("mount") is None:
        pytest.skip("no unshare/mount in this environment")
    probe = subprocess.run(["unshare", "-m", "--propagation", "private", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"unshare -m is not permitted here: {probe.stderr.strip()}")
    tmp = tmp_path_factory.mktemp("ns")
    (tmp / "mnt").mkdir()
    (tmp / "ns.py").write_text(_NS_SCRIPT)
    r = subprocess.run(["unshare", "-m", "--propagation", "private", sys.executable, str(tmp / "ns.py"),
                        str(tmp / "mnt"), str(ANIM), ",".join(map(str, FULL_SIZES_KB))],
                       capture_output=True, text=True, timeout=900, env=_env(), cwd=tmp)
    assert r.returncode == 0, r.stderr[-3000:]
    rep = json.loads(r.stdout.strip().splitlines()[-1])
    if "skip" in rep:
        pytest.skip(rep["skip"])
    return rep


def _frames_of(state: dict) -> dict:
    return {k: v for k, v in state.items() if FRAME.match(k)}


def _ref_hashes(folder: Path) -> dict:
    return {p.name: sha(p) for p in frames_in(folder).values() if int(FRAME.match(p.name).group(1)) <= 5}


def _clean(run: dict) -> str:
    assert run["exception"] is None and "Traceback" not in run["output"], run
    return run["output"]


def test_read_only_filesystem(namespace_report, small_reference):
    rep, ref = namespace_report, _ref_hashes(small_reference)
    assert rep["first"]["rc"] == 0, rep["first"]
    text = _clean(rep["readonly"])
    assert rep["readonly"]["rc"] == 1, rep["readonly"]
    # the folder's lock cannot be taken there: the job stops before it renders, naming the folder
    assert "cannot lock " in text and "mnt/: Read-only file system" in text, text
    assert rep["after_readonly"] == rep["after_first"], "the read-only run changed the folder"
    assert _frames_of(rep["after_first"]) == {k: ref[k] for k in _frames_of(rep["after_first"])}
    assert rep["fixed"]["rc"] == 0, rep["fixed"]
    assert _frames_of(rep["after_fixed"]) == ref


def test_a_job_that_will_not_fit_is_refused_before_it_starts(namespace_report):
    """On a real tiny filesystem: the frames are measured on a probe and the job refused with the
    numbers, before any frame is written."""
    for run in namespace_report["full"]:
        where = f"tmpfs of {run['kb']} KiB"
        text = _clean(run["refused"])
        assert run["refused"]["rc"] == 1, (where, run["refused"])
        assert "needs about" in text and "for 6 frames of 48x27 PNG" in text, (where, text)
        assert "measured on a probe frame" in text and "--force to start anyway" in text, (where, text)
        assert not _frames_of(run["after_refused"]), (where, run["after_refused"])


def test_full_filesystem_gives_a_clear_error_and_growing_it_completes_the_job(namespace_report, small_reference):
    ref = _ref_hashes(small_reference)
    for run in namespace_report["full"]:
        where = f"tmpfs of {run['kb']} KiB"
        text = _clean(run["run"])
        assert run["run"]["rc"] == 1, (where, run["run"])
        assert "disk full" in text or "No space left" in text, (where, text)
        assert not [k for k in run["after"] if k.startswith(".frame.")], (where, "a temporary was left", run["after"])
        assert len(_frames_of(run["after"])) < 6, where
        assert run["grown"]["rc"] == 0, (where, run["grown"])
        assert _frames_of(run["after_grown"]) == ref, where


def test_full_filesystem_never_publishes_a_corrupt_frame(namespace_report, small_reference):
    ref = _ref_hashes(small_reference)
    corrupt = []
    for run in namespace_report["full"]:
        for name, digest in _frames_of(run["after"]).items():
            if digest != ref[name]:
                corrupt.append(f"{name} on a {run['kb']} KiB disk")
    assert not corrupt, "incomplete frames under their final names: " + ", ".join(corrupt)


# ---------------------------------------------------------------------------------------------
# an OpenCL build failure

BAD_LINE = "int clbox_injected_build_failure = ;  /* injected by test_reliability_faults */\n"


@pytest.fixture
def broken_build(monkeypatch, tmp_path):
    import tempfile

    from clbox.runtime.device import Runtime

    real = Runtime.build

    def build(self, source, options=(), *, save_as="kernel"):
        return real(self, source + BAD_LINE, options, save_as=save_as)

    monkeypatch.setattr(Runtime, "build", build)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()


def _saved_source(text: str) -> Path:
    m = re.search(r"Source saved to (\S+\.cl)", text)
    assert m, f"no saved source path in:\n{text}"
    path = Path(m.group(1))
    assert path.is_file(), path
    assert BAD_LINE in path.read_text()
    return path


def test_build_failure_in_render(tmp_path, broken_build):
    out = tmp_path / "still.png"
    r = CliRunner().invoke(cli, ["render", str(ROOT / "animations" / "paper" / "fig3d.toml"), "-o", str(out),
                                 "--size", "16x9", "-q"])
    text = clean_exit(r)
    assert r.exit_code == 1
    assert "OpenCL could not build the generated kernel" in text
    assert re.search(r"error: \S+:\d+:\d+: ", text), text  # the build log's tail, with located errors
    assert _saved_source(text).parent == tmp_path / "tmp" / "clbox-failed-builds"
    assert not out.exists()


def test_build_failure_in_animate(tmp_path, broken_build):
    out = tmp_path / "seq"
    r = animate(out, "0-2")
    text = clean_exit(r)
    assert r.exit_code == 3, text  # FramesFailed
    assert "3 failed" in text and "re-run the same command" in text
    _saved_source(text)
    assert frames_in(out) == {} and not (out / "manifest.json").exists()


def test_build_failure_in_shape_sample(broken_build):
    r = CliRunner().invoke(cli, ["shape", "sample", "cube(1) | ball(1.2)", "--dim", "3", "--count", "4"])
    text = clean_exit(r)
    assert r.exit_code == 1 and "OpenCL could not build" in text
    _saved_source(text)
