"""RTHS of the paper's frame through the node graph: the same numbers as in one process."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from rths_substructure.analysis.run import analyze_run
from rths_substructure.experiment.config import load_experiment
from rths_substructure.graph.launch import write_run_config
from rths_substructure.recording.recorded_run import loop_arrays, read_run

from helpers import (
    CHILDREN,
    CONFIG,
    assert_no_process_left,
    isolated_env,
    run_rths,
    run_with_fake_node,
)

pytestmark = pytest.mark.ros


def _copy(tmp_path: Path, base: str, **sections: dict) -> Path:
    """A config beside the originals' data (paths made absolute), with values replaced."""
    exp = load_experiment(CONFIG / base)
    path = tmp_path / base
    write_run_config(exp, path)
    doc = yaml.safe_load(path.read_text())
    for node, values in sections.items():
        target = doc.setdefault(node, {}).setdefault('ros__parameters', {})
        for key, value in values.items():
            if isinstance(value, dict):
                target.setdefault(key, {}).update(value)
            else:
                target[key] = value
    path.write_text(yaml.safe_dump(doc))
    return path


EL_CENTRO_S = 8.0
"""The record's strong motion, through the graph (the whole record's error is checked in
process, tests/test_structure.py, and by the main job)."""


def test_el_centro_rths_with_the_fir_compensator_through_the_graph(tmp_path, saved_figures):
    """LS n=200 fc=32: delay < 1 ms, RTHS error < 3 % and a third of no compensation's, equal
    to the in-process run to 1e-9."""
    ground = {'ground': {'max_duration_s': EL_CENTRO_S}}
    config = _copy(tmp_path, 'rths_elcentro_fir.yaml', substructure=ground)
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, env=isolated_env(), timeout=400, figures=True)
    assert proc.returncode == 0, proc.stderr
    analysis = json.loads((out / 'analysis.json').read_text())
    (segment,) = analysis['segments']
    assert segment['compensator'] == 'fir'
    assert segment['steps'] == EL_CENTRO_S * 1024
    assert segment['lost_steps'] == 0
    assert abs(segment['delay_ms']) < 1.0
    assert segment['rmse_rths_percent'] < 3.0
    assert 'RTHS error' in proc.stdout  # the paper's figure printed beside ours
    exp = load_experiment(config)
    record = exp.run_in_process()
    run = read_run(out / 'bag')
    arrays = loop_arrays(run)
    for name in ('desired', 'command', 'displacement', 'force'):
        scale = np.max(np.abs(getattr(record, name)))
        np.testing.assert_allclose(arrays[name], getattr(record, name), rtol=0, atol=1e-9 * scale)
    np.testing.assert_array_equal(arrays['reference_displacement'], exp.plan.reference.displacement)
    # Fig. 9 (b) plots the RTHS and the reference's interface displacement in mm; (a) the forces
    force, displacement = saved_figures['fig9_time_histories.png'][:2]
    np.testing.assert_array_equal(displacement.lines['RTHS'][1], 1e3 * arrays['displacement'])
    np.testing.assert_array_equal(
        displacement.lines['reference (whole frame)'][1], 1e3 * exp.plan.reference.displacement
    )
    np.testing.assert_array_equal(force.lines['RTHS'][1], arrays['force'] / 1e3)
    without = load_experiment(_copy(tmp_path, 'rths_elcentro.yaml', substructure=ground))
    base = without.run_in_process()
    from rths_compensator.metrics import relative_rms_error

    assert (
        segment['rmse_rths_percent']
        <= relative_rms_error(base.displacement, without.plan.reference.displacement) / 3
    )
    assert_no_process_left(out)


def test_with_an_ideal_actuator_the_graph_reproduces_the_reference(tmp_path):
    config = _copy(
        tmp_path,
        'rths_elcentro.yaml',
        substructure={'ground': {'max_duration_s': 4.0}},
        actuator_sim={'plant': 'ideal'},
        # plant 1 measured at the end of the hold: the measurement of step k is its desired
        **{'/**': {'sampling': 'end_of_hold'}},
    )
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    arrays = loop_arrays(read_run(out / 'bag'))
    assert arrays['displacement'].size == 4096
    scale = np.max(np.abs(arrays['reference_displacement']))
    np.testing.assert_allclose(
        arrays['displacement'], arrays['reference_displacement'], rtol=0, atol=1e-9 * scale
    )
    assert_no_process_left(out)


FAKE_ACTUATOR = CHILDREN / 'fake_actuator.py'


def test_a_non_finite_integration_through_the_graph_stops_and_keeps_the_bag(tmp_path):
    config = _copy(tmp_path, 'rths_elcentro.yaml', substructure={'ground': {'max_duration_s': 3.0}})
    bag = tmp_path / 'bag'
    out = run_with_fake_node(
        FAKE_ACTUATOR, '300', config, bag, real=('recorder', 'compensator', 'substructure')
    )
    assert 'non-finite at step 300' in out
    analysis = analyze_run(read_run(bag))
    assert analysis.outcome == 'aborted: the numerical substructure became non-finite at step 300'
    assert analysis.steps_run == 301
    assert analysis.topics['/rths/measured'].received == 301
