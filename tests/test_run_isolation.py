"""One run per ROS 2 domain (issue 32, case 1): runs that share a domain are refused or told apart.

Two runs on one domain would record each other (the same topic names). The launcher holds a
lock of the domain on this computer for its run's length; a second launcher is refused before
anything starts, naming the first. A bag that holds two runs anyway (a run launched by other
means) is refused by the analysis, naming both; each run's ``/rths/run_info`` carries an id of
its own.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rths_msgs_py.contract import TOPIC_RUN_INFO, encode_status
from rths_msgs_py.runtime.domain import (
    DomainInUseError,
    domain_lock_path,
    hold_domain,
    look_at_domain,
)
from rths_msgs_py.runtime.shared_memory import SHARED_MEMORY, domain_ports
from rths_substructure.recording.bag import TYPESTORE, BagRecorder
from rths_substructure.recording.recorded_run import read_run
from rths_substructure.recording.salvage import BagReadError

from helpers import CHILDREN, RTHS, isolated_env, run_rths, write_experiment

HOLD = CHILDREN / 'domain_holder.py'


def test_a_held_domain_is_refused_naming_its_run_and_free_again_after(tmp_path):
    domain = 200 + os.getpid() % 30
    with hold_domain(domain, out_dir=tmp_path / 'first'):
        holder = json.loads(domain_lock_path(domain).read_text())
        assert holder['out_dir'] == str((tmp_path / 'first').resolve())
        assert holder['pid'] == os.getpid()
        with (
            pytest.raises(DomainInUseError) as refused,
            hold_domain(domain, out_dir=tmp_path / 'second'),
        ):
            pytest.fail('a held domain was held twice')
        assert f'domain {domain} is in use by another run on this computer' in str(refused.value)
        assert str((tmp_path / 'first').resolve()) in str(refused.value)
        assert f'process {os.getpid()}' in str(refused.value)
    with hold_domain(domain, out_dir=tmp_path / 'third'):  # released: free again
        pass


def test_a_killed_launcher_frees_its_domain(tmp_path):
    """The kernel releases the lock of a launcher however it ends (SIGKILL here)."""
    domain = 200 + (os.getpid() + 7) % 30
    holder = subprocess.Popen(
        [sys.executable, str(HOLD), str(domain), str(tmp_path / 'first')],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None
        assert holder.stdout.readline().strip() == 'held'
        with (
            pytest.raises(DomainInUseError, match=f'process {holder.pid} '),
            hold_domain(domain, out_dir=tmp_path / 'second'),
        ):
            pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=10)
    with hold_domain(domain, out_dir=tmp_path / 'second'):
        pass


def _bag_of_two_runs(path: Path) -> Path:
    string = TYPESTORE.types['std_msgs/msg/String']
    bag = BagRecorder(path)
    for i, run_id in enumerate(('aaaaaaaaaaaa', 'bbbbbbbbbbbb')):
        info = {
            'run_id': run_id,
            'mode': 'tracking',
            'rate_hz': 1024.0,
            'steps': 100 + i,
            'band_hz': [0.0, 20.0],
            'pacing': 'lockstep',
            'signal': {'source': 'blwn', 'seed': i + 1},
        }
        raw = TYPESTORE.serialize_cdr(string(data=encode_status(info)), string.__msgtype__)
        bag.write(TOPIC_RUN_INFO, 1_700_000_000_000_000_000 + i, bytes(raw))
    bag.close()
    return path


def test_a_bag_holding_two_runs_is_refused_naming_both(tmp_path):
    bag = _bag_of_two_runs(tmp_path / 'bag')
    with pytest.raises(BagReadError) as refused:
        read_run(bag)
    text = str(refused.value)
    assert 'the bag holds 2 runs' in text
    assert 'run aaaaaaaaaaaa: tracking test of 100 steps at 1024 Hz (blwn, seed 1)' in text
    assert 'run bbbbbbbbbbbb: tracking test of 101 steps at 1024 Hz (blwn, seed 2)' in text
    proc = run_rths('analyze', bag)
    assert proc.returncode != 0
    assert 'Traceback' not in proc.stderr
    assert 'the bag holds 2 runs' in proc.stdout + proc.stderr


@pytest.mark.ros
@pytest.mark.slow
def test_a_second_run_on_the_domain_is_refused_and_the_first_records_only_itself(tmp_path):
    """Two ``rths run`` 3 s apart on one domain: the second refuses in one line naming the
    first, starts nothing and writes nothing; the first completes with its own run only. The
    domain's look (for runs with nodes on other computers) sees the first run's nodes, its
    description and its recorder's folder. A port of the domain that a killed process left
    is removed before the first run's nodes start, and said."""
    env = isolated_env()
    first_out = tmp_path / 'first'
    config = write_experiment(tmp_path / 'test.yaml', duration_s=12.0)
    left_port = domain_ports(int(env['ROS_DOMAIN_ID']))[-1]
    left = [
        SHARED_MEMORY / f'fastrtps_port{left_port}',
        SHARED_MEMORY / f'sem.fastrtps_port{left_port}_mutex',
    ]
    for path in left:
        path.write_bytes(b'')
    first = subprocess.Popen(
        [str(RTHS), 'run', str(config), '--out', str(first_out), '--processes', '--no-figures'],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # 3 s apart, and not before the first holds the domain (a loaded machine starts it late)
        started = time.monotonic()
        lock = domain_lock_path(int(env['ROS_DOMAIN_ID']))
        while f'"pid": {first.pid}' not in (lock.read_text() if lock.is_file() else ''):
            assert time.monotonic() < started + 60, 'the first run never took the domain'
            time.sleep(0.05)
        time.sleep(max(0.0, 3.0 - (time.monotonic() - started)))
        second = run_rths('run', config, '--out', tmp_path / 'second', env=env, timeout=120)
        assert second.returncode == 2, second.stdout + second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1, second.stderr
        assert 'is in use by another run on this computer' in lines[0]
        assert str(first_out.resolve()) in lines[0]
        assert f'process {first.pid} ' in lines[0]
        assert not (tmp_path / 'second').exists()
        deadline = time.monotonic() + 60
        wanted = {'/substructure', '/recorder', '/compensator', '/actuator_sim'}
        peers = look_at_domain(int(env['ROS_DOMAIN_ID']))
        # its run_info once it starts, and every node once discovery has found it (a look is a
        # moment of an asynchronous discovery: under load a node can be missing from one)
        while not (peers.runs and wanted <= set(peers.nodes)) and time.monotonic() < deadline:
            peers = look_at_domain(int(env['ROS_DOMAIN_ID']))
        said = peers.describe_other_run()
        assert wanted <= set(peers.nodes), peers
        assert 'signal test of 12288 steps at 1024 Hz (blwn, seed 1)' in said, said
        assert str(first_out / 'bag') in said, said
        stdout, stderr = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait(timeout=30)
        for path in left:
            path.unlink(missing_ok=True)
    assert first.returncode == 0, stderr
    said = f'removed the shared-memory port {left_port} of domain {env["ROS_DOMAIN_ID"]}, left'
    assert said in stdout + stderr
    assert not any(path.exists() for path in left)
    run = read_run(first_out / 'bag')
    assert run.run_info['run_id'] == peers.runs[0]['run_id']
    assert len(run.run_info['run_id']) == 12
    assert all(a.clean and a.received == 12288 for a in run.audits.values())
