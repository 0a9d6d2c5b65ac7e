"""One run per ROS 2 domain: the checks a launcher makes before it starts a run.

Two runs on one domain record each other: every loop topic has the same name in both, so each
recorder takes both runs' messages. Two guards keep them apart:

* :func:`hold_domain`: a launcher holds a lock of the domain on this computer for as long as
  its run lasts (``flock`` on a file in the temporary folder, released by the kernel when the
  launcher ends, however it ends). A second launcher of the same domain here is refused at
  once, with the first one's folder, process and start time. With discovery limited to this
  computer (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, rths's default), no other computer's
  run can reach the domain, so this is the whole check.
* :func:`require_free_domain`: when nodes of the run are on other computers (discovery over
  the subnet), a launcher also looks at the domain with a short-lived node of its own, in a
  context of its own: the rths nodes found there, the run description a running test has
  latched on ``/rths/run_info`` and the bag folder of any recorder.
"""

from __future__ import annotations

import contextlib
import fcntl
import getpass
import json
import os
import socket
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rths_msgs_py.contract import TOPIC_RUN_INFO, ContractError, decode_status, describe_run
from rths_msgs_py.errors import RthsError

PROBE_S = 2.0
"""How long the domain is watched for peers (0.05-0.4 s on one idle machine, more under load)."""

RUN_NODES = frozenset({'substructure', 'recorder', 'compensator', 'actuator_sim'})
"""The nodes of an rths run: any of them on a domain means a run is there."""


class DomainInUseError(RthsError, ValueError):
    """Another run is on the domain a run was to start on; nothing was started."""


@dataclass(frozen=True, kw_only=True)
class DomainPeers:
    """What a look at a domain found.

    Attributes:
        domain_id: The domain looked at.
        nodes: The fully qualified names of the nodes found there (the probe's own left out).
        runs: The run descriptions latched on ``/rths/run_info`` there.
        recorder_outputs: The bag folders of the recorders found (their ``output`` parameter).

    """

    domain_id: int
    nodes: tuple[str, ...]
    runs: tuple[dict[str, Any], ...] = field(default=())
    recorder_outputs: tuple[str, ...] = field(default=())

    def run_nodes(self, *, expected: frozenset[str] = frozenset()) -> tuple[str, ...]:
        """The nodes of another run: rths run nodes not named in ``expected``."""
        return tuple(n for n in self.nodes if n.rsplit('/', 1)[-1] in RUN_NODES - expected)

    def describe_other_run(self, *, expected: frozenset[str] = frozenset()) -> str:
        """One sentence naming the run found on the domain (empty if there is none)."""
        nodes = self.run_nodes(expected=expected)
        if not nodes and not self.runs:
            return ''
        parts = [describe_run(run) for run in self.runs]
        parts += [f'its recorder writes {o}' for o in self.recorder_outputs]
        parts.append(f'nodes {", ".join(sorted(nodes or self.nodes))}')
        return f'domain {self.domain_id} is in use by another run ({"; ".join(parts)})'


def look_at_domain(domain_id: int, *, wait_s: float = PROBE_S) -> DomainPeers:
    """The nodes and latched runs on ``domain_id``, watched for ``wait_s``.

    The probe's node lives in a context of its own, shut down before this returns, so a
    process that calls this starts no ROS 2 node of its own and keeps none.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    from rths_msgs_py.runtime.ros import LATCHED_QOS
    from rths_msgs_py.runtime.transports import use_rths_transports

    use_rths_transports()
    context = Context()
    # no signal handlers of rclpy's: the launcher's own stop a run in order
    rclpy.init(context=context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(
            f'rths_domain_probe_{time.monotonic_ns() % 1_000_000}',
            context=context,
            start_parameter_services=False,
            enable_rosout=False,
        )
        runs: list[dict[str, Any]] = []

        def take(msg: Any) -> None:
            with contextlib.suppress(ContractError):
                runs.append(decode_status(msg.data))

        node.create_subscription(String, TOPIC_RUN_INFO, take, LATCHED_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        end = time.monotonic() + wait_s
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        own = node.get_fully_qualified_name()
        nodes = tuple(
            sorted(
                f'{ns.rstrip("/")}/{name}'
                for name, ns in node.get_node_names_and_namespaces()
                if f'{ns.rstrip("/")}/{name}' != own
            )
        )
        outputs = tuple(
            _recorder_output(node, executor, name)
            for name in nodes
            if name.rsplit('/', 1)[-1] == 'recorder'
        )
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()
    finally:
        context.try_shutdown()
    return DomainPeers(
        domain_id=domain_id,
        nodes=nodes,
        runs=tuple(runs),
        recorder_outputs=tuple(o for o in outputs if o),
    )


def _recorder_output(node: Any, executor: Any, name: str) -> str:
    """A recorder's ``output`` parameter, asked through its parameter service ('' if no answer)."""
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, name)
    if not client.wait_for_services(timeout_sec=1.0):
        return ''
    future = client.get_parameters(['output'])
    executor.spin_until_future_complete(future, timeout_sec=1.0)
    if not future.done() or future.result() is None or not future.result().values:
        return ''
    return str(future.result().values[0].string_value)


def require_free_domain(domain_id: int, *, expected: frozenset[str] = frozenset()) -> None:
    """Refuse to start a run on a domain another run is using.

    Args:
        domain_id: The domain the run is to start on.
        expected: Nodes of this run already on the domain (started on another computer).

    Raises:
        DomainInUseError: Another run's nodes (or its latched run description) are there.

    """
    peers = look_at_domain(domain_id)
    other = peers.describe_other_run(expected=expected)
    if other:
        msg = (
            f"{other}; its messages and this run's would mix in both bags: give this run "
            'another --domain-id (or ROS_DOMAIN_ID), or wait for that run to end'
        )
        raise DomainInUseError(msg)


def domain_lock_path(domain_id: int) -> Path:
    """The file whose lock stands for ``domain_id`` on this computer."""
    return Path(tempfile.gettempdir()) / f'rths-domain-{domain_id}.lock'


@contextlib.contextmanager
def hold_domain(domain_id: int, *, out_dir: Path) -> Iterator[None]:
    """Hold ``domain_id`` on this computer while the block runs (one run per domain).

    The lock file says who holds it (folder, process, user, start time), so that a refused
    launcher can name the run it waits for.

    Raises:
        DomainInUseError: Another launcher on this computer holds the domain.

    """
    path = domain_lock_path(domain_id)
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except PermissionError:  # another user's lock file: read-only is enough to lock it
        fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            msg = (
                f'domain {domain_id} is in use by another run on this computer '
                f"({_holder(path)}); its messages and this run's would mix in both bags: "
                'give this run another --domain-id (or ROS_DOMAIN_ID), or wait for it to end'
            )
            raise DomainInUseError(msg) from None
        holder = {
            'out_dir': str(out_dir.resolve()),
            'pid': os.getpid(),
            'user': _user(),
            'host': socket.gethostname(),
            'started': datetime.now(UTC).isoformat(timespec='seconds'),
        }
        with contextlib.suppress(OSError):  # a read-only lock file still locks
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(holder) + '\n').encode(), 0)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, 0)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _user() -> str:
    """The user name of this process (its uid where the system has no name for it)."""
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # a uid with no passwd entry (a container)
        return f'uid {os.getuid()}'


def _holder(path: Path) -> str:
    """Who holds the lock at ``path``, in words (what its file says)."""
    try:
        holder = json.loads(path.read_text(encoding='utf-8'))
        return (
            f'{holder["out_dir"]}, process {holder["pid"]} of {holder["user"]}, '
            f'started {holder["started"]}'
        )
    except (OSError, ValueError, KeyError, TypeError):
        return f'its lock {path} is held'
