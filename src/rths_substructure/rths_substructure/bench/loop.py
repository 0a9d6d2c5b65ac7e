"""``rths bench loop``: real-time pacing, each path beside the machine's floor at its rate."""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import yaml

from rths_msgs_py.runtime.process_settings import settle_process
from rths_msgs_py.runtime.realtime import ProcessHold, RealtimeSettings, apply_to_thread, wait_until
from rths_substructure.analysis.run import analyze_run
from rths_substructure.bench.graph_run import run_through_graph
from rths_substructure.bench.stalls import CpuStalls, measure_stalls, print_stalls
from rths_substructure.experiment.config import load_experiment
from rths_substructure.plans import SignalPlan
from rths_substructure.recording.recorded_run import read_run

LOOP_RATES_HZ = (1024.0, 2048.0, 4096.0)

LOOP_SCHEDULING: dict[str, RealtimeSettings] = {
    'default': RealtimeSettings(),
    'realtime': RealtimeSettings(scheduling='fifo', lock_memory=True, cpu_latency_us=0),
}
"""The two ways ``rths bench loop`` schedules every loop (its no-work floor included): a normal
process, and the real-time settings of ``config/tracking_blwn_realtime.yaml``."""


def _on_a_thread(
    settings: RealtimeSettings, work: Callable[..., dict[str, object]], *args: object
) -> dict[str, object]:
    """``work(*args)`` on a new thread scheduled as ``settings`` ask (memory locked meanwhile)."""
    out: list[dict[str, object]] = []
    hold = ProcessHold.take(settings)
    for why in hold.refused:
        print(f'  not in force: {why}', flush=True)
    try:

        def body() -> None:
            apply_to_thread(settings)
            out.append(work(*args))

        thread = threading.Thread(target=body, name='rths-bench-loop')
        thread.start()
        thread.join()
    finally:
        hold.release(unlock_memory_too=True)
    return out[0]


def _paced_in_process(experiment: object, rate_hz: float) -> dict[str, object]:
    """The same loop in one process, paced by the wall clock like ``pacing: realtime``."""
    from rths_actuator_sim.parameters import build_simulator
    from rths_compensator.runtime.compensator import Compensator
    from rths_substructure.timing import LoopTiming

    exp = experiment
    desired = exp.plan.desired  # type: ignore[attr-defined]
    compensator = Compensator(exp.compensator)  # type: ignore[attr-defined]
    actuator = build_simulator(exp.parameters['actuator_sim'])  # type: ignore[attr-defined]
    timing = LoopTiming(rate_hz=rate_hz)
    settle_process()
    for k, x in enumerate(desired):
        if timing.start is not None:
            wait_until(timing.due(k))
        timing.sent_at(k, time.monotonic())
        actuator.step(compensator.step(float(x)))
        timing.received_at(k, time.monotonic())
    return timing.summary()


def machine_floor(steps: int, rate_hz: float) -> dict[str, object]:
    """The same pacing with no work at all: what this machine's scheduling alone costs.

    A step's "latency" is how late the thread woke for it; a wake-up more than a period late
    would have missed the step's deadline whatever the loop did.
    """
    from rths_substructure.timing import LoopTiming

    timing = LoopTiming(rate_hz=rate_hz)
    settle_process()
    now = time.monotonic()
    timing.sent_at(0, now)
    timing.received_at(0, now)
    for k in range(1, steps):
        wait_until(timing.due(k))
        timing.sent_at(k, timing.due(k))
        timing.received_at(k, time.monotonic())
    return timing.summary()


LOOP_PATHS = {
    'floor': 'no work',
    'in_process': 'in process',
    'composed': 'DDS, 1+1',
    'processes': 'DDS, 3+1',
}
"""The loop's paths in ``rths bench loop``: the machine floor, the pacing alone with no work (a
wake-up's lateness as its latency); the loop in one process without DDS; the three nodes
composed in one process (``rths run --compose``) and the recorder's; three node processes and
the recorder's."""


def _loop_config(path: Path, rate: float, seconds: float, settings: RealtimeSettings) -> Path:
    """The standard BLWN test in real-time pacing at ``rate``, every loop node scheduled so."""
    shared: dict[str, object] = {'loop_rate_hz': rate}
    if not settings.is_default:
        shared['realtime'] = {
            'scheduling': settings.scheduling,
            'priority': settings.priority,
            'lock_memory': settings.lock_memory,
            'cpus': ','.join(map(str, settings.cpus)),
            'dds_threads': settings.dds_threads,
            'cpu_latency_us': settings.cpu_latency_us,
        }
    substructure = {
        'pacing': 'realtime',
        'realtime': {'max_consecutive_misses': 10**9},
        'signal': {
            'source': 'blwn',
            'bandwidth_hz': 20.0,
            'peak_m': 0.00508,
            'duration_s': seconds,
            'seed': 7,
        },
    }
    path.write_text(
        yaml.safe_dump(
            {
                '/**': {'ros__parameters': shared},
                'substructure': {'ros__parameters': substructure},
            }
        )
    )
    return path


def bench_loop(*, seconds: float = 20.0, domain_id: int | None = None) -> list[dict[str, object]]:
    """The three-node loop in real-time pacing at 1024, 2048 and 4096 Hz, each beside its floor.

    For each rate and each scheduling of :data:`LOOP_SCHEDULING` it runs ``seconds`` of the
    standard BLWN test (its steps; the run takes longer when the loop cannot keep the pace: a
    late step delays the next one) in the ways of :data:`LOOP_PATHS`, the no-work floor first,
    so that each loop's late steps are printed as a ratio to the floor of the same scheduling
    measured minutes before it. First, for each scheduling, ``seconds`` of a spinning thread on
    each CPU (:func:`~rths_substructure.bench.stalls.measure_stalls`): how much of the CPUs the
    machine itself takes away, which a step crossing both CPUs meets on the way.
    """
    rows: list[dict[str, object]] = []
    stalls: dict[str, list[CpuStalls]] = {}
    for name, settings in LOOP_SCHEDULING.items():
        start = time.perf_counter()
        stalls[name] = measure_stalls(seconds=seconds, settings=settings)
        print(f'  CPU stalls {name} done in {time.perf_counter() - start:.0f} s', flush=True)
    with tempfile.TemporaryDirectory(prefix='rths-bench-loop-') as tmp:
        for rate in LOOP_RATES_HZ:
            for name, settings in LOOP_SCHEDULING.items():
                start = time.perf_counter()
                config = _loop_config(Path(tmp) / f'{name}{rate:g}.yaml', rate, seconds, settings)
                experiment = load_experiment(config)
                steps = cast(SignalPlan, experiment.plan).desired.size
                row: dict[str, object] = {'rate_hz': rate, 'scheduling': name, 'steps': steps}
                row['stalls'] = [cpu.as_json() for cpu in stalls[name]]
                row['floor'] = _on_a_thread(settings, machine_floor, steps, rate)
                row['in_process'] = _on_a_thread(settings, _paced_in_process, experiment, rate)
                for path in ('composed', 'processes'):
                    bag = run_through_graph(
                        experiment,
                        Path(tmp) / f'{name}{path}{rate:g}',
                        path=path,
                        domain_id=domain_id,
                        label=f'loop at {rate:g} Hz',
                    )
                    analysis = analyze_run(read_run(bag))
                    timing = analysis.timing
                    row[path] = {} if timing is None else timing.as_json()
                    row[f'{path}_realtime'] = dict(analysis.realtime)
                rows.append(row)
                took = time.perf_counter() - start
                print(f'  {rate:g} Hz {name} done in {took:.0f} s', flush=True)
    for name, measured in stalls.items():
        print_stalls(measured, scheduling=name)
    print_loop_table(rows, seconds=seconds)
    return rows


def print_loop_table(rows: Sequence[Mapping[str, Any]], *, seconds: float) -> None:
    """The table of :func:`bench_loop`: each path's late steps beside its own floor's."""
    print(f'loop latency in real-time pacing, {seconds:g} s of BLWN per row (p = percentile):')
    head = f'  {"rate":>6} {"scheduling":<10} {"path":<12}{"p50 ms":>9}{"p99 ms":>9}'
    print(head + f'{"p99.9 ms":>10}{"max ms":>9}{"late":>9}{"on time %":>11}{"x floor":>9}')
    for row in rows:
        floor_late = row['floor'].get('deadline_misses') or 0
        for path, label in LOOP_PATHS.items():
            t = row[path]

            def ms(key: str, t: dict[str, Any] = t) -> str:
                value = t.get(key)
                return '-' if value is None else f'{value:.3f}'

            late = t.get('deadline_misses')
            steps = int(row['steps'])
            on_time = '-' if late is None else f'{100 * (1 - late / steps):.2f}'
            ratio = '-' if late is None else f'{late / max(floor_late, 1):.1f}'
            print(
                f'  {row["rate_hz"]:>6g} {row["scheduling"]:<10} {label:<12}'
                f'{ms("latency_p50_ms"):>9}{ms("latency_p99_ms"):>9}{ms("latency_p999_ms"):>10}'
                f'{ms("latency_max_ms"):>9}{"-" if late is None else late:>9}{on_time:>11}'
                f'{ratio:>9}'
            )
    print("  x floor: late steps over the no-work floor's, same rate and scheduling (at least 1)")
