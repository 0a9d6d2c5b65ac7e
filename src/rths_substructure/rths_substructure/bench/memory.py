"""``rths bench memory`` and ``rths bench plan``: peak memory of long tests and their plans."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import yaml

from rths_substructure.experiment.config import load_experiment
from rths_substructure.graph.launch import run_experiment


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
from rths_substructure.plans import plan_test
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
