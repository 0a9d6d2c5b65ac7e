"""Benchmarks of the loop, printed as figures (``rths bench``, ``make bench``)."""

from __future__ import annotations

import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml

from rths_msgs_py.contract import TOPIC_DESIRED, TOPIC_MEASURED
from rths_msgs_py.runtime.realtime import (
    ProcessHold,
    RealtimeSettings,
    apply_to_thread,
    settle_process,
    wait_until,
)
from rths_substructure.analysis.run import analyze_run
from rths_substructure.bench.stalls import CpuStalls, measure_stalls, print_stalls
from rths_substructure.experiment.config import Experiment, load_experiment
from rths_substructure.graph.launch import run_experiment
from rths_substructure.parameters import SignalPlan
from rths_substructure.recording.recorded_run import read_run


def bag_span_s(bag: Path) -> float:
    """Wall time from the first desired to the last measured message, from the log times."""
    from rosbags.highlevel import AnyReader

    from rths_substructure.recording.bag import TYPESTORE

    first = last = None
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        conns = [c for c in reader.connections if c.topic in (TOPIC_DESIRED, TOPIC_MEASURED)]
        for conn, stamp, _ in reader.messages(connections=conns):
            if conn.topic == TOPIC_DESIRED and first is None:
                first = stamp
            if conn.topic == TOPIC_MEASURED:
                last = stamp
    if first is None or last is None:
        msg = f'{bag}: no loop messages'
        raise RuntimeError(msg)
    return (last - first) / 1e9


def bench_throughput(*, steps: int, domain_id: int | None = None) -> dict[str, float]:
    """Lock-step throughput in one process and through DDS, composed and as processes.

    Steps per second over the bag's span (first desired to last measurement), as a ratio to
    real time at the loop's 1024 Hz.
    """
    rate = 1024.0
    figures: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix='rths-bench-') as tmp:
        config = Path(tmp) / 'bench.yaml'
        config.write_text(
            yaml.safe_dump(
                {
                    '/**': {'ros__parameters': {'loop_rate_hz': rate}},
                    'substructure': {
                        'ros__parameters': {
                            'signal': {
                                'source': 'blwn',
                                'bandwidth_hz': 20.0,
                                'peak_m': 0.00508,
                                'duration_s': steps / rate,
                                'seed': 7,
                            }
                        }
                    },
                }
            )
        )
        experiment = load_experiment(config)
        start = time.perf_counter()
        record = experiment.run_in_process()
        figures['in_process'] = record.steps / (time.perf_counter() - start)
        for path in ('composed', 'processes'):
            bag = _run_through_graph(
                experiment, Path(tmp) / path, path=path, domain_id=domain_id, label='throughput'
            )
            figures[path] = steps / bag_span_s(bag)
    labels = {
        'in_process': 'in-process (same cores)',
        'composed': 'DDS, 3 nodes composed + recorder',
        'processes': 'DDS, 3 node processes + recorder',
    }
    print(f'lock-step loop throughput, {steps} steps (compensator none, Model #1):')
    print(f'  {"path":<36}{"steps/s":>10}{"x real time @1024 Hz":>24}{"/ in process":>14}')
    for path, label in labels.items():
        print(
            f'  {label:<36}{figures[path]:>10.0f}{figures[path] / rate:>24.2f}'
            f'{figures[path] / figures["in_process"]:>14.3f}'
        )
    print(f'  composed / processes: {figures["composed"] / figures["processes"]:.2f}')
    return {f'{path}_steps_per_s': value for path, value in figures.items()}


def bench_identify(
    *, duration_s: float = 20.0, validation_sets: int = 72, model_out: str | None = None
) -> dict[str, float]:
    """Identification of Model #2 from the campaign of ``config/identify_model2.yaml``.

    The campaign's 10 identification and 72 validation tests of 20 s (1 um sensor noise),
    identified twice: as the main job does it (``rths identify``: the file's orders 1..8,
    Steiglitz-McBride, BIC on the simulation error), on all the cores and on one thread, and as
    the paper does (841 ARX models, orders 1..29; ``model_out`` gets that model, for
    ``rths bench sweep``). Beside each, measured in the same run: one least-squares solve of
    the largest order (``numpy.linalg.lstsq`` on all the stacked regressors), and the naive
    way: ``numpy.linalg.lstsq`` per model (and per Steiglitz-McBride iteration, each record
    filtered on its own) for the fits and one ``scipy.signal.lfilter`` simulation per model
    and validation set for the scores, timed on a spread of the models (and 4 sets) and scaled
    to all of them.
    """
    import os
    from dataclasses import replace

    from scipy.signal import lfilter

    from rths_compensator.identification.arx_fit import (
        identify,
        naive_fit_all,
        naive_steiglitz_mcbride,
        regressors,
        write_model,
    )
    from rths_msgs_py.models.arx import ArxModel
    from rths_substructure.studies.characterisation import campaign_of, run_in_process

    config = Path(__file__).resolve().parents[4] / 'config' / 'identify_model2.yaml'
    experiment = load_experiment(config)
    campaign = replace(
        campaign_of(experiment), duration_s=duration_s, validation_sets=validation_sets
    )
    data = run_in_process(experiment, campaign)
    est, val = data.estimation, data.validation

    def one_lstsq(max_na: int, max_nb: int) -> float:
        stacked = np.vstack([regressors(r.u, r.y, max_na=max_na, max_nb=max_nb) for r in est])
        start = time.perf_counter()
        np.linalg.lstsq(stacked[:, :-1], stacked[:, -1], rcond=None)
        return time.perf_counter() - start

    def naive_scores(models: dict[tuple[int, int], ArxModel], total: int) -> float:
        """``lfilter`` per model on 4 validation sets, scaled to ``total`` models and all sets."""
        start = time.perf_counter()
        for rec in val[:4]:
            for m in models.values():
                np.mean((rec.y - lfilter(m.b, m.a, rec.u)) ** 2)
        return (time.perf_counter() - start) * total / len(models) * len(val) / 4

    print(
        f'identification: {len(est)} identification and {len(val)} validation tests of '
        f'{duration_s:g} s, {len(os.sched_getaffinity(0))} cores:'
    )
    figures: dict[str, float] = {}
    # The main job's identification, then the paper's.
    cases: tuple[tuple[str, dict[str, Any], str], ...] = (
        (
            f'main job: {campaign.max_na * campaign.max_nb} models, orders 1..{campaign.max_na}, '
            f'{campaign.estimator}',
            {
                'max_na': campaign.max_na,
                'max_nb': campaign.max_nb,
                'criterion': campaign.criterion,
                'estimator': campaign.estimator,
            },
            'main_',
        ),
        ('paper: 841 ARX models, orders 1..29', {'max_na': 29, 'max_nb': 29}, ''),
    )
    for title, settings, prefix in cases:
        start = time.perf_counter()
        result = identify(est, val, **settings)
        fast = time.perf_counter() - start
        refined = settings.get('estimator') == 'steiglitz_mcbride'
        if refined:  # the refinements run on threads: once more on one
            start = time.perf_counter()
            identify(est, val, **settings, workers=1)
            one_thread = time.perf_counter() - start
        max_na, max_nb = settings['max_na'], settings['max_nb']
        spread = sorted(result.models)[:: 7 if max_na < 10 else 8]  # across both orders
        start = time.perf_counter()
        naive = naive_fit_all(est, orders=spread, max_na=max_na, max_nb=max_nb)
        if refined:
            naive = {k: naive_steiglitz_mcbride(est, m) for k, m in naive.items()}
        naive_fit = (time.perf_counter() - start) * len(result.models) / len(spread)
        naive_s = naive_fit + naive_scores(naive, len(result.models))
        lstsq = one_lstsq(max_na, max_nb)
        print(f'  {title}:')
        print(f'    {"rths":<36}{fast:8.1f} s = {fast / lstsq:.0f} lstsq')
        if refined:
            print(f'    {"rths on one thread":<36}{one_thread:8.1f} s')
            figures[f'{prefix}one_thread_s'] = one_thread
        print(f'    {f"one lstsq of ({max_na}, {max_nb})":<36}{lstsq:8.2f} s')
        print(
            f'    {"naive lstsq + lfilter per model":<36}{naive_s:8.1f} s (fits {naive_fit:.1f} s '
            f'+ scores {naive_s - naive_fit:.1f} s, from {len(spread)} models)'
        )
        print(f'    speed-up: {naive_s / fast:.1f}x; identified (na, nb) = {result.best}')
        figures |= {
            f'{prefix}identify_s': fast,
            f'{prefix}lstsq_s': lstsq,
            f'{prefix}naive_s': naive_s,
        }
    if model_out:
        write_model(Path(model_out), result.model)  # the paper's
    return figures


def bench_filter(*, steps: int = 20000) -> dict[int, tuple[float, float, float]]:
    """Per-step cost of the compensator against ``lfilter`` per sample.

    The filter has the FIR compensator's shape: ``n`` taps times an 18th-degree ``A*`` over a
    4th-degree ``B+*`` (the identified Model #2). Timed: the streaming filter alone, the step
    the node runs (``SwitchingCompensator.step``: the filter, the switch check, the blend and
    the warm-start history), and ``lfilter`` called once per sample with its state carried
    (``zi``), which is what a node would do without a streaming filter. Returns
    ``{n: (filter, node step, lfilter)}`` in us per step.
    """
    from scipy.signal import lfilter

    from rths_compensator.design.compensator_design import CompensatorDesign
    from rths_compensator.runtime.filters import StreamingFilter
    from rths_compensator.runtime.switching import SwitchingCompensator

    rng = np.random.default_rng(0)
    poles = np.r_[
        0.9 * np.exp(1j * np.array([0.2, -0.2])), 0.8 * np.exp(1j * np.array([0.5, -0.5]))
    ]
    den = np.real(np.poly(poles))
    x = rng.standard_normal(steps) * 1e-3
    results = {}

    def per_step(step: Callable[[float], object]) -> float:
        start = time.perf_counter()
        for v in x:
            step(float(v))
        return (time.perf_counter() - start) / steps * 1e6

    print(f'compensator step cost, {steps} steps (us per step):')
    print(
        f'  {"n":>5}{"taps":>7}{"StreamingFilter":>17}{"node step":>11}'
        f'{"lfilter per sample":>20}{"lfilter / node":>16}'
    )
    for n in (25, 50, 100, 200, 300, 400):
        num = rng.standard_normal(n + 18)
        ours = per_step(StreamingFilter(num, den).step)
        design = CompensatorDesign(type='fir', rate_hz=1024.0, num=num, den=den)
        node = per_step(SwitchingCompensator(design, history_steps=4096, blend_steps=102).step)
        zi = np.zeros(max(num.size, den.size) - 1)
        sample = np.zeros(1)
        start = time.perf_counter()
        for v in x:
            sample[0] = v
            _, zi = lfilter(num, den, sample, zi=zi)
        theirs = (time.perf_counter() - start) / steps * 1e6
        results[n] = (ours, node, theirs)
        print(
            f'  {n:>5}{num.size:>7}{ours:>17.2f}{node:>11.2f}{theirs:>20.2f}{theirs / node:>16.2f}'
        )
    return results


def bench_design(model_file: Path, *, repeats: int = 3) -> dict[str, float]:
    """The main job's two FIR designs on ``model_file``, timed in the same run.

    LS, n = 200, fc = 32 Hz, unbounded and with ``max_gain`` 1000, at the main job's tolerance
    (0.005) and at the default one. Each design is built as ``rths design`` builds it (the
    model read, the convex solves, the checks and predictions on the model), ``repeats``
    times; the fastest is printed with the seconds of its final solve (the bounded design's
    bound check and tolerance search come before), and the bounded design's time as a multiple
    of the unbounded one's.
    """
    from rths_compensator.registry import CompensatorSpec, build_design

    figures: dict[str, float] = {}
    print(f'FIR designs on {model_file.name} (LS, n = 200, fc = 32 Hz, best of {repeats}):')
    print(
        f'  {"epsilon":>8}{"max_gain":>10}{"design s":>10}{"final solve s":>15}'
        f'{"epsilon reached":>17}'
    )
    for epsilon in (0.005, 0.05):
        seconds = {}
        for max_gain in (0.0, 1000.0):
            spec = CompensatorSpec.of(
                'fir',
                model_file=str(model_file),
                scheme='ls',
                n_taps=200,
                fc_hz=32.0,
                epsilon=epsilon,
                max_gain=max_gain,
            )
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                design = build_design(spec, rate_hz=1024.0)
                times.append(time.perf_counter() - start)
            seconds[max_gain] = min(times)
            optimisation = design.report['optimisation']
            reached = optimisation.get('epsilon_reached', epsilon)
            print(
                f'  {epsilon:>8g}{max_gain or "none":>10}{seconds[max_gain]:>10.2f}'
                f'{optimisation["solve_time_s"]:>15.2f}{reached:>17.5g}'
            )
            figures[f'design_eps{epsilon:g}_gain{max_gain:g}_s'] = seconds[max_gain]
        ratio = seconds[1000.0] / seconds[0.0]
        print(f'    bounded / unbounded at epsilon {epsilon:g}: {ratio:.1f}')
    return figures


def bench_sweep(model_file: Path) -> dict[str, float]:
    """The main job's FIR designs, the 72 of the study, the whole study, and SLSQP on three.

    :func:`bench_design` first; then the 72 FIR designs of ``rths sweep`` in two processes,
    the whole study, and the convex design against SLSQP on three problems.
    """
    from rths_compensator.design.fir_problem import (
        DEFAULT_EPSILON,
        FirProblem,
        design_convex,
        design_slsqp,
    )
    from rths_compensator.identification.arx_fit import read_model
    from rths_substructure.studies.executor import LocalExecutor
    from rths_substructure.studies.sweep import design_all, run_sweep, specs, write_study

    figures = bench_design(model_file)
    fir_jobs = [
        (label, spec)
        for label, spec in specs(model_file, epsilon=DEFAULT_EPSILON)
        if spec.type == 'fir'
    ]
    start = time.perf_counter()
    designs = design_all(fir_jobs, rate_hz=1024.0, executor=LocalExecutor(workers=2))
    refused = sum(1 for design, _, _ in designs.values() if design is None)
    total = time.perf_counter() - start
    print(
        f'FIR study: 72 designs ({model_file.name}, 2 processes) in {total:.1f} s, '
        f'{refused} refused'
    )
    with tempfile.TemporaryDirectory(prefix='rths-bench-sweep-') as tmp:
        start = time.perf_counter()
        rows = run_sweep(model_file, executor=LocalExecutor(workers=2))
        write_study(rows, model_file, Path(tmp))
        whole = time.perf_counter() - start
    print(
        f'whole study (rths sweep: {len(rows)} compensators designed, each evaluated under '
        f'3 BLWN bands on the model and on the true plant, tables and figures): {whole:.1f} s '
        '(target: 60 s)'
    )
    _, b_minus = read_model(model_file).split_zeros()
    print(
        'The convex design against SLSQP from NPZ-Ignore (pointwise: the same problem; '
        'literal: Eqs. 12-14):'
    )
    print(
        f'  {"design":<20}{"solver":<20}{"time s":>8}{"objective":>13}{"Eq.13 mag":>11}'
        f'{"Eq.14 ph":>10}{"max|T-1|":>10}  status'
    )
    for scheme, n, fc in (('ls', 50, 32.0), ('wls', 100, 64.0), ('mm', 50, 32.0)):
        problem = FirProblem(
            b_minus=b_minus,
            rate_hz=1024.0,
            n_taps=n,
            fc_hz=fc,
            scheme=scheme,
            epsilon=DEFAULT_EPSILON,
        )
        for solution in (
            design_convex(problem),
            design_slsqp(problem, formulation='pointwise'),
            design_slsqp(problem, formulation='literal'),
        ):
            r = solution.residuals
            print(
                f'  {f"{scheme} n={n} fc={fc:g}":<20}{solution.solver:<20}'
                f'{solution.solve_time_s:>8.2f}{solution.objective:>13.6g}'
                f'{r["eq13_passband_magnitude"]:>11.4g}{r["eq14_passband_phase"]:>10.4g}'
                f'{r["max_passband_error"]:>10.4g}  {solution.status[:48]}'
            )
    return figures | {'sweep_designs_s': total, 'sweep_whole_s': whole}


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


def _log_tails(out_dir: Path, lines: int = 30) -> str:
    """The last lines of each node's log of a failed run (its folder goes with the bench's)."""
    return ''.join(
        f'\n--- {log.name}\n' + '\n'.join(log.read_text(errors='replace').splitlines()[-lines:])
        for log in sorted((out_dir / 'logs').glob('*.log'))
    )


def _run_through_graph(
    experiment: Experiment, out_dir: Path, *, path: str, domain_id: int | None, label: str
) -> Path:
    """Run ``experiment`` composed or as processes (``path``); its bag, or raise with the logs."""
    result = run_experiment(
        experiment,
        out_dir,
        domain_id=domain_id,
        compose=path == 'composed',
        say=lambda _: None,
    )
    if not result.ok:
        why = result.fault or f'substructure code {result.substructure_code}'
        msg = f'bench {label} ({path}): {why}{_log_tails(result.out_dir)}'
        raise RuntimeError(msg)
    return result.bag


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
                    bag = _run_through_graph(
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


def bench_vrths(
    *, config_dir: Path, data_dir: Path, work: Path | None = None, graph: bool = True
) -> dict[str, float]:
    """One nominal trial of the vRTHS benchmark (case 1, El Centro, the sample controller).

    Timed in process and, with ``graph``, through the node graph (lock-step, loop nodes
    composed; the run folder under ``work``). The figure is the ratio of the record's length to
    the wall time of the trial (above 1: faster than real time). Returns the seconds of each
    and their ratios.
    """
    import tempfile

    from rths_compensator.registry import CompensatorSpec
    from rths_substructure.studies.vrths import (
        RATE_HZ,
        TrialSpec,
        design_for,
        run_trial,
        run_trial_graph,
    )

    spec = CompensatorSpec.of('sample')
    design = design_for('sample', spec)
    start = time.perf_counter()
    result = run_trial(TrialSpec(case=1), design=design, config_dir=config_dir, data_dir=data_dir)
    seconds = time.perf_counter() - start
    record_s = result.steps / RATE_HZ
    print(f'vRTHS benchmark, one trial at {RATE_HZ:g} Hz ({result.steps} steps, {record_s:.1f} s):')
    print(f'  in process: {seconds:.2f} s, {record_s / seconds:.2f} x real time')
    out = {'trial_s': seconds, 'record_s': record_s, 'x_real_time': record_s / seconds}
    if not graph:
        return out
    with tempfile.TemporaryDirectory() as tmp:
        folder = (work or Path(tmp)) / 'vrths_graph_trial'
        start = time.perf_counter()
        through = run_trial_graph(
            TrialSpec(case=1),
            compensator=spec,
            config_dir=config_dir,
            data_dir=data_dir,
            out_dir=folder,
        )
        graph_s = time.perf_counter() - start
    same = (
        through.criteria is not None
        and result.criteria is not None
        and through.criteria.as_json() == result.criteria.as_json()
    )
    print(
        f'  through the node graph (lock-step, composed, with start-up): {graph_s:.2f} s, '
        f'{record_s / graph_s:.2f} x real time, {seconds and graph_s / seconds:.1f} x the '
        f'in-process trial; J1-J9 {"equal" if same else "DIFFER"}'
    )
    return out | {'graph_s': graph_s, 'graph_x_real_time': record_s / graph_s}


def _peak_of(argv: list[str], what: str) -> tuple[float, str]:
    """Peak resident memory (MB) of ``argv`` in a process of its own, and what it printed."""
    import os
    import subprocess

    with tempfile.TemporaryFile() as errors, tempfile.TemporaryFile() as output:
        proc = subprocess.Popen(argv, stdout=output, stderr=errors)  # noqa: S603 - our own
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            errors.seek(0)
            msg = f'{what} failed: {errors.read().decode(errors="replace")}'
            raise RuntimeError(msg)
        output.seek(0)
        return usage.ru_maxrss / 1024, output.read().decode()


def _analysis_peak_mb(bag: Path) -> float:
    """Peak resident memory (MB) of ``rths analyze BAG`` in a process of its own."""
    import sys

    argv = [sys.executable, '-m', 'rths_substructure.cli.main', 'analyze', str(bag)]
    return _peak_of(argv, f'rths analyze {bag}')[0]


_PLAN_SCRIPTS = {
    'launcher': """
import sys, time
from pathlib import Path
t = time.perf_counter()
from rths_substructure.experiment.config import load_experiment
from rths_substructure.graph.launch import write_run_config
experiment = load_experiment(Path(sys.argv[1]))
write_run_config(experiment, Path(sys.argv[2]))
print(time.perf_counter() - t)
""",
    'substructure node': """
import sys, time
from pathlib import Path
t = time.perf_counter()
from rths_substructure.experiment.config import load_experiment
from rths_substructure.dynamics.signals import SamplePlayer
from rths_substructure.parameters import plan_test
values = load_experiment(Path(sys.argv[2])).parameters['substructure']
player = SamplePlayer(plan_test(values).source)
player(0)
print(time.perf_counter() - t)
""",
    'whole record (before)': """
import sys, time
from pathlib import Path
t = time.perf_counter()
import numpy as np
from rths_substructure.dynamics.signals import band_limited_record, fade_window
from rths_substructure.experiment.config import load_experiment
given = load_experiment(Path(sys.argv[1])).parameters['substructure']
rate = 1024.0
n = round(given['signal.duration_s'] * rate)
x = band_limited_record(
    n, rate_hz=rate, bandwidth_hz=given['signal.bandwidth_hz'], peak=given['signal.peak_m'],
    rng=np.random.default_rng(given['signal.seed']), fade=fade_window(n, round(0.5 * rate)),
)
velocity = np.max(np.abs(np.diff(np.r_[np.zeros(10), x], 10)))
print(time.perf_counter() - t)
""",
}
"""What happens before a long test's first step: the launcher (its experiment checked, its
command limits derived, its run's parameters written) and the substructure node (its plan
and first block of samples); against them the same noise held whole as one record, as every
BLWN was before long ones were streamed."""


def bench_plan(*, hours: float = 24.0) -> dict[str, tuple[float, float]]:
    """Seconds and peak memory before a long BLWN test starts, against holding it whole.

    The test is ``config/tracking_blwn.yaml`` lengthened to ``hours``; each stage runs in a
    process of its own (its peak from the kernel's ``wait4``), from a cold interpreter.
    """
    import sys

    base = yaml.safe_load(Path('config/tracking_blwn.yaml').read_text())
    base['substructure']['ros__parameters']['signal']['duration_s'] = 3600.0 * hours
    figures: dict[str, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory() as scratch:
        config = Path(scratch) / 'long.yaml'
        config.write_text(yaml.safe_dump(base))
        run_config = Path(scratch) / 'config.yaml'
        for name, script in _PLAN_SCRIPTS.items():
            argv = [sys.executable, '-c', script, str(config), str(run_config)]
            peak, printed = _peak_of(argv, f'bench plan ({name})')
            figures[name] = (float(printed.split()[-1]), peak)
    print(f'before the first step of {hours:g} h of BLWN at 1024 Hz (a process each, cold):')
    print(f'  {"stage":<26}{"seconds":>9}{"peak MB":>9}')
    for name, (seconds, peak) in figures.items():
        print(f'  {name:<26}{seconds:>9.1f}{peak:>9.0f}')
    return figures


def bench_memory(
    *,
    minutes: tuple[float, float] = (1.0, 10.0),
    out_dir: Path | str = 'runs/bench/memory',
    domain_id: int | None = None,
) -> dict[str, dict[str, float]]:
    """Peak memory of every process of a short and a long run (and of their analyses).

    The run is ``config/tracking_blwn.yaml`` (BLWN 0-20 Hz at 1024 Hz, lock-step, separate
    processes) lengthened to each duration, in ``out_dir/<N>min``; the launcher reaps each node
    with ``wait4`` (its exact peak) and samples the nodes' own children (the compensator's
    design worker).
    """
    import shutil

    if minutes[1] <= minutes[0]:
        msg = f'bench memory: the long test must be longer than the short one, got {minutes}'
        raise ValueError(msg)
    base = yaml.safe_load(Path('config/tracking_blwn.yaml').read_text())
    peaks: dict[str, dict[str, float]] = {}
    folder = Path(out_dir)
    for duration in minutes:
        tree = yaml.safe_load(yaml.safe_dump(base))
        tree['substructure']['ros__parameters']['signal']['duration_s'] = 60.0 * duration
        out = folder / f'{duration:g}min'
        shutil.rmtree(out, ignore_errors=True)  # the previous benchmark's run
        out.mkdir(parents=True)
        config = out / 'experiment.yaml'
        config.write_text(yaml.safe_dump(tree))
        start = time.perf_counter()
        result = run_experiment(
            load_experiment(config), out, domain_id=domain_id, say=lambda _: None
        )
        if not result.ok:
            msg = (
                f'memory benchmark run failed: {result.fault or result.substructure_code} '
                f'(logs in {out / "logs"})'
            )
            raise RuntimeError(msg)
        took = time.perf_counter() - start
        peaks[f'{duration:g}'] = {
            **result.peak_memory_mb,
            'rths analyze': _analysis_peak_mb(result.bag),
        }
        print(f'  {duration:g} min of BLWN at 1024 Hz, lock-step: ran in {took:.0f} s ({out})')
    short, long = (f'{m:g}' for m in minutes)
    extra = minutes[1] - minutes[0]
    print(f'peak resident memory (MB), {short} min against {long} min of the same test:')
    print(f'  {"process":<24}{short + " min":>10}{long + " min":>10}{"ratio":>8}{"MB/min":>9}')
    for name in sorted(set(peaks[short]) | set(peaks[long])):
        a, b = peaks[short].get(name, float('nan')), peaks[long].get(name, float('nan'))
        print(f'  {name:<24}{a:>10.1f}{b:>10.1f}{b / a:>8.2f}{(b - a) / extra:>9.2f}')
    return peaks


def bench_main(*, domain_id: int | None = None) -> list[dict[str, float | str]]:
    """The main job (``rths main``) in a scratch folder: each stage beside the test it simulates.

    A stage that simulates (the characterisation's tests, the RTHS runs) is printed with the
    seconds of test it covered and their ratio to its wall time; the whole job beside the sum.
    """
    from rths_substructure.studies.main_job import run_main_job

    with tempfile.TemporaryDirectory(prefix='rths-bench-main-') as tmp:
        result = run_main_job(
            Path('config'), Path(tmp) / 'main', domain_id=domain_id, say=lambda _: None
        )
    simulated = sum(stage.simulated_s for stage in result.stages)
    print('main job (rths main), each stage:')
    print(f'  {"stage":<58}{"wall s":>8}{"test s":>9}{"x real time":>13}')
    for stage in result.stages:
        ratio = f'{stage.simulated_s / stage.seconds:>13.1f}' if stage.simulated_s else ''
        test = f'{stage.simulated_s:>9.1f}' if stage.simulated_s else f'{"":>9}'
        print(f'  {stage.name:<58}{stage.seconds:>8.1f}{test}{ratio}')
    print(
        f'  {"the whole job":<58}{result.seconds:>8.1f}{simulated:>9.1f}'
        f'{simulated / result.seconds:>13.1f}'
    )
    if not result.complete:
        print('  (a run did not complete: see its analysis)')
    return [
        {'stage': s.name, 'seconds': s.seconds, 'simulated_s': s.simulated_s} for s in result.stages
    ]
