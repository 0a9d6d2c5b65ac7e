"""The ``actuator_sim`` node: receives the command, advances the plant one step, publishes.

Thin over :mod:`rths_actuator_sim.simulator`: it declares the parameters of
:data:`rths_actuator_sim.parameters.PARAMETERS`, converts messages and calls
:meth:`~rths_actuator_sim.simulator.ActuatorSimulator.step`. An interlock trip (stroke, velocity,
force, non-finite) is published on ``/rths/interlock`` at once; from then on the actuator holds
its last safe position and answers no command. A watchdog does the same when commands stop
for ``command_timeout_s`` in the middle of a run (the run has started and not ended).
Commands are taken on the process's :class:`~rths_msgs_py.runtime.ros.LoopThread` (node
``actuator_sim_loop``); the
watchdog runs on the node's executor, so the two share the simulator under a lock.

With ``plant: marths`` the node is the maRTHS benchmark's test bed
(:class:`~rths_actuator_sim.multi_axial.MarthsTestBed`): its loop messages carry a joint per
actuator (:class:`~rths_msgs_py.contract.ChannelSample`); when the run starts it sends the
measurement of step 0, and it answers the commands of step ``k`` with the measurement of step
``k + 1`` (the contract's multi-actuator loop). A command it cannot take (not one per actuator,
not finite, out of order) stops it as a trip does.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from rths_actuator_sim.limits import Trip
from rths_actuator_sim.multi_axial import MarthsTestBed, TestBedError
from rths_actuator_sim.parameters import PARAMETERS, DoubleArraySpec, build_actuator
from rths_msgs_py.contract import (
    MM_PER_M,
    TOPIC_COMMAND,
    TOPIC_INTERLOCK,
    TOPIC_MEASURED,
    TOPIC_RUN_STATE,
    ContractError,
    LoopSample,
    StepSequence,
    actuator_joint_names,
)
from rths_msgs_py.params import ParameterError
from rths_msgs_py.runtime.ros import (
    LATCHED_QOS,
    LoopThread,
    ReadinessAnnouncer,
    declare_parameters,
    descriptor_of,
    from_status,
    run_node,
    should_answer_step,
    to_status,
    wait_until_acked,
    watchdog_period_s,
)
from rths_msgs_py.runtime.ticker import Ticker
from rths_msgs_py.runtime.wire import (
    decode_channel_sample,
    decode_loop_sample,
    encode_channel_sample,
    encode_loop_sample,
)


class ActuatorSimNode(Node):
    """Simulated actuator: ``/rths/command`` in, ``/rths/measured`` out, one step per message."""

    def __init__(self, loop: LoopThread) -> None:
        super().__init__('actuator_sim')
        values = declare_parameters(
            self, [spec for spec in PARAMETERS if not isinstance(spec, DoubleArraySpec)]
        )
        values.update(self._declare_arrays())
        self._rate_hz = float(values['loop_rate_hz'])
        actuator = build_actuator(values)
        self._bed = actuator if isinstance(actuator, MarthsTestBed) else None
        self._simulator = None if isinstance(actuator, MarthsTestBed) else actuator
        self._loop = loop
        self._sequence = StepSequence('command')
        self._lock = threading.Lock()  # the simulator and the trip, loop thread vs watchdog
        self._interlock_publisher = self.create_publisher(String, TOPIC_INTERLOCK, LATCHED_QOS)
        self._trip_announced = False
        loop_node = loop.loop_node('actuator_sim_loop')
        self._publisher = loop.publisher(loop_node, TOPIC_MEASURED)
        self._subscription = loop.subscribe(
            loop_node,
            TOPIC_COMMAND,
            self._on_command if self._bed is None else self._on_channel_command,
            on_error=self._on_loop_error,
        )
        recorders = int(values['expected_recorders'])
        self._readiness = ReadinessAnnouncer(
            self,
            loop=loop,
            publishers=[(self._publisher, 1 + recorders)],
            subscriptions=[(self._subscription, 1)],
            describe={'plant': self._plant_name},  # the analysis compares by it
        )
        self._command_timeout_s = float(values['command_timeout_s'])
        self._last_command_at: float | None = None  # armed by the first command
        self._run_ended = False
        self._run_state_sub = self.create_subscription(
            String, TOPIC_RUN_STATE, self._on_run_state, LATCHED_QOS
        )
        # on a thread of its own: an executor's tick would hold the interpreter's lock from the
        # loop thread (rths_msgs_py.runtime.ticker)
        self._watchdog = Ticker(
            watchdog_period_s(self._command_timeout_s),
            self._check,
            name='actuator-watchdog',
            on_error=self._on_watchdog_error,
        )
        self._run_started = False
        self.get_logger().info(self._description())
        self._watchdog.start()  # last: it must not tick on a node half built

    @property
    def _plant_name(self) -> str:
        if self._bed is not None:
            return f'marths (trial {self._bed.trial})'
        assert self._simulator is not None
        return self._simulator.plant.name

    def _description(self) -> str:
        if self._bed is not None:
            return (
                f'maRTHS test bed: {self._bed.channels} actuators, trial {self._bed.trial}, at '
                f'{self._rate_hz:g} Hz, {self._bed.coupler}'
            )
        assert self._simulator is not None
        plant = self._simulator.plant
        return (
            f'plant {plant.name} ({plant.order} states, delay {plant.delay_steps} steps) at '
            f'{self._rate_hz:g} Hz, specimen {self._simulator.specimen}, '
            f'limits {self._simulator.limits}, noise {self._simulator.noise}'
        )

    def _on_run_state(self, msg: String) -> None:
        try:
            state = from_status(msg).get('state')
        except ContractError:
            return
        if state in ('finished', 'aborted'):
            self._run_ended = True
        elif state == 'running' and self._bed is not None and not self._run_started:
            self._run_started = True  # the test bed's first measurement opens the loop
            self._loop.call_soon(self._send_first_measurement, on_error=self._on_loop_error)

    def close(self) -> None:
        """Before the node goes: stop the watchdog, let the readers acknowledge the last ones."""
        self._watchdog.stop()
        wait_until_acked(self, [self._publisher, self._interlock_publisher])

    def _on_loop_error(self, err: BaseException) -> None:
        """A command broke the loop: hold position, as for a trip."""
        self._hold_after_failure('actuator loop', err)

    def _on_watchdog_error(self, err: Exception) -> None:
        """The watchdog itself failed: it cannot watch any more, so hold position."""
        self._hold_after_failure('actuator watchdog', err)

    def _hold_after_failure(self, what: str, err: BaseException) -> None:
        with self._lock:
            self._announce(self._hold(f'{what} failed: {type(err).__name__}: {err}'))

    def _hold(self, reason: str) -> Trip:
        """Stop the actuator (or the test bed) where it is; its trip (called with the lock)."""
        if self._bed is not None:
            self._bed.hold(reason)
            return Trip(step=self._bed.step_index, reason=self._bed.held)
        assert self._simulator is not None
        return self._simulator.hold(reason)

    def _check(self) -> None:
        """Watchdog: commands stopped mid-run -> hold position and say so."""
        with self._lock:
            if self._last_command_at is None or self._run_ended or self._trip_announced:
                return
            if not self.context.ok():  # shutting down (a signal): nothing to hold any more
                return
            quiet = time.monotonic() - self._last_command_at
            if quiet > self._command_timeout_s:
                held = (
                    'the last commands'
                    if self._simulator is None
                    else f'position {self._simulator.last.displacement:.6g} m'
                )
                self._announce(
                    self._hold(
                        f'no command for {quiet:.2f} s (watchdog {self._command_timeout_s:g} s): '
                        f'holding {held}'
                    )
                )

    def _announce(self, trip: Trip) -> None:
        """Publish a trip once (called with the lock held)."""
        if self._trip_announced:
            return
        self._trip_announced = True
        self.get_logger().error(f'interlock tripped at step {trip.step}: {trip.reason}')
        self._interlock_publisher.publish(
            to_status({'node': self.get_name(), 'step': trip.step, 'reason': trip.reason})
        )

    def _declare_arrays(self) -> dict[str, Any]:
        """Declare the ``double_array`` parameters as such (an empty default has no type).

        Raises:
            ParameterError: A value that is not a list of doubles.

        """
        values: dict[str, Any] = {}
        for spec in PARAMETERS:
            if not isinstance(spec, DoubleArraySpec):
                continue
            try:
                param = self.declare_parameter(
                    spec.name, Parameter.Type.DOUBLE_ARRAY, descriptor_of(spec)
                )
            except InvalidParameterTypeException:
                msg = f'{spec.name}: expected a list of doubles (e.g. [10.0, 20.0])'
                raise ParameterError(msg) from None
            values[spec.name] = spec.check([] if param.value is None else list(param.value))
        return values

    def _on_command(self, data: bytes) -> None:
        try:
            sample = decode_loop_sample(data, self._rate_hz)
        except ContractError as err:
            self.get_logger().error(f'command refused: {err}')
            return
        if not should_answer_step(self._sequence, sample.step, self.get_logger()):
            return
        assert self._simulator is not None
        with self._lock:
            self._last_command_at = time.monotonic()
            m = self._simulator.step(sample.position)
            if isinstance(m, Trip):
                self._announce(m)
                return
        self._publisher.publish(
            encode_loop_sample(
                LoopSample(
                    step=sample.step,
                    position=m.displacement,
                    velocity=m.velocity,
                    effort=m.force,
                ),
                self._rate_hz,
            )
        )

    def _send_first_measurement(self) -> None:
        """The test bed at rest, sampled at the start of step 0 (the loop's first message)."""
        assert self._bed is not None
        with self._lock:
            if self._trip_announced or self._bed.step_index:
                return
            try:
                m = self._bed.measure()
            except TestBedError as err:
                self._announce(self._hold(str(err)))
                return
            self._last_command_at = time.monotonic()  # the watchdog waits for command 0
        self._publisher.publish(encode_channel_sample(m.as_sample(0), self._rate_hz))

    def _on_channel_command(self, data: bytes) -> None:
        """The test bed's step: hold the commands of step k, send the measurement of k + 1."""
        assert self._bed is not None
        try:
            sample = decode_channel_sample(data, self._rate_hz)
            names = actuator_joint_names(self._bed.channels)
            command_m = sample.positions(names)
        except ContractError as err:
            with self._lock:
                self._announce(self._hold(f'command refused: {err}'))
            return
        if not should_answer_step(self._sequence, sample.step, self.get_logger()):
            return
        with self._lock:
            if self._trip_announced:
                return
            self._last_command_at = time.monotonic()
            try:
                if sample.step != self._bed.step_index:
                    msg = f'command of step {sample.step} while step {self._bed.step_index} is due'
                    raise TestBedError(msg)
                self._bed.apply([MM_PER_M * v for v in command_m])
                m = self._bed.measure()
            except TestBedError as err:
                self._announce(self._hold(str(err)))
                return
        self._publisher.publish(encode_channel_sample(m.as_sample(sample.step + 1), self._rate_hz))


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT/SIGTERM."""
    sys.exit(run_node(ActuatorSimNode, args=args))


if __name__ == '__main__':
    main()
