"""Options several ``rths`` verbs share: where a study's jobs run (``--executor``)."""

from __future__ import annotations

import argparse
from typing import Any


def add_executor_options(parser: Any, *, workers: int = 2) -> None:
    """``--executor local|dask``, ``--scheduler ADDRESS`` and ``--workers N``."""
    parser.add_argument(
        '--executor',
        default='local',
        choices=('local', 'dask'),
        help='where the jobs run: local worker processes, or a Dask cluster (--scheduler)',
    )
    parser.add_argument('--scheduler', default='', help='Dask scheduler address (tcp://host:port)')
    parser.add_argument('--workers', type=int, default=workers, help='local worker processes')


def executor_of(args: argparse.Namespace) -> Any:
    """The :class:`~rths_substructure.studies.executor.Executor` the options name.

    Raises:
        ExecutorError: A bad combination, or an unreachable scheduler.

    """
    from rths_substructure.studies.executor import make_executor

    return make_executor(args.executor, workers=args.workers, scheduler=args.scheduler)
