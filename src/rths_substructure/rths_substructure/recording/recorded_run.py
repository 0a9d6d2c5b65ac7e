"""A recorded run read back from its bag: every loop topic on the step grid, the run's states.

:func:`read_run` reads a rosbag2 folder the recorder wrote (MCAP or sqlite3; a damaged or cut
one through :mod:`~rths_substructure.recording.salvage`), checks its run description
(``/rths/run_info``: one run, the fields the analysis reads) and returns a
:class:`RecordedRun`, in bounded memory (the loop messages decoded in batches into column
arrays).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from rths_msgs_py.contract import (
    LOOP_TOPICS,
    TOPIC_ADAPTATION,
    TOPIC_COMMAND,
    TOPIC_COMPENSATOR_STATE,
    TOPIC_DESIRED,
    TOPIC_FLOORS,
    TOPIC_MEASURED,
    TOPIC_NODE_STATE,
    TOPIC_RECORDS,
    TOPIC_REFERENCE,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    TOPIC_TYPES,
    ChannelSeries,
    ContractError,
    FloorsSample,
    LoopSeries,
    MessageError,
    RecordsSample,
    StepAudit,
    decode_status,
    describe_run,
    floors_sample_of,
    records_sample_of,
)
from rths_msgs_py.files import mapping_field, number_field, whole_number_field
from rths_msgs_py.runtime.wire import (
    decode_channel_sample,
    decode_loop_sample,
    decode_loop_samples,
)
from rths_msgs_py.sampling import SamplingError, recorded_sampling
from rths_substructure.recording.bag import TYPESTORE, StringMessage
from rths_substructure.recording.salvage import (
    BagReadError,
    bag_records,
    salvage_mcap,
    salvage_sqlite3,
)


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
    records: list[RecordsSample] = field(default_factory=list, repr=False)
    node_states: list[dict[str, Any]] = field(default_factory=list)
    adaptations: list[dict[str, Any]] = field(default_factory=list)
    channels: dict[str, ChannelSeries] = field(default_factory=dict, repr=False)
    """A multi-actuator run's loop topics and ``/rths/floors`` (:class:`ChannelSeries`); empty
    for a single-actuator run, whose loop topics are in :attr:`series`."""

    @property
    def multi_axial(self) -> bool:
        """Whether the run is a multi-actuator one (the maRTHS benchmark's ``marths`` mode)."""
        return self.run_info.get('mode') == MULTI_AXIAL_MODE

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

    def records_on_grid(self) -> dict[str, np.ndarray]:
        """Each recorded response of the numerical substructure per step (``nan``: missing).

        Empty when the run has no ``/rths/substructure/records`` (a model that records none).
        """
        out: dict[str, np.ndarray] = {}
        for sample in reversed(self.records):  # a duplicated step keeps its first arrival
            if 0 <= sample.step < self.steps_run:
                for name, value in sample.values.items():
                    out.setdefault(name, np.full(self.steps_run, np.nan))[sample.step] = value
        return dict(sorted(out.items()))

    def sent_on_grid(self, topic: str) -> np.ndarray:
        """When each step's message on ``topic`` was sent (the bag's time, s; ``nan`` if never)."""
        out = np.full(self.steps_run, np.nan)
        steps = self.channels[topic].step if topic in self.channels else self.series[topic].step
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


DECODE_BATCH = 4096
"""Loop messages of a topic decoded at once (:class:`_Collected`): few enough that their bytes
weigh little beside the run's arrays."""

MULTI_AXIAL_MODE = 'marths'
"""The substructure's mode whose loop messages carry a joint per actuator."""


class _ChannelColumns:
    """One topic's channel messages, column by column (the joints fixed by the first)."""

    def __init__(self, names: tuple[str, ...]) -> None:
        from array import array

        self.names = names
        self.step: array[int] = array('q')
        self.sent: array[int] = array('q')
        self.position = [array('d') for _ in names]
        self.effort = [array('d') for _ in names]

    def add(self, raw: bytes, stamp: int, rate_hz: float) -> None:
        sample = decode_channel_sample(raw, rate_hz)
        if sample.names != self.names:
            msg = f'joints {list(sample.names)} where the topic had {list(self.names)}'
            raise ContractError(msg)
        self.step.append(sample.step)
        self.sent.append(stamp)
        effort = sample.effort or (math.nan,) * len(self.names)
        for column, value in zip(self.position, sample.position, strict=True):
            column.append(value)
        for column, value in zip(self.effort, effort, strict=True):
            column.append(value)

    def sent_ns(self) -> np.ndarray:
        """When each message was sent (ns), in arrival order."""
        return np.frombuffer(self.sent, dtype=np.int64).copy()

    def series(self) -> ChannelSeries:
        def stacked(columns: list[Any]) -> np.ndarray:
            return np.column_stack([np.frombuffer(c, dtype=np.float64) for c in columns])

        return ChannelSeries(
            names=self.names,
            step=np.frombuffer(self.step, dtype=np.int64).copy(),
            position=stacked(self.position),
            effort=stacked(self.effort),
        )


def _run_info_fields(info: dict[str, Any]) -> float:
    """Check the run description's fields the analysis reads; the loop's rate.

    Raises:
        ValueError: A field is missing or not what it must be (named).

    """
    fields: dict[str, Any] = {'where': TOPIC_RUN_INFO, 'error': ValueError}
    rate = number_field(info, 'rate_hz', minimum=0, above=True, **fields)
    whole_number_field(info, 'steps', **fields)
    band = info.get('band_hz')
    if not (
        isinstance(band, list | tuple)
        and len(band) == 2
        and all(not isinstance(f, bool) and isinstance(f, int | float) for f in band)
        and 0 <= band[0] < band[1] < math.inf
    ):
        msg = f'{TOPIC_RUN_INFO}.band_hz: must be a band [low, high] in Hz, got {band!r}'
        raise ValueError(msg)
    if 'signal' in info:
        mapping_field(info, 'signal', empty=True, **fields)
    return rate


class _Collected:
    """What :func:`read_run` keeps of a bag's messages as it reads them.

    A loop message is five numbers, decoded from its CDR into typed arrays, so the memory of a
    long run's analysis is that of its arrays, not of a message object per step. With
    ``batched``, a single-actuator run's loop messages are decoded :data:`DECODE_BATCH` of a
    topic at a time (:func:`~rths_msgs_py.runtime.wire.decode_loop_samples`, the same numbers
    as one by one), the rest one by one. Loop messages before the run's description (which
    gives the rate their stamps need) are kept as bytes until it comes.
    """

    def __init__(self, *, batched: bool = False) -> None:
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
        self.records: list[RecordsSample] = []
        self.channels: dict[str, _ChannelColumns] = {}
        self.multi_axial = False
        self.rate: float | None = None
        self.count = 0
        self.others = 0
        self._early: list[tuple[str, int, bytes]] = []
        self._batched = batched
        self._pending: dict[str, tuple[list[bytes], array[int]]] = {
            topic: ([], array('q')) for topic in self.columns
        }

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
                self.multi_axial = self.status[topic][0].get('mode') == MULTI_AXIAL_MODE
                early, self._early = self._early, []
                for message in early:
                    self.add(*message)
                self.count -= len(early)
        elif topic in self.columns or topic in (TOPIC_FLOORS, TOPIC_RECORDS):
            if self.rate is None:
                self._early.append((topic, stamp, raw))
                return
            try:
                if self.multi_axial and topic != TOPIC_RECORDS:
                    if topic not in self.channels:
                        names = decode_channel_sample(raw, self.rate).names
                        self.channels[topic] = _ChannelColumns(names)
                    self.channels[topic].add(raw, stamp, self.rate)
                    return
                if topic in (TOPIC_RECORDS, TOPIC_FLOORS):
                    state: Any = TYPESTORE.deserialize_cdr(raw, TOPIC_TYPES[topic])
                    fields = {
                        'names': list(state.name),
                        'sec': state.header.stamp.sec,
                        'nanosec': state.header.stamp.nanosec,
                        'position': state.position,
                        'rate_hz': self.rate,
                    }
                    if topic == TOPIC_RECORDS:
                        self.records.append(records_sample_of(**fields))
                    else:
                        self.floors.append(floors_sample_of(**fields))
                    return
                if not self._batched:
                    sample = decode_loop_sample(raw, self.rate)
            except ContractError as err:
                msg = f'{topic} at {stamp} ns: {err}'
                raise ContractError(msg) from None
            if self._batched:
                raws, sent_ns = self._pending[topic]
                raws.append(raw)
                sent_ns.append(stamp)
                if len(raws) == DECODE_BATCH:
                    self._decode_pending(topic)  # names the message it refuses
                return
            step, x, v, f, sent = self.columns[topic]
            step.append(sample.step)
            x.append(sample.position)
            v.append(sample.velocity)
            f.append(sample.effort)
            sent.append(stamp)
        elif topic not in TOPIC_TYPES:  # a topic of another tool (rths topics not read here)
            self.others += 1

    def finish(self) -> None:
        """Decode the loop messages still pending (``ContractError``: one is malformed)."""
        for topic in self._pending:
            self._decode_pending(topic)

    def _decode_pending(self, topic: str) -> None:
        """Decode the topic's pending loop messages into its columns.

        Raises:
            ContractError: One is malformed (named by its topic and when it was sent).

        """
        raws, sent_ns = self._pending[topic]
        if not raws or self.rate is None:
            return
        try:
            series = decode_loop_samples(raws, self.rate)
        except MessageError as err:
            msg = f'{topic} at {sent_ns[err.index]} ns: {err}'
            raise ContractError(msg) from None
        step, x, v, f, sent = self.columns[topic]
        step.frombytes(series.step.tobytes())
        x.frombytes(series.position.tobytes())
        v.frombytes(series.velocity.tobytes())
        f.frombytes(series.effort.tobytes())
        sent.extend(sent_ns)
        raws.clear()
        del sent_ns[:]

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
    stops there instead, keeping what came before, and the note says where. Outside a salvage
    the loop messages are decoded in batches (a malformed one may then be found after later
    messages were read, or once the bag's reader has failed further on): :func:`_read_messages`
    then reads the bag again, as a salvage, which stops at that message.
    """
    collected = _Collected(batched=not salvage)
    try:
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
                raise BagReadError(msg) from None
            return collected, f'read up to a message it could not decode ({problem})'
    except BagReadError:
        raise
    except Exception:  # the reader's: first the messages read before the damage, decoded
        _finish(path, collected)
        raise
    _finish(path, collected)
    return collected, ''


def _finish(path: Path, collected: _Collected) -> None:
    """Decode what is pending.

    Raises:
        BagReadError: A malformed message among it (the bag is then read again one by one,
            salvaged up to that message).

    """
    try:
        collected.finish()
    except ContractError as err:
        msg = f'{path}: {err}'
        raise BagReadError(msg) from None


def _read_messages(path: Path) -> tuple[_Collected, str]:
    """The bag's messages, salvaged where it cannot be read whole; a note of what was read."""
    note = ''
    try:
        collected, _ = _collect(path, bag_records(path))
    except BagReadError:  # a malformed message in a bag that reads: kept up to it, said
        collected, stopped = _collect(path, bag_records(path), salvage=True)
        note = f'the bag is damaged: {stopped}'
    except Exception as err:  # rosbags raises several unrelated types for damaged bags
        salvaged = salvage_mcap(path, f'{type(err).__name__}: {err}') or salvage_sqlite3(path)
        if salvaged is None:
            msg = f'{path}: cannot read the bag ({type(err).__name__}: {err})'
            raise BagReadError(msg) from None
        records, note = salvaged
        collected, stopped = _collect(path, iter(records), salvage=True)
        note = f'{note}; {stopped}' if stopped else note
        del records
    return collected, note


def _the_run_description(path: Path, collected: _Collected, note: str) -> dict[str, Any]:
    """The bag's one run description, checked.

    Raises:
        BagReadError: None (with why: not an rths bag, a damaged file, a run never started),
            two runs in one bag, or a malformed field.

    """
    status = collected.status
    if not status[TOPIC_RUN_INFO]:
        if collected.count and collected.others == collected.count:
            msg = (
                f'{path}: not an rths bag (no /rths topics); to read a bag of another tool, '
                'name its topics with --desired and --measured'
            )
            raise BagReadError(msg)
        if note:  # a damaged or cut file: what could be read holds no run description
            msg = f'{path}: no /rths/run_info could be read: {note}'
            raise BagReadError(msg)
        msg = f'{path}: no /rths/run_info in the bag (the run never started)'
        raise BagReadError(msg)
    runs = {json.dumps(i, sort_keys=True): i for i in status[TOPIC_RUN_INFO]}  # sent once a run
    if len(runs) > 1:
        named = '; '.join(describe_run(i) for i in runs.values())
        msg = (
            f'{path}: the bag holds {len(runs)} runs ({named}): another run shared the ROS 2 '
            'domain, and their loop messages cannot be told apart; run each on a domain of '
            'its own'
        )
        raise BagReadError(msg)
    info = status[TOPIC_RUN_INFO][-1]
    try:
        recorded_sampling(info)
        _run_info_fields(info)
    except (SamplingError, ValueError) as err:
        msg = f'{path}: {err}'
        raise BagReadError(msg) from None
    return info


def read_run(path: Path) -> RecordedRun:
    """Read a bag folder written by the rths recorder, in bounded memory.

    Raises:
        BagReadError: No bag there, no run description in it, or a malformed message.

    """
    if not (path / 'metadata.yaml').is_file() and not any(
        any(path.glob(pattern)) for pattern in ('*.mcap', '*.db3')
    ):
        msg = f'{path}: not a rosbag2 folder'
        raise BagReadError(msg)
    collected, note = _read_messages(path)
    info = _the_run_description(path, collected, note)
    status = collected.status
    series = {
        topic: collected.series(topic)
        for topic in collected.columns
        if topic in LOOP_TOPICS or collected.columns[topic][0]
    }
    channels = {topic: columns.series() for topic, columns in collected.channels.items()}
    loop_steps = {
        t: channels[t].step if t in channels else series[t].step
        for t in LOOP_TOPICS
        if t in channels or not collected.multi_axial
    }
    ends = [s for s in status[TOPIC_RUN_STATE] if s.get('state') in ('finished', 'aborted')]
    if ends:
        steps_run = int(ends[-1]['step'])
    else:  # interrupted: the steps that reached the bag on every loop topic
        steps_run = min(
            (int(steps.max()) + 1 if steps.size else 0 for steps in loop_steps.values()),
            default=0,
        )
        if collected.multi_axial and TOPIC_MEASURED in loop_steps:  # its k: the start of k
            steps_run = min(steps_run, max(0, int(loop_steps[TOPIC_MEASURED].max(initial=0))))
    audits = {
        t: StepAudit.of(loop_steps.get(t, np.zeros(0, dtype=np.int64)), expected=steps_run)
        for t in LOOP_TOPICS
    }
    return RecordedRun(
        path=path,
        run_info=info,
        run_states=status[TOPIC_RUN_STATE],
        compensator_states=status[TOPIC_COMPENSATOR_STATE],
        series=series,
        audits=audits,
        steps_run=steps_run,
        sent_ns={
            **{t: collected.sent_ns(t) for t in collected.columns},
            **{t: columns.sent_ns() for t, columns in collected.channels.items()},
        },
        storage_note=note,
        floors=collected.floors,
        records=collected.records,
        node_states=status[TOPIC_NODE_STATE],
        adaptations=status[TOPIC_ADAPTATION],
        channels=channels,
    )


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
