"""Writing the loop and status topics to a rosbag2 folder with ``rosbags`` (no rclpy).

Messages arrive already serialized (CDR, as on the wire) and are written unchanged, so the
recorder costs one copy per message. The bag's metadata is completed on :meth:`close`; the
run's description (``/rths/run_info``) is also stored in the metadata's ``custom_data``.

Crash-safe: what was written is put on disk every :data:`FLUSH_INTERVAL_S` (MCAP: the chunk is
closed and the file flushed, instead of at 1 MiB, about 1.7 s of a 1024 Hz loop; sqlite3: the
transaction is committed), so a recorder killed at any moment loses at most that interval
plus what it had not yet taken. The reader salvages such a bag up to the cut
(:func:`rths_substructure.recording.recorded_run.read_run`).
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from typing import Protocol

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as _QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from rths_msgs_py.contract import RECORDED_LOOP_TOPICS, TOPIC_TYPES
from rths_msgs_py.errors import RthsError
from rths_substructure.recording.parameters import STORAGE_NAMES

STORAGES = dict(zip(STORAGE_NAMES, (StoragePlugin.MCAP, StoragePlugin.SQLITE3), strict=True))
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class StringMessage(Protocol):
    """A ``std_msgs/msg/String`` as :data:`TYPESTORE` deserializes it (typed as ``object``)."""

    data: str


_INFINITE = _QosTime(sec=0x7FFFFFFF, nsec=0xFFFFFFFF)

FLUSH_INTERVAL_S = 0.25
"""How often the recorder puts what it wrote on disk: the most a killed recorder loses."""


class RecorderError(RthsError, ValueError):
    """A bag that cannot be written (existing folder, unknown storage)."""


def _offered_qos(topic: str) -> Qos:
    loop = topic in RECORDED_LOOP_TOPICS
    return Qos(
        history=QosHistory.KEEP_ALL if loop else QosHistory.KEEP_LAST,
        depth=0 if loop else 100,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.VOLATILE if loop else QosDurability.TRANSIENT_LOCAL,
        deadline=_INFINITE,
        lifespan=_INFINITE,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_INFINITE,
        avoid_ros_namespace_conventions=False,
    )


class BagRecorder:
    """A rosbag2 writer for the rths topics.

    Args:
        path: The bag folder to create (must not exist).
        storage: ``mcap`` (default) or ``sqlite3``.

    """

    def __init__(self, path: Path, *, storage: str = 'mcap') -> None:
        if storage not in STORAGES:
            msg = f'storage: must be one of {", ".join(STORAGES)}, got {storage!r}'
            raise RecorderError(msg)
        if path.exists():
            msg = f'output: {path} exists already; choose a new folder'
            raise RecorderError(msg)
        self.path = path
        self._writer = Writer(path, version=9, storage_plugin=STORAGES[storage])
        self._writer.open()
        self._connections = {
            topic: self._writer.add_connection(
                topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[_offered_qos(topic)]
            )
            for topic, msgtype in TOPIC_TYPES.items()
        }
        self.counts = dict.fromkeys(TOPIC_TYPES, 0)
        self.is_open = True
        self._storage_name = storage
        self._flushed_at = -FLUSH_INTERVAL_S  # the first message goes to disk at once
        self._unflushed = 0

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Write one serialized message sent at ``stamp_ns`` (wall clock)."""
        self._writer.write(self._connections[topic], stamp_ns, data)
        self.counts[topic] += 1
        self._unflushed += 1
        self.flush_due()

    def flush(self) -> None:
        """Put what was written on disk: an MCAP chunk closed, or a sqlite3 commit."""
        self._flushed_at = time.monotonic()
        if not self._unflushed or not self.is_open:
            return
        self._unflushed = 0
        storage = self._writer.storage  # rosbags' storage writer: no public flush upstream
        if self._storage_name == 'mcap':
            storage.close_chunk()  # type: ignore[union-attr]
            storage.bio.flush()  # type: ignore[union-attr]
        else:
            storage.conn.commit()  # type: ignore[union-attr]

    def flush_due(self) -> None:
        """:meth:`flush` if the interval has passed (while no message arrives)."""
        if time.monotonic() - self._flushed_at >= FLUSH_INTERVAL_S:
            self.flush()

    def set_custom_data(self, key: str, value: str) -> None:
        """Store a string in the bag's metadata."""
        self._writer.set_custom_data(key, value)

    def close(self) -> None:
        """Complete the metadata and close the storage (idempotent)."""
        if self.is_open:
            self.is_open = False
            self._writer.close()


class BagWriterThread:
    """A :class:`BagRecorder` owned by a thread of its own.

    The storage is opened, written and closed on that one thread (``sqlite3`` objects must
    stay on the thread that made them), while messages arrive on any thread: :meth:`write`
    and :meth:`set_custom_data` only queue, so a slow disk never holds up the thread that
    received a message. ``counts`` are the messages queued. A failure of the storage is kept
    in :attr:`error` and raised by the next :meth:`write` and by :meth:`close`.

    Args:
        path: The bag folder to create (must not exist).
        storage: ``mcap`` (default) or ``sqlite3``.

    Raises:
        RecorderError: The bag cannot be created (as :class:`BagRecorder`).

    """

    def __init__(self, path: Path, *, storage: str = 'mcap') -> None:
        self.path = path
        self.counts = dict.fromkeys(TOPIC_TYPES, 0)
        self.error: Exception | None = None
        self._queue: queue.SimpleQueue[tuple[object, ...] | None] = queue.SimpleQueue()
        self._opened = threading.Event()
        self._closed = False
        self._thread = threading.Thread(
            target=self._run, args=(path, storage), name='bag-writer', daemon=True
        )
        self._thread.start()
        self._opened.wait()
        if self.error is not None:
            raise self.error

    @property
    def is_open(self) -> bool:
        """Whether messages are still taken."""
        return not self._closed

    @property
    def is_written(self) -> bool:
        """Whether the bag is closed on disk: every queued message written, the metadata too."""
        return self._closed and not self._thread.is_alive()

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Queue one serialized message received at ``stamp_ns`` (wall clock).

        Raises:
            Exception: The storage failed on an earlier message (the bag is closed).

        """
        if self.error is not None:
            raise self.error
        if self._closed:
            return
        self._queue.put(('write', topic, stamp_ns, data))
        self.counts[topic] += 1

    def set_custom_data(self, key: str, value: str) -> None:
        """Queue a string for the bag's metadata."""
        if not self._closed:
            self._queue.put(('custom', key, value))

    def close(self) -> None:
        """Write what is queued, complete the metadata and close (idempotent).

        A close cut short (a ``KeyboardInterrupt`` while it waits for the writer) is taken up
        by the next call, which waits for the same writer: nothing queued is dropped.

        Raises:
            Exception: The storage failed (what was written before stays readable).

        """
        if not self._closed:
            self._closed = True
            self._queue.put(None)
        self._thread.join()
        if self.error is not None:
            raise self.error

    def _run(self, path: Path, storage: str) -> None:
        try:
            bag = BagRecorder(path, storage=storage)
        except Exception as err:  # raised by __init__ in the caller's thread
            self.error = err
            self._opened.set()
            return
        self._opened.set()
        try:
            while True:
                try:
                    item = self._queue.get(timeout=FLUSH_INTERVAL_S)
                except queue.Empty:  # nothing arrives: what was written still goes to disk
                    bag.flush_due()
                    continue
                if item is None:
                    break
                if item[0] == 'write':
                    bag.write(*item[1:])  # type: ignore[arg-type]
                else:
                    bag.set_custom_data(*item[1:])  # type: ignore[arg-type]
        except Exception as err:  # kept for write()/close(); the bag is closed below
            self.error = err
            while self._queue.get() is not None:
                pass
        finally:
            try:
                bag.close()
            except Exception as err:
                self.error = self.error or err
