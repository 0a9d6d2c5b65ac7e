"""Fast DDS shared-memory ports that a dead process left behind, removed before a run starts.

Fast DDS's shared-memory transport gives every participant ports in ``/dev/shm``: a segment
``fastrtps_port<N>``, a named semaphore ``sem.fastrtps_port<N>_mutex`` that guards it, and lock
files ``fastrtps_port<N>_el`` / ``_sl`` that its listener holds (``flock``) while it is alive.
A process killed while it holds the semaphore (SIGKILL, or SIGSTOP and then SIGKILL) leaves
it taken for good: the next participant of that domain that opens the same port number waits
for it forever, inside rclpy's node creation, with nothing on its console. Fast DDS's own
``fastdds shm clean`` removes only ports with a lock file, and such a port often has none.

:func:`remove_stale_ports` removes the ports of one domain whose lock files no live process
holds. A launcher calls it while it holds the domain (:func:`~rths_msgs_py.runtime.domain.\
hold_domain`) and before any node starts, so no participant of its run is half-way through
opening a port; a port that a process of another program is opening at that very moment
could be removed under it, which the lock of the domain cannot rule out.
"""

from __future__ import annotations

import fcntl
import os
import re
from pathlib import Path

SHARED_MEMORY = Path('/dev/shm')  # noqa: S108 (Fast DDS's fixed place, not a temporary file)
"""Where Fast DDS keeps its segments, ports and named semaphores on Linux."""

PORT_BASE = 7400
DOMAIN_GAIN = 250
"""RTPS port mapping (``PB + DG * domain + offset``): a domain's ports lie in ``DG`` numbers."""

_PORT = re.compile(r'(?:sem\.)?fastrtps_port(\d+)(?:_el|_sl|_mutex)?')
"""Any of a port's files: its segment, its lock files and its semaphore."""


def domain_ports(domain_id: int) -> range:
    """The port numbers RTPS may give the participants of ``domain_id``."""
    first = PORT_BASE + DOMAIN_GAIN * domain_id
    return range(first, min(first + DOMAIN_GAIN, 1 << 16))  # port numbers are 16 bits


def _held(lock: Path) -> bool:
    """Whether a live process holds ``lock`` (an ``flock``, exclusive or shared)."""
    try:
        fd = os.open(lock, os.O_RDONLY)
    except OSError:
        return False  # no lock file: no listener took the port
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # closing releases a lock taken here
    return False


def stale_ports(domain_id: int, *, directory: Path = SHARED_MEMORY) -> list[int]:
    """The ports of ``domain_id`` in ``directory`` that no live process listens on."""
    ports = domain_ports(domain_id)
    try:
        names = os.listdir(directory)
    except OSError:
        return []
    found = sorted(
        {int(match[1]) for name in names if (match := _PORT.fullmatch(name))} & set(ports)
    )
    return [
        port
        for port in found
        if not any(_held(directory / f'fastrtps_port{port}{end}') for end in ('_el', '_sl'))
    ]


def remove_stale_ports(domain_id: int, *, directory: Path = SHARED_MEMORY) -> list[int]:
    """Remove the ports of ``domain_id`` that no live process listens on; the ports removed.

    Each port's segment, lock files and named semaphore go together. A port that vanishes
    meanwhile is skipped.
    """
    removed = []
    for port in stale_ports(domain_id, directory=directory):
        stem = f'fastrtps_port{port}'
        for name in (stem, f'{stem}_el', f'{stem}_sl', f'sem.{stem}_mutex'):
            try:
                (directory / name).unlink()
            except FileNotFoundError:
                continue
            except OSError:
                break  # not ours to remove (another user's): leave the port alone
        else:
            removed.append(port)
    return removed
