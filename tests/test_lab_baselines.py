"""The lab's baselines (issue 15): ``extrapolation``, ``ats`` and ``amb``.

The plant of the unit tests is a pure delay of ``D`` steps, ``x_m(k) = u(k - D)``, run in the
loop's order: the command of step k takes the measurement of step k - 1.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from rths_compensator.compensators.extrapolation import lagrange_taps
from rths_compensator.design.compensator_design import CompensatorDesign, CompensatorError
from rths_compensator.parameters import check_feedback_sampling, design_from_parameters
from rths_compensator.registry import CompensatorSpec, build_design, type_names
from rths_compensator.runtime.compensator import Compensator
from rths_substructure.experiment.config import load_experiment
from rths_substructure.recording.recorded_run import loop_arrays, read_run

from helpers import assert_no_process_left, isolated_env, run_rths, write_experiment

RATE = 1024.0
D = 18
"""The pure delay of the plant (steps): 17.58 ms at 1024 Hz."""
TAU = D / RATE


def design(kind: str, **values: float | int) -> CompensatorDesign:
    return build_design(CompensatorSpec.of(kind, **values), rate_hz=RATE)


def through_delay(
    compensator: Compensator, desired: np.ndarray, steps: int = D
) -> tuple[np.ndarray, np.ndarray, list[tuple[float, ...]]]:
    """Commands, measurements and (adaptive) coefficients of a run on a pure delay."""
    commands = np.zeros(desired.size + steps)
    measured = np.zeros(desired.size)
    coefficients = []
    last = 0.0
    for k, x in enumerate(desired):
        commands[k + steps] = compensator.step(float(x), last)
        last = measured[k] = commands[k]  # u(k - D): commands[k] holds u(k - D)
        if compensator.law is not None:
            coefficients.append(compensator.law.coefficients)
    return commands[steps:], measured, coefficients


def low_band_noise(seconds: float, *, band_hz: float = 2.0, seed: int = 3) -> np.ndarray:
    """Band-limited white noise of 5 mm peak (Butterworth, 4th order)."""
    b, a = butter(4, band_hz / (RATE / 2))
    x = lfilter(b, a, np.random.default_rng(seed).standard_normal(int(seconds * RATE)))
    return 0.005 * x / np.max(np.abs(x))


def relative_rms(error: np.ndarray, reference: np.ndarray) -> float:
    return float(np.sqrt(np.mean(error**2) / np.mean(reference**2)))


def test_the_three_types_are_registered_with_their_parameters():
    assert {'extrapolation', 'ats', 'amb'} <= set(type_names())
    spec = CompensatorSpec.of('extrapolation', **{'extrapolation.order': 3})
    assert spec['extrapolation.order'] == 3
    with pytest.raises(CompensatorError, match='extrapolation.order'):
        CompensatorSpec.of('extrapolation', **{'extrapolation.order': 4})
    with pytest.raises(CompensatorError, match='ats.update_interval_s'):
        build_design(
            CompensatorSpec.of('ats', **{'ats.window_s': 0.5, 'ats.update_interval_s': 1.0}),
            rate_hz=RATE,
        )
    with pytest.raises(CompensatorError, match='amb.delay_s'):
        build_design(
            CompensatorSpec.of('amb', **{'amb.delay_s': 0.06, 'amb.max_delay_s': 0.05}),
            rate_hz=RATE,
        )


@pytest.mark.parametrize('order', [1, 2, 3])
def test_extrapolation_taps_sum_to_one_and_match_lagrange(order):
    steps = 18.4
    taps = lagrange_taps(order, steps)
    assert abs(float(np.sum(taps)) - 1.0) < 1e-12
    # exact on a polynomial of its order: t^order through t = 0, -1, .., -order, at t = steps
    t = -np.arange(order + 1.0)
    assert math.isclose(float(taps @ t**order), steps**order, rel_tol=1e-12)
    built = design('extrapolation', **{'extrapolation.order': order, 'extrapolation.delay_s': 0.01})
    assert built.num.size == order + 1
    np.testing.assert_allclose(built.num, lagrange_taps(order, 0.01 * RATE), rtol=0, atol=1e-9)


@pytest.mark.parametrize('order', [1, 2, 3])
@pytest.mark.parametrize('freq_hz', [0.5, 2.0, 5.0])
def test_extrapolation_tracking_error_on_a_delay_is_its_frequency_response(order, freq_hz):
    """|E(e^jwT) - e^(jwDT)| from the design is the measured error amplitude, to 1e-9."""
    built = design('extrapolation', **{'extrapolation.order': order, 'extrapolation.delay_s': TAU})
    k = np.arange(int(20 * RATE))
    w = 2 * np.pi * freq_hz / RATE
    x = np.sin(w * k)
    u = lfilter(built.num, built.den, x)
    measured = np.r_[np.zeros(D), u[:-D]]
    error = (x - measured)[D + order + 1 :]
    kk = k[D + order + 1 :]
    basis = np.column_stack([np.sin(w * kk), np.cos(w * kk)])
    fit, *_ = np.linalg.lstsq(basis, error, rcond=None)
    assert np.max(np.abs(basis @ fit - error)) < 1e-9  # the error is one sinusoid
    measured_amplitude = float(np.hypot(*fit))
    predicted = abs(built.frequency_response([freq_hz])[0] - np.exp(1j * w * D))
    assert abs(measured_amplitude - predicted) < 1e-9
    # Lagrange's remainder: to leading order (wT)^(p+1) prod(D + m) / (p + 1)!
    leading = w ** (order + 1) * np.prod(D + np.arange(order + 1.0)) / math.factorial(order + 1)
    if freq_hz == 0.5:
        assert math.isclose(predicted, leading, rel_tol=0.05)
    # the stepwise core gives lfilter's commands
    # to rounding (a few ulps of commands up to 16): the two sum in their own orders
    np.testing.assert_allclose(Compensator(built).filter(x), u, rtol=1e-14, atol=1e-14)


def test_ats_converges_to_the_delay_on_a_pure_delay():
    """Start a1 = 0 (no compensation); on an 18-step (17.58 ms) delay, after 10 s, a1 stays
    within 5 % of the delay (its mean within 1.5 %) and a0 within 3 % of 1."""
    x = low_band_noise(30.0)
    compensator = Compensator(design('ats', **{'ats.delay_s': 0.0}))
    _, measured, coefficients = through_delay(compensator, x)
    a = np.array(coefficients)
    late = a[int(10 * RATE) :]
    assert np.all(np.abs(late[:, 1] / TAU - 1.0) < 0.05)
    assert abs(float(np.mean(late[:, 1])) / TAU - 1.0) < 0.015
    assert np.all(np.abs(late[:, 0] - 1.0) < 0.03)
    assert compensator.law is not None
    assert compensator.law.updates > 250  # every 0.1 s once the window has motion
    second = int(RATE)
    first = relative_rms((x - measured)[:second], x[:second])
    last = relative_rms((x - measured)[-10 * second :], x[-10 * second :])
    assert last < 0.25 * first
    assert last < 0.015  # RMS error of the last 10 s (no compensation: 15 %)


def test_ats_bounds_and_rate_limits_hold():
    """A delay past a1's bound: a1 climbs at most max_change of its range per update."""
    x = low_band_noise(5.0)
    values = {'ats.delay_s': 0.0, 'ats.a1_max_s': 0.01, 'ats.max_change': 0.1}
    compensator = Compensator(design('ats', **values))
    _, _, coefficients = through_delay(compensator, x)
    a1 = np.array(coefficients)[:, 1]
    assert np.max(np.diff(a1)) <= 0.1 * 0.01 + 1e-15
    assert a1.max() == pytest.approx(0.01, abs=1e-15)  # held at its bound (the delay is 17.6 ms)


def test_amb_reduces_the_error_and_converges_near_the_delay():
    """Start a1 = 10 ms; on the 17.58 ms delay, over the last 20 s, a1 stays within 5 % of the
    delay (its mean within 3 %), a0's mean within 3 % of 1, and the RMS error of the last 10 s
    is under 0.6 of the first second's."""
    x = low_band_noise(30.0)
    compensator = Compensator(design('amb', **{'amb.delay_s': 0.010}))
    _, measured, coefficients = through_delay(compensator, x)
    a = np.array(coefficients)
    late = a[int(10 * RATE) :]
    assert abs(float(np.mean(late[:, 1])) / TAU - 1.0) < 0.03
    assert abs(float(np.mean(late[:, 0])) - 1.0) < 0.03
    assert np.all(np.abs(late[:, 1] / TAU - 1.0) < 0.05)
    second = int(RATE)
    first = relative_rms((x - measured)[:second], x[:second])
    last = relative_rms((x - measured)[-10 * second :], x[-10 * second :])
    assert last < 0.6 * first
    assert last < 0.015


def test_amb_on_a_first_order_lag_converges_to_its_inverse():
    """``x_m' = (u - x_m) / T`` (ZOH, T = 15 ms), measured at the end of the hold.

    ``x_m(k) = alpha x_m(k-1) + (1 - alpha) u(k)``: the exact inverse is ``a0 = 1`` and
    ``a1 = alpha T_s / (1 - alpha)`` (about ``T - T_s / 2``) on the backward difference.
    """
    lag = 0.015
    alpha = math.exp(-1.0 / (RATE * lag))
    x = low_band_noise(30.0)
    compensator = Compensator(design('amb', **{'amb.delay_s': 0.010}))
    state, last, errors, a1 = 0.0, 0.0, [], []
    for xk in x:
        u = compensator.step(float(xk), last)
        last = state = alpha * state + (1 - alpha) * u  # the end of the hold: x_m of step k
        errors.append(xk - last)
        assert compensator.law is not None
        a1.append(compensator.law.coefficients[1])
    late = np.array(a1)[int(10 * RATE) :]
    exact = alpha / (1 - alpha) / RATE
    assert np.all(np.abs(late / exact - 1.0) < 0.04)  # within 4 % from 10 s on
    assert abs(late[-1] / exact - 1.0) < 0.005  # within 0.5 % at 30 s
    e = np.array(errors)
    assert relative_rms(e[-5 * int(RATE) :], x[-5 * int(RATE) :]) < 0.01


@pytest.mark.parametrize('kind', ['ats', 'amb'])
def test_an_adaptive_design_adapts_from_the_measurement_but_is_feedforward(kind):
    built = design(kind)
    assert built.adaptive
    assert built.needs_measurement
    assert not built.has_feedback
    check_feedback_sampling(built, 'tick')  # not refused: only the adaptation is delayed
    given = {'loop_rate_hz': RATE, 'type': kind, 'sampling': 'tick'}
    assert design_from_parameters(given).adaptive  # within the node's default gain limit
    assert built.summary()['adaptive'] is True
    assert float(np.sum(built.num)) == pytest.approx(1.0, abs=1e-9)  # start filter: DC 1
    compensator = Compensator(pickle.loads(pickle.dumps(built)))  # noqa: S301 - as from the worker
    assert compensator.uses_measurement
    with pytest.raises(CompensatorError, match='adaptive'):
        compensator.filter(np.zeros(3))
    # a law at rest with no measurement yet runs its start filter
    x = low_band_noise(1.0)
    fresh = Compensator(built)
    first = [fresh.step(float(v), 0.0) for v in x[:15]]
    np.testing.assert_allclose(first, lfilter(built.num, built.den, x[:15]), atol=1e-15)
    # the same inputs give the same commands (the core is deterministic); reset restarts it
    a, _, _ = through_delay(Compensator(built), x)
    again = Compensator(built)
    through_delay(again, x[:300])
    again.reset()
    b, _, _ = through_delay(again, x)
    np.testing.assert_array_equal(a, b)


def test_the_extrapolation_design_is_a_plain_feedforward_filter():
    built = design('extrapolation')
    assert not built.adaptive
    assert not built.needs_measurement
    assert not Compensator(built).uses_measurement


@pytest.mark.ros
@pytest.mark.parametrize('kind', ['extrapolation', 'ats', 'amb', 'rodeac'])
def test_each_baseline_through_the_graph_gives_the_in_process_commands(
    tmp_path, kind, identified_model2
):
    compensator: dict[str, object] = {'type': kind}
    if kind == 'rodeac':
        # calibrated on the model: four taps that advance Model #2's 18 ms reach |G| ~ 1e4
        compensator |= {'model_file': str(identified_model2), 'gain_limit': 20000.0}
    config = write_experiment(tmp_path / f'{kind}.yaml', duration_s=3.0, compensator=compensator)
    out = tmp_path / 'out'
    proc = run_rths('run', config, '--out', out, '--no-figures', env=isolated_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    run = read_run(out / 'bag')
    assert all(a.clean and a.received == 3 * 1024 for a in run.audits.values())
    recorded = loop_arrays(run)
    reference = load_experiment(config).run_in_process()
    for name in ('desired', 'command', 'displacement'):
        expected = getattr(reference, name)
        np.testing.assert_allclose(
            recorded[name], expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)), err_msg=name
        )
    assert_no_process_left(out)
