"""Process settings through Linux ``prctl``: settling for a paced loop, dying with the parent.

(Pure; no rclpy.) :func:`die_with_parent` keeps a child (a node started by ``rths run``, the
compensator's design worker) from outliving its parent.

Two things cost a Python loop at 1 kHz time without doing any of its work:

* The cyclic garbage collector. A process that has imported rclpy, numpy and scipy holds
  tens of thousands of tracked objects, and a full collection walks all of them, for longer
  than a step. :func:`settle_process` freezes everything built while setting up
  (``gc.freeze``), so later collections only walk what the loop itself allocates.
* Linux timer slack. A thread's sleep may end up to its timer slack (50 us by default) late
  so that the kernel can batch wake-ups: at a 977 us period (1024 Hz) that is 5 % of the
  step thrown away on every wake-up. :func:`settle_process` sets a slack of 1 ns. The slack
  is per thread and inherited by threads created afterwards, so settle the process before
  starting its threads.

Measured effects of both are in docs/performance.md.

What neither can remove is the machine's own scheduling: see ``rths bench loop``'s
``machine floor`` row.
"""

from __future__ import annotations

import ctypes
import faulthandler
import gc
import os
import signal
import sys
from dataclasses import dataclass

PR_SET_TIMERSLACK = 29
"""``prctl`` option setting the calling thread's timer slack (linux/prctl.h)."""

PR_GET_TIMERSLACK = 30
"""``prctl`` option returning the calling thread's timer slack."""

PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal the calling process gets when its parent dies."""

TIMER_SLACK_NS = 1
"""The slack :func:`settle_process` asks for: the smallest the kernel accepts (0 resets)."""


@dataclass(frozen=True)
class Settled:
    """What :func:`settle_process` did.

    Attributes:
        frozen_objects: Objects moved out of the collector's reach (``gc.get_freeze_count``).
        timer_slack_ns: The calling thread's timer slack afterwards, ``None`` where it cannot
            be set (not Linux).

    """

    frozen_objects: int
    timer_slack_ns: int | None


def _prctl(option: int, value: int = 0) -> int | None:
    """Linux ``prctl(option, value)``; ``None`` on failure or elsewhere than Linux.

    Safe between fork and exec (``preexec_fn``): the C library is the process's own
    (``CDLL(None)``), nothing is looked up or started.
    """
    if not sys.platform.startswith('linux'):
        return None
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl.restype = ctypes.c_long
    result = int(libc.prctl(option, ctypes.c_ulong(value), 0, 0, 0))
    return None if result < 0 else result


def die_with_parent(sig: int = signal.SIGTERM, parent_pid: int | None = None) -> bool:
    """Have the calling process get ``sig`` when its parent dies (never orphaned); whether set.

    ``parent_pid`` closes the race of a child that sets this only after a start of its own
    (a ``spawn`` worker imports its parent's modules first): if that parent has already died,
    the child gets ``sig`` at once instead of never.
    """
    done = _prctl(PR_SET_PDEATHSIG, int(sig)) == 0
    if parent_pid is not None and os.getppid() != parent_pid:
        os.kill(os.getpid(), int(sig))
    return done


STACKS_SIGNAL = signal.SIGUSR1
"""The signal on which a node process prints every thread's stack to its log and runs on
(``kill -USR1 <pid>``). The launcher sends it to a node that outlived its SIGTERM, just
before the SIGKILL, so that the log says where the node was stuck."""


def dump_stacks_on_signal() -> bool:
    """Have :data:`STACKS_SIGNAL` print every thread's stack on stderr; whether it was set.

    ``faulthandler`` writes from the signal handler itself, in C, so the stacks come even
    while a thread holds the interpreter's lock or the main thread waits in a C call.
    """
    try:
        faulthandler.register(STACKS_SIGNAL, file=sys.stderr, all_threads=True)
    except (AttributeError, ValueError, RuntimeError, OSError):  # no usable stderr
        return False
    return True


def set_timer_slack(slack_ns: int = TIMER_SLACK_NS) -> bool:
    """Set the calling thread's timer slack (Linux ``prctl``); whether it was set."""
    return _prctl(PR_SET_TIMERSLACK, slack_ns) == 0


def timer_slack_ns() -> int | None:
    """The calling thread's timer slack in ns, ``None`` where it cannot be read (not Linux)."""
    return _prctl(PR_GET_TIMERSLACK)


def settle_process() -> Settled:
    """Freeze what setting up allocated and cut the calling thread's timer slack.

    Call it once the nodes (or the in-process loop's parts) are built and before the loop's
    threads start. Collection stays enabled: what the loop allocates is still collected, and
    only that is walked.
    """
    gc.collect()
    gc.freeze()
    set_timer_slack()
    return Settled(frozen_objects=gc.get_freeze_count(), timer_slack_ns=timer_slack_ns())


# --- Real-time scheduling of a loop process --------------------------------------------------
