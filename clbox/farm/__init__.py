"""The render farm: the same frame and tile tasks on this process, a local Dask cluster or a remote one.

    from clbox.farm import make_executor
    with make_executor("local", workers=2) as ex:          # or "dask", scheduler="tcp://host:8786"
        summary = clbox.anim.sequence.run(job, executor=ex)

See docs/farm.md for running a scheduler and workers on several machines.
"""
from .driver import DEFAULT_MAX_WORKER_FAILURES, DEFAULT_RETRIES, Dispatcher, Policy, Rejected, Report
from .executors import EXECUTORS, DaskExecutor, Executor, LocalExecutor, SerialExecutor, make_executor
from .tiles import parse_tiles, stitch, tile_grid

__all__ = ["DEFAULT_MAX_WORKER_FAILURES", "DEFAULT_RETRIES", "EXECUTORS", "DaskExecutor", "Dispatcher", "Executor",
           "LocalExecutor", "Policy", "Rejected", "Report", "SerialExecutor", "make_executor", "parse_tiles",
           "stitch", "tile_grid"]
