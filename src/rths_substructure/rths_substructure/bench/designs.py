"""``rths bench sweep``: the FIR designs (the bounded one beside the unbounded) and the sweep."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path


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
    from rths_compensator.identification.model_files import read_model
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
