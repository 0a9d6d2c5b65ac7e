"""The nodes' periodic checks on a thread of their own (rths_msgs_py.runtime.ticker)."""

from __future__ import annotations

import threading
import time

import pytest

from rths_msgs_py.runtime.ticker import Ticker, TickerError


def _collect(period_s: float, *, ticks: int, work_s: float = 0.0) -> list[float]:
    times: list[float] = []
    done = threading.Event()

    def tick() -> None:
        times.append(time.monotonic())
        if len(times) >= ticks:
            done.set()
        time.sleep(work_s)

    ticker = Ticker(period_s, tick, name='test-ticker', on_error=pytest.fail)
    started = time.monotonic()
    ticker.start()
    assert done.wait(10.0)
    ticker.stop()
    return [t - started for t in times]


def test_ticks_stay_on_the_grid_of_their_period() -> None:
    times = _collect(0.05, ticks=10, work_s=0.02)
    # tick n at n * period, not n * (period + the tick's own 20 ms): 0.50 s, not 0.70 s
    for n, t in enumerate(times, start=1):
        assert t >= n * 0.05 - 0.005  # never early
    assert 0.495 <= times[-1] < 0.62


def test_a_tick_longer_than_the_period_skips_to_the_next_grid_point() -> None:
    times = _collect(0.1, ticks=3, work_s=0.25)
    # ticks at 0.1; the grid points 0.2 and 0.3 pass during that tick and are not made up
    # for; then 0.4 and 0.7 (not 0.35 and 0.6, one period after each tick's end)
    assert times[0] >= 0.095
    assert 0.395 <= times[1] < 0.5
    assert 0.695 <= times[2] < 0.8


def test_a_failing_tick_is_reported_and_the_ticking_goes_on() -> None:
    errors: list[Exception] = []
    calls: list[int] = []
    second = threading.Event()

    def tick() -> None:
        calls.append(1)
        if len(calls) == 1:
            raise RuntimeError('first tick fails')
        second.set()

    ticker = Ticker(0.02, tick, name='failing', on_error=errors.append)
    ticker.start()
    assert second.wait(5.0)
    ticker.stop()
    assert [str(e) for e in errors] == ['first tick fails']


def test_stop_from_a_tick_ends_the_thread_and_no_tick_follows() -> None:
    calls: list[float] = []
    ticker: Ticker

    def tick() -> None:
        calls.append(time.monotonic())
        ticker.stop()  # e.g. a watchdog that ends the run: must not wait for itself

    ticker = Ticker(0.02, tick, name='self-stopping', on_error=pytest.fail)
    assert not ticker.running
    ticker.start()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(
        t.name == 'self-stopping' for t in threading.enumerate()
    ):
        time.sleep(0.01)
    assert not any(t.name == 'self-stopping' for t in threading.enumerate())
    time.sleep(0.1)
    assert len(calls) == 1
    assert not ticker.running
    ticker.stop()  # idempotent


@pytest.mark.parametrize('period_s', [0.0, -1.0, float('inf'), float('nan')])
def test_a_period_that_is_not_positive_and_finite_is_refused(period_s: float) -> None:
    with pytest.raises(TickerError, match=r'ticker watchdog: period_s must be positive'):
        Ticker(period_s, lambda: None, name='watchdog', on_error=pytest.fail)
