"""Typed results of a run's analysis and the registry of per-segment metrics (pure; no rclpy).

:class:`RunAnalysis` is what :func:`rths_substructure.analysis.run.analyze_run` returns: the
run, its step audit per topic, its segments (:class:`SegmentAnalysis`, one per compensator in
turn) with their :class:`TrackingMetrics` and loop latency, and the substructure's own timing.
Each result's ``as_json()`` is the object written to ``analysis.json``.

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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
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
from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.contract import StepAudit
from rths_msgs_py.errors import RthsError
from rths_msgs_py.sampling import DEFAULT_SAMPLING, Sampling
from rths_substructure.analysis.vrths_criteria import VrthsCriteria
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

_REGISTRY: list[Metric] = list(BUILTIN_METRICS)


def registered_metrics() -> tuple[Metric, ...]:
    """The registered metrics, in the order of the JSON and the table."""
    return tuple(_REGISTRY)


def register_metric(metric: Metric) -> Metric:
    """Add a metric after the registered ones; return it.

    Raises:
        MetricRegistryError: Its key is taken or reserved.

    """
    if metric.key in RESERVED_KEYS or any(m.key == metric.key for m in _REGISTRY):
        msg = f'metric {metric.key!r}: the key is taken'
        raise MetricRegistryError(msg)
    _REGISTRY.append(metric)
    return metric


def unregister_metric(key: str) -> Metric:
    """Remove the metric registered under ``key``; return it.

    Raises:
        MetricRegistryError: No metric has that key.

    """
    for i, metric in enumerate(_REGISTRY):
        if metric.key == key:
            return _REGISTRY.pop(i)
    msg = f'metric {key!r}: not registered'
    raise MetricRegistryError(msg)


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


def rms_above(signal: FloatArray, *, rate_hz: float, above_hz: float) -> float:
    """RMS of a signal's content above ``above_hz`` (Parseval on the mean-removed FFT)."""
    freqs = np.fft.rfftfreq(signal.size, 1.0 / rate_hz)
    above = freqs > above_hz
    spectrum = np.fft.rfft(signal - np.mean(signal))
    weight = np.where((freqs == 0) | (freqs == rate_hz / 2), 1.0, 2.0)
    return float(np.sqrt(np.sum(weight[above] * np.abs(spectrum[above]) ** 2)) / signal.size)


@dataclass(frozen=True, kw_only=True)
class CommandNoise:
    """What a segment's command carries above the compensator's band (the noise cost).

    Attributes:
        above_hz: The frequency above which it is measured: the design's ``fc_hz``, or the
            input band's upper edge for a compensator without one.
        command_rms_m: RMS of the command's content above ``above_hz``.
        desired_rms_m: RMS of the desired displacement's content above it.
        ratio: ``command_rms_m / desired_rms_m`` (``None`` when the desired has none above
            round-off).
        note: Why it was not estimated (empty when it was).

    """

    above_hz: float
    command_rms_m: float | None = None
    desired_rms_m: float | None = None
    ratio: float | None = None
    note: str = ''

    @classmethod
    def of(
        cls, command: FloatArray, desired: FloatArray, *, rate_hz: float, above_hz: float
    ) -> CommandNoise:
        """The content of both signals above ``above_hz`` (Parseval on the mean-removed FFT)."""
        if command.size < 16 or not (np.all(np.isfinite(command)) and np.all(np.isfinite(desired))):
            return cls(above_hz=above_hz, note='too short or steps missing: not estimated')
        c = rms_above(command, rate_hz=rate_hz, above_hz=above_hz)
        d = rms_above(desired, rate_hz=rate_hz, above_hz=above_hz)
        floor = 1e-12 * float(np.std(desired))  # below it the desired has only round-off there
        return cls(
            above_hz=above_hz, command_rms_m=c, desired_rms_m=d, ratio=c / d if d > floor else None
        )

    def as_json(self) -> dict[str, Any]:
        """The entries of a segment in ``analysis.json``."""
        out: dict[str, Any] = {
            'command_noise_above_hz': self.above_hz,
            'command_rms_above_fc_m': self.command_rms_m,
            'desired_rms_above_fc_m': self.desired_rms_m,
            'command_noise_ratio': self.ratio,
        }
        if self.note:
            out['command_noise_note'] = self.note
        return out


@dataclass(frozen=True, kw_only=True)
class SegmentAnalysis:
    """One segment of a run: the steps under one compensator.

    Attributes:
        compensator: Type of the active compensator.
        start_step: First step of the segment.
        steps: Steps in the segment.
        lost_steps: Steps of the segment missing on some loop topic (the worst topic).
        duplicated_steps: Duplicated messages of the segment (the worst loop topic).
        band_hz: Band of the input.
        metrics: The registered metrics.
        latency: Loop latency from the bag (measurement ``k`` sent after desired ``k``);
            ``deadline_misses`` is ``None`` without real-time pacing.
        command_noise: The command's content above the compensator's band.

    """

    compensator: str
    start_step: int
    steps: int
    lost_steps: int
    duplicated_steps: int
    band_hz: tuple[float, float]
    metrics: TrackingMetrics
    latency: LatencySummary
    command_noise: CommandNoise | None = None

    @property
    def stop_step(self) -> int:
        """The step after the segment's last."""
        return self.start_step + self.steps

    def as_json(self) -> dict[str, Any]:
        """The segment as in ``analysis.json``."""
        return {
            'compensator': self.compensator,
            'start_step': self.start_step,
            'steps': self.steps,
            'lost_steps': self.lost_steps,
            'duplicated_steps': self.duplicated_steps,
            'band_hz': list(self.band_hz),
            **self.metrics.as_json(),
            **self.latency.as_json(),
            **(self.command_noise.as_json() if self.command_noise else {}),
        }


@dataclass(frozen=True, kw_only=True)
class RunTiming:
    """The loop's timing as the substructure measured it (its last ``/rths/run_state``).

    Attributes:
        pacing: ``lockstep`` or ``realtime``.
        latency: Latency percentiles and deadline misses (``None`` when not paced).
        steps_timed: Steps whose measurement arrived.

    """

    pacing: str
    latency: LatencySummary
    steps_timed: int | None = None

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any]) -> RunTiming:
        """Read the ``timing`` object of a run-state message."""
        steps = payload.get('steps_timed')
        return cls(
            pacing=str(payload.get('pacing', '')),
            latency=LatencySummary.from_json(payload),
            steps_timed=None if steps is None else int(steps),
        )

    def as_json(self) -> dict[str, Any]:
        """The timing as in ``analysis.json`` (keys sorted, as the status message carries it)."""
        out = {
            **self.latency.as_json(),
            'pacing': self.pacing,
            'steps_timed': self.steps_timed,
        }
        return dict(sorted(out.items()))


def audit_json(audit: StepAudit) -> dict[str, int]:
    """A topic's step audit as in ``analysis.json``."""
    return {
        'received': audit.received,
        'lost': audit.lost,
        'duplicated': audit.duplicated,
        'reordered': audit.reordered,
    }


@dataclass(frozen=True, kw_only=True)
class RunAnalysis:
    """The analysis of a recorded run, what ``analysis.json`` holds.

    Attributes:
        bag: The bag folder.
        outcome: ``finished``, ``aborted: <reason>`` or ``interrupted``.
        rate_hz: Loop rate.
        steps_planned: Steps the run was to take.
        steps_run: Steps analysed (up to the last measured one).
        signal: The run's input as described in its ``/rths/run_info``.
        plant: The simulated actuator's plant (its name; '' when the bag does not say).
        topics: Step audit per loop topic.
        segments: One per compensator in turn.
        timing: The substructure's own loop timing (``None`` if the run's end is missing).
        realtime: The scheduling in force on each loop node's thread (policy, priority,
            memory lock, CPUs, what was refused).
        adaptation: The adaptive FIR's re-identifications, in order (what each window gave,
            whether its design was switched to, and why not); empty for any other design.
        bag_note: How a damaged bag was read (empty for a complete one).
        fault: The launcher's fault (empty: none); ``None`` when the run was not launched
            with the analysis (``rths analyze``), and the key is then left out of the JSON.
        fault_noticed_monotonic_s: When the launcher noticed the fault (monotonic clock).
        process_exit_codes: Exit code per node process (``None``: not launched here).
        process_peak_memory_mb: Peak resident memory per process started (MB), and of its
            own children (``<name> children``).
        benchmark: J1-J9 of a partitioned-mode run (the vRTHS benchmark's criteria).
        benchmark_note: Why a partitioned-mode run has no J1-J9.
        sampling: The sampling convention the metrics are reported in.
        recorded_sampling: The one the run was recorded in.

    """

    bag: Path
    outcome: str
    rate_hz: float
    steps_planned: int
    steps_run: int
    signal: Mapping[str, Any] = field(default_factory=dict)
    plant: str = ''
    topics: Mapping[str, StepAudit] = field(default_factory=dict)
    segments: tuple[SegmentAnalysis, ...] = ()
    timing: RunTiming | None = None
    realtime: Mapping[str, Any] = field(default_factory=dict)
    adaptation: Sequence[Mapping[str, Any]] = ()
    bag_note: str = ''
    fault: str | None = None
    fault_noticed_monotonic_s: float | None = None
    process_exit_codes: Mapping[str, int | None] | None = None
    process_peak_memory_mb: Mapping[str, float] | None = None
    benchmark: VrthsCriteria | None = None
    benchmark_note: str = ''
    sampling: Sampling = DEFAULT_SAMPLING
    recorded_sampling: Sampling = DEFAULT_SAMPLING

    @property
    def steps_missing(self) -> int:
        """Steps run that the bag does not hold on some loop topic (the worst topic)."""
        return max((audit.lost for audit in self.topics.values()), default=0)

    @property
    def complete(self) -> bool:
        """Finished with every planned step, and every one of them in the bag."""
        return (
            self.outcome == 'finished'
            and self.steps_run == self.steps_planned
            and self.steps_missing == 0
        )

    def with_launch(
        self,
        *,
        fault: str,
        fault_noticed_monotonic_s: float | None = None,
        process_exit_codes: Mapping[str, int | None] | None = None,
        process_peak_memory_mb: Mapping[str, float] | None = None,
    ) -> RunAnalysis:
        """The analysis with what the launcher saw of the run's processes."""
        return replace(
            self,
            fault=fault,
            fault_noticed_monotonic_s=fault_noticed_monotonic_s,
            process_exit_codes=None if process_exit_codes is None else dict(process_exit_codes),
            process_peak_memory_mb=(
                None if process_peak_memory_mb is None else dict(process_peak_memory_mb)
            ),
        )

    def as_json(self) -> dict[str, Any]:
        """The analysis as written to ``analysis.json``."""
        out: dict[str, Any] = {
            'bag': str(self.bag),
            'outcome': self.outcome,
            'rate_hz': self.rate_hz,
            'steps_planned': self.steps_planned,
            'steps_run': self.steps_run,
            'steps_missing': self.steps_missing,
            'complete': self.complete,
            'sampling': self.sampling,
            'recorded_sampling': self.recorded_sampling,
            'signal': dict(self.signal),
            'plant': self.plant or None,
            'topics': {topic: audit_json(audit) for topic, audit in self.topics.items()},
            'segments': [s.as_json() for s in self.segments],
            'timing': None if self.timing is None else self.timing.as_json(),
            'realtime': dict(self.realtime),
        }
        if self.adaptation:
            out['adaptation'] = [dict(a) for a in self.adaptation]
        if self.bag_note:
            out['bag_note'] = self.bag_note
        if self.fault is not None:
            out['fault'] = self.fault
        if self.fault_noticed_monotonic_s is not None:
            out['fault_noticed_monotonic_s'] = self.fault_noticed_monotonic_s
        if self.process_exit_codes is not None:
            out['process_exit_codes'] = dict(self.process_exit_codes)
        if self.process_peak_memory_mb is not None:
            out['process_peak_memory_mb'] = {
                n: round(mb, 1) for n, mb in self.process_peak_memory_mb.items()
            }
        if self.benchmark is not None:
            out['vrths_criteria'] = self.benchmark.as_json()
        if self.benchmark_note:
            out['vrths_criteria_note'] = self.benchmark_note
        return out
