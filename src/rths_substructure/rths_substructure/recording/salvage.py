"""Reading a bag's messages, whole or salvaged from a bag whose recorder was killed or cut.

:func:`bag_records` reads a complete bag with ``rosbags``. When that fails, an MCAP file cut
short (no summary, no ``metadata.yaml``) gives every complete message record up to the cut
(:func:`salvage_mcap`), and a sqlite3 bag every committed message (:func:`salvage_sqlite3`),
each with a note that says what was read and where the file ends.
"""

from __future__ import annotations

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


class _McapDamageError(RthsError):
    """The MCAP walk met bytes that are no record: the file is damaged from ``offset`` on."""

    def __init__(self, offset: int) -> None:
        super().__init__(offset)
        self.offset = offset


def _mcap_records(buf: memoryview, channels: dict[int, str]) -> Iterator[tuple[str, int, bytes]]:
    """``(topic, log time ns, CDR)`` of the MCAP records in ``buf``, up to a record cut short.

    Walks the records one by one (opcode, length, body), into uncompressed chunks too, so a
    file cut in the middle of a chunk keeps that chunk's complete messages.
    """
    at = 0
    while at + 9 <= len(buf):
        opcode, length = buf[at], int.from_bytes(buf[at + 1 : at + 9], 'little')
        body = buf[at + 9 : at + 9 + length]
        at += 9 + length
        if opcode not in _MCAP_OPCODES:  # not a record: the bytes from here are damaged
            raise _McapDamageError(at - 9 - length)
        if opcode == 0x04 and len(body) >= 8:  # Channel: id, schema id, topic, ...
            size = int.from_bytes(body[4:8], 'little')
            try:
                topic = bytes(body[8 : 8 + size]).decode()
            except UnicodeDecodeError:
                raise _McapDamageError(at - 9 - length) from None
            channels[int.from_bytes(body[0:2], 'little')] = topic
        elif opcode == 0x05 and len(body) == length and length >= 22:  # Message
            known = channels.get(int.from_bytes(body[0:2], 'little'))
            if known is not None:
                yield known, int.from_bytes(body[6:14], 'little'), bytes(body[22:])
        elif opcode == 0x06 and len(body) >= 36:  # Chunk: times, size, crc, compression, data
            size = int.from_bytes(body[28:32], 'little')
            try:
                compression = bytes(body[32 : 32 + size]).decode()
            except UnicodeDecodeError:
                raise _McapDamageError(at - 9 - length) from None
            records = body[32 + size + 8 :]
            if compression:  # a compressed chunk is whole or lost
                if len(body) < length:
                    return
                from mcap.records import Chunk
                from mcap.stream_reader import get_chunk_data_stream

                uncompressed_size = int.from_bytes(body[16:24], 'little')
                chunk = Chunk(
                    compression=compression,
                    data=bytes(records),
                    message_end_time=0,
                    message_start_time=0,
                    uncompressed_crc=0,
                    uncompressed_size=uncompressed_size,
                )
                stream, _ = get_chunk_data_stream(chunk, validate_crc=False)
                records = memoryview(stream.read(uncompressed_size))
            yield from _mcap_records(records, channels)
        if len(body) < length:
            return  # the cut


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
        for topic, stamp, cdr in _mcap_records(memoryview(data)[8:], channels):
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
