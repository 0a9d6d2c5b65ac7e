"""The message contract: stamps and steps, audits, numpy conversions, QoS, JSON status."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

from rths_msgs_py.contract import (
    JOINT_STATE_TYPE,
    ChannelSample,
    ContractError,
    LoopSample,
    LoopSeries,
    MessageError,
    StepAudit,
    actuator_joint_names,
    decode_status,
    encode_status,
    run_state_payload,
    stamp_ns_to_step,
    stamps_ns_to_steps,
    step_to_stamp_ns,
)
from rths_msgs_py.runtime.ros import (
    LATCHED_QOS,
    LOOP_QOS,
    MONITOR_QOS,
    from_joint_state,
    to_joint_state,
)
from rths_msgs_py.runtime.wire import (
    decode_channel_sample,
    decode_loop_sample,
    decode_loop_samples,
    decode_string,
    encode_channel_sample,
    encode_loop_sample,
)


@pytest.mark.parametrize('rate', [1024.0, 2048.0, 4096.0, 1000.0, 333.0])
def test_stamp_round_trip_is_exact_over_long_runs(rate):
    steps = np.r_[np.arange(0, 5000), np.arange(10**8, 10**8 + 50)]
    for k in steps:
        stamp = step_to_stamp_ns(int(k), rate)
        assert abs(stamp - k * 1e9 / rate) <= 0.5 + 1e-6 * k / rate
        assert stamp_ns_to_step(stamp, rate) == k


def test_stamp_of_1024_hz_is_the_experiment_time():
    assert step_to_stamp_ns(1024, 1024.0) == 1_000_000_000
    assert step_to_stamp_ns(1, 1024.0) == 976_562  # 976562.5 ns, rounded half to even


@pytest.mark.parametrize('rate', [1024.0, 999.7, 4096.0 / 3.0, 2e9])
def test_stamp_integer_arithmetic_equals_exact_rounding(rate):
    """The integer arithmetic behind the stamps equals round() of the exact fraction."""
    rng = np.random.default_rng(3)
    exact_rate = Fraction(rate)
    for k in [*range(0, 2000), *(int(x) for x in rng.integers(0, 10**12, 2000))]:
        assert step_to_stamp_ns(k, rate) == round(Fraction(k * 10**9) / exact_rate)


def test_stamp_from_another_rate_is_refused():
    stamp = step_to_stamp_ns(3, 1000.0)  # 3 ms: not a multiple of 1/1024 s
    with pytest.raises(ContractError, match='not on the 1024 Hz loop grid'):
        stamp_ns_to_step(stamp, 1024.0)
    with pytest.raises(ContractError):
        step_to_stamp_ns(-1, 1024.0)
    with pytest.raises(ContractError):
        step_to_stamp_ns(1, 0.0)


def test_audit_counts_loss_duplication_and_reordering():
    audit = StepAudit.of([0, 1, 2, 2, 4, 3, 7], expected=8)
    assert audit.received == 7
    assert audit.unique == 6
    assert audit.lost == 2  # 5 and 6
    assert audit.duplicated == 1
    assert audit.reordered == 1  # 3 after 4
    assert not audit.clean
    assert StepAudit.of(range(100), expected=100).clean
    assert StepAudit.of([], expected=5).lost == 5


def test_series_on_grid_fills_missing_steps_with_nan_and_keeps_first_duplicate():
    samples = [
        LoopSample(step=0, position=1.0),
        LoopSample(step=2, position=3.0, effort=30.0),
        LoopSample(step=2, position=99.0),
        LoopSample(step=1, position=2.0, velocity=0.5),
    ]
    grid = LoopSeries.from_samples(samples).on_grid(4)
    np.testing.assert_array_equal(grid.step, [0, 1, 2, 3])
    np.testing.assert_array_equal(grid.position[:3], [1.0, 2.0, 3.0])
    assert math.isnan(grid.position[3])
    assert grid.velocity[1] == 0.5
    assert grid.effort[2] == 30.0


def test_joint_state_round_trip_keeps_si_values_and_step():
    sample = LoopSample(step=12345, position=-0.00508, velocity=0.12, effort=7.1e3)
    msg = to_joint_state(sample, 1024.0)
    assert list(msg.name) == ['interface']
    assert msg.header.stamp.sec == 12
    assert from_joint_state(msg, 1024.0) == sample
    bare = to_joint_state(LoopSample(step=3, position=0.25), 1024.0)
    assert len(bare.velocity) == 0
    assert len(bare.effort) == 0
    back = from_joint_state(bare, 1024.0)
    assert back.position == 0.25
    assert math.isnan(back.effort)


WIRE_SAMPLES = [
    LoopSample(step=12345, position=-0.00508, velocity=0.12, effort=7.1e3),
    LoopSample(step=0, position=0.25),
    LoopSample(step=7, position=1e-3, effort=-2.0),
    LoopSample(step=10**7, position=3.0, velocity=-1.5),
]


def _same(a: LoopSample, b: LoopSample) -> bool:
    return repr(a) == repr(b)  # nan == nan in the repr


@pytest.mark.parametrize('sample', WIRE_SAMPLES)
def test_wire_codec_is_the_cdr_of_rclpy_and_rosbags(sample):
    """The hand-written CDR reads and writes what rclpy and rosbags do, both ways."""
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from rths_substructure.recording.bag import TYPESTORE

    data = encode_loop_sample(sample, 1024.0)
    assert _same(from_joint_state(deserialize_message(data, JointState), 1024.0), sample)
    assert _same(
        from_joint_state(TYPESTORE.deserialize_cdr(data, JOINT_STATE_TYPE), 1024.0), sample
    )
    assert _same(
        decode_loop_sample(serialize_message(to_joint_state(sample, 1024.0)), 1024.0), sample
    )
    other = TYPESTORE.deserialize_cdr(data, JOINT_STATE_TYPE)
    other.header.frame_id = 'actuator_base'  # another writer: a frame id shifts every field
    assert _same(
        decode_loop_sample(TYPESTORE.serialize_cdr(other, JOINT_STATE_TYPE), 1024.0), sample
    )


@pytest.mark.parametrize('sample', WIRE_SAMPLES)
def test_the_one_unpack_read_takes_only_a_nodes_own_layout(sample):
    """A node's own message is read in one unpack; one of its size naming another joint is not."""
    from rths_msgs_py.contract import INTERFACE_JOINT
    from rths_substructure.recording.bag import TYPESTORE

    data = encode_loop_sample(sample, 1024.0)
    assert _same(decode_loop_sample(data, 1024.0), sample)
    other = TYPESTORE.deserialize_cdr(data, JOINT_STATE_TYPE)
    other.name = ['x' * len(INTERFACE_JOINT)]
    renamed = TYPESTORE.serialize_cdr(other, JOINT_STATE_TYPE)
    assert len(renamed) == len(data)  # the same layout, byte for byte, but another joint
    with pytest.raises(ContractError, match='one joint'):
        decode_loop_sample(renamed, 1024.0)
    other.name = [INTERFACE_JOINT]
    other.position = np.array([0.5, 0.25])  # two positions: longer, the general reader refuses
    with pytest.raises(ContractError, match='one joint'):
        decode_loop_sample(TYPESTORE.serialize_cdr(other, JOINT_STATE_TYPE), 1024.0)


def test_wire_codec_refuses_what_breaks_the_contract():
    from rths_substructure.recording.bag import TYPESTORE

    data = encode_loop_sample(WIRE_SAMPLES[0], 1024.0)
    with pytest.raises(ContractError, match='not a valid JointState encoding'):
        decode_loop_sample(data[:30], 1024.0)
    with pytest.raises(ContractError, match='little-endian'):
        decode_loop_sample(b'\x00\x00' + data[2:], 1024.0)
    with pytest.raises(ContractError, match='not on the 1000 Hz loop grid'):
        decode_loop_sample(encode_loop_sample(LoopSample(step=1, position=0.0), 1024.0), 1000.0)
    two = TYPESTORE.deserialize_cdr(data, JOINT_STATE_TYPE)
    two.name = ['a', 'b']
    two.position = np.array([0.0, 1.0])
    with pytest.raises(ContractError, match='one joint'):
        decode_loop_sample(TYPESTORE.serialize_cdr(two, JOINT_STATE_TYPE), 1024.0)


def _mixed_loop_messages(rate: float, count: int) -> tuple[list[bytes], list[LoopSample]]:
    """A node's own encodings of every layout, with rosbags' (a frame id: the general reader)."""
    from rths_substructure.recording.bag import TYPESTORE

    rng = np.random.default_rng(11)
    messages, samples = [], []
    for i in range(count):
        kind = WIRE_SAMPLES[i % len(WIRE_SAMPLES)]
        sample = LoopSample(
            step=int(rng.integers(0, 10**9)) if i % 5 == 0 else i,
            position=float(rng.standard_normal()),
            velocity=kind.velocity if math.isnan(kind.velocity) else float(rng.standard_normal()),
            effort=kind.effort if math.isnan(kind.effort) else float(rng.standard_normal()),
        )
        data = encode_loop_sample(sample, rate)
        if i % 7 == 3:
            other = TYPESTORE.deserialize_cdr(data, JOINT_STATE_TYPE)
            other.header.frame_id = 'actuator_base'
            data = TYPESTORE.serialize_cdr(other, JOINT_STATE_TYPE)
        messages.append(data)
        samples.append(decode_loop_sample(data, rate))
    return messages, samples


@pytest.mark.parametrize('rate', [1024.0, 999.7])
def test_many_loop_messages_decode_as_each_one_alone(rate):
    """The batch decoder gives every message's step and values to the bit, on every layout
    and another writer's encoding; at 999.7 Hz (a fraction too long for int64) stamp by stamp."""
    messages, samples = _mixed_loop_messages(rate, 400)
    series = decode_loop_samples(messages, rate)
    expected = LoopSeries.from_samples(samples)
    np.testing.assert_array_equal(series.step, expected.step)
    for name in ('position', 'velocity', 'effort'):
        np.testing.assert_array_equal(getattr(series, name), getattr(expected, name))
    assert np.isnan(series.velocity).sum() == 200  # two of the four layouts carry none
    assert decode_loop_samples([], rate).step.size == 0


def test_many_loop_messages_name_the_first_one_refused():
    """The first message one alone would refuse is named by its index, with that error."""
    from rths_msgs_py.contract import INTERFACE_JOINT
    from rths_substructure.recording.bag import TYPESTORE

    messages, _ = _mixed_loop_messages(1024.0, 40)
    off_grid = encode_loop_sample(LoopSample(step=3, position=0.0), 1000.0)
    other = TYPESTORE.deserialize_cdr(messages[0], JOINT_STATE_TYPE)
    other.name = ['x' * len(INTERFACE_JOINT)]  # a node's layout, byte for byte, another joint
    renamed = TYPESTORE.serialize_cdr(other, JOINT_STATE_TYPE)
    with pytest.raises(MessageError, match='one joint') as refused:
        decode_loop_samples([*messages[:12], renamed, *messages[12:]], 1024.0)
    assert refused.value.index == 12
    with pytest.raises(MessageError, match='not on the 1024 Hz loop grid') as refused:
        decode_loop_samples([*messages[:7], off_grid, *messages[7:12], renamed], 1024.0)
    assert refused.value.index == 7
    with pytest.raises(MessageError, match='little-endian') as refused:
        decode_loop_samples([*messages[:5], b'\x00\x00' + messages[5][2:]], 1024.0)
    assert refused.value.index == 5


def test_stamps_to_steps_at_once_take_the_exact_path_where_int64_would_overflow():
    """At 2^20 Hz stamps below 2^42 ns go through the arrays, larger ones one by one; at 2^63 Hz
    (a numerator beyond int64) every stamp goes one by one: the same steps either way."""
    fast = 2.0**20
    small = np.array([step_to_stamp_ns(k, fast) for k in (0, 1, 12345, 2**30)])
    large = np.r_[small, step_to_stamp_ns(2**45, fast)]
    for stamps in (small, large):
        expected = [stamp_ns_to_step(int(s), fast) for s in stamps]
        np.testing.assert_array_equal(stamps_ns_to_steps(stamps, fast), expected)
    np.testing.assert_array_equal(stamps_ns_to_steps(np.zeros(3, dtype=np.int64), 2.0**63), 0)


@pytest.mark.parametrize('rate', [1024.0, 4096.0 / 3.0, 333.0])
def test_stamps_to_steps_at_once_equal_one_by_one(rate):
    rng = np.random.default_rng(5)
    steps = np.r_[np.arange(3000), rng.integers(0, 10**9, 3000)]
    stamps = np.array([step_to_stamp_ns(int(k), rate) for k in steps])
    np.testing.assert_array_equal(stamps_ns_to_steps(stamps, rate), steps)
    late = np.r_[stamps[:10], stamps[10] + 1]
    with pytest.raises(MessageError, match='loop grid') as refused:
        stamps_ns_to_steps(late, rate)
    assert refused.value.index == 10
    with pytest.raises(MessageError) as refused:
        stamps_ns_to_steps(np.array([0, -step_to_stamp_ns(1, rate)]), rate)
    assert refused.value.index == 1


@pytest.mark.parametrize('text', ['', '{"state": "running", "step": 5}', 'Grüße, 測試'])
def test_the_string_decoder_reads_what_rosbags_writes_in_either_byte_order(text):
    from rths_substructure.recording.bag import TYPESTORE

    msg = TYPESTORE.types['std_msgs/msg/String'](data=text)
    little = bytes(TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/String'))
    big = bytes(TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/String', little_endian=False))
    assert little[:2] == b'\x00\x01'
    assert big[:2] == b'\x00\x00'
    assert decode_string(little) == decode_string(big) == text
    with pytest.raises(ContractError, match='cut short'):
        decode_string(little[:-2] if text else little[:7] + b'\x00')
    with pytest.raises(ContractError, match='not CDR'):
        decode_string(b'\x07' + little[1:])


def test_joint_state_with_two_joints_is_refused():
    msg = to_joint_state(LoopSample(step=0, position=0.0), 1024.0)
    msg.name = ['a', 'b']
    msg.position = [0.0, 1.0]
    with pytest.raises(ContractError, match='one joint'):
        from_joint_state(msg, 1024.0)


def test_qos_profiles():
    assert LOOP_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert LOOP_QOS.history == HistoryPolicy.KEEP_ALL
    assert LATCHED_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert LATCHED_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert MONITOR_QOS.reliability == ReliabilityPolicy.BEST_EFFORT


def test_status_payloads():
    text = encode_status(run_state_payload('aborted', step=5, reason='timeout'))
    assert decode_status(text) == {'state': 'aborted', 'step': 5, 'reason': 'timeout'}
    with pytest.raises(ContractError):
        run_state_payload('paused', step=0)
    with pytest.raises(ContractError):
        decode_status('[1, 2]')
    with pytest.raises(ContractError):
        decode_status('not json')


def test_step_sequence_takes_each_step_once_in_order_and_names_the_lost():
    from rths_msgs_py.contract import StepSequence

    seq = StepSequence('command')
    assert seq.admit(0) == (True, '')
    assert seq.admit(1) == (True, '')
    assert seq.admit(1) == (False, 'duplicate or late command for step 1 ignored')
    assert seq.admit(5) == (True, 'command for steps 2..4 were lost')
    assert seq.admit(3) == (False, 'duplicate or late command for step 3 ignored')
    assert seq.next_step == 6


CHANNEL_SAMPLES = [
    ChannelSample(step=0, names=actuator_joint_names(2), position=(0.0, 1e-3)),
    ChannelSample(
        step=12345,
        names=(*actuator_joint_names(2), '5.Ux', '7.Ry', '6.Ry'),
        position=(1e-3, -2e-3, 3e-3, 1e-4, -2e-4),
        effort=(math.nan, math.nan, 1.5e3, -20.0, 7.0),
    ),
    ChannelSample(step=3, names=('a',), position=(0.5,), velocity=(2.0,), effort=(3.0,)),
]


@pytest.mark.parametrize('sample', CHANNEL_SAMPLES)
def test_channel_codec_is_the_cdr_rosbags_writes_and_reads(sample):
    """A multi-channel message is byte for byte what rosbags writes, and reads back the same."""
    from rths_substructure.recording.bag import TYPESTORE

    data = encode_channel_sample(sample, 1024.0)
    msg = TYPESTORE.deserialize_cdr(data, JOINT_STATE_TYPE)
    assert list(msg.name) == list(sample.names)
    assert bytes(TYPESTORE.serialize_cdr(msg, JOINT_STATE_TYPE)) == data
    assert repr(decode_channel_sample(data, 1024.0)) == repr(sample)
    msg.header.frame_id = 'bay'  # another writer's frame id moves every field
    assert repr(decode_channel_sample(TYPESTORE.serialize_cdr(msg, JOINT_STATE_TYPE), 1024.0)) == (
        repr(sample)
    )


def test_channel_sample_names_what_it_lacks():
    sample = CHANNEL_SAMPLES[1]
    assert sample.positions(['actuator_2', '5.Ux']) == (-2e-3, 3e-3)
    assert sample.efforts(['6.Ry']) == (7.0,)
    with pytest.raises(ContractError, match="no joint '9.Ux'"):
        sample.positions(['9.Ux'])
    with pytest.raises(ContractError, match='carries no effort'):
        CHANNEL_SAMPLES[0].efforts(['actuator_1'])
    with pytest.raises(ContractError, match='distinct named joints'):
        ChannelSample(step=0, names=('a', 'a'), position=(0.0, 1.0))
    with pytest.raises(ContractError, match='1 effort values for 2 joints'):
        ChannelSample(step=0, names=('a', 'b'), position=(0.0, 1.0), effort=(1.0,))
