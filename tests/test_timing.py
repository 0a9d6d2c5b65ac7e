"""Loop timing: latency, deadlines, consecutive misses (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from rths_substructure.timing import LoopTiming, latency_summary


def test_deadlines_are_the_next_steps_due_time():
    timing = LoopTiming(steps=5, rate_hz=1000.0)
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
    assert summary['latency_p50_ms'] == pytest.approx(0.95)  # of 0.9, 1.1, 1.0, 0.4 ms


def test_latency_summary_counts_steps_over_one_period_and_ignores_missing():
    lat = np.array([0.1e-3, 0.2e-3, 2e-3, np.nan, 0.3e-3])
    s = latency_summary(lat, period_s=1e-3)
    assert s['deadline_misses'] == 1
    assert s['latency_max_ms'] == pytest.approx(2.0)
    assert s['latency_p50_ms'] == pytest.approx(0.25)
    empty = latency_summary(np.array([np.nan]), period_s=1e-3)
    assert empty['latency_p50_ms'] is None
