"""Desired-displacement signals played by the substructure in ``signal`` mode.

A signal reaches its player as :class:`SignalSamples` (its samples by range): a recorded array
(:class:`SampleArray`), or band-limited white noise longer than :data:`STREAMED_ABOVE_S`, made
segment by segment as it is played (:class:`NoiseSegments`), so that a long test's plan holds
two segments rather than the whole test.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, cast

import numpy as np
import numpy.typing as npt

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.errors import RthsError
from rths_msgs_py.files import LARGEST_VALUE, too_large


class SignalError(RthsError, ValueError):
    """A signal that cannot be made; the message names the parameter, or the file and line."""


@dataclass(frozen=True, kw_only=True)
class BandLimitedWhiteNoise:
    """Band-limited white noise (BLWN) with a given peak, as the paper's test inputs.

    Gaussian white noise is band-limited to ``0..bandwidth_hz`` by zeroing its Fourier
    coefficients above the band (and at DC, so the signal has no offset), faded in and out over
    ``taper_s`` with a raised cosine (the actuator starts and ends at rest), and scaled so that
    ``max |x| = peak_m``.

    Attributes:
        bandwidth_hz: Upper band edge in Hz.
        peak_m: Peak amplitude in m.
        duration_s: Duration in s.
        seed: Seed of the random generator (same seed, same signal).
        taper_s: Fade-in and fade-out length in s.
        field: Parameter group named in error messages.

    """

    bandwidth_hz: float
    peak_m: float
    duration_s: float
    seed: int = 0
    taper_s: float = 0.5
    field: str = 'signal'

    def band_hz(self) -> tuple[float, float]:
        """The input's band."""
        return (0.0, self.bandwidth_hz)

    def streamed(self, rate_hz: float) -> bool:
        """Whether the signal is made in segments (longer than :data:`STREAMED_ABOVE_S`)."""
        return self.duration_s > STREAMED_ABOVE_S and round(self.duration_s * rate_hz) > 0

    def samples(self, rate_hz: float) -> SignalSamples:
        """The signal as its player takes it: whole, or in segments when :meth:`streamed`.

        Raises:
            SignalError: As :meth:`generate`.

        """
        if self.streamed(rate_hz):
            self._check(rate_hz)
            return NoiseSegments(noise=self, rate_hz=rate_hz)
        return SampleArray(values=self.generate(rate_hz))

    def generate(self, rate_hz: float) -> FloatArray:
        """Samples at ``rate_hz``, ``round(duration * rate)`` of them, all at once.

        A signal longer than :data:`STREAMED_ABOVE_S` is its segments joined
        (:class:`NoiseSegments`); a shorter one is one band-limited record.

        Raises:
            SignalError: The band is not below Nyquist, or the signal would be empty.

        """
        n = self._check(rate_hz)
        if self.streamed(rate_hz):
            return NoiseSegments(noise=self, rate_hz=rate_hz).samples(0, n)
        return band_limited_record(
            n,
            rate_hz=rate_hz,
            bandwidth_hz=self.bandwidth_hz,
            peak=self.peak_m,
            rng=np.random.default_rng(self.seed),
            fade=fade_window(n, round(self.taper_s * rate_hz)),
        )

    def _check(self, rate_hz: float) -> int:
        """The number of samples at ``rate_hz``, once the parameters are checked."""
        nyquist = rate_hz / 2
        if not 0 < self.bandwidth_hz < nyquist:
            msg = (
                f'{self.field}.bandwidth_hz: must be above 0 and below Nyquist '
                f'({nyquist:g} Hz), got {self.bandwidth_hz:g}'
            )
            raise SignalError(msg)
        if self.peak_m <= 0:
            msg = f'{self.field}.peak_m: must be positive, got {self.peak_m:g}'
            raise SignalError(msg)
        n = round(self.duration_s * rate_hz)
        if n < 2:
            msg = f'{self.field}.duration_s: {self.duration_s:g} s gives fewer than 2 samples'
            raise SignalError(msg)
        if not 0 <= 2 * self.taper_s <= self.duration_s:
            msg = (
                f'{self.field}.taper_s: the fade-in and fade-out of {self.taper_s:g} s each do '
                f'not fit in the {self.duration_s:g} s signal (at most half of it, at least 0)'
            )
            raise SignalError(msg)
        return n


def band_limited_record(
    n: int,
    *,
    rate_hz: float,
    bandwidth_hz: float,
    peak: float,
    rng: np.random.Generator,
    fade: FloatArray | None = None,
) -> FloatArray:
    """One record of band-limited white noise, scaled to ``peak``.

    Gaussian noise of ``n`` samples with its Fourier coefficients above ``bandwidth_hz`` and at
    DC zeroed, times ``fade``.
    """
    spectrum = np.fft.rfft(rng.standard_normal(n))
    freqs = np.fft.rfftfreq(n, d=1.0 / rate_hz)
    spectrum[(freqs > bandwidth_hz) | (freqs == 0)] = 0.0
    x = np.fft.irfft(spectrum, n=n)
    if fade is not None:
        x *= fade
    return x * (peak / np.max(np.abs(x)))


STREAMED_ABOVE_S = 3600.0
"""Band-limited white noise longer than this is made in segments as it is played."""
SEGMENT_S = 60.0
"""The length of one segment of a streamed noise (s)."""
CROSSFADE_S = 1.0
"""How long two neighbouring segments overlap, one fading out as the other fades in (s)."""


class SignalSamples(Protocol):
    """A desired displacement as its player reads it: its length and its samples by range."""

    @property
    def steps(self) -> int:
        """The number of samples."""
        ...

    def samples(self, start: int, stop: int) -> FloatArray:
        """Samples ``start`` to ``stop`` (``0 <= start <= stop <= steps``)."""
        ...


@dataclass(frozen=True, kw_only=True)
class SampleArray:
    """A desired displacement held whole."""

    values: FloatArray

    @property
    def steps(self) -> int:
        """The number of samples."""
        return int(self.values.size)

    def samples(self, start: int, stop: int) -> FloatArray:
        """Samples ``start`` to ``stop``."""
        return self.values[start:stop]


class NoiseSegments:
    """Band-limited white noise made segment by segment, for tests too long to hold whole.

    Segment ``j`` is one record of :data:`SEGMENT_S` (:func:`band_limited_record` with the
    generator seeded ``(seed, j)``, peak 1). Neighbouring segments overlap by
    :data:`CROSSFADE_S`, where one fades out as the other fades in with raised-cosine weights
    that sum to 1, so every sample is a weighted mean of at most two segments' samples and
    never exceeds their peak.
    The whole is faded in and out over ``taper_s`` and scaled to ``peak_m``: its peak is
    ``peak_m`` wherever a segment's peak falls outside the crossfades and tapers. The band is
    the segments' (a crossfade modulates two segments slowly; its sidebands are below 1 Hz).
    The two segments last made are kept; samples are the same however they are asked for.
    """

    def __init__(self, *, noise: BandLimitedWhiteNoise, rate_hz: float) -> None:
        self._noise = noise
        self._rate_hz = rate_hz
        self._n = round(noise.duration_s * rate_hz)
        self._length = round(SEGMENT_S * rate_hz)
        self._overlap = round(CROSSFADE_S * rate_hz)
        self._hop = self._length - self._overlap
        self._taper = round(noise.taper_s * rate_hz)
        m = self._overlap
        self._rise = 0.5 - 0.5 * np.cos(np.pi * (np.arange(m) + 0.5) / m)
        self._kept: dict[int, FloatArray] = {}

    @property
    def steps(self) -> int:
        """The number of samples."""
        return self._n

    @property
    def segments(self) -> int:
        """The number of segments."""
        return max(1, -(-(self._n - self._overlap) // self._hop))

    def _segment(self, j: int) -> FloatArray:
        """Segment ``j`` with its crossfade weights applied (not yet tapered or scaled)."""
        if j in self._kept:
            return self._kept[j]
        rng = np.random.default_rng([self._noise.seed, j])
        x = band_limited_record(
            self._length,
            rate_hz=self._rate_hz,
            bandwidth_hz=self._noise.bandwidth_hz,
            peak=1.0,
            rng=rng,
        )
        if j > 0:
            x[: self._overlap] *= self._rise
        if j < self.segments - 1:
            x[self._length - self._overlap :] *= self._rise[::-1]
        if len(self._kept) >= 2:
            self._kept.pop(min(self._kept))
        self._kept[j] = x
        return x

    def samples(self, start: int, stop: int) -> FloatArray:
        """Samples ``start`` to ``stop``."""
        start, stop = max(0, start), min(stop, self._n)
        out = np.zeros(max(0, stop - start))
        if out.size == 0:
            return out
        first = max(0, (start - self._overlap) // self._hop)
        last = min(self.segments - 1, (stop - 1) // self._hop)
        for j in range(first, last + 1):
            begin = j * self._hop
            lo, hi = max(start, begin), min(stop, begin + self._length)
            if lo < hi:
                out[lo - start : hi - start] += self._segment(j)[lo - begin : hi - begin]
        if self._taper:
            index = np.arange(start, stop)
            ramp = np.minimum(index, self._n - 1 - index)
            faded = ramp < self._taper
            out[faded] *= 0.5 - 0.5 * np.cos(np.pi * ramp[faded] / self._taper)
        return out * self._noise.peak_m


def blocks_of(signal: SignalSamples, size: int) -> Iterator[FloatArray]:
    """``signal``'s samples in consecutive blocks of ``size`` (the last one shorter)."""
    for start in range(0, signal.steps, size):
        yield signal.samples(start, min(start + size, signal.steps))


class SamplePlayer:
    """Sample ``k`` of a signal at a time, read from the signal a block at a time."""

    def __init__(self, signal: SignalSamples, *, block: int = 4096) -> None:
        self._signal = signal
        self._block = block
        self._start = 0
        self._values = signal.samples(0, min(block, signal.steps))

    def __call__(self, k: int) -> float:
        """Sample ``k``."""
        offset = k - self._start
        if not 0 <= offset < self._values.size:
            self._start = k - k % self._block
            self._values = self._signal.samples(self._start, self._start + self._block)
            offset = k - self._start
        return float(self._values[offset])


def fade_window(n: int, n_taper: int) -> FloatArray:
    """Ones with raised-cosine ramps of ``n_taper`` samples at both ends (0 at the ends)."""
    w = np.ones(n)
    m = min(n_taper, n // 2)
    if m > 0:
        ramp = 0.5 - 0.5 * np.cos(np.pi * np.arange(m) / m)
        w[:m] = ramp
        w[n - m :] = ramp[::-1]
    return w


@dataclass(frozen=True, kw_only=True)
class CsvSignal:
    """A displacement history from a CSV file.

    The file has one column (displacement in m, one sample per loop step) or two (time in s,
    displacement in m, any uniform step; resampled linearly to the loop rate). A first line
    that is not numeric is a header.

    Attributes:
        path: The CSV file.
        scale: Factor applied to the values (e.g. 0.001 for a file in mm).
        time_step_s: Sample interval of a one-column file (``None``: one sample per loop
            step); a two-column file whose step differs from it is refused.
        field: Parameter named in error messages.

    """

    path: Path
    scale: float = 1.0
    time_step_s: float | None = None
    field: str = 'signal.csv_file'

    def read(self) -> tuple[FloatArray | None, FloatArray]:
        """Return ``(time or None, values)``.

        Raises:
            SignalError: Missing file, empty file, or a malformed line (named).

        """
        if not self.path.is_file():
            msg = f'{self.field}: no such file: {self.path}'
            raise SignalError(msg)
        rows: list[list[float]] = []
        lines: list[int] = []  # file line of each row
        with self.path.open(newline='', encoding='utf-8') as handle:
            for lineno, row in enumerate(csv.reader(handle), start=1):
                cells = [c.strip() for c in row if c.strip()]
                if not cells or cells[0].startswith('#'):
                    continue
                try:
                    values = [float(c) for c in cells]
                except ValueError:
                    if not rows and lineno == 1:
                        continue  # header
                    msg = f'{self.path}:{lineno}: not a number in {",".join(cells)!r}'
                    raise SignalError(msg) from None
                if rows and len(values) != len(rows[0]):
                    msg = f'{self.path}:{lineno}: expected {len(rows[0])} columns'
                    raise SignalError(msg)
                if len(values) not in (1, 2) or not np.all(np.isfinite(values)):
                    msg = f'{self.path}:{lineno}: need 1 or 2 finite columns'
                    raise SignalError(msg)
                big = next((c for c, v in enumerate(values, 1) if too_large(v)), 0)
                if big:
                    msg = (
                        f'{self.path}:{lineno}: column {big}: {cells[big - 1]} is beyond '
                        f'+-{LARGEST_VALUE:g} (its square overflows a double)'
                    )
                    raise SignalError(msg)
                rows.append(values)
                lines.append(lineno)
        if len(rows) < 2:
            msg = f'{self.path}:{lines[-1] if lines else 1}: needs at least 2 samples'
            raise SignalError(msg)
        data = np.asarray(rows)
        if data.shape[1] == 1:
            if self.time_step_s is None:
                return None, data[:, 0] * self.scale
            t_uniform = cast(FloatArray, np.arange(data.shape[0]) * self.time_step_s)
            return t_uniform, data[:, 0] * self.scale
        t = data[:, 0]
        dt = np.diff(t)
        step = dt[0] if self.time_step_s is None else self.time_step_s
        off = (dt <= 0) | (np.abs(dt - step) > 1e-6 * abs(step))
        if np.any(off):
            bad = int(np.argmax(off))
            msg = (
                f'{self.path}:{lines[bad + 1]}: time step is not uniform and increasing '
                f'({dt[bad]:g} s, expected {step:g} s)'
            )
            raise SignalError(msg)
        return t - t[0], data[:, 1] * self.scale

    def generate(self, rate_hz: float) -> FloatArray:
        """Samples at ``rate_hz``."""
        t, x = self.read()
        return x if t is None else resample_linear(t, x, rate_hz)


def resample_linear(t: FloatArray, x: FloatArray, rate_hz: float) -> FloatArray:
    """``x(t)`` (uniform ``t`` from 0) linearly interpolated at ``k / rate_hz`` up to ``t[-1]``."""
    grid = np.arange(0.0, t[-1] + 0.5 / rate_hz, 1.0 / rate_hz)
    grid = grid[grid <= t[-1] + 1e-12]
    return np.interp(grid, t, x)


def occupied_band(
    x: npt.ArrayLike, rate_hz: float, *, fraction: float = 0.99
) -> tuple[float, float]:
    """The band ``(0, f)`` holding ``fraction`` of the signal's power (for an unknown band)."""
    xs = np.asarray(x, dtype=float)
    power = np.abs(np.fft.rfft(xs - xs.mean())) ** 2
    freqs = np.fft.rfftfreq(xs.size, d=1.0 / rate_hz)
    total = power.sum()
    if total == 0:
        return (0.0, rate_hz / 2)
    edge = freqs[int(np.searchsorted(np.cumsum(power) / total, fraction))]
    return (0.0, float(max(edge, freqs[1])))
