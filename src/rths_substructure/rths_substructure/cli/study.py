"""``rths study rths|robustness``: the paper's RTHS campaign, or the robustness study."""

from __future__ import annotations

import argparse
from pathlib import Path

from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.common import fail
from rths_substructure.cli.options import add_executor_options, executor_of


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths study``."""
    parser.add_argument(
        'which',
        choices=('rths', 'robustness'),
        help='rths: the RTHS campaign; robustness: every compensator on specimens that change',
    )
    parser.add_argument(
        '--model', default='config/models/model2_identified.yaml', help='identified model file'
    )
    parser.add_argument(
        '--config-dir', default='config', help='folder of rths_elcentro.yaml and rths_blwn.yaml'
    )
    parser.add_argument(
        '--epsilon', type=float, default=0.005, help='FIR design tolerance (as the RTHS configs)'
    )
    parser.add_argument('--graph', action='store_true', help='run each test through the graph')
    parser.add_argument(
        '--only',
        default='',
        help='comma-separated compensator labels to run (e.g. none,fir-ls-n200; default: all)',
    )
    parser.add_argument(
        '--out', default=None, help='folder for tables and figures (runs/study_WHICH)'
    )
    parser.add_argument(
        '--beds',
        default='benchmark,paper',
        help='robustness: test beds (benchmark: the vRTHS transfer system; paper: Model #2)',
    )
    parser.add_argument(
        '--duration', type=float, default=20.0, help='robustness: seconds of each test'
    )
    add_executor_options(parser)
    parser.set_defaults(func=cmd_study)


def cmd_study_robustness(args: argparse.Namespace) -> int:
    """``rths study robustness``: every compensator on specimens that change."""
    import time

    from rths_compensator.design.compensator_design import CompensatorError
    from rths_substructure.studies.progress import progress_bar
    from rths_substructure.studies.robustness import (
        CASES,
        RobustnessError,
        compensator_specs,
        run_study,
        write_figures,
        write_tables,
    )
    from rths_substructure.studies.robustness import beds as study_beds

    out = Path(args.out)
    bed_names = [b.strip() for b in args.beds.split(',') if b.strip()]
    only = {x.strip() for x in args.only.split(',') if x.strip()} or None
    known = study_beds(Path(args.config_dir))
    try:
        executor = executor_of(args)
    except ValueError as err:
        return fail(str(err))
    total = sum(
        len([lb for lb, _ in compensator_specs(known[b]) if not only or lb in only])
        for b in bed_names
        if b in known
    )
    print(f'designing, then {total * len(CASES)} tests ({total} compensators x {len(CASES)} cases)')
    bar = progress_bar(total * len(CASES))
    start = time.perf_counter()
    try:
        rows, design_s = run_study(
            Path(args.config_dir),
            out / 'work',
            bed_names=bed_names,
            only=only,
            duration_s=args.duration,
            executor=executor,
            progress=lambda _: bar.update(),
        )
    except (RobustnessError, CompensatorError) as err:
        return fail(str(err))
    finally:
        bar.close()
    table = write_tables(rows, out)
    figures = write_figures(rows, out)
    print(table.read_text(encoding='utf-8'))
    slow = ', '.join(f'{k} {v:.0f} s' for k, v in design_s.items() if v >= 1.0)
    print(
        f'{len(rows)} tests in {time.perf_counter() - start:.0f} s '
        f'(designs taking a second or more: {slow or "none"})'
    )
    print(f'tables: {table}, {out / "robustness.csv"}; figures: {", ".join(map(str, figures))}')
    return ExitCode.OK


def cmd_study(args: argparse.Namespace) -> int:
    """``rths study rths`` (and ``robustness``)."""
    import time

    args.out = args.out or f'runs/study_{args.which}'
    if args.which == 'robustness':
        return cmd_study_robustness(args)

    from rths_compensator.identification.arx_fit import IdentificationError
    from rths_compensator.identification.model_files import read_model
    from rths_substructure.studies.progress import progress_bar
    from rths_substructure.studies.rths_campaign import GROUND_MOTIONS, run_study, study_specs
    from rths_substructure.studies.rths_campaign import write_figures as write_study_figures
    from rths_substructure.studies.rths_campaign import write_tables as write_study_tables

    model = Path(args.model)
    try:
        read_model(model)
    except IdentificationError as err:
        return fail(str(err))
    out = Path(args.out)
    labels = [label for label, _ in study_specs(model, epsilon=args.epsilon)]
    only = {x.strip() for x in args.only.split(',') if x.strip()} or None
    unknown = sorted((only or set()) - set(labels))
    if unknown:
        return fail(f'--only: unknown compensator {unknown[0]!r} (known: {", ".join(labels)})')
    try:
        executor = executor_of(args)
    except ValueError as err:
        return fail(str(err))
    n = len(only) if only else len(labels)
    bar = progress_bar(n * (1 + len(GROUND_MOTIONS)))
    start = time.perf_counter()
    try:
        rows = run_study(
            Path(args.config_dir),
            model,
            epsilon=args.epsilon,
            graph=args.graph,
            work=out / 'runs',
            only=only,
            executor=executor,
            progress=lambda _: bar.update(),
        )
    finally:
        bar.close()
    write_study_tables(rows, out)
    write_study_figures(rows, out)
    print((out / 'rths_study.md').read_text(encoding='utf-8'))
    where = 'through the node graph' if args.graph else 'in process'
    print(
        f'{len(rows)} compensators x {len(GROUND_MOTIONS)} motions {where} in '
        f'{time.perf_counter() - start:.0f} s'
    )
    print(f'tables: {out / "rths_study.csv"}, {out / "rths_study.md"}; Figs. 10-12 in {out}')
    return ExitCode.OK
