"""The Fast DDS profile of the node processes: what it sets, that Fast DDS takes it, its variant."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from rths_msgs_py.runtime.transports import (
    FASTDDS_PROFILE,
    ProfileError,
    profile_with_immediate_nack_responses,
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


def test_the_profile_sets_the_writers_heartbeat_and_nack_suppression():
    assert writer_time_s(FASTDDS_PROFILE, 'heartbeatPeriod') == 0.05
    assert writer_time_s(FASTDDS_PROFILE, 'nackSupressionDuration') == 0.01
    capacity = (
        ET.parse(FASTDDS_PROFILE)
        .getroot()
        .findtext('p:transport_descriptors/p:transport_descriptor/p:port_queue_capacity', None, NS)
    )
    assert capacity == '16384'


def test_the_baseline_profile_differs_only_in_its_nack_suppression(tmp_path):
    out = profile_with_immediate_nack_responses(tmp_path / 'baseline.xml')
    assert writer_time_s(out, 'nackSupressionDuration') == 0.0
    assert writer_time_s(out, 'heartbeatPeriod') == 0.05

    def without_nack_suppression(path: Path) -> list[tuple[str, str]]:
        root = ET.parse(path).getroot()
        times = root.find('p:data_writer/p:times', NS)
        assert times is not None
        times.remove(times.find('p:nackSupressionDuration', NS))
        return [(e.tag, (e.text or '').strip()) for e in root.iter()]

    assert without_nack_suppression(out) == without_nack_suppression(FASTDDS_PROFILE)


@pytest.mark.parametrize('copies', [0, 2])
def test_the_baseline_refuses_a_profile_without_one_nack_suppression(tmp_path, copies):
    element = '<nackSupressionDuration><sec>0</sec><nanosec>5</nanosec></nackSupressionDuration>'
    profile = tmp_path / 'profile.xml'
    profile.write_text(f'<profiles>{element * copies}</profiles>', encoding='utf-8')
    with pytest.raises(ProfileError, match=f'set {copies} times, expected once'):
        profile_with_immediate_nack_responses(tmp_path / 'out.xml', profile=profile)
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
    for profile in (FASTDDS_PROFILE, profile_with_immediate_nack_responses(tmp_path / 'b.xml')):
        log = participant_log(profile)
        assert 'node made' in log
        assert 'XMLPARSER' not in log, log
