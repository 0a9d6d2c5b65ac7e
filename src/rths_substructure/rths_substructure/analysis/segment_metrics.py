"""The registry of per-segment metrics and their evaluation (pure; no rclpy).

The per-segment metrics are the entries of a registry (:class:`Metric`). An entry names its
JSON key, unit and table column and says how it is computed from a segment's signals
(:class:`SegmentSignals`: desired, measured and, in an RTHS, reference displacement, with the
input's band). :func:`evaluate_metrics`, the JSON and the segment table all follow the
registry, so a new metric is one :func:`register_metric` call. The built-in entries are the
paper's delay (Eq. 17, averaged over the band, and as the slope of a fitted phase line), the
relative RMS error (Eq. 18) and the RTHS error (Eq. 19); their mathematics lives in
:mod:`rths_compensator.metrics`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from rths_compensator.metrics import (
    MIN_SEGMENT_S,
    FrequencyResponseEstimate,
    MetricError,
    estimate_frequency_response,
    fitted_line_delay,
    mean_delay,
    relative_rms_error,
    welch_segment_s,
)
from rths_msgs_py.errors import RthsError
from rths_msgs_py.registry import Registry
from rths_substructure.timing import LatencySummary


class MetricRegistryError(RthsError, ValueError):
    """A metric registered twice, under a reserved key, or unregistered without being there."""


@dataclass(frozen=True, kw_only=True, eq=False)
class SegmentSignals:
    """A segment's signals on the step grid, what every metric is computed from.

    Steps missing from the record are ``nan``. The quantities several metrics share (the
    finite steps, the RMS errors, the frequency response) are computed once; one that cannot
    be computed raises :class:`~rths_compensator.metrics.MetricError` with the reason.

    Attributes:
        desired: Desired displacement.
        measured: Measured displacement.
        rate_hz: Loop rate.
        band_hz: Band of the input, where the delay is averaged.
        reference: The reference simulation's interface displacement (RTHS), if recorded.

    """

    desired: npt.NDArray[np.float64]
    measured: npt.NDArray[np.float64]
    rate_hz: float
    band_hz: tuple[float, float]
    reference: npt.NDArray[np.float64] | None = None

    @classmethod
    def of(
        cls,
        desired: npt.ArrayLike,
        measured: npt.ArrayLike,
        *,
        rate_hz: float,
        band_hz: tuple[float, float],
        reference: npt.ArrayLike | None = None,
    ) -> SegmentSignals:
        """The signals as float arrays."""
        return cls(
            desired=np.asarray(desired, dtype=float),
            measured=np.asarray(measured, dtype=float),
            rate_hz=float(rate_hz),
            band_hz=(float(band_hz[0]), float(band_hz[1])),
            reference=None if reference is None else np.asarray(reference, dtype=float),
        )

    @cached_property
    def finite(self) -> npt.NDArray[np.bool_]:
        """Steps where both desired and measured were recorded."""
        return np.isfinite(self.desired) & np.isfinite(self.measured)

    @cached_property
    def rmse_percent(self) -> float:
        """Relative RMS error of Eq. 18 over the recorded steps, in %.

        Raises:
            MetricError: No recorded step, or the desired displacement is identically zero.

        """
        ok = self.finite
        return relative_rms_error(self.measured[ok], self.desired[ok])

    @cached_property
    def rmse_rths_percent(self) -> float:
        """RTHS error of Eq. 19 (measured against the reference) over the recorded steps, in %.

        Reported only where Eq. 18 is.

        Raises:
            MetricError: No reference, Eq. 18 undefined, or no step or a zero reference.

        """
        if self.reference is None:
            msg = 'no reference simulation recorded'
            raise MetricError(msg)
        _ = self.rmse_percent  # raises where Eq. 18 is undefined
        both = self.finite & np.isfinite(self.reference)
        return relative_rms_error(self.measured[both], self.reference[both])

    @cached_property
    def frequency_response(self) -> FrequencyResponseEstimate:
        """The H1 estimate of the desired-to-measured response, for the delay of Eq. 17.

        Estimated only on signals whose RMS errors (Eqs. 18-19) are defined, with every step
        recorded and at least one Welch segment of them.

        Raises:
            MetricError: Those conditions not met (the reason in the message).

        """
        _ = self.rmse_percent  # raises the reason the signals cannot be judged
        if self.reference is not None:
            _ = self.rmse_rths_percent
        ok = self.finite
        if not ok.all():
            msg = 'steps missing: delay not estimated'
            raise MetricError(msg)
        if ok.sum() < MIN_SEGMENT_S * self.rate_hz:
            msg = 'too short for a frequency response'
            raise MetricError(msg)
        segment_s = welch_segment_s(self.band_hz, self.desired.size / self.rate_hz)
        return estimate_frequency_response(
            self.desired, self.measured, rate_hz=self.rate_hz, segment_s=segment_s
        )


@dataclass(frozen=True, kw_only=True)
class Metric:
    """One per-segment metric: its key, unit, table column and computation.

    Attributes:
        key: Key in a segment's JSON (and for :meth:`TrackingMetrics.value`).
        unit: Unit of the value.
        description: What the metric is (one line; the paper's equation where it has one).
        compute: The value from a segment's signals; raises
            :class:`~rths_compensator.metrics.MetricError` (with the reason) when it cannot be
            computed, and the value is then ``None``.
        header: Column header in :func:`~rths_substructure.analysis.run.format_table`.
        spec: Format spec of the value in the table.
        width: Column width in the table.
        needs_reference: Present only for a segment with a reference simulation (RTHS).

    """

    key: str
    unit: str
    description: str
    compute: Callable[[SegmentSignals], float]
    header: str
    spec: str = '.2f'
    width: int = 9
    needs_reference: bool = False

    def applies_to(self, signals: SegmentSignals) -> bool:
        """Whether the metric is reported for a segment with these signals."""
        return signals.reference is not None or not self.needs_reference

    def cell(self, value: float | None) -> str:
        """The value as a table cell (``-`` where not computed)."""
        text = '-' if value is None else format(value, self.spec)
        return f'{text:>{self.width}}'


def _delay_ms(signals: SegmentSignals) -> float:
    est = signals.frequency_response
    return 1e3 * mean_delay(est.freqs_hz, est.response, signals.band_hz)


def _fitted_delay_ms(signals: SegmentSignals) -> float:
    est = signals.frequency_response
    return 1e3 * fitted_line_delay(est.freqs_hz, est.response, signals.band_hz)


BUILTIN_METRICS: tuple[Metric, ...] = (
    Metric(
        key='delay_ms',
        unit='ms',
        description='delay of Eq. 17 averaged over the input band',
        compute=_delay_ms,
        header='delay ms',
        width=10,
    ),
    Metric(
        key='fitted_delay_ms',
        unit='ms',
        description='delay as the slope of the phase line fitted over the band (Table 4)',
        compute=_fitted_delay_ms,
        header='fit ms',
    ),
    Metric(
        key='rmse_percent',
        unit='%',
        description='relative RMS error of Eq. 18, measured against desired',
        compute=lambda s: s.rmse_percent,
        header='RMSE %',
    ),
    Metric(
        key='rmse_rths_percent',
        unit='%',
        description='RTHS error of Eq. 19, measured against the reference simulation',
        compute=lambda s: s.rmse_rths_percent,
        header='RTHS %',
        needs_reference=True,
    ),
)
"""The paper's metrics, in the order of the JSON and the table."""

RESERVED_KEYS = frozenset(
    {
        'compensator',
        'channel',
        'start_step',
        'steps',
        'lost_steps',
        'duplicated_steps',
        'band_hz',
        'note',
        *LatencySummary.KEYS,
        'command_noise_above_hz',
        'command_rms_above_fc_m',
        'desired_rms_above_fc_m',
        'command_noise_ratio',
        'command_noise_note',
    }
)
"""Keys of a segment's JSON that are not metrics."""

_REGISTRY: Registry[Metric] = Registry(
    what='metric',
    field='metric',
    name_of=lambda metric: metric.key,
    error=MetricRegistryError,
    reserved=lambda key: key in RESERVED_KEYS,
    items=BUILTIN_METRICS,
)


def registered_metrics() -> tuple[Metric, ...]:
    """The registered metrics, in the order of the JSON and the table."""
    return _REGISTRY.items()


def register_metric(metric: Metric) -> Metric:
    """Add a metric after the registered ones; return it.

    Raises:
        MetricRegistryError: Its key is taken or reserved.

    """
    return _REGISTRY.register(metric)


def unregister_metric(key: str) -> Metric:
    """Remove the metric registered under ``key``; return it.

    Raises:
        MetricRegistryError: No metric has that key.

    """
    return _REGISTRY.unregister(key)


@dataclass(frozen=True, kw_only=True)
class TrackingMetrics:
    """The registered metrics of one segment (or one in-process run).

    Attributes:
        values: Value per metric key in registry order; ``None`` where not computed. Metrics
            that need a reference are absent without one.
        note: Why the first metric not computed was not (empty when all were).

    """

    values: Mapping[str, float | None]
    note: str = ''

    def __post_init__(self) -> None:
        object.__setattr__(self, 'values', MappingProxyType(dict(self.values)))

    def value(self, key: str) -> float | None:
        """The value of the metric ``key`` (``None`` if not computed or not reported)."""
        return self.values.get(key)

    @property
    def delay_ms(self) -> float | None:
        """Delay of Eq. 17 averaged over the band, in ms."""
        return self.value('delay_ms')

    @property
    def fitted_delay_ms(self) -> float | None:
        """Fitted-line delay, in ms."""
        return self.value('fitted_delay_ms')

    @property
    def rmse_percent(self) -> float | None:
        """Relative RMS error of Eq. 18, in %."""
        return self.value('rmse_percent')

    @property
    def rmse_rths_percent(self) -> float | None:
        """RTHS error of Eq. 19, in % (``None`` without a reference)."""
        return self.value('rmse_rths_percent')

    def as_json(self) -> dict[str, Any]:
        """The metrics as in ``analysis.json``: each value, then ``note`` if there is one."""
        return {**self.values, **({'note': self.note} if self.note else {})}


def evaluate_metrics(
    signals: SegmentSignals, metrics: tuple[Metric, ...] | None = None
) -> TrackingMetrics:
    """Compute every metric (by default the registered ones) on a segment's signals."""
    values: dict[str, float | None] = {}
    note = ''
    for metric in registered_metrics() if metrics is None else metrics:
        if not metric.applies_to(signals):
            continue
        try:
            values[metric.key] = float(metric.compute(signals))
        except MetricError as err:
            values[metric.key] = None
            note = note or str(err)
    return TrackingMetrics(values=values, note=note)
