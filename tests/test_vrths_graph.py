"""The vRTHS transfer system and the sample controller through the node graph at 4096 Hz."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from rths_compensator.runtime.compensator import Compensator
from rths_substructure.analysis.run import loop_arrays, read_run
from rths_substructure.experiment.config import load_experiment

from helpers import CONFIG, assert_no_process_left, isolated_env, run_rths

pytestmark = pytest.mark.ros


def test_the_sample_controller_through_the_graph_gives_the_in_process_numbers(tmp_path):
    doc = yaml.safe_load((CONFIG / 'vrths' / 'tracking_vrths_sample.yaml').read_text())
    doc['substructure']['ros__parameters']['signal']['duration_s'] = 3.0
    config = tmp_path / 'vrths.yaml'
    config.write_text(yaml.safe_dump(doc))
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, env=isolated_env(), timeout=400)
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
