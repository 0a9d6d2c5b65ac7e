"""The shared foundations: one error base, one set of exit codes, one set of array types."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from types import ModuleType

import pytest

from rths_msgs_py.arrays import BoolArray, ComplexArray, FloatArray, IntArray
from rths_msgs_py.errors import ExitCode, RthsError

from helpers import ROOT

PACKAGES = ('rths_msgs_py', 'rths_compensator', 'rths_actuator_sim', 'rths_substructure')
SOURCES = sorted(p for name in PACKAGES for p in (ROOT / 'src' / name / name).rglob('*.py'))


def all_modules() -> list[ModuleType]:
    """Every module of the four packages, imported (rclpy is installed, so the nodes too)."""
    modules = []
    for name in PACKAGES:
        package = importlib.import_module(name)
        modules.append(package)
        for info in pkgutil.walk_packages(package.__path__, prefix=f'{name}.'):
            modules.append(importlib.import_module(info.name))
    return modules


def test_every_module_imports_and_every_error_derives_from_rths_error():
    modules = all_modules()
    assert len(modules) > 50
    errors = {
        cls
        for module in modules
        for _, cls in inspect.getmembers(module, inspect.isclass)
        if issubclass(cls, BaseException) and cls.__module__.split('.')[0] in PACKAGES
    }
    assert len(errors) >= 19
    outside = sorted(
        f'{c.__module__}.{c.__qualname__}' for c in errors if not issubclass(c, RthsError)
    )
    assert not outside, f'errors not derived from RthsError: {outside}'


def test_value_errors_stay_value_errors():
    from rths_compensator.identification.arx_fit import IdentificationError
    from rths_msgs_py.models.plants import PlantError
    from rths_substructure.dynamics.ground_motion import GroundMotionError
    from rths_substructure.dynamics.integrators import IntegrationError

    for cls in (PlantError, IdentificationError, GroundMotionError):
        assert issubclass(cls, ValueError)
    assert issubclass(IntegrationError, ArithmeticError)


def test_exit_codes_keep_their_numbers():
    assert {c.name: int(c) for c in ExitCode} == {
        'OK': 0,
        'FAILED': 1,
        'REFUSED': 2,
        'ABORTED': 3,
        'INTERRUPTED': 130,
    }


def _assigned_names(tree: ast.Module) -> set[str]:
    names = set()
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else []
        if isinstance(node, ast.AnnAssign):
            targets = [node.target]
        for target in targets:
            for leaf in ast.walk(target):
                if isinstance(leaf, ast.Name):
                    names.add(leaf.id)
    return names


@pytest.mark.parametrize('path', SOURCES, ids=lambda p: str(p.relative_to(ROOT / 'src')))
def test_array_types_and_exit_codes_are_defined_once(path):
    """Only ``arrays.py`` defines the array types; no module keeps its own exit codes."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    names = _assigned_names(tree)
    if path.name != 'arrays.py':
        assert not names & {'FloatArray', 'ComplexArray', 'IntArray', 'BoolArray'}
    assert not {n for n in names if n.startswith('EXIT_')}
    if path.parent.name == 'cli' or path.name == 'cli.py':  # a command returns an ExitCode
        for node in ast.walk(tree):
            if isinstance(node, ast.Return) and isinstance(node.value, ast.Constant):
                assert type(node.value.value) is not int, f'{path.name}:{node.lineno}'


def test_array_types_are_numpy_arrays():
    import numpy as np

    assert FloatArray.__args__[1].__args__[0] is np.float64
    assert ComplexArray.__args__[1].__args__[0] is np.complex128
    assert IntArray.__args__[1].__args__[0] is np.int64
    assert BoolArray.__args__[1].__args__[0] is np.bool_


def test_one_arx_model_serves_plants_and_identification():
    import numpy as np

    from rths_actuator_sim.simulator import ActuatorSimulator
    from rths_msgs_py.models.arx import ArxModel, ModelError
    from rths_msgs_py.models.plants import PlantError, arx_to_discrete
    from rths_msgs_py.models.specimen import Specimen

    model = ArxModel(a=[1.0, -1.2, 0.5], b=[0.1, 0.15, 0.05], rate_hz=1024.0, delay_steps=3)
    plant = arx_to_discrete(model, rate_hz=1024.0, delay_s=2 / 1024.0)
    assert plant.delay_steps == 5
    f = np.linspace(0.0, 500.0, 40)
    shifted = np.exp(-2j * np.pi * f * 2 / 1024.0) * model.frequency_response(f)
    np.testing.assert_allclose(plant.frequency_response(f), shifted, rtol=1e-12)
    assert model.dc_gain == pytest.approx(model.frequency_response(0.0).real, rel=1e-12)
    u = np.random.default_rng(0).standard_normal(200) * 1e-3
    y = ActuatorSimulator(
        sampling='end_of_hold', plant=arx_to_discrete(model, rate_hz=1024.0), specimen=Specimen()
    )
    np.testing.assert_allclose(y.run(u).displacement, model.simulate(u), atol=1e-16)
    with pytest.raises(ModelError, match=r'plant.a: the first coefficient'):
        ArxModel(a=[2.0], b=[1.0], rate_hz=1024.0)
    with pytest.raises(PlantError, match=r'plant.a: A\(z\^-1\) has poles'):
        arx_to_discrete(ArxModel(a=[1.0, -1.5], b=[1.0], rate_hz=1024.0), rate_hz=1024.0)
