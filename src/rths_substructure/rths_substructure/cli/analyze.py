"""``rths analyze``: delay, RMS error and step audit of a recorded run (rths bag or lab files)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rths_msgs_py.errors import ExitCode
from rths_substructure.cli.common import fail, write_json
from rths_substructure.cli.options import add_lab_data_options


def configure(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``rths analyze``."""
    parser.add_argument(
        'bag', help='rths bag folder, or with --desired/--measured a CSV, .mat file or bag'
    )
    parser.add_argument('--json', help='write the analysis to this file')
    parser.add_argument('--report', help='write report.md with its figures into this folder')
    parser.add_argument(
        '--sampling',
        choices=('tick', 'end_of_hold'),
        default=None,
        help='report the metrics in this sampling convention (default: the recorded one; a '
        "lab recording's is tick)",
    )
    parser.add_argument(
        '--band',
        help='lab recordings: the band LOW,HIGH (Hz) the delay and RMS error are judged over '
        "(default: 0 to where 99 %% of the desired's power lies)",
    )
    add_lab_data_options(parser)
    parser.set_defaults(func=cmd_analyze)


def _band_of(text: str | None) -> tuple[float, float] | None:
    """``--band LO,HI`` (Hz)."""
    from rths_substructure.lab_data import LabDataError

    if text is None:
        return None
    try:
        low, high = (float(v) for v in text.split(','))
    except ValueError:
        msg = f'--band: expected LOW,HIGH in Hz, got {text!r}'
        raise LabDataError(msg) from None
    return low, high


def cmd_analyze(args: argparse.Namespace) -> int:
    """``rths analyze``."""
    from rths_substructure.analysis.report import write_report
    from rths_substructure.analysis.run import (
        AnalysisError,
        analyze_run,
        format_table,
        run_from_recording,
    )
    from rths_substructure.cli.options import channels_of
    from rths_substructure.lab_data import LabDataError, read_recording
    from rths_substructure.recording.recorded_run import read_run
    from rths_substructure.recording.salvage import BagReadError

    try:
        channels = channels_of(args)
        band = _band_of(args.band)
        if channels is None:
            if band is not None:
                return fail('--band: an rths bag is judged over its own band (run_info)')
            run = read_run(Path(args.bag))
        else:
            recording = read_recording(Path(args.bag), channels=channels)
            run = run_from_recording(recording, band_hz=band)
            for note in recording.notes:
                print(f'note: {note}')
        analysis = analyze_run(run, sampling=args.sampling)
    except (BagReadError, AnalysisError, LabDataError) as err:
        return fail(str(err))
    print(format_table(analysis))
    if args.json:
        write_json(Path(args.json), analysis.as_json())
    if args.report:
        print(f'report: {write_report(run, analysis, Path(args.report))}')
    return ExitCode.OK
