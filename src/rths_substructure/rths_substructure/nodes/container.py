"""The ``loop_container`` process: the three loop nodes composed in one process.

The ROS 2 way of cutting latency between nodes is composition: nodes that exchange a message
every step run in one process (a component container) instead of three. Here the
``actuator_sim``, ``compensator`` and ``substructure`` nodes are built in one process, each
with an executor of its own on a thread of its own (their parameters, timers and status
topics, as separate nodes: ``rths param`` and ``ros2 param`` see each of them; a design in the
compensator's parameter callback holds up no other node's timers), and one
:class:`~rths_msgs_py.runtime.ros.LoopThread` that runs the three nodes' loop callbacks. A loop
message is handed straight to the process's own readers, in order, on that thread (the same
CDR bytes), and published over DDS for the recorder's process and any other reader, so a bag,
the analysis and every tool see the same topics as with separate processes; what goes away is
the wake-up of another process at every hop.

It runs one test like the ``substructure`` node and exits with its code (0 finished,
3 aborted, 2 a refused configuration). ``rths run --compose`` starts it in place of the three
processes.
"""

from __future__ import annotations

import sys

from rths_actuator_sim.node import ActuatorSimNode
from rths_compensator.node import CompensatorNode
from rths_msgs_py.runtime.ros import run_nodes
from rths_substructure.nodes.substructure import SubstructureNode

COMPOSED_NODES = ('actuator_sim', 'compensator', 'substructure')
"""The nodes the container holds, in the order they are built (the loop's master last)."""


def main(args: list[str] | None = None) -> None:
    """Run one test with the three loop nodes in this process."""
    sys.exit(
        run_nodes([ActuatorSimNode, CompensatorNode, SubstructureNode], args=args, local_hops=True)
    )


if __name__ == '__main__':
    main()
