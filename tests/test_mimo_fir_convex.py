"""The convex MIMO FIR (issue 33): LS, WLS and MiniMax over every entry of P G - I, with
per-channel, coupling and gain bounds, on the maRTHS benchmark's nominal plant."""

from __future__ import annotations

import numpy as np
import pytest

from rths_compensator.design.mimo_fir import MimoFirError, design_mimo_fir
from rths_compensator.design.mimo_fir_convex import MimoFirProblem, design_mimo_fir_convex
from rths_msgs_py.models.marths_plant import NOMINAL

RATE = 1024.0
N = 60
PLANT = NOMINAL.discretise(rate_hz=RATE).frequency_response


def convex(**bounds):
    return design_mimo_fir_convex(
        PLANT, MimoFirProblem(n_taps=N, fc_hz=20.0, rate_hz=RATE, stopband_weight=1e-4, **bounds)
    )


@pytest.fixture(scope='module')
def unbounded():
    return convex()


def test_ls_without_bounds_is_the_closed_form_least_squares(unbounded):
    design, report = unbounded
    closed = design_mimo_fir(PLANT, n_taps=N, fc_hz=20.0, rate_hz=RATE, stopband_weight=1e-4)
    scale = np.max(np.abs(closed.taps))
    np.testing.assert_allclose(design.taps, closed.taps, rtol=0, atol=1e-7 * scale)
    assert report.steady_state_error < 1e-9  # T(1) = I exact
    assert report.passband_error == pytest.approx(closed.passband_error, rel=1e-6)


@pytest.mark.slow
def test_channel_and_coupling_bounds_hold_where_the_unbounded_design_exceeds_them(unbounded):
    _, free = unbounded
    channel, coupling = 0.8 * free.channel_error, 0.5 * free.coupling
    _, report = convex(channel_bound=channel, coupling_bound=coupling)
    assert report.channel_error <= channel * (1 + 1e-6)
    assert report.coupling <= coupling * (1 + 1e-6)
    assert report.channel_error > 0.99 * channel  # active: the least squares wants more
    assert report.steady_state_error < 1e-9


@pytest.mark.slow
def test_minimax_lowers_the_stopband_peak_under_the_passband_bounds(unbounded):
    _, free = unbounded
    _, report = convex(scheme='mm', channel_bound=0.05, coupling_bound=0.05)
    assert report.channel_error <= 0.05 * (1 + 1e-6)
    assert report.coupling <= 0.05 * (1 + 1e-6)
    assert report.stopband_peak < 0.8 * free.stopband_peak


@pytest.mark.slow
def test_the_gain_bound_holds_between_the_grid_points(unbounded):
    _, free = unbounded
    bound = 0.5 * free.peak_gain
    _, report = convex(max_gain=bound)
    assert report.peak_gain <= bound * (1 + 1e-6)  # on a grid eight times the bound's
    assert report.passband_error > free.passband_error  # what the bound costs


def test_impossible_bounds_and_bad_settings_are_refused_with_their_names():
    # Clarabel proves some infeasible columns so, and ends others inaccurate: refused either way
    with pytest.raises(MimoFirError, match=r'column 1: (infeasible: no 8-tap FIR|not solved)'):
        design_mimo_fir_convex(
            PLANT, MimoFirProblem(n_taps=8, fc_hz=20.0, rate_hz=RATE, channel_bound=1e-6)
        )
    with pytest.raises(MimoFirError, match='scheme: must be one of'):
        MimoFirProblem(n_taps=N, fc_hz=20.0, rate_hz=RATE, scheme='l2')
    with pytest.raises(MimoFirError, match='coupling_bound: must be a positive number'):
        MimoFirProblem(n_taps=N, fc_hz=20.0, rate_hz=RATE, coupling_bound=-1.0)
    with pytest.raises(MimoFirError, match='MiniMax minimises the stopband only'):
        MimoFirProblem(n_taps=N, fc_hz=20.0, rate_hz=RATE, scheme='mm')
    with pytest.raises(MimoFirError, match='fc_hz: must be between 0 and the Nyquist'):
        MimoFirProblem(n_taps=N, fc_hz=600.0, rate_hz=RATE)
