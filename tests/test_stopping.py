"""Stopping node processes: each ends on the signal that stops it, even when rclpy's wake-up is
lost (rths_msgs_py.runtime.ros.wake_on_shutdown); one that does not end says where it was stuck
before the launcher kills it (rths_substructure.graph.processes.ProcessGroup.stop).

rclpy's signal thread triggers the executors' signal guard, then shuts the contexts down. An
executor that woke in between waits again and, with no timer, is never woken: the process
ignores its SIGTERM (seen in CI as a remote actuator that did not end in 30 s). The tests make
that order certain by shutting the context down the way rclpy's signal thread does, without
the guard.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

import pytest

from rths_msgs_py.runtime.process_settings import STACKS_SIGNAL
from rths_msgs_py.runtime.ros import SHUTDOWN_WATCH_S, wake_on_shutdown
from rths_substructure.graph.processes import ProcessGroup

from helpers import CHILDREN, isolated_env, wait_for_line

# A node with no timer of its own; its context is shut down behind the executor's back
# (``context.handle.shutdown()``: what rclpy's signal thread calls after its guard trigger).
LOST_WAKE_SCRIPT = CHILDREN / 'lost_wake.py'


def _start(how: str, after_s: float) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(LOST_WAKE_SCRIPT), how, str(after_s)],
        env=isolated_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


@pytest.mark.ros
def test_a_bare_rclpy_executor_misses_a_shutdown_without_its_wake_up():
    """The upstream behaviour the watch is for: with no timer, the spin never ends."""
    proc = _start('bare', after_s=0.5)
    try:
        wait_for_line(proc, 'built', timeout=60.0)
        time.sleep(4.0)
        assert proc.poll() is None, 'the bare executor ended: is the watch still needed?'
    finally:
        _end(proc)


@pytest.mark.ros
@pytest.mark.parametrize('how', ['spinning', 'run_master'])
def test_a_node_process_ends_when_its_context_is_shut_down_behind_its_executor(how):
    proc = _start(how, after_s=0.5)
    try:
        wait_for_line(proc, 'built', timeout=60.0)
        t0 = time.monotonic()
        _, stderr = proc.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        _end(proc)
    assert proc.returncode == 130, stderr  # interrupted, as for SIGINT/SIGTERM
    assert 'close did not end' not in stderr
    assert ': close:' not in stderr  # the close ran, and did not fail
    assert took < 8.0, took  # 0.5 s, then a watch tick (0.2 s) and the close


@pytest.mark.ros
def test_a_node_process_prints_its_stacks_on_the_stacks_signal_and_runs_on():
    proc = _start('spinning', after_s=4.0)
    try:
        wait_for_line(proc, 'built', timeout=60.0)
        time.sleep(1.0)  # spinning
        proc.send_signal(STACKS_SIGNAL)
        _, stderr = proc.communicate(timeout=30)
    finally:
        _end(proc)
    assert proc.returncode == 130, stderr  # it ran on, until its context went down at 4 s
    assert 'in run_nodes' in stderr, stderr  # the main thread's stack, where it spins


# A signal between the executor's ``context.ok()`` and its wait set's construction, made
# certain: the wait set is built once more after the node asks for it, the context shut down
# first (as rclpy's signal thread does), so rclpy raises RCLError "context is not valid".
MID_WAIT_SET_SCRIPT = CHILDREN / 'stop_mid_wait_set.py'


@pytest.mark.ros
def test_a_stop_signal_while_the_executor_builds_its_wait_set_is_a_stop_not_a_failure():
    done = subprocess.run(
        [sys.executable, str(MID_WAIT_SET_SCRIPT)],
        env=isolated_env(),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert 'the given context is not valid' not in done.stderr, done.stderr  # no traceback
    assert ': close:' not in done.stderr
    assert done.returncode == 130, done.stderr  # interrupted, as for SIGINT/SIGTERM; not 1


class _Context:
    """Up for ``up_for`` looks, then down."""

    def __init__(self, up_for: int) -> None:
        self.looks = 0
        self._up_for = up_for

    def ok(self) -> bool:
        self.looks += 1
        return self.looks <= self._up_for


class _Executor:
    def __init__(self) -> None:
        self.wakes = 0
        self.woken = threading.Event()

    def wake(self) -> None:
        self.wakes += 1
        self.woken.set()


def test_the_watch_wakes_every_executor_once_when_the_context_goes_down_then_stops():
    context = _Context(up_for=3)
    executors = [_Executor(), _Executor()]
    watch = wake_on_shutdown(context, executors)
    try:
        assert executors[1].woken.wait(timeout=10 * SHUTDOWN_WATCH_S)
        deadline = time.monotonic() + 5 * SHUTDOWN_WATCH_S
        while watch.running and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not watch.running
        time.sleep(2 * SHUTDOWN_WATCH_S)  # no tick after it stopped
        assert [e.wakes for e in executors] == [1, 1]
        assert context.looks == 4  # three looks while up, the fourth saw it down
    finally:
        watch.stop()


def test_the_watch_does_not_wake_anything_while_the_context_is_up():
    context = _Context(up_for=10**6)
    executor = _Executor()
    watch = wake_on_shutdown(context, [executor])
    try:
        time.sleep(3.5 * SHUTDOWN_WATCH_S)
        assert executor.wakes == 0
        assert context.looks >= 1  # it looks, and while the context is up it only looks
    finally:
        watch.stop()


STUCK_SCRIPT = CHILDREN / 'stuck_in_close.py'


@pytest.mark.parametrize('how', ['with_stacks', 'without'])
def test_a_child_that_outlives_sigterm_prints_its_stacks_then_is_killed(tmp_path, how):
    group = ProcessGroup(log_dir=tmp_path, env=isolated_env())
    proc = group.start('stuck', [sys.executable, str(STUCK_SCRIPT), how])
    try:
        deadline = time.monotonic() + 30.0
        while 'stuck' not in (tmp_path / 'stuck.log').read_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        t0 = time.monotonic()
        group.stop(['stuck'], grace_s=0.3)
        took = time.monotonic() - t0
    finally:
        group.close()
    log = (tmp_path / 'stuck.log').read_text()
    assert 0.55 < took < 3.5, took  # two graces (0.3 s each), then the stacks' signal
    if how == 'with_stacks':
        assert took > 1.05, took  # and the 0.5 s its stacks are given before the SIGKILL
        assert proc.returncode == -signal.SIGKILL
        assert 'in stuck_in_its_close' in log, log  # the stuck thread's stack, by name
    else:  # no handler: the stacks' signal ends it, and no SIGKILL is needed
        assert proc.returncode == -STACKS_SIGNAL
        assert 'stuck_in_its_close' not in log
