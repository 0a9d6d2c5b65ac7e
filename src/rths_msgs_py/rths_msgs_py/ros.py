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

import contextlib
import sys
import threading
from collections.abc import Iterable
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rths_msgs_py.contract import (
    INTERFACE_JOINT,
    TOPIC_NODE_STATE,
    ContractError,
    LoopSample,
    decode_status,
    encode_status,
    split_stamp,
    stamp_ns_to_step,
    step_to_stamp_ns,
)
from rths_msgs_py.params import ParameterError, ParameterSpec, ParameterValue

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
    if len(msg.position) != 1 or list(msg.name) not in ([INTERFACE_JOINT], []):
        msg_text = (
            f'loop message must carry one joint {INTERFACE_JOINT!r} with one position, '
            f'got names {list(msg.name)} and {len(msg.position)} positions'
        )
        raise ContractError(msg_text)
    stamp = msg.header.stamp
    step = stamp_ns_to_step(stamp.sec * 1_000_000_000 + stamp.nanosec, rate_hz)
    return LoopSample(
        step=step,
        position=float(msg.position[0]),
        velocity=float(msg.velocity[0]) if len(msg.velocity) else float('nan'),
        effort=float(msg.effort[0]) if len(msg.effort) else float('nan'),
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
        additional_constraints=f'one of: {", ".join(spec.choices)}' if spec.choices else '',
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


def run_node(node_factory: Any, *, args: list[str] | None = None) -> int:
    """Init rclpy, build the node, spin it until it finishes or a signal arrives, shut down.

    ``node_factory`` returns a node; if the node has a ``finished`` future its result is the
    exit code and spinning stops when it completes. A node's ``side_nodes`` (e.g. a loop that
    must not wait for the node's slow callbacks) spin in executors of their own, each on a
    thread of its own, and are destroyed with the node. A refused
    configuration (``ValueError`` raised while building the node) prints one line naming the
    field and returns 2. SIGINT and SIGTERM end the spin and shut down cleanly.
    """
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.ALL)
    node = None
    code = 0
    sides: list[tuple[Any, threading.Thread]] = []
    try:
        try:
            node = node_factory()
        except (ValueError, InvalidParameterValueException) as err:
            print(f'error: {err}', file=sys.stderr)
            return 2
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        for side in getattr(node, 'side_nodes', ()):
            side_executor = SingleThreadedExecutor()
            side_executor.add_node(side)
            thread = threading.Thread(target=_spin_quietly, args=(side_executor,), daemon=True)
            thread.start()
            sides.append((side_executor, thread))
        finished = getattr(node, 'finished', None)
        if finished is None:
            executor.spin()
        else:
            executor.spin_until_future_complete(finished)
            if finished.done():
                code = int(finished.result())
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130 if code == 0 else code
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            for side_executor, thread in sides:  # stop the side loops before their nodes go
                side_executor.shutdown(timeout_sec=2.0)
                thread.join(timeout=2.0)
            for side in getattr(node, 'side_nodes', ()):
                side.destroy_node()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _spin_quietly(executor: Any) -> None:
    """Spin a side executor until rclpy shuts down."""
    from rclpy.executors import ExternalShutdownException

    with contextlib.suppress(ExternalShutdownException, KeyboardInterrupt):
        executor.spin()


class ReadinessAnnouncer:
    """Announces on ``/rths/node_state`` when a node's endpoints have matched their peers.

    Args:
        node: The node.
        publishers: ``(publisher, readers expected)`` pairs.
        subscriptions: ``(subscription, writers expected)`` pairs.
        name: The name announced (default: the node's).

    """

    def __init__(
        self,
        node: Any,
        *,
        publishers: Iterable[tuple[Any, int]] = (),
        subscriptions: Iterable[tuple[Any, int]] = (),
        name: str | None = None,
    ) -> None:
        self._node = node
        self._name = name or node.get_name()
        self._publishers = list(publishers)
        self._subscriptions = list(subscriptions)
        self._state = node.create_publisher(String, TOPIC_NODE_STATE, LATCHED_QOS)
        self.ready = False
        self._timer = node.create_timer(0.02, self._check)

    def _check(self) -> None:
        if all(p.get_subscription_count() >= n for p, n in self._publishers) and all(
            s.get_publisher_count() >= n for s, n in self._subscriptions
        ):
            self.ready = True
            self._timer.cancel()
            self._state.publish(to_status({'node': self._name, 'ready': True}))
