"""The live view's server: the recorder's topics over the Foxglove WebSocket protocol."""

from __future__ import annotations

import contextlib
import os
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from rths_msgs_py.contract import (
    STATUS_TOPICS,
    TOPIC_DESIRED,
    TOPIC_INTERLOCK,
    TOPIC_MEASURED,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    TOPIC_TYPES,
    ContractError,
    decode_status,
)
from rths_msgs_py.runtime.wire import decode_loop_sample, decode_string
from rths_substructure.live.config import (
    DELAY_SCHEMA,
    STATUS_SCHEMA,
    TOPIC_LIVE_DELAY,
    TOPIC_LIVE_STATUS,
    LiveConfig,
    LiveError,
)
from rths_substructure.live.delay import DelayEstimator, metrics_module
from rths_substructure.live.queue import DropQueue


class LiveView:
    """A Foxglove WebSocket server fed from a bounded queue by a thread of its own.

    Start one with :meth:`start`; hand it each recorded message with :meth:`offer` (never
    blocks, never raises); :meth:`close` stops the thread and the server. Every topic of
    ``topics`` becomes a channel of the same name carrying the message's CDR bytes with its
    ``ros2msg`` schema (as in the bag), plus the derived channels :data:`LIVE_TOPICS`.

    Args:
        config: The server's address and the view's queue and window.
        topics: Topic name to ROS message type (default: every rths topic).
        warn: Called with a message when something goes wrong on the viewer's thread (once
            per kind of failure); default: nothing.

    """

    def __init__(
        self,
        *,
        config: LiveConfig,
        topics: Mapping[str, str] = TOPIC_TYPES,
        warn: Callable[[str], None] | None = None,
    ) -> None:
        self.config = config
        self.queue: DropQueue[tuple[str, int, bytes]] = DropQueue(capacity=config.queue_capacity)
        self.forwarded = 0
        self._topics = dict(topics)
        self._warn = warn or (lambda _message: None)
        self._warned: set[str] = set()
        self._stop = threading.Event()
        self._server: Any = None
        self._context: Any = None
        self._latched: dict[str, deque[tuple[int, bytes]]] = {}  # status topics, last few
        self._resend: deque[str] = deque(maxlen=256)  # topics a client subscribed to
        self._channels: dict[str, Any] = {}
        self._status: dict[str, Any] = {
            'state': 'waiting',
            'step': -1,
            'interlock': 'clear',
            'interlock_node': '',
            'interlock_reason': '',
            'viewer_dropped': 0,
            'forwarded': 0,
        }
        self._status_sent = 0.0
        self._rate_hz: float | None = None
        self._estimator: DelayEstimator | None = None
        self._thread = threading.Thread(target=self._run, name='live-view', daemon=True)
        self.state = _ViewState()

    @classmethod
    def start(
        cls,
        *,
        config: LiveConfig,
        topics: Mapping[str, str] = TOPIC_TYPES,
        warn: Callable[[str], None] | None = None,
    ) -> LiveView:
        """Start the server and the viewer's thread.

        Raises:
            LiveError: ``foxglove-sdk`` is not installed, or the server cannot listen on the
                address (the port is taken, the host is not this computer's).

        """
        view = cls(config=config, topics=topics, warn=warn)
        view._open()
        # The estimate's imports (scipy.signal's Welch) now, before the run starts, not on
        # the viewer's thread at its first estimate: it runs niced, and under load a short
        # run would end before they are done.
        metrics_module().warm_up()
        view._thread.start()
        return view

    @property
    def port(self) -> int:
        """The port the server listens on (the one chosen when ``port`` was 0)."""
        return int(self._server.port) if self._server is not None else self.config.port

    @property
    def url(self) -> str:
        """The address to open in Foxglove (``ws://host:port``)."""
        host = self.config.host
        shown = 'localhost' if host in ('127.0.0.1', '::1', 'localhost') else host
        return f'ws://{shown}:{self.port}'

    @property
    def dropped(self) -> int:
        """Messages dropped for the viewer because its queue was full."""
        return self.queue.dropped

    def offer(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Hand the view one message received at ``stamp_ns``; never blocks, never raises."""
        self.queue.offer((topic, stamp_ns, data))

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and the server (idempotent); what is still queued is not sent."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        server, self._server = self._server, None
        if server is not None:
            try:
                server.stop()
            except Exception as err:  # the run is over; say it, nothing else to do
                self._say_once('stop', f'live view: stopping the server failed: {err}')

    def _open(self) -> None:
        try:
            import foxglove
        except ImportError as err:
            msg = f'live: the foxglove-sdk package is not installed ({err})'
            raise LiveError(msg) from None
        from rths_substructure.recording.bag import TYPESTORE

        metrics_module()  # now, before the run: an import on the viewer's thread holds the GIL
        context = self._context = foxglove.Context()  # kept: its channels close with it
        try:
            for topic, msgtype in self._topics.items():
                text, _ = TYPESTORE.generate_msgdef(msgtype, ros_version=2)
                schema = foxglove.Schema(name=msgtype, encoding='ros2msg', data=text.encode())
                self._channels[topic] = foxglove.Channel(
                    topic, schema=schema, message_encoding='cdr', context=context
                )
            self._channels[TOPIC_LIVE_DELAY] = foxglove.Channel(
                TOPIC_LIVE_DELAY, schema=DELAY_SCHEMA, context=context
            )
            self._channels[TOPIC_LIVE_STATUS] = foxglove.Channel(
                TOPIC_LIVE_STATUS, schema=STATUS_SCHEMA, context=context
            )
            self._server = foxglove.start_server(
                name=self.config.name,
                host=self.config.host,
                port=self.config.port,
                context=context,
                server_listener=_listener(self._resend),
                message_backlog_size=self.config.backlog,
            )
        except Exception as err:  # the SDK raises RuntimeError('... Address already in use')
            msg = f'live: cannot serve on {self.config.host}:{self.config.port}: {err}'
            raise LiveError(msg) from None

    def _say_once(self, kind: str, message: str) -> None:
        if kind not in self._warned:
            self._warned.add(kind)
            with contextlib.suppress(Exception):  # a logger that fails must not end the view
                self._warn(message)

    def _run(self) -> None:
        if self.config.nice:  # Linux: a thread's own nice value; under contention the loop first
            with contextlib.suppress(OSError, AttributeError):
                tid = threading.get_native_id()
                os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + 10)
        while not self._stop.wait(self.config.poll_s):
            try:
                while batch := self.queue.drain(limit=self.config.batch):
                    for topic, stamp_ns, data in batch:
                        self._forward(topic, stamp_ns, data)
                    time.sleep(0)  # lets the receiving thread have the GIL between batches
                while self._resend:
                    self._latch_again(self._resend.popleft())
                self._publish_status(force=False)
            except Exception as err:  # never into the recorder: say it once, go on
                self._say_once('run', f'live view: {type(err).__name__}: {err}')

    def _forward(self, topic: str, stamp_ns: int, data: bytes) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            return
        if channel.has_sinks():  # no viewer subscribed: nothing to send, nothing to pay
            channel.log(data, log_time=stamp_ns)
            self.forwarded += 1
        if topic in STATUS_TOPICS:
            self._latched.setdefault(topic, deque(maxlen=8)).append((stamp_ns, data))
        try:
            self._derive(topic, stamp_ns, data)
        except (ContractError, struct.error, ValueError, KeyError, TypeError) as err:
            self._say_once(f'derive {topic}', f'live view: {topic} not read: {err}')

    def _latch_again(self, topic: str) -> None:
        """Send a status topic's last messages again: latched in ROS, not on the server."""
        if topic == TOPIC_LIVE_STATUS:
            self._publish_status(force=True)
        for stamp_ns, data in self._latched.get(topic, ()):
            self._channels[topic].log(data, log_time=stamp_ns)

    def _derive(self, topic: str, stamp_ns: int, data: bytes) -> None:
        if topic in (TOPIC_DESIRED, TOPIC_MEASURED):
            if self._rate_hz is None or not self._channels[TOPIC_LIVE_DELAY].has_sinks():
                return  # no step grid yet (before /rths/run_info), or nobody to show it to
            sample = decode_loop_sample(data, self._rate_hz)
            step, position = sample.step, sample.position
            self.state.step = max(self.state.step, step)
            if self._estimator is None:
                return
            if topic == TOPIC_DESIRED:
                estimate = self._estimator.add(step=step, desired=position)
            else:
                estimate = self._estimator.add(step=step, measured=position)
            if estimate is not None:
                self._channels[TOPIC_LIVE_DELAY].log(estimate.as_json(), log_time=stamp_ns)
                self.state.estimates += 1
        elif topic == TOPIC_RUN_INFO:
            info = decode_status(decode_string(data))
            self._rate_hz = float(info['rate_hz'])
            band = info.get('band_hz')
            if band is not None:
                self._estimator = DelayEstimator(
                    rate_hz=self._rate_hz,
                    band_hz=(float(band[0]), float(band[1])),
                    window_s=self.config.window_s,
                    min_window_s=self.config.min_window_s,
                    every_s=self.config.estimate_every_s,
                )
        elif topic == TOPIC_RUN_STATE:
            state = decode_status(decode_string(data))
            self._status['state'] = str(state.get('state', ''))
            self._publish_status(force=True)
        elif topic == TOPIC_INTERLOCK:
            trip = decode_status(decode_string(data))
            self._status['interlock'] = 'tripped'
            self._status['interlock_node'] = str(trip.get('node', ''))
            self._status['interlock_reason'] = str(trip.get('reason', ''))
            self._publish_status(force=True)

    def _publish_status(self, *, force: bool) -> None:
        now = time.monotonic()
        if not force and now - self._status_sent < self.config.status_every_s:
            return
        self._status_sent = now
        self._status.update(
            step=self.state.step, viewer_dropped=self.queue.dropped, forwarded=self.forwarded
        )
        self._channels[TOPIC_LIVE_STATUS].log(dict(self._status), log_time=time.time_ns())


@dataclass
class _ViewState:
    """What the viewer's thread has seen (for the recorder's last log line and the tests)."""

    step: int = -1
    estimates: int = 0


def _listener(resend: deque[str]) -> Any:
    """A ``foxglove`` server listener that notes the topics clients subscribe to.

    The status topics are latched in ROS (a late subscriber gets the last messages); the
    server has no such thing, so a viewer that connects mid-run is sent them again, from the
    viewer's thread (the listener only notes the topic: it runs on the server's thread).
    """
    from foxglove.websocket import ServerListener

    class _Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            resend.append(str(channel.topic))

    return _Listener()
