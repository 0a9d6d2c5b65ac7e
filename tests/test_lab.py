"""Running it as a lab does: switching compensators while a test runs, through the graph."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import RTHS, assert_no_process_left, isolated_env, run_rths, write_experiment

from rths_substructure.analysis import loop_arrays, read_run

pytestmark = pytest.mark.ros


def _wait_for_steps(out: Path, env: dict[str, str], timeout: float = 60.0) -> None:
    """Until the substructure logs that every peer connected (the run is under way)."""
    log = out / 'logs' / 'substructure.log'
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if log.is_file() and 'starting' in log.read_text():
            return
        time.sleep(0.2)
    pytest.fail('the run did not start')


def test_switching_the_compensator_while_a_test_runs(tmp_path, identified_model2):
    config = write_experiment(
        tmp_path / 'switch.yaml',
        duration_s=14.0,
        compensator={'type': 'none', 'model_file': str(identified_model2)},
    )
    out = tmp_path / 'out'
    env = isolated_env()
    run = subprocess.Popen(
        [str(RTHS), 'run', str(config), '--out', str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for_steps(out, env)
        time.sleep(4.0)  # a few thousand steps without compensation
        refused = run_rths('param', 'set', 'compensator', 'fc_hz', '600', env=env, timeout=60)
        assert refused.returncode == 1
        assert 'fc_hz' in refused.stderr
        no_model = run_rths('param', 'set', 'compensator', 'n_taps', '0', env=env, timeout=60)
        assert no_model.returncode == 1
        switched = run_rths('param', 'set', 'compensator', 'type', 'zpetc', env=env, timeout=60)
        assert switched.returncode == 0, switched.stderr
        got = run_rths('param', 'get', 'compensator', 'type', env=env, timeout=60)
        assert got.stdout.strip() == 'zpetc'
        listed = run_rths('param', 'list', 'compensator', env=env, timeout=60)
        assert 'switch.blend_s' in listed.stdout.split()
        _, stderr = run.communicate(timeout=240)
    finally:
        if run.poll() is None:
            run.terminate()
            run.wait(timeout=30)
    assert run.returncode == 0, stderr
    analysis = json.loads((out / 'analysis.json').read_text())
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
    jump = abs(command[at] - command[at - 1])
    typical = np.percentile(np.abs(np.diff(arrays['desired'])), 99)
    assert jump < typical  # no bump at the switch
    assert_no_process_left(out)
