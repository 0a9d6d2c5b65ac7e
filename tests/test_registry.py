"""The compensator registry: a new type through the registry alone, in every place it reaches.

The toy type is a module written by the test (a first-order lead, ``G = 1 + k (1 - z^-1)`` with
``k = tau f_s``, which advances the command by about ``tau``). It reaches ``rths design`` as a
plugin (an entry point of a distribution on ``PYTHONPATH``, as a lab's own package would), and
an in-process tracking run through ``register``; no file of the project is edited.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from rths_compensator.design.compensator_design import CompensatorError, read_design
from rths_compensator.metrics import estimate_frequency_response, mean_delay
from rths_compensator.parameters import node_parameters
from rths_compensator.registry import (
    CompensatorSpec,
    CompensatorType,
    RegistryError,
    build_design,
    parameter_specs,
    register,
    study_variants,
    type_names,
    unregister,
)
from rths_msgs_py.params import ParameterSpec
from rths_substructure.experiment.config import load_experiment

ROOT = Path(__file__).resolve().parents[1]
RTHS = Path(sys.executable).parent / 'rths'

TOY_MODULE = '''
"""A toy compensator type: a first-order lead of tau seconds."""

from __future__ import annotations

import numpy as np

from rths_compensator.design.compensator_design import CompensatorDesign, check_design
from rths_compensator.registry import CompensatorType, StudyVariants
from rths_msgs_py.params import ParameterSpec


def build(spec, context):
    k = spec['toy_tau_s'] * context.rate_hz
    design = CompensatorDesign(
        type=spec.type,
        rate_hz=context.rate_hz,
        num=np.array([1.0 + k, -k]),
        den=np.array([1.0]),
        parameters=dict(spec.values),
    )
    check_design(design, 1.0, 1e-9)
    return design


TYPE = CompensatorType(
    name='toy_lead',
    summary='A first-order lead of toy_tau_s seconds.',
    build=build,
    parameters=(
        ParameterSpec(
            name='toy_tau_s',
            default=0.01,
            description='Lead time (s).',
            min_value=0.0,
            max_value=0.1,
        ),
    ),
    studies={'sweep': StudyVariants(axes={'toy_tau_s': (0.01, 0.02)})},
    labels={'toy_tau_s': 'tau'},
)
'''


@pytest.fixture
def toy_package(tmp_path: Path) -> Path:
    """A folder holding the toy module and a distribution that names it as a plugin."""
    folder = tmp_path / 'plugins'
    folder.mkdir()
    (folder / 'toy_lead.py').write_text(TOY_MODULE)
    dist = folder / 'toy_lead-0.1.dist-info'
    dist.mkdir()
    (dist / 'METADATA').write_text('Metadata-Version: 2.1\nName: toy-lead\nVersion: 0.1\n')
    (dist / 'entry_points.txt').write_text('[rths.compensators]\ntoy_lead = toy_lead:TYPE\n')
    return folder


@pytest.fixture
def toy_type(toy_package: Path) -> CompensatorType:
    """The toy type registered in this process for the test, and removed after it."""
    loader = importlib.util.spec_from_file_location('toy_lead', toy_package / 'toy_lead.py')
    assert loader is not None
    assert loader.loader is not None
    module = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(module)
    kind = register(module.TYPE)
    yield kind
    unregister(kind.name)


def _delay_ms(experiment_file: Path) -> float:
    record = load_experiment(experiment_file).run_in_process()
    est = estimate_frequency_response(record.desired, record.displacement, rate_hz=1024.0)
    return 1e3 * mean_delay(est.freqs_hz, est.response, (0.0, 20.0))


def _tracking_experiment(path: Path, compensator: dict) -> Path:
    doc = yaml.safe_load((ROOT / 'config' / 'tracking_blwn.yaml').read_text())
    doc['substructure']['ros__parameters']['signal']['duration_s'] = 8.0
    doc['compensator'] = {'ros__parameters': compensator}
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.slow
def test_a_plugin_type_reaches_rths_design_with_no_project_file_edited(toy_package, tmp_path):
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(toy_package), os.environ.get('PYTHONPATH', '')])
    )
    out = tmp_path / 'toy.yaml'
    helped = subprocess.run(
        [str(RTHS), 'design', '--help'], env=env, capture_output=True, text=True, check=False
    )
    assert '--toy-tau-s' in helped.stdout
    assert 'toy_lead' in helped.stdout
    done = subprocess.run(
        [str(RTHS), 'design', '--type', 'toy_lead', '--toy-tau-s', '0.015', '--out', str(out)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    design = read_design(out, rate_hz=1024.0)
    assert design.type == 'toy_lead'
    assert design.parameters == {'toy_tau_s': 0.015}
    np.testing.assert_allclose(design.num, [1.0 + 15.36, -15.36])
    refused = subprocess.run(
        [str(RTHS), 'design', '--type', 'toy_lead', '--toy-tau-s', '0.5', '--out', str(out)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    assert refused.returncode == 2
    assert 'toy_tau_s: must be <= 0.1' in refused.stderr


def test_a_registered_type_runs_in_process_and_joins_node_and_studies(toy_type, tmp_path):
    assert 'toy_lead' in type_names()
    node = {spec.name: spec for spec in node_parameters()}
    assert 'toy_lead' in node['type'].allowed_choices
    assert node['toy_tau_s'].default == 0.01
    none = _delay_ms(_tracking_experiment(tmp_path / 'none.yaml', {'type': 'none'}))
    lead = _delay_ms(
        _tracking_experiment(tmp_path / 'lead.yaml', {'type': 'toy_lead', 'toy_tau_s': 0.012})
    )
    # the plant lags about 16-20 ms over 0-20 Hz; the lead takes about 12 ms of it away
    assert 14.0 < none < 25.0
    assert 8.0 < none - lead < 14.0
    labels = [
        label
        for label, _ in study_variants('sweep', common={'model_file': 'm.yaml', 'epsilon': 0.05})
    ]
    assert {'toy_lead-tau0.01', 'toy_lead-tau0.02'} <= set(labels)


def test_every_node_parameter_of_a_type_comes_from_its_entry():
    names = {spec.name for spec in parameter_specs()}
    assert {'scheme', 'n_taps', 'fc_hz', 'epsilon', 'alpha', 'model_file', 'design_file'} <= names
    fir = CompensatorSpec.of('fir', model_file='m.yaml', n_taps=50, alpha=3.0)
    assert fir.values['n_taps'] == 50
    assert 'alpha' not in fir.values  # another type's parameter is dropped
    assert next(iter(fir.values)) == 'model_file'


def test_a_node_value_is_checked_whatever_type_is_active():
    from rths_compensator.parameters import spec_from_parameters

    spec, rate = spec_from_parameters({'type': 'zpetc', 'model_file': 'm.yaml', 'fc_hz': 100.0})
    assert spec.type == 'zpetc'
    assert rate == 1024.0
    with pytest.raises(CompensatorError, match='fc_hz: must be above 0 and below Nyquist'):
        spec_from_parameters({'type': 'zpetc', 'model_file': 'm.yaml', 'fc_hz': 600.0})
    with pytest.raises(CompensatorError, match='alpha: must be above 1'):
        spec_from_parameters({'type': 'none', 'alpha': 1.0})


def test_registry_refusals_name_the_field():
    with pytest.raises(CompensatorError, match='type: unknown compensator type'):
        CompensatorSpec.of('pid')
    with pytest.raises(CompensatorError, match='bogus: not a parameter'):
        CompensatorSpec.of('none', bogus=1)
    with pytest.raises(CompensatorError, match='n_taps: must be >= 1'):
        CompensatorSpec.of('fir', model_file='m.yaml', n_taps=0)
    with pytest.raises(CompensatorError, match='fc_hz: must be above 0 and below Nyquist'):
        build_design(CompensatorSpec.of('fir', model_file='m.yaml', fc_hz=600.0), rate_hz=1024.0)
    clash = CompensatorType(
        name='clash',
        summary='',
        build=lambda spec, context: None,
        parameters=(ParameterSpec(name='n_taps', default=3, description='other'),),
    )
    with pytest.raises(RegistryError, match='n_taps is declared differently'):
        register(clash)
    assert 'clash' not in type_names()
    with pytest.raises(RegistryError, match='registered already'):
        register(CompensatorType(name='fir', summary='', build=lambda spec, context: None))


def test_a_type_may_not_take_the_nodes_own_names():
    own = ParameterSpec(name='switch.blend_s', default=0.1, description='the node')
    with pytest.raises(RegistryError, match="parameter switch.blend_s is the node's own"):
        register(CompensatorType(name='own', summary='', build=None, parameters=(own,)))
    with pytest.raises(RegistryError, match='type: reserved name'):
        register(CompensatorType(name='type', summary='', build=None))
    assert 'own' not in type_names()
