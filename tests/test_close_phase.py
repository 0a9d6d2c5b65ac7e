"""A node process's close is bounded: acknowledgement waits share a budget, a stop signal cuts
them short, and a close that hangs ends with the run's code (rths_msgs_py.runtime.ros)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rths_substructure.graph.processes import ProcessGroup

from helpers import CHILDREN, isolated_env, wait_for_line

NODE_SCRIPT = CHILDREN / 'closing_node.py'

READER_SCRIPT = CHILDREN / 'stopped_reader.py'


def _start(script: Path, *args: str, env: dict[str, str], stderr: Path) -> subprocess.Popen:
    """``script`` in a process; its stderr goes to the file ``stderr`` (a pipe nobody reads
    could fill and stop it)."""
    with stderr.open('w') as err:
        return subprocess.Popen(
            [sys.executable, str(script), *args], env=env, stdout=subprocess.PIPE, stderr=err
        )


def _closed_in(proc: subprocess.Popen, timeout: float = 15.0) -> float:
    """Seconds from now until ``proc`` ends."""
    t0 = time.monotonic()
    proc.wait(timeout=timeout)
    return time.monotonic() - t0


@pytest.mark.ros
@pytest.mark.parametrize('hurried', [False, True])
def test_acknowledgements_a_stopped_reader_never_sends_are_waited_for_a_bounded_time(
    tmp_path, hurried
):
    """The run ends by itself; its reader is SIGSTOPped, so it never acknowledges. The close
    waits ACK_WAIT_S (1.5 s), not the 60 s the node asked for; a SIGINT (the launcher's stop)
    during the close cuts even that short."""
    env = isolated_env()
    end = tmp_path / 'end'
    reader = _start(READER_SCRIPT, env=env, stderr=tmp_path / 'reader.err')
    node = None
    try:
        wait_for_line(reader, 'reading')
        node = _start(NODE_SCRIPT, 'acks', str(end), env=env, stderr=tmp_path / 'node.err')
        # Stopped only once the node is up: a process stopped while another one's participant
        # is created can hold the shared-memory discovery port, and the creation then waits.
        wait_for_line(node, 'matched', timeout=60.0)
        time.sleep(0.5)  # publishing to the reader
        os.kill(reader.pid, signal.SIGSTOP)
        time.sleep(0.5)  # unacknowledged samples pile up
        end.touch()
        wait_for_line(node, 'closing')
        if hurried:
            time.sleep(0.3)
            node.send_signal(signal.SIGINT)
        took = _closed_in(node)
        assert node.returncode == 0  # the code the run had when the close began
        if hurried:
            assert took < 1.0, took
        else:
            assert 1.3 < took < 3.0, took  # ACK_WAIT_S (1.5 s), and well inside CLOSE_LIMIT_S
        assert 'close did not end' not in (tmp_path / 'node.err').read_text()
    finally:
        for proc in (reader, node):
            if proc is not None and proc.poll() is None:
                os.kill(proc.pid, signal.SIGCONT)
                proc.kill()
                proc.wait()


@pytest.mark.ros
def test_a_close_that_hangs_ends_with_the_runs_code_and_says_where(tmp_path):
    env = isolated_env()
    node = _start(NODE_SCRIPT, 'hang', str(tmp_path / 'never'), env=env, stderr=tmp_path / 'err')
    try:
        wait_for_line(node, 'up', timeout=60.0)
        time.sleep(0.5)  # spinning
        node.send_signal(signal.SIGINT)
        wait_for_line(node, 'closing')
        took = _closed_in(node)
        stderr = (tmp_path / 'err').read_text()
        assert node.returncode == 130, stderr
        assert 3.5 < took < 4.8, took  # CLOSE_LIMIT_S (4 s), before the launcher's SIGTERM
        assert 'close did not end within 4 s; ending with code 130' in stderr
        assert 'in close' in stderr  # the hanging thread's stack names the function
    finally:
        if node.poll() is None:
            node.kill()
            node.wait()


@pytest.mark.ros
def test_a_teardown_that_hangs_holding_the_interpreter_keeps_the_runs_result(tmp_path):
    """The run finishes (code 0); then destroying the node hangs in C with the GIL held, as a
    DDS library's teardown did in CI. Only the C-level backstop can end the process then, with
    code 1; the launcher takes the code the process decided when its close began."""
    end = tmp_path / 'end'
    group = ProcessGroup(log_dir=tmp_path, env=isolated_env(), status_dir=tmp_path)
    try:
        group.start('closing', [sys.executable, str(NODE_SCRIPT), 'hang_in_destroy', str(end)])
        log = tmp_path / 'closing.log'
        deadline = time.monotonic() + 60.0
        while 'up' not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.05)
        end.touch()
        assert group.wait('closing', timeout=15.0) == 0
        assert group.close_overruns == {'closing': (0, 1)}
        assert group.processes['closing'].returncode == 1  # what the backstop ended it with
        told = log.read_text()
        assert 'Timeout (0:00:05)!' in told, told
        assert 'in destroy_node' in told, told
    finally:
        group.close()
