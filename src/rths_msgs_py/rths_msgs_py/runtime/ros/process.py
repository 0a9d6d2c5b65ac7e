"""A node process's life: its transports, the nodes' spin, the close, and the stop signals.

:func:`run_node` and :func:`run_nodes` are every node executable's ``main``: they point Fast
DDS at the rths profile (:func:`~rths_msgs_py.runtime.transports.use_rths_transports`), build
the nodes on the process's :class:`~rths_msgs_py.runtime.ros.loop.LoopThread`, spin them and
close them. The close is bounded (:data:`CLOSE_LIMIT_S`) and stop signals cut it short; a
node's close lets its readers acknowledge its last messages within the process's budget
(:func:`wait_until_acked`).
"""

from __future__ import annotations

import collections
import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import rclpy
from rclpy.exceptions import InvalidParameterValueException

from rths_msgs_py.errors import ExitCode
from rths_msgs_py.runtime.process_settings import dump_stacks_on_signal, settle_process
from rths_msgs_py.runtime.realtime import (
    CPU_LATENCY_MAX_US,
    REALTIME_PARAMETERS,
    RealtimeError,
    RealtimeInForce,
    RealtimeSettings,
)
from rths_msgs_py.runtime.ros.loop import LoopNode, LoopThread, NodeFactory, RunMaster
from rths_msgs_py.runtime.ros.shutdown import is_stop_signal_shutdown, wake_on_shutdown
from rths_msgs_py.runtime.ticker import Ticker
from rths_msgs_py.runtime.transports import use_rths_transports
from rths_msgs_py.status import CLOSING_WITH, PROCESS_STATUS_ENV, REFUSED, add_status

if TYPE_CHECKING:
    from rclpy.node import Node


def run_node(node_factory: NodeFactory, *, args: list[str] | None = None) -> int:
    """Run one node in this process (see :func:`run_nodes`)."""
    return run_nodes([node_factory], args=args)


def run_nodes(
    node_factories: Sequence[NodeFactory],
    *,
    args: list[str] | None = None,
    local_hops: bool = False,
) -> int:
    """Init rclpy, build the nodes, spin them until one finishes or a signal arrives, shut down.

    Each factory is called with the process's :class:`LoopThread` and returns a node. The
    nodes share the loop thread (the loop topics), so nodes composed in one process hand a
    step to each other without waking another process; each node has an executor of its own
    (timers, parameters, status topics), the first node with a ``finished`` future (or the
    first node) on this thread and the others each on a thread of its own, so that one node's
    slow callback (a design in a parameter callback) never holds up another's timers. If a
    node has a ``finished`` future its result is the exit code and spinning stops when it
    completes (130 if a signal ended it first). A factory's ``prepare_process()``, if it has
    one, is called before rclpy starts (a node's worker process forked while no DDS thread
    runs). A refused configuration (``ValueError``
    raised while building a node) prints one line naming the field and returns 2. SIGINT and
    SIGTERM end the spin and shut down cleanly: the loop thread is stopped first, then each
    node's ``close()`` runs (a failure there is printed, the shutdown goes on), then the nodes
    are destroyed. Once built, the process is settled for the loop
    (:func:`rths_msgs_py.runtime.process_settings.settle_process`). With ``local_hops`` the nodes'
    loop messages are handed to each other in the process (:class:`LoopThread`).
    """
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    use_rths_transports()
    dump_stacks_on_signal()
    for factory in node_factories:  # what must happen before rclpy starts its threads
        prepare = getattr(factory, 'prepare_process', None)
        if prepare is not None:
            prepare()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL)
    nodes: list[LoopNode] = []
    loop: LoopThread | None = None
    sides: list[tuple[Any, threading.Thread]] = []
    watch: Ticker | None = None
    code: int = ExitCode.OK
    try:
        loop = LoopThread(local_hops=local_hops)
        try:
            for factory in node_factories:
                nodes.append(factory(loop))
            settings = asked_realtime(nodes)
        except (ValueError, InvalidParameterValueException) as err:
            print(f'error: {err}', file=sys.stderr)
            _tell_launcher({REFUSED: str(err)})
            code = ExitCode.REFUSED
            return code
        settle_process()  # before the executor and loop threads: they inherit the timer slack
        master = next((n for n in nodes if isinstance(n, RunMaster)), nodes[0])
        # the loop thread first: what it was granted is known before any node announces it
        loop.start(settings)
        _say_realtime(master, settings, loop.in_force)
        # every LoopNode is an rclpy Node (the protocol names only what run_nodes calls)
        master_node = cast('Node', master)
        executor = SingleThreadedExecutor()
        executor.add_node(master_node)
        sides = _spin_on_threads([node for node in nodes if node is not master])
        watch = wake_on_shutdown(master_node.context, [executor, *(side for side, _ in sides)])
        if not isinstance(master, RunMaster):
            executor.spin()  # returns, without raising, if a signal came during a callback
            code = ExitCode.OK if master_node.context.ok() else ExitCode.INTERRUPTED
        else:
            finished = master.finished
            executor.spin_until_future_complete(finished)
            code = int(finished.result()) if finished.done() else ExitCode.INTERRUPTED
    except BaseException as err:
        if not is_stop_signal_shutdown(err, rclpy.get_default_context()):
            code = ExitCode.FAILED  # a node's own error: the traceback follows, the close runs
            raise
        code = ExitCode.INTERRUPTED if code == ExitCode.OK else code
    finally:
        _close(code, nodes, loop, sides, watch)
    return code


def _spin_on_threads(nodes: Sequence[LoopNode]) -> list[tuple[Any, threading.Thread]]:
    """An executor for each node, spun on a thread of its own; the executors and threads."""
    from rclpy.executors import SingleThreadedExecutor

    sides = []
    for node in nodes:
        side = SingleThreadedExecutor()
        side.add_node(cast('Node', node))
        thread = threading.Thread(target=_spin_quietly, args=(side,), daemon=True)
        thread.start()
        sides.append((side, thread))
    return sides


def _close(
    code: int,
    nodes: Sequence[LoopNode],
    loop: LoopThread | None,
    sides: Sequence[tuple[Any, threading.Thread]],
    watch: Ticker | None,
) -> None:
    """The process's close once the run's code is decided: the loop thread, the nodes, rclpy."""
    # The run's code is decided. From here the close is bounded (_ClosePhase), and a stop
    # signal from the launcher (while the nodes wait for the recorder's acknowledgements,
    # or during the interpreter's teardown) must not raise in the middle: a traceback, and
    # -2 instead of that code. A node that must finish its close (the recorder writing its
    # backlog) sets ``close_limit_s = None``: only the launcher's SIGKILL bounds it then.
    limits = [getattr(node, 'close_limit_s', CLOSE_LIMIT_S) for node in nodes]
    closing = _ClosePhase(code, limit_s=None if None in limits else CLOSE_LIMIT_S)
    _tell_launcher({CLOSING_WITH: code})
    try:
        if watch is not None:
            watch.stop(timeout_s=0.0)
        if loop is not None:
            loop.stop(timeout_s=0.5)  # first: nothing is taken while the nodes close
        _ACKS.begin()
        for node in nodes:
            try:
                node.close()
            except Exception as err:  # e.g. the context is already shut down by a signal
                name = node.get_name()
                print(f'{name}: close: {type(err).__name__}: {err}', file=sys.stderr)
        for side, thread in sides:
            side.shutdown(timeout_sec=0.5)
            thread.join(timeout=0.5)
        if loop is not None:
            loop.destroy()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    finally:
        closing.done()


def asked_realtime(nodes: Sequence[Any]) -> RealtimeSettings:
    """The scheduling the loop nodes of a process ask for (their ``realtime.*`` parameters).

    Raises:
        RealtimeError: A malformed setting, or nodes of one process that disagree.

    """
    asked: dict[str, RealtimeSettings] = {}
    for node in nodes:
        if node.has_parameter(REALTIME_PARAMETERS[0].name):
            values = {
                spec.name: node.get_parameter(spec.name).value for spec in REALTIME_PARAMETERS
            }
            asked[node.get_name()] = RealtimeSettings.from_parameters(values)
    if len(set(asked.values())) > 1:
        shown = '; '.join(f'{name}: {settings}' for name, settings in asked.items())
        msg = (
            f'realtime: the nodes of one process ask for different settings ({shown}): '
            'set them once under /**'
        )
        raise RealtimeError(msg)
    return next(iter(asked.values()), RealtimeSettings())


def _cpu_latency_said(limit_us: int | None) -> str:
    """The machine's CPU wake-up latency limit for the log line ('' when there is none)."""
    if limit_us is None or limit_us >= CPU_LATENCY_MAX_US:
        return ''
    return ', idle CPUs polling' if limit_us == 0 else f', CPU wake-up latency {limit_us} us'


def _say_realtime(node: Any, settings: RealtimeSettings, in_force: RealtimeInForce | None) -> None:
    """Log once what the loop thread was granted, and what it was refused."""
    if in_force is None or (settings.is_default and not in_force.refused):
        return
    cpus = ','.join(map(str, in_force.cpus))
    dds = collections.Counter(f'{policy} {prio}' for _, policy, prio in in_force.dds_threads)
    node.get_logger().info(
        f'realtime: loop thread {in_force.scheduling} {in_force.priority}, CPUs {cpus}, '
        f'memory {"locked" if in_force.memory_locked else "not locked"}, DDS threads '
        + (', '.join(f'{n} at {what}' for what, n in sorted(dds.items())) or 'none')
        + _cpu_latency_said(in_force.cpu_latency_limit_us)
    )
    for refusal in in_force.refused:
        node.get_logger().warning(f'realtime: not in force: {refusal}; running on without it')


def _tell_launcher(fields: dict[str, Any]) -> None:
    """Add ``fields`` to the process's status file, if it has one (:data:`PROCESS_STATUS_ENV`)."""
    where = os.environ.get(PROCESS_STATUS_ENV)
    if not where:
        return
    try:
        add_status(Path(where), fields)
    except OSError as err:
        print(f'error: cannot write the status file {where}: {err}', file=sys.stderr)


CLOSE_LIMIT_S = 4.0
"""How long a node process may take to close once its run's code is decided: below the
launcher's grace for SIGINT (``STOP_GRACE_S``, 5 s), so that a close that hangs ends with the
decided code and every thread's stack in the node's log, not with the launcher's SIGKILL. Its
parts: the loop thread's join (0.5 s), the acknowledgements (:data:`ACK_WAIT_S`), each other
node's executor (0.5 + 0.5 s)."""

ACK_WAIT_S = 1.5
"""How long the nodes of a process wait for their readers' acknowledgements, all together,
when they close (a dead reader never acknowledges); well inside :data:`CLOSE_LIMIT_S`."""


class _AckBudget:
    """What is left of the process's time for acknowledgements (shared by its nodes)."""

    def __init__(self) -> None:
        self.hurry = threading.Event()  # a stop signal during the close: skip what is left
        self.until = float('inf')  # monotonic time; set when the close begins

    def begin(self) -> None:
        """The nodes' closes begin: :data:`ACK_WAIT_S` from now for all of them."""
        import time

        self.until = time.monotonic() + ACK_WAIT_S

    def left(self, deadline: float) -> float:
        """Seconds left before ``deadline`` or the close's own, 0 if hurried."""
        import time

        if self.hurry.is_set():
            return 0.0
        return min(deadline, self.until) - time.monotonic()


_ACKS = _AckBudget()


class _ClosePhase:
    """The close of a node process: stop signals hurry it, a watchdog bounds it.

    A stop signal no longer raises (SIGINT and SIGTERM are the launcher's: the first says
    "stop", the second "you are late"); it cuts short the waits for acknowledgements. If the
    close has not ended after :data:`CLOSE_LIMIT_S`, the watchdog prints every thread's stack
    and ends the process with the decided code.
    """

    def __init__(self, code: int, *, limit_s: float | None = CLOSE_LIMIT_S) -> None:
        self._code = code
        self._limit_s = limit_s
        self._done = threading.Event()
        signal.signal(signal.SIGINT, self._hurry)
        signal.signal(signal.SIGTERM, self._hurry)
        if limit_s is not None:
            threading.Thread(target=self._watch, name='rths-close-watchdog', daemon=True).start()
            # If the interpreter holds the lock the watchdog needs, the C-level backstop still
            # ends the process (code 1) a moment later; cancelled when the close ends in time.
            faulthandler.dump_traceback_later(limit_s + 1.0, exit=True, file=sys.stderr)

    def done(self) -> None:
        """The close ended (the interpreter's teardown follows)."""
        self._done.set()
        if self._limit_s is not None:
            faulthandler.cancel_dump_traceback_later()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)

    @staticmethod
    def _hurry(signum: int, frame: Any) -> None:
        _ACKS.hurry.set()

    def _watch(self) -> None:
        assert self._limit_s is not None
        if self._done.wait(self._limit_s):
            return
        print(
            f'close did not end within {self._limit_s:g} s; ending with code {self._code}; '
            'where each thread was:',
            file=sys.stderr,
            flush=True,
        )
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stdout.flush()
        os._exit(self._code)


def _spin_quietly(executor: Any) -> None:
    """Spin a node's executor on its own thread until rclpy shuts down."""
    try:
        executor.spin()
    except BaseException as err:
        if not is_stop_signal_shutdown(err, executor.context):
            raise


def wait_until_acked(
    node: Any, publishers: Iterable[Any], *, timeout_s: float = ACK_WAIT_S
) -> None:
    """Before a node goes: let every reader acknowledge what ``publishers`` sent.

    Needed where a node's process ends right after its last message (the loop nodes composed
    in one process end together when the substructure finishes: without this the recorder
    lost the last measurements). ``timeout_s`` bounds the whole wait (a reader that died
    never acknowledges); during a process's close, the nodes share :data:`ACK_WAIT_S`, and a
    stop signal cuts the wait short. Skipped once a signal has shut rclpy down.
    """
    import time

    from rclpy.duration import Duration

    if not node.context.ok():
        return
    deadline = time.monotonic() + timeout_s
    slice_s = 0.05  # how often a stop signal is looked at
    for publisher in publishers:
        while True:
            left = _ACKS.left(deadline)
            if left <= 0:
                return
            wait = Duration(nanoseconds=int(min(slice_s, left) * 1e9))
            if publisher.wait_for_all_acked(wait):
                break
