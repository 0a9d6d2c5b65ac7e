"""The vRTHS benchmark's criteria J1-J9, as the benchmark package computes them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import butter, lfilter

from rths_substructure.analysis.vrths_criteria import (
    VrthsCriteria,
    VrthsCriteriaError,
    time_delay_ms,
    vrths_criteria,
)

RATE = 4096.0
KEYS = ['j1_ms', *(f'j{i}_pct' for i in range(2, 10))]


def smooth_signal(n: int = 4096, seed: int = 1) -> np.ndarray:
    """Low-pass noise: neighbouring lags correlate strongly, so only the true lag gives 1."""
    b, a = butter(4, 20.0 / (RATE / 2))
    return lfilter(b, a, np.random.default_rng(seed).normal(size=n))


@pytest.mark.parametrize('d', range(21))
def test_a_pure_delay_of_d_samples_gives_j1(d):
    target = smooth_signal()
    measured = np.concatenate([np.zeros(d), target[: target.size - d]])
    expected = round(1000.0 * d / 4096, 1)  # no exact half among these: d / 4096 * 10^4 > .5
    assert time_delay_ms(target, measured, rate_hz=RATE) == expected
    floors = np.c_[target, 2 * target, 3 * target]
    j = vrths_criteria(
        target=target, measured=measured, reference=floors, floors=floors, rate_hz=RATE
    )
    assert j.j1_ms == expected


def test_j1_picks_the_first_of_fifty_lags_and_rounds_half_away_from_zero():
    target = smooth_signal()
    late = np.concatenate([np.zeros(60), target[:-60]])  # beyond lag 49: the best of 0..49
    assert time_delay_ms(target, late, rate_hz=RATE) == round(1000.0 * 49 / 4096, 1) == 12.0
    # one sample at 4 kHz is 0.25 ms: 0.3 as MATLAB's round (halves away from zero), where
    # Python's round gives 0.2
    one = np.concatenate([[0.0], target[:-1]])
    assert time_delay_ms(target, one, rate_hz=4000.0) == 0.3
    assert round(0.25, 1) == 0.2


def test_hand_computed_criteria_on_five_samples():
    target = np.array([0.0, 1.0, 2.0, 1.0, 0.0])
    measured = np.array([0.0, 1.1, 2.0, 0.9, 0.0])
    reference = np.array(
        [
            [0.0, 0.0, 0.0],
            [1.0, 2.0, -2.0],
            [2.1, 4.0, -4.0],
            [1.0, 2.0, -2.0],
            [0.0, 2.0, 0.0],
        ]
    )
    floors = np.array(
        [
            [0.0, 0.0, 0.0],
            [1.0, 2.0, -1.0],
            [2.0, 4.0, -2.0],
            [1.0, 2.0, -1.0],
            [0.0, 0.0, 0.0],
        ]
    )
    j = vrths_criteria(
        target=target, measured=measured, reference=reference, floors=floors, rate_hz=RATE
    )
    # J2: x_m - y1 = [0, .1, 0, -.1, 0], mean 0, sum of squares .02;
    #     y1 - mean .8 = [-.8, .2, 1.2, .2, -.8], sum of squares 2.8 (the 1/(n-1) cancels)
    assert j.j2_pct == pytest.approx(100 * math.sqrt(0.02 / 2.8), rel=1e-12)
    # J3: max |x_m - y1| = .1, max |y1| = 2
    assert j.j3_pct == pytest.approx(5.0, rel=1e-12)
    # J4: x_m - x_r1 = [0, .1, -.1, -.1, 0], mean -.02, deviations [.02, .12, -.08, -.08, .02],
    #     sum of squares .028; x_r1 - mean .82: sum of squares 3.048
    assert j.j4_pct == pytest.approx(100 * math.sqrt(0.028 / 3.048), rel=1e-12)
    # J5: max .1 over max 2.1
    assert j.j5_pct == pytest.approx(100 * 0.1 / 2.1, rel=1e-12)
    # J6: y2 - x_r2 = [0, 0, 0, 0, -2], mean -.4, sum of squares 4 * .16 + 2.56 = 3.2;
    #     x_r2 - mean 2 = [-2, 0, 2, 0, 0], sum of squares 8
    assert j.j6_pct == pytest.approx(100 * math.sqrt(3.2 / 8), rel=1e-12)
    # J7: y3 - x_r3 = [0, 1, 2, 1, 0] (sum of squares about the mean 2.8), x_r3 twice its
    #     negative (11.2)
    assert j.j7_pct == pytest.approx(50.0, rel=1e-12)
    # J8: max 2 over max 4; J9: max 2 over max 4
    assert j.j8_pct == pytest.approx(50.0, rel=1e-12)
    assert j.j9_pct == pytest.approx(50.0, rel=1e-12)
    assert j.j1_ms == 0.0


def test_perfect_tracking_gives_zero_tracking_error():
    target = smooth_signal(seed=3)
    reference = np.c_[1.1 * target, 2 * target, 3 * target]
    floors = np.c_[target, 2.2 * target, 2.7 * target]
    j = vrths_criteria(
        target=target, measured=target.copy(), reference=reference, floors=floors, rate_hz=RATE
    )
    assert j.j1_ms == j.j2_pct == j.j3_pct == 0.0
    # the floors against the reference: a scale error of 1/1.1, 10 % and -10 %
    assert j.j4_pct == pytest.approx(100 * 0.1 / 1.1, rel=1e-9)
    assert j.j5_pct == pytest.approx(100 * 0.1 / 1.1, rel=1e-9)
    for value in (j.j6_pct, j.j7_pct, j.j8_pct, j.j9_pct):
        assert value == pytest.approx(10.0, rel=1e-9)


def test_as_json_has_the_criteria_in_order():
    j = VrthsCriteria(**{key: float(i) for i, key in enumerate(KEYS)})
    out = j.as_json()
    assert list(out) == KEYS
    assert out['j9_pct'] == 8.0
    assert all(type(value) is float for value in out.values())


def test_bad_signals_are_refused_naming_them():
    y = smooth_signal(n=100)
    good = {
        'target': y,
        'measured': y,
        'reference': np.c_[y, y, y],
        'floors': np.c_[y, y, y],
        'rate_hz': RATE,
    }
    for change, message in (
        ({'measured': y[:-1]}, r'^measured: expected shape \(100,\)'),
        ({'reference': np.c_[y, y]}, r'^reference: expected shape \(100, 3\)'),
        ({'floors': np.c_[y, y, y].T}, r'^floors: expected shape'),
        ({'target': np.c_[y, y]}, r'^target: expected shape \(steps,\)'),
        ({'rate_hz': 0.0}, r'^rate_hz: must be a positive'),
        ({'measured': np.r_[y[:-1], np.nan]}, r'^measured: values must be finite'),
        ({'reference': np.c_[np.zeros(100), y, y]}, r'^reference\[:, 0\]: zero standard dev'),
        ({'target': np.ones(100)}, r'^target: constant, no correlation'),
        ({'reference': np.c_[y, y, np.zeros(100)]}, r'^reference\[:, 2\]: zero standard'),
    ):
        with pytest.raises(VrthsCriteriaError, match=message):
            vrths_criteria(**{**good, **change})
    with pytest.raises(VrthsCriteriaError, match='at least 3'):
        time_delay_ms(y[:2], y[:2], rate_hz=RATE)
    with pytest.raises(VrthsCriteriaError, match='^measured: constant'):
        time_delay_ms(y[:10], np.ones(10), rate_hz=RATE)
