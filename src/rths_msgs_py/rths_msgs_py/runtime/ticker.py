"""A node's periodic checks on a thread of their own, not on the node's executor (pure).

A tick of an rclpy timer wakes the node's executor, and rclpy's executor then rebuilds its
wait set from every entity of the node in Python, holding the interpreter's lock all the while
(docs/performance.md, Real-time pacing). A
real-time loop thread in that process waits for the lock, in slices of the switch interval,
whatever its priority. A :class:`Ticker` costs a tick only the check itself, and the check
still runs on a thread other than the loop's, so a watchdog sees a hung loop.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable

from rths_msgs_py.errors import RthsError


class TickerError(RthsError, ValueError):
    """A ticker's period is not a positive, finite number of seconds."""


class Ticker:
    """Calls ``callback()`` every ``period_s`` seconds on a daemon thread, until stopped.

    Ticks are kept on a fixed grid from :meth:`start` (``start + n * period_s``); ticks missed
    while the process did not run are not made up for, the next one is on the grid. A
    callback that raises is reported to ``on_error`` and the ticking goes on: a watchdog must
    not stop at its first failure.

    Args:
        period_s: Seconds between ticks.
        callback: The check, called on the ticker's thread.
        name: The thread's name (for a trace or a debugger).
        on_error: Called with the exception a tick raised.

    Raises:
        TickerError: A period that is not positive and finite.

    """

    def __init__(
        self,
        period_s: float,
        callback: Callable[[], None],
        *,
        name: str,
        on_error: Callable[[Exception], None],
    ) -> None:
        if not 0.0 < period_s < float('inf'):
            msg = f'ticker {name}: period_s must be positive and finite, not {period_s!r}'
            raise TickerError(msg)
        self.period_s = float(period_s)
        self._callback = callback
        self._on_error = on_error
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    @property
    def running(self) -> bool:
        """Whether the thread is ticking."""
        return self._thread.is_alive() and not self._stopping.is_set()

    def start(self) -> None:
        """Start ticking: the first tick is one period from now."""
        self._thread.start()

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop ticking (idempotent); waits for a tick in progress unless called from one.

        Args:
            timeout_s: The longest wait for a tick in progress (0: do not wait).

        """
        self._stopping.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=timeout_s)

    def _run(self) -> None:
        due = time.monotonic() + self.period_s
        while not self._stopping.wait(max(0.0, due - time.monotonic())):
            try:
                self._callback()
            except Exception as err:  # reported; the watchdog keeps watching
                try:
                    self._on_error(err)
                except Exception:  # the report failed too: said on stderr, still ticking
                    traceback.print_exc()
            now = time.monotonic()
            due += self.period_s
            if due <= now:  # the process did not run for a while: back onto the grid
                due += self.period_s * (1 + int((now - due) / self.period_s))
