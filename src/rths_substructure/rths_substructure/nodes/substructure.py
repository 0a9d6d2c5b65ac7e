"""The ``substructure`` node: the loop's master.

In ``signal`` mode it plays a desired displacement (:mod:`rths_substructure.dynamics.signals`). In
``structure`` mode it is the numerical substructure of an RTHS
(:mod:`rths_substructure.dynamics.structure`): each measured force closes a step of the frame's
integration and gives the next desired displacement, and the reference simulation's interface
response goes out on ``/rths/reference`` beside it, for the record. ``partitioned`` mode is the
same for a frame of M, K, C (the vRTHS benchmark, :mod:`rths_substructure.dynamics.partitioned`),
and every floor's displacement, numerical and reference, goes out on ``/rths/floors``. In
``marths`` mode it is the maRTHS benchmark's numerical substructure
(:class:`~rths_substructure.dynamics.marths_frame.MarthsSubstructure`) with two actuators: its
loop messages carry a joint per actuator (:class:`~rths_msgs_py.contract.ChannelSample`), the
measurement of step ``k`` (sampled at its start, the interface forces with it) closes step
``k``'s integration, whose targets go out as step ``k``'s desired displacements; step 0 waits
for the actuator's first measurement and the run ends on the measurement after the last step.
The recorded DOFs, numerical and reference, go out on ``/rths/floors``.

In lock-step it sends step ``k + 1`` only after step ``k``'s measurement arrived, so nothing is
dropped and the run through DDS performs exactly the in-process arithmetic. With
``pacing: realtime`` it also waits for step ``k + 1``'s wall-clock time (``k + 1`` periods
after step 0): every step is timed (latency from sending to its measurement, and whether it
came back before the next step was due; ``realtime.spin_margin_s`` before it is due the loop
thread stops sleeping and spins on the clock), late steps are counted and never dropped, and past
``realtime.max_consecutive_misses`` late steps in a row the test stops. The timing goes to
``/diagnostics`` while running and into the final run state. Before step 0 it
waits until the compensator, the actuator and the expected recorders report ready
(``/rths/node_state``: their endpoints have matched every peer), and it publishes the run's
description on ``/rths/run_info``. The run ends with ``finished`` (every step measured) or
``aborted`` (a measurement timed out, a message broke the contract, the integration became
non-finite) on ``/rths/run_state``; the node's exit code is an
:class:`~rths_msgs_py.errors.ExitCode` (0 finished, 3 aborted, 2 refused, 130 a signal).

The loop topics (``/rths/desired``, ``/rths/reference`` out, ``/rths/measured`` in) are on a
process's :class:`~rths_msgs_py.runtime.ros.LoopThread` (node ``substructure_loop``): a measurement
is taken and the
next step sent on that thread, without the executor, which keeps the timers (start,
measurement timeout, progress, diagnostics) and the status topics.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import String

from rths_msgs_py.contract import (
    MM_PER_M,
    TOPIC_DESIRED,
    TOPIC_DIAGNOSTICS,
    TOPIC_FLOORS,
    TOPIC_INTERLOCK,
    TOPIC_MEASURED,
    TOPIC_NODE_STATE,
    TOPIC_RECORDS,
    TOPIC_REFERENCE,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    ChannelSample,
    ContractError,
    FloorsSample,
    LoopSample,
    RecordsSample,
    actuator_joint_names,
    new_run_id,
    run_state_payload,
)
from rths_msgs_py.errors import ExitCode
from rths_msgs_py.models.marths_specimen import INTERFACE_JOINTS
from rths_msgs_py.runtime.realtime import wait_until
from rths_msgs_py.runtime.ros import (
    LATCHED_QOS,
    LoopThread,
    declare_parameters,
    from_status,
    run_node,
    to_floors_state,
    to_records_state,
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
from rths_msgs_py.status import write_status
from rths_substructure.dynamics.integrators import IntegrationError
from rths_substructure.dynamics.marths_frame import MarthsSubstructure
from rths_substructure.dynamics.signals import SamplePlayer
from rths_substructure.parameters import PARAMETERS
from rths_substructure.plans import (
    MarthsPlan,
    PartitionedPlan,
    SignalPlan,
    StructurePlan,
    plan_test,
)
from rths_substructure.timing import LoopTiming

SETTLE_S = 0.1
"""Pause between every peer reporting ready and step 0."""
PROGRESS_S = 2.0
"""A ``progress: step k of n`` log line this often (``rths run`` shows it as a bar)."""


class SubstructureNode(Node):
    """Publishes ``/rths/desired`` step by step and consumes ``/rths/measured``."""

    def __init__(self, loop: LoopThread) -> None:
        super().__init__('substructure')
        self._values = declare_parameters(self, PARAMETERS)
        self._plan = plan_test(self._values)
        if not isinstance(self._plan, SignalPlan | MarthsPlan):  # its reference now, not at step 0
            _ = self._plan.reference
        self._marths: MarthsSubstructure | None = None
        self._structure = None
        if isinstance(self._plan, MarthsPlan):
            self._marths = self._plan.substructure()
            self._joints = actuator_joint_names(self._plan.coupler.channels)
        elif not isinstance(self._plan, SignalPlan):
            self._structure = self._plan.substructure()
        self._marths_sent = False  # maRTHS: the targets of the step in flight went out
        self._desired = (  # read a block at a time: a long noise is made as it is played
            SamplePlayer(self._plan.source) if isinstance(self._plan, SignalPlan) else None
        )
        self._next_desired = 0.0
        self._realtime = self._values['pacing'] == 'realtime'
        self._timing = LoopTiming(rate_hz=self._plan.rate_hz)
        self._max_misses = int(self._values['realtime.max_consecutive_misses'])
        self._spin_s = float(self._values['realtime.spin_margin_s'])
        self._loop = loop
        self._rate_hz = self._plan.rate_hz
        self._recorders = int(self._values['expected_recorders'])
        self.finished = Future()
        self._step = -1  # step in flight
        self._sent_at = 0.0
        self._ready_since: float | None = None
        self._started_at = time.monotonic()
        self._progress_at = self._started_at
        self._status_file = str(self._values['status_file'])
        self._run_id = new_run_id()
        self._run_info_pub = self.create_publisher(String, TOPIC_RUN_INFO, LATCHED_QOS)
        self._run_state_pub = self.create_publisher(String, TOPIC_RUN_STATE, LATCHED_QOS)
        # The loop thread (measurements) and the executor (start, timeouts, interlock) both
        # move the run on: one re-entrant lock keeps a step and the run's end apart.
        self._lock = threading.RLock()
        loop_node = loop.loop_node('substructure_loop')
        self._desired_pub = loop.publisher(loop_node, TOPIC_DESIRED)
        self._reference_pub = (
            loop.publisher(loop_node, TOPIC_REFERENCE) if self._structure is not None else None
        )
        self._floors_pub = (
            loop.publisher(loop_node, TOPIC_FLOORS)
            if isinstance(self._plan, PartitionedPlan | MarthsPlan)
            else None
        )
        responses = getattr(self._structure, 'responses', None)
        self._responses = responses if responses is not None and responses() else None
        self._records_pub = (
            loop.publisher(loop_node, TOPIC_RECORDS) if self._responses is not None else None
        )
        self._measured_sub = loop.subscribe(
            loop_node, TOPIC_MEASURED, self._on_measured, on_error=self._on_loop_error
        )
        self._ready_nodes: set[str] = set()
        self._node_state_sub = self.create_subscription(
            String, TOPIC_NODE_STATE, self._on_node_state, LATCHED_QOS
        )
        self._interlock_sub = self.create_subscription(
            String, TOPIC_INTERLOCK, self._on_interlock, LATCHED_QOS
        )
        self._timer_at = time.monotonic()
        self._stall: tuple[float, float] | None = None  # the last stall: seconds, resumed at
        # Until the run starts, a timer of the executor connects and starts it. From the start,
        # the watchdog and the timing on /diagnostics tick on threads of their own: an
        # executor's tick would hold the interpreter's lock from the loop thread (ticker.py).
        self._timer = self.create_timer(0.02, self._on_timer)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, 10)
        self._watchdog = Ticker(
            watchdog_period_s(float(self._values['measurement_timeout_s'])),
            self._on_watchdog,
            name='substructure-watchdog',
            on_error=self._on_watchdog_error,
        )
        self._diagnostics_ticker = Ticker(
            float(self._values['realtime.diagnostics_period_s']),
            self._publish_diagnostics,
            name='substructure-diagnostics',
            on_error=self._on_diagnostics_error,
        )
        self.get_logger().info(
            f'{self._plan.steps} steps at {self._rate_hz:g} Hz '
            f'({self._plan.steps / self._rate_hz:g} s), signal {self._plan.description}'
        )
        if isinstance(self._plan, StructurePlan):
            self.get_logger().info(f'reference simulated {self._plan.reference.simulation}')

    def run_info(self) -> dict[str, object]:
        """The run's description published before step 0."""
        return {
            'run_id': self._run_id,
            'mode': self._values['mode'],
            'rate_hz': self._rate_hz,
            'sampling': self._values['sampling'],
            'steps': self._plan.steps,
            'band_hz': list(self._plan.band_hz),
            'pacing': self._values['pacing'],
            'signal': self._plan.description,
            'realtime': None if self._loop.in_force is None else self._loop.in_force.as_json(),
            **({} if self._marths is None else {'channels': len(self._joints)}),
        }

    def _on_node_state(self, msg: String) -> None:
        try:
            state = from_status(msg)
        except ContractError as err:
            self.get_logger().error(f'node state refused: {err}')
            return
        if state.get('ready'):
            self._ready_nodes.add(str(state.get('node')))

    def _on_loop_error(self, err: BaseException) -> None:
        self._abort(f'the loop failed at step {self._step}: {type(err).__name__}: {err}')

    def _on_interlock(self, msg: String) -> None:
        try:
            trip = from_status(msg)
        except ContractError as err:
            trip = {'reason': f'unreadable interlock message ({err})'}
        self._abort(
            f'interlock of {trip.get("node", "?")} at step {trip.get("step", "?")}: '
            f'{trip.get("reason", "")}{self._unscheduled_note(time.monotonic())}'
        )

    def _unscheduled_note(self, now: float) -> str:
        """Why a watchdog fired if this process itself was not running (its ticks late).

        The stall is remembered for ``measurement_timeout_s`` after the process runs again: a
        peer's trip that it caused may be read after the watchdog has already ticked once more
        (the loop thread took a pending measurement first, so that tick saw no late step).
        """
        window_s = float(self._values['measurement_timeout_s'])
        gap_s = now - self._timer_at
        if gap_s <= window_s / 4:
            if self._stall is None or now - self._stall[1] > window_s:
                return ''
            gap_s = self._stall[0]
        return (
            f' (the substructure itself did not run for {gap_s:.1f} s before it: it was '
            'stopped or starved)'
        )

    def _peers_ready(self) -> bool:
        recorders_ready = sum(1 for n in self._ready_nodes if n.startswith('recorder'))
        return (
            {'compensator', 'actuator_sim'} <= self._ready_nodes
            and recorders_ready >= self._recorders
            and self._desired_pub.get_subscription_count() >= 1 + self._recorders
            and all(
                pub.get_subscription_count() >= self._recorders
                for pub in (self._reference_pub, self._floors_pub)
                if pub is not None
            )
            and self._measured_sub.get_publisher_count() >= 1
        )

    def _tick(self) -> tuple[float, str]:
        """The time of a timer's or watchdog's tick, and why it is late if it is.

        A tick that did not come for long: this process was stopped (SIGSTOP, a debugger) or
        starved, and a watchdog that fires now says so.
        """
        now = time.monotonic()
        unscheduled = self._unscheduled_note(now)
        if now - self._timer_at > float(self._values['measurement_timeout_s']) / 4:
            self._stall = (now - self._timer_at, now)  # how long, and when it ran again
        self._timer_at = now
        return now, unscheduled

    def _on_timer(self) -> None:
        """Before the run: wait for every peer, let them settle, start."""
        now, _ = self._tick()
        if self._step >= 0:
            return
        if not self._peers_ready():
            self._ready_since = None
            if now - self._started_at > float(self._values['start_timeout_s']):
                self._abort(
                    'the compensator (or its design worker), actuator or recorder did not connect'
                )
            return
        if self._ready_since is None:
            self._ready_since = now
        if now - self._ready_since >= SETTLE_S:
            self._start()

    def _report(self, fields: dict[str, int | str]) -> None:
        """The status for the launcher (``status_file``); a failure to write it is said once."""
        if not self._status_file:
            return
        try:
            write_status(Path(self._status_file), fields)
        except OSError as err:
            self.get_logger().warning(f'status_file: {err}; no more status written')
            self._status_file = ''

    def _on_watchdog(self) -> None:
        """During the run (on its own thread): the progress, and no measurement for too long."""
        now, unscheduled = self._tick()
        if self.finished.done() or not self.context.ok():  # ended, or shutting down
            return
        if now - self._progress_at >= PROGRESS_S:
            self._progress_at = now
            self.get_logger().info(f'progress: step {self._step} of {self._plan.steps}')
            self._report({'step': max(self._step, 0), 'steps': self._plan.steps})
        timeout_s = float(self._values['measurement_timeout_s'])
        with self._lock:  # not while the loop thread takes a measurement or ends the run
            if time.monotonic() - self._sent_at > timeout_s:  # (_abort: not once it has ended)
                self._abort(
                    f'no measurement for step {self._step} within {timeout_s:g} s{unscheduled}'
                )

    def _on_watchdog_error(self, err: Exception) -> None:
        if not self.context.ok():  # a stop signal shut rclpy down under the tick: a stop
            self._watchdog.stop(timeout_s=0.0)
            return
        self._abort(f'the watchdog failed: {type(err).__name__}: {err}')

    def _on_diagnostics_error(self, err: Exception) -> None:
        """The timing on /diagnostics failed: said once, the run goes on without it.

        A publish that fails because a stop signal shut rclpy down meanwhile is the stop, not
        a failure: the ticker ends without a word.
        """
        self._diagnostics_ticker.stop(timeout_s=0.0)
        if not self.context.ok():
            return
        self.get_logger().error(
            f'/diagnostics stopped: {type(err).__name__}: {err} (the run goes on)'
        )

    def _start(self) -> None:
        with self._lock:
            if self.finished.done():  # ended meanwhile (the loop failed, an interlock)
                return
            self._run_info_pub.publish(to_status(self.run_info()))
            self._run_state_pub.publish(to_status(run_state_payload('running', step=0)))
            self.get_logger().info('all peers connected: starting')
            # Step 0 goes out from the loop thread, at its scheduling, as every other step
            # (maRTHS: once the actuator's first measurement, which the running state asks
            # for, has come)
            self._step = 0
            self._sent_at = time.monotonic()  # the measurement watchdog counts from here
            if self._marths is None:
                self._loop.call_soon(self._send_first, on_error=self._on_loop_error)
            # From here no timer of the executor ticks: the watchdogs have threads of their own
            self._timer.cancel()
            self._watchdog.start()
            self._diagnostics_ticker.start()

    def _send_first(self) -> None:
        with self._lock:
            if not self.finished.done():  # not ended meanwhile (an interlock, a signal)
                self._send(0)

    def _publish_diagnostics(self) -> None:
        if self._timing.start is None or self.finished.done() or not self.context.ok():
            return
        summary = self._timing.summary()
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK if summary['deadline_misses'] == 0 else DiagnosticStatus.WARN,
            name='rths: loop timing',
            message=f'{summary["deadline_misses"]} deadline misses in {self._step + 1} steps',
            hardware_id='substructure',
            values=[
                KeyValue(key=k, value='' if v is None else f'{v:.6g}')
                for k, v in {'pacing_realtime': float(self._realtime), **summary}.items()
            ],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics_pub.publish(msg)

    def _send(self, step: int) -> None:
        self._step = step
        # read before the wait: the read can make the next segment of a long noise
        planned = None if self._desired is None else self._desired(step)
        if self._realtime and self._timing.start is not None:
            wait_until(self._timing.due(step), spin_s=self._spin_s)
        self._sent_at = time.monotonic()
        position = planned if planned is not None else self._next_desired
        sample = LoopSample(step=step, position=position)
        self._desired_pub.publish(encode_loop_sample(sample, self._rate_hz))
        self._timing.sent_at(step, self._sent_at)
        if planned is None:  # for the record, after the loop's message
            reference = self._plan.reference  # type: ignore[union-attr]
            self._reference_pub.publish(  # type: ignore[union-attr]
                encode_loop_sample(
                    LoopSample(
                        step=step,
                        position=float(reference.displacement[step]),
                        effort=float(reference.force[step]),
                    ),
                    self._rate_hz,
                )
            )
        if self._records_pub is not None and self._responses is not None:  # for the record
            self._records_pub.publish(
                to_records_state(RecordsSample(step=step, values=self._responses()), self._rate_hz)
            )
        if self._floors_pub is not None:  # for the record, after the loop's message
            self._floors_pub.publish(
                to_floors_state(
                    FloorsSample(
                        step=step,
                        numerical=tuple(self._structure.floors),  # type: ignore[union-attr]
                        reference=tuple(self._plan.reference_floors[step]),  # type: ignore[union-attr]
                    ),
                    self._rate_hz,
                )
            )

    def _on_measured(self, data: bytes) -> None:
        now = time.monotonic()
        with self._lock:
            if not self.finished.done():
                self._take_measurement(data, now)

    def _take_measurement(self, data: bytes, now: float) -> None:
        if self._marths is not None:
            self._take_channel_measurement(data, now)
            return
        try:
            sample = decode_loop_sample(data, self._rate_hz)
        except ContractError as err:
            self._abort(f'measurement refused: {err}')
            return
        if sample.step != self._step:
            self.get_logger().warning(
                f'measurement for step {sample.step} while step {self._step} is in flight: ignored'
            )
            return
        late = self._timing.received_at(sample.step, now)
        if self._realtime and late and self._timing.consecutive_misses > self._max_misses:
            self._step += 1  # step k was measured
            self._abort(
                f'{self._timing.consecutive_misses} steps in a row missed their deadline '
                f'(real-time pacing at {self._rate_hz:g} Hz)'
            )
            return
        if self._structure is not None:
            try:
                self._next_desired = self._structure.advance(sample.effort)
            except IntegrationError as err:
                self._step += 1  # step k was measured; its integration failed
                self._abort(str(err))
                return
        if sample.step + 1 < self._plan.steps:
            self._send(sample.step + 1)
        else:
            self._finish('finished', ExitCode.OK, '')

    def _take_channel_measurement(self, data: bytes, now: float) -> None:
        """maRTHS: the measurement at the start of a step closes it and sends its targets."""
        try:
            sample = decode_channel_sample(data, self._rate_hz)
            forces = sample.efforts(INTERFACE_JOINTS)
        except ContractError as err:
            self._abort(f'measurement refused: {err}')
            return
        if self._marths_sent and sample.step == self._step + 1:
            # step k's answer came: step k is done
            late = self._timing.received_at(self._step, now)
            if self._realtime and late and self._timing.consecutive_misses > self._max_misses:
                self._step += 1
                self._abort(
                    f'{self._timing.consecutive_misses} steps in a row missed their deadline '
                    f'(real-time pacing at {self._rate_hz:g} Hz)'
                )
                return
            if sample.step == self._plan.steps:
                self._finish('finished', ExitCode.OK, '')
                return
            self._step = sample.step
            self._marths_sent = False
        elif self._marths_sent or sample.step != self._step:
            self.get_logger().warning(
                f'measurement for step {sample.step} while step {self._step} is in flight: ignored'
            )
            return
        self._send_targets(self._step, forces)

    def _send_targets(self, step: int, forces: tuple[float, ...]) -> None:
        """maRTHS: close step ``step`` with the measured forces and send its targets."""
        assert self._marths is not None
        assert self._floors_pub is not None
        if not all(math.isfinite(f) for f in forces):
            self._abort(f'measured forces of step {step} are not finite: {forces}')
            return
        result = self._marths.step((forces[0], forces[1], forces[2]))
        if not all(math.isfinite(t) for t in result.target_mm):
            self._abort(f'the integration of step {step} became non-finite')
            return
        if self._realtime and self._timing.start is not None:
            wait_until(self._timing.due(step), spin_s=self._spin_s)
        self._sent_at = time.monotonic()
        targets = tuple(float(t) / MM_PER_M for t in result.target_mm)
        self._desired_pub.publish(
            encode_channel_sample(
                ChannelSample(step=step, names=self._joints, position=targets), self._rate_hz
            )
        )
        self._timing.sent_at(step, self._sent_at)
        self._marths_sent = True
        self._floors_pub.publish(encode_channel_sample(result.record(step), self._rate_hz))

    def _abort(self, reason: str) -> None:
        with self._lock:
            if self.finished.done():  # ended meanwhile: nothing to abort
                return
            self.get_logger().error(f'test aborted: {reason}')
            self._finish('aborted', ExitCode.ABORTED, reason)

    def _finish(self, state: str, code: int, reason: str) -> None:
        with self._lock:
            if not self.finished.done():
                self._end_run(state, code, reason)

    def _end_run(self, state: str, code: int, reason: str) -> None:
        self._timer.cancel()
        # not joined: a tick may be waiting for the lock held here (or be this very call)
        self._watchdog.stop(timeout_s=0.0)
        self._diagnostics_ticker.stop(timeout_s=0.0)
        steps = max(self._step + 1, 0) if state == 'finished' else max(self._step, 0)
        payload = run_state_payload(state, step=steps, reason=reason)
        payload['timing'] = {'pacing': self._values['pacing'], **self._timing.summary()}
        if not self._realtime:  # not paced by the clock: deadlines do not apply
            payload['timing']['deadline_misses'] = None
        self._run_state_pub.publish(to_status(payload))
        self._publish_diagnostics()
        self._report({'step': steps, 'steps': self._plan.steps, 'state': state})
        if state == 'finished':
            t = payload['timing']
            self.get_logger().info(
                f'finished: {steps} steps measured; latency p50 {t["latency_p50_ms"]:.3f} ms, '
                f'p99.9 {t["latency_p999_ms"]:.3f} ms, max {t["latency_max_ms"]:.3f} ms, '
                f'deadline misses: {t["deadline_misses"]} ({t["pacing"]})'
            )
        self.finished.set_result(code)

    def close(self) -> None:
        """Before the node goes: stop the watchdogs, let the readers acknowledge the last sample."""
        self._watchdog.stop()
        self._diagnostics_ticker.stop()
        publishers = [self._desired_pub, self._run_state_pub, self._run_info_pub]
        publishers += [p for p in (self._reference_pub, self._floors_pub) if p is not None]
        wait_until_acked(self, publishers)


def main(args: list[str] | None = None) -> None:
    """Run one test; exit 0 when finished, 3 when aborted, 2 on a refused configuration."""
    sys.exit(run_node(SubstructureNode, args=args))


if __name__ == '__main__':
    main()
