"""Executors: where tasks run, behind one interface the job code does not look behind.

``serial``  this process, no extra service (the default). Frame N is written by a background
            thread while frame N+1 renders.
``local``   a Dask ``LocalCluster`` on this machine: N worker processes, one task thread each, PoCL
            limited so that workers x PoCL threads never exceed the machine's cores.
``dask``    an existing Dask cluster (``dask scheduler`` + ``dask worker``), by scheduler address.

Dask does the scheduling, the transport and the recovery from lost workers (a task whose worker
dies is run again elsewhere); the job driver (``clbox.farm.driver``) adds what a render farm needs
on top: per-task retries that keep every failure's message, and keeping a worker that fails too
often away from the rest of a job.

The interface: ``start()``/``close()`` (or ``with``), ``submit(fn, payload, key=, exclude=,
priority=) -> handle``, ``wait(timeout) -> [(handle, outcome)]`` for finished tasks, ``drain()`` on
interruption, ``slots()`` (how many tasks to keep in flight), ``workers()`` and ``describe()``.
An outcome is the dict a task function returned, or ``{"worker", "lost": message}`` when the task
never returned one (its workers died, it was cancelled, it could not be unpickled...).

A Dask executor whose scheduler goes away mid-job (killed, its machine or the network gone) raises
``SchedulerLost`` from ``submit``/``wait`` within a bounded time (see ``DaskExecutor``), after
returning every result that had come back; nothing it does afterwards waits on the scheduler.
"""
from __future__ import annotations

import contextlib
import logging
import queue
import signal
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from ..config import Settings
from ..errors import ClboxError
from ..runtime.device import pocl_env
from .tasks import describe_error, machine_cores, worker_name

EXECUTORS = ("serial", "local", "dask")


RESULT_TIMEOUT = 120.0  # fetching a finished task's small result from its worker
HEARTBEAT = 1.0         # seconds between the client's questions to the scheduler (its workers)


class SchedulerLost(ClboxError):
    """The Dask scheduler went away mid-job: the tasks in flight went with it. What finished before
    is kept (a sequence's manifest records it); the job stops, and running it again (against a new
    scheduler) does the rest. ``with_progress`` adds what was done to the message."""

    exit_code = 5

    def __init__(self, address: str | None, reason: str = "", *, local: bool = False):
        self.address = address or "?"
        self.reason = reason
        self.local = local
        self.done: int | None = None
        self.total: int | None = None
        self.noun = "item"
        self.hint = ("run the same command again to render the rest" if local else
                     "start a scheduler and run the same command again")
        super().__init__(self._message())

    def with_progress(self, done: int, total: int, noun: str, hint: str | None = None) -> "SchedulerLost":
        self.done, self.total, self.noun = done, total, noun
        if hint is not None:
            self.hint = hint
        self.args = (self._message(),)
        return self

    def _message(self) -> str:
        what = "the local Dask cluster's scheduler" if self.local else "the Dask scheduler"
        after = ""
        if self.done is not None and self.total is not None:
            after = f" after {self.done} of {self.total} {self.noun}{'s' if self.total != 1 else ''}"
        return f"lost {what} at {self.address}{after}: {self.hint}"


class Executor:
    name = "executor"
    excludes_workers = False   # may the driver keep a failing worker away from a job
    verifies_files = False     # the client re-reads what workers wrote (catches an unshared folder)
    save_interval = 0.0        # seconds between manifest saves (0: after every frame)
    fatal_kinds: frozenset = frozenset({"output"})  # failures that stop the job (see driver)

    def __init__(self):
        self._started = False
        self.job_id = uuid.uuid4().hex[:8]

    # lifecycle
    def start(self) -> "Executor":
        if not self._started:
            try:
                self._start()
            except BaseException:  # Ctrl-C while a cluster starts: close what was started
                self._close()
                raise
            self._started = True
        return self

    def close(self) -> None:
        if self._started:
            self._started = False
            self._close()

    def __enter__(self):
        return self  # started by the first job that has work for it (start() is idempotent)

    def __exit__(self, *exc):
        self.close()

    def _start(self) -> None:
        pass

    def _close(self) -> None:
        pass

    # work
    def submit(self, fn, payload, *, key: str, exclude=frozenset(), priority: int = 0):
        raise NotImplementedError

    def wait(self, timeout: float) -> list:
        raise NotImplementedError

    def drain(self) -> list:
        return []

    def slots(self) -> int:
        return 1

    def workers(self) -> set[str]:
        return set()

    def pocl_per_host(self) -> dict | None:
        return None

    def describe(self) -> str:
        return self.name


# -------------------------------------------------------------------------------------- serial

class SerialExecutor(Executor):
    """Tasks run in this process, one at a time, in submission order; a task function with
    ``phases = (compute, finish)`` has its finish (the frame write) overlap the next compute."""

    name = "serial"

    def __init__(self, settings: Settings | None = None, renderer=None):
        super().__init__()
        self.settings = settings or Settings()
        self.renderer = renderer
        self._queue: list = []
        self._pending: tuple | None = None
        self._writing: tuple | None = None
        self._writer: ThreadPoolExecutor | None = None

    def _start(self) -> None:
        if self.renderer is None:
            from ..engine import Renderer

            self.renderer = Renderer(settings=self.settings)
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="clbox-writer")

    def _close(self) -> None:
        self.drain()
        if self._writer is not None:
            self._writer.shutdown(wait=True)
            self._writer = None

    def describe(self) -> str:
        try:
            return f"serial ({self.renderer.describe()})"
        except Exception:
            return "serial"

    def slots(self) -> int:
        return 2  # one rendering, one being written

    def workers(self) -> set[str]:
        return {worker_name()}

    def submit(self, fn, payload, *, key: str, exclude=frozenset(), priority: int = 0):
        self._queue.append((key, fn, payload))
        return key

    def _settle(self) -> list:
        if self._writing is None:
            return []
        key, fut = self._writing
        self._writing = None
        return [(key, fut.result())]

    def wait(self, timeout: float) -> list:
        if self._pending is not None:  # the frame rendered last time: its write starts now
            key, finish, payload, partial = self._pending
            self._pending = None
            assert self._writer is not None  # made by _start(): only a started executor has a frame pending
            self._writing = (key, self._writer.submit(finish, payload, partial))
        if not self._queue:
            return self._settle()
        key, fn, payload = self._queue.pop(0)
        phases = getattr(fn, "phases", None)
        if phases is None:
            out = fn(payload, renderer=self.renderer)
            return self._settle() + [(key, out)]
        compute, finish = phases
        partial = compute(payload, renderer=self.renderer)
        # frame N's write has been running while N+1 rendered; N is recorded (and an error in
        # writing it stops the job) before N+1's write starts, at the next call
        done = self._settle()
        self._pending = (key, finish, payload, partial)
        return done

    def drain(self) -> list:
        """On interruption: the frame being written completes; what was only rendered or queued is
        dropped."""
        self._queue.clear()
        self._pending = None
        try:
            return self._settle()
        except BaseException:
            return []


# ---------------------------------------------------------------------------------------- dask

class DaskExecutor(Executor):
    """Tasks run on a Dask cluster: an existing one by scheduler address, or a given Client.

    A lost scheduler is noticed within a bounded time and raised as ``SchedulerLost``: at once when
    its connection closes (a killed or stopped scheduler: Dask then cancels every future with reason
    "scheduler-connection-lost" and the client leaves status "running"), or when the scheduler has
    not answered the client's once-a-second question for its workers (the heartbeat, each question
    bounded by ``connect_timeout``) for ``connect_timeout`` seconds: a machine or network gone
    silent, a frozen process. Fetching a result keeps the heartbeat going. A future cancelled by the
    loss is not a task failure: it is neither returned nor retried. After the loss nothing waits on
    the scheduler (closing is bounded too).
    """

    name = "dask"
    excludes_workers = True
    verifies_files = True
    save_interval = 0.5
    fatal_kinds = frozenset()  # a worker that cannot write may have a broken mount: retry elsewhere

    def __init__(self, address: str | None = None, *, client=None, settings: Settings | None = None,
                 connect_timeout: float | None = None, worker_wait: float | None = None):
        super().__init__()
        self.settings = settings or Settings()
        self.address = address or self.settings.scheduler
        self.client = client
        self._own_client = client is None
        # how long to try to reach the scheduler, and to wait for its first worker
        self.connect_timeout = self.settings.connect_timeout if connect_timeout is None else connect_timeout
        self.worker_wait = self.settings.worker_wait if worker_wait is None else worker_wait
        self._done: queue.Queue = queue.Queue()
        self._futures: dict = {}
        self._workers_cache: tuple[float, dict] = (0.0, {})
        self._lock = threading.Lock()
        self._lost: str | None = None           # why the scheduler is considered gone
        self._last_contact = time.monotonic()   # the scheduler's last answer

    # lifecycle
    def _start(self) -> None:
        if self.client is None:
            self.client = self._connect()
        _QUIET.install()
        self._await_workers()
        self._last_contact = time.monotonic()

    def _connect(self):
        from distributed import Client

        addr = self.address
        if not addr:
            raise ClboxError("--executor dask needs a scheduler address: --scheduler tcp://HOST:8786 "
                             "(or CLBOX_SCHEDULER)")
        from distributed.comm.addressing import get_address_host_port

        try:
            get_address_host_port(addr)
        except ValueError as err:  # checked first: a Client built on a bad address hangs on exit
            raise ClboxError(f"--scheduler {addr!r} is not a scheduler address ({_short(err)}): "
                             f"write tcp://HOST:PORT (dask scheduler listens on 8786 by default)") from None
        try:
            return Client(addr, timeout=self.connect_timeout, set_as_default=False)
        except (OSError, TimeoutError) as err:
            raise ClboxError(f"cannot reach the Dask scheduler at {addr} ({_short(err)}): start one with "
                             f"`dask scheduler` and workers with `dask worker {addr}`, or leave out "
                             f"--scheduler to render on this machine") from None
        except (ValueError, TypeError) as err:
            raise ClboxError(f"--scheduler {addr!r} is not a scheduler address ({_short(err)}): "
                             f"write tcp://HOST:8786") from None

    def _await_workers(self) -> None:
        try:
            self.client.wait_for_workers(1, timeout=self.worker_wait)
        except (TimeoutError, OSError):
            where = self.address or "the scheduler"
            self._close()
            raise ClboxError(f"the Dask scheduler at {where} has no workers (waited {self.worker_wait:g} s): "
                             f"start some with `dask worker {where}`") from None

    def _close(self) -> None:
        self._cancel_all()
        if self.client is not None and self._own_client:
            try:
                if self._lost:  # nothing to say goodbye to: a short bound (Dask's is twice its timeout)
                    self.client.close(timeout=min(self.connect_timeout, 5.0))
                else:
                    self.client.close()
            except Exception:  # pragma: no cover - closing a broken connection
                pass
            self.client = None

    # the scheduler's health
    def _gone(self) -> bool:
        """Is the scheduler gone (or known to be)? Never waits on it."""
        if self._lost is None and self.client is not None and self._started:
            status = getattr(self.client, "status", "running")
            if status != "running":
                self._mark_lost(f"the connection closed (client {status})")
        return self._lost is not None

    def _mark_lost(self, reason: str) -> None:
        if self._lost is None:
            self._lost = reason
            _QUIET.quiet_for(30.0)  # Dask's own reports of the loss, and of closing after it

    def _check_scheduler(self) -> None:
        """Raise SchedulerLost if the scheduler is gone (or has not answered for too long)."""
        if self._started and not self._gone():
            self._worker_threads(max_age=HEARTBEAT)  # the heartbeat: notes contact, or its absence
        if self._started and self._gone():
            raise SchedulerLost(self.address or self._scheduler_address(), self._lost or "",
                                local=self.name == "local")

    def _scheduler_address(self) -> str | None:
        try:
            return self.client.scheduler.address
        except Exception:
            return None

    def describe(self) -> str:
        info = self._worker_threads(max_age=0)
        hosts = len(self.pocl_per_host() or {})
        n, t = len(info), sum(info.values())
        return (f"{self.name} ({n} worker{'s' if n != 1 else ''}, {t} thread{'s' if t != 1 else ''} on {hosts} "
                f"host{'s' if hosts != 1 else ''}, scheduler {self.client.scheduler.address})")

    # cluster state
    def _worker_threads(self, max_age: float = 1.0) -> dict:
        t, info = self._workers_cache
        if time.monotonic() - t > max_age and not self._gone():
            try:
                info = dict(self.client.nthreads(callback_timeout=self.connect_timeout))
                self._last_contact = time.monotonic()
            except Exception:
                silent = time.monotonic() - self._last_contact
                if self._started and silent >= self.connect_timeout:
                    self._mark_lost(f"no answer for {silent:.0f} s")
            self._workers_cache = (time.monotonic(), info)
        return info

    def workers(self) -> set[str]:
        return set(self._worker_threads())

    def slots(self) -> int:
        return max(2, 2 * sum(self._worker_threads().values()))

    def pocl_per_host(self) -> dict | None:
        try:
            workers = self.client.scheduler_info(n_workers=-1)["workers"]
        except Exception:
            return {}
        per: dict[str, int] = {}
        for w in workers.values():
            per[w.get("host", "")] = per.get(w.get("host", ""), 0) + 1
        return per

    # work
    def submit(self, fn, payload, *, key: str, exclude=frozenset(), priority: int = 0):
        if self._gone():
            self._check_scheduler()
        self._submit(_DaskTask(key, fn, payload, priority, frozenset(exclude)))
        return key

    def _submit(self, task: "_DaskTask") -> None:
        kw = {}
        if task.exclude:
            task.allowed = frozenset(self.workers() - task.exclude)
            kw = {"workers": sorted(task.allowed), "allow_other_workers": False}
        task.tries += 1
        fut = self.client.submit(task.fn, task.payload, key=f"{task.key}-{self.job_id}-{task.tries}", pure=False,
                                 priority=task.priority, retries=0, **kw)
        task.future = fut
        with self._lock:
            self._futures[fut.key] = task
        fut.add_done_callback(self._done.put)

    def _reroute(self) -> None:
        """A task kept to some workers (others were taken out of the job) waits for ever if all of
        them leave the cluster: send it again to the workers there are now."""
        with self._lock:
            stuck = [t for t in self._futures.values() if t.allowed is not None and t.future.status == "pending"]
        if not stuck:
            return
        present = self.workers()
        for t in stuck:
            if not (t.allowed & present) and (present - t.exclude):
                with self._lock:
                    self._futures.pop(t.future.key, None)
                t.future.cancel()
                self._submit(t)

    def wait(self, timeout: float) -> list:
        """Finished tasks' outcomes; SchedulerLost once the scheduler is gone (the results that came
        back before it went are returned first, by the call before)."""
        self._check_scheduler()
        out: list[tuple] = []
        deadline = time.monotonic() + timeout
        while True:  # in slices, so that a closed connection is seen within 0.25 s
            try:
                fut = self._done.get(timeout=max(0.0, min(0.25, deadline - time.monotonic())))
                break
            except queue.Empty:
                if self._gone() or time.monotonic() >= deadline:
                    if not self._gone():
                        self._reroute()
                    return out
        while True:
            got = self._outcome(fut)
            if got is not None:
                out.append(got)
            try:
                fut = self._done.get_nowait()
            except queue.Empty:
                return out

    def _outcome(self, fut) -> tuple | None:
        with self._lock:
            task = self._futures.pop(fut.key, None)
        if task is None:  # replaced by a re-routed copy, or already handled
            fut.release()
            return None
        try:
            if self._gone():  # its result went with the scheduler
                return None
            result = self._fetch(fut)
        except Exception as err:
            if getattr(err, "reason", None) == "scheduler-connection-lost" or self._gone():
                self._mark_lost("the connection closed")
                return None  # not the task's failure: the job stops (SchedulerLost)
            worker = getattr(getattr(err, "last_worker", None), "address", None) or "?"
            name = type(err).__name__
            if name == "KilledWorker":
                msg = f"every worker that ran it died ({_short(err)})"
            elif name in ("CancelledError", "FutureCancelledError"):
                msg = "the task was cancelled"
            else:
                msg = describe_error(err)
            result = {"worker": worker, "lost": msg}
        finally:
            fut.release()
        return task.key, result

    def _fetch(self, fut: Any) -> Any:
        """A finished future's result (fetched through the scheduler), waiting at most RESULT_TIMEOUT
        and no longer than the scheduler answers the heartbeat: fetched in a daemon thread while this
        one keeps asking. A scheduler lost meanwhile raises SchedulerLost (the fetch is abandoned)."""
        if fut.status != "finished":  # an error or a cancellation: nothing to fetch
            return fut.result(timeout=RESULT_TIMEOUT)
        box: dict = {}
        got = threading.Event()

        def fetch() -> None:
            try:
                box["result"] = fut.result(timeout=RESULT_TIMEOUT)
            except BaseException as err:
                box["error"] = err
            finally:
                got.set()

        threading.Thread(target=fetch, name="clbox-result", daemon=True).start()
        while not got.wait(0.25):
            self._worker_threads(max_age=HEARTBEAT)
            if self._gone():
                raise SchedulerLost(self.address, self._lost or "", local=self.name == "local")
        if "error" in box:
            raise box["error"]
        return box["result"]

    def _cancel_all(self) -> None:
        with self._lock:
            futs = [t.future for t in self._futures.values()]
        if futs and self.client is not None and not self._gone():
            try:
                self.client.cancel(futs)
            except Exception:
                pass

    def drain(self) -> list:
        """On interruption: what has finished is kept, what has not is cancelled (a frame being
        written still lands atomically, or not at all)."""
        self._cancel_all()
        out: list[tuple] = []
        while True:
            try:
                fut = self._done.get_nowait()
            except queue.Empty:
                with self._lock:
                    self._futures.clear()
                return out
            if fut.status == "finished":
                got = self._outcome(fut)
                if got is not None:
                    out.append(got)


class _ConnectionLossFilter(logging.Filter):
    """Drops Dask's log records (below CRITICAL) about a client's connection to its scheduler
    closing, and, for a while after an executor has lost its scheduler, every record of the loggers
    that report the loss and the closing after it: SchedulerLost says it in one line. Installed once,
    on those loggers; everything else passes."""

    LOGGERS = ("distributed.client", "distributed.batched", "distributed.core", "distributed.comm",
               "distributed.comm.core", "distributed.comm.tcp", "distributed.utils", "distributed.deploy.spec")
    _WORDS = ("comm closed", "reconnect", "stream closed", "connection to the scheduler", "closing client")
    _ERRORS = ("CommClosedError", "StreamClosedError")

    def __init__(self):
        super().__init__()
        self._until = 0.0
        self._installed = False

    def install(self) -> None:
        if not self._installed:
            self._installed = True
            for name in self.LOGGERS:
                logging.getLogger(name).addFilter(self)

    def quiet_for(self, seconds: float) -> None:
        self._until = max(self._until, time.monotonic() + seconds)

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno >= logging.CRITICAL:
            return True
        if time.monotonic() < self._until:
            return False
        exc = record.exc_info[1] if record.exc_info else None
        if exc is not None and type(exc).__name__ in self._ERRORS:
            return False
        try:
            text = record.getMessage().lower()
        except Exception:  # pragma: no cover - a malformed record: let logging report it
            return True
        return not any(w in text for w in self._WORDS)


_QUIET = _ConnectionLossFilter()


class _DaskTask:
    __slots__ = ("key", "fn", "payload", "priority", "exclude", "allowed", "future", "tries")

    def __init__(self, key, fn, payload, priority, exclude):
        self.key, self.fn, self.payload, self.priority, self.exclude = key, fn, payload, priority, exclude
        self.allowed = None
        self.future = None
        self.tries = 0


class LocalExecutor(DaskExecutor):
    """A Dask LocalCluster on this machine: N worker processes with 1 task thread each, their PoCL
    devices sized so that N x PoCL threads <= the machine's cores."""

    name = "local"
    fatal_kinds = frozenset({"output"})  # every worker writes into this machine's folder

    def __init__(self, workers: int | None = None, *, settings: Settings | None = None,
                 pocl_threads: int | None = None):
        super().__init__(None, settings=settings)
        self.address = None  # the cluster's own, once started
        cores = machine_cores()
        self.n_workers = int(workers) if workers else default_local_workers()
        if self.n_workers < 1:
            raise ClboxError(f"--workers {workers}: need at least 1 worker")
        self.pocl_threads = pocl_threads or max(1, cores // self.n_workers)
        self.cluster: Any = None  # a distributed.LocalCluster (untyped), once started

    def _start(self) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:  # pragma: no cover
            raise ClboxError("the local and dask executors need Dask: pip install distributed") from None
        _QUIET.install()
        try:
            with _sigint_ignored():  # the worker processes inherit it
                self.cluster = LocalCluster(n_workers=self.n_workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, env=pocl_env(self.pocl_threads),
                                            silence_logs=logging.ERROR, host="127.0.0.1",
                                            preload=["clbox.farm.worker_setup"],
                                            # no dashboard; the scheduler's small health/metrics HTTP
                                            # server on a free loopback port, not on 8787
                                            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
                self.client = Client(self.cluster, set_as_default=False)
            self._own_client = True
            self.address = self.cluster.scheduler_address
        except Exception as err:
            self._close()
            raise ClboxError(f"could not start a local Dask cluster of {self.n_workers} workers: "
                             f"{_short(err)}") from None
        self._await_workers()

    def _close(self) -> None:
        lost = self._lost is not None
        super()._close()
        if self.cluster is not None:
            try:
                if lost:  # its workers are stopped without asking the dead scheduler (30 s per try)
                    import dask

                    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
                        self.cluster.close(timeout=max(10.0, self.connect_timeout))
                else:
                    self.cluster.close()
            except Exception:  # pragma: no cover
                pass
            self.cluster = None

    def describe(self) -> str:
        t = self.pocl_threads
        return f"local ({self.n_workers} workers x {t} PoCL thread{'s' if t != 1 else ''})"


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while a LocalCluster starts, so that its worker processes inherit "ignored"
    (Python then installs no KeyboardInterrupt handler in them): Ctrl-C in the terminal reaches the
    whole process group, and only this process should act on it, closing the cluster in order. A
    worker restarted later ignores it through the preload ``clbox.farm.worker_setup``. (A Ctrl-C
    during the second or so of start-up is lost.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def default_local_workers() -> int:
    """Workers for --executor local without --workers: one per core (each with one PoCL thread)."""
    return max(1, machine_cores())


def _short(err: BaseException) -> str:
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return text[:300]


def make_executor(kind: str | None = None, *, workers: int | None = None, scheduler: str | None = None,
                  settings: Settings | None = None, renderer=None) -> Executor:
    """The executor a command asked for; a scheduler address (given, or the settings') implies dask,
    --workers implies local."""
    settings = settings or Settings()
    scheduler = scheduler or (settings.scheduler if kind in (None, "dask") else None)
    if kind is None:
        kind = "dask" if scheduler else ("local" if workers else "serial")
    if kind not in EXECUTORS:
        raise ClboxError(f"--executor {kind!r}: use one of {', '.join(EXECUTORS)}")
    if scheduler and kind != "dask":
        raise ClboxError(f"--scheduler needs --executor dask (got --executor {kind})")
    if workers and kind != "local":
        raise ClboxError("--workers is for --executor local (the dask executor uses the cluster's workers)")
    if kind == "serial":
        return SerialExecutor(settings, renderer=renderer)
    if kind == "local":
        return LocalExecutor(workers, settings=settings)
    return DaskExecutor(scheduler, settings=settings)
