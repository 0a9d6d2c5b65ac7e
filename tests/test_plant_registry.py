"""The plant registry: a named plant and a plant-file type added by registration alone."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from rths_actuator_sim.parameters import PARAMETERS, build_simulator
from rths_compensator.registry import CompensatorSpec, build_design
from rths_msgs_py.models.plant_files import (
    PlantFileKind,
    load_plant_file,
    register_plant_file_kind,
    unregister_plant_file_kind,
)
from rths_msgs_py.models.plants import (
    ContinuousPlant,
    NamedPlant,
    PlantError,
    discretise,
    named_plant,
    plant_names,
    register_plant,
    unregister_plant,
)

RATE = 1024.0
SLOW = ContinuousPlant.all_pole('slow', (-60.0, -20.0 + 50.0j, -20.0 - 50.0j))


@pytest.fixture
def slow_plant():
    """A plant registered by name for the test only."""
    plant = register_plant(NamedPlant(name='slow', summary='a slower actuator', model=SLOW))
    yield plant
    unregister_plant(plant.name)


def test_the_builtin_plants_are_the_papers_and_ideal():
    assert plant_names() == ('model1', 'model2', 'ideal')
    assert plant_names(model_based=True) == ('model1', 'model2')
    with pytest.raises(PlantError, match="unknown plant 'model9'"):
        named_plant('model9')


def test_a_registered_plant_reaches_the_simulator_and_model_ff(slow_plant):
    specs = {spec.name: spec for spec in PARAMETERS}
    assert 'slow' in specs['plant'].allowed_choices
    sim = build_simulator({'plant': 'slow'})
    np.testing.assert_allclose(
        sim.plant.frequency_response([1.0, 5.0]),
        discretise(SLOW, rate_hz=RATE).frequency_response([1.0, 5.0]),
    )
    design = build_design(
        CompensatorSpec.of('model_ff', plant_model='slow', alpha=3.0), rate_hz=RATE
    )
    # model_ff cancels the plant's poles and puts them 3 times out: a third of the lag is left
    f = [0.5, 1.0]
    t = discretise(SLOW, rate_hz=RATE).frequency_response(f)
    t_g = t * design.frequency_response(f)
    lag, left = np.angle(t), np.angle(t_g)
    np.testing.assert_allclose(left, lag / 3, rtol=0.05)
    with pytest.raises(PlantError, match='registered already'):
        register_plant(NamedPlant(name='slow', summary='', model=SLOW))


def test_a_registered_plant_file_type_is_read_like_the_builtin_ones(tmp_path):
    def read_first_order(doc, name, _delay_steps):
        tau = float(doc['tau_s'])
        return ContinuousPlant(name=name, num=(1.0 / tau,), den=(1.0, 1.0 / tau))

    register_plant_file_kind(
        PlantFileKind(name='first_order', summary='tau_s: 1/(tau s + 1)', parse=read_first_order)
    )
    try:
        path = tmp_path / 'lag.yaml'
        path.write_text(yaml.safe_dump({'plant': {'type': 'first_order', 'tau_s': 0.02}}))
        plant = load_plant_file(path, rate_hz=RATE)
        expected = discretise(ContinuousPlant(name='x', num=(50.0,), den=(1.0, 50.0)), rate_hz=RATE)
        np.testing.assert_allclose(
            plant.frequency_response([2.0, 8.0]), expected.frequency_response([2.0, 8.0])
        )
    finally:
        unregister_plant_file_kind('first_order')
    with pytest.raises(
        PlantError,
        match=r"plant.type: unknown plant-file type 'first_order' \(choose from tf, zpk, ss, arx",
    ):
        load_plant_file(path, rate_hz=RATE)
