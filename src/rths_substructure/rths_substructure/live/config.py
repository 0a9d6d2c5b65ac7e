"""The live view's settings, its channels and its error."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from rths_msgs_py.errors import RthsError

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
