"""Loop timing: latency, deadlines, consecutive misses (no ROS)."""

from __future__ import annotations

import gc
import sys
import threading
from collections.abc import Callable
from typing import TypeVar

import numpy as np
import pytest

from rths_msgs_py.runtime.process_settings import TIMER_SLACK_NS, settle_process, timer_slack_ns
from rths_substructure.timing import LoopTiming, latency_summary

T = TypeVar('T')


def test_deadlines_are_the_next_steps_due_time():
    timing = LoopTiming(rate_hz=1000.0)
    timing.sent_at(0, 10.0)
    assert not timing.received_at(0, 10.0009)  # back before step 1 was due
    timing.sent_at(1, 10.001)
    assert timing.received_at(1, 10.0021)  # after step 2 was due (10.002): late
    timing.sent_at(2, 10.0021)  # the next step goes out as soon as the late one is in
    assert timing.received_at(2, 10.0031)
    assert timing.consecutive_misses == 2
    timing.sent_at(3, 10.0031)
    assert not timing.received_at(3, 10.0035)
    assert timing.consecutive_misses == 0
    summary = timing.summary()
    assert summary['deadline_misses'] == 2
    assert summary['steps_timed'] == 4
    assert summary['latency_max_ms'] == pytest.approx(1.1)
    assert summary['latency_p50_ms'] == pytest.approx(0.95, abs=1e-3)  # 0.9, 1.1, 1.0, 0.4 ms


def test_the_loops_percentiles_are_numpys_to_a_microsecond_in_memory_that_does_not_grow():
    """200 000 steps of skewed latencies, a few beyond the histogram's 100 ms: the percentiles
    are numpy's to 1 us, the maximum and the misses exact; nothing is kept per step."""
    rng = np.random.default_rng(3)
    latency = rng.lognormal(np.log(0.4e-3), 0.6, 200_000)
    latency[rng.choice(latency.size, 50, replace=False)] = rng.uniform(0.1, 0.3, 50)
    timing = LoopTiming(rate_hz=1024.0)
    t = 0.0
    for k, lat in enumerate(latency):
        t = max(t, k / 1024.0)
        timing.sent_at(k, t)
        timing.received_at(k, t + lat)
        t += lat
    summary = timing.summary()
    exact = latency_summary(latency, period_s=1 / 1024.0)
    for key in ('latency_p50_ms', 'latency_p99_ms'):
        assert summary[key] == pytest.approx(getattr(exact, key), abs=1e-3), key
    assert summary['latency_max_ms'] == pytest.approx(exact.latency_max_ms, rel=1e-12)
    assert summary['steps_timed'] == latency.size
    assert not timing._in_flight  # every step answered: no send time kept
    assert timing._counts.size == 100_000  # the same for a day of steps


def test_latency_summary_counts_steps_over_one_period_and_ignores_missing():
    lat = np.array([0.1e-3, 0.2e-3, 2e-3, np.nan, 0.3e-3])
    s = latency_summary(lat, period_s=1e-3)
    assert s.deadline_misses == 1
    assert s.latency_max_ms == pytest.approx(2.0)
    assert s.latency_p50_ms == pytest.approx(0.25)
    empty = latency_summary(np.array([np.nan]), period_s=1e-3)
    assert empty.latency_p50_ms is None


def _in_a_thread(fn: Callable[[], T]) -> T:
    out: list[T] = []
    thread = threading.Thread(target=lambda: out.append(fn()))
    thread.start()
    thread.join()
    return out[0]


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='timer slack is Linux')
def test_settle_process_freezes_the_setup_and_cuts_the_timer_slack_of_later_threads():
    built_in_setup = [[]]

    def settle_then_ask_a_new_thread():
        before = timer_slack_ns()
        settled = settle_process()
        return before, settled, _in_a_thread(timer_slack_ns)

    main_thread = timer_slack_ns()
    try:
        # on a thread of its own, so that the test process's main thread keeps its slack
        before, settled, inherited = _in_a_thread(settle_then_ask_a_new_thread)
        assert before == main_thread > 1  # inherited from this thread (Linux's default: 50 us)
        assert settled.timer_slack_ns == TIMER_SLACK_NS == 1
        assert inherited == 1  # a thread started afterwards inherits it
        assert settled.frozen_objects > 1000  # pytest, numpy and the project are set up
        walked = gc.get_objects()  # what a collection walks: not the frozen setup
        assert not any(obj is built_in_setup for obj in walked)
        assert timer_slack_ns() == main_thread  # the main thread was not touched
    finally:
        gc.unfreeze()


def test_machine_floor_times_every_wake_up_against_its_due_time():
    from rths_substructure.bench.loop import machine_floor

    try:
        floor = _in_a_thread(lambda: machine_floor(256, 1024.0))  # keeps this thread's slack
    finally:
        gc.unfreeze()
    assert floor['steps_timed'] == 256
    assert 0.0 <= floor['latency_p50_ms'] <= floor['latency_max_ms']  # never woken early
    assert 0 <= floor['deadline_misses'] <= 256


@pytest.mark.slow
def test_the_summary_read_while_the_loop_times_steps_is_consistent():
    """The substructure publishes its summary from the executor thread while the loop thread
    times steps (a summary once read an index past the histogram's end there)."""
    timing = LoopTiming(rate_hz=1024.0)
    rng = np.random.default_rng(5)
    latency = rng.lognormal(np.log(0.4e-3), 0.8, 300_000)
    done = threading.Event()

    def loop() -> None:
        for k, lat in enumerate(latency):
            timing.sent_at(k, k * 1e-3)
            timing.received_at(k, k * 1e-3 + lat)
        done.set()

    thread = threading.Thread(target=loop)
    thread.start()
    summaries = []
    while not done.is_set():
        summaries.append(timing.summary())
    thread.join()
    summaries.append(timing.summary())
    assert len(summaries) > 10
    for s in summaries[1:]:
        if s['steps_timed']:
            assert s['latency_p50_ms'] <= s['latency_p99_ms'] <= s['latency_max_ms'] + 1e-3
    assert summaries[-1]['steps_timed'] == latency.size
