"""A live view of a running test: the recorder's topics over the Foxglove WebSocket protocol.

The recorder hands every message it records to :meth:`LiveView.offer` as well, serialized, as
it received it. ``offer`` only appends to a bounded queue (:class:`DropQueue`): when the queue
is full the message is dropped *for the viewer* and counted, so a slow or disconnected viewer
never holds up the thread that received the message, and never costs the bag a step (the bag
has a queue of its own, :class:`~rths_substructure.recording.bag.BagWriterThread`). A thread
of its own drains the queue, logs each message unchanged (CDR, with the ``ros2msg`` schema a
bag stores) to a channel of the same topic on a ``foxglove-sdk`` WebSocket server, and derives
two channels a bag does not hold:

* ``/rths/live/delay``: the delay of Eq. 17 (:func:`rths_compensator.metrics.mean_delay` over
  the run's band, on an H1 estimate of desired to measured) and the relative RMS error of
  Eq. 18, over a moving window of the last few seconds (:class:`DelayEstimator`);
* ``/rths/live/status``: the run state, whether an interlock tripped, and how many messages
  the viewer missed (published on each change and every second).

A topic costs the thread a check only while no viewer subscribes to it, and the delay is
derived only while one watches it. The status topics (``/rths/run_info``, ``/rths/run_state``,
``/rths/interlock``, ...) are latched in ROS; a viewer that connects mid-run is sent their
last messages when it subscribes. The foxglove server itself buffers a bounded number of
messages per client and drops the oldest for a client that reads slowly.

Because the loop topics keep their names and types, the same Foxglove layout
(``config/foxglove/rths_layout.json``) shows a live run and a recorded MCAP bag.

This module is pure Python (no ``rclpy``); ``foxglove`` and the metrics are imported when a
view starts, so a recorder without ``live`` does not load them.
"""

from __future__ import annotations

import contextlib
import math
import os
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import ModuleType
from typing import Any, Generic, TypeVar

import numpy as np

from rths_msgs_py.contract import (
    INTERFACE_JOINT,
    NS_PER_S,
    STATUS_TOPICS,
    TOPIC_DESIRED,
    TOPIC_INTERLOCK,
    TOPIC_MEASURED,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    TOPIC_TYPES,
    ContractError,
    decode_status,
    stamp_ns_to_step,
)
from rths_msgs_py.errors import RthsError
from rths_msgs_py.runtime.wire import CDR_LE, decode_loop_sample

DEFAULT_HOST = '127.0.0.1'
"""Localhost only: a viewer on another computer needs ``live_host`` set (e.g. ``0.0.0.0``)."""
DEFAULT_PORT = 8765
"""Foxglove's usual WebSocket port (``ws://localhost:8765``)."""
SUBPROTOCOL = 'foxglove.sdk.v1'
"""The WebSocket subprotocol a client must offer: ``foxglove-sdk`` 0.30 serves the Foxglove
WebSocket protocol as ``foxglove.sdk.v1`` (and ``foxglove.sdk.v1.1``) and refuses a client
offering only the older name ``foxglove.websocket.v1``; the Foxglove app offers both."""
TOPIC_LIVE_DELAY = '/rths/live/delay'
TOPIC_LIVE_STATUS = '/rths/live/status'
LIVE_TOPICS = (TOPIC_LIVE_DELAY, TOPIC_LIVE_STATUS)
"""Channels the live view derives (not in a bag)."""

T = TypeVar('T')


class LiveError(RthsError, ValueError):
    """A live view that cannot be configured or started (bad port, port taken, no foxglove)."""


@dataclass(frozen=True, kw_only=True)
class LiveConfig:
    """How the live view serves a run.

    Attributes:
        host: Address to listen on; ``127.0.0.1`` (the default) serves this computer only.
        port: TCP port; ``0`` takes a free one (:attr:`LiveView.port` says which).
        queue_capacity: Messages waiting for the viewer thread before new ones are dropped
            for the viewer (8192: about 2.5 s of the three loop topics at 1024 Hz).
        backlog: Messages the foxglove server buffers per client before it drops the
            oldest for that client.
        poll_s: How often the viewer thread drains the queue (s); the receiving thread never
            wakes it.
        batch: Messages the viewer thread handles before it lets go of the GIL, so that the
            recorder's receiving thread never waits long for it.
        nice: Lower the viewer thread's CPU priority (Linux ``nice`` +10), so that on a busy
            computer the loop's processes run before it.
        window_s: Length of the moving window of the delay estimate (s).
        min_window_s: Data needed before the first estimate (s); the window grows from it.
        estimate_every_s: Experiment time between two delay estimates (s).
        status_every_s: Wall-clock time between two status messages without a change (s).
        name: Server name shown by Foxglove.

    Raises:
        LiveError: A value out of range (the message names the field).

    """

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    queue_capacity: int = 8192
    backlog: int = 4096
    poll_s: float = 0.02
    batch: int = 32
    nice: bool = True
    window_s: float = 4.0
    min_window_s: float = 2.0
    estimate_every_s: float = 0.5
    status_every_s: float = 1.0
    name: str = 'rths'

    def __post_init__(self) -> None:
        if not self.host.strip():
            msg = 'live_host: an address to listen on is required (127.0.0.1: this computer)'
            raise LiveError(msg)
        if isinstance(self.port, bool) or not 0 <= int(self.port) <= 65535:
            msg = f'live_port: must be 0 (any free port) to 65535, got {self.port!r}'
            raise LiveError(msg)
        for name in ('queue_capacity', 'backlog', 'batch'):
            if int(getattr(self, name)) < 1:
                msg = f'{name}: must be at least 1, got {getattr(self, name)!r}'
                raise LiveError(msg)
        for name in ('poll_s', 'window_s', 'min_window_s', 'estimate_every_s', 'status_every_s'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0:
                msg = f'{name}: must be a positive number of seconds, got {value!r}'
                raise LiveError(msg)
        if self.min_window_s > self.window_s:
            msg = f'min_window_s: {self.min_window_s} s exceeds window_s {self.window_s} s'
            raise LiveError(msg)


class DropQueue(Generic[T]):
    """A bounded queue that never blocks: when full, :meth:`offer` drops and counts.

    Made for one consumer (:meth:`drain`) and producers that must never wait: ``offer`` is a
    length check and a ``deque.append`` (atomic in CPython), no lock. With several producers
    the queue may hold one item per producer beyond ``capacity``, and a drop may go uncounted
    in a rare race; the count is for the viewer, never for the record.

    Args:
        capacity: Items held at most (about).

    Raises:
        LiveError: ``capacity`` below 1.

    """

    def __init__(self, *, capacity: int) -> None:
        if capacity < 1:
            msg = f'queue capacity must be at least 1, got {capacity}'
            raise LiveError(msg)
        self.capacity = capacity
        self.dropped = 0
        self.offered = 0
        self._items: deque[T] = deque()

    def __len__(self) -> int:
        return len(self._items)

    def offer(self, item: T) -> bool:
        """Queue ``item`` if there is room, else drop it; never blocks, never raises.

        Returns:
            Whether it was queued.

        """
        self.offered += 1
        if len(self._items) >= self.capacity:
            self.dropped += 1
            return False
        self._items.append(item)
        return True

    def drain(self, limit: int | None = None) -> list[T]:
        """Take what is queued (at most ``limit`` items), oldest first."""
        out: list[T] = []
        items = self._items
        count = len(items) if limit is None else min(limit, len(items))
        for _ in range(count):
            out.append(items.popleft())
        return out


@dataclass(frozen=True, kw_only=True)
class DelayEstimate:
    """One estimate of :class:`DelayEstimator` (Eqs. 17 and 18 over a moving window).

    Attributes:
        step: Last step of the window.
        time_s: Its experiment time (s).
        delay_ms: Delay of Eq. 17, averaged over the band (ms).
        rms_error_pct: Relative RMS error of Eq. 18 over the window (%).
        window_s: Length of the window (s).
        band_hz: The band the delay is averaged over (Hz).

    """

    step: int
    time_s: float
    delay_ms: float
    rms_error_pct: float
    window_s: float
    band_hz: tuple[float, float]

    def as_json(self) -> dict[str, Any]:
        """The estimate as the JSON of ``/rths/live/delay``."""
        return {
            'step': self.step,
            'time_s': self.time_s,
            'delay_ms': self.delay_ms,
            'rms_error_pct': self.rms_error_pct,
            'window_s': self.window_s,
            'band_lo_hz': self.band_hz[0],
            'band_hi_hz': self.band_hz[1],
        }


DELAY_SCHEMA: dict[str, Any] = {
    'type': 'object',
    'title': 'rths.LiveDelay',
    'properties': {
        'step': {'type': 'integer', 'description': 'last step of the window'},
        'time_s': {'type': 'number', 'description': 'experiment time of that step (s)'},
        'delay_ms': {'type': 'number', 'description': 'delay of Eq. 17 over the band (ms)'},
        'rms_error_pct': {'type': 'number', 'description': 'relative RMS error, Eq. 18 (%)'},
        'window_s': {'type': 'number', 'description': 'length of the moving window (s)'},
        'band_lo_hz': {'type': 'number'},
        'band_hi_hz': {'type': 'number'},
    },
}
STATUS_SCHEMA: dict[str, Any] = {
    'type': 'object',
    'title': 'rths.LiveStatus',
    'properties': {
        'state': {'type': 'string', 'description': 'waiting, running, finished or aborted'},
        'step': {'type': 'integer', 'description': 'last step seen (while the delay is watched)'},
        'interlock': {'type': 'string', 'description': 'clear or tripped'},
        'interlock_node': {'type': 'string'},
        'interlock_reason': {'type': 'string'},
        'viewer_dropped': {'type': 'integer', 'description': 'messages the view dropped'},
        'forwarded': {'type': 'integer', 'description': 'messages the view forwarded'},
    },
}


class DelayEstimator:
    """The delay of Eq. 17 and the RMS error of Eq. 18 over a moving window of the run.

    Desired and measured displacements arrive by step, in any order and possibly with gaps
    (messages the viewer dropped). A pair of the same step joins the window; every
    ``every_s`` of experiment time the last steps of the window, when they are contiguous,
    give an estimate with the functions the run's analysis uses
    (:func:`~rths_compensator.metrics.estimate_frequency_response`, Welch segments as
    :func:`~rths_compensator.metrics.welch_segment_s`, and
    :func:`~rths_compensator.metrics.mean_delay` over the band). The measured displacement is
    taken as recorded (the run's sampling convention, as ``rths analyze`` reports by default).

    Args:
        rate_hz: Loop rate (Hz).
        band_hz: The input's band, where the delay is averaged (Hz).
        window_s: Longest window (s).
        min_window_s: Shortest window for an estimate (s).
        every_s: Experiment time between estimates (s).

    Raises:
        LiveError: A rate, band or window that cannot give an estimate.

    """

    def __init__(
        self,
        *,
        rate_hz: float,
        band_hz: tuple[float, float],
        window_s: float = 4.0,
        min_window_s: float = 2.0,
        every_s: float = 0.5,
    ) -> None:
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'rate_hz: must be a positive number of Hz, got {rate_hz!r}'
            raise LiveError(msg)
        lo, hi = float(band_hz[0]), float(band_hz[1])
        if not 0 <= lo < hi:
            msg = f'band_hz: must satisfy 0 <= lo < hi, got {band_hz!r}'
            raise LiveError(msg)
        self.rate_hz = float(rate_hz)
        self.band_hz = (lo, hi)
        self.window = max(2, round(window_s * rate_hz))
        self.min_window = max(2, min(self.window, round(min_window_s * rate_hz)))
        self.every = max(1, round(every_s * rate_hz))
        self._desired: dict[int, float] = {}
        self._measured: dict[int, float] = {}
        self._steps = np.full(self.window, -1, dtype=np.int64)
        self._d = np.zeros(self.window)
        self._m = np.zeros(self.window)
        self._latest = -1
        self._next_estimate = self.min_window - 1

    def add(
        self, *, step: int, desired: float | None = None, measured: float | None = None
    ) -> DelayEstimate | None:
        """Add the desired or the measured displacement of ``step``.

        Returns:
            An estimate when one is due and the window is complete, else ``None``.

        """
        if desired is not None:
            other = self._measured.pop(step, None)
            if other is None:
                self._keep(self._desired, step, desired)
                return None
            return self._pair(step, desired, other)
        if measured is not None:
            other = self._desired.pop(step, None)
            if other is None:
                self._keep(self._measured, step, measured)
                return None
            return self._pair(step, other, measured)
        return None

    def _keep(self, pending: dict[int, float], step: int, value: float) -> None:
        pending[step] = value
        if len(pending) > self.window:  # partners dropped for the viewer: forget the old
            cutoff = step - self.window // 2
            for old in [k for k in pending if k < cutoff]:
                del pending[old]

    def _pair(self, step: int, desired: float, measured: float) -> DelayEstimate | None:
        slot = step % self.window
        self._steps[slot] = step
        self._d[slot] = desired
        self._m[slot] = measured
        if step <= self._latest:
            return None
        self._latest = step
        if step < self._next_estimate:
            return None
        estimate = self._estimate(step)
        if estimate is not None:
            self._next_estimate = step + self.every
        return estimate

    def _estimate(self, last: int) -> DelayEstimate | None:
        metrics = _metrics()
        size = min(self.window, last + 1)
        steps = np.arange(last - size + 1, last + 1)
        slots = steps % self.window
        present = self._steps[slots] == steps
        if not present[-self.min_window :].all():
            return None  # a gap in the shortest window: wait for contiguous steps
        if not present.all():  # use the contiguous tail
            size = int(size - np.flatnonzero(~present)[-1] - 1)
            slots = slots[-size:]
        desired, measured = self._d[slots], self._m[slots]
        window_s = size / self.rate_hz
        segment_s = metrics.welch_segment_s(self.band_hz, window_s)
        try:
            est = metrics.estimate_frequency_response(
                desired, measured, rate_hz=self.rate_hz, segment_s=segment_s
            )
            delay = metrics.mean_delay(est.freqs_hz, est.response, self.band_hz)
            rms = metrics.relative_rms_error(measured, desired)
        except metrics.MetricError:
            return None
        if not (math.isfinite(delay) and math.isfinite(rms)):
            return None
        return DelayEstimate(
            step=int(last),
            time_s=last / self.rate_hz,
            delay_ms=1e3 * delay,
            rms_error_pct=rms,
            window_s=window_s,
            band_hz=self.band_hz,
        )


_RTHS_LOOP_MESSAGE = struct.Struct('<4xiII4xII10s2xId')
"""The first 52 bytes of a loop message as rths sends it (little-endian CDR, empty frame id,
one joint ``interface``): stamp, frame id length, joint count, name length, name, position
count, position (the layout of :mod:`rths_msgs_py.runtime.wire`)."""
_RTHS_LOOP_FIELDS = (1, 1, 10, INTERFACE_JOINT.encode() + b'\x00', 1)


def loop_step_and_position(data: bytes, rate_hz: float) -> tuple[int, float]:
    """The step and the position of a loop message's CDR bytes, quickly.

    The layout rths sends is read at fixed offsets (a tenth of the time of a full decode);
    any other valid ``JointState`` encoding is decoded in full.

    Raises:
        ContractError: Not a valid loop message, or a stamp off the loop's grid.

    """
    if data[:2] == CDR_LE[:2] and len(data) >= _RTHS_LOOP_MESSAGE.size:
        sec, nanosec, *fields, position = _RTHS_LOOP_MESSAGE.unpack_from(data)
        if tuple(fields) == _RTHS_LOOP_FIELDS:
            return stamp_ns_to_step(sec * NS_PER_S + nanosec, rate_hz), position
    sample = decode_loop_sample(data, rate_hz)
    return sample.step, sample.position


def _metrics() -> ModuleType:
    """The metrics the run's analysis uses (imported on first use: scipy is slow to load)."""
    from rths_compensator import metrics

    return metrics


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
        _metrics().warm_up()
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

        _metrics()  # now, before the run: an import on the viewer's thread holds the GIL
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
            step, position = loop_step_and_position(data, self._rate_hz)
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
            info = decode_status(_string_data(data))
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
            state = decode_status(_string_data(data))
            self._status['state'] = str(state.get('state', ''))
            self._publish_status(force=True)
        elif topic == TOPIC_INTERLOCK:
            trip = decode_status(_string_data(data))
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


def _string_data(data: bytes) -> str:
    """The text of a ``std_msgs/msg/String`` in CDR (little or big endian)."""
    order = '<' if data[1:2] == b'\x01' else '>'
    (length,) = struct.unpack_from(f'{order}I', data, 4)
    return bytes(data[8 : 8 + length - 1]).decode('utf-8')
