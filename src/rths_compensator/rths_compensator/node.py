"""The ``compensator`` node: receives the desired displacement, publishes the command.

Thin over :mod:`rths_compensator.compensators`: it declares the parameters of
:data:`rths_compensator.config.PARAMETERS`, builds the design they describe, and applies it
one step per message. The active compensator is announced on ``/rths/compensator/state``.
"""

from __future__ import annotations

import sys

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rths_compensator.compensators import Compensator, CompensatorDesign
from rths_compensator.config import PARAMETERS, design_from_parameters
from rths_msgs_py.contract import (
    TOPIC_COMMAND,
    TOPIC_COMPENSATOR_STATE,
    TOPIC_DESIRED,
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


class CompensatorNode(Node):
    """Applies the active compensator to ``/rths/desired`` and publishes ``/rths/command``."""

    def __init__(self) -> None:
        super().__init__('compensator')
        self._values = declare_parameters(self, PARAMETERS)
        self._rate_hz = float(self._values['loop_rate_hz'])
        self._compensator = Compensator(design_from_parameters(self._values))
        self._next_step = 0
        self._state_publisher = self.create_publisher(String, TOPIC_COMPENSATOR_STATE, LATCHED_QOS)
        self._publisher = self.create_publisher(JointState, TOPIC_COMMAND, LOOP_QOS)
        self._subscription = self.create_subscription(
            JointState, TOPIC_DESIRED, self._on_desired, LOOP_QOS
        )
        recorders = int(self._values['expected_recorders'])
        self._readiness = ReadinessAnnouncer(
            self,
            publishers=[(self._publisher, 1 + recorders)],
            subscriptions=[(self._subscription, 1)],
        )
        self._pending: CompensatorDesign | None = None
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._announce()

    def _announce(self) -> None:
        summary = self._compensator.design.summary()
        self._state_publisher.publish(to_status({'step': self._next_step, **summary}))
        self.get_logger().info(f'compensator {summary["type"]} active from step {self._next_step}')

    def _check_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Design with the proposed values; refuse (and keep running as before) if it fails."""
        proposed = dict(self._values) | {p.name: p.value for p in params}
        try:
            self._pending = design_from_parameters(proposed)
        except ValueError as err:
            self._pending = None
            self.get_logger().warning(f'parameter change refused: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """The change was accepted: switch to the design made in the check, at this step."""
        self._values |= {p.name: p.value for p in params}
        if self._pending is not None:
            self._compensator = Compensator(self._pending)
            self._pending = None
            self._announce()

    def _on_desired(self, msg: JointState) -> None:
        try:
            sample = from_joint_state(msg, self._rate_hz)
        except ContractError as err:
            self.get_logger().error(f'desired displacement refused: {err}')
            return
        if sample.step < self._next_step:
            self.get_logger().warning(f'duplicate or late step {sample.step} ignored')
            return
        if sample.step > self._next_step:
            self.get_logger().error(f'steps {self._next_step}..{sample.step - 1} were lost')
        self._next_step = sample.step + 1
        command = self._compensator.step(sample.position)
        self._publisher.publish(
            to_joint_state(LoopSample(step=sample.step, position=command), self._rate_hz)
        )


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT/SIGTERM."""
    sys.exit(run_node(CompensatorNode, args=args))


if __name__ == '__main__':
    main()
