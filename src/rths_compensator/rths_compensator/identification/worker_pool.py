"""Worker processes for identification's independent fits, one per core.

A fit's many small steps hold Python's lock between its filter and LAPACK calls, so fits on
threads run little faster than one after another; in processes they run side by side.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from rths_msgs_py.blas import limit_blas_threads


def worker_count(requested: int | None = None) -> int:
    """``requested`` workers (``None``: one per core this process may run on).

    One, that is none besides this process, in a daemonic process (a Dask worker's, a pool's
    of the standard library before Python 3.9), which may not start processes.
    """
    if multiprocessing.current_process().daemon:
        return 1
    return len(os.sched_getaffinity(0)) if requested is None else requested


def worker_pool(
    workers: int, *, initializer: Callable[..., None], initargs: tuple[Any, ...]
) -> ProcessPoolExecutor:
    """``workers`` processes, each started by ``initializer(*initargs)``.

    Forked where this process runs no other thread: at once, sharing what this process has
    imported and computed, and a script that calls it needs no main guard. Spawned where it
    does (a node, a test runner, a progress bar's monitor): a forked child would inherit those
    threads' locks in whatever state they were in. The workers run BLAS on one thread each and
    ignore Ctrl-C; the process that started them stops them (``shutdown(cancel_futures=True)``
    lets the fits under way end).
    """
    method = 'fork' if threading.active_count() == 1 else 'spawn'
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context(method),
        initializer=_start_worker,
        initargs=(initializer, initargs),
    )


def _start_worker(initializer: Callable[..., None], initargs: tuple[Any, ...]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    limit_blas_threads(1)  # one process per core already: more threads would wait for each other
    initializer(*initargs)
