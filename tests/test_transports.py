"""The Fast DDS profile of the node processes: its settings, Fast DDS applying them, its variant."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rths_msgs_py.runtime.transports import (
    FASTDDS_PROFILE,
    ProfileError,
    profile_without_nack_suppression,
    use_rths_transports,
)

from helpers import isolated_env

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def writer_time_s(profile: Path, name: str) -> float:
    """A duration of the default data writer's ``times`` in ``profile``, in seconds."""
    times = ET.parse(profile).getroot().find('p:data_writer/p:times', NS)
    assert times is not None
    element = times.find(f'p:{name}', NS)
    assert element is not None, name
    return (
        int(element.findtext('p:sec', '0', NS)) + int(element.findtext('p:nanosec', '0', NS)) / 1e9
    )


def test_node_processes_use_the_rths_transports_unless_the_user_chose_them():
    environ: dict[str, str] = {}
    assert use_rths_transports(environ)
    assert environ == {'FASTRTPS_DEFAULT_PROFILES_FILE': str(FASTDDS_PROFILE)}
    for chosen in (
        {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'},
        {'FASTRTPS_DEFAULT_PROFILES_FILE': 'x'},
        {'FASTDDS_DEFAULT_PROFILES_FILE': 'x', 'FASTRTPS_DEFAULT_PROFILES_FILE': 'y'},
    ):
        environ = dict(chosen)
        assert not use_rths_transports(environ)
        assert environ == chosen


def test_a_profile_named_by_fast_dds_3s_variable_is_put_where_fast_dds_2_14_reads_it():
    environ = {'FASTDDS_DEFAULT_PROFILES_FILE': '/lab/profile.xml'}
    assert not use_rths_transports(environ)
    assert environ == {
        'FASTDDS_DEFAULT_PROFILES_FILE': '/lab/profile.xml',
        'FASTRTPS_DEFAULT_PROFILES_FILE': '/lab/profile.xml',
    }


def test_the_profile_is_the_default_one_and_sets_heartbeat_nack_suppression_and_queue():
    root = ET.parse(FASTDDS_PROFILE).getroot()
    for kind in ('participant', 'data_writer'):
        element = root.find(f'p:{kind}', NS)
        assert element is not None, kind
        assert element.get('is_default_profile') == 'true', kind  # else it applies to no entity
    assert writer_time_s(FASTDDS_PROFILE, 'heartbeatPeriod') == 0.05
    assert writer_time_s(FASTDDS_PROFILE, 'nackSupressionDuration') == 0.01
    capacity = root.findtext(
        'p:transport_descriptors/p:transport_descriptor/p:port_queue_capacity', None, NS
    )
    assert capacity == '16384'


def test_the_baseline_profile_differs_only_in_its_nack_suppression(tmp_path):
    out = profile_without_nack_suppression(tmp_path / 'baseline.xml')
    assert writer_time_s(out, 'nackSupressionDuration') == 0.0
    assert writer_time_s(out, 'heartbeatPeriod') == 0.05

    def without_nack_suppression(path: Path) -> list[tuple[str, str, dict[str, str]]]:
        root = ET.parse(path).getroot()
        times = root.find('p:data_writer/p:times', NS)
        assert times is not None
        times.remove(times.find('p:nackSupressionDuration', NS))
        return [(e.tag, (e.text or '').strip(), dict(e.attrib)) for e in root.iter()]

    assert without_nack_suppression(out) == without_nack_suppression(FASTDDS_PROFILE)


@pytest.mark.parametrize('copies', [0, 2])
def test_the_baseline_refuses_a_profile_without_one_nack_suppression(tmp_path, copies):
    element = '<nackSupressionDuration><sec>0</sec><nanosec>5</nanosec></nackSupressionDuration>'
    profile = tmp_path / 'profile.xml'
    profile.write_text(f'<profiles>{element * copies}</profiles>', encoding='utf-8')
    with pytest.raises(ProfileError, match=f'set {copies} times, expected once'):
        profile_without_nack_suppression(tmp_path / 'out.xml', profile=profile)
    assert not (tmp_path / 'out.xml').exists()


def participant_log(profile: Path) -> str:
    """What Fast DDS says while a node starts with ``profile`` (a process of its own)."""
    env = {**isolated_env(), 'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}
    script = (
        'import rclpy\n'
        'from rclpy.node import Node\n'
        'rclpy.init()\n'
        "node = Node('profile_check')\n"
        "node.create_publisher(__import__('std_msgs.msg').msg.String, 'profile_check', 10)\n"
        'node.destroy_node()\n'
        'rclpy.shutdown()\n'
        "print('node made')\n"
    )
    done = subprocess.run(
        [sys.executable, '-c', script],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout + done.stderr


@pytest.mark.ros
def test_fast_dds_takes_the_profile_and_its_baseline_without_a_parse_error(tmp_path):
    """Fast DDS falls back to its defaults on a profile it cannot parse, and says so."""
    broken = tmp_path / 'broken.xml'
    broken.write_text(
        FASTDDS_PROFILE.read_text(encoding='utf-8').replace(
            '<nanosec>10000000</nanosec>', '<nanosec>ten ms</nanosec>'
        ),
        encoding='utf-8',
    )
    assert 'XMLPARSER' in participant_log(broken)  # the check below can fail
    for profile in (FASTDDS_PROFILE, profile_without_nack_suppression(tmp_path / 'b.xml')):
        log = participant_log(profile)
        assert 'node made' in log
        assert 'XMLPARSER' not in log, log


WRITES = 2000

READER = """
import sys, time
import rclpy
from rclpy.node import Node
from std_msgs.msg import String
from rths_msgs_py.runtime.ros import LOOP_QOS
rclpy.init()
node = Node('wake_reader')
got = [0]
node.create_subscription(String, 'wake_check', lambda _: got.__setitem__(0, got[0] + 1), LOOP_QOS)
deadline = time.monotonic() + 60
while got[0] < int(sys.argv[1]) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.1)
print(got[0], flush=True)
"""

WRITER = """
import json, sys, time
from pathlib import Path
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from std_msgs.msg import String
from rths_msgs_py.runtime.ros import LOOP_QOS
rclpy.init()
node = Node('wake_writer')
publisher = node.create_publisher(String, 'wake_check', LOOP_QOS)
deadline = time.monotonic() + 30
while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
    time.sleep(0.01)
time.sleep(0.3)

def event_thread_switches():
    total = 0
    for task in Path('/proc/self/task').iterdir():
        if (task / 'comm').read_text().startswith('dds.ev'):
            for line in (task / 'status').read_text().splitlines():
                if line.startswith('voluntary_ctxt_switches'):
                    total += int(line.split()[1])
    return total

before = event_thread_switches()
for i in range(int(sys.argv[1])):
    publisher.publish(String(data=str(i)))
    time.sleep(0.0005)
acked = publisher.wait_for_all_acked(Duration(seconds=20))
print(json.dumps({'switches': event_thread_switches() - before, 'acked': acked}), flush=True)
"""


def event_thread_wakes(profile: Path) -> tuple[int, int]:
    """Fast DDS's event-thread wake-ups while a node writes :data:`WRITES` samples to a reader
    in another process, both with ``profile``; and how many the reader received."""
    env = {**isolated_env(), 'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}
    reader = subprocess.Popen(
        [sys.executable, '-c', READER, str(WRITES)], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        written = subprocess.run(
            [sys.executable, '-c', WRITER, str(WRITES)],
            check=True,
            env=env,
            capture_output=True,
            text=True,
            timeout=90,
        )
        out, _ = reader.communicate(timeout=60)
    finally:
        reader.kill()
        reader.wait()
    result = json.loads(written.stdout.strip().splitlines()[-1])
    assert result['acked']
    return int(result['switches']), int(out.strip())


@pytest.mark.ros
def test_the_nack_suppression_spares_fast_dds_event_thread_a_wake_up_per_write(tmp_path):
    """With Fast DDS's 0 s every write to another process's reliable reader wakes the thread.

    The writes are paced (0.5 ms apart) and both runs last about as long, so that the timers'
    own wake-ups are alike in both.
    """
    baseline = profile_without_nack_suppression(tmp_path / 'nack_0.xml')
    wakes_0, received_0 = event_thread_wakes(baseline)
    wakes, received = event_thread_wakes(FASTDDS_PROFILE)
    assert received_0 == received == WRITES
    assert wakes_0 > 0.9 * WRITES  # about one a write
    # the timer and the heartbeats only, a few hundred a second (measured: 7 times fewer)
    assert wakes < wakes_0 / 3, (wakes, wakes_0)
