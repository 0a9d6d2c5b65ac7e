"""The ``recorder`` node: every rths topic into a rosbag2 folder (MCAP by default).

Loop topics are received with the loop's QoS (reliable, keep-all), so a step is never lost
between a node and the bag. With ``stop_on_finish`` the recorder closes the bag and exits once
the run state says ``finished`` or ``aborted`` and every loop topic has the run's steps; on SIGINT
or SIGTERM it closes the bag too, so the bag stays readable up to that point.

With ``live`` the recorder also serves every topic it records over the Foxglove WebSocket
protocol (:mod:`rths_substructure.live`): the callbacks hand each message to a
bounded queue after queueing it for the bag, and a thread of its own serves it, so a slow or
disconnected viewer never costs the bag a step.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import cast

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rths_msgs_py.contract import (
    LOOP_TOPICS,
    RECORDED_LOOP_TOPICS,
    TOPIC_DIAGNOSTICS,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    TOPIC_TYPES,
    ContractError,
    decode_status,
)
from rths_msgs_py.errors import ExitCode
from rths_msgs_py.runtime.ros import (
    LATCHED_QOS,
    LOOP_QOS,
    MONITOR_QOS,
    LoopThread,
    ReadinessAnnouncer,
    declare_parameters,
    run_node,
)
from rths_msgs_py.status import write_status
from rths_substructure.live.config import LiveConfig, LiveError
from rths_substructure.live.view import LiveView
from rths_substructure.recording.bag import TYPESTORE, BagWriterThread, StringMessage
from rths_substructure.recording.parameters import RECORDER_PARAMETERS

MSG_CLASSES = {
    'sensor_msgs/msg/JointState': JointState,
    'std_msgs/msg/String': String,
    'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray,
}


class RecorderNode(Node):
    """Subscribes to every rths topic (serialized) and writes a rosbag2."""

    close_limit_s = None
    """Its close writes the backlog and the metadata: not cut short by the close's watchdog
    (:data:`rths_msgs_py.runtime.ros.CLOSE_LIMIT_S`); the launcher's SIGKILL still bounds it."""

    def __init__(self, loop: LoopThread) -> None:
        super().__init__('recorder')
        values = declare_parameters(self, RECORDER_PARAMETERS)
        if not values['output']:
            msg = 'output: the bag folder is required (-p output:=DIR)'
            raise ValueError(msg)
        self._values = values
        self._bag = BagWriterThread(Path(str(values['output'])), storage=str(values['storage']))
        self._live = self._start_live(values) if values['live'] else None
        self.finished = Future()
        self._end_lock = threading.Lock()
        self._end: tuple[float, int] | None = None  # (time the run ended, steps measured)
        # Per-step topics on the LoopThread (node recorder_loop): no executor work per
        # message, so the recorder takes little of the CPU the loop's nodes share with it.
        # The bag is written on a thread of its own (BagWriterThread): callbacks only queue.
        loop_node = loop.loop_node('recorder_loop')
        self._subscriptions_by_topic = {
            topic: (loop_node if topic in RECORDED_LOOP_TOPICS else self).create_subscription(
                MSG_CLASSES[msgtype],
                topic,
                self._writer_for(topic),
                LOOP_QOS
                if topic in RECORDED_LOOP_TOPICS
                else MONITOR_QOS
                if topic == TOPIC_DIAGNOSTICS
                else LATCHED_QOS,
                raw=True,
            )
            for topic, msgtype in TOPIC_TYPES.items()
        }
        for topic in RECORDED_LOOP_TOPICS:
            loop.take(self._subscriptions_by_topic[topic], on_error=self._on_loop_error)
        self._readiness = ReadinessAnnouncer(
            self,
            subscriptions=[(self._subscriptions_by_topic[t], 1) for t in LOOP_TOPICS],
        )
        self._timer = self.create_timer(0.05, self._check_drained)
        self.get_logger().info(f'recording to {self._bag.path} ({values["storage"]})')

    def _start_live(self, values: dict) -> LiveView | None:
        """The live view, or ``None`` (said once) when it cannot serve: the bag goes on."""
        try:
            config = LiveConfig(host=str(values['live_host']), port=int(values['live_port']))
            view = LiveView.start(config=config, warn=self.get_logger().warning)
        except LiveError as err:
            self.get_logger().warning(f'{err}; recording without the live view')
            self._report(values, {'live_off': str(err)})
            return None
        self.get_logger().info(
            f'live view: {view.url} (Foxglove: Open connection, Foxglove WebSocket)'
        )
        self._report(values, {'live_url': view.url})
        return view

    def _report(self, values: dict, fields: dict[str, str]) -> None:
        """The status for the launcher (``status_file``); a failure to write it is said."""
        if values['status_file']:
            try:
                write_status(Path(str(values['status_file'])), fields)
            except OSError as err:
                self.get_logger().warning(f'status_file: {err}')

    def _writer_for(self, topic: str):  # noqa: ANN202 - rclpy callback
        def write(data: bytes, info: dict) -> None:
            # The bag's time is when the publisher sent the message (the middleware's source
            # timestamp), not when it arrived or this callback ran: on one machine it keeps
            # the loop's causal order (desired k, command k, measured k) however late the
            # recorder takes them, and the loop's latency is in the bag.
            stamp = info.get('source_timestamp') or time.time_ns()
            try:
                self._bag.write(topic, stamp, data)  # after close(): not written
            except Exception as err:  # the storage failed earlier: stop recording
                self._on_loop_error(err)
                return
            live = self._live  # close() may clear it meanwhile
            if live is not None:  # a bounded queue: never blocks, never raises
                live.offer(topic, stamp, data)
            if topic == TOPIC_RUN_INFO:
                self._bag.set_custom_data('rths.run_info', self._decode(data))
            elif topic == TOPIC_RUN_STATE:
                self._on_run_state(self._decode(data))

        return write

    def _on_loop_error(self, err: BaseException) -> None:
        """The bag could not be written: stop, so that the test stops (a fault)."""
        if self._end_with(ExitCode.FAILED):
            self.get_logger().error(f'recording failed: {type(err).__name__}: {err}')

    def _end_with(self, code: int) -> bool:
        """Set the exit code once (the loop thread and the executor may both end it)."""
        with self._end_lock:
            if self.finished.done():
                return False
            self.finished.set_result(code)
            return True

    @staticmethod
    def _decode(data: bytes) -> str:
        message = cast(StringMessage, TYPESTORE.deserialize_cdr(data, 'std_msgs/msg/String'))
        return str(message.data)

    def _on_run_state(self, text: str) -> None:
        try:
            state = decode_status(text)
        except ContractError as err:
            self.get_logger().error(f'run state refused: {err}')
            return
        if state.get('state') in ('finished', 'aborted') and self._values['stop_on_finish']:
            self._end = (time.monotonic(), int(state.get('step', 0)))

    def _check_drained(self) -> None:
        if self._bag.error is not None and not self.finished.done():
            self._on_loop_error(self._bag.error)
        if self._end is None or self.finished.done():
            return
        ended_at, steps = self._end
        # Every loop topic must be in: the measurements can be complete while commands sent
        # earlier are still being repaired (reliable delivery under load).
        topics = [t for t in RECORDED_LOOP_TOPICS if t in LOOP_TOPICS or self._bag.counts[t]]
        missing = {t: steps - self._bag.counts[t] for t in topics if self._bag.counts[t] < steps}
        if not missing or time.monotonic() - ended_at > float(self._values['drain_timeout_s']):
            for topic, count in missing.items():
                self.get_logger().error(f'{count} steps of {topic} never arrived')
            # The bag is closed by close(), in the process's close phase, where a stop signal
            # (the launcher's, once a peer died) cannot cut the writer short.
            self._end_with(ExitCode.OK)

    def close(self) -> None:
        """Close the bag (idempotent); a storage failure is logged (what was written stays).

        The live view (``live``) stops with it.
        """
        if self._live is not None:
            live, self._live = self._live, None
            live.close()
            self.get_logger().info(
                f'live view closed: {live.forwarded} messages served, '
                f'{live.dropped} dropped for the viewer'
            )
        if self._bag.is_written:
            return
        try:
            self._bag.close()  # takes up a close a stop signal cut short
        except Exception as err:  # the failure was reported; the bag holds what came before it
            self.get_logger().error(f'bag closed after a failure: {type(err).__name__}: {err}')
            return
        self.get_logger().info(f'bag closed: {self._bag.counts}')


def main(args: list[str] | None = None) -> None:
    """Record until the run ends or SIGINT/SIGTERM."""
    sys.exit(run_node(RecorderNode, args=args))


if __name__ == '__main__':
    main()
