"""A stop signal under rclpy: telling it from a failure, and waking executors it left waiting.

The process lifecycle (:mod:`rths_msgs_py.runtime.ros.process`) and the loop thread
(:mod:`rths_msgs_py.runtime.ros.loop`) both need to know when an exception is only rclpy
being shut down by SIGINT or SIGTERM (:func:`is_stop_signal_shutdown`).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from rths_msgs_py.runtime.ticker import Ticker

SHUTDOWN_WATCH_S = 0.2
"""How often a node process looks whether rclpy was shut down under its executors (s)."""


def wake_on_shutdown(context: Any, executors: Sequence[Any]) -> Ticker:
    """Wake ``executors`` once ``context`` is shut down, however that came about; started.

    On SIGINT or SIGTERM rclpy's signal thread triggers the executors' signal guard first and
    shuts the contexts down after. An executor that wakes in between finds the context still
    up and waits again; with no timer of its own (the watchdogs tick on :class:`Ticker`
    threads) nothing wakes it any more, and the process sits out the signal that stopped it.
    This ticker looks every :data:`SHUTDOWN_WATCH_S`, wakes each executor once the context is
    down (they then end with ``ExternalShutdownException``), and stops. A tick is one call of
    ``context.ok()``: nothing like an executor's wake-up for the loop thread to wait for.

    Returns:
        The running ticker; stop it when the spin has ended.

    """
    watch: Ticker

    def look() -> None:
        if context.ok():
            return
        try:
            for executor in executors:
                try:
                    executor.wake()
                except Exception as err:  # e.g. one already shut down: the others still wake
                    report(err)
        finally:
            watch.stop(timeout_s=0.0)

    def report(err: Exception) -> None:
        print(f'shutdown watch: {type(err).__name__}: {err}', file=sys.stderr)

    watch = Ticker(SHUTDOWN_WATCH_S, look, name='rths-shutdown-watch', on_error=report)
    watch.start()
    return watch


def is_stop_signal_shutdown(err: BaseException, context: Any) -> bool:
    """Whether ``err`` ended a spin because a stop signal shut ``context`` down: not a failure.

    Besides ``KeyboardInterrupt`` and ``ExternalShutdownException``, rclpy's own word for it:
    its executor looks at ``context.ok()`` and then builds its wait set, and a signal in
    between makes the wait set's construction raise ``RCLError`` ("the given context is not
    valid"). Any ``RCLError`` once the context is down counts (a node still being built, the
    loop's guard condition).
    """
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    if isinstance(err, (KeyboardInterrupt, ExternalShutdownException)):
        return True
    return isinstance(err, _rclpy.RCLError) and not context.ok()
