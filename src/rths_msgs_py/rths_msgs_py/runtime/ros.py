"""ROS side of the rths contract: QoS profiles and conversions between messages and the core.

The topic names, message layout and stamp convention are defined in
:mod:`rths_msgs_py.contract`; this module adds what needs ``rclpy`` and the message packages.

QoS profiles:

* :data:`LOOP_QOS` (loop topics): reliable, keep-all, volatile. A loop sample is never
  overwritten in a history queue: a slow reader (the recorder) applies back-pressure instead
  of losing steps. In lock-step runs only one step is in flight at a time anyway.
* :data:`LATCHED_QOS` (status topics): reliable, transient-local, last 100, so that a
  late-joining recorder or tool still receives the run's description and state.
* :data:`MONITOR_QOS` (plots, diagnostics): best effort, last 10; monitoring never slows the
  loop.
"""

from __future__ import annotations

import collections
import contextlib
import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, MutableMapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast, runtime_checkable

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.guard_condition import GuardCondition
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rths_msgs_py.contract import (
    INTERFACE_JOINT,
    TOPIC_NODE_STATE,
    FloorsSample,
    LoopSample,
    StepSequence,
    decode_status,
    encode_status,
    floor_joint_names,
    floors_sample_of,
    loop_sample_of,
    split_stamp,
    step_to_stamp_ns,
)
from rths_msgs_py.errors import ExitCode
from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue
from rths_msgs_py.runtime.realtime import (
    CPU_LATENCY_MAX_US,
    REALTIME_PARAMETERS,
    ProcessHold,
    RealtimeError,
    RealtimeInForce,
    RealtimeSettings,
    apply_to_thread,
    dump_stacks_on_signal,
    settle_process,
)
from rths_msgs_py.runtime.ticker import Ticker

if TYPE_CHECKING:
    from rclpy.node import Node

LOOP_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_ALL,
    durability=DurabilityPolicy.VOLATILE,
)
LATCHED_QOS = QoSProfile(
    reliability=ReliabilityPolicy.RELIABLE,
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
MONITOR_QOS = QoSProfile(
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    durability=DurabilityPolicy.VOLATILE,
)


def to_joint_state(sample: LoopSample, rate_hz: float) -> JointState:
    """Build the loop message for ``sample`` (``nan`` velocity/effort are left out)."""
    msg = JointState()
    sec, nanosec = split_stamp(step_to_stamp_ns(sample.step, rate_hz))
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.name = [INTERFACE_JOINT]
    msg.position = [sample.position]
    if sample.velocity == sample.velocity:
        msg.velocity = [sample.velocity]
    if sample.effort == sample.effort:
        msg.effort = [sample.effort]
    return msg


def from_joint_state(msg: Any, rate_hz: float) -> LoopSample:
    """Read a loop message (a ``JointState`` from rclpy or from a bag reader).

    Raises:
        ContractError: Not one interface joint, no position, or a stamp off the loop grid.

    """
    stamp = msg.header.stamp
    return loop_sample_of(
        names=list(msg.name),
        sec=stamp.sec,
        nanosec=stamp.nanosec,
        position=msg.position,
        velocity=msg.velocity,
        effort=msg.effort,
        rate_hz=rate_hz,
    )


def to_floors_state(sample: FloorsSample, rate_hz: float) -> JointState:
    """Build the ``/rths/floors`` message of ``sample``."""
    msg = JointState()
    sec, nanosec = split_stamp(step_to_stamp_ns(sample.step, rate_hz))
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.name = floor_joint_names(len(sample.numerical))
    msg.position = [*sample.numerical, *sample.reference]
    return msg


def from_floors_state(msg: Any, rate_hz: float) -> FloorsSample:
    """Read a ``/rths/floors`` message (from rclpy or a bag reader).

    Raises:
        ContractError: Not the floors' joints, or a stamp off the loop grid.

    """
    stamp = msg.header.stamp
    return floors_sample_of(
        names=list(msg.name),
        sec=stamp.sec,
        nanosec=stamp.nanosec,
        position=msg.position,
        rate_hz=rate_hz,
    )


def to_status(payload: dict[str, Any]) -> String:
    """Build a status message (``std_msgs/String`` with a JSON object)."""
    return String(data=encode_status(payload))


def from_status(msg: Any) -> dict[str, Any]:
    """Read a status message."""
    return decode_status(msg.data)


def descriptor_of(spec: ParameterSpec) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` for ``spec``: description, range, choices, read-only."""
    descriptor = ParameterDescriptor(
        name=spec.name,
        description=spec.description,
        read_only=spec.read_only,
        additional_constraints=(
            f'one of: {", ".join(spec.allowed_choices)}' if spec.allowed_choices else ''
        ),
    )
    bounded = spec.min_value is not None or spec.max_value is not None
    if bounded and isinstance(spec.default, float):
        low = -sys.float_info.max if spec.min_value is None else spec.min_value
        high = sys.float_info.max if spec.max_value is None else spec.max_value
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
        ]
    elif bounded and not isinstance(spec.default, (bool, str)):
        low = -(2**63) if spec.min_value is None else int(spec.min_value)
        high = 2**63 - 1 if spec.max_value is None else int(spec.max_value)
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=0)]
    return descriptor


def declare_parameters(node: Any, specs: Iterable[ParameterSpec]) -> dict[str, ParameterValue]:
    """Declare ``specs`` on ``node`` with their descriptors and return the checked values.

    Raises:
        ParameterError: A value from a parameters file or ``-p`` is refused.

    """
    values: dict[str, ParameterValue] = {}
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor_of(spec))
        except InvalidParameterTypeException:
            msg = f'{spec.name}: expected {type(spec.default).__name__} (e.g. {spec.default!r})'
            raise ParameterError(msg) from None
        values[spec.name] = spec.check(param.value)
    return values


@runtime_checkable
class LoopNode(Protocol):
    """What :func:`run_nodes` needs of a node of the rths graph (an ``rclpy`` ``Node``).

    ``close`` runs at shutdown, after the loop thread has stopped and before the node is
    destroyed: it lets readers acknowledge the last messages and stops the node's workers.
    """

    def get_name(self) -> str:
        """The node's name."""
        ...

    def close(self) -> None:
        """Finish before the node goes (it may wait briefly for acknowledgements)."""
        ...

    def destroy_node(self) -> None:
        """Release the node's entities."""
        ...


@runtime_checkable
class RunMaster(LoopNode, Protocol):
    """A node whose run decides the process's end: ``finished`` completes with the exit code."""

    finished: Any


NodeFactory = Callable[['LoopThread'], LoopNode]
"""Builds one node on the process's loop thread (a node class taking the loop thread)."""

QueuedCall = tuple[Callable[[], None], Callable[[Exception], None]]
"""A call queued for the loop thread (:meth:`LoopThread.call_soon`) and its error handler."""


def take_in_order(sequence: StepSequence, step: int, logger: Any) -> bool:
    """Admit ``step`` through ``sequence``, logging what it says; whether to answer the step."""
    accepted, note = sequence.admit(step)
    # One call site per severity: rclpy refuses a call site whose severity changes
    # ("Logger severity cannot be changed between calls").
    if note and accepted:
        logger.error(note)
    elif note:
        logger.warning(note)
    return accepted


FASTDDS_PROFILE = Path(__file__).with_name('fastdds_profile.xml')
"""The Fast DDS profile of rths node processes: shared memory with a deep port queue."""
PROFILE_VARIABLES = (
    'FASTRTPS_DEFAULT_PROFILES_FILE',
    'FASTDDS_DEFAULT_PROFILES_FILE',
    'FASTDDS_BUILTIN_TRANSPORTS',
)
"""Environment variables by which a user chooses Fast DDS's transports: any one set wins."""


def use_rths_transports(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Point Fast DDS at :data:`FASTDDS_PROFILE` unless the user chose transports; whether set.

    Call before the process's first node (its DDS participant reads the profile then).
    """
    if any(environ.get(name) for name in PROFILE_VARIABLES):
        return False
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(FASTDDS_PROFILE)
    return True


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
    (:func:`rths_msgs_py.runtime.realtime.settle_process`). With ``local_hops`` the nodes'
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
        for node in nodes:
            if node is not master:
                side = SingleThreadedExecutor()
                side.add_node(cast('Node', node))
                thread = threading.Thread(target=_spin_quietly, args=(side,), daemon=True)
                thread.start()
                sides.append((side, thread))
        watch = wake_on_shutdown(master_node.context, [executor, *(side for side, _ in sides)])
        if not isinstance(master, RunMaster):
            executor.spin()  # returns, without raising, if a signal came during a callback
            code = ExitCode.OK if master_node.context.ok() else ExitCode.INTERRUPTED
        else:
            finished = master.finished
            executor.spin_until_future_complete(finished)
            code = int(finished.result()) if finished.done() else ExitCode.INTERRUPTED
    except BaseException as err:
        if not shut_down_under_the_spin(err, rclpy.get_default_context()):
            code = ExitCode.FAILED  # a node's own error: the traceback follows, the close runs
            raise
        code = ExitCode.INTERRUPTED if code == ExitCode.OK else code
    finally:
        # The run's code is decided. From here the close is bounded (_ClosePhase), and a stop
        # signal from the launcher (while the nodes wait for the recorder's acknowledgements,
        # or during the interpreter's teardown) must not raise in the middle: a traceback, and
        # -2 instead of that code. A node that must finish its close (the recorder writing its
        # backlog) sets ``close_limit_s = None``: only the launcher's SIGKILL bounds it then.
        limits = [getattr(node, 'close_limit_s', CLOSE_LIMIT_S) for node in nodes]
        closing = _ClosePhase(code, limit_s=None if None in limits else CLOSE_LIMIT_S)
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
    return code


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


SHUTDOWN_WATCH_S = 0.2
"""How often a node process looks whether rclpy was shut down under its executors (s)."""


def wake_on_shutdown(context: Any, executors: Sequence[Any]) -> Ticker:
    """Wake ``executors`` once ``context`` is shut down, however that came about; started.

    On SIGINT or SIGTERM rclpy's signal thread triggers the executors' signal guard first and
    shuts the contexts down after. An executor that wakes in between finds the context still
    up and waits again; with no timer of its own (the watchdogs tick on :class:`Ticker`
    threads) nothing wakes it any more, and the process sits out the signal that stopped it.
    This ticker looks every :data:`SHUTDOWN_WATCH_S`, wakes each executor once the context is
    down (they then end with ``ExternalShutdownException``), and stops. A tick is one call of
    ``context.ok()``: nothing like an executor's wake-up for the loop thread to wait for.

    Returns:
        The running ticker; stop it when the spin has ended.

    """
    watch: Ticker

    def look() -> None:
        if context.ok():
            return
        try:
            for executor in executors:
                try:
                    executor.wake()
                except Exception as err:  # e.g. one already shut down: the others still wake
                    report(err)
        finally:
            watch.stop(timeout_s=0.0)

    def report(err: Exception) -> None:
        print(f'shutdown watch: {type(err).__name__}: {err}', file=sys.stderr)

    watch = Ticker(SHUTDOWN_WATCH_S, look, name='rths-shutdown-watch', on_error=report)
    watch.start()
    return watch


def shut_down_under_the_spin(err: BaseException, context: Any) -> bool:
    """Whether ``err`` ended a spin because a stop signal shut ``context`` down: not a failure.

    Besides ``KeyboardInterrupt`` and ``ExternalShutdownException``, rclpy's own word for it:
    its executor looks at ``context.ok()`` and then builds its wait set, and a signal in
    between makes the wait set's construction raise ``RCLError`` ("the given context is not
    valid"). Any ``RCLError`` once the context is down counts (a node still being built, the
    loop's guard condition).
    """
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    if isinstance(err, (KeyboardInterrupt, ExternalShutdownException)):
        return True
    return isinstance(err, _rclpy.RCLError) and not context.ok()


def _spin_quietly(executor: Any) -> None:
    """Spin a node's executor on its own thread until rclpy shuts down."""
    try:
        executor.spin()
    except BaseException as err:
        if not shut_down_under_the_spin(err, executor.context):
            raise


WAKE_NS = 100_000_000
"""The loop thread looks at its stop flag at least this often (ns)."""

WATCHDOG_PERIOD_S = 0.25
"""The longest period of a running node's watchdog (s).

Every tick is Python that shares the interpreter's lock with a real-time loop thread in the
same process, so a watchdog ticks no more often than its timeout needs
(:func:`watchdog_period_s`), and on a thread of its own rather than the executor
(:class:`rths_msgs_py.runtime.ticker.Ticker`)."""


def watchdog_period_s(timeout_s: float) -> float:
    """A watchdog's period for ``timeout_s``: an eighth of it, at most 0.25 s."""
    return min(WATCHDOG_PERIOD_S, timeout_s / 8)


class LoopThread:
    """The loop topics of a process, taken by a wait set of their own on a thread of their own.

    rclpy's executors rebuild their wait set from every entity of a node (parameter services,
    timers, latched topics) and go through a generator and a task for each message, which
    costs a loop hop a large share of its latency (measured in docs/performance.md). Here
    a node's loop publishers and subscriptions live on a loop node of its own
    (:meth:`loop_node`, no parameter services) that no executor spins; this thread waits on
    the subscriptions handed to it (:meth:`take`) and a guard condition only, takes every
    message that is ready and calls its callback at once. Everything else of a node stays on
    the executor, so the loop callbacks run concurrently with those: shared state needs a
    lock. Nodes composed in one process share the thread.

    With ``local_hops`` (the composed ``loop_container``) a loop topic's readers in this
    process are not DDS readers: what a loop publisher (:meth:`publisher`) sends goes to DDS,
    for the recorder and any tool, and is handed to this process's readers of the topic
    (:meth:`subscribe`) by this thread, in the order it was sent, without a DDS delivery, a
    take or a wait. The nodes see the same bytes as over DDS, so the arithmetic is the same.
    Without it (a node process of its own) :meth:`subscribe` is a DDS subscription taken by
    this thread's wait set.

    Args:
        local_hops: Hand loop messages to this process's readers directly.

    """

    def __init__(self, *, local_hops: bool = False) -> None:
        self._local_hops = local_hops
        self._local_readers: dict[str, list[LocalSubscription]] = {}
        self._local_publishers: dict[str, int] = {}
        self._handed: collections.deque[tuple[str, bytes]] = collections.deque()
        self._calls: collections.deque[QueuedCall] = collections.deque()
        self._thread_id: int | None = None
        self._nodes: list[Any] = []
        self._entries: list[tuple[Any, Any]] = []
        self._with_info: dict[int, bool] = {}
        self._wake: GuardCondition | None = None
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._settings = RealtimeSettings()
        self._scheduled = threading.Event()
        self._hold: ProcessHold | None = None
        self.in_force: RealtimeInForce | None = None
        """The loop thread's scheduling once started (``None``: no loop topics here)."""

    def loop_node(self, name: str) -> Any:
        """A node for loop topics (e.g. ``compensator_loop``), destroyed with the thread."""
        from rclpy.node import Node

        node = Node(name, start_parameter_services=False)
        self._nodes.append(node)
        return node

    def publisher(self, node: Any, topic: str) -> LoopPublisher:
        """A loop publisher of ``topic`` on ``node`` (a :meth:`loop_node`)."""
        if self._local_hops:
            self._local_publishers[topic] = self._local_publishers.get(topic, 0) + 1
        return LoopPublisher(node.create_publisher(JointState, topic, LOOP_QOS), self, topic)

    def subscribe(self, node: Any, topic: str, callback: Any, *, on_error: Any) -> Any:
        """``callback(data)`` with the CDR bytes of each ``topic`` message, on this thread.

        A DDS subscription on ``node`` taken by this thread (:meth:`take`); with
        ``local_hops`` a :class:`LocalSubscription` fed by this process's loop publishers.
        """
        if self._thread is not None:
            msg = 'subscriptions must be made before the loop starts'
            raise RuntimeError(msg)
        if self._local_hops:
            local = LocalSubscription(self, topic, callback, on_error)
            self._local_readers.setdefault(topic, []).append(local)
            return local
        subscription = node.create_subscription(JointState, topic, callback, LOOP_QOS, raw=True)
        self.take(subscription, on_error=on_error)
        return subscription

    def local_readers(self, topic: str) -> int:
        """Readers of ``topic`` in this process that are handed its messages directly."""
        return len(self._local_readers.get(topic, ()))

    def local_publishers(self, topic: str) -> int:
        """Loop publishers of ``topic`` in this process (with ``local_hops``)."""
        return self._local_publishers.get(topic, 0)

    def hand_over(self, topic: str, data: bytes) -> None:
        """Queue ``data`` for this process's readers of ``topic`` (any thread)."""
        if topic not in self._local_readers:
            return
        self._handed.append((topic, data))
        self._wake_from_elsewhere()

    def call_soon(
        self, callback: Callable[[], None], *, on_error: Callable[[Exception], None]
    ) -> None:
        """Run ``callback()`` on this thread next, at its scheduling (from any thread).

        For what must go out from the loop thread though another thread decides it: the step
        that starts a run, decided by the substructure's executor, is sent by the real-time
        thread like every other step. ``on_error`` is called with an exception it raised.
        """
        self._calls.append((callback, on_error))
        self._wake_from_elsewhere()

    def _wake_from_elsewhere(self) -> None:
        """Wake this thread's wait for what another thread queued (on it, nothing to do)."""
        if threading.get_ident() != self._thread_id and self._wake is not None:
            with contextlib.suppress(Exception):  # the context may already be shut down
                self._wake.trigger()

    def _run_queued(self) -> None:
        """Run what is queued for this thread, in order, until none is left.

        The calls asked for (:meth:`call_soon`) go first, then each handed-over message to its
        local readers: one pass over both queues per wake-up of the loop.
        """
        while (self._calls or self._handed) and not self._stopping.is_set():
            if self._calls:
                callback, on_error = self._calls.popleft()
                try:
                    callback()
                except Exception as err:  # the node's to handle, as a loop callback's
                    if self._shut_down_under(err):
                        return
                    on_error(err)
                continue
            topic, data = self._handed.popleft()
            for reader in self._local_readers[topic]:
                if reader.failed:
                    continue
                try:
                    reader.callback(data)
                except Exception as err:  # that reader is not fed any more
                    if self._shut_down_under(err):
                        return
                    reader.failed = True
                    reader.on_error(err)

    def _shut_down_under(self, err: Exception) -> bool:
        """Whether a stop signal shut rclpy down under a callback (its publish then fails).

        That is the process stopping, not the node's fault: nothing is reported (a clean stop
        logs no error).
        """
        return bool(self._nodes) and shut_down_under_the_spin(err, self._nodes[0].context)

    def take(self, subscription: Any, *, on_error: Any) -> None:
        """Take ``subscription``'s messages on this thread (before :meth:`start`).

        ``on_error`` is called with an exception its callback raised; the subscription is
        not taken from any more (the node ends or holds its test). A callback of two
        arguments gets the message info as well (``source_timestamp``,
        ``received_timestamp``), as rclpy's executor gives it.
        """
        if self._thread is not None:
            msg = 'subscriptions must be handed over before the loop starts'
            raise RuntimeError(msg)
        # rclpy's own rule for the callback's arity, decided once here, not per message
        with_info = subscription._callback_type is Subscription.CallbackType.WithMessageInfo
        self._with_info[id(subscription)] = with_info
        self._entries.append((subscription, on_error))

    def start(self, settings: RealtimeSettings | None = None) -> None:
        """Start taking messages, the thread scheduled as ``settings`` ask.

        The memory is locked here (it is the process's); the policy, priority and CPUs are
        set by the thread on itself before it takes anything. :attr:`in_force` then says what
        was granted.
        """
        if not self._nodes:
            return
        self._settings = settings or RealtimeSettings()
        self._hold = ProcessHold.take(self._settings)
        self._wake = GuardCondition(None, None, context=self._nodes[0].context)
        self._thread = threading.Thread(target=self._run, name='rths-loop', daemon=True)
        self._thread.start()
        self._scheduled.wait(timeout=2.0)
        if self.in_force is not None:
            self.in_force = replace(
                self.in_force,
                cpu_latency_held_us=self._hold.cpu_latency_held_us,
                refused=(*self._hold.refused, *self.in_force.refused),
            )

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop taking messages, join the thread, let the CPUs idle again (idempotent)."""
        self._stopping.set()
        try:
            if self._wake is not None:
                with contextlib.suppress(Exception):  # the context may already be shut down
                    self._wake.trigger()
            if self._thread is not None:
                self._thread.join(timeout=timeout_s)
        finally:  # once the loop has ended, or given up on
            if self._hold is not None:
                self._hold.release()

    def destroy(self) -> None:
        """Destroy the loop nodes (after :meth:`stop`; not while the thread still runs)."""
        if self._thread is not None and self._thread.is_alive():
            return  # it holds the handles; the process is ending, which frees them
        if self._wake is not None:
            self._wake.destroy()
        for node in self._nodes:
            node.destroy_node()
        self._nodes.clear()

    def _run(self) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        assert self._wake is not None
        self._thread_id = threading.get_ident()
        self.in_force = apply_to_thread(self._settings)
        self._scheduled.set()
        entries = list(self._entries)
        context = self._nodes[0].context
        try:
            while (entries or self._local_readers) and not self._stopping.is_set():
                failed = None
                # Hold every handle while the wait set uses it, as rclpy's executor does: a
                # node destroyed meanwhile is freed only when the handles are let go.
                with contextlib.ExitStack() as held:
                    held.enter_context(context.handle)
                    for subscription, _ in entries:
                        held.enter_context(subscription.handle)
                    held.enter_context(self._wake.handle)
                    wait_set = _rclpy.WaitSet(len(entries), 1, 0, 0, 0, 0, context.handle)
                    while failed is None and not self._stopping.is_set():
                        if self._handed or self._calls:  # asked for from another thread
                            self._run_queued()
                            continue
                        wait_set.clear_entities()
                        for subscription, _ in entries:
                            wait_set.add_subscription(subscription.handle)
                        wait_set.add_guard_condition(self._wake.handle)
                        wait_set.wait(WAKE_NS)  # the guard wakes it at once on stop
                        for index, entry in enumerate(entries):
                            if wait_set.is_ready('subscription', index):
                                error = self._take_all(entry[0])
                                if error is not None:
                                    failed = (entry, error)
                                    break
                        if failed is None:
                            self._run_queued()
                if failed is not None and not context.ok():
                    return  # a signal shut rclpy down under a callback: not the node's fault
                if failed is not None:  # that subscription is not taken from any more
                    (subscription, on_error), error = failed
                    entries = [e for e in entries if e[0] is not subscription]
                    on_error(error)
        except Exception as err:  # the wait set itself failed
            if self._stopping.is_set() or not context.ok():
                return  # shutting down: the wait set's context went away
            for _, on_error in entries:
                on_error(err)

    def _take_all(self, subscription: Any) -> Exception | None:
        """Take and handle every ready message; the exception a callback raised, if one did."""
        with_info = self._with_info[id(subscription)]
        while not self._stopping.is_set():
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                return None
            try:
                if with_info:
                    subscription.callback(*taken)
                else:
                    subscription.callback(taken[0])
            except Exception as err:  # handed to the node's on_error by the loop
                return err
        return None


class LoopPublisher:
    """A loop topic's publisher: to DDS, and to this process's readers of the topic.

    What the nodes call of an rclpy publisher: :meth:`publish` (CDR bytes),
    :meth:`get_subscription_count` (DDS readers and this process's own) and
    :meth:`wait_for_all_acked`.
    """

    def __init__(self, publisher: Any, loop: LoopThread, topic: str) -> None:
        self._publisher = publisher
        self._loop = loop
        self.topic = topic

    def publish(self, data: bytes) -> None:
        """Send one loop message (its CDR bytes)."""
        self._publisher.publish(data)
        self._loop.hand_over(self.topic, data)

    def get_subscription_count(self) -> int:
        """Readers matched over DDS and in this process."""
        return int(self._publisher.get_subscription_count()) + self._loop.local_readers(self.topic)

    def wait_for_all_acked(self, timeout: Any) -> bool:
        """Whether every DDS reader acknowledged what was sent (rclpy's call)."""
        return bool(self._publisher.wait_for_all_acked(timeout))


class LocalSubscription:
    """A loop topic's reader fed by this process's loop publishers (``local_hops``)."""

    def __init__(self, loop: LoopThread, topic: str, callback: Any, on_error: Any) -> None:
        self._loop = loop
        self.topic = topic
        self.callback = callback
        self.on_error = on_error
        self.failed = False

    def get_publisher_count(self) -> int:
        """Loop publishers of the topic in this process."""
        return self._loop.local_publishers(self.topic)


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


class ReadinessAnnouncer:
    """Announces on ``/rths/node_state`` when a node's endpoints have matched their peers.

    Args:
        node: The node.
        publishers: ``(publisher, readers expected)`` pairs.
        subscriptions: ``(subscription, writers expected)`` pairs.
        name: The name announced (default: the node's).
        loop: The process's loop thread: its scheduling is announced with the readiness.
        also: Other conditions of the node's readiness, checked with the endpoints at every
            check until all hold (e.g. the compensator's design worker has started).
        describe: Fields announced with the readiness, for the record (the actuator's plant).

    """

    def __init__(
        self,
        node: Any,
        *,
        publishers: Iterable[tuple[Any, int]] = (),
        subscriptions: Iterable[tuple[Any, int]] = (),
        name: str | None = None,
        loop: LoopThread | None = None,
        also: Iterable[Callable[[], bool]] = (),
        describe: dict[str, Any] | None = None,
    ) -> None:
        self._node = node
        self._describe = dict(describe or {})
        self._loop = loop
        self._name = name or node.get_name()
        self._publishers = list(publishers)
        self._subscriptions = list(subscriptions)
        self._also = list(also)
        self._state = node.create_publisher(String, TOPIC_NODE_STATE, LATCHED_QOS)
        self.ready = False
        self._timer = node.create_timer(0.02, self._check)

    def _check(self) -> None:
        if (
            all(p.get_subscription_count() >= n for p, n in self._publishers)
            and all(s.get_publisher_count() >= n for s, n in self._subscriptions)
            and all(condition() for condition in self._also)
        ):
            self.ready = True
            self._timer.cancel()
            state: dict[str, Any] = {**self._describe, 'node': self._name, 'ready': True}
            if self._loop is not None and self._loop.in_force is not None:
                state['realtime'] = self._loop.in_force.as_json()
            self._state.publish(to_status(state))
