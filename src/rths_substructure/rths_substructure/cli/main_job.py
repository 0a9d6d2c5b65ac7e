"""``rths main``: the main job of ``make run`` (characterise, identify, design, El Centro RTHS)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.common import fail
from rths_substructure.cli.options import domain_id


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths main``."""
    parser.add_argument('--out', required=True, help='folder for the model, design, runs, report')
    parser.add_argument('--config-dir', default='config', help='folder of the experiment files')
    parser.add_argument(
        '--domain-id', type=domain_id, default=None, help='ROS_DOMAIN_ID for the nodes'
    )
    parser.set_defaults(func=cmd_main)


def cmd_main(args: argparse.Namespace) -> int:
    """``rths main``: the main job of ``make run``."""
    from rths_substructure.studies.main_job import progress_total, run_main_job
    from rths_substructure.studies.progress import progress_bar

    out = Path(args.out)
    if (out / 'report.md').exists():
        return fail(f'--out: {out} already holds a main job; choose a new folder')
    bar = progress_bar(progress_total(Path(args.config_dir)))
    try:
        result = run_main_job(
            Path(args.config_dir),
            out,
            domain_id=args.domain_id,
            say=lambda text: bar.write(text, file=sys.stdout),
            progress=lambda _: bar.update(),
        )
    finally:
        bar.close()
    for table in result.tables:
        print(table)
    for line in result.rows:
        print(line)
    for line in result.comparison:
        print(line)
    print('; '.join(stage.line() for stage in result.stages))
    print(f'main job in {result.seconds:.0f} s; report: {result.report}')
    return ExitCode.OK if result.complete else ExitCode.FAILED
