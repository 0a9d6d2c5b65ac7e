"""The live delay (Eq. 17) and RMS error (Eq. 18) over a moving window of the loop's data."""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from rths_substructure.live.config import LiveError


def metrics_module() -> ModuleType:
    """The metrics the run's analysis uses (imported on first use: scipy is slow to load)."""
    from rths_compensator import metrics

    return metrics


@dataclass(frozen=True, kw_only=True)
class DelayEstimate:
    """One estimate of :class:`DelayEstimator` (Eqs. 17 and 18 over a moving window).

    Attributes:
        step: Last step of the window.
        time_s: Its experiment time (s).
        delay_ms: Delay of Eq. 17, averaged over the band (ms).
        rms_error_pct: Relative RMS error of Eq. 18 over the window (%).
        window_s: Length of the window (s).
        band_hz: The band the delay is averaged over (Hz).

    """

    step: int
    time_s: float
    delay_ms: float
    rms_error_pct: float
    window_s: float
    band_hz: tuple[float, float]

    def as_json(self) -> dict[str, Any]:
        """The estimate as the JSON of ``/rths/live/delay``."""
        return {
            'step': self.step,
            'time_s': self.time_s,
            'delay_ms': self.delay_ms,
            'rms_error_pct': self.rms_error_pct,
            'window_s': self.window_s,
            'band_lo_hz': self.band_hz[0],
            'band_hi_hz': self.band_hz[1],
        }


class DelayEstimator:
    """The delay of Eq. 17 and the RMS error of Eq. 18 over a moving window of the run.

    Desired and measured displacements arrive by step, in any order and possibly with gaps
    (messages the viewer dropped). A pair of the same step joins the window; every
    ``every_s`` of experiment time the last steps of the window, when they are contiguous,
    give an estimate with the functions the run's analysis uses
    (:func:`~rths_compensator.metrics.estimate_frequency_response`, Welch segments as
    :func:`~rths_compensator.metrics.welch_segment_s`, and
    :func:`~rths_compensator.metrics.mean_delay` over the band). The measured displacement is
    taken as recorded (the run's sampling convention, as ``rths analyze`` reports by default).

    Args:
        rate_hz: Loop rate (Hz).
        band_hz: The input's band, where the delay is averaged (Hz).
        window_s: Longest window (s).
        min_window_s: Shortest window for an estimate (s).
        every_s: Experiment time between estimates (s).

    Raises:
        LiveError: A rate, band or window that cannot give an estimate.

    """

    def __init__(
        self,
        *,
        rate_hz: float,
        band_hz: tuple[float, float],
        window_s: float = 4.0,
        min_window_s: float = 2.0,
        every_s: float = 0.5,
    ) -> None:
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            msg = f'rate_hz: must be a positive number of Hz, got {rate_hz!r}'
            raise LiveError(msg)
        lo, hi = float(band_hz[0]), float(band_hz[1])
        if not 0 <= lo < hi:
            msg = f'band_hz: must satisfy 0 <= lo < hi, got {band_hz!r}'
            raise LiveError(msg)
        self.rate_hz = float(rate_hz)
        self.band_hz = (lo, hi)
        self.window = max(2, round(window_s * rate_hz))
        self.min_window = max(2, min(self.window, round(min_window_s * rate_hz)))
        self.every = max(1, round(every_s * rate_hz))
        self._desired: dict[int, float] = {}
        self._measured: dict[int, float] = {}
        self._steps = np.full(self.window, -1, dtype=np.int64)
        self._d = np.zeros(self.window)
        self._m = np.zeros(self.window)
        self._latest = -1
        self._next_estimate = self.min_window - 1

    def add(
        self, *, step: int, desired: float | None = None, measured: float | None = None
    ) -> DelayEstimate | None:
        """Add the desired or the measured displacement of ``step``.

        Returns:
            An estimate when one is due and the window is complete, else ``None``.

        """
        if desired is not None:
            other = self._measured.pop(step, None)
            if other is None:
                self._keep(self._desired, step, desired)
                return None
            return self._pair(step, desired, other)
        if measured is not None:
            other = self._desired.pop(step, None)
            if other is None:
                self._keep(self._measured, step, measured)
                return None
            return self._pair(step, other, measured)
        return None

    def _keep(self, pending: dict[int, float], step: int, value: float) -> None:
        pending[step] = value
        if len(pending) > self.window:  # partners dropped for the viewer: forget the old
            cutoff = step - self.window // 2
            for old in [k for k in pending if k < cutoff]:
                del pending[old]

    def _pair(self, step: int, desired: float, measured: float) -> DelayEstimate | None:
        slot = step % self.window
        self._steps[slot] = step
        self._d[slot] = desired
        self._m[slot] = measured
        if step <= self._latest:
            return None
        self._latest = step
        if step < self._next_estimate:
            return None
        estimate = self._estimate(step)
        if estimate is not None:
            self._next_estimate = step + self.every
        return estimate

    def _estimate(self, last: int) -> DelayEstimate | None:
        metrics = metrics_module()
        size = min(self.window, last + 1)
        steps = np.arange(last - size + 1, last + 1)
        slots = steps % self.window
        present = self._steps[slots] == steps
        if not present[-self.min_window :].all():
            return None  # a gap in the shortest window: wait for contiguous steps
        if not present.all():  # use the contiguous tail
            size = int(size - np.flatnonzero(~present)[-1] - 1)
            slots = slots[-size:]
        desired, measured = self._d[slots], self._m[slots]
        window_s = size / self.rate_hz
        segment_s = metrics.welch_segment_s(self.band_hz, window_s)
        try:
            est = metrics.estimate_frequency_response(
                desired, measured, rate_hz=self.rate_hz, segment_s=segment_s
            )
            delay = metrics.mean_delay(est.freqs_hz, est.response, self.band_hz)
            rms = metrics.relative_rms_error(measured, desired)
        except metrics.MetricError:
            return None
        if not (math.isfinite(delay) and math.isfinite(rms)):
            return None
        return DelayEstimate(
            step=int(last),
            time_s=last / self.rate_hz,
            delay_ms=1e3 * delay,
            rms_error_pct=rms,
            window_s=window_s,
            band_hz=self.band_hz,
        )
