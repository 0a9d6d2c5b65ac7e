"""Typed analysis results and the metric registry, on bags written without ROS."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rths_compensator.metrics import MetricError
from rths_msgs_py.contract import (
    TOPIC_COMMAND,
    TOPIC_COMPENSATOR_STATE,
    TOPIC_DESIRED,
    TOPIC_MEASURED,
    TOPIC_REFERENCE,
    TOPIC_RUN_INFO,
    TOPIC_RUN_STATE,
    LoopSample,
    encode_status,
)
from rths_msgs_py.runtime.wire import encode_loop_sample
from rths_substructure.analysis.report import markdown_report, paper_comparison
from rths_substructure.analysis.results import RunAnalysis
from rths_substructure.analysis.run import (
    analyze_run,
    format_table,
    split_segments,
    tracking_metrics,
)
from rths_substructure.analysis.segment_metrics import (
    Metric,
    MetricRegistryError,
    SegmentSignals,
    register_metric,
    registered_metrics,
    unregister_metric,
)
from rths_substructure.recording.bag import TYPESTORE, BagRecorder
from rths_substructure.recording.recorded_run import read_run

from helpers import run_rths

RATE = 1024.0
STRING = TYPESTORE.types['std_msgs/msg/String']

# The key sets below were recorded from ``analysis.json`` as written before the typed results
# (``analyze_run`` returning a dict), for the bags of :func:`write_bag`.
RUN_KEYS = [
    'bag',
    'outcome',
    'rate_hz',
    'steps_planned',
    'steps_run',
    'steps_missing',
    'complete',
    'sampling',
    'recorded_sampling',
    'signal',
    'plant',  # the simulated actuator's plant (issue 32); null for these bags
    'topics',
    'segments',
    'timing',
    'realtime',  # the scheduling in force on each loop thread (issue 17); {} for these bags
]
LAUNCH_KEYS = ['fault', 'fault_noticed_monotonic_s', 'process_exit_codes']
TOPIC_KEYS = ['received', 'lost', 'duplicated', 'reordered']
LOOP_TOPIC_NAMES = ['/rths/desired', '/rths/command', '/rths/measured']
TIMING_KEYS = [
    'deadline_misses',
    'latency_max_ms',
    'latency_p50_ms',
    'latency_p999_ms',
    'latency_p99_ms',
    'pacing',
    'steps_timed',
]
SEGMENT_HEAD = ['compensator', 'start_step', 'steps', 'lost_steps', 'duplicated_steps', 'band_hz']
SEGMENT_METRICS = ['delay_ms', 'fitted_delay_ms', 'rmse_percent']
SEGMENT_LATENCY = [
    'deadline_misses',
    'latency_p50_ms',
    'latency_p99_ms',
    'latency_p999_ms',
    'latency_max_ms',
]


SEGMENT_COMMAND_NOISE = [
    'command_noise_above_hz',
    'command_rms_above_fc_m',
    'desired_rms_above_fc_m',
    'command_noise_ratio',
]


def segment_keys(*, rths: bool, note: bool) -> list[str]:
    return [
        *SEGMENT_HEAD,
        *SEGMENT_METRICS,
        *(['rmse_rths_percent'] if rths else []),
        *(['note'] if note else []),
        *SEGMENT_LATENCY,
        *SEGMENT_COMMAND_NOISE,
    ]


def _status(payload: dict[str, Any]) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(STRING(data=encode_status(payload)), STRING.__msgtype__))


def _loop(step: int, position: float, **fields: float) -> bytes:
    return encode_loop_sample(LoopSample(step=step, position=position, **fields), RATE)


def write_bag(
    path: Path,
    *,
    steps: int = 4096,
    structure: bool = False,
    pacing: str = 'realtime',
    switch_at: int | None = 2048,
    lost: tuple[int, ...] = (),
    duplicated: tuple[int, ...] = (),
    finished: bool = True,
    quiet: int = 0,
    sampling: str | None = None,
) -> Path:
    """A bag as the recorder writes it: band-limited desired, measured 16 steps late.

    Args:
        path: The bag folder to create.
        steps: Steps planned (all run).
        structure: Also record a reference (structure mode, Eq. 19).
        pacing: ``realtime`` or ``lockstep``.
        switch_at: Step at which the compensator changes from ``none`` to ``zpetc``.
        lost: Steps whose measurement never reaches the bag.
        duplicated: Steps whose measurement reaches the bag twice.
        finished: Whether the run's end is recorded (else it looks interrupted).
        quiet: Desired and measured are zero before this step.
        sampling: The run description's sampling convention (``None``: none recorded).

    """
    lag = 16
    spectrum = np.fft.rfft(np.random.default_rng(3).standard_normal(steps + lag))
    spectrum[np.fft.rfftfreq(steps + lag, 1 / RATE) > 20.0] = 0.0
    signal = np.fft.irfft(spectrum, steps + lag)
    signal *= 0.005 / np.max(np.abs(signal))
    desired, measured = signal[lag:], signal[:steps] * 0.97
    desired[:quiet] = 0.0
    measured[:quiet] = 0.0
    reference = desired * 1.02
    bag = BagRecorder(path)
    t0 = 1_700_000_000_000_000_000
    info = {
        'mode': 'structure' if structure else 'tracking',
        'rate_hz': RATE,
        'steps': steps,
        'band_hz': [0.0, 20.0],
        'pacing': pacing,
        'signal': {'source': 'blwn', 'bandwidth_hz': 20.0, 'peak_m': 0.005},
        **({'sampling': sampling} if sampling else {}),
    }
    bag.write(TOPIC_RUN_INFO, t0, _status(info))
    bag.write(TOPIC_RUN_STATE, t0 + 1, _status({'state': 'running', 'step': 0, 'reason': ''}))
    bag.write(TOPIC_COMPENSATOR_STATE, t0 + 2, _status({'type': 'none', 'step': 0}))
    period_ns = int(1e9 / RATE)
    for k in range(steps):
        now = t0 + 1000 + k * period_ns
        if k == switch_at:
            bag.write(TOPIC_COMPENSATOR_STATE, now, _status({'type': 'zpetc', 'step': k}))
        bag.write(TOPIC_DESIRED, now, _loop(k, desired[k]))
        if structure:
            bag.write(TOPIC_REFERENCE, now, _loop(k, reference[k], effort=10.0 * reference[k]))
        bag.write(TOPIC_COMMAND, now + 1000, _loop(k, desired[k]))
        if k in lost:
            continue
        for _ in range(2 if k in duplicated else 1):
            late = now + 300_000 + 7000 * (k % 13)
            bag.write(TOPIC_MEASURED, late, _loop(k, measured[k], effort=5.0 * measured[k]))
    if finished:
        timing = {
            'pacing': pacing,
            'deadline_misses': 2 if pacing == 'realtime' else None,
            'latency_p50_ms': 0.3,
            'latency_p99_ms': 0.35,
            'latency_p999_ms': 0.38,
            'latency_max_ms': 1.2,
            'steps_timed': steps,
        }
        end = {'state': 'finished', 'step': steps, 'reason': '', 'timing': timing}
        bag.write(TOPIC_RUN_STATE, t0 + 2000 + steps * period_ns, _status(end))
    bag.close()
    return path


CASES: dict[str, dict[str, Any]] = {
    'tracking': {},
    'structure': {'structure': True},
    'lockstep_lost': {'pacing': 'lockstep', 'lost': (100, 3000), 'duplicated': (5,)},
    'short': {'steps': 700, 'switch_at': None},
    'interrupted': {'finished': False, 'structure': True, 'switch_at': 1000},
    'quiet': {'quiet': 2048, 'structure': True},
}
"""Bags and, per segment, whether it has the RTHS error and a note (recorded before)."""
SEGMENTS: dict[str, list[tuple[bool, bool]]] = {
    'tracking': [(False, False), (False, False)],
    'structure': [(True, False), (True, False)],
    'lockstep_lost': [(False, True), (False, True)],
    'short': [(False, True)],
    'interrupted': [(True, True), (True, False)],
    'quiet': [(True, True), (True, False)],
}


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('bags')
    return {name: write_bag(root / name, **kw) for name, kw in CASES.items()}


@pytest.fixture(scope='module')
def analyses(bags: dict[str, Path]) -> dict[str, RunAnalysis]:
    return {name: analyze_run(read_run(bag)) for name, bag in bags.items()}


def assert_keys(doc: dict[str, Any], case: str, *, launched: bool = False) -> None:
    assert list(doc) == RUN_KEYS + (LAUNCH_KEYS if launched else [])
    assert list(doc['topics']) == LOOP_TOPIC_NAMES
    for audit in doc['topics'].values():
        assert list(audit) == TOPIC_KEYS
    if case == 'interrupted':
        assert doc['timing'] is None
    else:
        assert list(doc['timing']) == TIMING_KEYS
    assert len(doc['segments']) == len(SEGMENTS[case])
    for seg, (rths, note) in zip(doc['segments'], SEGMENTS[case], strict=True):
        assert list(seg) == segment_keys(rths=rths, note=note)


@pytest.mark.parametrize('case', list(CASES))
def test_analysis_json_has_todays_keys_at_every_level(analyses, case):
    doc = json.loads(json.dumps(analyses[case].as_json()))
    assert_keys(doc, case)
    launched = analyses[case].with_launch(
        fault='', fault_noticed_monotonic_s=12.5, process_exit_codes={'substructure': 0}
    )
    assert_keys(launched.as_json(), case, launched=True)
    # ``rths main`` records only the fault; ``rths analyze`` none of the three
    assert list(analyses[case].with_launch(fault='x').as_json()) == [*RUN_KEYS, 'fault']


def test_rths_analyze_json_has_todays_keys(bags, tmp_path):
    out = tmp_path / 'analysis.json'
    proc = run_rths('analyze', bags['structure'], '--json', out, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert_keys(json.loads(out.read_text()), 'structure')
    assert 'RTHS %' in proc.stdout


def test_json_values_are_the_attributes(analyses):
    for analysis in analyses.values():
        doc = analysis.as_json()
        assert doc['bag'] == str(analysis.bag)
        assert doc['outcome'] == analysis.outcome
        assert doc['rate_hz'] == analysis.rate_hz
        assert doc['steps_planned'] == analysis.steps_planned
        assert doc['steps_run'] == analysis.steps_run
        assert doc['complete'] is analysis.complete
        assert doc['signal'] == dict(analysis.signal)
        for topic, audit in analysis.topics.items():
            assert doc['topics'][topic] == {
                'received': audit.received,
                'lost': audit.lost,
                'duplicated': audit.duplicated,
                'reordered': audit.reordered,
            }
        if analysis.timing is None:
            assert doc['timing'] is None
        else:
            assert doc['timing']['pacing'] == analysis.timing.pacing
            assert doc['timing']['steps_timed'] == analysis.timing.steps_timed
            for key, value in analysis.timing.latency.as_json().items():
                assert doc['timing'][key] == value == getattr(analysis.timing.latency, key)
        for seg, js in zip(analysis.segments, doc['segments'], strict=True):
            assert js['compensator'] == seg.compensator
            assert js['start_step'] == seg.start_step
            assert js['steps'] == seg.steps
            assert js['lost_steps'] == seg.lost_steps
            assert js['duplicated_steps'] == seg.duplicated_steps
            assert js['band_hz'] == list(seg.band_hz)
            m = seg.metrics
            assert js['delay_ms'] == m.delay_ms
            assert js['fitted_delay_ms'] == m.fitted_delay_ms
            assert js['rmse_percent'] == m.rmse_percent
            assert js.get('rmse_rths_percent') == m.rmse_rths_percent
            assert js.get('note', '') == m.note
            for key in ('deadline_misses', 'latency_p50_ms', 'latency_max_ms'):
                assert js[key] == getattr(seg.latency, key)
        assert json.loads(json.dumps(doc)) == doc  # plain JSON types, no nan


def test_segments_audits_and_notes_are_what_the_bags_hold(analyses):
    lost = analyses['lockstep_lost']
    assert [(s.lost_steps, s.duplicated_steps) for s in lost.segments] == [(1, 1), (1, 0)]
    assert all(s.metrics.note == 'steps missing: delay not estimated' for s in lost.segments)
    assert all(s.metrics.delay_ms is None for s in lost.segments)
    assert all(s.latency.deadline_misses is None for s in lost.segments)  # lock-step
    assert lost.topics['/rths/measured'].lost == 2
    # finished with every step run, but not every step in the bag: not complete, and said so
    assert lost.outcome == 'finished'
    assert lost.steps_run == lost.steps_planned
    assert lost.steps_missing == 2
    assert not lost.complete
    assert (
        f'finished, {lost.steps_run}/{lost.steps_run} steps (2 of them missing from the bag)'
        in (format_table(lost))
    )
    structure = analyses['structure']
    assert structure.complete
    assert [s.compensator for s in structure.segments] == ['none', 'zpetc']
    for seg in structure.segments:
        assert 15.0 < seg.metrics.delay_ms < 16.5  # measured lags 16 steps (15.6 ms)
        assert 15.0 < seg.metrics.fitted_delay_ms < 16.5
        assert seg.metrics.rmse_rths_percent is not None
    assert analyses['short'].segments[0].metrics.note == 'too short for a frequency response'
    # Eq. 18 undefined (desired identically zero): nothing else is reported either
    quiet = analyses['quiet'].segments[0].metrics
    assert quiet.note == 'the reference signal is identically zero'
    assert set(quiet.values.values()) == {None}
    assert not analyses['interrupted'].complete
    assert analyses['interrupted'].outcome == 'interrupted'


def test_split_segments_is_the_compensator_changes(bags):
    run = read_run(bags['interrupted'])
    segments = split_segments(run)
    assert [(s.start, s.stop, s.compensator) for s in segments] == [
        (0, 1000, 'none'),
        (1000, 4096, 'zpetc'),
    ]


def test_tracking_metrics_of_an_in_process_record():
    x = np.random.default_rng(1).standard_normal(4096 + 10)
    desired, measured = x[10:], x[:-10]  # measured ten steps late
    m = tracking_metrics(desired, measured, rate_hz=RATE, band_hz=(0.0, 20.0))
    assert list(m.as_json()) == SEGMENT_METRICS
    assert m.delay_ms == pytest.approx(1e4 / RATE, rel=0.02)
    assert m.fitted_delay_ms == pytest.approx(1e4 / RATE, rel=0.02)
    with_ref = tracking_metrics(
        desired, measured, rate_hz=RATE, band_hz=(0.0, 20.0), reference=desired
    )
    assert with_ref.rmse_rths_percent == with_ref.rmse_percent


def _peak_error_m(signals: SegmentSignals) -> float:
    ok = signals.finite
    if not ok.any():
        msg = 'no step recorded'
        raise MetricError(msg)
    return float(np.max(np.abs(signals.measured[ok] - signals.desired[ok])))


PEAK = Metric(
    key='peak_error_m',
    unit='m',
    description='largest absolute tracking error',
    compute=_peak_error_m,
    header='peak mm',
    spec='.3e',
    width=11,
)


@pytest.fixture
def peak_metric():
    register_metric(PEAK)
    try:
        yield PEAK
    finally:
        unregister_metric(PEAK.key)


def test_a_registered_metric_reaches_the_json_and_the_table(bags, peak_metric):
    analysis = analyze_run(read_run(bags['lockstep_lost']))
    for seg, js in zip(analysis.segments, analysis.as_json()['segments'], strict=True):
        keys = list(js)
        assert keys.index('peak_error_m') == keys.index('rmse_percent') + 1  # after the others
        assert js['peak_error_m'] == seg.metrics.value('peak_error_m') > 0
        # computed although the delay was not (steps missing): each metric on its own
        assert js['delay_ms'] is None
    table = format_table(analysis)
    head = next(line for line in table.splitlines() if line.startswith('compensator'))
    assert head.endswith('RTHS %    peak mm')
    row = next(line for line in table.splitlines() if line.startswith('none'))
    assert row.endswith(format(analysis.segments[0].metrics.value('peak_error_m'), '>11.3e'))


def test_unregistering_restores_the_paper_metrics(bags):
    keys = [m.key for m in registered_metrics()]
    assert keys == ['delay_ms', 'fitted_delay_ms', 'rmse_percent', 'rmse_rths_percent']
    register_metric(PEAK)
    assert unregister_metric('peak_error_m') is PEAK
    assert [m.key for m in registered_metrics()] == keys
    with pytest.raises(MetricRegistryError, match='not registered'):
        unregister_metric('peak_error_m')
    with pytest.raises(MetricRegistryError, match='taken'):
        register_metric(replace(PEAK, key='delay_ms'))
    with pytest.raises(MetricRegistryError, match='taken'):
        register_metric(replace(PEAK, key='note'))


def test_report_reads_the_typed_results(analyses):
    analysis = analyses['tracking']
    (line,) = paper_comparison(analysis)  # BLWN 0-20 Hz, Table 4
    assert f'delay {analysis.segments[0].metrics.delay_ms:.1f} ms' in line
    text = markdown_report(
        analysis.with_launch(fault='recorder exited'), config='c.yaml', table='t'
    )
    assert '- outcome: **finished** (recorder exited)' in text
    assert f'- bag: `{analysis.bag}`' in text


def test_a_run_is_reported_in_either_sampling_convention(tmp_path):
    """Measured 16 steps late in a tick record: 15 at the end of the hold, 17 at the tick of an
    end-of-hold (or older) record: one period either way."""
    period_ms = 1e3 / RATE
    tick = read_run(write_bag(tmp_path / 'tick', switch_at=None, sampling='tick'))
    legacy = read_run(write_bag(tmp_path / 'legacy', switch_at=None))
    as_recorded = analyze_run(tick)
    assert (as_recorded.sampling, as_recorded.recorded_sampling) == ('tick', 'tick')
    ends = analyze_run(tick, sampling='end_of_hold')
    assert ends.as_json()['sampling'] == 'end_of_hold'
    assert ends.as_json()['recorded_sampling'] == 'tick'
    delay = as_recorded.segments[0].metrics.delay_ms
    assert delay == pytest.approx(16 * period_ms, abs=0.05)
    assert ends.segments[0].metrics.delay_ms == pytest.approx(delay - period_ms, abs=0.02)
    assert 'sampling end_of_hold (recorded tick)' in format_table(ends)
    old = analyze_run(legacy)  # no sampling in its run description: recorded at the hold's end
    assert old.recorded_sampling == 'end_of_hold'
    at_ticks = analyze_run(legacy, sampling='tick')
    assert at_ticks.segments[0].metrics.delay_ms == pytest.approx(delay + period_ms, abs=0.02)
