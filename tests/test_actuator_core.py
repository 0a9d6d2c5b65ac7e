"""The simulated actuator: Table 3 plants, exact ZOH discretisation, specimen force."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import StateSpace, lfilter, lsim

from rths_actuator_sim.parameters import build_simulator
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_msgs_py.models.plants import (
    MODEL_1,
    MODEL_2,
    ContinuousPlant,
    PlantError,
    discretise,
    table3_dc_gain,
)
from rths_msgs_py.models.specimen import Specimen
from rths_msgs_py.params import ParameterError

RATE = 1024.0


@pytest.mark.parametrize('plant', [MODEL_1, MODEL_2])
def test_unit_dc_gain_and_exact_discrete_poles(plant):
    assert abs(plant.frequency_response([0.0])[0] - 1.0) < 1e-12
    disc = discretise(plant, rate_hz=RATE)
    num, den = disc.transfer_function()
    assert abs(num.sum() / den.sum() - 1.0) < 1e-9
    expected = np.sort_complex(np.exp(np.asarray(plant.poles) / RATE))
    np.testing.assert_allclose(np.sort_complex(np.roots(den)), expected, rtol=1e-10)


def test_table3_gains_are_rounded_versions_of_unit_dc_gain():
    assert table3_dc_gain('model1') == pytest.approx(1.0418, abs=1e-3)
    assert table3_dc_gain('model2') == pytest.approx(1.0224, abs=1e-3)


@pytest.mark.parametrize('plant', [MODEL_1, MODEL_2])
def test_step_equals_continuous_response_under_zero_order_hold(plant):
    """Exact ZOH: for a piecewise-constant input, samples equal the continuous response."""
    rng = np.random.default_rng(3)
    u = np.repeat(rng.standard_normal(40), 16) * 1e-3  # held over 16 steps each
    sim = ActuatorSimulator(
        sampling='end_of_hold', plant=discretise(plant, rate_hz=RATE), specimen=Specimen()
    )
    measured = sim.run(u)
    cont = StateSpace(*_tf_to_ss(plant))
    t = np.arange(u.size + 1) / RATE
    # x_k is the state at the end of the interval holding u_k: continuous time (k + 1) dt.
    _, y, _ = lsim(cont, np.r_[u, u[-1]], t, interp=False)
    np.testing.assert_allclose(measured.displacement, y[1:], atol=1e-9 * np.max(np.abs(y)))


def _tf_to_ss(plant: ContinuousPlant):
    from scipy.signal import tf2ss

    return tf2ss(plant.num, plant.den)


def test_restoring_force_is_k_x_plus_c_v_plus_m_a():
    specimen = Specimen(mass_kg=580.0, stiffness_n_per_m=1.403e6, damping_n_s_per_m=2000.0)
    sim = ActuatorSimulator(
        sampling='end_of_hold', plant=discretise(MODEL_1, rate_hz=RATE), specimen=specimen
    )
    t = np.arange(4096) / RATE
    u = 0.005 * np.sin(2 * np.pi * 2.0 * t)
    m = sim.run(u)
    dt = 1 / RATE
    # velocity and acceleration agree with finite differences of the displacement
    v_fd = np.gradient(m.displacement, dt)
    a_fd = np.gradient(m.velocity, dt)
    assert np.max(np.abs(v_fd[5:-5] - m.velocity[5:-5])) < 1e-3 * np.max(np.abs(m.velocity))
    acc = (m.force - 1.403e6 * m.displacement - 2000.0 * m.velocity) / 580.0
    assert np.max(np.abs(a_fd[5:-5] - acc[5:-5])) < 5e-3 * np.max(np.abs(acc))
    # in steady state at 2 Hz: |f| = |k - m w^2 + j c w| |T(j w)| |u|
    w = 2 * np.pi * 2.0
    expected = (
        abs(1.403e6 - 580.0 * w**2 + 1j * 2000.0 * w)
        * abs(MODEL_1.frequency_response([2.0])[0])
        * 0.005
    )
    assert np.max(np.abs(m.force[2048:])) == pytest.approx(expected, rel=2e-3)


def test_step_by_step_equals_lfilter_of_its_transfer_function():
    disc = discretise(MODEL_2, rate_hz=RATE)
    u = np.random.default_rng(0).standard_normal(3000) * 1e-3
    m = ActuatorSimulator(sampling='end_of_hold', plant=disc, specimen=Specimen()).run(u)
    num, den = disc.transfer_function()
    np.testing.assert_allclose(m.displacement, lfilter(num, den, u), atol=1e-15)


def test_direct_term_b1_is_nonzero_like_the_papers_arx_model():
    num, _ = discretise(MODEL_1, rate_hz=RATE).transfer_function()
    assert num[0] > 0  # measured x_k responds to u_k within the step


def test_bad_plants_and_parameters_are_refused():
    with pytest.raises(PlantError, match='unstable'):
        ContinuousPlant.all_pole('x', (1.0, -2.0))
    with pytest.raises(PlantError, match='conjugate'):
        ContinuousPlant.all_pole('x', (-1.0 + 2j, -3.0))
    with pytest.raises(PlantError, match='specimen.mass_kg'):
        Specimen(mass_kg=-1.0)
    with pytest.raises(ParameterError, match='plant: must be one of'):
        build_simulator({'plant': 'model9'})
    with pytest.raises(ParameterError, match='specimen.stiffness_n_per_m'):
        build_simulator({'specimen.stiffness_n_per_m': -5.0})


def test_specimen_natural_frequency_of_the_test_bed():
    assert Specimen().natural_frequency_hz == pytest.approx(7.83, abs=0.01)


def test_the_velocity_interlock_trips_and_holds_the_last_safe_position():
    from rths_actuator_sim.limits import ActuatorLimits, Trip
    from rths_actuator_sim.simulator import ActuatorSimulator
    from rths_msgs_py.models.plants import MODEL_1, discretise
    from rths_msgs_py.models.specimen import Specimen

    sim = ActuatorSimulator(
        sampling='end_of_hold',
        plant=discretise(MODEL_1, rate_hz=1024.0),
        specimen=Specimen(),
        limits=ActuatorLimits(velocity_m_s=0.05),
    )
    t = np.arange(2048) / 1024.0
    command = 0.004 * np.sin(2 * np.pi * 5.0 * t)  # peak velocity 0.126 m/s
    series = sim.run(command)
    assert series.trip is not None
    assert 'velocity' in series.trip.reason
    assert 'beyond the limit +-0.05 m/s' in series.trip.reason
    assert np.all(np.abs(series.velocity) <= 0.05)  # every step kept was within the limit
    held = sim.step(0.0)
    assert isinstance(held, Trip)
    assert sim.last.displacement == pytest.approx(series.displacement[-1])
    assert sim.hold('watchdog') is held  # the first trip stands


def test_a_watchdog_hold_stops_the_actuator():
    from rths_actuator_sim.limits import Trip
    from rths_actuator_sim.simulator import ActuatorSimulator
    from rths_msgs_py.models.plants import MODEL_1, discretise
    from rths_msgs_py.models.specimen import Specimen

    sim = ActuatorSimulator(
        sampling='end_of_hold', plant=discretise(MODEL_1, rate_hz=1024.0), specimen=Specimen()
    )
    for k in range(100):
        sim.step(0.001 * k / 100)
    trip = sim.hold('no command for 1.2 s')
    assert trip.step == 100
    assert isinstance(sim.step(0.002), Trip)
    assert sim.last.velocity == 0.0
