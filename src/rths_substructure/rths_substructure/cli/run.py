"""``rths run``: an experiment through the node graph, recorded and analysed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.common import fail, write_json
from rths_substructure.cli.options import domain_id

if TYPE_CHECKING:
    from rths_substructure.graph.launch import RunResult


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths run``."""
    parser.add_argument('config', help='experiment file (ROS 2 parameters file)')
    parser.add_argument('--out', required=True, help='folder for the bag, analysis and report')
    parser.add_argument(
        '--domain-id', type=domain_id, default=None, help='ROS_DOMAIN_ID for the nodes'
    )
    parser.add_argument(
        '--remote',
        default='',
        help='nodes started on another computer, not here (e.g. actuator_sim)',
    )
    arrangement = parser.add_mutually_exclusive_group()
    arrangement.add_argument(
        '--compose',
        action='store_true',
        help='run the three loop nodes in one process (loop_container): the lowest latency '
        '(the default in lock-step)',
    )
    arrangement.add_argument(
        '--processes',
        action='store_true',
        help='run the three loop nodes as three processes (the default in real-time pacing)',
    )
    parser.add_argument(
        '--live',
        action='store_true',
        help='serve the run live over the Foxglove WebSocket protocol (open it in Foxglove)',
    )
    parser.add_argument(
        '--live-port',
        type=int,
        default=8765,
        help='port of the live view (default 8765; 0: any free port)',
    )
    parser.add_argument(
        '--live-host',
        default='127.0.0.1',
        help='address of the live view (default 127.0.0.1: this computer only)',
    )
    parser.add_argument(
        '--no-figures',
        action='store_true',
        help='write the report without its figures (seconds sooner; rths analyze BAG --report '
        'DIR draws them later)',
    )
    parser.set_defaults(func=cmd_run)


def cmd_run(args: argparse.Namespace) -> int:
    """``rths run``."""
    from rths_substructure.experiment.config import (
        ExperimentError,
        load_experiment,
        require_test,
    )
    from rths_substructure.graph.launch import LiveOptions, run_experiment

    try:
        experiment = load_experiment(Path(args.config))
        require_test(experiment)
    except ExperimentError as err:
        return fail(str(err))
    out = Path(args.out)
    if (out / 'bag').exists():
        return fail(f'--out: {out} already holds a run (bag/); choose a new folder')
    remote = frozenset(n.strip() for n in args.remote.split(',') if n.strip())
    try:
        live = LiveOptions(port=args.live_port, host=args.live_host) if args.live else None
        if live is not None and not 0 <= live.port <= 65535:
            return fail(f'--live-port: must be 0 (any free port) to 65535, got {live.port}')
        result = run_experiment(
            experiment,
            out,
            domain_id=args.domain_id,
            remote=remote,
            compose=True if args.compose else False if args.processes else None,
            live=live,
        )
    except ValueError as err:
        return fail(str(err))
    _say_how_it_ended(result, out)
    if result.fault and result.substructure_code == ExitCode.REFUSED:
        return ExitCode.REFUSED  # no step ran: nothing to analyse
    return _analyse_and_report(result, out, config=str(args.config), figures=not args.no_figures)


def _say_how_it_ended(result: RunResult, out: Path) -> None:
    """The close overruns, the fault or the abort, on stderr."""
    from rths_substructure.graph.launch import CONTAINER, describe_exit

    for name, (decided, ended) in result.close_overruns.items():
        print(
            f'note: {name} ended its run with code {decided}, then its close overran and was '
            f'ended with {describe_exit(ended)} (where its threads were: '
            f'{out / "logs" / f"{name}.log"})',
            file=sys.stderr,
        )
    if result.fault:
        print(f'fault: {result.fault}', file=sys.stderr)
    elif result.substructure_code != ExitCode.OK:
        log = CONTAINER if result.composed else 'substructure'
        print(f'test aborted (see {out / "logs" / f"{log}.log"})', file=sys.stderr)


def _analyse_and_report(result: RunResult, out: Path, *, config: str, figures: bool) -> int:
    """Read the bag, write analysis.json and the report, print the table; the exit code."""
    from rths_substructure.analysis.report import paper_comparison, write_report
    from rths_substructure.analysis.run import AnalysisError, analyze_run, format_table
    from rths_substructure.recording.recorded_run import read_run
    from rths_substructure.recording.salvage import BagReadError

    try:
        run = read_run(result.bag)
        analysis = analyze_run(run)
    except (BagReadError, AnalysisError) as err:
        return fail(f'no analysis: {err}', ExitCode.FAILED)
    analysis = analysis.with_launch(
        fault=result.fault,
        fault_noticed_monotonic_s=result.fault_noticed_at,
        process_exit_codes=result.exit_codes,
        process_peak_memory_mb=result.peak_memory_mb,
    )
    table = format_table(analysis)
    write_json(out / 'analysis.json', analysis.as_json())
    write_report(run, analysis, out, config=config, draw_figures=figures)
    print(table)
    for line in paper_comparison(analysis):
        print(line)
    print(f'report: {out / "report.md"}  analysis: {out / "analysis.json"}')
    return ExitCode.OK if result.ok and analysis.complete else ExitCode.FAILED
