"""Experiment files: checked before anything starts, refused with the field named."""

from __future__ import annotations

from pathlib import Path

import pytest

from rths_substructure.experiment.config import (
    ExperimentError,
    load_experiment,
    read_parameters_file,
)

from helpers import CONFIG, run_rths, write_experiment


def test_standard_tracking_test_is_the_papers():
    exp = load_experiment(CONFIG / 'tracking_blwn.yaml')
    assert exp.rate_hz == 1024.0
    assert exp.signal.steps == 20 * 1024
    assert exp.signal.band_hz == (0.0, 20.0)
    assert max(abs(exp.signal.desired)) == pytest.approx(0.00508)
    assert exp.compensator.type == 'none'
    assert exp.actuator.plant.name == 'model1'
    assert exp.actuator.specimen.mass_kg == 580.0
    assert exp.actuator.specimen.stiffness_n_per_m == 1.403e6


def test_wildcard_section_reaches_every_node(tmp_path):
    path = write_experiment(tmp_path / 'e.yaml')
    text = path.read_text().replace('loop_rate_hz: 1024.0', 'loop_rate_hz: 2048.0')
    path.write_text(text)
    params = read_parameters_file(path)
    assert {params[n]['loop_rate_hz'] for n in ('substructure', 'compensator', 'actuator_sim')} == {
        2048.0
    }
    assert 'loop_rate_hz' not in params['recorder']
    assert load_experiment(path).signal.steps == 6 * 2048


BAD_CASES = [
    ({'compensator': {'type': 'pid'}}, 'compensator.type: must be one of none, fir, npz_ignore'),
    ({'substructure': {'signal.peak_m': -0.001}}, 'substructure.signal.peak_m: must be >= 0'),
    (
        {'substructure': {'signal.bandwidth_hz': 512.0}},
        'substructure.signal.bandwidth_hz: must be above 0 and below Nyquist (512 Hz)',
    ),
    (
        {'substructure': {'signal.source': 'csv', 'signal.csv_file': 'missing.csv'}},
        'substructure.signal.csv_file: no such file',
    ),
    ({'actuator_sim': {'plant': 'model7'}}, 'actuator_sim.plant: must be one of model1, model2'),
    (
        {'actuator_sim': {'specimen.mass_kg': 'heavy'}},
        "actuator_sim.specimen.mass_kg: expected float, got 'heavy'",
    ),
    ({'substructure': {'signal.pek_m': 0.01}}, 'substructure.signal.pek_m: unknown parameter'),
    ({'recorder': {'storage': 'rosbag1'}}, 'recorder.storage: must be one of mcap, sqlite3'),
    ({'actuator_sim': {'loop_rate_hz': 2048.0}}, 'loop_rate_hz: nodes disagree'),
]


@pytest.mark.parametrize(('overrides', 'message'), BAD_CASES)
def test_bad_experiment_is_refused_naming_the_field(tmp_path, overrides, message):
    path = write_experiment(tmp_path / 'bad.yaml', **overrides)
    with pytest.raises(ExperimentError) as err:
        load_experiment(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)


def test_structural_problems_in_the_file(tmp_path):
    path = tmp_path / 'x.yaml'
    path.write_text('substructure:\n  parameters: {}\n')
    with pytest.raises(ExperimentError, match='expected one key "ros__parameters"'):
        load_experiment(path)
    path.write_text('planner:\n  ros__parameters: {}\n')
    with pytest.raises(ExperimentError, match='planner: unknown node'):
        load_experiment(path)
    path.write_text('a: [1\n')
    with pytest.raises(ExperimentError, match='not valid YAML'):
        load_experiment(path)
    with pytest.raises(ExperimentError, match='no such file'):
        load_experiment(tmp_path / 'absent.yaml')


@pytest.mark.parametrize(('overrides', 'message'), BAD_CASES[:4])
def test_rths_run_refuses_with_one_line_and_exit_2(tmp_path, overrides, message):
    path = write_experiment(tmp_path / 'bad.yaml', **overrides)
    out = tmp_path / 'out'
    proc = run_rths('run', path, '--out', out, timeout=60)
    assert proc.returncode == 2
    assert 'Traceback' not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert message in lines[0]
    assert not out.exists()  # nothing started, nothing written


def test_rths_run_refuses_a_missing_file(tmp_path):
    proc = run_rths('run', tmp_path / 'none.yaml', '--out', tmp_path / 'o', timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().endswith('none.yaml: no such file')


def test_rths_analyze_refuses_a_folder_that_is_not_a_bag(tmp_path):
    proc = run_rths('analyze', tmp_path, timeout=60)
    assert proc.returncode == 2
    assert 'not a rosbag2 folder' in proc.stderr
    assert 'Traceback' not in proc.stderr


@pytest.mark.slow
def test_help_lists_the_subcommands():
    proc = run_rths('--help', timeout=60)
    assert proc.returncode == 0
    for sub in ('run', 'analyze', 'bench'):
        assert sub in proc.stdout


def test_every_config_file_in_the_repository_loads():
    paths = sorted(Path(CONFIG).glob('*.yaml'))
    assert len(paths) >= 5, paths  # the glob looks where the configs are
    for path in paths:
        experiment = load_experiment(path)
        assert experiment.plan.steps > 0, path
        assert experiment.rate_hz > 0, path
        assert set(experiment.parameters) >= {'substructure', 'compensator', 'actuator_sim'}, path


def test_rths_identify_refuses_a_folder_without_bags(tmp_path):
    (tmp_path / 'estimation' / 'a' / 'run' / 'bag').mkdir(parents=True)
    proc = run_rths('identify', tmp_path, '--out', tmp_path / 'm.yaml', timeout=120)
    assert proc.returncode == 2
    assert 'not a rosbag2 folder' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_exponent_floats_are_doubles_as_rclpy_reads_them(tmp_path):
    """``1.19e6`` and ``5e-3`` are doubles to rclpy's parameter parser: so they are here."""
    path = write_experiment(tmp_path / 'e.yaml')
    text = path.read_text()
    text = text.replace('stiffness_n_per_m: 1403000.0', 'stiffness_n_per_m: 1.19e6')
    text = text.replace('peak_m: 0.00508', 'peak_m: 5e-3')
    path.write_text(text)
    params = read_parameters_file(path)
    assert params['actuator_sim']['specimen.stiffness_n_per_m'] == 1.19e6
    assert params['substructure']['signal.peak_m'] == 0.005
    experiment = load_experiment(path)
    assert experiment.actuator.specimen.stiffness_n_per_m == 1.19e6
    assert max(abs(experiment.signal.desired)) == pytest.approx(0.005)
    # quoted, it is a string to both parsers: refused, naming the field
    path.write_text(text.replace('peak_m: 5e-3', "peak_m: '5e-3'"))
    with pytest.raises(ExperimentError, match=r'substructure\.signal\.peak_m'):
        load_experiment(path)
