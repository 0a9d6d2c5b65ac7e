"""Specimens that change during a test: a stiffness schedule and the Bouc-Wen hysteresis.

Every expected value is computed by hand here: the force ``k x`` of the Table 3 plants, the
transfer system propagated with its own ZOH matrices at the new stiffness, its DC gain and its
discrete frequency response (Eq. 22 sampled by scipy), and the Bouc-Wen branches in closed form.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy import signal

from rths_actuator_sim.limits import Trip
from rths_actuator_sim.models.transfer_system import TransferSystem
from rths_actuator_sim.parameters import build_simulator
from rths_actuator_sim.simulator import ActuatorSimulator
from rths_msgs_py.errors import RthsError
from rths_msgs_py.models.specimen import BoucWen, Specimen, StiffnessSchedule, factor_changes
from rths_msgs_py.params import ParameterError

ME, KE, CE = 29.13, 1190e3, 114.2
"""The vRTHS specimen (ce given, so it is the same whatever ke)."""


def vrths(**extra: Any) -> dict[str, Any]:
    """Parameters of the transfer system with its specimen at 4096 Hz."""
    return {
        'plant': 'vrths',
        'loop_rate_hz': 4096.0,
        'specimen.mass_kg': ME,
        'specimen.stiffness_n_per_m': KE,
        'specimen.damping_n_s_per_m': CE,
        'limits.force_n': 8900.0,
        **extra,
    }


def run(sim: ActuatorSimulator, commands: np.ndarray) -> np.ndarray:
    """Rows displacement, velocity, force."""
    r = sim.run(commands)
    assert r.trip is None
    return np.vstack([r.displacement, r.velocity, r.force])


def propagate(plant: Any, x0: np.ndarray, commands: np.ndarray) -> np.ndarray:
    """By hand: ``y = C x + D u``, ``x+ = A x + B u``; rows displacement, velocity, force."""
    x = x0.copy()
    out = np.empty((3, commands.size))
    for k, u in enumerate(commands):
        y = plant.c @ x + plant.d * u
        out[:, k] = y[[0, 1, 3]]
        x = plant.a @ x + plant.b * u
    return out


def sine(rate: float, seconds: float, f_hz: float, amp: float) -> np.ndarray:
    t = np.arange(round(seconds * rate)) / rate
    return amp * np.sin(2 * np.pi * f_hz * t)


# (a) the Table 3 plant: only the force changes


@pytest.mark.parametrize('sampling', ['tick', 'end_of_hold'])
def test_a_table3_stiffness_step_changes_only_the_force_to_the_new_k_x(sampling):
    rate, k = 1024.0, 1.403e6
    base = {'plant': 'model1', 'loop_rate_hz': rate, 'sampling': sampling}
    nominal = build_simulator(base)
    changed = build_simulator(
        {**base, 'specimen.schedule.times_s': [0.5], 'specimen.schedule.factors': [0.6]}
    )
    u = sine(rate, 1.0, 3.0, 0.01)
    a, b = run(nominal, u), run(changed, u)
    np.testing.assert_array_equal(b[0], a[0])  # the displacement is unchanged, bit for bit
    np.testing.assert_array_equal(b[1], a[1])
    first = 512 + (1 if sampling == 'tick' else 0)  # the measurement at the end of step 512
    np.testing.assert_array_equal(b[2, :first], a[2, :first])
    x = a[0, first:]
    # force = k x + m a before, 0.6 k x + m a after: the difference is exactly -0.4 k x
    np.testing.assert_allclose(
        b[2, first:], a[2, first:] - k * x + 0.6 * k * x, rtol=1e-12, atol=1e-9
    )
    assert np.max(np.abs(x)) > 5e-3  # a real displacement, not a zero test


# (b) the physical plant: the dynamics change with the specimen


def test_after_a_step_the_transfer_system_is_the_new_plant_from_the_same_state():
    rate, change = 4096.0, 1024
    sim = build_simulator(
        vrths(
            sampling='end_of_hold',
            **{'specimen.schedule.times_s': [0.25], 'specimen.schedule.factors': [0.6]},
        )
    )
    fresh = build_simulator(
        vrths(sampling='end_of_hold', **{'specimen.stiffness_n_per_m': 0.6 * KE})
    )
    nominal = build_simulator(vrths(sampling='end_of_hold'))
    u = sine(rate, 0.75, 7.0, 0.002)
    before = run(sim, u[:change])
    np.testing.assert_array_equal(before, run(nominal, u[:change]))
    state = sim.state
    after = run(sim, u[change:])
    assert sim.stiffness_factor == 0.6
    # the hand propagation with the fresh plant's matrices from the same state
    expected = propagate(fresh.plant, state, u[change:])
    scale = np.max(np.abs(expected), axis=1, keepdims=True)
    assert np.max(np.abs(after - expected) / scale) < 1e-12
    # and by the matrices of Eq. 22's physical model at 0.6 ke, discretised here
    own = TransferSystem(me=ME, ke=0.6 * KE, ce=CE).discretise(rate_hz=rate)
    assert np.max(np.abs(propagate(own, state, u[change:]) - expected) / scale) < 1e-12
    # the old plant would not have given this
    assert np.max(np.abs(propagate(nominal.plant, state, u[change:]) - expected) / scale) > 1e-2


def test_the_dc_response_after_the_change_is_the_new_plants_dc_gain():
    rate = 4096.0
    sim = build_simulator(
        vrths(**{'specimen.schedule.times_s': [2.5], 'specimen.schedule.factors': [0.6]})
    )
    r = run(sim, np.full(round(5.0 * rate), 1e-3))
    ts = TransferSystem()
    # Eq. 22 at s = 0: gain a1b0 / (ke a3 b2 + a1b0)
    dc_nominal = ts.gain * ts.a1b0 / (KE * ts.a3 * ts.b2 + ts.a1b0)
    dc_new = ts.gain * ts.a1b0 / (0.6 * KE * ts.a3 * ts.b2 + ts.a1b0)
    assert dc_nominal == pytest.approx(1.0075, abs=1e-4)
    assert r[0, 10239] / 1e-3 == pytest.approx(dc_nominal, rel=1e-6)  # settled (e^-20) before
    assert r[0, -1] / 1e-3 == pytest.approx(dc_new, rel=1e-6)
    assert r[2, -1] == pytest.approx(0.6 * KE * r[0, -1], rel=1e-6)  # the spring holds F = ke x
    assert abs(dc_new - dc_nominal) > 1e-3


def test_a_sines_amplitude_and_phase_after_the_change_are_the_new_frequency_response():
    rate, f, amp = 4096.0, 5.0, 1e-3
    sim = build_simulator(
        vrths(**{'specimen.schedule.times_s': [0.5], 'specimen.schedule.factors': [0.6]})
    )
    u = sine(rate, 5.0, f, amp)
    r = run(sim, u)  # tick: the measurement of step k responds to commands up to k - 1
    t = np.arange(u.size) / rate
    tail = slice(round(3.0 * rate), None)  # 2.5 s after the change: transients below 1e-8
    basis = np.column_stack([np.sin(2 * np.pi * f * t[tail]), np.cos(2 * np.pi * f * t[tail])])
    (p, q), *_ = np.linalg.lstsq(basis, r[0, tail], rcond=None)
    measured = complex(p, q) / amp
    # by hand: Eq. 22 at 0.6 ke as a transfer function, ZOH-sampled by scipy, at e^{j w dt}
    closed = TransferSystem(me=ME, ke=0.6 * KE, ce=CE).closed_form()
    den = np.asarray(closed.den) / closed.den[0]
    num = np.asarray(closed.num) / closed.den[0]
    num_d, den_d, _ = signal.cont2discrete((num, den), 1 / rate, method='zoh')
    z = np.exp(2j * np.pi * f / rate)
    expected = np.polyval(np.ravel(num_d), z) / np.polyval(den_d, z)
    assert abs(measured - expected) / abs(expected) < 1e-6
    nominal = TransferSystem(me=ME, ke=KE, ce=CE).closed_form()
    assert abs(abs(expected) - abs(nominal.frequency_response([f])[0])) > 1e-3  # it did change


def test_a_ramp_per_step_equals_the_piecewise_constant_exact_answer():
    rate = 1024.0
    sim = build_simulator(
        vrths(
            loop_rate_hz=rate,
            sampling='end_of_hold',
            **{
                'specimen.schedule.times_s': [0.1, 0.2],
                'specimen.schedule.factors': [1.0, 0.5],
                'specimen.schedule_mode': 'ramp',
                'specimen.schedule.ramp_step_s': 0.0,
            },
        )
    )
    u = sine(rate, 0.3, 9.0, 0.002)
    got = run(sim, u)
    x = np.zeros(5)
    expected = np.empty_like(got)
    for k, uk in enumerate(u):
        mid = (k + 0.5) / rate  # the ramp's value at the middle of step k's hold
        if k < 103:  # ceil(0.1 * 1024): the first step whose hold starts at or after 0.1 s
            factor = 1.0
        elif k < 205:  # ceil(0.2 * 1024)
            factor = 1.0 - 0.5 * (mid - 0.1) / 0.1
        else:
            factor = 0.5
        plant = TransferSystem(me=ME, ke=factor * KE, ce=CE).discretise(rate_hz=rate)
        y = plant.c @ x + plant.d * uk
        expected[:, k] = y[[0, 1, 3]]
        x = plant.a @ x + plant.b * uk
    scale = np.max(np.abs(expected), axis=1, keepdims=True)
    assert np.max(np.abs(got - expected) / scale) < 1e-12
    assert sim.stiffness_factor == 0.5


def test_a_ramp_is_held_over_segments_at_their_midpoint():
    ramp = StiffnessSchedule(times_s=(1.0, 2.0), factors=(1.0, 0.6), mode='ramp', ramp_step_s=0.25)
    changes = factor_changes(ramp, rate_hz=8.0)  # segments of 2 steps from step 8 to step 16
    assert [s for s, _ in changes] == [8, 10, 12, 14, 16]
    expected = [1.0 - 0.4 * (m - 1.0) for m in (1.125, 1.375, 1.625, 1.875)] + [0.6]
    np.testing.assert_allclose([f for _, f in changes], expected, rtol=1e-15)
    stepped = StiffnessSchedule(times_s=(0.0, 1.0), factors=(2.0, 0.5))
    assert factor_changes(stepped, rate_hz=8.0) == ((0, 2.0), (8, 0.5))
    assert stepped.factor_at(0.99) == 2.0
    assert StiffnessSchedule().empty


# (c) the Bouc-Wen specimen


def bouc_wen_sim(**bw: Any) -> ActuatorSimulator:
    """The ideal plant (measured = commanded), a massless undamped Bouc-Wen specimen."""
    given = {'plant': 'ideal', 'sampling': 'end_of_hold', 'specimen.model': 'bouc_wen'}
    given |= {'specimen.mass_kg': 0.0, 'specimen.damping_n_s_per_m': 0.0}
    given |= {f'specimen.bouc_wen.{name}': value for name, value in bw.items()}
    return build_simulator(given)


K0, XY = 1.403e6, 0.005


def test_bouc_wen_virgin_loading_follows_the_closed_form_for_n_1_and_n_2():
    alpha = 0.1
    x = np.linspace(0, 8 * XY, 2001)[1:]
    f1 = run(bouc_wen_sim(alpha=alpha), x)[2]
    z1 = 1.0 - np.exp(-x / XY)  # dz/du = 1 - z (n = 1, A = 1, beta + gamma = 1)
    np.testing.assert_allclose(f1, alpha * K0 * x + (1 - alpha) * K0 * XY * z1, rtol=1e-10)
    sim2 = bouc_wen_sim(alpha=alpha, n=2.0, beta=0.25, gamma=0.25)
    x2 = np.linspace(0, 20 * XY, 4001)[1:]
    f2 = run(sim2, x2)[2]
    z2 = math.sqrt(2) * np.tanh(x2 / XY / math.sqrt(2))  # dz/du = 1 - z^2 / 2
    np.testing.assert_allclose(f2, alpha * K0 * x2 + (1 - alpha) * K0 * XY * z2, rtol=1e-10)
    # the ultimate z = (A / (beta + gamma))^(1/n) = sqrt(2)
    assert sim2.hysteretic_variable == pytest.approx(math.sqrt(2), rel=1e-10)
    assert BoucWen(n=2.0, beta=0.25, gamma=0.25).ultimate_z == pytest.approx(math.sqrt(2))


def test_bouc_wen_cyclic_loop_extremes_and_dissipated_energy_by_hand():
    alpha, amp, per_half = 0.2, 3 * XY, 3000
    up = np.linspace(-amp, amp, per_half + 1)[1:]
    quarter = np.linspace(0, amp, per_half // 2 + 1)[1:]
    cycle = np.r_[-up, up]  # from amp down to -amp, then up to amp
    x = np.r_[quarter, np.tile(cycle, 3)]
    r = run(bouc_wen_sim(alpha=alpha), x)
    # the steady loop: z at x = amp solves z_X = 1 - exp(-(2U - z_X)), U = amp / x_y
    big_u = amp / XY
    z_x = 0.9
    for _ in range(200):
        z_x = 1.0 - math.exp(-(2 * big_u - z_x))
    extreme = alpha * K0 * amp + (1 - alpha) * K0 * XY * z_x
    assert r[2, -1] == pytest.approx(extreme, rel=1e-9)
    assert r[2, -1 - per_half] == pytest.approx(-extreme, rel=1e-9)
    # the energy of one cycle: 2 (1 - alpha) k x_y^2 (L - z_X - z_X^2 / 2), L = 2U - z_X
    last = slice(x.size - 2 * per_half - 1, None)
    xs, fs = x[last], r[2, last]
    energy = float(np.sum(0.5 * (fs[1:] + fs[:-1]) * np.diff(xs)))
    length = 2 * big_u - z_x
    by_hand = 2 * (1 - alpha) * K0 * XY**2 * (length - z_x - z_x**2 / 2)
    assert energy > 0
    assert energy == pytest.approx(by_hand, rel=1e-6)


def test_bouc_wen_with_alpha_1_is_the_linear_specimen():
    rate = 1024.0
    u = sine(rate, 1.0, 3.0, 0.01)
    linear = run(build_simulator({'plant': 'model2', 'loop_rate_hz': rate}), u)
    bw = run(
        build_simulator(
            {
                'plant': 'model2',
                'loop_rate_hz': rate,
                'specimen.model': 'bouc_wen',
                'specimen.bouc_wen.alpha': 1.0,
                'specimen.bouc_wen.yield_displacement_m': 1e-4,
            }
        ),
        u,
    )
    np.testing.assert_array_equal(bw, linear)  # exactly: the hysteretic part is 0 z
    u = sine(4096.0, 0.5, 7.0, 0.002)
    lin_v = run(build_simulator(vrths()), u)
    bw_v = run(
        build_simulator(vrths(**{'specimen.model': 'bouc_wen', 'specimen.bouc_wen.alpha': 1.0})),
        u,
    )
    scale = np.max(np.abs(lin_v), axis=1, keepdims=True)
    # 4 sub-steps: e^{A dt/4}^4 against e^{A dt}, the expm's own accuracy (|A dt| ~ 5e9): 1.4e-9
    assert np.max(np.abs(bw_v - lin_v) / scale) < 1e-8
    one = {'specimen.model': 'bouc_wen', 'specimen.bouc_wen.alpha': 1.0}
    one['specimen.bouc_wen.substeps'] = 1
    np.testing.assert_array_equal(run(build_simulator(vrths(**one)), u), lin_v)  # one: exactly


def test_a_yielding_specimen_on_the_transfer_system_dissipates_and_softens():
    u = sine(4096.0, 2.0, 2.0, 0.002)
    given = {'specimen.model': 'bouc_wen', 'specimen.bouc_wen.alpha': 0.1}
    bw = run(build_simulator(vrths(**given, **{'specimen.bouc_wen.yield_displacement_m': 5e-4})), u)
    lin = run(build_simulator(vrths()), u)
    x, f = bw[0, 4096:], bw[2, 4096:]  # the second second: one whole cycle twice
    energy = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(x)))
    lin_energy = float(
        np.sum(0.5 * (lin[2, 4096 + 1 :] + lin[2, 4096:-1]) * np.diff(lin[0, 4096:]))
    )
    assert energy > 20 * abs(lin_energy) > 0  # hysteresis dissipates far beyond the dashpot
    assert np.max(np.abs(f)) < 0.7 * np.max(np.abs(lin[2, 4096:]))  # yielded: less force
    # two cycles of the quasi-static loop by hand (n = 1): 2 (1 - a) k x_y^2 (L - z_X - z_X^2/2)
    big_u = np.max(np.abs(x)) / 5e-4
    z_x = 0.9
    for _ in range(200):
        z_x = 1.0 - math.exp(-(2 * big_u - z_x))
    length = 2 * big_u - z_x
    per_cycle = 2 * 0.9 * KE * 5e-4**2 * (length - z_x - z_x**2 / 2)
    assert energy == pytest.approx(2 * per_cycle, rel=0.02)  # + the dashpot, the CSI dynamics


# (d) bad parameters are refused with the field named


@pytest.mark.parametrize(
    ('given', 'field'),
    [
        (
            {'specimen.schedule.times_s': [1.0, 0.5], 'specimen.schedule.factors': [1.0, 2.0]},
            'specimen.schedule.times_s[1]',
        ),
        (
            {'specimen.schedule.times_s': [1.0], 'specimen.schedule.factors': []},
            'specimen.schedule.factors',
        ),
        (
            {'specimen.schedule.times_s': [-1.0], 'specimen.schedule.factors': [1.0]},
            'specimen.schedule.times_s[0]',
        ),
        (
            {'specimen.schedule.times_s': [1.0], 'specimen.schedule.factors': [0.0]},
            'specimen.schedule.factors[0]',
        ),
        (
            {
                'specimen.schedule.times_s': [1.0, float('nan')],
                'specimen.schedule.factors': [1.0, 2.0],
            },
            'specimen.schedule.times_s[1]',
        ),
        ({'specimen.schedule.times_s': 1.0}, 'specimen.schedule.times_s'),
        ({'specimen.schedule.factors': [True]}, 'specimen.schedule.factors[0]'),
        (
            {'specimen.schedule.times_s': [1.0, 10], 'specimen.schedule.factors': [0.5, 0.6]},
            'specimen.schedule.times_s[1]',
        ),
        ({'specimen.schedule_mode': 'linear'}, 'specimen.schedule_mode'),
        ({'specimen.schedule.ramp_step_s': -0.1}, 'specimen.schedule.ramp_step_s'),
        ({'specimen.model': 'elastoplastic'}, 'specimen.model'),
        ({'specimen.model': 'bouc_wen', 'specimen.bouc_wen.gamma': 0.9}, 'specimen.bouc_wen.gamma'),
        ({'specimen.model': 'bouc_wen', 'specimen.bouc_wen.beta': -0.5}, 'specimen.bouc_wen.beta'),
        ({'specimen.model': 'bouc_wen', 'specimen.bouc_wen.A': 0.0}, 'specimen.bouc_wen.A'),
        ({'specimen.model': 'bouc_wen', 'specimen.bouc_wen.n': 0.5}, 'specimen.bouc_wen.n'),
        ({'specimen.model': 'bouc_wen', 'specimen.bouc_wen.alpha': 1.5}, 'specimen.bouc_wen.alpha'),
        (
            {'specimen.model': 'bouc_wen', 'specimen.bouc_wen.yield_displacement_m': 0.0},
            'specimen.bouc_wen.yield_displacement_m',
        ),
        (
            {'specimen.model': 'bouc_wen', 'specimen.bouc_wen.substeps': 0},
            'specimen.bouc_wen.substeps',
        ),
    ],
)
def test_bad_specimen_parameters_are_refused_naming_the_field(given, field):
    with pytest.raises(RthsError) as err:
        build_simulator({'plant': 'model1', **given})
    assert str(err.value).startswith(f'{field}:')
    assert isinstance(err.value, ValueError)


def test_a_ramp_too_fine_and_a_physical_plant_without_its_model_are_refused():
    with pytest.raises(RthsError, match=r'^specimen\.schedule\.ramp_step_s:'):
        build_simulator(
            vrths(
                **{
                    'specimen.schedule.times_s': [0.0, 10.0],
                    'specimen.schedule.factors': [1.0, 0.5],
                    'specimen.schedule_mode': 'ramp',
                    'specimen.schedule.ramp_step_s': 0.0,
                }
            )
        )
    schedule = StiffnessSchedule(times_s=(1.0,), factors=(0.5,))
    with pytest.raises(RthsError, match=r'^specimen:'):
        ActuatorSimulator(
            plant=TransferSystem().discretise(rate_hz=4096.0),
            specimen=Specimen(mass_kg=ME, stiffness_n_per_m=KE, schedule=schedule),
        )
    assert issubclass(ParameterError, RthsError)


# (e) the interlock with a changing specimen


def test_the_force_interlock_trips_after_a_stiffening_and_holds_the_new_k_x():
    rate, k = 1024.0, 1.403e6
    sim = build_simulator(
        {
            'plant': 'model1',
            'loop_rate_hz': rate,
            'sampling': 'end_of_hold',
            'specimen.mass_kg': 0.0,
            'limits.force_n': 20e3,
            'specimen.schedule.times_s': [1.0],
            'specimen.schedule.factors': [3.0],
        }
    )
    r = sim.run(np.full(2048, 0.01))  # 14 kN at 1 k, 42 kN at 3 k
    assert r.trip is not None
    assert r.trip.step == 1024
    assert 'force' in r.trip.reason
    np.testing.assert_allclose(r.force, k * r.displacement, rtol=1e-12)  # all before the change
    held = sim.last
    assert held.force == pytest.approx(3.0 * k * held.displacement, rel=1e-12)
    assert isinstance(sim.step(0.0), Trip)


def test_the_transfer_systems_capacity_trips_once_the_specimen_stiffens():
    sim = build_simulator(
        vrths(
            **{
                'limits.force_n': 3000.0,
                'specimen.schedule.times_s': [1.0],
                'specimen.schedule.factors': [4.0],
            }
        )
    )
    r = sim.run(np.full(3 * 4096, 1e-3))  # F = ke x: 1.2 kN, then 4.8 kN once settled
    assert r.trip is not None
    assert r.trip.step > 4096
    assert 'capacity' in r.trip.reason
    assert np.max(np.abs(r.force[:4096])) < 1300.0
    sim.reset()
    assert sim.stiffness_factor == 1.0
    again = sim.run(np.full(3 * 4096, 1e-3))
    assert again.trip == r.trip  # reset re-arms the schedule
