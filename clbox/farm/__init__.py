"""The render farm: the same frame and tile tasks on this process, a local Dask cluster or a remote one.

    from clbox.farm import make_executor
    with make_executor("local", workers=2) as ex:          # or "dask", scheduler="tcp://host:8786"
        summary = clbox.anim.sequence.run(job, executor=ex)

See docs/farm.md for running a scheduler and workers on several machines.

The names below load their module on first use (PEP 562): a serial still that only needs
``clbox.farm.tiles`` does not pay for the driver and the executors (logging, sockets, Dask's hooks).
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .driver import DEFAULT_MAX_WORKER_FAILURES, DEFAULT_RETRIES, Dispatcher, Policy, Rejected, Report
    from .executors import EXECUTORS, DaskExecutor, Executor, LocalExecutor, SerialExecutor, make_executor
    from .tiles import parse_tiles, stitch, tile_grid

_WHERE = {
    **dict.fromkeys(("DEFAULT_MAX_WORKER_FAILURES", "DEFAULT_RETRIES", "Dispatcher", "Policy", "Rejected", "Report"),
                    "driver"),
    **dict.fromkeys(("EXECUTORS", "DaskExecutor", "Executor", "LocalExecutor", "SerialExecutor", "make_executor"),
                    "executors"),
    **dict.fromkeys(("parse_tiles", "stitch", "tile_grid"), "tiles"),
}

__all__ = ["DEFAULT_MAX_WORKER_FAILURES", "DEFAULT_RETRIES", "EXECUTORS", "DaskExecutor", "Dispatcher", "Executor",
           "LocalExecutor", "Policy", "Rejected", "Report", "SerialExecutor", "make_executor", "parse_tiles",
           "stitch", "tile_grid"]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'clbox.farm' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
