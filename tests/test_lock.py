"""The output lock (clbox/jobs/lock.py): exclusion, waiting, takeover of dead and expired holders.

Timings use short leases (0.5-1 s) with wide margins, so a loaded 2-core machine passes too."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

import pytest

from clbox import errors
from clbox.jobs.lock import LockLost, OutputLock, OutputLocked, lock_path_for, read_holder

REPO = Path(__file__).resolve().parents[1]
CHILD = """
import sys, time
from pathlib import Path
from clbox.jobs.lock import OutputLock
lock = OutputLock(Path(sys.argv[1]), kind="folder", job="c0ffee", command="clbox animate child.toml")
lock.acquire()
print("locked", flush=True)
time.sleep(120)
"""


def lock(target: Path, kind: str = "folder", **kw) -> OutputLock:
    return OutputLock(target, kind=kind, job=kw.pop("job", "j1"), command=kw.pop("command", "clbox animate a.toml"),
                      **kw)


def snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


@pytest.fixture
def child_holder():
    """Start a real process that holds the lock on a folder; yields a starter returning the Popen."""
    procs = []

    def start(folder: Path) -> subprocess.Popen:
        env = dict(os.environ, PYTHONPATH=str(REPO))
        proc = subprocess.Popen([sys.executable, "-c", CHILD, str(folder)], stdout=subprocess.PIPE, text=True,
                                env=env)
        procs.append(proc)
        assert proc.stdout.readline().strip() == "locked"
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)
        proc.stdout.close()


def write_remote(path: Path, lease: float, host: str = "render-02", pid: int = 4242) -> None:
    """A lock file as a job on another machine writes it (filelock's marker plus our record)."""
    record = {"host": host, "pid": pid, "user": "ana", "start": "2030-01-01T00:00:00Z",
              "command": "clbox animate remote.toml", "job": "f00d"}
    text = (f"filelock/2\npid={pid}\nhost={host}\nmode=lease\ntoken={'ab' * 16}\nduration={lease!r}\n"
            f"clbox={json.dumps(record)}\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class Heartbeat(threading.Thread):
    """The remote holder's heartbeat: touches its lock file until stopped."""

    def __init__(self, path: Path):
        super().__init__(daemon=True)
        self.path, self.halt = path, threading.Event()

    def run(self):
        while not self.halt.wait(0.1):
            os.utime(self.path)


def test_acquire_writes_record_and_release_removes_it(tmp_path):
    out = tmp_path / "renders" / "out"  # does not exist yet: acquire makes it
    lk = lock(out, job="abc123", command="clbox animate cube.toml -o out/")
    lk.acquire()
    assert lk.path == out / ".clbox.lock" and lk.path.is_file() and lk.held
    holder, _ = read_holder(lk.path)
    assert holder["host"] == socket.gethostname() and holder["pid"] == os.getpid()
    assert holder["job"] == "abc123" and holder["command"] == "clbox animate cube.toml -o out/"
    assert holder["user"] not in ("", "?")
    datetime.strptime(holder["start"], "%Y-%m-%dT%H:%M:%SZ")
    record = json.loads(next(line for line in lk.path.read_text().splitlines() if line.startswith("clbox="))[6:])
    assert set(record) == {"host", "pid", "user", "start", "command", "job"}
    lk.check()
    lk.release()
    assert not lk.path.exists() and out.is_dir() and not lk.held
    with lock(out) as again:  # context-manager use
        assert again.path.exists()
    assert not again.path.exists()


def test_second_lock_refused_with_message_and_writes_nothing(tmp_path):
    out = tmp_path / "out"
    first = lock(out, job="abc123", command="clbox animate cube.toml").acquire()
    before = snapshot(out)
    with pytest.raises(OutputLocked) as err:
        lock(out, job="other").acquire()
    holder = first.record
    assert str(err.value) == (f"{out}/ is being rendered by host {socket.gethostname()} pid {os.getpid()} "
                              f"(user {holder['user']}) since {holder['start']} (job abc123: clbox animate cube.toml);"
                              f" --wait to wait for it")
    assert err.value.exit_code == 4 and isinstance(err.value, errors.ClboxError)
    assert snapshot(out) == before
    first.release()


def test_exit_code_4_is_only_output_locked():
    others = [c for c in vars(errors).values()
              if isinstance(c, type) and issubclass(c, errors.ClboxError) and c.exit_code == 4]
    assert others == []


def test_killed_process_is_taken_over_at_once(tmp_path, child_holder):
    out = tmp_path / "out"
    child = child_holder(out)
    with pytest.raises(OutputLocked, match=f"pid {child.pid} "):
        lock(out).acquire()
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)  # reaped, as a shell reaps its killed job
    lk = lock(out).acquire()  # wait=False: no lease to sit out on the same host
    assert lk.took_over.startswith(f"took over the lock of host {socket.gethostname()} pid {child.pid} (user ")
    assert lk.took_over.endswith(": its process is no longer running")
    assert read_holder(lk.path)[0]["pid"] == os.getpid()
    lk.release()


def test_remote_holder_refused_then_taken_over_after_its_lease(tmp_path):
    out = tmp_path / "out"
    write_remote(out / ".clbox.lock", lease=1.0)
    with pytest.raises(OutputLocked, match="host render-02 pid 4242 .user ana. since 2030-01-01T00:00:00Z "
                                           r"\(job f00d: clbox animate remote.toml\); --wait"):
        lock(out, lease=1.0).acquire()
    calls = []
    lk = lock(out, lease=1.0).acquire(wait=True, poll=0.05, timeout=20,
                                      on_wait=lambda holder, waited: calls.append((holder["host"], waited)))
    assert calls and calls[0][0] == "render-02"
    assert lk.took_over.startswith("took over the lock of host render-02 pid 4242 (user ana) since "
                                   "2030-01-01T00:00:00Z: its lease expired (no heartbeat seen for ")
    assert read_holder(lk.path)[0]["pid"] == os.getpid()
    lk.release()
    assert not (out / ".clbox.lock").exists()


def test_heartbeating_remote_holder_is_not_taken(tmp_path):
    out = tmp_path / "out"
    path = out / ".clbox.lock"
    write_remote(path, lease=1.0)
    beat = Heartbeat(path)
    beat.start()
    try:
        with pytest.raises(OutputLocked, match="still being rendered by host render-02"):
            lock(out, lease=1.0).acquire(wait=True, poll=0.05, timeout=2.5)
        assert read_holder(path)[0]["pid"] == 4242
    finally:
        beat.halt.set()
        beat.join()


def test_wait_returns_when_the_holder_releases(tmp_path):
    out = tmp_path / "out"
    first = lock(out, job="first").acquire()
    threading.Timer(1.0, first.release).start()
    calls = []
    began = time.monotonic()
    second = lock(out, job="second").acquire(wait=True, poll=0.1, timeout=30,
                                             on_wait=lambda holder, waited: calls.append((holder["job"], waited)))
    assert time.monotonic() - began >= 0.9 and second.held and second.took_over is None
    assert calls and calls[0][0] == "first" and calls[-1][1] >= calls[0][1]
    assert read_holder(second.path)[0]["job"] == "second"
    second.release()


def race(out: Path, takers: int, lease: float = 30.0, **acquire) -> list:
    """``takers`` threads try for one lock at once; returns the locks that won (still held)."""
    go = threading.Barrier(takers)
    won, lost = [], []

    def take():
        lk = lock(out, lease=lease)
        go.wait()
        try:
            lk.acquire(**acquire)
            won.append(lk)
        except OutputLocked:
            lost.append(lk)

    threads = [threading.Thread(target=take) for _ in range(takers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert len(won) + len(lost) == takers
    return won


def test_concurrent_takers_of_a_dead_holder_one_wins(tmp_path, child_holder):
    for round_ in range(4):
        out = tmp_path / f"dead{round_}"
        child = child_holder(out)
        child.kill()
        child.wait(timeout=30)
        won = race(out, takers=4)
        assert len(won) == 1 and "no longer running" in won[0].took_over
        assert read_holder(won[0].path)[0]["token"] == won[0]._lease.token
        won[0].release()


def test_concurrent_takers_of_an_expired_lease_one_wins(tmp_path):
    for round_ in range(2):
        out = tmp_path / f"expired{round_}"
        write_remote(out / ".clbox.lock", lease=0.5)
        won = race(out, takers=4, lease=0.5, wait=True, poll=0.02, timeout=1.5)
        assert len(won) == 1 and "lease expired" in won[0].took_over
        won[0].check()
        won[0].release()


def test_concurrent_processes_one_wins(tmp_path, child_holder):
    out = tmp_path / "out"
    child = child_holder(out)
    child.kill()
    child.wait(timeout=30)
    go = tmp_path / "go"
    script = (
        "import sys, time, os\nfrom pathlib import Path\nfrom clbox.jobs.lock import OutputLock, OutputLocked\n"
        "lk = OutputLock(Path(sys.argv[1]), kind='folder', job='p', command='c')\n"
        "print('ready', flush=True)\n"
        "while not os.path.exists(sys.argv[2]): time.sleep(0.002)\n"
        "try:\n    lk.acquire(); print('won', flush=True); time.sleep(1); lk.release()\n"
        "except OutputLocked:\n    print('lost', flush=True)\n")
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = [subprocess.Popen([sys.executable, "-c", script, str(out), str(go)], stdout=subprocess.PIPE, text=True,
                              env=env) for _ in range(3)]
    assert all(p.stdout.readline().strip() == "ready" for p in procs)
    go.touch()
    results = sorted(p.communicate(timeout=60)[0].strip() for p in procs)
    assert results == ["lost", "lost", "won"]


def test_lock_names_for_folder_and_still(tmp_path):
    assert lock_path_for(Path("out"), "folder") == Path("out/.clbox.lock")
    assert lock_path_for(Path("out/pic.png"), "file") == Path("out/.pic.png.clbox-lock")
    with pytest.raises(ValueError):
        lock_path_for(Path("out"), "dir")
    still = lock(tmp_path / "out" / "pic.png", kind="file").acquire()
    assert still.path == tmp_path / "out" / ".pic.png.clbox-lock" and still.path.is_file()
    with pytest.raises(OutputLocked, match=f"^{tmp_path}/out/pic.png is being rendered"):
        lock(tmp_path / "out" / "pic.png", kind="file").acquire()
    other = lock(tmp_path / "out" / "other.png", kind="file").acquire()  # a still locks its file, not the folder
    other.release()
    still.release()
    assert list((tmp_path / "out").iterdir()) == []


def test_heartbeat_keeps_the_lease_past_its_duration(tmp_path):
    out = tmp_path / "out"
    holder = lock(out, lease=1.0).acquire()
    with pytest.raises(OutputLocked, match="still being rendered"):
        lock(out, lease=1.0).acquire(wait=True, poll=0.05, timeout=2.5)
    holder.check()
    assert holder.compromised is None and read_holder(holder.path)[0]["token"] == holder._lease.token
    holder.release()


def test_check_raises_after_a_takeover(tmp_path):
    out = tmp_path / "out"
    holder = lock(out, lease=1.0).acquire()
    write_remote(holder.path, lease=1.0)  # what a peer's takeover leaves: its own lock file in our place
    with pytest.raises(LockLost) as err:
        holder.check()
    assert str(err.value) == (f"the lock on {out}/ was taken over by host render-02 pid 4242 (user ana) since "
                              "2030-01-01T00:00:00Z while this job ran; stopping")
    assert isinstance(err.value, OutputLocked) and err.value.exit_code == 4
    holder.release()  # not ours any more: left in place
    assert read_holder(out / ".clbox.lock")[0]["pid"] == 4242


def test_heartbeat_notices_a_takeover(tmp_path):
    out = tmp_path / "out"
    holder = lock(out, lease=1.0).acquire()
    write_remote(holder.path, lease=1.0)
    deadline = time.monotonic() + 10
    while holder.compromised is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert holder.compromised and "taken over by host render-02" in holder.compromised
    holder.release()


def test_long_command_keeps_the_lock_file_readable(tmp_path):
    out = tmp_path / "out"
    lk = lock(out, command="clbox animate " + "x" * 5000).acquire()
    assert lk.path.stat().st_size <= 1024  # filelock ignores longer markers (and would break them)
    assert lk._lease.owner is not None and lk._lease.owner.pid == os.getpid()
    assert read_holder(lk.path)[0]["command"].endswith("...")
    lk.release()


def test_unusable_folder_is_a_clbox_error(tmp_path):
    (tmp_path / "out").write_text("a file where the folder should be")
    with pytest.raises(errors.RenderError, match=f"^cannot lock {tmp_path}/out/: "):
        lock(tmp_path / "out").acquire()
    with pytest.raises(ValueError):
        lock(tmp_path / "x", lease=1.0, heartbeat=2.0)
