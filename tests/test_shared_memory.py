"""Fast DDS ports a killed process left are found and removed; live ones are kept
(rths_msgs_py.runtime.shared_memory)."""

from __future__ import annotations

import fcntl
import os
import re
import signal
import subprocess
import sys

import pytest

from rths_msgs_py.runtime.shared_memory import (
    SHARED_MEMORY,
    domain_ports,
    remove_stale_ports,
    stale_ports,
)

from helpers import CHILDREN, isolated_env, wait_for_line

PORT_FILE = re.compile(r'(?:sem\.)?fastrtps_port(\d+)(?:_el|_sl|_mutex)?')


def _port_files(directory, port, *, lock='_el', semaphore=True):
    names = [f'fastrtps_port{port}']
    if lock:
        names.append(f'fastrtps_port{port}{lock}')
    if semaphore:
        names.append(f'sem.fastrtps_port{port}_mutex')
    for name in names:
        (directory / name).write_bytes(b'')
    return names


def test_a_domains_ports_are_its_250_rtps_numbers():
    assert domain_ports(0) == range(7400, 7650)
    assert domain_ports(5) == range(8650, 8900)
    assert domain_ports(232) == range(65400, 65536)  # the last domain: up to 16 bits


def test_ports_no_process_holds_are_stale_and_held_ones_and_other_domains_are_not(tmp_path):
    held_exclusive = _port_files(tmp_path, 8660)
    held_shared = _port_files(tmp_path, 8662, lock='_sl')
    unheld = _port_files(tmp_path, 8661)
    no_lock_file = _port_files(tmp_path, 8663, lock=None)
    semaphore_only = [f'sem.fastrtps_port{8665}_mutex']
    (tmp_path / semaphore_only[0]).write_bytes(b'')
    other_domain = _port_files(tmp_path, 8911, lock=None)
    listener = os.open(tmp_path / 'fastrtps_port8660_el', os.O_RDONLY)
    reader = os.open(tmp_path / 'fastrtps_port8662_sl', os.O_RDONLY)
    try:
        fcntl.flock(listener, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(reader, fcntl.LOCK_SH | fcntl.LOCK_NB)
        assert stale_ports(5, directory=tmp_path) == [8661, 8663, 8665]
        assert remove_stale_ports(5, directory=tmp_path) == [8661, 8663, 8665]
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == sorted(held_exclusive + held_shared + other_domain)
        assert not any((tmp_path / name).exists() for name in unheld + no_lock_file)
    finally:
        os.close(listener)
        os.close(reader)
    assert remove_stale_ports(5, directory=tmp_path) == [8660, 8662]  # their holder is gone


def test_a_missing_folder_has_no_stale_ports(tmp_path):
    assert stale_ports(0, directory=tmp_path / 'absent') == []


NODE_SCRIPT = CHILDREN / 'shared_memory_user.py'


@pytest.mark.ros
@pytest.mark.skipif(not SHARED_MEMORY.is_dir(), reason='no /dev/shm')
def test_a_live_participants_ports_are_kept_and_a_killed_ones_are_removed():
    env = isolated_env()
    domain = int(env['ROS_DOMAIN_ID'])

    def start():
        return subprocess.Popen(
            [sys.executable, str(NODE_SCRIPT)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )

    node = start()
    try:
        wait_for_line(node, 'up', timeout=60.0)
        ports = domain_ports(domain)
        opened = {
            int(name.removeprefix('fastrtps_port').removesuffix('_el'))
            for name in os.listdir(SHARED_MEMORY)
            if name.startswith('fastrtps_port') and name.endswith('_el')
        } & set(ports)
        assert opened  # the participant listens on shared-memory ports of its domain
        assert not set(stale_ports(domain)) & opened
        node.send_signal(signal.SIGKILL)
        node.wait(timeout=10)
        assert opened <= set(remove_stale_ports(domain))
        left = {int(m[1]) for n in os.listdir(SHARED_MEMORY) if (m := PORT_FILE.fullmatch(n))}
        assert not left & opened  # segment, lock files and semaphore all gone
        node = start()  # the domain works after the removal
        wait_for_line(node, 'up', timeout=60.0)
        assert not set(stale_ports(domain)) & opened  # the new participant took them again
    finally:
        node.kill()
        node.wait()
