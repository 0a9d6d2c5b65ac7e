"""Real-time settings of a loop process: parsed, applied to a thread, read back, refused."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import pytest

from rths_msgs_py.runtime.realtime import (
    CPU_LATENCY_DEVICE,
    CPU_LATENCY_MAX_US,
    REALTIME_PARAMETERS,
    REALTIME_SWITCH_INTERVAL_S,
    CpuLatencyRequest,
    RealtimeError,
    RealtimeSettings,
    apply_to_thread,
    cpu_latency_limit_us,
    thread_in_force,
    wait_until,
)
from rths_substructure.experiment.config import load_experiment
from rths_substructure.graph.launch import composes

from helpers import (
    CHILDREN,
    CONFIG,
    MACHINE_CPU_LATENCY,
    cpu_latency_requests_possible,
    run_rths,
    write_experiment,
)

pytestmark = pytest.mark.xdist_group(MACHINE_CPU_LATENCY)

LINUX_ROOT = sys.platform.startswith('linux') and os.geteuid() == 0
CPU_LATENCY_REQUESTS = cpu_latency_requests_possible()


def _values(**given: object) -> dict[str, object]:
    return {
        spec.name: given.get(spec.name.split('.')[1], spec.default) for spec in REALTIME_PARAMETERS
    }


def test_settings_from_the_parameters():
    settings = RealtimeSettings.from_parameters(
        _values(scheduling='fifo', priority=70, lock_memory=True, cpus='0-2,5', cpu_latency_us=0)
    )
    assert settings == RealtimeSettings(
        scheduling='fifo', priority=70, lock_memory=True, cpus=(0, 1, 2, 5), cpu_latency_us=0
    )
    assert RealtimeSettings.from_parameters(_values()).is_default
    assert RealtimeSettings().cpu_latency_us == -1  # a normal process asks nothing of the CPUs
    assert CpuLatencyRequest.asked_by(RealtimeSettings()) is None


@pytest.mark.parametrize('latency_us', [-2, CPU_LATENCY_MAX_US + 1])
def test_a_cpu_latency_out_of_range_is_refused_naming_the_field(latency_us):
    with pytest.raises(RealtimeError, match=r'realtime.cpu_latency_us: must be -1 \(no request'):
        RealtimeSettings(cpu_latency_us=latency_us)
    with pytest.raises(RealtimeError, match='cpu_latency_us: must be 0-2000000000 microseconds'):
        CpuLatencyRequest(latency_us)


@pytest.mark.parametrize(
    ('cpus', 'message'),
    [('one', 'expected CPU numbers'), ('3-1', "'3-1' is not a range"), ('-1', 'expected CPU')],
)
def test_a_malformed_cpu_list_is_refused_naming_the_field(cpus, message):
    with pytest.raises(RealtimeError, match='realtime.cpus') as err:
        RealtimeSettings.from_parameters(_values(cpus=cpus))
    assert message in str(err.value)


def _in_thread(settings: RealtimeSettings):
    out = []
    thread = threading.Thread(target=lambda: out.append(apply_to_thread(settings)))
    thread.start()
    thread.join()
    return out[0]


@pytest.mark.skipif(not LINUX_ROOT, reason='SCHED_FIFO needs root on Linux')
def test_fifo_and_affinity_are_the_threads_own_and_read_back():
    cpu = max(os.sched_getaffinity(0))
    before = sys.getswitchinterval()
    try:
        in_force = _in_thread(RealtimeSettings(scheduling='fifo', priority=42, cpus=(cpu,)))
        # a real-time loop thread gets the interpreter's lock within 0.1 ms, not Python's 5
        assert sys.getswitchinterval() == pytest.approx(REALTIME_SWITCH_INTERVAL_S) == 1e-4
    finally:
        sys.setswitchinterval(before)
    assert (in_force.scheduling, in_force.priority, in_force.cpus) == ('fifo', 42, (cpu,))
    assert in_force.refused == ()
    assert in_force.switch_interval_s == pytest.approx(REALTIME_SWITCH_INTERVAL_S)
    # the calling thread is untouched: policy and affinity are per thread
    here = thread_in_force()
    assert (here.scheduling, here.priority) == ('other', 0)
    assert len(here.cpus) == len(os.sched_getaffinity(0))


DDS_THREADS_SCHEDULED = CHILDREN / 'dds_threads_scheduled.py'


@pytest.mark.skipif(not LINUX_ROOT, reason='SCHED_FIFO needs root on Linux')
@pytest.mark.parametrize(('dds_threads', 'expected'), [('below_loop', 41), ('normal', 0)])
def test_the_dds_threads_go_one_priority_below_the_loop_thread(dds_threads, expected):
    """In a process of its own: this one may hold real DDS threads of earlier tests."""
    import json

    proc = subprocess.run(
        [sys.executable, str(DDS_THREADS_SCHEDULED), dds_threads],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    fifo = os.SCHED_FIFO if expected else os.SCHED_OTHER
    assert got['policies']['dds.shm.7411'] == [fifo, expected]
    assert got['policies']['python'] == [os.SCHED_OTHER, 0]  # only the threads named dds.*
    assert got['in_force']['dds_threads'] == [
        {
            'name': 'dds.shm.7411',
            'scheduling': 'fifo' if expected else 'other',
            'priority': expected,
        }
    ]
    assert got['in_force']['refused'] == []


@pytest.mark.skipif(not CPU_LATENCY_REQUESTS, reason='PM QoS requests need root on Linux')
def test_a_cpu_latency_request_holds_the_machines_limit_until_released():
    before = cpu_latency_limit_us()
    assert before is not None
    if before == 0:
        pytest.skip('another process holds a request of 0 already')
    request = CpuLatencyRequest(0)
    try:
        assert (request.held, request.refused) == (True, '')
        assert cpu_latency_limit_us() == 0  # the smallest request held is the machine's limit
        assert thread_in_force().cpu_latency_limit_us == 0
        assert thread_in_force().as_json()['cpu_latency_limit_us'] == 0
    finally:
        request.release()
    request.release()  # idempotent
    assert not request.held
    assert cpu_latency_limit_us() == before


HELD_THEN_KILLED = CHILDREN / 'latency_held_then_killed.py'


@pytest.mark.skipif(not CPU_LATENCY_REQUESTS, reason='PM QoS requests need root on Linux')
def test_a_cpu_latency_request_ends_with_its_process_however_it_ends():
    before = cpu_latency_limit_us()
    assert before is not None
    if before <= 7:
        pytest.skip('another process holds a request of 7 us or less already')
    proc = subprocess.Popen(
        [sys.executable, str(HELD_THEN_KILLED)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == 'held'
        assert cpu_latency_limit_us() == 7
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert cpu_latency_limit_us() == before


PROCESS_HOLD = CHILDREN / 'process_hold.py'


@pytest.mark.skipif(not CPU_LATENCY_REQUESTS, reason='PM QoS requests need root on Linux')
def test_a_process_hold_locks_memory_and_holds_the_cpu_latency_until_released():
    """In a process of its own: a locked pytest would keep its memory locked for the suite."""
    before = cpu_latency_limit_us()
    assert before is not None
    if before <= 7:
        pytest.skip('another process holds a request of 7 us or less already')
    done = subprocess.run(
        [sys.executable, str(PROCESS_HOLD)], capture_output=True, text=True, timeout=60, check=True
    )
    out = json.loads(done.stdout)
    assert out['none'] == [[], True, None, False]  # nothing asked, nothing taken
    assert out['taken'] == [[], 7, True, 7]
    assert out['released'] == [None, True, before]  # the CPUs idle again, the memory stays
    assert out['unlocked'] is False


def test_an_unknown_dds_threads_choice_is_refused_naming_the_field():
    with pytest.raises(RealtimeError, match='realtime.dds_threads: must be one of below_loop, '):
        RealtimeSettings.from_parameters(_values(dds_threads='high'))


def test_a_cpu_that_is_not_there_is_refused_and_the_thread_runs_on():
    in_force = _in_thread(RealtimeSettings(cpus=(4096,)))
    assert in_force.switch_interval_s == sys.getswitchinterval()  # not real-time: untouched
    assert len(in_force.refused) == 1
    assert in_force.refused[0].startswith('cpus [4096]: ')
    assert in_force.cpus == tuple(sorted(os.sched_getaffinity(0)))


REFUSED_WITHOUT_PRIVILEGE = CHILDREN / 'refused_without_privilege.py'


@pytest.mark.skipif(not LINUX_ROOT, reason='dropping privileges needs root')
def test_without_privilege_fifo_is_refused_and_said():
    import json
    import resource

    proc = subprocess.run(
        [sys.executable, str(REFUSED_WITHOUT_PRIVILEGE)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_MEMLOCK, (0, 0)),
    )
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got['in_force']['scheduling'] == 'other'
    (refusal,) = got['in_force']['refused']
    assert refusal.startswith('scheduling fifo 80: ')
    assert 'mlockall refused' in got['lock']
    held, why = got['latency']
    assert not held
    assert why.startswith(f'cpu_latency_us 0: {CPU_LATENCY_DEVICE}: ')  # and the OS's reason


def test_wait_until_returns_at_the_deadline_not_before():
    for spin_s in (0.0, 0.002):
        deadline = time.monotonic() + 0.02
        wait_until(deadline, spin_s=spin_s)
        late = time.monotonic() - deadline
        assert 0 <= late < 0.015, (spin_s, late)


def test_lock_step_composes_and_real_time_pacing_keeps_three_processes(tmp_path):
    lockstep = load_experiment(write_experiment(tmp_path / 'l.yaml', duration_s=1.0))
    assert composes(lockstep)
    assert not composes(lockstep, remote=frozenset({'actuator_sim'}))
    assert not composes(load_experiment(CONFIG / 'tracking_blwn_realtime.yaml'))


def test_compose_and_processes_together_are_refused(tmp_path):
    proc = run_rths(
        'run', CONFIG / 'tracking_blwn.yaml', '--out', tmp_path, '--compose', '--processes'
    )
    assert proc.returncode == 2
    assert 'not allowed with argument' in proc.stderr
    assert not (tmp_path / 'bag').exists()


@pytest.mark.slow
def test_composed_nodes_that_disagree_are_refused(tmp_path):
    config = write_experiment(
        tmp_path / 'd.yaml',
        duration_s=1.0,
        compensator={'realtime.priority': 70},
    )
    proc = run_rths('run', config, '--out', tmp_path / 'out', '--compose', timeout=120)
    assert proc.returncode != 0
    log = (tmp_path / 'out' / 'logs' / 'loop_container.log').read_text()
    assert 'realtime: the nodes of one process ask for different settings' in log
    assert 'set them once under /**' in log
