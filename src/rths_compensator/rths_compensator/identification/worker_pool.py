"""Worker processes for identification's independent fits, one per core.

A fit's many small steps hold Python's lock between its filter and LAPACK calls, so fits on
threads run little faster than one after another; in processes they run side by side.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from rths_msgs_py.blas import limit_blas_threads
from rths_msgs_py.errors import RthsError

WORKERS_ENV = 'RTHS_WORKERS'
"""The environment variable that caps the workers (``1``: none; a lab computer running a test,
a test suite that runs its tests side by side)."""


class WorkerCountError(RthsError, ValueError):
    """A worker count that is not a whole number of at least one; the message names it."""


def worker_count(requested: int | None = None) -> int:
    """``requested`` workers (``None``: :data:`WORKERS_ENV`, or one per core this may run on).

    One, that is none besides this process, in a daemonic process (a Dask worker's, a pool's
    of the standard library before Python 3.9), which may not start processes.

    Raises:
        WorkerCountError: :data:`WORKERS_ENV` is not a whole number of at least 1.

    """
    if multiprocessing.current_process().daemon:
        return 1
    if requested is not None:
        return requested
    given = os.environ.get(WORKERS_ENV, '').strip()
    if not given:
        return len(os.sched_getaffinity(0))
    try:
        count = int(given)
    except ValueError:
        count = 0
    if count < 1:
        msg = f'{WORKERS_ENV}: must be a whole number of at least 1, got {given!r}'
        raise WorkerCountError(msg)
    return count


def worker_pool(workers: int, *, shared: Any) -> ProcessPoolExecutor:
    """``workers`` processes, each holding ``shared`` (:func:`shared_data`) for its jobs.

    Forked where this process runs no other Python thread: at once, sharing what this process
    has imported and computed, and a script that calls it needs no main guard. Spawned where
    it does (a node, a test runner, a progress bar's monitor): a forked child would inherit
    those threads' locks in whatever state they were in (and a script must then call it under
    ``if __name__ == '__main__':``, as spawning requires). Native threads a library started
    (a BLAS or a solver's pool) are not counted: the workers never call them. The workers run
    BLAS on one thread each, ignore Ctrl-C and end on SIGTERM; the process that started them
    stops them (``shutdown(cancel_futures=True)`` lets the fits under way end).
    """
    method = 'fork' if threading.active_count() == 1 else 'spawn'
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context(method),
        initializer=_start_worker,
        initargs=(shared,),
    )


_SHARED: list[Any] = []
"""A worker process's shared data (:func:`worker_pool`)."""


def shared_data() -> Any:
    """In a worker process, the ``shared`` its pool was made with."""
    return _SHARED[0]


def _start_worker(shared: Any) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not a forked caller's handler: it ends
    limit_blas_threads(1)  # one process per core already: more threads would wait for each other
    _SHARED[:] = [shared]
