"""The loop's plumbing: the wait-set loop thread (over DDS) and the bag writer thread (no DDS)."""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
import yaml
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from rths_msgs_py.contract import TOPIC_COMMAND, TOPIC_MEASURED, TOPIC_NODE_STATE, LoopSample
from rths_msgs_py.runtime.ros import (
    LATCHED_QOS,
    LOOP_QOS,
    LoopThread,
    ReadinessAnnouncer,
    from_joint_state,
    from_status,
    to_joint_state,
)
from rths_substructure.recording.bag import TYPESTORE, BagWriterThread

from helpers import isolated_env


@pytest.fixture
def context(monkeypatch):
    """An rclpy context of its own, on a domain of its own, discovery on this machine."""
    env = isolated_env()
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(domain_id=int(env['ROS_DOMAIN_ID']))
    yield
    rclpy.try_shutdown()


def _wait(condition, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, 'timed out'
        time.sleep(0.01)


@pytest.mark.ros
def test_loop_thread_relays_in_one_pass_and_isolates_a_failing_callback(context):
    """Two composed nodes on one loop thread: a relay, and a callback that fails once."""
    loop = LoopThread()
    relay_node = loop.loop_node('relay_loop')
    sink_node = loop.loop_node('sink_loop')
    out = relay_node.create_publisher(JointState, TOPIC_MEASURED, LOOP_QOS)
    seen: list[int] = []
    errors: list[BaseException] = []
    threads: set[str] = set()

    def relay(msg: JointState) -> None:
        threads.add(threading.current_thread().name)
        sample = from_joint_state(msg, 1024.0)
        out.publish(
            to_joint_state(LoopSample(step=sample.step, position=2 * sample.position), 1024.0)
        )

    def sink(msg: JointState) -> None:
        sample = from_joint_state(msg, 1024.0)
        if sample.step == 3:
            raise RuntimeError('step 3 is refused')
        seen.append(sample.step)

    loop.take(
        relay_node.create_subscription(JointState, TOPIC_COMMAND, relay, LOOP_QOS),
        on_error=errors.append,
    )
    loop.take(
        sink_node.create_subscription(JointState, TOPIC_MEASURED, sink, LOOP_QOS),
        on_error=errors.append,
    )
    source = rclpy.create_node('source')
    command = source.create_publisher(JointState, TOPIC_COMMAND, LOOP_QOS)
    loop.start()
    try:
        _wait(lambda: command.get_subscription_count() == 1 and out.get_subscription_count() == 1)
        with pytest.raises(RuntimeError, match='before the loop starts'):
            loop.take(
                relay_node.create_subscription(JointState, 'x', relay, LOOP_QOS), on_error=print
            )
        for step in range(6):
            command.publish(to_joint_state(LoopSample(step=step, position=0.001 * step), 1024.0))
            time.sleep(0.02)
        _wait(lambda: len(errors) == 1 and len(seen) >= 3)
        time.sleep(0.2)
    finally:
        loop.stop()
        loop.destroy()
        source.destroy_node()
    assert threads == {'rths-loop'}  # taken on the loop thread, not by an executor
    assert isinstance(errors[0], RuntimeError)
    assert 'step 3' in str(errors[0])
    assert seen == [0, 1, 2]  # the failing subscription is not taken from any more


@pytest.mark.ros
def test_call_soon_runs_on_the_loop_thread_in_order_and_reports_an_error(context):
    """What another thread decides (the step that starts a run) runs on the loop thread."""
    loop = LoopThread()
    node = loop.loop_node('caller_loop')
    loop.take(
        node.create_subscription(JointState, TOPIC_COMMAND, lambda m: None, LOOP_QOS),
        on_error=print,
    )
    ran: list[tuple[int, str]] = []
    errors: list[BaseException] = []

    def call(k: int) -> None:
        ran.append((k, threading.current_thread().name))
        if k == 1:
            raise ValueError('call 1 fails')

    loop.start()
    try:
        for k in range(3):
            loop.call_soon(lambda k=k: call(k), on_error=errors.append)
        _wait(lambda: len(ran) == 3)
    finally:
        loop.stop()
        loop.destroy()
    assert ran == [(0, 'rths-loop'), (1, 'rths-loop'), (2, 'rths-loop')]
    assert [str(e) for e in errors] == ['call 1 fails']  # and the calls after it still ran


@pytest.mark.ros
def test_local_hops_hand_a_step_over_in_order_and_still_publish_it(context):
    """local_hops (the composed container): a relay and a failing sink in one process get the
    messages straight from the loop publishers, in order, on the loop thread, with no DDS
    reader of their own; a DDS reader elsewhere (the recorder) still gets every message."""
    from rths_msgs_py.runtime.wire import decode_loop_sample, encode_loop_sample

    loop = LoopThread(local_hops=True)
    relay_node = loop.loop_node('relay_loop')
    sink_node = loop.loop_node('sink_loop')
    command = loop.publisher(relay_node, TOPIC_COMMAND)
    measured = loop.publisher(relay_node, TOPIC_MEASURED)
    order: list[tuple[str, int]] = []
    errors: list[BaseException] = []
    threads: set[str] = set()

    def relay(data: bytes) -> None:
        threads.add(threading.current_thread().name)
        sample = decode_loop_sample(data, 1024.0)
        order.append(('relay', sample.step))
        measured.publish(
            encode_loop_sample(LoopSample(step=sample.step, position=2 * sample.position), 1024.0)
        )

    def sink(data: bytes) -> None:
        sample = decode_loop_sample(data, 1024.0)
        if sample.step == 3:
            raise RuntimeError('step 3 is refused')
        order.append(('sink', sample.step))

    relay_sub = loop.subscribe(relay_node, TOPIC_COMMAND, relay, on_error=errors.append)
    loop.subscribe(sink_node, TOPIC_MEASURED, sink, on_error=errors.append)
    recorder = rclpy.create_node('recorder')
    recorded: list[float] = []
    recorder.create_subscription(
        JointState, TOPIC_MEASURED, lambda m: recorded.append(m.position[0]), LOOP_QOS
    )
    loop.start()
    try:
        # matched: the local readers count as readers, the recorder over DDS as well
        _wait(lambda: measured.get_subscription_count() == 2)
        assert command.get_subscription_count() == 1  # the relay only, not over DDS
        assert relay_sub.get_publisher_count() == 1
        with pytest.raises(RuntimeError, match='before the loop starts'):
            loop.subscribe(relay_node, 'x', relay, on_error=print)
        for step in range(6):  # from this thread, as the substructure's step 0
            command.publish(
                encode_loop_sample(LoopSample(step=step, position=0.001 * step), 1024.0)
            )
            time.sleep(0.02)
        _wait(lambda: len(errors) == 1 and len(order) >= 9)
        deadline = time.monotonic() + 10
        while len(recorded) < 6 and time.monotonic() < deadline:
            rclpy.spin_once(recorder, timeout_sec=0.1)
    finally:
        loop.stop()
        loop.destroy()
        recorder.destroy_node()
    assert threads == {'rths-loop'}
    assert 'step 3' in str(errors[0])
    # each step relayed, then its measurement taken, before the next step
    assert order == [
        ('relay', 0),
        ('sink', 0),
        ('relay', 1),
        ('sink', 1),
        ('relay', 2),
        ('sink', 2),
        ('relay', 3),
        ('relay', 4),
        ('relay', 5),
    ]
    assert recorded == pytest.approx([0.002 * k for k in range(6)])


@pytest.mark.ros
def test_a_node_is_announced_ready_only_once_its_other_conditions_hold(context):
    """``also``: e.g. the compensator's design worker has made its imports (a run must not
    begin while it takes a CPU)."""
    node = rclpy.create_node('announcer_under_test')
    listener = rclpy.create_node('node_state_listener')
    states: list[dict] = []
    listener.create_subscription(
        String, TOPIC_NODE_STATE, lambda msg: states.append(from_status(msg)), LATCHED_QOS
    )
    worker_started = threading.Event()
    announcer = ReadinessAnnouncer(node, also=[worker_started.is_set])
    try:
        deadline = time.monotonic() + 1.0  # 50 ticks of its 20 ms timer
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.02)
            rclpy.spin_once(listener, timeout_sec=0.0)
        assert not announcer.ready
        assert states == []
        worker_started.set()
        deadline = time.monotonic() + 10.0
        while not states and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.02)
            rclpy.spin_once(listener, timeout_sec=0.02)
        assert announcer.ready
        assert states == [{'node': 'announcer_under_test', 'ready': True}]
    finally:
        node.destroy_node()
        listener.destroy_node()


def test_bag_writer_thread_writes_sqlite3_from_any_thread(tmp_path):
    """sqlite3 objects stay on the writer's thread; messages come from others."""
    bag = BagWriterThread(tmp_path / 'bag', storage='sqlite3')
    data = TYPESTORE.serialize_cdr(
        TYPESTORE.types['std_msgs/msg/String'](data='x'), 'std_msgs/msg/String'
    )
    writers = [
        threading.Thread(
            target=lambda i=i: [
                bag.write('/rths/run_state', i * 1000 + k, data) for k in range(100)
            ]
        )
        for i in range(3)
    ]
    for w in writers:
        w.start()
    for w in writers:
        w.join()
    bag.set_custom_data('rths.run_info', '{"steps": 1}')
    bag.close()
    bag.close()  # idempotent
    assert bag.counts['/rths/run_state'] == 300
    with Reader(tmp_path / 'bag') as reader:
        assert sum(1 for _ in reader.messages()) == 300
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['custom_data'] == {'rths.run_info': '{"steps": 1}'}


def test_bag_writer_thread_keeps_a_storage_failure_and_what_came_before(tmp_path):
    bag = BagWriterThread(tmp_path / 'bag')
    data = TYPESTORE.serialize_cdr(
        TYPESTORE.types['std_msgs/msg/String'](data='x'), 'std_msgs/msg/String'
    )
    bag.write('/rths/run_state', 1, data)
    bag.counts['/not/a/topic'] = 0
    bag.write('/not/a/topic', 2, data)  # the storage has no such connection: fails on its thread
    _wait(lambda: bag.error is not None)
    with pytest.raises(KeyError, match='/not/a/topic'):
        bag.write('/rths/run_state', 3, data)
    with pytest.raises(KeyError):
        bag.close()
    with Reader(tmp_path / 'bag') as reader:
        assert [t for _, t, _ in reader.messages()] == [1]


def test_bag_writer_thread_refuses_an_existing_folder_in_the_callers_thread(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(ValueError, match='exists already'):
        BagWriterThread(tmp_path / 'bag')
