"""ROS side of the rths contract: what needs ``rclpy`` and the message packages, by concern.

The modules, each on the ones listed before it only:

* :mod:`~rths_msgs_py.runtime.ros.qos`: the QoS profiles of the loop, status and monitoring
  topics (:data:`LOOP_QOS`, :data:`LATCHED_QOS`, :data:`MONITOR_QOS`).
* :mod:`~rths_msgs_py.runtime.ros.messages`: conversions between the core's samples and
  status payloads and their messages (``to_joint_state``/``from_joint_state``, the floors'
  ``JointState``, the JSON status ``String``).
* :mod:`~rths_msgs_py.runtime.ros.parameters`: node parameters declared from their
  :class:`~rths_msgs_py.params.ParameterSpec` (``descriptor_of``, ``declare_parameters``).
* :mod:`~rths_msgs_py.runtime.ros.shutdown`: a stop signal under rclpy, told from a failure
  (``is_stop_signal_shutdown``), and executors it left waiting woken
  (``wake_on_shutdown``).
* :mod:`~rths_msgs_py.runtime.ros.loop`: the loop topics' own wait set and thread
  (``LoopThread``, ``LoopPublisher``, ``LocalSubscription``), what a loop node is
  (``LoopNode``, ``RunMaster``, ``NodeFactory``), ``should_answer_step`` and the watchdogs' period.
* :mod:`~rths_msgs_py.runtime.ros.readiness`: ``ReadinessAnnouncer``, a node's readiness on
  ``/rths/node_state`` once its endpoints have matched.
* :mod:`~rths_msgs_py.runtime.ros.process`: a node process's life: the Fast DDS profile set
  (:mod:`rths_msgs_py.runtime.transports`), ``run_node``/``run_nodes``, the bounded
  close and its stop signals (``CLOSE_LIMIT_S``), the readers' acknowledgements at the close
  (``wait_until_acked``).

The public names of every module are imported here: import them from
``rths_msgs_py.runtime.ros``.
"""

from __future__ import annotations

from rths_msgs_py.runtime.ros.loop import (
    WAKE_NS,
    WATCHDOG_PERIOD_S,
    LocalSubscription,
    LoopNode,
    LoopPublisher,
    LoopThread,
    NodeFactory,
    QueuedCall,
    RunMaster,
    should_answer_step,
    watchdog_period_s,
)
from rths_msgs_py.runtime.ros.messages import (
    from_floors_state,
    from_joint_state,
    from_status,
    to_floors_state,
    to_joint_state,
    to_records_state,
    to_status,
)
from rths_msgs_py.runtime.ros.parameters import declare_parameters, descriptor_of
from rths_msgs_py.runtime.ros.process import (
    ACK_WAIT_S,
    CLOSE_LIMIT_S,
    asked_realtime,
    run_node,
    run_nodes,
    wait_until_acked,
)
from rths_msgs_py.runtime.ros.qos import LATCHED_QOS, LOOP_QOS, MONITOR_QOS
from rths_msgs_py.runtime.ros.readiness import ReadinessAnnouncer
from rths_msgs_py.runtime.ros.shutdown import (
    SHUTDOWN_WATCH_S,
    is_stop_signal_shutdown,
    wake_on_shutdown,
)

__all__ = [
    'ACK_WAIT_S',
    'CLOSE_LIMIT_S',
    'LATCHED_QOS',
    'LOOP_QOS',
    'MONITOR_QOS',
    'SHUTDOWN_WATCH_S',
    'WAKE_NS',
    'WATCHDOG_PERIOD_S',
    'LocalSubscription',
    'LoopNode',
    'LoopPublisher',
    'LoopThread',
    'NodeFactory',
    'QueuedCall',
    'ReadinessAnnouncer',
    'RunMaster',
    'asked_realtime',
    'declare_parameters',
    'descriptor_of',
    'from_floors_state',
    'from_joint_state',
    'from_status',
    'is_stop_signal_shutdown',
    'run_node',
    'run_nodes',
    'should_answer_step',
    'to_floors_state',
    'to_joint_state',
    'to_records_state',
    'to_status',
    'wait_until_acked',
    'wake_on_shutdown',
    'watchdog_period_s',
]
