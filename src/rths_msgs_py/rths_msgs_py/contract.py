"""The rths loop contract: topics, message layout, SI units, step indices and time stamps.

This module is pure Python and numpy (no ``rclpy``) so that cores, the recorder and the offline
analysis share one definition of what travels on the wire. The ROS side (QoS profiles, message
objects) lives in :mod:`rths_msgs_py.runtime.ros`.

Loop topics (all ``sensor_msgs/msg/JointState``, one joint named ``interface``):

============================  ==================  ==============================================
topic                         publisher           fields used
============================  ==================  ==============================================
``/rths/desired``             substructure        ``position[0]`` desired displacement (m)
``/rths/command``             compensator         ``position[0]`` actuator command (m)
``/rths/measured``            actuator_sim        ``position[0]`` measured displacement (m),
                                                  ``velocity[0]`` velocity (m/s),
                                                  ``effort[0]`` restoring force (N)
============================  ==================  ==============================================

A test with several actuators (the maRTHS benchmark, ``mode: marths``) sends the same three
topics with one joint per actuator channel (``actuator_1..n``, :class:`ChannelSample`):
``/rths/desired`` and ``/rths/command`` the targets and commands in ``position``;
``/rths/measured`` the measured strokes in ``position`` and, as joints named by their DOF, the
interface degrees of freedom the substructure closes its step with (the specimen's displacement
in ``position``, its restoring force in ``effort``). There the measurement of step ``k`` is the
one the controller samples at the start of step ``k``: the actuator sends step 0's (the rest
position with its sensor noise) when the run starts and answers the command of step ``k`` with
step ``k + 1``'s; the substructure ends the run on step ``steps``' (after the last command).

Why ``JointState``: it is the standard message for "a named degree of freedom with position,
velocity and effort", which is exactly an actuator's interface DOF; every ROS tool plots it; it
carries a ``std_msgs/Header``; and ``effort`` holds the measured force without a custom type.

Step index and time stamp: ``header.stamp`` is the *experiment time* of the step,
``t_k = k / rate`` rounded to the nanosecond (not the wall clock). Because one step lasts far
more than a nanosecond, the step index is recovered exactly as ``k = round(t * rate)``; a stamp
that is not on the loop's grid (a sender running at another rate) is an error. Every loop
message carries its step this way, so loss, reordering and duplication are detected by
:class:`StepAudit` without an extra field. The wall-clock time each message was sent (its
source timestamp) is the bag's log time.

Status topics (``std_msgs/msg/String`` holding one JSON object, latched):

* ``/rths/run_info``: published by the substructure before step 0 (rate, steps, mode, signal,
  band of the input).
* ``/rths/run_state``: ``{"state": "running" | "finished" | "aborted", "step": k, "reason": ...}``.
* ``/rths/compensator/state``: ``{"type": ..., "step": k, ...}``, the active compensator.
* ``/rths/interlock``: ``{"node": ..., "step": k, "reason": ...}`` when an interlock trips;
  the substructure ends the test.
* ``/rths/node_state``: ``{"node": name, "ready": true}`` once a node's publishers and
  subscriptions have matched every peer they expect (the recorders included), so that the
  substructure starts step 0 only when no reader can miss it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from typing import Any

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray, IntArray
from rths_msgs_py.errors import RthsError

TOPIC_DESIRED = '/rths/desired'
TOPIC_COMMAND = '/rths/command'
TOPIC_MEASURED = '/rths/measured'
TOPIC_RUN_INFO = '/rths/run_info'
TOPIC_RUN_STATE = '/rths/run_state'
TOPIC_COMPENSATOR_STATE = '/rths/compensator/state'
TOPIC_ADAPTATION = '/rths/compensator/adaptation'
"""The adaptive FIR's re-identifications: each outcome (switched to or not, and why)."""
TOPIC_NODE_STATE = '/rths/node_state'
TOPIC_INTERLOCK = '/rths/interlock'
TOPIC_REFERENCE = '/rths/reference'
"""Structure mode: the reference simulation's interface displacement (position) and test-bed
force (effort) for each step, published beside the desired displacement for the record."""

TOPIC_FLOORS = '/rths/floors'
"""Partitioned mode: per step, the numerical substructure's displacement of every floor
(joints ``floor_1`` ... ``floor_n``) and the reference structure's (``reference_floor_1`` ...),
for criteria over the whole structure (the vRTHS benchmark's J4-J9)."""

TOPIC_RECORDS = '/rths/substructure/records'
"""OpenSees mode: per step, the responses the model script records (``rths.record``), one
joint per record named as the script names it (its value in ``position``), at the state of
that step."""

TOPIC_DIAGNOSTICS = '/diagnostics'
"""The loop's timing while it runs (``diagnostic_msgs/DiagnosticArray``, the ROS 2 standard)."""

LOOP_TOPICS = (TOPIC_DESIRED, TOPIC_COMMAND, TOPIC_MEASURED)
RECORDED_LOOP_TOPICS = (*LOOP_TOPICS, TOPIC_REFERENCE, TOPIC_FLOORS, TOPIC_RECORDS)
"""Per-step topics the recorder takes with the loop's QoS."""
STATUS_TOPICS = (
    TOPIC_INTERLOCK,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    TOPIC_COMPENSATOR_STATE,
    TOPIC_ADAPTATION,
    TOPIC_NODE_STATE,
)

JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
STRING_TYPE = 'std_msgs/msg/String'
TOPIC_TYPES: dict[str, str] = {
    **dict.fromkeys(RECORDED_LOOP_TOPICS, JOINT_STATE_TYPE),
    **dict.fromkeys(STATUS_TOPICS, STRING_TYPE),
    TOPIC_DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}

INTERFACE_JOINT = 'interface'
"""Name of the single joint in every loop message: the interface degree of freedom."""

ACTUATOR_JOINT_PREFIX = 'actuator_'
"""A multi-actuator test's channel joints are ``actuator_1..n`` (:class:`ChannelSample`)."""

RUN_STATES = ('running', 'finished', 'aborted')

NS_PER_S = 1_000_000_000


class ContractError(RthsError, ValueError):
    """A message or value does not follow the rths loop contract."""


class MessageError(ContractError):
    """One message of many read at once breaks the contract; ``index`` is its place among them."""

    def __init__(self, message: str, *, index: int) -> None:
        super().__init__(message)
        self.index = index


@lru_cache(maxsize=8)
def _rate_fraction(rate_hz: float) -> tuple[int, int]:
    """The rate as an exact fraction ``(numerator, denominator)`` (cached per rate)."""
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        msg = f'loop rate must be a positive finite number of Hz, got {rate_hz!r}'
        raise ContractError(msg)
    rate = Fraction(rate_hz)
    return rate.numerator, rate.denominator


def _round_div(a: int, b: int) -> int:
    """``round(a / b)`` exactly for integers (``b > 0``), halves to even as ``round`` does.

    Integer arithmetic instead of :class:`~fractions.Fraction`: a loop message needs two of
    these, and a ``Fraction`` per message is a measurable share of a step.
    """
    q, r = divmod(a, b)
    twice = 2 * r
    return q + 1 if twice > b or (twice == b and q % 2 == 1) else q


def step_to_stamp_ns(step: int, rate_hz: float) -> int:
    """Return the experiment time of ``step`` in integer nanoseconds, ``round(step / rate)``.

    Args:
        step: Step index, ``k >= 0``.
        rate_hz: Loop rate in Hz.

    Returns:
        The stamp in nanoseconds.

    Raises:
        ContractError: Negative step or invalid rate.

    """
    if step < 0:
        msg = f'step index must be >= 0, got {step}'
        raise ContractError(msg)
    num, den = _rate_fraction(rate_hz)
    return _round_div(step * NS_PER_S * den, num)


def stamp_ns_to_step(stamp_ns: int, rate_hz: float) -> int:
    """Recover the step index from an experiment-time stamp.

    Args:
        stamp_ns: Stamp in nanoseconds.
        rate_hz: Loop rate in Hz.

    Returns:
        The step index ``k`` with ``step_to_stamp_ns(k) == stamp_ns``.

    Raises:
        ContractError: The stamp is not on the loop's time grid (another rate, or a wall-clock
            stamp).

    """
    num, den = _rate_fraction(rate_hz)
    step = _round_div(stamp_ns * num, NS_PER_S * den)
    if step < 0 or step_to_stamp_ns(step, rate_hz) != stamp_ns:
        msg = (
            f'stamp {stamp_ns} ns is not on the {num / den:g} Hz loop grid '
            '(sender at another rate?)'
        )
        raise ContractError(msg)
    return step


_EXACT_INT64 = 2**62
"""Products below this stay exact in ``int64`` (:func:`stamps_ns_to_steps`)."""


def _round_div_array(a: IntArray, b: int) -> IntArray:
    """:func:`_round_div` of each of ``a`` (numpy's integer division floors, as Python's)."""
    q, r = np.divmod(a, b)
    twice = 2 * r
    return q + ((twice > b) | ((twice == b) & (q % 2 == 1)))


def stamps_ns_to_steps(stamps_ns: IntArray, rate_hz: float) -> IntArray:
    """:func:`stamp_ns_to_step` of many stamps at once, the same steps in integer arithmetic.

    Stamps too large for exact products in ``int64`` at this rate are taken one by one.

    Raises:
        MessageError: The first stamp not on the loop's time grid (its index; the message of
            :func:`stamp_ns_to_step`).

    """
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    num, den = _rate_fraction(rate_hz)
    if stamps.size == 0:
        return np.zeros(0, dtype=np.int64)
    largest = max(abs(int(stamps.max())), abs(int(stamps.min())))
    if num >= _EXACT_INT64 or largest * num + NS_PER_S * den >= _EXACT_INT64:
        steps = np.empty(stamps.size, dtype=np.int64)
        for i, stamp in enumerate(stamps.tolist()):
            try:
                steps[i] = stamp_ns_to_step(stamp, rate_hz)
            except ContractError as err:
                raise MessageError(str(err), index=i) from None
        return steps
    steps = _round_div_array(stamps * num, NS_PER_S * den)
    off_grid = (steps < 0) | (_round_div_array(steps * (NS_PER_S * den), num) != stamps)
    if off_grid.any():
        first = int(np.argmax(off_grid))
        try:
            stamp_ns_to_step(int(stamps[first]), rate_hz)
        except ContractError as err:
            raise MessageError(str(err), index=first) from None
    return steps


def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """Split nanoseconds into ``(sec, nanosec)`` as in ``builtin_interfaces/Time``."""
    return divmod(stamp_ns, NS_PER_S)


@dataclass(frozen=True, kw_only=True)
class StepAudit:
    """What a sequence of received step indices says about the link.

    Attributes:
        received: Messages received.
        unique: Distinct steps received.
        lost: Steps of ``0..expected-1`` never received.
        duplicated: Messages whose step had been received before.
        reordered: Messages that arrived after a later step.

    """

    received: int
    unique: int
    lost: int
    duplicated: int
    reordered: int

    @property
    def clean(self) -> bool:
        """True when nothing was lost, duplicated or reordered."""
        return self.lost == 0 and self.duplicated == 0 and self.reordered == 0

    @classmethod
    def of(cls, steps: npt.ArrayLike, *, expected: int | None = None) -> StepAudit:
        """Audit step indices in arrival order.

        Args:
            steps: Step indices in the order they arrived.
            expected: Steps the sender meant to send (``0..expected-1``); by default the run up
                to the largest step received.

        Returns:
            The audit.

        """
        arr = np.asarray(steps, dtype=np.int64).reshape(-1)
        if arr.size == 0:
            return cls(received=0, unique=0, lost=expected or 0, duplicated=0, reordered=0)
        unique = np.unique(arr)
        total = int(arr.max()) + 1 if expected is None else expected
        in_range = unique[(unique >= 0) & (unique < total)]
        running_max = np.maximum.accumulate(arr)
        reordered = int(np.count_nonzero(arr[1:] < running_max[:-1]))
        return cls(
            received=int(arr.size),
            unique=int(unique.size),
            lost=int(total - in_range.size),
            duplicated=int(arr.size - unique.size),
            reordered=reordered,
        )


class StepSequence:
    """The order a loop node takes steps in: each step once, in order; what was lost is said.

    Every node that answers a loop message with one of its own (the compensator, the actuator)
    takes the steps through one of these: a step below the next one expected is a duplicate or
    arrived late and is dropped; a step above it means the ones between were lost (the node
    answers the step it got and says which were lost).

    Args:
        what: What a step carries, for the messages (``command``, ``desired displacement``).

    """

    def __init__(self, what: str) -> None:
        self.what = what
        self.next_step = 0

    def admit(self, step: int) -> tuple[bool, str]:
        """Whether to answer ``step``, and what to log about it (empty: nothing).

        Returns:
            ``(True, '')`` for the expected step, ``(True, message)`` when steps before it
            were lost, ``(False, message)`` for a duplicate or late step (drop it).

        """
        if step < self.next_step:
            return False, f'duplicate or late {self.what} for step {step} ignored'
        note = ''
        if step > self.next_step:
            note = f'{self.what} for steps {self.next_step}..{step - 1} were lost'
        self.next_step = step + 1
        return True, note


@dataclass(frozen=True, kw_only=True)
class LoopSample:
    """One loop message in SI units (m, m/s, N); absent fields are ``nan``."""

    step: int
    position: float
    velocity: float = float('nan')
    effort: float = float('nan')


def loop_sample_of(
    *,
    names: list[str],
    sec: int,
    nanosec: int,
    position: Sequence[float],
    velocity: Sequence[float],
    effort: Sequence[float],
    rate_hz: float,
) -> LoopSample:
    """The :class:`LoopSample` of a ``JointState``'s fields (a message object or its bytes).

    Raises:
        ContractError: Not one interface joint, no position, or a stamp off the loop grid.

    """
    if len(position) != 1 or names not in ([INTERFACE_JOINT], []):
        msg = (
            f'loop message must carry one joint {INTERFACE_JOINT!r} with one position, '
            f'got names {names} and {len(position)} positions'
        )
        raise ContractError(msg)
    return LoopSample(
        step=stamp_ns_to_step(sec * NS_PER_S + nanosec, rate_hz),
        position=float(position[0]),
        velocity=float(velocity[0]) if len(velocity) else float('nan'),
        effort=float(effort[0]) if len(effort) else float('nan'),
    )


MM_PER_M = 1000.0
"""Millimetres in a metre: the maRTHS benchmark computes in mm, the wire carries m."""


def actuator_joint_names(channels: int) -> tuple[str, ...]:
    """The joints of a multi-actuator test's actuator channels: ``actuator_1..n``."""
    return tuple(f'{ACTUATOR_JOINT_PREFIX}{i}' for i in range(1, channels + 1))


@dataclass(frozen=True, kw_only=True)
class ChannelSample:
    """One loop message of a test with several channels: a named joint each, SI units.

    A test with several actuators (the maRTHS benchmark's two) sends its loop topics with one
    joint per actuator channel (``actuator_1..n``: the target, the command, the measured
    stroke in ``position``) and, on ``/rths/measured``, one joint per interface degree of
    freedom the substructure closes its step with (named as the substructure names its DOF:
    the specimen's displacement there in ``position``, its restoring force in ``effort``).
    A field not sent is empty; ``nan`` in a sent field: that joint has no such value (an
    actuator channel's effort when no load cell is modelled).

    Attributes:
        step: The step index (from the stamp).
        names: The joints, in the message's order.
        position: One per joint.
        velocity: One per joint, or empty.
        effort: One per joint, or empty.

    """

    step: int
    names: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        """Check the fields' lengths (one value per joint, or none)."""
        n = len(self.names)
        if not n or len(set(self.names)) != n or len(self.position) != n:
            msg = (
                f'channel message must carry distinct named joints with one position each, got '
                f'names {list(self.names)} and {len(self.position)} positions'
            )
            raise ContractError(msg)
        for field_name in ('velocity', 'effort'):
            count = len(getattr(self, field_name))
            if count not in (0, n):
                msg = f'channel message: {count} {field_name} values for {n} joints'
                raise ContractError(msg)

    def positions(self, names: Sequence[str]) -> tuple[float, ...]:
        """The positions of ``names``, in that order.

        Raises:
            ContractError: A joint the message does not carry.

        """
        return self._of(self.position, names, 'position')

    def efforts(self, names: Sequence[str]) -> tuple[float, ...]:
        """The efforts of ``names``, in that order.

        Raises:
            ContractError: No effort sent, or a joint the message does not carry.

        """
        return self._of(self.effort, names, 'effort')

    def _of(self, values: tuple[float, ...], names: Sequence[str], what: str) -> tuple[float, ...]:
        if not values:
            msg = f'channel message for step {self.step} carries no {what}'
            raise ContractError(msg)
        try:
            return tuple(values[self.names.index(name)] for name in names)
        except ValueError:
            missing = [name for name in names if name not in self.names]
            msg = (
                f'channel message for step {self.step} has no joint {missing[0]!r} '
                f'(joints {list(self.names)})'
            )
            raise ContractError(msg) from None


def channel_sample_of(
    *,
    names: Sequence[str],
    sec: int,
    nanosec: int,
    position: Sequence[float],
    velocity: Sequence[float],
    effort: Sequence[float],
    rate_hz: float,
) -> ChannelSample:
    """The :class:`ChannelSample` of a ``JointState``'s fields (a message object or its bytes).

    Raises:
        ContractError: Joints unnamed or repeated, a field whose length is not the joints',
            or a stamp off the loop grid.

    """
    return ChannelSample(
        step=stamp_ns_to_step(sec * NS_PER_S + nanosec, rate_hz),
        names=tuple(str(n) for n in names),
        position=tuple(float(v) for v in position),
        velocity=tuple(float(v) for v in velocity),
        effort=tuple(float(v) for v in effort),
    )


def floor_joint_names(floors: int) -> list[str]:
    """The joints of a ``/rths/floors`` message: ``floor_1..n``, then ``reference_floor_1..n``."""
    return [f'floor_{i}' for i in range(1, floors + 1)] + [
        f'reference_floor_{i}' for i in range(1, floors + 1)
    ]


@dataclass(frozen=True, kw_only=True)
class FloorsSample:
    """One ``/rths/floors`` message: every floor's displacement (m), numerical and reference."""

    step: int
    numerical: tuple[float, ...]
    reference: tuple[float, ...]


def floors_sample_of(
    *, names: list[str], sec: int, nanosec: int, position: Sequence[float], rate_hz: float
) -> FloorsSample:
    """The :class:`FloorsSample` of a ``JointState``'s fields.

    Raises:
        ContractError: Names other than :func:`floor_joint_names`, a position per joint
            missing, or a stamp off the loop grid.

    """
    floors = len(names) // 2
    if floors < 1 or list(names) != floor_joint_names(floors) or len(position) != len(names):
        msg = (
            f'floors message must carry joints floor_1..n then reference_floor_1..n with one '
            f'position each, got names {names} and {len(position)} positions'
        )
        raise ContractError(msg)
    values = tuple(float(v) for v in position)
    return FloorsSample(
        step=stamp_ns_to_step(sec * NS_PER_S + nanosec, rate_hz),
        numerical=values[:floors],
        reference=values[floors:],
    )


@dataclass(frozen=True, kw_only=True)
class RecordsSample:
    """One ``/rths/substructure/records`` message: each record's value at the step."""

    step: int
    values: dict[str, float]


def records_sample_of(
    *, names: list[str], sec: int, nanosec: int, position: Sequence[float], rate_hz: float
) -> RecordsSample:
    """The :class:`RecordsSample` of a ``JointState``'s fields.

    Raises:
        ContractError: No names, names repeated, a position per name missing, or a stamp off
            the loop grid.

    """
    if not names or len(set(names)) != len(names) or len(position) != len(names):
        msg = (
            f'records message must carry distinct named joints with one position each, got '
            f'names {names} and {len(position)} positions'
        )
        raise ContractError(msg)
    return RecordsSample(
        step=stamp_ns_to_step(sec * NS_PER_S + nanosec, rate_hz),
        values={str(n): float(v) for n, v in zip(names, position, strict=True)},
    )


@dataclass(frozen=True, kw_only=True)
class LoopSeries:
    """Loop messages of one topic as numpy arrays, indexed by arrival order."""

    step: IntArray
    position: FloatArray
    velocity: FloatArray
    effort: FloatArray

    @classmethod
    def from_samples(cls, samples: list[LoopSample]) -> LoopSeries:
        """Stack samples into arrays."""
        return cls(
            step=np.array([s.step for s in samples], dtype=np.int64),
            position=np.array([s.position for s in samples], dtype=np.float64),
            velocity=np.array([s.velocity for s in samples], dtype=np.float64),
            effort=np.array([s.effort for s in samples], dtype=np.float64),
        )

    def on_grid(self, steps: int) -> LoopSeries:
        """Return the series on the step grid ``0..steps-1``; missing steps are ``nan``.

        A duplicated step keeps its first arrival.
        """
        grid = np.arange(steps, dtype=np.int64)
        out = {name: np.full(steps, np.nan) for name in ('position', 'velocity', 'effort')}
        order = np.argsort(self.step, kind='stable')
        uniq, first = np.unique(self.step[order], return_index=True)
        keep = order[first][(uniq >= 0) & (uniq < steps)]
        idx = self.step[keep]
        for name, values in out.items():
            values[idx] = getattr(self, name)[keep]
        return LoopSeries(step=grid, **out)


@dataclass(frozen=True, kw_only=True)
class ChannelSeries:
    """Channel messages of one topic as arrays (:class:`ChannelSample`), by arrival order.

    Attributes:
        names: The joints (every message of the topic carries the same).
        step: Each message's step.
        position: ``(messages, joints)``.
        effort: ``(messages, joints)``; ``nan`` where a message sent none.

    """

    names: tuple[str, ...]
    step: IntArray
    position: FloatArray
    effort: FloatArray

    def on_grid(self, steps: int) -> ChannelSeries:
        """The series on the step grid ``0..steps-1``; a missing step is ``nan``.

        A duplicated step keeps its first arrival.
        """
        order = np.argsort(self.step, kind='stable')
        uniq, first = np.unique(self.step[order], return_index=True)
        keep = order[first][(uniq >= 0) & (uniq < steps)]
        out = {name: np.full((steps, len(self.names)), np.nan) for name in ('position', 'effort')}
        for name, values in out.items():
            values[self.step[keep]] = getattr(self, name)[keep]
        return ChannelSeries(names=self.names, step=np.arange(steps, dtype=np.int64), **out)

    def columns(self, names: Sequence[str], field: str = 'position') -> FloatArray:
        """The ``field`` (``position`` or ``effort``) of ``names``, ``(messages, len(names))``.

        Raises:
            ContractError: A joint the topic does not carry.

        """
        missing = [name for name in names if name not in self.names]
        if missing:
            msg = f'channel series has no joint {missing[0]!r} (joints {list(self.names)})'
            raise ContractError(msg)
        values: FloatArray = getattr(self, field)
        return values[:, [self.names.index(name) for name in names]]


def encode_status(payload: dict[str, Any]) -> str:
    """Encode a status payload as the compact JSON carried by ``std_msgs/String``."""
    return json.dumps(payload, separators=(',', ':'), sort_keys=True, allow_nan=False)


def decode_status(text: str) -> dict[str, Any]:
    """Decode a status payload.

    Raises:
        ContractError: The text is not a JSON object.

    """
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        msg = f'status message is not JSON: {err}'
        raise ContractError(msg) from None
    if not isinstance(value, dict):
        msg = 'status message must be a JSON object'
        raise ContractError(msg)
    return value


def new_run_id() -> str:
    """A run's identity for ``/rths/run_info``: twelve random hexadecimal digits."""
    import uuid

    return uuid.uuid4().hex[:12]


def describe_run(info: dict[str, Any]) -> str:
    """A run's description in a few words: its id, mode, length, signal (for messages)."""
    what = f'run {info.get("run_id", "(no id)")}: {info.get("mode", "?")} test'
    steps, rate = info.get('steps'), info.get('rate_hz')
    if isinstance(steps, int) and isinstance(rate, int | float) and rate > 0:
        what += f' of {steps} steps at {rate:g} Hz'
    signal = info.get('signal')
    if isinstance(signal, dict) and 'source' in signal:
        seed = f', seed {signal["seed"]}' if 'seed' in signal else ''
        what += f' ({signal["source"]}{seed})'
    return what


def run_state_payload(state: str, *, step: int, reason: str = '') -> dict[str, Any]:
    """Build a ``/rths/run_state`` payload.

    Raises:
        ContractError: Unknown state.

    """
    if state not in RUN_STATES:
        msg = f'run state must be one of {RUN_STATES}, got {state!r}'
        raise ContractError(msg)
    return {'state': state, 'step': int(step), 'reason': reason}
