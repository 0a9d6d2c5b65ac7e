"""Reading a bag's messages, whole or salvaged from a bag whose recorder was killed or cut.

:func:`bag_records` reads a complete bag with ``rosbags``. When that fails, an MCAP file cut
short (no summary, no ``metadata.yaml``) gives every complete message record up to the cut
(:func:`salvage_mcap`), and a sqlite3 bag every committed message (:func:`salvage_sqlite3`),
each with a note that says what was read and where the file ends.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

from rosbags.highlevel import AnyReader

from rths_msgs_py.contract import TOPIC_TYPES
from rths_msgs_py.errors import RthsError
from rths_substructure.recording.bag import TYPESTORE


class BagReadError(RthsError, ValueError):
    """A bag that cannot be read as an rths run (missing, unreadable, not an rths run)."""


def bag_records(path: Path) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, time sent ns, CDR)`` of a complete bag, read with ``rosbags``."""
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        for connection, stamp, rawdata in reader.messages(connections=reader.connections):
            yield connection.topic, stamp, rawdata


MCAP_MAGIC = b'\x89MCAP0\r\n'
"""The first and last 8 bytes of a complete MCAP file."""


_MCAP_OPCODES = frozenset(range(0x01, 0x11))
"""The record opcodes of the MCAP specification (Header 0x01 to DataEnd 0x0F, 0x10)."""
_CHUNK_OPCODE = 0x06


class _McapDamageError(RthsError):
    """The MCAP walk met bytes that are no record: the file is damaged from ``offset`` on."""

    def __init__(self, offset: int) -> None:
        super().__init__(offset)
        self.offset = offset


def _mcap_records(data: bytes, channels: dict[int, str]) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, log time ns, CDR)`` of the MCAP records in ``data``, up to a record cut short.

    ``data`` is the file after its leading magic; the ``mcap`` package reads its records in
    order (:class:`mcap.stream_reader.StreamReader`). A byte that is no record's opcode where a
    record begins is damage (:class:`_McapDamageError`, at its offset); a record cut short ends
    the walk, and an uncompressed chunk cut short still gives its complete messages.
    """
    from mcap.exceptions import EndOfFile, RecordLengthLimitExceeded
    from mcap.records import Channel, Chunk, Footer, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    stream = io.BytesIO(data)
    records = StreamReader(stream, skip_magic=True, emit_chunks=True).records
    while True:
        at = stream.tell()
        if at < len(data) and data[at] not in _MCAP_OPCODES:
            raise _McapDamageError(at)
        try:
            record = next(records)
        except StopIteration:
            return
        except (EndOfFile, struct.error):  # the cut (mcap reads a short field as either)
            if at < len(data) and data[at] == _CHUNK_OPCODE:
                yield from _cut_chunk(data[at + 9 :], channels)
            return
        except (RecordLengthLimitExceeded, UnicodeDecodeError):
            raise _McapDamageError(at) from None
        if isinstance(record, Footer):  # the last record: the closing magic follows
            return
        inner = breakup_chunk(record) if isinstance(record, Chunk) else [record]
        for item in inner:
            if isinstance(item, Channel):
                channels[item.id] = item.topic
            elif isinstance(item, Message) and item.channel_id in channels:
                yield channels[item.channel_id], item.log_time, item.data


def _cut_chunk(body: bytes, channels: dict[int, str]) -> Iterator[tuple[str, int, bytes]]:
    """The complete records of a chunk cut short; none if it is compressed (whole or lost)."""
    from mcap.data_stream import ReadDataStream
    from mcap.exceptions import EndOfFile

    header = ReadDataStream(io.BytesIO(body))
    try:
        for _ in range(3):  # message start and end times, uncompressed size
            header.read8()
        header.read4()  # uncompressed CRC
        compression = header.read_prefixed_string()
        header.read8()  # the records' length
    except (EndOfFile, struct.error, UnicodeDecodeError):
        return
    if compression:
        return
    try:
        yield from _mcap_records(body[header.count :], channels)
    except _McapDamageError:
        return  # the cut fell inside a record of the chunk


def salvage_mcap(path: Path, error: str = '') -> tuple[list[tuple[str, int, bytes]], str] | None:
    """The messages of an MCAP file cut short (its recorder was killed), up to the cut.

    Such a file has no summary, and its bag no ``metadata.yaml``; every complete message record
    that reached the disk is read, in order, up to the first record cut short.
    """
    files = sorted(path.glob('*.mcap'))
    if not files:
        return None
    data = files[0].read_bytes()
    if data[:8] != MCAP_MAGIC:
        what = 'it is empty' if not data else 'it does not begin with the MCAP magic'
        msg = f'{files[0]}: not an MCAP file ({what})'
        raise BagReadError(msg)
    out: list[tuple[str, int, bytes]] = []
    channels: dict[int, str] = {}
    last = 0
    damaged_at: int | None = None
    try:
        for topic, stamp, cdr in _mcap_records(data[8:], channels):
            if topic in TOPIC_TYPES:
                out.append((topic, stamp, cdr))
                last = stamp
    except _McapDamageError as damage:
        damaged_at = 8 + damage.offset
    when = f' at {datetime.fromtimestamp(last * 1e-9, tz=UTC):%H:%M:%S.%f}'[:-3] if out else ''
    name = files[0].name
    if damaged_at is not None:
        return out, (
            f'{name} is damaged from byte {damaged_at} of {len(data)} (no record there): '
            f'{len(out)} messages read before it{when and when + " UTC"}'
        )
    if (path / 'metadata.yaml').is_file():  # complete and described, yet unreadable whole
        why = f' ({error})' if error else ''
        return out, (
            f'{name} is damaged{why}: {len(out)} messages read in order up to the damage'
            f'{when and when + " UTC"}'
        )
    if data[-8:] == MCAP_MAGIC:  # whole (it begins with the magic): only metadata.yaml is gone
        return out, f'no metadata.yaml; {name} is complete: {len(out)} messages read'
    return out, (
        f'{name} was cut short (no summary): {len(out)} messages read up to the cut{when} UTC'
    )


def salvage_sqlite3(path: Path) -> tuple[list[tuple[str, int, bytes]], str] | None:
    """The committed messages of a sqlite3 bag whose recorder was killed (no metadata).

    The database is read from a copy (with its journal, which sqlite rolls back there): the
    recording folder is never changed.
    """
    import shutil
    import sqlite3
    import tempfile

    files = sorted(path.glob('*.db3'))
    if not files:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        for part in path.glob(f'{files[0].name}*'):  # the database and its journal, if any
            shutil.copy(part, Path(tmp) / part.name)
        conn = sqlite3.connect(Path(tmp) / files[0].name)
        try:
            rows = conn.execute(
                'SELECT topics.name, messages.timestamp, messages.data FROM messages '
                'JOIN topics ON messages.topic_id = topics.id ORDER BY messages.id'
            ).fetchall()
        except sqlite3.DatabaseError as err:
            msg = f'{files[0]}: cannot read the database ({err})'
            raise BagReadError(msg) from None
        finally:
            conn.close()
    out = [(topic, int(stamp), bytes(data)) for topic, stamp, data in rows if topic in TOPIC_TYPES]
    note = f'{files[0].name} has no metadata (its recorder was killed): {len(out)} committed'
    return out, f'{note} messages read, up to the last commit'
