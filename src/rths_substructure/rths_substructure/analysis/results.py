"""Typed results of a run's analysis (pure; no rclpy).

:class:`RunAnalysis` is what :func:`rths_substructure.analysis.run.analyze_run` returns: the
run, its step audit per topic, its segments (:class:`SegmentAnalysis`, one per compensator in
turn) with their metrics (:mod:`~rths_substructure.analysis.segment_metrics`) and loop
latency, and the substructure's own timing. Each result's ``as_json()`` is the object written
to ``analysis.json``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.contract import StepAudit
from rths_msgs_py.sampling import DEFAULT_SAMPLING, Sampling
from rths_substructure.analysis.marths_criteria import MarthsCriteria
from rths_substructure.analysis.segment_metrics import TrackingMetrics
from rths_substructure.analysis.vrths_criteria import VrthsCriteria
from rths_substructure.timing import LatencySummary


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
        channel: The actuator channel (its joint, ``actuator_1..n``) of a multi-actuator run,
            whose every segment is split by channel; empty for a single-actuator run.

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
    channel: str = ''

    @property
    def stop_step(self) -> int:
        """The step after the segment's last."""
        return self.start_step + self.steps

    def as_json(self) -> dict[str, Any]:
        """The segment as in ``analysis.json``."""
        return {
            'compensator': self.compensator,
            **({'channel': self.channel} if self.channel else {}),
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
        multi_axial: J1-J10 of a ``marths``-mode run (the maRTHS benchmark's criteria, from
            :func:`~rths_substructure.analysis.marths_criteria.recorded_signals`); such a run's
            segments are one per actuator channel (:attr:`SegmentAnalysis.channel`), each the
            channel's target stroke against its measured stroke.
        multi_axial_note: Why a ``marths``-mode run has no J1-J10.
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
    multi_axial: MarthsCriteria | None = None
    multi_axial_note: str = ''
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
        if self.multi_axial is not None:
            out['marths_criteria'] = {
                name: list(values) for name, values in self.multi_axial.as_dict().items()
            }
        if self.multi_axial_note:
            out['marths_criteria_note'] = self.multi_axial_note
        return out
