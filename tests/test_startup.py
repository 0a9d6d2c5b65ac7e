"""What a node process imports: the loop's processes start without the heavy libraries.

A node process is started for every run, and its imports are most of its start-up: scipy.signal
alone (with the scipy.stats it imports) takes about as long as the rest together. The loop
nodes' cores need none of it to build a run's loop (the FIR's design included), so it is
imported only by the functions that use it. These tests build what the nodes build, in a fresh
interpreter, and look at what was imported.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from helpers import ROOT

HEAVY = ('scipy.signal', 'scipy.stats', 'control', 'matplotlib', 'cvxpy')
"""Modules no loop process imports to build its nodes."""

BUILD = """
import json, sys
from pathlib import Path
import rths_substructure.nodes.container
import rths_substructure.nodes.recorder
from rths_substructure.experiment.config import load_experiment
experiment = load_experiment(Path(sys.argv[1]))
plan = experiment.plan
getattr(plan, 'reference', None)  # what the substructure node computes before it is ready
print(json.dumps(sorted(m for m in json.loads(sys.argv[2]) if m in sys.modules)))
"""


@pytest.mark.parametrize(
    'config', ['rths_elcentro_fir.yaml', 'rths_blwn_fir.yaml', 'tracking_blwn.yaml']
)
def test_the_loop_nodes_build_a_run_without_the_heavy_libraries(config):
    proc = subprocess.run(
        [sys.executable, '-c', BUILD, str(ROOT / 'config' / config), json.dumps(HEAVY)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.splitlines()[-1]) == []


def test_the_check_sees_a_heavy_import():
    """The same script reports scipy.signal once something imports it."""
    proc = subprocess.run(
        [
            sys.executable,
            '-c',
            'import scipy.signal\n' + BUILD,
            str(ROOT / 'config' / 'tracking_blwn.yaml'),
            json.dumps(HEAVY),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert 'scipy.signal' in json.loads(proc.stdout.splitlines()[-1])
