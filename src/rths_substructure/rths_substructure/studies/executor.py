"""Where a study's independent jobs run: this process, local worker processes, or a Dask cluster.

The trials of ``rths vrths`` and the designs of ``rths sweep`` and ``rths study`` go through
one interface, :class:`Executor`: ``map`` a picklable function over picklable jobs and get the
results in the jobs' order. :class:`LocalExecutor` uses worker processes of this machine
(``spawn``, so that every worker imports rths afresh); :class:`DaskExecutor` sends the jobs to a
Dask cluster (``--executor dask --scheduler ADDRESS``), for campaigns that outgrow one machine.
The results are the same wherever the jobs ran: each job is a pure function of its arguments.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Protocol, TypeVar

from rths_msgs_py.errors import RthsError

J = TypeVar('J')
R = TypeVar('R')

EXECUTORS = ('local', 'dask')


class ExecutorError(RthsError, ValueError):
    """An executor that cannot be made (a bad kind, an unreachable scheduler)."""


class Executor(Protocol):
    """Runs independent jobs and gives their results in the jobs' order."""

    def map(
        self,
        fn: Callable[[J], R],
        jobs: Sequence[J],
        *,
        progress: Callable[[R], None] | None = None,
    ) -> list[R]:
        """``[fn(job) for job in jobs]``, wherever the jobs run; ``progress`` per result."""
        ...


class LocalExecutor:
    """Worker processes of this machine (``workers <= 1``: in this process).

    Args:
        workers: Worker processes.

    """

    def __init__(self, *, workers: int = 1) -> None:
        self.workers = workers

    def map(
        self,
        fn: Callable[[J], R],
        jobs: Sequence[J],
        *,
        progress: Callable[[R], None] | None = None,
    ) -> list[R]:
        """``[fn(job) for job in jobs]``."""
        results: list[R] = []
        if self.workers <= 1 or len(jobs) <= 1:
            for job in jobs:
                results.append(fn(job))
                if progress:
                    progress(results[-1])
            return results
        context = multiprocessing.get_context('spawn')
        with ProcessPoolExecutor(self.workers, mp_context=context) as pool:
            for result in pool.map(fn, jobs):
                results.append(result)
                if progress:
                    progress(result)
        return results


class DaskExecutor:
    """The workers of a Dask cluster (``distributed``), reached through its scheduler.

    Args:
        scheduler: The scheduler's address (``tcp://host:8786``), or a ``distributed.Client``.

    Raises:
        ExecutorError: The scheduler cannot be reached.

    """

    def __init__(self, *, scheduler: Any) -> None:
        from distributed import Client

        if isinstance(scheduler, Client):
            self._client = scheduler
            return
        try:
            self._client = Client(scheduler, timeout='10s')
        except (OSError, TimeoutError) as err:
            msg = f'--scheduler: cannot reach the Dask scheduler at {scheduler}: {err}'
            raise ExecutorError(msg) from None

    def map(
        self,
        fn: Callable[[J], R],
        jobs: Sequence[J],
        *,
        progress: Callable[[R], None] | None = None,
    ) -> list[R]:
        """``[fn(job) for job in jobs]`` on the cluster (each job once: ``pure=False``)."""
        from distributed import as_completed

        futures = self._client.map(fn, list(jobs), pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        results: list[Any] = [None] * len(futures)
        for future in as_completed(futures):
            results[index[future.key]] = future.result()
            if progress:
                progress(results[index[future.key]])
        return results


def make_executor(kind: str, *, workers: int = 1, scheduler: str = '') -> Executor:
    """The executor ``--executor KIND`` names.

    Raises:
        ExecutorError: An unknown kind, or ``dask`` without a scheduler.

    """
    if kind == 'local':
        return LocalExecutor(workers=workers)
    if kind == 'dask':
        if not scheduler:
            msg = '--scheduler: the Dask scheduler address is needed with --executor dask'
            raise ExecutorError(msg)
        return DaskExecutor(scheduler=scheduler)
    msg = f'--executor: must be one of {", ".join(EXECUTORS)}, got {kind!r}'
    raise ExecutorError(msg)
