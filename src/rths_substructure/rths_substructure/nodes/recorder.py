"""The ``recorder`` node: every rths topic into a rosbag2 folder (MCAP by default).

The loop topics come in the loop processes' record batches (:data:`TOPIC_RECORD`, every
:data:`~rths_msgs_py.contract.RECORD_PERIOD_S`; :class:`rths_msgs_py.runtime.ros.RecordBatcher`)
with the loop's QoS (reliable, keep-all), so a step is never lost between a node and the bag,
and the recorder is not a reader on the loop's path. Each record goes into the bag under its
own topic, at the time its node sent it. A loop topic named in ``direct_topics`` (that of a
node of the lab's own, which sends no batches) is read from its own messages instead. With
``stop_on_finish`` the recorder closes the bag and exits once the run state says ``finished``
or ``aborted`` and every loop topic has the run's steps; on SIGINT or SIGTERM it closes the
bag too, so the bag stays readable up to that point.

With ``live`` the recorder also serves every topic it records over the Foxglove WebSocket
protocol (:mod:`rths_substructure.recording.live`): the callbacks hand each message to a
bounded queue after queueing it for the bag, and a thread of its own serves it, so a slow or
disconnected viewer never costs the bag a step.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8MultiArray

from rths_msgs_py.contract import (
    LOOP_TOPICS,
    RECORDED_LOOP_TOPICS,
    TOPIC_DIAGNOSTICS,
    TOPIC_RECORD,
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
from rths_msgs_py.runtime.wire import decode_record_batch
from rths_substructure.recording.bag import (
    RECORDER_PARAMETERS,
    TYPESTORE,
    BagWriterThread,
    direct_topics_of,
)
from rths_substructure.recording.live import LiveConfig, LiveError, LiveView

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
        # The record batches on the LoopThread (node recorder_loop): no executor work per
        # batch. The bag is written on a thread of its own (BagWriterThread): callbacks only
        # queue. The status topics are read as they are sent.
        loop_node = loop.loop_node('recorder_loop')
        self._batches = loop_node.create_subscription(
            UInt8MultiArray, TOPIC_RECORD, self._on_batch, LOOP_QOS, raw=True
        )
        loop.take(self._batches, on_error=self._on_loop_error)
        self._direct = direct_topics_of(str(values['direct_topics']))
        direct = {
            topic: loop_node.create_subscription(
                JointState, topic, self._writer_for(topic), LOOP_QOS, raw=True
            )
            for topic in self._direct
        }
        for subscription in direct.values():
            loop.take(subscription, on_error=self._on_loop_error)
        self._subscriptions_by_topic = {
            topic: self.create_subscription(
                MSG_CLASSES[msgtype],
                topic,
                self._writer_for(topic),
                MONITOR_QOS if topic == TOPIC_DIAGNOSTICS else LATCHED_QOS,
                raw=True,
            )
            for topic, msgtype in TOPIC_TYPES.items()
            if topic not in RECORDED_LOOP_TOPICS
        }
        self._readiness = ReadinessAnnouncer(
            self, subscriptions=[(self._batches, 1), *((sub, 1) for sub in direct.values())]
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
            return None
        self.get_logger().info(
            f'live view: {view.url} (Foxglove: Open connection, Foxglove WebSocket)'
        )
        return view

    def _writer_for(self, topic: str):  # noqa: ANN202 - rclpy callback
        def write(data: bytes, info: dict) -> None:
            # The bag's time is when the publisher sent the message (the middleware's source
            # timestamp), not when it arrived or this callback ran, as for the loop's records.
            stamp = info.get('source_timestamp') or time.time_ns()
            if not self._record(topic, stamp, data):
                return
            if topic == TOPIC_RUN_INFO:
                self._bag.set_custom_data('rths.run_info', self._decode(data))
            elif topic == TOPIC_RUN_STATE:
                self._on_run_state(self._decode(data))

        return write

    def _on_batch(self, data: bytes) -> None:
        """A loop process's record batch: each record into the bag at the time it was sent.

        The time is the sending node's, so on one machine the bag keeps the loop's causal
        order (desired k, command k, measured k) however late the batches come, and the
        loop's latency is in the bag. A batch that is not the loop's stops the recording.
        """
        topic, records = decode_record_batch(data)
        if topic not in RECORDED_LOOP_TOPICS:
            msg = f'{TOPIC_RECORD}: a batch of {topic!r}, not a loop topic'
            raise ContractError(msg)
        if topic in self._direct:  # read from its own messages (direct_topics)
            return
        for stamp, record in records:
            if not self._record(topic, stamp, record):
                return

    def _record(self, topic: str, stamp: int, data: bytes) -> bool:
        """Into the bag and the live view; ``False`` once the storage has failed."""
        try:
            self._bag.write(topic, stamp, data)  # after close(): not written
        except Exception as err:  # the storage failed earlier: stop recording
            self._on_loop_error(err)
            return False
        live = self._live  # close() may clear it meanwhile
        if live is not None:  # a bounded queue: never blocks, never raises
            live.offer(topic, stamp, data)
        return True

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
        return str(TYPESTORE.deserialize_cdr(data, 'std_msgs/msg/String').data)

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
            self.close()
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
        if not self._bag.is_open:
            return
        try:
            self._bag.close()
        except Exception as err:  # the failure was reported; the bag holds what came before it
            self.get_logger().error(f'bag closed after a failure: {type(err).__name__}: {err}')
            return
        self.get_logger().info(f'bag closed: {self._bag.counts}')


def main(args: list[str] | None = None) -> None:
    """Record until the run ends or SIGINT/SIGTERM."""
    sys.exit(run_node(RecorderNode, args=args))


if __name__ == '__main__':
    main()
