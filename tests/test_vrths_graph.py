"""The vRTHS transfer system and the sample controller through the node graph at 4096 Hz."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import yaml

from rths_compensator.design.compensator_design import CompensatorDesign, write_design
from rths_compensator.runtime.compensator import Compensator
from rths_substructure.experiment.config import load_experiment
from rths_substructure.recording.recorded_run import loop_arrays, read_run

from helpers import CONFIG, assert_no_process_left, isolated_env, run_rths

pytestmark = pytest.mark.ros


def test_the_sample_controller_through_the_graph_gives_the_in_process_numbers(tmp_path):
    doc = yaml.safe_load((CONFIG / 'vrths' / 'tracking_vrths_sample.yaml').read_text())
    doc['substructure']['ros__parameters']['signal']['duration_s'] = 3.0
    config = tmp_path / 'vrths.yaml'
    config.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=400)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = read_run(out / 'bag')
    assert all(a.clean and a.received == 3 * 4096 for a in run.audits.values())
    recorded = loop_arrays(run)
    experiment = load_experiment(config)
    reference = experiment.run_in_process()
    for name in ('desired', 'command', 'displacement', 'force'):
        expected = getattr(reference, name)
        np.testing.assert_allclose(
            recorded[name], expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)), err_msg=name
        )
    # the command of step k used the measurement of step k - 1, never a later one
    replay = Compensator(experiment.compensator)
    previous = np.r_[0.0, recorded['displacement'][:-1]]
    commands = [replay.step(x, m) for x, m in zip(recorded['desired'], previous, strict=True)]
    np.testing.assert_allclose(recorded['command'], commands, rtol=0, atol=1e-12)
    assert_no_process_left(out)


def benchmark_rows(folder) -> list[dict[str, str]]:
    with (folder / 'benchmark.csv').open(encoding='utf-8') as handle:
        return list(csv.DictReader(handle))


def test_the_partitioned_benchmark_through_the_graph_gives_the_in_process_criteria(tmp_path):
    """Two trials (nominal, perturbed) of case 1 through the node graph and in process: the
    same J1-J9 to 1e-9, the drawn plants recorded, J1-J9 in each run's analysis.json."""
    common = ('vrths', '--case', '1', '--trials', '2', '--duration', '5')
    graph = run_rths(
        *common, '--graph', '--out', tmp_path / 'graph', env=isolated_env(), timeout=600
    )
    assert graph.returncode == 0, graph.stdout + graph.stderr
    local = run_rths(*common, '--workers', '1', '--out', tmp_path / 'local', timeout=300)
    assert local.returncode == 0, local.stdout + local.stderr
    through, alone = benchmark_rows(tmp_path / 'graph'), benchmark_rows(tmp_path / 'local')
    assert [r['trial'] for r in through] == ['1', '2']
    assert through[1]['ke'] != through[0]['ke']  # trial 2 is a draw
    for g, a in zip(through, alone, strict=True):
        assert g['valid'] == a['valid'] == 'True'
        assert g['ke'] == a['ke']
        assert g['steps'] == a['steps'] == str(5 * 4096)
        for key in ('j1_ms', *(f'j{i}_pct' for i in range(2, 10))):
            assert math.isclose(float(g[key]), float(a[key]), rel_tol=1e-9), key
        assert math.isclose(float(g['peak_force_n']), float(a['peak_force_n']), rel_tol=1e-6)
    assert float(through[0]['j2_pct']) > 1.0  # the motion has begun within the 5 s
    runs = sorted((tmp_path / 'graph' / 'trials').glob('*/run/analysis.json'))
    assert len(runs) == 2
    first = json.loads(runs[0].read_text())
    assert first['vrths_criteria']['j1_ms'] == float(through[0]['j1_ms'])
    assert first['complete'] is True
    for run in runs:
        assert_no_process_left(run.parent)


def test_a_graph_trial_that_reaches_the_force_capacity_is_invalid_and_keeps_its_data(tmp_path):
    """A gain of 40 drives the actuator past 8900 N: the interlock stops the run, the trial is
    invalid with the reason, and the bag keeps every step up to the trip."""
    bad = CompensatorDesign(type='file', rate_hz=4096.0, num=np.array([40.0]), den=np.array([1.0]))
    design = tmp_path / 'gain40.yaml'
    write_design(design, bad)
    out = tmp_path / 'bad'
    done = run_rths(
        'vrths', '--case', '1', '--duration', '8', '--graph',
        '--compensator', design, '--out', out, env=isolated_env(), timeout=400,
    )  # fmt: skip
    assert done.returncode == 1, done.stdout + done.stderr
    (row,) = benchmark_rows(out)
    assert row['valid'] == 'False'
    assert 'capacity 8900' in row['outcome']
    steps = int(row['steps'])
    assert 0 < steps < 8 * 4096
    (bag,) = (out / 'trials').glob('*/run/bag')
    run = read_run(bag)
    assert run.outcome.startswith('aborted')
    assert all(a.received >= steps for a in run.audits.values())
    assert_no_process_left(bag.parent)
