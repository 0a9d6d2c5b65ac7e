"""The ``actuator_sim`` node: receives the command, advances the plant one step, publishes.

Thin over :mod:`rths_actuator_sim.core`: it declares the parameters of
:data:`rths_actuator_sim.config.PARAMETERS`, converts messages and calls
:meth:`~rths_actuator_sim.core.ActuatorSimulator.step`.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rths_actuator_sim.config import PARAMETERS, build_simulator
from rths_actuator_sim.core import Trip
from rths_msgs_py.contract import (
    TOPIC_COMMAND,
    TOPIC_INTERLOCK,
    TOPIC_MEASURED,
    ContractError,
    LoopSample,
)
from rths_msgs_py.ros import (
    LATCHED_QOS,
    LOOP_QOS,
    ReadinessAnnouncer,
    declare_parameters,
    from_joint_state,
    run_node,
    to_joint_state,
    to_status,
)


class ActuatorSimNode(Node):
    """Simulated actuator: ``/rths/command`` in, ``/rths/measured`` out, one step per message."""

    def __init__(self) -> None:
        super().__init__('actuator_sim')
        values = declare_parameters(self, PARAMETERS)
        self._rate_hz = float(values['loop_rate_hz'])
        self._simulator = build_simulator(values)
        self._next_step = 0
        self._publisher = self.create_publisher(JointState, TOPIC_MEASURED, LOOP_QOS)
        self._interlock_publisher = self.create_publisher(String, TOPIC_INTERLOCK, LATCHED_QOS)
        self._trip_announced = False
        self._subscription = self.create_subscription(
            JointState, TOPIC_COMMAND, self._on_command, LOOP_QOS
        )
        recorders = int(values['expected_recorders'])
        self._readiness = ReadinessAnnouncer(
            self,
            publishers=[(self._publisher, 1 + recorders)],
            subscriptions=[(self._subscription, 1)],
        )
        plant = self._simulator.plant
        self.get_logger().info(
            f'plant {plant.name} ({plant.order} states, delay {plant.delay_steps} steps) at '
            f'{self._rate_hz:g} Hz, specimen {self._simulator.specimen}, '
            f'limits {self._simulator.limits}, noise {self._simulator.noise}'
        )

    def _on_command(self, msg: JointState) -> None:
        try:
            sample = from_joint_state(msg, self._rate_hz)
        except ContractError as err:
            self.get_logger().error(f'command refused: {err}')
            return
        if sample.step < self._next_step:
            self.get_logger().warning(f'duplicate or late command for step {sample.step} ignored')
            return
        if sample.step > self._next_step:
            self.get_logger().error(
                f'commands for steps {self._next_step}..{sample.step - 1} were lost'
            )
        self._next_step = sample.step + 1
        m = self._simulator.step(sample.position)
        if isinstance(m, Trip):
            if not self._trip_announced:
                self._trip_announced = True
                self.get_logger().error(f'interlock tripped at step {m.step}: {m.reason}')
                self._interlock_publisher.publish(
                    to_status({'node': self.get_name(), 'step': m.step, 'reason': m.reason})
                )
            return
        self._publisher.publish(
            to_joint_state(
                LoopSample(
                    step=sample.step,
                    position=m.displacement,
                    velocity=m.velocity,
                    effort=m.force,
                ),
                self._rate_hz,
            )
        )


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT/SIGTERM."""
    sys.exit(run_node(ActuatorSimNode, args=args))


if __name__ == '__main__':
    main()
