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

from helpers import CHILDREN, ROOT

HEAVY = ('scipy.signal', 'scipy.stats', 'control', 'matplotlib', 'cvxpy')
"""Modules no loop process imports to build its nodes."""

BUILD = CHILDREN / 'build_loop_nodes.py'


@pytest.mark.parametrize(
    'config', ['rths_elcentro_fir.yaml', 'rths_blwn_fir.yaml', 'tracking_blwn.yaml']
)
def test_the_loop_nodes_build_a_run_without_the_heavy_libraries(config):
    proc = subprocess.run(
        [sys.executable, str(BUILD), str(ROOT / 'config' / config), json.dumps(HEAVY)],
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
            str(BUILD),
            str(ROOT / 'config' / 'tracking_blwn.yaml'),
            json.dumps(HEAVY),
            'scipy.signal',
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert 'scipy.signal' in json.loads(proc.stdout.splitlines()[-1])
