"""The loop message on the wire: ``sensor_msgs/msg/JointState`` in CDR, by hand (no rclpy).

The loop nodes publish and take their per-step messages serialized (rclpy's ``publish`` of
``bytes`` and ``raw=True`` subscriptions). Building a ``JointState`` object, converting it to C
and back costs more than the rest of a node's step (measured in docs/performance.md). A loop
message is five numbers, so it is encoded and decoded here with ``struct``, exactly as the CDR
(XCDR1, little endian) rclpy and every other ROS 2 tool reads and writes (tested against both
rclpy's and rosbags' serializers).

Layout, offsets from the end of the 4-byte encapsulation header (XCDR1 aligns each primitive
to its size from there): ``header.stamp`` (``int32 sec``, ``uint32 nanosec``),
``header.frame_id`` (string: ``uint32`` length with the NUL, bytes, NUL), ``name``
(``uint32`` count, strings), then ``position``, ``velocity``, ``effort`` (each ``uint32``
count, then ``float64`` values aligned to 8).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from functools import lru_cache

import numpy as np

from rths_msgs_py.contract import (
    INTERFACE_JOINT,
    NS_PER_S,
    ChannelSample,
    ContractError,
    LoopSample,
    LoopSeries,
    MessageError,
    channel_sample_of,
    loop_sample_of,
    split_stamp,
    stamp_ns_to_step,
    stamps_ns_to_steps,
    step_to_stamp_ns,
)

CDR_LE = b'\x00\x01\x00\x00'
"""Encapsulation header: plain CDR, little endian."""

_U32 = struct.Struct('<I')
_NAME = INTERFACE_JOINT.encode() + b'\x00'
_STAMP = struct.Struct('<iI')


def _pad(offset: int, size: int) -> int:
    return -offset % size


_FIELD_SIZES = {'i': 4, 'I': 4, 'd': 8}


def _layout_fields(with_velocity: bool, with_effort: bool) -> tuple[tuple[str, str, int], ...]:
    """``(field, struct code, offset)`` of an rths loop message (one joint, empty frame id).

    Offsets are from the end of the encapsulation header; the frame id's NUL is at 12.
    """
    fields = [('sec', 'i', 0), ('nanosec', 'I', 4), ('frame_id_length', 'I', 8)]
    offset = 13

    def add(name: str, code: str) -> None:
        nonlocal offset
        offset += _pad(offset, _FIELD_SIZES[code])
        fields.append((name, code, offset))
        offset += _FIELD_SIZES[code]

    add('name_count', 'I')
    add('name_length', 'I')
    fields.append(('name', f'{len(_NAME)}s', offset))
    offset += len(_NAME)
    for field, present in (
        ('position', True),
        ('velocity', with_velocity),
        ('effort', with_effort),
    ):
        add(f'{field}_count', 'I')
        if present:
            add(field, 'd')
    return tuple(fields)


@lru_cache(maxsize=4)
def _layout(with_velocity: bool, with_effort: bool) -> struct.Struct:
    """The ``struct`` of an rths loop message (one joint, empty frame id) with these fields."""
    fmt, end = ['<'], 0
    for _name, code, offset in _layout_fields(with_velocity, with_effort):
        fmt.append('x' * (offset - end) + code)
        end = offset + struct.calcsize(f'<{code}')
    return struct.Struct(''.join(fmt))


@lru_cache(maxsize=4)
def _layout_dtype(with_velocity: bool, with_effort: bool) -> np.dtype[np.void]:
    """The numpy record of an rths loop message, its encapsulation header included."""
    formats = {'i': '<i4', 'I': '<u4', 'd': '<f8'}
    fields = _layout_fields(with_velocity, with_effort)
    return np.dtype(
        {
            'names': ['header', *(name for name, _, _ in fields)],
            'formats': [
                ('u1', (len(CDR_LE),)),
                *(formats.get(code, ('u1', (len(_NAME),))) for _, code, _ in fields),
            ],
            'offsets': [0, *(len(CDR_LE) + offset for _, _, offset in fields)],
            'itemsize': len(CDR_LE) + _layout(with_velocity, with_effort).size,
        }
    )


def encode_loop_sample(sample: LoopSample, rate_hz: float) -> bytes:
    """The CDR bytes of the ``JointState`` for ``sample`` (``nan`` velocity/effort left out).

    Raises:
        ContractError: Negative step or invalid rate.

    """
    sec, nanosec = split_stamp(step_to_stamp_ns(sample.step, rate_hz))
    velocity, effort = sample.velocity, sample.effort
    with_velocity = not math.isnan(velocity)
    with_effort = not math.isnan(effort)
    values: list[object] = [sec, nanosec, 1, 1, len(_NAME), _NAME, 1, sample.position]
    values += [1, velocity] if with_velocity else [0]
    values += [1, effort] if with_effort else [0]
    return CDR_LE + _layout(with_velocity, with_effort).pack(*values)


_NAN = float('nan')


@lru_cache(maxsize=8)
def _layouts_of_size(size: int) -> tuple[tuple[struct.Struct, bool, bool], ...]:
    """The layouts :func:`encode_loop_sample` writes that make ``size`` bytes with the header."""
    return tuple(
        (_layout(v, e), v, e)
        for v in (True, False)
        for e in (True, False)
        if len(CDR_LE) + _layout(v, e).size == size
    )


def _decode_encoded(data: bytes, rate_hz: float) -> LoopSample | None:
    """A message exactly as :func:`encode_loop_sample` writes it, in one unpack (else ``None``).

    Every loop node's own messages take this path; anything else (another tool's encoding)
    goes through the general reader, which gives the same sample.
    """
    for layout, with_velocity, with_effort in _layouts_of_size(len(data)):
        values = layout.unpack_from(data, len(CDR_LE))
        # sec, nanosec, frame id length, name count, name length, name, position count, position
        if values[2:7] != (1, 1, len(_NAME), _NAME, 1):
            continue
        # then the velocity count and its value if any, the effort count and its value if any
        effort_count = values[10 if with_velocity else 9]
        if (values[8], effort_count) != (int(with_velocity), int(with_effort)):
            continue
        return LoopSample(
            step=stamp_ns_to_step(values[0] * NS_PER_S + values[1], rate_hz),
            position=values[7],
            velocity=values[9] if with_velocity else _NAN,
            effort=values[-1] if with_effort else _NAN,
        )
    return None


def decode_loop_sample(data: bytes, rate_hz: float) -> LoopSample:
    """Read a loop message from its CDR bytes (any valid ``JointState`` encoding).

    Raises:
        ContractError: Not little-endian CDR, truncated, not one interface joint, no
            position, or a stamp off the loop grid.

    """
    if data[:4] == CDR_LE and (sample := _decode_encoded(data, rate_hz)) is not None:
        return sample
    sec, nanosec, names, position, velocity, effort = _read_joint_state(data)
    return loop_sample_of(
        names=names,
        sec=sec,
        nanosec=nanosec,
        position=position,
        velocity=velocity,
        effort=effort,
        rate_hz=rate_hz,
    )


def decode_loop_samples(messages: Sequence[bytes], rate_hz: float) -> LoopSeries:
    """Many loop messages at once: the :func:`decode_loop_sample` of each, as one series.

    The messages exactly as :func:`encode_loop_sample` writes them (every loop node's) are read
    as numpy records, all those of one size in one view, and their stamps converted to steps
    as arrays (:func:`~rths_msgs_py.contract.stamps_ns_to_steps`); any other message (another
    tool's encoding) is read by :func:`decode_loop_sample`. The result is the same to the bit.

    Raises:
        MessageError: The first message :func:`decode_loop_sample` refuses (its index, its
            error's message).

    """
    count = len(messages)
    stamps = np.zeros(count, dtype=np.int64)
    values = np.full((3, count), np.nan)  # position, velocity, effort
    read = np.zeros(count, dtype=bool)
    sizes = np.fromiter(map(len, messages), dtype=np.int64, count=count)
    for size in np.unique(sizes).tolist():
        which = np.flatnonzero(sizes == size)
        joined = b''.join([messages[i] for i in which.tolist()])
        for _layout_struct, with_velocity, with_effort in _layouts_of_size(size):
            records = np.frombuffer(joined, dtype=_layout_dtype(with_velocity, with_effort))
            ours = (
                ~read[which]
                & np.all(records['header'] == np.frombuffer(CDR_LE, dtype=np.uint8), axis=1)
                & (records['frame_id_length'] == 1)
                & (records['name_count'] == 1)
                & (records['name_length'] == len(_NAME))
                & np.all(records['name'] == np.frombuffer(_NAME, dtype=np.uint8), axis=1)
                & (records['position_count'] == 1)
                & (records['velocity_count'] == int(with_velocity))
                & (records['effort_count'] == int(with_effort))
            )
            taken, mine = which[ours], records[ours]
            stamps[taken] = mine['sec'].astype(np.int64) * NS_PER_S + mine['nanosec']
            values[0, taken] = mine['position']
            if with_velocity:
                values[1, taken] = mine['velocity']
            if with_effort:
                values[2, taken] = mine['effort']
            read[taken] = True
    steps = np.zeros(count, dtype=np.int64)
    first_refused = count
    for i in np.flatnonzero(~read).tolist():  # another tool's encoding, or not a loop message
        try:
            sample = decode_loop_sample(messages[i], rate_hz)
        except ContractError:
            first_refused = i
            break
        steps[i] = sample.step
        values[:, i] = sample.position, sample.velocity, sample.effort
    ours = np.flatnonzero(read[:first_refused])
    try:
        steps[ours] = stamps_ns_to_steps(stamps[ours], rate_hz)
    except MessageError as err:
        first_refused = min(first_refused, int(ours[err.index]))
    if first_refused < count:
        try:
            decode_loop_sample(messages[first_refused], rate_hz)
        except ContractError as err:
            raise MessageError(str(err), index=first_refused) from None
    return LoopSeries(step=steps, position=values[0], velocity=values[1], effort=values[2])


def _read_joint_state(
    data: bytes,
) -> tuple[int, int, list[str], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """A ``JointState``'s stamp, names and fields from its CDR bytes (any valid encoding).

    Raises:
        ContractError: Not little-endian CDR, or truncated.

    """
    if data[:2] != CDR_LE[:2]:
        msg = f'loop message is not little-endian CDR (header {bytes(data[:4])!r})'
        raise ContractError(msg)
    buf = memoryview(data)[4:]
    try:
        sec, nanosec = _STAMP.unpack_from(buf, 0)
        offset = 8
        (length,) = _U32.unpack_from(buf, offset)
        offset += 4 + length  # frame_id
        offset += _pad(offset, 4)
        (count,) = _U32.unpack_from(buf, offset)
        offset += 4
        names = []
        for _ in range(count):
            offset += _pad(offset, 4)
            (length,) = _U32.unpack_from(buf, offset)
            offset += 4
            names.append(bytes(buf[offset : offset + length - 1]).decode('utf-8'))
            offset += length
        fields = []
        for _ in range(3):  # position, velocity, effort
            offset += _pad(offset, 4)
            (count,) = _U32.unpack_from(buf, offset)
            offset += 4
            if count:
                offset += _pad(offset, 8)
            fields.append(struct.unpack_from(f'<{count}d', buf, offset))
            offset += 8 * count
    except (struct.error, UnicodeDecodeError) as err:
        msg = f'loop message is not a valid JointState encoding ({err})'
        raise ContractError(msg) from None
    position, velocity, effort = fields
    return sec, nanosec, names, position, velocity, effort


@lru_cache(maxsize=16)
def _channel_layout(
    names: tuple[str, ...], with_velocity: bool, with_effort: bool
) -> tuple[struct.Struct, tuple[object, ...]]:
    """The ``struct`` of a channel message with these joints and fields, and its name values."""
    fmt = ['<iI', 'I', 'x', 'xxxI']  # stamp; frame_id: length 1, the NUL; name count at 16
    offset = 20
    prefix: list[object] = [1, len(names)]
    for name in names:
        encoded = name.encode('utf-8') + b'\x00'
        pad = _pad(offset, 4)
        fmt.append('x' * pad + f'I{len(encoded)}s')
        offset += pad + 4 + len(encoded)
        prefix += [len(encoded), encoded]
    for present in (True, with_velocity, with_effort):
        pad = _pad(offset, 4)
        fmt.append('x' * pad + 'I')
        offset += pad + 4
        if present:
            pad = _pad(offset, 8)
            fmt.append('x' * pad + f'{len(names)}d')
            offset += pad + 8 * len(names)
    return struct.Struct(''.join(fmt)), tuple(prefix)


def encode_channel_sample(sample: ChannelSample, rate_hz: float) -> bytes:
    """The CDR bytes of the ``JointState`` for a multi-channel ``sample``.

    Raises:
        ContractError: Negative step or invalid rate.

    """
    sec, nanosec = split_stamp(step_to_stamp_ns(sample.step, rate_hz))
    n = len(sample.names)
    layout, prefix = _channel_layout(sample.names, bool(sample.velocity), bool(sample.effort))
    values: list[object] = [sec, nanosec, *prefix, n, *sample.position]
    for field_values in (sample.velocity, sample.effort):
        values += [n, *field_values] if field_values else [0]
    return CDR_LE + layout.pack(*values)


def decode_channel_sample(data: bytes, rate_hz: float) -> ChannelSample:
    """Read a multi-channel loop message from its CDR bytes (any valid ``JointState`` encoding).

    Raises:
        ContractError: Not little-endian CDR, truncated, joints unnamed or repeated, a field
            whose length is not the joints', or a stamp off the loop grid.

    """
    sec, nanosec, names, position, velocity, effort = _read_joint_state(data)
    return channel_sample_of(
        names=names,
        sec=sec,
        nanosec=nanosec,
        position=position,
        velocity=velocity,
        effort=effort,
        rate_hz=rate_hz,
    )


def decode_string(data: bytes) -> str:
    """The text of a ``std_msgs/msg/String`` from its CDR bytes (little or big endian).

    Raises:
        ContractError: Not CDR, or cut short.

    """
    if len(data) < 8 or data[:1] != b'\x00' or data[1:2] not in (b'\x00', b'\x01'):
        msg = f'string message is not CDR (header {bytes(data[:4])!r})'
        raise ContractError(msg)
    order = '<' if data[1:2] == b'\x01' else '>'
    (length,) = struct.unpack_from(f'{order}I', data, 4)
    if length < 1 or len(data) < 8 + length:
        msg = f'string message cut short: {len(data)} bytes for a string of {length}'
        raise ContractError(msg)
    return bytes(data[8 : 8 + length - 1]).decode('utf-8')
