"""A whole record simulated at once gives the stepped simulation's numbers (issue 30).

Every plant kind the simulator runs (the named Table 3 plants, a fractional delay, the static
``ideal``, the plant-file kinds tf, zpk, ss and arx, the physical transfer system, a drawn trial
of it), both sampling conventions, with and without sensor noise and converters: the whole-record
path and :meth:`ActuatorSimulator.step` agree to 1e-12 of each signal's peak, leave the same
state behind, and trip at the same step for the same reason. Both are also held to the exact
record (the plant's recursion in extended precision): where the stepped run's own round-off is
above 1e-12 (the differenced velocity and force of an ARX plant), the whole record is the one
within 1e-12 of it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml
from scipy.signal import tf2ss

from rths_actuator_sim.limits import ActuatorLimits, Trip
from rths_actuator_sim.parameters import build_simulator
from rths_actuator_sim.plant_response import PlantResponse
from rths_actuator_sim.sensors import Converters, MeasurementSeries
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.parameters import running_compensator
from rths_compensator.registry import CompensatorSpec, build_design
from rths_compensator.runtime.compensator import Compensator
from rths_msgs_py.models.plants import MODEL_1, DiscretePlant
from rths_msgs_py.models.specimen import Specimen
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise
from rths_substructure.experiment.in_process import WHOLE_RECORD, run_tracking, why_stepped

from helpers import CONFIG

TOL = 1e-12
"""Whole record against stepped: the largest difference over the signal's peak."""

STEPS = 3000
FIRST = 100  # steps run one by one before the whole record: it starts from a moving state
SPLIT = 2500  # the whole record ends here; the rest is stepped from the state it left

POLES_1 = [[-128.06, 0.0], [-32.08, 87.34], [-32.08, -87.34]]
SS_1 = [m.tolist() for m in tf2ss(MODEL_1.num, MODEL_1.den)]


def plant_file(doc: dict) -> dict:
    """A plant-file kind: its ``plant:`` mapping (written to a file by the fixture)."""
    return {'plant': 'file', 'plant_file': doc}


PLANTS: dict[str, dict] = {
    'model1': {'plant': 'model1'},
    'model2': {'plant': 'model2'},
    'model1_fractional_delay': {'plant': 'model1', 'delay_s': 3.4 / 1024.0},
    'ideal_delayed': {'plant': 'ideal', 'delay_s': 2 / 1024.0},
    'tf_relative_degree_1': plant_file(
        {'type': 'tf', 'num': [30.0, 3.0e3, 3.0e5], 'den': [1.0, 300.0, 4.0e4, 3.0e5]}
    ),
    'tf_biproper': plant_file({'type': 'tf', 'num': [0.5, 60.0], 'den': [1.0, 60.0]}),
    'zpk': plant_file({'type': 'zpk', 'zeros': [-300.0], 'poles': POLES_1, 'gain': 3.4e3}),
    'ss_delayed': plant_file(
        {'type': 'ss', 'A': SS_1[0], 'B': SS_1[1], 'C': SS_1[2], 'D': SS_1[3], 'delay_steps': 2}
    ),
    'arx_identified': {
        'plant': 'file',
        'plant_file': str(CONFIG / 'models/model2_identified.yaml'),
    },
    'arx_delayed': {
        'plant': 'file',
        'plant_file': str(CONFIG / 'vrths/transfer_system_1024_tick.yaml'),
    },
    'vrths': {
        'plant': 'vrths',
        'loop_rate_hz': 4096.0,
        'specimen.mass_kg': 29.13,
        'specimen.stiffness_n_per_m': 1190e3,
    },
    'vrths_trial_3': {
        'plant': 'vrths',
        'specimen.mass_kg': 29.13,
        'specimen.stiffness_n_per_m': 1190e3,
        'specimen.damping_n_s_per_m': 114.0,
        'transfer_system.trial': 3,
    },
}

SENSORS: dict[str, dict] = {
    'ideal_sensors': {},
    'noise_and_converters': {
        'noise.displacement_std_m': 1e-6,
        'noise.force_std_n': 10.0,
        'noise.seed': 17,
        'converters.enabled': True,
    },
    'displacement_noise': {'noise.displacement_std_m': 2e-6, 'noise.seed': 3},
}


def parameters(tmp_path, plant: str, **more) -> dict:
    given = {'loop_rate_hz': 1024.0, **PLANTS[plant], **more}
    if isinstance(given.get('plant_file'), dict):
        path = tmp_path / f'{plant}.yaml'
        path.write_text(yaml.safe_dump({'plant': given['plant_file']}))
        given['plant_file'] = str(path)
    return given


def blwn(rate_hz: float, *, steps: int = STEPS, peak_m: float = 0.002, seed: int = 7) -> np.ndarray:
    duration = steps / rate_hz
    signal = BandLimitedWhiteNoise(
        bandwidth_hz=32.0, peak_m=peak_m, duration_s=duration, seed=seed, taper_s=duration / 4
    )
    return signal.generate(rate_hz)[:steps]


SIGNALS = ('displacement', 'velocity', 'force')
EXTENDED = np.finfo(np.longdouble).eps < np.finfo(float).eps
"""Whether this platform's long double is wider than a double (x86-64: 64-bit mantissa)."""


def relative(got: np.ndarray, expected: np.ndarray) -> float:
    """The largest difference over ``expected``'s peak."""
    assert got.shape == expected.shape
    scale = float(np.max(np.abs(expected), initial=0.0))
    return float(np.max(np.abs(got - expected), initial=0.0)) / (scale or 1.0)


def assert_close(got: np.ndarray, expected: np.ndarray, what: str) -> None:
    error = relative(got, expected)
    assert error <= TOL, f'{what}: {error:.3g} of the peak'


def assert_same_series(got: MeasurementSeries, expected: MeasurementSeries) -> None:
    for name in SIGNALS:
        assert_close(getattr(got, name), getattr(expected, name), name)
    assert got.trip == expected.trip


def assert_same_state(
    got: ActuatorSimulator, expected: ActuatorSimulator, series: MeasurementSeries
) -> None:
    """The same plant state, last measurement (to the series' peak) and trip."""
    assert_close(got.state, expected.state, 'state')
    for name in SIGNALS:
        a, b = getattr(got.last, name), getattr(expected.last, name)
        scale = max(float(np.max(np.abs(getattr(series, name)), initial=0.0)), abs(b))
        assert abs(a - b) <= TOL * scale, name
    assert got.trip == expected.trip


def exact(given: dict) -> ActuatorSimulator:
    """The simulator ``given`` describes, its plant's arithmetic in extended precision.

    Each step's outputs are rounded once to double precision, so its record is the stepped
    simulation without the round-off of the plant's recursion: the reference both are held to.
    """
    sim = build_simulator(given)
    p = sim.plant
    plant = replace(p, **{m: getattr(p, m).astype(np.longdouble) for m in ('a', 'b', 'c', 'd')})
    return ActuatorSimulator(
        plant=plant,
        specimen=sim.specimen,
        limits=sim.limits,
        noise=sim.noise,
        converters=sim.converters,
        sampling=sim.sampling,
    )


def assert_whole_is_stepped(
    runs: dict[str, MeasurementSeries], plant: str, *, whole: bool = True
) -> None:
    """The whole record against the stepped one, and both against the exact one.

    The whole record (``whole``; else a stepped run from the state the whole record left) is as
    exact as the stepped run, to 1e-12 of each signal's peak, and equals it to 1e-12. Where the
    stepped simulation's own round-off is larger than that, the two can differ by it: only for
    the backward differences (velocity, force) of an ARX plant, whose companion form magnifies
    the recursion's round-off, which differencing its displacement magnifies again.
    """
    for name in SIGNALS:
        got, stepped, reference = (getattr(runs[k], name) for k in ('whole', 'stepped', 'exact'))
        own = relative(stepped, reference)  # the stepped simulation's round-off
        bound = TOL if whole else max(TOL, 2 * own)
        assert relative(got, reference) <= bound, f'{name}: against the exact record'
        error = relative(got, stepped)
        if error > TOL:
            assert plant.startswith('arx'), f'{name}: {error:.3g} against the stepped run'
            assert name != 'displacement'
            assert own > TOL / 4, f'{name}: {error:.3g}, the stepped run being off by {own:.3g}'
    assert runs['whole'].trip == runs['stepped'].trip == runs['exact'].trip


@pytest.mark.parametrize('sensors', list(SENSORS))
@pytest.mark.parametrize('sampling', ['tick', 'end_of_hold'])
@pytest.mark.parametrize('plant', list(PLANTS))
def test_the_whole_record_is_the_stepped_simulation(tmp_path, plant, sampling, sensors):
    if plant.startswith('arx') and not EXTENDED:
        pytest.skip('the exact reference of an ARX plant needs a long double wider than a double')
    given = parameters(tmp_path, plant, sampling=sampling, **SENSORS[sensors])
    sims = {'stepped': build_simulator(given), 'whole': build_simulator(given)}
    sims['exact'] = exact(given)
    assert sims['whole'].why_stepped(STEPS) == ''
    u = blwn(sims['whole'].plant.rate_hz)
    head = {k: sim.run(u[:FIRST]) for k, sim in sims.items()}  # all stepped: a moving start
    middle = {k: sim.run(u[FIRST:SPLIT], whole_record=k == 'whole') for k, sim in sims.items()}
    assert_whole_is_stepped(middle, plant)
    if not plant.startswith('arx'):  # a companion form's states: see assert_whole_is_stepped
        assert_same_state(sims['whole'], sims['stepped'], middle['stepped'])
    assert_same_state(sims['whole'], sims['exact'], middle['exact'])
    # the state left behind (plant, delay line, held measurement, noise generator, last
    # displacement and velocity) carries on as the stepped one does
    tail = {k: sim.run(u[SPLIT:]) for k, sim in sims.items()}
    assert_whole_is_stepped(tail, plant, whole=False)
    np.testing.assert_array_equal(head['whole'].displacement, head['stepped'].displacement)
    series = middle['stepped']
    assert np.max(np.abs(series.displacement)) > 2e-4  # a real motion, not a zero test
    assert np.max(np.abs(series.force)) > 10.0
    if sensors == 'noise_and_converters':  # the A/D's steps: the sensors are in the numbers
        assert np.all(np.abs(series.displacement / 2.0**-18 % 1.0) < 1e-6)


def test_a_plant_of_each_structure_is_covered(tmp_path):
    plants = {name: build_simulator(parameters(tmp_path, name)).plant for name in PLANTS}
    assert plants['model1'].exact_derivatives
    assert not plants['model1'].measures_force
    assert not plants['tf_relative_degree_1'].exact_derivatives
    assert plants['tf_biproper'].d[0] != 0.0
    assert plants['ideal_delayed'].order == 0
    assert plants['ideal_delayed'].delay_steps == 2
    assert plants['model1_fractional_delay'].order == 4  # a state for the fractional part
    assert plants['arx_delayed'].delay_steps == 1
    assert plants['ss_delayed'].delay_steps == 2
    assert not plants['arx_identified'].exact_derivatives
    assert plants['vrths'].measures_force
    assert plants['vrths_trial_3'].measures_force


def run_both(given: dict, u: np.ndarray) -> MeasurementSeries:
    """The stepped run, checked against the whole record's: the same trip and state."""
    stepped, whole = build_simulator(given), build_simulator(given)
    a, b = stepped.run(u), whole.run(u, whole_record=True)
    assert_same_series(b, a)
    assert_same_state(whole, stepped, a)
    after = [stepped.step(0.0), whole.step(0.0)]
    assert isinstance(after[0], Trip)
    assert after[1] == after[0]  # the trip holds
    return a


def step_to(level: float, rate_hz: float = 1024.0, steps: int = 2048) -> np.ndarray:
    t = np.arange(steps) / rate_hz
    return level * np.minimum(t / 0.05, 1.0)  # a ramp to ``level`` in 50 ms, then held


@pytest.mark.parametrize('sampling', ['tick', 'end_of_hold'])
@pytest.mark.parametrize(
    ('limits', 'command', 'reason'),
    [
        ({'limits.stroke_m': 0.01}, 0.011, 'command'),  # the command is refused
        ({'limits.stroke_m': 0.01}, 0.0095, 'displacement'),  # Model 1 overshoots 0.0095 m
        ({'limits.velocity_m_s': 0.05}, 0.004, 'velocity'),
        ({'limits.force_n': 5e3}, 0.004, 'force'),  # 1403 kN/m times 4 mm
    ],
)
def test_a_trip_is_the_stepped_runs_trip(sampling, limits, command, reason):
    given = {
        'plant': 'model1',
        'sampling': sampling,
        'noise.displacement_std_m': 1e-6,
        'converters.enabled': True,
        **limits,
    }
    a = run_both(given, step_to(command))
    assert a.trip is not None
    assert reason in a.trip.reason
    assert 10 < a.trip.step < 2000  # part of the record ran before it


def test_a_command_that_is_not_finite_trips_at_its_step():
    u = blwn(1024.0)
    u[1234] = np.nan
    a = run_both({'plant': 'model2', 'delay_s': 0.01}, u)
    assert a.trip is not None
    assert a.trip.step == 1234
    assert 'nan' in a.trip.reason


def test_a_trip_on_a_physical_plant_with_noise():
    given = {**PLANTS['vrths'], 'limits.force_n': 2e3, 'noise.force_std_n': 50.0}
    a = run_both(given, step_to(0.003, 4096.0, 4096))
    assert a.trip is not None
    assert 'force' in a.trip.reason


def test_a_tripped_simulator_steps_and_reports_its_trip():
    sim = build_simulator({'plant': 'model1', 'limits.stroke_m': 0.01})
    first = sim.run(step_to(0.011), whole_record=True)
    assert first.trip is not None
    assert sim.why_stepped(10) == 'the interlock has tripped'
    again = sim.run(np.zeros(10), whole_record=True)
    assert again.trip == first.trip
    assert again.displacement.size == 0


def test_a_changing_or_hysteretic_specimen_is_stepped():
    rate = 1024.0
    late = {'specimen.schedule.times_s': [10.0], 'specimen.schedule.factors': [0.6]}
    scheduled = build_simulator({'plant': 'model1', **late})
    assert scheduled.why_stepped(round(5.0 * rate)) == ''  # the change comes after the record
    assert 'stiffness changes' in scheduled.why_stepped(round(12.0 * rate))
    bouc_wen = build_simulator({'plant': 'model2', 'specimen.model': 'bouc_wen'})
    assert bouc_wen.why_stepped(10) == 'a hysteretic (Bouc-Wen) specimen'
    u = blwn(rate, peak_m=0.01)
    stepped = build_simulator({'plant': 'model2', 'specimen.model': 'bouc_wen'}).run(u)
    np.testing.assert_array_equal(bouc_wen.run(u, whole_record=True).force, stepped.force)
    # across a change a record is stepped: the same arithmetic, bit for bit
    given = {'plant': 'model1', 'specimen.schedule.times_s': [1.0]}
    given['specimen.schedule.factors'] = [0.6]
    a, b = build_simulator(given).run(u), build_simulator(given).run(u, whole_record=True)
    np.testing.assert_array_equal(b.force, a.force)


def test_the_plant_response_is_the_recursion():
    rng = np.random.default_rng(4)
    q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    a = q @ np.diag([0.99, 0.9, -0.5]) @ q.T
    b, c, d = rng.standard_normal(3), rng.standard_normal((2, 3)), rng.standard_normal(2)
    plant = DiscretePlant(name='x', rate_hz=1.0, a=a, b=b, c=c, d=d)
    for steps in (0, 1, 63, 64, 65, 1000):
        v = rng.standard_normal(steps)
        x = [rng.standard_normal(3)]
        y = []
        for vk in v:
            y.append(c @ x[-1] + d * vk)
            x.append(a @ x[-1] + b * vk)
        response = PlantResponse(plant, x[0], v)
        assert_close(response.outputs, np.array(y).reshape(steps, 2), f'{steps} steps')
        for k in {0, steps // 3, steps // 2, steps}:
            assert_close(response.state(k), x[k], f'state {k} of {steps}')
        assert response.safe_steps == steps
    static = DiscretePlant(
        name='g', rate_hz=1.0, a=np.zeros((0, 0)), b=np.zeros(0), c=np.zeros((1, 0)), d=np.ones(1)
    )
    response = PlantResponse(static, np.zeros(0), np.arange(5.0))
    np.testing.assert_array_equal(response.outputs[:, 0], np.arange(5.0))
    assert response.state(5).shape == (0,)


@pytest.mark.filterwarnings('ignore:overflow encountered:RuntimeWarning')  # the stepped run's
def test_a_state_that_overflows_trips_as_the_stepped_run_trips():
    plant = DiscretePlant(
        name='x', rate_hz=1.0, a=np.array([[0.5]]), b=np.ones(1), c=np.zeros((1, 1)), d=np.zeros(1)
    )  # a state the output does not see
    huge = ActuatorLimits(stroke_m=1.5e308, velocity_m_s=1.5e308, force_n=1.5e308)
    v = np.zeros(1000)
    v[300:302] = 1.2e308  # x_302 = 0.5 x_301 + 1.2e308 overflows
    response = PlantResponse(plant, np.zeros(1), v)
    assert response.safe_steps == 4 * 64  # from its block on, the stepped loop decides
    runs = [
        ActuatorSimulator(plant=plant, specimen=Specimen(), limits=huge).run(v, whole_record=w)
        for w in (False, True)
    ]
    assert runs[0].trip == Trip(step=301, reason='the plant state is not finite')
    assert runs[1].trip == runs[0].trip
    np.testing.assert_array_equal(runs[1].displacement, runs[0].displacement)


def test_the_converters_round_arrays_as_one_value_half_to_even():
    conv = Converters()
    step = 2.0**-18
    values = np.r_[np.random.default_rng(2).uniform(-4.0, 4.0, 500), [2.5, -2.5, 3.5, 0.5]]
    values[-4:] *= step  # exact halves: to the even step, as Python's round
    by_value = [round(min(max(v, -3.8), 3.8) / step) * step for v in values]
    np.testing.assert_array_equal(conv.convert(values), by_value)
    assert [conv.convert(float(v)) for v in values] == by_value
    np.testing.assert_array_equal(conv.convert(values[-4:]) / step, [2.0, -2.0, 4.0, 0.0])


# the loop: which tests run whole, and the same records either way


def open_loop_designs() -> dict[str, object]:
    rate = 1024.0
    model = str(CONFIG / 'models' / 'model2_identified.yaml')
    return {
        'none': build_design(CompensatorSpec.of('none'), rate_hz=rate),
        'model_ff': build_design(
            CompensatorSpec.of('model_ff', alpha=5.0, plant_model='model2'), rate_hz=rate
        ),
        'fir': build_design(
            CompensatorSpec.of('fir', model_file=model, n_taps=50, fc_hz=32.0), rate_hz=rate
        ),
    }


def stepped_and_whole(d, design, given):
    """The tracking test of ``d`` on a fresh actuator of ``given``, stepped and whole-record."""
    return [
        run_tracking(
            d,
            compensator=Compensator(design),
            actuator=build_simulator(given),
            rate_hz=1024.0,
            whole_record=whole,
        )
        for whole in (False, True)
    ]


@pytest.mark.parametrize('kind', ['none', 'model_ff', 'fir'])
def test_a_fixed_compensator_runs_the_test_whole_with_the_stepped_numbers(kind):
    design = open_loop_designs()[kind]
    given = {'plant': 'model2', 'noise.displacement_std_m': 1e-6, 'converters.enabled': True}
    d = blwn(1024.0)
    records = stepped_and_whole(d, design, given)
    assert records[0].simulation == 'stepped (asked to step)'
    assert records[1].simulation == WHOLE_RECORD
    for name in ('desired', 'command', 'displacement', 'velocity', 'force'):
        assert_close(getattr(records[1], name), getattr(records[0], name), name)
    assert records[1].trip is None
    assert records[1].steps == d.size


def test_a_trip_in_a_whole_test_keeps_the_steps_before_it():
    design = open_loop_designs()['model_ff']
    given = {'plant': 'model1', 'limits.velocity_m_s': 0.05}
    d = 0.004 * np.sin(2 * np.pi * 5.0 * np.arange(2048) / 1024.0)
    records = stepped_and_whole(d, design, given)
    assert records[0].trip is not None
    assert records[1].trip == records[0].trip
    assert records[1].steps == records[0].steps == records[0].trip.step
    for name in ('desired', 'command', 'displacement', 'velocity', 'force'):
        assert_close(getattr(records[1], name), getattr(records[0], name), name)


def test_a_compensator_that_uses_the_measurement_is_stepped():
    sim = build_simulator(PLANTS['vrths'])
    feedback = Compensator(build_design(CompensatorSpec.of('sample'), rate_hz=4096.0))
    assert 'sample compensator that uses the measurement' in why_stepped(feedback, sim, 10)
    running = running_compensator({}, open_loop_designs()['fir'])
    assert why_stepped(running, sim, 10) == ''  # a fixed filter while nothing can switch it
    whole = run_tracking(blwn(4096.0), compensator=running, actuator=sim, rate_hz=4096.0)
    assert whole.simulation == WHOLE_RECORD
    sim.reset()
    running = running_compensator({}, open_loop_designs()['fir'])
    stepped = run_tracking(
        blwn(4096.0), compensator=running, actuator=sim, rate_hz=4096.0, whole_record=False
    )
    assert_close(whole.command, stepped.command, 'command')
    assert_close(whole.displacement, stepped.displacement, 'displacement')
    assert why_stepped(running, sim, 10) == (
        'a running compensator that has stepped, has a switch pending or retunes'
    )
    record = run_tracking(blwn(4096.0), compensator=feedback, actuator=sim, rate_hz=4096.0)
    assert record.simulation.startswith('stepped (a sample compensator')


# the characterisation: the campaign's tests, and the line the log states


def experiment_file(tmp_path, **actuator) -> object:
    from rths_substructure.experiment.config import load_experiment

    doc = {
        '/**': {'ros__parameters': {'loop_rate_hz': 1024.0}},
        'actuator_sim': {
            'ros__parameters': {
                'plant': 'model2',
                'noise': {'displacement_std_m': 1.0e-6, 'force_std_n': 10.0, 'seed': 500},
                **actuator,
            }
        },
        'compensator': {'ros__parameters': {'type': 'none'}},
        'rths': {
            'ros__parameters': {
                'identification': {
                    'bandwidths_hz': [64.0],
                    'peaks_m': [0.00254, 0.0127],
                    'duration_s': 2.0,
                    'validation_sets': 2,
                    'max_na': 3,
                    'max_nb': 3,
                }
            }
        },
    }
    path = tmp_path / 'identify.yaml'
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return load_experiment(path)


def test_the_characterisation_runs_its_tests_whole_and_says_so(tmp_path):
    from rths_substructure.studies.characterisation import campaign_of, run_in_process

    experiment = experiment_file(tmp_path)
    campaign = campaign_of(experiment)
    whole = run_in_process(experiment, campaign)
    stepped = run_in_process(experiment, campaign, whole_record=False)
    assert whole.simulation == f'4 tests {WHOLE_RECORD}'
    assert stepped.simulation == '4 tests stepped (asked to step)'
    for a, b in zip(
        whole.estimation + whole.validation, stepped.estimation + stepped.validation, strict=True
    ):
        assert a.label == b.label
        np.testing.assert_array_equal(a.u, b.u)
        assert_close(a.y, b.y, a.label)


def test_a_hysteretic_specimens_characterisation_is_stepped_and_says_why(tmp_path):
    from rths_substructure.studies.characterisation import campaign_of, run_in_process

    experiment = experiment_file(tmp_path, specimen={'model': 'bouc_wen'})
    data = run_in_process(experiment, campaign_of(experiment))
    assert data.simulation == '4 tests stepped (a hysteretic (Bouc-Wen) specimen)'


def test_rths_identify_states_how_the_tests_were_simulated(tmp_path, monkeypatch):
    from rths_substructure.studies import identification

    gathered = []
    monkeypatch.setattr(
        identification, 'characterise', lambda data, campaign, **_: gathered.append(data) or data
    )
    monkeypatch.setattr(identification, 'report_identification', lambda *_, **__: ['report'])
    experiment = experiment_file(tmp_path)
    lines = identification.identify_campaign(experiment.path, tmp_path / 'model.yaml')
    assert lines[:2] == [f'4 tests {WHOLE_RECORD}', 'report']
    assert gathered[0].simulation == lines[0]


def test_the_report_libraries_load_before_the_refinements_are_waited_for(tmp_path, monkeypatch):
    """``rths identify`` imports the figures' library while the refinements run, not after."""
    from rths_compensator.identification.arx_fit import Identification
    from rths_substructure.studies import identification

    order = []
    wait = Identification.result
    monkeypatch.setattr(Identification, 'result', lambda self: order.append('wait') or wait(self))
    load = identification.load_report_libraries
    monkeypatch.setattr(
        identification, 'load_report_libraries', lambda: order.append('load') or load()
    )
    experiment = experiment_file(tmp_path)
    identification.identify_campaign(experiment.path, tmp_path / 'model.yaml')
    assert order == ['load', 'wait']
    assert (tmp_path / 'model_report' / 'frequency_response.png').is_file()
