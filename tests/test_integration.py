"""The node graph over DDS: three nodes and the recorder as processes, end to end.

Each run gets a ROS_DOMAIN_ID of its own and localhost-only discovery; every process started
is ended (``rths run`` stops its children; the tests check that none is left).
"""

from __future__ import annotations

import ast
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from rths_compensator.metrics import mean_delay
from rths_msgs_py.contract import LOOP_TOPICS, TOPIC_TYPES
from rths_msgs_py.models.plants import MODEL_1
from rths_msgs_py.status import read_status
from rths_substructure.dynamics.signals import STREAMED_ABOVE_S, NoiseSegments
from rths_substructure.experiment.config import load_experiment
from rths_substructure.graph.launch import NODE_MODULES
from rths_substructure.recording.recorded_run import loop_arrays, read_run

from helpers import (
    CHILDREN,
    RTHS,
    assert_no_process_left,
    isolated_env,
    param_client,
    run_rths,
    standalone_compensator,
    write_experiment,
)

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def tracking_run(tmp_path_factory):
    """A 6 s BLWN 0-20 Hz tracking test through the node graph as separate processes."""
    tmp = tmp_path_factory.mktemp('tracking')
    config = write_experiment(tmp / 'tracking.yaml', duration_s=6.0)
    out = tmp / 'out'
    # the launcher (this process) holds 512 MB more than usual while it runs: no child may
    # count it as its own (a forked child holds the parent's pages until it executes)
    ballast = np.ones(64_000_000)
    proc = run_rths(
        'run', config, '--out', out, '--processes', '--no-figures', env=isolated_env(), timeout=300
    )
    del ballast
    return config, out, proc


def test_run_finishes_with_every_step_recorded(tracking_run):
    _, out, proc = tracking_run
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # what the substructure told the launcher, in its status file (not in its log's wording)
    status = read_status(out / 'status' / 'substructure.json')
    assert status == {'step': 6 * 1024, 'steps': 6 * 1024, 'state': 'finished'}
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['outcome'] == 'finished'
    assert analysis['complete']
    (segment,) = analysis['segments']
    assert segment['compensator'] == 'none'
    assert segment['steps'] == 6 * 1024
    assert segment['lost_steps'] == 0
    assert segment['duplicated_steps'] == 0
    assert segment['band_hz'] == [0.0, 20.0]
    for topic in LOOP_TOPICS:
        assert analysis['topics'][topic] == {
            'received': 6 * 1024,
            'lost': 0,
            'duplicated': 0,
            'reordered': 0,
        }
    report = (out / 'report.md').read_text()
    assert report.startswith('# rths run report')
    # run with --no-figures: the report says how to draw them, and none was drawn
    assert (
        f'Not drawn (`rths run --no-figures`); `rths analyze {out / "bag"} --report DIR`' in report
    )
    assert not list(out.glob('*.png'))
    assert 'delay ms' in proc.stdout
    # each process's peak memory since it started (a Python process with rclpy: 30-400 MB,
    # not the launcher's 512 MB of ballast), and the compensator's design worker's
    memory = analysis['process_peak_memory_mb']
    assert set(memory) >= {*NODE_MODULES, 'compensator children'}, memory
    assert all(30 < mb < 400 for mb in memory.values()), memory
    assert_no_process_left(out)


def test_recorded_run_equals_the_in_process_run(tracking_run):
    config, out, _ = tracking_run
    recorded = loop_arrays(read_run(out / 'bag'))
    exp = load_experiment(config)
    ref = exp.run_in_process()
    for name in ('desired', 'command', 'displacement', 'velocity', 'force'):
        expected = getattr(ref, name)
        scale = np.max(np.abs(expected))
        np.testing.assert_allclose(
            recorded[name], expected, rtol=0, atol=1e-9 * scale, err_msg=name
        )


def test_delay_from_the_bag_matches_the_models_transfer_function(tracking_run):
    _, out, _ = tracking_run
    analysis = json.loads((out / 'analysis.json').read_text())
    measured = analysis['segments'][0]['delay_ms']
    f = np.arange(1.0, 21.0)  # the analysis' 1 Hz grid over the band 0-20 Hz
    exp = load_experiment(out / 'config.yaml')
    continuous = 1e3 * mean_delay(f, MODEL_1.frequency_response(f), (0.0, 20.0))
    discrete = 1e3 * mean_delay(f, exp.actuator.measured_plant.frequency_response(f), (0.0, 20.0))
    assert analysis['sampling'] == 'tick'
    # the continuous plant's lag and half a sample for the hold (the end-of-hold convention
    # reads half a sample less than the continuous plant, the tick half a sample more)
    assert abs(measured - (continuous + 0.5e3 / exp.rate_hz)) < 0.3
    assert abs(measured - discrete) < 0.3
    assert 15.0 < measured < 25.0  # an uncompensated servo-hydraulic delay, as Table 4


def test_bag_is_readable_with_the_independent_mcap_reader(tracking_run):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    _, out, _ = tracking_run
    (mcap_file,) = (out / 'bag').glob('*.mcap')
    counts: dict[str, int] = {}
    first_raw: dict[str, bytes] = {}
    with mcap_file.open('rb') as handle:
        reader = make_reader(handle)
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            first_raw.setdefault(channel.topic, message.data)
            assert schema.name == TOPIC_TYPES[channel.topic]
            assert channel.message_encoding == 'cdr'
    for topic in LOOP_TOPICS:
        assert counts[topic] == 6 * 1024
    with AnyReader([out / 'bag']) as reader:
        conns = [c for c in reader.connections if c.topic in LOOP_TOPICS]
        seen = {}
        for conn, _, raw in reader.messages(connections=conns):
            seen.setdefault(conn.topic, bytes(raw))
    assert seen == {t: first_raw[t] for t in LOOP_TOPICS}


def test_bag_metadata_is_complete(tracking_run):
    _, out, _ = tracking_run
    meta = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information'
    ]
    assert meta['storage_identifier'] == 'mcap'
    assert meta['version'] == 9
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert set(topics) == set(TOPIC_TYPES)
    for topic in LOOP_TOPICS:
        assert topics[topic]['message_count'] == 6 * 1024
        assert topics[topic]['topic_metadata']['type'] == 'sensor_msgs/msg/JointState'
    info = json.loads(meta['custom_data']['rths.run_info'])
    assert info['steps'] == 6 * 1024
    assert info['rate_hz'] == 1024.0


def test_rths_analyze_reproduces_the_runs_analysis(tracking_run, tmp_path):
    _, out, _ = tracking_run
    proc = run_rths('analyze', out / 'bag', '--json', tmp_path / 'a.json', timeout=120)
    assert proc.returncode == 0, proc.stderr
    again = json.loads((tmp_path / 'a.json').read_text())
    first = json.loads((out / 'analysis.json').read_text())
    assert again['segments'] == first['segments']
    assert 'none' in proc.stdout


def test_rths_analyze_writes_a_report_with_its_figures(tracking_run, tmp_path, saved_figures):
    _, out, _ = tracking_run
    proc = run_rths('analyze', out / 'bag', '--report', tmp_path / 'report', timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = (tmp_path / 'report' / 'report.md').read_text()
    for name in ('fig3_response.png', 'fig6_time_histories.png'):
        assert f']({name})' in report
        assert (tmp_path / 'report' / name).is_file()
    # Fig. 6 plots the recorded desired and measured displacement, in mm, over the run
    arrays = loop_arrays(read_run(out / 'bag'))
    whole = saved_figures['fig6_time_histories.png'][0]
    t, desired = whole.lines['desired']
    np.testing.assert_array_equal(desired, 1e3 * arrays['desired'])
    np.testing.assert_array_equal(whole.lines['measured'][1], 1e3 * arrays['displacement'])
    assert t[-1] == pytest.approx((arrays['desired'].size - 1) / 1024.0)
    # Fig. 3: the measured response of the one segment, its delay panel in ms near the run's
    magnitude, _, delay = saved_figures['fig3_response.png']
    (label,) = magnitude.lines
    assert label.startswith('none (steps 0-')
    freqs, delay_ms = next(iter(delay.lines.values()))  # the segment's line, drawn first
    segment = json.loads((out / 'analysis.json').read_text())['segments'][0]
    low, high = segment['band_hz']
    in_band = (freqs >= low) & (freqs <= high)
    assert np.mean(delay_ms[in_band]) == pytest.approx(segment['delay_ms'], abs=1.0)
    assert 'fig9' not in report  # a tracking run has no RTHS panels
    assert '| none' in report or 'none ' in report


def test_composed_loop_nodes_give_the_in_process_numbers(tmp_path):
    """Lock-step composes by default (as --compose): the three loop nodes in one process,
    over DDS as before, the same arithmetic."""
    config = write_experiment(tmp_path / 'c.yaml', duration_s=3.0)
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert json.loads((out / 'processes.json').read_text()).keys() == {'recorder', 'loop_container'}
    realtime = json.loads((out / 'analysis.json').read_text())['realtime']
    assert set(realtime) == {'substructure', 'compensator', 'actuator_sim'}
    assert all(r['scheduling'] == 'other' and not r['memory_locked'] for r in realtime.values())
    assert all(r['cpu_latency_held_us'] is None for r in realtime.values())  # none asked
    log = (out / 'logs' / 'loop_container.log').read_text()
    for node in ('[actuator_sim]', '[compensator]', '[substructure]'):
        assert node in log
    run = read_run(out / 'bag')
    assert all(a.clean and a.received == 3 * 1024 for a in run.audits.values())
    recorded = loop_arrays(run)
    ref = load_experiment(config).run_in_process()
    for name in ('desired', 'command', 'displacement', 'force'):
        expected = getattr(ref, name)
        np.testing.assert_allclose(
            recorded[name], expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)), err_msg=name
        )
    assert_no_process_left(out)


def test_sqlite3_storage(tmp_path):
    config = write_experiment(tmp_path / 's.yaml', duration_s=2.0, recorder={'storage': 'sqlite3'})
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert list((out / 'bag').glob('*.db3'))
    run = read_run(out / 'bag')
    assert all(a.clean and a.received == 2048 for a in run.audits.values())
    assert_no_process_left(out)


def _interrupt_midway(
    tmp_path: Path,
    kill,
    after_s: float = 2.0,
    *,
    compose: bool = False,
    storage: str = 'mcap',
    sections: dict[str, dict] | None = None,
    duration_s: float = 60.0,
) -> tuple[Path, int, str]:
    """Start a run (60 s by default), call ``kill(pids, launcher)`` ``after_s`` into the loop,
    wait.

    ``sections`` are parameter overrides by node (:func:`write_experiment`). Then no process
    the run started is left, nor any of theirs (a design worker).
    """
    config = write_experiment(
        tmp_path / 'long.yaml',
        duration_s=duration_s,
        recorder={'storage': storage},
        **(sections or {}),
    )
    out = tmp_path / 'out'
    env = isolated_env()
    launcher = subprocess.Popen(
        [
            str(RTHS),
            'run',
            str(config),
            '--out',
            str(out),
            '--compose' if compose else '--processes',
            '--no-figures',
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        started = False
        log = out / 'logs' / ('loop_container.log' if compose else 'substructure.log')
        while time.monotonic() < deadline and not started:
            time.sleep(0.05)
            started = log.is_file() and 'starting' in log.read_text()
        assert started, 'the loop did not start'
        time.sleep(after_s)
        kill(json.loads((out / 'processes.json').read_text()), launcher)
        _, stderr = launcher.communicate(timeout=60)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    assert_no_process_left(out, env)
    return out, launcher.returncode, stderr


def _log_tails(out: Path, lines: int = 40) -> str:
    """The last lines of every node's log of a run (for a failure's message)."""
    return '\n'.join(
        f'--- {log.name}\n' + '\n'.join(log.read_text(errors='replace').splitlines()[-lines:])
        for log in sorted((out / 'logs').glob('*.log'))
    )


def test_a_killed_loop_container_leaves_no_process_behind(tmp_path):
    """--compose, the loop's process SIGKILLed just after it starts: its design worker and
    that worker's resource tracker end with it (_interrupt_midway checks)."""
    out, code, stderr = _interrupt_midway(
        tmp_path,
        lambda pids, _: os.kill(pids['loop_container'], signal.SIGKILL),
        after_s=0.3,
        compose=True,
    )
    assert code == 1
    assert 'loop_container exited unexpectedly (signal 9)' in stderr
    assert 'loop_container' in json.loads((out / 'analysis.json').read_text())['fault']


@pytest.mark.parametrize(
    ('node', 'sig', 'how', 'exit_code'),
    [
        ('actuator_sim', signal.SIGKILL, 'signal 9', -9),
        ('compensator', signal.SIGKILL, 'signal 9', -9),
        ('substructure', signal.SIGKILL, 'signal 9', -9),
        ('compensator', signal.SIGTERM, 'code 130', 130),  # a node shut down cleanly
    ],
)
def test_a_node_killed_midway_stops_the_test_and_keeps_the_bag(tmp_path, node, sig, how, exit_code):
    killed_at = []

    def kill(pids, _):
        os.kill(pids[node], sig)
        killed_at.append(time.monotonic())

    # A node shut down cleanly closes first (up to CLOSE_LIMIT_S, 4 s): the watchdogs (1 s of
    # no command at the actuator, 2 s of no measurement) must not end the test before it exits,
    # or the launcher rightly reports that abort instead (seen once on a fresh clone).
    patient = {
        'actuator_sim': {'command_timeout_s': 10.0},
        'substructure': {'measurement_timeout_s': 10.0},
    }
    out, code, stderr = _interrupt_midway(
        tmp_path, kill, sections=patient if sig == signal.SIGTERM else None
    )
    assert code == 1
    assert f'{node} exited unexpectedly ({how})' in stderr
    assert 'Traceback' not in stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    assert not analysis['complete']
    assert node in analysis['fault']
    codes = analysis['process_exit_codes']
    assert codes[node] == exit_code
    # the rest stopped cleanly (on failure: where the others' logs ended)
    assert all(c >= 0 for n, c in codes.items() if n != node), (codes, _log_tails(out))
    if sig == signal.SIGKILL:  # a clean shutdown (SIGTERM) takes its own time to close
        # polled every 20 ms; within 250 ms while the suite's three workers share two cores
        assert analysis['fault_noticed_monotonic_s'] - killed_at[0] < 0.25
    assert 0 < analysis['steps_run'] < analysis['steps_planned']
    run = read_run(out / 'bag')
    measured = loop_arrays(run)['displacement']
    assert np.all(np.isfinite(measured))  # every step up to the fault is in the bag
    assert_no_process_left(out)


def test_a_hung_actuator_makes_the_substructure_abort_on_its_measurement_watchdog(tmp_path):
    """SIGSTOP the actuator (alive, silent): no measurement within 2 s ends the test."""
    stopped_at = []

    def hang(pids, _):
        os.kill(pids['actuator_sim'], signal.SIGSTOP)
        stopped_at.append(time.monotonic())
        log = tmp_path / 'out' / 'logs' / 'substructure.log'
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and 'test aborted' not in log.read_text():
            time.sleep(0.05)
        stopped_at.append(time.monotonic())
        os.kill(pids['actuator_sim'], signal.SIGCONT)  # so that it can shut down cleanly

    out, code, stderr = _interrupt_midway(tmp_path, hang)
    assert code == 1
    assert 'Traceback' not in stderr
    waited = stopped_at[1] - stopped_at[0]
    assert 2.0 <= waited < 3.0  # measurement_timeout_s = 2 s, checked every 20 ms
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['outcome'].startswith('aborted: no measurement for step ')
    assert analysis['outcome'].endswith('within 2 s')
    assert not analysis['fault']  # the substructure's own stop, not a dead process
    assert 0 < analysis['steps_run'] < analysis['steps_planned']
    measured = loop_arrays(read_run(out / 'bag'))['displacement']
    assert np.all(np.isfinite(measured))  # every step measured before the hang is kept
    assert_no_process_left(out)


@pytest.mark.parametrize(
    ('target', 'after_s', 'compose'),
    [('compensator', 0.0, False), ('recorder', 2.0, True)],
    ids=['compensator-at-start-up', 'recorder-composed'],
)
def test_a_process_killed_at_another_moment_or_composed_keeps_the_guarantees(
    tmp_path, target, after_s, compose
):
    """Nothing left running (checked by _interrupt_midway), the fault named, the bag read up
    to the fault and analysed."""
    out, code, stderr = _interrupt_midway(
        tmp_path, lambda pids, _: os.kill(pids[target], signal.SIGKILL), after_s, compose=compose
    )
    assert code == 1
    assert f'{target} exited unexpectedly (signal 9)' in stderr
    assert 'Traceback' not in stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    assert target in analysis['fault']
    assert not analysis['complete']
    run = read_run(out / 'bag')
    measured = loop_arrays(run)['displacement']
    assert np.all(np.isfinite(measured))
    if target == 'recorder':  # the bag was cut: at most the flush interval lost before it
        assert 'cut short' in analysis['bag_note']
        assert analysis['steps_run'] > 1024


def test_a_stopped_substructure_is_blamed_not_the_actuator(tmp_path):
    """SIGSTOP the substructure for 3 s: the actuator's command watchdog trips meanwhile, and
    the abort says that the substructure itself did not run, whichever watchdog it reads."""

    def freeze(pids, _):
        os.kill(pids['substructure'], signal.SIGSTOP)
        time.sleep(3.0)
        os.kill(pids['substructure'], signal.SIGCONT)

    out, code, stderr = _interrupt_midway(tmp_path, freeze)
    assert code == 1
    assert 'Traceback' not in stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['outcome'].startswith('aborted: ')
    assert 'the substructure itself did not run for ' in analysis['outcome']
    assert 'it was stopped or starved' in analysis['outcome']
    measured = loop_arrays(read_run(out / 'bag'))['displacement']
    assert np.all(np.isfinite(measured))


@pytest.mark.parametrize(
    ('storage', 'after_s', 'note'),
    [('mcap', 5.0, 'cut short'), ('sqlite3', 2.3, 'has no metadata (its recorder was killed)')],
    ids=['mcap', 'sqlite3'],
)
def test_a_killed_recorder_leaves_a_bag_read_up_to_the_cut(tmp_path, storage, after_s, note):
    """The issue's case as written for sqlite3 (killed 2-2.6 s in: the database had 0
    messages and no metadata): what was committed is read, with a note."""
    killed_ns: list[int] = []

    def kill(pids, _):
        killed_ns.append(time.time_ns())
        os.kill(pids['recorder'], signal.SIGKILL)

    out, code, stderr = _interrupt_midway(tmp_path, kill, after_s=after_s, storage=storage)
    assert code == 1
    assert 'recorder exited unexpectedly (signal 9)' in stderr
    assert not (out / 'bag' / 'metadata.yaml').exists()  # never closed
    analysis = json.loads((out / 'analysis.json').read_text())
    assert note in analysis['bag_note']
    assert analysis['outcome'] == 'interrupted'
    run = read_run(out / 'bag')
    assert analysis['steps_run'] == run.steps_run > 0
    # all but the last flush interval (0.25 s) and what was in flight: the stated 0.5 s, on the
    # recorder's own clock (a loop that ran late under load has fewer steps, not fewer seconds)
    lost_s = [(killed_ns[0] - int(run.sent_ns[t].max())) / 1e9 for t in LOOP_TOPICS]
    assert max(lost_s) < 0.5, (lost_s, _log_tails(out))
    assert np.all(np.isfinite(loop_arrays(run)['displacement']))
    proc = run_rths('analyze', out / 'bag')
    assert proc.returncode == 0
    assert 'Traceback' not in proc.stderr
    assert note in proc.stdout
    assert_no_process_left(out)


@pytest.mark.parametrize('delay_s', [0.0, 0.15])
def test_a_loop_killed_while_the_bag_drains_is_counted_from_the_bag(tmp_path, delay_s):
    """--compose, loop_container SIGKILLed the moment it logs that the run finished (or a
    moment later), while the recorder drains and closes: the launcher's stop of the recorder
    comes into its close, and the bag is closed all the same (its metadata written) with every
    message the recorder received; the headline and analysis.json count what the bag holds."""
    config = write_experiment(tmp_path / 'short.yaml', duration_s=5.0)
    out = tmp_path / 'out'
    env = isolated_env()
    launcher = subprocess.Popen(
        [str(RTHS), 'run', str(config), '--out', str(out), '--compose', '--no-figures'],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        log = out / 'logs' / 'loop_container.log'
        deadline = time.monotonic() + 90
        while not (log.is_file() and 'finished: ' in log.read_text()):
            assert time.monotonic() < deadline, 'the run did not finish'
            time.sleep(0.002)
        time.sleep(delay_s)
        os.kill(json.loads((out / 'processes.json').read_text())['loop_container'], 9)
        stdout, stderr = launcher.communicate(timeout=60)
    finally:
        if launcher.poll() is None:
            launcher.kill()
    assert 'Traceback' not in stderr
    assert (out / 'bag' / 'metadata.yaml').is_file()  # closed, not cut
    received = re.search(r'bag closed: (\{.*\})', (out / 'logs' / 'recorder.log').read_text())
    assert received is not None, 'the recorder did not close its bag'
    counts = ast.literal_eval(received.group(1))
    in_bag = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information'
    ]
    on_disk = {
        t['topic_metadata']['name']: t['message_count'] for t in in_bag['topics_with_message_count']
    }
    assert {t: on_disk.get(t, 0) for t in counts} == counts  # every message received is written
    analysis = json.loads((out / 'analysis.json').read_text())
    run = read_run(out / 'bag')
    steps = analysis['steps_run']
    missing = max(  # counted here from the bag's own steps, per topic
        steps - np.unique(run.series[t].step[run.series[t].step < steps]).size for t in LOOP_TOPICS
    )
    if analysis['process_exit_codes']['loop_container'] == -9:  # killed before it ended
        assert launcher.returncode == 1
        assert 'loop_container exited unexpectedly (signal 9)' in stderr
    assert analysis['steps_missing'] == missing
    # complete: the data are (a kill after the last step is a fault all the same, exit 1)
    finished = analysis['outcome'] == 'finished' and steps == analysis['steps_planned']
    assert analysis['complete'] == (finished and missing == 0)
    if analysis['steps_missing']:
        assert f'{analysis["steps_missing"]} of them missing from the bag' in stdout
    assert_no_process_left(out, env)


def _signal_times(sig: int, times: int):
    def send(_, launcher) -> None:
        for _ in range(times):  # a repeated Ctrl-C: a fraction of a second apart
            launcher.send_signal(sig)
            time.sleep(0.15)

    return send


@pytest.mark.parametrize(
    ('sig', 'times', 'compose'),
    [(signal.SIGINT, 1, False), (signal.SIGTERM, 1, False), (signal.SIGINT, 3, False),
     (signal.SIGINT, 1, True)],
    ids=['SIGINT', 'SIGTERM', 'SIGINT-3-times', 'SIGINT-composed'],
)  # fmt: skip
def test_ctrl_c_stops_every_process_and_closes_the_bag(tmp_path, sig, times, compose):
    """The composed case plans two hours of BLWN, which the substructure makes in segments as
    it plays them: the bag's desired displacement is the plan's, sample for sample."""
    duration_s = 7200.0 if compose else 60.0
    out, code, stderr = _interrupt_midway(
        tmp_path, _signal_times(sig, times), compose=compose, duration_s=duration_s
    )
    # an ordinary stop is not a failure: no node logs an error, no warning on the console
    logs = {p.name: p.read_text() for p in (out / 'logs').glob('*.log')}
    assert not {n: t for n, t in logs.items() if '[ERROR]' in t}, logs
    assert 'leaked' not in stderr + ''.join(logs.values())
    assert code == 1
    assert 'interrupted' in stderr
    # the repeated signals neither cut the stop short nor lose the analysis and report
    assert ('please wait' in stderr) == (times > 1)
    assert (out / 'report.md').is_file()
    assert 'Traceback' not in stderr
    meta = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())
    analysis = json.loads((out / 'analysis.json').read_text())
    # stopped midway (2 s into the loop, however fast the suite's load lets it step), and the
    # bag holds every step run, its three loop messages each
    assert analysis['steps_run'] >= 100
    assert meta['rosbag2_bagfile_information']['message_count'] >= 3 * analysis['steps_run']
    assert analysis['outcome'] == 'interrupted'
    assert analysis['segments'][0]['lost_steps'] == 0
    assert analysis['segments'][0]['deadline_misses'] is None  # lock-step: no deadlines
    assert analysis['segments'][0]['latency_p50_ms'] > 0  # but every step is still timed
    codes = analysis['process_exit_codes']
    loop = ('loop_container',) if compose else ('substructure', 'compensator', 'actuator_sim')
    assert set(codes) == {*loop, 'recorder'}
    # each node shut down on its own (no SIGKILL fallback, no traceback's code 1)
    assert {n: c for n, c in codes.items() if n != 'recorder'} == dict.fromkeys(loop, 130)
    assert codes['recorder'] in (0, 130)
    assert_no_process_left(out)
    if duration_s > STREAMED_ABOVE_S:
        desired = loop_arrays(read_run(out / 'bag'))['desired']
        plan = load_experiment(tmp_path / 'long.yaml').signal.source
        assert isinstance(plan, NoiseSegments)
        np.testing.assert_array_equal(desired, plan.samples(0, desired.size))


def test_interlock_trip_ends_the_test_and_keeps_the_data(tmp_path):
    """A stroke limit below the signal's peak trips the actuator; the run ends, data kept."""
    config = write_experiment(
        tmp_path / 'trip.yaml', duration_s=4.0, actuator_sim={'limits.stroke_m': 0.004}
    )
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 1
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['outcome'].startswith('aborted: interlock of actuator_sim at step')
    assert 'beyond the stroke +-0.004 m' in analysis['outcome']
    exp = load_experiment(config)
    ref = exp.run_in_process()
    assert ref.trip is not None
    assert analysis['steps_run'] == ref.trip.step  # the same step as in one process
    recorded = loop_arrays(read_run(out / 'bag'))
    np.testing.assert_allclose(recorded['displacement'], ref.displacement, rtol=0, atol=1e-15)
    assert_no_process_left(out)


def test_a_node_refuses_a_bad_parameter_with_one_line(tmp_path):
    proc = subprocess.run(
        [sys.executable, '-m', 'rths_actuator_sim.node', '--ros-args', '-p', 'plant:=model9'],
        env=isolated_env(),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr
    assert 'plant' in proc.stderr


def test_characterisation_through_the_graph_gives_the_in_process_data(tmp_path):
    """Two tests of a tiny campaign, with sensor noise, recorded as bags; same data in process."""
    from rths_substructure.studies.characterisation import (
        campaign_of,
        records_from_bags,
        run_in_process,
        run_through_graph,
        with_campaign,
    )

    config = tmp_path / 'campaign.yaml'
    doc = yaml.safe_load((Path(__file__).parents[1] / 'config/identify_model2.yaml').read_text())
    config.write_text(yaml.safe_dump(doc))
    experiment = load_experiment(config)
    campaign = with_campaign(
        campaign_of(experiment),
        bandwidths_hz=(64.0,),
        peaks_m=(0.00508,),
        duration_s=1.5,
        validation_sets=1,
    )
    env = isolated_env()
    graph = run_through_graph(
        experiment, campaign, tmp_path / 'tests', domain_id=int(env['ROS_DOMAIN_ID'])
    )
    local = run_in_process(experiment, campaign)
    for a, b in zip(
        graph.estimation + graph.validation, local.estimation + local.validation, strict=True
    ):
        np.testing.assert_array_equal(a.u, b.u)
        np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-12)
    again = records_from_bags(tmp_path / 'tests')
    assert [r.label for r in again.estimation] == [r.label for r in graph.estimation]
    proc = run_rths('identify', tmp_path / 'tests', '--out', tmp_path / 'm.yaml', timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert 'identified ARX model' in proc.stdout
    assert (tmp_path / 'm_report' / 'frequency_response.png').is_file()


PARAM_CLIENT = CHILDREN / 'param_client.py'


def test_compensator_node_refuses_a_design_it_cannot_make(identified_model2):
    env = isolated_env()
    with standalone_compensator(env) as output:
        out = param_client(PARAM_CLIENT, env, str(identified_model2))
    log, code = output
    ((ok, reason),) = out['refused']
    assert not ok
    assert 'model_file' in reason
    assert out['after_refusal'] == 'none'  # the running compensator is untouched
    assert all(ok for ok, _ in out['accepted'])
    assert out['after'] == 'npz_ignore'
    assert 'design accepted: npz_ignore, active from the next step' in log
    assert 'terminate called' not in log  # the loop thread stopped before rclpy shut down
    assert code in (0, 130)


def test_fir_compensator_through_the_graph_removes_the_delay(identified_model2, tmp_path):
    """rths design writes the LS FIR (n = 200, fc = 64 Hz); the graph runs it on Model #2."""
    comp = tmp_path / 'fir.yaml'
    proc = run_rths(
        'design',
        '--model',
        identified_model2,
        '--type',
        'fir',
        '--scheme',
        'ls',
        '--n',
        '200',
        '--fc',
        '64',
        '--out',
        comp,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    config = write_experiment(
        tmp_path / 'fir_run.yaml',
        duration_s=4.0,
        substructure={'signal.bandwidth_hz': 30.0},
        # the unbounded design's gain is above the node's default limit: raised on purpose
        compensator={'type': 'file', 'design_file': str(comp), 'gain_limit': 0.0},
        actuator_sim={'plant': 'model2'},
    )
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    (segment,) = analysis['segments']
    assert segment['compensator'] == 'fir'
    assert abs(segment['delay_ms']) < 1.0  # from about 20 ms without compensation
    assert segment['rmse_percent'] < 15.0
    exp = load_experiment(config)
    ref = exp.run_in_process()
    recorded = loop_arrays(read_run(out / 'bag'))
    np.testing.assert_allclose(
        recorded['command'], ref.command, rtol=0, atol=1e-9 * np.max(np.abs(ref.command))
    )
