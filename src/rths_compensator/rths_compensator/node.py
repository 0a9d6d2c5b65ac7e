"""The ``compensator`` node: receives the desired displacement, publishes the command.

Thin over :mod:`rths_compensator.registry`: it declares the parameters of
:func:`rths_compensator.parameters.node_parameters`, builds the design they describe, and
applies it one step per message. The active compensator is announced on ``/rths/compensator/state``.

The design parameters can be changed while a test runs (standard parameter services, so
``ros2 param set`` or ``rths param set``): the on-set callback designs with the proposed values
in a worker process (:class:`DesignProcess`) while the loop runs on its own thread
(``compensator_loop``, a :class:`~rths_msgs_py.runtime.ros.LoopThread`), refuses with the
reason if it cannot, and the accepted design takes effect at the next step boundary without a
bump (:mod:`rths_compensator.runtime.switching`). Each switch is announced (step, previous, new
design) on the latched state topic.

A feedback compensator (the vRTHS sample controller) uses the last measured displacement, and
an adaptive one (``ats``, ``amb``, the adaptive FIR) adapts from it: a node started with either
takes ``/rths/measured`` on its loop thread, and the command of step k waits for the
measurement of step k - 1 (so that an adaptive one adapts from the same measurements as in
process). The adaptive FIR's redesigns (:mod:`rths_compensator.runtime.retuning`) run in the
design worker too; each outcome is announced on ``/rths/compensator/adaptation``, and
``adaptive.freeze`` and ``adaptive.min_gap_s`` steer them while the test runs.

A multi-axial test (``channels`` above 1) sends a joint per actuator
(:class:`~rths_msgs_py.contract.ChannelSample`): the node applies the MIMO FIR of
``mimo.design_file`` (:class:`~rths_compensator.design.mimo_fir.MimoFirFilter`), or passes the
targets on (an empty file name: no compensation). A new ``mimo.design_file`` while the test runs
is read, checked against ``gain_limit`` and switched to at the next step without a bump
(:mod:`rths_compensator.runtime.channel_switching`); any other change is refused with the
reason.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import signal
import sys
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, ClassVar

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from rths_compensator.design.compensator_design import CompensatorDesign
from rths_compensator.parameters import (
    CHANNEL_RUN_TIME_PARAMETERS,
    RETUNING_CONTROLS,
    channel_compensator,
    channel_design_from_parameters,
    design_from_parameters,
    node_parameters,
    running_compensator,
)
from rths_compensator.runtime.channel_switching import ChannelDesign
from rths_compensator.runtime.retuning import (
    RedesignOutcome,
    RedesignRequest,
    redesign,
)
from rths_compensator.runtime.switching import SwitchEvent
from rths_msgs_py.contract import (
    TOPIC_ADAPTATION,
    TOPIC_COMMAND,
    TOPIC_COMPENSATOR_STATE,
    TOPIC_DESIRED,
    TOPIC_MEASURED,
    ChannelSample,
    ContractError,
    LoopSample,
    StepSequence,
    actuator_joint_names,
)
from rths_msgs_py.runtime.process_settings import die_with_parent
from rths_msgs_py.runtime.ros import (
    LATCHED_QOS,
    LoopThread,
    ReadinessAnnouncer,
    declare_parameters,
    run_node,
    should_answer_step,
    to_status,
    wait_until_acked,
)
from rths_msgs_py.runtime.wire import (
    decode_channel_sample,
    decode_loop_sample,
    encode_channel_sample,
    encode_loop_sample,
)


class DesignProcess:
    """Designs made in a worker process of their own, so that they never stall the loop.

    A design on a thread of the node's process would share the interpreter lock with the
    loop thread, and a MiniMax design of seconds would hold steps up (measured figures in
    docs/performance.md); in a process of its own it shares only the CPU with the loop. The
    worker is started (and its imports made) when the node starts; a worker that dies is
    replaced at the next design.
    """

    _forked: ClassVar[tuple[ProcessPoolExecutor, Future[Any]] | None] = None
    """The worker :meth:`fork_before_rclpy` started, until a node takes it."""

    def __init__(self) -> None:
        self._pool: ProcessPoolExecutor | None = None
        self._warming: Future[Any] | None = None
        self._lock = threading.Lock()  # a parameter callback's design and a redesign's submit
        self._closed = False
        forked, DesignProcess._forked = DesignProcess._forked, None
        if forked is not None:
            self._pool, self._warming = forked
        else:
            self._start('spawn')

    @classmethod
    def fork_before_rclpy(cls) -> None:
        """Start the worker now by ``fork``, before rclpy (and its threads) start.

        The worker inherits the imports this process has made, so it is ready at once instead
        of after seconds of its own imports; forking later, with DDS threads running, would
        not be safe, so a worker started after this (a restart) is spawned.
        """
        if cls._forked is None:
            cls._forked = cls._new_pool('fork')

    @staticmethod
    def _new_pool(method: str) -> tuple[ProcessPoolExecutor, Future[Any]]:
        pool = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context(method),
            initializer=die_with_parent,  # the worker never outlives the node,
            initargs=(signal.SIGTERM, os.getpid()),  # even one killed while the worker started
        )
        # start it and make its imports now (seconds of a CPU: the node is ready once done)
        return pool, pool.submit(design_from_parameters, {})

    def _start(self, method: str) -> None:
        self._pool, self._warming = self._new_pool(method)

    def started(self) -> bool:
        """Whether the worker has made its imports (or failed to: the next design restarts it).

        A run must not begin before: the worker's start-up takes most of a CPU for seconds,
        which on a small machine the loop would share.
        """
        return self._warming is None or self._warming.done()

    def design(self, values: dict[str, Any]) -> CompensatorDesign:
        """The design ``values`` describe (as :func:`design_from_parameters`, same errors)."""
        try:
            return self._submit(design_from_parameters, dict(values)).result()
        except BrokenProcessPool:
            with self._lock:
                self._restart()
            msg = 'the design worker died; it was restarted (try again)'
            raise ValueError(msg) from None
        except RuntimeError as err:  # closed: the node is going
            raise ValueError(str(err)) from None

    def _submit(self, fn: Any, arg: Any) -> Future[Any]:
        """``fn(arg)`` in the worker (one restart if it had died).

        Raises:
            RuntimeError: The worker was closed (the node is going).

        """
        with self._lock:
            if self._pool is None or self._closed:
                msg = 'the design worker is closed'
                raise RuntimeError(msg)
            try:
                return self._pool.submit(fn, arg)
            except BrokenProcessPool:
                self._restart()
                assert self._pool is not None
                return self._pool.submit(fn, arg)

    def _restart(self) -> None:
        """A new worker for one that died (under the lock; never after :meth:`close`)."""
        if self._closed:
            return
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        self._start('spawn')

    def redesign(self, request: RedesignRequest) -> Future[RedesignOutcome]:
        """An adaptive FIR's redesign (:func:`redesign`) started in the worker.

        A worker that died fails the future; the retuning refuses that redesign with the reason.
        """
        return self._submit(redesign, request)

    def close(self) -> None:
        """Stop the worker at once, abandoning a design still running there.

        The node's exit never waits for the worker's design or start-up imports: a compensator
        that took seconds to exit let the actuator's command watchdog trip first, which hid
        the real cause of the stop.
        """
        with self._lock:
            pool, self._pool, self._closed = self._pool, None, True
        if pool is not None:
            workers = list((pool._processes or {}).values())  # no public API in 3.11
            for worker in workers:
                worker.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            for worker in workers:
                worker.join(timeout=1.0)


class CompensatorNode(Node):
    """Applies the active compensator to ``/rths/desired`` and publishes ``/rths/command``."""

    @staticmethod
    def prepare_process() -> None:
        """Before rclpy starts in the node's process: fork the design worker."""
        DesignProcess.fork_before_rclpy()

    def __init__(self, loop: LoopThread) -> None:
        super().__init__('compensator')
        self._values = declare_parameters(self, node_parameters())
        self._rate_hz = float(self._values['loop_rate_hz'])
        self._designer = DesignProcess()
        self._step_now = 0  # the step being answered (switches are announced with it)
        # Switches and redesign outcomes of a step, announced once its command is out.
        self._news: list[tuple[SwitchEvent | RedesignOutcome, int]] = []
        self._compensator = running_compensator(
            self._values,
            design_from_parameters(self._values),
            designer=self._designer.redesign,
            on_switch=lambda event: self._news.append((event, self._step_now)),
            # announced in the loop's step numbers (the compensator counts the steps it answered)
            on_outcome=lambda outcome, step: self._news.append(
                (
                    dataclasses.replace(outcome, step=outcome.step + self._step_now - step),
                    self._step_now,
                )
            ),
        )
        self._sequence = StepSequence('desired displacement')
        self._channels = int(self._values['channels'])
        self._joints = actuator_joint_names(self._channels)
        self._channel_compensator = (
            None
            if self._channels == 1
            else channel_compensator(self._values, channel_design_from_parameters(self._values))
        )
        self._pending_channels: ChannelDesign | None = None
        self._state_publisher = self.create_publisher(String, TOPIC_COMPENSATOR_STATE, LATCHED_QOS)
        self._adaptation_publisher = self.create_publisher(String, TOPIC_ADAPTATION, LATCHED_QOS)
        # The loop topics: taken by the process's LoopThread, so that a design made in a
        # parameter callback here never holds a step up, and no executor sits on their path.
        loop_node = loop.loop_node('compensator_loop')
        self._publisher = loop.publisher(loop_node, TOPIC_COMMAND)
        self._subscription = loop.subscribe(
            loop_node,
            TOPIC_DESIRED,
            self._on_desired if self._channels == 1 else self._on_channel_desired,
            on_error=self._on_loop_error,
        )
        # The last measured displacement, for a feedback compensator (the vRTHS sample
        # controller): taken on the same loop thread, so the command of step k uses the
        # measurement of step k - 1 (the command of step k is not sent before it is made).
        # Only a node started with a feedback design reads it: the others keep the graph's
        # links as they were (one reader fewer on every measurement).
        self._measured = 0.0
        self._measured_step = -1
        self._measured_raw: bytes | None = None  # decoded only when a feedback design needs it
        self._held: LoopSample | None = None  # a desired step waiting for its measurement
        # A multi-axial test's adaptive design (RoDeAC) adapts on the strokes measured at the
        # start of step k, which the test bed sends before the targets of step k are made.
        self._strokes: tuple[float, ...] | None = None
        self._strokes_step = -1
        self._held_targets: tuple[int, tuple[float, ...]] | None = None  # a step and targets
        subscriptions = [(self._subscription, 1)]
        self._measured_subscription = None
        if self._channel_compensator is not None:
            if self._channel_compensator.uses_measurement:
                self._measured_subscription = loop.subscribe(
                    loop_node,
                    TOPIC_MEASURED,
                    self._on_channel_measured,
                    on_error=self._on_loop_error,
                )
        elif self._compensator.uses_measurement:
            self._measured_subscription = loop.subscribe(
                loop_node, TOPIC_MEASURED, self._on_measured, on_error=self._on_loop_error
            )
        if self._measured_subscription is not None:
            subscriptions.append((self._measured_subscription, 1))
        recorders = int(self._values['expected_recorders'])
        self._readiness = ReadinessAnnouncer(
            self,
            loop=loop,
            publishers=[(self._publisher, 1 + recorders)],
            subscriptions=subscriptions,
            also=[self._designer.started],
        )
        self._pending: CompensatorDesign | None = None
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        summary = self._compensator.design.summary()
        if self._channel_compensator is not None:
            summary = self._channel_compensator.design.summary
        self._state_publisher.publish(to_status({'step': 0, **summary}))
        self.get_logger().info(f'compensator {summary["type"]} active from step 0')

    def close(self) -> None:
        """Before the node goes: stop the design worker, let the readers acknowledge."""
        self._compensator.close()
        self._designer.close()
        wait_until_acked(self, [self._publisher, self._state_publisher, self._adaptation_publisher])

    def _on_loop_error(self, err: BaseException) -> None:
        self.get_logger().error(f'compensator loop stopped: {type(err).__name__}: {err}')

    def _announce(self, event: SwitchEvent, step: int) -> None:
        event = dataclasses.replace(event, step=step)
        self._state_publisher.publish(to_status(event.as_status()))
        what = 'redesign' if 'retune_update' in event.new else 'switched'
        self.get_logger().info(
            f'{what}: from {event.old.get("type")} to {event.new.get("type")} at step '
            f'{event.step} (bump {event.offset:.3g} m faded out)'
        )

    def _announce_outcome(self, outcome: RedesignOutcome, step: int) -> None:
        """An adaptive FIR's redesign came back: announced (and recorded), logged."""
        self._adaptation_publisher.publish(to_status(outcome.as_status(taken_up_at=step)))
        if outcome.accepted:
            self.get_logger().info(
                f'adaptive FIR: the model of the window before step {outcome.step} explains '
                f'the held-out data better ({outcome.new_error:.4g} against '
                f'{outcome.running_error:.4g}); its design takes over now'
            )
        else:
            self.get_logger().info(
                f'adaptive FIR: window before step {outcome.step} not used: {outcome.reason}'
            )

    def _check_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Design with the proposed values; refuse (and keep running as before) if it fails."""
        proposed = dict(self._values) | {p.name: p.value for p in params}
        if all(p.name in RETUNING_CONTROLS for p in params):
            return SetParametersResult(successful=True)  # no design: they steer the retuning
        if self._channels > 1:
            return self._check_channel_parameters(params, proposed)
        try:
            self._pending = self._designer.design(proposed)
            if self._pending.needs_measurement and self._measured_subscription is None:
                msg = (
                    f'type: {self._pending.type} uses the measured displacement; this node was '
                    'started with a feedforward compensator and does not read /rths/measured '
                    '(start it with a feedback or adaptive type)'
                )
                raise ValueError(msg)
        except ValueError as err:
            self._pending = None
            self.get_logger().warning(f'parameter change refused: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _check_channel_parameters(
        self, params: list[Parameter], proposed: dict[str, Any]
    ) -> SetParametersResult:
        """A multi-axial test's change: a new ``mimo.design_file`` (``''``: none), read here."""
        others = sorted(p.name for p in params if p.name not in CHANNEL_RUN_TIME_PARAMETERS)
        try:
            if others:
                msg = (
                    f'a multi-axial test ({self._channels} channels) changes its compensator '
                    f'through mimo.design_file alone (a MIMO FIR design file, or empty for '
                    f'none); {", ".join(others)} cannot change while it runs'
                )
                raise ValueError(msg)
            pending = channel_design_from_parameters(proposed)
            if pending.needs_measurement and self._measured_subscription is None:
                msg = (
                    f'{pending.summary["type"]} uses the measured strokes; this node was '
                    'started with a feedforward compensator and does not read /rths/measured '
                    '(start it with a design that uses them: RoDeAC, or a decentralised one '
                    'with a feedback or adaptive type)'
                )
                raise ValueError(msg)
            self._pending_channels = pending
        except ValueError as err:
            self._pending_channels = None
            self.get_logger().warning(f'parameter change refused: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        """The change was accepted: switch to the design made in the check at the next step."""
        self._values |= {p.name: p.value for p in params}
        if self._channel_compensator is not None:
            pending, self._pending_channels = self._pending_channels, None
            if pending is not None:
                kind = pending.summary['type']
                self.get_logger().info(f'design accepted: {kind}, active from the next step')
                if not self._channel_compensator.request(pending):
                    self.get_logger().info(f'design unchanged: {kind} runs on as it was')
            return
        self._compensator.frozen = bool(self._values['adaptive.freeze'])
        self._compensator.min_gap_s = float(self._values['adaptive.min_gap_s'])
        self._compensator.wait_for_design = bool(self._values['adaptive.wait_for_design'])
        self._compensator.gain_limit = float(self._values['gain_limit'])
        if self._pending is not None:
            if self._compensator.request(self._pending):
                self.get_logger().info(
                    f'design accepted: {self._pending.type}, active from the next step'
                )
            else:
                self.get_logger().info(
                    f'design unchanged: {self._pending.type} runs on as it was (no switch)'
                )
            self._pending = None

    def _on_measured(self, data: bytes) -> None:
        self._measured_raw = data
        if self._held is None and not self._compensator.uses_measurement:
            return  # a feedforward compensator: nothing to decode on the loop's path
        self._take_measurement()
        held = self._held
        if held is not None and self._measured_step >= held.step - 1:
            self._held = None
            self._answer(held)

    def _take_measurement(self) -> None:
        """Decode the last measurement received, if it is newer than the one held."""
        raw, self._measured_raw = self._measured_raw, None
        if raw is None:
            return
        try:
            sample = decode_loop_sample(raw, self._rate_hz)
        except ContractError as err:
            self.get_logger().error(f'measurement refused: {err}')
            return
        if sample.step > self._measured_step:  # the latest only; a late duplicate is dropped
            self._measured, self._measured_step = sample.position, sample.step

    def _on_desired(self, data: bytes) -> None:
        try:
            sample = decode_loop_sample(data, self._rate_hz)
        except ContractError as err:
            self.get_logger().error(f'desired displacement refused: {err}')
            return
        if not should_answer_step(self._sequence, sample.step, self.get_logger()):
            return
        if self._compensator.uses_measurement:
            self._take_measurement()
            if self._measured_step < sample.step - 1:
                # The desired displacement can overtake the measurement it follows (two
                # readers of one message): a feedback command waits for that of step k - 1.
                self._held = sample
                return
        self._answer(sample)

    def _answer(self, sample: LoopSample) -> None:
        """Publish the command of ``sample``'s step (with the last measurement)."""
        self._step_now = sample.step
        command = self._compensator.step(sample.position, self._measured)
        self._publisher.publish(
            encode_loop_sample(LoopSample(step=sample.step, position=command), self._rate_hz)
        )
        while self._news:
            news, step = self._news.pop(0)
            if isinstance(news, SwitchEvent):
                self._announce(news, step)
            else:
                self._announce_outcome(news, step)

    def _on_channel_desired(self, data: bytes) -> None:
        """A multi-axial step: the targets of every actuator in, their commands out."""
        try:
            sample = decode_channel_sample(data, self._rate_hz)
            targets = sample.positions(self._joints)
        except ContractError as err:
            self.get_logger().error(f'desired displacements refused: {err}')
            return
        if not should_answer_step(self._sequence, sample.step, self.get_logger()):
            return
        assert self._channel_compensator is not None  # subscribed so only with channels
        if self._channel_compensator.uses_measurement and self._strokes_step < sample.step:
            self._held_targets = (sample.step, targets)  # its start's strokes have not come yet
            return
        self._answer_channels(sample.step, targets)

    def _on_channel_measured(self, data: bytes) -> None:
        """The strokes at the start of a step, for an adaptive design; a held step answered."""
        try:
            sample = decode_channel_sample(data, self._rate_hz)
            strokes = sample.positions(self._joints)
        except ContractError as err:
            self.get_logger().error(f'measured strokes refused: {err}')
            return
        if sample.step > self._strokes_step:  # the latest only; a late duplicate is dropped
            self._strokes, self._strokes_step = strokes, sample.step
        held = self._held_targets
        if held is not None and self._strokes_step >= held[0]:
            self._held_targets = None
            self._answer_channels(*held)

    def _answer_channels(self, step: int, targets: tuple[float, ...]) -> None:
        """Publish the commands of step ``step``'s targets (with the strokes at its start)."""
        assert self._channel_compensator is not None
        commands, event = self._channel_compensator.step(targets, self._strokes)
        self._publisher.publish(
            encode_channel_sample(
                ChannelSample(step=step, names=self._joints, position=tuple(commands.tolist())),
                self._rate_hz,
            )
        )
        if event is not None:
            self._announce(event, step)


def main(args: list[str] | None = None) -> None:
    """Run the node until SIGINT/SIGTERM."""
    sys.exit(run_node(CompensatorNode, args=args))


if __name__ == '__main__':
    main()
