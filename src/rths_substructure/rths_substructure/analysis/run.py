"""Offline analysis of a recorded run: delay (Eq. 17), RMS errors (Eqs. 18-19), step audit.

Reads a rosbag2 folder written by the recorder (MCAP or sqlite3) with ``rosbags``, puts every
loop topic back on the step grid (from the stamps), splits the run into segments at the
compensator changes, and reports per segment the delay averaged over the input's band, the
fitted-line delay, the relative RMS error and the lost and duplicated steps; for an RTHS
(structure mode) also the RTHS error of Eq. 19, the measured interface displacement against the
reference simulation's (recorded on ``/rths/reference``). A run that ended early (aborted,
interrupted, a node killed) is analysed up to its last measured step.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from rths_msgs_py.arrays import FloatArray
from rths_msgs_py.contract import (
    LOOP_TOPICS,
    TOPIC_COMMAND,
    TOPIC_DESIRED,
    TOPIC_MEASURED,
    TOPIC_REFERENCE,
    LoopSeries,
    StepAudit,
    actuator_joint_names,
)
from rths_msgs_py.errors import RthsError
from rths_msgs_py.sampling import (
    Sampling,
    check_sampling,
    convert_measured,
    recorded_sampling,
)
from rths_substructure.analysis.marths_criteria import (
    MarthsCriteriaError,
    marths_criteria,
    recorded_signals,
)
from rths_substructure.analysis.results import CommandNoise, RunAnalysis, RunTiming, SegmentAnalysis
from rths_substructure.analysis.segment_metrics import (
    SegmentSignals,
    TrackingMetrics,
    evaluate_metrics,
    registered_metrics,
)
from rths_substructure.analysis.vrths_criteria import (
    VrthsCriteria,
    VrthsCriteriaError,
    vrths_criteria,
)
from rths_substructure.dynamics.signals import occupied_band
from rths_substructure.lab_data import LabRecording
from rths_substructure.recording.recorded_run import RecordedRun
from rths_substructure.timing import latency_summary


class AnalysisError(RthsError, ValueError):
    """A recorded run that cannot be analysed (a refused sampling, no segment to judge)."""


POWER_BAND_FRACTION = 0.99
"""A lab recording's default band: from 0 to where this fraction of the desired's power lies."""


def power_band_hz(desired: np.ndarray, *, rate_hz: float) -> tuple[float, float]:
    """``(0, f)`` with ``f`` where :data:`POWER_BAND_FRACTION` of the desired's power lies.

    The signal's occupied band (:func:`~rths_substructure.dynamics.signals.occupied_band`)
    rounded up to 0.5 Hz: the band a lab recording is judged over when none is given.
    """
    if np.ptp(desired) == 0:
        msg = 'the desired displacement is constant: give --band'
        raise AnalysisError(msg)
    edge = occupied_band(desired, rate_hz, fraction=POWER_BAND_FRACTION)[1]
    return 0.0, min(rate_hz / 2, float(np.ceil(max(edge, 0.5) * 2) / 2))


def run_from_recording(
    recording: LabRecording,
    *,
    band_hz: tuple[float, float] | None = None,
    sampling: Sampling = 'tick',
) -> RecordedRun:
    """A lab's recording as a :class:`RecordedRun`, so that it is analysed as a bag is.

    One segment (compensator ``lab recording``), every step present; without a command column
    the run has no command topic and its segment no command noise.

    Args:
        recording: The series read by :func:`~rths_substructure.lab_data.read_recording`.
        band_hz: The band the delay and RMS error are judged over (default: :func:`power_band_hz`).
        sampling: The convention the lab recorded in (a lab controller's is ``tick``).

    """
    n = recording.steps
    band = band_hz or power_band_hz(recording.desired, rate_hz=recording.rate_hz)
    if not 0 <= band[0] < band[1] <= recording.rate_hz / 2:
        msg = (
            f'--band: must be 0 <= low < high <= Nyquist ({recording.rate_hz / 2:g} Hz), got {band}'
        )
        raise AnalysisError(msg)
    step = np.arange(n, dtype=np.int64)
    empty = np.full(n, np.nan)

    def series(values: np.ndarray) -> LoopSeries:
        return LoopSeries(step=step, position=values, velocity=empty, effort=empty)

    loops = {TOPIC_DESIRED: series(recording.desired), TOPIC_MEASURED: series(recording.measured)}
    if recording.command is not None:
        loops[TOPIC_COMMAND] = series(recording.command)
    info = {
        'mode': 'lab recording',
        'source': str(recording.path),
        'rate_hz': recording.rate_hz,
        'steps': n,
        'band_hz': [float(band[0]), float(band[1])],
        'sampling': check_sampling(sampling),
        'notes': list(recording.notes),
    }
    return RecordedRun(
        path=recording.path,
        run_info=info,
        run_states=[{'state': 'finished', 'step': n}],
        compensator_states=[{'type': 'lab recording', 'step': 0}],
        series=loops,
        audits={t: StepAudit.of(step, expected=n) for t in loops},
        steps_run=n,
        sent_ns={t: np.full(n, np.nan) for t in loops},
        storage_note='; '.join(recording.notes),
    )


@dataclass(frozen=True, kw_only=True)
class Segment:
    """Steps ``start..stop-1`` of a run, under one compensator (``fc_hz``: its design's cut-off)."""

    start: int
    stop: int
    compensator: str
    fc_hz: float | None = None


def _fc_of(state: dict[str, Any]) -> float | None:
    """The cut-off of a compensator state's design, if it has one."""
    value = state.get('fc_hz')
    return float(value) if isinstance(value, (int, float)) and value > 0 else None


def split_segments(run: RecordedRun) -> tuple[Segment, ...]:
    """The run split at its compensator changes (``/rths/compensator/state``), in order.

    The first segment starts at step 0 whatever the first state's step; a change at or after
    the last step run, or two changes at one step, leave no empty segment. An adaptive FIR's
    redesign (``retune_update``) is not a change: its run is one segment.
    """
    changes = sorted(
        (
            (int(s.get('step', 0)), str(s.get('type', 'unknown')), _fc_of(s))
            for s in run.compensator_states
            if 'retune_update' not in s
        ),
        key=lambda c: c[0],
    ) or [(0, 'unknown', None)]
    changes[0] = (0, *changes[0][1:])
    bounds = []
    for i, (start, kind, fc) in enumerate(changes):
        stop = changes[i + 1][0] if i + 1 < len(changes) else run.steps_run
        if stop > start:
            bounds.append(
                Segment(start=start, stop=min(stop, run.steps_run), compensator=kind, fc_hz=fc)
            )
    return tuple(bounds)


def tracking_metrics(
    desired: np.ndarray,
    measured: np.ndarray,
    *,
    rate_hz: float,
    band_hz: tuple[float, float],
    reference: np.ndarray | None = None,
) -> TrackingMetrics:
    """The registered metrics: delay (Eq. 17, mean and fitted-line), RMS errors (Eqs. 18-19).

    Used on a recorded run's segments and on an in-process run alike. Steps missing from the
    record (``nan``) are left out of the RMS errors; the delay then is not estimated.

    Returns:
        Every registered metric (the RTHS error only with a reference); ``None`` where not
        estimated, with the first reason in ``note``.

    """
    return evaluate_metrics(
        SegmentSignals.of(desired, measured, rate_hz=rate_hz, band_hz=band_hz, reference=reference)
    )


def _segment_analysis(
    run: RecordedRun,
    seg: Segment,
    *,
    signals: tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None],
    latency: FloatArray,
    measured_steps: int,
    channel: str = '',
) -> SegmentAnalysis:
    """One segment's analysis; ``signals``: desired, measured, command, reference on the grid.

    ``channel``: the actuator channel of a multi-actuator run the signals are of (its loop
    topics are the run's :attr:`~RecordedRun.channels`).
    """
    desired, measured, command, reference = signals
    topics = run.channels if channel else run.series
    band = (float(run.run_info['band_hz'][0]), float(run.run_info['band_hz'][1]))
    paced = run.run_info.get('pacing') == 'realtime'  # lock-step: no clock, no deadlines
    start, stop = seg.start, seg.stop
    sl = slice(start, stop)
    judged = slice(start, max(start, min(stop, measured_steps)))
    audits = [
        StepAudit.of(steps[(steps >= start) & (steps < stop)] - start, expected=stop - start)
        for steps in (topics[t].step for t in LOOP_TOPICS if t in topics)
    ]
    timing = latency_summary(latency[sl], period_s=1.0 / run.rate_hz)
    return SegmentAnalysis(
        compensator=seg.compensator,
        channel=channel,
        start_step=start,
        steps=stop - start,
        lost_steps=max(a.lost for a in audits),
        duplicated_steps=max(a.duplicated for a in audits),
        band_hz=band,
        metrics=tracking_metrics(
            desired[judged],
            measured[judged],
            rate_hz=run.rate_hz,
            band_hz=band,
            reference=None if reference is None else reference[judged],
        ),
        latency=timing if paced else replace(timing, deadline_misses=None),
        command_noise=None
        if command is None
        else CommandNoise.of(
            command[sl],
            desired[sl],
            rate_hz=run.rate_hz,
            above_hz=seg.fc_hz if seg.fc_hz is not None else band[1],
        ),
    )


def analyze_run(run: RecordedRun, *, sampling: Sampling | None = None) -> RunAnalysis:
    """The analysis of a recorded run (its :meth:`~RunAnalysis.as_json` is ``analysis.json``).

    Args:
        run: The run read back from its bag.
        sampling: The convention to report the metrics in (:mod:`rths_msgs_py.sampling`); by
            default the one the run was recorded in. The other shifts the measured series one
            step against the desired.

    """
    n = run.steps_run
    recorded = recorded_sampling(run.run_info)
    wanted = recorded if sampling is None else check_sampling(sampling)
    if run.multi_axial:
        return _multi_axial_analysis(run, recorded)
    grid = {topic: s.on_grid(n) for topic, s in run.series.items()}
    desired = grid[TOPIC_DESIRED].position
    command = grid[TOPIC_COMMAND].position if TOPIC_COMMAND in grid else None  # a lab file's
    measured = convert_measured(grid[TOPIC_MEASURED].position, recorded=recorded, wanted=wanted)
    reference = grid[TOPIC_REFERENCE].position if TOPIC_REFERENCE in grid else None
    # loop latency from the bag: measurement k sent after desired k (source timestamps)
    latency = run.sent_on_grid(TOPIC_MEASURED) - run.sent_on_grid(TOPIC_DESIRED)
    # a tick record read at the end of the hold has no measurement for its last step
    measured_steps = n - 1 if (recorded, wanted) == ('tick', 'end_of_hold') else n
    segments = [
        _segment_analysis(
            run,
            seg,
            signals=(desired, measured, command, reference),
            latency=latency,
            measured_steps=measured_steps,
        )
        for seg in split_segments(run)
    ]
    benchmark, benchmark_note = benchmark_criteria(run)
    return RunAnalysis(
        bag=run.path,
        outcome=run.outcome,
        rate_hz=run.rate_hz,
        steps_planned=int(run.run_info['steps']),
        steps_run=n,
        signal=run.run_info.get('signal', {}),
        plant=run.plant,
        topics=dict(run.audits),
        segments=tuple(segments),
        timing=_run_timing(run),
        realtime=run.realtime,
        adaptation=[{k: v for k, v in a.items() if k != 'model'} for a in run.adaptations],
        bag_note=run.storage_note,
        benchmark=benchmark,
        benchmark_note=benchmark_note,
        sampling=wanted,
        recorded_sampling=recorded,
    )


def _multi_axial_analysis(run: RecordedRun, recorded: Sampling) -> RunAnalysis:
    """A ``marths``-mode run: the maRTHS benchmark's J1-J10 and each channel's metrics."""
    criteria, note = None, ''
    segments: tuple[SegmentAnalysis, ...] = ()
    try:
        signals = recorded_signals(run)
    except MarthsCriteriaError as err:
        note = f'no J1-J10: {err}'
    else:
        segments = _channel_segments(run, signals)
        try:
            criteria = marths_criteria(signals, rate_hz=run.rate_hz)
        except MarthsCriteriaError as err:
            note = f'no J1-J10: {err}'
    return RunAnalysis(
        bag=run.path,
        outcome=run.outcome,
        rate_hz=run.rate_hz,
        steps_planned=int(run.run_info['steps']),
        steps_run=run.steps_run,
        signal=run.run_info.get('signal', {}),
        plant=run.plant,
        topics=dict(run.audits),
        timing=_run_timing(run),
        realtime=run.realtime,
        bag_note=run.storage_note,
        segments=segments,
        multi_axial=criteria,
        multi_axial_note=note,
        sampling=recorded,
        recorded_sampling=recorded,
    )


def _channel_segments(
    run: RecordedRun, signals: dict[str, FloatArray]
) -> tuple[SegmentAnalysis, ...]:
    """Each segment of a multi-actuator run, split by actuator channel.

    A channel's metrics compare its target stroke with its measured stroke as the benchmark's
    J1 and J2 do (the measurement of step ``k`` is the stroke at its start); the latency of
    step ``k`` is from its target's message to the measurement that closes it, the
    measurement of step ``k + 1``.
    """
    names = actuator_joint_names(signals['target_mm'].shape[1])
    closed = run.sent_on_grid(TOPIC_MEASURED)
    latency = np.r_[closed[1:], np.nan] - run.sent_on_grid(TOPIC_DESIRED)
    target, command, measured = (
        1e-3 * signals[name] for name in ('target_mm', 'command_mm', 'measured_mm')
    )
    return tuple(
        _segment_analysis(
            run,
            seg,
            signals=(target[:, j], measured[:, j], command[:, j], None),
            latency=latency,
            measured_steps=run.steps_run,
            channel=name,
        )
        for seg in split_segments(run)
        for j, name in enumerate(names)
    )


def _run_timing(run: RecordedRun) -> RunTiming | None:
    """The loop's timing as the substructure's last run state gave it (``None``: none did)."""
    payload = next((s['timing'] for s in reversed(run.run_states) if 'timing' in s), None)
    return None if payload is None else RunTiming.from_payload(payload)


def benchmark_criteria(run: RecordedRun) -> tuple[VrthsCriteria | None, str]:
    """J1-J9 of a partitioned-mode run (the vRTHS benchmark's criteria).

    With the benchmark's timing: the measurement at each tick (:mod:`rths_msgs_py.sampling`),
    whatever convention the run was recorded in.

    Returns:
        The criteria over the steps run (``None`` without ``/rths/floors``, or when a step is
        missing or the run is too short: the reason is the note).

    """
    floors = run.floors_on_grid()
    if floors is None:
        return None, ''
    numerical, reference = floors
    n = run.steps_run
    desired = run.series[TOPIC_DESIRED].on_grid(n).position
    measured = convert_measured(
        run.series[TOPIC_MEASURED].on_grid(n).position,
        recorded=recorded_sampling(run.run_info),
        wanted='tick',
    )
    try:
        criteria = vrths_criteria(
            target=desired,
            measured=measured,
            reference=reference,
            floors=numerical,
            rate_hz=run.rate_hz,
        )
    except VrthsCriteriaError as err:
        return None, f'no J1-J9: {err}'
    return criteria, ''


def format_table(analysis: RunAnalysis) -> str:
    """A plain-text table of the segments, a column per registered metric."""
    metrics = registered_metrics()
    by_channel = any(s.channel for s in analysis.segments)
    head = (
        f'{"compensator":<14}'
        + (f'{"channel":<12}' if by_channel else '')
        + f'{"steps":>8}{"lost":>6}{"dup":>5}{"band Hz":>11}'
        + ''.join(f'{m.header:>{m.width}}' for m in metrics)
    )
    sampling = (
        analysis.sampling
        if analysis.sampling == analysis.recorded_sampling
        else f'{analysis.sampling} (recorded {analysis.recorded_sampling})'
    )
    lines = [
        f'{analysis.bag}: {analysis.outcome}, {analysis.steps_run}/{analysis.steps_planned} steps'
        + (
            f' ({analysis.steps_missing} of them missing from the bag)'
            if analysis.steps_missing
            else ''
        )
        + f', sampling {sampling}',
        *([f'note: {analysis.bag_note}'] if analysis.bag_note else []),
        head,
    ]
    for s in analysis.segments:
        band = f'{s.band_hz[0]:.3g}-{s.band_hz[1]:.3g}'
        lines.append(
            f'{s.compensator:<14}'
            + (f'{s.channel:<12}' if by_channel else '')
            + f'{s.steps:>8}{s.lost_steps:>6}{s.duplicated_steps:>5}{band:>11}'
            + ''.join(m.cell(s.metrics.value(m.key)) for m in metrics)
        )
        if s.metrics.note:
            lines.append(f'  note: {s.metrics.note}')
        noise = s.command_noise
        if noise is not None and noise.command_rms_m is not None:
            ratio = 'no desired content there' if noise.ratio is None else f'{noise.ratio:.4g}'
            lines.append(
                f'  command above {noise.above_hz:g} Hz: {1e6 * noise.command_rms_m:.4g} um rms '
                f"(desired's {1e6 * (noise.desired_rms_m or 0.0):.4g} um; ratio {ratio})"
            )
    timing = analysis.timing
    if timing and timing.latency.latency_p50_ms is not None:
        t = timing.latency
        lines.append(
            f'loop timing ({timing.pacing}, measured by the substructure): latency p50 '
            f'{t.latency_p50_ms:.3f} ms, p99 {t.latency_p99_ms:.3f} ms, '
            f'p99.9 {t.latency_p999_ms:.3f} ms, max {t.latency_max_ms:.3f} ms; '
            + (
                'not paced, no deadlines'
                if t.deadline_misses is None
                else f'{t.deadline_misses} deadline misses'
            )
        )
    if analysis.benchmark is not None:
        j = analysis.benchmark.as_json()
        lines.append(
            'vRTHS criteria: '
            + ', '.join(
                f'{k.split("_")[0].upper()} {v:.1f} ms'
                if k == 'j1_ms'
                else f'{k[:2].upper()} {v:.2f} %'
                for k, v in j.items()
            )
        )
    elif analysis.benchmark_note:
        lines.append(f'vRTHS criteria: {analysis.benchmark_note}')
    if analysis.multi_axial is not None:
        lines.append(
            'maRTHS criteria: '
            + ', '.join(
                f'{name} {" / ".join(f"{v:.2f}" for v in values)}'
                f'{" ms" if name in ("J1", "J4") else " %"}'
                for name, values in analysis.multi_axial.as_dict().items()
            )
        )
    elif analysis.multi_axial_note:
        lines.append(f'maRTHS criteria: {analysis.multi_axial_note}')
    return '\n'.join(lines)
