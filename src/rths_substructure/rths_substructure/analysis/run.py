"""Offline analysis of a recorded run: delay (Eq. 17), RMS errors (Eqs. 18-19), step audit.

Reads a rosbag2 folder written by the recorder (MCAP or sqlite3) with ``rosbags``, puts every
loop topic back on the step grid (from the stamps), splits the run into segments at the
compensator changes, and reports per segment the delay averaged over the input's band, the
fitted-line delay, the relative RMS error and the lost and duplicated steps; for an RTHS
(structure mode) also the RTHS error of Eq. 19, the measured interface displacement against the
reference simulation's (recorded on ``/rths/reference``). A run that ended early (aborted,
interrupted, a node killed) is analysed up to its last measured step.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, cast

import numpy as np
from rosbags.highlevel import AnyReader

from rths_msgs_py.contract import (
    LOOP_TOPICS,
    TOPIC_ADAPTATION,
    TOPIC_COMMAND,
    TOPIC_COMPENSATOR_STATE,
    TOPIC_DESIRED,
    TOPIC_FLOORS,
    TOPIC_MEASURED,
    TOPIC_NODE_STATE,
    TOPIC_REFERENCE,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    TOPIC_TYPES,
    ContractError,
    FloorsSample,
    LoopSeries,
    StepAudit,
    decode_status,
    describe_run,
)
from rths_msgs_py.errors import RthsError
from rths_msgs_py.runtime.ros import from_floors_state
from rths_msgs_py.runtime.wire import decode_loop_sample
from rths_msgs_py.sampling import (
    Sampling,
    SamplingError,
    check_sampling,
    convert_measured,
    recorded_sampling,
)
from rths_substructure.analysis.results import (
    CommandNoise,
    RunAnalysis,
    RunTiming,
    SegmentAnalysis,
    SegmentSignals,
    TrackingMetrics,
    evaluate_metrics,
    registered_metrics,
)
from rths_substructure.analysis.vrths_criteria import (
    VrthsCriteria,
    VrthsCriteriaError,
    vrths_criteria,
)
from rths_substructure.dynamics.signals import occupied_band
from rths_substructure.recording.bag import TYPESTORE, StringMessage
from rths_substructure.recording.lab_data import LabRecording
from rths_substructure.timing import latency_summary


class AnalysisError(RthsError, ValueError):
    """A bag that cannot be analysed (missing, not an rths run)."""


@dataclass(frozen=True, kw_only=True)
class RecordedRun:
    """A run read back from its bag."""

    path: Path
    run_info: dict[str, Any]
    run_states: list[dict[str, Any]]
    compensator_states: list[dict[str, Any]]
    series: dict[str, LoopSeries]
    audits: dict[str, StepAudit]
    steps_run: int
    sent_ns: dict[str, np.ndarray] = field(default_factory=dict)
    storage_note: str = ''
    floors: list[FloorsSample] = field(default_factory=list, repr=False)
    node_states: list[dict[str, Any]] = field(default_factory=list)
    adaptations: list[dict[str, Any]] = field(default_factory=list)

    @property
    def plant(self) -> str:
        """The actuator simulator's plant, as its readiness announced it ('' if not recorded)."""
        return next(
            (
                str(state['plant'])
                for state in self.node_states
                if state.get('node') == 'actuator_sim' and 'plant' in state
            ),
            '',
        )

    @property
    def realtime(self) -> dict[str, Any]:
        """The scheduling each loop node's thread had, by node.

        From the readiness messages and the substructure's run description; empty for a run
        recorded before rths reported it.
        """
        found = {
            str(state['node']): state['realtime']
            for state in self.node_states
            if isinstance(state.get('realtime'), dict)
        }
        if isinstance(self.run_info.get('realtime'), dict):
            found['substructure'] = self.run_info['realtime']
        return dict(sorted(found.items()))

    def floors_on_grid(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Numerical and reference floor displacements, ``(steps_run, n)`` each.

        ``nan`` where a step is missing; ``None`` when the run has no ``/rths/floors`` (not
        partitioned mode).
        """
        if not self.floors:
            return None
        n = len(self.floors[0].numerical)
        numerical = np.full((self.steps_run, n), np.nan)
        reference = np.full((self.steps_run, n), np.nan)
        for sample in reversed(self.floors):  # a duplicated step keeps its first arrival
            if 0 <= sample.step < self.steps_run and len(sample.numerical) == n:
                numerical[sample.step] = sample.numerical
                reference[sample.step] = sample.reference
        return numerical, reference

    def sent_on_grid(self, topic: str) -> np.ndarray:
        """When each step's message on ``topic`` was sent (the bag's time, s; ``nan`` if never)."""
        out = np.full(self.steps_run, np.nan)
        steps = self.series[topic].step
        ok = (steps >= 0) & (steps < self.steps_run)
        out[steps[ok]] = self.sent_ns[topic][ok] * 1e-9
        return out

    @property
    def rate_hz(self) -> float:
        """The loop rate."""
        return float(self.run_info['rate_hz'])

    @property
    def outcome(self) -> str:
        """``finished``, ``aborted`` (with the reason), or ``interrupted`` (no end recorded)."""
        ends = [s for s in self.run_states if s.get('state') in ('finished', 'aborted')]
        if not ends:
            return 'interrupted'
        end = ends[-1]
        return end['state'] if end['state'] == 'finished' else f'aborted: {end.get("reason")}'


def _bag_records(path: Path) -> Iterator[tuple[str, int, bytes]]:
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


def _salvage_mcap(path: Path, error: str = '') -> tuple[list[tuple[str, int, bytes]], str] | None:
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
        raise AnalysisError(msg)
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


def _salvage_sqlite3(path: Path) -> tuple[list[tuple[str, int, bytes]], str] | None:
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
            raise AnalysisError(msg) from None
        finally:
            conn.close()
    out = [(topic, int(stamp), bytes(data)) for topic, stamp, data in rows if topic in TOPIC_TYPES]
    note = f'{files[0].name} has no metadata (its recorder was killed): {len(out)} committed'
    return out, f'{note} messages read, up to the last commit'


def _run_info_fields(info: dict[str, Any]) -> float:
    """Check the run description's fields the analysis reads; the loop's rate.

    Raises:
        ValueError: A field is missing or not what it must be (named).

    """

    def bad(field: str, must: str) -> ValueError:
        shown = repr(info[field]) if field in info else 'missing'
        return ValueError(f'{TOPIC_RUN_INFO}: {field} must be {must} ({shown})')

    def number(value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise TypeError
        return float(value)

    try:
        rate = number(info['rate_hz'])
        if not (np.isfinite(rate) and rate > 0):
            raise TypeError
    except (KeyError, TypeError, OverflowError):
        raise bad('rate_hz', 'a positive number') from None
    steps = info.get('steps')
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise bad('steps', 'a whole number of steps')
    try:
        low, high = (number(f) for f in info['band_hz'])
        if not 0 <= low < high:
            raise TypeError
    except (KeyError, TypeError, ValueError, OverflowError):
        raise bad('band_hz', 'a band [low, high] in Hz') from None
    if not isinstance(info.get('signal', {}), dict):
        raise bad('signal', 'a mapping')
    return rate


class _Collected:
    """What :func:`read_run` keeps of a bag's messages as it reads them, message by message.

    A loop message is five numbers (decoded from its CDR at once, into typed arrays), so the
    memory of a long run's analysis is that of its arrays, not of a message object per step.
    Loop messages before the run's description (which gives the rate their stamps need) are
    kept as bytes until it comes.
    """

    def __init__(self) -> None:
        from array import array

        self.status: dict[str, list[dict[str, Any]]] = {
            TOPIC_RUN_INFO: [],
            TOPIC_RUN_STATE: [],
            TOPIC_COMPENSATOR_STATE: [],
            TOPIC_ADAPTATION: [],
            TOPIC_NODE_STATE: [],
        }
        self.columns: dict[str, tuple[array[Any], ...]] = {
            topic: tuple(array(code) for code in 'qdddq')  # step, x, v, f, time sent
            for topic in (*LOOP_TOPICS, TOPIC_REFERENCE)
        }
        self.floors: list[FloorsSample] = []
        self.rate: float | None = None
        self.count = 0
        self.others = 0
        self._early: list[tuple[str, int, bytes]] = []

    def add(self, topic: str, stamp: int, raw: bytes) -> None:
        """Take one message (``ContractError`` or ``ValueError``: it is malformed)."""
        self.count += 1
        if topic in self.status:
            text = cast(StringMessage, TYPESTORE.deserialize_cdr(raw, TOPIC_TYPES[topic])).data
            try:
                self.status[topic].append(decode_status(text))
            except ContractError as err:
                msg = f'{topic} at {stamp} ns: {err}'
                raise ContractError(msg) from None
            if topic == TOPIC_RUN_INFO and self.rate is None:
                self.rate = _run_info_fields(self.status[topic][0])
                early, self._early = self._early, []
                for message in early:
                    self.add(*message)
                self.count -= len(early)
        elif topic in self.columns or topic == TOPIC_FLOORS:
            if self.rate is None:
                self._early.append((topic, stamp, raw))
                return
            try:
                if topic == TOPIC_FLOORS:
                    state = TYPESTORE.deserialize_cdr(raw, TOPIC_TYPES[topic])
                    self.floors.append(from_floors_state(state, self.rate))
                    return
                sample = decode_loop_sample(raw, self.rate)
            except ContractError as err:
                msg = f'{topic} at {stamp} ns: {err}'
                raise ContractError(msg) from None
            step, x, v, f, sent = self.columns[topic]
            step.append(sample.step)
            x.append(sample.position)
            v.append(sample.velocity)
            f.append(sample.effort)
            sent.append(stamp)
        elif topic not in TOPIC_TYPES:  # a topic of another tool (rths topics not read here)
            self.others += 1

    def series(self, topic: str) -> LoopSeries:
        """The topic's messages as arrays, in arrival order."""
        step, x, v, f, _ = (np.frombuffer(c, dtype=c.typecode) for c in self.columns[topic])
        return LoopSeries(step=step.astype(np.int64), position=x, velocity=v, effort=f)

    def sent_ns(self, topic: str) -> np.ndarray:
        """When each of the topic's messages was sent (ns), in arrival order."""
        return np.frombuffer(self.columns[topic][4], dtype=np.int64)


def _collect(
    path: Path, records: Iterator[tuple[str, int, bytes]], *, salvage: bool = False
) -> tuple[_Collected, str]:
    """Read ``records`` into a :class:`_Collected`, and a note.

    A malformed message is refused, named; in a bag being salvaged (``salvage``) the reading
    stops there instead, keeping what came before, and the note says where.
    """
    collected = _Collected()
    for topic, stamp, raw in records:  # a damaged bag raises here (its reader's error)
        try:
            collected.add(topic, stamp, raw)
        except (ContractError, SamplingError, ValueError, OverflowError) as err:
            problem = str(err)
        except Exception as err:  # the CDR of a message itself (rosbags' deserializer)
            problem = f'{topic} at {stamp} ns: cannot decode ({type(err).__name__}: {err})'
        else:
            continue
        if not salvage or not collected.status[TOPIC_RUN_INFO]:
            msg = f'{path}: {problem}'
            raise AnalysisError(msg) from None
        return collected, f'read up to a message it could not decode ({problem})'
    return collected, ''


def read_run(path: Path) -> RecordedRun:
    """Read a bag folder written by the rths recorder (message by message, in bounded memory).

    Raises:
        AnalysisError: No bag there, no run description in it, or a malformed message.

    """
    if not (path / 'metadata.yaml').is_file() and not any(
        any(path.glob(pattern)) for pattern in ('*.mcap', '*.db3')
    ):
        msg = f'{path}: not a rosbag2 folder'
        raise AnalysisError(msg)
    note = ''
    try:
        collected, _ = _collect(path, _bag_records(path))
    except AnalysisError:  # a malformed message in a bag that reads: kept up to it, said
        collected, stopped = _collect(path, _bag_records(path), salvage=True)
        note = f'the bag is damaged: {stopped}'
    except Exception as err:  # rosbags raises several unrelated types for damaged bags
        salvaged = _salvage_mcap(path, f'{type(err).__name__}: {err}') or _salvage_sqlite3(path)
        if salvaged is None:
            msg = f'{path}: cannot read the bag ({type(err).__name__}: {err})'
            raise AnalysisError(msg) from None
        records, note = salvaged
        collected, stopped = _collect(path, iter(records), salvage=True)
        note = f'{note}; {stopped}' if stopped else note
        del records
    status = collected.status
    if not status[TOPIC_RUN_INFO]:
        if collected.count and collected.others == collected.count:
            msg = (
                f'{path}: not an rths bag (no /rths topics); to read a bag of another tool, '
                'name its topics with --desired and --measured'
            )
            raise AnalysisError(msg)
        if note:  # a damaged or cut file: what could be read holds no run description
            msg = f'{path}: no /rths/run_info could be read: {note}'
            raise AnalysisError(msg)
        msg = f'{path}: no /rths/run_info in the bag (the run never started)'
        raise AnalysisError(msg)
    runs = {json.dumps(i, sort_keys=True): i for i in status[TOPIC_RUN_INFO]}  # sent once a run
    if len(runs) > 1:
        named = '; '.join(describe_run(i) for i in runs.values())
        msg = (
            f'{path}: the bag holds {len(runs)} runs ({named}): another run shared the ROS 2 '
            'domain, and their loop messages cannot be told apart; run each on a domain of '
            'its own'
        )
        raise AnalysisError(msg)
    info = status[TOPIC_RUN_INFO][-1]
    try:
        recorded_sampling(info)
        _run_info_fields(info)
    except (SamplingError, ValueError) as err:
        msg = f'{path}: {err}'
        raise AnalysisError(msg) from None
    series = {
        topic: collected.series(topic)
        for topic in collected.columns
        if topic in LOOP_TOPICS or collected.columns[topic][0]
    }
    ends = [s for s in status[TOPIC_RUN_STATE] if s.get('state') in ('finished', 'aborted')]
    if ends:
        steps_run = int(ends[-1]['step'])
    else:  # interrupted: the steps that reached the bag on every loop topic
        steps_run = min(
            int(series[t].step.max()) + 1 if series[t].step.size else 0 for t in LOOP_TOPICS
        )
    audits = {t: StepAudit.of(series[t].step, expected=steps_run) for t in LOOP_TOPICS}
    return RecordedRun(
        path=path,
        run_info=info,
        run_states=status[TOPIC_RUN_STATE],
        compensator_states=status[TOPIC_COMPENSATOR_STATE],
        series=series,
        audits=audits,
        steps_run=steps_run,
        sent_ns={t: collected.sent_ns(t) for t in collected.columns},
        storage_note=note,
        floors=collected.floors,
        node_states=status[TOPIC_NODE_STATE],
        adaptations=status[TOPIC_ADAPTATION],
    )


POWER_BAND_FRACTION = 0.99
"""A lab recording's default band: from 0 to where this fraction of the desired's power lies."""


def power_band_hz(desired: np.ndarray, *, rate_hz: float) -> tuple[float, float]:
    """``(0, f)`` with ``f`` where :data:`POWER_BAND_FRACTION` of the desired's power lies.

    The signal's occupied band (:func:`~rths_substructure.dynamics.signals.occupied_band`)
    rounded up to 0.5 Hz: the band a lab recording is judged over when none is given.
    """
    if np.ptp(desired) == 0:
        msg = 'the desired displacement is constant: give --band'
        raise AnalysisError(msg)
    edge = occupied_band(desired, rate_hz, fraction=POWER_BAND_FRACTION)[1]
    return 0.0, min(rate_hz / 2, float(np.ceil(max(edge, 0.5) * 2) / 2))


def run_from_recording(
    recording: LabRecording,
    *,
    band_hz: tuple[float, float] | None = None,
    sampling: Sampling = 'tick',
) -> RecordedRun:
    """A lab's recording as a :class:`RecordedRun`, so that it is analysed as a bag is.

    One segment (compensator ``lab recording``), every step present; without a command column
    the run has no command topic and its segment no command noise.

    Args:
        recording: The series read by :func:`~rths_substructure.recording.lab_data.read_recording`.
        band_hz: The band the delay and RMS error are judged over (default: :func:`power_band_hz`).
        sampling: The convention the lab recorded in (a lab controller's is ``tick``).

    """
    n = recording.steps
    band = band_hz or power_band_hz(recording.desired, rate_hz=recording.rate_hz)
    if not 0 <= band[0] < band[1] <= recording.rate_hz / 2:
        msg = (
            f'--band: must be 0 <= low < high <= Nyquist ({recording.rate_hz / 2:g} Hz), got {band}'
        )
        raise AnalysisError(msg)
    step = np.arange(n, dtype=np.int64)
    empty = np.full(n, np.nan)

    def series(values: np.ndarray) -> LoopSeries:
        return LoopSeries(step=step, position=values, velocity=empty, effort=empty)

    loops = {TOPIC_DESIRED: series(recording.desired), TOPIC_MEASURED: series(recording.measured)}
    if recording.command is not None:
        loops[TOPIC_COMMAND] = series(recording.command)
    info = {
        'mode': 'lab recording',
        'source': str(recording.path),
        'rate_hz': recording.rate_hz,
        'steps': n,
        'band_hz': [float(band[0]), float(band[1])],
        'sampling': check_sampling(sampling),
        'notes': list(recording.notes),
    }
    return RecordedRun(
        path=recording.path,
        run_info=info,
        run_states=[{'state': 'finished', 'step': n}],
        compensator_states=[{'type': 'lab recording', 'step': 0}],
        series=loops,
        audits={t: StepAudit.of(step, expected=n) for t in loops},
        steps_run=n,
        sent_ns={t: np.full(n, np.nan) for t in loops},
        storage_note='; '.join(recording.notes),
    )


@dataclass(frozen=True, kw_only=True)
class Segment:
    """Steps ``start..stop-1`` of a run, under one compensator (``fc_hz``: its design's cut-off)."""

    start: int
    stop: int
    compensator: str
    fc_hz: float | None = None


def _fc_of(state: dict[str, Any]) -> float | None:
    """The cut-off of a compensator state's design, if it has one."""
    value = state.get('fc_hz')
    return float(value) if isinstance(value, (int, float)) and value > 0 else None


def split_segments(run: RecordedRun) -> tuple[Segment, ...]:
    """The run split at its compensator changes (``/rths/compensator/state``), in order.

    The first segment starts at step 0 whatever the first state's step; a change at or after
    the last step run, or two changes at one step, leave no empty segment. An adaptive FIR's
    redesign (``retune_update``) is not a change: its run is one segment.
    """
    changes = sorted(
        (
            (int(s.get('step', 0)), str(s.get('type', 'unknown')), _fc_of(s))
            for s in run.compensator_states
            if 'retune_update' not in s
        ),
        key=lambda c: c[0],
    ) or [(0, 'unknown', None)]
    changes[0] = (0, *changes[0][1:])
    bounds = []
    for i, (start, kind, fc) in enumerate(changes):
        stop = changes[i + 1][0] if i + 1 < len(changes) else run.steps_run
        if stop > start:
            bounds.append(
                Segment(start=start, stop=min(stop, run.steps_run), compensator=kind, fc_hz=fc)
            )
    return tuple(bounds)


def tracking_metrics(
    desired: np.ndarray,
    measured: np.ndarray,
    *,
    rate_hz: float,
    band_hz: tuple[float, float],
    reference: np.ndarray | None = None,
) -> TrackingMetrics:
    """The registered metrics: delay (Eq. 17, mean and fitted-line), RMS errors (Eqs. 18-19).

    Used on a recorded run's segments and on an in-process run alike. Steps missing from the
    record (``nan``) are left out of the RMS errors; the delay then is not estimated.

    Returns:
        Every registered metric (the RTHS error only with a reference); ``None`` where not
        estimated, with the first reason in ``note``.

    """
    return evaluate_metrics(
        SegmentSignals.of(desired, measured, rate_hz=rate_hz, band_hz=band_hz, reference=reference)
    )


def analyze_run(run: RecordedRun, *, sampling: Sampling | None = None) -> RunAnalysis:
    """The analysis of a recorded run (its :meth:`~RunAnalysis.as_json` is ``analysis.json``).

    Args:
        run: The run read back from its bag.
        sampling: The convention to report the metrics in (:mod:`rths_msgs_py.sampling`); by
            default the one the run was recorded in. The other shifts the measured series one
            step against the desired.

    """
    n = run.steps_run
    recorded = recorded_sampling(run.run_info)
    wanted = recorded if sampling is None else check_sampling(sampling)
    grid = {topic: s.on_grid(n) for topic, s in run.series.items()}
    desired = grid[TOPIC_DESIRED].position
    command = grid[TOPIC_COMMAND].position if TOPIC_COMMAND in grid else None  # a lab file's
    measured = convert_measured(grid[TOPIC_MEASURED].position, recorded=recorded, wanted=wanted)
    reference = grid[TOPIC_REFERENCE].position if TOPIC_REFERENCE in grid else None
    band = (float(run.run_info['band_hz'][0]), float(run.run_info['band_hz'][1]))
    # loop latency from the bag: measurement k sent after desired k (source timestamps)
    latency = run.sent_on_grid(TOPIC_MEASURED) - run.sent_on_grid(TOPIC_DESIRED)
    paced = run.run_info.get('pacing') == 'realtime'  # lock-step: no clock, no deadlines
    segments = []
    # a tick record read at the end of the hold has no measurement for its last step
    measured_steps = n - 1 if (recorded, wanted) == ('tick', 'end_of_hold') else n
    for seg in split_segments(run):
        start, stop = seg.start, seg.stop
        sl = slice(start, stop)
        judged = slice(start, max(start, min(stop, measured_steps)))
        audits = [
            StepAudit.of(steps[(steps >= start) & (steps < stop)] - start, expected=stop - start)
            for steps in (run.series[t].step for t in LOOP_TOPICS if t in run.series)
        ]
        timing = latency_summary(latency[sl], period_s=1.0 / run.rate_hz)
        segments.append(
            SegmentAnalysis(
                compensator=seg.compensator,
                start_step=start,
                steps=stop - start,
                lost_steps=max(a.lost for a in audits),
                duplicated_steps=max(a.duplicated for a in audits),
                band_hz=band,
                metrics=tracking_metrics(
                    desired[judged],
                    measured[judged],
                    rate_hz=run.rate_hz,
                    band_hz=band,
                    reference=None if reference is None else reference[judged],
                ),
                latency=timing if paced else replace(timing, deadline_misses=None),
                command_noise=None
                if command is None
                else CommandNoise.of(
                    command[sl],
                    desired[sl],
                    rate_hz=run.rate_hz,
                    above_hz=seg.fc_hz if seg.fc_hz is not None else band[1],
                ),
            )
        )
    timing_payload = next((s['timing'] for s in reversed(run.run_states) if 'timing' in s), None)
    benchmark, benchmark_note = benchmark_criteria(run)
    return RunAnalysis(
        bag=run.path,
        outcome=run.outcome,
        rate_hz=run.rate_hz,
        steps_planned=int(run.run_info['steps']),
        steps_run=n,
        signal=run.run_info.get('signal', {}),
        plant=run.plant,
        topics=dict(run.audits),
        segments=tuple(segments),
        timing=None if timing_payload is None else RunTiming.from_payload(timing_payload),
        realtime=run.realtime,
        adaptation=[{k: v for k, v in a.items() if k != 'model'} for a in run.adaptations],
        bag_note=run.storage_note,
        benchmark=benchmark,
        benchmark_note=benchmark_note,
        sampling=wanted,
        recorded_sampling=recorded,
    )


def benchmark_criteria(run: RecordedRun) -> tuple[VrthsCriteria | None, str]:
    """J1-J9 of a partitioned-mode run (the vRTHS benchmark's criteria).

    With the benchmark's timing: the measurement at each tick (:mod:`rths_msgs_py.sampling`),
    whatever convention the run was recorded in.

    Returns:
        The criteria over the steps run (``None`` without ``/rths/floors``, or when a step is
        missing or the run is too short: the reason is the note).

    """
    floors = run.floors_on_grid()
    if floors is None:
        return None, ''
    numerical, reference = floors
    n = run.steps_run
    desired = run.series[TOPIC_DESIRED].on_grid(n).position
    measured = convert_measured(
        run.series[TOPIC_MEASURED].on_grid(n).position,
        recorded=recorded_sampling(run.run_info),
        wanted='tick',
    )
    try:
        criteria = vrths_criteria(
            target=desired,
            measured=measured,
            reference=reference,
            floors=numerical,
            rate_hz=run.rate_hz,
        )
    except VrthsCriteriaError as err:
        return None, f'no J1-J9: {err}'
    return criteria, ''


def loop_arrays(run: RecordedRun) -> dict[str, np.ndarray]:
    """The run's signals on the step grid.

    Desired, command, displacement, velocity, force, and in structure mode the reference's
    displacement and force; ``nan`` where the run has no such series (a lab recording without
    a command).
    """
    n = run.steps_run
    desired = run.series[TOPIC_DESIRED].on_grid(n)
    measured = run.series[TOPIC_MEASURED].on_grid(n)
    command = run.series[TOPIC_COMMAND].on_grid(n).position if TOPIC_COMMAND in run.series else None
    out = {
        'desired': desired.position,
        'command': np.full(n, np.nan) if command is None else command,
        'displacement': measured.position,
        'velocity': measured.velocity,
        'force': measured.effort,
    }
    if TOPIC_REFERENCE in run.series:
        reference = run.series[TOPIC_REFERENCE].on_grid(n)
        out['reference_displacement'] = reference.position
        out['reference_force'] = reference.effort
    return out


def format_table(analysis: RunAnalysis) -> str:
    """A plain-text table of the segments, a column per registered metric."""
    metrics = registered_metrics()
    head = f'{"compensator":<14}{"steps":>8}{"lost":>6}{"dup":>5}{"band Hz":>11}' + ''.join(
        f'{m.header:>{m.width}}' for m in metrics
    )
    sampling = (
        analysis.sampling
        if analysis.sampling == analysis.recorded_sampling
        else f'{analysis.sampling} (recorded {analysis.recorded_sampling})'
    )
    lines = [
        f'{analysis.bag}: {analysis.outcome}, {analysis.steps_run}/{analysis.steps_planned} steps'
        + (
            f' ({analysis.steps_missing} of them missing from the bag)'
            if analysis.steps_missing
            else ''
        )
        + f', sampling {sampling}',
        *([f'note: {analysis.bag_note}'] if analysis.bag_note else []),
        head,
    ]
    for s in analysis.segments:
        band = f'{s.band_hz[0]:.3g}-{s.band_hz[1]:.3g}'
        lines.append(
            f'{s.compensator:<14}{s.steps:>8}{s.lost_steps:>6}{s.duplicated_steps:>5}{band:>11}'
            + ''.join(m.cell(s.metrics.value(m.key)) for m in metrics)
        )
        if s.metrics.note:
            lines.append(f'  note: {s.metrics.note}')
        noise = s.command_noise
        if noise is not None and noise.command_rms_m is not None:
            ratio = 'no desired content there' if noise.ratio is None else f'{noise.ratio:.4g}'
            lines.append(
                f'  command above {noise.above_hz:g} Hz: {1e6 * noise.command_rms_m:.4g} um rms '
                f"(desired's {1e6 * (noise.desired_rms_m or 0.0):.4g} um; ratio {ratio})"
            )
    timing = analysis.timing
    if timing and timing.latency.latency_p50_ms is not None:
        t = timing.latency
        lines.append(
            f'loop timing ({timing.pacing}, measured by the substructure): latency p50 '
            f'{t.latency_p50_ms:.3f} ms, p99 {t.latency_p99_ms:.3f} ms, '
            f'p99.9 {t.latency_p999_ms:.3f} ms, max {t.latency_max_ms:.3f} ms; '
            + (
                'not paced, no deadlines'
                if t.deadline_misses is None
                else f'{t.deadline_misses} deadline misses'
            )
        )
    if analysis.benchmark is not None:
        j = analysis.benchmark.as_json()
        lines.append(
            'vRTHS criteria: '
            + ', '.join(
                f'{k.split("_")[0].upper()} {v:.1f} ms'
                if k == 'j1_ms'
                else f'{k[:2].upper()} {v:.2f} %'
                for k, v in j.items()
            )
        )
    elif analysis.benchmark_note:
        lines.append(f'vRTHS criteria: {analysis.benchmark_note}')
    return '\n'.join(lines)
