"""Options several ``rths`` verbs share.

Where a study's jobs run (``--executor``), and where a lab's own recording keeps its series
(``--desired``, ``--measured``, ...).
"""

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


def add_lab_data_options(parser: Any) -> None:
    """Where a lab's own recording (CSV, ``.mat``, a foreign bag) keeps its series."""
    group = parser.add_argument_group(
        'lab recordings (CSV, MATLAB .mat, bags of other tools; docs/with_your_lab.md)'
    )
    group.add_argument('--desired', help='column, variable (a.b for a struct) or topic: desired')
    group.add_argument('--measured', help='column, variable or topic: measured displacement')
    group.add_argument('--command', help='optional column, variable or topic: the command sent')
    group.add_argument('--time', help='time column or variable (s); not for bags')
    group.add_argument('--rate', type=float, help='sample rate (Hz), without a time column')


def channels_of(args: argparse.Namespace) -> Any:
    """The :class:`~rths_substructure.lab_data.Channels` the options name, or ``None``.

    Raises:
        LabDataError: Only one of ``--desired`` and ``--measured``, or a bad rate.

    """
    from rths_substructure.lab_data import Channels, LabDataError

    given = [args.desired, args.measured, args.command, args.time, args.rate]
    if all(v is None for v in given):
        return None
    if not args.desired or not args.measured:
        msg = '--desired and --measured: a lab recording needs both (with --time or --rate)'
        raise LabDataError(msg)
    return Channels(
        desired=args.desired,
        measured=args.measured,
        command=args.command,
        time=args.time,
        rate_hz=args.rate,
    )


MAX_DOMAIN_ID = 232
"""The largest ``ROS_DOMAIN_ID`` Fast DDS can open ports for (7400 + 250 id + ... < 65536)."""


def domain_id(text: str) -> int:
    """``--domain-id``: a ROS 2 domain the middleware accepts, checked before anything starts."""
    try:
        value = int(text)
    except ValueError:
        msg = f'expected a whole number, got {text!r}'
        raise argparse.ArgumentTypeError(msg) from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        msg = (
            f'{value} is outside 0-{MAX_DOMAIN_ID}, the domains Fast DDS can open ports for '
            '(0-101 stay clear of Linux ephemeral ports)'
        )
        raise argparse.ArgumentTypeError(msg)
    return value
