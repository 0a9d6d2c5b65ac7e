"""Desired-displacement signals: BLWN and CSV files."""

from __future__ import annotations

import numpy as np
import pytest

from rths_substructure.dynamics.signals import (
    BandLimitedWhiteNoise,
    CsvSignal,
    SignalError,
    occupied_band,
)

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
