"""The sampling convention: when the measurement of step k is taken (tick or end of hold)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.signal import StateSpace, lsim, tf2ss

from rths_actuator_sim.parameters import build_simulator
from rths_actuator_sim.sensors import SensorNoise
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_compensator.metrics import mean_delay
from rths_msgs_py.models.plants import MODEL_1, MODEL_2, PlantError, discretise
from rths_msgs_py.models.specimen import Specimen
from rths_msgs_py.params import ParameterError
from rths_msgs_py.sampling import SamplingError, convert_measured, recorded_sampling
from rths_substructure.analysis.run import tracking_metrics
from rths_substructure.dynamics.signals import BandLimitedWhiteNoise

RATE = 1024.0
# Eq. 17 over 0-10, 0-20, 0-30 Hz of the exact ZOH plants (0.01 Hz grid), in ms: end of hold, and
# tick (one period more); the paper's measured Table 4 for Model #2 is 16.7 / 20.8 / 21.1.
EXACT_DELAYS_MS = {
    ('model1', 'end_of_hold'): (15.686, 19.045, 19.887),
    ('model1', 'tick'): (16.663, 20.021, 20.864),
    ('model2', 'end_of_hold'): (15.781, 19.203, 20.130),
    ('model2', 'tick'): (16.758, 20.180, 21.106),
}


@pytest.mark.parametrize('plant', [MODEL_1, MODEL_2])
@pytest.mark.parametrize('sampling', ['end_of_hold', 'tick'])
def test_exact_zoh_delays_in_both_conventions(plant, sampling):
    """The exact ZOH plant's delay per band; tick reads one period (0.977 ms) more."""
    f = np.arange(0.0, 30.0 + 1e-9, 0.01)
    response = discretise(plant, rate_hz=RATE).frequency_response(f)
    if sampling == 'tick':  # the measurement of step k responds to commands up to k - 1
        response = response * np.exp(-2j * np.pi * f / RATE)
    delays = [1e3 * mean_delay(f, response, band_hz=(0.0, bw)) for bw in (10.0, 20.0, 30.0)]
    np.testing.assert_allclose(delays, EXACT_DELAYS_MS[plant.name, sampling], atol=1e-3)


@pytest.mark.parametrize('plant', [MODEL_1, MODEL_2])
def test_simulated_delays_follow_the_convention(plant):
    """BLWN 0-20 Hz through the simulator: each convention's delay is its exact ZOH one."""
    desired = BandLimitedWhiteNoise(
        bandwidth_hz=20.0, peak_m=0.00508, duration_s=20.0, seed=1
    ).generate(RATE)
    for sampling in ('end_of_hold', 'tick'):
        sim = ActuatorSimulator(
            plant=discretise(plant, rate_hz=RATE), specimen=Specimen(), sampling=sampling
        )
        measured = sim.run(desired).displacement
        metrics = tracking_metrics(desired, measured, rate_hz=RATE, band_hz=(0.0, 20.0))
        assert metrics.delay_ms == pytest.approx(EXACT_DELAYS_MS[plant.name, sampling][1], abs=0.3)


@pytest.mark.parametrize('plant', [MODEL_1, MODEL_2])
def test_tick_samples_the_continuous_plant_when_the_command_is_sent(plant):
    """A held input: tick k is the continuous response at t_k, end of hold at t_k+1."""
    u = np.repeat(np.random.default_rng(3).standard_normal(40), 16) * 1e-3
    t = np.arange(u.size + 1) / RATE
    _, y, _ = lsim(StateSpace(*tf2ss(plant.num, plant.den)), np.r_[u, u[-1]], t, interp=False)
    tol = 1e-9 * np.max(np.abs(y))
    for sampling, expected in (('tick', y[:-1]), ('end_of_hold', y[1:])):
        sim = ActuatorSimulator(
            plant=discretise(plant, rate_hz=RATE), specimen=Specimen(), sampling=sampling
        )
        np.testing.assert_allclose(sim.run(u).displacement, expected, atol=tol)


def test_tick_is_end_of_hold_one_step_later_noise_and_force_included():
    """Every channel, noise included: tick step k is end-of-hold step k-1, step 0 at rest."""
    u = np.sin(np.arange(300) * 0.05) * 2e-3
    noise = SensorNoise(displacement_std_m=1e-6, force_std_n=10.0, seed=4)
    runs = {
        s: ActuatorSimulator(
            plant=discretise(MODEL_2, rate_hz=RATE), specimen=Specimen(), noise=noise, sampling=s
        ).run(u)
        for s in ('tick', 'end_of_hold')
    }
    for channel in ('displacement', 'velocity', 'force'):
        tick, eoh = getattr(runs['tick'], channel), getattr(runs['end_of_hold'], channel)
        assert tick[0] == 0.0
        np.testing.assert_array_equal(tick[1:], eoh[:-1])
        np.testing.assert_array_equal(
            convert_measured(eoh, recorded='end_of_hold', wanted='tick'), tick
        )
        back = convert_measured(tick, recorded='tick', wanted='end_of_hold')
        np.testing.assert_array_equal(back[:-1], eoh[:-1])
        assert np.isnan(back[-1])


def test_a_trip_is_reported_at_the_step_whose_hold_reaches_the_limit():
    """The interlock watches the plant's state in both conventions: the same trip step."""
    u = np.r_[np.zeros(10), np.full(200, 0.2)]
    trips = set()
    for sampling in ('tick', 'end_of_hold'):
        sim = ActuatorSimulator(
            plant=discretise(MODEL_1, rate_hz=RATE), specimen=Specimen(), sampling=sampling
        )
        series = sim.run(u)
        assert series.trip is not None
        trips.add((series.trip.step, series.displacement.size))
    assert len(trips) == 1


def test_the_convention_is_a_checked_parameter():
    assert build_simulator({}).sampling == 'tick'
    assert build_simulator({'sampling': 'end_of_hold'}).sampling == 'end_of_hold'
    with pytest.raises(ParameterError, match='^sampling: must be one of tick, end_of_hold'):
        build_simulator({'sampling': 'midpoint'})
    with pytest.raises(PlantError, match='^sampling: must be one of'):
        ActuatorSimulator(
            plant=discretise(MODEL_1, rate_hz=RATE),
            specimen=Specimen(),
            sampling='late',  # type: ignore[arg-type]
        )
    with pytest.raises(SamplingError, match='^wanted: must be one of'):
        convert_measured([1.0], recorded='tick', wanted='late')  # type: ignore[arg-type]
    assert recorded_sampling({}) == 'end_of_hold'  # a run recorded before the choice
    with pytest.raises(SamplingError, match='^run_info.sampling: must be one of'):
        recorded_sampling({'sampling': 3})


def test_a_feedback_compensator_is_refused_under_tick(tmp_path):
    """Under tick, command k would read the displacement of tick k - 1: refused, with the way."""
    from rths_compensator.design.compensator_design import CompensatorError
    from rths_compensator.parameters import design_from_parameters
    from rths_substructure.experiment.config import ExperimentError, load_experiment

    values = {'type': 'sample', 'loop_rate_hz': 4096.0}
    with pytest.raises(CompensatorError, match=r'^sample: a feedback compensator needs sampling'):
        design_from_parameters({**values, 'sampling': 'tick'})
    assert design_from_parameters({**values, 'sampling': 'end_of_hold'}).has_feedback
    assert not design_from_parameters({'type': 'model_ff', 'sampling': 'tick'}).has_feedback

    config = Path(__file__).parents[1] / 'config' / 'vrths' / 'tracking_vrths_sample.yaml'
    text = config.read_text().replace('sampling: end_of_hold', 'sampling: tick')
    edited = tmp_path / 'tick.yaml'
    edited.write_text(text)
    with pytest.raises(ExperimentError, match=r'compensator: sample: a feedback compensator'):
        _ = load_experiment(edited).compensator  # the design is made when first asked for
    assert load_experiment(config).compensator.has_feedback
