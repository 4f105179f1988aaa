"""The render farm: serial / local / dask executors give the same bytes; retries keep every failure's
message; a killed worker loses no frame; a failing worker is taken out of the job; tiles stitch
seam-free; user errors are one line.

One 2-worker LocalCluster (processes, no dashboard) serves the whole module and is closed at the end,
with a check that its worker processes are gone.
"""
from __future__ import annotations

import json
import os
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
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    bindir = Path(sys.executable).parent
    sched_file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen([str(bindir / "dask"), "scheduler", "--scheduler-file", str(sched_file),
                                       "--port", "0", "--no-dashboard", "--host", "127.0.0.1"], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.time() + 60
        while time.time() < deadline and not sched_file.exists():
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(subprocess.Popen([str(bindir / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                                       "--no-dashboard"], env=env, cwd=tmp_path,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        anim = _tiny_anim(tmp_path, 3)
        res = CliRunner().invoke(cli, ["animate", str(anim), "-o", str(tmp_path / "farm" / "f.%04d.png"), "-q",
                                       "--scheduler", address], env={"CLBOX_WORKER_WAIT": "60"})
        assert res.exit_code == 0, res.output
        assert "on dask (1 worker, 1 thread on 1 host" in res.stderr
        run(_job(anim, tmp_path / "serial"), progress=False)
        assert _frame_bytes(tmp_path / "farm") == _frame_bytes(tmp_path / "serial")
        _assert_consistent(tmp_path / "farm", 3)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:  # pragma: no cover
                p.kill()
                p.wait()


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
