"""The Fast DDS profile of rths node processes, and the variant a benchmark compares it with.

No ROS 2 import: the launcher, the benchmarks and the node processes read it alike. The profile
itself (``fastdds_profile.xml`` beside this module) says why each of its settings is there.
"""

from __future__ import annotations

import os
import re
from collections.abc import MutableMapping
from pathlib import Path

from rths_msgs_py.errors import RthsError

FASTDDS_PROFILE = Path(__file__).with_name('fastdds_profile.xml')
"""The Fast DDS profile of rths node processes: shared memory with a deep port queue, 50 ms
heartbeats, a 10 ms nack suppression and a participant's 50 initial announcements (the file says
why)."""
PROFILE_VARIABLES = (
    'FASTRTPS_DEFAULT_PROFILES_FILE',
    'FASTDDS_DEFAULT_PROFILES_FILE',
    'FASTDDS_BUILTIN_TRANSPORTS',
)
"""Environment variables by which a user chooses Fast DDS's transports: any one set wins.

Fast DDS 2.14 (ROS 2 Jazzy's) reads its profile from ``FASTRTPS_DEFAULT_PROFILES_FILE`` only;
``FASTDDS_DEFAULT_PROFILES_FILE`` is the name later Fast DDS releases read."""

_NACK_SUPPRESSION = re.compile(r'<nackSupressionDuration>.*?</nackSupressionDuration>', re.S)


class ProfileError(RthsError, ValueError):
    """A Fast DDS profile without the setting asked for; the message names it."""


def use_rths_transports(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Point Fast DDS at :data:`FASTDDS_PROFILE` unless the user chose transports; whether set.

    A profile the user named by ``FASTDDS_DEFAULT_PROFILES_FILE`` alone is also put under the
    name Fast DDS 2.14 reads, so that it is the one in force. Call before the process's first
    node (its DDS participant reads the profile then).
    """
    if any(environ.get(name) for name in PROFILE_VARIABLES):
        users = environ.get('FASTDDS_DEFAULT_PROFILES_FILE')
        if users and not environ.get('FASTRTPS_DEFAULT_PROFILES_FILE'):
            environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = users
        return False
    environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(FASTDDS_PROFILE)
    return True


def profile_without_nack_suppression(out: Path, *, profile: Path = FASTDDS_PROFILE) -> Path:
    """Write ``profile`` to ``out`` with Fast DDS's own nack suppression (0 s) instead of its own.

    The baseline of ``rths bench throughput``: with it every loop write to another process
    wakes Fast DDS's event thread, as without the rths profile.

    Raises:
        ProfileError: ``profile`` sets the nack suppression not once.

    """
    text, count = _NACK_SUPPRESSION.subn(
        '<nackSupressionDuration><sec>0</sec><nanosec>0</nanosec></nackSupressionDuration>',
        profile.read_text(encoding='utf-8'),
    )
    if count != 1:
        msg = f'{profile}: nackSupressionDuration set {count} times, expected once'
        raise ProfileError(msg)
    out.write_text(text, encoding='utf-8')
    return out
