"""The node processes of a run: started in their own sessions, watched, stopped in order.

A :class:`ProcessGroup` starts each child as a process of its own session with
``PR_SET_PDEATHSIG`` (if the launcher dies, its children are terminated, never orphaned), its
output in ``DIR/logs/<node>.log``; it reaps them, reads the code each decided from its process
status file, samples their peak memory and stops them (SIGINT, SIGTERM, the stacks of one
still running, SIGKILL).
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path
from typing import IO

from rths_msgs_py.runtime.process_settings import STACKS_SIGNAL, die_with_parent
from rths_msgs_py.status import CLOSING_WITH, PROCESS_STATUS_ENV, REFUSED, read_status

__all__ = ['STOP_GRACE_S', 'ProcessGroup']

STOP_GRACE_S = 5.0

STACKS_WAIT_S = 0.5
"""How long a child that outlived its SIGTERM has to print its threads' stacks before SIGKILL."""


def _die_with_parent() -> None:  # runs in the child between fork and exec
    os.setsid()
    die_with_parent(signal.SIGTERM)


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (Linux ``/proc``; none where it cannot be read)."""
    out: list[int] = []
    todo = [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = list(Path(f'/proc/{parent}/task').iterdir())
        except OSError:
            continue
        for task in tasks:
            try:
                children = [int(c) for c in (task / 'children').read_text().split()]
            except (OSError, ValueError):
                continue
            out += children
            todo += children
    return out


def _peak_rss_kb(pid: int) -> int:
    """The peak resident memory of a live process (``VmHWM``, KiB; 0 if unknown)."""
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return 0
    return 0


MEMORY_SAMPLE_S = 0.5
"""How often the peak memory of the children's own children (a design worker) is read."""


class ProcessGroup:
    """Child processes of one run, started and stopped together.

    A child's peak resident memory (:attr:`peak_rss_kb`) is its own program's: the kernel's
    high-water mark of the memory it has had since it started (``VmHWM``), read while it runs
    at every :meth:`sample_memory`. Not ``wait4``'s: that counts the launcher's memory the
    child held for a moment between ``fork`` and ``exec`` (a recorder started by a launcher
    of 790 MB reported 790 MB). The children's own children (the compensator's design worker)
    are sampled every :data:`MEMORY_SAMPLE_S` while they run (``<name> children``: their sum).

    A node process's result is the code it decided when its run ended
    (:data:`rths_msgs_py.status.CLOSING_WITH`), not what a backstop ended an overrunning close
    with: a DDS library that hangs in its teardown after every message was acknowledged does
    not make a finished run a fault. Such overruns are kept in :attr:`close_overruns`.
    """

    def __init__(
        self, *, log_dir: Path, env: dict[str, str], status_dir: Path | None = None
    ) -> None:
        self.log_dir = log_dir
        self.env = env
        self.status_dir = status_dir
        self.processes: dict[str, subprocess.Popen[bytes]] = {}
        self.peak_rss_kb: dict[str, int] = {}
        self.close_overruns: dict[str, tuple[int, int]] = {}
        """Each process whose close overran: (the code it decided, the code it ended with)."""
        self._logs: list[IO[bytes]] = []
        self._sampled_at = 0.0

    def start(self, name: str, argv: list[str]) -> subprocess.Popen[bytes]:
        """Start ``argv`` as ``name``, output to ``logs/<name>.log``."""
        log = (self.log_dir / f'{name}.log').open('wb')
        self._logs.append(log)
        env = self.env
        if self.status_dir is not None:
            env = {**env, PROCESS_STATUS_ENV: str(self.process_status(name))}
        proc = subprocess.Popen(  # noqa: S603 - our own interpreter and modules
            argv,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            preexec_fn=_die_with_parent,  # noqa: PLW1509 - needed for PDEATHSIG
        )
        self.processes[name] = proc
        return proc

    def process_status(self, name: str) -> Path:
        """The status file of the process ``name`` (:data:`rths_msgs_py.status.REFUSED`)."""
        assert self.status_dir is not None
        return self.status_dir / f'process-{name}.json'

    def refusal(self, name: str) -> str:
        """Why the process ``name`` refused its configuration, as it said (``''``: unsaid)."""
        if self.status_dir is None:
            return ''
        return str(read_status(self.process_status(name)).get(REFUSED, ''))

    def _decided_code(self, name: str) -> int | None:
        """The code the process ``name`` said its run ended with, if it said one."""
        if self.status_dir is None:
            return None
        decided = read_status(self.process_status(name)).get(CLOSING_WITH)
        return decided if type(decided) is int else None

    def _reap(self, name: str) -> int | None:
        """The child's result if it has exited (reaped here): the code it decided, if any."""
        proc = self.processes[name]
        if proc.returncode is None:
            try:
                pid, status, _usage = os.wait4(proc.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere
                pid, status = proc.pid, None
            if pid == 0:
                return None
            if status is None:
                proc.poll()
            else:
                proc.returncode = os.waitstatus_to_exitcode(status)
            if proc.returncode is None:
                return None
            decided = self._decided_code(name)
            if decided is not None and decided != proc.returncode:
                self.close_overruns[name] = (decided, proc.returncode)
        overrun = self.close_overruns.get(name)
        return proc.returncode if overrun is None else overrun[0]

    def sample_memory(self) -> None:
        """Read each child's peak memory, and its own children's (at most every 0.5 s)."""
        for name, proc in self.processes.items():
            if proc.returncode is None and (own := _peak_rss_kb(proc.pid)):
                self.peak_rss_kb[name] = max(self.peak_rss_kb.get(name, 0), own)
        now = time.monotonic()
        if now - self._sampled_at < MEMORY_SAMPLE_S:
            return
        self._sampled_at = now
        for name, proc in self.processes.items():
            if proc.returncode is None:
                below = sum(_peak_rss_kb(pid) for pid in _descendants(proc.pid))
                key = f'{name} children'
                if below:
                    self.peak_rss_kb[key] = max(self.peak_rss_kb.get(key, 0), below)

    def exited(self) -> dict[str, int]:
        """Children that have exited, with their return codes."""
        codes = {n: self._reap(n) for n in self.processes}
        return {n: c for n, c in codes.items() if c is not None}

    def wait(self, name: str, timeout: float) -> int | None:
        """Wait for one child; ``None`` if still running after ``timeout``."""
        deadline = time.monotonic() + timeout
        while (code := self._reap(name)) is None and time.monotonic() < deadline:
            self.sample_memory()
            time.sleep(0.01)
        return code

    def stop(self, names: list[str], *, grace_s: float = STOP_GRACE_S) -> None:
        """SIGINT, then SIGTERM, then SIGKILL, each after ``grace_s``; waits for every one.

        Before the SIGKILL, a child still running is sent :data:`STACKS_SIGNAL` and given
        :data:`STACKS_WAIT_S`: a node process then prints where each of its threads was stuck.
        """
        names = [n for n in names if n in self.processes]  # remote nodes are not ours
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [n for n in names if self._reap(n) is None]
            if alive and sig == signal.SIGKILL:
                for name in alive:
                    os.kill(self.processes[name].pid, STACKS_SIGNAL)
                deadline = time.monotonic() + STACKS_WAIT_S  # or until every one has ended
                for name in alive:
                    self.wait(name, max(0.0, deadline - time.monotonic()))
                alive = [n for n in alive if self._reap(n) is None]  # one without the handler
            if not alive:
                break
            for name in alive:  # not Popen.send_signal: it may reap, losing the rusage
                os.kill(self.processes[name].pid, sig)  # unreaped: the pid is still its
            deadline = time.monotonic() + grace_s
            for name in alive:
                self.wait(name, max(0.0, deadline - time.monotonic()))

    def close(self) -> None:
        """Stop everything still running and close the logs."""
        self.stop(list(self.processes))
        for log in self._logs:
            log.close()
