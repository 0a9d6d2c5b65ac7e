"""``rths benchmark vrths``: the vRTHS benchmark control problem, its arguments and its output."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.options import add_executor_options, executor_of


def parse_compensator(text: str) -> tuple[str, Any]:
    """``TYPE[:name=value,...]`` (values typed by the type's parameters) or a design file.

    Returns:
        The label and the :class:`~rths_compensator.registry.CompensatorSpec`.

    Raises:
        CompensatorError: An unknown type, parameter or value (named).

    """
    from rths_compensator.design.compensator_design import CompensatorError
    from rths_compensator.registry import CompensatorSpec, parameter_specs

    if ':' not in text and text.endswith(('.yaml', '.yml')):
        return Path(text).stem, CompensatorSpec.of('file', design_file=str(Path(text).resolve()))
    kind, _, rest = text.partition(':')
    specs = {spec.name: spec for spec in parameter_specs()}
    given: dict[str, Any] = {}
    for item in filter(None, rest.split(',')):
        name, sep, raw = item.partition('=')
        if not sep or name not in specs:
            msg = f'--compensator {text}: {item!r} is not name=value of a compensator parameter'
            raise CompensatorError(msg)
        kind_of = type(specs[name].default)
        try:
            given[name] = kind_of(raw) if kind_of is not bool else raw.lower() == 'true'
        except ValueError:
            msg = f'--compensator {text}: {name}: expected {kind_of.__name__}, got {raw!r}'
            raise CompensatorError(msg) from None
    return text, CompensatorSpec.of(kind, **given)


def run_benchmark(args: argparse.Namespace) -> int:
    """``rths benchmark vrths``."""
    from rths_substructure.studies.progress import progress_bar
    from rths_substructure.studies.vrths import (
        RECORDS,
        TrialSpec,
        design_for,
        run_trials,
        write_figures,
        write_tables,
    )

    if args.graph:
        print(
            'error: --graph: the benchmark runs in process only so far (the graph carries one '
            'interface DOF; see docs/methods.md, The vRTHS benchmark)',
            file=sys.stderr,
        )
        return ExitCode.REFUSED
    if args.trials < 1:
        print(f'error: --trials: must be >= 1, got {args.trials}', file=sys.stderr)
        return ExitCode.REFUSED
    config_dir, data_dir, out = Path(args.config_dir), Path(args.data_dir), Path(args.out)
    try:
        designs = dict(
            (label, design_for(label, spec))
            for label, spec in map(parse_compensator, args.compensator or ['sample'])
        )
        cases = [1, 2, 3, 4] if args.case == 0 else [args.case]
        specs = [
            TrialSpec(
                case=case,
                record=args.record,
                trial=trial,
                seed=args.seed,
                compensator=label,
                noise=not args.no_noise,
                intensity=args.intensity,
            )
            for label in designs
            for case in cases
            for trial in range(1, args.trials + 1)
        ]
        start = time.perf_counter()
        bar = progress_bar(len(specs))
        try:
            results = run_trials(
                specs,
                designs=designs,
                config_dir=config_dir,
                data_dir=data_dir,
                executor=executor_of(args),
                progress=lambda _: bar.update(),
            )
        finally:
            bar.close()
    except ValueError as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    summary = write_tables(results, out)
    write_figures(results[0], results, out)
    print((out / 'benchmark.md').read_text(encoding='utf-8'), end='')
    invalid = [r for r in results if not r.valid]
    for r in invalid:
        print(f'invalid: {r.spec.compensator} case {r.spec.case} trial {r.spec.trial}: {r.outcome}')
    seconds = time.perf_counter() - start
    print(
        f'{len(results)} trials ({len(summary)} groups, records: {", ".join(RECORDS)} offered) '
        f'in {seconds:.0f} s; tables and figures in {out}'
    )
    return ExitCode.OK if not invalid else ExitCode.FAILED


def add_command(sub: Any) -> None:
    """Add ``benchmark`` to the ``rths`` parser."""
    bench = sub.add_parser('benchmark', help='the vRTHS benchmark control problem (4096 Hz)')
    bench.add_argument('which', choices=('vrths',), help='the benchmark to run')
    bench.add_argument(
        '--case',
        type=int,
        default=1,
        choices=(0, 1, 2, 3, 4),
        help='partitioning case 1-4 (0: all four)',
    )
    bench.add_argument('--record', default='elcentro', choices=('elcentro', 'kobe', 'morgan_hill'))
    bench.add_argument('--trials', type=int, default=1, help='trial 1 nominal, later perturbed')
    bench.add_argument(
        '--compensator',
        action='append',
        help='TYPE[:name=value,...] or a design file; repeat for several (default: sample)',
    )
    bench.add_argument('--intensity', type=float, default=0.4, help='ground-motion scale')
    bench.add_argument('--seed', type=int, default=1, help='seed of the draws and the noise')
    bench.add_argument('--no-noise', action='store_true', help='without the sensor noise')
    add_executor_options(bench)
    bench.add_argument('--graph', action='store_true', help='through the node graph (not yet)')
    bench.add_argument('--config-dir', default='config', help='folder holding vrths/case_N.yaml')
    bench.add_argument('--data-dir', default='data', help='folder holding ground_motions/vrths')
    bench.add_argument('--out', required=True, help='folder for the tables and figures')
    bench.set_defaults(func=run_benchmark)
