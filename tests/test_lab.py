"""Running it as a lab does: switching compensators while a test runs, through the graph."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

from rths_msgs_py.runtime.process_settings import STACKS_SIGNAL
from rths_msgs_py.runtime.realtime import cpu_latency_limit_us
from rths_substructure.recording.recorded_run import loop_arrays, read_run

from helpers import (
    CHILDREN,
    CONFIG,
    MACHINE_CPU_LATENCY,
    RTHS,
    assert_no_process_left,
    cpu_latency_requests_possible,
    isolated_env,
    run_rths,
    run_with_fake_node,
    standalone_compensator,
    wait_until_started,
    write_experiment,
)

pytestmark = pytest.mark.ros


def test_switching_the_compensator_while_a_test_runs(tmp_path, identified_model2):
    config = write_experiment(
        tmp_path / 'switch.yaml',
        duration_s=120.0,  # longer than the checks take: ended by Ctrl-C
        compensator={'type': 'none', 'model_file': str(identified_model2)},
    )
    out = tmp_path / 'out'
    env = isolated_env()
    run = subprocess.Popen(
        [str(RTHS), 'run', str(config), '--out', str(out), '--processes', '--no-figures'],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_until_started(out)
        time.sleep(3.0)  # a few thousand steps without compensation
        switched = run_rths('param', 'set', 'compensator', 'type', 'zpetc', env=env, timeout=60)
        assert switched.returncode == 0, switched.stderr
        got = run_rths('param', 'get', 'compensator', 'type', env=env, timeout=60)
        assert got.stdout.strip() == 'zpetc', got.stderr
        # the paper's unbounded FIR (n = 200, fc = 64 Hz): made, but above the node's
        # gain_limit; refused with its peak and a limit that would accept it, ZPETC runs on
        fir = run_rths('param', 'set', 'compensator', 'type', 'fir', env=env, timeout=120)
        assert fir.returncode == 1, fir.stderr
        assert 'above gain_limit 1000; refused' in fir.stderr, fir.stderr
        assert 'set gain_limit to' in fir.stderr, fir.stderr
        refused = run_rths('param', 'set', 'compensator', 'fc_hz', '600', env=env, timeout=60)
        assert refused.returncode == 1, refused.stderr
        assert 'fc_hz' in refused.stderr
        # n_taps is not ZPETC's: accepted, and no switch (no third segment below)
        taps = run_rths('param', 'set', 'compensator', 'n_taps', '3', env=env, timeout=60)
        assert taps.returncode == 0, taps.stderr
        # a design that cannot be made, asked for while the test runs: refused with the
        # reason, and ZPETC runs on (the segments and the ZPETC segment's delay below)
        fir = run_rths('param', 'set', 'compensator', 'type', 'fir', env=env, timeout=120)
        assert fir.returncode == 1, fir.stderr
        assert 'infeasible: no 3-tap FIR' in fir.stderr, fir.stderr
        still = run_rths('param', 'get', 'compensator', 'type', env=env, timeout=60)
        assert still.stdout.strip() == 'zpetc', (still.stdout, still.stderr)
        time.sleep(3.0)  # seconds of ZPETC to judge, then the operator ends the test (Ctrl-C)
        run.send_signal(signal.SIGINT)
        _, stderr = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.terminate()
            run.wait(timeout=30)
    assert run.returncode == 1, stderr
    assert 'interrupted' in stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['outcome'] == 'interrupted'
    kinds = [s['compensator'] for s in analysis['segments']]
    assert kinds == ['none', 'zpetc']
    none, zpetc = analysis['segments']
    assert none['steps'] > 2048
    assert zpetc['start_step'] == none['steps']
    assert zpetc['delay_ms'] < none['delay_ms'] - 5.0  # ZPETC removes most of the lag
    assert none['lost_steps'] == zpetc['lost_steps'] == 0
    arrays = loop_arrays(read_run(out / 'bag'))
    command = arrays['command']
    at = zpetc['start_step']
    desired = arrays['desired']
    # no bump: the switching step still gives the old filter's output (none: the desired
    # displacement), and the fade of the difference starts from there
    assert abs(command[at] - desired[at]) <= 1e-9 * np.max(np.abs(desired))
    assert abs(command[at] - command[at - 1]) <= np.max(np.abs(np.diff(desired)))
    assert_no_process_left(out)


def test_rths_param_lists_gets_and_refuses_out_of_range_values(tmp_path):
    env = isolated_env()
    with standalone_compensator(env):
        listed = run_rths('param', 'list', 'compensator', env=env, timeout=60)
        assert {'type', 'n_taps', 'switch.blend_s'} <= set(listed.stdout.split()), listed.stderr
        got = run_rths('param', 'get', 'compensator', 'n_taps', env=env, timeout=60)
        assert got.stdout.strip() == '200'
        too_few = run_rths('param', 'set', 'compensator', 'n_taps', '0', env=env, timeout=60)
        assert too_few.returncode == 1
        assert too_few.stderr.startswith('refused:')
        read_only = run_rths('param', 'set', 'compensator', 'switch.blend_s', '1', env=env)
        assert read_only.returncode == 1
        missing = run_rths('param', 'get', 'compensator', 'no_such', env=env, timeout=60)
        assert missing.returncode == 2
        assert "has no parameter 'no_such'" in missing.stderr


def test_a_run_time_cut_off_the_model_predicts_worse_than_none_is_refused_with_both_figures():
    """fc_hz 2 under a running FIR: the redesign is refused with the predicted error and no
    compensation's (as rths design refuses it), and the node runs on with its design."""
    env = isolated_env()
    model = CONFIG / 'models' / 'model2_identified.yaml'
    args = ('-p', 'type:=fir', '-p', f'model_file:={model}', '-p', 'fc_hz:=20.0')
    with standalone_compensator(env, *args, '-p', 'gain_limit:=0.0'):
        low = run_rths('param', 'set', 'compensator', 'fc_hz', '2', env=env, timeout=120)
        assert low.returncode == 1, low.stderr
        assert re.search(
            r'predicts an RMS tracking error of [\d.]+ % over 0-10 Hz, above the [\d.]+ % of no '
            r'compensation; refused',
            low.stderr,
        ), low.stderr
        after = run_rths('param', 'get', 'compensator', 'fc_hz', env=env, timeout=60)
        assert after.stdout.strip() == '20.0', after.stderr


def _ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, timeout=10)


def _remove_abandoned_namespaces() -> None:
    """Delete this test's namespaces a killed run left, those with no process in them.

    A suite stopped by SIGKILL never runs the fixture's cleanup; a left namespace whose name
    a later worker's pid maps to would make that run skip this test.
    """
    listed = subprocess.run(
        ['ip', 'netns', 'list'], capture_output=True, text=True, timeout=10, check=False
    )
    for line in listed.stdout.splitlines():
        name = line.split()[0] if line.split() else ''
        if not name.startswith(('rths_a', 'rths_b')):
            continue
        pids = subprocess.run(
            ['ip', 'netns', 'pids', name], capture_output=True, text=True, timeout=10, check=False
        )
        if not pids.stdout.strip():
            subprocess.run(
                ['ip', 'netns', 'del', name], capture_output=True, timeout=10, check=False
            )


@pytest.fixture
def two_hosts():
    """Two network namespaces joined by a veth pair: two 'computers' with no other network."""
    import os

    tag = f'{os.getpid() % 10000}'
    a, b = f'rths_a{tag}', f'rths_b{tag}'
    _remove_abandoned_namespaces()
    try:
        _ip('netns', 'add', a)
        _ip('netns', 'add', b)
    except (subprocess.CalledProcessError, FileNotFoundError, PermissionError) as err:
        pytest.skip(f'network namespaces unavailable here ({err})')
    try:
        _ip('link', 'add', f've{tag}a', 'netns', a, 'type', 'veth', 'peer', f've{tag}b', 'netns', b)
        for ns, dev, addr in ((a, f've{tag}a', '10.231.7.1/24'), (b, f've{tag}b', '10.231.7.2/24')):
            _ip('-n', ns, 'addr', 'add', addr, 'dev', dev)
            _ip('-n', ns, 'link', 'set', dev, 'up', 'multicast', 'on')
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)  # DDS discovery
        yield a, b
    finally:
        for ns in (a, b):
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True, timeout=10, check=False)


def test_the_actuator_on_another_host_over_a_veth_pair(tmp_path, two_hosts):
    from rths_substructure.experiment.config import load_experiment
    from rths_substructure.graph.launch import node_argv

    host_a, host_b = two_hosts
    config = write_experiment(
        tmp_path / 'remote.yaml', duration_s=2.0
    )  # what crosses, not how long
    env = isolated_env()
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'  # no shared memory: every byte crosses the veth
    actuator = subprocess.Popen(
        [
            'ip',
            'netns',
            'exec',
            host_a,
            *node_argv('actuator_sim', config, {'expected_recorders': 1}),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    out = tmp_path / 'out'
    hung = False
    try:
        run = subprocess.run(
            [
                'ip',
                'netns',
                'exec',
                host_b,
                str(RTHS),
                'run',
                str(config),
                '--out',
                str(out),
                '--remote',
                'actuator_sim',
                '--no-figures',
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=240,
            check=False,
        )
    finally:
        actuator.terminate()
        try:
            log, _ = actuator.communicate(timeout=30)
        except subprocess.TimeoutExpired:  # where it was stuck, then ended: nothing left behind
            actuator.send_signal(STACKS_SIGNAL)
            time.sleep(0.5)
            actuator.kill()
            log, _ = actuator.communicate()
            hung = True
    assert run.returncode == 0, run.stderr + log
    assert not hung, f'the remote actuator did not end on SIGTERM:\n{log}'
    assert actuator.returncode == 130, log  # ended by the signal, cleanly
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['complete']
    assert all(t['lost'] == 0 for t in analysis['topics'].values())
    recorded = loop_arrays(read_run(out / 'bag'))
    ref = load_experiment(config).run_in_process()
    np.testing.assert_allclose(recorded['displacement'], ref.displacement, rtol=0, atol=1e-15)
    assert_no_process_left(out)


FAKE_COMPENSATOR = CHILDREN / 'fake_compensator.py'


def test_the_actuator_holds_position_when_commands_stop(tmp_path):

    config = write_experiment(
        tmp_path / 'hang.yaml',
        duration_s=4.0,
        substructure={'measurement_timeout_s': 60.0},
        actuator_sim={'command_timeout_s': 0.5},
    )
    bag = tmp_path / 'bag'
    run_with_fake_node(
        FAKE_COMPENSATOR, '700', config, bag, real=('recorder', 'actuator_sim', 'substructure')
    )
    run = read_run(bag)
    # the actuator's watchdog (0.5 s) ended it, not the substructure's 60 s measurement timeout
    assert run.outcome.startswith('aborted: interlock of actuator_sim at step 700: no command')
    assert 'holding position' in run.outcome
    assert run.steps_run == 700
    assert np.all(np.isfinite(loop_arrays(run)['displacement']))


@pytest.mark.xdist_group(MACHINE_CPU_LATENCY)  # it compares the machine's limit before and after
def test_realtime_pacing_times_every_step_and_reports_it(tmp_path):
    from rths_substructure.bench.throughput import bag_span_s

    config = write_experiment(
        tmp_path / 'rt.yaml',
        duration_s=3.0,
        **{
            '/**': {
                'loop_rate_hz': 256.0,
                'realtime.scheduling': 'fifo',
                'realtime.priority': 61,
                'realtime.lock_memory': True,
                'realtime.cpu_latency_us': 0,
            }
        },
        substructure={'pacing': 'realtime', 'realtime.max_consecutive_misses': 100000},
    )
    out = tmp_path / 'out'
    requests_possible = cpu_latency_requests_possible()
    limit_before = cpu_latency_limit_us()
    polled: list[int | None] = []  # the machine's limit every 50 ms while the run runs
    running = threading.Event()
    running.set()

    def poll() -> None:
        while running.is_set():
            polled.append(cpu_latency_limit_us())
            time.sleep(0.05)

    poller = threading.Thread(target=poll)
    poller.start()
    try:
        proc = run_rths(
            'run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=200
        )
    finally:
        running.clear()
        poller.join()
    assert proc.returncode == 0, proc.stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    # the settings in force on each loop process's thread (three processes in real time)
    assert set(analysis['realtime']) == {'substructure', 'compensator', 'actuator_sim'}
    for node, in_force in analysis['realtime'].items():
        if os.geteuid() == 0:
            assert (in_force['scheduling'], in_force['priority']) == ('fifo', 61), node
            assert in_force['memory_locked'], node
            if requests_possible:  # idle CPUs polled while the loop ran
                assert in_force['refused'] == [], node
                assert in_force['cpu_latency_held_us'] == 0, node
                assert in_force['cpu_latency_limit_us'] == 0, node
            else:  # no such device, or not permitted here: said, and the run went on
                (refusal,) = in_force['refused']
                assert refusal.startswith('cpu_latency_us 0: '), node
                assert in_force['cpu_latency_held_us'] is None, node
            # the Fast DDS threads that carry the loop messages: one priority below the loop's
            dds = {(t['scheduling'], t['priority']) for t in in_force['dds_threads']}
            assert dds == {('fifo', 60)}, node
            assert any(t['name'].startswith('dds.shm.') for t in in_force['dds_threads']), node
        else:  # refused and said, the run went on
            assert in_force['scheduling'] == 'other', node
            assert in_force['refused'], node
    log = (out / 'logs' / 'compensator.log').read_text()
    assert 'realtime: loop thread ' in log
    if requests_possible:
        assert ', idle CPUs polling' in log
        assert cpu_latency_limit_us() == limit_before  # the run's requests ended with it
        if limit_before != 0:  # held for the loop's 3 s, not only at its start
            assert polled.count(0) >= 30, polled
    timing = analysis['timing']
    assert timing['pacing'] == 'realtime'
    assert timing['steps_timed'] == 768
    assert 0.05 < timing['latency_p50_ms'] < 3.9  # back within the 3.9 ms period, mostly
    assert timing['deadline_misses'] < 768 * 0.2
    (segment,) = analysis['segments']
    for key in ('deadline_misses', 'latency_p50_ms', 'latency_p99_ms', 'latency_p999_ms'):
        assert segment[key] is not None
    assert segment['latency_max_ms'] >= segment['latency_p999_ms'] >= segment['latency_p50_ms']
    # paced by the wall clock: 768 steps at 256 Hz take 3 s, where lock-step takes about 1.3 s
    assert bag_span_s(out / 'bag') == pytest.approx(767 / 256.0, abs=0.3)
    assert 'loop timing (realtime' in proc.stdout
    from rosbags.highlevel import AnyReader

    from rths_substructure.recording.bag import TYPESTORE

    with AnyReader([out / 'bag'], default_typestore=TYPESTORE) as reader:
        diag = [c for c in reader.connections if c.topic == '/diagnostics']
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(diag)]
    assert msgs
    keys = {v.key for v in msgs[-1].status[0].values}
    assert {'latency_p999_ms', 'deadline_misses'} <= keys
    assert_no_process_left(out)


def test_realtime_pacing_stops_after_consecutive_misses(tmp_path):
    config = write_experiment(
        tmp_path / 'rt_fast.yaml',
        duration_s=2.0,
        **{'/**': {'loop_rate_hz': 4096.0}},
        substructure={'pacing': 'realtime', 'realtime.max_consecutive_misses': 5},
    )
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=200)
    assert proc.returncode == 1
    analysis = json.loads((out / 'analysis.json').read_text())
    assert '6 steps in a row missed their deadline' in analysis['outcome']
    assert 6 <= analysis['steps_run'] < 8192
    assert np.all(np.isfinite(loop_arrays(read_run(out / 'bag'))['displacement']))
    assert_no_process_left(out)
