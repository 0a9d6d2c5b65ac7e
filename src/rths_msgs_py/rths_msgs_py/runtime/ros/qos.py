"""The QoS profiles of the rths topics.

* :data:`LOOP_QOS` (loop topics): reliable, keep-all, volatile. A loop sample is never
  overwritten in a history queue: a slow reader (the recorder) applies back-pressure instead
  of losing steps. In lock-step runs only one step is in flight at a time anyway.
* :data:`LATCHED_QOS` (status topics): reliable, transient-local, last 100, so that a
  late-joining recorder or tool still receives the run's description and state.
* :data:`MONITOR_QOS` (plots, diagnostics): best effort, last 10; monitoring never slows the
  loop.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
