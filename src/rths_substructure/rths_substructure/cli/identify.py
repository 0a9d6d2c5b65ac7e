"""``rths identify``, ``rths sweep`` and ``rths table4``: their arguments and what they print.

The work is done in :mod:`rths_substructure.studies` (:mod:`~.studies.identification`,
:mod:`~.studies.sweep`, :mod:`~.studies.table4`).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from rths_compensator.design.fir_problem import DEFAULT_EPSILON
from rths_compensator.identification.arx_fit import CRITERIA, ESTIMATORS, MAX_ORDER
from rths_msgs_py.errors import ExitCode
from rths_msgs_py.models.plants import plant_names
from rths_msgs_py.sampling import DEFAULT_SAMPLING, SAMPLINGS
from rths_substructure.cli.options import (
    add_executor_options,
    add_lab_data_options,
    channels_of,
    domain_id,
    executor_of,
)
from rths_substructure.studies.identification import identify_campaign
from rths_substructure.studies.progress import progress_bar
from rths_substructure.studies.table4 import table4_markdown, table4_rows


def cmd_identify(args: argparse.Namespace) -> int:
    """``rths identify``."""
    from rths_compensator.identification.arx_fit import IdentificationError
    from rths_substructure.analysis.run import AnalysisError
    from rths_substructure.experiment.config import ExperimentError
    from rths_substructure.recording.lab_data import LabDataError
    from rths_substructure.studies.characterisation import CampaignError
    from rths_substructure.studies.identification import LabSources

    settings = {
        name: getattr(args, name)
        for name in ('estimator', 'max_na', 'max_nb', 'criterion')
        if getattr(args, name) is not None
    }
    try:
        channels = channels_of(args)
        sources = [Path(s) for s in args.source]
        lab = LabSources(
            more=tuple(sources[1:]),
            channels=channels,
            sampling=args.sampling,
            campaign=settings,
        )
        lines = identify_campaign(
            sources[0],
            Path(args.out),
            report_dir=Path(args.report) if args.report else None,
            graph=args.graph,
            work=Path(args.work) if args.work else None,
            domain_id=args.domain_id,
            lab=lab,
        )
    except (
        ExperimentError,
        CampaignError,
        AnalysisError,
        IdentificationError,
        LabDataError,
    ) as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    for line in lines:
        print(line)
    return ExitCode.OK


def cmd_table4(args: argparse.Namespace) -> int:
    """``rths table4``."""
    table = table4_markdown(table4_rows(duration_s=args.duration))
    print(table)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(
            '# Table 4 in simulation (no compensation, BLWN 0.2 in)\n\n' + table + '\n',
            encoding='utf-8',
        )
    return ExitCode.OK


def cmd_sweep(args: argparse.Namespace) -> int:
    """``rths sweep``."""
    from rths_compensator.identification.arx_fit import IdentificationError, read_model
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


def add_commands(sub: Any) -> None:
    """Add ``identify``, ``table4`` and ``sweep`` to the ``rths`` parser."""
    identify = sub.add_parser('identify', help='characterise the plant: BLWN tests, ARX by BIC')
    identify.add_argument(
        'source',
        nargs='+',
        help='campaign file (e.g. config/identify_model2.yaml), a folder of recorded tests '
        "(estimation/*/run/bag, validation/*/...), or with --desired/--measured a lab's "
        'files: CSV, .mat or bags (files, folders of them, or estimation/ and validation/)',
    )
    identify.add_argument('--out', required=True, help='model file to write (YAML)')
    identify.add_argument('--report', help='report folder (default: next to the model file)')
    identify.add_argument(
        '--graph', action='store_true', help='run the tests through the node graph (one bag each)'
    )
    identify.add_argument('--work', help='folder for the tests run through the graph')
    identify.add_argument('--domain-id', type=domain_id, default=None)
    add_lab_data_options(identify)
    recorded = identify.add_argument_group(
        "recorded tests (a folder of bags or a lab's files; a campaign file sets these itself)"
    )
    recorded.add_argument(
        '--sampling',
        choices=SAMPLINGS,
        default=DEFAULT_SAMPLING,
        help="lab files: the convention they were recorded in (a lab controller's: tick)",
    )
    recorded.add_argument('--estimator', choices=ESTIMATORS, help='default: arx')
    recorded.add_argument('--max-na', type=int, help=f'largest na tried (default {MAX_ORDER})')
    recorded.add_argument('--max-nb', type=int, help=f'largest nb tried (default {MAX_ORDER})')
    recorded.add_argument('--criterion', choices=CRITERIA, help='BIC error (default: simulation)')
    identify.set_defaults(func=cmd_identify)

    sweep = sub.add_parser('sweep', help="the paper's compensator study (72 FIR + baselines)")
    sweep.add_argument('--model', required=True, help='identified model file')
    sweep.add_argument(
        '--plant',
        default='model2',
        choices=plant_names(model_based=True),
        help='the simulated actuator (true plant) of the experimental study',
    )
    sweep.add_argument('--epsilon', type=float, default=DEFAULT_EPSILON)
    sweep.add_argument('--duration', type=float, default=20.0, help='length of each test (s)')
    sweep.add_argument('--out', required=True, help='folder for tables and figures')
    add_executor_options(sweep)
    sweep.set_defaults(func=cmd_sweep)

    table4 = sub.add_parser('table4', help="the paper's Table 4 in simulation (Models #1, #2)")
    table4.add_argument('--duration', type=float, default=20.0, help='length of each test (s)')
    table4.add_argument('--out', help='write the table to this Markdown file')
    table4.set_defaults(func=cmd_table4)
