"""``rths identify``: characterise the plant (BLWN tests, ARX by BIC) from a campaign or lab data.

The work is done in :mod:`rths_substructure.studies.identification`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rths_msgs_py.errors import ExitCode
from rths_msgs_py.sampling import DEFAULT_SAMPLING, SAMPLINGS
from rths_substructure.cli.options import add_lab_data_options, channels_of, domain_id


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths identify``."""
    from rths_compensator.identification.arx_fit import CRITERIA, ESTIMATORS, MAX_ORDER

    parser.add_argument(
        'source',
        nargs='+',
        help='campaign file (e.g. config/identify_model2.yaml), a folder of recorded tests '
        "(estimation/*/run/bag, validation/*/...), or with --desired/--measured a lab's "
        'files: CSV, .mat or bags (files, folders of them, or estimation/ and validation/)',
    )
    parser.add_argument('--out', required=True, help='model file to write (YAML)')
    parser.add_argument('--report', help='report folder (default: next to the model file)')
    parser.add_argument(
        '--graph', action='store_true', help='run the tests through the node graph (one bag each)'
    )
    parser.add_argument('--work', help='folder for the tests run through the graph')
    parser.add_argument('--domain-id', type=domain_id, default=None)
    add_lab_data_options(parser)
    recorded = parser.add_argument_group(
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
    parser.set_defaults(func=cmd_identify)


def cmd_identify(args: argparse.Namespace) -> int:
    """``rths identify``."""
    from rths_compensator.identification.arx_fit import IdentificationError
    from rths_substructure.analysis.run import AnalysisError
    from rths_substructure.experiment.config import ExperimentError
    from rths_substructure.lab_data import LabDataError
    from rths_substructure.recording.salvage import BagReadError
    from rths_substructure.studies.characterisation import CampaignError
    from rths_substructure.studies.identification import LabSources, identify_campaign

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
        BagReadError,
        IdentificationError,
        LabDataError,
    ) as err:
        print(f'error: {err}', file=sys.stderr)
        return ExitCode.REFUSED
    for line in lines:
        print(line)
    return ExitCode.OK
