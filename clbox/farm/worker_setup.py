"""Dask worker preload of the local executor (``preload=["clbox.farm.worker_setup"]``).

A local cluster's worker processes share the terminal's process group with the client, so Ctrl-C
reaches them too; the client alone decides what an interruption means (keep what finished, cancel
the rest, write the manifest, close the cluster), so its workers ignore SIGINT instead of dying
with tracebacks of their own. Workers started by hand with ``dask worker`` do not need it: Ctrl-C in
their own terminal should stop them.
"""
from __future__ import annotations

import signal
import threading


def dask_setup(worker=None) -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
