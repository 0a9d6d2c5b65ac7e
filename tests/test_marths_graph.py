"""The maRTHS benchmark through the node graph: two actuators, the MIMO FIR, the test bed."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import time

import numpy as np
import pytest
import yaml

from rths_compensator.design.mimo_fir import MimoFirFilter, design_mimo_fir, write_mimo_design
from rths_msgs_py.contract import TOPIC_MEASURED
from rths_msgs_py.models.marths_plant import trial_plant
from rths_substructure.analysis.marths_criteria import recorded_signals
from rths_substructure.analysis.run import tracking_metrics
from rths_substructure.recording.recorded_run import read_run
from rths_substructure.studies.marths import MarthsTrial, run_marths_trial
from rths_substructure.studies.marths_graph import marths_experiment

from helpers import (
    CONFIG,
    RTHS,
    assert_no_process_left,
    isolated_env,
    run_rths,
    wait_until_started,
)

pytestmark = pytest.mark.ros

DATA = CONFIG.parent / 'data'


def test_a_trial_through_the_graph_gives_the_in_process_signals_and_criteria(tmp_path):
    """6 s of El Centro x 0.4 on a drawn plant with the MIMO FIR (designed on the nominal
    plant) through the node graph: every step of every topic in the bag, the measurement one
    more (the loop opens with step 0's), and the in-process trial's signals and J1-J10."""
    nominal = trial_plant(1, seed=1).discretise(rate_hz=1024.0)
    design = design_mimo_fir(
        nominal.frequency_response, n_taps=48, fc_hz=20.0, rate_hz=1024.0, stopband_weight=1e-4
    )
    design_file = tmp_path / 'mimo_fir.yaml'
    write_mimo_design(design_file, design)
    spec = MarthsTrial(trial=2, seed=3, duration_s=6.0)
    config = tmp_path / 'marths.yaml'
    doc = marths_experiment(spec, config_dir=CONFIG, data_dir=DATA, design_file=design_file)
    config.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / 'run'
    env = isolated_env()
    proc = run_rths('run', config, '--out', out, '--no-figures', env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert 'maRTHS criteria: J1 ' in proc.stdout
    run = read_run(out / 'bag')
    steps = 6 * 1024
    assert run.outcome == 'finished'
    assert run.steps_run == steps
    assert all(a.clean for a in run.audits.values())
    assert run.channels[TOPIC_MEASURED].step.size == steps + 1
    assert run.compensator_states[0]['type'] == 'mimo_fir'
    assert run.compensator_states[0]['n_taps'] == 48
    recorded = recorded_signals(run)
    alone = run_marths_trial(
        spec,
        config_dir=CONFIG,
        data_dir=DATA,
        compensator=lambda: MimoFirFilter(design),
        keep_series=True,
    )
    assert alone.series is not None
    for name, values in recorded.items():
        expected = alone.series[name]
        np.testing.assert_allclose(
            values, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)), err_msg=name
        )
    analysis = json.loads((out / 'analysis.json').read_text())
    assert analysis['complete'] is True
    # each actuator channel's delay (Eq. 17) and RMS error (Eq. 18), target against measured
    # stroke, as the in-process trial's signals give them
    band = tuple(analysis['segments'][0]['band_hz'])
    assert [(s['compensator'], s['channel']) for s in analysis['segments']] == [
        ('mimo_fir', 'actuator_1'),
        ('mimo_fir', 'actuator_2'),
    ]
    for j, segment in enumerate(analysis['segments']):
        assert (segment['steps'], segment['lost_steps'], segment['duplicated_steps']) == (
            steps,
            0,
            0,
        )
        expected = tracking_metrics(
            1e-3 * alone.series['target_mm'][:, j],
            1e-3 * alone.series['measured_mm'][:, j],
            rate_hz=1024.0,
            band_hz=band,
        )
        for key in ('delay_ms', 'fitted_delay_ms', 'rmse_percent'):
            assert math.isclose(segment[key], expected.value(key), rel_tol=1e-6), key
        assert segment['command_noise_above_hz'] == 20.0  # the design's cut-off
        assert segment['latency_p50_ms'] > 0.0  # the measurement that closes the step, after it
    assert 'actuator_2' in proc.stdout
    for name, values in alone.criteria.as_dict().items():
        for got, want in zip(analysis['marths_criteria'][name], values, strict=True):
            assert math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-9), name
    assert alone.criteria.j2_pct[0] > 1.0  # the motion has begun within the 6 s
    assert_no_process_left(out, env)


def _graph_matches_alone(tmp_path, args, *, env, rel_tol):
    """``rths ARGS`` through the graph and in process: the same J1-J10 (to ``rel_tol``).

    Returns the in-process trial's row of ``marths.csv``.
    """
    graph = run_rths(*args, '--graph', '--no-figures', '--out', tmp_path / 'graph', env=env)
    assert graph.returncode == 0, graph.stdout + graph.stderr
    alone = run_rths(*args, '--no-figures', '--out', tmp_path / 'alone')
    assert alone.returncode == 0, alone.stdout + alone.stderr
    rows = [
        next(csv.DictReader((tmp_path / kind / 'marths.csv').open())) for kind in ('graph', 'alone')
    ]
    for name in [n for n in rows[0] if n.startswith('J')]:
        got, want = float(rows[0][name]), float(rows[1][name])
        assert math.isclose(got, want, rel_tol=rel_tol, abs_tol=1e-9), name
    return rows[1]


def test_decentralised_designs_through_the_graph_give_the_in_process_trial(tmp_path):
    """``rths marths --graph --compensator decentralised``: a SISO design per actuator from its
    design file (the node runs each on its own target), the in-process trial's J1-J10 to 1e-9."""
    args = (
        'marths', '--compensator', 'decentralised', '--channel-compensator',
        'extrapolation:extrapolation.delay_s=0.01', '--duration', '5', '--trials', '1',
    )  # fmt: skip
    env = isolated_env()
    row = _graph_matches_alone(tmp_path, args, env=env, rel_tol=1e-9)
    assert float(row['J2_1']) > 1.0
    trial = tmp_path / 'graph' / 'trials' / 'trial_1'
    state = read_run(trial / 'run' / 'bag').compensator_states[0]
    assert (state['type'], state['channel_types']) == (
        'decentralised',
        ['extrapolation', 'extrapolation'],
    )
    assert (trial / 'decentralised_channel_2.yaml').is_file()
    assert_no_process_left(trial / 'run', env)


def test_a_decentralised_adaptive_type_through_the_graph_adapts_on_each_stroke(tmp_path):
    """``--compensator decentralised --channel-compensator ats``: the adaptive time-series
    compensator per actuator, which a design file cannot carry, is written as its type and
    parameters, built by the node, and adapts on each actuator's stroke measured at the start
    of each step: the in-process trial's J1-J10 to 1e-9; in the first 8 s it takes part of
    each actuator's lag away (J1 37 -> 21 ms and 21 -> 6 ms measured)."""
    args = (
        'marths', '--compensator', 'decentralised', '--channel-compensator', 'ats',
        '--duration', '8', '--trials', '1',
    )  # fmt: skip
    env = isolated_env()
    row = _graph_matches_alone(tmp_path, args, env=env, rel_tol=1e-9)
    trial = tmp_path / 'graph' / 'trials' / 'trial_1'
    doc = yaml.safe_load((trial / 'decentralised.yaml').read_text())
    assert [entry['type'] for entry in doc['designs']] == ['ats', 'ats']
    state = read_run(trial / 'run' / 'bag').compensator_states[0]
    assert (state['type'], state['channel_types']) == ('decentralised', ['ats', 'ats'])
    none = run_rths(
        'marths', '--duration', '8', '--trials', '1', '--no-figures', '--out', tmp_path / 'none'
    )
    assert none.returncode == 0, none.stdout + none.stderr
    without = next(csv.DictReader((tmp_path / 'none' / 'marths.csv').open()))
    for i in (1, 2):
        assert 0 < float(row[f'J1_{i}']) < 0.6 * float(without[f'J1_{i}'])
        assert float(row[f'J2_{i}']) < 0.7 * float(without[f'J2_{i}'])
    assert_no_process_left(trial / 'run', env)


def test_the_comparison_campaign_through_the_graph_is_the_in_process_one(tmp_path):
    """``rths marths --all --graph``: every compensator of the campaign (none, the decentralised
    FIR, the MIMO FIR, the robust one, the adaptive one and RoDeAC) through the node graph, one
    trial after another, gives the in-process campaign's comparison table to 1e-9. RoDeAC's
    node reads the strokes measured at the start of each step and adapts on them in mm as in
    process, on the same numbers (the in-process trial rounds through m as the wire does), so
    its recursive least squares (a start covariance of 1e5) has no rounding to carry forward:
    its J1-J10 are the in-process ones exactly. ``--no-figures`` writes the tables alone."""
    args = (
        'marths', '--all', '--duration', '6', '--trials', '1', '--n-taps', '48',
        '--calibration-records', 'elcentro', '--calibration-scales', '0.4',
        '--calibration-draws', '0', '--no-figures',
    )  # fmt: skip
    env = isolated_env()
    graph = run_rths(*args, '--graph', '--out', tmp_path / 'graph', env=env, timeout=600)
    assert graph.returncode == 0, graph.stdout + graph.stderr
    alone = run_rths(*args, '--out', tmp_path / 'alone', timeout=600)
    assert alone.returncode == 0, alone.stdout + alone.stderr
    tables = [
        list(csv.DictReader((tmp_path / kind / 'comparison.csv').open()))
        for kind in ('graph', 'alone')
    ]
    labels = [row['compensator'] for row in tables[1]]
    assert labels == [
        'none', 'decentralised_fir', 'mimo_fir', 'mimo_fir_robust', 'mimo_fir_adaptive', 'rodeac',
    ]  # fmt: skip
    assert [row['compensator'] for row in tables[0]] == labels
    for got, want in zip(*tables, strict=True):
        for name in [n for n in want if n != 'compensator']:
            assert math.isclose(float(got[name]), float(want[name]), rel_tol=1e-9), name
    rodeac = [
        next(csv.DictReader((tmp_path / kind / 'rodeac' / 'marths.csv').open()))
        for kind in ('graph', 'alone')
    ]
    assert rodeac[0] == rodeac[1]
    # the compensators act (J2 of the first 6 s, in %: none 39.2 / 24.2, MIMO FIR of 48 taps
    # 24.8 / 12.8, RoDeAC, its loops still adapting, 41.7 / 15.8)
    j2 = {row['compensator']: float(row['J2_act_1_mean']) for row in tables[0]}
    assert j2['mimo_fir'] < 0.7 * j2['none']
    assert float(rodeac[0]['J2_2']) < 0.7 * float(
        next(csv.DictReader((tmp_path / 'graph' / 'none' / 'marths.csv').open()))['J2_2']
    )
    for label in labels:
        trial = tmp_path / 'graph' / 'trials' / label / 'trial_1'
        run_ = read_run(trial / 'run' / 'bag')
        assert run_.outcome == 'finished', label
        assert all(a.clean for a in run_.audits.values()), label
        assert_no_process_left(trial / 'run', env)
    state = read_run(tmp_path / 'graph' / 'trials' / 'rodeac' / 'trial_1' / 'run' / 'bag')
    assert state.compensator_states[0]['type'] == 'rodeac'
    assert (tmp_path / 'alone' / 'rodeac' / 'marths.md').is_file()
    assert not list(tmp_path.glob('*/*/*.png'))  # --no-figures: the tables alone


def test_a_multi_axial_test_switches_to_a_mimo_fir_while_it_runs_without_a_bump(tmp_path):
    """A test started without compensation takes a MIMO FIR design file while it runs: at the
    next step, each command still its target (no bump), the new filter warm (its commands,
    once the difference has faded, those of the FIR run from rest); a new type, or a file that
    is not there, is refused with the reason and the test runs on."""
    nominal = trial_plant(1, seed=1).discretise(rate_hz=1024.0)
    design = design_mimo_fir(
        nominal.frequency_response, n_taps=48, fc_hz=20.0, rate_hz=1024.0, stopband_weight=1e-4
    )
    design_file = tmp_path / 'mimo_fir.yaml'
    write_mimo_design(design_file, design)
    spec = MarthsTrial(trial=1, seed=1, duration_s=30.0)  # longer than the checks: Ctrl-C
    doc = marths_experiment(spec, config_dir=CONFIG, data_dir=DATA, design_file=None)
    peak, _ = design.peak_gain()
    doc['compensator']['ros__parameters']['gain_limit'] = float(f'{1.01 * peak:.3g}')
    config = tmp_path / 'marths.yaml'
    config.write_text(yaml.safe_dump(doc, sort_keys=False))
    out = tmp_path / 'run'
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
        time.sleep(1.0)  # a second of the test without compensation
        kind = run_rths('param', 'set', 'compensator', 'type', 'fir', env=env, timeout=60)
        assert kind.returncode == 1, kind.stderr
        assert 'changes its compensator through mimo.design_file alone' in kind.stderr
        assert 'type cannot change while it runs' in kind.stderr
        missing = tmp_path / 'no_such.yaml'
        absent = run_rths(
            'param', 'set', 'compensator', 'mimo.design_file', str(missing), env=env, timeout=60
        )
        assert absent.returncode == 1, absent.stderr
        assert 'no_such.yaml' in absent.stderr
        switched = run_rths(
            'param', 'set', 'compensator', 'mimo.design_file', str(design_file), env=env
        )
        assert switched.returncode == 0, switched.stderr
        time.sleep(1.5)  # the MIMO FIR's seconds, then the operator ends the test (Ctrl-C)
        run.send_signal(signal.SIGINT)
        _, stderr = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.terminate()
            run.wait(timeout=30)
    assert 'interrupted' in stderr, stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    segments = [(s['compensator'], s['channel']) for s in analysis['segments']]
    assert segments == [
        ('none', 'actuator_1'),
        ('none', 'actuator_2'),
        ('mimo_fir', 'actuator_1'),
        ('mimo_fir', 'actuator_2'),
    ]
    assert all(s['lost_steps'] == 0 for s in analysis['segments'])
    at = analysis['segments'][2]['start_step']
    blend = round(0.1 * 1024.0)  # switch.blend_s's default at the loop's rate
    assert at > 2 * blend  # a stretch without compensation first, longer than the FIR
    assert analysis['segments'][2]['steps'] > 2 * blend
    run_ = read_run(out / 'bag')
    assert [s['type'] for s in run_.compensator_states] == ['none', 'mimo_fir']
    assert run_.compensator_states[1]['step'] == at
    signals = recorded_signals(run_)
    target, command = signals['target_mm'], signals['command_mm']
    scale = np.max(np.abs(target))
    np.testing.assert_allclose(command[: at + 1], target[: at + 1], rtol=0, atol=1e-12 * scale)
    from_rest = MimoFirFilter.commands(design, target)
    after = slice(at + blend, None)
    np.testing.assert_allclose(
        command[after], from_rest[after], rtol=0, atol=1e-9 * np.max(np.abs(from_rest))
    )
    assert_no_process_left(out, env)
