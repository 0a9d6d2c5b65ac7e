"""Tracking metrics of the paper's Section 5.1: time delay (Eq. 17) and relative RMS error (Eq. 18).

The same functions judge a model (a compensated plant's frequency response) and a recorded
run (a frequency response estimated from the desired and measured displacements).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import BoolArray, ComplexArray, FloatArray
from rths_msgs_py.errors import RthsError


class MetricError(RthsError, ValueError):
    """Signals or bands that a metric cannot be computed on."""


def warm_up() -> None:
    """Import what the spectral estimates need (scipy.signal), ahead of their first use.

    Imported on first use so that a process that never estimates starts without it; a live
    view that will estimate during a run calls this while the run starts.
    """
    import scipy.signal  # noqa: F401


def unwrapped_phase(freqs_hz: npt.ArrayLike, response: npt.ArrayLike) -> FloatArray:
    """Phase in rad, unwrapped upward from the lowest frequency (which must be the nearest DC)."""
    f = np.asarray(freqs_hz, dtype=float)
    order = np.argsort(f)
    phase = np.empty(f.size)
    phase[order] = np.unwrap(np.angle(np.asarray(response)[order]))
    return phase


def delay_per_frequency(freqs_hz: npt.ArrayLike, response: npt.ArrayLike) -> FloatArray:
    """Time delay ``-arg T(w) / w`` in seconds at each frequency (Eq. 17); ``nan`` at 0 Hz."""
    f = np.asarray(freqs_hz, dtype=float)
    phase = unwrapped_phase(f, response)
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(f > 0, -phase / (2 * np.pi * f), np.nan)


def _band_mask(freqs_hz: FloatArray, band_hz: tuple[float, float]) -> BoolArray:
    lo, hi = band_hz
    if not (0 <= lo < hi):
        msg = f'band must satisfy 0 <= lo < hi, got {band_hz}'
        raise MetricError(msg)
    mask = (freqs_hz > 0) & (freqs_hz >= lo) & (freqs_hz <= hi)
    if not np.any(mask):
        msg = f'no frequency point inside the band {band_hz} Hz'
        raise MetricError(msg)
    return mask


def mean_delay(
    freqs_hz: npt.ArrayLike, response: npt.ArrayLike, band_hz: tuple[float, float]
) -> float:
    """Delay of Eq. 17 averaged over the frequency points of ``band_hz`` (0 Hz excluded), in s."""
    f = np.asarray(freqs_hz, dtype=float)
    delays = delay_per_frequency(f, response)
    return float(np.mean(delays[_band_mask(f, band_hz)]))


def fitted_line_delay(
    freqs_hz: npt.ArrayLike, response: npt.ArrayLike, band_hz: tuple[float, float]
) -> float:
    """Delay as the slope of the line through the origin fitted to the phase over the band, in s.

    This is the paper's second delay figure (Table 4, Fig. 3): least squares of
    ``phase = -w tau`` over the band's frequency points.
    """
    f = np.asarray(freqs_hz, dtype=float)
    mask = _band_mask(f, band_hz)
    w = 2 * np.pi * f[mask]
    phase = unwrapped_phase(f, response)[mask]
    return float(-np.dot(w, phase) / np.dot(w, w))


def relative_rms_error(measured: npt.ArrayLike, desired: npt.ArrayLike) -> float:
    """Relative RMS error of Eq. 18 (and Eq. 19 with a reference in place of desired), in %."""
    m = np.asarray(measured, dtype=float)
    d = np.asarray(desired, dtype=float)
    if m.shape != d.shape or m.size == 0:
        msg = f'signals must have the same non-zero length, got {m.shape} and {d.shape}'
        raise MetricError(msg)
    norm = float(np.sqrt(np.sum(d**2)))
    if norm == 0:
        msg = 'the reference signal is identically zero'
        raise MetricError(msg)
    return float(np.sqrt(np.sum((m - d) ** 2)) / norm * 100.0)


@dataclass(frozen=True, kw_only=True)
class FrequencyResponseEstimate:
    """An H1 estimate ``S_xy / S_xx`` from Welch spectra, with its coherence."""

    freqs_hz: FloatArray
    response: ComplexArray
    coherence: FloatArray


MIN_SEGMENT_S = 1.0
"""Shortest segment whose frequency response is estimated (one Welch segment)."""
BINS_IN_BAND = 8
"""Welch segments are made long enough for this many frequencies in the input's band."""


def welch_segment_s(band_hz: tuple[float, float], duration_s: float) -> float:
    """Welch segment length for Eq. 17.

    1 s (1 Hz bins) for wide bands, longer for narrow ones (an earthquake's interface response
    sits below about 1 Hz), at most a quarter of the run.
    """
    wanted = max(MIN_SEGMENT_S, BINS_IN_BAND / max(band_hz[1] - band_hz[0], 1e-9))
    return max(MIN_SEGMENT_S, min(wanted, duration_s / 4))


def estimate_frequency_response(
    x: npt.ArrayLike, y: npt.ArrayLike, *, rate_hz: float, segment_s: float = 1.0
) -> FrequencyResponseEstimate:
    """Estimate the frequency response from input ``x`` to output ``y`` (H1, Welch, Hann).

    Args:
        x: Input (desired displacement).
        y: Output (measured displacement), same length.
        rate_hz: Sample rate.
        segment_s: Welch segment length in s (resolution ``1/segment_s`` Hz).

    Returns:
        The estimate on the frequencies ``0, 1/segment_s, ..., rate/2``.

    """
    xs = np.asarray(x, dtype=float)
    ys = np.asarray(y, dtype=float)
    if xs.shape != ys.shape:
        msg = f'input and output must have the same length, got {xs.size} and {ys.size}'
        raise MetricError(msg)
    nperseg = round(segment_s * rate_hz)
    if xs.size < nperseg:
        msg = f'need at least {nperseg} samples ({segment_s} s) to estimate a response'
        raise MetricError(msg)
    from scipy.signal import csd, welch  # here, not at the top: a node starts without it

    f, sxx = welch(xs, fs=rate_hz, nperseg=nperseg, detrend=False)
    _, syy = welch(ys, fs=rate_hz, nperseg=nperseg, detrend=False)
    _, sxy = csd(xs, ys, fs=rate_hz, nperseg=nperseg, detrend=False)
    with np.errstate(divide='ignore', invalid='ignore'):
        h1 = np.where(sxx > 0, sxy / sxx, np.nan + 0j)
        coh = np.where((sxx > 0) & (syy > 0), np.abs(sxy) ** 2 / (sxx * syy), 0.0)
    return FrequencyResponseEstimate(freqs_hz=f, response=h1, coherence=coh)


def estimate_frequency_response_many(
    pairs: list[tuple[npt.ArrayLike, npt.ArrayLike]], *, rate_hz: float, segment_s: float = 1.0
) -> FrequencyResponseEstimate:
    """H1 from several tests at once: their Welch spectra are summed before dividing."""
    if not pairs:
        msg = 'no records to estimate a response from'
        raise MetricError(msg)
    from scipy.signal import csd, welch  # here, not at the top: a node starts without it

    nperseg = round(segment_s * rate_hz)
    sxx = syy = sxy = 0.0
    f = np.zeros(0)
    for x, y in pairs:
        xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if xs.shape != ys.shape or xs.size < nperseg:
            msg = f'each record needs equal input and output of at least {nperseg} samples'
            raise MetricError(msg)
        f, pxx = welch(xs, fs=rate_hz, nperseg=nperseg, detrend=False)
        _, pyy = welch(ys, fs=rate_hz, nperseg=nperseg, detrend=False)
        _, pxy = csd(xs, ys, fs=rate_hz, nperseg=nperseg, detrend=False)
        sxx, syy, sxy = sxx + pxx, syy + pyy, sxy + pxy
    with np.errstate(divide='ignore', invalid='ignore'):
        h1 = np.where(sxx > 0, sxy / sxx, np.nan + 0j)
        coh = np.where((sxx > 0) & (syy > 0), np.abs(sxy) ** 2 / (sxx * syy), 0.0)
    return FrequencyResponseEstimate(freqs_hz=f, response=h1, coherence=coh)
