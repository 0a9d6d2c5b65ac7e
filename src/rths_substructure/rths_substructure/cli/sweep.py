"""``rths sweep``: the paper's compensator study (Section 5: 72 FIR designs and the baselines).

The work is done in :mod:`rths_substructure.studies.sweep`.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.options import add_executor_options, executor_of


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths sweep``."""
    from rths_compensator.design.fir_problem import DEFAULT_EPSILON
    from rths_msgs_py.models.plants import plant_names

    parser.add_argument('--model', required=True, help='identified model file')
    parser.add_argument(
        '--plant',
        default='model2',
        choices=plant_names(model_based=True),
        help='the simulated actuator (true plant) of the experimental study',
    )
    parser.add_argument('--epsilon', type=float, default=DEFAULT_EPSILON)
    parser.add_argument('--duration', type=float, default=20.0, help='length of each test (s)')
    parser.add_argument('--out', required=True, help='folder for tables and figures')
    add_executor_options(parser)
    parser.set_defaults(func=cmd_sweep)


def cmd_sweep(args: argparse.Namespace) -> int:
    """``rths sweep``."""
    from rths_compensator.identification.arx_fit import IdentificationError
    from rths_compensator.identification.model_files import read_model
    from rths_substructure.studies.progress import progress_bar
    from rths_substructure.studies.sweep import run_sweep, specs, write_study

    model = Path(args.model)
    try:
        read_model(model)
    except IdentificationError as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    try:
        executor = executor_of(args)
    except ValueError as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    bar = progress_bar(len(specs(model, epsilon=args.epsilon)))
    start = time.perf_counter()
    try:
        rows = run_sweep(
            model,
            true_plant=args.plant,
            epsilon=args.epsilon,
            duration_s=args.duration,
            executor=executor,
            progress=lambda _: bar.update(),
        )
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    out = Path(args.out)
    write_study(rows, model, out, true_plant=args.plant)
    refused = [r for r in rows if r.design is None]
    fir_time = sum(r.design_s for r in rows if r.spec.type == 'fir')
    print(
        f'{len(rows)} compensators in {seconds:.1f} s (FIR designs {fir_time:.1f} s); '
        f'{len(refused)} refused'
    )
    for r in refused:
        print(f'  refused {r.label}: {r.error}')
    print(f'tables: {out / "sweep.csv"}, {out / "sweep.md"}; figures in {out}')
    return ExitCode.OK
