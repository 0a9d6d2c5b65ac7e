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

    errors: list[Exception] = []  # pytest.fail on the ticker's thread would only kill it
    ticker = Ticker(period_s, tick, name='test-ticker', on_error=errors.append)
    started = time.monotonic()
    ticker.start()
    assert done.wait(10.0)
    ticker.stop()
    assert errors == []
    return [t - started for t in times]


def test_ticks_stay_on_the_grid_of_their_period() -> None:
    times = _collect(0.05, ticks=10, work_s=0.02)
    # tick n at n * period, not n * (period + the tick's own 20 ms): 0.50 s, not 0.70 s
    for n, t in enumerate(times, start=1):
        assert t >= n * 0.05 - 0.005  # never early
    assert 0.495 <= times[-1] < 0.62


def test_a_tick_longer_than_the_period_skips_to_the_next_grid_point() -> None:
    times = _collect(0.2, ticks=3, work_s=0.5)
    # ticks at 0.2; the grid points 0.4 and 0.6 pass during that tick and are not made up
    # for; then 0.8 and 1.4 (not 0.9 and 1.6, one period after each tick's end)
    assert 0.195 <= times[0] < 0.3
    assert 0.795 <= times[1] < 0.9
    assert 1.395 <= times[2] < 1.5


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


def test_a_report_that_fails_too_does_not_stop_the_ticking() -> None:
    calls: list[int] = []
    third = threading.Event()

    def tick() -> None:
        calls.append(1)
        if len(calls) >= 3:
            third.set()
        raise RuntimeError('every tick fails')

    def report(err: Exception) -> None:
        raise OSError('and so does its report')  # e.g. publishing on a context shut down

    ticker = Ticker(0.02, tick, name='failing-report', on_error=report)
    ticker.start()
    assert third.wait(5.0)
    ticker.stop()


def test_stop_from_a_tick_ends_the_thread_and_no_tick_follows() -> None:
    calls: list[float] = []
    errors: list[Exception] = []
    ticker: Ticker

    def tick() -> None:
        calls.append(time.monotonic())
        ticker.stop()  # e.g. a watchdog that ends the run: must not wait for itself

    ticker = Ticker(0.02, tick, name='self-stopping', on_error=errors.append)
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
    assert errors == []  # stopping from a tick does not join the ticker's own thread
    assert not ticker.running
    ticker.stop()  # idempotent


@pytest.mark.parametrize('period_s', [0.0, -1.0, float('inf'), float('nan')])
def test_a_period_that_is_not_positive_and_finite_is_refused(period_s: float) -> None:
    with pytest.raises(TickerError, match=r'ticker watchdog: period_s must be positive'):
        Ticker(period_s, lambda: None, name='watchdog', on_error=pytest.fail)
