"""The render farm: the same frame and tile tasks on this process, a local Dask cluster or a remote one.

    from clbox.farm import make_executor
    with make_executor("local", workers=2) as ex:          # or "dask", scheduler="tcp://host:8786"
        summary = clbox.anim.sequence.run(job, executor=ex)

See docs/farm.md for running a scheduler and workers on several machines.
"""
from importlib import import_module

# name -> submodule, loaded on first use: a serial still that only parses --tiles does not pay for the
# executors and the dispatcher (about 35 ms of imports)
_WHERE = {"DEFAULT_MAX_WORKER_FAILURES": "driver", "DEFAULT_RETRIES": "driver", "Dispatcher": "driver",
          "Policy": "driver", "Rejected": "driver", "Report": "driver", "EXECUTORS": "executors",
          "DaskExecutor": "executors", "Executor": "executors", "LocalExecutor": "executors",
          "SerialExecutor": "executors", "make_executor": "executors", "parse_tiles": "tiles", "stitch": "tiles",
          "tile_grid": "tiles"}
__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted([*globals(), *_WHERE])
