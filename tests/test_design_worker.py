"""The compensator's design worker: a process of its own, started before the run may begin."""

from __future__ import annotations

import time

import pytest

from rths_compensator.node import DesignProcess


@pytest.mark.slow
def test_the_design_worker_is_started_only_once_its_imports_are_made():
    """The node is not ready before (ReadinessAnnouncer ``also``): the worker's start takes
    most of a CPU for seconds, which the loop would share on a small machine."""
    designer = DesignProcess()
    try:
        assert not designer.started()  # spawning and importing numpy, scipy and cvxpy
        deadline = time.monotonic() + 120.0
        while not designer.started():
            assert time.monotonic() < deadline, 'the worker did not start'
            time.sleep(0.05)
        design = designer.design({})
        assert design.summary()['type'] == 'none'
    finally:
        designer.close()
