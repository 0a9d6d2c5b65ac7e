"""Real-time scheduling of a loop thread: policy and priority, locked memory, CPU latency.

(Pure; no rclpy.) :class:`RealtimeSettings` are a node's ``realtime.*`` parameters;
:func:`apply_to_thread` puts the calling thread under them (``SCHED_FIFO`` or ``SCHED_RR`` at
a priority, the process's DDS threads one below or left alone, ``mlockall``, the CPUs it may
run on) and reports what is in force (:class:`RealtimeInForce`), each refusal named;
:class:`CpuLatencyRequest` holds the machine's CPU-latency limit (``/dev/cpu_dma_latency``)
while a test runs; :func:`wait_until` sleeps to a deadline, then spins its last stretch. The
process-wide settings that come first (the garbage collector frozen, the timer slack, dying
with the parent) are :mod:`rths_msgs_py.runtime.process_settings`.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rths_msgs_py.errors import RthsError
from rths_msgs_py.params import ParameterSpec

SCHEDULING_POLICIES: dict[str, int] = {
    'other': os.SCHED_OTHER,
    'fifo': getattr(os, 'SCHED_FIFO', 1),
    'rr': getattr(os, 'SCHED_RR', 2),
}
"""``realtime.scheduling``'s choices: Linux's normal time sharing, and the two real-time
policies (a ``fifo`` thread runs until it blocks; ``rr`` shares a priority in time slices)."""

MCL_CURRENT = 1
MCL_FUTURE = 2
"""``mlockall`` flags (sys/mman.h): lock what is mapped now and what is mapped later."""

DEFAULT_PRIORITY = 80
"""The loop thread's real-time priority where one is used: above the kernel's threaded
interrupts (50) and below its watchdogs (99), as the PREEMPT_RT guides advise."""

DDS_THREAD_PREFIX = 'dds.'
"""How Fast DDS names its threads (``dds.shm.<port>``, ``dds.udp.<port>`` receive, ``dds.ev.*``
runs the timed events, ``dds.asyn.*`` sends): the threads a loop message goes through."""

DDS_THREAD_CHOICES = ('below_loop', 'normal')
"""``realtime.dds_threads``: the process's DDS threads at the loop thread's policy one priority
below it, or left to Linux's normal scheduling."""


CPU_LATENCY_DEVICE = Path('/dev/cpu_dma_latency')
"""Linux's CPU latency request (PM QoS). While a process holds it open with a value written,
no CPU of the machine enters an idle state that takes longer than that many microseconds to
leave; with 0 an idle CPU polls instead of halting. The request ends when the file is closed,
so also when the process ends, however it ends."""

CPU_LATENCY_ANY = -1
"""``realtime.cpu_latency_us`` asking nothing: the machine's idle states are left alone."""

CPU_LATENCY_MAX_US = 2_000_000_000
"""The largest request the kernel takes (its default, "no limit", in microseconds)."""


class RealtimeError(RthsError, ValueError):
    """A ``realtime`` setting is refused (a malformed CPU list, a priority out of range)."""


def _parse_cpus(text: str) -> tuple[int, ...]:
    """``'1'``, ``'0,1'``, ``'0-3'`` as CPU numbers; ``''`` is no pinning."""
    cpus: set[int] = set()
    for part in filter(None, (p.strip() for p in text.split(','))):
        low, _, high = part.partition('-')
        try:
            first, last = int(low), int(high or low)
        except ValueError:
            msg = f'realtime.cpus: expected CPU numbers like "1" or "0,1" or "0-3", got {text!r}'
            raise RealtimeError(msg) from None
        if first < 0 or last < first:
            msg = f'realtime.cpus: {part!r} is not a range of CPU numbers'
            raise RealtimeError(msg)
        cpus.update(range(first, last + 1))
    return tuple(sorted(cpus))


@dataclass(frozen=True, kw_only=True)
class RealtimeSettings:
    """How a loop process asks to be scheduled (the nodes' ``realtime.*`` parameters).

    Attributes:
        scheduling: A key of :data:`SCHEDULING_POLICIES`, for the loop thread.
        priority: Its real-time priority (1-99; ignored with ``other``).
        lock_memory: ``mlockall`` the process (no page fault in the loop).
        cpus: CPUs the loop thread may run on (empty: any).
        dds_threads: A choice of :data:`DDS_THREAD_CHOICES`: how the process's DDS threads
            are scheduled once the loop thread has a real-time policy.
        cpu_latency_us: The CPU wake-up latency the process asks of the machine while its
            loop runs (:class:`CpuLatencyRequest`; 0: idle CPUs poll), or
            :data:`CPU_LATENCY_ANY`.

    """

    scheduling: str = 'other'
    priority: int = DEFAULT_PRIORITY
    lock_memory: bool = False
    cpus: tuple[int, ...] = ()
    dds_threads: str = 'below_loop'
    cpu_latency_us: int = CPU_LATENCY_ANY

    def __post_init__(self) -> None:
        if self.scheduling not in SCHEDULING_POLICIES:
            msg = (
                f'realtime.scheduling: must be one of {", ".join(SCHEDULING_POLICIES)}, '
                f'got {self.scheduling!r}'
            )
            raise RealtimeError(msg)
        if not 1 <= self.priority <= 99:
            msg = f'realtime.priority: must be 1-99, got {self.priority}'
            raise RealtimeError(msg)
        if self.dds_threads not in DDS_THREAD_CHOICES:
            msg = (
                f'realtime.dds_threads: must be one of {", ".join(DDS_THREAD_CHOICES)}, '
                f'got {self.dds_threads!r}'
            )
            raise RealtimeError(msg)
        if not CPU_LATENCY_ANY <= self.cpu_latency_us <= CPU_LATENCY_MAX_US:
            msg = (
                f'realtime.cpu_latency_us: must be {CPU_LATENCY_ANY} (no request) or 0-'
                f'{CPU_LATENCY_MAX_US} microseconds, got {self.cpu_latency_us}'
            )
            raise RealtimeError(msg)

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any]) -> RealtimeSettings:
        """The settings from a node's checked parameter values (``realtime.*``)."""
        return cls(
            scheduling=str(values['realtime.scheduling']),
            priority=int(values['realtime.priority']),
            lock_memory=bool(values['realtime.lock_memory']),
            cpus=_parse_cpus(str(values['realtime.cpus'])),
            dds_threads=str(values['realtime.dds_threads']),
            cpu_latency_us=int(values['realtime.cpu_latency_us']),
        )

    @property
    def is_default(self) -> bool:
        """Nothing asked beyond a normal process."""
        return self == RealtimeSettings()


@dataclass(frozen=True, kw_only=True)
class RealtimeInForce:
    """What a loop thread runs with after :func:`apply_to_thread` (read back from the kernel).

    Attributes:
        scheduling: The thread's policy (a key of :data:`SCHEDULING_POLICIES`).
        priority: Its real-time priority (0 with ``other``).
        memory_locked: Whether the process's memory is locked.
        cpus: The CPUs the thread may run on.
        switch_interval_s: The process's Python thread switch interval
            (:data:`REALTIME_SWITCH_INTERVAL_S` once a real-time policy is granted).
        dds_threads: Each DDS thread of the process (:data:`DDS_THREAD_PREFIX`) as
            ``(name, scheduling, priority)``.
        cpu_latency_limit_us: The machine's CPU wake-up latency limit when the loop started,
            whoever asked for it (:func:`cpu_latency_limit_us`; ``None`` where it cannot be
            read).
        cpu_latency_held_us: The request this process holds for its loop
            (:class:`CpuLatencyRequest`), ``None`` if none.
        refused: One line for each setting that was asked and not granted.

    """

    scheduling: str
    priority: int
    memory_locked: bool
    cpus: tuple[int, ...]
    switch_interval_s: float
    dds_threads: tuple[tuple[str, str, int], ...]
    cpu_latency_limit_us: int | None = None
    cpu_latency_held_us: int | None = None
    refused: tuple[str, ...] = ()

    def as_json(self) -> dict[str, Any]:
        """For ``/rths/node_state``, the run's description and ``analysis.json``."""
        return {
            'scheduling': self.scheduling,
            'priority': self.priority,
            'memory_locked': self.memory_locked,
            'cpus': list(self.cpus),
            'refused': list(self.refused),
            'switch_interval_s': self.switch_interval_s,
            'dds_threads': [
                {'name': name, 'scheduling': policy, 'priority': priority}
                for name, policy, priority in self.dds_threads
            ],
            'cpu_latency_limit_us': self.cpu_latency_limit_us,
            'cpu_latency_held_us': self.cpu_latency_held_us,
        }


def lock_memory() -> str:
    """``mlockall`` the process now and for the future; ``''`` or why it was refused."""
    if not sys.platform.startswith('linux'):
        return f'lock_memory: not available on {sys.platform}'
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        return f'lock_memory: mlockall refused ({os.strerror(ctypes.get_errno())})'
    return ''


def unlock_memory() -> None:
    """Undo :func:`lock_memory` (a benchmark that measures with and without)."""
    if sys.platform.startswith('linux'):
        ctypes.CDLL(None).munlockall()


def memory_locked() -> bool:
    """Whether this process has locked memory (``VmLck`` of ``/proc/self/status``)."""
    try:
        status = Path('/proc/self/status').read_text()
    except OSError:
        return False
    for line in status.splitlines():
        if line.startswith('VmLck:'):
            return int(line.split()[1]) > 0
    return False


class CpuLatencyRequest:
    """The process's request on the machine's CPU wake-up latency, held until :meth:`release`.

    A CPU that has nothing to run idles, and waking it for a thread costs the idle state's exit
    latency; in a virtual machine a halted virtual CPU has to be woken by the host, which may
    take longer than a loop's period (docs/performance.md, Real-time pacing). A wake-up of
    that kind is on every hop of a loop message between processes. Holding a request of 0
    (:data:`CPU_LATENCY_DEVICE`) keeps every idle CPU polling, as ``cyclictest`` does while it
    measures: the cost is every CPU of the machine busy while the request is held. A request
    that cannot be made (no such device, not root) is not an error: :attr:`refused` says why.

    Args:
        latency_us: The largest exit latency allowed (0-:data:`CPU_LATENCY_MAX_US`).

    """

    def __init__(self, latency_us: int) -> None:
        if not 0 <= latency_us <= CPU_LATENCY_MAX_US:
            msg = f'cpu_latency_us: must be 0-{CPU_LATENCY_MAX_US} microseconds, got {latency_us}'
            raise RealtimeError(msg)
        self.latency_us = latency_us
        """The latency asked for."""
        self.refused = ''
        """Why the request could not be made (``''``: it is held)."""
        self._fd: int | None = None
        try:  # the descriptor is not inherited by a program the process starts
            self._fd = os.open(CPU_LATENCY_DEVICE, os.O_WRONLY)
            os.write(self._fd, latency_us.to_bytes(4, sys.byteorder, signed=True))
        except OSError as err:
            self.release()
            self.refused = f'cpu_latency_us {latency_us}: {CPU_LATENCY_DEVICE}: {err.strerror}'

    @classmethod
    def asked_by(cls, settings: RealtimeSettings) -> CpuLatencyRequest | None:
        """The request ``settings`` ask for, made now; ``None`` when they ask for none."""
        if settings.cpu_latency_us == CPU_LATENCY_ANY:
            return None
        return cls(settings.cpu_latency_us)

    @property
    def held(self) -> bool:
        """Whether the request is in force (made and not yet released)."""
        return self._fd is not None

    @property
    def held_us(self) -> int | None:
        """The latency held (:attr:`latency_us`), ``None`` once released or when refused."""
        return self.latency_us if self.held else None

    def release(self) -> None:
        """Let the machine's CPUs idle as they would again (idempotent)."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
            self._fd = None


@dataclass(frozen=True, kw_only=True)
class ProcessHold:
    """What a process takes for its real-time loop before the loop's thread starts.

    The memory locked and a CPU latency request, each only if ``settings`` ask for it; the
    loop's thread then applies the rest to itself (:func:`apply_to_thread`). One place for
    the node processes' loop thread, the bench's loops and its CPU-stall spinners.

    Attributes:
        settings: What was asked.
        request: The CPU latency request made, if one was asked for.
        refused: Why a part was not granted, one line each (empty when all was).

    """

    settings: RealtimeSettings
    request: CpuLatencyRequest | None
    refused: tuple[str, ...]

    @classmethod
    def take(cls, settings: RealtimeSettings) -> ProcessHold:
        """Lock the memory and make the CPU latency request, as ``settings`` ask."""
        refused = [lock_memory() if settings.lock_memory else '']
        request = CpuLatencyRequest.asked_by(settings)
        if request is not None:
            refused.append(request.refused)
        return cls(settings=settings, request=request, refused=tuple(filter(None, refused)))

    @property
    def cpu_latency_held_us(self) -> int | None:
        """The CPU latency held (``None``: none asked, refused, or released)."""
        return None if self.request is None else self.request.held_us

    def release(self, *, unlock_memory_too: bool = False) -> None:
        """Let the CPUs idle again (idempotent); also unlock the memory if asked to.

        Args:
            unlock_memory_too: Unlock the process's memory as well, if it was locked (for a
                bench that measures with and without; a node process keeps it locked).

        """
        if self.request is not None:
            self.request.release()
        if unlock_memory_too and self.settings.lock_memory:
            unlock_memory()


def cpu_latency_limit_us() -> int | None:
    """The machine's CPU wake-up latency limit in microseconds (the smallest request held).

    :data:`CPU_LATENCY_MAX_US` when nobody asks; ``None`` where it cannot be read.
    """
    try:
        with CPU_LATENCY_DEVICE.open('rb') as device:
            read = device.read(4)
    except OSError:
        return None
    return int.from_bytes(read, sys.byteorder, signed=True) if len(read) == 4 else None


def _policy_name(policy: int) -> str:
    return next((k for k, v in SCHEDULING_POLICIES.items() if v == policy), str(policy))


def threads_named(prefix: str) -> dict[int, str]:
    """The threads of this process whose kernel name starts with ``prefix``, by id (Linux).

    Threads that end while they are listed are left out; elsewhere than Linux, none.
    """
    found: dict[int, str] = {}
    try:
        tasks = list(Path('/proc/self/task').iterdir())
    except OSError:
        return found
    for task in tasks:
        try:
            name = (task / 'comm').read_text().strip()
        except OSError:  # the thread ended meanwhile
            continue
        if name.startswith(prefix):
            found[int(task.name)] = name
    return found


def _dds_threads_in_force() -> tuple[tuple[str, str, int], ...]:
    """Each DDS thread's name, policy and priority, read back from the kernel."""
    read: list[tuple[str, str, int]] = []
    for tid, name in sorted(threads_named(DDS_THREAD_PREFIX).items()):
        try:
            policy, priority = os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
        except OSError:  # the thread ended meanwhile
            continue
        read.append((name, _policy_name(policy), priority))
    return tuple(read)


def thread_in_force(refused: tuple[str, ...] = ()) -> RealtimeInForce:
    """The calling thread's scheduling (and the process's DDS threads'), read back."""
    if not hasattr(os, 'sched_getscheduler'):
        return RealtimeInForce(
            scheduling='other',
            priority=0,
            memory_locked=False,
            cpus=(),
            refused=refused,
            switch_interval_s=sys.getswitchinterval(),
            dds_threads=(),
            cpu_latency_limit_us=cpu_latency_limit_us(),
        )
    return RealtimeInForce(
        scheduling=_policy_name(os.sched_getscheduler(0)),
        priority=os.sched_getparam(0).sched_priority,
        memory_locked=memory_locked(),
        cpus=tuple(sorted(os.sched_getaffinity(0))),
        refused=refused,
        switch_interval_s=sys.getswitchinterval(),
        dds_threads=_dds_threads_in_force(),
        cpu_latency_limit_us=cpu_latency_limit_us(),
    )


def _schedule_dds_threads(policy: int, priority: int) -> list[str]:
    """Put every DDS thread of the process at ``policy``/``priority``; what was refused."""
    refused: dict[str, str] = {}
    for tid, name in sorted(threads_named(DDS_THREAD_PREFIX).items()):
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(priority))
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except OSError as err:
            refused[name] = str(err)
    if not refused:
        return []
    return [
        f'dds_threads below_loop {priority}: {", ".join(refused)}: {next(iter(refused.values()))}'
    ]


REALTIME_SWITCH_INTERVAL_S = 1e-4
"""Python's thread switch interval in a process whose loop thread is real-time (s).

The interpreter runs one thread at a time. A thread that wants the lock waits this long
before it asks the running one to let go (Python's default: 5 ms); the kernel's priorities do
not enter into it. When an executor's thread runs Python (a timer's tick, a parameter call),
a real-time loop thread that wakes for its step waits up to this interval for the lock, on
top of what the scheduler gives it (docs/performance.md, Real-time pacing)."""


def apply_to_thread(settings: RealtimeSettings) -> RealtimeInForce:
    """Schedule the calling thread as ``settings`` ask, and report what is in force.

    On Linux the policy and the affinity are the thread's own; with a real-time policy granted
    the process's thread switch interval becomes :data:`REALTIME_SWITCH_INTERVAL_S`, and with
    ``dds_threads: below_loop`` every DDS thread of the process gets the same policy one
    priority below (at least 1; their CPUs are left alone): the threads there are now, so call it
    once the process's DDS participant exists. A loop message goes through those threads on its
    way in (docs/lab.md, Real-time settings): left to normal scheduling they wait behind any
    other process's work. A setting the system does not permit (no
    privilege, a CPU that is not there, not Linux) is not an error: the thread runs on with
    what it has, and :attr:`RealtimeInForce.refused` says why.
    """
    refused: list[str] = []
    if settings.cpus:
        try:
            os.sched_setaffinity(0, settings.cpus)
        except (OSError, AttributeError) as err:
            refused.append(f'cpus {list(settings.cpus)}: {err}')
    if settings.scheduling != 'other':
        policy = SCHEDULING_POLICIES[settings.scheduling]
        try:
            os.sched_setscheduler(0, policy, os.sched_param(settings.priority))
        except (OSError, AttributeError) as err:
            refused.append(f'scheduling {settings.scheduling} {settings.priority}: {err}')
        else:
            sys.setswitchinterval(REALTIME_SWITCH_INTERVAL_S)
            if settings.dds_threads == 'below_loop':
                refused += _schedule_dds_threads(policy, max(settings.priority - 1, 1))
    return thread_in_force(tuple(refused))


def wait_until(deadline: float, *, spin_s: float = 0.0) -> None:
    """Return at ``deadline`` (``time.monotonic``): sleep until ``spin_s`` before it, then spin.

    A sleeping thread wakes when the scheduler gets to it; the spin's last stretch on the
    clock takes that wake-up's lateness out of the step (the cost is a core busy for
    ``spin_s`` each period).
    """
    remaining = deadline - time.monotonic()
    if remaining > spin_s:
        time.sleep(remaining - spin_s)
    while time.monotonic() < deadline:
        pass


REALTIME_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        name='realtime.scheduling',
        default='other',
        description=(
            "The loop thread's scheduling: other (Linux's normal), fifo or rr (real-time; needs "
            'root or CAP_SYS_NICE, else the node says so and runs on with other).'
        ),
        read_only=True,
        choices=tuple(SCHEDULING_POLICIES),
    ),
    ParameterSpec(
        name='realtime.priority',
        default=DEFAULT_PRIORITY,
        description="The loop thread's real-time priority with fifo or rr (1-99).",
        read_only=True,
        min_value=1,
        max_value=99,
    ),
    ParameterSpec(
        name='realtime.lock_memory',
        default=False,
        description="mlockall the loop process's memory (no page fault while the loop runs).",
        read_only=True,
    ),
    ParameterSpec(
        name='realtime.cpus',
        default='',
        description='CPUs the loop thread may run on ("1", "0,1", "0-3"; empty: any).',
        read_only=True,
    ),
    ParameterSpec(
        name='realtime.dds_threads',
        default='below_loop',
        description=(
            "With a real-time loop thread, the process's DDS threads (Fast DDS's dds.*, which "
            'carry the loop messages): below_loop (the same policy, one priority below the loop '
            "thread) or normal (Linux's normal scheduling)."
        ),
        read_only=True,
        choices=DDS_THREAD_CHOICES,
    ),
    ParameterSpec(
        name='realtime.cpu_latency_us',
        default=CPU_LATENCY_ANY,
        description=(
            'The CPU wake-up latency the loop process asks of the machine while its loop runs '
            '(Linux PM QoS, /dev/cpu_dma_latency; needs root): 0 keeps idle CPUs polling '
            '(every CPU busy meanwhile); -1 asks nothing.'
        ),
        read_only=True,
        min_value=CPU_LATENCY_ANY,
        max_value=CPU_LATENCY_MAX_US,
    ),
)
"""The scheduling of a loop process, declared by each loop node (``/**`` in a file sets it for
all three; nodes composed in one process must agree)."""
