"""Fixtures the tests share (helpers to import are in ``helpers.py``)."""

from __future__ import annotations

import os
import re
from functools import cache
from pathlib import Path

import pytest

# As `make test` runs the suite, also under a bare `pytest`: identification fits in the test's
# process (the suite's own workers already fill the cores, and a pool spawned from a test's
# process, with its resource tracker, would outlive the test).
os.environ.setdefault('RTHS_WORKERS', '1')

MODULE_FIXTURE = re.compile(r"@pytest\.fixture\(scope='module'\)\s*\ndef (\w+)")
"""A module-scoped fixture in a test file's source (the fixtures it shares between its tests)."""


@cache
def module_fixtures(path: Path) -> frozenset[str]:
    """The names of the module-scoped fixtures a test file defines."""
    return frozenset(MODULE_FIXTURE.findall(path.read_text(encoding='utf-8')))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Keep a module's tests that share a module-scoped fixture on one worker; long tests first.

    With ``pytest -n N --dist loadgroup`` (``make test``) every other test goes to whichever
    worker is free; the tests that read one module-scoped run (a graph run, a campaign) stay
    together, so that the run is made once.
    """
    for item in items:
        shared = module_fixtures(Path(str(item.path))) & set(getattr(item, 'fixturenames', ()))
        if shared:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split('::')[0]))
    # The long tests first (those that start nodes or are marked slow), the quick ones after:
    # the workers hand out tests in this order, so that the run does not end with one worker
    # still in a long test while the others wait for it.
    items.sort(key=lambda item: item.get_closest_marker('ros') is None
               and item.get_closest_marker('slow') is None)  # fmt: skip


@pytest.fixture(scope='session')
def identified_model2(tmp_path_factory) -> Path:
    """An ARX model identified by BIC from Model #2 data with 1 um sensor noise (a model file).

    A shorter campaign than the paper's (tests of 10 s, 12 validation sets), all 841 models.
    """
    import numpy as np

    from rths_actuator_sim.sensors import SensorNoise
    from rths_actuator_sim.simulator import ActuatorSimulator
    from rths_compensator.identification.arx_fit import IoRecord, identify
    from rths_compensator.identification.model_files import write_model
    from rths_msgs_py.models.plants import MODEL_2, discretise
    from rths_msgs_py.models.specimen import Specimen
    from rths_substructure.dynamics.signals import BandLimitedWhiteNoise

    plant = discretise(MODEL_2, rate_hz=1024.0)
    peaks = (0.00254, 0.00508, 0.0127, 0.0254, 0.0381)

    def record(i: int) -> IoRecord:
        sig = BandLimitedWhiteNoise(
            bandwidth_hz=(64.0, 128.0)[i % 2], peak_m=peaks[(i // 2) % 5], duration_s=10.0, seed=i
        )
        u = sig.generate(1024.0)
        sim = ActuatorSimulator(
            plant=plant,
            specimen=Specimen(),
            noise=SensorNoise(displacement_std_m=1e-6, seed=1000 + i),
        )
        return IoRecord(u=u, y=sim.run(u, whole_record=True).displacement, rate_hz=1024.0)

    result = identify([record(i) for i in range(10)], [record(100 + i) for i in range(12)])
    path = tmp_path_factory.mktemp('model') / 'model2.yaml'
    write_model(path, result.model)
    _ = np
    return path


class PlottedAxes:
    """What one axes of a saved figure drew: its labels, lines (by label) and bar heights."""

    def __init__(self, ax) -> None:
        import numpy as np

        self.title = ax.get_title()
        self.ylabel = ax.get_ylabel()
        self.lines = {
            line.get_label(): (np.asarray(line.get_xdata()), np.asarray(line.get_ydata()))
            for line in ax.get_lines()
        }
        self.bars = [patch.get_height() for patch in ax.patches if hasattr(patch, 'get_height')]


@pytest.fixture
def saved_figures(monkeypatch):
    """Every figure saved while the test runs (in this process), by file name: its axes' data.

    Figure tests assert on what was plotted, not on a file's size.
    """
    from matplotlib.figure import Figure

    saved: dict[str, list[PlottedAxes]] = {}
    original = Figure.savefig

    def recording(self, fname, *args, **kwargs):
        saved[Path(fname).name] = [PlottedAxes(ax) for ax in self.axes]
        return original(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, 'savefig', recording)
    return saved
