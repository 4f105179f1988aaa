"""The lock a render job holds on its output, as a lease, so two jobs never write into one place.

A sequence locks its folder (``out/.clbox.lock``); a still locks its own file (``out/.pic.png.clbox-lock``).
The lock is taken before anything is written and held for the whole job. It works on a folder shared
between machines: the holder renews it as a lease, and a waiter takes over a lease it has seen unchanged
for ``lease`` seconds on its *own* monotonic clock (no trust in clocks agreeing between machines).

What filelock (4.6) gives, used as is through ``filelock.SoftFileLease``:

- atomic creation of the marker (``O_CREAT|O_EXCL``), and removal on release only while it is still ours;
- the heartbeat: a daemon thread that touches the marker every ``heartbeat`` seconds (default lease/3), stops
  on release, and reports (``compromise`` / ``on_compromise``) when the marker is gone or no longer ours;
- same-host dead-owner detection: ``os.kill(pid, 0)`` plus the ``/proc/PID/stat`` start time (and boot id),
  so a killed job is taken over at once and a reused pid is not mistaken for the holder;
- expiry on the waiter's monotonic clock, and race-safe takeover: the stale marker is swapped out with an
  atomic ``renameat2(RENAME_EXCHANGE)`` against a marker already written, so two takers cannot both win.

What it lacks, written here:

- our owner record (host, pid, user, start time, command line, job): filelock's marker is its own
  ``filelock/2`` key=value format, whose reader keeps unknown keys harmlessly, so the record goes in as one
  more line, ``clbox={JSON}``, written with the marker (hook ``_write_lock_info``). Peers drop a marker over
  1024 bytes as malformed and could break it, so the command is shortened to keep the marker under that;
- who was taken over, and why: filelock takes over silently, so the hook ``_take_over`` reads the victim's
  record first; the reason comes from our own watch of the file (the lease ran out, or it did not and
  filelock found the process dead);
- ``wait`` with an ``on_wait`` callback each poll, the messages, and ``check()`` for the job between frames.

The two hooks are private filelock methods (checked against 4.6.1; the tests fail if they stop being
called). Limit: takeover of an *expired* lease needs RENAME_EXCHANGE, which NFS and SMB do not offer;
there filelock fails closed (the waiter keeps waiting until the lock file is removed by hand), and a dead
holder on the same host is not taken over either. Exclusion itself never depends on it.
"""
from __future__ import annotations

import contextlib
import getpass
import json
import os
import socket
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

from filelock import LeaseSettingsMismatch, SoftFileLease, Timeout

from clbox.errors import ClboxError, RenderError

LEASE_SECONDS = 30.0
_MARKER_LIMIT = 1000  # filelock reads at most 1024 bytes of a marker; a longer one reads as malformed
_RECORD_KEY = "clbox="
_FIELDS = ("host", "pid", "user", "start", "command", "job")


class OutputLocked(ClboxError):
    """Another job holds the lock on this output (or took it over from this one)."""

    exit_code = 4

    def __init__(self, message: str, holder: dict | None = None):
        super().__init__(message)
        self.holder = holder


class LockLost(OutputLocked):
    """The lock this job held was taken over while it ran: stop before writing more."""


def lock_path_for(target: Path, kind: Literal["folder", "file"]) -> Path:
    """Where the lock file of an output lives: in the folder, or beside the still it locks."""
    target = Path(target)
    if kind == "folder":
        return target / ".clbox.lock"
    if kind == "file":
        return target.parent / f".{target.name}.clbox-lock"
    raise ValueError(f"kind must be 'folder' or 'file', not {kind!r}")


def read_holder(path: Path) -> tuple[dict, tuple] | None:
    """The holder recorded in a lock file and a key that changes on every heartbeat, or None if absent.

    Falls back to filelock's own pid/host lines when our record is missing (a marker being written)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        data = os.read(fd, 4 * _MARKER_LIMIT)
    finally:
        os.close(fd)
    lines = data.decode("utf-8", "replace").splitlines()
    fields = dict(line.partition("=")[::2] for line in lines if "=" in line)
    pid = fields.get("pid", "?")
    holder: dict[str, Any] = {"host": fields.get("host", "?"), "pid": int(pid) if pid.isdigit() else pid,
                              "user": "?", "start": "?", "command": "?", "job": "?"}
    with contextlib.suppress(ValueError, TypeError):
        record = json.loads(fields.get(_RECORD_KEY[:-1], ""))
        holder.update({k: record[k] for k in _FIELDS if k in record})
    holder["token"] = fields.get("token")
    return holder, (st.st_ino, st.st_mtime_ns, st.st_ctime_ns, st.st_size)


def describe(holder: dict) -> str:
    """'host H pid P (user U) since T': who holds a lock, for messages."""
    return f"host {holder['host']} pid {holder['pid']} (user {holder['user']}) since {holder['start']}"


def _user() -> str:
    try:
        return getpass.getuser()
    except Exception:  # no login name, no passwd entry (containers)
        return str(os.getuid()) if hasattr(os, "getuid") else "?"


def _record_line(record: dict, budget: int) -> bytes:
    """Our record as one ``clbox={JSON}`` line of at most ``budget`` bytes, shortening the command."""
    record = dict(record)
    while True:
        line = (_RECORD_KEY + json.dumps(record, separators=(",", ":")) + "\n").encode("ascii")
        if len(line) <= budget:
            return line
        if not record["command"]:
            return b""  # a host name near filelock's limit: filelock's own pid/host must do
        cut = len(record["command"]) - (len(line) - budget) - 3
        record["command"] = record["command"][: max(cut, 0)] + "..." if cut > 0 else ""


class _Lease(SoftFileLease):
    """SoftFileLease whose marker carries our record, and which notes whom it takes over."""

    record: dict = {}  # set after construction: filelock's metaclass vets constructor arguments
    victim: tuple[dict, tuple] | None = None

    def _write_lock_info(self, fd: int) -> None:  # type: ignore[override]  # filelock's base stub is static
        super()._write_lock_info(fd)
        data = _record_line(self.record, _MARKER_LIMIT - os.fstat(fd).st_size)
        while data:
            data = data[os.write(fd, data):]

    def _take_over(self, marker: os.stat_result, breaker_pid: int | None) -> None:
        seen = read_holder(Path(self.lock_file))
        self.victim = seen if seen is not None and seen[1][0] == marker.st_ino else None
        super()._take_over(marker, breaker_pid)


class OutputLock:
    """The lock on one output folder (``kind="folder"``) or still image (``kind="file"``), held as a lease.

    ``acquire()`` before writing anything; call ``check()`` between frames; ``release()`` at the end (or use
    ``with``). After a takeover of a crashed holder, ``took_over`` says whom, for the CLI to print."""

    def __init__(self, target: Path, *, kind: Literal["folder", "file"], job: str, command: str,
                 lease: float = LEASE_SECONDS, heartbeat: float | None = None):
        if not 0 < lease < float("inf") or (heartbeat is not None and not 0 < heartbeat < lease):
            raise ValueError(f"need 0 < heartbeat < lease, got lease={lease!r} heartbeat={heartbeat!r}")
        self.target = Path(target)
        self.kind = kind
        self.path = lock_path_for(self.target, kind)
        self.lease = float(lease)
        self.heartbeat = heartbeat
        self.record = {"host": socket.gethostname(), "pid": os.getpid(), "user": _user(), "start": "",
                       "command": command, "job": job}
        self.took_over: str | None = None
        self.compromised: str | None = None
        self._lease: _Lease | None = None

    @property
    def shown(self) -> str:
        """The output as messages name it: ``out/`` for a folder, ``out/pic.png`` for a still."""
        text = str(self.target)
        return text if self.kind == "file" or text.endswith("/") else text + "/"

    @property
    def held(self) -> bool:
        return self._lease is not None and self._lease.is_locked

    def acquire(self, wait: bool = False, on_wait: Callable[[dict, float], None] | None = None,
                poll: float = 0.5, timeout: float | None = None) -> "OutputLock":
        """Take the lock, or raise OutputLocked (at once unless ``wait``; after ``timeout`` s if given).

        Waiting calls ``on_wait(holder, waited_seconds)`` each poll. The folder is created if missing:
        the one change made before the lock is held."""
        if self.held:
            return self
        try:
            return self._acquire(wait, on_wait, poll, timeout)
        except OSError as err:  # a read-only or vanished folder: say so, without a traceback
            raise RenderError(f"cannot lock {self.shown}: {err.strerror or err}") from err

    def _acquire(self, wait, on_wait, poll, timeout) -> "OutputLock":
        (self.target if self.kind == "folder" else self.target.parent).mkdir(parents=True, exist_ok=True)
        self.record["start"] = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        self.took_over = self.compromised = None
        lease = _Lease(self.path, lease_duration=self.lease, heartbeat_interval=self.heartbeat,
                       on_compromise=self._on_compromise, thread_local=False)
        lease.record = self.record
        began = time.monotonic()
        seen: tuple[tuple, float] | None = None  # (key of the holder's file, when first seen unchanged)
        holder: dict | None = None
        vanished = 0
        while True:
            now_seen = read_holder(self.path)
            if now_seen is not None and (seen is None or seen[0] != now_seen[1]):
                seen = (now_seen[1], time.monotonic())
            holder = now_seen[0] if now_seen is not None else holder
            lease.victim = None
            with contextlib.suppress(Timeout, LeaseSettingsMismatch):  # held; a mismatch also means held
                lease.acquire(blocking=False)
            if lease.is_locked:
                break
            waited = time.monotonic() - began
            if now_seen is None and vanished < 3:  # released between our look and our try: try again
                vanished += 1
                continue
            vanished = 0
            if holder is None:
                holder = {k: "?" for k in _FIELDS}
            if not wait:
                raise OutputLocked(f"{self.shown} is being rendered by {describe(holder)} "
                                   f"(job {holder['job']}: {holder['command']}); --wait to wait for it", holder)
            if timeout is not None and waited >= timeout:
                raise OutputLocked(f"{self.shown} is still being rendered by {describe(holder)} "
                                   f"(job {holder['job']}: {holder['command']}) after waiting {waited:.0f} s",
                                   holder)
            if on_wait is not None:
                on_wait(dict(holder), waited)
            time.sleep(poll)
        self._lease = lease
        if lease.victim is not None:
            victim, key = lease.victim
            quiet = time.monotonic() - seen[1] if seen is not None and seen[0] == key else 0.0
            why = (f"its lease expired (no heartbeat seen for {quiet:.0f} s)" if quiet >= self.lease
                   else "its process is no longer running")
            self.took_over = f"took over the lock of {describe(victim)}: {why}"
        return self

    def _on_compromise(self, loss) -> None:
        """Heartbeat thread: the marker is gone or someone else's. Only note it; the job stops at check()."""
        self.compromised = self.compromised or self._lost_message(loss)

    def _lost_message(self, loss=None) -> str:
        now = read_holder(self.path)
        if now is None:
            return f"the lock on {self.shown} was removed while this job ran; stopping"
        if self._lease is not None and now[0]["token"] == self._lease.token:  # still ours, but not renewable
            why = getattr(loss, "error", None) or getattr(loss, "reason", "unknown error")
            return f"the lock on {self.shown} could not be renewed ({why}) while this job ran; stopping"
        return f"the lock on {self.shown} was taken over by {describe(now[0])} while this job ran; stopping"

    def _still_ours(self) -> bool:
        lease = self._lease
        for attempt in range(2):  # a peer's takeover attempt can swap the marker aside for an instant
            now = read_holder(self.path)
            if now is not None and lease is not None and now[0]["token"] == lease.token:
                return True
            if attempt == 0:
                time.sleep(0.05)
        return False

    def check(self) -> None:
        """Raise LockLost if another job took this lock over (this one stalled past its lease)."""
        if self._lease is None:
            raise RuntimeError(f"the lock on {self.shown} is not held")
        if self.compromised is None and (self._lease.compromise is not None or not self._still_ours()):
            self.compromised = self._lost_message()
        if self.compromised is not None:
            raise LockLost(self.compromised)

    def release(self) -> None:
        """Stop the heartbeat and remove the lock file if it is still ours (filelock checks the inode)."""
        lease, self._lease = self._lease, None
        if lease is not None:
            lease.release()

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
