"""Desired-displacement signals: BLWN and CSV files."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from rths_substructure.dynamics.signals import (
    CROSSFADE_S,
    SEGMENT_S,
    STREAMED_ABOVE_S,
    BandLimitedWhiteNoise,
    CsvSignal,
    NoiseSegments,
    SampleArray,
    SamplePlayer,
    SignalError,
    occupied_band,
)
from rths_substructure.experiment.command_limits import derived_command_limits, planned_peaks
from rths_substructure.plans import plan_signal

RATE = 1024.0


def test_blwn_has_its_peak_band_length_and_starts_at_rest():
    sig = BandLimitedWhiteNoise(bandwidth_hz=20.0, peak_m=0.00508, duration_s=20.0, seed=1)
    x = sig.generate(RATE)
    assert x.size == 20 * 1024
    assert np.max(np.abs(x)) == pytest.approx(0.00508, rel=1e-12)
    assert x[0] == 0.0
    assert abs(x[-1]) < 1e-9
    power = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1 / RATE)
    assert power[f > 23.0].sum() / power.sum() < 1e-4  # the fade leaks only next to the edge
    assert power[(f > 0) & (f <= 20)].sum() / power.sum() > 0.999
    low, high = power[(f > 1) & (f <= 10)].mean(), power[(f > 10) & (f <= 19)].mean()
    assert 0.8 < low / high < 1.25  # white inside the band


def test_blwn_is_reproducible_by_seed():
    a = BandLimitedWhiteNoise(bandwidth_hz=30.0, peak_m=0.01, duration_s=2.0, seed=4)
    b = BandLimitedWhiteNoise(bandwidth_hz=30.0, peak_m=0.01, duration_s=2.0, seed=5)
    np.testing.assert_array_equal(a.generate(RATE), a.generate(RATE))
    assert not np.allclose(a.generate(RATE), b.generate(RATE))


@pytest.mark.parametrize(
    ('bandwidth', 'peak', 'duration', 'field'),
    [
        (512.0, 0.01, 1.0, 'signal.bandwidth_hz'),
        (600.0, 0.01, 1.0, 'signal.bandwidth_hz'),
        (20.0, -0.01, 1.0, 'signal.peak_m'),
        (20.0, 0.01, 0.0, 'signal.duration_s'),
    ],
)
def test_blwn_refuses_bad_values_naming_the_field(bandwidth, peak, duration, field):
    sig = BandLimitedWhiteNoise(bandwidth_hz=bandwidth, peak_m=peak, duration_s=duration)
    with pytest.raises(SignalError, match=field):
        sig.generate(RATE)


def test_csv_two_columns_is_resampled_to_the_loop_rate(tmp_path):
    path = tmp_path / 'd.csv'
    t = np.arange(0, 2.0 + 1e-9, 0.01)
    path.write_text('time_s,displacement_m\n' + '\n'.join(f'{a},{np.sin(a)}' for a in t))
    x = CsvSignal(path=path).generate(RATE)
    grid = np.arange(x.size) / RATE
    assert x.size == 2049
    np.testing.assert_allclose(x, np.sin(grid), atol=2e-5)


def test_csv_one_column_is_taken_sample_by_sample(tmp_path):
    path = tmp_path / 'd.csv'
    path.write_text('1.0\n2.0\n3.0\n')
    np.testing.assert_array_equal(
        CsvSignal(path=path, scale=0.001).generate(RATE), [0.001, 0.002, 0.003]
    )


@pytest.mark.parametrize(
    ('text', 'where'),
    [
        ('time,x\n0,1\n0.01,abc\n', ':3: not a number'),
        ('0,1\n0.01,2\n0.03,3\n', ':3: time step is not uniform'),
        ('0,1\n0.01\n', ':2: expected 2 columns'),
        ('', 'needs at least 2 samples'),
    ],
)
def test_bad_csv_names_the_file_and_line(tmp_path, text, where):
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(SignalError, match=f'bad.csv{where}' if where.startswith(':') else where):
        CsvSignal(path=path).generate(RATE)


def test_missing_csv_is_refused(tmp_path):
    with pytest.raises(SignalError, match='signal.csv_file: no such file'):
        CsvSignal(path=tmp_path / 'nope.csv').generate(RATE)


def test_occupied_band_of_blwn():
    x = BandLimitedWhiteNoise(bandwidth_hz=30.0, peak_m=0.01, duration_s=10.0).generate(RATE)
    lo, hi = occupied_band(x, RATE)
    assert lo == 0.0
    assert 28.0 < hi <= 30.5


@pytest.mark.parametrize('taper_s', [2.6, -0.1])
def test_a_taper_that_does_not_fit_the_signal_is_refused_not_clamped(taper_s):
    signal = BandLimitedWhiteNoise(bandwidth_hz=20.0, peak_m=0.005, duration_s=5.0, taper_s=taper_s)
    with pytest.raises(SignalError, match=r'signal\.taper_s: the fade-in and fade-out of'):
        signal.generate(1024.0)
    fits = BandLimitedWhiteNoise(bandwidth_hz=20.0, peak_m=0.005, duration_s=5.0, taper_s=2.5)
    assert np.max(np.abs(fits.generate(1024.0))) == pytest.approx(0.005)  # half of it: fits


def test_blwn_up_to_an_hour_is_one_record_with_the_samples_it_always_had():
    """Pinned samples: a change here moves every characterisation and identification figure."""
    short = BandLimitedWhiteNoise(bandwidth_hz=20.0, peak_m=0.01, duration_s=12.0, seed=1)
    x = short.generate(RATE)
    assert x[1000] == -0.0017192611657259463
    assert x[5000] == -0.002549242756397692
    assert float(np.sum(x * x)) == pytest.approx(0.09780162016948155, rel=1e-13)
    hour = BandLimitedWhiteNoise(
        bandwidth_hz=50.0, peak_m=0.02, duration_s=STREAMED_ABOVE_S, seed=7, taper_s=2.0
    )
    source = hour.samples(RATE)
    assert isinstance(source, SampleArray)
    assert source.values[123456] == 0.0006680789612886641
    assert float(np.sum(source.values**2)) == pytest.approx(60.730077235156315, rel=1e-13)


def _long(seconds: float = 2 * 3600 + 7.3, seed: int = 3, rate: float = 256.0) -> NoiseSegments:
    noise = BandLimitedWhiteNoise(bandwidth_hz=20.0, peak_m=0.01, duration_s=seconds, seed=seed)
    source = noise.samples(rate)
    assert isinstance(source, NoiseSegments)
    return source


def test_a_noise_longer_than_an_hour_is_the_same_however_it_is_read():
    source = _long()
    whole = source.samples(0, source.steps)
    assert whole.size == round((2 * 3600 + 7.3) * 256)
    rng = np.random.default_rng(0)
    parts, k = [], 0
    while k < source.steps:
        m = int(rng.integers(1, 60000))
        parts.append(source.samples(k, min(k + m, source.steps)))
        k += m
    np.testing.assert_array_equal(np.concatenate(parts), whole)
    player = SamplePlayer(source, block=1000)
    for k in (*rng.integers(0, source.steps, 300), 0, source.steps - 1):  # back and forth too
        assert player(int(k)) == whole[k]
    np.testing.assert_array_equal(_long().samples(0, source.steps), whole)  # same seed
    assert not np.allclose(_long(seed=4).samples(0, 50000), whole[:50000])


def test_a_noise_longer_than_an_hour_has_its_peak_band_and_rest():
    source = _long()
    x = source.samples(0, source.steps)
    assert np.max(np.abs(x)) == pytest.approx(0.01, rel=1e-12)  # never above: weighted means
    assert x[0] == 0.0
    assert x[-1] == 0.0
    power = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1 / 256.0)
    assert power[f > 21.0].sum() / power.sum() < 1e-6  # crossfade sidebands stay within 1 Hz
    assert power[f > 20.0].sum() / power.sum() < 2e-3
    low, high = power[(f > 1) & (f <= 10)].mean(), power[(f > 10) & (f <= 19)].mean()
    assert 0.95 < low / high < 1.05  # white inside the band
    # the segments are independent records: their cores do not correlate
    hop = round((SEGMENT_S - CROSSFADE_S) * 256)
    core = slice(round(CROSSFADE_S * 256), hop)
    a, b = x[hop : 2 * hop][core], x[2 * hop : 3 * hop][core]
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.05
    # a crossfade (the first second of each hop) lowers the variance as its weights say:
    # w^2 + (1 - w)^2, a half at its middle
    m = round(CROSSFADE_S * 256)
    variance = np.mean(x[hop : 101 * hop].reshape(100, hop) ** 2, axis=0)
    w = 0.5 - 0.5 * np.cos(np.pi * (np.arange(m) + 0.5) / m)
    middle = slice(m // 4, 3 * m // 4)
    expected = np.mean((w**2 + (1 - w) ** 2)[middle])
    ratio = np.mean(variance[middle]) / np.mean(variance[m:])
    assert ratio == pytest.approx(expected, abs=0.05), (ratio, expected)


def _plan(hours: float):
    given = {
        'loop_rate_hz': 1024.0,
        'signal.source': 'blwn',
        'signal.bandwidth_hz': 20.0,
        'signal.peak_m': 0.005,
        'signal.duration_s': 3600.0 * hours,
        'signal.seed': 1,
    }
    return plan_signal(given)


def test_a_long_plans_memory_does_not_grow_with_its_length_and_its_limits_are_exact():
    """A plan and its command limits read the noise in blocks: 8 h hold what 2 h hold (one
    array of the 8 h test alone would be 236 MB)."""
    peaks = {}
    for hours in (2.0, 8.0):
        tracemalloc.start()
        limits = derived_command_limits(_plan(hours), {})
        peaks[hours] = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
        assert limits['command_limits.displacement_m'] == 0.015  # 3 times the 5 mm peak
    assert peaks[8.0] < 20.0, peaks
    assert peaks[8.0] < 1.2 * peaks[2.0] + 1.0, peaks
    plan = _plan(2.0)
    x = plan.desired  # the whole, as a study in process takes it
    window = 10  # COMMAND_VELOCITY_WINDOW_S at 1024 Hz
    rest = np.r_[np.zeros(window), x]
    assert planned_peaks(plan) == {
        'displacement_m': float(np.max(np.abs(x))),
        'velocity_m_s': float(np.max(np.abs(rest[window:] - rest[:-window]))) * 1024.0 / window,
        'step_m': float(np.max(np.abs(np.diff(np.r_[0.0, x])))),
    }
