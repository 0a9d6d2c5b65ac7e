"""Streaming filter, compensator types and the metrics of Eqs. 17-18."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from rths_compensator.design.compensator_design import CompensatorError
from rths_compensator.metrics import (
    MetricError,
    delay_per_frequency,
    estimate_frequency_response,
    fitted_line_delay,
    mean_delay,
    relative_rms_error,
)
from rths_compensator.parameters import design_from_parameters
from rths_compensator.registry import CompensatorSpec, build_design
from rths_compensator.runtime.compensator import Compensator
from rths_compensator.runtime.filters import FilterError, StreamingFilter
from rths_msgs_py.models.plants import MODEL_1, discretise
from rths_msgs_py.params import ParameterError

RATE = 1024.0


@pytest.mark.parametrize(
    ('num', 'den'),
    [
        ([0.5, -0.2, 0.1], [1.0, -0.9, 0.2]),
        (np.random.default_rng(1).standard_normal(200), [1.0]),
        ([2.0], [4.0, -1.0]),
        ([3.0], [1.5]),
    ],
)
def test_streaming_filter_matches_lfilter(num, den):
    x = np.random.default_rng(2).standard_normal(1500)
    ref = lfilter(num, den, x)
    stepwise = StreamingFilter(num, den)
    per_step = np.array([stepwise.step(float(v)) for v in x])
    whole = StreamingFilter(num, den).filter(x)
    np.testing.assert_allclose(per_step, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    np.testing.assert_allclose(whole, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    split = StreamingFilter(num, den)
    halves = np.r_[split.filter(x[:700]), [split.step(float(v)) for v in x[700:]]]
    np.testing.assert_allclose(halves, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))


def test_bad_coefficients_are_refused():
    with pytest.raises(FilterError, match='leading'):
        StreamingFilter([1.0], [0.0, 1.0])
    with pytest.raises(FilterError, match='finite'):
        StreamingFilter([np.nan], [1.0])


def test_compensator_none_passes_the_desired_displacement():
    comp = Compensator(build_design(CompensatorSpec.of('none'), rate_hz=RATE))
    assert comp.step(0.00123) == 0.00123
    assert comp.design.summary()['type'] == 'none'


def test_unknown_compensator_type_names_the_field():
    with pytest.raises(
        CompensatorError, match=r"type: unknown compensator type 'pid' \(choose from none, fir"
    ):
        CompensatorSpec.of('pid')
    with pytest.raises(ParameterError, match='type: must be one of none, fir, npz_ignore'):
        design_from_parameters({'type': 'pid'})


def test_delay_of_a_pure_delay_is_exact():
    f = np.arange(0, 101, dtype=float)
    tau = 0.0123
    response = np.exp(-2j * np.pi * f * tau)
    np.testing.assert_allclose(delay_per_frequency(f, response)[1:], tau, rtol=1e-12)
    assert mean_delay(f, response, (0.0, 100.0)) == pytest.approx(tau, rel=1e-12)
    assert fitted_line_delay(f, response, (0.0, 100.0)) == pytest.approx(tau, rel=1e-12)


def test_relative_rms_error_eq18():
    d = np.array([1.0, -1.0, 1.0, -1.0])
    assert relative_rms_error(d * 1.1, d) == pytest.approx(10.0)
    with pytest.raises(MetricError):
        relative_rms_error(d, np.zeros(4))
    with pytest.raises(MetricError):
        relative_rms_error(d, d[:3])


def test_h1_estimate_recovers_the_model_delay():
    disc = discretise(MODEL_1, rate_hz=RATE)
    num, den = disc.transfer_function()
    x = np.random.default_rng(5).standard_normal(20 * 1024)
    y = lfilter(num, den, x)
    est = estimate_frequency_response(x, y, rate_hz=RATE)
    model = disc.frequency_response(est.freqs_hz)
    band = (0.0, 30.0)
    assert mean_delay(est.freqs_hz, est.response, band) == pytest.approx(
        mean_delay(est.freqs_hz, model, band), abs=2e-4
    )
    in_band = (est.freqs_hz > 0) & (est.freqs_hz <= 30)
    assert np.min(est.coherence[in_band]) > 0.95  # window bias only: no noise
    with pytest.raises(MetricError, match='no frequency point'):
        mean_delay(est.freqs_hz, est.response, (0.1, 0.2))
