"""The loop topics' own wait set and thread (:class:`LoopThread`), and what a loop node is.

:class:`LoopNode` and :class:`RunMaster` are what
:func:`~rths_msgs_py.runtime.ros.process.run_nodes` needs of a node; :class:`LoopThread`
takes the loop topics of a process's nodes off rclpy's executors; :class:`LoopPublisher` and
:class:`LocalSubscription` are its loop topics' ends. :func:`should_answer_step` and
:func:`watchdog_period_s` are for the nodes' loop callbacks and watchdogs.
"""

from __future__ import annotations

import collections
import contextlib
import threading
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Protocol, runtime_checkable

from rclpy.guard_condition import GuardCondition
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState

from rths_msgs_py.contract import StepSequence
from rths_msgs_py.runtime.realtime import (
    ProcessHold,
    RealtimeInForce,
    RealtimeSettings,
    apply_to_thread,
)
from rths_msgs_py.runtime.ros.qos import LOOP_QOS
from rths_msgs_py.runtime.ros.shutdown import is_stop_signal_shutdown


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


def should_answer_step(sequence: StepSequence, step: int, logger: Any) -> bool:
    """Admit ``step`` through ``sequence``, logging what it says; whether to answer the step."""
    accepted, note = sequence.admit(step)
    # One call site per severity: rclpy refuses a call site whose severity changes
    # ("Logger severity cannot be changed between calls").
    if note and accepted:
        logger.error(note)
    elif note:
        logger.warning(note)
    return accepted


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
        return bool(self._nodes) and is_stop_signal_shutdown(err, self._nodes[0].context)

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
