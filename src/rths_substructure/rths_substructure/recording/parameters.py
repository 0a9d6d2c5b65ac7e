"""The recorder node's parameters, apart from the bag writer (and rosbags, which it imports).

An experiment file is checked against them without importing the writer.
"""

from __future__ import annotations

from rths_msgs_py.params import ParameterSpec
from rths_msgs_py.status import STATUS_FILE

STORAGE_NAMES = ('mcap', 'sqlite3')
"""The rosbag2 storage plugins the recorder writes."""

RECORDER_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        name='output',
        default='',
        description='Bag folder to create (must not exist).',
        read_only=True,
    ),
    ParameterSpec(
        name='storage',
        default='mcap',
        description='rosbag2 storage plugin.',
        read_only=True,
        choices=STORAGE_NAMES,
    ),
    ParameterSpec(
        name='stop_on_finish',
        default=True,
        description='Close the bag and exit when the run has finished or aborted.',
        read_only=True,
    ),
    ParameterSpec(
        name='drain_timeout_s',
        default=10.0,
        description=(
            'After the run ends, how long to wait for outstanding loop messages (s); the bag '
            'closes as soon as every loop topic is complete.'
        ),
        min_value=0.0,
    ),
    ParameterSpec(
        name='live',
        default=False,
        description=(
            'Also serve every recorded topic live over the Foxglove WebSocket protocol '
            '(foxglove-sdk; open ws://localhost:8765 in Foxglove), with the derived '
            '/rths/live/delay (Eq. 17 over a moving window) and /rths/live/status; a slow or '
            'absent viewer only misses messages, the bag never does; if the port is taken the '
            'recorder warns once and records without the view (rths run --live).'
        ),
        read_only=True,
    ),
    ParameterSpec(
        name='live_port',
        default=8765,
        description='TCP port of the live view (0: any free port, logged by the recorder).',
        read_only=True,
        min_value=0,
        max_value=65535,
    ),
    ParameterSpec(
        name='live_host',
        default='127.0.0.1',
        description=(
            'Address the live view listens on: 127.0.0.1 serves this computer only; 0.0.0.0 '
            'serves every network the computer is on (unauthenticated).'
        ),
        read_only=True,
    ),
    STATUS_FILE,
)
