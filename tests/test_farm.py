"""The render farm: serial / local / dask executors give the same bytes; retries keep every failure's
message; a killed worker loses no frame; a failing worker is taken out of the job; tiles stitch
seam-free; user errors are one line.

One 2-worker LocalCluster (processes, no dashboard) serves the whole module and is closed at the end,
with a check that its worker processes are gone.
"""
from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("distributed")

from _support import tiny_animation  # noqa: E402

from clbox.anim.animation import load_animation  # noqa: E402
from clbox.anim.frames import plan  # noqa: E402
from clbox.cli import cli  # noqa: E402
from clbox.errors import ClboxError  # noqa: E402
from clbox.farm import DaskExecutor, LocalExecutor, Policy, SerialExecutor, make_executor, tile_grid  # noqa: E402
from clbox.farm.tasks import worker_info  # noqa: E402
from clbox.jobs.sequence import order_tasks, run  # noqa: E402
from clbox.jobs.still import render_still  # noqa: E402
from clbox.output import file_checksum, read_image  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENE_3D = ROOT / "animations" / "paper" / "fig3d.toml"
CUBE = ROOT / "animations" / "cube_rotation.toml"
SIZE = {"render.width": 48, "render.height": 27}


def _tiny_anim(tmp_path: Path, frames: int = 6) -> Path:
    return tiny_animation(tmp_path, frames, size=(48, 27))


def _job(anim_path: Path, out: Path, frames=None, extra=None):
    return plan(load_animation(anim_path), str(out / "f.%04d.png"), frames, extra)


def _frame_bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("f.*.png"))}


def _assert_consistent(folder: Path, expect: int) -> dict:
    """Every frame in the manifest exists with its recorded checksum and decodes; nothing else is
    there (no temporaries)."""
    manifest = json.loads((folder / "manifest.json").read_text())
    assert len(manifest["frames"]) == expect
    for k, entry in manifest["frames"].items():
        path = folder / entry["file"]
        assert file_checksum(path) == entry["sha256"], k
        assert np.isfinite(read_image(path)["RGBA"]).all()
    names = sorted(p.name for p in folder.iterdir())
    assert not [n for n in names if n.startswith(".")], names
    assert len([n for n in names if n.startswith("f.")]) == expect
    return manifest


def _set_worker_env(ex, env: dict, workers=None) -> None:
    def setenv(values):
        for k, v in values.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

    ex.client.run(setenv, env, workers=workers)


@pytest.fixture(scope="module")
def cluster():
    ex = LocalExecutor(workers=2)
    ex.start()
    pids = set(ex.client.run(os.getpid).values())
    assert len(pids) == 2
    try:
        yield ex
    finally:
        pids |= set(ex.client.run(os.getpid).values()) if ex.client is not None else set()
        ex.close()
        deadline = time.time() + 20
        alive = pids
        while alive and time.time() < deadline:
            alive = {p for p in alive if _alive(p)}
            time.sleep(0.1)
        assert not alive, f"worker processes left running: {alive}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie child is gone for our purposes
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[-1][:1] != "Z"
    except OSError:
        return True


@pytest.fixture
def clean_worker_env(cluster):
    yield cluster
    _set_worker_env(cluster, {"CLBOX_FARM_FAULT": None, "CLBOX_FARM_FAULT_DIR": None})


# ------------------------------------------------------------------------------------ same bytes

def test_local_cluster_renders_the_serial_bytes(tmp_path, cluster):
    anim = _tiny_anim(tmp_path, frames=6)
    s = run(_job(anim, tmp_path / "serial"), progress=False)
    assert s.rendered == 6 and s.executor == "serial"
    before = {w: i["builds"] for w, i in cluster.client.run(worker_info).items()}
    f = run(_job(anim, tmp_path / "farm"), progress=False, executor=cluster, chunk=2, order="bisect")
    assert (f.rendered, f.skipped, f.failed, f.executor) == (6, 0, {}, "local")
    assert _frame_bytes(tmp_path / "serial") == _frame_bytes(tmp_path / "farm")
    farm = _assert_consistent(tmp_path / "farm", 6)
    serial = _assert_consistent(tmp_path / "serial", 6)
    for k in serial["frames"]:
        assert farm["frames"][k]["sha256"] == serial["frames"][k]["sha256"]
        assert farm["frames"][k]["worker"].startswith("tcp://")
    # each worker process built the one program of this animation at most once
    after = cluster.client.run(worker_info)
    assert all(after[w]["builds"] - before.get(w, 0) <= 1 for w in after)
    assert all(i["pocl_threads"] == str(max(1, i["cores"] // 2)) for i in after.values())
    # the same job again: nothing to do; one frame deleted: only it is rendered
    again = run(_job(anim, tmp_path / "farm"), progress=False, executor=cluster)
    assert (again.rendered, again.skipped) == (0, 6)
    (tmp_path / "farm" / "f.0003.png").unlink()
    again = run(_job(anim, tmp_path / "farm"), progress=False, executor=cluster)
    assert (again.rendered, again.skipped) == (1, 5)
    assert _frame_bytes(tmp_path / "serial") == _frame_bytes(tmp_path / "farm")


def test_3d_frames_through_a_scheduler_address(tmp_path, cluster):
    """The dask executor, given the address of a running scheduler, renders the serial bytes."""
    frames = [0, 5, 11]
    s = run(_job(CUBE, tmp_path / "serial", frames, SIZE), progress=False)
    with DaskExecutor(cluster.address) as ex:
        d = run(_job(CUBE, tmp_path / "dask", frames, SIZE), progress=False, executor=ex)
        assert ex.workers() == cluster.workers()
    assert (s.rendered, d.rendered, d.executor) == (3, 3, "dask")
    assert _frame_bytes(tmp_path / "serial") == _frame_bytes(tmp_path / "dask")


# ----------------------------------------------------------------------------- failure policy

def test_injected_fault_is_retried_then_reported(tmp_path, clean_worker_env):
    ex = clean_worker_env
    # frame 1 fails twice and then renders; frame 3 fails every time
    _set_worker_env(ex, {"CLBOX_FARM_FAULT": "raise:1:2;raise:3"})
    out = tmp_path / "o"
    s = run(_job(_tiny_anim(tmp_path, 5), out), progress=False, executor=ex, retries=2, max_worker_failures=100)
    assert s.rendered == 4 and sorted(s.failed) == [3]
    assert "injected fault" in s.failed[3] and "attempt 3" in s.failed[3]
    assert s.attempts == {1: 3, 3: 3}
    assert len(s.errors[3]) == 3 and all("injected fault" in e for e in s.errors[3])
    assert [e.split(" on ")[0] for e in s.errors[1]] == ["attempt 1", "attempt 2"]
    manifest = _assert_consistent(out, 4)
    assert manifest["frames"]["1"]["attempts"] == 3 and len(manifest["frames"]["1"]["errors"]) == 2
    lines = "\n".join(s.details())
    assert "frame 3 failed after 3 attempts" in lines and "retried and then rendered: frame 1" in lines
    # the same job again without the fault: only frame 3 is rendered
    _set_worker_env(ex, {"CLBOX_FARM_FAULT": None})
    again = run(_job(_tiny_anim(tmp_path, 5), out), progress=False, executor=ex)
    assert (again.rendered, again.skipped, again.failed) == (1, 4, {})
    _assert_consistent(out, 5)


def test_failing_worker_gets_no_more_tasks(tmp_path, clean_worker_env):
    ex = clean_worker_env
    bad = sorted(ex.workers())[0]
    _set_worker_env(ex, {"CLBOX_FARM_FAULT": "raise:*"}, workers=[bad])
    s = run(_job(_tiny_anim(tmp_path, 8), tmp_path / "o"), progress=False, executor=ex, retries=3,
            max_worker_failures=2)
    assert s.rendered == 8 and s.failed == {}
    assert list(s.blocked_workers) == [bad]
    manifest = _assert_consistent(tmp_path / "o", 8)
    assert {e["worker"] for e in manifest["frames"].values()} == set(ex.workers()) - {bad}
    assert any(f"worker {bad} failed" in line for line in s.details())


def test_every_worker_failing_ends_the_job_with_reasons(tmp_path, clean_worker_env):
    ex = clean_worker_env
    _set_worker_env(ex, {"CLBOX_FARM_FAULT": "raise:*"})
    s = run(_job(_tiny_anim(tmp_path, 6), tmp_path / "o"), progress=False, executor=ex, retries=5,
            max_worker_failures=1)
    assert s.rendered == 0 and sorted(s.failed) == list(range(6))
    assert set(s.blocked_workers) == ex.workers()
    assert any("no worker left" in m for m in s.failed.values())


def test_worker_killed_mid_job_loses_no_frame(tmp_path, clean_worker_env):
    ex = clean_worker_env
    markers = tmp_path / "markers"
    markers.mkdir()
    _set_worker_env(ex, {"CLBOX_FARM_FAULT": "sleep:2:30", "CLBOX_FARM_FAULT_DIR": str(markers)})
    out = tmp_path / "o"
    result = {}

    def job():
        try:
            result["summary"] = run(_job(_tiny_anim(tmp_path, 8), out), progress=False, executor=ex)
        except BaseException as err:  # pragma: no cover - reported below
            result["error"] = err

    t = threading.Thread(target=job)
    t.start()
    deadline = time.time() + 60
    started = []
    while time.time() < deadline and not started:
        started = list(markers.glob("started-2-1.*"))
        time.sleep(0.05)
    assert started, "frame 2 never started"
    victim = int(started[0].suffix[1:])
    os.kill(victim, signal.SIGKILL)  # the worker process rendering frame 2, mid-task
    t.join(timeout=120)
    assert not t.is_alive()
    assert "error" not in result, result.get("error")
    s = result["summary"]
    assert (s.rendered, s.failed) == (8, {})
    manifest = _assert_consistent(out, 8)
    assert sorted(map(int, manifest["frames"])) == list(range(8))
    # frame 2 was rendered again by a process that was not killed
    assert len(list(markers.glob("started-2-1.*"))) >= 2
    serial = tmp_path / "serial"
    run(_job(_tiny_anim(tmp_path, 8), serial), progress=False)
    assert _frame_bytes(out) == _frame_bytes(serial)


def test_serial_fault_exit_code_and_rerun(tmp_path, monkeypatch):
    anim = _tiny_anim(tmp_path, 4)
    out = tmp_path / "o"
    args = ["animate", str(anim), "-o", str(out / "f.%04d.png"), "-q", "--retries", "1"]
    monkeypatch.setenv("CLBOX_FARM_FAULT", "raise:2")
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 3, res.output
    assert "3 rendered, 0 skipped (up to date), 1 failed" in res.stderr
    assert "frame 2 failed after 2 attempts: " in res.stderr and "injected fault" in res.stderr
    assert "Traceback" not in res.stderr
    monkeypatch.delenv("CLBOX_FARM_FAULT")
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0 and "1 rendered, 3 skipped" in res.stderr
    _assert_consistent(out, 4)


# ------------------------------------------------------------------------------------------ tiles

def test_tile_grid_covers_the_image_once():
    for w, h, c, r in [(48, 27, 4, 4), (7, 5, 7, 5), (100, 3, 3, 1), (10, 10, 3, 3)]:
        seen = np.zeros((h, w), int)
        for x0, y0, tw, th in tile_grid(w, h, c, r):
            seen[y0:y0 + th, x0:x0 + tw] += 1
        assert (seen == 1).all()
    with pytest.raises(ClboxError, match="more tiles than pixels"):
        tile_grid(4, 4, 5, 1)


def test_tiled_still_equals_untiled(tmp_path, cluster):
    sets = ["render.width=48", "render.height=27"]
    whole = render_still(SCENE_3D, tmp_path / "whole.png", overrides=sets, progress=False)
    tiled = render_still(SCENE_3D, tmp_path / "tiled.png", overrides=sets, progress=False, tiles=(3, 2))
    assert tiled["tiles"] == 6
    assert (tmp_path / "whole.png").read_bytes() == (tmp_path / "tiled.png").read_bytes()
    farm = render_still(SCENE_3D, tmp_path / "farm.png", overrides=sets, progress=False, tiles=(4, 4),
                        executor=cluster, chunk=3)
    assert farm["tiles"] == 16 and farm["kernel_hash"] == whole["kernel_hash"]
    assert (tmp_path / "whole.png").read_bytes() == (tmp_path / "farm.png").read_bytes()
    # every pass of an EXR (the files differ only in OIIO's DateTime)
    render_still(SCENE_3D, tmp_path / "whole.exr", overrides=sets, progress=False)
    render_still(SCENE_3D, tmp_path / "tiled.exr", overrides=sets, progress=False, tiles=(5, 3))
    a, b = read_image(tmp_path / "whole.exr"), read_image(tmp_path / "tiled.exr")
    assert set(a) == set(b) and len(a) >= 4
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_an_adaptive_still_tiled_on_the_farm_equals_untiled(tmp_path, cluster):
    """Adaptive sampling decides from a pixel and its first-round neighbours only (a tile samples a
    one-pixel apron), so farm tasks give the whole frame's bits, the samples pass included."""
    sets = ["render.width=40", "render.height=24", "render.noise=0.02", "render.max_samples=16"]
    render_still(SCENE_3D, tmp_path / "whole.exr", overrides=sets, progress=False)
    farm = render_still(SCENE_3D, tmp_path / "farm.exr", overrides=sets, progress=False, tiles=(3, 4),
                        executor=cluster, chunk=2)
    assert farm["tiles"] == 12
    a, b = read_image(tmp_path / "whole.exr"), read_image(tmp_path / "farm.exr")
    assert "samples" in a and a["samples"].max() > a["samples"].min()
    assert set(a) == set(b)
    for name in a:
        assert np.array_equal(a[name], b[name], equal_nan=True), name


def test_failed_tile_is_retried_and_reported(tmp_path, monkeypatch):
    sets = ["render.width=24", "render.height=16"]
    monkeypatch.setenv("CLBOX_FARM_FAULT", "raise:1:1;raise:3")
    with pytest.raises(ClboxError, match=r"(?s)1 of 4 tiles failed.*tile 3 .* after 2 attempts: .*injected fault"):
        render_still(SCENE_3D, tmp_path / "t.png", overrides=sets, progress=False, tiles=(2, 2), retries=1)
    assert not (tmp_path / "t.png").exists()
    monkeypatch.setenv("CLBOX_FARM_FAULT", "raise:1:1")
    r = render_still(SCENE_3D, tmp_path / "t.png", overrides=sets, progress=False, tiles=(2, 2))
    assert r["attempts"] == {1: 2}


def test_cli_tiles_on_a_local_cluster(tmp_path):
    out = tmp_path / "c.png"
    args = ["render", str(SCENE_3D), "--size", "40x24", "-q", "--tiles", "2x2"]
    res = CliRunner().invoke(cli, args + ["-o", str(out), "--executor", "local", "--workers", "2"])
    assert res.exit_code == 0, res.output
    assert "local (2 workers" in res.stderr and "4 tiles" in res.stderr
    res = CliRunner().invoke(cli, args[:-2] + ["-o", str(tmp_path / "w.png")])
    assert res.exit_code == 0, res.output
    assert out.read_bytes() == (tmp_path / "w.png").read_bytes()


# ------------------------------------------------------------------------------ user errors, CLI

@pytest.mark.parametrize("args, message", [
    (["--tiles", "4y4"], "error: --tiles '4y4': write COLUMNSxROWS"),
    (["--tiles", "0x2"], "error: --tiles '0x2'"),
    (["--tiles", "100x2"], "error: --tiles 100x2: more tiles than pixels in a 40x24 image"),
    (["--scheduler", "nonsense"], "error: --scheduler 'nonsense' is not a scheduler address"),
    (["--scheduler", "tcp://127.0.0.1:9"], "error: cannot reach the Dask scheduler at tcp://127.0.0.1:9"),
    (["--executor", "serial", "--workers", "2"], "error: --workers is for --executor local"),
])
def test_user_errors_are_one_line(tmp_path, monkeypatch, args, message):
    monkeypatch.setenv("CLBOX_CONNECT_TIMEOUT", "1")
    res = CliRunner().invoke(cli, ["render", str(SCENE_3D), "--size", "40x24", "-q", "-o", str(tmp_path / "x.png"),
                                   *args])
    assert res.exit_code == 1, res.output
    assert res.stderr.startswith(message), res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    assert not (tmp_path / "x.png").exists()


def test_scheduler_env_implies_dask_and_bad_order_fails_first(tmp_path, monkeypatch):
    monkeypatch.setenv("CLBOX_CONNECT_TIMEOUT", "1")
    monkeypatch.setenv("CLBOX_SCHEDULER", "tcp://127.0.0.1:9")
    anim = _tiny_anim(tmp_path, 3)
    res = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(tmp_path / "o" / "f.%04d.png"), "-q"])
    assert res.exit_code == 1 and "cannot reach the Dask scheduler" in res.stderr
    # naming another executor ignores the environment's scheduler
    res = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(tmp_path / "o" / "f.%04d.png"), "-q",
                                   "--executor", "serial"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(tmp_path / "p" / "f.%04d.png"), "-q",
                                   "--order", "every:0", "--workers", "2"])
    assert res.exit_code == 1 and res.stderr.startswith("error: --order 'every:0'")


def test_policy_and_executor_choice():
    with pytest.raises(ClboxError, match="--chunk"):
        Policy(chunk=0)
    with pytest.raises(ClboxError, match="--max-worker-failures"):
        Policy(max_worker_failures=0)
    assert isinstance(make_executor(), SerialExecutor)
    assert make_executor(workers=3).n_workers == 3
    assert make_executor(scheduler="tcp://h:8786").name == "dask"
    with pytest.raises(ClboxError, match="every:N"):
        order_tasks([], "every:x")
    with pytest.raises(ClboxError, match="linear, bisect"):
        order_tasks([], "random")


# -------------------------------------------------------------- a real `dask scheduler` / `dask worker`

def test_cli_against_dask_scheduler_and_worker_processes(tmp_path):
    """`dask scheduler` and `dask worker` started as on a farm; `clbox animate --scheduler` renders
    the serial bytes into the shared folder."""
    env = _dask_env()
    with _farm(tmp_path, env) as address:
        anim = _tiny_anim(tmp_path, 3)
        res = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(tmp_path / "farm" / "f.%04d.png"), "-q",
                                       "--scheduler", address], env={"CLBOX_WORKER_WAIT": "60"})
        assert res.exit_code == 0, res.output
        assert "on dask (1 worker, 1 thread on 1 host" in res.stderr
        run(_job(anim, tmp_path / "serial"), progress=False)
        assert _frame_bytes(tmp_path / "farm") == _frame_bytes(tmp_path / "serial")
        _assert_consistent(tmp_path / "farm", 3)


def test_client_rejects_a_frame_it_cannot_see(tmp_path):
    from clbox.farm import Rejected
    from clbox.jobs.sequence import _check_visible

    p = tmp_path / "f.0001.png"
    with pytest.raises(Rejected, match="cannot see it: is the output folder shared"):
        _check_visible(p, {"size": 10}, "tcp://10.0.0.7:4000", wait=0)
    p.write_bytes(b"12345")
    with pytest.raises(Rejected, match="5 bytes, tcp://10.0.0.7:4000 wrote 10"):
        _check_visible(p, {"size": 10}, "tcp://10.0.0.7:4000", wait=0)
    _check_visible(p, {"size": 5}, "w", wait=0)


# ------------------------------------------------------------------------------ a lost scheduler

def _dask_env(**extra) -> dict:
    """The environment of a `dask` or `clbox` process of a test: this one's, less any fault or
    scheduler setting, plus ``extra``."""
    drop = ("CLBOX_FARM_FAULT", "CLBOX_FARM_FAULT_DIR", "CLBOX_SCHEDULER")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    return {**env, "PYTHONPATH": str(ROOT), **extra}


def _start_scheduler(folder: Path, env: dict) -> tuple[subprocess.Popen, str]:
    """A `dask scheduler` process on a free loopback port, and its address."""
    folder.mkdir(parents=True, exist_ok=True)
    sched_file = folder / "scheduler.json"
    proc = subprocess.Popen([str(Path(sys.executable).parent / "dask"), "scheduler", "--scheduler-file",
                             str(sched_file), "--port", "0", "--no-dashboard", "--host", "127.0.0.1"], env=env,
                            cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline:
        try:
            return proc, json.loads(sched_file.read_text())["address"]
        except (OSError, ValueError, KeyError):  # not written yet, or half-written
            assert proc.poll() is None, "dask scheduler exited"
            time.sleep(0.1)
    raise AssertionError("dask scheduler did not start in 60 s")


def _start_worker(address: str, env: dict, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([str(Path(sys.executable).parent / "dask"), "worker", address, "--nworkers", "1",
                             "--nthreads", "1", "--no-dashboard"], env=env, cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _stop(procs: list) -> None:
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
    for p in reversed(procs):
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:  # pragma: no cover
            p.kill()
            p.wait()


@contextlib.contextmanager
def _farm(tmp_path: Path, env: dict):
    """A `dask scheduler` and one `dask worker` process for the block; yields the address."""
    procs = []
    try:
        sched, address = _start_scheduler(tmp_path / "sched", env)
        procs.append(sched)
        procs.append(_start_worker(address, env, tmp_path))
        yield address
    finally:
        _stop(procs)


def _recorded(folder: Path) -> dict:
    try:
        return json.loads((folder / "manifest.json").read_text())["frames"]
    except (OSError, ValueError, KeyError):
        return {}


def test_lost_scheduler_is_one_error_and_a_new_scheduler_renders_the_rest(tmp_path):
    """`clbox animate --scheduler` whose `dask scheduler` is SIGKILLed mid-job exits 5 at once with one
    line naming the address and the frames done, leaving a manifest that tells the truth; the same
    command against a new scheduler (a new address) renders only the rest."""
    env = _dask_env()
    anim = _tiny_anim(tmp_path, 8)
    out = tmp_path / "farm"
    cmd = [str(Path(sys.executable).parent / "clbox"), "animate", str(anim), "-o", str(out / "f.%04d.png"), "-q"]
    procs: list = []
    try:
        sched, address = _start_scheduler(tmp_path / "s1", env)
        procs.append(sched)
        # every frame sleeps 1.5 s on this worker first: the job is mid-way when the scheduler dies
        worker = _start_worker(address, _dask_env(CLBOX_FARM_FAULT="sleep:*:1.5"), tmp_path)
        procs.append(worker)
        client = subprocess.Popen(cmd + ["--scheduler", address], env=_dask_env(CLBOX_WORKER_WAIT="60"),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(client)
        deadline = time.time() + 90
        while time.time() < deadline and client.poll() is None and not _recorded(out):
            time.sleep(0.05)
        assert client.poll() is None, client.communicate()
        assert _recorded(out), "no frame recorded in 90 s"
        sched.kill()
        killed = time.time()
        try:
            _, err = client.communicate(timeout=60)
        except subprocess.TimeoutExpired:  # pragma: no cover - the bug this test is about
            client.kill()
            raise AssertionError("the client hung after its scheduler died") from None
        took = time.time() - killed
        assert client.returncode == 5, err
        assert took < 30, took
        # one line says it all: no traceback, none of Dask's reports of the lost connection (a loaded
        # machine may add Dask's unrelated "event loop was unresponsive" warnings)
        lines = err.strip().splitlines()
        pattern = (rf"error: lost the Dask scheduler at {re.escape(address)} after (\d) of 8 frames: the manifest "
                   r"records the finished frames; start a scheduler and run the same command again to render the rest")
        assert re.fullmatch(pattern, lines[-1]), err
        assert len([line for line in lines if "error" in line.lower()]) == 1, err
        for noise in ("Traceback", "CommClosedError", "reconnect", "Batched Comm"):
            assert noise not in err, err
        done = int(re.fullmatch(pattern, lines[-1]).group(1))
        # the manifest records exactly the frames the message counts, each with its file and checksum;
        # every frame file there is complete (the worker may have finished one more, unrecorded)
        recorded = _recorded(out)
        assert 1 <= done < 8 and len(recorded) == done
        for entry in recorded.values():
            assert file_checksum(out / entry["file"]) == entry["sha256"]
        for p in out.glob("f.*.png"):
            assert np.isfinite(read_image(p)["RGBA"]).all()
        _stop([worker])  # the old worker, still trying to reach its scheduler

        sched2, address2 = _start_scheduler(tmp_path / "s2", env)
        procs.append(sched2)
        procs.append(_start_worker(address2, env, tmp_path))
        res = CliRunner().invoke(cli, cmd[1:] + ["--scheduler", address2], env={"CLBOX_WORKER_WAIT": "60"})
        assert res.exit_code == 0, res.output
        assert f"{8 - done} rendered, {done} skipped (up to date), 0 failed" in res.stderr, res.stderr
        _assert_consistent(out, 8)
    finally:
        _stop(procs)
    run(_job(anim, tmp_path / "serial"), progress=False)
    assert _frame_bytes(out) == _frame_bytes(tmp_path / "serial")


def test_local_cluster_losing_its_scheduler_is_one_error(tmp_path):
    """The local executor's scheduler (in this process) closing mid-job: SchedulerLost at once, the
    finished frames recorded, the cluster closed in bounded time, its worker process gone."""
    from clbox.farm.executors import SchedulerLost

    ex = LocalExecutor(workers=1)
    ex.start()
    try:
        pids = set(ex.client.run(os.getpid).values())
        _set_worker_env(ex, {"CLBOX_FARM_FAULT": "sleep:*:1"})
        out = tmp_path / "o"
        job = _job(_tiny_anim(tmp_path, 6), out)
        result = {}

        def go():
            try:
                result["summary"] = run(job, progress=False, executor=ex)
            except BaseException as err:
                result["error"] = err

        t = threading.Thread(target=go)
        t.start()
        deadline = time.time() + 60
        while time.time() < deadline and t.is_alive() and not list(out.glob("f.*.png")):
            time.sleep(0.05)
        ex.cluster.sync(ex.cluster.scheduler.close)
        t.join(timeout=30)
        assert not t.is_alive(), "the job hung after its scheduler closed"
        err = result.get("error")
        assert isinstance(err, SchedulerLost) and err.exit_code == 5, result
        m = re.fullmatch(rf"lost the local Dask cluster's scheduler at {re.escape(ex.address)} after (\d) of 6 "
                         r"frames: the manifest records the finished frames; run the same command again to render "
                         r"the rest", str(err))
        assert m, str(err)
        recorded = _recorded(out)
        assert len(recorded) == int(m.group(1)) < 6
        for entry in recorded.values():
            assert file_checksum(out / entry["file"]) == entry["sha256"]
    finally:
        t0 = time.time()
        ex.close()
        assert time.time() - t0 < 20
    deadline = time.time() + 20
    while pids and time.time() < deadline:
        pids = {p for p in pids if _alive(p)}
        time.sleep(0.1)
    assert not pids, f"worker processes left running: {pids}"
    # the same job on a fresh (serial) executor renders the rest
    s = run(job, progress=False)
    assert (s.rendered, s.skipped) == (6 - len(recorded), len(recorded))
    _assert_consistent(out, 6)


class _FakeClient:
    """Just enough of a distributed.Client for DaskExecutor's health checks."""

    def __init__(self, status="running", answers=True):
        self.status, self.answers, self.closed = status, answers, False

    def wait_for_workers(self, n, timeout=None):
        pass

    def nthreads(self, callback_timeout=None):
        if not self.answers:
            raise TimeoutError("no answer")
        return {"tcp://10.0.0.7:4000": 1}

    def close(self, timeout=None):
        self.closed = True


def test_scheduler_gone_silent_or_disconnected_is_noticed_in_bounded_time():
    from clbox.farm import Dispatcher
    from clbox.farm.executors import SchedulerLost

    # a connection that closed: at the next wait, and submit refuses too
    client = _FakeClient()
    ex = DaskExecutor("tcp://10.0.0.9:8786", client=client)
    ex.start()
    assert ex.wait(0.01) == []
    client.status = "connecting"  # what the Client does when its scheduler's connection closes
    with pytest.raises(SchedulerLost, match=r"^lost the Dask scheduler at tcp://10.0.0.9:8786: start a scheduler"):
        ex.wait(0.01)
    with pytest.raises(SchedulerLost):
        ex.submit(len, {}, key="x")
    ex.close()
    # a scheduler that stops answering (its machine or the network gone silent): after connect_timeout
    client = _FakeClient()
    ex = DaskExecutor("tcp://10.0.0.9:8786", client=client, connect_timeout=0.5)
    ex.start()
    client.answers = False
    t0 = time.monotonic()
    with pytest.raises(SchedulerLost) as info:
        while time.monotonic() - t0 < 10:
            ex.wait(0.25)
    assert 0.4 < time.monotonic() - t0 < 5 and info.value.exit_code == 5
    assert "no answer" in info.value.reason
    # ... even while a finished task's result is being fetched through it (the fetch is abandoned)
    from clbox.farm.executors import _DaskTask

    class SlowFuture:
        key, status = "frame-0000-a1-x-1", "finished"

        def result(self, timeout=None):
            time.sleep(30)

        def release(self):
            pass

    client = _FakeClient()
    ex = DaskExecutor("tcp://10.0.0.9:8786", client=client, connect_timeout=0.5)
    ex.start()
    ex._futures[SlowFuture.key] = _DaskTask("frame-0000-a1", len, {}, 0, frozenset())
    ex._done.put(SlowFuture())
    client.answers = False
    t0 = time.monotonic()
    assert ex.wait(0.25) == []  # not a task failure: nothing to retry
    with pytest.raises(SchedulerLost):
        ex.wait(0.25)
    assert time.monotonic() - t0 < 5
    # the driver says how far the job got
    client = _FakeClient()
    ex = DaskExecutor("tcp://10.0.0.9:8786", client=client)
    ex.start()
    client.status = "closed"
    disp = Dispatcher(ex, len, [0, 1, 2], lambda items, attempts: {}, label="tile")
    with pytest.raises(SchedulerLost, match=r"at tcp://10.0.0.9:8786 after 0 of 3 tiles: start a scheduler"):
        disp.run()
    ex.close()
    assert not client.closed  # a client it was given is the caller's to close


@pytest.mark.parametrize("ext", ["exr", "tif"])
def test_frames_rendered_through_a_scheduler_verify(tmp_path, ext):
    """EXR and TIFF frames written by `dask worker` processes reproduce in `clbox verify` (no header
    time stamp decides), with no warning on stderr."""
    env = _dask_env(CLBOX_WORKER_WAIT="60")
    with _farm(tmp_path, env) as address:
        anim = _tiny_anim(tmp_path, 2)
        out = tmp_path / "farm"
        res = subprocess.run([sys.executable, "-m", "clbox", "animate", str(anim), "-o", str(out / f"f.%04d.{ext}"),
                              "-q", "--scheduler", address], env=env, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
    check = subprocess.run([sys.executable, "-W", "error", "-m", "clbox", "verify", str(out), "--all"],
                           env=_dask_env(), capture_output=True, text=True, timeout=300)
    assert check.returncode == 0, check.stdout + check.stderr
    assert check.stdout.count(": identical\n") == 2 and "Warning" not in check.stderr
