"""The CPU stall spinner of ``rths bench loop`` (rths_substructure.bench.stalls)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from rths_msgs_py.runtime.realtime import RealtimeSettings
from rths_substructure.bench.stalls import (
    CpuStalls,
    StallsError,
    measure_stalls,
    spin_for_gaps,
)


class _Clock:
    """A clock that moves 100 ns a reading, with jumps at chosen readings and over sleeps."""

    def __init__(self, jumps: dict[int, int]) -> None:
        self.ns = 0
        self.readings = 0
        self.jumps = jumps
        self.slept: list[float] = []

    def read(self) -> int:
        self.readings += 1
        self.ns += 100 + self.jumps.get(self.readings, 0)
        return self.ns

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.ns += int(seconds * 1e9)


def test_every_gap_over_the_threshold_is_counted_and_no_rest_is(monkeypatch):
    # 3 ms taken at the 1000th reading, 40 us (under 50 us) at the 2000th, 0.2 ms at the 30000th
    clock = _Clock({1000: 3_000_000, 2000: 40_000, 30_000: 200_000})
    monkeypatch.setattr(time, 'perf_counter_ns', clock.read)
    monkeypatch.setattr(time, 'sleep', clock.sleep)
    observed_s, gaps = spin_for_gaps(0.01, window_s=0.002, rest_s=0.5)
    assert gaps == [3_000_100, 200_100]
    assert observed_s == pytest.approx(0.01, abs=1e-6)  # the spinning, not the rests
    # 0.002 s windows (the 3 ms stall ends the first): a rest between each two, none counted
    assert len(clock.slept) >= 3
    assert set(clock.slept) == {0.5}


def test_a_stopped_spinner_reports_the_time_it_was_stopped():
    """The real spinner process, stopped for 50 ms by SIGSTOP: the host taking its CPU away.

    0.85 s is one window (no rest), so the stop falls in the spinning however late it comes.
    """
    cpu = str(min(os.sched_getaffinity(0)))
    spinner = subprocess.Popen(
        [sys.executable, '-m', 'rths_substructure.bench.stalls', '--cpu', cpu, '--seconds', '0.85'],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert spinner.stderr is not None
        assert spinner.stderr.readline().strip() == f'spinning on CPU {cpu}'
        time.sleep(0.2)
        os.kill(spinner.pid, signal.SIGSTOP)
        time.sleep(0.05)
        os.kill(spinner.pid, signal.SIGCONT)
        out, _ = spinner.communicate(timeout=30)
    finally:
        if spinner.poll() is None:
            spinner.kill()
            spinner.wait()
    report = json.loads(out)
    assert spinner.returncode == 0
    assert report['observed_s'] == pytest.approx(0.85, abs=0.05)
    longest = max(report['gaps_ns'])
    assert 45e6 <= longest < 1e9
    assert report['refused'] == []  # nothing was asked beyond a normal process


@pytest.mark.slow
def test_one_spinner_per_cpu_and_a_refusal_said():
    cpus = sorted(os.sched_getaffinity(0))
    stalls = measure_stalls(seconds=0.3, settings=RealtimeSettings())
    assert [s.cpu for s in stalls] == cpus
    for s in stalls:
        assert s.observed_s == pytest.approx(0.3, abs=0.05)
        assert s.refused == ()
        assert s.over(0.05) == len(s.gaps_ns)
        assert 0.0 <= s.lost_fraction < 1.0
    # a CPU that is not there: the spinner says so and spins wherever it may
    (absent,) = measure_stalls(seconds=0.1, settings=RealtimeSettings(), cpus=[4095])
    assert absent.cpu == 4095
    assert len(absent.refused) == 1
    assert absent.refused[0].startswith('cpus [4095]: ')


def test_the_counts_and_what_cannot_be_counted():
    stalls = CpuStalls(cpu=1, observed_s=2.0, gaps_ns=(60_000, 200_000, 700_000, 1_500_000))
    assert [stalls.over(ms) for ms in (0.1, 0.5, 1.0, 2.0)] == [3, 2, 1, 0]
    assert stalls.max_ms == 1.5
    assert stalls.lost_fraction == pytest.approx(2.46e-3 / 2.0)
    figures = stalls.as_json()
    assert (figures['over_0.1_ms'], figures['over_0.5_ms'], figures['over_1_ms']) == (3, 2, 1)
    with pytest.raises(StallsError, match='under 0.05 ms were not counted, asked 0.01'):
        stalls.over(0.01)
