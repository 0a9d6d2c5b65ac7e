"""User plants from YAML, transport delays, sensor noise and interlocks of the simulator."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from scipy.signal import lfilter, lsim, tf2ss

from rths_actuator_sim.limits import ActuatorLimits, Trip
from rths_actuator_sim.parameters import build_simulator
from rths_actuator_sim.sensors import SensorNoise
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_msgs_py.models.plant_files import load_plant_file
from rths_msgs_py.models.plants import MODEL_1, ContinuousPlant, PlantError, discretise
from rths_msgs_py.models.specimen import Specimen

RATE = 1024.0
F = np.linspace(0.5, 100, 50)


def write(tmp_path, doc, name='plant.yaml'):
    path = tmp_path / name
    path.write_text(yaml.safe_dump({'plant': doc}))
    return path


def test_tf_zpk_and_ss_files_give_the_same_plant_as_the_builtin(tmp_path):
    ref = discretise(MODEL_1, rate_hz=RATE).frequency_response(F)
    poles = ['-128.06', '-32.08+87.34j', [-32.08, -87.34]]
    a, b, c, d = tf2ss(MODEL_1.num, MODEL_1.den)
    docs = [
        {'type': 'tf', 'num': list(MODEL_1.num), 'den': list(MODEL_1.den)},
        {'type': 'zpk', 'zeros': [], 'poles': poles, 'gain': MODEL_1.num[0]},
        {'type': 'ss', 'A': a.tolist(), 'B': b.tolist(), 'C': c.tolist(), 'D': d.tolist()},
    ]
    for doc in docs:
        plant = load_plant_file(write(tmp_path, doc), rate_hz=RATE)
        np.testing.assert_allclose(plant.frequency_response(F), ref, rtol=1e-9)
        assert plant.exact_derivatives


def test_arx_file_runs_at_its_own_rate_only(tmp_path):
    num, den = discretise(MODEL_1, rate_hz=RATE).transfer_function()
    path = write(tmp_path, {'type': 'arx', 'a': den.tolist(), 'b': num.tolist(), 'fs': 1024})
    plant = load_plant_file(path, rate_hz=RATE)
    u = np.random.default_rng(0).standard_normal(500) * 1e-3
    sim = ActuatorSimulator(sampling='end_of_hold', plant=plant, specimen=Specimen())
    np.testing.assert_allclose(sim.run(u).displacement, lfilter(num, den, u), atol=1e-16)
    assert not plant.exact_derivatives
    with pytest.raises(PlantError, match=r'plant.fs: the ARX model is at 1024 Hz .* 2048 Hz'):
        load_plant_file(path, rate_hz=2048.0)


@pytest.mark.parametrize(
    ('doc', 'field'),
    [
        (
            {'type': 'ss', 'A': [[-1.0, 0.0], [0.0, -2.0]], 'B': [1.0], 'C': [1.0, 0.0], 'D': 0},
            'plant.A: shapes do not fit',
        ),
        (
            {'type': 'tf', 'num': [1.0], 'den': [1.0, float('nan')]},
            'plant.den: coefficients must be finite',
        ),
        ({'type': 'tf', 'num': [1.0], 'den': [1.0, -3.0]}, 'plant.den: unstable'),
        ({'type': 'arx', 'a': [1.0, -1.5], 'b': [0.1], 'fs': 1024}, 'plant.a: A(z^-1) has poles'),
        (
            {'type': 'arx', 'a': [2.0, 0.5], 'b': [0.1], 'fs': 1024},
            'plant.a: the first coefficient',
        ),
        ({'type': 'tf', 'num': [1.0, 0.0, 0.0], 'den': [1.0, 1.0]}, 'plant.num: improper'),
        ({'type': 'lti'}, "plant.type: unknown plant-file type 'lti' (choose from"),
        ({'type': 'zpk', 'poles': ['-1+2j'], 'gain': 1}, 'plant.poles: complex values'),
        ({'type': 'zpk', 'poles': [-100.0], 'gain': 'fast'}, 'plant.gain: expected a finite'),
        ({'type': 'zpk', 'poles': [-100.0], 'gain': float('nan')}, 'plant.gain: expected'),
        ({'type': 'zpk', 'poles': [-100.0], 'gain': 0.0}, 'plant.gain: expected a finite, non'),
    ],
)
def test_bad_plant_files_are_refused_naming_file_and_field(tmp_path, doc, field):
    path = write(tmp_path, doc)
    with pytest.raises(PlantError) as err:
        load_plant_file(path, rate_hz=RATE)
    assert str(path) in str(err.value)
    assert field in str(err.value)


def test_whole_step_delay_shifts_the_response(tmp_path):
    base = discretise(MODEL_1, rate_hz=RATE)
    delayed = load_plant_file(
        write(
            tmp_path,
            {'type': 'tf', 'num': list(MODEL_1.num), 'den': list(MODEL_1.den), 'delay_steps': 5},
        ),
        rate_hz=RATE,
    )
    u = np.random.default_rng(1).standard_normal(300) * 1e-3
    y0 = (
        ActuatorSimulator(sampling='end_of_hold', plant=base, specimen=Specimen())
        .run(u)
        .displacement
    )
    y5 = (
        ActuatorSimulator(sampling='end_of_hold', plant=delayed, specimen=Specimen())
        .run(u)
        .displacement
    )
    np.testing.assert_array_equal(y5[:5], 0.0)
    np.testing.assert_allclose(y5[5:], y0[:-5], atol=1e-15)


def test_fractional_delay_is_exact_under_zero_order_hold():
    tau = 2.5 / RATE
    plant = discretise(MODEL_1, rate_hz=RATE, delay_s=tau)
    assert plant.delay_steps == 2
    u = np.repeat(np.random.default_rng(2).standard_normal(30), 8) * 1e-3
    y = (
        ActuatorSimulator(sampling='end_of_hold', plant=plant, specimen=Specimen())
        .run(u)
        .displacement
    )
    fine = 20  # the delayed input switches on a grid of h/20
    t = np.arange((u.size + 1) * fine) / (RATE * fine)
    u_delayed = np.r_[np.zeros(round(2.5 * fine)), np.repeat(u, fine)][: t.size]
    _, y_c, _ = lsim((MODEL_1.num, MODEL_1.den), u_delayed, t, interp=False)
    np.testing.assert_allclose(y, y_c[fine::fine][: u.size], atol=1e-9 * np.max(np.abs(y_c)))


def test_first_order_plant_has_derivatives_by_differences():
    plant = discretise(ContinuousPlant(name='lag', num=(50.0,), den=(1.0, 50.0)), rate_hz=RATE)
    assert not plant.exact_derivatives
    sim = ActuatorSimulator(sampling='end_of_hold', plant=plant, specimen=Specimen())
    m = sim.run(np.full(3, 0.001))
    assert m.velocity[0] == pytest.approx(m.displacement[0] * RATE)


def test_sensor_noise_is_seeded_and_leaves_the_plant_alone():
    plant = discretise(MODEL_1, rate_hz=RATE)
    u = 0.005 * np.sin(2 * np.pi * 3 * np.arange(20000) / RATE)
    clean = ActuatorSimulator(sampling='end_of_hold', plant=plant, specimen=Specimen()).run(u)
    noise = SensorNoise(displacement_std_m=1e-5, force_std_n=20.0, seed=3)
    a = ActuatorSimulator(
        sampling='end_of_hold', plant=plant, specimen=Specimen(), noise=noise
    ).run(u)
    b = ActuatorSimulator(
        sampling='end_of_hold', plant=plant, specimen=Specimen(), noise=noise
    ).run(u)
    np.testing.assert_array_equal(a.displacement, b.displacement)
    assert np.std(a.displacement - clean.displacement) == pytest.approx(1e-5, rel=0.03)
    assert np.std(a.force - clean.force) == pytest.approx(20.0, rel=0.03)
    np.testing.assert_array_equal(a.velocity, clean.velocity)


def test_command_beyond_the_stroke_trips_and_holds():
    sim = ActuatorSimulator(
        sampling='end_of_hold', plant=discretise(MODEL_1, rate_hz=RATE), specimen=Specimen()
    )
    commands = np.r_[np.full(200, 0.01), 0.3, np.full(10, 0.0)]
    m = sim.run(commands)
    assert m.trip == Trip(step=200, reason='command 0.3 m beyond the stroke +-0.254 m')
    assert m.displacement.size == 200
    assert sim.step(0.0) == m.trip  # stays tripped
    assert isinstance(sim.step(float('nan')), Trip)


def test_force_capacity_and_non_finite_command_trip():
    sim = ActuatorSimulator(
        sampling='end_of_hold',
        plant=discretise(MODEL_1, rate_hz=RATE),
        specimen=Specimen(),
        limits=ActuatorLimits(force_n=10e3),
    )
    m = sim.run(np.linspace(0.0, 0.02, 2000))  # 0.02 m on 1403 kN/m is 28 kN
    assert m.trip is not None
    assert 'beyond the capacity 10000 N' in m.trip.reason
    assert abs(m.force[-1]) <= 10e3
    sim2 = ActuatorSimulator(
        sampling='end_of_hold', plant=discretise(MODEL_1, rate_hz=RATE), specimen=Specimen()
    )
    assert isinstance(sim2.step(float('inf')), Trip)


def test_simulator_parameters():
    sim = build_simulator(
        {'plant': 'model2', 'delay_s': 0.002, 'noise.seed': 4, 'limits.stroke_m': 0.1}
    )
    assert sim.plant.name == 'model2'
    assert sim.plant.delay_steps == 2
    assert sim.limits.stroke_m == 0.1
    with pytest.raises(ValueError, match='plant_file: required'):
        build_simulator({'plant': 'file'})


def test_a_sampled_plants_response_is_its_state_space_one_with_or_without_states():
    """``DiscretePlant.frequency_response``: ``C (zI - A)^-1 B + D`` times the delay, as the
    ARX form of the same plant gives it (to 1e-10); a static plant (no states: the perfect
    transfer system) is its gain, for an array of frequencies and for one."""
    from rths_msgs_py.models.plants import IDEAL, MODEL_2

    f = np.linspace(0.0, 500.0, 101)
    plant = discretise(MODEL_2, rate_hz=1024.0)
    arx = plant.as_arx()
    want = arx.frequency_response(f)
    np.testing.assert_allclose(plant.frequency_response(f), want, rtol=0, atol=1e-10)
    assert np.shape(plant.frequency_response(3.0)) == ()
    ideal = discretise(IDEAL, rate_hz=1024.0)
    assert ideal.order == 0
    np.testing.assert_array_equal(ideal.frequency_response(f), np.ones(f.size))
    assert ideal.frequency_response(3.0) == 1.0
