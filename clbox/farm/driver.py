"""The job driver: items (frames or tiles) -> tasks on an executor, with the farm's failure policy.

* Items are grouped into tasks of ``chunk`` items in the order given (so ``--order bisect`` puts a
  preview of the whole motion first); at most ``executor.slots()`` tasks are in flight, so the order
  holds on the cluster too and a worker taken out of the job gets at most its current tasks.
* An item that fails is retried (``retries`` times, default 3) as a task of its own, first in line;
  every failure's message is kept with the attempt number and the worker that ran it. Errors in the
  input (an invalid scene) are not retried: they would fail anywhere.
* A worker that fails ``max_worker_failures`` tasks of a job (default 3) gets no more tasks of it;
  when every worker is out, the remaining items fail with that reason.
* A worker lost mid-task is Dask's to handle: the task runs again on another worker (and comes back
  as a failure, retried like any other, only if every worker that ran it died).
* Each item is completed once: a result for an item already done is ignored.
* A lost Dask scheduler (``SchedulerLost``, raised by the executor within a bounded time) stops the
  job: the items that finished are kept, the message says how many of how many.
* Where every worker writes into this machine's output folder (serial, local), a failure to write
  there (disk full, read-only, no permission) stops the job with that error: every later frame
  would fail the same way. On a cluster it is one worker's failure (its mount may be the broken one).

The caller's ``on_done(item, result, outcome)`` records a finished item (and may raise
``Rejected`` to turn it into a failure, e.g. when the client cannot see the file a worker wrote).
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from ..errors import ClboxError, RenderError
from .executors import SchedulerLost

DEFAULT_RETRIES = 3
DEFAULT_MAX_WORKER_FAILURES = 3


class Rejected(Exception):
    """Raised by on_done: the item's result is not acceptable; count it as a failed attempt."""

    def __init__(self, message: str, retryable: bool = True):
        super().__init__(message)
        self.retryable = retryable


@dataclass
class Policy:
    retries: int = DEFAULT_RETRIES
    max_worker_failures: int = DEFAULT_MAX_WORKER_FAILURES
    chunk: int = 1

    def __post_init__(self):
        for name, lo in (("retries", 0), ("max_worker_failures", 1), ("chunk", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                flag = "--" + name.replace("_", "-")
                raise ClboxError(f"{flag} {v!r}: must be a whole number >= {lo}")


@dataclass
class Report:
    done: list = field(default_factory=list)                 # items, in completion order
    failed: dict = field(default_factory=dict)               # item -> final message
    attempts: dict = field(default_factory=dict)             # item -> attempts made
    errors: dict = field(default_factory=dict)               # item -> ["attempt n on W: message", ...]
    blocked: dict = field(default_factory=dict)              # worker -> its failure count
    worker_failures: dict = field(default_factory=dict)      # worker -> failed tasks of this job
    lost: int = 0                                            # tasks that came back without a result


class Dispatcher:
    def __init__(self, executor, fn, items: list, make_payload: Callable[[list, dict], dict], *,
                 policy: Policy | None = None, on_done: Callable | None = None,
                 on_failed: Callable | None = None, on_tick: Callable | None = None, label: str = "item"):
        self.executor, self.fn, self.items = executor, fn, list(items)
        self.make_payload = make_payload
        self.policy = policy or Policy()
        self.on_done = on_done or (lambda item, result, outcome: None)
        self.on_failed = on_failed or (lambda item, message: None)
        self.on_tick = on_tick or (lambda dispatcher: None)
        self.label = label
        self.report = Report()
        self.in_flight: dict[str, list] = {}
        self._seq = 0

    # -- the loop ---------------------------------------------------------------------------------
    def run(self) -> Report:
        k = self.policy.chunk
        todo = deque(self.items[i:i + k] for i in range(0, len(self.items), k))
        self._finished: set = set()
        try:
            while todo or self.in_flight:
                self._fill(todo)
                for key, outcome in self.executor.wait(timeout=0.25):
                    self._settle(key, outcome, todo)
                self.on_tick(self)
        except BaseException as err:
            # Interrupted (or stopped by an error): keep what has finished (the serial executor
            # completes the frame being written), drop the rest; the caller saves, and re-raises.
            try:
                for key, outcome in self.executor.drain():
                    self._settle(key, outcome, deque(), final=True)
            except Exception:  # recording failed too (e.g. the manifest's disk is full): the
                pass           # first error is the one to report
            if isinstance(err, SchedulerLost) and err.done is None:
                err.with_progress(len(self.report.done), len(self.items), self.label)
            raise
        return self.report

    def _fill(self, todo: deque) -> None:
        while todo and len(self.in_flight) < self.executor.slots():
            items = todo.popleft()
            exclude = set(self.report.blocked) if self.executor.excludes_workers else set()
            if exclude and not (self.executor.workers() - exclude):
                n = self.policy.max_worker_failures
                for batch in [items, *todo]:
                    for item in batch:
                        self._fail(item, f"no worker left for this job: every worker failed {n} of its tasks")
                todo.clear()
                return
            attempts = {}
            for item in items:
                self.report.attempts[item] = attempts[item] = self.report.attempts.get(item, 0) + 1
            retry = any(a > 1 for a in attempts.values())
            self._seq += 1
            key = f"{self.label}-{_name(items)}-a{max(attempts.values())}"
            priority = 1_000_000 if retry else -self._seq  # retries first, then the given order
            payload = self.make_payload(items, attempts)
            key = self.executor.submit(self.fn, payload, key=key, exclude=exclude, priority=priority)
            self.in_flight[key] = items

    def _settle(self, key: str, outcome: dict, todo: deque, final: bool = False) -> None:
        items = self.in_flight.pop(key, None)
        if items is None:
            return
        worker = outcome.get("worker") or "?"
        failed = {}
        fatal = None
        if "lost" in outcome:
            self.report.lost += 1
            failed = {item: (outcome["lost"], True) for item in items}
        else:
            done = outcome.get("done", {})
            for item, (message, retryable, *kind) in outcome.get("failed", {}).items():
                failed[item] = (message, retryable)
                if kind and kind[0] in self.executor.fatal_kinds:
                    fatal = fatal or message
            for item in items:
                if item in failed:
                    continue
                if item not in done:
                    failed[item] = ("the task returned no result for it", True)
                    continue
                if item in self._finished:
                    continue  # already completed by another attempt: never counted twice
                try:
                    self.on_done(item, done[item], outcome)
                except Rejected as err:
                    failed[item] = (str(err), err.retryable)
                    continue
                self._finished.add(item)
                self.report.done.append(item)
        if not failed:
            return
        counts = self.report.worker_failures
        counts[worker] = counts.get(worker, 0) + 1
        if (self.executor.excludes_workers and worker != "?" and
                counts[worker] >= self.policy.max_worker_failures):
            self.report.blocked[worker] = counts[worker]
        for item, (message, retryable) in failed.items():
            if item in self._finished:
                continue
            n = self.report.attempts.get(item, 1)
            self.report.errors.setdefault(item, []).append(f"attempt {n} on {worker}: {message}")
            if not final and retryable and n <= self.policy.retries and not fatal:
                todo.appendleft([item])
            else:
                self._fail(item, message)
        if fatal and not final:
            # the output folder itself refuses the frames (full, read-only, no permission): every
            # later frame would fail the same way, so the job stops with that error
            raise RenderError(fatal)

    def _fail(self, item, message: str) -> None:
        self.report.failed[item] = message
        self.on_failed(item, message)

    # -- for progress lines -------------------------------------------------------------------------
    def running(self) -> int:
        return len(self.in_flight)


def _name(items: list) -> str:
    def one(x):
        return f"{x:04d}" if isinstance(x, int) else str(x)

    return one(items[0]) if len(items) == 1 else f"{one(items[0])}+{len(items) - 1}"
